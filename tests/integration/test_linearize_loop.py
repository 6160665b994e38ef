"""The sampled closed loop linearised at rest (``linearize_loop``), checked against the nonlinear loop.

Oracles: the nonlinear sampled loop itself (the kernel's compiled plant step and
controller, driven sample by sample): a small reference step agrees with the linear
model's step response, with a difference that shrinks in proportion to the step (the
linear model is the tangent), and the gain margin is where a gain at the valve input
makes the nonlinear loop grow. The frequency response and phase margin also agree with
python-control's on the same matrices; the ZOH plant with scipy's matrix exponential.

Measured on paper-nominal at rest at x = 0 (1 ms sampling): PID GM 1.399 (2.92 dB), PM
85.6 deg at 15.3 Hz, delay margin 15.5 ms, peak |S| 3.70; SMC + fuzzy PI (inside its
boundary layer) GM 1.067 (0.56 dB), PM 3.7 deg at 183 Hz, peak |S| 22.2. Step check at
1 µm: 0.13 % (PID), 0.07 % (SMC+FB); at 0.1 µm ten times less.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from ehservo import cli
from ehservo.analysis import linearize_loop as ll
from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario

CASES = {"pid": ["controller.type=pid"], "smc+fb": []}
#: issue 23: the small-signal response within 1 % of the linear prediction
STEP_TOL = 0.01


@pytest.fixture(scope="module", params=list(CASES))
def case(request: pytest.FixtureRequest) -> tuple[str, object, ll.LoopModel]:
    sc = load_scenario("paper-nominal", CASES[request.param])
    return request.param, sc, ll.linearize_loop(sc)


def test_small_steps_follow_the_linear_model(case) -> None:  # type: ignore[no-untyped-def]
    name, sc, model = case
    big = ll.verify_step(sc, model, 1e-6, 0.1)
    small = ll.verify_step(sc, model, 1e-7, 0.1)
    assert big["relative_error"] < STEP_TOL, (name, big["relative_error"])
    # the difference is second order: 10x smaller step, ~10x smaller relative difference
    assert small["relative_error"] < 0.2 * big["relative_error"], (name, small["relative_error"])
    assert abs(big["linear"][-1]) > 0.8e-6  # it did move (the check is not 0 = 0)


def test_the_gain_margin_is_where_the_nonlinear_loop_goes_unstable(case) -> None:  # type: ignore[no-untyped-def]
    name, sc, model = case
    mg = model.margins()
    assert mg["stable"] and 1.0 < mg["gain_margin"] < 10.0
    growth = ll.gain_sweep_growth(sc, model, np.array([0.97, 1.03]) * mg["gain_margin"], 0.4)
    assert growth[0] < 0.0 < growth[1], (name, mg["gain_margin"], growth)


def test_margins_of_the_paper_loops(case) -> None:  # type: ignore[no-untyped-def]
    name, _, model = case
    mg = model.margins()
    want = {"pid": (1.399, 85.6, 3.70), "smc+fb": (1.067, 3.68, 22.2)}[name]
    assert mg["gain_margin"] == pytest.approx(want[0], rel=2e-3)
    assert mg["phase_margin_deg"] == pytest.approx(want[1], rel=5e-3)
    assert mg["peak_S"] == pytest.approx(want[2], rel=5e-3)
    # delay margin: the lag that turns a crossover onto -1
    pms = mg["delay_margin_s"] * 2 * math.pi * min(mg["crossovers_hz"])
    assert mg["delay_margin_s"] > 0 and pms > 0


def test_frequency_response_and_phase_margin_agree_with_python_control(case) -> None:  # type: ignore[no-untyped-def]
    control = pytest.importorskip("control")
    _, _, model = case
    A, B, C, D = model.loop()
    sys = control.ss(A, B, C, D, dt=model.Ts)
    f = np.array([0.5, 5.0, 50.0, 400.0])
    np.testing.assert_allclose(model.loop_response(f), sys(np.exp(2j * np.pi * f * model.Ts)), rtol=1e-10)
    if model.margins()["crossovers_hz"] and len(model.margins()["crossovers_hz"]) == 1:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # python-control's note that it falls back to its 'frd' method
            _, pm, *_ = control.stability_margins(sys)
        assert model.margins()["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)


def test_python_control_step_response_is_the_model(case) -> None:  # type: ignore[no-untyped-def]
    control = pytest.importorskip("control")
    _, _, model = case
    sys = model.state_space("closed")
    n = 60
    _, y = control.step_response(sys, T=np.arange(n) * model.Ts)
    np.testing.assert_allclose(np.ravel(y)[:n] * 1e-6, model.step_response(n, 1e-6), rtol=1e-9, atol=1e-18)


def test_zoh_plant_is_the_matrix_exponential(case) -> None:  # type: ignore[no-untyped-def]
    from scipy.linalg import expm

    _, _, model = case
    J = model.plant
    n = J.A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = J.A * model.Ts
    M[:n, n] = J.B[:, 0] * model.Ts
    E = expm(M)
    np.testing.assert_allclose(model.Phi, E[:n, :n], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.Gamma[:, 0], E[:n, n], rtol=1e-9, atol=1e-15)


def test_sensitivities_add_up(case) -> None:  # type: ignore[no-untyped-def]
    _, _, model = case
    s = model.sensitivities()
    np.testing.assert_allclose(s["S"] + s["T"], 1.0, atol=1e-12)


def test_cli_closed_loop(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "loop"
    status = cli.main(["linearize", "paper-nominal", "--closed-loop", "--set", "controller.type=pid",
                       "--out", str(out)])
    text = capsys.readouterr().out
    assert status == 0, text
    assert "gain margin 1.399" in text and "phase margin 85.6" in text
    data = json.loads((out / "loop.json").read_text())
    assert data["margins"]["stable"] and data["step_check"]["relative_error"] < STEP_TOL
    assert {p.name for p in out.iterdir()} == {"loop.json", "loop-bode.png", "nyquist.png", "step-check.png"}


@pytest.mark.parametrize(("args", "match"), [
    (["--step", "0.1"], "--step: must be a non-zero step of at most 1e-3 m"),
    (["--at", "v=0.01"], "--at: the closed loop is linearised at rest"),
])
def test_cli_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                   match: str) -> None:
    status = cli.main(["linearize", "paper-nominal", "--closed-loop", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and match in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_a_point_that_is_no_rest_is_refused() -> None:
    """At x = 25 mm the centring spring loads the piston and the PID creeps on (LuGre presliding): refused."""
    sc = load_scenario("paper-nominal", ["controller.type=pid"])
    with pytest.raises(ConfigError, match=r"does not come to rest at x = 0\.025 m"):
        ll.linearize_loop(sc, 0.025)
