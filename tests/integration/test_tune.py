"""``ehservo tune``: reproducible by seed, a resumed run equals an uninterrupted one, the TOML loads."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from ehservo.cli import main
from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario
from ehservo.study.compare import parse_law
from ehservo.study.tune import TuneConfig, TuneResult, gains_toml, parse_gain, parse_weights, tune, validate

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

    # another configuration must not re-use the evaluations
    with pytest.raises(ConfigError):
        tune(dataclasses.replace(CONFIG, draws=3), out_dir=tmp_path / "cut", resume=True, workers=1)


def test_tuned_toml_loads_and_validation_uses_fresh_draws(tmp_path: Path) -> None:
    gains = {"controller.pid.Kp": 600.0, "controller.pid.Ki": 4000.0}
    path = tmp_path / "tuned.toml"
    path.write_text(gains_toml(CONFIG, gains, "a comment"), encoding="utf-8")
    sc = load_scenario(path)
    assert sc.controller.type == "pid"
    assert sc.controller.law("pid").Kp == 600.0 and sc.controller.law("pid").Ki == 4000.0
    nominal = load_scenario("paper-nominal", ['controller.laws=["pid"]', *(f"{k}={v!r}" for k, v in gains.items())])
    assert nominal.controller.law("pid").Kp == 600.0
    with pytest.raises(ConfigError):
        validate(CONFIG, gains, draws=3, seed=CONFIG.seed)
    v = validate(CONFIG, gains, draws=5, seed=CONFIG.seed + 1)
    assert v.n_runs == 5 and 0 <= v.n_pass <= 5


def test_tune_cli(tmp_path: Path) -> None:
    out = tmp_path / "t"
    argv = ["tune", "pid", "--scenarios", "paper-nominal", "--draws", "2", "--seed", "5", "--maxiter", "2",
            "--popsize", "2", "--validate", "50", "--workers", "1", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    record = json.loads((out / "tune.json").read_text())
    assert record["validation"]["runs"] == 50
    assert record["validation"]["seed"] != record["configuration"]["seed"]
    assert (out / "convergence.png").is_file() and (out / "evaluations.csv").is_file()
    sc = load_scenario(out / "tuned.toml")
    assert sc.controller.law("pid").Kp == record["gains"]["controller.pid.Kp"]
    assert main([*argv, "--resume"]) == 0
    assert json.loads((out / "tune.json").read_text())["gains"] == record["gains"]
