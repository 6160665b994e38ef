"""Engine timing, zero-order hold, input checks, divergence detection and the integrators' stability."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.scenario import scenario
from ehservo.sim import integrators
from ehservo.sim.engine import divergence_message, prepare, run_prepared, simulate, ticks_per_sample
from ehservo.sim.integrators import INTEGRATORS
from ehservo.sim.result import Status
from ehservo.sim.stability import check_step, max_stable_step

STEP = {"type": "open-loop", "Ts": 1e-3, "open-loop": {"signal": "step", "bias": 0.0, "amp": 1.0, "t0": 0.0}}


def _open_loop(**signal: object) -> dict:  # type: ignore[type-arg]
    return {"type": "open-loop", "Ts": 1e-3, "open-loop": {**STEP["open-loop"], **signal}}


def test_ts_must_be_multiple_of_h() -> None:
    assert ticks_per_sample(1e-3, 1e-5) == 100
    assert ticks_per_sample(1e-3, 1e-4) == 10
    with pytest.raises(ConfigError, match=r"controller\.Ts: must be an integer multiple of sim\.h"):
        ticks_per_sample(1e-3, 3e-5)


@pytest.mark.parametrize("method,h", [("rk4", 1e-3), ("euler", 2e-4), ("heun", 5e-4)])
def test_step_too_large_is_rejected_with_the_mode(plant: SymmetricParams, method: str, h: float) -> None:
    with pytest.raises(ConfigError, match=r"sim\.h: step .* too large .* mode .* use sim\.h <="):
        check_step(Symmetric, plant.vector(), h, integrators.get(method))


def test_default_steps_are_stable(plant: SymmetricParams) -> None:
    for h in (1e-5, 5e-5, 1e-4):
        check_step(Symmetric, plant.vector(), h, integrators.get("rk4"))


def test_static_friction_model_tightens_the_step_limit(plant: SymmetricParams) -> None:
    p = plant.with_overrides({"friction_model": "static"})
    with pytest.raises(ConfigError, match="static friction"):
        check_step(Symmetric, p.vector(), 1e-4, integrators.get("rk4"))


def _real_axis_stability_limit(tab: integrators.ButcherTableau) -> float:
    """Largest x with |R(−s)| <= 1 for every s in [0, x] (scanned finely, then bisected)."""
    s = np.linspace(0.0, 10.0, 100001)
    bad = np.abs(tab.stability(-s)) > 1.0 + 1e-12
    lo, hi = float(s[np.argmax(bad) - 1]), float(s[np.argmax(bad)])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if abs(tab.stability(np.array([-mid]))[0]) <= 1.0 + 1e-12:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize(
    "name,limit",
    [("euler", 2.0), ("heun", 2.0), ("ralston3", 2.5127453266), ("rk4", 2.7852935634)],
)
def test_stability_intervals_on_the_real_axis(name: str, limit: float) -> None:
    # the classical values: |R(z)| <= 1 on [−limit, 0] for the s-stage explicit methods of order s
    assert _real_axis_stability_limit(integrators.get(name)) == pytest.approx(limit, rel=1e-6)


def test_every_registered_tableau_has_a_stability_limit() -> None:
    # R(z) = Σ z^k/k! up to the order (every registered method has as many stages as its order)
    import math

    for name, tab in INTEGRATORS.items():
        coeffs = tab.stability_coefficients()
        expected = [1.0 / math.factorial(k) for k in range(tab.order + 1)]
        np.testing.assert_allclose(coeffs[: tab.order + 1], expected, rtol=1e-14, err_msg=name)
        assert 1.9 < _real_axis_stability_limit(tab) < 3.0, name


def test_check_step_uses_the_tableaus_stability_polynomial(plant: SymmetricParams) -> None:
    # a fast real mode alone: the step limit is exactly the tableau's real-axis interval / |λ|
    lam = 1e5

    class OneMode(Symmetric):
        @classmethod
        def modes(cls, p):  # type: ignore[no-untyped-def]
            return {"test": np.array([-lam])}

    pv = plant.vector()
    for name, tab in INTEGRATORS.items():
        limit = _real_axis_stability_limit(tab)
        h_max, mode = max_stable_step(OneMode, pv, tab)
        assert mode == "test" and h_max == pytest.approx(limit / lam, rel=1e-9), name
        check_step(OneMode, pv, 0.999 * limit / lam, tab)
        with pytest.raises(ConfigError, match=rf"sim\.h: step .* too large for {name}: the test mode"):
            check_step(OneMode, pv, 1.001 * limit / lam, tab)
    # and RK4 allows 2.785/2 = 1.39 times the step of Euler and Heun on the same mode
    rk4 = max_stable_step(OneMode, pv, integrators.get("rk4"))[0]
    euler = max_stable_step(OneMode, pv, integrators.get("euler"))[0]
    assert rk4 / euler == pytest.approx(2.7852935634 / 2.0, rel=1e-6)


def test_zero_order_hold_and_integer_ticks() -> None:
    sc = scenario(controller=_open_loop(signal="sine", amp=1.0, freq=37.0), sim={"t_end": 0.05, "h": 1e-5,
                                                                                  "log_every": 1})
    r = simulate(sc)
    t = r.t
    # times are exact multiples of h (computed from ticks, no accumulation drift)
    np.testing.assert_array_equal(t, np.arange(t.size) * 1e-5)
    # u changes only at sample instants k·Ts and equals u(t_k) over [t_k, t_k+1)
    u = r["u"]
    changes = np.nonzero(np.diff(u))[0] + 1
    assert np.all(changes % 100 == 0)
    k = np.arange(t.size) // 100
    np.testing.assert_allclose(u, np.sin(2 * np.pi * 37.0 * k * 1e-3), atol=1e-15)


def test_default_logging_is_one_row_per_sample() -> None:
    r = simulate(scenario(controller=STEP, sim={"t_end": 0.02, "h": 1e-5}))
    np.testing.assert_allclose(r.t, np.arange(21) * 1e-3, atol=1e-15)
    for name in ("t", "x_ref", "x", "v", "a", "p_L", "x_v", "z", "u", "F_f", "F_ext"):
        assert name in r.signals and r.signals[name].shape == r.t.shape
    assert r.meta["ehservo_version"]
    assert r.meta["config"]["plant"]["m"] == 24.0


def test_divergence_stops_and_reports_time_and_state(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # a position bound of 1 mm stands in for a blow-up: the open-loop step drives past it
    original = Symmetric.divergence_limits.__func__  # type: ignore[attr-defined]

    def tiny_limits(cls, p):  # type: ignore[no-untyped-def]
        lim = original(cls, p).copy()
        lim[0] = 1e-3
        return lim

    monkeypatch.setattr(Symmetric, "divergence_limits", classmethod(tiny_limits))
    r = simulate(scenario(controller=STEP, sim={"t_end": 0.5, "h": 1e-5}))
    assert not r.ok and r.status.value == "diverged"
    assert "diverged at t = " in r.message and "state x " in r.message and "p_L=" in r.message
    t_fail = float(r.message.split("t = ")[1].split(" s")[0])
    # x reaches 1 mm after about 1 mm / 0.22 m/s·V = 4.5 ms (plus valve lag)
    assert 3e-3 < t_fail < 1e-2
    assert r.t[-1] <= t_fail


def test_nan_state_is_detected() -> None:
    run = prepare(scenario(controller=STEP, sim={"t_end": 0.01, "h": 1e-5}))
    # the message names the first state that is not finite or out of its range
    y = np.zeros(6)
    y[2] = np.nan
    assert "state p_L is not finite" in divergence_message(run, 0.0, y)
    y[2] = 0.0
    y[0] = 0.5
    assert "state x left its range" in divergence_message(run, 0.0, y)
    # and the compiled loop stops at the first step that produces a NaN (NaN fails every comparison)
    y0 = run.y0.copy()
    y0[2] = np.nan
    raw = run_prepared(dataclasses.replace(run, y0=y0))
    assert raw.status is Status.DIVERGED and raw.t_fail == pytest.approx(1e-5)
    assert "is not finite" in raw.message
    assert run_prepared(run).status is Status.COMPLETED


def test_t_end_multiple_of_ts() -> None:
    with pytest.raises(ConfigError, match=r"sim\.t_end"):
        simulate(scenario(controller=STEP, sim={"t_end": 0.0105, "h": 1e-5}))


def test_fixed_step_reference_driver_equals_the_kernel_with_the_rate_limit_active() -> None:
    # a 10 V step drives the spool at its rate limit, where the plant model projects the
    # spool velocity back onto the limit after every step: the Python driver must do the same
    from ehservo.sim.engine import simulate_reference

    sc = scenario(controller=_open_loop(amp=10.0), sim={"t_end": 0.02, "h": 1e-5})
    a = simulate(sc)
    b = simulate_reference(sc, solver="fixed")
    rate = sc.plant["xv_rate_max"]
    assert np.max(np.abs(a["v_v"])) == pytest.approx(rate, rel=1e-12)  # the limit is reached and held
    for name in ("x", "v", "p_L", "v_v", "u"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_kernels_of_one_plant_share_its_compiled_step() -> None:
    """Two composites of laws on one plant call one rk_step_call and one rk_lanes (compiled and cached once per
    plant and tableau), so a new law compiles only its own loops; each carries the tableau's stages itself."""
    from ehservo.control.pid import PID
    from ehservo.control.smc import SMC
    from ehservo.plant.symmetric import Symmetric
    from ehservo.sim import integrators, kernel

    tab = integrators.INTEGRATORS.get("rk4", "sim.method")
    a = kernel.kernel_for(Symmetric, (SMC,), tab)
    b = kernel.kernel_for(Symmetric, (PID,), tab)
    assert a is not b
    assert a.rk_step_call is b.rk_step_call and a.rk_step is b.rk_step and a.rk_lanes is b.rk_lanes
    assert a.rk_step_call.__module__.startswith(kernel.STEP_PREFIX)
    assert a.rk_lanes.__module__ == a.rk_step_call.__module__
    # the stages are written into each function, not inlined from rk_step (numba's inliner copies the
    # callee's IR block by block with the whole scope: ~4 s of each cold compile)
    text = kernel.step_source(Symmetric, tab)
    assert text.count("k3 = _f(") == 3 and "rk_step(" not in text.split("def rk_step(", 1)[1]
