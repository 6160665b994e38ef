"""The full plant under the fixed-step engine against a stiff reference solver, and its linear modes.

Tolerances (issue 2): RK4 at h = 1e-5 s vs Radau (rtol 1e-9) on the open-loop chirp:
max |Δx| <= 1e-8 m; RK4's measured convergence order ≈ 4.
"""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.controllers.composite import ControllerSpec
from ehservo.engine import SimConfig, simulate, simulate_reference
from ehservo.params import PlantParams
from ehservo.plant.reduced import DesignModel
from ehservo.plant.servo import STATE_SCALES, rhs

CHIRP = {"type": "open-loop", "Ts": 1e-3, "signal": "chirp", "bias": 0.1, "amp": 0.6, "f0": 0.5, "f1": 40.0,
         "T": 1.0}


def test_chirp_rk4_matches_radau(plant: PlantParams) -> None:
    ctrl = ControllerSpec.from_config(CHIRP)
    sim = SimConfig(t_end=1.0, h=1e-5)
    fast = simulate(plant, ctrl, sim=sim)
    ref = simulate_reference(plant, ctrl, sim=sim, solver="Radau", rtol=1e-10, atol_scale=1e-10)
    assert fast.ok and ref.ok
    dx = np.max(np.abs(fast["x"] - ref["x"]))
    assert dx <= 1e-8, dx
    # the motion is not trivial: several mm of travel and velocity reversals (friction active)
    assert np.ptp(fast["x"]) > 5e-3
    assert np.any(np.diff(np.sign(fast["v"][50:])) != 0)
    # pressure agrees to a tolerance scaled to its magnitude
    assert np.max(np.abs(fast["p_L"] - ref["p_L"])) <= 1e-6 * STATE_SCALES[2]


def _final_state(plant: PlantParams, h: float, method: str) -> np.ndarray:
    ctrl = ControllerSpec.from_config({"type": "open-loop", "Ts": 1e-3, "signal": "sine", "bias": 0.5,
                                       "amp": 0.2, "freq": 20.0})
    r = simulate(plant, ctrl, sim=SimConfig(t_end=0.1, h=h, method=method))
    assert r.ok
    return np.array([r["x"][-1], r["v"][-1], r["p_L"][-1]])


@pytest.mark.parametrize("method,order", [("rk4", 4), ("heun", 2)])
def test_measured_convergence_order(plant: PlantParams, method: str, order: int) -> None:
    hs = np.array([2e-5, 1e-5, 5e-6]) if method == "rk4" else np.array([5e-6, 2.5e-6, 1.25e-6])
    exact = _final_state(plant, hs[-1] / 4, "rk4")
    errs = []
    for h in hs:
        err = (_final_state(plant, h, method) - exact) / STATE_SCALES[[0, 1, 2]]
        errs.append(np.max(np.abs(err)))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert slope == pytest.approx(order, abs=0.35), (errs, slope)


def test_step_halving_changes_chirp_by_less_than_tolerance(plant: PlantParams) -> None:
    ctrl = ControllerSpec.from_config(CHIRP)
    a = simulate(plant, ctrl, sim=SimConfig(t_end=0.5, h=2e-5))
    b = simulate(plant, ctrl, sim=SimConfig(t_end=0.5, h=1e-5))
    assert np.max(np.abs(a["x"] - b["x"])) < 1e-8


def _jacobian(f, y0: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    J = np.empty((y0.size, y0.size))
    for j in range(y0.size):
        d = 1e-7 * STATE_SCALES[j]
        yp, ym = y0.copy(), y0.copy()
        yp[j] += d
        ym[j] -= d
        J[:, j] = (f(yp) - f(ym)) / (2 * d)
    return J


def test_small_signal_hydraulic_resonance(plant: PlantParams) -> None:
    # linearise at steady sliding (v = 0.05 m/s, LuGre settled, spool open to pass A·v)
    pv = plant.vector()
    v0 = 0.05
    from ehservo.plant.friction import stribeck_curve

    z0 = stribeck_curve(v0, pv.F_c, pv.F_s, pv.v_s) / pv.sigma_0
    F0 = pv.sigma_0 * z0 + pv.sigma_2 * v0
    P0 = F0 / pv.A
    xv0 = pv.A * v0 / (pv.C_d * pv.w * np.sqrt((pv.P_s - P0) / pv.rho))
    u0 = xv0 / pv.k_v
    y0 = np.array([0.0, v0, P0, z0, xv0, 0.0])
    J = _jacobian(lambda y: rhs(0.0, y, u0, 0.0, pv), y0)
    ev = np.linalg.eigvals(J)
    wh = DesignModel.from_params(plant).omega_h
    # the lightly damped complex pair that is not the valve's
    pair = [e for e in ev if abs(e.imag) > 100 and abs(abs(e) - pv.omega_v) > 100]
    assert pair, ev
    assert abs(pair[0]) == pytest.approx(wh, rel=0.01)
    assert abs(pair[0].imag) == pytest.approx(wh, rel=0.03)
