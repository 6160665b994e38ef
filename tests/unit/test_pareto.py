"""The Pareto front of ``ehservo tune``: the non-dominated filter (closed form and a brute-force oracle),
front picks, the failure profile of validation draws, pareto.csv/png written with the other results or
not at all, a small-budget front consistent with evaluations.csv, reproducible by seed, and --front-of."""

from __future__ import annotations

import csv
import itertools
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from ehservo import __version__
from ehservo.cli import codes, main
from ehservo.errors import ConfigError
from ehservo.study.summary import wilson_interval
from ehservo.study.table import BatchTable
from ehservo.study.tune import Evaluation, TuneConfig, _Cache, pareto_indices, rms_column
from ehservo.study.tune_front import front_picks, load_front
from ehservo.study.tune_results import failure_profile

NAN = math.nan


# ----------------------------------------------------------------------------- the filter
def test_pareto_indices_on_a_hand_made_set() -> None:
    pts = [
        (1.0, 0.5),  # 0 front
        (2.0, 0.3),  # 1 front
        (2.0, 0.4),  # 2 dominated by 1 (same RMS, more failures)
        (3.0, 0.3),  # 3 dominated by 1 (same failures, larger RMS)
        (4.0, 0.1),  # 4 front
        (NAN, 0.0),  # 5 nominal run failed: never on the front
        (1.0, 0.5),  # 6 duplicate of 0: the first is kept
        (0.5, 0.9),  # 7 front (smallest RMS)
        (5.0, 0.1),  # 8 dominated by 4
        (6.0, 0.0),  # 9 front (no failures)
        (math.inf, 0.0),  # 10 not finite
    ]
    idx = pareto_indices([p[0] for p in pts], [p[1] for p in pts])
    assert idx == [7, 0, 1, 4, 9]
    assert pareto_indices([], []) == []
    with pytest.raises(ValueError):
        pareto_indices([1.0], [])


def _dominated(p: tuple[float, float], q: tuple[float, float]) -> bool:
    """q dominates p (the definition, for the brute-force oracle)."""
    return q[0] <= p[0] and q[1] <= p[1] and (q[0] < p[0] or q[1] < p[1])


def test_pareto_indices_equal_the_definition_on_random_sets() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = int(rng.integers(1, 40))
        # coarse values so that ties and duplicates occur
        rms = rng.integers(1, 8, n).astype(float)
        fail = rng.integers(0, 6, n) / 5.0
        pts = list(zip(rms, fail))
        expected = []
        for i, p in enumerate(pts):
            if any(_dominated(p, q) for q in pts) or any(pts[j] == p for j in range(i)):
                continue
            expected.append(i)
        got = pareto_indices(list(rms), list(fail))
        assert sorted(got) == expected
        assert [rms[i] for i in got] == sorted(rms[i] for i in got)  # by increasing RMS
        assert all(fail[a] > fail[b] for a, b in itertools.pairwise(got))  # ... and strictly falling failure rate


def test_front_picks_spread_evenly_with_both_ends() -> None:
    assert front_picks(10, 4) == [0, 3, 6, 9]
    assert front_picks(7, 3) == [0, 3, 6]
    assert front_picks(3, 5) == [0, 1, 2]
    assert front_picks(5, 1) == [4]  # one point: the most robust end
    assert front_picks(5, 0) == [] and front_picks(0, 3) == []
    for n in range(1, 30):
        for k in range(1, n + 1):
            p = front_picks(n, k)
            assert len(p) == k and p[0] == (0 if k > 1 else n - 1) and p[-1] == n - 1


# ----------------------------------------------------------------------------- failure profile
def test_failure_profile_counts_claims_diagnostics_and_factor_bins() -> None:
    # 6 draws: f_b in the four quarters of [0.5, 1.5]; draws 0-2 fail
    cols = {
        "status": ["completed", "diverged", "completed", "completed", "completed", "completed"],
        "pass": [0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
        "pass_in_layer": [NAN] * 6,
        "pass_steady_state": [1.0, 0.0, 0.0, 1.0, 1.0, 1.0],
        "pass_recovery": [0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
        "f_a1": [1.0] * 6, "f_a2": [1.0] * 6, "f_a3": [1.0] * 6,
        "f_b": [0.55, 0.6, 0.8, 1.1, 1.3, 1.5],
    }
    from ehservo.analysis.diagnostics import DIAGNOSTIC_COLUMNS

    for name, _, _ in DIAGNOSTIC_COLUMNS:
        cols[name] = [NAN] * 6
    cols["saturation_fraction"] = [0.3, 0.5, NAN, 0.2, NAN, NAN]
    prof = failure_profile(BatchTable({k: np.asarray(v) for k, v in cols.items()}), 0.5)
    assert prof["failed"] == 3 and prof["not_completed"] == 1
    assert prof["claims_failed"] == {"pass_in_layer": 0, "pass_steady_state": 2, "pass_recovery": 2}
    assert prof["diagnostics"]["saturation_fraction"] == {"failed": 2, "passed": 1}
    assert prof["diagnostics"]["end_stop_time"] == {"failed": 0, "passed": 0}
    bins = prof["by_factor"]["f_b"]
    assert [(b["lo"], b["hi"]) for b in bins] == [(0.5, 0.75), (0.75, 1.0), (1.0, 1.25), (1.25, 1.5)]
    assert [b["runs"] for b in bins] == [2, 1, 1, 2]  # 1.5 (the upper end) is in the last bin
    assert [b["failed"] for b in bins] == [2, 1, 0, 0]
    assert [b["failed"] for b in prof["by_factor"]["f_a1"]] == [0, 0, 3, 0]


# ----------------------------------------------------------------------------- evaluations.csv
def test_evaluations_keep_the_nominal_rms_per_scenario(tmp_path: Path) -> None:
    config = TuneConfig(law="pid", scenarios=("paper-nominal", "paper-disturbance"), draws=1)
    path = tmp_path / "evaluations.csv"
    cache = _Cache(config, path, resume=False)
    e = Evaluation((300.0, 2.5e4), 1, 2, 2e-5, 1.5, (1e-5, 3e-5))
    cache.items[cache.key(e.gains)] = e
    cache.save()
    again = _Cache(config, path, resume=True)
    assert list(again.items.values()) == [e]
    header = path.read_text().splitlines()[1].split(",")
    assert rms_column("paper-nominal") in header and rms_column("paper-disturbance") in header
    # a file without the per-scenario columns (an older format) is refused in one line
    lines = path.read_text().splitlines()
    old = [lines[0], "key,n_fail,n_runs,rms_e1,u_rms,controller.pid.Kp,controller.pid.Ki",
           f"{cache.key(e.gains)},1,2,2e-05,1.5,300.0,25000.0"]
    path.write_text("\n".join(old) + "\n")
    with pytest.raises(ConfigError, match="rms_e1@"):
        _Cache(config, path, resume=True)


# ----------------------------------------------------------------------------- a small tune
ARGV = ["tune", "pid", "--scenarios", "paper-nominal", "--draws", "2", "--seed", "11", "--maxiter", "2",
        "--popsize", "3", "--validate", "6", "--front-validate", "4", "--front-points", "2", "--workers", "1",
        "--no-progress"]


@pytest.fixture(scope="module")
def small_tune(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tune") / "t"
    assert main([*ARGV, "--out", str(out)]) == 0
    return out


def _csv_rows(path: Path) -> list[dict[str, str]]:
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    return list(csv.DictReader(lines))


def test_small_tune_front_is_the_front_of_its_evaluations(small_tune: Path) -> None:
    evals = _csv_rows(small_tune / "evaluations.csv")
    rms = [float(r["rms_e1"]) for r in evals]
    fail = [int(r["n_fail"]) / int(r["n_runs"]) for r in evals]
    expected = [evals[i] for i in pareto_indices(rms, fail)]
    front = _csv_rows(small_tune / "pareto.csv")
    assert len(front) == len(expected) >= 1
    for f, e in zip(front, expected):
        assert float(f["rms_e1"]) == float(e["rms_e1"])
        assert float(f[rms_column("paper-nominal")]) == float(e[rms_column("paper-nominal")])
        assert int(f["train_pass"]) == int(e["n_runs"]) - int(e["n_fail"])
        assert float(f["controller.pid.Kp"]) == float(e["controller.pid.Kp"])
        assert float(f["controller.pid.Ki"]) == float(e["controller.pid.Ki"])
        lo, hi = wilson_interval(int(f["train_pass"]), int(f["train_runs"]))
        assert (float(f["train_pass_lo"]), float(f["train_pass_hi"])) == (lo, hi)
    # the tuned gains minimise the objective (rms weight 0.1, effort 0) over every candidate: on the front
    record = json.loads((small_tune / "tune.json").read_text())
    assert record["version"] == __version__
    tuned = [f for f in front if f["tuned"] == "1"]
    assert len(tuned) == 1
    assert float(tuned[0]["controller.pid.Kp"]) == record["gains"]["controller.pid.Kp"]
    objective = [fl + 0.1 * r / 40e-6 for r, fl in zip(rms, fail)]
    assert record["objective"] == pytest.approx(min(objective), rel=1e-12)
    # validated points: two picks (the tuned one keeps its own, larger validation), Wilson intervals
    validated = [f for f in front if f["val_runs"]]
    assert 1 <= len(validated) <= 3
    for f in validated:
        runs = 6 if f["tuned"] == "1" else 4
        assert int(f["val_runs"]) == runs
        assert (float(f["val_pass_lo"]), float(f["val_pass_hi"])) == wilson_interval(int(f["val_pass"]), runs)
    assert json.loads((small_tune / "tune.json").read_text())["pareto"]["points"][0]["law"] == "pid"
    assert (small_tune / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = _csv_rows(small_tune / "validation" / "paper-nominal.csv")
    assert len(table) == 6 and {"f_a1", "f_b", "pass", "saturation_fraction"} <= set(table[0])
    assert (small_tune / "validation" / "failures_paper-nominal.png").is_file()


def test_small_tune_front_is_reproducible_by_seed(small_tune: Path, tmp_path: Path) -> None:
    out = tmp_path / "again"
    assert main([*ARGV, "--out", str(out)]) == 0
    assert (out / "pareto.csv").read_text() == (small_tune / "pareto.csv").read_text()
    assert (out / "evaluations.csv").read_text() == (small_tune / "evaluations.csv").read_text()


def test_results_are_written_together_or_not_at_all(
    small_tune: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    out = tmp_path / "cut"
    shutil.copytree(small_tune, out)  # --resume: nothing to simulate but the validations (their chunks are kept)
    before = {p: p.read_bytes() for p in out.glob("*") if p.is_file()}

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("ehservo.figures.pareto.plot_pareto", interrupted)
    assert main([*ARGV, "--resume", "--out", str(out)]) == codes.INTERRUPTED
    after = {p: p.read_bytes() for p in out.glob("*") if p.is_file()}
    assert after == before  # tuned.toml, tune.json, pareto.csv, pareto.png: the previous ones, no temporaries

    fresh = tmp_path / "fresh"
    assert main([*ARGV, "--out", str(fresh)]) == codes.INTERRUPTED
    assert not any((fresh / name).exists() for name in ("tuned.toml", "tune.json", "pareto.csv", "pareto.png"))
    assert not [p for p in fresh.iterdir() if p.name.startswith(".")]


# ----------------------------------------------------------------------------- --front-of
def test_front_of_draws_saved_fronts(small_tune: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    front = load_front(small_tune)
    assert front["law"] == "pid" and front["scenarios"] == ["paper-nominal"]
    out = tmp_path / "fronts"
    assert main(["tune", "--front-of", str(small_tune), str(small_tune), "--out", str(out)]) == 0
    rows = _csv_rows(out / "fronts.csv")
    assert len(rows) == 2 * len(front["points"])
    assert (out / "fronts.png").is_file()
    assert json.loads((out / "fronts.json").read_text())["sources"][0]["law"] == "pid"

    other = tmp_path / "other"
    shutil.copytree(small_tune, other)
    record = json.loads((other / "tune.json").read_text())
    record["configuration"]["scenarios"] = ["paper-disturbance"]
    (other / "tune.json").write_text(json.dumps(record))
    capsys.readouterr()
    for argv, message in (
        (["--front-of", str(small_tune), str(other)], "--front-of: .* not comparable"),
        (["--front-of", str(tmp_path / "missing")], "--front-of: .*no tune.json"),
        ([], "law: name the law choice"),
        (["--front-of", str(small_tune), "--gain", "Kp=1:2"], "--gain: only applies when tuning"),
    ):
        assert main(["tune", *argv, "--out", str(tmp_path / "x")]) == codes.USAGE
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not (tmp_path / "x").exists()
