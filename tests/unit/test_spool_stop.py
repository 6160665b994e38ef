"""The spool's mechanical travel stop (paper eq. (1) with a hard limit at ±xv_max on the state).

A spool whose command asks for more than its travel (k_v·u_max > xv_max) must stand at the
stop, not run past it: its state never exceeds xv_max (to the last bit: the plant's
``project`` clamps it), it leaves the stop in the step the command reverses (no wind-up:
compared with the analytic second-order response from rest at the stop, and with a scipy
Radau solution of the rate-limited spool), the rate limit still holds, and in the paper's
runs the stop never acts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ehservo.plant.valve import spool_derivatives, spool_project
from ehservo.scenario import load_scenario
from ehservo.sim.result import Result

#: a valve gain that commands 6 times the travel at u_max (3 mm at 10 V): the brief's measured case
K_V_SATURATING = 3e-4  # m/V
#: the command reverses this long after the start (the spool is at its stop by then: full travel in 12 ms)
T_REVERSE = 0.03  # s
#: and the run ends this long after the reversal
T_AFTER = 0.02  # s: long enough for a full-travel reversal (1 mm at 42 mm/s: 24 ms) to cross the null
#: the drop below the stop of the small reversal: its peak spool speed (≈ 0.47·ω_v·Δ ≈ 15 mm/s) stays
#: below the 42 mm/s rate limit, so the response is the linear second-order one of (1)
DROP = 20e-6  # m
#: the open-loop scenarios of each plant model (open-loop steps at h = 1e-5 s, logged every step)
PLANTS = {"symmetric": "chirp-open-loop", "single-rod": "ident-steps"}
#: RK4 at h = 1e-5 s on the 250 Hz spool (ω_v·h = 0.016) is accurate to far below this
LINEAR_TOL = 1e-11  # m


def _step_run(scenario: str, u_before: float, u_after: float) -> Result:
    """Open loop: u_before [V] until T_REVERSE, then u_after [V]; every integration step logged."""
    return load_scenario(scenario, [
        f"plant.k_v={K_V_SATURATING}", "controller.open-loop.signal=step",
        f"controller.open-loop.bias={u_before}", f"controller.open-loop.amp={u_after - u_before}",
        f"controller.open-loop.t0={T_REVERSE}", f"sim.t_end={T_REVERSE + T_AFTER}", "sim.log_every=1",
    ]).run()


def _reversal(r: Result) -> int:
    """Index of the logged row at which the voltage reverses (a row's u is applied from its t on, its state
    is the one before: the spool's state at the reversal)."""
    u = np.asarray(r["u"])
    return int(np.argmax(u != u[0]))


@pytest.fixture(scope="module")
def pv_sat():  # type: ignore[no-untyped-def]
    """The default valve's compiled parameters, k_v raised so that u_max asks for 6 times the travel."""
    from ehservo.plant.symmetric import SymmetricParams
    return SymmetricParams.default().vector()._replace(k_v=K_V_SATURATING)


# ---------------------------------------------------------------------------------------------
# the equations
# ---------------------------------------------------------------------------------------------
def test_at_the_stop_an_outward_force_moves_nothing(pv_sat) -> None:  # type: ignore[no-untyped-def]
    m = pv_sat.xv_max
    assert spool_derivatives(m, 0.0, pv_sat.u_max, pv_sat) == (0.0, 0.0)
    assert spool_derivatives(-m, 0.0, -pv_sat.u_max, pv_sat) == (0.0, 0.0)
    # a stage carried past the stop, still moving outward: no outward motion, no outward acceleration
    dx, acc = spool_derivatives(1.01 * m, 0.5 * pv_sat.xv_rate_max, pv_sat.u_max, pv_sat)
    assert dx == 0.0 and acc == 0.0


def test_at_the_stop_an_inward_force_releases_the_spool_at_once(pv_sat) -> None:  # type: ignore[no-untyped-def]
    m, w = pv_sat.xv_max, pv_sat.omega_v
    for u in (0.0, -pv_sat.u_max, (m - DROP) / pv_sat.k_v):
        dx, acc = spool_derivatives(m, 0.0, u, pv_sat)
        assert dx == 0.0  # at rest
        assert acc == w * w * (pv_sat.k_v * u - m) < 0.0  # the free spool's acceleration of (1), inward
        dx, acc = spool_derivatives(-m, 0.0, -u, pv_sat)
        assert acc == w * w * (-pv_sat.k_v * u + m) > 0.0


def test_a_spool_leaving_the_stop_is_free(pv_sat) -> None:  # type: ignore[no-untyped-def]
    # at the stop position but already moving inward: not in contact, eq. (1) unchanged
    m, v = pv_sat.xv_max, -0.5 * pv_sat.xv_rate_max
    w, z = pv_sat.omega_v, pv_sat.xi_v
    dx, acc = spool_derivatives(m, v, pv_sat.u_max, pv_sat)
    assert dx == v
    assert acc == w * w * (pv_sat.k_v * pv_sat.u_max - m) - 2.0 * z * w * v > 0.0


def test_inside_the_travel_the_equations_are_unchanged(pv_sat) -> None:  # type: ignore[no-untyped-def]
    w, z = pv_sat.omega_v, pv_sat.xi_v
    for x, v, u in ((0.0, 0.0, 1.0), (0.99 * pv_sat.xv_max, 0.01, 10.0), (-0.99 * pv_sat.xv_max, -0.01, -10.0)):
        dx, acc = spool_derivatives(x, v, u, pv_sat)
        assert dx == v
        assert acc == w * w * (pv_sat.k_v * max(min(u, pv_sat.u_max), -pv_sat.u_max) - x) - 2.0 * z * w * v
        assert spool_project(x, v, pv_sat) == (x, v)


def test_project_clamps_to_the_stop_and_removes_an_outward_velocity(pv_sat) -> None:  # type: ignore[no-untyped-def]
    m, r = pv_sat.xv_max, pv_sat.xv_rate_max
    assert spool_project(2.0 * m, 0.5 * r, pv_sat) == (m, 0.0)
    assert spool_project(-2.0 * m, -0.5 * r, pv_sat) == (-m, 0.0)
    assert spool_project(2.0 * m, -0.5 * r, pv_sat) == (m, -0.5 * r)  # moving inward: kept
    assert spool_project(0.0, 3.0 * r, pv_sat) == (0.0, r)  # the rate limit as before
    assert spool_project(0.0, -3.0 * r, pv_sat) == (0.0, -r)


def test_python_and_compiled_stop_agree(pv_sat) -> None:  # type: ignore[no-untyped-def]
    for args in ((pv_sat.xv_max, 0.0, 10.0), (1.2 * pv_sat.xv_max, 0.01, -3.0), (-pv_sat.xv_max, -0.02, 2.0)):
        assert spool_derivatives(*args, pv_sat) == spool_derivatives.py_func(*args, pv_sat)
        assert spool_project(args[0], args[1], pv_sat) == spool_project.py_func(args[0], args[1], pv_sat)


# ---------------------------------------------------------------------------------------------
# the simulation (both plant models, the compiled kernel)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", list(PLANTS))
def test_a_saturated_step_stands_at_the_stop_and_the_rate_limit_holds(model: str) -> None:
    r = _step_run(PLANTS[model], 10.0, -10.0)
    xv_max = r.scenario.plant["xv_max"]
    rate = r.scenario.plant["xv_rate_max"]
    assert K_V_SATURATING * r.scenario.plant["u_max"] > 5 * xv_max  # the command asks for far more travel
    x_v, v_v = np.asarray(r["x_v"]), np.asarray(r["v_v"])
    assert np.max(np.abs(x_v)) == xv_max  # reached, and not passed by a single bit
    k = _reversal(r)
    assert np.count_nonzero(x_v[:k] == xv_max) > 0.5 * k  # stands at the stop most of the time before
    assert np.all(v_v[x_v == xv_max] <= 0.0)  # no outward velocity at the stop
    assert np.max(np.abs(v_v)) == rate  # the rate limit still acts, and holds to the last bit
    assert np.min(x_v[k:]) < 0.0  # after the reversal the spool crosses over


@pytest.mark.parametrize("model", list(PLANTS))
def test_leaving_the_stop_matches_the_second_order_response_from_rest(model: str) -> None:
    """A small reversal: from rest at the stop to x_cmd = xv_max − DROP, the linear response of (1).

    Without the stop the state would sit at k_v·u_max = 3 mm and need (3 − 0.5) mm / 42 mm/s = 60 ms
    to come back to the port edge, the wind-up the stop removes.
    """
    probe = load_scenario(PLANTS[model], [f"plant.k_v={K_V_SATURATING}"])
    xv_max, k_v = probe.plant["xv_max"], probe.plant["k_v"]
    r = _step_run(PLANTS[model], 10.0, (xv_max - DROP) / k_v)
    k = _reversal(r)
    t, x_v = np.asarray(r.t), np.asarray(r["x_v"])
    assert x_v[k] == xv_max  # at rest at the stop when the command reverses
    tau = t[k:] - t[k]
    w, z = probe.plant["omega_v"], probe.plant["xi_v"]
    if model == "single-rod" and probe.plant["valve_data"] == "datasheet":
        w = 2.0 * math.pi * probe.plant["f_90"]
    wd = w * math.sqrt(1.0 - z * z)
    x_cmd = k_v * ((xv_max - DROP) / k_v)
    analytic = x_cmd + (xv_max - x_cmd) * np.exp(-z * w * tau) * (np.cos(wd * tau) + z / math.sqrt(1 - z * z)
                                                                   * np.sin(wd * tau))
    np.testing.assert_allclose(x_v[k:], analytic, rtol=0.0, atol=LINEAR_TOL)
    # it leaves in the first step after the reversal (the old state would have stayed beyond 0.5 mm for 60 ms)
    assert x_v[k + 1] < xv_max


def _radau_leave(p: dict[str, float], x_cmd: float) -> tuple[float, float]:
    """Reference for a full reversal from rest at the upper stop: (t_e [s], x_e [m]) where the spool reaches
    its rate limit, by scipy Radau on the free spool of (1) (it moves inward, so the stop is inactive) with
    the rate limit as a terminal event; beyond it the spool moves at -xv_rate_max."""
    w, z, rate = p["omega_v"], p["xi_v"], p["xv_rate_max"]

    def f(_t: float, s: np.ndarray) -> list[float]:
        return [s[1], w * w * (x_cmd - s[0]) - 2.0 * z * w * s[1]]

    def at_rate(_t: float, s: np.ndarray) -> float:
        return s[1] + rate
    at_rate.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(f, (0.0, 1e-3), [p["xv_max"], 0.0], method="Radau", events=at_rate, rtol=1e-12, atol=1e-16)
    return float(sol.t_events[0][0]), float(sol.y_events[0][0][0])


@pytest.mark.parametrize("model", list(PLANTS))
def test_a_full_reversal_leaves_the_stop_without_delay(model: str) -> None:
    """+10 V -> -10 V: the spool leaves the stop at the reversal and runs inward at the rate limit.

    Delay δ = τ − (xv_max − x_v(τ))/rate on the rate-limited stretch: the reference's δ (the short
    acceleration from rest, a few µs) to within one integration step; with the wound-up state of the
    model without a stop it was (k_v·u_max − xv_max)/rate = 60 ms.
    """
    r = _step_run(PLANTS[model], 10.0, -10.0)
    p = {k: r.scenario.plant[k] for k in ("omega_v", "xi_v", "xv_rate_max", "xv_max", "u_max")}
    if model == "single-rod" and r.scenario.plant["valve_data"] == "datasheet":
        p["omega_v"] = 2.0 * math.pi * r.scenario.plant["f_90"]
    h = r.scenario.sim.h
    t_e, x_e = _radau_leave(p, -K_V_SATURATING * p["u_max"])
    delay_ref = t_e - (p["xv_max"] - x_e) / p["xv_rate_max"]
    k = _reversal(r)
    t, x_v = np.asarray(r.t), np.asarray(r["x_v"])
    assert x_v[k] == p["xv_max"]
    tau = t[k:] - t[k]
    stretch = (tau > 10 * h) & (x_v[k:] > 0.0)  # past the acceleration, before the spool crosses over
    assert np.count_nonzero(stretch) > 100
    delay = tau[stretch] - (p["xv_max"] - x_v[k:][stretch]) / p["xv_rate_max"]
    assert 0.0 < delay_ref < h
    assert np.all(np.abs(delay - delay_ref) <= h)
    assert x_v[k + 1] < p["xv_max"]  # moving in the first step


@pytest.mark.parametrize("sets", [(), ("controller.type=smc",)])
@pytest.mark.parametrize("scenario", ["paper-nominal", "paper-disturbance"])
def test_the_paper_runs_never_reach_the_stop(scenario: str, sets: tuple[str, ...]) -> None:
    """The stop never acts in the paper's four runs (so they are unchanged bit for bit)."""
    r = load_scenario(scenario, list(sets)).run()
    assert r.meta["status"] == "completed"
    assert np.max(np.abs(r["x_v"])) < 0.2 * r.scenario.plant["xv_max"]  # measured 0.0495 mm of 0.5 mm
