"""Strict, documented configuration fields for frozen dataclasses.

Every user-settable number in ehservo is a dataclass field declared with :func:`param`,
which records its SI unit, allowed range, source and description. :func:`validate`
(called from ``__post_init__``) checks type, finiteness and range, and
:func:`from_mapping` builds a dataclass from a TOML table, rejecting unknown keys with a
suggestion of the closest valid one. This replaces ad-hoc checks scattered through the
equations: the equations may assume their inputs are valid.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import os
import tomllib
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from ehservo.config.files import INT64_MAX, INT64_MIN, MAX_TOML_DEPTH
from ehservo.errors import ConfigError

T = TypeVar("T")

_META = "ehservo"


@dataclasses.dataclass(frozen=True)
class Signal:
    """A named quantity with its SI unit: a plant's states and outputs, a law's or estimator's logged signals.

    Here, in the lowest layer, because plants, laws and estimators all declare them
    (a law must not import its signal type from the plant package).
    """

    name: str
    unit: str
    doc: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise ValueError(f"Signal.name must be an identifier (it names a logged column), got {self.name!r}")
        if not isinstance(self.unit, str):
            raise ValueError(f"Signal.unit of {self.name!r} must be a string (SI unit, '-' if none), "
                             f"got {self.unit!r}")


def param(
    default: Any,
    *,
    unit: str = "-",
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[str, ...] | Callable[[], tuple[str, ...]] | None = None,
    source: str = "",
    doc: str = "",
    key: str | None = None,
    path: bool = False,
    import_paths: bool = False,
) -> Any:
    """Declare a validated dataclass field.

    Parameters
    ----------
    default:
        Default value (its Python type is the field's type: float, int, bool or str).
    unit:
        SI unit, ``"-"`` for dimensionless.
    lo, hi, lo_open, hi_open:
        Allowed range; open ends exclude the bound.
    choices:
        For string fields, the allowed values; or a function returning them, asked at each
        check, for a set that grows (the names in a registry, which plugins add to).
    source:
        Where the default comes from (paper table, docs/design-notes.md section, ...).
    doc:
        One-line description.
    key:
        Name used in configuration files when it differs from the attribute name
        (e.g. ``lambda`` is a Python keyword, so the attribute is ``lam``).
    path:
        For string fields naming a file: :func:`from_mapping` resolves a relative path
        against the directory of the file the table came from (``base_dir``), so a
        scenario refers to its data files the same way in every command.
    import_paths:
        With ``choices`` from a registry: an import path ``"package.module:NAME"`` is accepted
        besides the registered names (the registry resolves it and says in one line if it
        cannot); a menu (the dashboard's) still offers only ``choices``.
    """
    meta = {
        "unit": unit,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "source": source,
        "doc": doc,
        "key": key,
        "path": path,
        "import_paths": import_paths,
    }
    return dataclasses.field(default=default, metadata={_META: meta})


@dataclasses.dataclass(frozen=True)
class FieldInfo:
    """Description of one configuration field (for listings and error messages)."""

    name: str
    key: str
    kind: type
    default: Any
    unit: str
    lo: float | None
    hi: float | None
    lo_open: bool
    hi_open: bool
    choices_of: tuple[str, ...] | Callable[[], tuple[str, ...]] | None
    source: str
    doc: str
    path: bool = False
    import_paths: bool = False

    @property
    def choices(self) -> tuple[str, ...] | None:
        """The allowed values of a string field (None: any string); a registry's names as of now."""
        c = self.choices_of
        return tuple(c()) if callable(c) else c

    def range_text(self) -> str:
        """Human-readable allowed range, e.g. ``(0, inf)`` or ``one of 'a', 'b'``."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices) + (
                ", or an import path 'package.module:NAME'" if self.import_paths else "")
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "a string"
        def fmt(x: float) -> str:
            return f"{int(x):d}" if self.kind is int else f"{x:g}"

        lo = "-inf" if self.lo is None else fmt(self.lo)
        hi = "inf" if self.hi is None else fmt(self.hi)
        left = "(" if (self.lo is None or self.lo_open) else "["
        right = ")" if (self.hi is None or self.hi_open) else "]"
        what = "an integer" if self.kind is int else "a finite number"
        return f"{what} in {left}{lo}, {hi}{right}"


def fields_of(cls_or_obj: Any) -> list[FieldInfo]:
    """The :class:`FieldInfo` of every :func:`param` field of a dataclass."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    return list(_fields_of_class(cls))


@functools.cache
def _fields_of_class(cls: type) -> tuple[FieldInfo, ...]:
    # cached: every validation of a parameter group asks (a Monte Carlo variant validates ~10 groups)
    out = []
    for f in dataclasses.fields(cls):
        meta = f.metadata.get(_META)
        if meta is None:
            continue
        kind = type(f.default)
        out.append(
            FieldInfo(
                name=f.name,
                key=meta["key"] or f.name,
                kind=kind,
                default=f.default,
                unit=meta["unit"],
                lo=meta["lo"],
                hi=meta["hi"],
                lo_open=meta["lo_open"],
                hi_open=meta["hi_open"],
                choices_of=meta["choices"],
                source=meta["source"],
                doc=meta["doc"],
                path=meta.get("path", False),
                import_paths=meta.get("import_paths", False),
            )
        )
    return tuple(out)


def check_value(info: FieldInfo, value: Any, where: str) -> Any:
    """Check (and normalise) one value against its field; raise :class:`ConfigError`."""
    if info.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(where, f"must be {info.range_text()}, got {value!r} ({type(value).__name__})")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(where, f"must be {info.range_text()}, got {value!r}")
    elif info.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(where, f"must be {info.range_text()}, got {value!r}")
    elif info.kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(where, f"must be {info.range_text()}, got {value!r}")
        return value
    elif info.kind is str:
        if not isinstance(value, str):
            raise ConfigError(where, f"must be {info.range_text()}, got {value!r}")
        if info.choices is not None and value not in info.choices and not (info.import_paths and ":" in value):
            hint = closest(value, info.choices)
            raise ConfigError(
                where, f"must be {info.range_text()}, got {value!r}" + (f" (did you mean {hint!r}?)" if hint else "")
            )
        return value
    # numeric range
    lo, hi = info.lo, info.hi
    bad = (
        (lo is not None and (value < lo or (info.lo_open and value == lo)))
        or (hi is not None and (value > hi or (info.hi_open and value == hi)))
    )
    if bad:
        unit = "" if info.unit == "-" else f" {info.unit}"
        raise ConfigError(where, f"must be {info.range_text()}{unit}, got {value!r}")
    return value


def validate(obj: Any, prefix: str = "") -> None:
    """Validate every :func:`param` field of a dataclass instance (call from ``__post_init__``).

    Integers given for float fields are converted to float in place.
    """
    pre = prefix or getattr(obj, "_config_prefix", "")
    for info in fields_of(obj):
        where = f"{pre}.{info.key}" if pre else info.key
        value = check_value(info, getattr(obj, info.name), where)
        object.__setattr__(obj, info.name, value)


def closest(name: str, options: Any, cutoff: float = 0.5) -> str | None:
    """The option most similar to ``name`` (for "did you mean ...?" messages), or None."""
    match = difflib.get_close_matches(name, list(options), n=1, cutoff=cutoff)
    return match[0] if match else None


def unknown_key_error(where: str, key: str, valid: Any) -> ConfigError:
    """The error for a key that does not exist, suggesting the closest valid one."""
    valid = sorted(valid)
    key = _shown(str(key))
    full = f"{where}.{key}" if where else key
    hint = closest(key, valid)
    msg = "unknown key"
    if hint:
        msg += f"; did you mean '{where + '.' if where else ''}{hint}'?"
    msg += " Valid keys: " + ", ".join(valid)
    return ConfigError(full, msg)


def from_mapping(cls: type[T], mapping: Mapping[str, Any], prefix: str, base_dir: Any = None) -> T:
    """Build dataclass ``cls`` from a configuration table, strictly.

    Unknown keys and wrong types raise :class:`ConfigError` naming ``prefix.key``.
    Relative paths in ``path`` fields are resolved against ``base_dir`` when given.
    """
    if not isinstance(mapping, Mapping):
        raise ConfigError(prefix, f"must be a table, got {mapping!r}")
    infos = {i.key: i for i in fields_of(cls)}
    kwargs = {}
    for key, value in mapping.items():
        if key not in infos:
            raise unknown_key_error(prefix, key, infos)
        info = infos[key]
        value = check_value(info, value, f"{prefix}.{key}")
        if info.path and base_dir is not None and value and not os.path.isabs(value):
            value = os.path.join(os.fspath(base_dir), value)
        kwargs[info.name] = value
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:  # pragma: no cover - defensive
        raise ConfigError(prefix, str(exc)) from exc


def to_mapping(obj: Any) -> dict[str, Any]:
    """The configuration table of a :func:`param` dataclass (inverse of :func:`from_mapping`)."""
    return {i.key: getattr(obj, i.name) for i in fields_of(obj)}


#: Longest value of a ``key=value`` override: command-line values are short (a number, a
#: word, a small inline array); the cap keeps :mod:`tomllib`'s recursion and its quadratic
#: cost on dotted keys far from mattering. Longer values belong in the scenario file.
MAX_OVERRIDE_CHARS = 4096


def _check_override_value(key: str, value: Any) -> None:
    """Refuse nesting deeper than the TOML files allow and integers outside 64 bits (iteratively)."""
    stack: list[tuple[int, Any]] = [(0, value)]
    while stack:
        depth, v = stack.pop()
        if isinstance(v, dict | list):
            if depth >= MAX_TOML_DEPTH:
                raise ConfigError(key, f"the value is nested too deeply: at most {MAX_TOML_DEPTH} levels of "
                                  "arrays and tables are allowed")
            stack.extend((depth + 1, x) for x in (v.values() if isinstance(v, dict) else v))
        elif isinstance(v, int) and not isinstance(v, bool) and not INT64_MIN <= v <= INT64_MAX:
            raise ConfigError(key, f"integer out of range: integers must lie in the signed 64-bit range "
                              f"{INT64_MIN} … {INT64_MAX}")


def parse_override(text: str) -> tuple[str, Any]:
    """Parse a ``key=value`` command-line override.

    The value is read as a TOML value (``1e-4``, ``true``, ``"text"``, ``[1, 2]``); a bare
    word that is not valid TOML is taken as a string, so ``controller.type=smc`` works.
    Values are held to the limits of scenario files (:mod:`ehservo.config.files`): at most
    :data:`MAX_OVERRIDE_CHARS` characters, the same nesting depth, 64-bit integers.
    """
    if not isinstance(text, str):
        raise ConfigError("--set", f"an override must be a 'key=value' text, got {text!r} ({type(text).__name__})")
    if "=" not in text:
        raise ConfigError(_shown(text), "an override must look like key=value (e.g. controller.K=3000)")
    key, raw = text.split("=", 1)
    key = key.strip()
    raw = raw.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(_shown(text), "an override must look like key=value (e.g. controller.K=3000)")
    where = _shown(key)
    if len(raw) > MAX_OVERRIDE_CHARS:
        raise ConfigError(where, f"the value has {len(raw):,} characters, more than the {MAX_OVERRIDE_CHARS:,} "
                          "allowed on the command line; put it in the scenario file")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    except RecursionError:
        raise ConfigError(where, "the value is nested too deeply for a TOML value") from None
    except ValueError:  # e.g. an integer of more digits than int() converts
        raise ConfigError(where, "the value is not a usable TOML value (an integer with too many digits?)") from None
    _check_override_value(where, value)
    return key, value


def _shown(text: str) -> str:
    """A key for a message: one printable line of at most 100 characters (keys are user input)."""
    if not text.isprintable():
        text = repr(text)
    return text if len(text) <= 100 else text[:60] + "…" + text[-20:]


def set_dotted(table: dict[str, Any], key: str, value: Any) -> None:
    """Set ``table[a][b][c] = value`` for ``key = "a.b.c"``, creating sub-tables."""
    parts = key.split(".")
    node = table
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(key, f"'{part}' is a value, not a table")
        node = child
    node[parts[-1]] = value
