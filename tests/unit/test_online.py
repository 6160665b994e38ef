"""Rows judged inside the lanes kernel (ehservo.analysis.online) equal the rows judged afterwards, bit for bit."""

from __future__ import annotations

import math
from typing import Any

import pytest

from ehservo.analysis import online
from ehservo.scenario import load_scenario
from ehservo.study.montecarlo import MonteCarloConfig
from ehservo.study.rows import RunOptions
from ehservo.study.variants import POST_HOC_ENV, metric_row, replay_variant, run_variants


def _same(a: Any, b: Any) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def _compare(monkeypatch: pytest.MonkeyPatch, name: str, sets: list[str], overrides: list[dict[str, Any]],
             options: RunOptions | None = None) -> list[dict[str, Any]]:
    base = load_scenario(name, sets)
    options = options or RunOptions()
    inside = run_variants(base, overrides, options)
    monkeypatch.setenv(POST_HOC_ENV, "1")
    after = run_variants(base, overrides, options)
    monkeypatch.delenv(POST_HOC_ENV)
    for i, (a, b) in enumerate(zip(inside, after)):
        assert set(a) == set(b)
        bad = {k: (a[k], b[k]) for k in a if not _same(a[k], b[k])}
        assert not bad, (i, bad)
    # and the single run alone, judged from its full log
    for ov, row in zip(overrides, inside):
        if row["status"] == "completed":
            alone = metric_row(replay_variant(base, ov, options), options.criteria)
            assert all(_same(v, row[k]) for k, v in alone.items())
            break
    return inside


def test_the_registries_are_the_ones_judged_in_the_kernel() -> None:
    assert online.supported()


@pytest.mark.parametrize("law", ["smc+fuzzy", "smc"])
def test_paper_disturbance_rows(monkeypatch: pytest.MonkeyPatch, law: str) -> None:
    sets = [f"controller.type={law}"]
    base = load_scenario("paper-disturbance", sets)
    cfg = MonteCarloConfig("paper-disturbance", n=6, seed=7, sets=tuple(sets))
    overrides = [cfg.draw(i, base)[1] for i in range(6)]
    rows = _compare(monkeypatch, "paper-disturbance", sets, overrides, cfg.options)
    assert all(r["status"] == "completed" for r in rows)
    assert all(not math.isnan(r["recovery_time"]) or not math.isnan(r["rms_e1"]) for r in rows)


def test_paper_nominal_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    _compare(monkeypatch, "paper-nominal", [], [{"plant.k_v": 5e-5}, {"plant.k_v": 4e-5}])


def test_closed_loop_end_stop_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    rows = _compare(monkeypatch, "paper-disturbance", ["sim.t_end=1.0"],
                    [{"plant.x_stop": 0.03}, {"plant.x_stop": 0.04}])
    assert rows[0]["status"] == "completed" and rows[0]["end_stop_time"] > 0


def test_open_loop_end_stop_and_diverged_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    sets = ["sim.t_end=1.0", "controller.type=open-loop", "controller.open-loop.signal=step",
            "controller.open-loop.amp=10.0"]
    # without spring and stops it runs away (the engine stops it); with the stops it sits in one
    rows = _compare(monkeypatch, "paper-disturbance", sets,
                    [{"plant.k": 0.0, "plant.k_stop": 0.0, "plant.c_stop": 0.0}, {"plant.k": 0.0}, {"plant.k": 10.0}])
    assert rows[0]["status"] == "diverged"
    assert rows[1]["status"] == "completed" and rows[1]["end_stop_time"] > 0


def test_open_loop_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    rows = _compare(monkeypatch, "chirp-open-loop", ["sim.t_end=0.5"], [{"plant.k_v": 5e-5}, {"plant.k_v": 3e-5}])
    assert all(r["status"] == "completed" for r in rows)
    assert math.isnan(rows[0]["max_abs_S"])  # no sliding surface without an SMC
