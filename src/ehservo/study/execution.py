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
  (it never waits for running chunks) and re-raises. Each worker watches its parent (a
  thread polling ``os.getppid()``) and exits when the parent is gone, so a SIGKILLed
  study leaves no workers running; a worker that dies is reported as
  :class:`WorkerDied` (its signal and chunk), not as ``BrokenProcessPool``.
- :class:`~ehservo.study.dask.DaskExecutor` maps chunks on a ``distributed`` cluster; a
  worker lost mid-chunk has its chunk rescheduled elsewhere.
  :func:`~ehservo.study.dask.dask_client` connects first (an endpoint that is not a Dask
  scheduler fails within :data:`CONNECT_TIMEOUT_S`, before anything is written) or starts
  a ``LocalCluster`` for ``local[:N]``.

:class:`~ehservo.study.directories.StudyLock` keeps two studies from writing into one
output directory at once (``fcntl.flock`` on ``OUT/.ehservo.lock``, which names the
holder's pid); the lock goes with its process, however it ends. Stored chunks carry a
SHA-256 of their contents, so a hand-edited value is recomputed, never reused.

numba compiles a kernel once per process and caches it on disk: :func:`warm_up` runs a
very short version of the base scenario first, so the cache exists before workers start
(they load it instead of all compiling at once).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import concurrent.futures.process
import contextlib
import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from ehservo._signals import interrupts_deferred, sigterm_as_interrupt
from ehservo.config.registry import loaded_plugins
from ehservo.errors import ConfigError, SimulationError
from ehservo.outputs import remove_stale, write_files_atomically
from ehservo.study.table import BatchTable

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = [
    "CHUNK_MAGIC",
    "CONNECT_TIMEOUT_S",
    "MAX_WORKERS_PER_CPU",
    "ChunkFn",
    "ChunkOutput",
    "ChunkStore",
    "ChunkTask",
    "Executor",
    "LocalExecutor",
    "WorkerDied",
    "add_execution_arguments",
    "check_chunk_size",
    "check_workers",
    "compile_error",
    "default_chunk_size",
    "interrupts_deferred",
    "max_workers",
    "sigterm_as_interrupt",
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
#: v3: the header carries a SHA-256 of the chunk's contents (v2 chunks are recomputed)
CHUNK_MAGIC = "# ehservo-chunk v3"
#: a wrong --dask address fails after this [s], not after Dask's default 30 s (or never)
CONNECT_TIMEOUT_S = 10.0
#: a pool worker checks this often [s] whether its parent is still there
PARENT_POLL_S = 0.2
#: exit status of a worker whose parent is gone
ORPHAN_EXIT = 70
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

    The controller (the scan of the process's loaded libraries, ~0.8 ms quiet and 2.5 ms
    loaded, per chunk) is kept per process and scanned again only when modules were
    imported since, the way a new BLAS library gets loaded.
    """
    global _BLAS_CONTROLLER
    from threadpoolctl import ThreadpoolController

    if _BLAS_CONTROLLER is None or _BLAS_CONTROLLER[0] != len(sys.modules):
        _BLAS_CONTROLLER = (len(sys.modules), ThreadpoolController())
    with _BLAS_CONTROLLER[1].limit(limits=1, user_api="blas"):
        yield


#: (number of imported modules when scanned, threadpoolctl controller) of this process
_BLAS_CONTROLLER: tuple[int, Any] | None = None


def warm_up(scenario: Scenario) -> None:
    """Compile (first time) or load (cached) the kernels of ``scenario`` with a very short run of it.

    The kernel depends on the plant model, the laws and the integrator, never on
    parameter values, so one tiny run warms it for every variant of the scenario. A
    scenario that cannot run (its rows will say why) is not an error here.
    """
    try:
        # compiling or loading a kernel runs numba's C callbacks, where a KeyboardInterrupt is
        # swallowed ("Exception ignored", the run went on and exited 0): hold it until done
        with interrupts_deferred():
            short = scenario.with_overrides({"sim.t_end": WARM_SAMPLES * scenario.controller.Ts})
            short.run()
            # a study runs its plant variants as lanes (a second compiled loop, and the in-kernel
            # judging): two identical variants compile or load those too, under the same hold
            from ehservo.study.variants import run_variants

            key, value = next(((k, v) for k, v in short.plant.items() if isinstance(v, float)), (None, None))
            if key is not None:
                run_variants(short, [{f"plant.{key}": value}] * 2)
    except Exception as exc:
        from ehservo.control.conformance import ConformanceError

        if isinstance(exc, ConformanceError):  # a user's law that breaks the protocol: every row would fail
            raise
        error = compile_error(exc)
        if error is not None:  # a law that does not compile fails every row: say so once, up front
            raise error from None


# numba names places two ways; "at PATH (LINE)" has the absolute path, 'File "PATH"' a relative one
_FILE_LINE = (re.compile(r" at (\S+\.py) \((\d+)\)"), re.compile(r'File "([^"]+)", line (\d+)'))


def compile_error(exc: BaseException) -> ConfigError | None:
    """A numba compilation failure of user code (a law's step) as one line naming its file and line; else None.

    numba reports typing errors with dozens of lines of context; the one that matters is
    the first place in a file that is neither ehservo's nor its generated kernel.
    """
    if not type(exc).__module__.startswith("numba"):
        return None
    text = str(exc)
    package = str(Path(__file__).resolve().parent.parent)
    where = ""
    for pattern in _FILE_LINE:
        for m in pattern.finditer(text):
            path = m.group(1)
            if "ehservo_kernel_" in path or os.path.abspath(path).startswith(package):
                continue
            where = f"{path} line {m.group(2)}"
            break
        if where:
            break
    lines = [line.strip() for line in text.splitlines()]
    detail = next((ln for ln in lines if ln and not ln.startswith(("Failed in", "During:", "File ", "-"))), "")
    signature = next((ln.removeprefix(">>>").strip() for ln in lines if ln.startswith(">>>")), "")
    what = "; ".join(x for x in (detail.rstrip(":"), signature) if x)[:300]
    return ConfigError("controller.laws", f"a law does not compile with numba{' (' + where + ')' if where else ''}: "
                       f"{type(exc).__name__}: {what or 'see numba'}")


# Which chunk each pool worker runs: slot i holds (pid, chunk or -1), shared with the
# parent, so that a worker that dies can be named with its chunk.
_SLOTS: Any = None
_SLOT = -1


def _watch_parent(parent: int) -> None:
    """Exit this worker at once when its parent is gone (SIGKILLed: nobody would stop us)."""
    while True:
        if os.getppid() != parent:
            os._exit(ORPHAN_EXIT)
        time.sleep(PARENT_POLL_S)


def _worker_init(warm: Callable[[], None] | None, parent: int = 0, slots: Any = None, counter: Any = None,
                 plugins: tuple[str, ...] = ()) -> None:
    """Pool worker start-up: leave Ctrl-C to the parent, die with it, import the parent's plugins, and
    (spawned) load the kernels once.

    ``plugins`` are the parent's (:func:`ehservo.config.registry.loaded_plugins`): a spawned
    worker rebuilds each row's scenario from its table, so the names they register must be
    known here too (a forked one has them already; importing again is then a no-op).
    """
    global _SLOTS, _SLOT
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a forked worker inherits the parent's SIGTERM handler (an interrupt); the parent
    # terminates its workers with SIGTERM and they must die at once, mid-kernel too
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if parent:
        if os.getppid() != parent:
            os._exit(ORPHAN_EXIT)
        threading.Thread(target=_watch_parent, args=(parent,), name="ehservo-parent-watch", daemon=True).start()
    if slots is not None and counter is not None:
        with counter.get_lock():
            _SLOT = counter.value
            counter.value += 1
        _SLOTS = slots
        if 2 * _SLOT + 1 < len(slots):
            slots[2 * _SLOT] = os.getpid()
            slots[2 * _SLOT + 1] = -1
        else:
            _SLOTS = None
    if plugins:
        from ehservo.config.registry import load_plugins

        load_plugins(plugins)
    if warm is not None:
        warm()


def _with_plugins(plugins: tuple[str, ...], fn: ChunkFn, task: ChunkTask) -> ChunkOutput:
    """``fn(task)`` after importing the parent's plugins (a Dask worker, maybe restarted, has no initialiser)."""
    from ehservo.config.registry import load_plugins

    load_plugins(plugins)
    return fn(task)


def _run_tracked(fn: ChunkFn, task: ChunkTask) -> ChunkOutput:
    """``fn(task)`` in a pool worker, with the chunk recorded in the worker's slot while it runs."""
    if _SLOTS is not None:
        _SLOTS[2 * _SLOT + 1] = task.chunk
    try:
        return fn(task)
    finally:
        if _SLOTS is not None:
            _SLOTS[2 * _SLOT + 1] = -1


class WorkerDied(SimulationError):
    """A worker process died while running a chunk (killed, out of memory, a crash in compiled code).

    Attributes
    ----------
    signal:
        The signal that killed it, or None.
    exitcode:
        Its exit status (negative: killed by a signal), or None if unknown.
    chunk:
        The chunk it was running, or None if unknown.
    """

    def __init__(self, exitcode: int | None, chunk: int | None, store: Path | None = None,
                 what: str = "a worker process") -> None:
        self.exitcode = exitcode
        self.signal = -exitcode if exitcode is not None and exitcode < 0 else None
        self.chunk = chunk
        self.store = store
        how = ""
        if self.signal is not None:
            try:
                how = f" (signal {self.signal}, {signal.Signals(self.signal).name})"
            except ValueError:
                how = f" (signal {self.signal})"
        elif exitcode is not None:
            how = f" (exit status {exitcode})"
        where = f"chunk {chunk}" if chunk is not None else "a chunk"
        resume = (f"; finished chunks are kept in {store}: run the same command again to resume" if store is not None
                  else "; run it again")
        super().__init__(f"{what} died{how} while running {where}{resume}")

    def with_store(self, store: Path | None) -> WorkerDied:
        return WorkerDied(self.exitcode, self.chunk, store)


# ----------------------------------------------------------------------------- store
def _content_hash(kinds_line: str, body: str) -> str:
    """SHA-256 of a chunk's column kinds and rows (the part of the file after its first line)."""
    return hashlib.sha256(f"{kinds_line}\n{body}".encode()).hexdigest()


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
        except (OSError, UnicodeDecodeError):
            return None
        parts = head.split(" ")
        if len(parts) != 5 or " ".join(parts[:3]) != CHUNK_MAGIC or parts[3] != task.digest:
            return None
        if not kinds_line.startswith("# kinds "):
            return None
        if parts[4] != "sha256=" + _content_hash(kinds_line, "".join(rest)):
            return None  # edited (or damaged) after it was written: recompute it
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
        kinds_line = f"# kinds {json.dumps(table.kinds())}"
        body = table.csv_text()
        header = f"{CHUNK_MAGIC} {task.digest} sha256={_content_hash(kinds_line, body)}\n{kinds_line}\n"
        write_files_atomically(self.directory, {self.name(task.chunk): header + body})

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
    pool: concurrent.futures.ProcessPoolExecutor, futures: Sequence[concurrent.futures.Future[Any]],
    started: Sequence[Any] = (),
) -> None:
    """Stop a pool now: cancel what has not started, terminate the workers (running chunks are lost).

    ``started``: every process started since the pool was made, also one the pool has not
    registered yet (a worker is forked before the pool records it).
    """
    for fut in futures:
        fut.cancel()
    known = list((getattr(pool, "_processes", None) or {}).values())  # before shutdown() drops them
    processes = [*known, *(p for p in started if all(p is not k for k in known))]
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
        n_workers = min(self.workers, len(tasks))
        slots = ctx.Array("q", [-1] * (2 * n_workers), lock=False)  # (pid, chunk) per worker
        counter = ctx.Value("i", 0)
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=n_workers, mp_context=ctx, initializer=_worker_init,
            initargs=(warm, os.getpid(), slots, counter, loaded_plugins()),
        )
        futures: list[concurrent.futures.Future[ChunkOutput]] = []
        processes: dict[int, Any] = {}
        before = {id(c) for c in multiprocessing.active_children()}
        try:
            # the first submit forks the workers: an interrupt then would leave a worker that its
            # pool does not know yet (and the interpreter would wait for it forever at exit)
            with interrupts_deferred():
                futures = [pool.submit(_run_tracked, fn, t) for t in tasks]
            processes = dict(getattr(pool, "_processes", None) or {})
            for fut in concurrent.futures.as_completed(futures):
                try:
                    result = fut.result()
                except concurrent.futures.process.BrokenProcessPool:
                    raise _dead_worker(processes, slots) from None
                yield result
        except BaseException:  # Ctrl-C, a closed generator, a failed chunk: stop now, do not wait
            _abort_pool(pool, futures, [c for c in multiprocessing.active_children() if id(c) not in before])
            raise
        pool.shutdown(wait=True)


def _dead_worker(processes: dict[int, Any], slots: Any) -> WorkerDied:
    """The :class:`WorkerDied` of a broken pool: which worker died, how, and in which chunk.

    The pool's manager thread reaps the dead worker and then terminates (SIGTERM) the
    others, concurrently with this: exit codes are polled until all are known (at most
    a second), and one that is not the manager's SIGTERM is the cause.
    """
    running = {int(slots[2 * i]): int(slots[2 * i + 1]) for i in range(len(slots) // 2)}
    deadline = time.monotonic() + 1.0
    codes: dict[int, int] = {}
    while True:
        for pid, proc in processes.items():
            with contextlib.suppress(Exception):
                if pid not in codes and not proc.is_alive() and proc.exitcode is not None:
                    codes[pid] = proc.exitcode
        if len(codes) == len(processes) or time.monotonic() > deadline:
            break
        time.sleep(0.01)
    dead = [(pid, code) for pid, code in codes.items() if code != 0]
    if not dead:
        return WorkerDied(None, None)
    pid, code = min(dead, key=lambda d: d[1] == -signal.SIGTERM)  # the cause, not the manager's clean-up
    chunk = running.get(pid, -1)
    return WorkerDied(code, chunk if chunk >= 0 else None)








# ----------------------------------------------------------------------------- Dask connection










# ----------------------------------------------------------------------------- locking


# ----------------------------------------------------------------------------- output directory






# ----------------------------------------------------------------------------- progress


# ----------------------------------------------------------------------------- CLI
def add_execution_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers``, ``--chunk-size``, ``--dask`` and ``--no-progress`` (shared by the study commands)."""
    p.add_argument("--workers", type=int, default=None,
                   help=f"local worker processes (default: CPU count; at most {MAX_WORKERS_PER_CPU} per CPU)")
    p.add_argument("--chunk-size", type=int, default=None, help="runs per chunk (default: ~N/32, at most 50)")
    p.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run on a Dask cluster: a scheduler address (tcp://host:8786; connecting fails after "
                   f"{CONNECT_TIMEOUT_S:g} s), or local[:N] to start a local cluster of N worker processes for this "
                   "study (default N: CPU count)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
