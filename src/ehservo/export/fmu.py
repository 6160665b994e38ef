"""FMI 2.0 co-simulation FMUs that run ehservo in Python (``ehservo export fmu --python``), and the interface.

The default of ``ehservo export fmu`` is the native FMU of C (:mod:`ehservo.export.fmu_native`,
:mod:`ehservo.export.fmu_native_xml`), which shares this module's interface (:func:`plant_interface`,
:class:`FMUVariable`, :func:`fmi_unit`, :func:`write`). This route is kept for a plant model without C
and a closed loop with tunable parameters (docs/fmu.md, "The pythonfmu route").

:func:`generate` packages, with `pythonfmu <https://github.com/NTNU-IHB/PythonFMU>`_, one
or two FMUs of a :class:`~ehservo.scenario.Scenario` (user guide: docs/fmu.md):

``plant.fmu`` (model identifier ``EhservoPlant``)
    the simulated plant (``plant.*``) with inputs ``u`` [V] (saturated to ±u_max by the
    plant, as in every run) and ``F_ext`` [N]; outputs every plant output (x, v, a, p_L, ...),
    every state and ``u_applied`` [V]; parameters ``sim.h``, ``sim.x0`` and every plant
    parameter (``plant.<symbol>``, start = the scenario's value).
``closed_loop.fmu`` (``EhservoClosedLoop``, with ``closed_loop=True``)
    the plant under the scenario's controller, sampled at Ts with zero-order hold; inputs
    ``F_ext`` [N] and ``x_ref_offset`` [m]; outputs the reference, the plant's outputs and
    states, ``u`` and every controller signal (sensor stage, laws, ``u_cmd``).

What runs inside: an FMU built by pythonfmu is a small C++ library that calls Python. The
``do_step`` of both FMUs is :mod:`ehservo.sim.stepper`, i.e. the generated kernel's compiled
``rk_step`` and ``ctrl_step_array`` — the arithmetic of ``ehservo run``, not a copy of the
equations (tests/integration/test_fmu.py: FMPy on the FMU against ``ehservo run`` on the same
input, |Δx| required <= 1e-9 m, measured 0). So the process that loads the FMU must have a Python with
ehservo installed; the FMU records the scenario (``resources/ehservo_fmu.json``: the resolved
scenario, the ehservo version) and rebuilds the plant or the loop from it at instantiation.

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

import contextlib
import dataclasses
import json
import math
import re
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.etree.ElementTree import Element, SubElement

from ehservo.config.fields import FieldInfo, fields_of
from ehservo.config.time import GRID_RTOL, TIME_TOL
from ehservo.errors import ConfigError
from ehservo.plant.base import ParameterSet, PlantModel, plant_model
from ehservo.sim.engine import SimConfig
from ehservo.sim.stepper import ClosedLoopStepper, PlantStepper, steps_in

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = [
    "CLOSED_LOOP",
    "FMU_FILES",
    "FORMAT",
    "PLANT",
    "RESOURCE",
    "FMUExport",
    "FMUVariable",
    "SlaveCore",
    "closed_loop_interface",
    "fmi_unit",
    "generate",
    "plant_interface",
    "write",
]

#: version of the resource file's layout (bump when it changes shape)
FORMAT = 1
#: the FMU's resource file: kind, ehservo version, resolved scenario
RESOURCE = "ehservo_fmu.json"
PLANT, CLOSED_LOOP = "plant", "closed-loop"


@dataclasses.dataclass(frozen=True)
class _Kind:
    model_identifier: str
    module: str  # the embedded script's module name (unique per kind: one Python process may load both)
    file: str
    what: str


KINDS: dict[str, _Kind] = {
    PLANT: _Kind("EhservoPlant", "ehservo_plant_fmu", "plant.fmu", "plant"),
    CLOSED_LOOP: _Kind("EhservoClosedLoop", "ehservo_closed_loop_fmu", "closed_loop.fmu", "closed loop"),
}
#: the FMU files an export may write (an earlier export's other file is removed)
FMU_FILES = tuple(k.file for k in KINDS.values())

# the embedded script: pythonfmu finds the slave class in the script itself, so each kind has
# its own small subclass; everything it does is SlaveCore's, in the installed ehservo
_SCRIPT = '''\
"""ehservo {what} FMU, generated by `ehservo export fmu` (ehservo {version}); do not edit.

Every call goes to ehservo.export.fmu.SlaveCore in the Python interpreter of the process that
loads this FMU; that Python must have ehservo installed (README.md of the export, docs/fmu.md).
"""

from pythonfmu import Fmi2Slave

from ehservo.export.fmu import SlaveCore


class {cls}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core = SlaveCore(self, {kind!r})

    def to_xml(self, model_options=None):
        return self._core.to_xml(super().to_xml(model_options or {{}}))

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._core.setup_experiment(start_time)

    def exit_initialization_mode(self):
        self._core.start()

    def do_step(self, current_time, step_size):
        return self._core.do_step(current_time, step_size)
'''


# --------------------------------------------------------------------------- interface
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


def _sim_fields() -> dict[str, FieldInfo]:
    return {f.key: f for f in fields_of(SimConfig)}


def _range(info: FieldInfo) -> tuple[float | None, float | None]:
    lo = info.lo if info.lo is not None and math.isfinite(info.lo) else None
    hi = info.hi if info.hi is not None and math.isfinite(info.hi) else None
    return lo, hi


def _parameters(params: ParameterSet, h: float, x0: float) -> list[FMUVariable]:
    sim = _sim_fields()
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


def _plant_outputs(model: type[PlantModel]) -> list[FMUVariable]:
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
        *_plant_outputs(model),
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
        *_plant_outputs(sc.plant_model),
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


# --------------------------------------------------------------------------- inside the FMU
def _read_resource(path: Path, kind: str) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(RESOURCE, f"cannot read the FMU's resource file {path}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("kind") != kind:
        raise ConfigError(RESOURCE, f"{path} is not an ehservo {kind} FMU resource of format {FORMAT}")
    return data


class SlaveCore:
    """The FMU's behaviour, called by the embedded script's ``Fmi2Slave`` subclass.

    Registers the interface (:func:`plant_interface` / :func:`closed_loop_interface`) on
    ``slave``, builds the stepper from the resource file and the parameters at the end of
    initialisation, and steps it. An error (a bad parameter at initialisation; in a step, a
    communication step that is not a multiple of ``sim.h``, a time that is not the FMU's, a
    diverged plant) raises: the FMU returns status fatal and logs the message with its key.
    """

    def __init__(self, slave: Any, kind: str) -> None:
        from ehservo import __version__

        self.slave = slave
        self.kind = kind
        self.config = _read_resource(Path(slave.resources or ".") / RESOURCE, kind)
        table = self.config["scenario"]
        self.method = str(table["sim"]["method"])
        self.scenario: Scenario | None = None
        if kind == PLANT:
            plant = dict(table["plant"])
            self.model = plant_model(str(plant.pop("model")))
            self.base_params = self.model.Params.default().with_overrides(plant)
            self.interface = plant_interface(self.model, self.base_params, h=float(table["sim"]["h"]),
                                             x0=float(table["sim"]["x0"]))
        else:
            from ehservo.scenario import Scenario

            self.scenario = Scenario.from_table(table, source=_scenario_source(self.config))
            self.model = self.scenario.plant_model
            self.base_params = self.scenario.plant
            self.interface = closed_loop_interface(self.scenario)
        self.variables = {v.name: v for v in self.interface}
        self.values: dict[str, Any] = {v.name: v.start for v in self.interface if v.causality != "output"}
        self.started = False
        self.t_start = 0.0
        self._stepper: PlantStepper | ClosedLoopStepper | None = None
        self._out_key: tuple[int, float] | None = None
        self._out: Any = None
        self._register()
        from pythonfmu import DefaultExperiment

        Ts = float(table["controller"]["Ts"])
        slave.description = (f"ehservo {__version__}: {KINDS[kind].what} of scenario '{table['scenario']['name']}' "
                             f"(sim.h = {table['sim']['h']:g} s, controller Ts = {Ts:g} s)")
        slave.author = "ehservo export fmu"
        slave.version = str(self.config["ehservo_version"])
        slave.default_experiment = DefaultExperiment(start_time=0.0, stop_time=float(table["sim"]["t_end"]),
                                                     step_size=Ts)
        if self.config["ehservo_version"] != __version__:
            from pythonfmu.enums import Fmi2Status

            slave.log(f"this FMU was exported by ehservo {self.config['ehservo_version']} and runs with ehservo "
                      f"{__version__}: results may differ from the export's", Fmi2Status.warning)

    # -- variables --------------------------------------------------------------
    def _register(self) -> None:
        from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Real, String

        for v in self.interface:
            cls = String if v.kind == "String" else Real
            if v.causality == "output":
                var = cls(v.name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                          description=v.description, getter=self._getter(v.name), setter=self._refuse(v.name))
            elif v.causality == "input":
                var = cls(v.name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                          description=v.description, getter=self._value(v.name), setter=self._set_input(v.name))
            else:
                var = cls(v.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                          initial=Fmi2Initial.exact, description=v.description, getter=self._value(v.name),
                          setter=self._set_parameter(v.name))
            self.slave.register_variable(var, nested=False)

    def _value(self, name: str) -> Callable[[], Any]:
        return lambda: self.values[name]

    def _set_input(self, name: str) -> Callable[[Any], None]:
        def set_input(value: Any) -> None:
            self.values[name] = float(value)

        return set_input

    def _set_parameter(self, name: str) -> Callable[[Any], None]:
        var = self.variables[name]

        def set_parameter(value: Any) -> None:
            if self.started:
                raise ConfigError(name, "is a fixed parameter: set it before initialisation ends")
            self.values[name] = str(value) if var.kind == "String" else float(value)
            self._stepper = None  # rebuilt with the new value when first needed

        return set_parameter

    def _refuse(self, name: str) -> Callable[[Any], None]:
        def refuse(value: Any) -> None:
            raise ConfigError(name, "is an output of the FMU; it cannot be set")

        return refuse

    def _getter(self, name: str) -> Callable[[], float]:
        return lambda: self.output(name)

    # -- the model ----------------------------------------------------------------
    def _changed(self) -> dict[str, Any]:
        return {name: self.values[name] for name, v in self.variables.items()
                if v.causality == "parameter" and self.values[name] != v.start}

    def stepper(self) -> PlantStepper | ClosedLoopStepper:
        """The stepper for the current parameter values (built on first use)."""
        if self._stepper is not None:
            return self._stepper
        changed = self._changed()
        if self.scenario is None:
            plant = {k.removeprefix("plant."): v for k, v in changed.items() if k.startswith("plant.")}
            params = self.base_params.with_overrides(plant) if plant else self.base_params
            self._stepper = PlantStepper(self.model, params, h=float(self.values["sim.h"]), method=self.method,
                                         x0=float(self.values["sim.x0"]))
        else:
            sc = self.scenario.with_overrides(changed) if changed else self.scenario
            self._stepper = ClosedLoopStepper(sc)
        self._out_key = None
        return self._stepper

    def _plant(self) -> PlantStepper:
        st = self.stepper()
        return st.plant if isinstance(st, ClosedLoopStepper) else st

    def output(self, name: str) -> float:
        """The value of output ``name`` now (plant outputs from the state and the current F_ext)."""
        st = self.stepper()
        plant = self._plant()
        if name in plant.output_names:
            key = (plant.ticks, float(self.values["F_ext"]))
            if key != self._out_key:
                self._out, self._out_key = plant.outputs(key[1]), key
            return float(self._out[plant.output_names.index(name)])
        if name in plant.state_names:
            return float(plant.y[plant.state_names.index(name)])
        if isinstance(st, PlantStepper):  # u_applied
            return plant.saturate(float(self.values["u"]))
        if name == "u":
            return float(st.u)
        if name in ("x_ref", "v_ref", "a_ref"):
            return float(st.ref_row[("x_ref", "v_ref", "a_ref").index(name)])
        return float(st.sig[st.signal_names.index(name)])

    # -- FMI calls ------------------------------------------------------------------
    def setup_experiment(self, start_time: float) -> None:
        self.t_start = float(start_time)

    def start(self) -> None:
        """End of initialisation: build the stepper (validating the parameters) and fix them."""
        self.stepper()
        self.started = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step [current_time, current_time + step_size] with the inputs held.

        A step that cannot be taken raises (:class:`ConfigError`: a step that is not a whole number
        of integration steps, a time that is not the FMU's; :class:`SimulationError`: the plant
        diverged): pythonfmu turns that into status fatal with the message, so the master stops.
        ``fmi2Discard`` (returning False) would invite a master to carry on past a step never taken.
        """
        st = self.stepper()
        self.started = True
        h = self._plant().h
        expected = self.t_start + st.ticks * h
        # a master that accumulates t += dt drifts by its rounding; going back or skipping is >= h
        if not abs(current_time - expected) <= min(0.5 * h, TIME_TOL + GRID_RTOL * abs(expected)):
            raise ConfigError("communication point", f"doStep at t = {current_time:.17g} s, but the FMU is at "
                              f"t = {expected:.17g} s (it cannot go back or skip time)")
        n = steps_in(step_size, h, "communication step", t=current_time)
        if isinstance(st, ClosedLoopStepper):
            st.step(float(self.values["F_ext"]), n, float(self.values["x_ref_offset"]))
        else:
            st.step(float(self.values["u"]), float(self.values["F_ext"]), n)
        return True

    # -- model description ----------------------------------------------------------
    def to_xml(self, root: Element) -> Element:
        """Complete pythonfmu's model description: units, exact starts, ranges, dependencies, initial unknowns."""
        units = sorted({fmi_unit(v.unit) for v in self.interface if v.kind == "Real"})
        children = list(root)
        at = next((i + 1 for i, c in enumerate(children) if c.tag == "CoSimulation"), 0)
        unit_defs = Element("UnitDefinitions")
        for u in units:
            SubElement(unit_defs, "Unit", {"name": u})
        root.insert(at, unit_defs)
        index: dict[str, int] = {}
        variables = root.find("ModelVariables")
        assert variables is not None
        for i, sv in enumerate(variables.findall("ScalarVariable")):
            name = sv.get("name", "")
            index[name] = i + 1
            v = self.variables[name]
            typed = sv[0]
            if v.kind == "Real":
                typed.set("unit", fmi_unit(v.unit))
                if v.start is not None:
                    typed.set("start", repr(float(v.start)))  # the shortest text that reads back exactly
                if v.lo is not None:
                    typed.set("min", repr(float(v.lo)))
                if v.hi is not None:
                    typed.set("max", repr(float(v.hi)))
        structure = root.find("ModelStructure")
        if structure is not None:
            root.remove(structure)
        structure = SubElement(root, "ModelStructure")
        outputs = [v for v in self.interface if v.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for v in outputs:
                deps = " ".join(str(index[d]) for d in v.depends_on)
                SubElement(node, "Unknown", {"index": str(index[v.name]), "dependencies": deps})
            initial = SubElement(structure, "InitialUnknowns")  # outputs are "calculated": FMI 2.0 lists them here
            for v in outputs:
                SubElement(initial, "Unknown", {"index": str(index[v.name])})
        return root


# --------------------------------------------------------------------------- export
@dataclasses.dataclass(frozen=True)
class FMUExport:
    """What :func:`generate` made: file name → content, and the interface of each FMU."""

    scenario_name: str
    files: dict[str, bytes]
    interfaces: dict[str, tuple[FMUVariable, ...]]


def _require_pythonfmu() -> Any:
    try:
        import pythonfmu
    except ImportError:
        raise ConfigError("export fmu", "needs the package pythonfmu: pip install 'ehservo[fmu]' "
                                        "(or pip install pythonfmu)") from None
    return pythonfmu


def _resource(sc: Scenario, kind: str) -> dict[str, Any]:
    from ehservo import __version__
    from ehservo.sim.result import to_jsonable

    try:
        base_dir: str | None = str(Path.cwd())
    except OSError:  # the working directory was deleted: relative paths cannot be resolved anyway
        base_dir = None
    return {"format": FORMAT, "kind": kind, "ehservo_version": __version__, "base_dir": base_dir,
            "scenario": to_jsonable(sc.resolved_config())}


def _scenario_source(resource: Mapping[str, Any]) -> str:
    """The source the FMU rebuilds the scenario with: data files named relative to the working
    directory of the export (a ``--set ...file=u.csv``) are found where the export found them."""
    base = resource.get("base_dir")
    return str(Path(base) / RESOURCE) if isinstance(base, str) and base else "<FMU resources>"


def _check_round_trip(sc: Scenario, resource: dict[str, Any]) -> None:
    """Rebuild what the FMU will rebuild from JSON, and refuse what JSON cannot carry (a non-finite value)."""
    from ehservo.scenario import Scenario

    again = json.loads(json.dumps(resource, allow_nan=False))
    try:
        rebuilt = Scenario.from_table(again["scenario"], source=_scenario_source(again))
        if again["kind"] == PLANT:
            plant = dict(again["scenario"]["plant"])
            params = plant_model(str(plant.pop("model"))).Params.default().with_overrides(plant)
        else:
            params = rebuilt.plant
    except ConfigError as exc:
        raise ConfigError(exc.key, f"{exc.message} (the scenario as the FMU would rebuild it from JSON)") from None
    if params.to_flat() != sc.plant.to_flat():
        raise ConfigError("plant", "the plant parameters do not survive the JSON round trip into the FMU")


@contextlib.contextmanager
def _isolated_import_state(module: str) -> Any:
    # pythonfmu's builder imports the script and leaves its directory on sys.path and the module in
    # sys.modules; both would leak into this process (and a second build would reuse the first module)
    saved = list(sys.path)
    try:
        yield
    finally:
        sys.path[:] = saved
        sys.modules.pop(module, None)


def _build_one(sc: Scenario, kind: str, tmp: Path) -> bytes:
    from pythonfmu import FmuBuilder

    from ehservo import __version__

    k = KINDS[kind]
    src = tmp / kind
    src.mkdir()
    script = src / f"{k.module}.py"
    script.write_text(_SCRIPT.format(what=k.what, version=__version__, cls=k.model_identifier, kind=kind),
                      encoding="utf-8")
    resource = _resource(sc, kind)
    _check_round_trip(sc, resource)
    (src / RESOURCE).write_text(json.dumps(resource, indent=2, sort_keys=True, allow_nan=False) + "\n",
                                encoding="utf-8")
    target = tmp / k.file
    with _isolated_import_state(k.module):
        FmuBuilder.build_FMU(script, dest=target, project_files=[src / RESOURCE])
    return target.read_bytes()


def generate(sc: Scenario, *, closed_loop: bool = False) -> FMUExport:
    """The plant FMU of ``sc`` (and its closed-loop FMU with ``closed_loop``), with a README and scenario.json.

    Everything is validated before anything is built (the step check, a closed loop's
    controller); bad input raises :class:`ConfigError` naming the key.
    """
    _require_pythonfmu()
    PlantStepper.from_scenario(sc)  # the step check and the plant's limits, as `ehservo run` makes them
    interfaces = {PLANT: plant_interface(sc.plant_model, sc.plant, h=sc.sim.h, x0=sc.sim.x0)}
    if closed_loop:
        laws = [s.law.name for s in sc.controller.laws]
        if "open-loop" in laws:
            raise ConfigError("controller.type", f"--closed-loop needs a feedback controller; scenario '{sc.name}' "
                              f"runs {' + '.join(laws)} (a prescribed voltage): export the plant alone and drive "
                              "its input u, or choose a controller (--set controller.type=smc+fuzzy)")
        ClosedLoopStepper(sc)  # compiles the controller as `ehservo run` does (its errors are the run's)
        interfaces[CLOSED_LOOP] = closed_loop_interface(sc)
    files: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory(prefix="ehservo-fmu-") as tmp:
        for kind in interfaces:
            files[KINDS[kind].file] = _build_one(sc, kind, Path(tmp))
    from ehservo.sim.result import to_jsonable

    files["scenario.json"] = (json.dumps(to_jsonable(sc.resolved_config()), indent=2, sort_keys=True) + "\n").encode()
    export = FMUExport(sc.name, files, interfaces)
    files["README.md"] = _readme(sc, export).encode()
    return export


def write(export: FMUExport, out_dir: str | Path, key: str = "--out") -> list[Path]:
    """Write the export's files into ``out_dir`` (all or none); an earlier export's other FMU is removed."""
    from ehservo.outputs import check_output_dir, write_files_atomically

    out = check_output_dir(out_dir, key=key)
    write_files_atomically(out, export.files, key=key, stale_patterns=FMU_FILES)
    return [out / name for name in export.files]


# --------------------------------------------------------------------------- README
def _table(variables: Sequence[FMUVariable], causality: str) -> list[str]:
    rows = ["| name | unit | start | description |", "|---|---|---|---|"]
    for v in variables:
        if v.causality != causality:
            continue
        start = "" if v.start is None else (f"`{v.start}`" if isinstance(v.start, str) else f"{v.start:.6g}")
        unit = fmi_unit(v.unit) if v.kind == "Real" else ""
        rows.append(f"| `{v.name}` | {unit} | {start} | {v.description} |")
    return rows


def _readme(sc: Scenario, export: FMUExport) -> str:
    from ehservo import __version__

    lines = [
        f"# FMUs of scenario '{sc.name}'",
        "",
        f"Generated by ehservo {__version__} (`ehservo export fmu`): FMI 2.0 co-simulation, built with pythonfmu.",
        f"Integration step sim.h = {sc.sim.h:g} s ({sc.sim.method}), controller sample Ts = {sc.controller.Ts:g} s.",
        "",
        "| file | model identifier | what |",
        "|---|---|---|",
    ]
    for kind in export.interfaces:
        k = KINDS[kind]
        lines.append(f"| `{k.file}` | `{k.model_identifier}` | the {k.what} |")
    lines += [
        "| `scenario.json` | | the resolved scenario (also inside each FMU, with the ehservo version) |",
        "",
        "## What the host needs",
        "",
        "The FMU's library calls **Python**: every step runs ehservo's compiled plant step (and controller) in",
        "the Python interpreter of the process that loads the FMU. That Python needs ehservo (and its",
        f"dependencies numpy, scipy, numba) installed, best the same version ({__version__}).",
        "",
        "- From a Python program (FMPy, your script): run it in the environment where ehservo is installed.",
        "- From a program that is not Python (Simulink's FMU Import block, OpenModelica/OMSimulator): on Linux",
        "  the library does not link libpython (the symbols come from the process); start the tool with that",
        "  Python's shared libpython preloaded and the interpreter pointed at the environment:",
        "",
        "  ```sh",
        "  PY=/path/to/venv/bin/python        # the Python where ehservo is installed",
        "  export LD_PRELOAD=$($PY -c 'import sysconfig as s; print(s.get_config_var(\"LIBDIR\") + \"/\" + "
        "s.get_config_var(\"LDLIBRARY\"))')",
        "  export PYTHONEXECUTABLE=$PY          # so the embedded interpreter uses the venv's site-packages",
        "  matlab   # or: OMEdit, OMSimulator, ...",
        "  ```",
        "",
        "  (On Windows the library links python3.dll: that Python's directory must be on PATH.)",
        "",
        "Simulate from Python:",
        "",
        "```python",
        "import fmpy",
        f"res = fmpy.simulate_fmu(\"{KINDS[PLANT].file}\", stop_time={sc.sim.t_end:g}, "
        f"output_interval={sc.controller.Ts:g},",
        "                         input=signals)   # structured array with fields 'time', 'u', 'F_ext'",
        "```",
        "",
        "Rules: a communication step must be a whole number of integration steps sim.h; inputs are held over a",
        "step; parameters are fixed (set them before initialisation ends; they are checked like `--set`).",
    ]
    for kind, variables in export.interfaces.items():
        k = KINDS[kind]
        lines += ["", f"## `{k.file}`", ""]
        for causality, title in (("input", "Inputs"), ("output", "Outputs"), ("parameter", "Parameters")):
            lines += [f"### {title}", "", *_table(variables, causality), ""]
    lines += ["More: docs/fmu.md in the ehservo repository.", ""]
    return "\n".join(lines)
