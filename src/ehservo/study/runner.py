"""Batches of scenario variants: many runs, compiled and in parallel, one table row each.

A *variant* is the base :class:`~ehservo.scenario.Scenario` with per-run overrides by
dotted key, the same keys as ``--set`` (``{"plant.k_v": 4e-5, "controller.smc.K": 3000}``),
built by ``base.with_overrides(overrides)`` — the one scenario builder, so a variant
means exactly what ``ehservo run BASE --set ...`` means: ``plant.*`` changes the
simulated plant only, ``design.*`` the model the controller is designed on.

:func:`run_batch` runs N variants and returns a :class:`~ehservo.study.table.BatchTable`:
one row per run with its index, the overridden values, the run's step, sample time,
status and message, every registered scalar metric
(:data:`ehservo.analysis.metrics.METRICS`), one column per diagnostic
(:func:`ehservo.analysis.diagnostics.diagnostic_columns`) and the claim-style pass
flags (thresholds: :class:`ehservo.analysis.claims.PassCriteria`). Every run goes
through the single-run code (:func:`ehservo.sim.engine.prepare` →
:func:`~ehservo.sim.engine.run_prepared` → :func:`~ehservo.sim.engine.build_result`);
metrics are computed where the run happened, so a batch of 10 000 runs never holds more
than one run's signals per worker. Variants run as lanes of one compiled call are judged
inside the kernel while it runs (:mod:`ehservo.analysis.online`: no full log, the same row
bit for bit; ``EHSERVO_POST_HOC=1`` judges them from the log instead).

Execution (:mod:`ehservo.study.execution`): rows are cut into chunks; chunks run here,
on a local process pool or on a Dask cluster, and with ``out_dir`` each finished chunk
is stored (``out_dir/chunks``) with a hash of everything it depends on, so an
interrupted batch resumes where it stopped. A row depends only on its own variant,
never on the worker or the chunking, so the table is bit-identical for any number of
workers.

Statuses
--------
``completed``; ``diverged`` (the engine stopped a blown-up run); ``error`` (the variant
raised :class:`~ehservo.errors.EhservoError`, e.g. an out-of-range value or a ``Ts``
that is not a multiple of ``h``: the message names the key); ``exception`` (any other
exception: a bug, reported with its type). None of them stops the batch; Ctrl-C does
(it is never turned into a row).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import hashlib
import json
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo.analysis import online
from ehservo.analysis.claims import PassCriteria
from ehservo.analysis.context import RunContext
from ehservo.analysis.diagnostics import DIAGNOSTIC_COLUMNS, diagnose, diagnostic_columns
from ehservo.analysis.metrics import METRICS, recovery_time, scalar_metrics
from ehservo.config.fields import fields_of
from ehservo.control.base import law_class
from ehservo.control.composite import SamplingConfig
from ehservo.errors import ConfigError, EhservoError
from ehservo.scenario import Scenario, load_scenario
from ehservo.sim.engine import (
    GRID_RTOL,
    Lane,
    PreparedRun,
    RawRun,
    SimConfig,
    build_result,
    lane_of,
    lanes_supported,
    max_stable_step,
    prepare,
    run_lanes,
    run_prepared,
    ticks_per_sample,
    unstable_mode,
)
from ehservo.sim.result import Result, Status, to_jsonable
from ehservo.study.execution import (
    ChunkOutput,
    ChunkStore,
    ChunkTask,
    DaskExecutor,
    Executor,
    LocalExecutor,
    Progress,
    StudyLock,
    WorkerDied,
    check_chunk_size,
    check_workers,
    cpu_count,
    dask_client,
    default_chunk_size,
    single_threaded_blas,
    warm_up,
)
from ehservo.study.table import KIND_FLOAT, KIND_INT, KIND_STR, BatchTable, Column, as_column

__all__ = [
    "DIAG_COLUMNS",
    "FLAG_COLUMNS",
    "MAX_ROWS",
    "STATE_COLUMNS",
    "STATUSES",
    "BaseSpec",
    "BatchStats",
    "PassCriteria",
    "RunOptions",
    "check_base",
    "check_keys",
    "check_rows",
    "metric_columns",
    "metric_row",
    "output_columns",
    "parse_count",
    "replay_variant",
    "run_batch",
    "run_chunk",
    "run_variant",
    "run_variants",
    "summary_json",
]

STATUS_COMPLETED = Status.COMPLETED.value
STATUS_DIVERGED = Status.DIVERGED.value
STATUS_ERROR = "error"
STATUS_EXCEPTION = "exception"
#: Every status a row can have.
STATUSES = (STATUS_COMPLETED, STATUS_DIVERGED, STATUS_ERROR, STATUS_EXCEPTION)

#: Most rows of one study. The table is built in memory (~60 columns of 8 bytes: 5 GB
#: at this size) and every row is a simulation of milliseconds to seconds, so more is
#: a typo (``--n 1e9``) rather than a plan; split a larger study into several.
MAX_ROWS = 10_000_000
#: set to 1 to run every variant on its own prepared run (no lanes; for benchmarks and bisecting)
NO_LANES_ENV = "EHSERVO_NO_LANES"
#: set to 1 to judge every row after its run from the full log (no in-kernel judging; for benchmarks and tests)
POST_HOC_ENV = "EHSERVO_POST_HOC"
#: auto step: try Ts/(n_sub+1), Ts/(n_sub+2), ... down to Ts/(this multiple of n_sub)
MAX_STEP_REFINEMENT = 16


# ----------------------------------------------------------------------------- options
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
        Thresholds of the pass flags (defaults: the paper's claims, :mod:`ehservo.analysis.claims`).
    """

    auto_step: bool = False
    snap_ts: bool = False
    criteria: PassCriteria = dataclasses.field(default_factory=PassCriteria)

    def to_config(self) -> dict[str, Any]:
        return {"auto_step": self.auto_step, "snap_ts": self.snap_ts, "criteria": dataclasses.asdict(self.criteria)}

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], default_auto_step: bool = False) -> RunOptions:
        """Inverse of :meth:`to_config` (e.g. from ``summary.json``)."""
        return cls(
            auto_step=bool(cfg.get("auto_step", default_auto_step)),
            snap_ts=bool(cfg.get("snap_ts", False)),
            criteria=PassCriteria(**cfg.get("criteria", {})),
        )


# ----------------------------------------------------------------------------- columns
STATE_COLUMNS: tuple[Column, ...] = (
    Column("h", "s", "integration step used"),
    Column("Ts", "s", "controller sample time used"),
    Column("status", "-", "completed | diverged | error | exception"),
    Column("message", "-", "how the run ended, and any adjustment made to it"),
)
#: Pass flags: 1 = holds, 0 = fails (always 0 for a run that diverged), NaN = does not apply.
FLAG_COLUMNS: tuple[Column, ...] = (
    Column(
        "pass_in_layer", "-", "claim 3: max |S| before the disturbance onset <= the controller's boundary layer phi"
    ),
    Column("pass_steady_state", "-", "claim 1: worst steady-state |e1| <= criteria.ss_limit"),
    Column(
        "pass_recovery", "-",
        "claim 4: settled before the step (pre-step |e1| <= criteria.ss_limit) and recovery_time <= "
        "criteria.recovery_limit (with a disturbance)",
    ),
    Column("pass", "-", "completed and every applicable flag holds"),
)
#: One numeric column per diagnostic code (NaN where it did not fire).
DIAG_COLUMNS: tuple[Column, ...] = tuple(Column(*c) for c in DIAGNOSTIC_COLUMNS)
_STR_OUTPUTS = ("status", "message")


def metric_columns() -> tuple[Column, ...]:
    """One column per registered scalar metric (:data:`ehservo.analysis.metrics.METRICS`), in registry order."""
    return tuple(Column(m.name, m.unit, m.doc) for m in METRICS.values())


def output_columns() -> tuple[Column, ...]:
    """Every output column of a row: state, metrics, pass flags, diagnostics."""
    return STATE_COLUMNS + metric_columns() + FLAG_COLUMNS + DIAG_COLUMNS


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def summary_json(obj: Mapping[str, Any]) -> str:
    """JSON text of a summary (NaN/inf → null, numpy types converted)."""
    return json.dumps(to_jsonable(obj), indent=2) + "\n"


# ----------------------------------------------------------------------------- sizes
def check_rows(n: int, key: str) -> None:
    """Refuse a study of more than :data:`MAX_ROWS` rows (ConfigError naming ``key`` and the limit)."""
    if n > MAX_ROWS:
        raise ConfigError(
            key, f"{n:,} runs is more than the {MAX_ROWS:,} one study may have (MAX_ROWS); split it into several"
        )


def _integer(text: Any) -> int | None:
    """``text`` as an integer (``"100"``, ``"1e4"``), or None if it is not one."""
    try:
        return int(str(text))
    except ValueError:
        pass
    try:
        value = float(str(text))
    except ValueError:
        return None
    return int(value) if math.isfinite(value) and value == int(value) else None


def parse_count(text: Any, key: str, minimum: int = 1, maximum: int = MAX_ROWS) -> int:
    """An integer count from the command line (``100``, ``1e4``), within [minimum, maximum].

    Integer-valued numbers in exponent form are accepted because people write them;
    anything else, and values outside the range, are a :class:`ConfigError` naming ``key``.
    """
    value = _integer(text)
    if value is None:
        raise ConfigError(key, f"must be an integer, got {text!r}")
    if value < minimum:
        raise ConfigError(key, f"must be an integer >= {minimum}, got {value}")
    if value > maximum:
        what = " (MAX_ROWS, the most rows of one study)" if maximum == MAX_ROWS else ""
        raise ConfigError(key, f"must be at most {maximum:,}{what}, got {value:,}")
    return value


# ----------------------------------------------------------------------------- the base
def _portable_source(source: str) -> str:
    """A file source as an absolute path, so workers in another directory find the same data files."""
    if source.startswith(("builtin:", "<")):
        return source
    return os.path.abspath(source)


@dataclasses.dataclass(frozen=True)
class BaseSpec:
    """The base scenario of a batch as data that pickles cheaply and hashes stably.

    It is only a *description* of a :class:`Scenario`: its table (``--set`` overrides
    included) and where it came from; :meth:`scenario` builds it with
    :meth:`Scenario.from_table`, and every variant is ``scenario().with_overrides(...)``.
    Workers receive this instead of a Scenario and build the base once per process.

    Attributes
    ----------
    table:
        The scenario table (as in :attr:`Scenario.table`).
    source:
        Where it came from (``builtin:paper-disturbance`` or an absolute path: data files
        named in the scenario are relative to it).
    """

    table: Mapping[str, Any]
    source: str

    @classmethod
    def from_scenario(cls, sc: Scenario) -> BaseSpec:
        return cls(copy.deepcopy(dict(sc.table)), _portable_source(sc.source))

    @classmethod
    def load(cls, scenario: str | Path, sets: Iterable[str] = ()) -> BaseSpec:
        """A built-in scenario name or a scenario file, with ``key=value`` overrides (``--set``)."""
        return cls.from_scenario(load_scenario(scenario, list(sets)))

    @functools.cached_property
    def digest(self) -> str:
        """SHA-256 of the table and source (stable across processes and runs)."""
        return _digest({"table": self.table, "source": self.source})

    def scenario(self) -> Scenario:
        """The validated base :class:`Scenario` (built once per process)."""
        cached = _BASE_CACHE.get(self.digest)
        if cached is None:
            cached = Scenario.from_table(self.table, self.source)
            _BASE_CACHE[self.digest] = cached
        return cached


# Per-process memo of base scenarios, so a worker builds its base once, not once per chunk.
_BASE_CACHE: dict[str, Scenario] = {}

_MISSING = object()


def _dotted_get(table: Mapping[str, Any], key: str) -> Any:
    node: Any = table
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return _MISSING
        node = node[part]
    return node


def check_keys(base: Scenario, samples: Mapping[str, Any]) -> None:
    """Raise :class:`ConfigError` for the first key no variant of ``base`` can have (with a suggestion).

    Called before a sweep or Monte Carlo study starts, so a misspelt ``--grid``/``--vary``
    key costs one line instead of N error rows. The check *is* the scenario builder: each
    key is set by :meth:`Scenario.with_overrides`, to the base's own value where the base
    has one, else to ``samples[key]`` (e.g. the first grid point). A bad *value* of a
    valid key is not refused here: those rows become error rows that name it.
    """
    resolved = base.resolved_config()
    for key, value in samples.items():
        own = _dotted_get(resolved, key)
        try:
            base.with_overrides({key: value if own is _MISSING else own})
        except ConfigError as exc:
            if own is not _MISSING or exc.key != key or exc.message.startswith("unknown key"):
                raise


#: An error of the base scenario under these keys may be caused by (and fixed by) a variant
#: that changes any key starting with one of the prefixes: the numerics depend on the plant.
_CROSS_KEYS: dict[str, tuple[str, ...]] = {
    "sim.h": ("sim.", "plant.", "controller.Ts"),
    "controller.Ts": ("sim.", "controller.Ts"),
    "sim.t_end": ("sim.", "controller.Ts"),
    "sim.log_every": ("sim.", "controller.Ts"),
}


def _related(error_key: str, varied: Iterable[str]) -> bool:
    """Whether a variant changing one of ``varied`` could fix an error keyed ``error_key``."""
    cross = _CROSS_KEYS.get(error_key, ())
    for key in varied:
        if key == error_key or key.startswith(error_key + ".") or error_key.startswith(key + "."):
            return True
        if key.startswith(cross):
            return True
    return False


def check_base(base: Scenario, options: RunOptions | None = None, varied: Iterable[str] = ()) -> None:
    """Refuse, before any run, a base scenario that no variant can run (ConfigError naming the key).

    The base is prepared as every variant will be (``snap_ts``/``auto_step`` applied, the
    step checked, inputs tabulated, the laws compiled: an open-loop CSV file is read
    here), so an error every row would have costs one line instead of N error rows. An
    error that a varied key may cause or cure (``varied``, e.g. ``controller.Ts`` of a
    sweep over it, or ``sim.h`` when plant parameters vary) is left to the rows.
    """
    varied = list(varied)
    try:
        sc, _ = _adjusted(base, options or RunOptions())
        prepare(sc)
    except Exception as exc:
        if _caused_by_interrupt(exc):
            raise KeyboardInterrupt from exc
        if isinstance(exc, ConfigError) and not _related(exc.key, varied):
            raise
        # anything else (a bug, an error a variant may cure): the rows say what it is


# ----------------------------------------------------------------------------- one run
def _adjusted(sc: Scenario, options: RunOptions) -> tuple[Scenario, list[str]]:
    """Apply ``snap_ts`` and ``auto_step`` to a variant (through with_overrides); notes say what changed."""
    notes: list[str] = []
    h = sc.sim.h
    if options.snap_ts:
        Ts = sc.controller.Ts
        n = max(1, round(Ts / h))
        if abs(n * h - Ts) > GRID_RTOL * Ts:
            snapped = n * h
            sc = sc.with_overrides({"controller.Ts": snapped})
            notes.append(f"controller.Ts snapped from {Ts:.6g} to {snapped:.6g} s (a multiple of sim.h = {h:g} s)")
    if options.auto_step:
        model, p, tab = sc.plant_model, sc.plant.vector(), sc.sim.tableau
        if unstable_mode(model, p, h, tab) is not None:
            h_max, mode = max_stable_step(model, p, tab)
            if h > h_max:
                Ts = sc.controller.Ts
                n = math.ceil(Ts / h_max)  # the largest Ts/n that is stable
                if n > MAX_STEP_REFINEMENT * ticks_per_sample(Ts, h):
                    raise ConfigError("sim.h", f"would need Ts/{n} for stability on the {mode} mode; refusing")
                sc = sc.with_overrides({"sim.h": Ts / n})
                notes.append(
                    f"sim.h reduced from {h:g} to {Ts / n:.6g} s (Ts/{n}) for integrator stability ({mode} mode)"
                )
    return sc, notes


def _flags(rec: Mapping[str, Any] | None, ctx: RunContext, metrics: Mapping[str, float],
           criteria: PassCriteria) -> dict[str, float]:
    """The claim-style pass flags of a completed run (NaN where a claim does not apply).

    ``rec`` is the run's recovery record at ``criteria.ss_limit`` (None: no disturbance onset).
    """
    nan = math.nan
    flags = {c.name: nan for c in FLAG_COLUMNS}
    phi = ctx.boundary_layer  # the controller's own answer (None: no law has a boundary layer)
    if phi is not None and not math.isnan(metrics["max_abs_S_pre"]):
        flags["pass_in_layer"] = float(metrics["max_abs_S_pre"] <= phi)
    if not math.isnan(metrics["ss_max_abs_e1"]):
        flags["pass_steady_state"] = float(metrics["ss_max_abs_e1"] <= criteria.ss_limit)
    # "back below its pre-step level" only means recovery if the run was settled before the step
    if rec is not None:
        flags["pass_recovery"] = float(rec["settled"] and rec["recovery_time"] <= criteria.recovery_limit)
    applicable = [flags[c.name] for c in FLAG_COLUMNS[:-1] if not math.isnan(flags[c.name])]
    flags["pass"] = float(all(f == 1.0 for f in applicable))
    return flags


def metric_row(result: Result, criteria: PassCriteria | None = None) -> dict[str, float]:
    """Metric, flag and diagnostic columns of one completed run (as the batch computes them).

    ``result.scenario`` supplies the context (limits, the controller's boundary layer).
    """
    ctx = result.scenario.context()
    metrics = scalar_metrics(result, ctx)
    missing = [c.name for c in metric_columns() if c.name not in metrics]
    if missing:  # pragma: no cover - the registry is the only source of both
        raise RuntimeError(f"metrics {missing} are registered but not computed")
    out: dict[str, float] = {c.name: metrics[c.name] for c in metric_columns()}
    criteria = criteria or PassCriteria()
    rec = recovery_time(result, settle_limit=criteria.ss_limit) if result.t.size else None
    out.update(_flags(rec, ctx, metrics, criteria))
    out.update(diagnostic_columns(diagnose(result, ctx)))
    return out


def _failed_row(status: str, message: str, sc: Scenario | None) -> dict[str, Any]:
    row: dict[str, Any] = {c.name: math.nan for c in output_columns()}
    row["status"] = status
    row["message"] = message
    if sc is not None:
        row["h"] = sc.sim.h
        row["Ts"] = sc.controller.Ts
    if status == STATUS_DIVERGED:
        # the claims fail for a run that blew up; for error rows they were never evaluated
        for c in FLAG_COLUMNS:
            row[c.name] = 0.0
    return row


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a Ctrl-C was being handled (then it is no result of the variant)."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def _guarded(sc: Scenario | None, work: Any) -> Any:
    """``work()``, with a bad variant turned into its failed row (a Ctrl-C stays a KeyboardInterrupt)."""
    try:
        return work()
    except EhservoError as exc:
        if _caused_by_interrupt(exc):
            raise KeyboardInterrupt from exc
        return _failed_row(STATUS_ERROR, str(exc), sc)
    except Exception as exc:  # a bug must not cost the other 9 999 runs; the row says what happened
        if _caused_by_interrupt(exc):
            raise KeyboardInterrupt from exc
        return _failed_row(STATUS_EXCEPTION, f"{type(exc).__name__}: {exc}", sc)


def _judged(raw: RawRun, run: PreparedRun, sc: Scenario, notes: list[str], options: RunOptions) -> dict[str, Any]:
    """The row of a finished kernel run: status and message, then (if it completed) metrics, flags, diagnostics."""
    message = "; ".join([raw.message, *notes])
    if raw.status is not Status.COMPLETED:
        return _failed_row(raw.status.value, message, sc)
    result = build_result(raw, run, sc, record_config=False)  # judged here, never saved
    row: dict[str, Any] = {"h": sc.sim.h, "Ts": sc.controller.Ts, "status": STATUS_COMPLETED, "message": message}
    row.update(metric_row(result, options.criteria))
    return row


def _judged_online(raw: RawRun, sc: Scenario, notes: list[str], options: RunOptions, plan: online.Plan,
                   ) -> dict[str, Any]:
    """:func:`_judged` of a lane the kernel judged while it ran (:mod:`ehservo.analysis.online`): the same row."""
    message = "; ".join([raw.message, *notes])
    if raw.status is not Status.COMPLETED:
        return _failed_row(raw.status.value, message, sc)
    assert raw.judged is not None
    ctx = sc.context()
    values, rec = online.row_from(*raw.judged, plan, ctx, options.criteria)
    row: dict[str, Any] = {"h": sc.sim.h, "Ts": sc.controller.Ts, "status": STATUS_COMPLETED, "message": message}
    row.update({c.name: values[c.name] for c in metric_columns()})
    row.update(_flags(rec, ctx, values, options.criteria))
    row.update({c.name: values[c.name] for c in DIAG_COLUMNS})
    return row


def run_variant(base: Scenario, overrides: Mapping[str, Any], options: RunOptions | None = None) -> dict[str, Any]:
    """Run one variant and return its output columns; never raises for a bad variant.

    Parameters
    ----------
    base:
        The base scenario.
    overrides:
        Dotted key → value (``base.with_overrides(overrides)`` is the variant).
    options:
        How to run it (default :class:`RunOptions`).

    Returns
    -------
    dict
        One value per :func:`output_columns` name: ``h``, ``Ts``, ``status``, ``message``,
        the metrics, the pass flags and the diagnostic columns.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C (also when another exception was raised because of it): an interrupted
        run is never a row.
    """
    return run_variants(base, [overrides], options)[0]


@dataclasses.dataclass
class _Variant:
    index: int
    sc: Scenario
    notes: list[str]


def _lane_key(overrides: Mapping[str, Any], sc: Scenario) -> tuple[Any, ...] | None:
    """What variants of one base must share to run as lanes of one prepared run (None: run alone).

    Variants of the same base differ only where their overrides do; two whose overrides
    outside ``plant.*`` are equal, whose step and sample time (after ``auto_step``) are
    equal and whose controller is designed on the same numbers (``design.follows_plant``
    makes the design move with the plant) differ only in the plant's values: its compiled
    vector, initial state and limits, which is what a lane holds.
    """
    if os.environ.get(NO_LANES_ENV, "") not in ("", "0"):
        return None
    other = tuple((k, repr(v)) for k, v in sorted(overrides.items()) if not k.startswith("plant."))
    try:
        key = (other, sc.plant_model, sc.sim, sc.controller.Ts, sc.design_model_numbers())
        hash(key)
    except (TypeError, EhservoError):
        return None
    return key


def run_variants(
    base: Scenario, overrides: Sequence[Mapping[str, Any]], options: RunOptions | None = None
) -> list[dict[str, Any]]:
    """The rows of many variants, each equal to what :func:`run_variant` returns for it alone.

    Variants that differ from each other only in plant values (a Monte Carlo over the plant,
    or the draws of one tuning candidate) are prepared once and run as lanes of one
    compiled call (:func:`ehservo.sim.engine.run_lanes`): each lane is the single-run loop on
    its own plant, so its row is bit-identical to running it alone (tested), while the
    per-run preparation (inputs on the time grids, the compiled controller) is done once.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C: no row of the call is returned.
    """
    options = options or RunOptions()
    rows: list[dict[str, Any] | None] = [None] * len(overrides)
    groups: dict[Any, list[_Variant]] = {}
    for i, ov in enumerate(overrides):

        def build(ov: Mapping[str, Any] = ov, i: int = i) -> Any:
            return _Variant(i, *_adjusted(base.with_overrides(ov), options))

        out = _guarded(None, build)
        if not isinstance(out, _Variant):
            rows[i] = out
            continue
        key = _lane_key(ov, out.sc)
        groups.setdefault(key if key is not None else ("alone", i), []).append(out)
    for members in groups.values():
        for i, row in _run_group(members, options).items():
            rows[i] = row
    assert all(r is not None for r in rows)
    return rows  # type: ignore[return-value]


def _run_group(members: list[_Variant], options: RunOptions) -> dict[int, dict[str, Any]]:
    """Rows of variants that may share a prepared run (first member's), run as lanes."""
    first = members[0]
    run = _guarded(first.sc, lambda: prepare(first.sc))
    if not isinstance(run, PreparedRun):  # the first one's own error; the others may still be fine alone
        out = {first.index: run}
        for v in members[1:]:
            out.update(_run_group([v], options))
        return out
    if len(members) == 1 or not lanes_supported(run):
        return {v.index: _alone(v, run, first, options) for v in members}
    rows: dict[int, dict[str, Any]] = {}
    lanes: list[Lane] = []
    laned: list[_Variant] = []
    for v in members:
        lane = _guarded(v.sc, lambda v=v: lane_of(run, v.sc))
        if isinstance(lane, Lane):
            lanes.append(lane)
            laned.append(v)
        else:
            rows[v.index] = lane
    plan = online.plan_of(run) if os.environ.get(POST_HOC_ENV, "") in ("", "0") else None
    if plan is None:
        for v, raw in zip(laned, run_lanes(run, lanes)):
            rows[v.index] = _guarded(v.sc, lambda v=v, raw=raw: _judged(raw, run, v.sc, v.notes, options))
        return rows
    consts = np.array([plan.constants(v.sc.context()) for v in laned])
    for v, raw in zip(laned, run_lanes(run, lanes, plan, consts)):
        rows[v.index] = _guarded(v.sc, lambda v=v, raw=raw: _judged_online(raw, v.sc, v.notes, options, plan))
    return rows


def _alone(v: _Variant, run: PreparedRun, first: _Variant, options: RunOptions) -> dict[str, Any]:
    def work() -> dict[str, Any]:
        own = run if v is first else prepare(v.sc)
        return _judged(run_prepared(own), own, v.sc, v.notes, options)

    return _guarded(v.sc, work)


def replay_variant(base: Scenario, overrides: Mapping[str, Any], options: RunOptions | None = None) -> Result:
    """The full :class:`Result` (all signals, resolved configuration) of one variant.

    Runs through :meth:`Scenario.run`, the single-run path; ``metric_row(result, criteria)``
    equals the batch row's columns exactly (tested). Raises :class:`EhservoError` for a bad variant.
    """
    sc, notes = _adjusted(base.with_overrides(overrides), options or RunOptions())
    result = sc.run()
    if notes:
        meta = {**result.meta, "message": "; ".join([result.message, *notes])}
        result = dataclasses.replace(result, meta=meta)
    return result


# ----------------------------------------------------------------------------- chunks
@dataclasses.dataclass(frozen=True)
class _Payload:
    """What :func:`run_chunk` needs: the base, each row's overrides, the options, the columns."""

    base: BaseSpec
    overrides: tuple[Mapping[str, Any], ...]
    options: RunOptions
    columns: tuple[str, ...]


def run_chunk(task: ChunkTask) -> ChunkOutput:
    """Run every variant of a chunk (in a worker); returns the chunk number and its output columns."""
    payload: _Payload = task.payload
    base = payload.base.scenario()
    out: dict[str, list[Any]] = {name: [] for name in payload.columns}
    with single_threaded_blas():
        for row in run_variants(base, payload.overrides, payload.options):
            for name in payload.columns:
                out[name].append(row[name])
    return task.chunk, out


def _warm_base(base: BaseSpec) -> None:
    warm_up(base.scenario())


def _override_columns(variants: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """One column per override key (union over variants): float if every value is a number, else str."""
    keys = list(dict.fromkeys(k for v in variants for k in v))
    cols: dict[str, np.ndarray] = {}
    for key in keys:
        values = [v.get(key) for v in variants]
        numeric = all(isinstance(x, int | float) and not isinstance(x, bool) for x in values if x is not None)
        if numeric:
            cols[key] = as_column([math.nan if x is None else float(x) for x in values], KIND_FLOAT)
        else:
            cols[key] = as_column(["" if x is None else x for x in values], KIND_STR)
    return cols


def _unit_of(sc: Scenario, key: str) -> str | None:
    """Unit of an override key from the field declarations (None if it has none)."""
    parts = key.split(".")
    top = parts[0]
    try:
        if top in ("plant", "design") and len(parts) == 2:
            model = sc.plant_model if top == "plant" else sc.design_model
            return model.Params.field_info(parts[1], top).unit
        fields: Any = None
        if top == "sim" and len(parts) == 2:
            fields = fields_of(SimConfig)
        elif top == "controller" and len(parts) == 2:
            fields = fields_of(SamplingConfig)
        elif top == "controller" and len(parts) == 3:
            fields = fields_of(sc.controller.estimator.config if parts[1] == "estimator"
                               else law_class(parts[1], key).Config)
        elif top == "sensing" and len(parts) == 3:
            from ehservo.sensing.chain import CHANNEL_TABLES

            fields = fields_of(CHANNEL_TABLES[parts[1]]) if parts[1] in CHANNEL_TABLES else None
        if fields is not None:
            return {i.key: i.unit for i in fields}.get(parts[-1])
    except ConfigError:
        return None
    return None


@dataclasses.dataclass(frozen=True)
class BatchStats:
    """How a batch was executed (not part of the results: differs between a run and its resume)."""

    chunks: int
    computed: int
    reused: int
    batch_wall_time_s: float  # the batch alone; summaries also record the command's wall_time_s


def _spec(base: Scenario | BaseSpec | str | Path, sets: Iterable[str]) -> BaseSpec:
    sets = list(sets)
    if isinstance(base, BaseSpec):
        if sets:
            raise ValueError("sets= applies to a scenario name or path; apply them to the base instead")
        return base
    if isinstance(base, Scenario):
        return BaseSpec.from_scenario(base.with_sets(sets))
    return BaseSpec.load(base, sets)


def run_batch(
    base: Scenario | BaseSpec | str | Path,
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
        The base :class:`Scenario` (or a built-in name or scenario file, or a :class:`BaseSpec`).
    variants:
        Per-run overrides by dotted key, e.g. ``[{"plant.k_v": 4e-5}, {"controller.smc.K": 3000}]``.
    sets:
        ``key=value`` overrides applied to the base first (``--set``).
    inputs:
        Extra per-row columns recorded before the override columns (e.g. seeds).
    input_units:
        Units of the ``inputs`` columns.
    options:
        How each variant runs (:class:`RunOptions`).
    workers:
        Local processes (default: the CPU count; at most
        :data:`~ehservo.study.execution.MAX_WORKERS_PER_CPU` per CPU); ignored with ``dask``.
    chunk_size:
        Rows per chunk (default :func:`~ehservo.study.execution.default_chunk_size`);
        resuming needs the same value.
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
        Columns ``index``, the ``inputs``, one per override key, then :func:`output_columns`;
        ``meta["stats"]`` is a :class:`BatchStats` (as a dict).

    Raises
    ------
    ConfigError
        For a bad base scenario, no or more than :data:`MAX_ROWS` variants, a bad worker
        count or chunk size.
    KeyboardInterrupt
        On Ctrl-C; chunks finished before it are stored (with ``out_dir``) and reused by
        the next run, nothing else is.
    """
    t0 = time.perf_counter()
    if isinstance(variants, Mapping | str | bytes) or not isinstance(variants, Sequence):
        raise ConfigError("variants", f"must be a sequence of override mappings, got {type(variants).__name__}")
    for i, variant in enumerate(variants):
        if not isinstance(variant, Mapping):
            raise ConfigError(f"variants[{i}]", f"must be a mapping of dotted key -> value, got {variant!r}")
    spec = _spec(base, sets)
    sc = spec.scenario()
    options = options or RunOptions()
    if not isinstance(options, RunOptions):
        raise ConfigError("options", f"must be a RunOptions, got {type(options).__name__}")
    n = len(variants)
    if n == 0:
        raise ConfigError("--n", "a batch needs at least one run")
    check_rows(n, "variants")
    check_workers(workers)
    check_chunk_size(chunk_size, MAX_ROWS)
    inputs = dict(inputs or {})
    for name, col in inputs.items():
        if len(col) != n:
            raise ValueError(f"input column {name!r} has {len(col)} values for {n} variants")
    size = chunk_size if chunk_size is not None else default_chunk_size(n)
    variants = [dict(v) for v in variants]
    out_cols = output_columns()
    names = tuple(c.name for c in out_cols)

    in_cols: dict[str, np.ndarray] = {"index": as_column(np.arange(n), KIND_INT)}
    in_cols.update({k: as_column(v) for k, v in inputs.items()})
    for k, v in _override_columns(variants).items():
        in_cols.setdefault(k, v)
    override_units = {k: u for k in in_cols if (u := _unit_of(sc, k)) is not None}
    units = {**override_units, **dict(input_units or {}), **{c.name: c.unit for c in out_cols}}

    # every task is hashed from what determines its rows, so stored chunks are reused only for identical work
    common = {"version": __version__, "base": spec.digest, "options": options.to_config(), "columns": names}
    tasks = []
    for number, i0 in enumerate(range(0, n, size)):
        idx = tuple(range(i0, min(i0 + size, n)))
        rows_in = [{k: in_cols[k][i].item() for k in in_cols} for i in idx]
        overrides = tuple(variants[i] for i in idx)
        digest = _digest({**common, "rows": rows_in, "overrides": list(overrides)})
        tasks.append(ChunkTask(number, idx, digest, _Payload(spec, overrides, options, names)))

    # an error every row would have costs one line, before anything is written
    check_base(sc, options, {k for v in variants for k in v})
    with contextlib.ExitStack() as stack:
        # connect (or start a local cluster) before anything is written: a wrong address costs one line
        client = stack.enter_context(dask_client(dask)) if dask is not None else None
        store = None
        if out_dir is not None:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            stack.enter_context(StudyLock(out_dir))  # one study at a time in one directory
            store = ChunkStore(Path(out_dir) / "chunks")
        try:
            return _execute(spec, sc, tasks, in_cols, out_cols, units, common, size, store, client, workers,
                            start_method, progress, meta, options, t0)
        except WorkerDied as exc:
            raise exc.with_store(store.directory if store is not None else None) from None


def _execute(
    spec: BaseSpec, sc: Scenario, tasks: list[ChunkTask], in_cols: dict[str, np.ndarray], out_cols: tuple[Column, ...],
    units: dict[str, str], common: dict[str, Any], size: int, store: ChunkStore | None, client: Any,
    workers: int | None, start_method: str | None, progress: bool | Progress, meta: Mapping[str, Any] | None,
    options: RunOptions, t0: float,
) -> BatchTable:
    """Run the chunks not already stored, store each as it finishes, and assemble the table."""
    n = sum(len(t) for t in tasks)
    names = tuple(c.name for c in out_cols)
    all_names = [*in_cols, *names]
    if store is not None:
        # for people, not for resuming (each chunk carries its own hash): what these chunks are
        manifest = {**common, "source": spec.source, "n": n, "chunk_size": size,
                    "chunks": {t.chunk: t.digest for t in tasks}, **dict(meta or {})}
        store.write_manifest(summary_json(manifest))
    parts: dict[int, BatchTable] = {}
    todo: list[ChunkTask] = []
    for task in tasks:
        stored = store.load(task, all_names) if store is not None else None
        if stored is not None:
            parts[task.chunk] = BatchTable(stored.columns, units)
        else:
            todo.append(task)

    bar = progress if isinstance(progress, Progress) else Progress(n, "batch", enabled=bool(progress))
    bar.update(sum(len(t) for t in parts.values()))
    n_workers = workers or cpu_count()
    executor: Executor
    if client is not None:
        executor = DaskExecutor(client)
    else:
        executor = LocalExecutor(n_workers, start_method, warm=functools.partial(_warm_base, spec))
    if todo and (client is not None or (n_workers > 1 and len(todo) > 1)):
        warm_up(sc)  # compile or load the kernels here, so workers find them in the on-disk cache
    by_chunk = {t.chunk: t for t in tasks}
    try:
        with contextlib.closing(executor.map_chunks(run_chunk, todo)) as results:
            for chunk, out in results:
                task = by_chunk[chunk]
                if any(len(out[name]) != len(task) for name in names) or not set(out["status"]) <= set(STATUSES):
                    raise RuntimeError(f"chunk {chunk} came back incomplete; not stored")
                cols = {k: v[list(task.indices)] for k, v in in_cols.items()}
                for c in out_cols:
                    kind = KIND_STR if c.name in _STR_OUTPUTS else KIND_FLOAT
                    cols[c.name] = as_column(out[c.name], kind)
                part = BatchTable(cols, units)
                if store is not None:
                    store.save(task, part)
                parts[chunk] = part
                bar.update(len(task))
    finally:
        bar.close()
    if store is not None:
        store.remove_others(tasks)  # chunks of an earlier, different study in the same directory
    stats = BatchStats(len(tasks), len(todo), len(tasks) - len(todo), time.perf_counter() - t0)
    record = {
        "ehservo_version": __version__,
        "base": {"source": spec.source, "table": spec.table},
        "design_rule": sc.design_rule(),
        "options": options.to_config(),
        "chunk_size": size,
        "stats": dataclasses.asdict(stats),
        **dict(meta or {}),
    }
    table = BatchTable.concat([parts[c] for c in sorted(parts)], meta=record)
    return BatchTable(table.columns, units, record)
