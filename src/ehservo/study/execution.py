"""Where the chunks of a study run: this process, a local process pool or a Dask cluster.

A *chunk* is a run of consecutive rows and the unit of work (:class:`ChunkTask`). This
module knows nothing about scenarios or metrics: an executor calls a chunk function on
tasks and yields the results as they finish; :class:`ChunkStore` keeps finished chunks
on disk, each tagged with the hash of everything it depends on, so an interrupted
study resumes where it stopped.

- :class:`LocalExecutor` with one worker runs the chunks here (Ctrl-C is raised by the
  engine within one controller sample); with more, on a process pool that forks when
  this process has a single thread (workers inherit the warm kernels) and spawns
  otherwise (forking a multi-threaded process can deadlock). Pool workers ignore SIGINT:
  on Ctrl-C the parent cancels what has not started, terminates the workers at once
  (it never waits for running chunks) and re-raises.
- :class:`DaskExecutor` maps chunks on a ``distributed`` cluster; a worker lost
  mid-chunk has its chunk rescheduled elsewhere.

numba compiles a kernel once per process and caches it on disk: :func:`warm_up` runs a
very short version of the base scenario first, so the cache exists before workers start
(they load it instead of all compiling at once).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import dataclasses
import json
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Protocol

from ehservo.errors import ConfigError
from ehservo.outputs import remove_stale, write_files_atomically
from ehservo.study.table import BatchTable

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = [
    "CHUNK_MAGIC",
    "MAX_WORKERS_PER_CPU",
    "ChunkFn",
    "ChunkOutput",
    "ChunkStore",
    "ChunkTask",
    "DaskExecutor",
    "Executor",
    "LocalExecutor",
    "Progress",
    "add_execution_arguments",
    "check_chunk_size",
    "check_workers",
    "default_chunk_size",
    "max_workers",
    "single_threaded_blas",
    "warm_up",
]

# Chunking. The default chunk size depends on N only (never on the worker count), so a
# resumed run with another --workers finds its chunks; ~32 chunks give a progress bar
# and load balancing, and 50 runs (~0.3 s) keep per-chunk overhead (pickling, one file)
# below a percent.
TARGET_CHUNKS = 32
MAX_DEFAULT_CHUNK = 50
#: warm-up run: this many controller samples are enough to compile/load every kernel
WARM_SAMPLES = 4
#: progress bar: redraw at most this often [s] on a terminal, print a line this often otherwise
PROGRESS_TTY_INTERVAL = 0.2
PROGRESS_LOG_INTERVAL = 10.0
CHUNK_MAGIC = "# ehservo-chunk v2"
#: a wrong --dask address fails after this, not after Dask's default 30 s
CONNECT_TIMEOUT = "10s"
#: more local workers than this many per CPU only thrash (each run is CPU-bound); more
#: is almost certainly a typo (``--workers 400``) and would exhaust memory and file handles
MAX_WORKERS_PER_CPU = 4
#: after terminate(), a worker is given this long [s] to exit before it is killed
TERMINATE_GRACE = 2.0

#: What a chunk function returns: the chunk number and one list per output column.
ChunkOutput = tuple[int, dict[str, list[Any]]]


@dataclasses.dataclass(frozen=True)
class ChunkTask:
    """One unit of work: consecutive rows of a study.

    Attributes
    ----------
    chunk:
        Chunk number (rows ``indices`` of the table).
    indices:
        Row indices, consecutive.
    digest:
        SHA-256 of everything the rows depend on (the stored chunk's tag).
    payload:
        What the chunk function needs to compute the rows (picklable).
    """

    chunk: int
    indices: tuple[int, ...]
    digest: str
    payload: Any

    def __len__(self) -> int:
        return len(self.indices)


#: A chunk function: computes every row of a task (runs in a worker; must be picklable by reference).
ChunkFn = Callable[[ChunkTask], ChunkOutput]


# ----------------------------------------------------------------------------- per process
@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with one BLAS thread (threadpoolctl), then restore the previous counts.

    The study's parallelism is its worker processes. OpenBLAS threads busy-wait after
    each call, and ``prepare`` makes a few tiny LAPACK calls: with the default thread
    count they spin on the cores the workers need, measured at 2.5x the cost of a run
    on 2 cores.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def warm_up(scenario: Scenario) -> None:
    """Compile (first time) or load (cached) the kernels of ``scenario`` with a very short run of it.

    The kernel depends on the plant model, the laws and the integrator, never on
    parameter values, so one tiny run warms it for every variant of the scenario. A
    scenario that cannot run (its rows will say why) is not an error here.
    """
    with contextlib.suppress(Exception):
        scenario.with_overrides({"sim.t_end": WARM_SAMPLES * scenario.controller.Ts}).run()


def _worker_init(warm: Callable[[], None] | None) -> None:
    """Pool worker start-up: leave Ctrl-C to the parent, and (spawned) load the kernels once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if warm is not None:
        warm()


# ----------------------------------------------------------------------------- store
class ChunkStore:
    """Finished chunks on disk (``DIR/chunk_00012.csv``), each tagged with its task hash."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory

    @staticmethod
    def name(chunk: int) -> str:
        return f"chunk_{chunk:05d}.csv"

    def path(self, chunk: int) -> Path:
        return self.directory / self.name(chunk)

    def load(self, task: ChunkTask, names: Sequence[str] | None = None) -> BatchTable | None:
        """The chunk's rows if a file for exactly this task exists, else None (corrupt = absent).

        ``names`` are the expected columns; a file with others is treated as absent.
        """
        try:
            with self.path(task.chunk).open(encoding="utf-8", newline="") as fh:
                head = fh.readline().rstrip("\n")
                kinds_line = fh.readline().rstrip("\n")
                rest = fh.readlines()
        except (FileNotFoundError, NotADirectoryError, UnicodeDecodeError):
            return None
        if head != f"{CHUNK_MAGIC} {task.digest}" or not kinds_line.startswith("# kinds "):
            return None
        try:
            kinds = json.loads(kinds_line[len("# kinds ") :])
            table = BatchTable.from_lines(rest, kinds, None)
        except (ValueError, IndexError, json.JSONDecodeError):
            return None
        if names is not None and table.names != list(names):
            return None
        if len(table) != len(task.indices) or table["index"].tolist() != list(task.indices):
            return None
        return table

    def save(self, task: ChunkTask, table: BatchTable) -> None:
        """Store a *complete* chunk atomically (a partial one is refused: it would be resumed as done)."""
        if len(table) != len(task.indices) or "index" not in table or table["index"].tolist() != list(task.indices):
            raise ValueError(f"chunk {task.chunk} is incomplete; refusing to store it")
        header = f"{CHUNK_MAGIC} {task.digest}\n# kinds {json.dumps(table.kinds())}\n"
        write_files_atomically(self.directory, {self.name(task.chunk): header + table.csv_text()})

    def write_manifest(self, text: str) -> None:
        write_files_atomically(self.directory, {"manifest.json": text})

    def remove_others(self, tasks: Sequence[ChunkTask]) -> list[str]:
        """Delete chunk files of an earlier study in the same directory (not one of ``tasks``)."""
        keep = {self.name(t.chunk) for t in tasks} | {"manifest.json"}
        return remove_stale(self.directory, keep, ("chunk_*.csv",))


# ----------------------------------------------------------------------------- executors
class Executor(Protocol):
    """Runs chunk tasks somewhere and yields their results as they finish."""

    def map_chunks(self, fn: ChunkFn, tasks: Sequence[ChunkTask]) -> Generator[ChunkOutput, None, None]: ...


def cpu_count() -> int:
    return os.cpu_count() or 1


def max_workers() -> int:
    """The largest accepted ``--workers``: :data:`MAX_WORKERS_PER_CPU` per CPU."""
    return MAX_WORKERS_PER_CPU * cpu_count()


def check_workers(workers: int | None) -> None:
    """Refuse a worker count below 1 or above :func:`max_workers` (ConfigError naming ``--workers``)."""
    if workers is None:
        return
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("--workers", f"must be an integer >= 1, got {workers!r}")
    if workers > max_workers():
        raise ConfigError(
            "--workers",
            f"at most {max_workers()} ({MAX_WORKERS_PER_CPU} per CPU, {cpu_count()} CPUs here), got {workers}; "
            "runs are CPU-bound, so more processes than CPUs only add overhead",
        )


def check_chunk_size(size: int | None, maximum: int) -> None:
    """Refuse a chunk size below 1 or above ``maximum`` (ConfigError naming ``--chunk-size``)."""
    if size is None:
        return
    if isinstance(size, bool) or not isinstance(size, int) or not 1 <= size <= maximum:
        raise ConfigError("--chunk-size", f"must be an integer in [1, {maximum}], got {size!r}")


def default_chunk_size(n: int) -> int:
    """Rows per chunk: about ``TARGET_CHUNKS`` chunks, at most ``MAX_DEFAULT_CHUNK`` rows each."""
    return max(1, min(MAX_DEFAULT_CHUNK, math.ceil(n / TARGET_CHUNKS)))


def _abort_pool(
    pool: concurrent.futures.ProcessPoolExecutor, futures: Sequence[concurrent.futures.Future[Any]]
) -> None:
    """Stop a pool now: cancel what has not started, terminate the workers (running chunks are lost)."""
    for fut in futures:
        fut.cancel()
    processes = list((getattr(pool, "_processes", None) or {}).values())  # before shutdown() drops them
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()


@dataclasses.dataclass
class LocalExecutor:
    """Chunks on a local process pool (``workers`` = 1: in this process).

    Attributes
    ----------
    workers:
        Processes (at most one per chunk is started).
    start_method:
        ``"fork"`` or ``"spawn"``; default: fork from a single-threaded parent, else spawn.
    warm:
        Called once in each *spawned* worker before its first chunk (loads the kernels);
        forked workers inherit them. Must be picklable.
    """

    workers: int = 1
    start_method: str | None = None
    warm: Callable[[], None] | None = None

    def map_chunks(self, fn: ChunkFn, tasks: Sequence[ChunkTask]) -> Generator[ChunkOutput, None, None]:
        if self.workers <= 1 or len(tasks) <= 1:
            for task in tasks:
                yield fn(task)
            return
        method = self.start_method
        if method is None:
            single = threading.active_count() == 1
            method = "fork" if single and "fork" in multiprocessing.get_all_start_methods() else "spawn"
        ctx = multiprocessing.get_context(method)
        warm = None if method == "fork" else self.warm
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=min(self.workers, len(tasks)), mp_context=ctx, initializer=_worker_init, initargs=(warm,)
        )
        futures: list[concurrent.futures.Future[ChunkOutput]] = []
        try:
            futures = [pool.submit(fn, t) for t in tasks]
            for fut in concurrent.futures.as_completed(futures):
                yield fut.result()
        except BaseException:  # Ctrl-C, a closed generator, a failed chunk: stop now, do not wait
            _abort_pool(pool, futures)
            raise
        pool.shutdown(wait=True)


@dataclasses.dataclass
class DaskExecutor:
    """Chunks on a Dask ``distributed`` cluster: ``client.map`` over chunks, results as they complete.

    ``address`` is a scheduler address (``tcp://host:port``) or an existing ``Client``.
    The scheduler reschedules the chunk of a worker that dies; a chunk is only lost if
    it kills workers repeatedly (Dask's ``allowed-failures``, default 3).
    """

    address: Any

    def map_chunks(self, fn: ChunkFn, tasks: Sequence[ChunkTask]) -> Generator[ChunkOutput, None, None]:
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
        futures: list[Any] = []
        try:
            if not tasks:
                return
            # keys from the task hash: unique per chunk content, so retries and repeated
            # submissions of identical work are recognised by the scheduler
            keys = [f"ehservo-chunk-{t.chunk:05d}-{t.digest[:16]}" for t in tasks]
            futures = client.map(fn, list(tasks), key=keys, pure=False)
            for fut in as_completed(futures):
                result = fut.result()
                fut.release()
                yield result
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel(futures)
            raise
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


# ----------------------------------------------------------------------------- CLI
def add_execution_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers``, ``--chunk-size``, ``--dask`` and ``--no-progress`` (shared by the study commands)."""
    p.add_argument("--workers", type=int, default=None,
                   help=f"local worker processes (default: CPU count; at most {MAX_WORKERS_PER_CPU} per CPU)")
    p.add_argument("--chunk-size", type=int, default=None, help="runs per chunk (default: ~N/32, at most 50)")
    p.add_argument("--dask", metavar="ADDRESS", default=None, help="run on a Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
