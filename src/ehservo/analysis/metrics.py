"""Performance metrics of one run: pure functions of a :class:`~ehservo.sim.result.Result` and a :class:`RunContext`.

All errors are e1 = x − x_ref [m] (the paper's sign). Rest windows are the spans where
the reference is at rest (ẋ_d = ẍ_d = 0), moves the spans between them; the metrics of
docs/design-notes.md §5 are defined on those windows (:mod:`ehservo.analysis.windows`,
whose names this module re-exports).

Scalar metrics live in one registry, :data:`METRICS`. Adding one is one decorated
function, here or in a user module::

    @metric("u_peak", "V", "max |u|", applies=_has("u"))
    def _u_peak(r: Result, ctx: RunContext) -> float:
        return float(np.max(np.abs(r["u"])))

:func:`scalar_metrics` evaluates every registered metric (NaN where it does not apply),
so batch tables, reports and claims get the new column without further edits.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ehservo.analysis.context import RunContext
from ehservo.analysis.windows import (
    MIN_REST_DURATION,
    REST_TOL,
    SETTLE_FRACTION,
    TIME_TOL_FRACTION,
    Window,
    abs_e1,
    derived,
    disturbance_onset,
    disturbance_onset_index,
    e1,
    moves,
    rest_windows,
    sample_step,
    samples,
    seq_sum,
    seq_trapezoid,
    settled_span,
)
from ehservo.config.registry import Registry

if TYPE_CHECKING:  # annotations only: analysis reads signals by name and never builds a Result
    from ehservo.sim.result import Result

__all__ = [
    "METRICS",
    "MIN_REST_DURATION",
    "PRE_STEP_WINDOW",
    "REASON_NEVER",
    "REASON_NOT_SETTLED",
    "REASON_RECOVERED",
    "REASON_SETTLED_NO_EXCURSION",
    "RECOVERY_FLOOR",
    "REST_TOL",
    "SETTLE_FRACTION",
    "SS_LIMIT",
    "TIME_TOL_FRACTION",
    "Metric",
    "Window",
    "control_stats",
    "disturbance_onset",
    "disturbance_onset_index",
    "iae",
    "itae",
    "max_abs_error",
    "metric",
    "metric_columns",
    "moves",
    "overshoot_segments",
    "overshoots",
    "pre_step_level",
    "recovery_record",
    "recovery_spans",
    "recovery_time",
    "rest_windows",
    "rms_error",
    "sample_step",
    "scalar_metrics",
    "seq_sum",
    "seq_trapezoid",
    "settled_span",
    "sliding_surface_stats",
    "steady_state_errors",
]

FloatArray = npt.NDArray[np.float64]

RECOVERY_FLOOR = 1e-6  # m: recovery threshold never below 1 µm (a fine encoder count)
PRE_STEP_WINDOW = 0.1  # s: the pre-step error level is the max |e1| over this long before the step
#: Claim 1 threshold [m]: SMC alone leaves ≈ 0.13 mm of steady-state error (docs/design-notes.md §5,
#: φ·atanh(5.10·F_f/K)/λ²) and the paper claims the fuzzy PI divides it by more than 4. A run
#: whose ``|e1|`` before a disturbance exceeds this is "not settled": its recovery cannot be judged.
#: It is defined here (the recovery metric needs it) for the claims module to import, so the
#: threshold exists once; until then a test checks that analysis.claims.SS_LIMIT agrees.
SS_LIMIT = 0.13e-3 / 4.0

NAN = math.nan
_ERR = ("x", "x_ref")  # signals e1 needs
_REF = ("x", "x_ref", "v_ref", "a_ref")  # signals the rest windows and moves need

MetricFunc = Callable[["Result", RunContext], float]
Applies = Callable[["Result", RunContext], bool]


# --------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Metric:
    """A registered scalar metric.

    Attributes
    ----------
    name:
        Column name (``rms_e1``).
    unit:
        SI unit of the value (``m``, ``m/s^2``, ``-``).
    doc:
        One line saying what is measured.
    func:
        ``func(r, ctx) -> float``; only called when the metric applies.
    applies:
        ``applies(r, ctx) -> bool``, or None (applies to every run with samples).
    tracking:
        A measure of tracking (of e1): NaN for an open-loop run (``ctx.closed_loop`` False),
        whose x_ref is no target.
    """

    name: str
    unit: str
    doc: str
    func: MetricFunc
    applies: Applies | None = None
    tracking: bool = False

    def __call__(self, r: Result, ctx: RunContext) -> float:
        """The value, or NaN where the metric does not apply (or the run has no samples)."""
        if r.t.size == 0 or (self.tracking and not ctx.closed_loop) or (
                self.applies is not None and not self.applies(r, ctx)):
            return NAN
        return float(self.func(r, ctx))


#: Every registered metric by name, in registration order (the order of batch columns): the one
#: :class:`~ehservo.config.registry.Registry` mechanism, so a plugin's metrics (``--plugin``,
#: ``EHSERVO_PLUGINS``, entry points) are loaded before the first lookup, as for every other part.
METRICS: Registry[Metric] = Registry("metric", ("ehservo.analysis.metrics",))


def metric(name: str, unit: str, doc: str, applies: Applies | None = None,
           tracking: bool = False) -> Callable[[MetricFunc], MetricFunc]:
    """Register ``func(r, ctx) -> float`` as the scalar metric ``name`` in :data:`METRICS`.

    Parameters
    ----------
    name:
        Unique column name; registering it twice is an error (two definitions of one
        column would silently shadow each other).
    unit:
        SI unit of the value.
    doc:
        One line saying what is measured (becomes the column's documentation).
    applies:
        Predicate ``(r, ctx) -> bool``; where it is False the metric is NaN.
    tracking:
        True for a measure of tracking (NaN for open-loop runs, :attr:`Metric.tracking`).

    Returns
    -------
    The decorator; it returns the function unchanged.
    """

    def register(func: MetricFunc) -> MetricFunc:
        METRICS.add(name, Metric(name, unit, doc, func, applies, tracking))
        return func

    return register


def scalar_metrics(r: Result, ctx: RunContext) -> dict[str, float]:
    """Every registered metric of a run, by name (NaN where it does not apply)."""
    return {name: m(r, ctx) for name, m in METRICS.items()}


def metric_columns() -> tuple[tuple[str, str, str], ...]:
    """(name, unit, doc) of every registered metric, for tables that document their columns."""
    return tuple((m.name, m.unit, m.doc) for m in METRICS.values())


def _has(*names: str) -> Applies:
    """An ``applies`` predicate: the run logged every one of ``names``."""

    def applies(r: Result, ctx: RunContext) -> bool:
        return all(n in r for n in names)

    return applies


# --------------------------------------------------------------------------------------
# the metrics as functions (lists and dicts), then as registered scalars
# --------------------------------------------------------------------------------------
def rms_error(r: Result) -> float:
    """RMS of e1 over the whole run [m]."""
    e = e1(r)
    return float(np.sqrt(seq_sum(e * e) / e.size))


def max_abs_error(r: Result) -> float:
    """max ``|e1|`` [m]."""
    return float(np.max(abs_e1(r)))


def steady_state_errors(r: Result) -> list[dict[str, float]]:
    """Per rest window: mean and max ``|e1|`` [m] over its last half (after settling).

    The mean adds in time order (:func:`seq_sum`), as the in-kernel judge can.
    """
    e = abs_e1(r)
    out = []
    for w in rest_windows(r):
        i0, i1 = settled_span(w)
        seg = e[i0:i1]
        out.append({"t0": w.t0, "t1": w.t1, "mean_abs_e1": seq_sum(seg) / seg.size, "max_abs_e1": float(seg.max())})
    return out


def overshoots(r: Result) -> list[dict[str, float]]:
    """Per move: overshoot [m] beyond the move's target in the direction of motion, during the move and the next rest.

    The target is the reference in the rest window after the move (x_ref at its first
    sample), not x_ref at the last moving sample: a quintic is still ~4 nm short of its
    target one millisecond before the end, which would count as overshoot of a run that
    tracks perfectly. ``overshoot_pct`` is relative to the move's size ``|target − start|`` [%].
    """
    x = r["x"]
    out = []
    for mv, start, target, direction, i1 in overshoot_segments(r):
        seg = x[mv.i0 : i1]
        over = max(0.0, float(np.max(direction * (seg - target))))
        out.append(
            {
                "t0": mv.t0,
                "t1": mv.t1,
                "start": start,
                "target": target,
                "overshoot": over,
                "overshoot_pct": 100.0 * over / abs(target - start),
            }
        )
    return out


def overshoot_segments(r: Result) -> list[tuple[Window, float, float, float, int]]:
    """Per move with a direction: (move, start, target, direction ±1.0, end index) of its overshoot segment.

    The segment is samples [move.i0, end): the move and the rest window after it, up to the
    disturbance onset if the load steps in that window (an excursion under a new load is the
    recovery metrics' subject, ``peak_abs_e1_dist``, not an overshoot of the move). Only the
    reference and F_ext decide them, so the in-kernel judge (:mod:`ehservo.analysis.online`)
    plans them before the run.
    """
    xr = r["x_ref"]
    n = r.t.size
    rests = rest_windows(r, min_duration=0.0)
    onset = disturbance_onset_index(r)
    out = []
    for mv in moves(r):
        start = float(xr[max(mv.i0 - 1, 0)])
        target = float(xr[mv.i1] if mv.i1 < xr.size else xr[-1])
        direction = float(np.sign(target - start))
        if direction == 0:
            continue
        after = next((w for w in rests if w.i0 >= mv.i1), None)
        end = after.i1 if after is not None else n
        if onset is not None and mv.i0 < onset < end:
            end = onset
        out.append((mv, start, target, direction, end))
    return out


def sliding_surface_stats(r: Result, phi: float) -> dict[str, float]:
    """max ``|S|`` [m/s²] and the time [s] spent outside the boundary layer ``|S|`` <= φ [m/s²]."""
    S = np.abs(r["S"])
    return {"max_abs_S": float(np.max(S)), "time_outside_layer": float(np.count_nonzero(S > phi) * sample_step(r.t))}


def _max_abs_S_pre(r: Result) -> float:
    """max ``|S|`` [m/s²] before the disturbance onset (whole run without one); NaN if the onset is the first sample."""
    S = np.abs(r["S"])
    i_d = disturbance_onset_index(r)
    pre = S[:i_d] if i_d is not None else S
    return float(pre.max()) if pre.size else NAN


# the ``reason`` of a recovery_time record (one per outcome)
REASON_SETTLED_NO_EXCURSION = "|e1| never exceeded its pre-step level after the onset"
REASON_RECOVERED = "|e1| back below its pre-step level for good"
REASON_NOT_SETTLED = "not settled before the onset"
REASON_NEVER = "never recovered: |e1| still above its pre-step level at the end of the onset's rest window"


def recovery_time(
    r: Result, floor: float = RECOVERY_FLOOR, settle_limit: float = SS_LIMIT
) -> dict[str, Any] | None:
    """Disturbance recovery: time after the onset until ``|e1|`` is back below its pre-step level for good.

    The onset is the first sample i_d where F_ext departs from its initial value. The
    pre-step level is max ``|e1|`` over the n = round(PRE_STEP_WINDOW/dt) samples before i_d
    (never below ``floor``); "for good" means until the end of the rest window containing
    the onset (or the run).

    A recovery time is only meaningful for a run that was settled before the step and
    then came back: a run whose pre-step error is large "recovers" at once by any level
    (the old code reported 0 s for it), and one that never comes back has no recovery.

    Parameters
    ----------
    floor:
        Lowest pre-step level [m] (an error below an encoder count cannot be judged).
    settle_limit:
        A pre-step level above this [m] means "not settled before the onset"; default
        the claim threshold :data:`SS_LIMIT`.

    Returns
    -------
    None without a disturbance onset; otherwise a dict with ``onset`` [s], ``onset_index``,
    ``pre_step_level`` [m], ``pre_step_samples``, ``settle_limit`` [m],
    ``peak_abs_e1`` [m] (max ``|e1|`` from the onset to the end of its rest window),
    ``peak_abs_e1_after_onset`` [m] (to the end of the run), ``recovery_time`` [s]
    (0 if settled and ``|e1|`` never exceeded the level; inf if it never came back; NaN if
    not settled), ``time_below_level`` [s] (the same without the settle check: when ``|e1|``
    was back below the level for good, however large the level), ``settled`` and
    ``recovered`` (bool) and ``reason`` (str).
    """
    found = derived(r, ("recovery_time", floor, settle_limit), lambda: _compute_recovery(r, floor, settle_limit))
    return dict(found) if found is not None else None


def recovery_spans(r: Result) -> tuple[int, int, int] | None:
    """(onset i_d, first pre-step sample, end of the onset's rest window) [sample indices], or None.

    The pre-step level is judged on [first, i_d), the recovery on [i_d, end). Only the
    reference and F_ext decide them (the in-kernel judge plans them before the run).
    """
    i_d = disturbance_onset_index(r)
    if i_d is None:
        return None
    n = r.t.size
    end = next((w.i1 for w in rest_windows(r, min_duration=0.0) if w.i0 <= i_d < w.i1), n)
    return i_d, max(i_d - samples(PRE_STEP_WINDOW, r.t), 0), end


def pre_step_level(pre_max: float | None, floor: float) -> float:
    """The pre-step level [m]: max ``|e1|`` before the onset (None: no samples), never below ``floor``."""
    return max(pre_max if pre_max is not None else 0.0, floor)


def _compute_recovery(r: Result, floor: float, settle_limit: float) -> dict[str, Any] | None:
    spans = recovery_spans(r)
    if spans is None:
        return None
    i_d, i_pre, end = spans
    e = abs_e1(r)
    pre = e[i_pre:i_d]
    level = pre_step_level(float(pre.max()) if pre.size else None, floor)
    seg = e[i_d:end]
    above = np.flatnonzero(seg > level)
    return recovery_record(r.t, i_d, level, int(pre.size), float(seg.max()), int(above[-1]) if above.size else -1,
                           seg.size, float(e[i_d:].max()), settle_limit)


def recovery_record(t: FloatArray, i_d: int, level: float, pre_samples: int, peak: float, last_above: int,
                    seg_size: int, peak_after: float, settle_limit: float) -> dict[str, Any]:
    """The :func:`recovery_time` record from what the recovery segment gave (shared with the in-kernel judge).

    ``last_above`` is the index in the segment [i_d, end) of the last ``|e1|`` above ``level`` (-1: none).
    """
    settled = level <= settle_limit
    if last_above < 0:
        t_below, reason = 0.0, REASON_SETTLED_NO_EXCURSION
    elif last_above == seg_size - 1:
        t_below, reason = math.inf, REASON_NEVER
    else:
        t_below, reason = float(t[i_d + last_above + 1] - t[i_d]), REASON_RECOVERED
    t_rec = t_below if settled else NAN
    if not settled:
        reason = REASON_NOT_SETTLED
    return {
        "onset": float(t[i_d]),
        "onset_index": i_d,
        "pre_step_level": level,
        "pre_step_samples": pre_samples,
        "settle_limit": float(settle_limit),
        "peak_abs_e1": peak,
        "peak_abs_e1_after_onset": peak_after,
        "recovery_time": t_rec,
        "time_below_level": t_below,
        "settled": bool(settled),
        "recovered": bool(math.isfinite(t_rec)),
        "reason": reason,
    }


def control_stats(r: Result) -> dict[str, float]:
    """Control range [V] and total variation ``Σ|Δu|`` [V] (a chattering measure)."""
    u = r["u"]
    return {"u_min": float(u.min()), "u_max": float(u.max()), "u_total_variation": seq_sum(np.abs(np.diff(u)))}


def iae(r: Result) -> float:
    """``∫|e1|`` dt [m·s]."""
    return seq_trapezoid(abs_e1(r), r.t)


def itae(r: Result) -> float:
    """∫t·``|e1|`` dt [m·s²]."""
    return seq_trapezoid(r.t * abs_e1(r), r.t)


def _sat_signal(r: Result) -> FloatArray:
    """The command before saturation if logged, else the applied u (at exactly ±u_max when saturated)."""
    return np.asarray(r["u_cmd"] if "u_cmd" in r else r["u"], dtype=float)


def _has_rest(r: Result, ctx: RunContext) -> bool:
    return _has(*_REF)(r, ctx) and bool(rest_windows(r))


def _has_moves(r: Result, ctx: RunContext) -> bool:
    return _has(*_REF)(r, ctx) and bool(overshoots(r))


def _has_onset(r: Result, ctx: RunContext) -> bool:
    return _has(*_REF)(r, ctx) and disturbance_onset_index(r) is not None


def _has_layer(r: Result, ctx: RunContext) -> bool:
    return "S" in r and ctx.boundary_layer is not None


def _has_two_samples(r: Result, ctx: RunContext) -> bool:
    return "u" in r and r.t.size > 1 and r.t[-1] > r.t[0]


def _recovery(r: Result) -> dict[str, Any]:
    rec = recovery_time(r)
    assert rec is not None  # callers apply _has_onset
    return rec


@metric("rms_e1", "m", "RMS of e1 = x − x_ref over the run", applies=_has(*_ERR), tracking=True)
def _rms_e1(r: Result, ctx: RunContext) -> float:
    return rms_error(r)


@metric("max_abs_e1", "m", "max |e1|", applies=_has(*_ERR), tracking=True)
def _max_abs_e1(r: Result, ctx: RunContext) -> float:
    return max_abs_error(r)


@metric(
    "ss_mean_abs_e1", "m", "steady state: mean |e1| over the last half of the last rest window", applies=_has_rest,
    tracking=True,
)
def _ss_mean_abs_e1(r: Result, ctx: RunContext) -> float:
    return steady_state_errors(r)[-1]["mean_abs_e1"]


@metric(
    "ss_max_abs_e1", "m", "worst steady state: max |e1| over the last half of every rest window", applies=_has_rest,
    tracking=True,
)
def _ss_max_abs_e1(r: Result, ctx: RunContext) -> float:
    return max(w["max_abs_e1"] for w in steady_state_errors(r))


@metric("overshoot", "m", "largest overshoot beyond a move's target (claim 2)", applies=_has_moves, tracking=True)
def _overshoot(r: Result, ctx: RunContext) -> float:
    return max(o["overshoot"] for o in overshoots(r))


@metric("max_abs_S", "m/s^2", "max |S| of the sliding surface", applies=_has("S"))
def _max_abs_S(r: Result, ctx: RunContext) -> float:
    return float(np.max(np.abs(r["S"])))


@metric(
    "max_abs_S_pre", "m/s^2", "max |S| before the disturbance onset (the whole run without one)", applies=_has("S")
)
def _max_abs_S_pre_metric(r: Result, ctx: RunContext) -> float:
    return _max_abs_S_pre(r)


@metric("time_outside_layer", "s", "time with |S| > phi", applies=_has_layer)
def _time_outside_layer(r: Result, ctx: RunContext) -> float:
    assert ctx.boundary_layer is not None
    return sliding_surface_stats(r, ctx.boundary_layer)["time_outside_layer"]


@metric(
    "recovery_time", "s",
    "time after the disturbance onset until |e1| stays below its pre-step level (inf: never; NaN: not settled)",
    applies=_has_onset,
    tracking=True,
)
def _recovery_time(r: Result, ctx: RunContext) -> float:
    return float(_recovery(r)["recovery_time"])


@metric(
    "peak_abs_e1_dist", "m", "max |e1| from the disturbance onset to the end of its rest window", applies=_has_onset,
    tracking=True,
)
def _peak_abs_e1_dist(r: Result, ctx: RunContext) -> float:
    return float(_recovery(r)["peak_abs_e1"])


@metric("u_total_variation", "V", "sum |Δu| (chattering)", applies=_has("u"))
def _u_total_variation(r: Result, ctx: RunContext) -> float:
    return control_stats(r)["u_total_variation"]


@metric(
    "chattering", "V/s", "total variation of u per second of run, sum |Δu| / (t_end − t_0)", applies=_has_two_samples
)
def _chattering(r: Result, ctx: RunContext) -> float:
    return control_stats(r)["u_total_variation"] / float(r.t[-1] - r.t[0])


@metric("u_rms", "V", "RMS of the applied control u", applies=_has("u"))
def _u_rms(r: Result, ctx: RunContext) -> float:
    u = np.asarray(r["u"], dtype=float)
    return float(np.sqrt(seq_sum(u * u) / u.size))


@metric("iae", "m*s", "integral of |e1| dt (trapezoidal)", applies=_has(*_ERR), tracking=True)
def _iae(r: Result, ctx: RunContext) -> float:
    return iae(r)


@metric("itae", "m*s^2", "integral of t·|e1| dt (trapezoidal)", applies=_has(*_ERR), tracking=True)
def _itae(r: Result, ctx: RunContext) -> float:
    return itae(r)


@metric(
    "sat_fraction", "-", "fraction of samples with |u_cmd| >= u_max (|u| if u_cmd is not logged)", applies=_has("u")
)
def _sat_fraction(r: Result, ctx: RunContext) -> float:
    return float(np.mean(np.abs(_sat_signal(r)) >= ctx.limits.u_max))
