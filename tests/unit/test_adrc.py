"""Linear ADRC (law ``"adrc"``) with the ESO on the design model (5).

Defining property: on model (5) (integrated in numpy with RK4 under the held command,
b at the force-balance load pressure, no friction), with the compiled ESO and ADRC steps
at Ts = 1 ms, the error after a step of the reference follows the analytic response of
the characteristic polynomial (s + ω_c)³ once the observer has converged (ω_o ≫ ω_c),
and a constant disturbance d is rejected (the steady-state error goes to 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg

from ehservo.control.adrc import ADRC, ADRCConfig, discrete_gains, step
from ehservo.control.base import CompileContext, Meas
from ehservo.errors import ConfigError
from ehservo.estimators import eso
from ehservo.estimators.base import Channels, EstimatorContext, SensingSummary
from ehservo.plant.design import DesignModel, DesignVector, control_gain
from ehservo.plant.symmetric import Symmetric, SymmetricParams

TS = 1e-3  # the paper's controller sample time [s]
N_SUB = 8  # RK4 steps per sample for the plant
R = 1e-3  # reference step [m]
T_STEP = 0.05  # [s]


def _design() -> DesignModel:
    return Symmetric.design_model(SymmetricParams.default())


def _plant_rate(s: np.ndarray, u: float, d: float, dv: DesignVector) -> np.ndarray:
    """Model (5) with b at the load pressure of the force balance (no friction)."""
    x, v, a = s
    P_L = (dv.m * a + dv.k * x) / dv.A
    sgn = 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)
    return np.array([v, a, -dv.a1 * x - dv.a2 * v - dv.a3 * a + control_gain(P_L, sgn, dv) * u + d])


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


def _closed_loop(
    law: ADRCConfig, omega_o: float, t_end: float, dist: Callable[[float], float] = lambda t: 0.0,
) -> dict[str, np.ndarray]:
    """Plant (5) → ESO → ADRC at TS; reference: a step of R at T_STEP (derivatives 0)."""
    design = _design()
    dv = design.vector()
    ecfg = eso.ESOConfig(model=law.model, omega_o=omega_o, b0=law.b0)
    ep = eso.ESO.compile(ecfg, EstimatorContext(design, TS, SensingSummary(frozenset({"x"}), {"x": 0.0})))
    est_state = eso.ESO.initial_state(ecfg)
    est_sig = np.zeros(len(eso.ESO.signals))
    n = round(t_end / TS)
    ap = ADRC.compile(law, CompileContext(design, TS, n))
    law_state = ADRC.initial_state(law)
    sig = np.zeros(len(ADRC.signals))
    s = np.zeros(3)
    u = 0.0
    rows = []
    for k in range(n):
        t = k * TS
        P_L = (dv.m * s[2] + dv.k * s[0]) / dv.A
        e = eso.step(ep, est_state, Channels(float(k), t, s[0], math.nan, math.nan, P_L), u, est_sig)
        x_d = R if k >= round(T_STEP / TS) else 0.0
        m = Meas(k=float(k), t=t, x=e.x, v=e.v, a=e.a, p_L=e.p_L, e1=e.x - x_d, e2=e.v, e3=e.a, x_d=x_d,
                 v_d=0.0, a_d=0.0, j_d=0.0, u_prev=u, d=e.d)
        u = step(ap, law_state, m, sig)
        assert sig[0] + sig[1] + sig[2] == pytest.approx(u, rel=1e-12, abs=1e-15)
        rows.append((t, s[0] - x_d, e.d, dist(t), u, sig[2]))
        s = _advance(s, u, t, dist, dv)
    r = np.array(rows)
    return dict(t=r[:, 0], e=r[:, 1], dh=r[:, 2], d=r[:, 3], u=r[:, 4], u_d=r[:, 5])


def _triple_pole(omega_c: float, tau: np.ndarray) -> np.ndarray:
    """e1(τ) of (d/dt + ω_c)³·e1 = 0 with e1(0) = −R, ė1(0) = ë1(0) = 0."""
    wt = omega_c * tau
    return -R * (1.0 + wt + 0.5 * wt * wt) * np.exp(-wt)


def _deviation(placement: str, omega_c: float, omega_o: float) -> float:
    r = _closed_loop(ADRCConfig(omega_c=omega_c, placement=placement), omega_o, T_STEP + 12.0 / omega_c)
    after = r["t"] >= T_STEP - 1e-12
    tau = r["t"][after] - T_STEP
    return float(np.max(np.abs(r["e"][after] - _triple_pole(omega_c, tau)))) / R


@pytest.mark.parametrize(("omega_c", "tol"), [(50.0, 1e-4), (100.0, 1e-3), (200.0, 5e-3)])
def test_step_error_follows_the_triple_pole_of_the_bandwidth(omega_c: float, tol: float) -> None:
    # discrete placement (default), ω_o = 8–10·ω_c: measured 2.7e-5, 3.9e-4, 2.6e-3 of the step
    assert _deviation("discrete", omega_c, min(10.0 * omega_c, 800.0)) < tol


def test_textbook_gains_deviate_at_the_papers_sample_time() -> None:
    # the continuous (s + ω_c)³ gains on a held command: 14 % of the step at ω_c = 50 rad/s, Ts = 1 ms
    # (ω_h·Ts ≈ 0.52: the held cancellation of the fast known dynamics is not exact)
    dev_c = _deviation("continuous", 50.0, 500.0)
    dev_d = _deviation("discrete", 50.0, 500.0)
    assert 0.05 < dev_c < 0.3
    assert dev_d < 1e-3 * dev_c


def test_discrete_gains_place_the_triple_pole() -> None:
    design = _design()
    for model in ("design", "integrator"):
        K = discrete_gains(model, design, 100.0, TS)
        A = np.zeros((3, 3))
        A[0, 1] = A[1, 2] = 1.0
        if model == "design":
            A[2, :] = (-design.a1, -design.a2, -design.a3)
        M = np.zeros((4, 4))
        M[:3, :3] = A * TS
        M[2, 3] = TS
        E = scipy.linalg.expm(M)
        closed = E[:3, :3] - np.outer(E[:3, 3], K)
        z = math.exp(-100.0 * TS)
        np.testing.assert_allclose(np.poly(closed), np.poly([z] * 3), rtol=0, atol=1e-12)
    # as Ts → 0 the discrete gains tend to the continuous k − (a1, a2, a3)
    k = np.array(ADRCConfig(omega_c=100.0).gains())
    K_fine = discrete_gains("design", design, 100.0, 1e-6)
    np.testing.assert_allclose(K_fine, k - np.array([design.a1, design.a2, design.a3]), rtol=2e-3)


@pytest.mark.parametrize("placement", ["discrete", "continuous"])
def test_constant_disturbance_is_rejected(placement: str) -> None:
    d0 = 2000.0  # m/s³, ~3 % of b·1 V; uncompensated it would leave d0/k1 = 2 mm at ω_c = 100
    r = _closed_loop(ADRCConfig(omega_c=100.0, placement=placement), 400.0, 0.8,
                     dist=lambda t: d0 * (t >= 0.25))
    late = r["t"] >= 0.7
    assert np.max(np.abs(r["e"][late])) < 1e-9  # m (measured: 1e-17 discrete, 1e-11 continuous)
    np.testing.assert_allclose(r["dh"][late], d0, rtol=1e-6)
    b = float(_design().b(0.0))
    assert r["u_d"][-1] == pytest.approx(-d0 / b, rel=0.1)  # the compensation carries it (b̂ at p̂_L)
    assert np.max(np.abs(r["e"][r["t"] >= 0.25])) > 1e-5  # the disturbance did act


def test_integrator_model_rejects_a_constant_disturbance_slowly() -> None:
    # the chain of integrators leaves the plant's own dynamics (ω_h ≈ 522 rad/s) to the ESO, which
    # at ω_o·Ts ≤ 1 is not much faster: stable and offset-free, but with a slow tail
    r = _closed_loop(ADRCConfig(omega_c=100.0, model="integrator"), 1000.0, 2.0,
                     dist=lambda t: 2000.0 * (t >= 0.25))
    assert np.max(np.abs(r["e"][r["t"] >= 1.8])) < 2e-6
    assert np.max(np.abs(r["e"][r["t"] >= 0.3])) < 2e-3


def test_needs_and_check() -> None:
    assert ADRC.needs == frozenset({"x", "v", "a", "d", "p_L"})
    assert ADRC.needs_for(ADRCConfig()) == ADRC.needs
    assert ADRC.needs_for(ADRCConfig(model="integrator")) == frozenset({"x", "v", "a", "d"})
    ADRC.check(ADRCConfig(omega_c=1000.0), 1e-3, "controller.adrc")
    with pytest.raises(ConfigError, match="omega_c"):
        ADRC.check(ADRCConfig(omega_c=1500.0), 1e-3, "controller.adrc")


def test_command_is_clamped_and_compiled_agrees_with_interpreted() -> None:
    design = _design()
    for placement in ("discrete", "continuous"):
        p = ADRC.compile(ADRCConfig(placement=placement), CompileContext(design, TS, 10))
        sig = np.zeros(4)
        big = Meas(k=0.0, t=0.0, x=0.0, v=0.0, a=0.0, p_L=0.0, e1=-1.0, e2=0.0, e3=0.0, x_d=1.0, v_d=0.0,
                   a_d=0.0, j_d=0.0, u_prev=0.0, d=0.0)
        assert step(p, np.zeros(0), big, sig) == design.u_max
        m = big._replace(e1=-1e-4, e2=0.01, e3=-0.5, x=1e-3, x_d=1.1e-3, v=0.01, a=-0.5, p_L=2e5, d=300.0,
                         j_d=5.0, u_prev=0.2)
        assert step(p, np.zeros(0), m, sig) == pytest.approx(step.py_func(p, np.zeros(0), m, sig), rel=1e-13)
