"""A configured controller: a composite of laws whose outputs add, a sample time and a sensor stage.

Configuration (``[controller]`` of a scenario)::

    [controller]
    type = "smc+fuzzy"              # a built-in composite, or:
    laws = ["smc", "fuzzy-pi"]      # any list of law names or import paths "pkg.mod:Class"
    Ts = 1e-3                       # sample time [s] (zero-order hold)
    [controller.smc]                # each law's own table, named by the law
    K = 3500.0
    [controller.fuzzy-pi]
    N_e1 = 1667.0
    [controller.estimator]          # what turns the rig's measurements into states (ehservo.estimators)
    type = "direct"

Built-in composites (``type``): see :data:`COMPOSITES`. Tables of registered laws that
are not in the composite are validated and kept (so ``--set controller.type=smc`` works on
a scenario that also configures the fuzzy PI) but do not run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from ehservo.config.fields import Signal, closest, fields_of, from_mapping, param, to_mapping, validate
from ehservo.config.registry import Registry
from ehservo.control.base import LAWS, CompileContext, Law, law_class
from ehservo.control.conformance import check_on_first_use
from ehservo.control.sensor import MOVED, EstimatorSpec, SensorParams, check_needs, compile_stage, moved_error
from ehservo.control.sensor import TABLE as ESTIMATOR_TABLE
from ehservo.errors import ConfigError
from ehservo.plant.design import DesignModel
from ehservo.sensing.chain import SensingConfig

#: Composites by name (``controller.type``): their laws, in summation order. A plugin adds one with
#: ``COMPOSITES.register("pd-ff+fuzzy")(("pd-ff", "fuzzy-pi"))``; ``controller.type`` also takes an import path
#: ``"package.module:NAME"`` of such a tuple (the dashboard's menu offers the registered names only).
COMPOSITES: Registry[tuple[str, ...]] = Registry("controller composite")
for _name, _laws in (("smc", ("smc",)), ("smc+fuzzy", ("smc", "fuzzy-pi")), ("fuzzy-pi", ("fuzzy-pi",)),
                     ("pid", ("pid",)), ("open-loop", ("open-loop",))):
    COMPOSITES.register(_name)(_laws)
DEFAULT_TYPE = "smc+fuzzy"
#: estimators tried, in order, when a study puts a law under a profile its own estimator does not fit
FALLBACK_ESTIMATORS = ("eso", "kalman", "differentiator")
LEGACY_SENSOR_TABLE = "sensor"
U_CMD = Signal("u_cmd", "V", "controller output before input saturation")


@dataclasses.dataclass(frozen=True)
class SamplingConfig:
    """Controller sample time (key ``controller.Ts``)."""

    Ts: float = param(
        1e-3, unit="s", lo=1e-7, hi=1.0, source="docs/design-notes.md §1", doc="sample time (zero-order hold)"
    )

    def __post_init__(self) -> None:
        validate(self, "controller")


@dataclasses.dataclass(frozen=True)
class LawSpec:
    """One law of a composite: its class, the name it was given by, and its configuration."""

    law: type[Law]
    ref: str
    config: Any


@dataclasses.dataclass(frozen=True)
class CompiledController:
    """Everything the kernel needs of a controller: per-part parameters and initial states."""

    sensor: SensorParams
    sensor_state: np.ndarray
    params: tuple[Any, ...]
    states: tuple[np.ndarray, ...]


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A configured controller (frozen): its laws, sample time, estimator and unused law tables."""

    laws: tuple[LawSpec, ...]
    sampling: SamplingConfig
    estimator: EstimatorSpec
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_config(
        cls, table: Mapping[str, Any] | None = None, prefix: str = "controller", base_dir: Any = None
    ) -> ControllerSpec:
        """Build from a ``[controller]`` table, strictly (unknown key = error naming it, with a suggestion)."""
        table = {} if table is None else table
        if not isinstance(table, Mapping):
            raise ConfigError(prefix, f"must be a table, got {table!r}")
        if LEGACY_SENSOR_TABLE in table:
            raise moved_error(prefix, table[LEGACY_SENSOR_TABLE])
        refs = _law_refs(table, prefix)
        law_specs = []
        used: set[str] = set()
        for ref in refs:
            law = law_class(ref, f"{prefix}.laws")
            if law.name in used:
                raise ConfigError(f"{prefix}.laws", f"law {law.name!r} appears twice")
            used.add(law.name)
            sub = table.get(law.name, {})
            where = f"{prefix}.{law.name}"
            config: Any = from_mapping(law.Config, _table(sub, where), where, base_dir)
            law_specs.append(LawSpec(law, ref, config))
        sampling_keys = {i.key for i in fields_of(SamplingConfig)}
        sampling = from_mapping(SamplingConfig, {k: v for k, v in table.items() if k in sampling_keys}, prefix)
        est_table = table.get(ESTIMATOR_TABLE, {})
        if isinstance(est_table, Mapping) and "type" not in est_table:
            default = next((s.law.default_estimator for s in law_specs if s.law.default_estimator), None)
            if default is not None:
                est_table = {"type": default, **est_table}
        estimator = EstimatorSpec.from_config(est_table, f"{prefix}.{ESTIMATOR_TABLE}")
        estimator.check(sampling.Ts, f"{prefix}.{ESTIMATOR_TABLE}")
        for spec in law_specs:
            spec.law.check(spec.config, sampling.Ts, f"{prefix}.{spec.law.name}")
        extra: dict[str, Any] = {}
        for key, value in table.items():
            if key in ("type", "laws", ESTIMATOR_TABLE) or key in sampling_keys or key in used:
                continue
            if key in LAWS:  # another registered law's table: validated, kept, not run
                other = law_class(key, f"{prefix}.{key}")
                from_mapping(other.Config, _table(value, f"{prefix}.{key}"), f"{prefix}.{key}", base_dir)
                extra[key] = dict(value)
                continue
            raise _unknown(prefix, key, law_specs, sampling_keys)
        return cls(tuple(law_specs), sampling, estimator, extra)

    def with_laws(self, refs: tuple[str, ...]) -> ControllerSpec:
        """The same configuration with another composite (e.g. SMC alone from SMC+FB)."""
        table = self.to_config()
        table.pop("type", None)
        table["laws"] = list(refs)
        return ControllerSpec.from_config(table)

    # -- description --------------------------------------------------------------
    @property
    def Ts(self) -> float:
        return self.sampling.Ts

    @property
    def law_names(self) -> tuple[str, ...]:
        return tuple(s.law.name for s in self.laws)

    @property
    def type(self) -> str:
        """The built-in composite name of these laws, or their names joined by '+'."""
        refs = tuple(s.ref for s in self.laws)
        for name, laws in COMPOSITES.items():
            if laws == refs:
                return name
        return "+".join(self.law_names)

    def law(self, name: str) -> Any:
        """The configuration of law ``name`` in this composite, or None."""
        for s in self.laws:
            if s.law.name == name:
                return s.config
        return None

    def boundary_layer(self) -> float | None:
        """φ [m/s²] of the first law that keeps the state in a boundary layer on S, or None."""
        for s in self.laws:
            phi = s.law.boundary_layer(s.config)
            if phi is not None:
                return phi
        return None

    def to_config(self) -> dict[str, Any]:
        """The resolved ``[controller]`` table (inverse of :meth:`from_config`)."""
        out: dict[str, Any] = {}
        if self.type in COMPOSITES:
            out["type"] = self.type
        else:
            out["laws"] = [s.ref for s in self.laws]
        out.update(to_mapping(self.sampling))
        out[ESTIMATOR_TABLE] = self.estimator.to_config()
        for s in self.laws:
            out[s.law.name] = to_mapping(s.config)
        for key, value in self.extra.items():
            out[key] = dict(value)
        return out

    def signals(self) -> tuple[Signal, ...]:
        """Logged controller signals in kernel order: sensor stage (estimator), each law's, then u_cmd."""
        out = list(self.estimator.signals())
        for s in self.laws:
            out.extend(s.law.signals)
        out.append(U_CMD)
        return tuple(out)

    def signal_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.signals())

    # -- compiled form ------------------------------------------------------------
    def estimator_for(self, sensing: SensingConfig) -> str:
        """The estimator this controller runs with under ``sensing``: its own if that fits, else one that does.

        For studies that put every law under a sensing profile (``compare``, ``tune``, the
        dashboard): the configured estimator when it provides what the laws need, else the
        first law's ``default_estimator``, else the first of :data:`FALLBACK_ESTIMATORS` that
        does. Raises the configured estimator's ConfigError when none fits.
        """
        try:
            self.check_sensing(sensing)
            return self.estimator.ref
        except ConfigError as first:
            candidates = [s.law.default_estimator for s in self.laws if s.law.default_estimator]
            for name in (*candidates, *FALLBACK_ESTIMATORS):
                spec = dataclasses.replace(self, estimator=EstimatorSpec.from_config({"type": name},
                                                                                   f"controller.{ESTIMATOR_TABLE}"))
                try:
                    spec.check_sensing(sensing)
                    return name
                except ConfigError:
                    continue
            raise first

    def check_sensing(self, sensing: SensingConfig) -> None:
        """Refuse a sensing profile that does not give the laws what they need (one line naming the fix)."""
        check_needs(self.laws, self.estimator, sensing)

    def compile(self, design: DesignModel, n_samples: int, sensing: SensingConfig | None = None,
                output_names: tuple[str, ...] = ("x", "v", "a", "p_L"), P_s: float | None = None,
                alpha: float = 1.0) -> CompiledController:
        """Parameters and initial states of the sensor stage and every law, on ``design``.

        ``sensing`` is the rig's measurement chain (default: ideal); ``output_names``,
        ``P_s`` [Pa] and ``alpha`` describe the simulated plant's outputs to it.
        """
        ctx = CompileContext(design=design, Ts=self.Ts, n_samples=n_samples)
        for s in self.laws:  # a user's law is checked before its first run: a bad write is silent in compiled code
            check_on_first_use(s.law, s.config, design, self.Ts)
        sensing = SensingConfig() if sensing is None else sensing
        sp, ss = compile_stage(self.estimator, sensing, design, self.Ts, n_samples, output_names, P_s, alpha)
        return CompiledController(
            sensor=sp,
            sensor_state=ss,
            params=tuple(s.law.compile(s.config, ctx) for s in self.laws),
            states=tuple(np.asarray(s.law.initial_state(s.config), float).copy() for s in self.laws),
        )


def _table(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(where, f"must be a table, got {value!r}")
    return value


def _law_refs(table: Mapping[str, Any], prefix: str) -> tuple[str, ...]:
    has_type, has_laws = "type" in table, "laws" in table
    if has_laws:
        laws = table["laws"]
        if not isinstance(laws, list) or not _law_names(laws):
            raise ConfigError(f"{prefix}.laws", f"must be a non-empty list of law names, got {laws!r}")
        if has_type:
            ctype = table["type"]
            if not isinstance(ctype, str) or composite_laws(ctype, f"{prefix}.type") != tuple(laws):
                raise ConfigError(
                    f"{prefix}.type", f"{ctype!r} contradicts {prefix}.laws = {laws!r}; give one of the two"
                )
        return tuple(laws)
    ctype = table.get("type", DEFAULT_TYPE)
    if isinstance(ctype, str) and ":" in ctype:
        return composite_laws(ctype, f"{prefix}.type")
    if not isinstance(ctype, str) or ctype not in COMPOSITES:
        hint = closest(str(ctype), COMPOSITES)
        raise ConfigError(
            f"{prefix}.type",
            f"unknown controller {ctype!r}; must be one of " + ", ".join(repr(c) for c in COMPOSITES)
            + (f" (did you mean {hint!r}?)" if hint else "")
            + f", or give {prefix}.laws = [...]",
        )
    return COMPOSITES[ctype]


def _law_names(laws: Any) -> bool:
    """Whether ``laws`` is a non-empty list or tuple of non-empty strings (what a composite holds)."""
    return isinstance(laws, tuple | list) and bool(laws) and all(isinstance(x, str) and x for x in laws)


def composite_laws(ctype: str, key: str) -> tuple[str, ...]:
    """The laws of the composite ``ctype``: a registered name or an import path of a tuple of law names."""
    laws = COMPOSITES.get(ctype, key)
    if not _law_names(laws):
        raise ConfigError(key, f"{ctype!r} must name a non-empty tuple of law names (as COMPOSITES holds), "
                          f"got {type(laws).__name__}")
    return tuple(laws)


def _unknown(prefix: str, key: Any, law_specs: list[LawSpec], sampling_keys: set[str]) -> ConfigError:
    """An unknown ``controller`` key: point a law's key to its table (``controller.K`` -> ``controller.smc.K``)."""
    key = str(key)
    if key in MOVED:  # a 0.2 sensor key at the top level
        return ConfigError(f"{prefix}.{key}", f"unknown key; did you mean '{MOVED[key].split()[0]}'?")
    laws = [s.law for s in law_specs] + [law_class(n, prefix) for n in LAWS.names()]
    candidates = [f"{prefix}.{law.name}.{i.key}" for law in dict.fromkeys(laws) for i in fields_of(law.Config)]
    candidates += [f"{prefix}.{ESTIMATOR_TABLE}.{i.key}" for i in fields_of(EstimatorSpec.from_config(
        {}, f"{prefix}.{ESTIMATOR_TABLE}").config)]
    owner = [c for c in candidates if c.rsplit(".", 1)[1] == key]
    if owner:
        return ConfigError(f"{prefix}.{key}", f"unknown key; each law has its own table: did you mean '{owner[0]}'?")
    valid = ["type", "laws", *sampling_keys, ESTIMATOR_TABLE, *LAWS.names()]
    hint = closest(key, valid)
    return ConfigError(
        f"{prefix}.{key}",
        "unknown key" + (f"; did you mean '{prefix}.{hint}'?" if hint else ".")
        + " Valid keys: " + ", ".join(sorted(valid)),
    )
