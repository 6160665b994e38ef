"""Studies on a Dask cluster: the executor, the connection (a probe with a deadline first), failures as one line.

``--dask tcp://host:8786`` connects to a running scheduler (after :func:`probe_scheduler`),
``--dask local[:N]`` starts a local cluster; chunks are mapped with ``Client.map`` and a
worker that dies is reported with the chunk it ran. Needs ``distributed``
(``pip install 'ehservo[dask]'``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import socket
import struct
import time
from collections.abc import Generator, Iterator, Sequence
from typing import Any

from ehservo.config.registry import loaded_plugins
from ehservo.errors import ConfigError, SimulationError
from ehservo.study.execution import (
    CONNECT_TIMEOUT_S,
    MAX_WORKERS_PER_CPU,
    ChunkFn,
    ChunkOutput,
    ChunkTask,
    WorkerDied,
    _with_plugins,
    cpu_count,
    max_workers,
)

CONNECT_TIMEOUT = f"{CONNECT_TIMEOUT_S:g}s"


#: a Dask scheduler greets with a handshake of ~60 bytes; a first message announcing more
#: than this is not from a scheduler (read blindly, a random length is an EiB allocation)
MAX_HANDSHAKE_BYTES = 64 * 1024


MAX_HANDSHAKE_FRAMES = 16


@dataclasses.dataclass
class DaskExecutor:
    """Chunks on a Dask ``distributed`` cluster: ``client.map`` over chunks, results as they complete.

    ``address`` is a scheduler address (``tcp://host:port``, ``local[:N]``) or an existing
    ``Client`` (see :func:`dask_client`, which connects before anything is written).
    The scheduler reschedules the chunk of a worker that dies; a chunk is only lost if
    it kills workers repeatedly (Dask's ``allowed-failures``, default 3): then
    :class:`WorkerDied`.
    """

    address: Any

    def map_chunks(self, fn: ChunkFn, tasks: Sequence[ChunkTask]) -> Generator[ChunkOutput, None, None]:
        with dask_client(self.address) as client:
            yield from _dask_map(client, fn, tasks)


def _dask_map(client: Any, fn: ChunkFn, tasks: Sequence[ChunkTask]) -> Generator[ChunkOutput, None, None]:
    from distributed import as_completed

    futures: list[Any] = []
    if not tasks:
        return
    try:
        # keys from the task hash: unique per chunk content, so retries and repeated
        # submissions of identical work are recognised by the scheduler
        keys = [f"ehservo-chunk-{t.chunk:05d}-{t.digest[:16]}" for t in tasks]
        chunk_of = dict(zip(keys, (t.chunk for t in tasks)))
        plugins = loaded_plugins()
        run = functools.partial(_with_plugins, plugins, fn) if plugins else fn
        futures = client.map(run, list(tasks), key=keys, pure=False)
        for fut in as_completed(futures):
            try:
                result = fut.result()
            except Exception as exc:
                raise _dask_failure(exc, chunk_of.get(str(fut.key)), client) from None
            fut.release()
            yield result
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(futures)
        raise


def _dask_failure(exc: Exception, chunk: int | None, client: Any) -> Exception:
    """What a chunk that failed on Dask means for the user (one line), or ``exc`` itself if it is a bug."""
    name = type(exc).__name__
    if name == "KilledWorker":
        return WorkerDied(None, chunk, what="a Dask worker (repeatedly)")
    if name in ("CommClosedError", "CancelledError", "FutureCancelledError") or isinstance(exc, OSError | TimeoutError):
        address = getattr(getattr(client, "scheduler", None), "address", "?")
        where = f"chunk {chunk}" if chunk is not None else "a chunk"
        return SimulationError(f"lost the Dask scheduler at {address} while running {where} ({name})")
    return exc


def parse_dask_address(text: str) -> tuple[str, int | None]:
    """``("local", N)`` for ``local`` / ``local:N``, else ``(address, None)`` (checked for form)."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError("--dask", f"must be a scheduler address (tcp://host:port) or local[:N], got {text!r}")
    text = text.strip()
    if text == "local" or text.startswith("local:"):
        if text == "local":
            return "local", None
        raw = text[len("local:"):]
        try:
            n = int(raw)
        except ValueError:
            raise ConfigError("--dask", f"local:N needs a worker count N, got {raw!r}") from None
        if not 1 <= n <= max_workers():
            raise ConfigError("--dask", f"local:N needs 1 <= N <= {max_workers()} ({MAX_WORKERS_PER_CPU} per CPU), "
                              f"got {n}")
        return "local", n
    return text, None


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a TCP scheduler address, or None for other protocols (tls://, inproc://, ...)."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if scheme != "tcp":
        return None
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError("--dask", f"a TCP scheduler address looks like tcp://host:port, got {address!r}")
    return host, int(port)


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError
        sock.settimeout(remaining)
        chunk = sock.recv(min(n - len(buf), 65536))
        if not chunk:
            raise ConnectionResetError("the connection was closed")
        buf += chunk
    return bytes(buf)


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Check that a TCP endpoint greets like a Dask scheduler, within ``timeout`` seconds.

    A scheduler sends its handshake as soon as a connection is accepted: an 8-byte
    length, then that many bytes of frames (a frame count and the frames' lengths first).
    Reading it here, with a deadline and a size limit, turns an endpoint that accepts and
    says nothing (Dask would wait forever) and one that sends anything else (Dask would
    allocate whatever length its first 8 bytes say) into one line. Other protocols
    (``tls://``, ...) are left to Dask.

    Why not only ``Client(address, timeout=...)``, the supported route: measured with
    distributed 2026.11.0, its timeout does not cover the handshake. Against an endpoint
    that accepts and stays silent, ``Client(..., timeout="3s")`` returned only when the
    peer closed the connection 60 s later (never, if it does not); against an HTTP server
    it raised ``MemoryError: Unable to allocate 3.07 EiB``. The client still gets its
    timeout (:data:`CONNECT_TIMEOUT`) for everything after the probe.

    Raises
    ------
    ConfigError
        Keyed ``--dask``: cannot connect, no handshake in time, or not a Dask handshake.
    """
    hp = _host_port(address)
    if hp is None:
        return
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection(hp, timeout=timeout)
    except OSError as exc:
        raise ConfigError("--dask", f"cannot connect to the scheduler at {address}: {exc.strerror or exc}") from None
    try:
        try:
            (total,) = struct.unpack("<Q", _recv_exactly(sock, 8, deadline))
            if not 16 <= total <= MAX_HANDSHAKE_BYTES:
                raise ValueError(f"its first message announces {total:,} bytes")
            body = _recv_exactly(sock, total, deadline)
            (n_frames,) = struct.unpack_from("<Q", body)
            if not 1 <= n_frames <= MAX_HANDSHAKE_FRAMES or 8 * (n_frames + 1) > total:
                raise ValueError(f"its first message has {n_frames:,} frames")
            lengths = struct.unpack_from(f"<{n_frames}Q", body, 8)
            if sum(lengths) != total - 8 * (n_frames + 1):
                raise ValueError("its first message is not a framed Dask message")
        except TimeoutError:
            raise ConfigError(
                "--dask", f"{address} accepted the connection but sent no Dask handshake within {timeout:g} s: "
                "is it a Dask scheduler (not a worker, dashboard or other service)?"
            ) from None
        except ValueError as exc:
            raise ConfigError("--dask", f"{address} is not a Dask scheduler: {exc}") from None
        except OSError as exc:
            raise ConfigError("--dask", f"{address} is not a Dask scheduler: {exc.strerror or exc} during the "
                              "handshake") from None
    finally:
        sock.close()


@contextlib.contextmanager
def dask_client(address: Any) -> Iterator[Any]:
    """A connected ``distributed.Client`` for ``address``, closed afterwards (a Client given is used as is).

    ``local`` or ``local:N`` starts a ``LocalCluster`` of N worker processes (default: the
    CPU count), one thread each, on the loopback interface, and closes it afterwards.
    Anything else is a scheduler address: :func:`probe_scheduler` checks it first, then
    the client connects with a :data:`CONNECT_TIMEOUT_S` timeout. Every failure to get a
    working client is a :class:`ConfigError` keyed ``--dask``.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--dask", "needs the distributed package: pip install 'ehservo[dask]'") from None
    if isinstance(address, Client):
        yield address
        return
    target, n_local = parse_dask_address(address)
    cluster = None
    try:
        if target == "local":
            n = n_local or cpu_count()
            try:
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None)
                client = Client(cluster, timeout=CONNECT_TIMEOUT)
            except (OSError, RuntimeError, TimeoutError, ValueError) as exc:
                raise ConfigError("--dask", f"cannot start a local Dask cluster of {n} workers: {exc}") from None
        else:
            probe_scheduler(target)
            try:
                client = Client(target, timeout=CONNECT_TIMEOUT)
            except Exception as exc:  # anything Dask raises here is a failure to connect
                raise ConfigError("--dask", f"cannot connect to the scheduler at {target}: "
                                  f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
        try:
            yield client
        finally:
            with contextlib.suppress(Exception):
                client.close()
    finally:
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()
