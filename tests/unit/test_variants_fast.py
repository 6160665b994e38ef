"""The shortcuts of a study chunk give what the one-variant-at-a-time path gives, exactly.

- :func:`ehservo.sim.stability.prime_unstable_modes` (the step checks of a chunk in one
  vectorised pass) answers as :func:`unstable_mode` does for each vector alone;
- :func:`ehservo.study.variants.plant_variant` (a Monte Carlo variant without the full
  ``with_overrides`` rebuild) equals the rebuilt scenario: fields, table, compiled numbers, row.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from ehservo.scenario import Scenario, load_scenario
from ehservo.sim import stability
from ehservo.sim.engine import prepare
from ehservo.study import variants
from ehservo.study.montecarlo import MonteCarloConfig
from ehservo.study.rows import RunOptions

#: Monte Carlo draws compared per test (a few random factor sets, as the issue asks)
N_DRAWS = 12


@pytest.fixture(scope="module")
def base() -> Scenario:
    return load_scenario("paper-disturbance", ["sim.t_end=0.05"])


def _draws(base: Scenario, n: int, uncertainty: float = 0.5) -> list[Scenario]:
    cfg = MonteCarloConfig("paper-disturbance", n=n, seed=7, uncertainty=uncertainty)
    return [base.with_overrides(cfg.draw(i, base)[1]) for i in range(n)]


@pytest.mark.parametrize("h", [1e-4, 2e-3, 5e-2])  # stable, partly unstable, all unstable
def test_primed_step_checks_answer_as_each_check_alone(base: Scenario, h: float) -> None:
    scs = _draws(base, N_DRAWS, uncertainty=0.9)
    model, tab = base.plant_model, base.sim.tableau
    ps = [sc.plant.vector() for sc in scs]
    alone = [stability._unstable_mode(model, p, h, tab) for p in ps]
    stability._CHECKED.clear()
    stability.prime_unstable_modes(model, ps, h, tab)
    assert [stability._CHECKED[stability._key(model, p, h, tab)] for p in ps] == alone
    assert [stability.unstable_mode(model, p, h, tab) for p in ps] == alone
    if h == 5e-2:
        assert all(a is not None for a in alone)


def test_the_step_check_cache_is_bounded(base: Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(stability, "STEP_CHECK_CACHE", 3)
    stability._CHECKED.clear()
    model, tab = base.plant_model, base.sim.tableau
    ps = [sc.plant.vector() for sc in _draws(base, 5)]
    stability.prime_unstable_modes(model, ps, 1e-4, tab)
    assert len(stability._CHECKED) == 3
    assert np.all([stability.unstable_mode(model, p, 1e-4, tab) is None for p in ps])


def _same(a: Any, b: Any) -> None:
    """Equal number for number (records and tuples field by field, arrays with their dtype, NaN equals NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b, strict=True)
    elif isinstance(a, tuple):
        assert type(a) is type(b) and len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    else:
        assert type(a) is type(b) and (a == b or (a != a and b != b))


def _same_prepared(a: Any, b: Any) -> None:
    """Two prepared runs compile to the same numbers (plant vector, state, limits, controller)."""
    assert a.p == b.p and a.u_max == b.u_max
    for name in ("y0", "limits", "sensor_state", "ref", "f_ext"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), strict=True)
    _same(a.sensor, b.sensor)
    _same(tuple(a.law_params), tuple(b.law_params))
    for sa, sb in zip(a.law_states, b.law_states):
        np.testing.assert_array_equal(sa, sb, strict=True)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_plant_variant_equals_the_rebuilt_scenario(seed: int) -> None:
    base = load_scenario("paper-disturbance")
    cfg = MonteCarloConfig("paper-disturbance", n=N_DRAWS, seed=seed)
    for i in range(4):
        ov = cfg.draw(i, base)[1]
        fast, full = variants.plant_variant(base, ov), base.with_overrides(ov)
        assert fast is not None
        assert fast.plant == full.plant and fast.plant.vector() == full.plant.vector()
        assert fast.design.vector() == full.design.vector() and fast.design_model is full.design_model
        assert fast.design_model_numbers() == full.design_model_numbers()
        assert dict(fast.table) == dict(full.table)
        assert fast.resolved_config() == full.resolved_config()
        assert fast.context() == full.context()
        for f in dataclasses.fields(Scenario):
            if f.name not in ("plant", "design", "table"):
                assert getattr(fast, f.name) == getattr(full, f.name), f.name
        _same_prepared(prepare(fast), prepare(full))


def test_a_monte_carlo_row_is_the_same_built_either_way(monkeypatch: pytest.MonkeyPatch) -> None:
    base = load_scenario("paper-disturbance", ["sim.t_end=0.5"])
    cfg = MonteCarloConfig("paper-disturbance", n=N_DRAWS, seed=11)
    ovs = [cfg.draw(i, base)[1] for i in range(4)]
    fast = variants.run_variants(base, ovs, RunOptions(auto_step=True))
    monkeypatch.setenv(variants.FULL_REBUILD_ENV, "1")
    full = variants.run_variants(base, ovs, RunOptions(auto_step=True))
    assert repr(fast) == repr(full)  # repr: NaN columns compare equal too
    assert all(r["status"] == "completed" for r in fast)


@pytest.mark.parametrize("overrides", [
    {},
    {"plant.model": "symmetric"},
    {"plant.k": 1},  # an int: left to with_overrides' own conversion
    {"plant.k": -1.0},  # out of range: with_overrides' error
    {"plant.no_such_symbol": 1.0},
    {"plant.k": 1.0, "sim.h": 1e-4},
    {"design.k": 1.0},
])
def test_anything_but_plant_floats_is_rebuilt(overrides: dict[str, Any]) -> None:
    assert variants.plant_variant(load_scenario("paper-disturbance"), overrides) is None


@pytest.mark.parametrize(("n", "size"), [(1, 1), (5, 5), (40, 8), (320, 16), (400, 16), (10_000, 56)])
def test_default_chunks_are_whole_lane_blocks(n: int, size: int) -> None:
    from ehservo.study.runner import lane_chunk_size

    assert lane_chunk_size(n) == size
