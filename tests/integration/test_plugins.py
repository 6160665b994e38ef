"""Plugins: a user module outside the package, used by name after ``--plugin`` / ``EHSERVO_PLUGINS``, or by import path.

The module (:data:`PLUGIN`, written into a temporary directory) imports only
:mod:`ehservo.extend` and registers one component of each kind that a scenario names: a
law (``pd-ff``, writing its signals by name), a Runge-Kutta tableau (``ssprk3``), a
reference (``ramp-hold``), a force profile (``pulse``) and a command (``hello``). Each
test drives the real command line in a subprocess with short runs (``sim.t_end``), so
the names must reach every place they are resolved: the CLI before it parses, the
process-pool workers of ``montecarlo --workers 2``, ``sweep`` and ``compare``, and Dask
workers (a local cluster, and, slow, a ``dask worker`` started by hand without the
plugin, whose rows must equal the in-process ones bit for bit). Bad plugins cost one
line and exit status 2. The last tests check the first-use conformance check of a user's
law and the signal slots in process.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.extend import Law, Signal, jit, param, signal_slots, validate

ROOT = Path(__file__).resolve().parents[2]
SHORT = ("--set", "sim.t_end=0.05")
#: a subprocess that has not finished after this long hangs (a cold kernel compile takes ~30 s here)
TIMEOUT = 600
#: s: a Dask scheduler or worker process starting (imports) or stopping on a loaded machine
DASK_START_TIMEOUT = 60

PLUGIN = '''
"""A user's components, one of each kind a scenario names (imports only ehservo.extend)."""
import dataclasses
from fractions import Fraction as Fr
from typing import NamedTuple

import numpy as np

from ehservo.extend import (COMMANDS, COMPOSITES, DISTURBANCES, INTEGRATORS, LAWS, REFERENCES, ButcherTableau,
                            CompileContext, Law, Signal, codes, jit, metric, param, signal_slots, validate)


@metric("u_peak_user", "V", "largest |u| (a plugin's metric)")
def u_peak_user(r, ctx):
    return float(np.max(np.abs(r["u"])))


@dataclasses.dataclass(frozen=True)
class PDFFConfig:
    Kp: float = param(400.0, unit="V/m", lo=0.0, doc="proportional gain")
    Kd: float = param(1.0, unit="V*s/m", lo=0.0, doc="derivative gain")
    Kff: float = param(5.0, unit="V*s/m", lo=0.0, doc="velocity feed-forward gain")

    def __post_init__(self):
        validate(self, "controller.pd-ff")


class PDFFParams(NamedTuple):
    Kp: float
    Kd: float
    Kff: float


SIGNALS = (Signal("u_pd", "V", "PD part"), Signal("u_ff", "V", "feed-forward part"))
SIG = signal_slots(SIGNALS)


@jit
def step(p, state, m, sig):
    u_pd = -p.Kp * m.e1 - p.Kd * m.e2
    u_ff = p.Kff * m.v_d
    sig[SIG.u_pd] = u_pd
    sig[SIG.u_ff] = u_ff
    return u_pd + u_ff


@LAWS.register("pd-ff")
class PDFF(Law):
    name = "pd-ff"
    Config = PDFFConfig
    signals = SIGNALS
    needs = frozenset({"x", "v"})
    step = step

    @classmethod
    def compile(cls, config, ctx: CompileContext):
        return PDFFParams(config.Kp, config.Kd, config.Kff)


COMPOSITES.register("pd-ff+fuzzy")(("pd-ff", "fuzzy-pi"))


# Shu-Osher SSP RK3
SSPRK3 = INTEGRATORS.register("ssprk3")(
    ButcherTableau("ssprk3", ((), (Fr(1),), (Fr(1, 4), Fr(1, 4))), (Fr(1, 6), Fr(1, 6), Fr(2, 3)), 3))


@REFERENCES.register("ramp-hold")
@dataclasses.dataclass(frozen=True)
class RampHold:
    """A ramp at constant speed to x1, then hold."""

    x1: float = param(0.01, unit="m", lo=-0.1, hi=0.1, doc="final position")
    T: float = param(0.02, unit="s", lo=0.0, lo_open=True, doc="duration of the ramp")
    _type = "ramp-hold"

    def __post_init__(self):
        validate(self, "reference")

    @property
    def end_time(self):
        return self.T

    def evaluate(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        x = self.x1 * np.clip(t / self.T, 0.0, 1.0)
        v = np.where(t < self.T, self.x1 / self.T, 0.0)
        return np.vstack([x, v, np.zeros_like(t), np.zeros_like(t)])

    def to_config(self):
        return {"type": self._type, "x1": self.x1, "T": self.T}


@DISTURBANCES.register("pulse")
@dataclasses.dataclass(frozen=True)
class Pulse:
    """A force F between t0 and t1."""

    F: float = param(100.0, unit="N", doc="force during the pulse")
    t0: float = param(0.01, unit="s", lo=0.0, doc="start")
    t1: float = param(0.02, unit="s", lo=0.0, doc="end")
    _type = "pulse"

    def __post_init__(self):
        validate(self, "disturbance")

    def force(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        return np.where((t >= self.t0) & (t < self.t1), self.F, 0.0)

    def to_config(self):
        return {"type": self._type, "F": self.F, "t0": self.t0, "t1": self.t1}


@COMMANDS.register("hello")
class Hello:
    @staticmethod
    def register(sub):
        p = sub.add_parser("hello", help="say which laws are known")
        p.set_defaults(func=Hello.run)

    @staticmethod
    def run(args):
        print("hello:", "pd-ff" in LAWS, "ssprk3" in INTEGRATORS)
        return codes.OK
'''

#: every component of the plugin by name (the law's signals must appear in the log)
BY_NAME = ("--set", 'controller.laws=["pd-ff"]', "--set", "sim.method=ssprk3", "--set", "reference.type=ramp-hold",
           "--set", "disturbance.type=pulse")
#: the same by import path (the dashboard's menus offer names only; a file or --set may name a path)
BY_PATH = ("--set", 'controller.laws=["userplug:PDFF"]', "--set", "reference.type=userplug:RampHold",
           "--set", "disturbance.type=userplug:Pulse", "--set", "sim.method=userplug:SSPRK3")


@pytest.fixture
def plugin_dir(tmp_path: Path) -> Path:
    d = tmp_path / "user"
    d.mkdir()
    (d / "userplug.py").write_text(PLUGIN)
    return d


def _ehservo(*argv: str, cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items() if k not in ("EHSERVO_PLUGINS", "PYTHONPATH")}
    return subprocess.run([sys.executable, "-m", "ehservo", *argv], cwd=cwd, env={**base, **(env or {})},
                          capture_output=True, text=True, timeout=TIMEOUT)


def _header(path: Path) -> list[str]:
    """The signal names of a signals.csv (its header reads ``name [unit]``)."""
    return [c.split(" [")[0] for c in path.read_text().splitlines()[0].split(",")]


def test_run_by_name_after_plugin_flag(plugin_dir: Path, tmp_path: Path) -> None:
    """``--plugin FILE.py``: the law, tableau, reference and force profile by their registered names."""
    out = _ehservo("--plugin", str(plugin_dir / "userplug.py"), "run", "paper-nominal", *SHORT, *BY_NAME,
                   "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    header = _header(tmp_path / "run" / "signals.csv")
    assert {"u_pd", "u_ff"} <= set(header)
    text = (tmp_path / "run" / "run.json").read_text()
    assert "ssprk3" in text and "ramp-hold" in text and "pulse" in text and "u_peak_user" in text


def test_montecarlo_two_workers_by_name_from_the_environment(plugin_dir: Path, tmp_path: Path) -> None:
    """``EHSERVO_PLUGINS``: the pool workers rebuild each row's scenario and know the names too."""
    env = {"EHSERVO_PLUGINS": "userplug", "PYTHONPATH": str(plugin_dir)}
    out = _ehservo("montecarlo", "paper-nominal", "--n", "4", "--seed", "1", "--workers", "2", "--chunk-size", "1",
                   "--no-progress", *SHORT, *BY_NAME, "--out", str(tmp_path / "mc"), cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    header, *rows = (tmp_path / "mc" / "table.csv").read_text().splitlines()
    assert "u_peak_user" in header.split(",")
    assert len(rows) == 4 and all(",completed," in r for r in rows), rows


def test_run_and_montecarlo_by_import_path(plugin_dir: Path, tmp_path: Path) -> None:
    """No plugin named: import paths work wherever a name does (in the workers too)."""
    env = {"PYTHONPATH": str(plugin_dir)}
    out = _ehservo("run", "paper-nominal", *SHORT, *BY_PATH, "--out", str(tmp_path / "run"), cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    assert {"u_pd", "u_ff"} <= set(_header(tmp_path / "run" / "signals.csv"))
    assert '"userplug:SSPRK3"' in (tmp_path / "run" / "run.json").read_text(encoding="utf-8")  # the tableau, by path
    out = _ehservo("montecarlo", "paper-nominal", "--n", "2", "--seed", "1", "--workers", "2", "--chunk-size", "1",
                   "--no-progress", *SHORT, *BY_PATH, "--out", str(tmp_path / "mc"), cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr


@pytest.mark.slow  # ~1 min cold: three laws' kernels compile in two pool workers (CI runs the slow set too)
def test_compare_by_name_and_by_import_path(plugin_dir: Path, tmp_path: Path) -> None:
    out = _ehservo("--plugin", "userplug", "compare", "--laws", "pd-ff", "userplug:PDFF", "pd-ff+fuzzy", "--scenarios",
                   "paper-nominal", "--sensing", "ideal", "--workers", "2", "--no-progress", "--no-figures", *SHORT,
                   "--out", str(tmp_path / "cmp"), cwd=tmp_path, env={"PYTHONPATH": str(plugin_dir)})
    assert out.returncode == 0, out.stderr
    table = next((tmp_path / "cmp").rglob("*.csv")).read_text()
    assert "pd-ff" in table and "userplug:PDFF" in table and "pd-ff+fuzzy" in table


def test_a_plugin_adds_a_command(plugin_dir: Path, tmp_path: Path) -> None:
    out = _ehservo("--plugin", str(plugin_dir / "userplug.py"), "hello", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "hello: True True"


@pytest.mark.slow  # ~35-60 s cold: the tuner's kernels compile in two pool workers (CI runs the slow set too)
def test_tune_by_name(plugin_dir: Path, tmp_path: Path) -> None:
    out = _ehservo("--plugin", "userplug", "tune", "pd-ff", "--gain", "pd-ff.Kp=100:800", "--scenarios",
                   "paper-nominal", "--draws", "1", "--maxiter", "1", "--popsize", "1", "--validate", "0",
                   "--workers", "2", "--no-progress", *SHORT, "--out", str(tmp_path / "tune"), cwd=tmp_path,
                   env={"PYTHONPATH": str(plugin_dir)})
    assert out.returncode == 0, out.stderr
    assert "[controller.pd-ff]" in (tmp_path / "tune" / "tuned.toml").read_text()


@pytest.mark.slow  # ~30-60 s cold: a local cluster starts and compiles (CI runs the slow set too)
def test_dask_local_workers_import_a_plugin_file(plugin_dir: Path, tmp_path: Path) -> None:
    """A Dask worker has no initialiser (and may be restarted): each chunk imports the plugins first."""
    pytest.importorskip("distributed")
    out = _ehservo("--plugin", str(plugin_dir / "userplug.py"), "montecarlo", "paper-nominal", "--n", "2", "--seed",
                   "1", "--dask", "local:1", "--no-progress", *SHORT, *BY_NAME, "--out", str(tmp_path / "mc"),
                   cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = (tmp_path / "mc" / "table.csv").read_text().splitlines()[1:]
    assert len(rows) == 2 and all(",completed," in r for r in rows), rows


@pytest.mark.slow  # ~30 s idle, minutes on a loaded machine: the law's kernels compile in 3 processes
def test_sweep_over_a_gain_of_a_law_registered_by_name(plugin_dir: Path, tmp_path: Path) -> None:
    """``sweep``: the grid over a plugin law's gain reaches the pool workers; each row ran its own Kp."""
    out = _ehservo("--plugin", str(plugin_dir / "userplug.py"), "sweep", "paper-nominal", "--grid",
                   "controller.pd-ff.Kp=100:900:3", "--metric", "rms_e1", "--workers", "2", "--chunk-size", "1",
                   "--no-progress", *SHORT, "--set", 'controller.laws=["pd-ff"]', "--out", str(tmp_path / "sw"),
                   cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    header, *rows = (tmp_path / "sw" / "table.csv").read_text().splitlines()
    names = header.split(",")
    table = [dict(zip(names, r.split(","))) for r in rows]
    assert [float(r["controller.pd-ff.Kp"]) for r in table] == [100.0, 500.0, 900.0]
    assert all(r["status"] == "completed" for r in table), rows
    rms = [float(r["rms_e1"]) for r in table]
    # a stiffer proportional gain follows the reference more closely: the rows did run different laws
    assert all(np.isfinite(rms)) and rms[0] > rms[1] > rms[2], rms


def _dask_cli(*argv: str) -> list[str]:
    """The ``dask`` command of this environment (``dask scheduler``, ``dask worker``)."""
    exe = Path(sys.executable).with_name("dask")
    if not exe.is_file():
        pytest.skip("needs the 'dask' command (distributed's CLI) beside the Python executable")
    return [str(exe), *argv]


@pytest.mark.slow  # ~1 min: a scheduler and a worker start, the law's kernels compile in two processes
def test_a_dask_worker_started_without_the_plugin(plugin_dir: Path, tmp_path: Path) -> None:
    """A worker of a cluster started by hand (``dask scheduler`` + ``dask worker``, neither told of the plugin,
    started elsewhere) imports the plugin file before each chunk: its Monte Carlo rows equal the in-process ones
    bit for bit."""
    pytest.importorskip("distributed")
    elsewhere = tmp_path / "cluster"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("EHSERVO_PLUGINS", "PYTHONPATH")}
    sched_file = elsewhere / "scheduler.json"
    procs = [subprocess.Popen(_dask_cli("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                        "--scheduler-file", str(sched_file)),
                              cwd=elsewhere, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + DASK_START_TIMEOUT
        while not sched_file.is_file() or not sched_file.read_text().strip():
            assert procs[0].poll() is None and time.monotonic() < deadline, "the Dask scheduler did not start"
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen(_dask_cli("worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                                                "--no-nanny", "--no-dashboard", "--local-directory",
                                                str(elsewhere / "w")),
                                      cwd=elsewhere, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        mc = ("montecarlo", "paper-nominal", "--n", "3", "--seed", "5", "--chunk-size", "1", "--no-progress", *SHORT,
              *BY_NAME)
        plug = ("--plugin", str(plugin_dir / "userplug.py"))
        on_dask = _ehservo(*plug, *mc, "--dask", address, "--out", str(tmp_path / "dask"), cwd=tmp_path)
        assert on_dask.returncode == 0, on_dask.stderr
        here = _ehservo(*plug, *mc, "--workers", "1", "--out", str(tmp_path / "here"), cwd=tmp_path)
        assert here.returncode == 0, here.stderr
    finally:
        for proc in reversed(procs):
            proc.terminate()
            try:
                proc.wait(timeout=DASK_START_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
    dask_table = (tmp_path / "dask" / "table.csv").read_text()
    assert dask_table == (tmp_path / "here" / "table.csv").read_text()
    header, *rows = dask_table.splitlines()
    assert "u_peak_user" in header.split(",") and len(rows) == 3 and all(",completed," in r for r in rows), rows


def test_an_installed_entry_point_is_a_plugin(plugin_dir: Path, tmp_path: Path) -> None:
    """A distribution's ``ehservo.plugins`` entry point is imported without any option."""
    info = plugin_dir / "userplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: userplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[ehservo.plugins]\nuser = userplug\n")
    out = _ehservo("hello", cwd=tmp_path, env={"PYTHONPATH": str(plugin_dir)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "hello: True True"


SPAWNED = r"""
import sys
from ehservo.config.registry import load_plugins
from ehservo.study.execution import ChunkTask, LocalExecutor
import probe

load_plugins([sys.argv[1]])
tasks = [ChunkTask(i, (i,), f"d{i}", None) for i in range(2)]
print(sorted(r[1]["known"][0] for r in LocalExecutor(workers=2, start_method="spawn").map_chunks(probe.known, tasks)))
"""
PROBE = '''
from ehservo.control.base import LAWS


def known(task):
    return task.chunk, {"known": ["pd-ff" in LAWS]}
'''


def test_spawned_pool_workers_import_the_plugins(plugin_dir: Path, tmp_path: Path) -> None:
    """A spawned worker starts empty: the initialiser imports the parent's plugins (no environment variable)."""
    (tmp_path / "probe.py").write_text(PROBE)
    env = {k: v for k, v in os.environ.items() if k != "EHSERVO_PLUGINS"}
    env["PYTHONPATH"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", SPAWNED, str(plugin_dir / "userplug.py")], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=TIMEOUT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[True, True]"


# ----------------------------------------------------------------------------- faults
BAD_PLUGINS = {
    "missing": (None, "no module named 'badplug'"),
    "raises": ("raise RuntimeError('no licence server')\n", "RuntimeError: no licence server"),
    "syntax": ("def broken(:\n", "syntax error"),
    "built-in name": ("from ehservo.extend import LAWS, Law\n\n@LAWS.register('smc')\nclass Mine(Law):\n"
                      "    name = 'smc'\n", "control law 'smc' is already registered"),
}


@pytest.mark.parametrize("how", ["flag", "env"])
@pytest.mark.parametrize("kind", sorted(BAD_PLUGINS))
def test_a_bad_plugin_is_one_line_and_exit_2(kind: str, how: str, tmp_path: Path) -> None:
    source, needle = BAD_PLUGINS[kind]
    if source is not None:
        (tmp_path / "badplug.py").write_text(source)
    env = {"PYTHONPATH": str(tmp_path)}
    if how == "flag":
        out = _ehservo("--plugin", "badplug", "run", "paper-nominal", "--out", str(tmp_path / "o"), cwd=tmp_path,
                       env=env)
        where = "--plugin"
    else:
        out = _ehservo("run", "paper-nominal", "--out", str(tmp_path / "o"), cwd=tmp_path,
                       env={**env, "EHSERVO_PLUGINS": "badplug"})
        where = "EHSERVO_PLUGINS"
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert lines[0].startswith(f"ehservo: error: {where}: ") and "'badplug'" in lines[0], lines[0]
    assert needle in lines[0], lines[0]
    assert not (tmp_path / "o").exists()


def test_a_plugin_file_that_does_not_exist(tmp_path: Path) -> None:
    out = _ehservo("--plugin", str(tmp_path / "nope.py"), "scenarios", cwd=tmp_path)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "--plugin" in out.stderr and "nope.py" in out.stderr


# ----------------------------------------------------------------------------- first use, signal slots
@dataclasses.dataclass(frozen=True)
class _Cfg:
    k: float = param(1.0, lo=0.0, doc="gain")

    def __post_init__(self) -> None:
        validate(self, "controller.overwrite")


class _P(NamedTuple):
    k: float


@jit
def _overwriting_step(p, state, m, sig):  # type: ignore[no-untyped-def]
    sig[0] = p.k
    sig[1] = -p.k  # one beyond its one declared signal: the next law's slot in the kernel
    return -p.k * m.e1


class Overwrite(Law):
    name = "overwrite"
    Config = _Cfg
    signals = (Signal("u_o", "V"),)
    needs = frozenset({"x"})
    step = _overwriting_step

    @classmethod
    def compile(cls, config, ctx):  # type: ignore[no-untyped-def]
        return _P(config.k)


def test_a_user_law_that_writes_beyond_its_signals_is_refused_on_first_use() -> None:
    from ehservo.control.conformance import ConformanceError
    from ehservo.scenario import load_scenario

    sc = load_scenario("paper-nominal", ["sim.t_end=0.01", f'controller.laws=["{__name__}:Overwrite"]'])
    with pytest.raises(ConformanceError, match=r"signals: declares 1 signal\(s\) \['u_o'\]: step writes beyond them"):
        sc.run()


def test_signal_slots_follow_the_declaration() -> None:
    sig = signal_slots((Signal("a", "V"), Signal("b", "m")))
    assert (sig.a, sig.b) == (0, 1) and sig._fields == ("a", "b")
    with pytest.raises(ValueError, match="declared twice"):
        signal_slots((Signal("a", "V"), Signal("a", "V")))
    with pytest.raises(ValueError, match="must be an identifier"):
        Signal("not a name", "V")
    buf = np.zeros(2)

    @jit
    def write(s):  # type: ignore[no-untyped-def]
        s[sig.b] = 2.0
        return s[sig.a]

    write(buf)
    assert buf.tolist() == [0.0, 2.0]


def test_reserved_signal_names_match_the_sensor_stage_and_controller() -> None:
    from ehservo.control.composite import U_CMD
    from ehservo.control.conformance import RESERVED_SIGNALS
    from ehservo.control.sensor import MEAS_SIGNALS

    assert set(RESERVED_SIGNALS) == {s.name for s in MEAS_SIGNALS} | {U_CMD.name}


# ----------------------------------------------------------------------------- the public module
def test_recipes_import_only_the_public_extension_module() -> None:
    """A code block that defines a component (compiled code or a registration) imports from ehservo.extend only."""
    bad = []
    for doc in ("architecture.md", "controllers.md", "estimators.md"):
        text = (ROOT / "docs" / doc).read_text()
        for block in re.findall(r"```python\n(.*?)```", text, re.S):
            if "@jit" not in block and ".register(" not in block:
                continue  # using ehservo (a script, the Python API), not extending it
            try:
                tree = ast.parse(textwrap.dedent(block))
            except SyntaxError:
                continue
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ehservo"):
                    private = any(p.startswith("_") for p in (node.module or "").split(".")) or any(
                        a.name.startswith("_") for a in node.names)
                    if private or node.module != "ehservo.extend":
                        bad.append(f"{doc}: from {node.module} import {', '.join(a.name for a in node.names)}")
    assert not bad, bad


def test_the_extension_module_exports_what_it_lists() -> None:
    import ehservo.extend as ext

    missing = [n for n in ext.__all__ if not hasattr(ext, n)]
    assert not missing
    assert not [n for n in ext.__all__ if n.startswith("_")]


# ----------------------------------------------------------------------------- the recipes, from the doc itself
def _recipe(heading: str) -> str:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text[text.index(f"### {heading}"):]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None, heading
    return match.group(1)


def test_the_documented_recipes_run_as_plugins(tmp_path: Path) -> None:
    """docs/architecture.md's law, disturbance, integrator, metric and command, each a file, loaded by --plugin."""
    files = {"mylaws.py": "Add a control law", "mydist.py": "Add a reference or a disturbance",
             "myrk.py": "Add an integrator", "mymetric.py": "Add a metric", "mycmd.py": "Add a command"}
    for name, heading in files.items():
        (tmp_path / name).write_text(_recipe(heading))
    plugins = [a for name in files for a in ("--plugin", str(tmp_path / name))]
    out = _ehservo(*plugins, "run", "paper-nominal", *SHORT, "--set", 'controller.laws=["p-only"]',
                   "--set", "disturbance.type=pulse", "--set", "disturbance.t0=0.01", "--set", "disturbance.t1=0.02",
                   "--set", "sim.method=ssprk3", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "u_p" in _header(tmp_path / "run" / "signals.csv")
    assert "u_peak" in (tmp_path / "run" / "run.json").read_text()
    out = _ehservo(*plugins, "hello", cwd=tmp_path)
    assert out.returncode == 0 and out.stdout.strip() == "hello", out.stderr


USER_PARAMS = """
import dataclasses
from ehservo.extend import ParameterSet, make_vector, param, validate


@dataclasses.dataclass(frozen=True)
class Springs:
    k: float = param(1.0, unit="N/m", lo=0.0, doc="stiffness")

    def __post_init__(self):
        validate(self, "plant")


class MyParams(ParameterSet):
    GROUPS = {"springs": Springs}
    Vector = make_vector("MyVector", GROUPS, __name__)
    DEFAULT_FILE = "my_defaults.toml"


MyVector = MyParams.Vector
"""


def test_a_user_plant_ships_its_own_default_parameter_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "myparams_mod.py").write_text(USER_PARAMS)
    (tmp_path / "my_defaults.toml").write_text("[springs]\nk = 2500.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    mod = importlib.import_module("myparams_mod")
    try:
        assert mod.MyParams.default()["k"] == 2500.0
        (tmp_path / "my_defaults.toml").write_text("[springs]\nk = -1.0\n")
        with pytest.raises(ConfigError, match=r"plant\.k"):
            mod.MyParams.default()
    finally:
        sys.modules.pop("myparams_mod", None)
