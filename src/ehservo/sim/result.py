"""The result of one simulation: named signals with units, and where they came from.

A :class:`Result` is frozen. It carries the typed :class:`~ehservo.scenario.Scenario` it
came from (``result.scenario``); its ``meta`` holds the resolved configuration of that
scenario, the package version and the run's status, so any figure made from it can be
regenerated. Saved results are written atomically: each file appears complete or not at
all.

A result is data of the simulation layer: it imports neither the scenario builder, nor the
analysis, nor figures. ``ehservo.load_result`` reads a saved run back with its scenario
rebuilt, ``ehservo.plot`` draws one, ``ehservo.analysis.report.summary`` judges one.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import io
import json
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.errors import ConfigError, EhservoError

#: 17 significant digits round-trip every double exactly (IEEE 754), so a reloaded run has the same metrics
CSV_FORMAT = "%.17g"
#: signal names are CSV columns and DataFrame columns: identifiers only
SIGNAL_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: how signals can be saved (:meth:`Result.files`)
SIGNAL_FORMATS = ("csv", "parquet")
#: a saved signal table larger than this is refused on load (a 2.5 s run at 1 ms is ~1 MB)
MAX_SIGNALS_BYTES = 2 * 1024**3


class Status(enum.StrEnum):
    """How a run ended; the value is the readable message stem."""

    COMPLETED = "completed"
    DIVERGED = "diverged"


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    """Signals of one run (1-D arrays of equal length, first one ``t`` [s]) and provenance.

    Attributes
    ----------
    signals:
        Name → values, in SI units.
    units:
        Name → unit string.
    meta:
        Resolved configuration, version, status, message.
    """

    signals: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    meta: Mapping[str, Any]
    scenario: Any = None
    #: values the analysis derives from the signals (e1, rest windows, ...), computed once per
    #: result: a batch row evaluates ~20 metrics and diagnostics that each need them. A result's
    #: signals are not modified after it is created (every producer hands over fresh arrays).
    derived_cache: dict[Any, Any] = dataclasses.field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.signals, Mapping) or not isinstance(self.units, Mapping):
            raise ConfigError("result", "signals and units must be mappings of name -> array / unit")
        n = None
        for name, values in self.signals.items():
            if not isinstance(name, str) or not SIGNAL_NAME.fullmatch(name):
                raise ConfigError(f"result.signals[{name!r}]", "a signal name must be an identifier "
                                  "(letters, digits, underscores; it becomes a CSV column)")
            arr = np.asarray(values)
            if arr.ndim != 1:
                raise ConfigError(f"result.signals[{name!r}]", f"must be 1-D, got shape {arr.shape}")
            if n is not None and arr.size != n:
                raise ConfigError(f"result.signals[{name!r}]", f"has {arr.size} samples, the others {n}")
            n = arr.size
        missing = [k for k in self.signals if k not in self.units]
        if missing:  # a unit nobody gave is recorded as unknown, not guessed
            object.__setattr__(self, "units", {**self.units, **{k: "-" for k in missing}})

    @classmethod
    def create(
        cls,
        signals: Mapping[str, np.ndarray],
        units: Mapping[str, str],
        scenario: Any,
        status: Status,
        message: str,
        extra_meta: Mapping[str, Any] | None = None,
        *,
        record_config: bool = True,
    ) -> Result:
        """A result of ``scenario`` with its provenance (version, time, resolved configuration).

        ``record_config=False`` attaches the scenario without writing its resolved configuration
        into ``meta`` (for batch rows that are judged and dropped).
        """
        from ehservo import __version__

        meta = {
            "ehservo_version": __version__,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "status": status.value,
            "message": message,
            "config": scenario.resolved_config() if scenario is not None and record_config else {},
            **dict(extra_meta or {}),
        }
        return cls(signals=dict(signals), units=dict(units), meta=meta, scenario=scenario)

    def __repr__(self) -> str:
        """One line: ``<Result paper-nominal: completed, 2.5 s, 2501 rows, 27 signals>``.

        The dataclass's own repr printed every array (8.6 kB for a paper run). The metrics are
        the analysis layer's (``ehservo.analysis.report.summary``), not a result's own.
        """
        try:
            parts = [Status(str(self.meta.get("status"))).value]
        except ValueError:
            parts = ["no status"]
        t = np.asarray(self.signals.get("t", ()), dtype=float)
        if t.size:
            parts.append(f"{float(t[-1] - t[0]):.6g} s")
        parts += [f"{t.size} rows", f"{len(self.signals)} signals"]
        return f"<Result {self._name()}: {', '.join(parts)}>"

    def _name(self) -> str:
        if self.scenario is not None and getattr(self.scenario, "name", None):
            return str(self.scenario.name)
        config = self.meta.get("config")
        name = config.get("scenario", {}).get("name") if isinstance(config, Mapping) else None
        return str(name) if name else "(unnamed)"

    @property
    def t(self) -> np.ndarray:
        """Time [s]."""
        return self.signals["t"]

    @property
    def status(self) -> Status:
        return Status(self.meta["status"])

    @property
    def ok(self) -> bool:
        return self.status is Status.COMPLETED

    @property
    def message(self) -> str:
        return str(self.meta.get("message", ""))

    @property
    def names(self) -> list[str]:
        return list(self.signals)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; available: {', '.join(self.signals)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.signals

    def __iter__(self) -> Iterator[str]:
        return iter(self.signals)

    def to_dataframe(self) -> Any:
        """The signals as a pandas DataFrame indexed by time ``t`` [s]; units in ``df.attrs["units"]``.

        Needs pandas (``pip install 'ehservo[pandas]'``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise EhservoError("to_dataframe needs pandas: pip install 'ehservo[pandas]'") from None
        df = pd.DataFrame({k: v for k, v in self.signals.items() if k != "t"}, index=pd.Index(self.t, name="t"))
        df.attrs["units"] = dict(self.units)
        df.attrs["status"] = self.meta.get("status")
        return df

    # -- files ------------------------------------------------------------------
    def csv_text(self) -> str:
        """The signals as CSV, ``name [unit]`` headers, 17 significant digits (exact round trip)."""
        header = ",".join(f"{k} [{self.units[k]}]" for k in self.signals)
        data = np.column_stack([np.asarray(v, float) for v in self.signals.values()])
        buf = io.StringIO()
        np.savetxt(buf, data, delimiter=",", header=header, comments="", fmt=CSV_FORMAT)
        return buf.getvalue()

    def parquet_bytes(self) -> bytes:
        """The signals as a Parquet file (one float64 column each; units in the schema metadata).

        Needs pyarrow (``pip install 'ehservo[parquet]'``). Far smaller and faster to read than
        the CSV for long runs logged at every step; values are the doubles themselves.
        """
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise EhservoError("signals as Parquet need pyarrow: pip install 'ehservo[parquet]'") from None
        table = pa.Table.from_pydict({k: np.asarray(v, dtype=float) for k, v in self.signals.items()})
        table = table.replace_schema_metadata({"ehservo.units": json.dumps(dict(self.units))})
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        return bytes(sink.getvalue().to_pybytes())

    def files(self, report: Mapping[str, Any] | None = None, *, signals: str = "csv") -> dict[str, str | bytes]:
        """``signals.csv`` (or ``.parquet``) and ``run.json``: meta (configuration, version, status), report, units.

        ``report`` (e.g. ``ehservo.analysis.report.summary``: metrics, metric units, windows,
        diagnostics) is merged into the record at the top level; its keys must not be meta's.
        ``units`` are the signals' units. ``signals``: ``"csv"`` (17 significant digits, exact)
        or ``"parquet"`` (:meth:`parquet_bytes`).
        """
        if signals not in SIGNAL_FORMATS:
            raise ConfigError("signals", f"format {signals!r} is not one of {', '.join(SIGNAL_FORMATS)}")
        record = dict(self.meta)
        clash = sorted(set(record) & set(report or {}) | ({"units"} & set(report or {})))
        if clash:
            raise ConfigError("report", f"keys {', '.join(clash)} are the run record's own")
        record.update(report or {})
        record["units"] = dict(self.units)
        table: str | bytes = self.csv_text() if signals == "csv" else self.parquet_bytes()
        return {f"signals.{signals}": table,
                "run.json": json.dumps(to_jsonable(record), indent=2, sort_keys=False) + "\n"}

    def save(self, out_dir: str | Path, report: Mapping[str, Any] | None = None, *, signals: str = "csv") -> Path:
        """Write :meth:`files` into ``out_dir``; both appear together or not at all.

        (:func:`ehservo.outputs.write_files_atomically`.)
        """
        from ehservo.outputs import write_files_atomically

        out = Path(out_dir)
        write_files_atomically(out, self.files(report, signals=signals))
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> Result:
        """Read a result written by :meth:`save`: signals bit-exact, meta and the report's keys as saved.

        Without its scenario (``scenario`` None): ``ehservo.load_result`` rebuilds it from the
        recorded configuration.
        """
        from ehservo.config.files import read_text

        out = Path(out_dir)
        key = str(out)
        if not (out / "signals.csv").exists() and (out / "signals.parquet").is_file():
            return cls._load_parquet(out)
        try:
            meta = json.loads(read_text(out / "run.json", key, what="run record"))
            text = read_text(out / "signals.csv", key, what="signal table", max_bytes=MAX_SIGNALS_BYTES)
            lines = text.splitlines()
            header = lines[0].strip().split(",") if lines else []
            data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
        except (ValueError, IndexError) as exc:
            raise ConfigError(key, f"not a saved ehservo result: {type(exc).__name__}") from None
        if not isinstance(meta, dict) or "status" not in meta or data.shape[1] != len(header):
            raise ConfigError(key, "not a saved ehservo result: run.json or signals.csv is incomplete")
        names = [h.split(" [")[0] for h in header]
        units = {n: h.split(" [", 1)[1].rstrip("]") if " [" in h else "-" for n, h in zip(names, header)}
        signals = {n: data[:, i].copy() for i, n in enumerate(names)}
        meta.pop("units", None)
        return cls(signals=signals, units=units, meta=meta)

    @classmethod
    def _load_parquet(cls, out: Path) -> Result:
        from ehservo.config.files import read_bytes, read_text

        key = str(out)
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise EhservoError(f"{out / 'signals.parquet'}: reading it needs pyarrow: pip install "
                               "'ehservo[parquet]'") from None
        try:
            meta = json.loads(read_text(out / "run.json", key, what="run record"))
            data = read_bytes(out / "signals.parquet", key, what="signal table", max_bytes=MAX_SIGNALS_BYTES)
            table = pq.read_table(pa.BufferReader(data))
            units = json.loads((table.schema.metadata or {}).get(b"ehservo.units", b"{}"))
        except (ValueError, OSError, pa.ArrowException) as exc:
            raise ConfigError(key, f"not a saved ehservo result: {type(exc).__name__}") from None
        if not isinstance(meta, dict) or "status" not in meta:
            raise ConfigError(key, "not a saved ehservo result: run.json is incomplete")
        meta.pop("units", None)
        signals = {name: np.asarray(table.column(name).to_numpy(), dtype=float) for name in table.column_names}
        return cls(signals=signals, units=units, meta=meta)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, enums and paths so ``json.dumps`` accepts them (NaN → null)."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
