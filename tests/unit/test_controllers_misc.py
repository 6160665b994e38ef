"""Fuzzy PI increment and clamp, PID anti-windup and filter, measurement options, conformance."""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.controllers import (
    CONTROLLER_TYPES,
    CompiledController,
    ConformanceError,
    ControllerSpec,
    assert_conforms,
    check_builtin,
)
from ehservo.controllers.fuzzy_pi import fuzzy_pi_update
from ehservo.controllers.measurement import MeasurementConfig, quantise
from ehservo.controllers.pid import pid_update
from ehservo.engine import SimConfig, simulate
from ehservo.errors import ConfigError
from ehservo.fuzzy import paper_fuzzy_pi
from ehservo.params import PlantParams
from ehservo.inputs.reference import paper_reference


def test_fuzzy_pi_increment_and_clamp() -> None:
    sysf = paper_fuzzy_pi()
    fz = sysf.compile()
    e1, e2 = -2e-4, 1e-3
    E, CE = 1667 * e1, 50 * e2
    du = sysf(E, CE)
    assert fuzzy_pi_update(0.1, e1, e2, 1667.0, 50.0, 0.008, 10.0, fz) == pytest.approx(0.1 + 0.008 * du, rel=1e-14)
    # inputs saturate at ±1 after scaling
    assert fuzzy_pi_update(0.0, -1.0, -1.0, 1667.0, 50.0, 0.008, 10.0, fz) == pytest.approx(0.008 * sysf(-1, -1))
    # anti-windup clamp
    assert fuzzy_pi_update(9.999, -1.0, -1.0, 1667.0, 50.0, 0.008, 10.0, fz) == 10.0
    assert abs(fuzzy_pi_update(0.0, 0.0, 0.0, 1667.0, 50.0, 0.008, 10.0, fz)) < 1e-17  # du(0, 0) = 0 up to rounding


def test_fuzzy_runs_every_n_samples() -> None:
    plant = PlantParams.default()
    spec = ControllerSpec.from_config({"type": "fuzzy-pi", "fuzzy_every": 4})
    r = simulate(plant, spec, paper_reference(), sim=SimConfig(t_end=0.1, h=1e-4))
    changes = np.nonzero(np.diff(r["u_fb"]))[0] + 1
    assert changes.size > 5 and np.all(changes % 4 == 0)


def test_pid_integral_antiwindup_and_derivative_filter() -> None:
    Ts = 1e-3
    I = 0.0
    for _ in range(10):
        _, I, _, _ = pid_update(1e-3, 0.0, I, 0.0, 1e-3, 0.0, 5000.0, 0.0, 1e-3, 0.0, Ts, 10.0)
    assert I == pytest.approx(10 * 5000 * Ts * 1e-3)
    # saturated in the direction of the error: the integral is held
    u, I2, _, _ = pid_update(1.0, 0.0, I, 0.0, 1.0, 500.0, 5000.0, 0.0, 1e-3, 0.0, Ts, 10.0)
    assert I2 == I and u > 10.0
    # error of the other sign unwinds
    _, I3, _, _ = pid_update(-1e-3, 0.0, I, 0.0, 1.0, 500.0, 5000.0, 0.0, 1e-3, 0.0, Ts, 10.0)
    assert I3 < I
    # derivative filter: a unit error step decays geometrically with Tf/(Tf+Ts)
    D = 0.0
    _, _, D, _ = pid_update(1.0, 0.0, 0.0, D, 0.0, 0.0, 0.0, 2.0, 4e-3, 0.0, Ts, 10.0)
    assert D == pytest.approx(2.0 / (4e-3 + Ts))
    _, _, D2, _ = pid_update(1.0, 0.0, 0.0, D, 1.0, 0.0, 0.0, 2.0, 4e-3, 0.0, Ts, 10.0)
    assert D2 == pytest.approx(D * 4e-3 / 5e-3)


def test_pid_tracks_the_paper_reference() -> None:
    from ehservo.scenarios import load_scenario

    r = load_scenario("paper-nominal", ["controller.type=pid"]).run()
    e = np.abs(r["x"] - r["x_ref"])
    assert r.ok and e.max() < 2e-4 and e[-100:].max() < 5e-6


def test_quantisation_and_noise() -> None:
    assert quantise(1.23e-6, 1e-6) == pytest.approx(1e-6)
    assert quantise(-1.6e-6, 1e-6) == pytest.approx(-2e-6)
    assert quantise(0.123456, 0.0) == 0.123456
    m = MeasurementConfig(noise_std=1e-6, seed=7)
    np.testing.assert_array_equal(m.noise_table(100), MeasurementConfig(noise_std=1e-6, seed=7).noise_table(100))
    assert not np.array_equal(m.noise_table(100), MeasurementConfig(noise_std=1e-6, seed=8).noise_table(100))
    assert np.std(m.noise_table(20000)) == pytest.approx(1e-6, rel=0.03)


def test_encoder_quantisation_limits_smc_fuzzy_accuracy() -> None:
    from ehservo.scenarios import load_scenario

    q = 5e-6
    r = load_scenario("paper-nominal", [f"controller.quantisation={q}"]).run()
    assert r.ok
    xm = r["x_meas"]
    np.testing.assert_allclose(xm / q, np.round(xm / q), atol=1e-6)
    tail = np.abs(r["x"] - r["x_ref"])[-200:]
    assert tail.max() < 3 * q  # the loop holds position within a few counts


def test_differentiator_estimates_velocity_and_acceleration() -> None:
    m = MeasurementConfig(acceleration="differentiator", omega_f=300.0)
    Ts = 1e-3
    dmat = m.differentiator_matrices(Ts)
    from ehservo.controllers.measurement import differentiator_update

    w = 2 * np.pi * 2.0
    xf = np.zeros(3)
    t = np.arange(2000) * Ts
    est = []
    for tk in t:
        differentiator_update(xf, 0.01 * np.sin(w * tk), dmat)
        est.append(xf.copy())
    est = np.array(est)
    tail = slice(1000, None)
    # fit amplitude and phase of each estimate against the exact derivative (least squares)
    tt = t[tail]
    for j, (amp, phase0) in enumerate([(0.01 * w, np.pi / 2), (0.01 * w**2, np.pi)]):
        basis = np.column_stack([np.sin(w * tt + phase0), np.cos(w * tt + phase0)])
        c, *_ = np.linalg.lstsq(basis, est[tail, j + 1], rcond=None)
        gain, lag = np.hypot(*c) / amp, -np.arctan2(c[1], c[0]) / w
        assert gain == pytest.approx(1.0, abs=0.01)
        if j == 0:  # velocity: group delay 3/ω of the triple pole, less the half sample it is read ahead
            assert lag == pytest.approx(3 / 300.0 - Ts / 2, abs=2e-4)
        else:  # acceleration: the ZOH-exact discretisation shifts its phase; bounded, not a delay
            assert abs(lag * w) < 0.2


def test_differentiator_bandwidth_is_checked_against_the_sample_time() -> None:
    with pytest.raises(ConfigError, match=r"controller\.omega_f: must be <= 500 rad/s at Ts = 0\.001"):
        ControllerSpec.from_config({"type": "smc", "acceleration": "differentiator", "omega_f": 2000.0})


@pytest.mark.parametrize("ctype", CONTROLLER_TYPES)
def test_every_builtin_controller_conforms(ctype: str) -> None:
    report = check_builtin(ControllerSpec.from_config({"type": ctype}))
    assert report.passed, report.failures()
    assert set(report.checks) >= {"sample time", "finite", "deterministic", "reset", "zero-order hold"}


def test_conformance_catches_hidden_state() -> None:
    class Leaky:
        Ts = 1e-3

        def __init__(self) -> None:
            self.calls = 0

        def reset(self) -> None:  # forgets to clear self.calls
            pass

        def step(self, k: int, y: np.ndarray, a: float, ref: np.ndarray) -> float:
            self.calls += 1
            return float(self.calls)

        def signals(self) -> dict[str, float]:
            return {}

    with pytest.raises(ConformanceError, match=r"deterministic.*reset"):
        assert_conforms(Leaky())


def test_compiled_controller_matches_engine() -> None:
    from ehservo.engine import simulate_reference

    plant = PlantParams.default()
    spec = ControllerSpec.from_config({"type": "smc+fuzzy"})
    sim = SimConfig(t_end=0.3, h=1e-4)
    a = simulate(plant, spec, paper_reference(), sim=sim)
    b = simulate_reference(plant, spec, paper_reference(), sim=sim, solver="fixed")
    np.testing.assert_array_equal(a["u"], b["u"])
    np.testing.assert_array_equal(a["x"], b["x"])
    c = simulate_reference(plant, CompiledController(spec, plant), paper_reference(), sim=sim, solver="fixed")
    np.testing.assert_array_equal(a["u"], c["u"])


@pytest.mark.parametrize(
    "table,match",
    [
        ({"type": "smx"}, r"controller\.type: unknown controller 'smx'.*did you mean 'smc'"),
        ({"type": "smc", "lamda": 90}, r"controller\.lamda: unknown key; did you mean 'controller\.lambda'"),
        ({"type": "smc", "K": -1.0}, r"controller\.K: must be a finite number in \[0, inf\)"),
        ({"type": "smc", "phi": 0.0}, r"controller\.phi: must be a finite number in \(0, inf\)"),
        ({"type": "smc", "switching": "sign"}, r"controller\.switching: must be one of 'tanh', 'sat', 'sgn'"),
        ({"type": "smc+fuzzy", "fuzzy_every": 0}, r"controller\.fuzzy_every"),
        ({"type": "pid", "Kp": "high"}, r"controller\.Kp"),
        ({"type": "open-loop", "signal": "csv"}, r"controller\.file"),
    ],
)
def test_bad_controller_config(table: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ConfigError, match=match):
        ControllerSpec.from_config(table)
