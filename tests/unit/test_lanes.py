"""The lanes path: many variants in one compiled call, equal to single runs bit for bit.

``engine.run_lanes`` runs variants that differ only in plant values on one prepared run;
``variants.run_variants`` groups a chunk's variants into such lanes. Both must give exactly
what one run per variant gives (the issue: <= 1e-12 relative; here: identical), whatever
the grouping, with bad or diverging variants in between.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ehservo.scenario import Scenario, load_scenario
from ehservo.sim import engine
from ehservo.sim.engine import lane_of, prepare, run_lanes, run_prepared
from ehservo.study import variants as variants_module
from ehservo.study.montecarlo import MonteCarloConfig
from ehservo.study.rows import RunOptions
from ehservo.study.runner import run_batch
from ehservo.study.variants import run_variant, run_variants

SHORT = ["sim.t_end=1.0", "disturbance.t0=0.7"]  # the paper's disturbance at 0.7 s, a shorter run


@pytest.fixture(scope="module")
def base() -> Scenario:
    return load_scenario("paper-disturbance", SHORT)


def _draws(base: Scenario, n: int, seed: int = 7) -> list[dict[str, Any]]:
    cfg = MonteCarloConfig("paper-disturbance", n=n, seed=seed, sets=tuple(SHORT))
    return [cfg.draw(i, base)[1] for i in range(n)]


def _same(a: Any, b: Any) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_each_lane_equals_its_single_run_bit_for_bit(base: Scenario) -> None:
    scs = [base.with_overrides(d) for d in _draws(base, 5)]
    run0 = prepare(scs[0])
    lanes = run_lanes(run0, [lane_of(run0, sc) for sc in scs])
    for sc, raw in zip(scs, lanes):
        single = run_prepared(prepare(sc))
        assert raw.status is single.status and raw.message == single.message
        assert np.array_equal(raw.log, single.log) and np.array_equal(raw.y_final, single.y_final)
    # the lanes really differ (else the test would prove nothing)
    assert len({float(r.log[-1, 4]) for r in lanes}) == len(lanes)


def test_a_diverging_lane_stops_alone() -> None:
    # open-loop 10 V step; without spring and stops the piston runs away and the engine stops it
    sc0 = load_scenario("paper-nominal", ["controller.type=open-loop", "controller.open-loop.signal=step",
                                          "controller.open-loop.amp=10.0", "sim.t_end=0.5"])
    runaway = {"plant.k": 0.0, "plant.k_stop": 0.0, "plant.c_stop": 0.0}
    scs = [sc0, sc0.with_overrides(runaway), sc0.with_overrides({"plant.m": 40.0})]
    run0 = prepare(scs[0])
    lanes = run_lanes(run0, [lane_of(run0, sc) for sc in scs])
    assert [r.status.value for r in lanes] == ["completed", "diverged", "completed"]
    for sc, raw in zip(scs, lanes):
        single = run_prepared(prepare(sc))
        assert raw.message == single.message and np.array_equal(raw.log, single.log)
    assert lanes[1].message.startswith("diverged at t =")


def test_more_lanes_than_one_call_holds(base: Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, "LANES_PER_CALL", 2)
    scs = [base.with_overrides(d) for d in _draws(base, 5, seed=11)]
    run0 = prepare(scs[0])
    lanes = run_lanes(run0, [lane_of(run0, sc) for sc in scs])
    assert len(lanes) == 5
    for sc, raw in zip(scs, lanes):
        assert np.array_equal(raw.log, run_prepared(prepare(sc)).log)


def test_batch_rows_equal_single_variant_rows_whatever_the_grouping(base: Scenario) -> None:
    draws = _draws(base, 6, seed=3)
    variants: list[dict[str, Any]] = [
        draws[0], {**draws[1], "plant.m": -1.0},  # an error row inside a group
        draws[2], {**draws[3], "controller.smc.K": 3000.0},  # another controller: its own group
        draws[4], {"sim.h": 5e-4}, draws[5],  # an unstable step: an error row
    ]
    options = RunOptions()  # no auto step: the too-large sim.h stays an error row
    rows = run_variants(base, variants, options)
    singles = [run_variant(base, v, options) for v in variants]  # one variant per call: no lanes
    for r, s in zip(rows, singles):
        assert set(r) == set(s)
        assert all(_same(r[k], s[k]) for k in r), [k for k in r if not _same(r[k], s[k])]
    assert [r["status"] for r in rows] == ["completed", "error", "completed", "completed", "completed", "error",
                                           "completed"]
    # reversed order: other groups, other first members; the same rows
    back = run_variants(base, variants[::-1], options)[::-1]
    assert all(_same(a[k], b[k]) for a, b in zip(rows, back) for k in a)


def test_a_batch_uses_lanes_and_gives_the_per_variant_table(base: Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    real = variants_module.run_lanes

    def counting(run: Any, lanes: Any, *judge: Any) -> Any:  # judge: the in-kernel plan and limits
        calls.append(len(lanes))
        return real(run, lanes, *judge)

    monkeypatch.setattr(variants_module, "run_lanes", counting)
    variants = _draws(base, 6, seed=5)
    laned = run_batch(base, variants, workers=1, chunk_size=3)
    assert calls == [3, 3]
    monkeypatch.setenv(variants_module.NO_LANES_ENV, "1")
    alone = run_batch(base, variants, workers=1, chunk_size=3)
    assert calls == [3, 3]  # no lanes this time
    for name in laned.columns:
        a, b = laned[name], alone[name]
        assert all(_same(x, y) for x, y in zip(a.tolist(), b.tolist())), name
