"""The extended state observer (estimator ``"eso"``) on the design model (5).

Defining properties: the discrete error dynamics (I − L·C)·Φ have their four eigenvalues
where Ackermann's formula placed them (exp(−ω_o·Ts)); without disturbance the state
estimate converges to the truth; with a known disturbance d (a step and a sine) the RMS
of the d̂ error after the transient shrinks as the bandwidth ω_o grows. The plant is model
(5) itself, x⃛ = −a1·x − a2·ẋ − a3·ẍ + b(P_L, sgn u)·u + d with P_L = (m·ẍ + k·x)/A,
integrated with RK4 in numpy under the zero-order-held voltage.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from ehservo.control.base import Meas  # noqa: F401  (imports the control package before the estimators)
from ehservo.errors import ConfigError
from ehservo.estimators.base import Channels, EstimatorContext, SensingSummary
from ehservo.estimators.eso import ESO, ESOConfig, ackermann_current, eso_matrices, step
from ehservo.plant.design import DesignModel, DesignVector, control_gain
from ehservo.plant.symmetric import Symmetric, SymmetricParams

TS = 1e-3  # the paper's controller sample time [s]
N_SUB = 8  # RK4 steps per sample for the plant


def _design() -> DesignModel:
    return Symmetric.design_model(SymmetricParams.default())


def _plant_rate(s: np.ndarray, u: float, d: float, dv: DesignVector) -> np.ndarray:
    """Model (5) with b at the load pressure of the force balance (no friction)."""
    x, v, a = s
    P_L = (dv.m * a + dv.k * x) / dv.A
    sgn = 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)
    jerk = -dv.a1 * x - dv.a2 * v - dv.a3 * a + control_gain(P_L, sgn, dv) * u + d
    return np.array([v, a, jerk])


def _advance(s: np.ndarray, u: float, t: float, dist: Callable[[float], float], dv: DesignVector) -> np.ndarray:
    h = TS / N_SUB
    for i in range(N_SUB):
        tt = t + i * h
        k1 = _plant_rate(s, u, dist(tt), dv)
        k2 = _plant_rate(s + 0.5 * h * k1, u, dist(tt + 0.5 * h), dv)
        k3 = _plant_rate(s + 0.5 * h * k2, u, dist(tt + 0.5 * h), dv)
        k4 = _plant_rate(s + h * k3, u, dist(tt + h), dv)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return s


def _voltage(t: float) -> float:
    """A rich but moderate test input [V] (two sines)."""
    return 0.5 * math.sin(2 * math.pi * 3 * t) + 0.2 * math.sin(2 * math.pi * 11 * t)


def _run(
    config: ESOConfig, dist: Callable[[float], float], t_end: float, s0: tuple[float, float, float] = (0, 0, 0),
    voltage: Callable[[float], float] = _voltage, measured: frozenset[str] = frozenset({"x"}),
) -> dict[str, np.ndarray]:
    """Closed chain plant → ESO at TS; returns time, true states, estimates and true d."""
    design = _design()
    dv = design.vector()
    p = ESO.compile(config, EstimatorContext(design, TS, SensingSummary(measured, {c: 0.0 for c in measured})))
    state = ESO.initial_state(config)
    sig = np.zeros(len(ESO.signals))
    s = np.array(s0, float)
    u = 0.0
    rows = []
    for k in range(round(t_end / TS)):
        t = k * TS
        P_L = (dv.m * s[2] + dv.k * s[0]) / dv.A
        est = step(p, state, Channels(float(k), t, s[0], math.nan, math.nan, P_L), u, sig)
        assert sig[0] == est.d
        rows.append((t, *s, est.x, est.v, est.a, est.d, dist(t)))
        u = voltage(t)
        s = _advance(s, u, t, dist, dv)
    r = np.array(rows)
    return dict(t=r[:, 0], x=r[:, 1], v=r[:, 2], a=r[:, 3], xh=r[:, 4], vh=r[:, 5], ah=r[:, 6], dh=r[:, 7], d=r[:, 8])


@pytest.mark.parametrize("model", ["design", "integrator"])
@pytest.mark.parametrize("omega_o", [100.0, 400.0, 1000.0])
def test_discrete_error_dynamics_have_their_four_poles_at_exp_minus_omega_o_ts(model: str, omega_o: float) -> None:
    Phi, _, L = eso_matrices(model, _design(), omega_o, TS)
    C = np.eye(4)[0]
    M = (np.eye(4) - np.outer(L, C)) @ Phi
    z = math.exp(-omega_o * TS)
    # the characteristic polynomial is (λ − z)^4 to rounding
    np.testing.assert_allclose(np.poly(M), np.poly([z] * 4), rtol=0, atol=1e-12)
    # a four-fold eigenvalue is perturbed by rounding ε like ε^(1/4): here ~1e-4 of z
    np.testing.assert_allclose(np.linalg.eigvals(M), z, rtol=0, atol=1e-3 * z)
    # nilpotent part: in the scaled state (x, Ts·v, Ts²·a, Ts³·d), (M − z·I)^4 vanishes
    D = np.diag([TS ** -i for i in range(4)])
    N = np.linalg.inv(D) @ M @ D - z * np.eye(4)
    assert np.max(np.abs(np.linalg.matrix_power(N, 4))) < 1e-12


def test_ackermann_on_a_known_pair() -> None:
    # double integrator sampled at T = 1: Φ = [[1, 1], [0, 1]], C = [1, 0]; poles at 0 (dead beat)
    Phi = np.array([[1.0, 1.0], [0.0, 1.0]])
    L = ackermann_current(Phi, np.array([1.0, 0.0]), 0.0)
    M = (np.eye(2) - np.outer(L, [1.0, 0.0])) @ Phi
    np.testing.assert_allclose(np.linalg.matrix_power(M, 2), 0.0, atol=1e-14)
    np.testing.assert_allclose(L, [1.0, 1.0], atol=1e-14)


def test_free_response_estimate_converges_to_the_truth() -> None:
    # u = 0: the plant is linear and exactly the observer's model; the observer starts at (x_m, 0, 0, 0)
    r = _run(ESOConfig(omega_o=400.0), lambda t: 0.0, 0.3, s0=(1e-3, 0.05, 0.0), voltage=lambda t: 0.0)
    late = r["t"] >= 0.15
    assert np.max(np.abs(r["xh"][late] - r["x"][late])) < 1e-12
    assert np.max(np.abs(r["vh"][late] - r["v"][late])) < 1e-9
    assert np.max(np.abs(r["ah"][late] - r["a"][late])) < 1e-6
    assert np.max(np.abs(r["dh"][late])) < 1e-3  # m/s³, against |b·u| ~ 3e4 in the driven runs
    early = r["t"] < 0.01
    assert np.max(np.abs(r["vh"][early] - r["v"][early])) > 1e-3  # it did start wrong


@pytest.mark.parametrize("measured", [frozenset({"x"}), frozenset({"x", "p_L"})])
def test_driven_estimate_converges_without_disturbance(measured: frozenset[str]) -> None:
    # with u ≠ 0, b(P_L) changes within a sample (the observer holds it): a small residual, absorbed by d̂
    r = _run(ESOConfig(omega_o=400.0), lambda t: 0.0, 0.6, measured=measured)
    late = r["t"] >= 0.2
    # measured: 1.4e-6, 3.0e-4, 2.9e-3 of the range of x, v, a (d̂: 12 m/s³)
    for est, true, tol in (("xh", "x", 1e-5), ("vh", "v", 1e-3), ("ah", "a", 1e-2)):
        assert np.max(np.abs(r[est][late] - r[true][late])) < tol * np.max(np.abs(r[true]))
    bu = float(_design().b(0.0)) * 0.7  # |b·u| of the test voltage [m/s³]
    assert np.max(np.abs(r["dh"][late])) < 1e-3 * bu


def _step_and_sine(t: float) -> float:
    """Known disturbance [m/s³]: a 3000 m/s³ step at 0.2 s plus a 2000 m/s³ sine at 5 Hz."""
    return 3000.0 * (t >= 0.2) + 2000.0 * math.sin(2 * math.pi * 5 * t)


def test_disturbance_error_shrinks_as_the_bandwidth_grows() -> None:
    rms = []
    for omega_o in (200.0, 400.0, 800.0):
        r = _run(ESOConfig(omega_o=omega_o), _step_and_sine, 1.0)
        after = r["t"] >= 0.4  # after the step's transient of the slowest observer (0.2 s = 40/ω_o)
        rms.append(float(np.sqrt(np.mean((r["dh"][after] - r["d"][after]) ** 2))))
    assert rms[0] > rms[1] > rms[2]
    # the sine dominates: continuous error ≈ 4·ω_d/ω_o of its amplitude, halving per doubling of ω_o
    w_d, amp = 2 * math.pi * 5, 2000.0
    assert rms[2] == pytest.approx(4 * w_d / 800.0 * amp / math.sqrt(2), rel=0.25)
    assert rms[0] / rms[2] > 3.0


def test_integrator_model_lumps_the_known_dynamics_into_d_hat() -> None:
    # the chain of integrators: d̂ estimates f + (b − b0)·u + d, the whole jerk less b0·u
    design = _design()
    r = _run(ESOConfig(model="integrator", omega_o=800.0), lambda t: 0.0, 0.6, voltage=lambda t: 0.0,
             s0=(1e-3, 0.0, 0.0))
    late = r["t"] >= 0.3
    f = -design.a1 * r["x"] - design.a2 * r["v"] - design.a3 * r["a"]
    scale = np.max(np.abs(f))
    assert np.max(np.abs(r["dh"][late] - f[late])) < 0.05 * scale


def test_check_refuses_a_bandwidth_beyond_the_documented_limit() -> None:
    ESO.check(ESOConfig(omega_o=1000.0), 1e-3, "controller.estimator")
    with pytest.raises(ConfigError, match="omega_o"):
        ESO.check(ESOConfig(omega_o=1001.0), 1e-3, "controller.estimator")


def test_provides_and_needs() -> None:
    assert ESO.needs == frozenset({"x"})
    assert ESO.provides(ESOConfig(), frozenset({"x"})) == frozenset({"x", "v", "a", "p_L", "d"})


def test_compiled_and_interpreted_step_agree() -> None:
    design = _design()
    p = ESO.compile(ESOConfig(), EstimatorContext(design, TS, SensingSummary.ideal()))
    sa, sb = ESO.initial_state(ESOConfig()), ESO.initial_state(ESOConfig())
    sig = np.zeros(2)
    for k in range(5):
        c = Channels(float(k), k * TS, 1e-4 * k * k, math.nan, math.nan, 1e5 * k)
        ea = step(p, sa, c, 0.3, sig)
        eb = step.py_func(p, sb, c, 0.3, sig)
        np.testing.assert_allclose(np.array(ea), np.array(eb), rtol=1e-13, atol=1e-300)
        assert ea.p_L == c.p_L  # measured p_L is passed through
