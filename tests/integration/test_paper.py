"""The paper reproduction: its claims, pinned scenario metrics, step halving, known failure modes, figures.

The pinned values were measured with h = 1e-4 s, Ts = 1 ms (the built-in scenarios);
each tolerance is stated next to it with the reason. Step halving (h = 5e-5 s) must move
every pinned metric by less than its tolerance, so the pins test the model, not the
integrator.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ehservo import cli
from ehservo.analysis.claims import CLAIM_IDS, evaluate_claims, run_key
from ehservo.analysis.metrics import overshoots, recovery_time, sliding_surface_stats, steady_state_errors
from ehservo.analysis.paper import kernel_compiled, load_paper_scenarios, reproduce, run_paper
from ehservo.errors import ConfigError
from ehservo.figures.paper import FIGURES
from ehservo.sim.result import Result

NOM_SMC = run_key("paper-nominal", "smc")
NOM_FB = run_key("paper-nominal", "smc+fuzzy")
DIS_SMC = run_key("paper-disturbance", "smc")
DIS_FB = run_key("paper-disturbance", "smc+fuzzy")
PHI = 3.5  # m/s², the paper's boundary layer
OMEGA_V_60HZ = 2.0 * math.pi * 60.0  # rad/s: below the in-layer stability limit (docs/design-notes.md §1)
REST_SPAN = 0.5  # s: the last half of the first rest window (1.0-1.5 s)

Results = dict[str, Result]


@pytest.fixture(scope="module")
def paper_results() -> Results:
    return run_paper()


@pytest.fixture(scope="module")
def half_step_results() -> Results:
    return run_paper(["sim.h=5e-5"])


def _claims(results: Results) -> dict[str, dict[str, Any]]:
    return {c["id"]: c for c in evaluate_claims(results)}


def _first_exit(r: Result, phi: float = PHI) -> float | None:
    """First time [s] |S| > φ, or None."""
    idx = np.nonzero(np.abs(r["S"]) > phi)[0]
    return float(r.t[idx[0]]) if idx.size else None


def _e1(r: Result) -> np.ndarray:
    return np.abs(r["x"] - r["x_ref"])


# -- (a) the defaults reproduce every claim ------------------------------------------------
def test_all_claims_pass_with_defaults(paper_results: Results) -> None:
    claims = evaluate_claims(paper_results)
    assert [c["id"] for c in claims] == list(CLAIM_IDS)
    for c in claims:
        assert set(c) >= {"id", "statement", "paper", "measured", "pass"}
        assert c["pass"], f"claim {c['id']} fails: {c['summary']}"
    json.dumps(claims, allow_nan=True)  # plain data


def test_claims_report_both_values_not_only_the_ratio(paper_results: Results) -> None:
    m = _claims(paper_results)["1"]["measured"]
    assert len(m["smc_steady_state_abs_e1_m"]) == len(m["smc_fb_steady_state_abs_e1_m"]) == 2
    assert all(q > 4 for q in m["ratio"])


def test_nominal_pair_alone_gives_claims_1_to_3(paper_results: Results) -> None:
    claims = evaluate_claims({k: paper_results[k] for k in (NOM_SMC, NOM_FB)})
    assert [c["id"] for c in claims] == ["1", "2", "3"]


def test_unknown_run_key_is_an_error(paper_results: Results) -> None:
    with pytest.raises(ConfigError, match="unknown run key"):
        evaluate_claims({"paper-nominal_pid": paper_results[NOM_SMC]})


# -- (b) pinned metrics and (c) step halving -------------------------------------------------
def _ss(key: str, window: int) -> Callable[[Results], float]:
    return lambda R: steady_state_errors(R[key])[window]["mean_abs_e1"]


def _overshoot(key: str, move: int) -> Callable[[Results], float]:
    return lambda R: overshoots(R[key])[move]["overshoot"]


def _max_s(key: str) -> Callable[[Results], float]:
    return lambda R: sliding_surface_stats(R[key], PHI)["max_abs_S"]


def _recovery(key: str, field: str) -> Callable[[Results], float]:
    return lambda R: recovery_time(R[key])[field]  # type: ignore[index]


def _peak_after_onset(key: str) -> Callable[[Results], float]:
    return lambda R: recovery_time(R[key])["peak_abs_e1_after_onset"]  # type: ignore[index]


REL_SMC = 0.02  # SMC errors are set by friction and the layer (φ·atanh(5.1·F_f/K)/λ²): 2 % = a real model change
REL_FB = 0.10  # SMC+FB residuals (nm-µm) sit on an exponential decay: 10 % ≈ 1 ms shift of a 0.1 s time constant

#: name: (metric, pinned value, tolerance, "rel" | "abs")
PINNED: dict[str, tuple[Callable[[Results], float], float, float, str]] = {
    "nominal SMC steady-state |e1| window 1 [m]": (_ss(NOM_SMC, 0), 1.53020e-4, REL_SMC, "rel"),
    "nominal SMC steady-state |e1| window 2 [m]": (_ss(NOM_SMC, 1), 1.52906e-4, REL_SMC, "rel"),
    "nominal SMC+FB steady-state |e1| window 1 [m]": (_ss(NOM_FB, 0), 2.8360e-9, REL_FB, "rel"),
    "nominal SMC+FB steady-state |e1| window 2 [m]": (_ss(NOM_FB, 1), 9.2390e-8, REL_FB, "rel"),
    "nominal SMC+FB overshoot move 1 [m]": (_overshoot(NOM_FB, 0), 3.2112e-7, REL_FB, "rel"),
    "nominal SMC+FB overshoot move 2 [m]": (_overshoot(NOM_FB, 1), 1.0852e-6, REL_FB, "rel"),
    "nominal SMC max|S| [m/s^2]": (_max_s(NOM_SMC), 1.99681, REL_SMC, "rel"),
    "nominal SMC+FB max|S| [m/s^2]": (_max_s(NOM_FB), 2.95283, REL_SMC, "rel"),
    "disturbed SMC peak |e1| in the onset window [m]": (_recovery(DIS_SMC, "peak_abs_e1"), 3.12707e-2, REL_SMC, "rel"),
    "disturbed SMC peak |e1| after the onset [m]": (_peak_after_onset(DIS_SMC), 7.67722e-2, REL_SMC, "rel"),
    "disturbed SMC+FB peak |e1| [m]": (_recovery(DIS_FB, "peak_abs_e1"), 6.76542e-4, REL_SMC, "rel"),
    # 10 ms: ten controller samples (the metric's resolution is one sample, 1 ms); 0.207 s since the
    # pre-step window is counted in samples (it now includes the sample at 0.6 s: a higher level)
    "disturbed SMC+FB recovery time [s]": (_recovery(DIS_FB, "recovery_time"), 0.210, 0.010, "abs"),
    "disturbed SMC+FB steady-state |e1| window 2 [m]": (_ss(DIS_FB, 1), 1.49231e-6, REL_FB, "rel"),
}


def _allowed(pinned: float, tol: float, kind: str) -> float:
    return tol * abs(pinned) if kind == "rel" else tol


@pytest.mark.parametrize("name", list(PINNED))
def test_pinned_metric(paper_results: Results, name: str) -> None:
    metric, pinned, tol, kind = PINNED[name]
    value = metric(paper_results)
    assert abs(value - pinned) <= _allowed(pinned, tol, kind), f"{name}: {value:.6g}, pinned {pinned:.6g}"


@pytest.mark.parametrize("name", list(PINNED))
def test_halving_the_step_moves_each_metric_less_than_its_tolerance(
    paper_results: Results, half_step_results: Results, name: str
) -> None:
    metric, pinned, tol, kind = PINNED[name]
    a, b = metric(paper_results), metric(half_step_results)
    assert abs(a - b) < _allowed(pinned, tol, kind), f"{name}: h=1e-4 → {a:.6g}, h=5e-5 → {b:.6g}"


def test_smc_has_exactly_no_overshoot(paper_results: Results) -> None:
    assert [o["overshoot"] for o in overshoots(paper_results[NOM_SMC])] == [0.0, 0.0]


# -- (d) the known failure modes break the claims as docs/design-notes.md says -------------------------
def test_geometric_mean_b_hat_destabilises_the_smc() -> None:
    """b̂ = √(b_min·b_max) = 0.866·b: the SMC leaves the layer (≈ 0.13 s) and swings between the stops."""
    R = run_paper(["controller.smc.b_hat=geometric-mean"])
    claims = _claims(R)
    assert not claims["3"]["pass"]
    assert not claims["2"]["pass"]
    smc = R[NOM_SMC]
    t_exit = _first_exit(smc)
    assert t_exit is not None and 0.1 < t_exit < 0.16
    assert np.max(np.abs(smc["x"])) >= 0.099  # reaches the end stops at ±0.1 m
    assert np.min(smc["x"]) <= -0.099 and np.max(smc["x"]) >= 0.099  # both of them
    # the fuzzy integrator keeps SMC+FB inside the layer even with this b̂
    assert sliding_surface_stats(R[NOM_FB], PHI)["max_abs_S"] <= PHI


def test_slow_valve_gives_a_limit_cycle_at_rest() -> None:
    """ω_v = 2π·60 rad/s: a ≈ 105 Hz limit cycle in the rest windows; claims 1, 2 and 3 fail."""
    R = run_paper([f"plant.omega_v={OMEGA_V_60HZ}"])
    claims = _claims(R)
    assert not claims["1"]["pass"]  # ratio ≈ 2.4 in the first rest window
    assert not claims["2"]["pass"]  # SMC overshoots ≈ 10 µm on the return move
    assert not claims["3"]["pass"]  # both leave the layer
    assert min(claims["1"]["measured"]["ratio"]) < 4
    for key in (NOM_SMC, NOM_FB):
        r = R[key]
        rest = (r.t >= 1.5 - REST_SPAN) & (r.t < 1.5)  # last half of the first rest window
        S = r["S"][rest]
        assert np.max(np.abs(S)) > PHI
        frequency = np.count_nonzero(np.diff(np.sign(S - S.mean())) > 0) / REST_SPAN
        assert frequency > 80.0  # Hz (measured ≈ 105 Hz): a sustained oscillation, not a settling transient
        assert np.ptp(r["u"][rest]) > 0.1  # V


def test_fuzzy_sampled_at_0_1_ms_diverges() -> None:
    """Ts = 0.1 ms (SMC and fuzzy): the SMC alone is fine, the fuzzy loop diverges on the return move."""
    R = run_paper(["controller.Ts=1e-4"])
    claims = _claims(R)
    assert not claims["1"]["pass"]
    assert not claims["3"]["pass"]
    assert not claims["4b"]["pass"]
    fb = R[NOM_FB]
    t_exit = _first_exit(fb)
    assert t_exit is not None and 1.5 < t_exit < 2.0  # during the return move
    assert np.max(_e1(fb)) > 0.05  # m: swings to the stops
    assert np.max(np.abs(fb["u_fb"])) > 1.0  # V: the fuzzy integrator winds up
    smc = R[NOM_SMC]
    assert sliding_surface_stats(smc, PHI)["max_abs_S"] <= PHI
    assert steady_state_errors(smc)[0]["mean_abs_e1"] == pytest.approx(1.59e-4, rel=0.02)


def test_fuzzy_at_1_ms_with_smc_at_0_1_ms_reproduces_the_claims() -> None:
    """The divergence above is the fuzzy sample time: fuzzy every 10 SMC samples (1 ms) is fine."""
    R = run_paper(["controller.Ts=1e-4", "controller.fuzzy-pi.fuzzy_every=10"])
    claims = evaluate_claims(R)
    assert all(c["pass"] for c in claims), [c["summary"] for c in claims if not c["pass"]]


@pytest.mark.parametrize("override", ["controller.type=pid", "controller.laws=['smc']"])
def test_controller_type_override_is_rejected(override: str) -> None:
    with pytest.raises(ConfigError, match=r"controller\.(type|laws).*set by the paper reproduction"):
        run_paper([override])


def test_the_four_runs_are_the_two_scenarios_with_smc_and_smc_fb() -> None:
    scenarios = load_paper_scenarios(["plant.omega_v=400"])
    assert list(scenarios) == [NOM_SMC, NOM_FB, DIS_SMC, DIS_FB]
    for key, sc in scenarios.items():
        assert run_key(sc.name, sc.controller.type) == key
        assert sc.plant["omega_v"] == 400.0  # the override reaches every run
        assert sc.controller.boundary_layer() == PHI
    fb, smc = scenarios[NOM_FB], scenarios[NOM_SMC]
    assert smc.controller.law("smc") == fb.controller.law("smc")  # the same SMC, without the fuzzy PI
    assert smc.controller.law("fuzzy-pi") is None


def test_claims_read_the_runs_identity_from_their_scenario(paper_results: Results) -> None:
    claims = _claims(paper_results)
    assert set(claims["4c"]["measured"]["runs"]) == {NOM_SMC, NOM_FB, DIS_FB}
    assert claims["3"]["measured"]["phi_m_s2"] == PHI


def test_claim_4b_reports_the_recovery_time(paper_results: Results) -> None:
    """0.207 s (integer sample windows) or 0.210 s (the old float comparison): both reproduce the paper's 0.3 s."""
    t_rec = _claims(paper_results)["4b"]["measured"]["smc_fb_recovery_time_s"]
    assert 0.2 < t_rec < 0.22


def test_a_run_after_the_first_has_its_kernel_compiled() -> None:
    from ehservo.sim.engine import build_result, prepare, run_prepared

    sc = load_paper_scenarios()[NOM_SMC]
    prep = prepare(sc)
    build_result(run_prepared(prep), prep, sc)
    assert kernel_compiled(prepare(sc))


# -- (e) end to end --------------------------------------------------------------------------
def _expected_files() -> list[str]:
    runs = [f"runs/{k}/{f}" for k in (NOM_SMC, NOM_FB, DIS_SMC, DIS_FB) for f in ("signals.csv", "run.json",
                                                                               "metrics.json")]
    return [name for name, _ in FIGURES] + runs + ["claims.json", "claims.md"]


def test_cli_paper_writes_every_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "paper"
    status = cli.main(["paper", "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    for name in _expected_files():
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
    for name, _ in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    record = json.loads((out / "claims.json").read_text(encoding="utf-8"))
    assert record["all_pass"] is True
    assert [c["id"] for c in record["claims"]] == list(CLAIM_IDS)
    assert all(c["pass"] is True for c in record["claims"])
    metrics = json.loads((out / "runs" / NOM_SMC / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["steady_state_per_rest"][0]["mean_abs_e1"] == pytest.approx(1.5302e-4, rel=REL_SMC)
    assert metrics["metric_units"]["ss_mean_abs_e1"] == "m" and "rms_e1" not in set(metrics) - {"metrics"}
    assert "| 4b |" in (out / "claims.md").read_text(encoding="utf-8")
    assert "[16/16]" in captured.err  # one progress line per step
    assert not list(out.rglob("*.tmp"))  # atomic writes leave no temporaries


def test_cli_paper_bad_override_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = cli.main(["paper", "--out", str(tmp_path / "x"), "--set", "plant.omega_vv=1"])
    assert status == 2
    assert "omega_v" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # nothing written for bad input


def test_reproduce_reports_failing_claims_and_still_writes(tmp_path: Path) -> None:
    report = reproduce(tmp_path / "slow-valve", progress=False, overrides=[f"plant.omega_v={OMEGA_V_60HZ}"])
    assert report["all_pass"] is False
    record = json.loads((tmp_path / "slow-valve" / "claims.json").read_text(encoding="utf-8"))
    assert record["overrides"] == [f"plant.omega_v={OMEGA_V_60HZ}"]
    assert not next(c for c in record["claims"] if c["id"] == "3")["pass"]


def test_a_diverged_run_fails_its_claims_and_says_so() -> None:
    """Without end stops, the geometric-mean SMC runs through the stroke limit and the engine stops it."""
    R = run_paper(["plant.k_stop=0", "plant.c_stop=0", "controller.smc.b_hat=geometric-mean"])
    assert not R[NOM_SMC].ok
    claims = _claims(R)
    for cid in ("1", "2", "3", "4a", "4c"):
        assert not claims[cid]["pass"]
        assert "did not complete" in claims[cid]["summary"]
    assert claims["4b"]["pass"]  # SMC+FB keeps the state in the layer even with this b̂


# -- figures: input checks and the reported fixes (the figures themselves are looked at) ------
def test_plots_reject_results_without_the_signals_they_need(paper_results: Results) -> None:
    from ehservo.figures import paper as figs

    r = paper_results[NOM_SMC]
    bare = Result(signals={"t": r.t, "x": r["x"]}, units={"t": "s", "x": "m"}, meta=r.meta)
    with pytest.raises(ConfigError, match="no signal"):
        figs.plot_sliding_surface([bare])
    with pytest.raises(ConfigError, match="at least one"):
        figs.plot_control([])
    with pytest.raises(ConfigError, match="label"):
        figs.plot_tracking_error([r], labels=["a", "b"])


def test_plot_styles_follow_the_paper(paper_results: Results) -> None:
    from ehservo.figures import paper as figs

    fig = figs.plot_tracking_error([paper_results[NOM_SMC], paper_results[NOM_FB]])
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    assert lines["SMC"].get_linestyle() == "--"
    assert lines["SMC+FB"].get_linestyle() == "-"
    assert "[mm]" in fig.axes[0].get_ylabel()
    assert "[mm]" in fig.axes[1].get_ylabel()  # both panels in mm (the log panel was in m)
    fig = figs.plot_sliding_surface([paper_results[DIS_SMC], paper_results[DIS_FB]])
    assert fig.axes[0].get_yscale() == "symlog"  # |S| ≈ 630 m/s² next to a 3.5 m/s² layer


def test_explicit_labels_tell_runs_of_one_type_apart(paper_results: Results) -> None:
    from ehservo.figures import paper as figs

    fig = figs.plot_tracking_error([paper_results[NOM_FB], paper_results[DIS_FB]], labels=["nominal", "1 kN"])
    lines = {str(ln.get_label()): ln for ln in fig.axes[0].get_lines() if not str(ln.get_label()).startswith("_")}
    assert set(lines) >= {"nominal", "1 kN"}
    assert lines["nominal"].get_color() != lines["1 kN"].get_color()


def test_control_figure_one_style_per_run_in_every_panel_and_the_limits(paper_results: Results) -> None:
    """Figs. 7/11: the legend's colours hold in every panel; panel (a) shows ±u_max."""
    from ehservo.figures import paper as figs

    runs = [paper_results[DIS_SMC], paper_results[DIS_FB]]
    fig = figs.plot_control(runs)
    panels = [ax for ax in fig.axes if ax.get_ylabel()]
    assert len(panels) == 4  # u, u_eq, u_sw, u_fb
    legend_colors = {"SMC": "tab:orange", "SMC+FB": "tab:blue"}
    for ax in panels:
        data = [ln for ln in ax.get_lines() if np.size(ln.get_xdata()) > 2]
        assert data and {ln.get_color() for ln in data} <= set(legend_colors.values())
    limits = [ln for ln in panels[0].get_lines() if np.size(ln.get_xdata()) == 2 and ln.get_linestyle() == "-."]
    assert sorted(float(np.asarray(ln.get_ydata())[0]) for ln in limits) == [-10.0, 10.0]  # ±u_max of the valve
    lo, hi = panels[0].get_ylim()
    assert lo < -10.0 and hi > 10.0


def test_response_figure_has_a_zoom_on_the_reference(paper_results: Results) -> None:
    from ehservo.figures import paper as figs

    fig = figs.plot_response([paper_results[DIS_SMC], paper_results[DIS_FB]])
    insets: list[Any] = [c for c in fig.axes[0].get_children() if type(c).__name__ == "Axes"]
    assert len(insets) == 1
    lo, hi = insets[0].get_ylim()
    assert hi - lo < 3.0  # mm: x_d and SMC+FB (0.68 mm apart at most) fill it


def test_fuzzy_figures_name_their_scalings() -> None:
    from ehservo.control.fuzzy_pi import FuzzyPIConfig
    from ehservo.figures import paper as figs

    fig = figs.plot_fuzzy_sets(FuzzyPIConfig(N_e1=1000.0))
    labels = [ax.get_xlabel() for ax in fig.axes[:3]]
    assert "N_{e1}" in labels[0] and "1000" in labels[0]
    assert "N_{e2}" in labels[1] and "N_{du}" in labels[2]
    fig = figs.plot_fuzzy_map()
    ax = fig.axes[0]
    assert len(ax.get_xticks()) == 5 and "N_{e1}" in ax.get_xlabel() and "N_{e2}" in ax.get_ylabel()


def test_plot_signals_is_a_scope(paper_results: Results) -> None:
    from ehservo.figures import plot_signals

    fig = plot_signals([paper_results[NOM_SMC], paper_results[NOM_FB]], ["x", ("u_sw", "u_fb")], labels=["a", "b"])
    assert len(fig.axes) == 2
    assert "[mm]" in fig.axes[0].get_ylabel()
    with pytest.raises(ConfigError, match="u_fb"):
        plot_signals(paper_results[NOM_SMC], ["u_fb"])


def test_reproduce_rejects_an_output_path_that_is_a_file(tmp_path: Path) -> None:
    target = tmp_path / "file.txt"
    target.write_text("not a directory", encoding="utf-8")
    with pytest.raises(ConfigError, match="not a directory"):
        reproduce(target, progress=False)
