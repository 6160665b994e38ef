"""Scenarios: a whole experiment as data (TOML), its one strict builder, and its variants.

A scenario file has the tables::

    [scenario]    name, description
    [sim]         numerics (SimConfig): t_end, h, method, log_every, x0
    [plant]       the SIMULATED plant: model = "symmetric" (a registered plant model or
                  "pkg.mod:Class"), file = "my_rig.toml" (a parameter set to start from),
                  and overrides by symbol (k_v = 4e-5)
    [design]      the model the CONTROLLER WAS DESIGNED ON: model, file (default: the
                  plant's model and file), follows_plant = false, and overrides by symbol
    [sensing]     the rig's measurement chain: profile = "ideal" | "rig" | "position-only"
                  (or a file), seed, delay, and per-channel overrides (ehservo.sensing)
    [controller]  type = "smc+fuzzy" or laws = [...], Ts, one table per law, and
                  [controller.estimator] (type = "direct", "kalman", ...)
    [reference]   desired trajectory (trajectory.reference_from_config)
    [disturbance] external force (disturbance.disturbance_from_config)

Every table and key, with unit, range, default and source: docs/scenario-format.md
(generated from the field metadata by tools/scenario_format.py). A closed-loop scenario
loaded from a file needs a ``[reference]`` (:func:`load_scenario`).

One meaning per key, in every command: ``plant.*`` is the real plant, ``design.*`` the
design model. By default the design model is the scenario's *nominal* parameter set
(the plant's file or the model's defaults) with the ``design.*`` overrides, so changing
``plant.m`` studies a plant the controller was not designed for; with
``design.follows_plant = true`` the design is the simulated plant (with ``design.*`` on
top), i.e. the controller is re-designed for every plant.

:meth:`Scenario.with_overrides` is the only way to make a variant (used by ``run --set``,
batches, sweeps, Monte Carlo and replay): it rebuilds exactly the parts an override
touches, from the same strict loader. Unknown tables or keys are errors naming the key
and suggesting the closest valid one. Built-in scenarios are the ``*.toml`` files next
to this module.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from ehservo.config.fields import closest, from_mapping, parse_override, set_dotted, to_mapping, unknown_key_error
from ehservo.control.composite import ControllerSpec
from ehservo.errors import ConfigError, ConfigWarning, EhservoError
from ehservo.inputs.disturbance import disturbance_from_config
from ehservo.inputs.reference import reference_from_config
from ehservo.plant.base import ParameterSet, PlantModel, plant_model
from ehservo.plant.design import DesignModel
from ehservo.sensing.chain import SensingConfig
from ehservo.sim.context import RunContext
from ehservo.sim.engine import SimConfig
from ehservo.sim.result import Result

TABLES = ("scenario", "sim", "plant", "design", "sensing", "controller", "reference", "disturbance")
SCENARIO_KEYS = ("name", "description")
DEFAULT_PLANT_MODEL = "symmetric"
PLANT_META = ("model", "file")
_SYNONYMS = {"controller.type": "laws", "controller.laws": "type"}
DESIGN_META = ("model", "file", "follows_plant")


@functools.lru_cache(maxsize=32)
def _default_params(model: type[PlantModel]) -> ParameterSet:
    return model.Params.default()


@functools.lru_cache(maxsize=32)
def _file_params(model: type[PlantModel], path: str) -> ParameterSet:
    return model.Params.from_toml(path)


@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """A validated experiment: everything :func:`ehservo.sim.engine.simulate` needs.

    Build with :func:`load_scenario`, :meth:`from_table` or :meth:`with_overrides`; the
    ``table`` it was built from is kept so variants rebuild only what they change.
    """

    name: str
    description: str
    source: str
    plant_model: type[PlantModel]
    plant: ParameterSet
    design_model: type[PlantModel]
    design: ParameterSet
    design_follows_plant: bool
    sensing: SensingConfig
    controller: ControllerSpec
    reference: Any
    disturbance: Any
    sim: SimConfig
    table: Mapping[str, Any]

    # -- building -------------------------------------------------------------------
    @classmethod
    def from_table(cls, table: Mapping[str, Any], source: str = "<table>") -> Scenario:
        """Validate a scenario table strictly and build the :class:`Scenario`."""
        return _build(_checked(table), source, None, set(TABLES))

    def with_plant_numbers(self, symbols: Mapping[str, float]) -> Scenario:
        """A variant with only plant numbers changed (``{"k_v": 4e-5}``), the design kept as it is.

        For a scenario whose design does not follow the plant (the caller checks
        ``design_follows_plant``): the plant is checked as :meth:`with_overrides` checks it
        (each value in range, a finite model (5) and limits; :class:`ConfigError` otherwise),
        and the design's model (5), already computed, is shared instead of computed again.
        """
        plant = self.plant.with_overrides(symbols, prefix="plant")
        _check_finite_model(self.plant_model, plant, "plant")
        table = dict(self.table)
        table["plant"] = {**table.get("plant", {}), **symbols}  # what set_dotted does to a copied plant table
        out = dataclasses.replace(self, plant=plant, table=table)
        if "_design_numbers" in self.__dict__:  # the same design parameters: the same model (5)
            out.__dict__["_design_numbers"] = self.__dict__["_design_numbers"]
        return out

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A variant: dotted keys set in the table (``{"plant.k_v": 4e-5, "controller.smc.K": 3000}``).

        Equal to building the modified table from scratch (tested); only the touched
        parts are rebuilt, which is what makes it cheap enough for 10 000-run batches.
        """
        if not isinstance(overrides, Mapping):
            raise ConfigError("overrides", f"must be a mapping of dotted key -> value, got {type(overrides).__name__}")
        if not overrides:
            return self
        # copy-on-write per top-level table: only a table a key goes into is copied (a deep copy of
        # the whole scenario was the largest cost of a Monte Carlo variant); the others are shared
        # with this scenario, which never changes its table
        table = dict(self.table)
        copied: set[str] = set()
        touched: set[str] = set()
        for key, value in overrides.items():
            if not isinstance(key, str) or not key or any(not p for p in key.split(".")) or not key.isprintable():
                shown = key if isinstance(key, str) and key.isprintable() else repr(key)
                raise ConfigError(shown, "a key must look like table.name, e.g. plant.k_v")
            top = key.split(".")[0]
            if top not in TABLES:
                raise unknown_key_error("", top, TABLES)
            if "." not in key:
                if not isinstance(value, Mapping):  # a whole table may be replaced, e.g. {"reference": {...}}
                    raise ConfigError(key, f"is a table; set one of its keys, e.g. {top}.<name>, or give a table")
                table[top] = copy.deepcopy(dict(value))
                copied.add(top)
                touched.add(top)
                continue
            if top not in copied:
                if top in table:
                    table[top] = copy.deepcopy(table[top])
                copied.add(top)
            set_dotted(table, key, value)
            if key in _SYNONYMS and isinstance(table.get("controller"), dict):
                table["controller"].pop(_SYNONYMS[key], None)  # type and laws name the same thing: the later wins
            touched.add(top)
        _drop_keys_of_another_type(table, self.table, overrides)
        return _build(_checked(table), self.source, self, touched)

    def under_sensing(self, profile: str) -> Scenario:
        """This experiment on a rig with sensing ``profile``, the controller's estimator chosen to fit.

        Keeps the scenario's estimator when it provides what the laws need under the profile
        (:meth:`~ehservo.control.composite.ControllerSpec.estimator_for`), else the laws' own
        default or the first fallback observer; the choice is in the result's configuration.
        """
        sensing = SensingConfig.from_config({"profile": profile}, _base_dir(self.source))
        est = self.controller.estimator_for(sensing)
        overrides: dict[str, Any] = {"sensing": {"profile": profile}}
        if est != self.controller.estimator.ref:
            overrides["controller.estimator"] = {"type": est}
        return self.with_overrides(overrides)

    def with_sets(self, sets: Iterable[str]) -> Scenario:
        """A variant from ``key=value`` texts (``--set``)."""
        if isinstance(sets, str | bytes) or not isinstance(sets, Iterable):
            raise ConfigError("--set", f"must be a list of 'key=value' texts, got {sets!r}")
        return self.with_overrides(dict(parse_override(s) for s in sets))

    # -- description ------------------------------------------------------------------
    def resolved_config(self) -> dict[str, Any]:
        """The complete configuration, every default filled in (what ``run.json`` records).

        It is itself a valid scenario table: ``Scenario.from_table(sc.resolved_config())``
        rebuilds this scenario.
        """
        return {
            "scenario": {"name": self.name, "description": self.description},
            "sim": to_mapping(self.sim),
            "plant": {"model": self.plant_model.name or _path(self.plant_model), **self.plant.to_flat()},
            "design": {
                "model": self.design_model.name or _path(self.design_model),
                "follows_plant": self.design_follows_plant,
                **self.design.to_flat(),
            },
            "sensing": self.sensing.to_config(),
            "controller": self.controller.to_config(),
            "reference": self.reference.to_config(),
            "disturbance": self.disturbance.to_config(),
        }

    def design_rule(self) -> str:
        """One line saying what plant.* and design.* mean for this scenario (printed by every command)."""
        if not is_closed_loop(self):
            return ("open loop: the controller's input goes to the simulated plant (plant.*) as it is; "
                    "no design model, no tracking metrics")
        if self.design_follows_plant:
            return "design follows the plant: the controller is designed on the simulated plant (plus design.*)"
        changed = [k for k, v in self.plant.items() if self.design[k] != v] if type(self.plant) is type(
            self.design) else ["model"]
        what = f"; plant differs from design in: {', '.join(changed)}" if changed else ""
        return f"plant.* = simulated plant, design.* = the controller's design model (nominal){what}"

    @functools.cached_property
    def _design_numbers(self) -> DesignModel:
        return self.design_model.design_model(self.design)

    def design_model_numbers(self) -> DesignModel:
        """The reduced model (5) of the design parameters (what every law compiles against)."""
        return self._design_numbers

    def context(self) -> RunContext:
        """What analyses of a run of this scenario need (limits, boundary layer, x0, Ts, closed or open loop)."""
        return RunContext(
            limits=self.plant_model.operating_limits(self.plant),
            boundary_layer=self.controller.boundary_layer(),
            x0=self.sim.x0,
            Ts=self.controller.Ts,
            closed_loop=is_closed_loop(self),
        )

    def sensing_plant_figures(self) -> tuple[tuple[str, ...], float | None, float]:
        """What the measurement chain needs of the simulated plant: output names, P_s [Pa], area ratio."""
        names = tuple(o.name for o in self.plant_model.outputs)
        P_s = float(self.plant["P_s"]) if "P_s" in self.plant.symbols() else None
        alpha = float(self.design["alpha"]) if "alpha" in self.design.symbols() else 1.0
        return names, P_s, alpha

    def run(self) -> Result:
        from ehservo.sim.engine import simulate

        return simulate(self)


#: tables whose ``type`` chooses a class with its own keys: switching the type by an override
#: drops the previous type's keys (``--set reference.type=sine`` on a sequence reference)
TYPED_TABLES = ("reference", "disturbance")


def _drop_keys_of_another_type(table: dict[str, Any], before: Mapping[str, Any], overrides: Mapping[str, Any]) -> None:
    """After ``<table>.type`` changed by an override, keep only the keys the overrides give for the new type.

    The old type's keys (a sequence's ``x0`` and ``moves``) mean nothing to the new one
    (a sine): they used to be reported as unknown keys the user never set. The keys the
    new type needs and were not given are then named by its loader, all in one line.
    """
    for top in TYPED_TABLES:
        key = f"{top}.type"
        old = before.get(top)
        if key not in overrides or not isinstance(old, Mapping) or old.get("type") == overrides[key]:
            continue
        sub = table.get(top)
        if isinstance(sub, dict):
            given = {k.split(".", 1)[1].split(".")[0] for k in overrides if k.startswith(f"{top}.")}
            table[top] = {k: v for k, v in sub.items() if k in given}


def _path(obj: Any) -> str:
    return f"{obj.__module__}:{obj.__qualname__}"


def _checked(table: Any) -> dict[str, Any]:
    if not isinstance(table, Mapping):
        raise ConfigError("scenario", f"must be a table, got {type(table).__name__}")
    for key in table:
        if key not in TABLES:
            raise unknown_key_error("", str(key), TABLES)
        if not isinstance(table[key], Mapping):
            raise ConfigError(str(key), f"must be a table, got {table[key]!r}")
    meta = table.get("scenario", {})
    for key in meta:
        if key not in SCENARIO_KEYS:
            raise unknown_key_error("scenario", str(key), SCENARIO_KEYS)
    return dict(table)


def _base_dir(source: str) -> Path | None:
    """Data files named in a scenario file are relative to that file."""
    return None if source.startswith(("builtin:", "<")) else Path(source).parent


def _params_from(
    section: Mapping[str, Any], meta: tuple[str, ...], prefix: str, base_dir: Path | None,
    default_model: str, default_file: Any,
) -> tuple[type[PlantModel], ParameterSet, Any]:
    model_name = section.get("model", default_model)
    model = plant_model(model_name, f"{prefix}.model")
    pfile = section.get("file", default_file)
    if pfile is not None:
        if not isinstance(pfile, str) or not pfile:
            raise ConfigError(f"{prefix}.file", f"must be a parameter file path, got {pfile!r}")
        path = Path(pfile)
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        base = _file_params(model, str(path))  # type: ignore[arg-type]  # classes are hashable
    else:
        base = _default_params(model)  # type: ignore[arg-type]
    overrides = {k: v for k, v in section.items() if k not in meta}
    return model, base.with_overrides(overrides, prefix=prefix), pfile


def _build(table: dict[str, Any], source: str, prev: Scenario | None, touched: set[str]) -> Scenario:
    base_dir = _base_dir(source)
    meta = table.get("scenario", {})
    if prev is not None and "sim" not in touched:
        sim = prev.sim
    else:
        sim = from_mapping(SimConfig, table.get("sim", {}), "sim")
    if prev is not None and not touched & {"plant", "design"}:
        plant_model_, plant, design_model_, design, follows = (
            prev.plant_model, prev.plant, prev.design_model, prev.design, prev.design_follows_plant)
    else:
        plant_sec = table.get("plant", {})
        plant_model_, plant, plant_file = _params_from(
            plant_sec, PLANT_META, "plant", base_dir, DEFAULT_PLANT_MODEL, None)
        design_sec = table.get("design", {})
        follows = design_sec.get("follows_plant", False)
        if not isinstance(follows, bool):
            raise ConfigError("design.follows_plant", f"must be true or false, got {follows!r}")
        if follows:
            if "model" in design_sec or "file" in design_sec:
                raise ConfigError("design.follows_plant", "design.model/design.file cannot be given when the design "
                                  "follows the plant")
            design_model_ = plant_model_
            overrides = {k: v for k, v in design_sec.items() if k not in DESIGN_META}
            design = plant.with_overrides(overrides, prefix="design")
        else:
            default_model = plant_sec.get("model", DEFAULT_PLANT_MODEL)
            default_file = plant_file if design_sec.get("model", default_model) == default_model else None
            design_model_, design, _ = _params_from(
                design_sec, DESIGN_META, "design", base_dir, default_model, default_file)
    if prev is None or touched & {"plant", "design"}:
        _check_finite_model(plant_model_, plant, "plant")
        if design is not plant:
            _check_finite_model(design_model_, design, "design")
    if prev is None or touched & {"sim", "plant"}:
        lim = plant_model_.operating_limits(plant)
        if not lim.x_min < sim.x0 < lim.x_max:
            raise ConfigError(
                "sim.x0", f"must be inside the stroke ({lim.x_min:g}, {lim.x_max:g}) m of the plant, got {sim.x0:g} m"
            )
    if prev is not None and "controller" not in touched:
        controller = prev.controller
    else:
        controller = ControllerSpec.from_config(table.get("controller", {}), base_dir=base_dir)
    if prev is not None and "sensing" not in touched:
        sensing = prev.sensing
    else:
        sensing = SensingConfig.from_config(table.get("sensing", {}), base_dir)
    if prev is None or touched & {"sensing", "controller"}:
        sensing.check(controller.Ts)
        controller.check_sensing(sensing)
    ref_depends_on_sim = "reference" not in table
    if prev is not None and "reference" not in touched and not ("sim" in touched and ref_depends_on_sim):
        reference = prev.reference
    else:
        reference = reference_from_config(table.get("reference", {"type": "constant", "x0": sim.x0}),
                                          base_dir=base_dir)
    if prev is not None and "disturbance" not in touched:
        disturbance = prev.disturbance
    else:
        disturbance = disturbance_from_config(table.get("disturbance", {"type": "none"}), base_dir=base_dir)
    return Scenario(
        name=str(meta.get("name", Path(source).stem if not source.startswith("<") else "scenario")),
        description=str(meta.get("description", "")),
        source=source,
        plant_model=plant_model_,
        plant=plant,
        design_model=design_model_,
        design=design,
        design_follows_plant=follows,
        sensing=sensing,
        controller=controller,
        reference=reference,
        disturbance=disturbance,
        sim=sim,
        table=table,
    )


def _check_finite_model(model: Any, params: Any, section: str) -> None:
    """Refuse values each inside its range whose combination gives no finite model (5) or limits.

    Every field has its own range, but products of several extreme ones (``plant.A=1e308``
    squared in ω_h, ``design.m=5e-324`` dividing b) overflow or divide by zero: that is bad
    input, said in one line naming the values that differ from the model's defaults (the
    suspects: the error names the key when there is one), never an arithmetic traceback or a
    NaN in the loop.
    """
    what = "the design model (5)"
    bad: list[str] = []
    try:
        dm = model.design_model(params)
        what = "the operating limits"
        lim = model.operating_limits(params)
    except (ArithmeticError, ValueError) as exc:
        bad = [f"no finite {what} ({type(exc).__name__})"]
    else:
        numbers = {**{f.name: getattr(dm, f.name) for f in dataclasses.fields(dm)},
                   **{f"limits.{f.name}": getattr(lim, f.name) for f in dataclasses.fields(lim)}}
        non_finite = [k for k, v in numbers.items() if isinstance(v, float) and not math.isfinite(v)]
        if non_finite:
            bad = [f"a non-finite {', '.join(non_finite)} of the model (5)"]
    if not bad:
        return
    try:
        default = dict(type(params).default().items())
        values = dict(params.items())
        changed = [k for k, v in values.items() if v != default.get(k)]
    except Exception:  # a user's parameter set without usable defaults: blame the section
        changed, values = [], {}
    suspects = ", ".join(f"{section}.{k}={values[k]!r}" for k in changed)
    key = f"{section}.{changed[0]}" if len(changed) == 1 else section
    raise ConfigError(key, f"the model's numbers cannot be computed with {suspects or 'these values'}: they give "
                      f"{bad[0]}; choose values nearer a physical plant (ehservo params lists the defaults)")


def builtin_names() -> list[str]:
    """Names of the built-in scenarios."""
    root = resources.files("ehservo.scenario")
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def builtin_descriptions() -> dict[str, str]:
    return {name: str(_read_builtin(name).get("scenario", {}).get("description", "")) for name in builtin_names()}


def _read_builtin(name: str) -> dict[str, Any]:
    from ehservo.config.files import loads_toml

    text = resources.files("ehservo.scenario").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    return loads_toml(text, f"builtin:{name}", "scenario")


def read_scenario_table(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    """The raw TOML table of a built-in scenario name or a scenario file, and its origin."""
    from ehservo.config.files import load_toml

    if not isinstance(name_or_path, str | os.PathLike):
        raise ConfigError(
            "scenario", f"must be a built-in scenario name or a file path, got {name_or_path!r} "
            f"({type(name_or_path).__name__}); built-in: {', '.join(builtin_names())}"
        )
    text_name = os.fsdecode(os.fspath(name_or_path))
    if text_name in builtin_names():
        return _read_builtin(text_name), f"builtin:{text_name}"
    path = Path(text_name)
    try:
        exists = path.exists()
    except (OSError, ValueError):  # e.g. a NUL character or a name too long: load_toml says which
        exists = True
    if text_name and (path.suffix == ".toml" or exists):
        return load_toml(path, "scenario"), str(path)
    hint = closest(text_name, builtin_names(), cutoff=0.4)
    raise ConfigError(
        "scenario",
        f"unknown scenario {text_name!r} (not a built-in name and no such file)"
        + (f"; did you mean {hint!r}?" if hint else "")
        + " Built-in: " + ", ".join(builtin_names()),
    )


def load_scenario(name_or_path: str | Path, overrides: Iterable[str] = (), *, strict: bool = False) -> Scenario:
    """Load a built-in scenario by name, or a scenario file, with ``key=value`` overrides (``--set``).

    A file (or built-in) run by a closed-loop controller must have a ``[reference]`` table
    (or get one by ``--set reference.type=...``): without one, the loop would hold the
    start position and a run would "complete" with a tracking error of exactly 0, which
    says nothing. :func:`scenario` and :meth:`Scenario.from_table` (tables built in Python)
    keep the default, a constant reference at ``sim.x0``.

    An override of a key of a law that is not in use (``controller.smc.K`` with
    ``controller.type = "pid"``) changes nothing: it is a :class:`~ehservo.errors.ConfigWarning`
    (one line on the command line), a :class:`~ehservo.errors.ConfigError` with ``strict``.
    """
    table, source = read_scenario_table(name_or_path)
    sc = Scenario.from_table(table, source).with_sets(overrides)
    require_reference(sc)
    check_unused_keys(sc, [parse_override(s)[0] for s in overrides], strict=strict)
    return sc


def unused_keys(sc: Scenario, keys: Iterable[str]) -> dict[str, str]:
    """Of the dotted ``keys`` (overrides), those that set a law not in use, each with the reason."""
    out: dict[str, str] = {}
    laws = sc.controller.law_names
    for key in keys:
        parts = key.split(".")
        if len(parts) >= 2 and parts[0] == "controller" and parts[1] in sc.controller.extra:
            out[key] = (
                f"law {parts[1]!r} is not in use (the controller runs {' + '.join(laws)}, controller.type = "
                f"{sc.controller.type!r}): the value is kept but acts on nothing; to use it, set controller.type "
                f"or controller.laws to include {parts[1]!r}"
            )
    return out


def check_unused_keys(sc: Scenario, keys: Iterable[str], *, strict: bool = False) -> None:
    """Warn (:class:`~ehservo.errors.ConfigWarning`) or, with ``strict``, refuse overrides that act on nothing."""
    import warnings

    for key, why in unused_keys(sc, keys).items():
        if strict:
            raise ConfigError(key, why + " (an error under --strict)")
        warnings.warn(ConfigWarning(key, why), stacklevel=3)


def is_closed_loop(sc: Scenario) -> bool:
    """True if a law in use reads the plant's measurements (feedback); False for open-loop runs."""
    return any(s.law.needs_for(s.config) for s in sc.controller.laws)


def require_reference(sc: Scenario) -> None:
    """Refuse a closed-loop scenario whose table has no ``[reference]`` (one line: how to add it)."""
    if "reference" in sc.table or not is_closed_loop(sc):
        return
    from ehservo.inputs.reference import REFERENCES

    where = "the scenario file" if not sc.source.startswith(("builtin:", "<")) else f"scenario {sc.source!r}"
    raise ConfigError(
        "reference",
        f"missing table: {where} has no [reference] and its controller ({sc.controller.type}) is closed-loop, "
        "so there is nothing to track; add a [reference] table with a type and its keys, e.g. "
        '[reference] type = "quintic", x1 = 0.05, duration = 0.5 (types: '
        f"{', '.join(REFERENCES.names())}; docs/scenario-format.md lists their keys), or hold the start "
        "position with --set reference.type=constant",
    )


def load_result(out_dir: str | Path) -> Result:
    """A run saved by :meth:`Result.save` (``ehservo run --out``), with its scenario rebuilt from run.json.

    The signals are bit-exact; ``result.scenario`` is rebuilt from the recorded resolved
    configuration, or None if that cannot be rebuilt here (e.g. a user law that is not
    importable), and the signals still load.
    """
    r = Result.load(out_dir)
    try:
        sc = Scenario.from_table(r.meta.get("config", {}), source=str(Path(out_dir) / "run.json"))
    except EhservoError:
        return r
    return dataclasses.replace(r, scenario=sc)


def scenario(**tables: Mapping[str, Any]) -> Scenario:
    """A scenario from keyword tables, for Python users: ``scenario(controller={"type": "smc"})``."""
    return Scenario.from_table(dict(tables), "<python>")


__all__ = [
    "TABLES",
    "Scenario",
    "builtin_descriptions",
    "builtin_names",
    "check_unused_keys",
    "is_closed_loop",
    "load_result",
    "load_scenario",
    "read_scenario_table",
    "require_reference",
    "scenario",
    "unused_keys",
]
