"""LuGre friction (eqs. 6-7): steady state = Stribeck curve, pre-sliding stiffness = σ0."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ehservo.plant.friction import friction, lugre_dz, lugre_force, static_force, steady_state_friction
from ehservo.plant.symmetric import SymmetricParams


def _settle(v: float, pv, t_end: float = 0.2) -> float:  # type: ignore[no-untyped-def]
    """Friction force after holding velocity v constant, integrating z with Radau."""
    sol = solve_ivp(lambda t, z: [lugre_dz(v, z[0], pv)], (0, t_end), [0.0], method="Radau", rtol=1e-10,
                    atol=1e-14)
    z = sol.y[0, -1]
    return lugre_force(v, z, lugre_dz(v, z, pv), pv)


@pytest.mark.parametrize("v", [-0.5, -0.1, -0.02, -1e-3, 1e-3, 0.005, 0.05, 0.1, 0.3, 1.0])
def test_lugre_converges_to_stribeck_curve(pv, plant: SymmetricParams, v: float) -> None:  # type: ignore[no-untyped-def]
    # relaxation rate |v|·σ0/F: give it > 30 time constants
    t_end = max(0.2, 40 * plant["F_s"] / (abs(v) * plant["sigma_0"]))
    F = _settle(v, pv, t_end)
    assert F == pytest.approx(float(steady_state_friction(v, plant.friction)), rel=1e-7)


def test_stribeck_curve_shape(plant: SymmetricParams) -> None:
    fp = plant.friction
    assert float(steady_state_friction(1e-9, fp)) == pytest.approx(fp.F_s, rel=1e-6)  # break-away
    v = 1.0
    assert float(steady_state_friction(v, fp)) == pytest.approx(fp.F_c + fp.sigma_2 * v, rel=1e-9)
    vv = np.linspace(-1, 1, 201)
    Fv = steady_state_friction(vv, fp)
    np.testing.assert_allclose(Fv, -steady_state_friction(-vv, fp), atol=1e-12)  # odd
    # minimum of the sliding branch lies beyond the Stribeck velocity (dip then viscous rise)
    vp = np.linspace(1e-4, 1, 10001)
    assert vp[np.argmin(steady_state_friction(vp, fp))] > fp.v_s


def test_presliding_stiffness_is_sigma0(pv, plant: SymmetricParams) -> None:  # type: ignore[no-untyped-def]
    # a tiny displacement from rest: z ≈ x while |z| << g(v), so F/x → σ0 (a spring, not a damper)
    x_amp = 1e-8
    T = 1.0
    def dz(t: float, z: np.ndarray) -> list[float]:
        v = x_amp * 2 * np.pi / T * np.cos(2 * np.pi * t / T)
        return [lugre_dz(v, z[0], pv)]
    sol = solve_ivp(dz, (0, T / 4), [0.0], method="Radau", rtol=1e-11, atol=1e-18)
    z = sol.y[0, -1]
    assert z / x_amp == pytest.approx(1.0, rel=1e-4)
    F = lugre_force(0.0, z, 0.0, pv)
    assert F / x_amp == pytest.approx(plant["sigma_0"], rel=1e-4)


@settings(max_examples=60, deadline=None)
# no subnormal velocities: below 2.2e-308 m/s the product sigma_0*|v|*z/g underflows to 0 and
# dz/dt = v is the rounding of a number that is not a speed (CI's hypothesis found v = 5e-324)
@given(st.floats(-2.0, 2.0, allow_nan=False, allow_subnormal=False), st.floats(-3e-4, 3e-4, allow_nan=False))
def test_lugre_dissipative_bound(v: float, z: float) -> None:
    # |z| <= max g is invariant: starting inside, dz/dt points inwards at the boundary
    pv = SymmetricParams.default().vector()
    g_max = pv.F_s / pv.sigma_0
    if abs(z) >= g_max and v != 0.0:
        assert np.sign(lugre_dz(v, z, pv)) != np.sign(z) or lugre_dz(v, z, pv) == 0.0


def test_static_model_matches_curve_away_from_zero(plant: SymmetricParams) -> None:
    p = plant.with_overrides({"friction_model": "static"})
    pv = p.vector()
    for v in (-0.3, -0.01, 0.01, 0.2):
        assert static_force(v, pv) == pytest.approx(float(steady_state_friction(v, p.friction)), rel=1e-12)
        F, dz = friction(v, 0.0, pv)
        assert dz == 0.0 and F == static_force(v, pv)


def test_compiled_and_python_paths_agree(pv) -> None:  # type: ignore[no-untyped-def]
    for v, z in [(0.01, 1e-5), (-0.2, -1e-4), (0.0, 5e-5)]:
        assert lugre_dz(v, z, pv) == pytest.approx(lugre_dz.py_func(v, z, pv), rel=1e-14)
