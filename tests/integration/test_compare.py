"""``ehservo compare``: the table has the documented columns and its values are those of single runs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ehservo.cli import main
from ehservo.errors import ConfigError
from ehservo.inputs.reference import check_feasibility
from ehservo.scenario import load_scenario
from ehservo.study.compare import (
    COLUMNS,
    DEFAULT_SCENARIOS,
    CompareConfig,
    markdown_table,
    parse_law,
    run_compare,
)
from ehservo.study.runner import metric_row
from ehservo.study.summary import wilson_interval
from ehservo.study.table import BatchTable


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


def test_compare_table_equals_single_runs(tmp_path: Path) -> None:
    config = CompareConfig(laws=("smc+fuzzy", "pid"), scenarios=("paper-nominal", "paper-disturbance"), mc=4, seed=11)
    res = run_compare(config, workers=1)
    table = res.table
    assert table.names == [c[0] for c in COLUMNS]
    assert len(table) == 4
    for row in table.to_records():
        choice = parse_law(row["law"])
        r = load_scenario(row["scenario"]).with_overrides(choice.overrides()).run()
        single = metric_row(r)
        for name in ("rms_e1", "max_abs_e1", "ss_abs_e1", "overshoot", "recovery_time", "u_rms", "chattering",
                     "end_stop_time", "saturation_fraction", "outside_layer_time", "limit_cycle_freq", "pass"):
            a, b = row[name], single[name]
            assert (math.isnan(a) and math.isnan(b)) or a == b, (row["law"], row["scenario"], name)
        assert row["mc_n"] == 4
        assert (row["mc_pass_lo"], row["mc_pass_hi"]) == wilson_interval(row["mc_pass"], 4)
        assert row["mc_pass_rate"] == row["mc_pass"] / 4
    # common random numbers: every law saw the same draws
    runs = res.runs["paper-disturbance"]
    k_v = runs["plant.k_v"]
    draws = runs["draw"] >= 0
    assert np.array_equal(k_v[draws & (runs["law"] == "pid")], k_v[draws & (runs["law"] == "smc+fuzzy")])
    md = markdown_table(table)
    assert md.count("\n") == 2 + len(table) and "of 4" in md


def test_compare_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    code = main(["compare", "--laws", "smc", "pid", "--scenarios", "paper-nominal", "--mc", "2", "--workers", "1",
                 "--no-progress", "--out", str(out)])
    assert code == 0
    for name in ("table.csv", "table.md", "compare.json", "responses_paper-nominal.png", "pass_rates.png",
                 "runs/paper-nominal.csv"):
        assert (out / name).is_file(), name
    table = BatchTable.from_csv(out / "table.csv", kinds={"status": "str"})
    assert table["law"].tolist() == ["smc", "pid"]
    assert "| paper-nominal | pid |" in capsys.readouterr().out
    assert main(["compare", "--laws", "nosuchlaw", "--out", str(tmp_path / "bad")]) == 2
