"""``identify`` from bad starts, its misfit tests, header units and errors naming the model.

The rig: the symmetric plant with six hidden parameter values (k_v, ω_v, β_e, F_c, F_s,
C_tp), a chirp and a step experiment (x and p_L, 7,004 residuals) with sensor noise of the
default levels. Before the initial-state sensitivities were re-linearised at the solution,
a start ×2–10 off converged to estimates 2e-5..5e-4 away from the default start's and 2 of
6 intervals missed the truth by ~2 half-widths (measured on this data, seed 1).
"""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

from ehservo.analysis import identify as ident
from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario

H = 5e-5  # s: data generated and replayed at the same step
TRUE = {"k_v": 4.5e-5, "omega_v": 1300.0, "beta_e": 1.2e9, "F_c": 170.0, "F_s": 240.0, "C_tp": 3e-12}
#: starts ×2–10 off the truth in both directions. β_e ×10 needs h <= 1.7e-5 s: such replays run at a
#: reduced step (identify_problem.replay). Not every start can be replayed: k_v ×5 with F_c ×0.1,
#: F_s ×0.5 makes the LuGre bristle state diverge at the start, a one-line error, not a fit

BAD_STARTS = (
    {"k_v": 3.0, "omega_v": 1 / 3, "beta_e": 0.2, "F_c": 0.4, "F_s": 2.0, "C_tp": 0.2},
    {"k_v": 0.1, "omega_v": 3.0, "beta_e": 0.5, "F_c": 5.0, "F_s": 6.0, "C_tp": 10.0},
    {"k_v": 0.2, "omega_v": 2.0, "beta_e": 0.3, "F_c": 3.0, "F_s": 4.0, "C_tp": 5.0},
    {"k_v": 2.0, "omega_v": 0.5, "beta_e": 10.0, "F_c": 0.4, "F_s": 2.0, "C_tp": 0.2},
)
#: estimates from different starts agree to this (issue 23: <= 0.1 %)
SAME = 1e-3


def _sets(values: dict[str, float]) -> list[str]:
    return [f"plant.{k}={v!r}" for k, v in values.items()]


@pytest.fixture(scope="module")
def clean_rig() -> list[ident.Experiment]:
    exps = []
    for n in ("chirp-open-loop", "ident-steps"):
        r = load_scenario(n, [f"sim.h={H}", "plant.model=symmetric", *_sets(TRUE)]).run()
        exps.append(ident.experiment_from_result(r, n, signals=("x", "p_L")))
    return exps


@pytest.fixture(scope="module")
def rig(clean_rig: list[ident.Experiment]) -> list[ident.Experiment]:
    return ident.add_noise(clean_rig, ident.DEFAULT_NOISE, seed=1)


@pytest.fixture(scope="module")
def default_fit(rig: list[ident.Experiment]) -> ident.FitResult:
    return ident.identify(ident.Problem("symmetric", rig, list(TRUE), h=H))


def _check_truth(res: ident.FitResult) -> None:
    assert res.success and not res.warnings, res.warnings
    for e in res.estimates:
        assert e.contains(TRUE[e.symbol]), (e.symbol, TRUE[e.symbol], e.lo95, e.hi95)


@pytest.mark.parametrize("factors", BAD_STARTS)
def test_same_estimate_and_intervals_from_a_bad_start(rig: list[ident.Experiment], default_fit: ident.FitResult,
                                                       factors: dict[str, float]) -> None:
    start = {k: TRUE[k] * f for k, f in factors.items()}
    res = ident.identify(ident.Problem("symmetric", rig, list(TRUE), sets=start, h=H))
    _check_truth(res)
    _check_truth(default_fit)
    for e, d in zip(res.estimates, default_fit.estimates):
        assert abs(e.start / TRUE[e.symbol] - 1.0) >= 0.5  # the start really was far off
        assert e.value == pytest.approx(d.value, rel=SAME), e.symbol
        assert e.lo95 == pytest.approx(d.lo95, rel=SAME) and e.hi95 == pytest.approx(d.hi95, rel=SAME)
    assert res.settings["relinearisations"] >= 2  # the first linearisation point was moved
    assert res.s2 == pytest.approx(default_fit.s2, rel=1e-6)


def test_a_start_the_model_cannot_replay_is_one_line(rig: list[ident.Experiment]) -> None:
    start = {"k_v": 5 * TRUE["k_v"], "F_c": 0.1 * TRUE["F_c"], "F_s": 0.5 * TRUE["F_s"]}
    with pytest.raises(ConfigError, match=r"the replay of plant model 'symmetric' fails at the start values") as exc:
        ident.identify(ident.Problem("symmetric", rig, list(TRUE), sets=start, h=H))
    assert "\n" not in str(exc.value)


def test_spread_starts_reach_one_minimum(rig: list[ident.Experiment], default_fit: ident.FitResult) -> None:
    """Starts spread over ×10 of the start values: the lowest chi2 is the default start's minimum, and the report
    says how many starts reached it (a start may end in a far local minimum, chi2 ×1e3: measured 2 of 10 fits over
    10 spread starts, 1 more skipped because it ended where the replay fails; see the slow test)."""
    res = ident.identify(ident.Problem("symmetric", rig, list(TRUE), h=H), starts=3)
    info = res.settings["starts"]
    assert len(info["runs"]) == 3 and info["n_at_best"] >= 2 and info["spread"] <= SAME, info
    assert "of 3 fitted reach the lowest chi2" in info["summary"] or "of 2 fitted" in info["summary"]
    assert res.s2 == pytest.approx(default_fit.s2, rel=1e-9)
    for e, d in zip(res.estimates, default_fit.estimates):
        assert e.value == pytest.approx(d.value, rel=SAME)


@pytest.mark.slow
def test_ten_spread_starts(rig: list[ident.Experiment], default_fit: ident.FitResult) -> None:
    """Issue 23's goal: 10 starts spread over the ranges give the same estimate (<= 0.1 %). ~2 min."""
    res = ident.identify(ident.Problem("symmetric", rig, list(TRUE), h=H), starts=11)
    info = res.settings["starts"]
    assert info["n_at_best"] >= 6 and info["spread"] <= SAME, info  # measured 8 of 10 fitted, spread 1e-8
    _check_truth(res)
    for e, d in zip(res.estimates, default_fit.estimates):
        assert e.value == pytest.approx(d.value, rel=SAME)


@pytest.mark.slow
def test_intervals_cover_the_truth_over_repeated_noise(clean_rig: list[ident.Experiment]) -> None:
    """20 noise draws from a start ×2–10 off: the 95 % intervals cover the truth >= 90 % of the time. ~3 min."""
    clean = clean_rig
    start = {k: TRUE[k] * f for k, f in BAD_STARTS[0].items()}
    inside = total = 0
    for seed in range(20):
        exps = ident.add_noise(clean, ident.DEFAULT_NOISE, seed=500 + seed)
        res = ident.identify(ident.Problem("symmetric", exps, list(TRUE), sets=start, h=H))
        for e in res.estimates:
            inside += e.contains(TRUE[e.symbol])
            total += 1
    assert inside >= 0.9 * total, (inside, total)


# -- misfit -----------------------------------------------------------------------------------------
def _fake(n: int, series: int = 1) -> types.SimpleNamespace:
    exps = [types.SimpleNamespace(name=f"e{i}", n=n) for i in range(series)]
    return types.SimpleNamespace(experiments=exps, signals={e.name: ("x",) for e in exps})


def test_the_chi2_test_flags_a_five_percent_excess_on_13k_residuals() -> None:
    """Issue 23: reduced chi2 1.051 on 13,000 residuals went unreported (the old warning fired at 4)."""
    rng = np.random.default_rng(0)
    n, dof = 13_000, 12_990
    z = rng.standard_normal(n)
    excess = z * np.sqrt(1.051 * dof / float(z @ z))  # exactly reduced chi2 1.051
    tests = ident.misfit_tests(_fake(n), excess, dof)  # type: ignore[arg-type]
    assert tests["reduced_chi2"] == pytest.approx(1.051) and tests["chi2_p_high"] < 1e-4
    (w,) = ident.misfit_warnings(tests, tests["reduced_chi2"])
    assert "exceed the stated noise" in w and "p = " in w
    ok = z * np.sqrt(1.0 * dof / float(z @ z))
    assert ident.misfit_warnings(ident.misfit_tests(_fake(n), ok, dof), 1.0) == []  # type: ignore[arg-type]


def test_the_whiteness_test_flags_correlated_residuals() -> None:
    rng = np.random.default_rng(1)
    e = rng.standard_normal(4000)
    ar = np.empty_like(e)
    ar[0] = e[0]
    for k in range(1, e.size):  # AR(1) with rho 0.2, scaled back to unit variance: chi2 passes, whiteness does not
        ar[k] = 0.2 * ar[k - 1] + e[k]
    ar *= np.sqrt(ar.size / float(ar @ ar))
    tests = ident.misfit_tests(_fake(2000, 2), ar, ar.size)  # type: ignore[arg-type]
    msgs = ident.misfit_warnings(tests, 1.0)
    assert len(msgs) == 1 and "not white in 2 of 2 series" in msgs[0], msgs
    white = ident.misfit_tests(_fake(2000, 2), e * np.sqrt(e.size / float(e @ e)), e.size)  # type: ignore[arg-type]
    assert ident.misfit_warnings(white, 1.0) == []


def test_a_wrong_fixed_parameter_is_reported(rig: list[ident.Experiment]) -> None:
    """C_tp held 30 % above its true value while the other five are fitted (the step experiment): both tests
    fire, and one more start is tried on its own (4 by default; 1 here for time)."""
    res = ident.identify(ident.Problem("symmetric", rig[1:], [k for k in TRUE if k != "C_tp"],
                                       sets={"C_tp": 1.3 * TRUE["C_tp"]}, h=H), auto_starts=1)
    text = "\n".join(res.warnings)
    assert "exceed the stated noise" in text and "not white" in text, text
    assert res.settings["starts"]["auto"]  # it tried more starts on its own, and says so
    assert "multi-start (the single fit failed the chi2 test)" in text


# -- header units ---------------------------------------------------------------------------------
def _write(path: Path, header: str, cols: list[np.ndarray]) -> Path:
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.17g")
    return path


def test_header_units_are_converted(tmp_path: Path, rig: list[ident.Experiment]) -> None:
    e = rig[1]
    si = ident.read_experiment(_write(tmp_path / "si.csv", "t [s],u [V],x [m],p_L [Pa]",
                                      [e.t, e.u, e.measured["x"], e.measured["p_L"]]))
    other = ident.read_experiment(_write(tmp_path / "mm.csv", "t [ms],u (mV),x [mm],p_L [bar]",
                                         [1e3 * e.t, 1e3 * e.u, 1e3 * e.measured["x"], 1e-5 * e.measured["p_L"]]))
    assert other.Ts == pytest.approx(si.Ts, rel=1e-12)
    np.testing.assert_allclose(other.u, si.u, rtol=1e-14, atol=1e-15)
    for s in ("x", "p_L"):
        np.testing.assert_allclose(other.measured[s], si.measured[s], rtol=1e-14, atol=1e-18)


@pytest.mark.parametrize(("header", "scale", "match"), [
    ("t,u,x,p_L", (1.0, 1.0, 1e3, 1.0), r"column 'x' has no unit, so it is read in SI.*in mm\? name the column "
                                        r"'x \[mm\]'"),
    ("t,u,x,p_L", (1.0, 1.0, 1.0, 1e-5), r"column 'p_L' has no unit.*in bar or MPa\? name the column 'p_L \[bar\]'"),
    ("t,u,x [furlong],p_L", (1.0, 1.0, 1.0, 1.0), r"unit 'furlong' is not understood for x; one of m, mm"),
    ("t,u,x,p_L", (1e3, 1.0, 1.0, 1.0), r"is the time column in milliseconds\? Name it 't \[ms\]'"),
])
def test_unit_trouble_is_one_line(tmp_path: Path, rig: list[ident.Experiment], header: str,
                                  scale: tuple[float, ...], match: str) -> None:
    e = rig[1]
    cols = [f * c for f, c in zip(scale, (e.t, e.u, e.measured["x"], e.measured["p_L"]))]
    with pytest.raises(ConfigError, match=match) as exc:
        ident.read_experiment(_write(tmp_path / "bad.csv", header, cols))
    assert "\n" not in str(exc.value)
