"""Sliding-mode control (eqs. 10-14, 20) on the design model and on the full plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ehservo.control.smc import SMCConfig, smc_law, switch
from ehservo.plant.design import DesignVector, control_gain
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.scenario import load_scenario

LAM, K, PHI = 90.0, 3500.0, 3.5


def _design() -> DesignVector:
    """The design model (5) of the paper's nominal plant, in its compiled form."""
    return Symmetric.design_model(SymmetricParams.default()).vector()


def _closed_loop_reduced(d: DesignVector, e0: np.ndarray, t_end: float, t_eval: np.ndarray):  # type: ignore[no-untyped-def]
    """Reduced model (5) with b at P_L = 0, under the continuous SMC, reference at rest at 0."""
    a1, a2, a3 = d.a1, d.a2, d.a3
    b = control_gain(0.0, 0.0, d)

    def f(_t: float, s: np.ndarray) -> list[float]:
        x, v, a = s
        u_eq, u_sw, _, _ = smc_law(x, v, a, x, v, a, 0.0, 0.0, 0.0, K, LAM, PHI, 0, 1.0, d)
        return [v, a, -a1 * x - a2 * v - a3 * a + b * (u_eq + u_sw)]

    return solve_ivp(f, (0, t_end), e0, method="DOP853", t_eval=t_eval, rtol=1e-12, atol=1e-16)


def test_on_the_surface_error_decays_with_double_pole_at_minus_lambda() -> None:
    d = _design()
    e0, d0 = 1e-3, 0.05  # on S = 0: e3 = −λ²e1 − 2λe2
    s0 = np.array([e0, d0, -(LAM**2) * e0 - 2 * LAM * d0])
    t = np.linspace(0, 0.1, 201)
    sol = _closed_loop_reduced(d, s0, 0.1, t)
    expected = (e0 + (d0 + LAM * e0) * t) * np.exp(-LAM * t)  # (d/dt + λ)² e1 = 0
    np.testing.assert_allclose(sol.y[0], expected, rtol=0, atol=1e-9 * e0 * 1e3)
    # and the decay rate of the tail is λ (log-slope of e1·e^{λt}/(linear) → exact)
    S = LAM**2 * sol.y[0] + 2 * LAM * sol.y[1] + sol.y[2]
    assert np.max(np.abs(S)) < 1e-6


def test_reaching_phase_follows_tanh_law() -> None:
    # with b̂ = b and f̂ = f:  Ṡ = −K·tanh(S/φ)  ⇒  sinh(S/φ) = sinh(S0/φ)·exp(−K·t/φ)
    d = _design()
    S0 = 20.0
    s0 = np.array([S0 / LAM**2, 0.0, 0.0])
    t = np.linspace(0, 0.02, 101)
    sol = _closed_loop_reduced(d, s0, 0.02, t)
    S = LAM**2 * sol.y[0] + 2 * LAM * sol.y[1] + sol.y[2]
    expected = PHI * np.arcsinh(math.sinh(S0 / PHI) * np.exp(-K * t / PHI))
    np.testing.assert_allclose(S, expected, rtol=1e-6, atol=1e-8)


def test_switching_functions() -> None:
    assert switch(0.5, 0) == pytest.approx(math.tanh(0.5))
    assert switch(0.5, 1) == 0.5 and switch(3.0, 1) == 1.0 and switch(-3.0, 1) == -1.0
    assert switch(0.01, 2) == 1.0 and switch(-0.01, 2) == -1.0 and switch(0.0, 2) == 0.0


def test_equivalent_control_uses_third_derivative_of_reference() -> None:
    d = _design()
    b = control_gain(0.0, 0.0, d)
    u0 = smc_law(0, 0, 0, 0, 0, 0, 0.0, 0, 0, K, LAM, PHI, 0, 1.0, d)[0]
    u1 = smc_law(0, 0, 0, 0, 0, 0, 24.0, 0, 0, K, LAM, PHI, 0, 1.0, d)[0]
    assert u0 == 0.0
    assert u1 == pytest.approx(24.0 / b, rel=1e-12)


def test_geometric_mean_b_hat_is_0866_of_nominal() -> None:
    assert SMCConfig(b_hat="geometric-mean").b_hat_factor() == pytest.approx(math.sqrt(0.75))
    assert SMCConfig().b_hat_factor() == 1.0


def test_compiled_matches_python() -> None:
    d = _design()
    args = (1e-4, -2e-3, 0.3, 0.02, 0.1, 0.5, 3.0, 2e6, 1.0, K, LAM, PHI, 0, 1.0, d)
    assert smc_law(*args) == pytest.approx(smc_law.py_func(*args), rel=1e-14)


def _first_exit(r, phi: float) -> float:  # type: ignore[no-untyped-def]
    out = np.nonzero(np.abs(r["S"]) > phi)[0]
    return float(r.t[out[0]]) if out.size else math.inf


def test_geometric_mean_b_hat_leaves_the_boundary_layer_on_the_full_plant() -> None:
    # design-notes §3: b/b̂ = 1.155 > 1 gives a real unstable root outside the layer
    nominal = load_scenario("paper-nominal", ["controller.type=smc"]).run()
    geo = load_scenario("paper-nominal", ["controller.type=smc", "controller.smc.b_hat=geometric-mean"]).run()
    assert _first_exit(nominal, PHI) == math.inf
    t_exit = _first_exit(geo, PHI)
    assert 0.05 < t_exit < 0.3, t_exit
    assert np.max(np.abs(geo["S"])) > 10 * PHI
    # it then swings towards the end stops
    assert np.max(np.abs(geo["x"] - geo["x_ref"])) > 0.01


def test_the_compiled_design_holds_the_design_models_numbers_by_name() -> None:
    """DesignVector is filled by field name: each slot is the DesignModel number of that name (√ρ derived)."""
    from ehservo.plant.design import DERIVED_FIELDS, DesignModel

    model = Symmetric.design_model(SymmetricParams.default())
    vec = model.vector()
    model_fields = {f for f in DesignModel.__dataclass_fields__}
    assert set(DesignVector._fields) - model_fields == DERIVED_FIELDS
    for name in DesignVector._fields:
        expected = math.sqrt(model.rho) if name == "sqrt_rho" else getattr(model, name)
        assert getattr(vec, name) == expected, name
