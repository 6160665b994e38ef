"""``ehservo tune``: reproducible by seed, a resumed run equals an uninterrupted one, the TOML loads."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import pytest

from ehservo.cli import main
from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario
from ehservo.study.compare import parse_law
from ehservo.study.tune import Execution, TuneConfig, TuneResult, evaluate_many, tune
from ehservo.study.tune_front import check_fronts_comparable
from ehservo.study.tune_results import gains_toml, validate
from ehservo.study.tune_space import Gain, parse_gain, parse_weights
from ehservo.study.variants import metric_row

# a small budget: PID (2 tunable gains) x popsize 2 = 4 candidates per generation, 2 draws + nominal each
CONFIG = TuneConfig(law="pid", scenarios=("paper-nominal",), draws=2, seed=5, maxiter=3, popsize=2, tol=0.0)


def _same(a: TuneResult, b: TuneResult) -> None:
    assert a.gains == b.gains
    assert a.objective == b.objective
    assert a.training == b.training
    assert a.history == b.history


def test_gain_and_weight_syntax() -> None:
    choice = parse_law("smc+fuzzy")
    assert parse_gain("K=1000:20000:log", choice).key == "controller.smc.K"
    assert parse_gain("fuzzy-pi.N_e1=100:5000", choice).key == "controller.fuzzy-pi.N_e1"
    assert parse_gain("controller.smc.lambda=20:200", choice).log is False
    for bad in ("K=1:2:cubic", "Q=1:2", "K=2:1", "K=0:5:log", "K"):
        with pytest.raises(ConfigError):
            parse_gain(bad, choice)
    assert parse_weights("failure=2,effort=0.5") == dataclasses.replace(parse_weights(None), failure=2, effort=0.5)
    with pytest.raises(ConfigError):
        parse_weights("speed=1")


def test_tune_is_reproducible_by_seed() -> None:
    a = tune(CONFIG, workers=1)
    b = tune(CONFIG, workers=1)
    _same(a, b)
    assert len(a.history) == CONFIG.maxiter
    assert set(a.gains) == {"controller.pid.Kp", "controller.pid.Ki"}
    assert a.training.n_runs == CONFIG.draws


def test_resume_after_interrupt_equals_uninterrupted(tmp_path: Path) -> None:
    whole = tune(CONFIG, out_dir=tmp_path / "whole", workers=1)

    def interrupt(generation: int) -> None:
        if generation == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(CONFIG, out_dir=tmp_path / "cut", workers=1, on_generation=interrupt)
    resumed = tune(CONFIG, out_dir=tmp_path / "cut", resume=True, workers=1)
    _same(whole, resumed)
    assert 0 < resumed.computed < whole.computed  # generation 0 and 1 were read back, not simulated

    # a short run resumed with a larger budget equals one long run
    tune(dataclasses.replace(CONFIG, maxiter=1), out_dir=tmp_path / "short", workers=1)
    longer = tune(CONFIG, out_dir=tmp_path / "short", resume=True, workers=1)
    _same(whole, longer)

    # another configuration must not re-use the evaluations, nor another sensing profile
    with pytest.raises(ConfigError):
        tune(dataclasses.replace(CONFIG, draws=3), out_dir=tmp_path / "cut", resume=True, workers=1)
    with pytest.raises(ConfigError, match="another tuning configuration"):
        tune(dataclasses.replace(CONFIG, sensing="ideal"), out_dir=tmp_path / "cut", resume=True, workers=1)


def test_tuned_toml_loads_and_validation_uses_fresh_draws(tmp_path: Path) -> None:
    gains = {"controller.pid.Kp": 600.0, "controller.pid.Ki": 4000.0}
    path = tmp_path / "tuned.toml"
    path.write_text(gains_toml(CONFIG, gains, "a comment"), encoding="utf-8")
    sc = load_scenario(path)
    assert sc.sensing.profile == "rig" and sc.controller.estimator.ref == "direct"  # PID reads the position only
    assert sc.controller.type == "pid"
    assert sc.controller.law("pid").Kp == 600.0 and sc.controller.law("pid").Ki == 4000.0
    nominal = load_scenario("paper-nominal", ['controller.laws=["pid"]', *(f"{k}={v!r}" for k, v in gains.items())])
    assert nominal.controller.law("pid").Kp == 600.0
    with pytest.raises(ConfigError):
        validate(CONFIG, gains, draws=3, seed=CONFIG.seed)
    v = validate(CONFIG, gains, draws=5, seed=CONFIG.seed + 1)
    assert v.n_runs == 5 and 0 <= v.n_pass <= 5


def test_tune_runs_under_rig_and_tuned_toml_reruns_it(tmp_path: Path) -> None:
    assert CONFIG.sensing == "rig"
    config = TuneConfig(law="smc+fuzzy", scenarios=("paper-nominal",), draws=0, seed=5,
                        gains=(Gain("controller.smc.K", 1000.0, 20000.0),))
    gains = {"controller.smc.K": 5000.0}
    base = load_scenario("paper-nominal")
    expected = base.with_overrides(parse_law("smc+fuzzy").overrides()).under_sensing("rig")
    assert expected.controller.estimator.ref != "direct"  # the rig measures no acceleration: an observer runs
    path = tmp_path / "tuned.toml"
    path.write_text(gains_toml(config, gains), encoding="utf-8")
    tables = tomllib.loads(path.read_text(encoding="utf-8"))
    assert tables["sensing"]["profile"] == "rig"
    assert tables["controller"]["estimator"]["type"] == expected.controller.estimator.ref
    # tuned.toml is the training scenario with the gains, under the same sensing and estimator
    sc = load_scenario(path)
    assert sc.sensing.profile == "rig" and sc.controller.estimator.ref == expected.controller.estimator.ref
    a, b = sc.resolved_config(), expected.with_overrides(gains).resolved_config()
    assert {k: v for k, v in a.items() if k != "scenario"} == {k: v for k, v in b.items() if k != "scenario"}
    # and reruns the objective's nominal run exactly (seeded noise)
    (e,) = evaluate_many(config, [gains], draws=0, seed=5, execution=Execution(workers=1), work_dir=None)
    assert e.rms_each[0] == metric_row(sc.run())["rms_e1"]
    # an estimator chosen with --set is recorded with every key, so the rerun estimates as the tuning did
    kalman = TuneConfig(law="arc", scenarios=("paper-nominal",), draws=0, seed=5,
                        sets=("controller.estimator.type=kalman", "controller.estimator.use_pressure=false"))
    est = tomllib.loads(gains_toml(kalman, {"controller.arc.k_s": 100.0}))["controller"]["estimator"]
    assert est["type"] == "kalman" and est["use_pressure"] is False


def test_sensing_profile_is_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ConfigError) as info:
        dataclasses.replace(CONFIG, sensing="lab")
    assert info.value.key == "--sensing" and "rig" in str(info.value)
    with pytest.raises(ConfigError, match="chosen by --sensing"):
        dataclasses.replace(CONFIG, sets=("sensing.profile=ideal",))
    assert main(["tune", "pid", "--sensing", "lab", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "--sensing" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()
    with pytest.raises(ConfigError, match="sensing"):
        check_fronts_comparable([{"directory": "a", "scenarios": ["s"], "uncertainty": 0.5, "sensing": "rig"},
                                 {"directory": "b", "scenarios": ["s"], "uncertainty": 0.5}])  # b: before sensing


def test_tune_cli(tmp_path: Path) -> None:
    out = tmp_path / "t"
    argv = ["tune", "pid", "--scenarios", "paper-nominal", "--draws", "2", "--seed", "5", "--maxiter", "2",
            "--popsize", "2", "--validate", "50", "--workers", "1", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    record = json.loads((out / "tune.json").read_text())
    assert record["validation"]["runs"] == 50
    assert record["validation"]["seed"] != record["configuration"]["seed"]
    assert record["configuration"]["sensing"] == "rig"
    assert (out / "convergence.png").is_file() and (out / "evaluations.csv").is_file()
    sc = load_scenario(out / "tuned.toml")
    assert sc.sensing.profile == "rig"
    assert sc.controller.law("pid").Kp == record["gains"]["controller.pid.Kp"]
    assert main([*argv, "--resume"]) == 0
    assert json.loads((out / "tune.json").read_text())["gains"] == record["gains"]
