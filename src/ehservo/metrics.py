"""Performance metrics: pure functions of a :class:`~ehservo.result.Result`.

All errors are e1 = x − x_ref [m] (the paper's sign). Rest windows are the spans where
the reference is at rest (ẋ_d = ẍ_d = 0), moves the spans between them; the metrics of
paper-notes §5 are defined on those windows.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ehservo.result import Result

REST_TOL = 1e-12  # |ẋ_d|, |ẍ_d| below this count as "reference at rest" (exact zeros of the polynomials)
SETTLE_FRACTION = 0.5  # steady state = the last half of each rest window
RECOVERY_FLOOR = 1e-6  # m: recovery threshold never below 1 µm (a fine encoder count)
PRE_STEP_WINDOW = 0.1  # s: the pre-step error level is the max |e1| over this long before the step


@dataclasses.dataclass(frozen=True)
class Window:
    """A time span [t0, t1] [s] given by sample indices [i0, i1)."""

    i0: int
    i1: int
    t0: float
    t1: float


def _e1(r: Result) -> np.ndarray:
    return r["x"] - r["x_ref"]


def _spans(mask: np.ndarray, t: np.ndarray) -> list[Window]:
    """Maximal runs of True in ``mask`` as windows (vectorised: batch runs call this per run)."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return [Window(int(i), int(j), float(t[i]), float(t[j - 1])) for i, j in zip(starts, ends)]


def rest_windows(r: Result, min_duration: float = 0.05) -> list[Window]:
    """Spans at least ``min_duration`` [s] long where the reference is at rest."""
    rest = (np.abs(r["v_ref"]) <= REST_TOL) & (np.abs(r["a_ref"]) <= REST_TOL)
    return [w for w in _spans(rest, r.t) if w.t1 - w.t0 >= min_duration]


def moves(r: Result) -> list[Window]:
    """Spans where the reference moves."""
    rest = (np.abs(r["v_ref"]) <= REST_TOL) & (np.abs(r["a_ref"]) <= REST_TOL)
    return _spans(~rest, r.t)


def rms_error(r: Result) -> float:
    """RMS of e1 over the whole run [m]."""
    return float(np.sqrt(np.mean(_e1(r) ** 2)))


def max_abs_error(r: Result) -> float:
    """max |e1| [m]."""
    return float(np.max(np.abs(_e1(r))))


def steady_state_errors(r: Result) -> list[dict[str, float]]:
    """Per rest window: mean and max |e1| [m] over its last half (after settling)."""
    e = np.abs(_e1(r))
    out = []
    for w in rest_windows(r):
        i0 = w.i0 + int((w.i1 - w.i0) * (1 - SETTLE_FRACTION))
        seg = e[i0 : w.i1]
        out.append({"t0": w.t0, "t1": w.t1, "mean_abs_e1": float(seg.mean()), "max_abs_e1": float(seg.max())})
    return out


def overshoots(r: Result) -> list[dict[str, float]]:
    """Per move: overshoot beyond the target in the direction of motion [m], during the following rest."""
    x, xr = r["x"], r["x_ref"]
    rests = rest_windows(r, min_duration=0.0)
    out = []
    for mv in moves(r):
        start, target = float(xr[max(mv.i0 - 1, 0)]), float(xr[mv.i1 - 1])
        direction = np.sign(target - start)
        if direction == 0:
            continue
        after = next((w for w in rests if w.i0 >= mv.i1 - 1), None)
        i1 = after.i1 if after is not None else x.size
        seg = x[mv.i0 : i1]
        over = max(0.0, float(np.max(direction * (seg - target))))
        out.append(
            {"t0": mv.t0, "t1": mv.t1, "overshoot": over, "overshoot_pct": 100.0 * over / abs(target - start)}
        )
    return out


def sliding_surface_stats(r: Result, phi: float) -> dict[str, float]:
    """max |S| [m/s²] and the time [s] spent outside the boundary layer |S| <= φ."""
    S = r["S"]
    dt = float(np.median(np.diff(r.t))) if r.t.size > 1 else 0.0
    return {"max_abs_S": float(np.max(np.abs(S))), "time_outside_layer": float(np.sum(np.abs(S) > phi) * dt)}


def disturbance_onset(r: Result) -> float | None:
    """First time [s] the external force departs from its initial value, or None."""
    F = r["F_ext"]
    idx = np.nonzero(np.abs(F - F[0]) > 0)[0]
    return float(r.t[idx[0]]) if idx.size else None


def recovery_time(r: Result, floor: float = RECOVERY_FLOOR) -> dict[str, float] | None:
    """Disturbance recovery: time after the onset until |e1| is back below its pre-step level for good.

    The pre-step level is max |e1| over the ``PRE_STEP_WINDOW`` before the onset (never
    below ``floor``); "for good" means until the end of the rest window containing the
    onset (or the run). Returns None without a disturbance; ``recovery_time`` = inf if
    the error never returns.
    """
    t_d = disturbance_onset(r)
    if t_d is None:
        return None
    t = r.t
    e = np.abs(_e1(r))
    pre = (t >= t_d - PRE_STEP_WINDOW) & (t < t_d)
    level = max(float(e[pre].max()) if pre.any() else 0.0, floor)
    end = t.size
    for w in rest_windows(r, min_duration=0.0):
        if w.i0 <= np.searchsorted(t, t_d) < w.i1:
            end = w.i1
    i_d = int(np.searchsorted(t, t_d))
    seg = e[i_d:end]
    above = np.nonzero(seg > level)[0]
    if above.size == 0:
        t_rec = 0.0
    elif above[-1] == seg.size - 1:
        t_rec = float("inf")
    else:
        t_rec = float(t[i_d + above[-1] + 1] - t_d)
    return {
        "onset": t_d,
        "pre_step_level": level,
        "peak_abs_e1": float(seg.max()),
        "recovery_time": t_rec,
    }


def control_stats(r: Result) -> dict[str, float]:
    """Control range [V] and total variation Σ|Δu| [V] (a chattering measure)."""
    u = r["u"]
    return {"u_min": float(u.min()), "u_max": float(u.max()), "u_total_variation": float(np.sum(np.abs(np.diff(u))))}


def iae(r: Result) -> float:
    """∫|e1| dt [m·s]."""
    return float(np.trapezoid(np.abs(_e1(r)), r.t))


def itae(r: Result) -> float:
    """∫t·|e1| dt [m·s²]."""
    return float(np.trapezoid(r.t * np.abs(_e1(r)), r.t))


def summary(r: Result, scenario: Any = None) -> dict[str, Any]:
    """Every metric that applies to this result, as a JSON-ready dict (SI units)."""
    out: dict[str, Any] = {
        "status": r.meta.get("status"),
        "rms_e1": rms_error(r),
        "max_abs_e1": max_abs_error(r),
        "iae": iae(r),
        "itae": itae(r),
        "steady_state": steady_state_errors(r),
        "overshoot": overshoots(r),
        **control_stats(r),
    }
    if "S" in r:
        phi = None
        if scenario is not None:
            from ehservo.controllers.smc import SMCConfig

            law = scenario.controller.law(SMCConfig)
            phi = law.phi if law is not None else None
        if phi is None:
            from ehservo.controllers.smc import SMCConfig

            phi = float(r.meta.get("config", {}).get("controller", {}).get("phi", SMCConfig().phi))
        out["sliding"] = sliding_surface_stats(r, phi)
    rec = recovery_time(r)
    if rec is not None:
        out["disturbance"] = rec
    return out
