"""Where in a run the metrics look: rest windows, moves, the disturbance onset, sums in time order.

The reference is at rest where ẋ_d = ẍ_d = 0 (within :data:`REST_TOL`); the spans between
rests are moves. Steady-state metrics use the settled last part of each rest window,
overshoot and recovery metrics the spans around moves and the disturbance onset. These
windows depend on the reference and F_ext only, so the in-kernel judge
(:mod:`ehservo.analysis.online`) plans them before a run with the same functions.

Time windows are selected by sample index, never by comparing float times: a grid
``t = k·h`` does not hit ``0.7 − 0.1`` exactly, and a ``t >= t_d − 0.1`` test then drops
or adds a sample depending on rounding. Durations are converted to sample counts with
the grid's step (:func:`sample_step`); the one place that compares durations uses
:data:`TIME_TOL_FRACTION`.

Derived arrays (e1, ``|e1|``, the rest mask, the windows) are computed once per result and
kept in its ``derived_cache``: a batch row evaluates ~20 metrics and diagnostics that each
need them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # annotations only: analysis reads signals by name and never builds a Result
    from ehservo.sim.result import Result

__all__ = [
    "MIN_REST_DURATION",
    "REST_TOL",
    "SETTLE_FRACTION",
    "TIME_TOL_FRACTION",
    "Window",
    "abs_e1",
    "derived",
    "disturbance_onset",
    "disturbance_onset_index",
    "e1",
    "moves",
    "rest_windows",
    "sample_step",
    "samples",
    "seq_sum",
    "seq_trapezoid",
    "settled_span",
]

FloatArray = npt.NDArray[np.float64]

REST_TOL = 1e-12  # |ẋ_d|, |ẍ_d| below this count as "reference at rest" (exact zeros of the polynomials)
SETTLE_FRACTION = 0.5  # steady state = the last half of each rest window
#: Two times closer than this fraction of the sample step are the same instant. Grids
#: ``t = k·h`` and saved CSVs (10 significant digits) are off by far less; distinct
#: samples are a whole step apart.
TIME_TOL_FRACTION = 1e-3
#: Minimum length [s] of a rest window for the steady-state metrics: shorter rests (a
#: sample of zero velocity between two moves) have no "last half" worth averaging.
MIN_REST_DURATION = 0.05


# --------------------------------------------------------------------------------------
# windows
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Window:
    """A time span [t0, t1] [s] given by sample indices [i0, i1)."""

    i0: int
    i1: int
    t0: float
    t1: float


def sample_step(t: FloatArray) -> float:
    """Mean sample step [s] of a time grid, (t[-1] − t[0])/(n − 1); 0 for fewer than two samples.

    The mean over the whole grid is robust to the rounding of single steps (``k·h`` grids,
    CSV round trips) where ``t[1] − t[0]`` is not.
    """
    return float((t[-1] - t[0]) / (t.size - 1)) if t.size > 1 else 0.0


def samples(duration: float, t: FloatArray) -> int:
    """Number of samples [-] spanning ``duration`` [s] on the grid ``t`` (at least 1)."""
    dt = sample_step(t)
    return max(1, round(duration / dt)) if dt > 0 else 1


def derived(r: Result, key: Any, compute: Callable[[], Any]) -> Any:
    """``compute()``, once per result (``Result.derived_cache``; recomputed for objects without one)."""
    cache = getattr(r, "derived_cache", None)
    if cache is None:
        return compute()
    if key not in cache:
        cache[key] = compute()
    return cache[key]


def _readonly(a: FloatArray) -> FloatArray:
    a.flags.writeable = False  # shared by every metric of the run: none may change it
    return a


def e1(r: Result) -> FloatArray:
    return derived(r, "e1", lambda: _readonly(np.asarray(r["x"] - r["x_ref"], dtype=float)))


def abs_e1(r: Result) -> FloatArray:
    return derived(r, "abs_e1", lambda: _readonly(np.abs(e1(r))))


def _spans(mask: npt.NDArray[np.bool_], t: FloatArray) -> list[Window]:
    """Maximal runs of True in ``mask`` as windows (vectorised: batch runs call this per run)."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return [Window(int(i), int(j), float(t[i]), float(t[j - 1])) for i, j in zip(starts, ends)]


def _at_rest(r: Result) -> npt.NDArray[np.bool_]:
    return derived(r, "at_rest", lambda: _readonly(
        np.asarray((np.abs(r["v_ref"]) <= REST_TOL) & (np.abs(r["a_ref"]) <= REST_TOL))))


def rest_windows(r: Result, min_duration: float = MIN_REST_DURATION) -> list[Window]:
    """Spans at least ``min_duration`` [s] long where the reference is at rest.

    The duration t1 − t0 of a window is compared within :data:`TIME_TOL_FRACTION` of a
    sample step, so a window of exactly ``min_duration`` on a ``k·h`` grid is kept.
    """
    def compute() -> tuple[Window, ...]:
        tol = TIME_TOL_FRACTION * sample_step(r.t)
        return tuple(w for w in _spans(_at_rest(r), r.t) if w.t1 - w.t0 >= min_duration - tol)

    return list(derived(r, ("rest_windows", min_duration), compute))


def moves(r: Result) -> list[Window]:
    """Spans where the reference moves."""
    return list(derived(r, "moves", lambda: tuple(_spans(~_at_rest(r), r.t))))


def settled_span(w: Window) -> tuple[int, int]:
    """Sample indices [i0, i1) of the last :data:`SETTLE_FRACTION` of a rest window (after settling)."""
    return w.i0 + int((w.i1 - w.i0) * (1 - SETTLE_FRACTION)), w.i1


def seq_sum(a: FloatArray) -> float:
    """Σ a, added left to right (0 for no values).

    Why not ``np.sum``: numpy adds pairwise, in an order that depends on the length; the
    Monte Carlo kernel judges a run while it runs (:mod:`ehservo.analysis.online`) and can
    only add in time order. Summed the same way here, a batch row and the same run judged
    afterwards are equal bit for bit (the difference to pairwise is ~1e-15 relative).
    """
    a = np.asarray(a, dtype=float)
    return float(np.cumsum(a)[-1]) if a.size else 0.0


def seq_trapezoid(y: FloatArray, t: FloatArray) -> float:
    """∫ y dt by the trapezoidal rule, the terms as ``np.trapezoid`` forms them, added in time order."""
    y, t = np.asarray(y, dtype=float), np.asarray(t, dtype=float)
    return seq_sum(np.diff(t) * (y[1:] + y[:-1]) / 2.0)


def disturbance_onset_index(r: Result) -> int | None:
    """First sample index at which the external force F_ext departs from its initial value, or None."""
    if "F_ext" not in r or r.t.size == 0:
        return None

    def compute() -> int | None:
        F = r["F_ext"]
        idx = np.flatnonzero(np.abs(F - F[0]) > 0)
        return int(idx[0]) if idx.size else None

    return derived(r, "disturbance_onset_index", compute)


def disturbance_onset(r: Result) -> float | None:
    """First time [s] the external force departs from its initial value, or None (also without F_ext)."""
    i_d = disturbance_onset_index(r)
    return float(r.t[i_d]) if i_d is not None else None
