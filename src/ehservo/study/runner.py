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
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo.analysis.claims import PassCriteria
from ehservo.config.fields import fields_of
from ehservo.control.base import law_class
from ehservo.control.composite import SamplingConfig
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario, load_scenario
from ehservo.sim.engine import SimConfig, prepare
from ehservo.sim.lanes import BLOCK
from ehservo.study.dask import DaskExecutor, dask_client
from ehservo.study.directories import StudyLock
from ehservo.study.execution import (
    ChunkOutput,
    ChunkStore,
    ChunkTask,
    Executor,
    LocalExecutor,
    WorkerDied,
    check_chunk_size,
    check_workers,
    cpu_count,
    default_chunk_size,
    single_threaded_blas,
    warm_up,
)
from ehservo.study.progress import Progress
from ehservo.study.rows import (
    _STR_OUTPUTS,
    MAX_ROWS,
    STATUSES,
    RunOptions,
    _digest,
    check_rows,
    output_columns,
    summary_json,
)
from ehservo.study.table import KIND_FLOAT, KIND_INT, KIND_STR, BatchTable, Column, as_column
from ehservo.study.variants import (
    _adjusted,
    _caused_by_interrupt,
    run_variants,
)

__all__ = [
    "BaseSpec",
    "BatchStats",
    "PassCriteria",
    "check_base",
    "check_keys",
    "lane_chunk_size",
    "run_batch",
    "run_chunk",
]




# ----------------------------------------------------------------------------- options


# ----------------------------------------------------------------------------- columns










# ----------------------------------------------------------------------------- sizes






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


def lane_chunk_size(n: int) -> int:
    """Default rows per chunk of ``n``: :func:`default_chunk_size` rounded up to whole lane blocks.

    Why: a chunk's variants run as lanes in blocks of :data:`ehservo.sim.lanes.BLOCK`, and a
    block's padding lanes step the plant like live ones; 320 Monte Carlo rows in chunks of 10
    stepped 16 lanes per chunk (37 % of the plant's work on padding) and paid the per-chunk
    cost (prepare, plan, pool round trip) 32 times. Rows do not depend on the chunking (tested).
    """
    size = default_chunk_size(n)
    return min(n, BLOCK * math.ceil(size / BLOCK))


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
        Rows per chunk (default :func:`lane_chunk_size`);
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
    size = chunk_size if chunk_size is not None else lane_chunk_size(n)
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
