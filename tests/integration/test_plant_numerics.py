"""The full plant under the fixed-step engine vs a stiff reference solver; the integrators' orders; linear modes.

Tolerances (issue 2): RK4 at h = 1e-5 s vs Radau (rtol 1e-10) on the open-loop chirp:
max |Δx| <= 1e-8 m. Every registered Butcher tableau's measured convergence order
(log-log slope of the error against the step) matches its declared ``order`` within 0.35.
"""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.plant.friction import stribeck_curve
from ehservo.plant.symmetric import Symmetric, SymmetricParams, derivatives
from ehservo.scenario import scenario
from ehservo.sim.engine import simulate, simulate_reference
from ehservo.sim.integrators import INTEGRATORS

STATE_SCALES = Symmetric.state_scales()
IDX = {name: i for i, name in enumerate(Symmetric.state_names())}

CHIRP = {"type": "open-loop", "Ts": 1e-3,
         "open-loop": {"signal": "chirp", "bias": 0.1, "amp": 0.6, "f0": 0.5, "f1": 40.0, "T": 1.0}}
SINE = {"type": "open-loop", "Ts": 1e-3, "open-loop": {"signal": "sine", "bias": 0.5, "amp": 0.2, "freq": 20.0}}


def test_chirp_rk4_matches_radau() -> None:
    sc = scenario(controller=CHIRP, sim={"t_end": 1.0, "h": 1e-5})
    fast = simulate(sc)
    ref = simulate_reference(sc, solver="Radau", rtol=1e-10, atol_scale=1e-10)
    assert fast.ok and ref.ok
    dx = np.max(np.abs(fast["x"] - ref["x"]))
    assert dx <= 1e-8, dx
    # the motion is not trivial: several mm of travel and velocity reversals (friction active)
    assert np.ptp(fast["x"]) > 5e-3
    assert np.any(np.diff(np.sign(fast["v"][50:])) != 0)
    # pressure agrees to a tolerance scaled to its magnitude
    assert np.max(np.abs(fast["p_L"] - ref["p_L"])) <= 1e-6 * STATE_SCALES[IDX["p_L"]]


def _final_state(h: float, method: str) -> np.ndarray:
    """(x, v, p_L) after 0.1 s of a smooth open-loop sine (the spool never reaches its rate limit)."""
    r = simulate(scenario(controller=SINE, sim={"t_end": 0.1, "h": h, "method": method}))
    assert r.ok
    assert np.max(np.abs(r["v_v"])) < 0.5 * r.scenario.plant["xv_rate_max"]  # smooth: no limit active
    return np.array([r["x"][-1], r["v"][-1], r["p_L"][-1]])


#: steps per method: small enough for the asymptotic regime, large enough that the error
#: stays far above rounding (the errors span ~1e-4 .. 1e-10 of the state scales)
STEPS = {1: [2e-6, 1e-6, 5e-7], 2: [5e-6, 2.5e-6, 1.25e-6], 3: [1e-5, 5e-6, 2.5e-6], 4: [2e-5, 1e-5, 5e-6]}


@pytest.mark.parametrize("method", INTEGRATORS.names())
def test_measured_convergence_order_of_every_tableau(method: str) -> None:
    tab = INTEGRATORS.get(method, "sim.method")
    hs = np.array(STEPS[tab.order])
    exact = _final_state(STEPS[4][-1] / 4, "rk4")  # RK4 at 1.25e-6 s: error ~1e-13 of scale, far below
    errs = []
    for h in hs:
        err = (_final_state(float(h), method) - exact) / STATE_SCALES[[IDX["x"], IDX["v"], IDX["p_L"]]]
        errs.append(np.max(np.abs(err)))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert slope == pytest.approx(tab.order, abs=0.35), (errs, slope)


def test_step_halving_changes_chirp_by_less_than_tolerance() -> None:
    a = simulate(scenario(controller=CHIRP, sim={"t_end": 0.5, "h": 2e-5}))
    b = simulate(scenario(controller=CHIRP, sim={"t_end": 0.5, "h": 1e-5}))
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


def test_small_signal_hydraulic_resonance(plant: SymmetricParams) -> None:
    # linearise at steady sliding (v = 0.05 m/s, LuGre settled, spool open to pass A·v)
    pv = plant.vector()
    v0 = 0.05
    z0 = stribeck_curve(v0, pv.F_c, pv.F_s, pv.v_s) / pv.sigma_0
    F0 = pv.sigma_0 * z0 + pv.sigma_2 * v0
    P0 = F0 / pv.A
    xv0 = pv.A * v0 / (pv.C_d * pv.w * np.sqrt((pv.P_s - P0) / pv.rho))
    u0 = xv0 / pv.k_v
    y0 = np.zeros(Symmetric.n_states())
    y0[[IDX["v"], IDX["p_L"], IDX["z"], IDX["x_v"]]] = v0, P0, z0, xv0
    J = _jacobian(lambda y: np.array(derivatives(tuple(y), u0, 0.0, pv)), y0)
    ev = np.linalg.eigvals(J)
    wh = Symmetric.design_model(plant).omega_h
    # the lightly damped complex pair that is not the valve's
    pair = [e for e in ev if abs(e.imag) > 100 and abs(abs(e) - pv.omega_v) > 100]
    assert pair, ev
    assert abs(pair[0]) == pytest.approx(wh, rel=0.01)
    assert abs(pair[0].imag) == pytest.approx(wh, rel=0.03)
