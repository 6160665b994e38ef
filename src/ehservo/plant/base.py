"""What a plant model is: parameter groups, states, equations, outputs, modes and limits.

A plant model is one class (see :class:`PlantModel`), registered by name in
:data:`PLANTS` and selected by a scenario's ``[plant] model = "..."``. It owns

- its **parameter groups** (frozen :func:`~ehservo.config.param` dataclasses) combined in a
  :class:`ParameterSet` subclass; the compiled parameter vector (a NamedTuple the
  equations read by symbol, ``p.k_v``) is *generated* from the groups by
  :func:`make_vector`, never kept in sync by hand;
- its **states** (name, unit, typical scale) and named **outputs**; the first four outputs
  are always the measurements every controller may use, :data:`MEASURED`;
- its compiled equations ``derivatives(y, u, F_ext, p) -> dy`` and
  ``output(y, F_ext, p) -> outputs`` on state *tuples* (tuples stay in registers inside the
  compiled loop);
- the **modes** the step check uses, its **divergence limits** and its hard
  :class:`~ehservo.analysis.context.OperatingLimits`, and the reduced **design model** (5)
  a controller is designed on.

The engine and the kernel generator only read these declarations: they never name a state.
"""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Iterator, Mapping
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ehservo.config.fields import FieldInfo, check_value, fields_of, unknown_key_error
from ehservo.config.registry import Registry
from ehservo.errors import ConfigError

if TYPE_CHECKING:
    from ehservo.analysis.context import OperatingLimits
    from ehservo.plant.design import DesignModel

PLANTS: Registry[type[PlantModel]] = Registry(
    "plant model", builtin_modules=("ehservo.plant.symmetric", "ehservo.plant.single_rod")
)

#: Outputs every plant model lists first, in this order: position [m], velocity [m/s],
#: acceleration [m/s²], load pressure [Pa]. The sensor stage reads them by position.
MEASURED = ("x", "v", "a", "p_L")

#: A plant model's generated parameter NamedTuple (floats; choice fields as their index).
PlantVector = Any


@dataclasses.dataclass(frozen=True)
class Signal:
    """A named quantity with its SI unit (states, outputs, logged controller signals)."""

    name: str
    unit: str
    doc: str = ""


@dataclasses.dataclass(frozen=True)
class StateInfo:
    """One state of a plant model.

    Attributes
    ----------
    name, unit, doc:
        As logged.
    scale:
        Typical magnitude, in ``unit``: absolute tolerances and error norms are per state
        because states span ten orders of magnitude (x ~ 1e-3 m, p_L ~ 1e7 Pa, z ~ 1e-4 m).
    """

    name: str
    unit: str
    scale: float
    doc: str = ""


def make_vector(name: str, groups: Mapping[str, type], module: str) -> type:
    """Generate the compiled parameter NamedTuple of ``groups`` (fields in group order).

    The class is given ``module`` as its ``__module__`` and must be bound to ``name`` in
    that module, so pickling and numba's disk cache find it by reference.
    """
    names: list[str] = []
    for group, cls in groups.items():
        for info in fields_of(cls):
            if info.key in names:
                raise ValueError(f"parameter {info.key!r} of group {group!r} is defined twice")
            names.append(info.key)
    vec = collections.namedtuple(name, names)  # type: ignore[misc]
    vec.__module__ = module
    vec.__doc__ = f"Compiled parameters ({', '.join(groups)}), generated from the parameter groups."
    return vec


class ParameterSet:
    """Frozen, validated parameter groups of one plant model, addressed by flat symbol.

    Subclasses set :attr:`GROUPS` (group name → parameter dataclass), :attr:`Vector`
    (from :func:`make_vector`) and optionally :attr:`DEFAULT_FILE` (a TOML file in
    ``ehservo/data``). Symbols are unique across groups, so ``params["k_v"]`` and the
    override ``plant.k_v = 4e-5`` need no group.
    """

    GROUPS: ClassVar[dict[str, type]] = {}
    Vector: ClassVar[type]
    DEFAULT_FILE: ClassVar[str | None] = None
    __slots__ = ("_groups", "_vector")

    def __init__(self, groups: Mapping[str, Any] | None = None) -> None:
        given = dict(groups or {})
        for g in given:
            if g not in self.GROUPS:
                raise unknown_key_error("", g, self.GROUPS)
        built = {g: given.get(g) or cls() for g, cls in self.GROUPS.items()}
        object.__setattr__(self, "_groups", built)
        object.__setattr__(self, "_vector", None)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is frozen; use with_overrides()")

    def __getattr__(self, name: str) -> Any:
        groups = object.__getattribute__(self, "_groups")
        if name in groups:
            return groups[name]
        raise AttributeError(name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ParameterSet) and type(other) is type(self) and self.to_flat() == other.to_flat()

    def __hash__(self) -> int:
        return hash((type(self).__name__, tuple(self.to_flat().items())))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.to_flat()!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (dict(self._groups),))

    # -- construction -------------------------------------------------------------
    @classmethod
    def default(cls) -> ParameterSet:
        """The model's default set (its data file if it has one, else the field defaults)."""
        if cls.DEFAULT_FILE is None:
            return cls()
        text = resources.files("ehservo").joinpath(f"data/{cls.DEFAULT_FILE}").read_text(encoding="utf-8")
        return cls.from_toml_text(text, origin=cls.DEFAULT_FILE)

    @classmethod
    def from_toml(cls, path: str | Path, key: str = "plant.file") -> ParameterSet:
        """Load a parameter file with one table per group (unknown tables/keys are errors)."""
        from ehservo.config.files import read_text

        return cls.from_toml_text(read_text(path, key, what="parameter file"), origin=str(path))

    @classmethod
    def from_toml_text(cls, text: str, origin: str = "<string>") -> ParameterSet:
        from ehservo.config.files import loads_toml

        data = loads_toml(text, origin, "plant.file")
        data.pop("meta", None)
        flat: dict[str, Any] = {}
        for group, table in data.items():
            if group not in cls.GROUPS:
                raise unknown_key_error(f"{origin}:", group, (*cls.GROUPS, "meta"))
            if not isinstance(table, Mapping):
                raise ConfigError(f"{origin}: {group}", "must be a table")
            group_keys = {i.key for i in fields_of(cls.GROUPS[group])}
            for key, value in table.items():
                if key not in group_keys:
                    raise unknown_key_error(f"{origin}: [{group}]", key, group_keys)
                flat[key] = value
        return cls().with_overrides(flat, prefix="plant")

    def with_overrides(self, overrides: Mapping[str, Any], prefix: str = "plant") -> ParameterSet:
        """A copy with parameters replaced by flat symbol, e.g. ``{"k_v": 4e-5}``.

        Errors name ``prefix.symbol`` (``plant.k_v`` or ``design.k_v``) and suggest the
        closest valid symbol.
        """
        index = self._index()
        per_group: dict[str, dict[str, Any]] = {}
        for key, value in overrides.items():
            if key not in index:
                raise unknown_key_error(prefix, str(key), index)
            group, info = index[key]
            per_group.setdefault(group, {})[info.name] = check_value(info, value, f"{prefix}.{key}")
        try:
            changes = {g: dataclasses.replace(self._groups[g], **kv) for g, kv in per_group.items()}
        except ConfigError as err:  # cross-field checks of a group raise under "plant."
            if err.key.startswith("plant.") and prefix != "plant":
                raise ConfigError(prefix + err.key[len("plant") :], err.message) from None
            raise
        return type(self)({**self._groups, **changes})

    # -- access -------------------------------------------------------------------
    @classmethod
    def _index(cls) -> dict[str, tuple[str, FieldInfo]]:
        cached = cls.__dict__.get("_INDEX")
        if cached is None:
            cached = {info.key: (g, info) for g, gc in cls.GROUPS.items() for info in fields_of(gc)}
            type.__setattr__(cls, "_INDEX", cached)
        return cached

    def __getitem__(self, symbol: str) -> Any:
        index = self._index()
        if symbol not in index:
            raise unknown_key_error("plant", symbol, index)
        group, info = index[symbol]
        return getattr(self._groups[group], info.name)

    @classmethod
    def symbols(cls) -> list[str]:
        """All flat parameter symbols, in group order."""
        return list(cls._index())

    @classmethod
    def field_info(cls, symbol: str, prefix: str = "plant") -> FieldInfo:
        index = cls._index()
        if symbol not in index:
            raise unknown_key_error(prefix, symbol, index)
        return index[symbol][1]

    def items(self) -> Iterator[tuple[str, Any]]:
        for s in self.symbols():
            yield s, self[s]

    def to_mapping(self) -> dict[str, dict[str, Any]]:
        """Grouped tables, as in a parameter file."""
        return {g: {i.key: getattr(obj, i.name) for i in fields_of(obj)} for g, obj in self._groups.items()}

    def to_flat(self) -> dict[str, Any]:
        return dict(self.items())

    def vector(self) -> Any:
        """The compiled parameter NamedTuple (choice fields as the index of their value); built once."""
        cached = object.__getattribute__(self, "_vector")
        if cached is not None:
            return cached
        values: list[float] = []
        for s, v in self.items():
            info = self.field_info(s)
            values.append(float(info.choices.index(v)) if info.choices else float(v))
        vec = self.Vector(*values)
        object.__setattr__(self, "_vector", vec)
        return vec

    def describe(self, prefix: str = "plant") -> list[dict[str, str]]:
        """One row per parameter: symbol, value, unit, range, source, description."""
        rows = []
        for s in self.symbols():
            info = self.field_info(s)
            value = self[s]
            rows.append(
                {
                    "symbol": f"{prefix}.{s}",
                    "value": value if isinstance(value, str) else f"{value:.6g}",
                    "unit": info.unit,
                    "range": info.range_text(),
                    "source": info.source,
                    "doc": info.doc,
                }
            )
        return rows


class PlantModel:
    """A plant model: declarations plus compiled equations (all class-level; never instantiated).

    Subclass, set the class attributes, define the compiled functions as module-level
    ``@jit`` functions and assign them to ``derivatives`` and ``output``, and register
    with ``@PLANTS.register("name")``. See ``docs/architecture.md`` ("add a plant model").
    """

    name: ClassVar[str] = ""
    Params: ClassVar[type[ParameterSet]]
    states: ClassVar[tuple[StateInfo, ...]] = ()
    outputs: ClassVar[tuple[Signal, ...]] = ()
    #: compiled ``derivatives(y: tuple, u: float, F_ext: float, p) -> tuple`` (dy/dt)
    derivatives: ClassVar[Any]
    #: compiled ``output(y: tuple, F_ext: float, p) -> tuple`` in the order of :attr:`outputs`
    output: ClassVar[Any]
    #: optional compiled ``project(y: tuple, p) -> tuple`` applied after every integration step, for
    #: states with hard bounds an ODE cannot express (e.g. a velocity at its rate limit); None = none
    project: ClassVar[Any] = None

    @classmethod
    def n_states(cls) -> int:
        return len(cls.states)

    @classmethod
    def state_names(cls) -> tuple[str, ...]:
        return tuple(s.name for s in cls.states)

    @classmethod
    def state_scales(cls) -> np.ndarray:
        return np.array([s.scale for s in cls.states])

    @classmethod
    def initial_state(cls, params: ParameterSet, x0: float) -> np.ndarray:
        """At rest at position ``x0`` [m]: every state 0 except the position (state ``x``)."""
        y = np.zeros(cls.n_states())
        y[cls.state_names().index("x")] = x0
        return y

    @classmethod
    def modes(cls, p: PlantVector) -> dict[str, np.ndarray]:
        """Estimated eigenvalues [1/s] of the fastest dynamics, by name (for the step check)."""
        raise NotImplementedError

    @classmethod
    def divergence_limits(cls, p: PlantVector) -> np.ndarray:
        """Per-state bounds beyond which the run has blown up (far outside any physical motion)."""
        raise NotImplementedError

    @classmethod
    def operating_limits(cls, params: ParameterSet) -> OperatingLimits:
        """The hard limits a diagnosis checks against (stops, saturation, spool)."""
        raise NotImplementedError

    @classmethod
    def design_model(cls, params: ParameterSet, uncertainty: float = 0.5) -> DesignModel:
        """The reduced model (5) of this plant with ``params``, which controllers are designed on."""
        raise NotImplementedError

    @classmethod
    def source_files(cls) -> tuple[str, ...]:
        """Files the compiled code of this plant model depends on (for the kernel cache key).

        Its transitive closure: the user's modules it reaches, whole, and the package
        functions it calls, per function (:func:`ehservo.sim.cache.dependency_files`).
        """
        from ehservo.sim.cache import dependency_files  # lazily: sim sits above this layer

        return dependency_files(cls)


def plant_model(name: str, key: str = "plant.model") -> type[PlantModel]:
    """The registered plant model ``name`` (or ``"module:Class"``)."""
    model = PLANTS.get(name, key)
    if not (isinstance(model, type) and issubclass(model, PlantModel)):
        raise ConfigError(key, f"{name!r} is not a PlantModel subclass")
    return model
