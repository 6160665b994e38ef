"""Valve (eqs. 1-2): analytic 2nd-order step response, rate limit, orifice flow."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ehservo.plant.symmetric import SymmetricParams
from ehservo.plant.valve import load_flow, signed_sqrt, spool_derivatives


def _spool_response(pv, u: float, t: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    def f(_t: float, s: np.ndarray) -> list[float]:
        return list(spool_derivatives(s[0], s[1], u, pv))
    sol = solve_ivp(f, (0, t[-1]), [0.0, 0.0], method="LSODA", t_eval=t, rtol=1e-11, atol=1e-15, max_step=1e-5)
    return sol.y[0]


def test_small_step_matches_analytic_second_order(pv) -> None:  # type: ignore[no-untyped-def]
    u = 0.5  # V: peak spool speed ≈ 0.02 m/s, below the 0.042 m/s rate limit
    t = np.linspace(0, 0.01, 401)
    x = _spool_response(pv, u, t)
    w, z = pv.omega_v, pv.xi_v
    wd = w * math.sqrt(1 - z**2)
    analytic = pv.k_v * u * (1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z**2) * np.sin(wd * t)))
    np.testing.assert_allclose(x, analytic, rtol=0, atol=1e-9 * pv.k_v * u * 1e3)
    # 4.6 % overshoot of a ξ = 0.7 second-order system
    assert x.max() / (pv.k_v * u) == pytest.approx(1 + math.exp(-math.pi * z / math.sqrt(1 - z**2)), rel=1e-6)


def test_rate_limit_acts_on_large_steps(pv) -> None:  # type: ignore[no-untyped-def]
    t = np.linspace(0, 0.02, 2001)
    x = _spool_response(pv, 10.0, t)
    speed = np.diff(x) / np.diff(t)
    assert speed.max() == pytest.approx(pv.xv_rate_max, rel=1e-3)
    # full travel then takes at least xv_max / rate = 12 ms
    t90 = t[np.argmax(x >= 0.9 * pv.k_v * 10.0)]
    assert t90 >= 0.9 * pv.xv_max / pv.xv_rate_max
    # and the unlimited linear response would be much faster
    assert 0.9 * pv.xv_max / pv.xv_rate_max > 5 * 2.0 / pv.omega_v


def test_input_saturation(pv) -> None:  # type: ignore[no-untyped-def]
    a1 = spool_derivatives(0.0, 0.0, 10.0, pv)[1]
    a2 = spool_derivatives(0.0, 0.0, 50.0, pv)[1]
    assert a1 == a2


def test_steady_state_orifice_flow(pv) -> None:  # type: ignore[no-untyped-def]
    # eq. (2): Q = C_d·w·x_v·sqrt((P_s − sgn(x_v)·P_L)/ρ)
    for xv, PL in [(2e-4, 0.0), (2e-4, 3e6), (-3e-4, 3e6), (-1e-4, -5e6)]:
        expected = pv.C_d * pv.w * xv * math.sqrt((pv.P_s - math.copysign(1, xv) * PL) / pv.rho)
        assert load_flow(xv, PL, pv) == pytest.approx(expected, rel=1e-12)
    # 0.5 mm at a 70 bar drop ≈ 40 l/min (docs/design-notes.md §1 valve sizing)
    q = pv.C_d * pv.w * 5e-4 * math.sqrt(70e5 / pv.rho) * 60e3
    assert q == pytest.approx(40, rel=0.1)  # 36 l/min with the sqrt(dp/rho) of eq. (2)
    # travel limit: flow stops growing beyond xv_max
    assert load_flow(2 * pv.xv_max, 0.0, pv) == load_flow(pv.xv_max, 0.0, pv)


def test_signed_sqrt_regularisation_is_continuous(pv) -> None:  # type: ignore[no-untyped-def]
    d = pv.dp_lam
    assert signed_sqrt(d * (1 - 1e-12), d) == pytest.approx(signed_sqrt(d, d), rel=1e-9)
    assert signed_sqrt(-d, d) == -signed_sqrt(d, d)
    assert signed_sqrt(0.0, d) == 0.0
    assert signed_sqrt(4 * d, d) == pytest.approx(2 * math.sqrt(d))
    # reverse flow instead of NaN when |P_L| > P_s
    assert load_flow(1e-4, 1.5 * pv.P_s, pv) < 0


def test_python_and_compiled_paths_agree() -> None:
    pv = SymmetricParams.default().vector()
    assert spool_derivatives(1e-4, 0.01, 3.0, pv) == spool_derivatives.py_func(1e-4, 0.01, 3.0, pv)
    assert load_flow(1e-4, 2e6, pv) == load_flow.py_func(1e-4, 2e6, pv)
