"""Batches of scenario variants: many runs, compiled and in parallel, one table row each.

A *variant* is a scenario plus per-run overrides by dotted key, the same keys as
``--set`` (``{"plant.k_v": 4e-5, "controller.K": 3000}``). :func:`run_batch` runs N
variants of one base scenario and returns a :class:`BatchTable`: one row per run with
its index, the overridden values, scalar metrics, claim-style pass flags, and the
run's status and message. Every run goes through the same code as a single run
(:func:`ehservo.engine.prepare` → :func:`~ehservo.engine.run_prepared` →
:func:`~ehservo.engine.build_result` → :func:`ehservo.metrics.summary`); there is no
second copy of the physics. Metrics are computed where the run happened, so a batch
of 10 000 runs never holds more than one run's signals per worker.

Execution
---------
Variants are cut into chunks of consecutive rows. A chunk is the unit of work:

- locally, chunks go to a process pool (``workers`` processes). numba compiles each
  kernel once per process and caches it on disk; the parent runs one short simulation
  first so the cache exists before any worker starts (workers then load it instead of
  all compiling at once);
- on a Dask cluster (``dask="tcp://host:port"`` or a ``distributed.Client``), chunks
  are ``client.map``-ed; a worker lost mid-chunk has its chunk rescheduled elsewhere.

With ``out_dir``, each finished chunk is written atomically to
``out_dir/chunks/chunk_00012.csv`` (temporary file + ``os.replace``); its first line
holds a hash of everything the chunk depends on (base scenario, its variants, options,
package version). A restarted batch loads the chunks whose hash matches instead of
recomputing them, so an interrupted run resumes where it stopped.

Determinism: a row depends only on its own variant, never on the worker that ran it
or on the chunking, so the table is bit-identical for any number of workers.

Statuses
--------
``completed``; ``diverged`` (the engine stopped a blown-up run); ``error`` (the variant
raised :class:`~ehservo.errors.EhservoError`, e.g. an out-of-range value or a ``Ts``
that is not a multiple of ``h``: the message names the key); ``exception`` (any other
exception: a bug, reported with its type). None of them stops the batch.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import copy
import csv
import dataclasses
import functools
import hashlib
import io
import json
import math
import multiprocessing
import os
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any, Protocol

import numpy as np

from ehservo import __version__
from ehservo.config import fields_of, set_dotted, unknown_key_error
from ehservo.controllers.composite import CONTROLLER_TYPES, ControllerSpec
from ehservo.controllers.smc import SMCConfig
from ehservo.engine import (
    SimConfig,
    build_result,
    max_stable_step,
    prepare,
    run_prepared,
    simulate,
    ticks_per_sample,
    unstable_mode,
)
from ehservo.errors import ConfigError, EhservoError
from ehservo.metrics import summary
from ehservo.params import PlantParams
from ehservo.result import Result, Status, to_jsonable, write_files_atomically
from ehservo.scenarios import TABLES, Scenario, apply_overrides, read_scenario_table, scenario_from_table

__all__ = [
    "METRIC_COLUMNS",
    "STATUSES",
    "BaseSpec",
    "BatchTable",
    "PassCriteria",
    "RunOptions",
    "check_keys",
    "register_cli",
    "replay_variant",
    "run_batch",
    "run_variant",
    "variant_scenario",
]

STATUS_COMPLETED = Status.COMPLETED.value
STATUS_DIVERGED = Status.DIVERGED.value
STATUS_ERROR = "error"
STATUS_EXCEPTION = "exception"
#: Every status a row can have.
STATUSES = (STATUS_COMPLETED, STATUS_DIVERGED, STATUS_ERROR, STATUS_EXCEPTION)

# Chunking. The default chunk size depends on N only (never on the worker count), so a
# resumed run with another --workers finds its chunks; ~32 chunks give a progress bar
# and load balancing, and 50 runs (~0.6 s) keep per-chunk overhead (pickling, one file)
# below a percent.
TARGET_CHUNKS = 32
MAX_DEFAULT_CHUNK = 50
# auto step: try n_sub+1, n_sub+2, ... up to this multiple of the scenario's n_sub
MAX_STEP_REFINEMENT = 16
# warm-up run: this many controller samples are enough to compile/load every kernel
WARM_SAMPLES = 4
# relative tolerance of "Ts is already on the h grid" (as engine.ticks_per_sample)
GRID_RTOL = 1e-9
# progress bar: redraw at most this often [s] on a terminal, print a line this often otherwise
PROGRESS_TTY_INTERVAL = 0.2
PROGRESS_LOG_INTERVAL = 10.0
CHUNK_MAGIC = "# ehservo-chunk v1"
CONNECT_TIMEOUT = "10s"  # a wrong --dask address fails after this, not after Dask's default 30 s


# ----------------------------------------------------------------------------- criteria
@dataclasses.dataclass(frozen=True)
class PassCriteria:
    """Thresholds of the claim-style pass flags (paper-notes §5).

    Attributes
    ----------
    ss_limit:
        Claim 1 [m]: the worst steady-state |e1| must be below SMC alone's
        ≈ 0.13 mm divided by the claimed factor 4.
    recovery_limit:
        Claim 4 [s]: the disturbance is removed (|e1| back below its pre-step level
        for good) within this time.
    """

    ss_limit: float = 0.13e-3 / 4.0
    recovery_limit: float = 0.3


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How each variant is run.

    Attributes
    ----------
    auto_step:
        If the integrator is unstable at ``sim.h`` on the variant's plant (e.g. a
        stiffer oil), use the largest ``Ts/n`` that is stable instead of an error row,
        and say so in the message (the ``h`` column holds the step used).
    snap_ts:
        Snap ``controller.Ts`` to the nearest multiple of ``sim.h`` instead of an error
        row, and say so in the message (the ``Ts`` column holds the value used).
    criteria:
        Thresholds of the pass flags.
    """

    auto_step: bool = False
    snap_ts: bool = False
    criteria: PassCriteria = dataclasses.field(default_factory=PassCriteria)

    def to_config(self) -> dict[str, Any]:
        return {
            "auto_step": self.auto_step,
            "snap_ts": self.snap_ts,
            "criteria": dataclasses.asdict(self.criteria),
        }


# ----------------------------------------------------------------------------- columns
@dataclasses.dataclass(frozen=True)
class Column:
    """Name, unit and meaning of an output column."""

    name: str
    unit: str
    doc: str


#: Metric columns of every row (NaN where a metric does not apply or the run did not complete).
METRIC_COLUMNS: tuple[Column, ...] = (
    Column("rms_e1", "m", "RMS of e1 = x − x_ref over the run"),
    Column("max_abs_e1", "m", "max |e1|"),
    Column("ss_abs_e1", "m", "worst steady-state |e1|: max over rest windows of max |e1| in their last half"),
    Column("overshoot", "m", "largest overshoot beyond a move's target (claim 2)"),
    Column("max_abs_S", "m/s^2", "max |S| of the sliding surface"),
    Column("max_abs_S_pre", "m/s^2", "max |S| before the disturbance onset (the whole run without one)"),
    Column("time_outside_layer", "s", "time with |S| > phi"),
    Column("recovery_time", "s", "time after the disturbance onset until |e1| stays below its pre-step level"),
    Column("peak_abs_e1_dist", "m", "max |e1| after the disturbance onset"),
    Column("u_total_variation", "V", "sum |Δu| (chattering)"),
)
#: Pass flags: 1 = holds, 0 = fails (always 0 for a run that did not complete), NaN = does not apply.
FLAG_COLUMNS: tuple[Column, ...] = (
    Column("pass_in_layer", "-", "claim 3: |S| <= phi until the disturbance onset (SMC laws only)"),
    Column("pass_steady_state", "-", "claim 1: worst steady-state |e1| <= criteria.ss_limit"),
    Column(
        "pass_recovery", "-",
        "claim 4: settled before the step (pre-step |e1| <= criteria.ss_limit) and recovery_time <= "
        "criteria.recovery_limit (with a disturbance)",
    ),
    Column("pass", "-", "completed and every applicable flag holds"),
)
STATE_COLUMNS: tuple[Column, ...] = (
    Column("h", "s", "integration step used"),
    Column("Ts", "s", "controller sample time used"),
    Column("status", "-", "completed | diverged | error | exception"),
    Column("message", "-", "how the run ended, and any adjustment made to it"),
)
OUTPUT_COLUMNS: tuple[Column, ...] = STATE_COLUMNS + METRIC_COLUMNS + FLAG_COLUMNS
_STR_OUTPUTS = ("status", "message")


# ----------------------------------------------------------------------------- table
_KIND_INT, _KIND_FLOAT, _KIND_STR = "int", "float", "str"


def _kind(arr: np.ndarray) -> str:
    if arr.dtype.kind in "iu":
        return _KIND_INT
    if arr.dtype.kind in "fb":
        return _KIND_FLOAT
    return _KIND_STR


def _as_column(values: Any, kind: str | None = None) -> np.ndarray:
    """A read-only 1-D column of int64, float64 or str."""
    if kind == _KIND_STR:
        arr = np.asarray([str(v) for v in values], dtype=np.str_)
    elif kind == _KIND_INT:
        arr = np.asarray(values, dtype=np.int64)
    elif kind == _KIND_FLOAT:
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
    if kind == _KIND_FLOAT:
        return repr(float(value))  # shortest repr that reads back to the same double
    if kind == _KIND_INT:
        return str(int(value))
    return str(value)


def _parse_cell(text: str, kind: str) -> Any:
    if kind == _KIND_FLOAT:
        return float(text)
    if kind == _KIND_INT:
        return int(text)
    return text


def _infer_kind(cells: Sequence[str]) -> str:
    for kind, parse in ((_KIND_INT, int), (_KIND_FLOAT, float)):
        try:
            for c in cells:
                parse(c)
        except ValueError:
            continue
        return kind
    return _KIND_STR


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
        cols = {str(k): _as_column(v) for k, v in self.columns.items()}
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

    def select(self, mask: np.ndarray) -> BatchTable:
        """The rows where ``mask`` is true (or at the given indices)."""
        return BatchTable({k: v[mask] for k, v in self.columns.items()}, self.units, self.meta)

    def equals(self, other: BatchTable) -> bool:
        """Bit-identical columns (names, order, kinds and every value, NaN included)."""
        if self.names != other.names:
            return False
        for k, a in self.columns.items():
            b = other.columns[k]
            if _kind(a) != _kind(b) or a.shape != b.shape:
                return False
            if _kind(a) == _KIND_STR:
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
        return cls._from_lines(lines, kinds, units)

    @classmethod
    def _from_lines(
        cls, lines: Iterable[str], kinds: Mapping[str, str] | None, units: Mapping[str, str] | None
    ) -> BatchTable:
        rows = list(csv.reader(lines))
        if not rows:
            raise ValueError("empty table file")
        header, body = rows[0], rows[1:]
        cols: dict[str, np.ndarray] = {}
        for j, name in enumerate(header):
            cells = [r[j] for r in body]
            kind = (kinds or {}).get(name) or _infer_kind(cells)
            cols[name] = _as_column([_parse_cell(c, kind) for c in cells], kind)
        return cls(cols, units or {})

    def to_parquet(self, path: str | Path) -> None:
        """Write the table as Parquet atomically (needs pyarrow: ``pip install ehservo[parquet]``)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        schema_meta = {"ehservo.units": json.dumps(dict(self.units))}
        table = pa.Table.from_pydict({k: v for k, v in self.columns.items()}).replace_schema_metadata(schema_meta)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
        os.close(fd)
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, p)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)

    def to_dataframe(self) -> Any:
        """The table as a pandas DataFrame (pandas must be installed; it is not a dependency)."""
        import pandas as pd

        return pd.DataFrame({k: v for k, v in self.columns.items()})


def parquet_available() -> bool:
    """Whether pyarrow is importable (then batch outputs include ``table.parquet``)."""
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


# ----------------------------------------------------------------------------- scenarios
@dataclasses.dataclass(frozen=True)
class BaseSpec:
    """The base scenario of a batch, as data that pickles cheaply and hashes stably.

    Attributes
    ----------
    table:
        The scenario's TOML table with ``--set`` overrides already applied.
    source:
        Where it came from (``builtin:paper-disturbance`` or a path).
    """

    table: Mapping[str, Any]
    source: str

    @classmethod
    def load(cls, scenario: str | Path, sets: Iterable[str] = ()) -> BaseSpec:
        """A built-in scenario name or a scenario file, with ``key=value`` overrides (``--set``)."""
        table, source = read_scenario_table(scenario)
        base = cls(apply_overrides(table, list(sets)), source)
        base.scenario()  # validate now: a bad base is a usage error, not N error rows
        return base

    def with_values(self, values: Mapping[str, Any]) -> BaseSpec:
        """A copy with dotted-key values set in the table (values as Python objects)."""
        table = copy.deepcopy(dict(self.table))
        for key, value in values.items():
            if key.split(".")[0] not in TABLES:
                raise unknown_key_error("", key.split(".")[0], TABLES)
            set_dotted(table, key, value)
        return BaseSpec(table, self.source)

    @functools.cached_property
    def digest(self) -> str:
        """SHA-256 of the table and source (stable across processes and runs)."""
        return _digest({"table": self.table, "source": self.source})

    def scenario(self) -> Scenario:
        """The validated :class:`Scenario` (cached per process)."""
        cached = _BASE_CACHE.get(self.digest)
        if cached is None:
            cached = scenario_from_table(self.table, self.source)
            _BASE_CACHE[self.digest] = cached
        return cached


# Per-process memo of base scenarios, so a worker builds its base once, not once per chunk.
_BASE_CACHE: dict[str, Scenario] = {}


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# Overrides that only replace plant, design, controller or sim values can be applied to the
# already-built base scenario; anything else (reference, disturbance, a parameter file,
# sim.x0 feeding a default reference) rebuilds the scenario from its table.
_FAST_TABLES = ("plant", "design", "controller", "sim")


def _fast_path_ok(table: Mapping[str, Any], overrides: Mapping[str, Any]) -> bool:
    for key in overrides:
        parts = key.split(".")
        if len(parts) != 2 or parts[0] not in _FAST_TABLES or parts[1] == "file":
            return False
        if key == "sim.x0" and "reference" not in table:
            return False
    return True


def variant_scenario(base: BaseSpec, overrides: Mapping[str, Any]) -> Scenario:
    """The scenario of one variant: the base with dotted-key overrides, validated strictly.

    By definition this equals ``scenario_from_table(table with overrides set)`` — the same
    as ``ehservo run BASE --set key=value ...``; a ``plant.*`` override therefore changes the
    design model too unless ``design.*`` pins it (as :mod:`ehservo.montecarlo` does). For
    the common keys the override is applied to the cached base scenario directly, which
    is ~10× cheaper than rebuilding it and gives the same scenario (tested).

    Parameters
    ----------
    base:
        The base scenario.
    overrides:
        Dotted key → value, e.g. ``{"plant.k_v": 4e-5}``.

    Returns
    -------
    Scenario
        The validated variant; raises :class:`ConfigError` naming the key of a bad value.
    """
    if not overrides:
        return base.scenario()
    table = base.table
    if not _fast_path_ok(table, overrides):
        return scenario_from_table(base.with_values(overrides).table, base.source)
    sc = base.scenario()
    groups: dict[str, dict[str, Any]] = {t: {} for t in _FAST_TABLES}
    for key, value in overrides.items():
        top, name = key.split(".")
        groups[top][name] = value
    sim = sc.sim
    if groups["sim"]:
        from ehservo.config import from_mapping

        sim = from_mapping(SimConfig, {**table.get("sim", {}), **groups["sim"]}, "sim")
    plant = sc.plant.with_overrides(groups["plant"]) if groups["plant"] else sc.plant
    design = sc.design
    if groups["plant"] or groups["design"]:
        design = plant.with_overrides({**table.get("design", {}), **groups["design"]})
    controller = sc.controller
    if groups["controller"]:
        controller = ControllerSpec.from_config({**table.get("controller", {}), **groups["controller"]})
    return dataclasses.replace(sc, plant=plant, design=design, controller=controller, sim=sim)


def known_keys(base: BaseSpec) -> dict[str, set[str]]:
    """Valid second-level keys of each scenario table, for checking ``--vary``/``--grid`` keys early."""
    sc = base.scenario()
    cfg = sc.resolved_config()
    controller: set[str] = {"type"}
    for ctype in CONTROLLER_TYPES:
        controller |= set(ControllerSpec.from_config({"type": ctype}).to_config())
    symbols = set(PlantParams.symbols())
    return {
        "plant": symbols,
        "design": symbols,
        "sim": {i.key for i in fields_of(SimConfig)},
        "controller": controller,
        "reference": set(cfg["reference"]) | set(base.table.get("reference", {})),
        "disturbance": set(cfg["disturbance"]) | set(base.table.get("disturbance", {})),
        "scenario": {"name", "description"},
    }


def check_keys(base: BaseSpec, keys: Iterable[str]) -> None:
    """Raise :class:`ConfigError` naming the first key that no scenario table has (with a suggestion)."""
    valid = known_keys(base)
    for key in keys:
        parts = key.split(".")
        if parts[0] not in valid:
            raise unknown_key_error("", parts[0], valid)
        if len(parts) != 2:
            raise ConfigError(key, "must be a table and a key, e.g. plant.k_v or controller.Ts")
        if parts[1] not in valid[parts[0]]:
            raise unknown_key_error(parts[0], parts[1], valid[parts[0]])


# ----------------------------------------------------------------------------- one run
def _adjusted(sc: Scenario, options: RunOptions) -> tuple[Scenario, list[str]]:
    """Apply ``snap_ts`` and ``auto_step`` to a variant; notes say what changed."""
    notes: list[str] = []
    h = sc.sim.h
    if options.snap_ts:
        Ts = sc.controller.sampling.Ts
        n = max(1, round(Ts / h))
        if abs(n * h - Ts) > GRID_RTOL * Ts:
            snapped = n * h
            controller = ControllerSpec.from_config({**sc.controller.to_config(), "Ts": snapped})
            sc = dataclasses.replace(sc, controller=controller)
            notes.append(f"controller.Ts snapped from {Ts:.6g} to {snapped:.6g} s (a multiple of sim.h = {h:g} s)")
    if options.auto_step and unstable_mode(sc.plant.vector(), h, sc.sim.method) is not None:
        h_max, mode = max_stable_step(sc.plant.vector(), sc.sim.method)
        if h > h_max:
            Ts = sc.controller.sampling.Ts
            n = math.ceil(Ts / h_max)  # the largest Ts/n that is stable
            if n > MAX_STEP_REFINEMENT * ticks_per_sample(Ts, h):
                raise ConfigError("sim.h", f"would need Ts/{n} for stability on the {mode} mode; refusing")
            sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, h=Ts / n))
            notes.append(f"sim.h reduced from {h:g} to {Ts / n:.6g} s (Ts/{n}) for integrator stability ({mode} mode)")
    return sc, notes


def _metric_row(result: Result, sc: Scenario, criteria: PassCriteria) -> dict[str, float]:
    """Metric and flag columns of one completed run, from :func:`ehservo.metrics.summary`."""
    s = summary(result, sc)
    nan = math.nan
    out: dict[str, float] = {c.name: nan for c in METRIC_COLUMNS + FLAG_COLUMNS}
    out["rms_e1"] = s["rms_e1"]
    out["max_abs_e1"] = s["max_abs_e1"]
    ss = [w["max_abs_e1"] for w in s["steady_state"]]
    if ss:
        out["ss_abs_e1"] = max(ss)
    out["overshoot"] = max((o["overshoot"] for o in s["overshoot"]), default=0.0)
    out["u_total_variation"] = s["u_total_variation"]
    onset = s["disturbance"]["onset"] if "disturbance" in s else None
    smc = sc.controller.law(SMCConfig)
    if "sliding" in s and smc is not None:
        out["max_abs_S"] = s["sliding"]["max_abs_S"]
        out["time_outside_layer"] = s["sliding"]["time_outside_layer"]
        S = np.abs(result["S"])
        pre = S[result.t < onset] if onset is not None else S
        out["max_abs_S_pre"] = float(pre.max()) if pre.size else nan
        out["pass_in_layer"] = float(out["max_abs_S_pre"] <= smc.phi)
    if ss:
        out["pass_steady_state"] = float(out["ss_abs_e1"] <= criteria.ss_limit)
    if "disturbance" in s:
        out["recovery_time"] = s["disturbance"]["recovery_time"]
        out["peak_abs_e1_dist"] = s["disturbance"]["peak_abs_e1"]
        # "back below its pre-step level" only means recovery if the run was settled before the step;
        # metrics gives 0 s when the pre-step error already exceeds everything after the onset
        settled = s["disturbance"]["pre_step_level"] <= criteria.ss_limit
        out["pass_recovery"] = float(settled and out["recovery_time"] <= criteria.recovery_limit)
    flags = [out[c.name] for c in FLAG_COLUMNS[:-1] if not math.isnan(out[c.name])]
    out["pass"] = float(all(f == 1.0 for f in flags))
    return out


def _failed_row(status: str, message: str, sc: Scenario | None) -> dict[str, Any]:
    row: dict[str, Any] = {c.name: math.nan for c in OUTPUT_COLUMNS}
    row["status"] = status
    row["message"] = message
    if sc is not None:
        row["h"] = sc.sim.h
        row["Ts"] = sc.controller.sampling.Ts
    if status == STATUS_DIVERGED:
        # the claims fail for a run that blew up; for error rows they were never evaluated
        for c in FLAG_COLUMNS:
            row[c.name] = 0.0
    return row


class _Memo:
    """Wraps a reference (``evaluate``) or disturbance (``force``) and remembers its last table.

    Variants that keep the base's reference and disturbance evaluate them on the same
    time grid in every run (~0.5 ms of the ~1 ms preparation): the memo returns a copy of
    the identical array instead. Used only inside :func:`run_variant`; results are the same.
    """

    def __init__(self, obj: Any, method: str) -> None:
        self.obj = obj
        self.method = method
        self.t: np.ndarray | None = None
        self.value: np.ndarray | None = None

    def __call__(self, t: Any) -> np.ndarray:
        t = np.asarray(t, float)
        if self.t is None or self.value is None or not np.array_equal(t, self.t):
            self.value = np.asarray(getattr(self.obj, self.method)(t), float)
            self.t = t.copy()
        return self.value.copy()

    def __getattr__(self, name: str) -> Any:
        if name in ("evaluate", "force") and name == self.method:
            return self
        return getattr(self.obj, name)


# per-process memos of the base scenarios' reference and disturbance (by base digest)
_INPUT_MEMO: dict[str, tuple[_Memo, _Memo]] = {}


def _inputs(base: BaseSpec, sc: Scenario) -> tuple[Any, Any]:
    """The reference and disturbance to hand to ``prepare``: memoised when they are the base's own."""
    base_sc = base.scenario()
    memo = _INPUT_MEMO.get(base.digest)
    if memo is None:
        memo = (_Memo(base_sc.reference, "evaluate"), _Memo(base_sc.disturbance, "force"))
        _INPUT_MEMO[base.digest] = memo
    ref = memo[0] if sc.reference is base_sc.reference else sc.reference
    dist = memo[1] if sc.disturbance is base_sc.disturbance else sc.disturbance
    return ref, dist


def run_variant(base: BaseSpec, overrides: Mapping[str, Any], options: RunOptions | None = None) -> dict[str, Any]:
    """Run one variant and return its output columns; never raises for a bad variant.

    Parameters
    ----------
    base:
        The base scenario.
    overrides:
        Dotted key → value.
    options:
        How to run it (default :class:`RunOptions`).

    Returns
    -------
    dict
        One value per ``OUTPUT_COLUMNS`` name: ``h``, ``Ts``, ``status``, ``message``,
        the metrics and the pass flags.
    """
    options = options or RunOptions()
    sc: Scenario | None = None
    try:
        sc, notes = _adjusted(variant_scenario(base, overrides), options)
        reference, disturbance = _inputs(base, sc)
        # exactly what engine.simulate does for Scenario.run(), minus recording the config
        run = prepare(sc.plant, sc.controller, reference, disturbance, sc.sim, design=sc.design)
        raw = run_prepared(run)
        if raw.status is not Status.COMPLETED:
            return _failed_row(raw.status.value, "; ".join([raw.message, *notes]), sc)
        result = build_result(raw, sc.controller, {})
        row: dict[str, Any] = {
            "h": sc.sim.h,
            "Ts": sc.controller.sampling.Ts,
            "status": STATUS_COMPLETED,
            "message": "; ".join([raw.message, *notes]),
        }
        row.update(_metric_row(result, sc, options.criteria))
        return row
    except EhservoError as exc:
        return _failed_row(STATUS_ERROR, str(exc), sc)
    except Exception as exc:  # a bug must not cost the other 9 999 runs; the row says what happened
        return _failed_row(STATUS_EXCEPTION, f"{type(exc).__name__}: {exc}", sc)


def replay_variant(base: BaseSpec, overrides: Mapping[str, Any], options: RunOptions | None = None) -> Result:
    """The full :class:`Result` (all signals, resolved configuration) of one variant.

    Runs through :meth:`Scenario.run`, the single-run path; its metrics equal the batch
    row's exactly (tested). Raises :class:`EhservoError` for a bad variant.

    Parameters
    ----------
    base, overrides, options:
        As for :func:`run_variant`.

    Returns
    -------
    Result
        Every signal of the run and its resolved configuration.
    """
    sc, notes = _adjusted(variant_scenario(base, overrides), options or RunOptions())
    result = sc.run()
    if notes:
        meta = dict(result.meta)
        meta["message"] = "; ".join([result.message, *notes])
        result = Result(result.signals, result.units, meta)
    return result


def variant_metrics(
    result: Result, base: BaseSpec, overrides: Mapping[str, Any], options: RunOptions
) -> dict[str, Any]:
    """The metric and flag columns of a replayed result, computed as the batch computes them."""
    sc, _ = _adjusted(variant_scenario(base, overrides), options)
    return _metric_row(result, sc, options.criteria)


# ----------------------------------------------------------------------------- chunks
@dataclasses.dataclass(frozen=True)
class ChunkTask:
    """One unit of work: consecutive rows of a batch."""

    chunk: int
    base: BaseSpec
    indices: tuple[int, ...]
    overrides: tuple[Mapping[str, Any], ...]
    options: RunOptions
    digest: str


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with one BLAS thread (threadpoolctl), then restore the previous counts.

    The batch's parallelism is its worker processes. OpenBLAS threads busy-wait after
    each call, and ``prepare`` makes a few tiny LAPACK calls: with the default thread
    count they spin on the cores the workers need, measured at 2.5x the cost of a run
    on 2 cores.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def run_chunk(task: ChunkTask) -> tuple[int, dict[str, list[Any]]]:
    """Run every variant of a chunk (in a worker); returns the chunk number and its output columns."""
    out: dict[str, list[Any]] = {c.name: [] for c in OUTPUT_COLUMNS}
    with single_threaded_blas():
        for ov in task.overrides:
            row = run_variant(task.base, ov, task.options)
            for c in OUTPUT_COLUMNS:
                out[c.name].append(row[c.name])
    return task.chunk, out


def warm_up() -> None:
    """Compile (first time) or load (cached) every kernel with a very short default run.

    The kernels' types do not depend on parameter values, so one tiny run warms them
    for every variant.
    """
    from ehservo.controllers.composite import SamplingConfig

    simulate(sim=SimConfig(t_end=WARM_SAMPLES * SamplingConfig().Ts))


class ChunkStore:
    """Finished chunks on disk (``DIR/chunk_00012.csv``), each tagged with its task hash."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory

    def path(self, chunk: int) -> Path:
        return self.directory / f"chunk_{chunk:05d}.csv"

    def load(self, task: ChunkTask) -> BatchTable | None:
        """The chunk's rows if a file for exactly this task exists, else None (corrupt = absent)."""
        p = self.path(task.chunk)
        try:
            with p.open(encoding="utf-8", newline="") as fh:
                head = fh.readline().rstrip("\n")
                kinds_line = fh.readline().rstrip("\n")
                rest = fh.readlines()
        except FileNotFoundError:
            return None
        if head != f"{CHUNK_MAGIC} {task.digest}" or not kinds_line.startswith("# kinds "):
            return None
        try:
            kinds = json.loads(kinds_line[len("# kinds ") :])
            table = BatchTable._from_lines(rest, kinds, None)
        except (ValueError, IndexError, json.JSONDecodeError):
            return None
        if len(table) != len(task.indices) or table["index"].tolist() != list(task.indices):
            return None
        return table

    def save(self, task: ChunkTask, table: BatchTable) -> None:
        header = f"{CHUNK_MAGIC} {task.digest}\n# kinds {json.dumps(table.kinds())}\n"
        write_files_atomically(self.directory, {self.path(task.chunk).name: header + table.csv_text()})


# ----------------------------------------------------------------------------- executors
class Executor(Protocol):
    """Runs chunk tasks somewhere and yields their results as they finish."""

    def map_chunks(self, tasks: Sequence[ChunkTask]) -> Iterator[tuple[int, dict[str, list[Any]]]]: ...


def _worker_init() -> None:
    # a spawned worker loads the cached kernels once, before its first chunk
    warm_up()


@dataclasses.dataclass
class LocalExecutor:
    """Chunks on a local process pool (``workers`` = 1: in this process).

    The pool forks when the parent has a single thread (workers then inherit the warm
    kernels) and spawns otherwise (forking a multi-threaded process can deadlock).
    """

    workers: int = 1
    start_method: str | None = None

    def map_chunks(self, tasks: Sequence[ChunkTask]) -> Iterator[tuple[int, dict[str, list[Any]]]]:
        if self.workers <= 1 or len(tasks) <= 1:
            for task in tasks:
                yield run_chunk(task)
            return
        method = self.start_method
        if method is None:
            single = threading.active_count() == 1
            method = "fork" if single and "fork" in multiprocessing.get_all_start_methods() else "spawn"
        ctx = multiprocessing.get_context(method)
        init = None if method == "fork" else _worker_init
        n_proc = min(self.workers, len(tasks))
        pool = concurrent.futures.ProcessPoolExecutor(max_workers=n_proc, mp_context=ctx, initializer=init)
        try:
            futures = [pool.submit(run_chunk, t) for t in tasks]
            for fut in concurrent.futures.as_completed(futures):
                yield fut.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@dataclasses.dataclass
class DaskExecutor:
    """Chunks on a Dask ``distributed`` cluster: ``client.map`` over chunks, results as they complete.

    ``address`` is a scheduler address (``tcp://host:port``) or an existing ``Client``.
    The scheduler reschedules the chunk of a worker that dies; a chunk is only lost if
    it kills workers repeatedly (Dask's ``allowed-failures``, default 3).
    """

    address: Any

    def map_chunks(self, tasks: Sequence[ChunkTask]) -> Iterator[tuple[int, dict[str, list[Any]]]]:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise ConfigError("--dask", "needs the distributed package: pip install 'ehservo[dask]'") from None
        own = not isinstance(self.address, Client)
        if own:
            try:
                client = Client(self.address, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError("--dask", f"cannot connect to the scheduler at {self.address!r}: {exc}") from None
        else:
            client = self.address
        try:
            if not tasks:
                return
            # keys from the task hash: unique per chunk content, so retries and repeated
            # submissions of identical work are recognised by the scheduler
            keys = [f"ehservo-chunk-{t.chunk:05d}-{t.digest[:16]}" for t in tasks]
            futures = client.map(run_chunk, list(tasks), key=keys, pure=False)
            for fut in as_completed(futures):
                result = fut.result()
                fut.release()
                yield result
        finally:
            if own:
                client.close()


# ----------------------------------------------------------------------------- progress
class Progress:
    """A one-line text progress bar on a stream (stderr by default); no dependency."""

    def __init__(self, total: int, label: str, stream: IO[str] | None = None, enabled: bool = True) -> None:
        self.total = total
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.done = 0
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, n: int) -> None:
        self.done += n
        if self.done == 0 and not self._tty:
            return  # a log line saying "0 done" says nothing
        now = time.perf_counter()
        interval = PROGRESS_TTY_INTERVAL if self._tty else PROGRESS_LOG_INTERVAL
        if self.enabled and (now - self._last >= interval or self.done >= self.total):
            self._last = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        width = 30
        frac = self.done / self.total if self.total else 1.0
        elapsed = now - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        eta_text = f"{eta:4.0f} s" if math.isfinite(eta) else "   ? s"
        line = f"{self.label} [{bar}] {self.done}/{self.total} runs, {rate:6.1f} runs/s, ETA {eta_text}"
        self.stream.write(("\r" + line) if self._tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()


# ----------------------------------------------------------------------------- the batch
def default_chunk_size(n: int) -> int:
    """Rows per chunk: about ``TARGET_CHUNKS`` chunks, at most ``MAX_DEFAULT_CHUNK`` rows each."""
    return max(1, min(MAX_DEFAULT_CHUNK, math.ceil(n / TARGET_CHUNKS)))


def _override_columns(variants: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """One column per override key (union over variants): float if every value is a number, else str."""
    keys = list(dict.fromkeys(k for v in variants for k in v))
    cols: dict[str, np.ndarray] = {}
    for key in keys:
        values = [v.get(key) for v in variants]
        numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in values if x is not None)
        if numeric:
            cols[key] = _as_column([math.nan if x is None else float(x) for x in values], _KIND_FLOAT)
        else:
            cols[key] = _as_column(["" if x is None else x for x in values], _KIND_STR)
    return cols


def _override_units(keys: Iterable[str]) -> dict[str, str]:
    units: dict[str, str] = {}
    for key in keys:
        top, _, name = key.partition(".")
        try:
            if top in ("plant", "design"):
                units[key] = PlantParams.field_info(name).unit
            elif top == "sim":
                units[key] = {i.key: i.unit for i in fields_of(SimConfig)}[name]
            elif key == "controller.Ts":
                units[key] = "s"
        except (ConfigError, KeyError):
            continue
    return units


@dataclasses.dataclass(frozen=True)
class BatchStats:
    """How a batch was executed (not part of the results: differs between a run and its resume)."""

    chunks: int
    computed: int
    reused: int
    wall_time: float


def run_batch(
    base: BaseSpec | str | Path,
    variants: Sequence[Mapping[str, Any]],
    *,
    sets: Iterable[str] = (),
    inputs: Mapping[str, Sequence[Any]] | None = None,
    input_units: Mapping[str, str] | None = None,
    options: RunOptions | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    out_dir: str | Path | None = None,
    dask: Any = None,
    progress: bool | Progress = False,
    meta: Mapping[str, Any] | None = None,
    start_method: str | None = None,
) -> BatchTable:
    """Run N variants of a scenario and return one table row per run.

    Parameters
    ----------
    base:
        The base scenario: a :class:`BaseSpec`, a built-in scenario name or a file.
    variants:
        Per-run overrides by dotted key, e.g. ``[{"plant.k_v": 4e-5}, {"controller.K": 3000}]``.
    sets:
        ``key=value`` overrides applied to the base first (``--set``; only with a name or path).
    inputs:
        Extra per-row columns recorded before the override columns (e.g. seeds).
    input_units:
        Units of the ``inputs`` columns.
    options:
        How each variant runs (:class:`RunOptions`).
    workers:
        Local processes (default: the CPU count); ignored with ``dask``.
    chunk_size:
        Rows per chunk (default :func:`default_chunk_size`); resuming needs the same value.
    out_dir:
        Persist finished chunks in ``out_dir/chunks`` and resume from them.
    dask:
        A Dask scheduler address or ``distributed.Client``: run the chunks there.
    progress:
        Show a progress bar on stderr (or use the given :class:`Progress`).
    meta:
        Extra provenance to record in the table's ``meta``.
    start_method:
        Local pool's multiprocessing start method (default: fork from a single-threaded
        parent, else spawn).

    Returns
    -------
    BatchTable
        Columns ``index``, the ``inputs``, one per override key, then ``OUTPUT_COLUMNS``;
        ``meta["stats"]`` is a :class:`BatchStats` (as a dict).
    """
    t0 = time.perf_counter()
    if not isinstance(base, BaseSpec):
        base = BaseSpec.load(base, sets)
    elif list(sets):
        raise ValueError("sets= applies to a scenario name or path; put them in the BaseSpec instead")
    options = options or RunOptions()
    n = len(variants)
    if n == 0:
        raise ConfigError("--n", "a batch needs at least one run")
    inputs = dict(inputs or {})
    for name, col in inputs.items():
        if len(col) != n:
            raise ValueError(f"input column {name!r} has {len(col)} values for {n} variants")
    size = chunk_size or default_chunk_size(n)
    if size < 1:
        raise ConfigError("--chunk-size", f"must be an integer >= 1, got {size}")
    variants = [dict(v) for v in variants]

    in_cols: dict[str, np.ndarray] = {"index": _as_column(np.arange(n), _KIND_INT)}
    in_cols.update({k: _as_column(v) for k, v in inputs.items()})
    for k, v in _override_columns(variants).items():
        in_cols.setdefault(k, v)
    units = {**_override_units(in_cols), **dict(input_units or {}), **{c.name: c.unit for c in OUTPUT_COLUMNS}}

    # every task is hashed from what determines its rows, so stored chunks are reused only for identical work
    common = {"version": __version__, "base": base.digest, "options": options.to_config()}
    tasks = []
    for number, i0 in enumerate(range(0, n, size)):
        idx = tuple(range(i0, min(i0 + size, n)))
        rows_in = [{k: in_cols[k][i].item() for k in in_cols} for i in idx]
        digest = _digest({**common, "rows": rows_in, "overrides": [variants[i] for i in idx]})
        tasks.append(ChunkTask(number, base, idx, tuple(variants[i] for i in idx), options, digest))

    store = ChunkStore(Path(out_dir) / "chunks") if out_dir is not None else None
    if store is not None:
        # for people, not for resuming (each chunk carries its own hash): what these chunks are
        manifest = {**common, "source": base.source, "n": n, "chunk_size": size,
                    "chunks": {t.chunk: t.digest for t in tasks}, **dict(meta or {})}
        write_files_atomically(store.directory, {"manifest.json": summary_json(manifest)})
    parts: dict[int, BatchTable] = {}
    todo: list[ChunkTask] = []
    for task in tasks:
        stored = store.load(task) if store is not None else None
        if stored is not None:
            parts[task.chunk] = stored
        else:
            todo.append(task)

    bar = progress if isinstance(progress, Progress) else Progress(n, "batch", enabled=bool(progress))
    bar.update(sum(len(t) for t in parts.values()))
    n_workers = workers or os.cpu_count() or 1
    executor: Executor = DaskExecutor(dask) if dask is not None else LocalExecutor(n_workers, start_method)
    if todo and (dask is not None or (n_workers > 1 and len(todo) > 1)):
        warm_up()  # compile or load the kernels here, so workers find them in the on-disk cache
    by_chunk = {t.chunk: t for t in tasks}
    try:
        for chunk, out in executor.map_chunks(todo):
            task = by_chunk[chunk]
            cols = {k: v[list(task.indices)] for k, v in in_cols.items()}
            for c in OUTPUT_COLUMNS:
                cols[c.name] = _as_column(out[c.name], _KIND_STR if c.name in _STR_OUTPUTS else _KIND_FLOAT)
            part = BatchTable(cols, units)
            if store is not None:
                store.save(task, part)
            parts[chunk] = part
            bar.update(len(task.indices))
    finally:
        bar.close()
    stats = BatchStats(len(tasks), len(todo), len(tasks) - len(todo), time.perf_counter() - t0)
    record = {
        "ehservo_version": __version__,
        "base": {"source": base.source, "table": base.table},
        "options": options.to_config(),
        "chunk_size": size,
        "stats": dataclasses.asdict(stats),
        **dict(meta or {}),
    }
    table = BatchTable.concat([parts[c] for c in sorted(parts)], meta=record)
    return BatchTable(table.columns, units, record)


def status_counts(table: BatchTable) -> dict[str, int]:
    """Rows per status (every status listed, zeros included)."""
    status = table["status"]
    return {s: int(np.sum(status == s)) for s in STATUSES}


def write_outputs(out_dir: Path, table: BatchTable, files: Mapping[str, str | bytes]) -> list[Path]:
    """Write ``table.csv`` (+ ``table.parquet`` when pyarrow is installed) and other files atomically."""
    written = []
    write_files_atomically(out_dir, {"table.csv": table.csv_text(), **files})
    written.append(out_dir / "table.csv")
    written.extend(out_dir / name for name in files)
    if parquet_available():
        table.to_parquet(out_dir / "table.parquet")
        written.append(out_dir / "table.parquet")
    return written


def summary_json(obj: Mapping[str, Any]) -> str:
    """JSON text of a summary (NaN/inf → null, numpy types converted)."""
    return json.dumps(to_jsonable(obj), indent=2) + "\n"


# ----------------------------------------------------------------------------- CLI
def add_common_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments shared by ``montecarlo`` and ``sweep``."""
    p.add_argument("scenario", help="built-in scenario name (see 'ehservo scenarios') or a TOML file")
    p.add_argument("--out", required=True, help="output directory (finished chunks are kept in OUT/chunks)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of the base scenario")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    p.add_argument("--chunk-size", type=int, default=None, help="runs per chunk (default: ~N/32, at most 50)")
    p.add_argument("--dask", metavar="ADDRESS", default=None, help="run on a Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def check_workers(workers: int | None) -> None:
    if workers is not None and workers < 1:
        raise ConfigError("--workers", f"must be an integer >= 1, got {workers}")


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``montecarlo`` and ``sweep`` to the ``ehservo`` command line (called by :mod:`ehservo.cli`)."""
    from ehservo import montecarlo, sweep

    montecarlo.add_cli(sub)
    sweep.add_cli(sub)

