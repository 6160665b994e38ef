"""What an ehservo FMU shows, whichever route builds it: its kinds, its variables, its files.

Both routes of ``ehservo export fmu``, the native FMU of C (:mod:`ehservo.export.fmu_native`,
the default) and the pythonfmu FMU (:mod:`ehservo.export.fmu`, ``--python``), declare the
interface made here (:func:`plant_interface`, :func:`closed_loop_interface`), return an
:class:`FMUExport` and are written by :func:`write`.

Interface conventions:

- time: integer ticks of the integration step ``sim.h``; a communication step must be a
  whole number of integration steps (otherwise the step fails, status fatal, with the rule);
  scenario time 0 is the FMU's start time;
- inputs are held over each communication step (``canInterpolateInputs = false``);
- plant outputs are functions of the state and the current inputs (``a`` and the other
  non-state outputs depend on ``F_ext`` directly, ``u_applied`` on ``u``); states have no
  direct feedthrough; the ModelStructure declares exactly this;
- closed loop: the controller samples at the start of the step that begins at t_k = k·Ts
  (with that step's F_ext); the controller outputs at a communication point are those of
  the last sample taken before it (zero before the first step);
- units in the Modelica syntax FMI tools use (``m/s2``, ``N.s/m``, ``1`` for dimensionless),
  all declared in ``UnitDefinitions``;
- parameters are ``fixed``: set them before initialisation ends; the FMU validates them
  like ``--set`` (a bad value fails the end of initialisation with the key and its range).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING

from ehservo.config.fields import FieldInfo, fields_of
from ehservo.errors import ConfigError
from ehservo.plant.base import ParameterSet, PlantModel
from ehservo.sim.engine import SimConfig

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = [
    "CLOSED_LOOP",
    "FMU_FILES",
    "KINDS",
    "PLANT",
    "FMUExport",
    "FMUKind",
    "FMUVariable",
    "closed_loop_interface",
    "fmi_unit",
    "plant_interface",
    "plant_outputs",
    "sim_fields",
    "write",
]

PLANT, CLOSED_LOOP = "plant", "closed-loop"


@dataclasses.dataclass(frozen=True)
class FMUKind:
    """One kind of FMU: its model identifier, its pythonfmu script's module, its file, what it is."""

    model_identifier: str
    module: str  # the pythonfmu script's module name (unique per kind: one Python process may load both)
    file: str
    what: str


KINDS: dict[str, FMUKind] = {
    PLANT: FMUKind("EhservoPlant", "ehservo_plant_fmu", "plant.fmu", "plant"),
    CLOSED_LOOP: FMUKind("EhservoClosedLoop", "ehservo_closed_loop_fmu", "closed_loop.fmu", "closed loop"),
}
#: the FMU files an export may write (an earlier export's other file is removed)
FMU_FILES = tuple(k.file for k in KINDS.values())


@dataclasses.dataclass(frozen=True)
class FMUVariable:
    """One variable of an FMU's interface.

    ``causality`` is ``"input"``, ``"output"`` or ``"parameter"``; ``kind`` ``"Real"`` or
    ``"String"`` (a choice parameter); ``unit`` is ehservo's unit text (the model
    description gets :func:`fmi_unit` of it); ``start`` the start value of inputs and
    parameters; ``lo``/``hi`` the allowed range (``min``/``max``); ``depends_on`` the
    inputs an output depends on directly (its ModelStructure dependencies).
    """

    name: str
    causality: str
    unit: str
    description: str
    kind: str = "Real"
    start: float | str | None = None
    lo: float | None = None
    hi: float | None = None
    depends_on: tuple[str, ...] = ()


_UNIT_TOKEN = re.compile(r"([A-Za-z]+)\^(-?\d+)")


def fmi_unit(unit: str) -> str:
    """ehservo's unit text in the Modelica syntax FMI tools read.

    ``m/s^2`` → ``m/s2``, ``N*s/m`` → ``N.s/m``, ``-`` (dimensionless) → ``1``.
    """
    if unit in ("", "-"):
        return "1"
    return _UNIT_TOKEN.sub(r"\1\2", unit).replace("*", ".").replace("·", ".")


def sim_fields() -> dict[str, FieldInfo]:
    return {f.key: f for f in fields_of(SimConfig)}


def _range(info: FieldInfo) -> tuple[float | None, float | None]:
    lo = info.lo if info.lo is not None and math.isfinite(info.lo) else None
    hi = info.hi if info.hi is not None and math.isfinite(info.hi) else None
    return lo, hi


def _parameters(params: ParameterSet, h: float, x0: float) -> list[FMUVariable]:
    sim = sim_fields()
    out = []
    for key, value in (("h", h), ("x0", x0)):
        info = sim[key]
        lo, hi = _range(info)
        out.append(FMUVariable(f"sim.{key}", "parameter", info.unit, f"{info.doc}; the scenario key sim.{key}",
                               start=float(value), lo=lo, hi=hi))
    for sym in params.symbols():
        info = params.field_info(sym)
        value = params[sym]
        doc = f"{info.doc} [{info.source}]" if info.source else info.doc
        if info.kind is float:
            lo, hi = _range(info)
            out.append(FMUVariable(f"plant.{sym}", "parameter", info.unit, doc, start=float(value), lo=lo, hi=hi))
        elif info.kind is str:
            out.append(FMUVariable(f"plant.{sym}", "parameter", "", f"{doc}; {info.range_text()}", kind="String",
                                   start=str(value)))
        # other kinds (none in the built-in models) stay as the scenario sets them
    return out


def plant_outputs(model: type[PlantModel]) -> list[FMUVariable]:
    states = model.state_names()
    out = [FMUVariable(s.name, "output", s.unit, s.doc or s.name,
                       depends_on=() if s.name in states else ("F_ext",)) for s in model.outputs]
    names = {s.name for s in model.outputs}
    out += [FMUVariable(s.name, "output", s.unit, f"state: {s.doc or s.name}") for s in model.states
            if s.name not in names]
    return out


def plant_interface(model: type[PlantModel], params: ParameterSet, *, h: float, x0: float) -> tuple[FMUVariable, ...]:
    """The variables of the plant FMU of ``model`` with ``params`` (inputs, outputs, parameters)."""
    u_max = model.operating_limits(params).u_max
    variables = [
        FMUVariable("u", "input", "V", f"valve voltage; saturated to ±u_max = ±{u_max:g} V before it reaches the valve",
                    start=0.0),
        FMUVariable("F_ext", "input", "N", "external force on the piston, held over each communication step",
                    start=0.0),
        *plant_outputs(model),
        FMUVariable("u_applied", "output", "V", "the voltage the valve receives: u saturated to ±u_max",
                    depends_on=("u",)),
        *_parameters(params, h, x0),
    ]
    return _checked_names(variables)


def closed_loop_interface(sc: Scenario) -> tuple[FMUVariable, ...]:
    """The variables of the closed-loop FMU of ``sc``."""
    ref_doc = "reference {} at the last controller sample (the scenario's, plus x_ref_offset)"
    variables = [
        FMUVariable("F_ext", "input", "N", "external force on the piston, held over each communication step",
                    start=0.0),
        FMUVariable("x_ref_offset", "input", "m",
                    "added to the scenario's reference position at every controller sample", start=0.0),
        FMUVariable("x_ref", "output", "m", ref_doc.format("position")),
        FMUVariable("v_ref", "output", "m/s", ref_doc.format("velocity")),
        FMUVariable("a_ref", "output", "m/s^2", ref_doc.format("acceleration")),
        *plant_outputs(sc.plant_model),
        FMUVariable("u", "output", "V", "valve voltage applied since the last controller sample (u_cmd saturated)"),
        *(FMUVariable(s.name, "output", s.unit, f"controller signal: {s.doc or s.name}")
          for s in sc.controller.signals()),
        *_parameters(sc.plant, sc.sim.h, sc.sim.x0),
    ]
    return _checked_names(variables)


def _checked_names(variables: list[FMUVariable]) -> tuple[FMUVariable, ...]:
    seen: set[str] = set()
    for v in variables:
        if v.name in seen:
            raise ConfigError("controller.laws", f"two FMU variables would be named {v.name!r} (a plant output, a "
                              "state or a controller signal); rename the law's signal")
        seen.add(v.name)
    return tuple(variables)



@dataclasses.dataclass(frozen=True)
class FMUExport:
    """What :func:`generate` made: file name → content, and the interface of each FMU."""

    scenario_name: str
    files: dict[str, bytes]
    interfaces: dict[str, tuple[FMUVariable, ...]]



def write(export: FMUExport, out_dir: str | Path, key: str = "--out") -> list[Path]:
    """Write the export's files into ``out_dir`` (all or none); an earlier export's other FMU is removed."""
    from ehservo.outputs import check_output_dir, write_files_atomically

    out = check_output_dir(out_dir, key=key)
    write_files_atomically(out, export.files, key=key, stale_patterns=FMU_FILES)
    return [out / name for name in export.files]
