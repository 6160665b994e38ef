"""Shared fixtures and tolerances.

Tolerances are per quantity (states span ten orders of magnitude): an absolute
tolerance is always ``alpha * scale`` with the state's typical magnitude from
``ehservo.plant.servo.STATE_SCALES``.
"""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.params import PlantParams


@pytest.fixture(scope="session")
def plant() -> PlantParams:
    return PlantParams.default()


@pytest.fixture(scope="session")
def pv(plant: PlantParams):  # type: ignore[no-untyped-def]
    return plant.vector()


def rel_close(a: float, b: float, rtol: float) -> bool:
    return bool(np.isclose(a, b, rtol=rtol, atol=0.0))
