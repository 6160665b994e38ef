"""``ehservo compare``: the table has the documented columns and its values are those of single runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ehservo.cli import main
from ehservo.errors import ConfigError
from ehservo.inputs.feasibility import check_feasibility
from ehservo.scenario import load_scenario
from ehservo.study.compare import (
    COLUMNS,
    DEFAULT_SCENARIOS,
    DEFAULT_SENSING,
    CompareConfig,
    markdown_table,
    parse_law,
    parse_sensing,
    run_compare,
    sensing_overrides,
)
from ehservo.study.summary import wilson_interval
from ehservo.study.table import BatchTable
from ehservo.study.variants import metric_row


def test_law_choice_syntax() -> None:
    assert parse_law("smc+fuzzy").laws == ("smc", "fuzzy-pi")  # a composite name first
    assert parse_law("smc+fuzzy-pi").laws == ("smc", "fuzzy-pi")
    assert parse_law("pid").laws == ("pid",)
    assert parse_law("smc+ehservo.control.pid:PID").laws == ("smc", "ehservo.control.pid:PID")
    with pytest.raises(ConfigError):
        parse_law("smc+nosuchlaw")
    with pytest.raises(ConfigError):
        parse_law("smc++pid")


@pytest.mark.parametrize("name", DEFAULT_SCENARIOS)
def test_builtin_scenarios_are_feasible_and_start_at_rest(name: str) -> None:
    sc = load_scenario(name)
    f = check_feasibility(sc.reference, sc.plant, t_end=sc.sim.t_end, disturbance=sc.disturbance, x0=sc.sim.x0)
    assert f.fits, f.reasons
    x, v, a, _ = sc.reference.evaluate(np.array([0.0]))[:, 0]
    assert (x, v, a) == (sc.sim.x0, 0.0, 0.0)


def test_chirp_bursts_switch_off_exactly() -> None:
    sc = load_scenario("chirp-disturbance")
    t = np.arange(0.0, sc.sim.t_end, 1e-4)
    f = sc.disturbance.force(t)
    assert np.max(np.abs(f[t < 0.7])) == 0.0
    assert np.max(np.abs(f[t > 2.19])) < 1e-9
    assert np.max(np.abs(f)) == pytest.approx(300.0, rel=1e-3)


METRICS = ("rms_e1", "max_abs_e1", "ss_max_abs_e1", "overshoot", "recovery_time", "u_rms", "chattering",
           "end_stop_time", "saturation_fraction", "outside_layer_time", "limit_cycle_freq", "pass")


def test_compare_table_equals_single_runs(tmp_path: Path) -> None:
    config = CompareConfig(laws=("smc+fuzzy", "pid"), scenarios=("paper-nominal", "paper-disturbance"), mc=4, seed=11)
    assert config.sensing == DEFAULT_SENSING == ("rig", "ideal")
    res = run_compare(config, workers=1)
    table = res.table
    assert table.names == [c[0] for c in COLUMNS]
    assert len(table) == 8  # 2 laws x 2 scenarios x 2 sensing profiles
    assert table["sensing"].tolist()[:2] == ["rig", "ideal"]
    for row in table.to_records():
        choice = parse_law(row["law"])
        # the documented route: the law on the scenario, then under the row's sensing profile
        sc = load_scenario(row["scenario"]).with_overrides(choice.overrides()).under_sensing(row["sensing"])
        assert sc.sensing.profile == row["sensing"]
        assert sc.controller.estimator.ref == row["estimator"]
        # the recorded overrides rebuild the same configuration
        again = load_scenario(row["scenario"]).with_overrides(json.loads(row["overrides"]))
        assert again.resolved_config() == sc.resolved_config()
        single = metric_row(sc.run())  # the rig's noise is seeded: equal, not close
        for name in METRICS:
            a, b = row[name], single[name]
            assert (math.isnan(a) and math.isnan(b)) or a == b, (row["law"], row["scenario"], row["sensing"], name)
        assert row["mc_n"] == 4
        assert (row["mc_pass_lo"], row["mc_pass_hi"]) == wilson_interval(row["mc_pass"], 4)
        assert row["mc_pass_rate"] == row["mc_pass"] / 4
    rig = {(r["law"], r["scenario"]): r["estimator"] for r in table.to_records() if r["sensing"] == "rig"}
    assert rig[("smc+fuzzy", "paper-nominal")] != "direct"  # SMC+FB needs an acceleration the rig does not measure
    # common random numbers: every law and every profile saw the same draws
    runs = res.runs["paper-disturbance"]
    k_v = runs["plant.k_v"]
    draws = runs["draw"] >= 0
    ref = k_v[draws & (runs["law"] == "pid") & (runs["sensing"] == "rig")]
    for law in ("pid", "smc+fuzzy"):
        for profile in ("rig", "ideal"):
            assert np.array_equal(k_v[draws & (runs["law"] == law) & (runs["sensing"] == profile)], ref)
    md = markdown_table(table)
    assert md.count("\n") == 2 + len(table) and "of 4" in md
    assert "| paper-nominal | pid | rig | direct |" in md


def test_sensing_overrides_are_under_sensing() -> None:
    sc = load_scenario("paper-nominal", ['controller.laws=["smc-integral"]'])
    for profile in ("rig", "ideal", "position-only"):
        ov = sensing_overrides(sc, profile)
        assert sc.with_overrides(ov).resolved_config() == sc.under_sensing(profile).resolved_config()
    # --set sensing.* applies on top of every profile
    noisy = sc.with_overrides(sensing_overrides(sc, "rig", {"sensing.position.noise_std": 1e-6}))
    assert noisy.sensing.profile == "rig" and noisy.sensing.position.noise_std == 1e-6


def test_sensing_profiles_are_checked() -> None:
    assert parse_sensing("rig,ideal") == ("rig", "ideal")
    for bad in ("rig,nosuch", "", "rig,rig"):
        with pytest.raises(ConfigError) as info:
            parse_sensing(bad)
        assert info.value.key == "--sensing" and "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="--sensing"):
        CompareConfig(laws=("pid",), sensing=("nosuch",))
    assert CompareConfig(laws=("pid",), sensing="position-only,rig").sensing == ("position-only", "rig")
    with pytest.raises(ConfigError, match="chosen by --sensing"):
        CompareConfig(laws=("pid",), sets=("sensing.profile=rig",))


@pytest.mark.slow  # the whole command with its figures and a Monte Carlo column: ~2 min on a loaded machine
def test_compare_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "--laws", "smc", "pid", "--scenarios", "paper-nominal", "--mc", "2", "--workers", "1",
            "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    for name in ("table.csv", "table.md", "compare.json", "responses_paper-nominal_rig.png",
                 "responses_paper-nominal_ideal.png", "pass_rates.png", "runs/paper-nominal.csv"):
        assert (out / name).is_file(), name
    table = BatchTable.from_csv(out / "table.csv", kinds={"status": "str", "overrides": "str"})
    assert table["law"].tolist() == ["smc", "smc", "pid", "pid"]
    assert table["sensing"].tolist() == ["rig", "ideal", "rig", "ideal"]
    assert "| paper-nominal | pid | rig | direct |" in capsys.readouterr().out
    # the same --out with another --sensing: the table is that of the new profiles, not stale chunks
    assert main([*argv, "--sensing", "ideal", "--no-figures"]) == 0
    again = BatchTable.from_csv(out / "table.csv", kinds={"status": "str", "overrides": "str"})
    assert again["sensing"].tolist() == ["ideal", "ideal"]
    assert again["rms_e1"].tolist() == [table["rms_e1"][1], table["rms_e1"][3]]
    assert main(["compare", "--laws", "nosuchlaw", "--out", str(tmp_path / "bad")]) == 2
    capsys.readouterr()
    assert main([*argv[:-1], str(tmp_path / "bad2"), "--sensing", "rig,lab"]) == 2
    err = capsys.readouterr().err
    assert "--sensing" in err and "'lab'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad2").exists()
