"""The sensor stage: encoder quantisation, seeded noise, the filtered differentiator and its bandwidth check."""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.control import ControllerSpec
from ehservo.control.sensor import SensorConfig, differentiator_update, quantise
from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario


def test_quantisation_and_noise() -> None:
    assert quantise(1.23e-6, 1e-6) == pytest.approx(1e-6)
    assert quantise(-1.6e-6, 1e-6) == pytest.approx(-2e-6)
    assert quantise(0.123456, 0.0) == 0.123456
    m = SensorConfig(noise_std=1e-6, seed=7)
    np.testing.assert_array_equal(m.noise_table(100), SensorConfig(noise_std=1e-6, seed=7).noise_table(100))
    assert not np.array_equal(m.noise_table(100), SensorConfig(noise_std=1e-6, seed=8).noise_table(100))
    assert np.std(m.noise_table(20000)) == pytest.approx(1e-6, rel=0.03)


def test_encoder_quantisation_limits_smc_fuzzy_accuracy() -> None:
    q = 5e-6
    r = load_scenario("paper-nominal", [f"controller.sensor.quantisation={q}"]).run()
    assert r.ok
    xm = r["x_meas"]
    np.testing.assert_allclose(xm / q, np.round(xm / q), atol=1e-6)
    tail = np.abs(r["x"] - r["x_ref"])[-200:]
    assert tail.max() < 3 * q  # the loop holds position within a few counts


def test_differentiator_estimates_velocity_and_acceleration() -> None:
    m = SensorConfig(acceleration="differentiator", omega_f=300.0)
    Ts = 1e-3
    dmat = m.differentiator_matrices(Ts)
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
    with pytest.raises(ConfigError, match=r"controller\.sensor\.omega_f: must be <= 500 rad/s at Ts = 0\.001"):
        ControllerSpec.from_config({"type": "smc", "sensor": {"acceleration": "differentiator", "omega_f": 2000.0}})
