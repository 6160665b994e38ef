"""Estimators as units: their defining properties, and the law/estimator/sensing needs check.

- ``levant``: without noise its error after the transient is the homogeneous accuracy
  μ_i·L·τ^{n+1−i} (halving τ divides the error of derivative i by ≈ 2^{n+1−i}), exact in
  the limit; on a polynomial of its order it converges to the exact derivatives;
- ``differentiator``: unit gain and the triple pole's group delay on a sine;
- ``pressure``/``direct``: their formulas;
- every built-in law declares what it reads from Meas (checked against its step's source).
"""

from __future__ import annotations

import inspect
import math
import re

import numpy as np
import pytest

from ehservo.control.base import LAWS, Law, law_class
from ehservo.estimators.base import ESTIMATORS, Channels, SensingSummary, estimator_class
from ehservo.estimators.differentiator import matrices, update
from ehservo.estimators.levant import compile_params
from ehservo.estimators.levant import step as levant_step
from ehservo.scenario import load_scenario


def _levant_errors(f: object, derivs: object, n: int, L: float, Ts: float, t_end: float) -> np.ndarray:
    p = compile_params(n, L, Ts)
    z = np.zeros(n + 2)
    sig = np.zeros(1)
    ks = np.arange(round(t_end / Ts) + 1)
    errs = np.zeros((ks.size, n + 1))
    for k in ks:
        t = k * Ts
        est = levant_step(p, z, Channels(float(k), t, f(t), np.nan, np.nan, np.nan), 0.0, sig)  # type: ignore[operator]
        out = (sig[0], est.v, est.a, *z[3 : n + 1])[: n + 1]  # z_3.. are already at t_{k+1}: only i <= 2 checked
        errs[k] = np.abs(np.array(out) - np.array(derivs(t))[: n + 1])  # type: ignore[operator]
    return errs


def test_levant_is_exact_on_a_polynomial_of_its_order() -> None:
    """f = quadratic (n = 2): f''' = 0 ≤ L, so the differentiator converges to f, f', f'' (up to its chattering)."""
    f = lambda t: 0.02 + 0.05 * t - 0.3 * t**2  # noqa: E731
    d = lambda t: (f(t), 0.05 - 0.6 * t, -0.6)  # noqa: E731
    errs = _levant_errors(f, d, 2, 10.0, 1e-4, 3.0)
    tail = errs[-5000:]
    assert tail[:, 0].max() < 1e-9 and tail[:, 1].max() < 1e-5 and tail[:, 2].max() < 2e-2


@pytest.mark.parametrize("n", [2, 3])
def test_levant_accuracy_scales_with_its_homogeneity(n: int) -> None:
    """Halving τ divides the steady error of derivative i by ≈ 2^{n+1−i} (a sine with |f^(n+1)| ≤ L)."""
    w, amp = 2 * math.pi * 1.0, 0.01
    L = 1.5 * amp * w ** (n + 1)
    f = lambda t: amp * math.sin(w * t)  # noqa: E731
    d = lambda t: tuple(amp * w**i * math.sin(w * t + i * math.pi / 2) for i in range(n + 1))  # noqa: E731
    e1 = _levant_errors(f, d, n, L, 1e-3, 6.0)[-3000:].max(axis=0)
    e2 = _levant_errors(f, d, n, L, 5e-4, 6.0)[-6000:].max(axis=0)
    for i in range(1, 3):
        slope = math.log2(e1[i] / e2[i])
        assert slope == pytest.approx(n + 1 - i, abs=0.6), (i, e1[i], e2[i])


def test_linear_differentiator_gain_and_delay() -> None:
    Ts, omega = 1e-3, 300.0
    dmat = matrices(omega, Ts)
    w = 2 * np.pi * 2.0
    xf = np.zeros(3)
    t = np.arange(2000) * Ts
    est = []
    for tk in t:
        update(xf, 0.01 * np.sin(w * tk), dmat)
        est.append(xf.copy())
    est = np.array(est)
    tail = slice(1000, None)
    tt = t[tail]
    for j, (amp, phase0) in enumerate([(0.01 * w, np.pi / 2), (0.01 * w**2, np.pi)]):
        basis = np.column_stack([np.sin(w * tt + phase0), np.cos(w * tt + phase0)])
        c, *_ = np.linalg.lstsq(basis, est[tail, j + 1], rcond=None)
        gain, lag = np.hypot(*c) / amp, -np.arctan2(c[1], c[0]) / w
        assert gain == pytest.approx(1.0, abs=0.01)
        if j == 0:  # velocity: group delay 3/ω of the triple pole, less the half sample it is read ahead
            assert lag == pytest.approx(3 / omega - Ts / 2, abs=2e-4)
        else:
            assert abs(lag * w) < 0.2


def test_pressure_estimator_is_the_force_balance_without_friction() -> None:
    sc = load_scenario("paper-nominal", ["controller.estimator.type=pressure", "sim.t_end=0.3"])
    r = sc.run()
    d = sc.design_model_numbers()
    x, p_L, a = r["x"], r["p_L"], r["e3"] + r["a_ref"]  # logged once per sample
    np.testing.assert_allclose(a, (d.A * p_L - d.k * x) / d.m, rtol=1e-12, atol=1e-12)


def test_differentiator_bandwidth_is_checked_against_the_sample_time() -> None:
    from ehservo.control import ControllerSpec
    from ehservo.errors import ConfigError

    with pytest.raises(ConfigError, match=r"controller\.estimator\.omega_f: must be <= 500 rad/s at Ts = 0\.001"):
        ControllerSpec.from_config({"type": "smc", "estimator": {"type": "differentiator", "omega_f": 2000.0}})


#: Meas fields -> the estimated quantity behind them
_FIELD = {"x": "x", "e1": "x", "v": "v", "e2": "v", "a": "a", "e3": "a", "p_L": "p_L", "d": "d"}


@pytest.mark.parametrize("name", LAWS.names())
def test_each_law_declares_what_it_reads(name: str) -> None:
    law = law_class(name, "laws")
    src = inspect.getsource(inspect.getmodule(law))  # type: ignore[arg-type]
    step_src = src[src.index("def step("):]
    step_src = step_src[: step_src.find("\n@", 1) if "\n@" in step_src[1:] else len(step_src)]
    used = {_FIELD[f] for f in re.findall(r"\bm\.(\w+)", step_src) if f in _FIELD}
    extra = used - law.needs_for(law.Config())
    if extra:  # read only under an option (the SMC's disturbance observer): needs_for must say so
        assert law.needs_for.__func__ is not Law.needs_for.__func__, f"{name} reads {extra} undeclared"  # type: ignore[attr-defined]


def test_every_estimator_declares_a_consistent_interface() -> None:
    for name in ESTIMATORS.names():
        est = estimator_class(name, "x")
        cfg = est.Config()
        assert est.needs <= {"x", "v", "a", "p_L"}
        prov = est.provides(cfg, frozenset({"x", "v", "a", "p_L"}))
        assert "x" in prov and prov <= {"x", "v", "a", "p_L", "d"}
        assert est.initial_state(cfg).shape == (est.n_state,)
        assert SensingSummary.ideal().measured >= est.needs


def test_pid_runs_on_position_only_and_fuzzy_pi_is_refused() -> None:
    from ehservo.errors import ConfigError

    r = load_scenario("paper-nominal", ["sensing.profile=position-only", "controller.type=pid",
                                        "sim.t_end=0.6"]).run()
    assert r.ok and np.all(np.isfinite(r["u"]))
    with pytest.raises(ConfigError, match=r"law 'fuzzy-pi' needs velocity \(v\)"):
        load_scenario("paper-nominal", ["sensing.profile=position-only", "controller.type=fuzzy-pi"])


def test_laws_command_lists_estimators_with_their_keys() -> None:
    from ehservo.cli.laws import describe_estimators, describe_law

    text = "\n".join(describe_estimators())
    for name in ESTIMATORS.names():
        assert f"  {name}: " in text
    assert "controller.estimator.omega_f" in text and "controller.estimator.q_F" in text
    assert "needs (from the estimator): x, v, a, p_L" in "\n".join(describe_law("smc"))
