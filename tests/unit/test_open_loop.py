"""Open-loop voltages: step, sine, linear chirp, CSV replay with zero-order hold."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ehservo.control.open_loop import OpenLoopConfig
from ehservo.errors import ConfigError
from ehservo.scenario import scenario
from ehservo.sim.engine import simulate


def test_chirp_formula_and_instantaneous_frequency() -> None:
    c = OpenLoopConfig(signal="chirp", bias=0.1, amp=0.6, f0=0.5, f1=40.0, T=1.0)
    t = np.linspace(0, 1.5, 150001)
    u = c.voltage(t)
    np.testing.assert_allclose(u[t <= 1.0], 0.1 + 0.6 * np.sin(2 * np.pi * (0.5 * t + 39.5 * t**2 / 2))[t <= 1.0])
    # instantaneous frequency f0 + (f1 − f0)·t/T, from the zero-crossing spacing near t = 0.5 s and beyond T
    def freq_near(tc: float) -> float:
        w = (t > tc - 0.05) & (t < tc + 0.05)
        s = np.sign(u[w] - 0.1)
        n = np.count_nonzero(np.diff(s))
        return n / 2 / 0.1
    assert freq_near(0.5) == pytest.approx(0.5 + 39.5 * 0.5, rel=0.05)
    assert freq_near(1.3) == pytest.approx(40.0, rel=0.05)
    assert abs(np.diff(u)).max() < 0.6 * 2 * np.pi * 40 * 1e-5 * 1.01  # phase continuous at T


def test_step_and_sine() -> None:
    s = OpenLoopConfig(signal="step", bias=0.5, amp=1.5, t0=0.7)
    t = np.arange(1001) * 1e-3
    u = s.voltage(t)
    assert u[699] == 0.5 and u[700] == 2.0  # the sample at 0.7 s already sees the step
    sn = OpenLoopConfig(signal="sine", bias=0.0, amp=2.0, freq=5.0)
    np.testing.assert_allclose(sn.voltage(t), 2 * np.sin(2 * np.pi * 5 * t))


def test_csv_replay_with_zero_order_hold(tmp_path: Path) -> None:
    f = tmp_path / "u.csv"
    f.write_text("t,u\n0.0,0.0\n0.0105,1.0\n0.02,-1.0\n")
    sc = scenario(controller={"type": "open-loop", "Ts": 1e-3, "open-loop": {"signal": "csv", "file": str(f)}},
                  sim={"t_end": 0.03, "h": 1e-4})
    r = simulate(sc)
    u = r["u"]
    # held: the sample at 10 ms still sees 0, the one at 11 ms the new value
    assert u[10] == 0.0 and u[11] == 1.0 and u[19] == 1.0 and u[20] == -1.0 and u[30] == -1.0


@pytest.mark.parametrize(
    "content,match",
    [
        ("a,b\n0,1\n", r"controller\.open-loop\.file: .* has no column 't'"),
        ("t,u\n0,1\n0,2\n",
         r"controller\.open-loop\.file: .* line 3: column 't' must be strictly increasing \(0 then 0\)"),
        ("t,u\n0,nan\n", r"controller\.open-loop\.file: .* column 'u' must be finite"),
    ],
)
def test_bad_csv(tmp_path: Path, content: str, match: str) -> None:
    f = tmp_path / "u.csv"
    f.write_text(content)
    c = OpenLoopConfig(signal="csv", file=str(f))
    with pytest.raises(ConfigError, match=match):
        c.voltage(np.arange(3) * 1e-3)
    with pytest.raises(ConfigError, match=r"controller\.open-loop\.file: file not found"):
        OpenLoopConfig(signal="csv", file=str(tmp_path / "none.csv")).voltage(np.zeros(1))
