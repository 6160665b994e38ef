"""The compiled hot loop, generated for one (plant model, composite of laws, integrator).

Why generated code: the loop must be generic over the plant's number of states and over
any tuple of laws (including a user's, defined outside the package), yet keep the state
as a tuple in registers and call each law directly; numba can do neither for an unknown
length without type-level tricks. So :func:`kernel_for` writes a small Python module
with the loop unrolled for the given parts — the Runge-Kutta stages from the integrator's
Butcher tableau, the divergence test over the model's states, the log row, one call per
law — and imports it. The module contains no physics: every equation is called from the
plant model's and the laws' own modules (one code path).

Caching (:mod:`ehservo.cache`): the module's file name is a digest of its text and of
exactly the sources its parts are compiled from (:func:`ehservo.cache.keys.kernel_digest`:
the user's modules they reach, whole; the package functions they call, per function), so a
second process loads the compiled loop instead of compiling it, an edit of any of those
sources gives a new file and a fresh compilation, and an edit elsewhere (a metric, a help
text) changes nothing. Files are created once in the checked kernel directory and never
rewritten, which would invalidate numba's index for other processes.

Generated functions (all compiled with :mod:`ehservo._jit`):

- ``rk_step(y, u, F, h, p)``, ``rk_step_call``, ``rk_lanes``: one step of the tableau, in the
  plant's step module (:func:`step_source`), shared by every kernel of that plant and tableau;
- ``ctrl_step(k, o, ref, u_prev, sp, ss, sig, P0, S0, ...)``: one controller sample
  (sensor stage, then each law; returns the summed command);
- ``run(...)``: the whole run (see :func:`ehservo.sim.engine.run_prepared`);
- ``run_lanes(...)``: many runs that differ only in the plant's
  parameter values (and so in their initial state and limits), in one compiled call, as a
  structure of arrays: each integration step runs ``rk_lanes`` over a block of lanes (inner
  loop over lanes), the controller runs per lane at each sample (:mod:`ehservo.sim.lanes`,
  :func:`ehservo.sim.engine.run_lanes`);
- ``rhs(t, y, u, F, p)``, ``output_array(y, F, p)``: array forms for scipy's solvers.
"""

from __future__ import annotations

import importlib.util
import sys
import threading
from fractions import Fraction
from types import ModuleType
from typing import Any

from ehservo.cache.dirs import KERNEL_PREFIX, write_once
from ehservo.cache.keys import kernel_digest
from ehservo.control.base import Law
from ehservo.control.sensor import MEAS_SIGNALS
from ehservo.estimators.base import Estimator
from ehservo.estimators.direct import Direct
from ehservo.plant.base import MEASURED, PlantModel
from ehservo.sensing.chain import N_CHAIN_STATE
from ehservo.sim.integrators import ButcherTableau
from ehservo.sim.lanes import rk_lanes_source, run_lanes_source

#: bump when the generated text changes shape
KERNEL_FORMAT = 8
#: status codes returned by the generated run()
COMPLETED, DIVERGED, ABORTED = -1, -2, -3

#: re-entrant: generating a kernel loads its plant's step module under the same lock
_LOCK = threading.RLock()
_MODULES: dict[tuple[Any, ...], ModuleType] = {}
#: generated modules of one integration step, per (plant model, tableau)
STEP_PREFIX = f"{KERNEL_PREFIX}step_"


def _import_path(obj: Any) -> tuple[str, str]:
    return obj.__module__, obj.__qualname__


def _frac(x: Fraction) -> str:
    return repr(float(x))


def _combination(ks: list[tuple[int, int]], q: int) -> str:
    """Σ w·k_j[q] with integer weights (weight 1 written bare, as a hand-written RK4 would)."""
    terms = []
    for j, w in ks:
        terms.append(f"k{j}[{q}]" if w == 1 else f"{float(w)!r} * k{j}[{q}]")
    return " + ".join(terms)


def _update(ws: list[tuple[int, int]], d: int, n: int) -> str:
    """``(y[q] + (h / d) * Σ w·k_j[q], ...)``: the state plus a weighted sum of stages (integer weights over d)."""
    c = "h" if d == 1 else f"(h / {float(d)!r})"
    return "(" + ", ".join(f"y[{q}] + {c} * ({_combination(ws, q)})" if len(ws) > 1 or ws[0][1] != 1
                           else f"y[{q}] + {c} * k{ws[0][0]}[{q}]" for q in range(n)) + ",)"


def _stage_lines(tab: ButcherTableau, n: int, indent: str = "    ", result: str = "return ") -> list[str]:
    """The tableau's stages on the state tuple ``y`` (inputs ``y, u, F, h, p``), one statement per line.

    The last line is ``result`` followed by the new state: ``return (...)`` for a function body,
    ``y = (...)`` where the stages are written into a loop (``rk_lanes``).
    """
    lines = [f"{indent}k0 = _f(y, u, F, p)"]
    for i in range(1, tab.stages):
        nz = [(j, a) for j, a in enumerate(tab.a[i]) if a != 0]
        if not nz:
            lines.append(f"{indent}k{i} = _f(y, u, F, p)")
            continue
        d = _lcm(a.denominator for _, a in nz)
        lines.append(f"{indent}y{i} = {_update([(j, int(a * d)) for j, a in nz], d, n)}")
        lines.append(f"{indent}k{i} = _f(y{i}, u, F, p)")
    d, w = tab.weights_over_denominator()
    lines.append(f"{indent}{result}{_update([(j, wj) for j, wj in enumerate(w) if wj != 0], d, n)}")
    return lines


def _lcm(xs: Any) -> int:
    import math

    return math.lcm(*xs)


def step_source(model: type[PlantModel], tab: ButcherTableau) -> str:
    """The text of the step module of a plant model and tableau: ``rk_step``, ``rk_step_call``, ``rk_lanes``.

    Why a module of its own: a kernel that inlines the plant into its loop has LLVM optimise
    the tableau's stages of the plant's equations again for every composite of laws (~13 s
    of a cold kernel's ~20 s); ``rk_step_call`` is one compiled, disk-cached function per
    plant and tableau that every single-run loop calls, so a new law compiles only its own
    loop; ``rk_lanes`` has the same stages inside its loop over lanes (a call there would stop
    LLVM vectorising it). One text either way: the arithmetic is the same bit for bit.

    ``rk_step_call`` carries the stages itself rather than inlining ``rk_step``: numba's
    inliner deep-copies the callee's IR block by block, each block with the whole variable
    scope (numba 0.68), so inlining the already-inlined stages once more cost ~4 s of a
    cold ``rk_step_call``'s ~8 s. ``rk_lanes`` (the lanes' step over a block,
    :func:`ehservo.sim.lanes.rk_lanes_source`) lives here too, with the stages in its loop
    body for the same reason: it depends on the plant and the tableau only, so every
    composite of laws shares one compiled copy (~10 s cold) instead of compiling its own.
    """
    pm, pq = _import_path(model)
    n = model.n_states()
    stages = _stage_lines(tab, n)
    attr = "".join(f".{p}" for p in pq.split(".")[1:])
    vec: Any = model.Params.Vector
    return "\n".join([
        f"# generated by ehservo.sim.kernel (format {KERNEL_FORMAT}): one {tab.name} step of plant {pm}:{pq}.",
        "# Do not edit: the file name is a hash of this text and of every source it calls.",
        "from ehservo._jit import jit, jit_inline",
        "from ehservo.sim.lanes import jit_lanes",
        f"from {pm} import {pq.split('.')[0]} as _Plant",
        f"from {vec.__module__} import {vec.__name__} as _Vec",
        f"_f = _Plant{attr}.derivatives",
        *([f"_project = _Plant{attr}.project"] if model.project is not None else []),
        "", "", "@jit_inline", "def rk_step(y, u, F, h, p):", *stages, "",
        "", "@jit", "def rk_step_call(y, u, F, h, p):", *stages, "",
        *rk_lanes_source(n, len(vec._fields), model.project is not None,
                         _stage_lines(tab, n, indent=" " * 8, result="y = ")),
    ])


def step_module_for(model: type[PlantModel], tab: ButcherTableau) -> ModuleType:
    """The step module of ``model`` and ``tab`` (generated on first use, then from disk)."""
    memo_key = ("step", model, tab)
    with _LOCK:
        mod = _MODULES.get(memo_key)
        if mod is None:
            text = step_source(model, tab)
            mod = _load(f"{STEP_PREFIX}{kernel_digest(text, (model,))}", text)
            _MODULES[memo_key] = mod
        return mod


def _load(name: str, text: str) -> ModuleType:
    """Import the generated module ``name`` with ``text`` from the kernel directory (written once)."""
    path = write_once(name, text)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def generate_source(model: type[PlantModel], laws: tuple[type[Law], ...], tab: ButcherTableau,
                    estimator: type[Estimator] = Direct) -> str:
    """The text of the kernel module for these parts (deterministic: it is hashed)."""
    n = model.n_states()
    out_names = [s.name for s in model.outputs]
    if tuple(out_names[: len(MEASURED)]) != MEASURED:
        raise ValueError(f"plant model {model.__qualname__}: outputs must start with {MEASURED}, got {out_names}")
    state_names = model.state_names()
    extra_out = [(i, s) for i, s in enumerate(out_names) if s not in state_names]
    pm, pq = _import_path(model)
    L: list[str] = [
        f"# generated by ehservo.sim.kernel (format {KERNEL_FORMAT}) for plant {pm}:{pq},",
        f"# laws {', '.join(':'.join(_import_path(law)) for law in laws) or '(none)'}, integrator {tab.name},",
        f"# estimator {':'.join(_import_path(estimator))}.",
        "# Do not edit: the file name is a hash of this text and of every source it calls.",
        "import numpy as np",
        "from ehservo._jit import jit, jit_inline",
        "from ehservo.sim.judge import accumulate as _judge",
        "from ehservo.sensing.chain import acquire as _acquire",
        "from ehservo.sensing.chain import actuate as _actuate",
        "from ehservo.control.sensor import make_meas as _make_meas",
        f"from {_import_path(estimator)[0]} import {_import_path(estimator)[1].split('.')[0]} as _E",
        f"from {pm} import {pq.split('.')[0]} as _Plant",
    ]
    for i, law in enumerate(laws):
        lm, lq = _import_path(law)
        L.append(f"from {lm} import {lq.split('.')[0]} as _L{i}")
    vec: Any = model.Params.Vector
    L.append(f"from {vec.__module__} import {vec.__name__} as _Vec")
    L.append("_f = _Plant" + "".join(f".{p}" for p in pq.split(".")[1:]) + ".derivatives")
    L.append("_out = _Plant" + "".join(f".{p}" for p in pq.split(".")[1:]) + ".output")
    if model.project is not None:
        L.append("_project = _Plant" + "".join(f".{p}" for p in pq.split(".")[1:]) + ".project")
    for i, law in enumerate(laws):
        _, lq = _import_path(law)
        L.append(f"_step{i} = _L{i}" + "".join(f".{p}" for p in lq.split(".")[1:]) + ".step")
    L.append("_est = _E" + "".join(f".{p}" for p in _import_path(estimator)[1].split(".")[1:]) + ".step")
    n_meas = len(MEAS_SIGNALS)
    n_sensor = n_meas + len(estimator.signals)
    offsets = []
    off = n_sensor
    for law in laws:
        offsets.append((off, off + len(law.signals)))
        off += len(law.signals)
    n_sig = off + 1
    L += [f"N_STATES = {n}", f"N_SIG = {n_sig}", ""]
    # integrator step: the plant's step module (rk_step_call for the single run, rk_lanes for the lanes)
    L += [f"from {step_module_for(model, tab).__name__} import rk_lanes, rk_step, rk_step_call", ""]
    # controller sample
    law_args = "".join(f", P{i}, S{i}" for i in range(len(laws)))
    views = "".join(f", V{i}" for i in range(len(laws)))
    # the signal views are made once per run (a view per sample and law costs ~5 % of the loop)
    L += ["", "@jit_inline", "def sig_views(sig):", f"    return (sig[0:{n_meas}], sig[{n_meas}:{n_sensor}],"
          + "".join(f" sig[{a}:{b}]," for a, b in offsets) + ")", ""]
    # the sensor stage's state: the chain's, then the estimator's (views made once per run)
    L += ["", "@jit_inline", "def ss_views(ss):", f"    return (ss[0:{N_CHAIN_STATE}], ss[{N_CHAIN_STATE}:])", ""]
    # u_prev: the total command of the last sample; u_applied: what the valve got over the last interval
    L += ["", "@jit_inline",
          f"def ctrl_step_views(k, o, ref, u_prev, u_applied, sp, CS, ES, sig, VS, VE{views}{law_args}):",
          "    c = _acquire(sp.chain, CS, k, o)",
          "    e = _est(sp.est, ES, c, u_applied, VE)",
          "    m = _make_meas(c, e, ref, u_prev, VS)",
          "    u = 0.0"]
    for i in range(len(laws)):
        L.append(f"    u += _step{i}(P{i}, S{i}, m, V{i})")
    L += [f"    sig[{n_sig - 1}] = u", "    return u", ""]
    L += ["", "@jit", f"def ctrl_step(k, o, ref, u_prev, u_applied, sp, ss, sig{law_args}):",
          "    vs = sig_views(sig)",
          "    sv = ss_views(ss)",
          "    return ctrl_step_views(k, o, ref, u_prev, u_applied, sp, sv[0], sv[1], sig, vs[0], vs[1]"
          + "".join(f", vs[{i + 2}]" for i in range(len(laws))) + f"{law_args})", ""]
    L += ["", "@jit", "def actuate(sp, ss, u_cmd, u_max):",
          "    # saturation, DAC and computation delay: the voltage the valve gets from this sample on",
          f"    return _actuate(sp.chain, ss[0:{N_CHAIN_STATE}], u_cmd, u_max)", ""]
    # log row: t, x_ref, v_ref, a_ref, states, extra outputs, u, F_ext, controller signals
    L += ["", "@jit_inline", "def log_row(row, t, ref, y, o, u, F, sig):", "    row[0] = t",
          "    row[1] = ref[0]", "    row[2] = ref[1]", "    row[3] = ref[2]"]
    col = 4
    for q in range(n):
        L.append(f"    row[{col}] = y[{q}]")
        col += 1
    for i, _ in extra_out:
        L.append(f"    row[{col}] = o[{i}]")
        col += 1
    L += [f"    row[{col}] = u", f"    row[{col + 1}] = F", f"    for j in range({n_sig}):",
          f"        row[{col + 2} + j] = sig[j]", ""]
    L += ["", "@jit_inline", "def as_array(y):", f"    a = np.empty({n})"]
    L += [f"    a[{q}] = y[{q}]" for q in range(n)]
    L += ["    return a", ""]
    ok = " and ".join(f"abs(y[{q}]) <= lim[{q}]" for q in range(n))
    y0 = ", ".join(f"y0[{q}]" for q in range(n))
    L += [
        "", "@jit",
        f"def run(y0, p, u_max, sp, ss{law_args}, ref, f_ext, h, n_sub, n_samples, log_every, lim, log, sig, abort):",
        "    # returns (rows logged, failed step or -1, status, final state); status -1 completed,",
        "    # -2 diverged, -3 aborted (abort[0] set from another thread, checked once per sample)",
        f"    y = ({y0},)",
        "    vs = sig_views(sig)",
        "    sv = ss_views(ss)",
        "    CS = sv[0]",
        "    n_log = 0",
        "    to_log = 0  # integration steps until the next logged row (a countdown: no modulo per step)",
        "    u_prev = 0.0",
        "    u = 0.0",
        "    for k in range(n_samples + 1):",
        "        if abort[0] != 0:",
        f"            return n_log, k * n_sub, {ABORTED}, as_array(y)",
        "        i0 = k * n_sub",
        "        o = _out(y, f_ext[i0], p)",
        "        u_cmd = ctrl_step_views(k, o, ref[k], u_prev, u, sp, CS, sv[1], sig, vs[0], vs[1]"
        + "".join(f", vs[{i + 2}]" for i in range(len(laws))) + f"{law_args})",
        "        u_prev = u_cmd",
        "        u = _actuate(sp.chain, CS, u_cmd, u_max)",
        "        if k == n_samples:",
        "            if to_log == 0 and n_log < log.shape[0]:",
        "                log_row(log[n_log], i0 * h, ref[k], y, o, u, f_ext[i0], sig)",
        "                n_log += 1",
        "            break",
        "        for j in range(n_sub):",
        "            i = i0 + j",
        "            if to_log == 0:",
        "                if n_log < log.shape[0]:",
        "                    if j > 0:",
        "                        o = _out(y, f_ext[i], p)",
        "                    log_row(log[n_log], i * h, ref[k], y, o, u, f_ext[i], sig)",
        "                    n_log += 1",
        "                to_log = log_every",
        "            to_log -= 1",
        "            y = rk_step_call(y, u, f_ext[i], h, p)",
        *(["            y = _project(y, p)"] if model.project is not None else []),
        "            # one fused test per step (NaN fails every comparison)",
        f"            if not ({ok}):",
        f"                return n_log, i + 1, {DIVERGED}, as_array(y)",
        f"    return n_log, -1, {COMPLETED}, as_array(y)",
        "",
        "",
        *run_lanes_source(n, len(vec._fields), len(laws), ABORTED, DIVERGED, COMPLETED),
        "",
        "@jit",
        "def rhs(t, ya, u, F, p):",
        f"    y = ({', '.join(f'ya[{q}]' for q in range(n))},)",
        "    return as_array(_f(y, u, F, p))",
        "",
        "",
        "@jit",
        "def output_array(ya, F, p):",
        f"    y = ({', '.join(f'ya[{q}]' for q in range(n))},)",
        "    o = _out(y, F, p)",
        f"    a = np.empty({len(out_names)})",
        *[f"    a[{i}] = o[{i}]" for i in range(len(out_names))],
        "    return a",
        "",
        "",
        "@jit",
        f"def ctrl_step_array(k, oa, ref, u_prev, u_applied, sp, ss, sig{law_args}):",
        f"    o = ({', '.join(f'oa[{i}]' for i in range(len(out_names)))},)",
        f"    return ctrl_step(k, o, ref, u_prev, u_applied, sp, ss, sig{law_args})",
        "",
    ]
    return "\n".join(L)


def log_columns(model: type[PlantModel], signals: tuple[Any, ...]) -> tuple[tuple[str, str], ...]:
    """(name, unit) of the columns of the generated log row, in order."""
    state_names = model.state_names()
    cols = [("t", "s"), ("x_ref", "m"), ("v_ref", "m/s"), ("a_ref", "m/s^2")]
    cols += [(s.name, s.unit) for s in model.states]
    cols += [(s.name, s.unit) for s in model.outputs if s.name not in state_names]
    cols += [("u", "V"), ("F_ext", "N")]
    cols += [(s.name, s.unit) for s in signals]
    return tuple(cols)


def kernel_for(model: type[PlantModel], laws: tuple[type[Law], ...], tab: ButcherTableau,
               estimator: type[Estimator] = Direct) -> ModuleType:
    """The kernel module for these parts (generated on first use, then from disk)."""
    memo_key = (model, laws, tab, estimator)
    with _LOCK:
        mod = _MODULES.get(memo_key)
        if mod is not None:
            return mod
        text = generate_source(model, laws, tab, estimator)
        # every component the kernel is generated for (any kind: the digest takes classes or
        # modules generically, and also follows whatever the generated text imports)
        parts: tuple[Any, ...] = (model, *laws, estimator)
        mod = _load(f"{KERNEL_PREFIX}{kernel_digest(text, parts)}", text)
        _MODULES[memo_key] = mod
        return mod

