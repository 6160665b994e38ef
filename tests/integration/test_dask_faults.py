"""Dask faults: an endpoint that is not a scheduler fails fast and cleanly, before anything is written.

Issue 9, section 4: an endpoint that accepts TCP but never answers hung forever; one that
sends garbage ended in a 3 EiB allocation; ``manifest.json`` was written before
connecting. Now the first is one line after the connect timeout
(:data:`ehservo.study.execution.CONNECT_TIMEOUT_S`), the second one line at once, and
neither creates ``--out``. ``--dask local[:N]`` starts a LocalCluster for the study and
closes it afterwards.
"""

from __future__ import annotations

import contextlib
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from ehservo.errors import ConfigError
from ehservo.study.dask import parse_dask_address, probe_scheduler
from ehservo.study.execution import CONNECT_TIMEOUT_S

pytest.importorskip("distributed")

#: the promise: a bad endpoint fails within the connect timeout, plus interpreter start-up
FAIL_WITHIN = CONNECT_TIMEOUT_S + 15.0
STUDY = ("montecarlo", "paper-nominal", "--n", "2", "--seed", "1", "--no-progress", "--set", "sim.t_end=0.01")


class FakeEndpoint:
    """A TCP server on the loopback that accepts connections and does ``respond(conn)`` with each."""

    def __init__(self, respond: Callable[[socket.socket], None]) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.respond = respond
        self.conns: list[socket.socket] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def _serve(self) -> None:
        self.sock.settimeout(0.1)
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self.conns.append(conn)
            with contextlib.suppress(OSError):
                self.respond(conn)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        for c in self.conns:
            c.close()
        self.sock.close()


def _silent(conn: socket.socket) -> None:
    """Accept and say nothing (the connection stays open)."""


def _garbage(conn: socket.socket) -> None:
    """Random bytes whose first 8 announce an absurd length, as a wrong service would send."""
    conn.sendall(struct.pack("<Q", 3 * 2**60) + os.urandom(4096))


def _random(conn: socket.socket) -> None:
    conn.sendall(os.urandom(65536))


@contextlib.contextmanager
def endpoint(respond: Callable[[socket.socket], None]) -> Iterator[FakeEndpoint]:
    ep = FakeEndpoint(respond)
    try:
        yield ep
    finally:
        ep.close()


def _cli(args: list[str], cwd: Path, timeout: float) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "ehservo", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "MPLBACKEND": "Agg"})
    return proc, time.perf_counter() - t0


def _one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1 and lines[0].startswith("ehservo: error: --dask"), stderr
    return lines[0]


WRONG_ENDPOINTS = [
    ("montecarlo", _silent, "no Dask handshake within"),
    ("montecarlo", _garbage, "not a Dask scheduler"),
    ("montecarlo", _random, "not a Dask scheduler"),
    # the handshake timeout runs out in full (~11 s): montecarlo-silent stays in the default set
    pytest.param("sweep", _silent, "no Dask handshake within", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("command", "respond", "fragment"), WRONG_ENDPOINTS,
                         ids=["montecarlo-silent", "montecarlo-garbage-length", "montecarlo-random-bytes",
                              "sweep-silent"])
def test_a_wrong_endpoint_is_one_line_and_writes_nothing(
    tmp_path: Path, command: str, respond: Callable[[socket.socket], None], fragment: str
) -> None:
    argv = list(STUDY) if command == "montecarlo" else ["sweep", "paper-nominal", "--grid", "plant.m=20:30:2",
                                                         "--no-progress", "--set", "sim.t_end=0.01"]
    with endpoint(respond) as ep:
        proc, elapsed = _cli([*argv, "--dask", ep.address, "--out", str(tmp_path / "out")], tmp_path,
                             timeout=FAIL_WITHIN + 30)
    assert proc.returncode == 2, proc.stderr
    line = _one_error_line(proc.stderr)
    assert fragment in line and ep.address in line, line
    assert elapsed < FAIL_WITHIN, f"took {elapsed:.1f} s"
    assert not (tmp_path / "out").exists()  # no manifest.json, no directory: nothing before connecting


def test_nothing_listening_is_one_line(tmp_path: Path) -> None:
    with socket.create_server(("127.0.0.1", 0)) as s:
        port = s.getsockname()[1]  # closed when the block ends: nothing listens there
    proc, _elapsed = _cli([*STUDY, "--dask", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "out")], tmp_path,
                         timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "cannot connect" in _one_error_line(proc.stderr)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["local:0", "local:x", "local:100000", "tcp://127.0.0.1:notaport", ""])
def test_bad_dask_addresses_are_one_line(tmp_path: Path, address: str) -> None:
    proc, _ = _cli([*STUDY, "--dask", address, "--out", str(tmp_path / "out")], tmp_path, timeout=60)
    assert proc.returncode == 2, proc.stderr
    _one_error_line(proc.stderr)
    assert not (tmp_path / "out").exists()


def test_probe_refuses_garbage_without_allocating() -> None:
    """The probe reads at most MAX_HANDSHAKE_BYTES whatever the first 8 bytes announce."""
    with endpoint(_garbage) as ep:
        t0 = time.perf_counter()
        with pytest.raises(ConfigError, match="announces 3,458,764,513,820,540,928 bytes"):
            probe_scheduler(ep.address, timeout=5)
        assert time.perf_counter() - t0 < 5


def test_library_run_batch_connects_before_writing(tmp_path: Path) -> None:
    from ehservo.study.runner import run_batch

    with endpoint(_garbage) as ep, pytest.raises(ConfigError, match="not a Dask scheduler"):
        run_batch("paper-nominal", [{}, {}], sets=["sim.t_end=0.01"], out_dir=tmp_path / "out", dask=ep.address)
    assert not (tmp_path / "out" / "chunks").exists()


def test_parse_dask_address() -> None:
    assert parse_dask_address("local") == ("local", None)
    assert parse_dask_address("local:2") == ("local", 2)
    assert parse_dask_address(" tcp://h:1 ") == ("tcp://h:1", None)
    with pytest.raises(ConfigError, match="--dask"):
        parse_dask_address("local:-1")


def _descendants(pid: int) -> set[int]:
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        with contextlib.suppress(OSError):
            for task in os.listdir(f"/proc/{p}/task"):
                with contextlib.suppress(OSError), open(f"/proc/{p}/task/{task}/children") as fh:
                    kids = {int(x) for x in fh.read().split()}
                    todo += list(kids - out)
                    out |= kids
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux /proc")
def test_dask_local_cluster_runs_the_study_and_closes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "ehservo", *STUDY, "--n", "4", "--dask", "local:2",
                             "--out", str(out)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    seen: set[int] = set()
    while proc.poll() is None:
        seen |= _descendants(proc.pid)
        time.sleep(0.1)
    stdout, stderr = proc.communicate()
    assert proc.returncode == 0, stderr
    assert "4 runs" in stdout and (out / "table.csv").is_file()
    assert "Traceback" not in stderr
    assert len(seen) >= 2, "no worker processes were started"

    def gone(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
        except OSError:
            return True

    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not all(gone(p) for p in seen):
        time.sleep(0.1)
    assert all(gone(p) for p in seen), "the local cluster outlived the study"
