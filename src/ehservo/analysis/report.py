"""The report of one run: its metrics with their units, the windows they look at, and its diagnostics.

What ``ehservo run`` writes into ``run.json`` and ``ehservo paper`` into each run's
``metrics.json``. One definition per number: every scalar is a registered metric
(:data:`~ehservo.analysis.metrics.METRICS`, the same columns as ``compare``, the studies and
the dashboard) under ``metrics``, with its unit under ``metric_units``; the per-window
records (steady state per rest window, overshoot per move, the recovery record) only
break those scalars down, under their own keys, never repeating a scalar under another name.

Above both :mod:`~ehservo.analysis.metrics` and :mod:`~ehservo.analysis.diagnostics`
(the report needs both; neither needs it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from ehservo.analysis.context import RunContext
from ehservo.analysis.diagnostics import diagnose, worst_severity
from ehservo.analysis.metrics import METRICS, overshoots, recovery_time, scalar_metrics, steady_state_errors
from ehservo.analysis.windows import disturbance_onset_index, moves, rest_windows

if TYPE_CHECKING:
    from ehservo.sim.result import Result

__all__ = ["TIME_DIGITS", "clean_time", "summary"]

#: Times in a report are rounded to this many significant digits. A sample time is k·h
#: in binary floating point (0.7000000000000001 for k = 700, h = 1e-3); 12 digits show the
#: grid's instant and stay far finer than any step (1 ns at 1000 s).
TIME_DIGITS = 12
#: keys whose values are instants or durations [s] (rounded by :func:`clean_time`)
_TIME_KEYS = frozenset({"t0", "t1", "onset", "recovery_time", "time_below_level", "t_first", "time_outside_layer"})
_REF = ("x", "x_ref", "v_ref", "a_ref")  # signals the rest windows and moves need


def clean_time(t: float) -> float:
    """An instant or duration [s] to :data:`TIME_DIGITS` significant digits (inf and NaN unchanged)."""
    return float(f"{t:.{TIME_DIGITS}g}") if math.isfinite(t) else t


def _clean(obj: Any, key: str | None = None) -> Any:
    if isinstance(obj, Mapping):
        return {k: _clean(v, k) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v, key) for v in obj]
    if key in _TIME_KEYS and isinstance(obj, float):
        return clean_time(obj)
    return obj


def summary(r: Result, ctx: RunContext) -> dict[str, Any]:
    """The report of one run as a JSON-ready dict (SI units; the run's status is in its ``meta``).

    Keys:

    - ``loop``: ``"closed"`` or ``"open"`` (an open-loop run gets no tracking metrics, no
      steady state, overshoot or recovery, and no limit-cycle or reference diagnostics);
    - ``metrics``: every registered scalar that applies (NaN ones left out), and
      ``metric_units``: the unit of each; ``u_range``: [min, max] of the applied u [V];
    - closed loop with a reference: ``rest_windows`` and ``moves`` ([t0, t1] [s]),
      ``steady_state_per_rest`` (per rest window: mean and max ``|e1|`` [m] over its last half; the
      metrics ``ss_mean_abs_e1`` is the last window's mean, ``ss_max_abs_e1`` the worst
      max), ``overshoot_per_move`` ([m] and % of the move), ``disturbance`` (with a load
      step: the recovery record of :func:`~ehservo.analysis.metrics.recovery_time`);
    - with a sliding surface S: ``sliding``: ``phi`` [m/s²] and ``in_layer`` (max ``|S|`` before
      the onset <= φ) when the controller has a boundary layer;
    - ``diagnostics`` (:meth:`~ehservo.analysis.diagnostics.Diagnostic.to_dict` each) and
      ``worst_severity``.

    Times are rounded to :data:`TIME_DIGITS` significant digits (:func:`clean_time`).
    Non-finite values stay floats (inf, NaN); :func:`ehservo.sim.result.to_jsonable` maps
    them to null when saving.
    """
    scalars = scalar_metrics(r, ctx)
    metrics = {k: v for k, v in scalars.items() if not (isinstance(v, float) and math.isnan(v))}
    out: dict[str, Any] = {
        "loop": "closed" if ctx.closed_loop else "open",
        "metrics": metrics,
        "metric_units": {k: METRICS[k].unit for k in metrics},
    }
    if r.t.size and "u" in r:
        out["u_range"] = [float(r["u"].min()), float(r["u"].max())]  # [V], the applied control
    if ctx.closed_loop and r.t.size and all(n in r for n in _REF):
        out["rest_windows"] = [[w.t0, w.t1] for w in rest_windows(r)]
        out["moves"] = [[w.t0, w.t1] for w in moves(r)]
        out["steady_state_per_rest"] = steady_state_errors(r)
        out["overshoot_per_move"] = overshoots(r)
        if disturbance_onset_index(r) is not None:
            out["disturbance"] = recovery_time(r)
    if r.t.size and "S" in r and ctx.boundary_layer is not None and "max_abs_S_pre" in metrics:
        out["sliding"] = {"phi": float(ctx.boundary_layer),
                          "in_layer": bool(metrics["max_abs_S_pre"] <= ctx.boundary_layer)}
    diags = diagnose(r, ctx)
    out["diagnostics"] = [d.to_dict() for d in diags]
    out["worst_severity"] = worst_severity(diags)
    cleaned: dict[str, Any] = _clean(out)
    for name in ("rest_windows", "moves"):
        if name in cleaned:
            cleaned[name] = [[clean_time(a), clean_time(b)] for a, b in cleaned[name]]
    return cleaned
