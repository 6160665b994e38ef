"""Portable C99 for a scenario's controller, assembled from each unit's own C.

:func:`generate` turns the configured controller of a :class:`~ehservo.scenario.Scenario`
— its estimator, its composite of laws, the saturation and the output path — into four C
files, a README and the resolved scenario (``ehservo export c``; user guide: docs/c-export.md):

``<prefix>.h``
    the types (``<prefix>_params``, ``<prefix>_state``, ``<prefix>_inputs``,
    ``<prefix>_outputs``) and the API::

        int  <prefix>_init(<prefix>_state *s, const <prefix>_params *p);   /* 0 = ok */
        void <prefix>_step(<prefix>_state *s, const <prefix>_params *p,
                           const <prefix>_inputs *in, <prefix>_outputs *out);
        const <prefix>_params *<prefix>_params_default(void);

``<prefix>.c``
    the algorithm: the support blocks the units call, the estimator's step, each law's
    step (each unit's C is the ``.c`` beside its Python module: :mod:`ehservo.export.c_units`),
    the sum, the saturation, the output path. No allocation, no mutable static data, only
    ``<math.h>``.
``<prefix>_params.c``
    the numbers: the scenario's *compiled* parameters of every unit, one ``static const``
    initialiser.
``example_main.c``
    a host program that reads one line of inputs per sample and prints the command.

The inputs are the rig's **measured channels** (what :func:`ehservo.sensing.chain.acquire`
models: on a rig the real transducers deliver them) and the reference. Each unit's C is a
line-by-line port of its compiled Python, so the same IEEE operations happen in the same
order: with the same libm the C reproduces the simulation's command bit for bit
(tests/integration/test_export_c.py compares every sample of full paper runs).

This module is the assembler's front: :func:`generate`, :func:`write`, building
(:func:`compile_shared`) and loading (:class:`CController`); what it returns is
:class:`~ehservo.export.c_export.CExport`; the data model is in :mod:`ehservo.export.c_model`,
the unit discovery in :mod:`ehservo.export.c_units`, the text in :mod:`ehservo.export.c_text`
and :mod:`ehservo.export.c_readme`.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.control.sensor import MEAS_SIGNALS
from ehservo.errors import ConfigError
from ehservo.estimators.base import CHANNELS, PASS_THROUGH
from ehservo.export.c_export import CExport
from ehservo.export.c_model import CField, CMember, CompileError, CStruct, check_ident, comment, fuzzy_fields
from ehservo.export.c_precision import PRECISIONS, to_single
from ehservo.export.c_text import Text, build_structs
from ehservo.export.c_units import Unit, template_path, unit_for
from ehservo.sensing.chain import N_CHAIN_STATE

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = [
    "CFLAGS",
    "DEFAULT_PREFIX",
    "INPUTS",
    "PRESSURE_INPUTS",
    "SHARED_FLAGS",
    "CController",
    "CExport",
    "CField",
    "CMember",
    "CStruct",
    "CompileError",
    "Unit",
    "compile_shared",
    "ctypes_types",
    "fuzzy_fields",
    "generate",
    "template_path",
    "write",
]

#: default name prefix of every C identifier the export defines
DEFAULT_PREFIX = "ehservo_ctrl"
#: flags the generated code is tested with (tests/integration/test_export_c.py)
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
#: extra warnings the generated code is also clean under
STRICT_WARNINGS = ("-Wshadow", "-Wconversion", "-Wsign-conversion", "-Wfloat-conversion", "-Wdouble-promotion",
                   "-Wstrict-prototypes", "-Wmissing-prototypes", "-Wcast-qual", "-Wundef")
#: flags for a shared library (ctypes)
SHARED_FLAGS = ("-fPIC", "-shared")
#: longest prefix (C99 guarantees 31 significant characters of external names; the longest suffix is 15)
MAX_PREFIX = 16

#: inputs of every export (struct ``<prefix>_inputs``): name, unit, meaning
INPUTS: tuple[tuple[str, str, str], ...] = (
    ("x", "m", "measured position (the position transducer's reading)"),
    ("v", "m/s", "measured velocity (NaN or 0 if the rig has no velocity transducer)"),
    ("a", "m/s^2", "measured acceleration (NaN or 0 if the rig has none)"),
    ("p_L", "Pa", "measured load pressure P_A - alpha*P_B (NaN or 0 without pressure transducers)"),
    ("x_d", "m", "reference position"),
    ("v_d", "m/s", "reference velocity"),
    ("a_d", "m/s^2", "reference acceleration"),
    ("j_d", "m/s^3", "reference jerk (third derivative)"),
)
#: inputs an export has only when a unit reads them (ehservo.export.c_text.OPTIONAL_CHANNELS), after INPUTS
PRESSURE_INPUTS: tuple[tuple[str, str, str], ...] = (
    ("p_A", "Pa", "measured chamber pressure A (the p_A transducer's reading; sensing.pressure.mode = chambers)"),
    ("p_B", "Pa", "measured chamber pressure B (the p_B transducer's reading; sensing.pressure.mode = chambers)"),
)
TOP_OUTPUTS = (("u", "V", "command to write to the valve's DAC (u_cmd saturated to +-u_max)"),
               ("u_cmd", "V", "sum of the laws' outputs, before the saturation"),
               ("u_applied", "V", "the voltage acting from this sample on (after the DAC step and delay), as the "
                "estimator sees it next sample"))
SENSOR_OUTPUTS = tuple((s.name, s.unit, s.doc) for s in MEAS_SIGNALS)


def export_inputs(sc: Scenario) -> tuple[tuple[str, str, str], ...]:
    """The inputs of ``sc``'s export: :data:`INPUTS`, and the chamber pressures if the estimator or a law reads them."""
    spec = sc.controller
    reads = set(spec.estimator.estimator.needs)
    for s in spec.laws:
        reads |= set(s.law.needs_for(s.config))
    return (*INPUTS, *PRESSURE_INPUTS) if reads & set(PASS_THROUGH) else INPUTS


def _needed_inputs(sc: Scenario, units: Sequence[Unit]) -> dict[str, str]:
    """Which inputs the command depends on, and why."""
    spec = sc.controller
    est = spec.estimator
    measured = sc.sensing.measured
    need: dict[str, list[str]] = {}

    def add(name: str, why: str) -> None:
        if why not in need.setdefault(name, []):
            need[name].append(why)

    for ch in sorted(est.estimator.needs):
        add(ch, f"read by the estimator {est.name!r}")
    laws_need: set[str] = set()
    for s in spec.laws:
        laws_need |= set(s.law.needs_for(s.config))
    for q in sorted(laws_need & set(CHANNELS) - set(PASS_THROUGH)):
        if q in measured and q not in est.estimator.provides(est.config, measured - {q}):
            add(q, "passed through the estimator to the laws")
    uses: set[str] = set()
    for u in units[1:]:
        uses |= u.uses
    for err, ref in (("e1", "x_d"), ("e2", "v_d"), ("e3", "a_d")):
        if err in uses:
            add(ref, f"error {err}")
    for ref in ("x_d", "v_d", "a_d", "j_d"):
        if ref in uses:
            add(ref, "reference")
    for q in sorted(laws_need & set(PASS_THROUGH)):  # unestimated: the laws read the chain's reading
        add(q, "read by the laws as measured")
    return {name: "; ".join(need[name]) for name, _, _ in export_inputs(sc) if name in need}


def _provenance(sc: Scenario, units: Sequence[Unit]) -> str:
    from ehservo import __version__

    laws = " + ".join(u.name for u in units[1:])
    return comment(f"Generated by ehservo {__version__} (ehservo export c) from scenario '{sc.name}' ({sc.source}): "
                   f"estimator {units[0].name}, controller {laws}, Ts = {sc.controller.Ts:g} s.")


def generate(sc: Scenario, prefix: str = DEFAULT_PREFIX, precision: str = "double") -> CExport:
    """The C export of ``sc``'s controller (nothing is written; see :func:`write`).

    ``precision``: ``"double"`` (bit for bit the simulation) or ``"single"`` (float32
    arithmetic throughout, for targets without a double FPU). Raises :class:`ConfigError`
    for a law or estimator without C (naming it and how to add it) or an invalid ``prefix``.
    """
    check_ident(prefix, "prefix", "--prefix")
    if len(prefix) > MAX_PREFIX:
        raise ConfigError("--prefix", f"must be at most {MAX_PREFIX} characters, got {len(prefix)}")
    if prefix.startswith("ehs_"):
        raise ConfigError("--prefix", "must not start with 'ehs_' (the generated code's internal names)")
    if precision not in PRECISIONS:
        raise ConfigError("--precision", f"must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    spec = sc.controller
    n_samples = round(sc.sim.t_end / spec.Ts)
    design = sc.design_model_numbers()
    sc.controller.check_sensing(sc.sensing)
    cc = spec.compile(design, n_samples + 1, sc.sensing, *sc.sensing_plant_figures())
    est = spec.estimator
    units: list[Unit] = [unit_for("estimator", est.estimator, est.name, est.config, cc.sensor.est,
                                  cc.sensor_state[N_CHAIN_STATE:], "controller.estimator.type")]
    for ls, params, st in zip(spec.laws, cc.params, cc.states):
        units.append(unit_for("law", ls.law, ls.law.name, ls.config, params, st, f"controller.{ls.law.name}"))
    members = [u.member for u in units]
    if len(set(members)) != len(members) or {"k", "u_prev", "u_applied", "u_held", "Ts", "u_max", "dac_step",
                                             "dac_range", "delay"} & set(members):
        raise ConfigError("controller.laws", f"unit names give clashing C names: {members}")
    names: set[str] = {n for n, _, _ in (*TOP_OUTPUTS, *SENSOR_OUTPUTS)}
    outputs = [*TOP_OUTPUTS, *SENSOR_OUTPUTS]
    out_names: dict[str, tuple[str, ...]] = {}
    for u in units:
        mine = []
        for s, unit, doc in u.signals:
            name = s if s not in names else f"{u.member}_{s}"
            if name in names:
                raise ConfigError(f"controller.{u.name}", f"signal {s!r} appears twice in the outputs")
            names.add(name)
            mine.append(name)
            outputs.append((name, unit, f"{u.name}: {doc}"))
        out_names[u.member] = tuple(mine)
    chain = cc.sensor.chain
    output_path = (float(chain.dac_step), float(chain.dac_range), float(chain.delay))
    inputs = export_inputs(sc)
    structs = build_structs(units, inputs, tuple(outputs))
    ex = CExport(prefix=prefix, files={}, structs=structs, units=tuple(units), outputs=tuple(outputs),
                 out_names=out_names, needed=_needed_inputs(sc, units), Ts=spec.Ts, u_max=design.u_max,
                 output_path=output_path, scenario_name=sc.name, precision=precision)
    from ehservo.export.c_readme import readme
    from ehservo.sim.result import to_jsonable

    t = Text(ex, _provenance(sc, units))
    files = {f"{prefix}.h": t.header(), f"{prefix}.c": t.source(), f"{prefix}_params.c": t.params_source(),
             "example_main.c": t.example(inputs)}
    if precision == "single":
        files = {k: to_single(v) for k, v in files.items()}
    import json

    files["README.md"] = readme(ex, sc, t, inputs)
    files["scenario.json"] = json.dumps(to_jsonable(sc.resolved_config()), indent=2, sort_keys=True) + "\n"
    return dataclasses.replace(ex, files=files)


def write(export: CExport, out_dir: str | Path, key: str = "--out") -> list[Path]:
    """Write the export's files into ``out_dir`` (all or none: :func:`ehservo.outputs.write_files_atomically`)."""
    from ehservo.outputs import check_output_dir, write_files_atomically

    out = check_output_dir(out_dir, key=key)
    write_files_atomically(out, export.files, key=key)
    return [out / name for name in export.files]


# --------------------------------------------------------------------------- building and loading
def ctypes_types(export: CExport) -> dict[str, type[ctypes.Structure]]:
    """ctypes mirrors of the export's structs, by struct name ("params", "state", "inputs", "outputs", ...)."""
    real = ctypes.c_double if export.precision == "double" else ctypes.c_float
    scalar = {"double": real, "int": ctypes.c_int, "long long": ctypes.c_longlong}
    out: dict[str, type[ctypes.Structure]] = {}
    for st in export.structs:
        fields: list[tuple[str, Any]] = []
        for m in st.members:
            base: Any = scalar[m.ctype] if m.ctype in scalar else out[m.ctype]
            fields.append((m.name, base * m.length if m.length else base))
        out[st.name] = type(f"{export.prefix}_{st.name}", (ctypes.Structure,), {"_fields_": fields})
    return out


def layout_probe_source(export: CExport) -> str:
    """C source of ``size_t <prefix>_layout_probe(int i)``: sizeof and offsetof of every struct member, in order."""
    P = export.prefix
    items: list[str] = []
    for st in export.structs:
        items.append(f"sizeof({P}_{st.name})")
        items += [f"offsetof({P}_{st.name}, {m.name})" for m in st.members]
    body = ",\n        ".join(items)
    return f"""\
#include <stddef.h>

#include "{P}.h"

size_t {P}_layout_probe(int i);

size_t {P}_layout_probe(int i)
{{
    static const size_t table[] = {{
        {body}
    }};
    return (i >= 0 && (size_t)i < sizeof table / sizeof table[0]) ? table[i] : (size_t)-1;
}}
"""


def compile_shared(src_dir: str | Path, export: CExport, lib: str | Path | None = None, *, cc: str | None = None,
                   flags: Sequence[str] = CFLAGS, probe: bool = True) -> Path:
    """Compile the export in ``src_dir`` into a shared library (``cc`` or $CC, default ``cc``).

    With ``probe`` the layout probe is compiled in so :class:`CController` can check its
    ctypes mirrors. Raises :class:`CompileError` with the compiler's output.
    """
    src = Path(src_dir)
    compiler = cc or os.environ.get("CC") or "cc"
    if shutil.which(compiler) is None:
        raise CompileError(f"C compiler {compiler!r} not found (set $CC)")
    target = Path(lib) if lib is not None else src / f"lib{export.prefix}.so"
    with tempfile.TemporaryDirectory(prefix="ehservo-cbuild-") as tmp:
        sources = [str(src / name) for name in export.library_sources]
        if probe:
            pf = Path(tmp) / "layout_probe.c"
            pf.write_text(layout_probe_source(export), encoding="utf-8")
            sources.append(str(pf))
        cmd = [compiler, *flags, *SHARED_FLAGS, "-I", str(src), *sources, "-o", str(target), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise CompileError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")
    return target


class CController:
    """A compiled export loaded with ctypes, usable as the ``controller`` of
    :func:`ehservo.sim.engine.simulate_reference` (``reset()``, ``step(k, outputs, ref) -> u_cmd``).

    ``chain``: the rig's compiled measurement chain (``ChainParams``); with it :meth:`step`
    turns the plant's outputs into measured channels with :func:`ehservo.sensing.chain.acquire`
    (what the rig's transducers do), without it the outputs x, v, a, p_L are the channels.
    ``record=True`` keeps every sample's outputs (:meth:`recorded`).
    """

    def __init__(self, lib: str | Path, export: CExport, *, record: bool = False, chain: Any = None) -> None:
        self.export = export
        self.lib = ctypes.CDLL(str(Path(lib).resolve()))
        self.types = ctypes_types(export)
        P = export.prefix
        T = self.types
        self._init = getattr(self.lib, f"{P}_init")
        self._init.argtypes = [ctypes.POINTER(T["state"]), ctypes.POINTER(T["params"])]
        self._init.restype = ctypes.c_int
        self._step = getattr(self.lib, f"{P}_step")
        self._step.argtypes = [ctypes.POINTER(T["state"]), ctypes.POINTER(T["params"]),
                               ctypes.POINTER(T["inputs"]), ctypes.POINTER(T["outputs"])]
        self._step.restype = None
        default = getattr(self.lib, f"{P}_params_default")
        default.argtypes = []
        default.restype = ctypes.POINTER(T["params"])
        self._check_layout()
        self.params = T["params"]()
        ctypes.pointer(self.params)[0] = default()[0]  # a copy the caller may edit
        self.state = T["state"]()
        self.inputs = T["inputs"]()
        self.out = T["outputs"]()
        self.record = record
        self.chain = chain
        self._chain_state = np.zeros(N_CHAIN_STATE)
        self._rows: list[tuple[float, ...]] = []
        self._names = tuple(n for n, _, _ in export.outputs)
        st = {s.name: s for s in export.structs}["inputs"]
        self._inputs = tuple(m.name for m in st.members)  # INPUTS, then p_A, p_B where the export reads them
        self.reset()

    def _check_layout(self) -> None:
        probe = getattr(self.lib, f"{self.export.prefix}_layout_probe", None)
        if probe is None:
            return
        probe.argtypes = [ctypes.c_int]
        probe.restype = ctypes.c_size_t
        i = 0
        for st in self.export.structs:
            cls = self.types[st.name]
            got = [ctypes.sizeof(cls)] + [getattr(cls, m.name).offset for m in st.members]
            want = [probe(i + j) for j in range(len(got))]
            i += len(got)
            if got != want:
                raise CompileError(f"struct {st.name}: ctypes layout {got} != C layout {want}")

    def reset(self) -> None:
        rc = self._init(ctypes.byref(self.state), ctypes.byref(self.params))
        if rc != 0:
            raise ConfigError("export", f"{self.export.prefix}_init: parameter check {rc} failed")
        self._chain_state[:] = 0.0
        self._rows.clear()

    def step_inputs(self, *values: float) -> Any:
        """One sample from the inputs in the export's order (:data:`INPUTS`, then :data:`PRESSURE_INPUTS`
        where it has them); returns the outputs struct."""
        for name, v in zip(self._inputs, values, strict=True):
            setattr(self.inputs, name, float(v))
        self._step(ctypes.byref(self.state), ctypes.byref(self.params), ctypes.byref(self.inputs),
                   ctypes.byref(self.out))
        if self.record:
            self._rows.append(tuple(getattr(self.out, n) for n in self._names))
        return self.out

    def step(self, k: int, outputs: Sequence[float], ref: Sequence[float]) -> float:
        """The simulate_reference interface: plant outputs (x, v, a, p_L, ...), reference row (x_d..j_d)."""
        if k != self.state.k:
            raise ValueError(f"sample {k} out of order: the C controller is at sample {self.state.k}")
        if self.chain is not None:
            from ehservo.sensing.chain import acquire

            c = acquire(self.chain, self._chain_state, k, tuple(float(o) for o in outputs))
            ch = (c.x, c.v, c.a, c.p_L)
            chambers = (c.p_A, c.p_B)
        else:
            ch = (outputs[0], outputs[1], outputs[2], outputs[3])
            chambers = (float("nan"), float("nan"))  # the plant's outputs carry no transducer readings
        extra = chambers if len(self._inputs) > len(INPUTS) else ()
        out = self.step_inputs(*ch, ref[0], ref[1], ref[2], ref[3], *extra)
        return float(out.u_cmd)

    def recorded(self) -> dict[str, np.ndarray]:
        """The outputs of every sample since the last reset (``record=True``), by name."""
        arr = np.array(self._rows, float).reshape(-1, len(self._names))
        return {n: arr[:, j].copy() for j, n in enumerate(self._names)}
