"""Tabulated inputs: the project's one strict CSV reader, and the reference read from a CSV file."""

from __future__ import annotations

import array
import csv
import dataclasses
import difflib
import io
import math
import os
import re
from collections.abc import Sequence as SequenceABC
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ehservo.config import param, validate
from ehservo.config.files import is_number
from ehservo.errors import ConfigError
from ehservo.inputs.base import N_DERIVATIVES, FloatArray, as_times

__all__ = ["CsvReference", "load_csv_path", "read_csv_columns"]

# --------------------------------------------------------------------------------------
# Tabulated reference
# --------------------------------------------------------------------------------------


def load_csv_path(obj: Any, columns: SequenceABC[str], min_rows: int) -> dict[str, FloatArray]:
    """Validate the ``path`` field of a CSV-backed frozen dataclass, make it absolute, read ``columns``.

    Shared by :class:`CsvReference` and :class:`ehservo.inputs.disturbance.CsvForce` (call from
    ``__post_init__``); errors name ``<prefix>.path``.
    """
    if isinstance(obj.path, os.PathLike):
        object.__setattr__(obj, "path", os.fspath(obj.path))
    validate(obj)
    where = f"{obj._config_prefix}.path"
    if not obj.path:
        raise ConfigError(where, f"must name a CSV file with columns {', '.join(columns)}")
    object.__setattr__(obj, "path", os.path.abspath(obj.path))
    return read_csv_columns(obj.path, columns, where, min_rows=min_rows)


#: A header cell shown in messages: a short column name. Anything else (``root:x:0:0:...``
#: of a wrong file) is file content and is never echoed.
_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_ .()\[\]/-]{0,31}")


def read_csv_columns(
    path: str | os.PathLike[str], columns: SequenceABC[str], where: str, min_rows: int = 2
) -> dict[str, FloatArray]:
    """Read named numeric columns from a CSV file with a header line, strictly and safely.

    Extra columns are ignored. The first requested column is a time that must be strictly
    increasing. The file is read with :func:`ehservo.config.files.read_csv_text`: a regular
    file (never a FIFO or a device), at most :data:`~ehservo.config.files.MAX_CSV_BYTES`,
    UTF-8; it is parsed row by row into float arrays. Messages name the file, the line and
    the column, never the file's contents (only header cells that look like column names).

    Parameters
    ----------
    path:
        The CSV file.
    columns:
        Column names to return; the first is the time column [s].
    where:
        Configuration key used in error messages (e.g. ``"reference.path"``).
    min_rows:
        Minimum number of data rows.

    Returns
    -------
    dict
        Column name → float array.

    Raises
    ------
    ConfigError
        Missing/unreadable file, not a regular file, too large, not UTF-8, no header,
        missing column, non-numeric or non-finite value, too few rows, time not strictly
        increasing.
    """
    from ehservo.config.files import read_csv_text, show_path

    shown = show_path(path)
    try:
        os.stat(path)
    except FileNotFoundError:
        raise ConfigError(where, f"file not found: {shown}") from None
    except (OSError, ValueError):
        pass  # read_csv_text says what is wrong
    text = read_csv_text(path, where)
    reader = csv.reader(io.StringIO(text, newline=""), skipinitialspace=True)
    header: list[str] | None = None
    index: dict[str, int] = {}
    values: dict[str, array.array[float]] = {name: array.array("d") for name in columns}
    lines = array.array("q")
    try:
        for row in reader:
            if not any(c.strip() for c in row):
                continue
            if header is None:
                header = [c.strip() for c in row]
                index = _column_index(header, columns, where, shown)
                continue
            line = reader.line_num
            lines.append(line)
            for name, j in index.items():
                if j >= len(row):
                    raise ConfigError(where, f"{shown} line {line}: missing value for column {name!r}")
                try:
                    v = float(row[j])
                except ValueError:
                    raise ConfigError(where, f"{shown} line {line}: column {name!r} is not a number") from None
                if not math.isfinite(v):
                    raise ConfigError(where, f"{shown} line {line}: column {name!r} must be finite, got {v!r}")
                values[name].append(v)
    except csv.Error as exc:
        raise ConfigError(where, f"{shown} line {reader.line_num}: not readable as CSV ({exc})") from None
    if header is None:
        raise ConfigError(where, f"{shown} is empty; expected a header line naming {', '.join(columns)}")
    if len(lines) < min_rows:
        raise ConfigError(where, f"{shown} has {len(lines)} data rows; at least {min_rows} are needed")
    cols = {name: np.frombuffer(values[name], dtype=float).copy() for name in columns}
    t = cols[columns[0]]
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise ConfigError(
            where,
            f"{shown} line {lines[i + 1]}: column {columns[0]!r} must be strictly increasing "
            f"({float(t[i]):g} then {float(t[i + 1]):g})",
        )
    return cols


def _column_index(header: list[str], columns: SequenceABC[str], where: str, shown: str) -> dict[str, int]:
    """Position of each wanted column in the header (errors never echo cells that are not column names)."""
    names = [c for c in header if _COLUMN_NAME.fullmatch(c)]
    for name in columns:
        if name in header:
            continue
        if all(is_number(c) for c in header):
            raise ConfigError(
                where, f"{shown} has no header line: the first line must name the columns ({', '.join(columns)})"
            )
        if len(names) < len(header):
            raise ConfigError(
                where,
                f"{shown} has no column {name!r}: its first line is not a header of column names "
                f"(it must name the columns {', '.join(columns)}; is it a CSV file?)",
            )
        hint = difflib.get_close_matches(name, names, n=1, cutoff=0.5)
        raise ConfigError(
            where,
            f"{shown} has no column {name!r} (columns: {', '.join(names)})"
            + (f"; did you mean {hint[0]!r}?" if hint else ""),
        )
    return {name: header.index(name) for name in columns}


#: Degree of the interpolating spline of :class:`CsvReference`: 5 gives a continuous
#: (piecewise quadratic) third derivative and reproduces quintic polynomials exactly.
_CSV_SPLINE_DEGREE = 5


@dataclasses.dataclass(frozen=True)
class CsvReference:
    """Reference tabulated in a CSV file with columns ``t`` [s] and ``x`` [m].

    The derivatives up to the third come from a quintic interpolating spline
    (``scipy.interpolate.make_interp_spline(k=5)``, not-a-knot ends). Outside the table
    the first/last position is held with zero derivatives (from the last time on, as for
    the moves), so a table that does not start and end at rest gives jumps in the
    derivatives there. The spline interpolates: noisy data give noisy derivatives (smooth
    the data first), and a tabulated kink (e.g. a move followed by a hold, where the jerk
    jumps) makes the spline's jerk ring near it. A table sampled from a single quintic
    move reproduces it to rounding (see the tests for measured tolerances).

    Parameters
    ----------
    path:
        The CSV file (a header line naming ``t`` and ``x`` is required; other columns are
        ignored). At least 6 rows; ``t`` strictly increasing, all values finite. Stored as
        an absolute path.
    """

    path: str = param("", doc="CSV file with columns t [s], x [m]")

    _t: FloatArray = dataclasses.field(
        init=False, repr=False, compare=False, default_factory=lambda: np.empty(0)
    )
    _x: FloatArray = dataclasses.field(
        init=False, repr=False, compare=False, default_factory=lambda: np.empty(0)
    )
    _splines: tuple[Any, ...] = dataclasses.field(init=False, repr=False, compare=False, default=())

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "csv"
    _required: ClassVar[tuple[str, ...]] = ("path",)

    def __post_init__(self) -> None:
        from scipy.interpolate import make_interp_spline

        cols = load_csv_path(self, ("t", "x"), min_rows=_CSV_SPLINE_DEGREE + 1)
        t, x = cols["t"], cols["x"]
        spline = make_interp_spline(t, x, k=_CSV_SPLINE_DEGREE)
        splines = tuple(spline.derivative(n) if n else spline for n in range(N_DERIVATIVES))
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_x", x)
        object.__setattr__(self, "_splines", splines)

    @property
    def end_time(self) -> float:
        """Last time [s] of the table (held afterwards)."""
        return float(self._t[-1])

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³]) at times ``t`` [s], shape (4, len(t))."""
        t = as_times(t)
        out = np.zeros((N_DERIVATIVES, t.size))
        before = t < self._t[0]
        # Right-continuous like the moves: from the last tabulated time on, held at rest.
        after = t >= self._t[-1]
        inside = ~(before | after)
        out[0, before] = self._x[0]
        out[0, after] = self._x[-1]
        for n, spl in enumerate(self._splines):
            out[n, inside] = spl(t[inside])
        return out

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`~ehservo.inputs.reference.reference_from_config`)."""
        return {"type": self._type, "path": self.path}


