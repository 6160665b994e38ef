"""The PID law: clamping anti-windup, filtered derivative, tracking of the paper's reference."""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.control.pid import pid_update
from ehservo.scenario import load_scenario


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
    r = load_scenario("paper-nominal", ["controller.type=pid"]).run()
    e = np.abs(r["x"] - r["x_ref"])
    assert r.ok and e.max() < 2e-4 and e[-100:].max() < 5e-6
