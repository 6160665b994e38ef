"""Identification of plant parameters from measured data (``ehservo identify``, ``ehservo.analysis.identify``).

Synthetic data from the single-rod model itself with known parameters and sensor noise of a
realistic level (1 µm position, 0.05 bar pressure): every fitted parameter lies within its
stated 95 % interval, the reduced χ² is 1, and (slow) the intervals cover the truth at their
nominal rate over repeated noise draws. Plus: the CSV of ``ehservo run`` is accepted, the
fitted TOML files are usable as ``[plant]`` table and parameter file, non-identifiable
parameters are reported, and bad input is one line with exit status 2.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ehservo.plant.single_rod  # registers "single-rod" (until it is a built-in)
from ehservo import cli
from ehservo.analysis import identify as ident
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario, load_scenario

H = 5e-5  # s: data generated and replayed at the same step (the model itself, exactly)
#: the "rig": the example set with these parameters changed
TRUE = {"beta_e": 1.25e9, "Q_N": 3.6e-4, "f_90": 220.0, "F_c": 170.0, "F_s": 245.0, "sigma_2": 80.0, "C_i": 3e-13}
FAST_FIT = ["Q_N", "f_90", "beta_e", "F_c", "F_s", "sigma_2", "C_i"]


def _sets(values: dict[str, float]) -> list[str]:
    return [f"plant.{k}={v!r}" for k, v in values.items()]


@pytest.fixture(scope="module")
def clean() -> dict[str, ident.Experiment]:
    """Noise-free experiments of the true rig (chirp, steps of both signs, slow ramps)."""
    return {n: ident.experiment_from_result(load_scenario(n, [f"sim.h={H}", *_sets(TRUE)]).run(), n)
            for n in ("ident-chirp", "ident-steps", "ident-ramp")}


@pytest.fixture(scope="module")
def chirp_steps_fit(clean: dict[str, ident.Experiment]) -> ident.FitResult:
    exps = ident.add_noise([clean["ident-chirp"], clean["ident-steps"]], ident.DEFAULT_NOISE, seed=1)
    return ident.identify(ident.Problem("single-rod", exps, FAST_FIT, h=H))


# -- the fit ---------------------------------------------------------------------------------
def test_fit_recovers_the_true_parameters_within_their_intervals(chirp_steps_fit: ident.FitResult) -> None:
    res = chirp_steps_fit
    assert res.success
    for e in res.estimates:
        assert e.identifiable, e
        assert e.contains(TRUE[e.symbol]), (e.symbol, TRUE[e.symbol], e.lo95, e.hi95)
        assert e.lo95 < e.value < e.hi95
    assert 0.95 < res.s2 < 1.05  # residuals at the stated noise level
    assert not res.warnings
    for rms in res.signal_rms.values():
        assert rms["x"] == pytest.approx(1e-6, rel=0.1)
        assert rms["p_A"] == pytest.approx(5e3, rel=0.1)


def test_start_values_were_far_from_the_truth(chirp_steps_fit: ident.FitResult) -> None:
    """The fit started at the example rig, 6-20 % and 3 sigma-thousands away from the truth."""
    for e in chirp_steps_fit.estimates:
        assert not (e.lo95 <= e.start <= e.hi95), e.symbol


def test_the_fitted_set_reproduces_the_data(chirp_steps_fit: ident.FitResult) -> None:
    for t in chirp_steps_fit.traces:
        for s, sigma in t.noise.items():
            assert np.sqrt(np.mean(t.residual(s) ** 2)) < 1.1 * sigma
        assert abs(t.nuisance["dx0"]) < 5e-6  # the first position sample is off by its noise only
    fitted = chirp_steps_fit.fitted
    assert {s: fitted[s] for s in FAST_FIT} == chirp_steps_fit.values()
    assert fitted["alpha"] == ehservo.plant.single_rod.SingleRodParams.default()["alpha"]  # not fitted: unchanged


def test_report_is_complete_and_json(chirp_steps_fit: ident.FitResult) -> None:
    rep = json.loads(json.dumps(chirp_steps_fit.report()))
    assert [p["symbol"] for p in rep["parameters"]] == FAST_FIT
    corr = np.array(rep["correlation"]["matrix"], float)
    assert corr.shape == (7, 7) and np.allclose(np.diag(corr), 1.0) and np.allclose(corr, corr.T)
    assert rep["reduced_chi2"] == pytest.approx(chirp_steps_fit.s2)
    assert rep["settings"]["noise"]["x"] == 1e-6
    assert all(line.startswith("plant.") for line in rep["set"])


@pytest.mark.slow  # ~21 s (a fit over every parameter); CI runs the slow set
def test_not_identifiable_parameters_are_reported(clean: dict[str, ident.Experiment]) -> None:
    """Q_N and dp_N only act through Q_N/√dp_N (perfectly correlated); the end stops are never reached."""
    exps = ident.add_noise([clean["ident-steps"]], ident.DEFAULT_NOISE, seed=2)
    res = ident.identify(ident.Problem("single-rod", exps, ["Q_N", "dp_N", "k_stop"], h=H), max_nfev=30)
    by = {e.symbol: e for e in res.estimates}
    assert not by["k_stop"].identifiable and "no effect" in " ".join(by["k_stop"].notes)
    assert not (by["Q_N"].identifiable and by["dp_N"].identifiable)
    text = "\n".join(res.warnings)
    assert "k_stop" in text and "not identifiable" in text
    assert "near-singular" in text or "correlated" in text


@pytest.mark.slow
def test_intervals_are_honest_over_repeated_noise(clean: dict[str, ident.Experiment]) -> None:
    """10 noise draws, 7 parameters (F_s fitted as F_c + a positive gap): the 95 % intervals cover the truth
    at about their nominal rate (measured 68/70), and the normalised errors are about N(0, 1). ~75 s."""
    inside, z = 0, []
    fit = list(TRUE)
    for seed in range(10):
        exps = ident.add_noise(list(clean.values()), ident.DEFAULT_NOISE, seed=100 + seed)
        res = ident.identify(ident.Problem("single-rod", exps, fit, h=H))
        assert res.success and 0.9 < res.s2 < 1.1
        for e in res.estimates:
            inside += e.contains(TRUE[e.symbol])
            if e.scale == "log":
                z.append(math.log(e.value / TRUE[e.symbol]) / e.std_theta)
    assert inside >= 60  # of 70; binomial(70, 0.95) has mean 66.5 and sd 1.8
    assert 0.6 < float(np.sqrt(np.mean(np.square(z)))) < 1.5


# -- experiments from files ----------------------------------------------------------------------
def test_the_csv_of_ehservo_run_is_accepted(tmp_path: Path) -> None:
    r = load_scenario("ident-steps", [f"sim.h={H}"]).run()
    r.save(tmp_path / "d1")
    e = ident.read_experiment(tmp_path / "d1" / "signals.csv")
    assert e.name == "d1" and e.Ts == pytest.approx(1e-3, rel=1e-12) and e.n == r.t.size
    assert set(e.measured) == {"x", "p_A", "p_B", "p_L"}
    np.testing.assert_array_equal(e.u, r["u"])
    np.testing.assert_array_equal(e.measured["p_B"], r["p_B"])
    mapped = ident.read_experiment(tmp_path / "d1" / "signals.csv", {"x": "x_meas"})
    np.testing.assert_array_equal(mapped.measured["x"], r["x_meas"])


def test_experiment_csv_round_trip(tmp_path: Path, clean: dict[str, ident.Experiment]) -> None:
    e = clean["ident-steps"]
    path = tmp_path / "steps.csv"
    path.write_text(ident.write_experiment_csv(e), encoding="utf-8")
    back = ident.read_experiment(path)
    for s in e.measured:
        np.testing.assert_array_equal(back.measured[s], e.measured[s])
    np.testing.assert_array_equal(back.u, e.u)


@pytest.mark.parametrize(
    "text,match",
    [
        ("", "empty"),
        ("1,2,3\n4,5,6\n", "no header"),
        ("t,u\n0,1\n0.001,1\n0.002,1\n", "no column 'x'"),
        ("t,u,x\n0,1,0\n0.001,1,0\n0.0025,1,0\n", "not uniform"),
        ("t,u,x\n0,1,0\n0.001,1,0\n0.001,1,0\n", "strictly increasing"),
        ("t,u,x\n0,1,0\n0.001,a,0\n0.002,1,0\n", "line 3: column 'u' is not a number"),
        ("t,u,x\n0,1,0\n0.001,1,0\n", "at least 3"),
    ],
)
def test_bad_experiment_files_name_the_problem(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=match):
        ident.read_experiment(path)


def test_symmetric_model_fits_the_load_pressure() -> None:
    """The paper's plant from its chirp (x and p_L): k_v and beta_e back within their intervals."""
    true = {"k_v": 4.5e-5, "beta_e": 1.2e9}
    r = load_scenario("chirp-open-loop", [f"sim.h={H}", "sim.t_end=1.0", *_sets(true)]).run()
    exps = ident.add_noise([ident.experiment_from_result(r, "chirp", signals=("x", "p_L"))], ident.DEFAULT_NOISE, 3)
    res = ident.identify(ident.Problem("symmetric", exps, list(true), h=H))
    assert res.traces[0].measured.keys() == {"x", "p_L"}
    for e in res.estimates:
        assert e.contains(true[e.symbol]), e


def test_fit_parameter_scales_and_bounds() -> None:
    p = ehservo.plant.single_rod.SingleRodParams.default()
    beta = ident.fit_parameter(p, "beta_e")
    assert beta.log and beta.theta(beta.start) == 0.0 and beta.value(math.log(2.0)) == pytest.approx(2e9)
    x_ul = ident.fit_parameter(p.with_overrides({"x_ul": 1e-6}), "x_ul")
    assert not x_ul.log and x_ul.theta_bounds() == pytest.approx(((-1e-3 - 1e-6) / 1e-6, (1e-3 - 1e-6) / 1e-6))
    assert ident.fit_parameter(p, "F_c").hi == p["F_s"]  # F_c stays below the fixed F_s
    assert ident.fit_parameter(p, "F_s", fitted=["F_c", "F_s"]).above == "F_c"
    with pytest.raises(ConfigError, match="starts at 0"):
        ident.fit_parameter(p, "x_ul")
    with pytest.raises(ConfigError, match="no effect"):
        ident.fit_parameter(p, "omega_v")  # derived from f_90 with a data-sheet valve
    with pytest.raises(ConfigError, match="not a number"):
        ident.fit_parameter(p, "relief")
    with pytest.raises(ConfigError, match=r"did you mean 'plant\.beta_e'"):
        ident.fit_parameter(p, "beta")


# -- the command ----------------------------------------------------------------------------------
def _run(*argv: str) -> int:
    return cli.main(list(argv))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``ehservo run ident-steps`` of the true rig (a round trip without a rig)."""
    out = tmp_path_factory.mktemp("data") / "d1"
    assert _run("run", "ident-steps", "--out", str(out), "--set", f"sim.h={H}",
                *[a for s in _sets({"Q_N": TRUE["Q_N"], "beta_e": TRUE["beta_e"]}) for a in ("--set", s)]) == 0
    return out


def test_cli_round_trip(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fit"
    status = _run("identify", str(run_dir / "signals.csv"), "--model", "single-rod", "--fit", "Q_N,beta_e",
                  "--add-noise", "--seed", "4", "--initial-pressure", "model", "--h", str(H), "--out", str(out))
    text = capsys.readouterr().out
    assert status == 0, text
    assert {p.name for p in out.iterdir()} == {"fitted.toml", "params.toml", "report.json", "fit-d1.png",
                                               "fit-d1.csv"}
    assert "Q_N" in text and "95 % interval" in text and "as --set: plant.Q_N=" in text
    report = json.loads((out / "report.json").read_text())
    est = {p["symbol"]: p for p in report["parameters"]}
    for s in ("Q_N", "beta_e"):
        assert est[s]["lo95"] <= TRUE[s] <= est[s]["hi95"]
    # fitted.toml is a [plant] table of a scenario; params.toml a parameter file
    plant = tomllib.loads((out / "fitted.toml").read_text())["plant"]
    assert plant["model"] == "single-rod" and plant["Q_N"] == est["Q_N"]["value"]
    sc = Scenario.from_table({"plant": plant, "controller": {"type": "open-loop", "Ts": 1e-3}})
    assert sc.plant["beta_e"] == est["beta_e"]["value"]
    sc2 = load_scenario("ident-steps", [f"plant.file={out / 'params.toml'}"])
    assert sc2.plant["Q_N"] == est["Q_N"]["value"] and sc2.plant["alpha"] == sc.plant["alpha"]
    table = np.loadtxt(out / "fit-d1.csv", delimiter=",", skiprows=1)
    assert table.shape[0] == 1001
    assert (out / "fit-d1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_strict_exits_3_with_warnings(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """k_stop has no effect (the stops are never reached): a warning, so --strict exits 3."""
    status = _run("identify", str(run_dir / "signals.csv"), "--fit", "Q_N,beta_e,k_stop", "--add-noise",
                  "--initial-pressure", "model", "--h", str(H), "--strict", "--out", str(tmp_path / "fit"))
    text = capsys.readouterr().out
    assert status == 3, text
    assert "warning: plant.k_stop: no effect" in text


@pytest.mark.parametrize(
    "args,match",
    [
        (["--fit", "beta"], "plant model 'single-rod' (--model single-rod) has no parameter 'beta'; did you mean "
                            "'beta_e'?"),
        (["--fit", "C_tp"], "plant model 'single-rod' (--model single-rod) has no parameter 'C_tp'; plant model "
                            "'symmetric' has it: --model symmetric"),
        (["--fit", "Q_N", "--column", "x=pos"], "no column 'pos'"),
        (["--fit", "Q_N", "--set", "controller.smc.K=1"], "plant parameters only"),
        (["--fit", "Q_N", "--noise", "x=-1"], "positive"),
        (["--fit", "Q_N", "--bounds", "Q_N=1:2"], "start value"),
        (["--fit", "Q_N", "--signals", "v"], "unknown signal"),
        (["--fit", "Q_N", "--model", "symetric"], "did you mean 'symmetric'"),
    ],
)
def test_cli_bad_input_exits_2_and_writes_nothing(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                  args: list[str], match: str) -> None:
    out = tmp_path / "fit"
    status = _run("identify", str(run_dir / "signals.csv"), *args, "--out", str(out))
    err = capsys.readouterr().err
    assert status == 2
    assert match in err and err.count("\n") == 1
    assert not out.exists()


def test_problem_validates_its_arguments(clean: dict[str, Any]) -> None:
    e = clean["ident-steps"]
    with pytest.raises(ConfigError, match="at least one parameter"):
        ident.Problem("single-rod", [e], [])
    with pytest.raises(ConfigError, match="named twice"):
        ident.Problem("single-rod", [e], ["Q_N", "Q_N"])
    with pytest.raises(ConfigError, match="is not fitted"):
        ident.Problem("single-rod", [e], ["Q_N"], bounds={"beta_e": (1e8, 1e10)})
    with pytest.raises(ConfigError, match="has no output"):
        ident.Problem("symmetric", [e], ["k_v"], signals=["x", "p_A"])
