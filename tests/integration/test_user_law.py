"""A control law defined outside the package, in this one file: super-twisting sliding mode (Levant).

It is registered by name here and also reachable by import path
(``"test_user_law:SuperTwisting"``), runs compiled through a scenario, a 2-worker batch and a
Monte Carlo, and logs its own signals. A second test edits a user law's source between two
processes and checks that the second process runs the edited law (numba's own cache would
serve the old kernel: ehservo's kernel cache key hashes the law's source file).

Law: with the sliding variable S = λ²e1 + 2λe2 + e3 of the paper,
    u = b̂⁻¹·(−λ²e2 − 2λe3 − f̂ + x⃛_d − k1·|S|^½·sgn S + w),   w(k+1) = w(k) − k2·Ts·sgn S,
so that on the design model Ṡ = −k1·|S|^½·sgn S + w + (perturbation): the super-twisting
algorithm, which reaches S = Ṡ = 0 in finite time for a Lipschitz perturbation without a
boundary layer.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from ehservo.control.smc import sign_of
from ehservo.extend import (
    LAWS,
    CompileContext,
    DesignVector,
    Law,
    Meas,
    Signal,
    control_gain,
    f_hat,
    jit,
    param,
    validate,
)
from ehservo.scenario import load_scenario

HERE = Path(__file__).resolve().parent


@dataclasses.dataclass(frozen=True)
class SuperTwistingConfig:
    """Gains (keys ``controller.super-twisting.<name>``)."""

    lam: float = param(90.0, unit="1/s", lo=0.0, lo_open=True, key="lambda", doc="sliding-surface pole")
    k1: float = param(300.0, unit="m^0.5/s^2", lo=0.0, doc="square-root gain")
    k2: float = param(1e5, unit="m/s^4", lo=0.0, doc="integral (twisting) gain")

    def __post_init__(self) -> None:
        validate(self, "controller.super-twisting")


class STParams(NamedTuple):
    lam: float
    k1: float
    k2: float
    Ts: float
    design: DesignVector


@jit
def st_step(p: STParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    S = p.lam * p.lam * m.e1 + 2.0 * p.lam * m.e2 + m.e3
    b_hat = control_gain(m.p_L, sign_of(m.u_prev), p.design)
    s = 1.0 if S > 0.0 else (-1.0 if S < 0.0 else 0.0)
    v = -p.k1 * math.sqrt(abs(S)) * s + state[0]
    u = (-p.lam * p.lam * m.e2 - 2.0 * p.lam * m.e3 - f_hat(m.x, m.v, m.a, p.design) + m.j_d + v) / b_hat
    state[0] -= p.k2 * p.Ts * s
    sig[0] = S
    sig[1] = state[0]
    return u


@LAWS.register("super-twisting")
class SuperTwisting(Law):
    name = "super-twisting"
    Config = SuperTwistingConfig
    signals = (Signal("S", "m/s^2", "sliding variable"), Signal("w_st", "m/s^3", "super-twisting integral"))
    n_state = 1
    step = st_step

    @classmethod
    def compile(cls, config: SuperTwistingConfig, ctx: CompileContext) -> STParams:
        return STParams(config.lam, config.k1, config.k2, ctx.Ts, ctx.design.vector())


def test_user_law_runs_compiled_with_its_signals() -> None:
    r = load_scenario("paper-nominal", ['controller.laws=["super-twisting"]']).run()
    assert r.ok, r.message
    assert r.scenario.controller.law_names == ("super-twisting",)
    assert {"S", "w_st", "e1", "u_cmd"} <= set(r.signals)
    # no boundary layer: it tracks well within SMC's ~0.15 mm friction offset (measured 18 µm max,
    # ~10 µm of sampled-chattering at rest with k1 = 300, k2 = 1e5)
    e = np.abs(r["x"] - r["x_ref"])
    assert e.max() < 50e-6
    assert e[-100:].max() < 20e-6
    # the integral term converges to the (friction) perturbation at rest: nonzero, finite
    assert np.isfinite(r["w_st"]).all() and abs(r["w_st"][-1]) > 1.0


def test_user_law_by_import_path_and_in_a_composite() -> None:
    r = load_scenario("paper-nominal", ['controller.laws=["test_user_law:SuperTwisting", "fuzzy-pi"]']).run()
    assert r.ok
    assert {"w_st", "u_fb"} <= set(r.signals)
    assert r.meta["config"]["controller"]["laws"] == ["test_user_law:SuperTwisting", "fuzzy-pi"]


def test_user_law_gains_have_their_own_table() -> None:
    sc = load_scenario("paper-nominal", ['controller.laws=["super-twisting"]', "controller.super-twisting.k1=30"])
    assert sc.controller.law("super-twisting").k1 == 30.0
    with pytest.raises(Exception, match=r"controller\.super-twisting\.k1"):
        load_scenario("paper-nominal", ['controller.laws=["super-twisting"]', "controller.super-twisting.k1=-1"])


LAW_TEMPLATE = '''
import dataclasses
from typing import NamedTuple
import numpy as np
from ehservo.extend import Law, jit, param, validate

@dataclasses.dataclass(frozen=True)
class Cfg:
    level: float = param(0.0, unit="V", doc="constant output")
    def __post_init__(self):
        validate(self, "controller.const")

class P(NamedTuple):
    level: float

@jit
def step(p, state, m, sig):
    return GAIN * p.level

class Const(Law):
    name = "const"
    Config = Cfg
    step = step

    @classmethod
    def compile(cls, config, ctx):
        return P(config.level)
'''

RUNNER = '''
import sys
from ehservo.scenario import load_scenario
sc = load_scenario("paper-nominal", ['controller.laws=["userlaw:Const"]', "controller.const.level=0.5",
                                     "sim.t_end=0.01"])
r = sc.run()
print(repr(float(r["u_cmd"][-1])))
'''


def test_editing_a_user_law_recompiles_it(tmp_path: Path) -> None:
    env = {**os.environ, "EHSERVO_CACHE_DIR": str(tmp_path / "kernels"), "PYTHONPATH": str(tmp_path)}

    def run_with(gain: str) -> float:
        (tmp_path / "userlaw.py").write_text(LAW_TEMPLATE.replace("GAIN", gain), encoding="utf-8")
        out = subprocess.run([sys.executable, "-c", RUNNER], env=env, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        return float(out.stdout.strip().splitlines()[-1])

    assert run_with("1.0") == 0.5
    assert run_with("1.0") == 0.5  # second process: from the disk cache
    assert run_with("3.0") == 1.5  # edited law: a new kernel, not the cached one


USER_LAW = ['controller.laws=["test_user_law:SuperTwisting"]']


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_user_law_in_a_two_worker_batch(start_method: str) -> None:
    """Both pool start methods: a spawned worker imports the law by its path, a forked one inherits it."""
    from ehservo.study.runner import run_batch

    base = load_scenario("paper-nominal", [*USER_LAW, "sim.t_end=0.5"])
    variants = [{"controller.super-twisting.k1": k1} for k1 in (200.0, 300.0, 400.0, 500.0)]
    table = run_batch(base, variants, workers=2, chunk_size=2, start_method=start_method)
    assert list(table["status"]) == ["completed"] * 4
    single = [base.with_overrides(v).run() for v in variants]
    for i, r in enumerate(single):
        assert table["rms_e1"][i] == pytest.approx(float(np.sqrt(np.mean((r["x"] - r["x_ref"]) ** 2))), rel=1e-12)


def test_user_law_in_a_monte_carlo(tmp_path: Path) -> None:
    from ehservo.study.montecarlo import MonteCarloConfig, replay, run_montecarlo

    cfg = MonteCarloConfig("paper-disturbance", n=4, seed=7, sets=(*USER_LAW, "sim.t_end=1.0"))
    table = run_montecarlo(cfg, workers=2, out_dir=tmp_path)
    assert len(table) == 4 and set(table["status"]) <= {"completed", "diverged"}
    r = replay(table, 2)
    assert "w_st" in r.signals  # the user law's own signal, logged
    assert r.scenario.controller.law_names == ("super-twisting",)
