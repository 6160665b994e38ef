"""Figures draw lengths and times in the unit their size reads in (issue 22: '4.0' under a '1e-5' offset)."""

from __future__ import annotations

import math

import numpy as np

from ehservo.figures.study import _readable_unit


def test_lengths_in_um_or_mm_and_short_times_in_ms() -> None:
    assert _readable_unit(np.array([3.9e-5, 4.3e-5]), "m") == (1e6, "µm")
    assert _readable_unit(np.array([2e-5, 1.53e-4]), "m") == (1e3, "mm")  # 0.153 mm, as the messages say
    assert _readable_unit(np.array([0.207, 0.3]), "s") == (1e3, "ms")
    assert _readable_unit(np.array([1.5, 2.0]), "s") == (1.0, "s")
    assert _readable_unit(np.array([0.3, 1.0]), "-") == (1.0, "-")  # flags and ratios as they are
    assert _readable_unit(np.array([math.nan, math.inf]), "m") == (1e6, "µm")  # no finite value: no crash
