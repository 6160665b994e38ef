"""Shared fixtures and tolerances.

Tolerances are per quantity (states span ten orders of magnitude): an absolute
tolerance is always ``alpha * scale`` with the state's typical magnitude from the plant
model's declaration (``Symmetric.state_scales()``, in the order of ``Symmetric.states``).
"""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.plant.symmetric import SymmetricParams


@pytest.fixture(scope="session")
def plant() -> SymmetricParams:
    return SymmetricParams.default()  # type: ignore[return-value]


@pytest.fixture(scope="session")
def pv(plant: SymmetricParams):  # type: ignore[no-untyped-def]
    return plant.vector()


def rel_close(a: float, b: float, rtol: float) -> bool:
    return bool(np.isclose(a, b, rtol=rtol, atol=0.0))
