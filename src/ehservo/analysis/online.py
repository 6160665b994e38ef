"""A study row judged while the kernel runs: the metrics, flags and diagnostic columns without the full log.

Why: a Monte Carlo row needs ~40 numbers, but judging it afterwards needs the whole log
(~25 signals x 2501 rows), a :class:`~ehservo.sim.result.Result` around it and ~30 numpy
passes over it, in Python: as much time as the simulation itself once the plant step is
vectorised. Here the lanes kernel (:mod:`ehservo.sim.lanes`) hands every row it would log
(the same ``log_row``, into one scratch row) to :func:`ehservo.sim.judge.accumulate` (the
kernel half: the simulation layer compiles it), which keeps what the metrics need in a few
floats per lane.

One definition of every window: the rest windows, moves, overshoot segments, disturbance
onset and recovery spans depend on the reference and F_ext only, so :func:`plan_for`
computes them before the run with the metrics module's own functions, applied to the
reference on the log's grid (:class:`_RefView`); :func:`row_from` turns the accumulators into
the row with the metrics module's own record builders (``recovery_record``,
``pre_step_level``) and the diagnostics' own column map. The two checks that need a signal's
shape rather than a number (the limit cycle's spectrum) get the rows of the settled halves of
the rest windows, two signals (x, u), kept by the kernel, and run the diagnostics' own code.

Equal to the post-hoc row exactly, bit for bit (tested: ``tests/unit/test_online.py``): sums
are added in time order on both sides (:func:`ehservo.analysis.metrics.seq_sum`), maxima
propagate NaN as ``np.max``, counts are integers.

Used only when the registries hold exactly the metrics and diagnostics known here
(:data:`KNOWN_METRICS`, :data:`KNOWN_CODES`): a metric a user registers makes every row be
judged post-hoc again, never silently missing.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ehservo.analysis import diagnostics as D
from ehservo.analysis import metrics as M
from ehservo.analysis.context import RunContext
from ehservo.sim.judge import (  # the kernel half: layout and accumulate
    AFTER_MAX,
    END_N,
    F_LAST_SS,
    F_PRE_ONSET,
    F_PRE_STEP,
    F_RECOVERY,
    IAE,
    ITAE,
    LAST_ABOVE,
    LEVEL,
    MAXE,
    MAXS,
    MAXS_PRE,
    N_FIXED,
    NS_OUT,
    P_FLAGS,
    P_LC,
    P_MV,
    P_SS,
    PRE_MAX,
    PRE_N,
    SAT,
    SE2,
    SEG_MAX,
    SEG_N,
    SS_N,
    SS_SUM,
    SU2,
    TV,
    VV_N,
    XV_N,
    N,
)

if TYPE_CHECKING:
    from ehservo.analysis.claims import PassCriteria
    from ehservo.sim.result import Result

KNOWN_METRICS = ("rms_e1", "max_abs_e1", "ss_mean_abs_e1", "ss_max_abs_e1", "overshoot", "max_abs_S", "max_abs_S_pre",
                 "time_outside_layer", "recovery_time", "peak_abs_e1_dist", "u_total_variation", "chattering",
                 "u_rms", "iae", "itae", "sat_fraction")
KNOWN_CODES = ("reference_start", "reference_stroke", "end_stop", "saturation", "valve_travel", "valve_rate",
               "outside_layer", "limit_cycle")

class _RefView:
    """Signals on the log's grid, read by the metrics' and diagnostics' own functions as a Result is read."""

    def __init__(self, t: np.ndarray, signals: dict[str, np.ndarray]) -> None:
        self.t = t
        self._signals = signals
        self.derived_cache: dict[Any, Any] = {}
        self.meta: dict[str, Any] = {}

    def __contains__(self, name: object) -> bool:
        return name in self._signals

    def __getitem__(self, name: str) -> np.ndarray:
        return self._signals[name]


def _as_result(view: _RefView) -> Result:
    # the metrics and diagnostics read a Result only through t, [name], `in` and derived_cache
    return cast("Result", view)


#: signals a plan needs in the log (the paper plant and every law log them; else: judged post-hoc)
_NEEDED = ("x", "x_ref", "v_ref", "a_ref", "u", "F_ext")
_MAXIMA = (MAXE, MAXS, MAXS_PRE, PRE_MAX, SEG_MAX, AFTER_MAX)


@dataclasses.dataclass(frozen=True)
class Plan:
    """What the kernel needs to judge the rows of one prepared run, decided before it runs (module docstring)."""

    ref: _RefView
    names: frozenset[str]
    cols: np.ndarray
    plan: np.ndarray
    mv: np.ndarray
    n_ss: int
    lc_rows: np.ndarray
    onset: int | None

    @property
    def n_rows(self) -> int:
        return int(self.plan.shape[0])

    @property
    def n_acc(self) -> int:
        return N_FIXED + self.n_ss + self.mv.shape[0]

    def initial(self, n_lanes: int) -> np.ndarray:
        """Fresh accumulators for ``n_lanes`` lanes."""
        acc = np.zeros((n_lanes, self.n_acc))
        acc[:, list(_MAXIMA)] = -math.inf
        acc[:, N_FIXED:] = -math.inf
        acc[:, LAST_ABOVE] = -1.0
        return acc

    def constants(self, ctx: RunContext) -> np.ndarray:
        """One lane's limits, in the order :func:`accumulate` reads them."""
        lim = ctx.limits
        phi = ctx.boundary_layer if ctx.boundary_layer is not None else math.inf
        return np.array([lim.u_max, phi, lim.x_min, lim.x_max, lim.xv_max * (1.0 - D.VALVE_RTOL),
                         lim.xv_rate_max * (1.0 - D.VALVE_RTOL), M.RECOVERY_FLOOR])


def supported() -> bool:
    """Whether the registries hold exactly what :func:`row_from` computes (else rows are judged post-hoc)."""
    return tuple(M.METRICS) == KNOWN_METRICS and tuple(D.CODES) == KNOWN_CODES and tuple(
        c.__name__ for c in D._CHECKS) == tuple(f"_{c}" for c in KNOWN_CODES)


def plan_of(run: Any) -> Plan | None:
    """The plan of a prepared run (:class:`~ehservo.sim.engine.PreparedRun`), or None (judge post-hoc)."""
    return plan_for(run.columns, run.ref, run.f_ext, run.n_rows, run.log_every, run.n_sub, run.h)


def plan_for(columns: tuple[tuple[str, str], ...], ref: np.ndarray, f_ext: np.ndarray, n_rows: int, log_every: int,
             n_sub: int, h: float) -> Plan | None:
    """The plan of a prepared run's rows (None: judge post-hoc; see :func:`supported`)."""
    names = [c for c, _ in columns]
    if not supported() or any(s not in names for s in _NEEDED) or names[:4] != ["t", "x_ref", "v_ref", "a_ref"]:
        return None
    i = np.arange(n_rows) * log_every  # the integration step of each logged row, as the kernel logs it
    t = i * h
    k = i // n_sub
    view = _RefView(t, {"x_ref": ref[k, 0], "v_ref": ref[k, 1], "a_ref": ref[k, 2], "F_ext": f_ext[i]})
    plan = np.full((n_rows, 4), -1, dtype=np.int64)
    plan[:, P_FLAGS] = 0
    windows = M.rest_windows(_as_result(view))
    lc_rows = []
    for w_index, w in enumerate(windows):
        i0, i1 = M.settled_span(w)
        plan[i0:i1, P_SS] = w_index
        lc_rows.append(np.arange(i0, i1))
        if w_index == len(windows) - 1:
            plan[i0:i1, P_FLAGS] |= F_LAST_SS
    rows = np.concatenate(lc_rows) if lc_rows else np.zeros(0, dtype=np.int64)
    plan[rows, P_LC] = np.arange(rows.size)
    segments = M.overshoot_segments(_as_result(view))
    mv = np.zeros((len(segments), 3))
    for j, (move, _start, target, direction, end) in enumerate(segments):
        if np.any(plan[move.i0:end, P_MV] >= 0):
            return None  # overlapping segments: never with a reference of moves and rests
        plan[move.i0:end, P_MV] = j
        mv[j] = (direction, target, N_FIXED + len(windows) + j)
    spans = M.recovery_spans(_as_result(view))
    onset = None
    if spans is None:
        plan[:, P_FLAGS] |= F_PRE_ONSET
    else:
        onset, i_pre, end = spans
        plan[:onset, P_FLAGS] |= F_PRE_ONSET
        plan[i_pre:onset, P_FLAGS] |= F_PRE_STEP
        plan[onset:end, P_FLAGS] |= F_RECOVERY
    cols = np.array([names.index(c) if c in names else -1
                     for c in ("x", "x_ref", "u", "u_cmd" if "u_cmd" in names else "u", "S", "x_v", "v_v")],
                    dtype=np.int64)
    return Plan(view, frozenset(names), cols, plan, mv, len(windows), rows.astype(np.int64), onset)


def _fired(code: str, value: float) -> D.Diagnostic:
    return D.Diagnostic(code, D.WARNING, "", value=value)


def row_from(acc: np.ndarray, lc: np.ndarray, plan: Plan, ctx: RunContext,
             criteria: PassCriteria) -> tuple[dict[str, float], dict[str, Any] | None]:
    """(metrics by name, the recovery record at ``criteria.ss_limit``), and the diagnostic columns in the first.

    Equal to ``scalar_metrics``/``diagnose`` of the logged run (module docstring); the caller adds the flags.
    """
    n = int(acc[N])
    if n != plan.n_rows:
        raise RuntimeError(f"the kernel judged {n} rows of {plan.n_rows}")
    t = plan.ref.t
    names = plan.names
    out = {name: math.nan for name in KNOWN_METRICS}
    dt = M.sample_step(t)
    out["rms_e1"] = float(np.sqrt(acc[SE2] / n))
    out["max_abs_e1"] = float(acc[MAXE])
    ss = [float(acc[N_FIXED + w]) for w in range(plan.n_ss)]
    if ss:
        out["ss_mean_abs_e1"] = float(acc[SS_SUM]) / float(acc[SS_N])
        out["ss_max_abs_e1"] = max(ss)
    overs = [max(0.0, float(acc[int(s)])) for s in plan.mv[:, 2]]
    if overs:
        out["overshoot"] = max(overs)
    has_S = "S" in names
    phi = ctx.boundary_layer
    if has_S:
        out["max_abs_S"] = float(acc[MAXS])
        out["max_abs_S_pre"] = math.nan if plan.onset == 0 else float(acc[MAXS_PRE])
        if phi is not None:
            out["time_outside_layer"] = float(int(acc[NS_OUT]) * dt)
    rec = rec_flags = None
    if plan.onset is not None:
        args = (t, plan.onset, float(acc[LEVEL]), int(acc[PRE_N]), float(acc[SEG_MAX]), int(acc[LAST_ABOVE]),
                int(acc[SEG_N]), float(acc[AFTER_MAX]))
        rec = M.recovery_record(*args, M.SS_LIMIT)
        rec_flags = M.recovery_record(*args, criteria.ss_limit)
        out["recovery_time"] = float(rec["recovery_time"])
        out["peak_abs_e1_dist"] = float(rec["peak_abs_e1"])
    out["u_total_variation"] = float(acc[TV])
    if n > 1 and t[-1] > t[0]:
        out["chattering"] = float(acc[TV]) / float(t[-1] - t[0])
    out["u_rms"] = float(np.sqrt(acc[SU2] / n))
    out["iae"] = float(acc[IAE])
    out["itae"] = float(acc[ITAE])
    out["sat_fraction"] = float(acc[SAT] / n)
    if not ctx.closed_loop:
        for name in KNOWN_METRICS:
            if M.METRICS[name].tracking:
                out[name] = math.nan
    # diagnostics: the reference's own checks on the reference, counts for the rest, the limit cycle on its rows
    diags = D._reference_start(_as_result(plan.ref), ctx) + D._reference_stroke(_as_result(plan.ref), ctx)
    if acc[END_N] > 0:
        diags.append(_fired("end_stop", float(int(acc[END_N]) * dt)))
    if acc[SAT] / n > D.SAT_REPORT_FRACTION:
        diags.append(_fired("saturation", float(acc[SAT] / n)))
    if "x_v" in names and acc[XV_N] > 0:
        diags.append(_fired("valve_travel", float(int(acc[XV_N]) * dt)))
    if "v_v" in names and acc[VV_N] > 0:
        diags.append(_fired("valve_rate", float(int(acc[VV_N]) * dt)))
    if has_S and phi is not None and acc[NS_OUT] > 0:
        diags.append(_fired("outside_layer", float(int(acc[NS_OUT]) * dt)))
    x = np.full(n, math.nan)
    u = np.full(n, math.nan)
    x[plan.lc_rows] = lc[:, 0]
    u[plan.lc_rows] = lc[:, 1]
    shapes = _RefView(t, {**plan.ref._signals, "x": x, "u": u})
    diags += D._limit_cycle(_as_result(shapes), ctx)
    out.update(D.diagnostic_columns(diags))
    return out, rec_flags
