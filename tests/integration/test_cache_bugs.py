"""The compiled-code cache across processes: the two bugs of issue 18, concurrency, planted caches.

Every test runs fresh Python processes on a private cache (``EHSERVO_CACHE_DIR`` and, for
numba's own functions, ``NUMBA_CACHE_DIR`` in ``tmp_path``), as a user extending the package
would: user modules in a directory of their own on ``PYTHONPATH``. The kernels are for a
third-order linear user plant (it compiles in seconds, unlike the paper's six-state plant).

- *Stale kernel* (bug 1): a user law calling a helper in a second user module; editing only
  the helper gives the new result in the next process (it returned the old one before).
- *Poisoned package cache* (bug 2): a user plant whose design model calls the package's
  compiled ``valve.load_flow`` with the user's own parameter type; a later process without
  the user's module imports the package and collects ``tests/unit/test_arc.py`` (it failed
  with ``ModuleNotFoundError: No module named 'myplant'`` before).
- Two processes compiling the same kernel at the same moment both get the right result, and
  a third loads it from the cache.
- A cache directory others can write, or owned by another user, stops a command with one
  line (exit 2) before anything is loaded from it.
"""

from __future__ import annotations

import os
import pickle
import pwd
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import ehservo
from ehservo.cache import keys
from ehservo.plant import valve

SRC = Path(ehservo.__file__).resolve().parents[1]
REPO = Path(__file__).resolve().parents[2]

TINY_PLANT = '''
"""A third-order linear plant (triple pole at -100 rad/s)."""
import numpy as np
from ehservo._jit import jit_inline
from ehservo.plant.base import PlantModel, Signal, StateInfo
from ehservo.plant.symmetric import Symmetric, SymmetricParams


@jit_inline
def derivatives(y, u, F_ext, p):
    x, v, a = y
    return (v, a, -1e6 * x - 3e4 * v - 300.0 * a + 1e4 * u)


@jit_inline
def output(y, F_ext, p):
    x, v, a = y
    return (x, v, a, 0.0)


class Tiny(PlantModel):
    name = "tiny"
    Params = SymmetricParams
    states = (StateInfo("x", "m", 0.1), StateInfo("v", "m/s", 1.0), StateInfo("a", "m/s^2", 10.0))
    outputs = (Signal("x", "m"), Signal("v", "m/s"), Signal("a", "m/s^2"), Signal("p_L", "Pa"))
    derivatives = derivatives
    output = output

    @classmethod
    def modes(cls, p):
        return {"linear": np.array([-100.0, -100.0, -100.0])}

    @classmethod
    def divergence_limits(cls, p):
        return np.array([1.0, 1e3, 1e6])

    @classmethod
    def operating_limits(cls, params):
        return Symmetric.operating_limits(params)

    @classmethod
    def design_model(cls, params, uncertainty=0.5):
        return Symmetric.design_model(params, uncertainty)
'''

USER_LAW = '''
import dataclasses
from typing import NamedTuple
from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.control.base import Law
from myhelpers import gain


@dataclasses.dataclass(frozen=True)
class Cfg:
    level: float = param(0.0, unit="V", doc="constant output")

    def __post_init__(self):
        validate(self, "controller.const")


class P(NamedTuple):
    level: float


@jit
def step(p, state, m, sig):
    return gain(p.level)


class Const(Law):
    name = "const"
    Config = Cfg
    step = step

    @classmethod
    def compile(cls, config, ctx):
        return P(config.level)
'''

HELPER = '''
from ehservo._jit import jit


@jit
def gain(x):
    return GAIN * x
'''

#: prints: last command, kernel cache hits, kernel cache misses (of the compiled loop ``run``)
RUNNER = '''
from ehservo.scenario import load_scenario
from ehservo.sim.engine import prepare
sc = load_scenario("paper-nominal", ["plant.model=tinyplant:Tiny", "design.model=symmetric",
                                     'controller.laws=["mylaws:Const"]', "controller.const.level=0.5",
                                     "sim.t_end=0.01"])
r = sc.run()
run = prepare(sc).module.run
print(repr(float(r["u_cmd"][-1])), sum(run.stats.cache_hits.values()), sum(run.stats.cache_misses.values()))
'''


def _env(tmp_path: Path, *path: Path) -> dict[str, str]:
    return {**os.environ, "EHSERVO_CACHE_DIR": str(tmp_path / "cache"), "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
            "PYTHONPATH": os.pathsep.join(str(p) for p in (*path, SRC)), "MPLBACKEND": "Agg"}


def _user_dir(tmp_path: Path, gain: str = "1.0") -> Path:
    d = tmp_path / "user"
    d.mkdir(exist_ok=True)
    (d / "tinyplant.py").write_text(TINY_PLANT, encoding="utf-8")
    (d / "mylaws.py").write_text(USER_LAW, encoding="utf-8")
    (d / "myhelpers.py").write_text(HELPER.replace("GAIN", gain), encoding="utf-8")
    return d


def _run(env: dict[str, str], cwd: Path) -> tuple[float, int, int]:
    out = subprocess.run([sys.executable, "-c", RUNNER], env=env, cwd=cwd, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    u, hits, misses = out.stdout.split()
    return float(u), int(hits), int(misses)


def test_editing_only_a_helper_module_of_a_user_law_recompiles_the_kernel(tmp_path: Path) -> None:
    d = _user_dir(tmp_path)
    env = _env(tmp_path, d)
    assert _run(env, d) == (0.5, 0, 1)  # compiled
    (d / "myhelpers.py").write_text(HELPER.replace("GAIN", "3.0"), encoding="utf-8")
    assert _run(env, d) == (1.5, 0, 1)  # the edited helper: compiled again (this returned 0.5 before)
    assert _run(env, d) == (1.5, 1, 0)  # and from the cache after that


MY_PLANT = '''
"""A user plant reusing the symmetric plant's design model with its own parameter vector type."""
from ehservo.plant.base import make_vector
from ehservo.plant.symmetric import GROUPS, Symmetric, SymmetricParams

MyVector = make_vector("MyVector", GROUPS, __name__)


class MyParams(SymmetricParams):
    Vector = MyVector


class MyPlant(Symmetric):
    name = "my-plant"
    Params = MyParams
'''


def test_a_user_type_in_a_package_function_does_not_poison_later_processes(tmp_path: Path) -> None:
    d = tmp_path / "user"
    d.mkdir()
    (d / "myplant.py").write_text(MY_PLANT, encoding="utf-8")
    design = "print(repr(M.design_model(P.default()).q_per_volt))"
    mine = subprocess.run([sys.executable, "-c", f"from myplant import MyPlant as M, MyParams as P\n{design}"],
                          env=_env(tmp_path, d), cwd=d, capture_output=True, text=True, timeout=300)
    assert mine.returncode == 0, mine.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = _env(tmp_path)  # the user's directory is no longer on the path
    theirs = subprocess.run(
        [sys.executable, "-c", f"from ehservo.plant.symmetric import Symmetric as M, SymmetricParams as P\n{design}"],
        env=env, cwd=elsewhere, capture_output=True, text=True, timeout=300)
    assert theirs.returncode == 0, theirs.stderr
    assert float(theirs.stdout) == float(mine.stdout)  # the same design model, the package's own type
    collect = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
         str(REPO / "tests" / "unit" / "test_arc.py")],
        env=env, cwd=elsewhere, capture_output=True, text=True, timeout=300)
    assert collect.returncode == 0, collect.stdout[-2000:] + collect.stderr[-2000:]
    assert "myplant" not in collect.stdout + collect.stderr
    # nothing the package stored names the user's module
    stored = [f for f in (tmp_path / "cache" / "numba").rglob("*") if f.is_file()]
    assert stored and not [f for f in stored if b"myplant" in f.read_bytes()]


def test_two_processes_compiling_the_same_kernel_at_once(tmp_path: Path) -> None:
    d = _user_dir(tmp_path)
    env = _env(tmp_path, d)
    procs = [subprocess.Popen([sys.executable, "-c", RUNNER], env=env, cwd=d, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert float(out.split()[0]) == 0.5
    assert _run(env, d) == (0.5, 1, 0)  # whichever wrote last, the cache serves the next process
    kernels = tmp_path / "cache" / "kernels"
    # one kernel and its plant's step module (sim.kernel.step_module_for), each written once
    files = sorted(f.name for f in kernels.glob("ehservo_kernel_*.py"))
    assert len(files) == 2 and sum(f.startswith("ehservo_kernel_step_") for f in files) == 1, files
    assert not list((tmp_path / "cache").rglob("*.tmp*"))  # no half-written file left


class _Payload:
    """Unpickling this creates ``marker``: evidence that a planted index was read."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.mkdir, (str(self.marker),))


def _nobody() -> int | None:
    if os.geteuid() != 0:
        return None
    return pwd.getpwnam("nobody").pw_uid


@pytest.mark.parametrize("plant", ["world-writable", "another user's"])
def test_a_planted_cache_directory_stops_a_run_with_one_line(tmp_path: Path, plant: str) -> None:
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    if plant == "world-writable":
        cache.chmod(0o777)
    else:
        uid = _nobody()
        if uid is None:
            pytest.skip("changing a directory's owner needs root")
        os.chown(cache, uid, -1)
    marker = tmp_path / "payload-ran"
    # a pickle that runs code when loaded, where numba looks for the index of valve.load_flow,
    # which `run` calls (for the design model) before it generates the kernel
    func = valve.load_flow.py_func  # type: ignore[attr-defined]
    index = (cache / "numba" / keys._package_tag() / "plant"
             / f"valve.load_flow-{func.__code__.co_firstlineno}.py{sys.version_info[0]}{sys.version_info[1]}.nbi")
    index.parent.mkdir(parents=True)
    index.write_bytes(pickle.dumps(_Payload(marker)))
    out = subprocess.run([sys.executable, "-m", "ehservo", "run", "paper-nominal", "--out", str(tmp_path / "out")],
                         env=_env(tmp_path), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    assert "refusing" in out.stderr and str(cache) in out.stderr
    assert not (tmp_path / "out").exists()
    assert not marker.exists()
