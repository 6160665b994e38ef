"""The kernel's half of judging a study row while it runs: per-lane accumulators of the logged rows.

The lanes kernel (:mod:`ehservo.sim.lanes`) hands every row it would log to
:func:`accumulate`, which folds it into a few floats per lane; what the rows mean (the
windows, the metrics, the diagnostics) is the analysis layer's, in
:mod:`ehservo.analysis.online`, which plans a run before it starts and turns the
accumulators into the row afterwards. Here only the layout and the arithmetic, so the
simulation layer compiles it into its kernels without importing the analysis.

The sums add in time order and the maxima propagate NaN as ``np.max`` does: a row
judged here equals the same run judged afterwards bit for bit (``tests/unit/test_online.py``).
"""

from __future__ import annotations

from typing import Any

from ehservo._jit import jit

# accumulator slots (per lane)
N, SE2, MAXE, SU2, TV, UPREV, IAE, ITAE, TPREV, AEPREV, YPREV, SAT, MAXS, MAXS_PRE, NS_OUT, PRE_MAX, PRE_N, SEG_MAX, \
    SEG_N, LAST_ABOVE, LEVEL, AFTER_MAX, END_N, XV_N, VV_N, SS_SUM, SS_N = range(27)
N_FIXED = 27
# columns of a row (-1: not logged)
C_X, C_XREF, C_U, C_SAT, C_S, C_XV, C_VV = range(7)
# per-lane constants
K_UMAX, K_PHI, K_XMIN, K_XMAX, K_XV, K_VV, K_FLOOR = range(7)
# per-row plan: steady-state window, overshoot segment, limit-cycle slot, flags
P_SS, P_MV, P_LC, P_FLAGS = range(4)
F_PRE_ONSET, F_PRE_STEP, F_RECOVERY, F_LAST_SS = 1, 2, 4, 8


@jit
def _max(m: float, a: float) -> float:
    # np.max semantics: a NaN anywhere makes the maximum NaN
    return a if (a > m or a != a) else m


@jit
def accumulate(acc: Any, r: int, row: Any, cols: Any, k: Any, plan: Any, mv: Any, lc: Any) -> None:
    """Fold logged row ``r`` (its values as ``log_row`` wrote them) into one lane's accumulators."""
    t = row[0]
    n = acc[N]
    pr = plan[r]
    flags = pr[P_FLAGS]
    if cols[C_X] >= 0 and cols[C_XREF] >= 0:
        x = row[cols[C_X]]
        e = x - row[cols[C_XREF]]
        ae = abs(e)
        acc[SE2] += e * e
        acc[MAXE] = _max(acc[MAXE], ae)
        y = t * ae
        if n > 0:
            d = t - acc[TPREV]
            acc[IAE] += d * (ae + acc[AEPREV]) / 2.0
            acc[ITAE] += d * (y + acc[YPREV]) / 2.0
        acc[AEPREV] = ae
        acc[YPREV] = y
        if pr[P_SS] >= 0:
            acc[N_FIXED + pr[P_SS]] = _max(acc[N_FIXED + pr[P_SS]], ae)
        if flags & F_LAST_SS:  # the settled half of the last rest window, added in time order as seq_sum
            acc[SS_SUM] += ae
            acc[SS_N] += 1.0
        if pr[P_MV] >= 0:
            j = pr[P_MV]  # mv[j] = (direction, target, accumulator slot)
            slot = int(mv[j, 2])
            acc[slot] = _max(acc[slot], mv[j, 0] * (x - mv[j, 1]))
        if flags & F_PRE_STEP:
            acc[PRE_MAX] = _max(acc[PRE_MAX], ae)
            acc[PRE_N] += 1.0
        if flags & F_RECOVERY:
            if acc[SEG_N] == 0.0:
                acc[LEVEL] = max(acc[PRE_MAX] if acc[PRE_N] > 0.0 else 0.0, k[K_FLOOR])
            acc[SEG_MAX] = _max(acc[SEG_MAX], ae)
            if ae > acc[LEVEL]:
                acc[LAST_ABOVE] = acc[SEG_N]
            acc[SEG_N] += 1.0
        if not flags & F_PRE_ONSET:
            acc[AFTER_MAX] = _max(acc[AFTER_MAX], ae)
        if x > k[K_XMAX] or x < k[K_XMIN]:
            acc[END_N] += 1.0
        if pr[P_LC] >= 0:
            lc[pr[P_LC], 0] = x
    if cols[C_U] >= 0:
        u = row[cols[C_U]]
        acc[SU2] += u * u
        if n > 0:
            acc[TV] += abs(u - acc[UPREV])
        acc[UPREV] = u
        if pr[P_LC] >= 0:
            lc[pr[P_LC], 1] = u
    if cols[C_SAT] >= 0 and abs(row[cols[C_SAT]]) >= k[K_UMAX]:
        acc[SAT] += 1.0
    if cols[C_S] >= 0:
        aS = abs(row[cols[C_S]])
        acc[MAXS] = _max(acc[MAXS], aS)
        if flags & F_PRE_ONSET:
            acc[MAXS_PRE] = _max(acc[MAXS_PRE], aS)
        if aS > k[K_PHI]:
            acc[NS_OUT] += 1.0
    if cols[C_XV] >= 0 and abs(row[cols[C_XV]]) >= k[K_XV]:
        acc[XV_N] += 1.0
    if cols[C_VV] >= 0 and abs(row[cols[C_VV]]) >= k[K_VV]:
        acc[VV_N] += 1.0
    acc[TPREV] = t
    acc[N] = n + 1.0
