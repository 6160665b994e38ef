"""The result table of a study: one row per run, columns as frozen numpy arrays, CSV and Parquet.

A :class:`BatchTable` holds int64, float64 and str columns of one length, their units and
provenance (``meta``). CSV is written so that every float reads back to the same double
(shortest ``repr``), so a table round-trips bit for bit; Parquet (optional, needs pyarrow)
carries the units in its schema metadata.

Why not a pandas DataFrame: the studies must run where only the core dependencies are
installed (pandas is an optional extra, and each pool or Dask worker would import it for
every chunk), a row's values must survive CSV and a chunk store bit for bit (pandas'
CSV writer rounds floats unless told otherwise and infers column types on reading), and
a column's unit travels with it. :meth:`BatchTable.to_dataframe` hands the table to pandas
for analysis.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ehservo.outputs import write_files_atomically

__all__ = [
    "KIND_FLOAT",
    "KIND_INT",
    "KIND_STR",
    "BatchTable",
    "Column",
    "as_column",
    "parquet_available",
]

KIND_INT, KIND_FLOAT, KIND_STR = "int", "float", "str"


@dataclasses.dataclass(frozen=True)
class Column:
    """Name, unit and meaning of an output column."""

    name: str
    unit: str
    doc: str


def _kind(arr: np.ndarray) -> str:
    if arr.dtype.kind in "iu":
        return KIND_INT
    if arr.dtype.kind in "fb":
        return KIND_FLOAT
    return KIND_STR


def as_column(values: Any, kind: str | None = None) -> np.ndarray:
    """A read-only 1-D column of int64, float64 or str (``kind`` forces one; booleans become floats)."""
    if kind == KIND_STR:
        arr = np.asarray([str(v) for v in values], dtype=np.str_)
    elif kind == KIND_INT:
        arr = np.asarray(values, dtype=np.int64)
    elif kind == KIND_FLOAT:
        arr = np.asarray(values, dtype=np.float64)
    else:
        arr = np.asarray(values)
        if arr.dtype.kind == "U":
            pass
        elif arr.dtype.kind == "b":
            arr = arr.astype(np.float64)
        elif arr.dtype.kind in "iu":
            arr = arr.astype(np.int64)
        elif arr.dtype.kind == "f":
            arr = arr.astype(np.float64)
        else:
            arr = np.asarray([str(v) for v in arr.ravel()], dtype=np.str_)
    if arr.ndim != 1:
        raise ValueError(f"a table column must be 1-D, got shape {arr.shape}")
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


def _format_cell(value: Any, kind: str) -> str:
    if kind == KIND_FLOAT:
        return repr(float(value))  # shortest repr that reads back to the same double
    if kind == KIND_INT:
        return str(int(value))
    return str(value)


def _parse_cell(text: str, kind: str) -> Any:
    if kind == KIND_FLOAT:
        return float(text)
    if kind == KIND_INT:
        return int(text)
    return text


def _infer_kind(cells: Sequence[str]) -> str:
    for kind, parse in ((KIND_INT, int), (KIND_FLOAT, float)):
        try:
            for c in cells:
                parse(c)
        except ValueError:
            continue
        return kind
    return KIND_STR


@dataclasses.dataclass(frozen=True, eq=False)
class BatchTable:
    """A small frozen column table: one row per run, columns as read-only numpy arrays.

    Columns are int64, float64 or str. Pass flags are float (1, 0, NaN = not
    applicable) so a missing value stays representable.

    Attributes
    ----------
    columns:
        Name → 1-D array, all of one length.
    units:
        Name → unit string (``"-"`` when dimensionless or not a quantity).
    meta:
        Provenance: configuration, version, seed, chunk statistics.
    """

    columns: Mapping[str, np.ndarray]
    units: Mapping[str, str] = dataclasses.field(default_factory=dict)
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        cols = {str(k): as_column(v) for k, v in self.columns.items()}
        lengths = {k: v.size for k, v in cols.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"table columns differ in length: {lengths}")
        object.__setattr__(self, "columns", MappingProxyType(cols))
        object.__setattr__(self, "units", MappingProxyType({k: self.units.get(k, "-") for k in cols}))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    # -- access -------------------------------------------------------------------
    def __len__(self) -> int:
        return next(iter(self.columns.values())).size if self.columns else 0

    @property
    def names(self) -> list[str]:
        """Column names, in order."""
        return list(self.columns)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; available: {', '.join(self.columns)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def row(self, i: int) -> dict[str, Any]:
        """Row ``i`` as a dict of Python scalars."""
        return {k: v[i].item() for k, v in self.columns.items()}

    def to_records(self) -> list[dict[str, Any]]:
        """All rows as dicts of Python scalars."""
        lists = {k: v.tolist() for k, v in self.columns.items()}
        return [{k: lists[k][i] for k in lists} for i in range(len(self))]

    def select(self, mask: Any) -> BatchTable:
        """The rows where ``mask`` is true (or at the given indices, or in a slice)."""
        return BatchTable({k: v[mask] for k, v in self.columns.items()}, self.units, self.meta)

    def equals(self, other: BatchTable) -> bool:
        """Bit-identical columns (names, order, kinds and every value, NaN included)."""
        if self.names != other.names:
            return False
        for k, a in self.columns.items():
            b = other.columns[k]
            if _kind(a) != _kind(b) or a.shape != b.shape:
                return False
            if _kind(a) == KIND_STR:
                if not np.array_equal(a, b):
                    return False
            elif a.tobytes() != b.tobytes():
                return False
        return True

    @staticmethod
    def concat(tables: Sequence[BatchTable], meta: Mapping[str, Any] | None = None) -> BatchTable:
        """Rows of several tables with the same columns, in order."""
        if not tables:
            raise ValueError("nothing to concatenate")
        names = tables[0].names
        for t in tables[1:]:
            if t.names != names:
                raise ValueError(f"tables have different columns: {names} vs {t.names}")
        cols = {k: np.concatenate([t.columns[k] for t in tables]) for k in names}
        return BatchTable(cols, tables[0].units, tables[0].meta if meta is None else meta)

    # -- files --------------------------------------------------------------------
    def kinds(self) -> dict[str, str]:
        """Column name → ``"int"``, ``"float"`` or ``"str"``."""
        return {k: _kind(v) for k, v in self.columns.items()}

    def csv_text(self) -> str:
        """The table as CSV: a header of column names; floats written so they read back exactly."""
        kinds = self.kinds()
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.names)
        lists = {k: v.tolist() for k, v in self.columns.items()}
        for i in range(len(self)):
            writer.writerow([_format_cell(lists[k][i], kinds[k]) for k in self.names])
        return buf.getvalue()

    def to_csv(self, path: str | Path | None = None) -> str:
        """Write the table as CSV to ``path`` atomically (if given) and return the text."""
        text = self.csv_text()
        if path is not None:
            p = Path(path)
            write_files_atomically(p.parent, {p.name: text})
        return text

    @classmethod
    def from_csv(
        cls, path: str | Path, kinds: Mapping[str, str] | None = None, units: Mapping[str, str] | None = None
    ) -> BatchTable:
        """Read a table written by :meth:`to_csv` (column kinds inferred unless given).

        Lines starting with ``#`` before the header are skipped.
        """
        with Path(path).open(encoding="utf-8", newline="") as fh:
            lines = [line for line in fh if not line.startswith("#")]
        return cls.from_lines(lines, kinds, units)

    @classmethod
    def from_lines(
        cls, lines: Iterable[str], kinds: Mapping[str, str] | None = None, units: Mapping[str, str] | None = None
    ) -> BatchTable:
        """Parse CSV lines (header first) as written by :meth:`csv_text`."""
        rows = list(csv.reader(lines))
        if not rows:
            raise ValueError("empty table file")
        header, body = rows[0], rows[1:]
        cols: dict[str, np.ndarray] = {}
        for j, name in enumerate(header):
            cells = [r[j] for r in body]
            kind = (kinds or {}).get(name) or _infer_kind(cells)
            cols[name] = as_column([_parse_cell(c, kind) for c in cells], kind)
        return cls(cols, units or {})

    def parquet_bytes(self) -> bytes:
        """The table as a Parquet file's bytes, units in the schema metadata (needs pyarrow)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema_meta = {"ehservo.units": json.dumps(dict(self.units))}
        table = pa.Table.from_pydict(dict(self.columns.items())).replace_schema_metadata(schema_meta)
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        return bytes(sink.getvalue().to_pybytes())

    def to_parquet(self, path: str | Path) -> None:
        """Write the table as Parquet atomically (needs pyarrow: ``pip install ehservo[parquet]``)."""
        p = Path(path)
        write_files_atomically(p.parent, {p.name: self.parquet_bytes()})

    def to_dataframe(self) -> Any:
        """The table as a pandas DataFrame (pandas must be installed; it is not a dependency)."""
        import pandas as pd

        return pd.DataFrame(dict(self.columns.items()))


def parquet_available() -> bool:
    """Whether pyarrow is importable (then study outputs include ``table.parquet``)."""
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True
