"""Fault injection: bad input and faults never cost more than one clean line (issue 9, section 4).

The promise, for every command: bad input -> exit status 2 and ONE line on stderr,
``ehservo: error: <key or file>: <what is wrong and what is allowed>`` (argparse errors:
the usage line(s), then that line), no traceback, nothing written (the ``--out``
directory absent or unchanged), no hang; Ctrl-C or SIGTERM -> exit 130 within about a
second, nothing half-written.

Every case drives the real command line in a subprocess (``python -m ehservo ...``) in a
directory of its own. The cases of :data:`CASES` fail before any simulation, so they are
started together (:func:`outcomes` runs the selected ones concurrently) and each test
only judges its own outcome; the worker, signal and study tests below simulate briefly.
The compiled-kernel cache (``~/.cache/ehservo`` or ``$EHSERVO_CACHE_DIR``) is shared with
every other test run; :func:`warm` makes sure it holds the paper kernels first.

Measuring another version: ``EHSERVO_FAULTS_PYTHON=/other/venv/bin/python`` and
``EHSERVO_FAULTS_MODULE=ehservo.cli`` run the same cases against it, and
``EHSERVO_FAULTS_FLAT_KEYS=1`` translates law keys (``controller.smc.K``) to the flat
keys of versions before the per-law tables (``controller.K``).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import json
import os
import re
import resource
import select
import shutil
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

PYTHON = os.environ.get("EHSERVO_FAULTS_PYTHON", sys.executable)
MODULE = os.environ.get("EHSERVO_FAULTS_MODULE", "ehservo")
FLAT_KEYS = os.environ.get("EHSERVO_FAULTS_FLAT_KEYS", "") not in ("", "0")
POSIX = sys.platform != "win32"
ROOT = POSIX and os.geteuid() == 0

#: a case that has not finished after this long hangs (the slowest clean case takes ~3 s)
CASE_TIMEOUT = 45.0
#: concurrent case processes (they are I/O- and import-bound, not compute-bound)
PARALLEL = 6
#: address space of a case process (RLIMIT_AS): a case that tries to plan 1e9 runs or allocate a
#: 50 GB log fails in it instead of taking the machine down (a clean case needs ~0.5 GB)
CASE_MEMORY = 4 * 1024**3
#: a "full disk": writes beyond this many bytes per file fail with EFBIG (RLIMIT_FSIZE)
FULL_DISK_BYTES = 16 * 1024
#: the promise is "within about a second"; margin for a loaded machine
STOP_WITHIN = 3.0
ERROR_PREFIX = "ehservo: error:"
MIB = 1024 * 1024

# short, fast runs: every valid part of a command line below costs well under a second
SHORT = ("--set", "sim.t_end=0.01")
MC = ("montecarlo", "paper-nominal", "--n", "2", "--seed", "1", "--workers", "1", "--no-progress", *SHORT)
SWEEP = ("sweep", "paper-nominal", "--grid", "plant.m=20:30:2", "--workers", "1", "--no-progress", *SHORT)
RUN = ("run", "paper-nominal", *SHORT)
LONG_NAME = "n" * 300  # beyond NAME_MAX (255 bytes)


def _flat(arg: str) -> str:
    """A per-law key in the flat form of older versions (``controller.smc.K`` -> ``controller.K``)."""
    return re.sub(r"controller\.(smc|fuzzy-pi|pid|open-loop|sensor)\.", "controller.", arg)


# ----------------------------------------------------------------------------- set-ups
def _write(path: Path, data: str | bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data, encoding="utf-8")


def scenario_text(reference: str = "", controller: str = "", extra: str = "") -> str:
    """A short paper-like scenario (0.01 s) with the given [reference] / [controller] tables."""
    controller = controller or (
        '[controller]\ntype = "smc"\nTs = 1e-3\n'
        + ("K = 3500.0\n" if FLAT_KEYS else "[controller.smc]\nK = 3500.0\n")
    )
    reference = reference or '[reference]\ntype = "constant"\nx0 = 0.0\n'
    return f"[sim]\nt_end = 0.01\nh = 1e-4\n\n{controller}\n{reference}\n{extra}"


def open_loop_text(file: str) -> str:
    body = f'signal = "csv"\nfile = "{file}"\n'
    if FLAT_KEYS:
        return f'[controller]\ntype = "open-loop"\nTs = 1e-3\n{body}'
    return f'[controller]\ntype = "open-loop"\nTs = 1e-3\n[controller.open-loop]\n{body}'


def _big_csv(path: Path, size: int) -> None:
    """A valid (t, x) table of ``size`` bytes, written in blocks (fast, little memory)."""
    rows = "".join(f"{i * 1e-4:.6f},0.0000000000\n" for i in range(20000))
    with path.open("w", encoding="ascii") as fh:
        fh.write("t,x\n")
        written, i0 = 4, 0
        while written < size:
            block = rows if i0 == 0 else "".join(f"{(i0 + i) * 1e-4:.6f},0.0000000000\n" for i in range(20000))
            fh.write(block)
            written += len(block)
            i0 += 20000


def _device_null(d: Path) -> str:
    """A character device like /dev/null inside the case directory (root may replace /dev/null itself)."""
    target = d / "null"
    if ROOT:
        with contextlib.suppress(OSError):
            os.mknod(target, stat.S_IFCHR | 0o666, os.makedev(1, 3))
            return str(target)
    return "/dev/null"


def _fifo(name: str) -> Callable[[Path], None]:
    def make(d: Path) -> None:
        os.mkfifo(d / name)

    return make


def _files(**contents: str | bytes) -> Callable[[Path], None]:
    """Set-up: write files (names with '__' for '/') in the case directory."""

    def make(d: Path) -> None:
        for name, data in contents.items():
            _write(d / name.replace("__", "/"), data)

    return make


def _all(*steps: Callable[[Path], None]) -> Callable[[Path], None]:
    def make(d: Path) -> None:
        for s in steps:
            s(d)

    return make


def _plain_file(d: Path) -> None:
    _write(d / "file", "not a directory\n")


def _readonly_dir(d: Path) -> None:
    (d / "ro").mkdir()
    (d / "ro").chmod(0o555)


def _existing_dir(d: Path) -> None:
    (d / "dir").mkdir()


def _mc_summary(n: int = 4, **over: Any) -> str:
    mc = {"scenario": "paper-nominal", "n": n, "seed": 1, "sets": ["sim.t_end=0.01"], "mode": "coefficients",
          "vary": {}, "uncertainty": 0.5, "options": {"auto_step": True, "snap_ts": False}, **over}
    return json.dumps({"configuration": {"montecarlo": mc, "base": {}}})


# ----------------------------------------------------------------------------- cases
@dataclasses.dataclass(frozen=True)
class Case:
    """One bad input and what the command must do with it.

    ``argv`` may contain ``{d}`` (the case directory) and ``{null}`` (a /dev/null-like
    device). ``needles`` must all appear in the error line: the key or file, and the
    allowed range or the size.
    """

    id: str
    family: str
    argv: tuple[str, ...]
    needles: tuple[str, ...] = ()
    code: int = 2
    usage: bool = False
    setup: Callable[[Path], None] | None = None
    readonly: bool = False  # run without CAP_DAC_OVERRIDE, so root too meets read-only directories
    fsize: int | None = None  # RLIMIT_FSIZE: a full disk
    forbidden: tuple[str, ...] = ()  # must appear nowhere in the output (file contents)
    warning: str | None = None  # not an error: exit `code` and one "ehservo: warning:" line with this text

    def command(self, d: Path) -> list[str]:
        null = str(d / "null") if (d / "null").exists() else "/dev/null"
        args = [a.replace("{d}", str(d)).replace("{null}", null) for a in self.argv]
        return [_flat(a) for a in args] if FLAT_KEYS else args


OUT_KINDS: dict[str, tuple[str, str, Callable[[Path], None] | None, tuple[str, ...]]] = {
    # kind: (--out of a directory command, --out of fuzzy-table, set-up, needles)
    "is-a-file": ("{d}/file", "{d}/dir", _all(_plain_file, _existing_dir), ("--out",)),
    "under-a-file": ("{d}/file/out", "{d}/file/table.csv", _plain_file, ("--out", "file")),
    "under-proc": ("/proc/ehservo-fault-out", "/proc/ehservo-fault.csv", None, ("--out", "/proc")),
    "read-only": ("{d}/ro/out", "{d}/ro/table.csv", _readonly_dir, ("--out", "ro")),
    "dev-null": ("{null}", "{null}", None, ("--out", "null")),
    "too-long": ("{d}/" + LONG_NAME, "{d}/" + LONG_NAME + ".csv", None, ("--out", "too long")),
    "empty": ("", "", None, ("--out",)),
}
OUT_COMMANDS: dict[str, tuple[str, ...]] = {
    "run": RUN,
    "paper": ("paper", "--quiet"),
    "fuzzy-table": ("fuzzy-table", "--n", "5"),
    "montecarlo": MC,
    "sweep": SWEEP,
}


def _output_cases() -> list[Case]:
    cases = []
    for cmd, argv in OUT_COMMANDS.items():
        for kind, (out_dir, out_file, setup, needles) in OUT_KINDS.items():
            out = out_file if cmd == "fuzzy-table" else out_dir
            cases.append(Case(f"out-{cmd}-{kind}", "output paths", (*argv, "--out", out), needles, setup=setup,
                              readonly=kind == "read-only"))
    # a full disk: the write fails after the run; nothing is left behind, the directory included
    cases.append(Case("out-run-full-disk", "output paths", ("run", "paper-nominal", "--set", "sim.t_end=0.5",
                                                            "--out", "{d}/out"),
                      ("--out", "signals.csv"), fsize=FULL_DISK_BYTES))
    cases.append(Case("out-fuzzy-table-full-disk", "output paths",
                      ("fuzzy-table", "--n", "101", "--out", "{d}/out/table.csv"), ("--out", "table.csv"),
                      fsize=FULL_DISK_BYTES))
    return cases


DEEP = 50_000
INPUT_CASES = [
    # each value inside its own range, the combination without a finite model (5) or a stable step
    Case("in-extreme-area", "input files", (*RUN, "--set", "plant.A=1e308", "--out", "{d}/out"),
         ("plant", "design model")),
    Case("in-tiny-design-mass", "input files", (*RUN, "--set", "design.m=5e-324", "--out", "{d}/out"),
         ("design", "design model")),
    Case("in-extreme-flow-gain", "input files", (*RUN, "--set", "plant.k_v=1e308", "--out", "{d}/out"),
         ("plant", "b_gain")),
    Case("in-extreme-bulk-modulus", "input files", (*RUN, "--set", "plant.beta_e=1e300", "--out", "{d}/out"),
         ("sim.h", "use sim.h <= 1.98e-295 s")),
    Case("in-non-utf8", "input files", ("run", "{d}/bad.toml", "--out", "{d}/out"), ("scenario", "bad.toml", "UTF-8"),
         setup=_files(**{"bad.toml": b"[sim]\nt_end = 0.01\n# caf\xe9 \xff\xfe\n"})),
    Case("in-deep-arrays", "input files", ("run", "{d}/deep.toml", "--out", "{d}/out"), ("scenario", "deep"),
         setup=_files(**{"deep.toml": "x = " + "[" * DEEP + "]" * DEEP + "\n"})),
    Case("in-deep-inline-tables", "input files", ("run", "{d}/deep.toml", "--out", "{d}/out"), ("scenario", "deep"),
         setup=_files(**{"deep.toml": "x = " + "{a = " * 2000 + "1" + "}" * 2000 + "\n"})),
    Case("in-deep-dotted-key", "input files", ("run", "{d}/deep.toml", "--out", "{d}/out"), ("scenario", "deep"),
         setup=_files(**{"deep.toml": "a" + ".a" * 200_000 + " = 1\n"})),
    Case("in-array-of-tables", "input files", ("run", "{d}/aot.toml", "--out", "{d}/out"), ("controller", "table"),
         setup=_files(**{"aot.toml": '[[controller]]\ntype = "smc"\n[[controller]]\ntype = "pid"\n'})),
    Case("in-set-table-to-number", "input files", (*RUN, "--set", "controller=5", "--out", "{d}/out"),
         ("controller",)),
    Case("in-set-value-under-number", "input files", (*RUN, "--set", "sim.h.x=5", "--out", "{d}/out"), ("sim.h",)),
    Case("in-int-past-64-bits-file", "input files", ("run", "{d}/big.toml", "--out", "{d}/out"),
         ("sim.log_every", "64-bit"), setup=_files(**{"big.toml": "[sim]\nlog_every = 99999999999999999999\n"})),
    Case("in-int-past-64-bits-set", "input files", (*RUN, "--set", "sim.log_every=99999999999999999999",
                                                    "--out", "{d}/out"), ("sim.log_every",)),
    Case("in-int-5000-digits-set", "input files", (*RUN, "--set", "sim.log_every=" + "9" * 5000, "--out", "{d}/out"),
         ("sim.log_every",)),
    Case("in-deep-value-set", "input files", (*RUN, "--set", "sim.x0=" + "[" * 5000 + "]" * 5000, "--out", "{d}/out"),
         ("sim.x0",)),
    Case("in-dev-zero-scenario", "input files", ("run", "/dev/zero", "--out", "{d}/out"),
         ("scenario", "/dev/zero", "not a regular file")),
    Case("in-fifo-scenario", "input files", ("run", "{d}/fifo.toml", "--out", "{d}/out"),
         ("scenario", "fifo.toml", "FIFO"), setup=_fifo("fifo.toml")),
    Case("in-dev-zero-plant-file", "input files", (*RUN, "--set", "plant.file=/dev/zero", "--out", "{d}/out"),
         ("plant.file", "/dev/zero")),
    Case("in-fifo-reference-csv", "input files", ("run", "{d}/s.toml", "--out", "{d}/out"),
         ("reference.path", "fifo.csv", "FIFO"),
         setup=_all(_fifo("fifo.csv"), _files(**{"s.toml": scenario_text('[reference]\ntype = "csv"\n'
                                                                          'path = "fifo.csv"\n')}))),
    Case("in-dev-zero-open-loop-csv", "input files", ("run", "{d}/s.toml", "--out", "{d}/out"),
         ("controller.open-loop.file", "/dev/zero"),
         setup=_files(**{"s.toml": scenario_text(controller=open_loop_text("/dev/zero"))})),
    Case("in-params-file-dev-zero", "input files", ("params", "--file", "/dev/zero"), ("/dev/zero", "regular file")),
    Case("in-params-file-fifo", "input files", ("params", "--file", "{d}/p.toml"), ("p.toml", "FIFO"),
         setup=_fifo("p.toml")),
    Case("in-params-file-empty", "input files", ("params", "--file", ""), ("--file",)),
    Case("in-params-set-table", "input files", ("params", "--set", "plant=5"), ("plant",)),
    Case("in-replay-corrupt-summary", "input files", ("montecarlo", "paper-nominal", "--out", "{d}/out",
                                                      "--replay", "1"), ("summary.json",),
         setup=_files(**{"out__summary.json": '{"configuration": {"montecarlo": '})),
    Case("in-replay-summary-wrong-types", "input files", ("montecarlo", "paper-nominal", "--out", "{d}/out",
                                                          "--replay", "1"), ("summary.json",),
         setup=_files(**{"out__summary.json": _mc_summary(vary=["plant.m"])})),
    Case("in-replay-summary-fifo", "input files", ("montecarlo", "paper-nominal", "--out", "{d}/out",
                                                   "--replay", "1"), ("summary.json", "FIFO"),
         setup=_all(lambda d: (d / "out").mkdir(), _fifo("out/summary.json"))),
    Case("in-replay-ragged-table", "input files", ("montecarlo", "paper-nominal", "--out", "{d}/out",
                                                   "--replay", "1"), ("table.csv", "line 3"),
         setup=_files(**{"out__summary.json": _mc_summary(),
                                               "out__table.csv": "index,seed,spawn_key\n0,1,0\n1,1\n"})),
]

SIZE_CASES = [
    Case("size-montecarlo-n-1e9", "sizes", (*MC[:3], "1e9", *MC[4:], "--out", "{d}/out"), ("--n", "10,000,000")),
    Case("size-sweep-1e9-points", "sizes", ("sweep", "paper-nominal", "--grid", "plant.m=10:50:1000000000",
                                            "--out", "{d}/out"), ("plant.m", "10,000,000")),
    Case("size-sweep-2d-1.6e9-points", "sizes", ("sweep", "paper-nominal", "--grid", "plant.m=10:50:40000",
                                                 "--grid", "plant.k_v=1e-5:1e-4:40000", "--out", "{d}/out"),
         ("--grid", "1,600,000,000")),
    Case("size-99MB-csv-reference", "sizes", ("run", "{d}/s.toml", "--out", "{d}/out"),
         ("reference.path", "big.csv", "MiB"),
         setup=_all(lambda d: _big_csv(d / "big.csv", 99 * MIB),
                    _files(**{"s.toml": scenario_text('[reference]\ntype = "csv"\npath = "big.csv"\n')}))),
    Case("size-fuzzy-table-n-30000", "sizes", ("fuzzy-table", "--n", "30000", "--out", "{d}/out/t.csv"),
         ("--n", "2001")),
    Case("size-h-1e-8-log-every-1", "sizes", ("run", "paper-nominal", "--set", "sim.h=1e-8", "--set",
                                              "sim.log_every=1", "--out", "{d}/out"), ("sim.log_every", "rows")),
    Case("size-t-end-3600", "sizes", ("run", "paper-nominal", "--set", "sim.t_end=3600", "--out", "{d}/out"),
         ("sim.", "rows")),
    Case("size-workers-100000", "sizes", (*MC, "--workers", "100000", "--out", "{d}/out"), ("--workers",)),
    Case("size-chunk-size-1e8", "sizes", (*MC, "--chunk-size", "100000000", "--out", "{d}/out"), ("--chunk-size",)),
]

SILENT_CASES = [
    # a reference beyond the end stops is physically possible (the piston stops there), so it is a
    # warning, printed before the run, and not an error; --strict makes it fail with status 3
    Case("silent-reference-outside-stroke", "silently accepted",
         ("run", "paper-nominal", "--set", "sim.t_end=0.05", "--set",
          "reference.moves=[{to = 0.15, start = 0.0, duration = 0.02}]", "--out", "{d}/out"),
         code=0, warning="leaves the stroke"),
    Case("silent-reference-outside-stroke-strict", "silently accepted",
         ("run", "paper-nominal", "--strict", "--set", "sim.t_end=0.05", "--set",
          "reference.moves=[{to = -0.2, start = 0.0, duration = 0.02}]", "--out", "{d}/out"),
         code=3, warning="leaves the stroke"),
    Case("silent-x0-0.5", "silently accepted", (*RUN, "--set", "sim.x0=0.5", "--out", "{d}/out"),
         ("sim.x0", "0.1")),
    Case("silent-chunk-size-0-montecarlo", "silently accepted", (*MC, "--chunk-size", "0", "--out", "{d}/out"),
         ("--chunk-size", "[1,")),
    Case("silent-chunk-size-0-sweep", "silently accepted", (*SWEEP, "--chunk-size", "0", "--out", "{d}/out"),
         ("--chunk-size", "[1,")),
    Case("silent-replay-beyond-n-seed", "silently accepted", ("montecarlo", "paper-nominal", "--n", "4", "--seed",
                                                              "1", "--replay", "7", "--out", "{d}/out"),
         ("--replay", "0 to 3")),
    Case("silent-replay-beyond-n-summary", "silently accepted", ("montecarlo", "paper-nominal", "--replay", "9",
                                                                 "--out", "{d}/out"), ("--replay", "0 to 3"),
         setup=_files(**{"out__summary.json": _mc_summary(n=4)})),
    Case("silent-open-loop-csv-missing-montecarlo", "silently accepted",
         ("montecarlo", "{d}/s.toml", "--n", "3", "--seed", "1", "--workers", "1", "--no-progress",
          "--out", "{d}/out"),
         ("controller.open-loop.file", "missing.csv"),
         setup=_files(**{"s.toml": scenario_text(controller=open_loop_text("missing.csv"))})),
    Case("silent-open-loop-csv-bad-sweep", "silently accepted",
         ("sweep", "{d}/s.toml", "--grid", "plant.m=20:30:3", "--workers", "1", "--no-progress", "--out", "{d}/out"),
         ("controller.open-loop.file", "bad.csv"),
         setup=_files(**{"bad.csv": "t,u\n0,1\nx,2\n",
                         "s.toml": scenario_text(controller=open_loop_text("bad.csv"))})),
    Case("silent-t-end-off-grid-montecarlo", "silently accepted",
         (*MC, "--set", "sim.t_end=0.0105", "--out", "{d}/out"), ("sim.t_end", "controller.Ts")),
    Case("silent-unstable-step-sweep", "silently accepted",
         ("sweep", "paper-nominal", "--grid", "controller.smc.K=3000:4000:2", "--workers", "1", "--no-progress",
          *SHORT, "--set", "sim.h=1e-3", "--out", "{d}/out"), ("sim.h",)),
]

ECHO_CASES = [
    Case("echo-reference-csv-passwd", "file contents never echoed", ("run", "{d}/s.toml", "--out", "{d}/out"),
         ("reference.path", "/etc/passwd"), forbidden=("root:", "/bin/", "nologin"),
         setup=_files(**{"s.toml": scenario_text('[reference]\ntype = "csv"\npath = "/etc/passwd"\n')})),
    Case("echo-disturbance-csv-passwd", "file contents never echoed", ("run", "{d}/s.toml", "--out", "{d}/out"),
         ("disturbance.path", "/etc/passwd"), forbidden=("root:", "/bin/", "nologin"),
         setup=_files(**{"s.toml": scenario_text(extra='[disturbance]\ntype = "csv"\npath = "/etc/passwd"\n')})),
    Case("echo-open-loop-csv-passwd", "file contents never echoed", ("run", "{d}/s.toml", "--out", "{d}/out"),
         ("controller.open-loop.file", "/etc/passwd"), forbidden=("root:", "/bin/", "nologin"),
         setup=_files(**{"s.toml": scenario_text(controller=open_loop_text("/etc/passwd"))})),
    Case("echo-scenario-passwd", "file contents never echoed", ("run", "/etc/passwd", "--out", "{d}/out"),
         ("/etc/passwd", "TOML"), forbidden=("root:", "/bin/", "nologin")),
    Case("echo-plant-file-passwd", "file contents never echoed",
         (*RUN, "--set", "plant.file=/etc/passwd", "--out", "{d}/out"),
         ("/etc/passwd", "TOML"), forbidden=("root:", "/bin/", "nologin")),
    Case("echo-params-file-passwd", "file contents never echoed", ("params", "--file", "/etc/passwd"),
         ("/etc/passwd", "TOML"), forbidden=("root:", "/bin/", "nologin")),
    Case("echo-csv-bad-cell", "file contents never echoed", ("run", "{d}/s.toml", "--out", "{d}/out"),
         ("reference.path", "secret.csv", "line 3"), forbidden=("s3cr3t",),
         setup=_files(**{"secret.csv": "t,x\n0,0\n0.1,s3cr3t-token\n" + "".join(f"0.{i},0\n" for i in range(2, 8)),
                         "s.toml": scenario_text('[reference]\ntype = "csv"\npath = "secret.csv"\n')})),
]

# ----------------------------------------------------------------------------- issue 20: the newer commands
#: a user law (the template of test_user_law.py): ``BODY`` is its step's return expression
USER_LAW = """
import dataclasses
from typing import NamedTuple
from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.control.base import Law

@dataclasses.dataclass(frozen=True)
class Cfg:
    level: float = param(0.0, unit="V", doc="constant output")
    def __post_init__(self):
        validate(self, "controller.const")

class P(NamedTuple):
    level: float

@jit
def step(p, state, m, sig):
    return BODY

class Const(Law):
    name = "const"
    Config = Cfg
    step = step

    @classmethod
    def compile(cls, config, ctx):
        return P(config.level)
"""
#: what is wrong with each broken user-law module, and a needle of its one line
BROKEN_LAWS = {
    "raises": ("raise RuntimeError('no licence server')\n" + USER_LAW.replace("BODY", "p.level"),
               "no licence server"),
    "syntax": (USER_LAW.replace("BODY", "p.level") + "\ndef broken(:\n", "syntax error"),
    "numba": (USER_LAW.replace("BODY", '"abc" + p.level'), "numba"),
}
TUNE = ("tune", "smc+fuzzy", "--scenarios", "paper-nominal", "--draws", "1", "--maxiter", "1", "--popsize", "1",
        "--validate", "0", "--workers", "1", "--no-progress")
COMPARE = ("compare", "--laws", "smc", "--scenarios", "paper-nominal", "--workers", "1", "--no-progress",
           "--no-figures", *SHORT)
NO_DASK = "tcp://127.0.0.1:9"  # the discard port: nothing listens, the connection is refused at once


def _experiment(t_header: str = "t", dt: float = 1e-3, n: int = 2501) -> str:
    """A valid identify experiment (t, u, x), sampled every ``dt`` in the unit of ``t_header``."""
    return f"{t_header},u,x\n" + "".join(f"{i * dt!r},0.0,0.0\n" for i in range(n))


def _fis(n_mfs: int = 3, n_rules: int = 3, declared_rules: int | None = None, pad: int = 0) -> str:
    """A two-input .fis file (``pad`` bytes of comment make it large)."""
    def var(kind: str, name: str) -> str:
        mfs = "".join(f"MF{j + 1}='m{j}':'trimf',[{j - 1} {j} {j + 1}]\n" for j in range(n_mfs))
        return f"[{kind}]\nName='{name}'\nRange=[0 {n_mfs - 1}]\nNumMFs={n_mfs}\n{mfs}\n"
    rules = "".join(f"{i % n_mfs + 1} {(i // n_mfs) % n_mfs + 1}, 1 (1) : 1\n" for i in range(n_rules))
    head = (f"[System]\nName='f'\nType='mamdani'\nVersion=2.0\nNumInputs=2\nNumOutputs=1\n"
            f"NumRules={declared_rules if declared_rules is not None else n_rules}\nAndMethod='min'\nOrMethod='max'\n"
            "ImpMethod='min'\nAggMethod='max'\nDefuzzMethod='centroid'\n\n")
    return ("%" + "x" * (pad - 2) + "\n" if pad else "") + head + var("Input1", "e") + var("Input2", "de") \
        + var("Output1", "du") + "[Rules]\n" + rules


def _law_cases() -> list[Case]:
    cases = []
    for kind, (source, needle) in BROKEN_LAWS.items():
        for cmd in ("run", "montecarlo", "compare"):
            module = f"userlaw_{kind}_{cmd}"
            law = f"{module}:Const"
            argv: tuple[str, ...]
            if cmd == "compare":
                argv = ("compare", "--laws", law, "--scenarios", "paper-nominal", "--workers", "1", "--no-progress",
                        *SHORT, "--out", "{d}/out")
            else:
                base = RUN if cmd == "run" else MC
                argv = (*base, "--set", f'controller.laws=["{law}"]', "--out", "{d}/out")
            cases.append(Case(f"law-{kind}-{cmd}", "user code", argv, (module, needle),
                              setup=_files(**{f"{module}.py": source})))
    return cases


NEW_COMMAND_CASES = [
    # tune: checked before the optimiser starts (these were scipy RuntimeError tracebacks)
    Case("tune-set-typo", "newer commands", (*TUNE, "--set", "plant.mm=3", "--out", "{d}/out"), ("plant.mm",)),
    Case("tune-uncertainty-1", "newer commands", (*TUNE, "--uncertainty", "1", "--out", "{d}/out"),
         ("--uncertainty", "(0, 1)")),
    Case("tune-uncertainty-nan", "newer commands", (*TUNE, "--uncertainty", "nan", "--out", "{d}/out"),
         ("--uncertainty",)),
    Case("tune-gain-typo", "newer commands", (*TUNE, "--gain", "Q=1:2", "--out", "{d}/out"), ("Q",)),
    Case("tune-gain-bound-out-of-range", "newer commands", (*TUNE, "--gain", "K=-5:10", "--out", "{d}/out"),
         ("controller.smc.K",)),
    Case("tune-resume-non-utf8", "newer commands", (*TUNE, "--resume", "--out", "{d}/out"),
         ("--resume", "evaluations.csv", "UTF-8"),
         setup=_files(**{"out__evaluations.csv": b"# ehservo-tune \xff\xfe\xfa\n\x00\x01"})),
    Case("tune-resume-fifo", "newer commands", (*TUNE, "--resume", "--out", "{d}/out"),
         ("--resume", "evaluations.csv", "FIFO"), setup=_all(lambda d: (d / "out").mkdir(),
                                                             _fifo("out/evaluations.csv"))),
    Case("tune-resume-other-file", "newer commands", (*TUNE, "--resume", "--out", "{d}/out"),
         ("--resume", "evaluations.csv", "another tuning configuration"),
         setup=_files(**{"out__evaluations.csv": "key,n_fail\nabc,1\n"})),
    Case("tune-dask-refused", "newer commands", (*TUNE, "--dask", NO_DASK, "--out", "{d}/out"), ("--dask",)),
    Case("tune-law-os-system", "newer commands", ("tune", "os:system", "--out", "{d}/out"), ("os:system",)),
    # compare
    Case("compare-dask-refused", "newer commands", (*COMPARE, "--dask", NO_DASK, "--out", "{d}/out"), ("--dask",)),
    Case("compare-law-not-a-law-class", "newer commands",
         ("compare", "--laws", "collections:OrderedDict", "--out", "{d}/out"), ("collections:OrderedDict", "Law")),
    Case("compare-scenario-missing", "newer commands",
         ("compare", "--laws", "smc", "--scenarios", "{d}/nope.toml", "--out", "{d}/out"), ("nope.toml",)),
    # import paths of every registry: the form and the kind of the object
    Case("import-disturbance-os-system", "newer commands",
         (*RUN, "--set", 'disturbance.type="os:system"', "--out", "{d}/out"), ("disturbance.type", "os:system")),
    Case("import-reference-os-getcwd", "newer commands",
         (*RUN, "--set", 'reference.type="os:getcwd"', "--out", "{d}/out"), ("reference.type", "os:getcwd")),
    Case("import-law-empty-module", "newer commands",
         (*RUN, "--set", 'controller.laws=[":POnly"]', "--out", "{d}/out"), ("controller.laws", ":POnly")),
    Case("import-law-empty-attribute", "newer commands",
         (*RUN, "--set", 'controller.laws=["os:"]', "--out", "{d}/out"), ("controller.laws", "os:")),
    Case("import-law-a-function", "newer commands",
         (*RUN, "--set", 'controller.laws=["os.path:join"]', "--out", "{d}/out"), ("controller.laws", "function")),
    Case("import-law-missing-module", "newer commands",
         (*RUN, "--set", 'controller.laws=["no_such_module_x:Law"]', "--out", "{d}/out"),
         ("controller.laws", "no_such_module_x")),
    Case("import-plant-not-a-plant", "newer commands",
         (*RUN, "--set", 'plant.model="collections:OrderedDict"', "--out", "{d}/out"), ("plant.model",)),
    # identify: units, the time grid and the work a fit asks for, checked before --out exists
    Case("identify-ms-at-h-1e-8", "newer commands",
         ("identify", "{d}/ms.csv", "--fit", "beta_e", "--h", "1e-8", "--out", "{d}/out"),
         ("--h", "2.5 s", "integration steps"), setup=_files(**{"ms.csv": _experiment("t [ms]", 1.0)})),
    Case("identify-ms-read-as-seconds", "newer commands",
         ("identify", "{d}/ms.csv", "--fit", "beta_e", "--out", "{d}/out"), ("ms.csv", "sample time", "t [ms]"),
         setup=_files(**{"ms.csv": _experiment("t", 1.0)})),
    Case("identify-unknown-time-unit", "newer commands",
         ("identify", "{d}/e.csv", "--fit", "beta_e", "--out", "{d}/out"), ("e.csv", "min"),
         setup=_files(**{"e.csv": _experiment("t [min]", 1e-3, 50)})),
    Case("identify-unknown-position-unit", "newer commands",
         ("identify", "{d}/e.csv", "--fit", "beta_e", "--out", "{d}/out"), ("e.csv", "inch"),
         setup=_files(**{"e.csv": _experiment(n=50).replace(",x\n", ",x [inch]\n", 1)})),
    Case("identify-h-1e-8", "newer commands",
         ("identify", "{d}/e.csv", "--fit", "beta_e", "--h", "1e-8", "--out", "{d}/out"), ("--h", "steps"),
         setup=_files(**{"e.csv": _experiment()})),
    Case("identify-fit-unknown", "newer commands", ("identify", "{d}/e.csv", "--fit", "nope", "--out", "{d}/out"),
         ("nope",), setup=_files(**{"e.csv": _experiment(n=50)})),
    # linearize: errors found after --out was checked (it used to stay behind, empty)
    *(Case(f"linearize-{name}", "newer commands", ("linearize", "paper-nominal", *args, "--out", "{d}/out"), needles)
      for name, args, needles in (
          ("no-sliding-point", ("--at", "x=1,v=0.01"), ("at",)),
          ("time-beyond-run", ("--at-time", "100"), ("at", "sim.t_end")),
          ("negative-time", ("--at-time", "-1"), ("at",)),
          ("unknown-state", ("--at", "v=0.02,x=0,foo=1"), ("at.foo",)),
          ("zero-velocity", ("--at", "x=0,v=0"), ("at.v",)),
          ("rel-step-0", ("--rel-step", "0"), ("rel_step",)),
          ("rel-step-1", ("--rel-step", "1"), ("rel_step",)),
          ("set-typo", ("--set", "plant.mm=1"), ("plant.mm",)),
      )),
    # export on a full disk: no empty --out left
    Case("export-c-full-disk", "newer commands", ("export", "c", "--scenario", "paper-nominal", "--out", "{d}/out"),
         ("--out",), fsize=4096),
    # fuzzy: the work a .fis file asks for is bounded (a 1 MiB file took 239 s in 'fuzzy table')
    Case("fis-300-kib", "newer commands", ("fuzzy", "table", "{d}/big.fis", "--out", "{d}/out/t.csv"),
         ("big.fis", "bytes"), setup=_files(**{"big.fis": _fis(pad=300 * 1024)})),
    Case("fis-300-rules", "newer commands", ("fuzzy", "table", "{d}/r.fis", "--out", "{d}/out/t.csv"),
         ("r.fis", "NumRules=300", "256"), setup=_files(**{"r.fis": _fis(n_mfs=20, n_rules=300)})),
    Case("fis-40-mfs", "newer commands", ("fuzzy", "table", "{d}/m.fis", "--out", "{d}/out/t.csv"),
         ("m.fis", "NumMFs=40", "32"), setup=_files(**{"m.fis": _fis(n_mfs=40, n_rules=4)})),
    Case("fis-rules-miscounted", "newer commands", ("fuzzy", "table", "{d}/c.fis", "--out", "{d}/out/t.csv"),
         ("c.fis", "NumRules=3"), setup=_files(**{"c.fis": _fis(n_rules=200, declared_rules=3)})),
]

#: a law numba cannot type compiles for seconds before it fails: alone, not among the concurrent cases
#: (there, on a loaded machine, they passed the case timeout)
NUMBA_CASES = {c.id: c for c in _law_cases() if c.id.startswith("law-numba-")}
CASES: list[Case] = [*_output_cases(), *INPUT_CASES, *SIZE_CASES, *SILENT_CASES, *ECHO_CASES,
                     *(c for c in _law_cases() if c.id not in NUMBA_CASES), *NEW_COMMAND_CASES]
BY_ID = {c.id: c for c in CASES}
assert len(BY_ID) == len(CASES), "case ids must be unique"


# ----------------------------------------------------------------------------- running
@dataclasses.dataclass
class Outcome:
    case: Case
    directory: Path
    returncode: int | None
    stdout: str
    stderr: str
    seconds: float
    hung: bool
    before: dict[str, tuple[Any, ...]]
    after: dict[str, tuple[Any, ...]]


def snapshot(root: Path) -> dict[str, tuple[Any, ...]]:
    """Every entry under ``root`` (not following links): kind, size and modification time."""
    out: dict[str, tuple[Any, ...]] = {}
    if not root.exists():
        return out
    for dirpath, dirnames, filenames in os.walk(root):
        for name in [*dirnames, *filenames]:
            p = Path(dirpath) / name
            st = p.lstat()
            size = st.st_size if stat.S_ISREG(st.st_mode) else 0
            out[str(p.relative_to(root))] = (stat.S_IFMT(st.st_mode), size, st.st_mtime_ns)
    return out


def child_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("EHSERVO_FAULTS_")}
    env.update(PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    return env


def launch(argv: Sequence[str], cwd: Path, *, readonly: bool = False,
           preexec: Callable[[], None] | None = None) -> subprocess.Popen[str]:
    """Start ``python -m ehservo ARGV`` in its own process group (so a hang can be killed whole)."""
    prefix: list[str] = []
    if readonly and ROOT and shutil.which("setpriv"):
        # root ignores permission bits: drop the capabilities that let it
        prefix = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--"]
    return subprocess.Popen([*prefix, PYTHON, "-m", MODULE, *argv], cwd=cwd, env=child_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            start_new_session=True, preexec_fn=preexec)


def kill_group(pid: int) -> None:
    """SIGKILL the process group of a process this module started (each runs in a session of its own)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signal.SIGKILL)


#: The fork server: an interpreter that has imported ehservo once and forks one process per
#: case, which then runs ``python -m MODULE ARGV`` exactly as the interpreter would
#: (:func:`runpy.run_module`, the same ``__main__``, exit status and streams). It saves the
#: ~0.7 s of imports per case that would otherwise make this suite take minutes.
FORK_SERVER = r"""
import importlib, json, os, runpy, selectors, signal, sys, traceback
MODULE = sys.argv[1]
importlib.import_module(MODULE)
with __import__("contextlib").suppress(Exception):
    importlib.import_module("ehservo.cli").build_parser()  # every command module
with __import__("contextlib").suppress(Exception):
    importlib.import_module("ehservo.scenario")
rd, wr = os.pipe()
os.set_blocking(wr, False)
signal.set_wakeup_fd(wr)
signal.signal(signal.SIGCHLD, lambda *a: None)
cases = {}
reply = sys.stdout
sel = selectors.DefaultSelector()
sel.register(sys.stdin, selectors.EVENT_READ, "in")
sel.register(rd, selectors.EVENT_READ, "chld")

def child(req):
    os.setsid()
    signal.set_wakeup_fd(-1)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    os.chdir(req["cwd"])
    for fd, path, flags in ((0, os.devnull, os.O_RDONLY), (1, req["out"], os.O_WRONLY | os.O_CREAT),
                            (2, req["err"], os.O_WRONLY | os.O_CREAT)):
        f = os.open(path, flags, 0o644)
        os.dup2(f, fd)
        os.close(f)
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (req["memory"], req["memory"]))
    if req.get("fsize"):
        resource.setrlimit(resource.RLIMIT_FSIZE, (req["fsize"], req["fsize"]))
    sys.argv = [MODULE, *req["argv"]]
    import warnings  # an artefact of running a pre-imported module as __main__, not of the command
    warnings.filterwarnings("ignore", message=".*found in sys.modules after import", category=RuntimeWarning)
    code = 0
    try:
        runpy.run_module(MODULE, run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        with __import__("contextlib").suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
    os._exit(code)

open_ = True
pending = b""
while open_ or cases:
    for key, _ in sel.select():
        if key.data == "in":
            data = os.read(sys.stdin.fileno(), 65536)  # raw: a buffered readline would hide queued lines
            if not data:
                open_ = False
                sel.unregister(sys.stdin)
                continue
            pending += data
            *lines, pending = pending.split(b"\n")
            for line in lines:
                req = json.loads(line)
                reply.flush()
                pid = os.fork()
                if pid == 0:
                    try:
                        child(req)
                    finally:
                        os._exit(1)
                cases[pid] = req["id"]
                reply.write(json.dumps({"id": req["id"], "pid": pid}) + "\n")
                reply.flush()
        else:
            with __import__("contextlib").suppress(BlockingIOError):
                os.read(rd, 4096)
            while cases:
                pid, status = os.waitpid(-1, os.WNOHANG)
                if pid == 0:
                    break
                reply.write(json.dumps({"id": cases.pop(pid), "status": os.waitstatus_to_exitcode(status)}) + "\n")
                reply.flush()
"""


class ForkServer:
    """Runs CLI cases in processes forked from one warm interpreter (see :data:`FORK_SERVER`)."""

    def __init__(self) -> None:
        import threading

        self.proc = subprocess.Popen([PYTHON, "-c", FORK_SERVER, MODULE], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=child_env(), start_new_session=True)
        self.lock = threading.Lock()
        self.waiting: dict[int, concurrent.futures.Future[int]] = {}
        self.started: dict[int, concurrent.futures.Future[int]] = {}
        self.next_id = 0
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            msg = json.loads(line)
            with self.lock:
                if "pid" in msg:
                    self.started.pop(msg["id"]).set_result(msg["pid"])
                else:
                    self.waiting.pop(msg["id"]).set_result(msg["status"])
        with self.lock:  # the server is gone: nothing pending will ever finish
            for fut in [*self.started.values(), *self.waiting.values()]:
                fut.set_exception(RuntimeError("the fork server exited (see its stderr above)"))
            self.started.clear()
            self.waiting.clear()

    def run(self, argv: Sequence[str], cwd: Path, out: Path, err: Path, fsize: int | None,
            timeout: float) -> tuple[int | None, bool]:
        """(exit status or None, hung) of ``python -m MODULE ARGV`` in ``cwd``; streams into ``out``/``err``."""
        with self.lock:
            self.next_id += 1
            ident = self.next_id
            started: concurrent.futures.Future[int] = concurrent.futures.Future()
            done: concurrent.futures.Future[int] = concurrent.futures.Future()
            self.started[ident], self.waiting[ident] = started, done
            assert self.proc.stdin is not None
            self.proc.stdin.write(json.dumps({"id": ident, "argv": list(argv), "cwd": str(cwd), "out": str(out),
                                              "err": str(err), "fsize": fsize, "memory": CASE_MEMORY}) + "\n")
            self.proc.stdin.flush()
        pid = started.result(timeout=60)
        try:
            return done.result(timeout=timeout), False
        except concurrent.futures.TimeoutError:
            kill_group(pid)
            done.result(timeout=30)
            return None, True
        finally:
            kill_group(pid)  # anything it left running

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            kill_group(self.proc.pid)


def run_case(case: Case, root: Path, server: ForkServer | None) -> Outcome:
    d = root / case.id
    d.mkdir(parents=True)
    if case.setup is not None:
        case.setup(d)
    if any("{null}" in a for a in case.argv):
        _device_null(d)
    argv = case.command(d)
    if case.fsize is not None:
        # the same command once with room, so that no kernel is compiled (and cached) on the full disk
        scratch = root / "_prime" / case.id
        primed = [str(scratch / Path(a).name) if i and argv[i - 1] == "--out" else a for i, a in enumerate(argv)]
        launch(primed, root).communicate(timeout=600)
    before = snapshot(d)
    t0 = time.perf_counter()
    if server is not None and not case.readonly:
        io_dir = root / "_io"
        io_dir.mkdir(exist_ok=True)
        out_path, err_path = io_dir / f"{case.id}.out", io_dir / f"{case.id}.err"
        code, hung = server.run(argv, d, out_path, err_path, case.fsize, CASE_TIMEOUT)
        out = out_path.read_text(errors="replace")
        err = err_path.read_text(errors="replace")
    else:
        limit = case.fsize

        def set_limits() -> None:
            resource.setrlimit(resource.RLIMIT_AS, (CASE_MEMORY, CASE_MEMORY))
            if limit is not None:
                resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

        proc = launch(argv, d, readonly=case.readonly, preexec=set_limits)
        hung = False
        try:
            out, err = proc.communicate(timeout=CASE_TIMEOUT)
        except subprocess.TimeoutExpired:
            hung = True
            kill_group(proc.pid)
            out, err = proc.communicate()
        finally:
            kill_group(proc.pid)
        code = None if hung else proc.returncode
    return Outcome(case, d, code, out, err, time.perf_counter() - t0, hung, before, snapshot(d))


def warm(root: Path) -> None:
    """Compile or load the kernels the cases use once, so that no case pays (or races for) a compilation."""
    procs = [launch(["run", name, "--set", "sim.t_end=0.01", "--out", str(root / f"warm-{name}")], root)
             for name in ("paper-nominal", "chirp-open-loop")]
    procs.append(launch(["fuzzy-table", "--n", "3", "--out", str(root / "warm-table.csv")], root))
    for proc in procs:
        proc.communicate(timeout=600)


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    warm(tmp_path_factory.mktemp("warm"))


def run_cases(cases: Sequence[Case], root: Path) -> dict[str, Outcome]:
    """Run ``cases`` concurrently (in the fork server unless EHSERVO_FAULTS_EXEC=1); id -> outcome."""
    server = None if os.environ.get("EHSERVO_FAULTS_EXEC") else ForkServer()
    try:
        with concurrent.futures.ThreadPoolExecutor(PARALLEL) as pool:
            futures = {pool.submit(run_case, c, root, server): c.id for c in cases}
            return {futures[f]: f.result() for f in concurrent.futures.as_completed(futures)}
    finally:
        if server is not None:
            server.close()


@pytest.fixture(scope="module")
def outcomes(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
             warm_cache: None) -> dict[str, Outcome]:
    """Run every selected case of :data:`CASES`; id -> outcome."""
    wanted = [BY_ID[str(item.callspec.params["case_id"])] for item in request.session.items
              if isinstance(item, pytest.Function) and item.module is request.module
              and "case_id" in getattr(getattr(item, "callspec", None), "params", {})]
    return run_cases(wanted, tmp_path_factory.mktemp("faults"))


# ----------------------------------------------------------------------------- judging
def error_line(stderr: str, *, usage: bool = False) -> str:
    """The one error line of ``stderr`` (after the usage lines of an argparse error); asserts the form."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr, stderr
    errors = [line for line in lines if line.startswith(ERROR_PREFIX)]
    assert len(errors) == 1, f"expected exactly one '{ERROR_PREFIX}' line, got:\n{stderr}"
    if usage or lines[0].startswith("usage:"):
        assert lines[-1] == errors[0], stderr
        assert lines[0].startswith("usage:") and all(line.startswith(("usage:", " ")) for line in lines[:-1]), stderr
    else:
        assert lines == errors, f"expected one line on stderr, got:\n{stderr}"
    return errors[0]


def judge(o: Outcome) -> None:
    """Assert the promise for one outcome."""
    case = o.case
    assert not o.hung, f"hung: no exit after {CASE_TIMEOUT} s"
    assert o.returncode == case.code, f"exit {o.returncode}, expected {case.code}\n{o.stderr[-3000:]}"
    for text in case.forbidden:
        assert text not in o.stdout and text not in o.stderr, f"file contents echoed: {text!r}\n{o.stderr}"
    if case.warning is not None:
        assert "Traceback" not in o.stderr, o.stderr
        lines = [line for line in o.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("ehservo: warning:") and case.warning in lines[0], o.stderr
        return
    line = error_line(o.stderr, usage=case.usage)
    for needle in (_flat(n) for n in case.needles) if FLAT_KEYS else case.needles:
        assert needle in line, f"{needle!r} not in the error line: {line}"
    changed = {k for k in o.before.keys() | o.after.keys() if o.before.get(k) != o.after.get(k)}
    assert not changed, f"written although refused: {sorted(changed)[:10]}"
    if "{null}" in "".join(case.argv):
        null = Path(case.command(o.directory)[-1])
        assert stat.S_ISCHR(null.lstat().st_mode), "the device was replaced by a file"


@pytest.mark.skipif(not POSIX, reason="POSIX devices, FIFOs and signals")
@pytest.mark.parametrize("case_id", list(BY_ID))
def test_fault(case_id: str, outcomes: dict[str, Outcome]) -> None:
    judge(outcomes[case_id])


@pytest.mark.slow
@pytest.mark.skipif(not POSIX, reason="POSIX devices, FIFOs and signals")
@pytest.mark.parametrize("case_id", list(NUMBA_CASES))
def test_a_law_numba_cannot_compile_is_one_line(case_id: str, tmp_path: Path, warm_cache: None) -> None:
    judge(run_cases([NUMBA_CASES[case_id]], tmp_path)[case_id])


# ----------------------------------------------------------------------------- Python API
#: wrong types through the Python API raise EhservoError subclasses (not TypeError, KeyError, ...)
API_CASES: dict[str, str] = {
    "Scenario.from_table(5)": "from ehservo.scenario import Scenario; Scenario.from_table(5)",
    "Scenario.from_table(bad value)": "from ehservo.scenario import Scenario; "
                                      "Scenario.from_table({'plant': {'m': 'heavy'}})",
    "load_scenario(5)": "from ehservo.scenario import load_scenario; load_scenario(5)",
    "load_scenario(None)": "from ehservo.scenario import load_scenario; load_scenario(None)",
    "load_scenario(overrides=[5])": "from ehservo.scenario import load_scenario; load_scenario('paper-nominal', [5])",
    "load_scenario(overrides=str)": "from ehservo.scenario import load_scenario; "
                                    "load_scenario('paper-nominal', 'sim.h=1e-5')",
    "with_overrides(5)": "from ehservo.scenario import load_scenario; load_scenario('paper-nominal').with_overrides(5)",
    "with_overrides(tuple key)": "from ehservo.scenario import load_scenario; "
                                 "load_scenario('paper-nominal').with_overrides({('plant', 'm'): 3})",
    "with_overrides(None value)": "from ehservo.scenario import load_scenario; "
                                  "load_scenario('paper-nominal').with_overrides({'plant.m': None})",
    "Result(2-D signal)": "import numpy as np; from ehservo.sim.result import Result; "
                          "Result({'t': np.zeros(3), 'x': np.zeros((3, 2))}, {}, {})",
    "Result.save(2-D signal)": "import dataclasses, numpy as np; from ehservo.scenario import load_scenario; "
                               "r = load_scenario('paper-nominal', ['sim.t_end=0.01']).run(); "
                               "r = dataclasses.replace(r, signals={**r.signals, 'x': np.zeros((r.t.size, 2))}); "
                               "r.save(OUT)",
    "Result(name breaking CSV)": "import numpy as np; from ehservo.sim.result import Result; "
                                 "Result({'t': np.zeros(3), 'x,y': np.zeros(3)}, {}, {})",
    "run_batch(variants=5)": "from ehservo.study.runner import run_batch; run_batch('paper-nominal', 5)",
    "run_batch(variants=[5])": "from ehservo.study.runner import run_batch; run_batch('paper-nominal', [5])",
    "run_batch(workers='2')": "from ehservo.study.runner import run_batch; "
                              "run_batch('paper-nominal', [{}], workers='2')",
    "MonteCarloConfig(n='10')": "from ehservo.study.montecarlo import MonteCarloConfig; "
                                "MonteCarloConfig('paper-nominal', n='10', seed=1)",
    "MonteCarloConfig.from_config(5)": "from ehservo.study.montecarlo import MonteCarloConfig; "
                                       "MonteCarloConfig.from_config(5)",
    "parse_vary(5)": "from ehservo.study.distributions import parse_vary; parse_vary(5)",
    "parse_distribution(k, 5)": "from ehservo.study.distributions import parse_distribution; "
                                "parse_distribution('k', 5)",
    "replay(table, '3')": "from ehservo.study.montecarlo import replay; from ehservo.study.table import BatchTable; "
                          "replay(BatchTable({'index': [0]}), '3')",
    "reference_from_config(5)": "from ehservo.inputs.reference import reference_from_config; "
                                "reference_from_config(5)",
    "reference csv path=5": "from ehservo.inputs.reference import reference_from_config; "
                            "reference_from_config({'type': 'csv', 'path': 5})",
    "disturbance_from_config(bad)": "from ehservo.inputs.disturbance import disturbance_from_config; "
                                    "disturbance_from_config({'type': 'step', 'F': 'x'})",
    "parse_override(5)": "from ehservo.config.fields import parse_override; parse_override(5)",
}

API_DRIVER = r"""
import json, sys, tempfile
from ehservo.errors import EhservoError
cases = json.loads(sys.argv[1])
out = {}
for name, code in cases.items():
    try:
        exec(code, {"OUT": tempfile.mkdtemp()})
    except EhservoError as exc:
        out[name] = ["EhservoError", type(exc).__name__, str(exc)[:300]]
    except BaseException as exc:
        out[name] = ["other", type(exc).__name__, str(exc)[:300]]
    else:
        out[name] = ["none", "", ""]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def api_outcomes() -> dict[str, list[str]]:
    proc = subprocess.run([PYTHON, "-c", API_DRIVER, json.dumps(API_CASES)], capture_output=True, text=True,
                          timeout=300, env=child_env())
    assert proc.returncode == 0, proc.stderr
    result: dict[str, list[str]] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.parametrize("name", list(API_CASES))
def test_python_api_raises_ehservo_errors(name: str, api_outcomes: dict[str, list[str]]) -> None:
    kind, exc_type, message = api_outcomes[name]
    assert kind == "EhservoError", f"{name} raised {exc_type or 'nothing'}: {message}"
    assert "\n" not in message and message, message


# ----------------------------------------------------------------------------- properties (in this process)
def _containers(inner: Any) -> Any:
    return st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)


_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=20),
    _containers,
    max_leaves=8,
)


@pytest.fixture(scope="module")
def short_scenario() -> Any:
    from ehservo.scenario import load_scenario

    return load_scenario("paper-nominal", ["sim.t_end=0.01"])


def _override_keys() -> list[str]:
    from ehservo.scenario import load_scenario

    def walk(prefix: str, node: Any) -> Iterator[str]:
        for k, v in node.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict) and v:
                yield from walk(key, v)
            else:
                yield key

    return sorted(walk("", load_scenario("paper-nominal").resolved_config()))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=60) | st.builds(lambda k, v: f"{k}={v}", st.sampled_from(["sim.h", "a.b", "x"]),
                                             st.text(max_size=40)))
def test_property_any_override_text_parses_or_is_a_config_error(text: str) -> None:
    from ehservo.config.fields import parse_override
    from ehservo.errors import ConfigError

    try:
        key, _ = parse_override(text)
    except ConfigError as exc:
        assert exc.key is not None and "\n" not in str(exc)
    else:
        assert key


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_property_any_override_value_builds_or_is_an_ehservo_error(short_scenario: Any, data: Any) -> None:
    from ehservo.errors import EhservoError

    key = data.draw(st.sampled_from(_OVERRIDE_KEYS) | st.text(max_size=12))
    value = data.draw(_VALUES)
    try:
        short_scenario.with_overrides({key: value})
    except EhservoError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=st.lists(st.lists(st.text(alphabet="0123456789.,-e xt", max_size=8), max_size=4), max_size=10),
       secret_at=st.integers(0, 30))
def test_property_a_csv_error_never_echoes_the_file(tmp_path: Path, body: list[list[str]], secret_at: int) -> None:
    """Whatever a CSV's rows hold, reading it gives columns or a ConfigError that contains none of their text.

    (Header cells that look like column names are named in messages, with a suggestion.)
    """
    from ehservo.errors import ConfigError
    from ehservo.inputs.tabulated import read_csv_columns

    secret = "s3cr3tZZ"
    text = "t,x\n" + "\n".join(",".join(r) for r in body)
    pos = min(len("t,x\n") + secret_at, len(text))
    text = text[:pos] + secret + text[pos:]
    path = tmp_path / "r.csv"
    path.write_text(text)
    try:
        read_csv_columns(path, ("t", "x"), "reference.path", min_rows=1)
    except ConfigError as exc:
        assert secret not in str(exc) and "ZZ" not in str(exc), str(exc)


_OVERRIDE_KEYS = _override_keys()


# ----------------------------------------------------------------------------- workers and signals
def _children(pid: int) -> set[int]:
    """Direct child processes of ``pid`` (Linux /proc)."""
    out: set[int] = set()
    with contextlib.suppress(OSError):
        for task in os.listdir(f"/proc/{pid}/task"):
            with contextlib.suppress(OSError), open(f"/proc/{pid}/task/{task}/children") as fh:
                out |= {int(x) for x in fh.read().split()}
    return out


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie does not)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            state = fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _wait_for(cond: Callable[[], bool], timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


#: a study whose two chunks (8 lanes each) keep both workers busy for ~10 s when the signal arrives;
#: at sim.t_end = 1 s the lane kernel finished both chunks in 0.6 s, before the signal, and a
#: clean-clone CI found no worker left to kill
SLOW_STUDY = ("montecarlo", "paper-nominal", "--n", "16", "--seed", "3", "--workers", "2", "--no-progress",
              "--set", "sim.t_end=20.0", "--set", "sim.h=1e-6", "--set", "controller.Ts=1e-4")


def _start_slow_study(d: Path, *extra: str) -> tuple[subprocess.Popen[str], set[int]]:
    proc = launch([*SLOW_STUDY, *extra, "--out", str(d / "out")], d)
    assert _wait_for(lambda: len(_children(proc.pid)) >= 2 or proc.poll() is not None, 60), "no workers started"
    assert proc.poll() is None, proc.communicate()
    time.sleep(0.5)  # into the first chunks
    workers = _children(proc.pid)
    assert len(workers) >= 2 and proc.poll() is None, "the workers finished before the test could signal them"
    return proc, workers


def _no_half_written(out: Path) -> None:
    leftovers = [p.name for p in out.rglob("*.tmp")] if out.exists() else []
    assert not leftovers, leftovers
    for p in (out / "chunks").glob("chunk_*.csv") if out.exists() else []:
        head = p.read_text(encoding="utf-8").splitlines()[0]
        assert head.startswith("# ehservo-chunk"), p


pytestmark_linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux /proc and signals")


@pytestmark_linux
def test_sigkill_of_the_parent_leaves_no_worker_running(tmp_path: Path, warm_cache: None) -> None:
    proc, workers = _start_slow_study(tmp_path)
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=10)
        assert _wait_for(lambda: not any(_alive(w) for w in workers), 5.0), "pool workers outlived their parent"
    finally:
        for w in workers:
            with contextlib.suppress(ProcessLookupError):
                os.kill(w, signal.SIGKILL)


@pytestmark_linux
def test_sigterm_of_the_parent_is_an_interrupt(tmp_path: Path, warm_cache: None) -> None:
    proc, workers = _start_slow_study(tmp_path)
    try:
        t0 = time.perf_counter()
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        elapsed = time.perf_counter() - t0
        assert proc.returncode in (130, 143), err
        assert elapsed < STOP_WITHIN, f"took {elapsed:.2f} s to stop"
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert _wait_for(lambda: not any(_alive(w) for w in workers), 5.0), "pool workers outlived their parent"
        out = tmp_path / "out"
        _no_half_written(out)
        assert not (out / "table.csv").exists() and not (out / "summary.json").exists()
    finally:
        kill_group(proc.pid)


@pytestmark_linux
def test_sigterm_of_a_run_is_an_interrupt(tmp_path: Path, warm_cache: None) -> None:
    proc = launch(["run", "paper-nominal", "--set", "sim.t_end=600", "--set", "sim.h=1e-5", "--set",
                   "sim.log_every=10000", "--out", str(tmp_path / "out")], tmp_path)
    try:
        # `run` prints the design rule just before the loop (the kernel is loaded, under a held
        # signal, before that; on a loaded CI machine that took > 3 s): wait for it, so the
        # SIGTERM lands in the loop, whose promise is to stop within STOP_WITHIN
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 120.0)
        assert ready and "plant.*" in proc.stdout.readline(), "the run never reached its loop"
        time.sleep(0.5)
        assert proc.poll() is None, proc.communicate()
        t0 = time.perf_counter()
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode in (130, 143), err
        assert time.perf_counter() - t0 < STOP_WITHIN
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert not snapshot(tmp_path / "out")
    finally:
        kill_group(proc.pid)


@pytestmark_linux
def test_a_killed_pool_worker_is_one_line_naming_its_signal_and_chunk(tmp_path: Path, warm_cache: None) -> None:
    proc, workers = _start_slow_study(tmp_path)
    try:
        victim = min(workers)
        os.kill(victim, signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        kill_group(proc.pid)
    assert proc.returncode == 1, err
    line = error_line(err)
    assert re.search(r"a worker process died \(signal 9\b.*\) while running chunk \d+", line), line
    assert "run the same command again to resume" in line and str(tmp_path / "out" / "chunks") in line, line
    assert _wait_for(lambda: not any(_alive(w) for w in workers), 5.0)
    _no_half_written(tmp_path / "out")


# ----------------------------------------------------------------------------- studies
QUICK_STUDY = ("montecarlo", "paper-nominal", "--n", "4", "--seed", "5", "--workers", "1", "--chunk-size", "2",
               "--no-progress", "--set", "sim.t_end=0.02")


@pytestmark_linux
def test_two_studies_into_one_out_do_not_mix(tmp_path: Path, warm_cache: None) -> None:
    out = tmp_path / "out"
    first, _workers = _start_slow_study(tmp_path)
    try:
        manifest = (out / "chunks" / "manifest.json").read_text()
        second = subprocess.run([PYTHON, "-m", MODULE, *QUICK_STUDY, "--out", str(out)], cwd=tmp_path,
                                capture_output=True, text=True, timeout=60, env=child_env())
        assert second.returncode == 2, second.stderr
        line = error_line(second.stderr)
        assert "--out" in line and str(first.pid) in line, line
        assert (out / "chunks" / "manifest.json").read_text() == manifest  # the first study's, untouched
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=30)
        kill_group(first.pid)
    # the lock went with its holder: the directory is usable again
    again = subprocess.run([PYTHON, "-m", MODULE, *QUICK_STUDY, "--out", str(out)], cwd=tmp_path,
                           capture_output=True, text=True, timeout=120, env=child_env())
    assert again.returncode == 0, again.stderr


#: the other commands that write a study, each quick, into the --out of a running Monte Carlo
OTHER_STUDIES = {
    "compare": ("compare", "--laws", "smc+fuzzy", "--scenarios", "paper-nominal", "--workers", "1", "--no-progress",
                "--no-figures", "--set", "sim.t_end=0.02"),
    "tune": ("tune", "smc+fuzzy", "--scenarios", "paper-nominal", "--draws", "0", "--maxiter", "1", "--popsize", "1",
             "--validate", "0", "--workers", "1", "--no-progress", "--set", "sim.t_end=0.02"),
    "sweep": ("sweep", "paper-nominal", "--grid", "plant.m=20:30:2", "--workers", "1", "--no-progress",
              "--set", "sim.t_end=0.02"),
}


@pytestmark_linux
@pytest.mark.parametrize("command", list(OTHER_STUDIES))
def test_every_study_command_takes_the_one_lock(command: str, tmp_path: Path, warm_cache: None) -> None:
    """A compare, tune or sweep into the --out of a running Monte Carlo is refused (compare's table.csv once
    silently replaced the Monte Carlo's, both exiting 0), and nothing of it is written."""
    out = tmp_path / "out"
    first, _workers = _start_slow_study(tmp_path)
    try:
        before = snapshot(out)
        second = subprocess.run([PYTHON, "-m", MODULE, *OTHER_STUDIES[command], "--out", str(out)], cwd=tmp_path,
                                capture_output=True, text=True, timeout=120, env=child_env())
        assert second.returncode == 2, second.stderr
        line = error_line(second.stderr)
        assert "--out" in line and str(first.pid) in line, line
        after = snapshot(out)
        theirs = {k for k in before.keys() | after.keys() if not k.startswith("chunks")}
        assert {k: after.get(k) for k in theirs} == {k: before.get(k) for k in theirs}, "written into a locked --out"
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=30)
        kill_group(first.pid)


def test_compare_and_tune_write_nothing_outside_out(tmp_path: Path, warm_cache: None) -> None:
    """Chunks go under --out whatever the scenario is called (``../x.txt`` once put them beside it)."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (tmp_path / "a" / "s.txt").write_text(scenario_text(), encoding="utf-8")
    outside_before = {p for p in tmp_path.rglob("*") if not str(p).startswith(str(work / "out"))}
    for cmd in (("compare", "--laws", "smc+fuzzy", "--scenarios", "../s.txt", "--workers", "1", "--no-progress",
                 "--no-figures"),
                ("tune", "smc+fuzzy", "--scenarios", "../s.txt", "--draws", "0", "--maxiter", "1", "--popsize", "1",
                 "--validate", "0", "--workers", "1", "--no-progress")):
        done = subprocess.run([PYTHON, "-m", MODULE, *cmd, "--out", "out"], cwd=work, capture_output=True, text=True,
                              timeout=300, env=child_env())
        assert done.returncode == 0, done.stderr
        shutil.rmtree(work / "out")
    outside_after = {p for p in tmp_path.rglob("*") if not str(p).startswith(str(work / "out"))}
    assert outside_after == outside_before, sorted(map(str, outside_after - outside_before))


@pytestmark_linux
def test_a_hand_edited_chunk_is_not_reused(tmp_path: Path, warm_cache: None) -> None:
    out = tmp_path / "out"
    cmd = [PYTHON, "-m", MODULE, *QUICK_STUDY, "--out", str(out)]
    first = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120, env=child_env())
    assert first.returncode == 0, first.stderr
    table = (out / "table.csv").read_text()
    chunk = out / "chunks" / "chunk_00000.csv"
    lines = chunk.read_text().splitlines(keepends=True)
    header, kinds, names, row = lines[0], lines[1], lines[2].rstrip("\n").split(","), lines[3].split(",")
    j = names.index("rms_e1")
    row[j] = "0.000123"  # a plausible value, header intact
    chunk.write_text(header + kinds + lines[2] + ",".join(row) + "".join(lines[4:]))
    second = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120, env=child_env())
    assert second.returncode == 0, second.stderr
    assert "1 chunks computed, 1 reused" in second.stdout, second.stdout
    assert (out / "table.csv").read_text() == table
    assert "0.000123" not in chunk.read_text()


def test_every_family_has_cases() -> None:
    families = {c.family for c in CASES}
    assert families == {"output paths", "input files", "sizes", "silently accepted", "file contents never echoed",
                        "user code", "newer commands"}
