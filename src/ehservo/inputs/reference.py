"""Reference trajectories by name: the registry of reference types, the strict loader, the paper's reference.

A reference is a desired position and its first three derivatives, ``evaluate(t) -> (4, n)``
(:class:`~ehservo.inputs.base.Reference`; the conventions are there). The built-in types:

- ``quintic``, ``septic``, ``scurve``, ``sequence``: rest-to-rest moves and sequences of them
  (:mod:`ehservo.inputs.moves`);
- ``sine``, ``constant``, ``step`` (:mod:`ehservo.inputs.waveforms`);
- ``csv``: tabulated in a file (:mod:`ehservo.inputs.tabulated`);

and a user's own class by import path (``"pkg.mod:Class"``). :func:`reference_from_config` is the
strict TOML loader and ``to_config()`` its inverse; the classes are importable from here too.

The paper's reference (docs/design-notes.md §4) is :func:`paper_reference`;
:func:`ehservo.inputs.feasibility.check_feasibility` estimates the control voltage a reference
needs from the reduced design model (paper eq. 5), which is how the paper chose its velocity
and acceleration limits ("taking into account u_max = 10 V", paper §6).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from ehservo.config import unknown_key_error
from ehservo.config.registry import Registry
from ehservo.errors import ConfigError
from ehservo.inputs.base import N_DERIVATIVES, TIME_TOL, Reference
from ehservo.inputs.loading import choice_error, choose_type, load_fields, require_table
from ehservo.inputs.moves import Move, Quintic, SCurve, SCurveMove, Septic, Sequence
from ehservo.inputs.tabulated import CsvReference
from ehservo.inputs.waveforms import Constant, Sine, Step

__all__ = [
    "N_DERIVATIVES",
    "REFERENCES",
    "TIME_TOL",
    "Constant",
    "CsvReference",
    "Move",
    "Quintic",
    "Reference",
    "SCurve",
    "SCurveMove",
    "Septic",
    "Sequence",
    "Sine",
    "Step",
    "paper_reference",
    "reference_from_config",
]


_MOVE_SHAPES = ("quintic", "septic", "scurve")


def _move_from_config(table: Any, where: str) -> Move | SCurveMove:
    table = require_table(table, where)
    shape = table.get("shape", "quintic")
    if not isinstance(shape, str) or shape not in _MOVE_SHAPES:
        raise choice_error(f"{where}.shape", shape, _MOVE_SHAPES)
    if shape == "scurve":
        if "duration" in table:
            raise ConfigError(
                f"{where}.duration",
                "not used by shape 'scurve': its duration follows from v_max, a_max, j_max",
            )
        return load_fields(SCurveMove, table, where, ignore=("shape",))
    for key in ("v_max", "a_max", "j_max"):
        if key in table:
            raise ConfigError(f"{where}.{key}", f"only used by shape 'scurve' (this move is {shape!r})")
    return load_fields(Move, table, where, ignore=())


def _sequence_from_config(table: Mapping[str, Any], prefix: str) -> Sequence:
    for key in table:
        if key not in ("type", "x0", "moves"):
            raise unknown_key_error(prefix, str(key), ("type", "x0", "moves"))
    if "moves" not in table:
        raise ConfigError(f"{prefix}.moves", "missing: a sequence needs [[reference.moves]] tables")
    raw = table["moves"]
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{prefix}.moves", f"must be a non-empty array of tables, got {raw!r}")
    moves = tuple(_move_from_config(m, f"{prefix}.moves[{i}]") for i, m in enumerate(raw))
    return load_fields(Sequence, table, prefix, ignore=("type", "moves"), extra={"moves": moves})


#: Reference types by ``reference.type`` (the project's one registry mechanism); a user's own class
#: (with ``evaluate(t) -> (4, n)``, ``to_config()`` and param fields) is named by import path "pkg.mod:Class".
REFERENCES: Registry[type] = Registry("reference type")
for _name, _cls in (("quintic", Quintic), ("septic", Septic), ("scurve", SCurve), ("sequence", Sequence),
                    ("sine", Sine), ("constant", Constant), ("step", Step), ("csv", CsvReference)):
    REFERENCES.register(_name)(_cls)


def reference_from_config(
    table: Mapping[str, Any], prefix: str = "reference", *, base_dir: str | os.PathLike[str] | None = None
) -> Reference:
    """Build a reference from its configuration table, strictly.

    Parameters
    ----------
    table:
        The ``[reference]`` table; ``type`` is one of ``"quintic"``, ``"septic"``,
        ``"scurve"``, ``"sequence"``, ``"sine"``, ``"constant"``, ``"step"``, ``"csv"``; the other keys
        are the class's fields (a sequence has ``x0`` and an array of ``moves`` tables
        with ``to``, ``start``, ``duration``, ``shape`` or, for ``shape = "scurve"``,
        ``v_max``, ``a_max``, ``j_max``).
    prefix:
        Key prefix used in error messages.
    base_dir:
        Directory that a relative CSV ``path`` is relative to (e.g. the scenario file's
        directory); default the current directory.

    Returns
    -------
    Reference

    Raises
    ------
    ConfigError
        Unknown type or key (with the closest valid one), missing key, wrong type, NaN,
        infinite or out-of-range value, overlapping moves, unreadable CSV file.
    """
    table = require_table(table, prefix)
    if isinstance(table.get("type"), str) and ":" in table["type"]:  # a user's own reference class
        user: Reference = load_fields(REFERENCES.get(table["type"], f"{prefix}.type"), table, prefix)
        return user
    kind = choose_type(table, prefix, tuple(REFERENCES.names()))
    if kind == "sequence":
        return _sequence_from_config(table, prefix)
    if kind == "csv" and base_dir is not None and isinstance(table.get("path"), str):
        table = {**table, "path": os.path.join(os.fspath(base_dir), table["path"])}
    ref: Reference = load_fields(REFERENCES.get(kind, f"{prefix}.type"), table, prefix)
    return ref


def paper_reference() -> Sequence:
    """The paper's reference (docs/design-notes.md §4).

    Rest-to-rest quintic 0 → 0.05 m over 0.5 s from t = 0, hold, back to 0 over 0.5 s
    starting at 1.5 s (the paper's runs last 2.5 s).
    """
    return Sequence(
        x0=0.0,
        moves=(
            Move(to=0.05, start=0.0, duration=0.5, shape="quintic"),
            Move(to=0.0, start=1.5, duration=0.5, shape="quintic"),
        ),
    )
