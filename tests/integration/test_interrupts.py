"""Ctrl-C: a run stops within about a second, exits 130, and never becomes a result."""

from __future__ import annotations

import contextlib
import os
import select
import shutil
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
    # `run` prints the design rule just before the loop (the kernel is loaded, under a held Ctrl-C,
    # before that): wait for it, then a little, so the signal lands in the loop on any machine load
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], 120.0)
    assert ready and "plant.*" in proc.stdout.readline(), "the run never reached its loop"
    time.sleep(0.5)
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


# ----------------------------------------------------------------------------- signals in every phase (issue 20)
# A command passes through phases that each met signals badly once: start-up (the parser
# imports every command), the up-front checks, the kernel warm-up, the start of pool
# workers (a Ctrl-C lost, a worker never terminated and a hang at exit), the chunks, the
# figure imports (SIGTERM there aborted the interpreter, exit -6) and the writing. The
# trials below send SIGINT and SIGTERM after delays spread over a whole uninterrupted run,
# so every phase is hit: each must end with 130 and one line (or, if the run was already
# over, 0), leave no half-written file and no result table, and the same command run again
# must produce the table of the uninterrupted run.
#: a signal before this [s] can arrive while the interpreter itself starts, before any of
#: ehservo's code runs: it then ends the process by that signal (the shell's 143 or 130),
#: with nothing written; the trials start later so that they judge ehservo's handling
FIRST_DELAY = 0.25

MC_STUDY = ["montecarlo", "paper-nominal", "--n", "6", "--seed", "4", "--workers", "2", "--chunk-size", "1",
            "--no-progress", "--set", "sim.t_end=0.2"]
COMPARE_STUDY = ["compare", "--laws", "smc+fuzzy", "pid", "--scenarios", "paper-nominal", "--mc", "2", "--seed", "3",
                 "--workers", "2", "--chunk-size", "1", "--no-progress", "--set", "sim.t_end=0.2"]
TUNE_STUDY = ["tune", "smc+fuzzy", "--scenarios", "paper-nominal", "--draws", "1", "--maxiter", "2", "--popsize", "1",
              "--validate", "2", "--front-points", "0", "--seed", "9", "--workers", "2", "--no-progress",
              "--set", "sim.t_end=0.2"]
#: (argv, result file compared after resuming, extra arguments of the resumed run)
STUDIES = {"montecarlo": (MC_STUDY, "table.csv", []), "compare": (COMPARE_STUDY, "table.csv", []),
           "tune": (TUNE_STUDY, "evaluations.csv", ["--resume"])}


def _default_signals() -> None:
    """In the child: Ctrl-C and SIGTERM as a terminal gives them (a test run started in the background by a
    shell inherits Ctrl-C ignored, and Python then keeps ignoring it: every SIGINT trial would pass unheard)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _run_to_end(argv: list[str], out: Path, cwd: Path) -> tuple[float, subprocess.CompletedProcess[str]]:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "ehservo", *argv, "--out", str(out)], cwd=cwd, capture_output=True,
                          text=True, timeout=600, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    return time.perf_counter() - t0, done


def _data_lines(path: Path) -> list[str]:
    """A result table without its comment lines (which carry times and versions)."""
    return [line for line in path.read_text(encoding="utf-8").splitlines() if not line.startswith("#")]


def _interrupt_trials(name: str, tmp_path: Path, trials: int) -> list[tuple[float, str, int]]:
    argv, result, resume = STUDIES[name]
    duration, whole = _run_to_end(argv, tmp_path / "whole", tmp_path)
    assert whole.returncode == 0, whole.stderr
    expected = _data_lines(tmp_path / "whole" / result)
    outcomes = []
    for i in range(trials):
        delay = FIRST_DELAY + (duration - FIRST_DELAY) * (i + 0.5) / trials
        sig = (signal.SIGINT, signal.SIGTERM)[i % 2]
        out = tmp_path / f"cut{i}"
        proc = subprocess.Popen([sys.executable, "-m", "ehservo", *argv, "--out", str(out)], cwd=tmp_path, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"}, preexec_fn=_default_signals)
        try:
            time.sleep(delay)
            finished_before = proc.poll() is not None
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(sig)
            _, err = proc.communicate(timeout=60)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        where = f"{name}, {signal.Signals(sig).name} after {delay:.2f} s of {duration:.2f} s"
        outcomes.append((delay, signal.Signals(sig).name, proc.returncode))
        assert "Traceback" not in err and "Fatal Python error" not in err, f"{where}:\n{err}"
        leftovers = [p.name for p in out.rglob("*.tmp")] if out.exists() else []
        assert not leftovers, f"{where}: half-written {leftovers}"
        if proc.returncode == 0:  # it had finished, or finished writing as the signal came
            assert finished_before or (out / result).exists(), where
        else:
            assert proc.returncode == 130, f"{where}: exit {proc.returncode}\n{err}"
            lines = [line for line in err.splitlines() if line.strip()]
            assert lines[-1].startswith("ehservo: interrupted"), f"{where}:\n{err}"
            assert name == "tune" or not (out / result).exists(), f"{where}: a result table after an interrupt"
        again = subprocess.run([sys.executable, "-m", "ehservo", *argv, *resume, "--out", str(out)], cwd=tmp_path,
                               capture_output=True, text=True, timeout=600)
        assert again.returncode == 0, f"{where}: the run after it: {again.stderr}"
        assert _data_lines(out / result) == expected, f"{where}: resumed table differs from the uninterrupted one"
        shutil.rmtree(out)
    return outcomes


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals")
# montecarlo in the default run; compare and tune (16-18 s each cold) in the slow set, beside their
# many-signal trials (CI runs both sets)
@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n == "montecarlo" else pytest.mark.slow)
                                  for n in STUDIES])
def test_a_signal_in_any_phase_exits_130_and_the_study_resumes(name: str, tmp_path: Path) -> None:
    # a few delays by default (each trial is two runs); the slow test below spreads 16
    _interrupt_trials(name, tmp_path, trials=3 if name == "montecarlo" else 2)


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals")
@pytest.mark.parametrize("name", list(STUDIES))
def test_many_signals_over_a_whole_study(name: str, tmp_path: Path) -> None:
    _interrupt_trials(name, tmp_path, trials=16)
