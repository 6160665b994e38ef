"""What a plant model declares besides its equations: parameter groups, their compiled vector, states, limits.

The lowest module of the plant package (config only below it): the equation modules
(:mod:`~ehservo.plant.valve`, ...) annotate with :data:`PlantVector` from here, and
:mod:`ehservo.plant.base` (the :class:`~ehservo.plant.base.PlantModel` protocol, which
needs the design model) sits above them, so the package has no import cycle.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import sys
from collections.abc import Iterator, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from ehservo.config.fields import FieldInfo, check_value, fields_of, unknown_key_error
from ehservo.errors import ConfigError

__all__ = ["MEASURED", "OperatingLimits", "ParameterSet", "PlantVector", "StateInfo", "make_vector"]

#: Outputs every plant model lists first, in this order: position [m], velocity [m/s],
#: acceleration [m/s²], load pressure [Pa]. The sensor stage reads them by position.
MEASURED = ("x", "v", "a", "p_L")

#: A plant model's generated parameter NamedTuple (floats; choice fields as their index).
PlantVector = Any


@dataclasses.dataclass(frozen=True)
class OperatingLimits:
    """Hard limits of a plant, in SI units, as the plant model declares them.

    Here, with the plant's other declarations (a plant must not import from the analysis
    layer); a diagnosis reads them through :class:`~ehservo.analysis.context.RunContext`.

    Attributes
    ----------
    x_min, x_max:
        End stops [m] (piston position range).
    u_max:
        Input saturation [V] (``|u|`` is clipped to it).
    xv_max:
        Spool travel limit [m].
    xv_rate_max:
        Spool rate limit [m/s].
    """

    x_min: float
    x_max: float
    u_max: float
    xv_max: float
    xv_rate_max: float

    def __post_init__(self) -> None:
        for name in ("x_min", "x_max", "u_max", "xv_max", "xv_rate_max"):
            value = getattr(self, name)
            # infinite is allowed (a plant without end stops); NaN would make every comparison pass
            if not (isinstance(value, int | float) and not isinstance(value, bool) and not math.isnan(value)):
                raise ValueError(f"OperatingLimits.{name} must be a number (not NaN), got {value!r}")
        if not self.x_min < self.x_max:
            raise ValueError(f"OperatingLimits: x_min < x_max needed, got {self.x_min!r} and {self.x_max!r}")
        if not self.u_max > 0.0:
            raise ValueError(f"OperatingLimits.u_max must be > 0 V, got {self.u_max!r}")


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
    ``ehservo/data``, or, for a user's plant, beside the module that defines the set).
    Symbols are unique across groups, so ``params["k_v"]`` and the override
    ``plant.k_v = 4e-5`` need no group.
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
        """The model's default set (its data file if it has one, else the field defaults).

        ``DEFAULT_FILE`` names a file in ``ehservo/data`` for the package's plants; a user's
        plant ships its own, relative to the directory of the module that defines it (the class
        that sets ``DEFAULT_FILE``: a user's subclass of a package set inherits the package's file).
        """
        if cls.DEFAULT_FILE is None:
            return cls()
        owner = next((c for c in cls.__mro__ if "DEFAULT_FILE" in vars(c)), cls)
        if owner.__module__.split(".")[0] != "ehservo":
            module_file = getattr(sys.modules.get(owner.__module__), "__file__", None)
            if module_file is None:
                raise ConfigError(f"{cls.__qualname__}.DEFAULT_FILE", f"{cls.DEFAULT_FILE!r} is relative to the "
                                  f"module defining the parameter set, and module {owner.__module__!r} has no file")
            return cls.from_toml(Path(module_file).parent / cls.DEFAULT_FILE, key=f"{cls.__qualname__}.DEFAULT_FILE")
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
