"""Numbers for people: lengths and durations with a unit chosen for reading, one definition for every message.

Standard library only, at the bottom of the package (every layer prints lengths: the
diagnostics' messages, ``run``'s metric line, ``compare``'s table). Values are SI ([m],
[s]); the text has 3 significant digits.
"""

from __future__ import annotations

import math

__all__ = ["MM_FROM", "duration", "length"]

#: lengths from this size up [m] are shown in mm: the paper's errors are fractions of a
#: millimetre (0.13 mm steady state) and its moves 50 mm; below, in µm, then nm
MM_FROM = 1e-4
UM_FROM = 1e-7
NM_TO_PM = 1e-10  # below 0.1 nm a length is shown in pm (rounding noise of a double at 50 mm is ~1e-17 m)


def length(x: float, *, missing: str = "–") -> str:
    """A length [m] as ``"0.153 mm"``, ``"39.9 µm"``, ``"92.4 nm"``; ``missing`` for NaN, ``"∞"`` for inf."""
    if math.isnan(x):
        return missing
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    a = abs(x)
    if a >= MM_FROM or a == 0.0:
        return f"{x * 1e3:.3g} mm"
    if a >= UM_FROM:
        return f"{x * 1e6:.3g} µm"
    if a >= NM_TO_PM:
        return f"{x * 1e9:.3g} nm"
    return f"{x * 1e12:.3g} pm"


def duration(s: float, *, missing: str = "–") -> str:
    """A duration [s] as ``"1.2 s"`` or ``"290 ms"``; ``missing`` for NaN, ``"never"`` for inf."""
    if math.isnan(s):
        return missing
    if math.isinf(s):
        return "never"
    return f"{s:.3g} s" if abs(s) >= 1.0 else f"{s * 1e3:.3g} ms"
