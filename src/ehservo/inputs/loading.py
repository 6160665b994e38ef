"""Strict loading of a configuration table into a :func:`~ehservo.config.param` dataclass.

Shared by the references (:mod:`ehservo.inputs.reference`) and the disturbances
(:mod:`ehservo.inputs.disturbance`): unknown keys with a suggestion, missing required keys with
their meaning and range, values checked against their fields.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from typing import Any, TypeVar

from ehservo.config import check_value, fields_of, unknown_key_error
from ehservo.errors import ConfigError

__all__ = ["choice_error", "choose_type", "load_fields", "require_table"]

# --------------------------------------------------------------------------------------
# Strict loading
# --------------------------------------------------------------------------------------

_C = TypeVar("_C")


def _rekeyed(err: ConfigError, old: str, new: str) -> ConfigError:
    """``err`` with the key prefix ``old`` (a class's default prefix) replaced by ``new``."""
    key = err.key
    if old != new and (key == old or key.startswith((old + ".", old + "["))):
        return ConfigError(new + key[len(old) :], err.message)
    return err


def require_table(table: Any, prefix: str) -> Mapping[str, Any]:
    """``table`` if it is a mapping, else a :class:`ConfigError` naming ``prefix``."""
    if not isinstance(table, Mapping):
        raise ConfigError(prefix, f"must be a table, got {table!r} ({type(table).__name__})")
    return table


def choice_error(where: str, value: Any, choices: SequenceABC[str]) -> ConfigError:
    """The error for ``value`` not among ``choices``, suggesting the closest one."""
    hint = difflib.get_close_matches(value, list(choices), n=1, cutoff=0.5) if isinstance(value, str) else []
    return ConfigError(
        where,
        f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}"
        + (f" (did you mean {hint[0]!r}?)" if hint else ""),
    )


def choose_type(table: Mapping[str, Any], prefix: str, types: SequenceABC[str]) -> str:
    """The value of ``table["type"]``, checked against ``types`` (with a suggestion)."""
    where = f"{prefix}.type"
    if "type" not in table:
        raise ConfigError(where, "missing; must be one of " + ", ".join(repr(t) for t in types))
    kind = table["type"]
    if not isinstance(kind, str) or kind not in types:
        raise choice_error(where, kind, types)
    return kind


def load_fields(
    cls: type[_C],
    table: Mapping[str, Any],
    prefix: str,
    *,
    ignore: SequenceABC[str] = ("type",),
    extra: Mapping[str, Any] | None = None,
) -> _C:
    """Build the :func:`~ehservo.config.param` dataclass ``cls`` from ``table``, strictly.

    Unknown keys (with a suggestion), missing required keys (``cls._required``), wrong
    types and out-of-range values raise :class:`ConfigError` naming ``prefix.key``. Keys in
    ``ignore`` are accepted and skipped (they were handled by the caller); ``extra`` are
    further constructor arguments. Cross-field errors raised by the constructor under
    the class's default prefix are re-keyed to ``prefix``.
    """
    table = require_table(table, prefix)
    keys = {i.key for i in fields_of(cls)}
    for key in table:
        if key not in keys and key not in ignore:
            same = [k for k in keys if isinstance(key, str) and k.lower() == key.lower()]
            if same:  # difflib's suggestion is case-sensitive: "f" would not find "F"
                raise ConfigError(
                    f"{prefix}.{key}",
                    f"unknown key; did you mean '{prefix}.{same[0]}'? (keys are case-sensitive)",
                )
            raise unknown_key_error(prefix, str(key), keys | set(ignore))
    missing = [k for k in getattr(cls, "_required", ()) if k not in table]
    if missing:
        # every key the type still needs, in one line, each with its meaning, range and an example value
        infos_ = {i.key: i for i in fields_of(cls)}
        parts = []
        for key in missing:
            info = infos_[key]
            unit = "" if info.unit == "-" else f" [{info.unit}]"
            parts.append(f"{prefix}.{key} ({info.doc}{unit}, {info.range_text()}, e.g. {info.default!r})")
        kind = getattr(cls, "_type", "")
        what = f"type {kind!r}" if kind else cls.__name__
        raise ConfigError(
            f"{prefix}.{missing[0]}",
            f"missing required key{'s' if len(missing) > 1 else ''}: {what} needs " + ", ".join(parts),
        )
    infos = {i.key: i for i in fields_of(cls)}
    kwargs = {infos[k].name: check_value(infos[k], v, f"{prefix}.{k}") for k, v in table.items() if k in keys}
    kwargs.update(extra or {})
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise _rekeyed(err, getattr(cls, "_config_prefix", prefix), prefix) from None

