"""Standalone FMI 2.0 co-simulation FMUs from C: no Python at run time (``ehservo export fmu``).

:func:`generate` builds the plant FMU (``plant.fmu``, model identifier ``EhservoPlant``) and,
with ``closed_loop=True``, the closed-loop FMU (``closed_loop.fmu``, ``EhservoClosedLoop``) of a
scenario, each a zip with

- ``modelDescription.xml`` (the interface of :mod:`ehservo.export.fmu_native_xml`);
- ``sources/``: every C file the binary is compiled from: the FMI 2.0 wrapper
  (``ehs_fmu.c``, :file:`support/fmi2/ehs_fmu.c`), the generated model (``ehs_model.h``,
  ``ehs_model.c``: the plant model's own C — ``ehservo/plant/<model>.c`` beside its Python
  module, a line-by-line port of its ``derivatives``, ``output``, ``project`` — the integration
  step written from the scenario's Butcher tableau exactly as :mod:`ehservo.sim.kernel` writes
  its ``rk_step``, the divergence test, the variables), the standard FMI headers, and for the
  closed loop the controller exported by :mod:`ehservo.export.c`, the measurement chain's C
  (``ehservo/sensing/chain.c`` with the compiled chain and its seeded noise as tables) and the
  reference table;
- ``binaries/linux64/<model identifier>.so`` compiled here with the system C compiler.

The arithmetic is the simulation's, operation by operation (the C ports follow the compiled
Python's order of operations and its libm calls), so an FMI master gets ``ehservo run``'s
states bit for bit (tests/integration/test_fmu_native.py, run by FMPy in a process that cannot
import ehservo). The FMU reads no file at run time: parameters, tables and the fuzzy systems of
the controller are compiled into the binary.

This module generates the C; :mod:`ehservo.export.fmu_native_xml` writes the model description
and packs the zip.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.errors import ConfigError
from ehservo.export import fmu_native_model as nm
from ehservo.export.fmu_interface import KINDS, PLANT, FMUVariable, plant_interface, sim_fields
from ehservo.export.fmu_native_model import CTRL_PREFIX
from ehservo.plant.base import PlantModel
from ehservo.sim.integrators import ButcherTableau

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = ["CC_FLAGS", "CTRL_PREFIX", "NativeFMU", "build_binary", "generate_sources", "plant_template",
           "rk_step_source"]

#: flags the FMU's binary is compiled with: the export's strict C99 set, position-independent, and no
#: contraction of a*b+c into a fused multiply-add (gcc does not contract in -std=c99 mode; said for other
#: compilers: a contraction changes the last bit, and the FMU promises the simulation's bits)
CC_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC", "-shared",
            "-ffp-contract=off", "-fvisibility=hidden")
#: the FMI wrapper and the standard headers, copied into sources/
FMI2_SUPPORT = ("ehs_fmu.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "LICENSE.txt")
PLATFORM = "linux64"


@dataclasses.dataclass(frozen=True)
class NativeFMU:
    """One FMU's content before packing: its sources (name → text), interface and identity."""

    kind: str
    model_identifier: str
    guid: str
    sources: dict[str, str]
    variables: tuple[FMUVariable, ...]
    n_states: int


# --------------------------------------------------------------------------- the plant's C
def plant_template(model: type[PlantModel]) -> Path:
    """The C of a plant model: ``<module stem>.c`` beside the module that defines it."""
    mod = sys.modules[model.__module__]
    file = getattr(mod, "__file__", None)
    if file is None:
        raise ConfigError("plant.model", f"plant model {model.__qualname__} has no module file to find its C beside")
    path = Path(file).with_suffix(".c")
    if not path.is_file():
        stem = Path(file).stem
        raise ConfigError("plant.model", f"plant model '{model.name}' ({model.__module__}:{model.__qualname__}) has "
                          f"no C: add {stem}.c beside {stem}.py (docs/fmu.md), or export with --python")
    return path


def _substitute(text: str, mod: Any) -> str:
    """Replace ``@NAME@`` by the number ``NAME`` of the plant's module and ``@NAME:choice@`` by
    ``NAME.index("choice")`` (a choice's index in the parameter vector); repr reads back exactly."""
    import re

    def number(m: re.Match[str]) -> str:
        name, choice = m.group(1), m.group(2)
        if not hasattr(mod, name):
            raise ConfigError("plant.model", f"the C of {mod.__name__} names @{name}@, which the module does not "
                              "define")
        value = getattr(mod, name)
        if choice is not None:
            return repr(value.index(choice))
        # an int stays an int (an index, a mode code); a float reads back exactly
        return repr(value) if isinstance(value, int) and not isinstance(value, bool) else c_double(float(value))

    return re.sub(r"@([A-Z_][A-Z0-9_]*)(?::([A-Za-z0-9_-]+))?@", number, text)


#: the line of a plant model's C that names the C of the modules it calls (``valve.c cylinder.c ...``)
PARTS = re.compile(r"ehservo plant parts:((?:\s+\w+\.c)+)")


def plant_c(model: type[PlantModel]) -> str:
    """The C of a plant model: the parts its template names (each the ``.c`` of a module of the same
    package, numbers substituted from that module), then its own text (numbers from its module)."""
    import importlib

    path = plant_template(model)
    text = path.read_text(encoding="utf-8")
    package = model.__module__.rpartition(".")[0]
    chunks = []
    m = PARTS.search(text)
    for part in (m.group(1).split() if m else []):
        part_path = path.with_name(part)
        if not part_path.is_file():
            raise ConfigError("plant.model", f"{path.name} names the part {part}, which is not beside it")
        mod = importlib.import_module(f"{package}.{Path(part).stem}" if package else Path(part).stem)
        chunks.append(_substitute(part_path.read_text(encoding="utf-8"), mod))
    chunks.append(_substitute(text, sys.modules[model.__module__]))
    return "\n".join(chunks).replace("PLANT_params", "ehs_plant_params").replace("PLANT_", "ehs_plant_")


def c_double(x: float) -> str:
    """A C double literal that reads back as ``x`` (shortest round trip; C99 INFINITY/NAN for the others)."""
    x = float(x)
    if np.isnan(x):
        return "NAN"
    if np.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    return repr(x)


_fmt_lit = c_double


def chain_c(sc: Scenario) -> tuple[str, str]:
    """(the measurement chain's C with the scenario's compiled chain as constants, its initial state initialiser).

    ``ehservo/sensing/chain.c`` (a line-by-line port of ``acquire``) after the tables of the compiled
    :class:`~ehservo.sensing.chain.ChainParams` the simulation acquires with (the same seeded noise).
    """
    from ehservo.sensing import chain as chain_mod

    n_samples = round(sc.sim.t_end / sc.controller.Ts)
    cc = sc.controller.compile(sc.design_model_numbers(), n_samples + 1, sc.sensing, *sc.sensing_plant_figures())
    cp = cc.sensor.chain
    chan = np.asarray(cp.chan, float)
    noise = np.asarray(cp.noise, float).reshape(-1, chan.shape[0])

    def table(a: np.ndarray) -> str:
        return "{\n" + ",\n".join("    {" + ", ".join(c_double(v) for v in r) + "}" for r in a) + "\n}"

    consts = [
        f"/* the compiled measurement chain of scenario '{sc.name}' (sensing profile and keys), as the simulation's */",
        f"static const double CHAIN_CHAN[{chan.shape[0]}][{chan.shape[1]}] = {table(chan)};",
        *([f"static const double CHAIN_NOISE[{noise.shape[0]}][{noise.shape[1]}] = {table(noise)};",
           f"#define CHAIN_NOISE_AT(k, c) ((k) < {noise.shape[0]}LL ? CHAIN_NOISE[k][c] : 0.0)"]
          if noise.shape[0] else ["#define CHAIN_NOISE_AT(k, c) ((void)(k), 0.0)  /* no noise */"]),
        f"#define CHAIN_PRESSURE_MODE {c_double(cp.pressure_mode)}", f"#define CHAIN_ALPHA {c_double(cp.alpha)}",
        f"#define CHAIN_P_SPLIT {c_double(cp.P_split)}", f"#define CHAIN_I_PA {c_double(cp.i_pA)}",
        f"#define CHAIN_I_PB {c_double(cp.i_pB)}", ""]
    path = Path(chain_mod.__file__).with_suffix(".c")
    text = "\n".join(consts) + _substitute(path.read_text(encoding="utf-8"), chain_mod)
    state0 = "{" + ", ".join(c_double(v) for v in np.asarray(cc.sensor_state, float)[: chain_mod.N_CHAIN_STATE]) + "}"
    return text.replace("CHAIN_", "ehs_chain_"), state0


def _combination(ks: list[tuple[int, int]], q: int) -> str:
    # as ehservo.sim.kernel._combination: weight 1 bare, others as a float literal, summed left to right
    return " + ".join(f"k{j}[{q}]" if w == 1 else f"{float(w)!r} * k{j}[{q}]" for j, w in ks)


def _update(dst: str, ws: list[tuple[int, int]], d: int, n: int) -> list[str]:
    c = "h" if d == 1 else f"(h / {float(d)!r})"
    lines = []
    for q in range(n):
        if len(ws) > 1 or ws[0][1] != 1:
            lines.append(f"    {dst}[{q}] = y[{q}] + {c} * ({_combination(ws, q)});")
        else:
            lines.append(f"    {dst}[{q}] = y[{q}] + {c} * k{ws[0][0]}[{q}];")
    return lines


def rk_step_source(tab: ButcherTableau, n: int, prefix: str = "ehs_plant_") -> str:
    """``ehs_rk_step``: one step of the tableau, the C of :func:`ehservo.sim.kernel._stage_lines`.

    Stage by stage the same expressions: y_i = y + (h/d)·Σ w_j k_j with the row's common
    denominator d, and the update with the weights' one (as a hand-written RK4 ``y + h/6·(k1 +
    2k2 + 2k3 + k4)``), so the step is the kernel's to the bit.
    """
    import math

    L = [f"/* one step of the {tab.name} tableau (ehservo.sim.kernel's rk_step, generated the same way) */",
         f"static void ehs_rk_step(const double *y, double u, double F, double h, const {prefix}params *p, "
         "double *out)", "{"]
    L.append("    " + " ".join(f"double k{i}[{n}];" for i in range(tab.stages)))
    L.append(f"    {prefix}derivatives(y, u, F, p, k0);")
    for i in range(1, tab.stages):
        nz = [(j, a) for j, a in enumerate(tab.a[i]) if a != 0]
        if not nz:
            L.append(f"    {prefix}derivatives(y, u, F, p, k{i});")
            continue
        d = math.lcm(*(a.denominator for _, a in nz))
        ws = [(j, int(a * d)) for j, a in nz]
        L.append("    {")
        L.append(f"    double y{i}[{n}];")
        L += _update(f"y{i}", ws, d, n)
        L.append(f"    {prefix}derivatives(y{i}, u, F, p, k{i});")
        L.append("    }")
    d, w = tab.weights_over_denominator()
    L += _update("out", [(j, wj) for j, wj in enumerate(w) if wj != 0], d, n)
    L.append("}")
    return "\n".join(L) + "\n"


def _support(name: str) -> str:
    return resources.files("ehservo.export").joinpath(f"support/{name}").read_text(encoding="utf-8")


def _fmi2_support(name: str) -> str:
    return resources.files("ehservo.export").joinpath(f"support/fmi2/{name}").read_text(encoding="utf-8")


def _c_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _range_check(name: str, member: str, info: Any) -> list[str]:
    """The C of ``check_value`` for a float field: finite and in its range, else the message naming the key."""
    conds = [f"isfinite({member})"]
    if info.lo is not None and np.isfinite(info.lo):
        conds.append(f"{member} {'>' if info.lo_open else '>='} {_fmt_lit(info.lo)}")
    if info.hi is not None and np.isfinite(info.hi):
        conds.append(f"{member} {'<' if info.hi_open else '<='} {_fmt_lit(info.hi)}")
    unit = f" {info.unit}" if info.unit and info.unit != "-" else ""
    text = f"{name}: must be {info.range_text()}{unit}, got %.17g"
    return [f"    if (!({' && '.join(conds)})) {{",
            f"        snprintf(msg, n, {_c_str(text)}, {member});",
            "        return 1;", "    }"]


# --------------------------------------------------------------------------- the model
def _plant_block(sc: Scenario) -> tuple[str, str, int, int]:
    """(params typedef, plant C, n_states, n_outputs) of the scenario's plant model."""
    model = sc.plant_model
    vec = sc.plant.vector()
    fields = vec._fields
    text = plant_c(model)
    typedef = ("/* the plant's compiled parameter vector, field by field (SI; a choice as its index) */\n"
               "typedef struct {\n" + "".join(f"    double {f};\n" for f in fields) + "} ehs_plant_params;\n")
    return typedef, text, model.n_states(), len(model.outputs)


def _params_initialiser(vec: Any) -> str:
    return "{" + ", ".join(_fmt_lit(v) for v in vec) + "}"


def generate_sources(sc: Scenario, kind: str) -> NativeFMU:
    """The C sources of the ``kind`` FMU of ``sc`` (:data:`~ehservo.export.fmu_interface.PLANT` or ``CLOSED_LOOP``)."""
    model = sc.plant_model
    tab = sc.sim.tableau
    typedef, plant_c, n, n_out = _plant_block(sc)
    vec = sc.plant.vector()
    if kind == PLANT:
        variables = tuple(v for v in plant_interface(model, sc.plant, h=sc.sim.h, x0=sc.sim.x0) if v.kind == "Real")
        ctrl = None
    else:
        variables, ctrl = nm.closed_loop_variables(sc)
    k = KINDS[kind]
    header, body = nm.model_text(sc, kind, variables, ctrl, chain=chain_c(sc) if ctrl is not None else None,
                                 typedef=typedef, n=n, n_out=n_out,
                                 params=_params_initialiser(vec), checks=_checks(sc, variables))
    core = _support("core.h")
    source = "\n".join([
        "/* generated by ehservo.export.fmu_native: the model inside the FMU (do not edit) */",
        "#include <math.h>", "#include <stdio.h>", "#include <string.h>", '#include "ehs_model.h"', "",
        core, "", plant_c, "", rk_step_source(tab, n), "", body])
    sources = {"ehs_model.h": header, "ehs_model.c": source}
    for name in FMI2_SUPPORT:
        sources[name] = _fmi2_support(name)
    if ctrl is not None:  # the controller library and its header (not its example program, README, scenario)
        for name in (f"{ctrl.prefix}.h", *ctrl.library_sources):
            sources[name] = ctrl.files[name]
    digest = hashlib.sha256("\0".join(f"{n_}\0{t}" for n_, t in sorted(sources.items())).encode()).hexdigest()
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    sources["ehs_model.h"] = header.replace("@GUID@", guid)
    return NativeFMU(kind, k.model_identifier, guid, sources, variables, n)


def _checks(sc: Scenario, variables: tuple[FMUVariable, ...]) -> list[str]:
    """Range checks of every settable parameter, as ``--set`` checks them."""
    out: list[str] = []
    sim = sim_fields()
    for v in variables:
        if v.causality != "parameter":
            continue
        if v.name.startswith("plant."):
            sym = v.name.removeprefix("plant.")
            out += _range_check(v.name, f"m->p.{sym}", sc.plant.field_info(sym))
        elif v.name in ("sim.h", "sim.x0"):
            out += _range_check(v.name, f"m->{v.name.removeprefix('sim.')}", sim[v.name.removeprefix("sim.")])
    return out


# --------------------------------------------------------------------------- build
def find_cc(cc: str | None = None) -> str:
    """The C compiler: the one given, else ``$CC``, else ``cc`` or ``gcc`` on PATH (ConfigError if none)."""
    for cand in (cc, os.environ.get("CC"), "cc", "gcc"):
        if cand and shutil.which(cand):
            return cand
    raise ConfigError("export fmu", "needs a C compiler to build the FMU's binary (cc or gcc on PATH, or $CC); "
                      "or export with --python")


def build_binary(fmu: NativeFMU, cc: str | None = None) -> bytes:
    """Compile the FMU's sources into its Linux x86-64 shared library (the bytes of ``<id>.so``)."""
    if sys.platform != "linux":
        raise ConfigError("export fmu", f"builds a Linux binary and must run on Linux (this is {sys.platform}); "
                          "the FMU's sources/ can be compiled on the target")
    compiler = find_cc(cc)
    with tempfile.TemporaryDirectory(prefix="ehservo-fmu-native-") as tmp:
        d = Path(tmp)
        for name, text in fmu.sources.items():
            (d / name).write_text(text, encoding="utf-8")
        out = d / f"{fmu.model_identifier}.so"
        srcs = sorted(name for name in fmu.sources if name.endswith(".c"))
        cmd = [compiler, *CC_FLAGS, *srcs, "-o", out.name, "-lm"]
        proc = subprocess.run(cmd, cwd=d, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            lines = proc.stderr.strip().splitlines() or ["no message"]
            first = next((ln for ln in lines if "error" in ln), lines[0])
            raise ConfigError("export fmu", f"compiling the FMU failed ({' '.join(cmd)}): {first}")
        return out.read_bytes()
