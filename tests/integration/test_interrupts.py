"""Ctrl-C: a run stops within about a second, exits 130, and never becomes a result."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

#: the run is long enough to be interrupted mid-kernel: 600 s simulated at h = 1e-5 s (6e7 steps, ~15 s)
LONG_RUN = ["sim.t_end=600", "sim.h=1e-5", "sim.log_every=10000"]
#: the promise is "within a second"; the kernel polls its abort flag once per controller sample
STOP_WITHIN = 2.0  # s, with margin for a loaded CI machine


def _start(args: list[str], tmp_path: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "ehservo", *args], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _warm(tmp_path: Path) -> None:
    # compile (or load) the kernel first, so the interrupt lands inside the simulation
    out = subprocess.run([sys.executable, "-m", "ehservo", "run", "paper-nominal", "--out", str(tmp_path / "warm"),
                          "--set", "sim.t_end=0.01", "--set", "sim.h=1e-5"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_ctrl_c_during_a_run_exits_130_and_writes_nothing(tmp_path: Path) -> None:
    _warm(tmp_path)
    out = tmp_path / "run-out"
    proc = _start(["run", "paper-nominal", "--out", str(out), *[a for s in LONG_RUN for a in ("--set", s)]], tmp_path)
    time.sleep(3.0)  # imports, kernel load, well into the loop
    assert proc.poll() is None, proc.communicate()
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 130, err
    assert elapsed < STOP_WITHIN, f"took {elapsed:.2f} s to stop"
    assert "Traceback" not in err
    assert not (out / "signals.csv").exists() and not (out / "run.json").exists()
    assert not [p for p in out.rglob("*.tmp")] if out.exists() else True
