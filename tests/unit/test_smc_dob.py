"""The disturbance-observer option of the sliding-mode law (``controller.smc.disturbance_observer``).

Defining property: on model (5) (numpy RK4 under the held command, b at the force-balance
load pressure), with the estimator's d̂ equal to the true d, the SMC with the observer
keeps S inside the boundary layer |S| ≤ φ under a disturbance twice its switching gain K,
where the plain SMC cannot (the sliding condition Ṡ·S < 0 needs |d| < K, eq. 17). With
the option off the law is bit for bit today's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

from ehservo.control.base import CompileContext, Meas
from ehservo.control.smc import SMC, SMCConfig, smc_law, step
from ehservo.plant.design import DesignModel, DesignVector, control_gain
from ehservo.plant.symmetric import Symmetric, SymmetricParams

TS = 1e-3  # the paper's controller sample time [s]
N_SUB = 8  # RK4 steps per sample
T_D = 0.05  # disturbance onset [s]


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


def _run(config: SMCConfig, dist: Callable[[float], float], t_end: float) -> dict[str, np.ndarray]:
    """Plant (5) → exact measurement, d̂ = d → SMC at TS; reference at rest at 0."""
    design = _design()
    dv = design.vector()
    n = round(t_end / TS)
    p = SMC.compile(config, CompileContext(design, TS, n))
    state = SMC.initial_state(config)
    sig = np.zeros(len(SMC.signals))
    s = np.zeros(3)
    u = 0.0
    rows = []
    for k in range(n):
        t = k * TS
        P_L = (dv.m * s[2] + dv.k * s[0]) / dv.A
        m = Meas(k=float(k), t=t, x=s[0], v=s[1], a=s[2], p_L=P_L, e1=s[0], e2=s[1], e3=s[2], x_d=0.0, v_d=0.0,
                 a_d=0.0, j_d=0.0, u_prev=u, d=dist(t))
        u = step(p, state, m, sig)
        rows.append((t, sig[0], s[0], u))
        s = _advance(s, u, t, dist, dv)
        if abs(s[0]) > 0.5:  # model (5) has no end stop: stop a run that has left any sensible stroke
            break
    r = np.array(rows)
    return dict(t=r[:, 0], S=r[:, 1], x=r[:, 2], u=r[:, 3])


def _twice_k(K: float) -> Callable[[float], float]:
    """A disturbance [m/s³] of 2·K from T_D on, plus a 0.5·K sine at 4 Hz: |d| up to 2.5·K."""
    return lambda t: (2.0 * K + 0.5 * K * math.sin(2 * math.pi * 4 * (t - T_D))) if t >= T_D else 0.0


def test_observer_keeps_s_in_the_boundary_layer_under_a_disturbance_of_twice_k() -> None:
    cfg = SMCConfig()  # the paper's K = 3500 m/s³, λ = 90 1/s, φ = 3.5 m/s²
    dist = _twice_k(cfg.K)
    with_dob = _run(dataclasses.replace(cfg, disturbance_observer=True), dist, 0.5)
    without = _run(cfg, dist, 0.5)
    S_dob = float(np.max(np.abs(with_dob["S"])))
    S_plain = float(np.max(np.abs(without["S"])))
    # measured: max |S| = 0.146 m/s² with the observer (0.04 φ, x within 2.1 µm); without it S grows
    # at about d − K (1523 m/s² = 435 φ at 0.5 s) and x drifts 0.18 m
    assert S_dob < cfg.phi
    assert S_plain > 100.0 * cfg.phi
    assert np.max(np.abs(with_dob["x"])) < 1e-4  # m: regulation held
    assert len(with_dob["t"]) == 500


def test_option_off_is_todays_law_bit_for_bit() -> None:
    design = _design()
    cfg = SMCConfig()
    p = SMC.compile(cfg, CompileContext(design, TS, 10))
    assert p.dob == 0.0
    sig = np.zeros(4)
    m = Meas(k=3.0, t=3e-3, x=1e-3, v=0.02, a=-0.4, p_L=3e5, e1=-2e-5, e2=1e-3, e3=0.1, x_d=1.02e-3, v_d=0.019,
             a_d=-0.5, j_d=12.0, u_prev=-0.3, d=5000.0)
    u = step(p, np.zeros(0), m, sig)
    u_eq, u_sw, S, b_hat = smc_law(m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, -1.0, cfg.K, cfg.lam, cfg.phi, 0,
                                   1.0, design.vector())
    assert u == u_eq + u_sw  # exactly, and d is ignored
    assert tuple(sig) == (S, u_eq, u_sw, b_hat)
    # with the observer, u_eq carries −d̂/b̂ and nothing else changes
    p_dob = SMC.compile(dataclasses.replace(cfg, disturbance_observer=True), CompileContext(design, TS, 10))
    u_dob = step(p_dob, np.zeros(0), m, sig)
    assert u_dob == pytest.approx(u - m.d / b_hat, rel=1e-14)
    assert sig[1] == pytest.approx(u_eq - m.d / b_hat, rel=1e-14)
    assert step.py_func(p_dob, np.zeros(0), m, sig) == pytest.approx(u_dob, rel=1e-14)


def test_needs_follow_the_option() -> None:
    assert SMC.needs == frozenset({"x", "v", "a", "p_L"})
    assert SMC.needs_for(SMCConfig()) == SMC.needs
    assert SMC.needs_for(SMCConfig(disturbance_observer=True)) == SMC.needs | {"d"}
