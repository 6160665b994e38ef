"""Engine timing, zero-order hold, input checks and divergence detection."""

from __future__ import annotations

import numpy as np
import pytest

from ehservo import engine
from ehservo.controllers.composite import ControllerSpec
from ehservo.engine import SimConfig, check_step, simulate, ticks_per_sample
from ehservo.errors import ConfigError
from ehservo.params import PlantParams

STEP = {"type": "open-loop", "Ts": 1e-3, "signal": "step", "bias": 0.0, "amp": 1.0, "t0": 0.0}


def test_ts_must_be_multiple_of_h() -> None:
    assert ticks_per_sample(1e-3, 1e-5) == 100
    assert ticks_per_sample(1e-3, 1e-4) == 10
    with pytest.raises(ConfigError, match=r"controller\.Ts: must be an integer multiple of sim\.h"):
        ticks_per_sample(1e-3, 3e-5)


@pytest.mark.parametrize("method,h", [("rk4", 1e-3), ("euler", 2e-4), ("heun", 5e-4)])
def test_step_too_large_is_rejected_with_the_mode(plant: PlantParams, method: str, h: float) -> None:
    with pytest.raises(ConfigError, match=r"sim\.h: step .* too large .* mode .* use sim\.h <="):
        check_step(plant.vector(), h, method)


def test_default_steps_are_stable(plant: PlantParams) -> None:
    for h in (1e-5, 5e-5, 1e-4):
        check_step(plant.vector(), h, "rk4")


def test_static_friction_model_tightens_the_step_limit(plant: PlantParams) -> None:
    p = plant.with_overrides({"friction_model": "static"})
    with pytest.raises(ConfigError, match="static friction"):
        check_step(p.vector(), 1e-4, "rk4")


def test_zero_order_hold_and_integer_ticks(plant: PlantParams) -> None:
    ctrl = ControllerSpec.from_config({**STEP, "signal": "sine", "amp": 1.0, "freq": 37.0})
    sim = SimConfig(t_end=0.05, h=1e-5, log_every=1)
    r = simulate(plant, ctrl, sim=sim)
    t = r.t
    # times are exact multiples of h (computed from ticks, no accumulation drift)
    np.testing.assert_array_equal(t, np.arange(t.size) * 1e-5)
    # u changes only at sample instants k·Ts and equals u(t_k) over [t_k, t_k+1)
    u = r["u"]
    changes = np.nonzero(np.diff(u))[0] + 1
    assert np.all(changes % 100 == 0)
    k = np.arange(t.size) // 100
    np.testing.assert_allclose(u, np.sin(2 * np.pi * 37.0 * k * 1e-3), atol=1e-15)


def test_default_logging_is_one_row_per_sample(plant: PlantParams) -> None:
    r = simulate(plant, ControllerSpec.from_config(STEP), sim=SimConfig(t_end=0.02, h=1e-5))
    np.testing.assert_allclose(r.t, np.arange(21) * 1e-3, atol=1e-15)
    for name in ("t", "x_ref", "x", "v", "a", "p_L", "x_v", "z", "u", "F_f", "F_ext"):
        assert name in r.signals and r.signals[name].shape == r.t.shape
    assert r.meta["ehservo_version"]
    assert r.meta["config"]["plant"]["m"] == 24.0


def test_divergence_stops_and_reports_time_and_state(plant: PlantParams, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # a position bound of 1 mm stands in for a blow-up: the open-loop step drives past it
    original = engine.state_limits

    def tiny_limits(p):  # type: ignore[no-untyped-def]
        lim = original(p).copy()
        lim[0] = 1e-3
        return lim

    monkeypatch.setattr(engine, "state_limits", tiny_limits)
    r = simulate(plant, ControllerSpec.from_config(STEP), sim=SimConfig(t_end=0.5, h=1e-5))
    assert not r.ok and r.status.value == "diverged"
    assert "diverged at t = " in r.message and "state x " in r.message and "p_L=" in r.message
    t_fail = float(r.message.split("t = ")[1].split(" s")[0])
    # x reaches 1 mm after about 1 mm / 0.22 m/s·V = 4.5 ms (plus valve lag)
    assert 3e-3 < t_fail < 1e-2
    assert r.t[-1] <= t_fail


def test_nan_state_is_detected(plant: PlantParams) -> None:
    pv = plant.vector()
    limits = engine.state_limits(pv)
    y = np.zeros(6)
    assert engine._bad_state(y, limits) == -1
    y[2] = np.nan
    assert engine._bad_state(y, limits) == 2
    y[2] = 0.0
    y[0] = 0.5
    assert engine._bad_state(y, limits) == 0


def test_t_end_multiple_of_ts(plant: PlantParams) -> None:
    with pytest.raises(ConfigError, match=r"sim\.t_end"):
        simulate(plant, ControllerSpec.from_config(STEP), sim=SimConfig(t_end=0.0105, h=1e-5))
