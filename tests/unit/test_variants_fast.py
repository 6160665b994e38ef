"""The shortcuts of a study chunk give what the one-variant-at-a-time path gives, exactly.

- :func:`ehservo.sim.stability.prime_unstable_modes` (the step checks of a chunk in one
  vectorised pass) answers as :func:`unstable_mode` does for each vector alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.scenario import Scenario, load_scenario
from ehservo.sim import stability
from ehservo.study.montecarlo import MonteCarloConfig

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
    assert [stability._CHECKED[(model, p, h, tab)] for p in ps] == alone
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
