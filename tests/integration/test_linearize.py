"""Linearisation (``ehservo.analysis.linearize``, ``ehservo linearize``) against analytic and simulated results."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ehservo.analysis.linearize import DEFAULT_VELOCITY, jacobians, linearize
from ehservo.cli import codes, main
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.scenario import scenario
from ehservo.sim.engine import simulate

control = pytest.importorskip("control")


@pytest.fixture(scope="module")
def nominal():  # type: ignore[no-untyped-def]
    return jacobians(scenario())


def _pair(J, lo: float, hi: float) -> dict:  # type: ignore[no-untyped-def]
    """The pole of positive imaginary part with natural frequency in [lo, hi] rad/s."""
    rows = [r for r in J.poles() if r["imag"] > 0 and lo <= r["omega_n"] <= hi]
    assert len(rows) == 1, J.poles()
    return rows[0]


def test_named_state_space() -> None:
    sys = linearize(scenario())
    assert isinstance(sys, control.StateSpace)
    assert sys.state_labels == list(Symmetric.state_names())
    assert sys.input_labels == ["u", "F_ext"]
    assert sys.output_labels == [s.name for s in Symmetric.outputs]


def test_hydraulic_pole_pair_matches_analytic_omega_h(nominal) -> None:  # type: ignore[no-untyped-def]
    p = SymmetricParams.default()
    omega_h = math.sqrt(4 * p["beta_e"] * p["A"] ** 2 / (p["V_t"] * p["m"]))
    pair = _pair(nominal, 300, 1000)
    assert pair["dominant_state"] in ("p_L", "v")
    assert pair["omega_n"] == pytest.approx(omega_h, rel=0.02)
    # the spring adds k/m to omega_h^2: with it the agreement is much closer
    assert pair["omega_n"] == pytest.approx(math.sqrt(omega_h**2 + p["k"] / p["m"]), rel=2e-3)


def test_valve_poles_exact(nominal) -> None:  # type: ignore[no-untyped-def]
    p = SymmetricParams.default()
    pair = _pair(nominal, 1000, 1e5)
    assert pair["dominant_state"] in ("x_v", "v_v")
    assert pair["omega_n"] == pytest.approx(p["omega_v"], rel=1e-9)
    assert pair["damping"] == pytest.approx(p["xi_v"], rel=1e-9)


def test_design_model_poles(nominal) -> None:  # type: ignore[no-untyped-def]
    """Model (5) neglects the valve, friction and the orifice's pressure slope: the hydraulic pair agrees in
    frequency, its damping only roughly (friction and the flow-pressure coefficient add some)."""
    d = Symmetric.design_model(SymmetricParams.default())
    dp = d.poles()
    dpair = dp[np.argmax(dp.imag)]
    pair = _pair(nominal, 300, 1000)
    assert pair["omega_n"] == pytest.approx(abs(dpair), rel=5e-3)
    assert pair["damping"] == pytest.approx(-dpair.real / abs(dpair), rel=0.25)
    # the slow real pole (position, through the spring) of both is a fraction of 1/s
    real = [r for r in nominal.poles() if r["dominant_state"] == "x"]
    assert len(real) == 1 and real[0]["imag"] == 0
    assert real[0]["real"] == pytest.approx(float(dp[np.argmin(np.abs(dp))].real), rel=0.25)


def test_step_choice_does_not_matter_at_steady_sliding(nominal) -> None:  # type: ignore[no-untyped-def]
    assert nominal.sensitivity < 1e-5
    assert nominal.asymmetry < 1e-2
    assert nominal.warnings() == []
    sc = scenario()
    for rel in (1e-7, 1e-5):
        other = jacobians(sc, rel_step=rel)
        assert _pair(other, 300, 1000)["omega_n"] == pytest.approx(_pair(nominal, 300, 1000)["omega_n"], rel=1e-7)


def test_steady_sliding_point(nominal) -> None:  # type: ignore[no-untyped-def]
    pt = nominal.point
    names = nominal.states
    assert pt.y[names.index("v")] == DEFAULT_VELOCITY
    dy = pt.dy / Symmetric.state_scales()
    assert np.max(np.abs(np.delete(dy, names.index("x")))) < 1e-8  # every derivative but dx/dt vanishes
    assert 0 < pt.u < 1.0  # a small opening


@pytest.mark.parametrize("kink", ["x_v", "v"])
def test_non_smooth_points_are_reported(nominal, kink: str) -> None:  # type: ignore[no-untyped-def]
    at = nominal.point.as_dict(nominal.states)
    at[kink] = 0.0
    J = jacobians(scenario(), at=at)
    assert J.warnings() and "non-smooth" in J.warnings()[0]


def test_explicit_point_equals_sliding(nominal) -> None:  # type: ignore[no-untyped-def]
    J = jacobians(scenario(), at=nominal.point.as_dict(nominal.states))
    np.testing.assert_allclose(J.A, nominal.A, rtol=1e-12, atol=0)
    with pytest.raises(Exception, match="at"):
        jacobians(scenario(), at={"x": 0.0, "p_L": 1e6})
    with pytest.raises(Exception, match="bogus"):
        jacobians(scenario(), at={"bogus": 1.0})


# ------------------------------------------------------------------------------------
# against a small-amplitude chirp simulation
# ------------------------------------------------------------------------------------
V0, X0 = 0.01, -0.05  # m/s, m: steady sliding (no load spring, so it is an equilibrium but for x)
T0, T1, TE, TS = 0.4, 2.4, 3.0, 1e-4  # s: settle, chirp, decay; fast sampling for a small ZOH lag
AMP, F0, F1 = 0.002, 1.0, 150.0  # V, Hz


def _open_loop(**ol: object) -> dict[str, dict[str, object]]:
    return dict(plant={"k": 0.0}, controller={"type": "open-loop", "Ts": TS, "open-loop": ol},
                sim={"t_end": TE, "h": 1e-5, "x0": X0})


@pytest.fixture(scope="module")
def chirp(tmp_path_factory):  # type: ignore[no-untyped-def]
    u0 = jacobians(scenario(**_open_loop(signal="step", bias=0.0, amp=0.0)), at={"v": V0, "x": X0}).point.u
    t = np.arange(round(TE / TS) + 1) * TS
    tc = np.clip(t - T0, 0.0, T1 - T0)
    phase = F0 * tc + (F1 - F0) * tc**2 / (2 * (T1 - T0))
    u = u0 + AMP * np.sin(2 * np.pi * phase) * ((t >= T0) & (t < T1))
    path = Path(tmp_path_factory.mktemp("chirp")) / "u.csv"
    np.savetxt(path, np.c_[t, u], delimiter=",", header="t,u", comments="")
    sc = scenario(**_open_loop(signal="csv", file=str(path)))
    return sc, simulate(sc), u0


def test_chirp_frequency_response(chirp) -> None:  # type: ignore[no-untyped-def]
    """FFT ratio of the whole record (quiescent at both ends, so exact for a linear system) against the
    linearisation at the chirp's start, ZOH-sampled as the simulation applies u (held per sample)."""
    sc, r, u0 = chirp
    J = jacobians(sc, at=T0)  # the operating point of the run = the steady sliding the bias was chosen for
    assert J.point.u == pytest.approx(u0, rel=1e-12)
    assert J.point.y[J.states.index("v")] == pytest.approx(V0, rel=1e-6)
    sys = J.state_space()
    k0 = round(T0 / TS)
    du, dv = r["u"][k0:] - r["u"][k0], r["v"][k0:] - r["v"][k0]
    assert np.max(r["v"][k0:]) < 2 * V0 and np.min(r["v"][k0:]) > 0  # small amplitude: never through v = 0
    U, V = np.fft.rfft(du), np.fft.rfft(dv)
    f = np.fft.rfftfreq(du.size, TS)
    band = (f >= 2.0) & (f <= 100.0)
    assert np.min(np.abs(U[band])) > 1e-3 * np.max(np.abs(U[band]))  # excited everywhere in the band
    H = V[band] / U[band]
    w = 2 * np.pi * f[band]
    iu, iv = sys.input_labels.index("u"), sys.output_labels.index("v")
    Gd = control.sample_system(sys, TS, "zoh")
    G = np.array([control.evalfr(Gd, np.exp(1j * wi * TS))[iv, iu] for wi in w])
    err_db = np.abs(20 * np.log10(np.abs(H / G)))
    err_deg = np.abs(np.degrees(np.angle(H / G)))
    assert np.max(err_db) <= 1.0 and np.max(err_deg) <= 5.0  # the brief's bound; measured 0.007 dB, 0.03 deg
    assert np.max(err_db) <= 0.05 and np.max(err_deg) <= 0.2
    # the continuous-time model too (the ZOH adds a half-sample lag, 1.8 deg at 100 Hz)
    Gc = np.array([control.evalfr(sys, 1j * wi)[iv, iu] for wi in w])
    assert np.max(np.abs(20 * np.log10(np.abs(H / Gc)))) <= 1.0
    assert np.max(np.abs(np.degrees(np.angle(H / Gc)))) <= 5.0


# ------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------
def test_cli_writes_matrices_poles_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "lin"
    assert main(["linearize", "paper-nominal", "--set", "plant.m=48", "--out", str(out)]) == codes.OK
    data = json.loads((out / "linear.json").read_text())
    assert [s["name"] for s in data["states"]] == list(Symmetric.state_names())
    assert np.array(data["A"]).shape == (6, 6) and np.array(data["D"]).shape == (5, 2)
    assert data["finite_differences"]["warnings"] == []
    poles = json.loads((out / "poles.json").read_text())
    wn = [p["omega_n"] for p in poles["poles"] if p["dominant_state"] == "p_L"]
    assert wn and wn[0] == pytest.approx(poles["analytic"]["omega_h"], rel=0.02)  # m = 48 kg: omega_h / sqrt 2
    for png in ("bode.png", "pole-zero.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "omega_h" in capsys.readouterr().out


def test_cli_at_time_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["linearize", "paper-nominal", "--at-time", "0.1", "--out", str(tmp_path / "a")]) == codes.OK
    data = json.loads((tmp_path / "a" / "linear.json").read_text())
    assert "t = 0.1 s" in data["operating_point"]["how"]
    assert main(["linearize", "paper-nominal", "--at", "x=0,p_L=1", "--out", str(tmp_path / "b")]) == codes.USAGE
    assert main(["linearize", "paper-nominal", "--at-time", "99", "--out", str(tmp_path / "c")]) == codes.USAGE
    assert not (tmp_path / "b").exists() or not any((tmp_path / "b").iterdir())
    assert "error" in capsys.readouterr().err


def test_cli_strict_on_a_kink(tmp_path: Path) -> None:
    at = "x=0,v=0,p_L=0,z=1e-4,x_v=0,v_v=0,u=0"  # at rest with deflected bristles: |v| in LuGre
    assert main(["linearize", "paper-nominal", "--at", at, "--strict", "--out", str(tmp_path / "k")]) == codes.WARNINGS
