"""Compiled fuzzy inference: Mamdani with exact defuzzification, and Sugeno.

The array form the kernels run on, and the operator codes, are in
:mod:`ehservo.fuzzy.compiled`.

Why the defuzzifier is hand-written
-----------------------------------
Fuzzy libraries (scikit-fuzzy, simpful, MATLAB's toolbox) defuzzify by sampling the
output universe on a grid and summing. The result then depends on the grid resolution
(error ~ dx² for the centroid, ~ dx for the mean of maximum), and the cost grows with
it: a 1e-6-accurate centroid needs thousands of samples per call, i.e. milliseconds,
while the controller calls the fuzzy block once per sample inside a compiled loop that
runs ~1e3–1e5 samples per simulated second, for thousands of Monte Carlo runs. With
piecewise-linear output sets the integrals are available in closed form, so we compute
them exactly, in a few hundred floating-point operations and no allocation.

The algorithm
-------------
After implication each rule's output set is piecewise linear: clipping (``min``) adds at
most one break where the set crosses the clip level on each linear piece, scaling
(``product``) adds none. The aggregate (``max``, or the bounded sum ``min(1, Σ)``) of
piecewise-linear functions is piecewise linear, with breaks at

1. the breakpoints of all output sets (their union is precomputed at compile time,
   together with the exact one-sided values of every set on each side of every
   breakpoint, so vertical edges are exact),
2. the clip-level crossings,
3. for ``max``: the points where the upper envelope switches from one implied set to
   another (pairwise intersections of the sets on top); for the bounded sum: the
   crossings of the sum with 1.

:func:`aggregate_pieces` walks the output universe and writes the aggregate as a list of
linear pieces ``(y0, y1, m0, m1)``. On a linear piece the integrals are exact:
``∫μ = h(m0 + m1)/2`` and ``∫yμ = h(m0(2y0 + y1) + m1(y0 + 2y1))/6``, which gives the
centroid. The cumulative area is quadratic on a piece, so the bisector is the root of a
quadratic on the piece holding half the area. The mean of maximum averages the plateaus
at the maximum height (or the isolated points where it is reached, if there is no
plateau). Moments are taken about the universe midpoint, so an off-origin universe
loses no digits.

Conventions
-----------
* Inputs are clipped to their universe; a NaN input gives a NaN output (the engine's
  divergence check then sees it rather than a silently plausible number).
* If no rule fires (aggregate area 0), the output is ``compiled.default``, which
  :class:`~ehservo.fuzzy.system.MamdaniSystem` sets to the output universe midpoint
  unless told otherwise.
* The bisector of an aggregate with a zero-membership gap exactly at half the area is
  the midpoint of the gap (so odd-symmetric systems stay odd-symmetric).
* The mean of maximum treats values within ``MOM_RTOL·height`` of the height as maximal
  (rounding in the last bits must not split a plateau).

Performance notes
-----------------
Measured on the paper system: ~0.4 µs per :func:`infer2` called from a compiled loop,
of which fuzzification and rules ~50 ns, building the pieces ~190 ns, integrating ~60 ns.

* numba reference-counts every array it takes out of a tuple to pass to a call it does
  not inline. The compiled system is therefore three flat arrays (tables, int tables,
  scratch) with integer offsets instead of one array per table (that cost 0.9 µs per
  call), and the inference is a few stages each called once per inference.
* Divisions are written ``np.divide(a, b)`` rather than ``a / b``: Python-semantics
  division may raise ``ZeroDivisionError``, which puts an exception path (and more
  reference counting) around every call; measured 85 ns vs 12 ns for the fuzzifier of
  the paper system. Every division is guarded anyway, so nothing is lost. The kernels
  never raise: bad input gives NaN.
* All scratch lives in ``compiled.fwork`` (sized at compile time), so :func:`infer` and
  :func:`infer2` allocate nothing. The kernels release the GIL; one
  :class:`CompiledMamdani` must therefore not be used by two threads at the same time
  (:func:`fresh_workspace` makes an independent copy cheaply).
"""

from __future__ import annotations

import math

import numpy as np

from ehservo._jit import jit

# The codes and sizes are re-exported: the C port's @NAME@ tokens are read from this module.
from ehservo.fuzzy.compiled import (  # noqa: F401
    _SIXTH,
    AGG_MAX,
    AGG_SUM,
    AGGREGATION_CODES,
    AND_CODES,
    AND_MIN,
    AND_PRODUCT,
    ANTE_ANY,
    BISECT_RTOL,
    CONN_AND,
    CONN_OR,
    DEFUZZ_BISECTOR,
    DEFUZZ_CENTROID,
    DEFUZZ_CODES,
    DEFUZZ_MOM,
    DEFUZZ_WTAVER,
    DEFUZZ_WTSUM,
    IMPL_MIN,
    IMPL_PRODUCT,
    IMPLICATION_CODES,
    MOM_RTOL,
    N_MF_PAR,
    N_PIECE,
    NOT_BASE,
    OR_CODES,
    OR_MAX,
    OR_PROBOR,
    SUGENO_DEFUZZ_CODES,
    CompiledMamdani,
    FloatArray,
    IntArray,
    fresh_workspace,
    max_pieces,
    pack,
    tables,
)
from ehservo.fuzzy.membership import mf_value

# --------------------------------------------------------------------------- stages


@jit
def fire(c: CompiledMamdani) -> None:
    """Fuzzify the clipped inputs (every kind of :func:`~ehservo.fuzzy.membership.mf_value`) and combine the
    rule strengths into the slots (AND/OR per rule, NOT as ``1 − μ``, times the weight)."""
    ftab = c.ftab
    itab = c.itab
    fw = c.fwork
    n_in = c.n_inputs
    nt = c.max_terms
    for i in range(n_in):
        xi = min(max(fw[c.w_x + i], ftab[c.f_universe + 2 * i]), ftab[c.f_universe + 2 * i + 1])
        for t in range(nt):
            kind = itab[c.i_kind + i * nt + t]
            if kind >= 0:
                p = c.f_par + (i * nt + t) * N_MF_PAR
                fw[c.w_mu + i * nt + t] = mf_value(kind, ftab[p], ftab[p + 1], ftab[p + 2], ftab[p + 3], xi)
    for s in range(c.n_slots):
        fw[c.w_strength + s] = 0.0
    for r in range(c.n_rules):
        conj = itab[c.i_conn + r] == CONN_AND
        st = 1.0 if conj else 0.0
        for i in range(n_in):
            t = itab[c.i_ante + r * n_in + i]
            if t == ANTE_ANY:
                continue
            if t >= 0:
                m = fw[c.w_mu + i * nt + t]
            else:
                m = 1.0 - fw[c.w_mu + i * nt + (NOT_BASE - t)]  # NOT: Zadeh's complement
            if conj:
                if c.and_op == AND_MIN:
                    st = min(st, m)
                else:
                    st *= m
            elif c.or_op == OR_MAX:
                st = max(st, m)
            else:
                st = st + m - st * m  # probor
        st *= ftab[c.f_weight + r]
        s = c.w_strength + itab[c.i_slot + r]
        if c.aggregation == AGG_MAX:
            fw[s] = max(fw[s], st)
        else:
            fw[s] += st


@jit
def aggregate_pieces(c: CompiledMamdani) -> int:
    """Write the aggregate output set as linear pieces at ``w_pieces``; return their number.

    Pieces come in increasing ``y``, have positive width, and together cover every part
    of the universe where the aggregate is non-zero (zero stretches are omitted).
    """
    ftab = c.ftab
    itab = c.itab
    fw = c.fwork
    clip = c.implication == IMPL_MIN
    n_out = c.n_out_terms
    ws0 = c.w_strength
    fp = c.w_fp
    fq = c.w_fq
    sub = c.w_sub
    lw = c.w_lw
    l0 = c.w_l0
    l1 = c.w_l1
    pc = c.w_pieces
    n = 0
    for j in range(c.n_bp - 1):
        y0 = ftab[c.f_bp + j]
        y1 = ftab[c.f_bp + j + 1]
        h = y1 - y0
        lin = c.f_lin + j * n_out * 2  # this interval's (term, side) values
        # The slots whose implied set is non-zero somewhere on this interval, with their
        # strength and their set's end values, gathered contiguously for the loops below.
        na = 0
        for s in range(c.n_slots):
            ws = fw[ws0 + s]
            if ws > 0.0:
                k = itab[c.i_slot_term + s]
                a0 = ftab[lin + 2 * k]
                a1 = ftab[lin + 2 * k + 1]
                if a0 > 0.0 or a1 > 0.0:
                    fw[lw + na] = ws
                    fw[l0 + na] = a0
                    fw[l1 + na] = a1
                    na += 1
        if na == 0:
            continue
        # Sub-intervals: split where a clipped set crosses its clip level, so every
        # implied set is linear on each sub-interval.
        ns = 1
        fw[sub] = y0
        if clip:
            for u in range(na):
                ws = fw[lw + u]
                a0 = fw[l0 + u]
                a1 = fw[l1 + u]
                if (a0 < ws < a1) or (a1 < ws < a0):
                    t = y0 + h * np.divide(ws - a0, a1 - a0)
                    # Insertion into the sorted list (a handful of entries at most).
                    m = ns
                    while m > 1 and fw[sub + m - 1] > t:
                        fw[sub + m] = fw[sub + m - 1]
                        m -= 1
                    fw[sub + m] = t
                    ns += 1
        fw[sub + ns] = y1
        ns += 1
        for m in range(ns - 1):
            p = fw[sub + m]
            q = fw[sub + m + 1]
            if not q > p:
                continue
            tp = np.divide(p - y0, h)
            tq = np.divide(q - y0, h)
            for u in range(na):
                ws = fw[lw + u]
                a0 = fw[l0 + u]
                d = fw[l1 + u] - a0
                lp = a0 + d * tp
                lq = a0 + d * tq
                if clip:
                    fw[fp + u] = min(ws, lp)
                    fw[fq + u] = min(ws, lq)
                else:
                    fw[fp + u] = ws * lp
                    fw[fq + u] = ws * lq
            if na == 1 and c.aggregation == AGG_MAX:
                # A single set is the aggregate.
                row = pc + n * N_PIECE
                fw[row] = p
                fw[row + 1] = q
                fw[row + 2] = fw[fp]
                fw[row + 3] = fw[fq]
                n += 1
                continue
            if c.aggregation == AGG_MAX:
                # Upper envelope of na lines on [p, q] in the normalised coordinate
                # t ∈ [0, 1]: start on the highest line (steepest on ties), switch to the
                # first steeper line that overtakes it, until t = 1. Slopes increase at
                # every switch, so there are at most na pieces.
                cur = 0
                for u in range(1, na):
                    if fw[fp + u] > fw[fp + cur] or (fw[fp + u] == fw[fp + cur] and fw[fq + u] > fw[fq + cur]):
                        cur = u
                t0 = 0.0
                while True:
                    f0 = fw[fp + cur]
                    slope = fw[fq + cur] - f0
                    t1 = 1.0
                    nxt = -1
                    best = slope
                    for u in range(na):
                        su = fw[fq + u] - fw[fp + u]
                        if su > slope:
                            tx = max(np.divide(f0 - fw[fp + u], su - slope), t0)
                            if tx < t1 or (tx == t1 and nxt >= 0 and su > best):
                                t1 = tx
                                nxt = u
                                best = su
                    if t1 > t0:
                        row = pc + n * N_PIECE
                        fw[row] = p + (q - p) * t0
                        fw[row + 1] = q if t1 >= 1.0 else p + (q - p) * t1
                        fw[row + 2] = f0 + slope * t0
                        fw[row + 3] = fw[fq + cur] if t1 >= 1.0 else f0 + slope * t1
                        n += 1
                    if nxt < 0:
                        break
                    cur = nxt
                    t0 = t1
            else:
                sp = 0.0
                sq = 0.0
                for u in range(na):
                    sp += fw[fp + u]
                    sq += fw[fq + u]
                if (sp > 1.0 and sq < 1.0) or (sp < 1.0 and sq > 1.0):
                    # The bounded sum min(1, Σ) bends where Σ crosses 1.
                    t = p + (q - p) * np.divide(1.0 - sp, sq - sp)
                    if t > p:
                        row = pc + n * N_PIECE
                        fw[row] = p
                        fw[row + 1] = t
                        fw[row + 2] = min(sp, 1.0)
                        fw[row + 3] = 1.0
                        n += 1
                    if q > t:
                        row = pc + n * N_PIECE
                        fw[row] = t
                        fw[row + 1] = q
                        fw[row + 2] = 1.0
                        fw[row + 3] = min(sq, 1.0)
                        n += 1
                else:
                    row = pc + n * N_PIECE
                    fw[row] = p
                    fw[row + 1] = q
                    fw[row + 2] = min(sp, 1.0)
                    fw[row + 3] = min(sq, 1.0)
                    n += 1
    return n


@jit
def integrate(pieces: FloatArray, start: int, n: int, ref: float) -> tuple[float, float, float]:
    """Exact ``∫μ``, ``∫(y - ref)μ`` and ``max μ`` over ``n`` pieces stored from ``start``."""
    area = 0.0
    moment = 0.0
    height = 0.0
    for k in range(n):
        row = start + k * N_PIECE
        za = pieces[row] - ref
        zb = pieces[row + 1] - ref
        ma = pieces[row + 2]
        mb = pieces[row + 3]
        h = zb - za
        area += 0.5 * h * (ma + mb)
        moment += h * (ma * (2.0 * za + zb) + mb * (za + 2.0 * zb)) * _SIXTH
        height = max(height, ma, mb)
    return area, moment, height


@jit
def bisector(pieces: FloatArray, start: int, n: int, area: float) -> float:
    """The ``y`` that splits the area of the pieces in half (exact).

    If half the area is reached at the end of a piece that is followed by a stretch of
    zero membership, every point of the gap bisects; the gap's midpoint is returned.
    """
    target = 0.5 * area
    tol = BISECT_RTOL * area
    cum = 0.0
    left = math.nan
    for k in range(n):
        row = start + k * N_PIECE
        ya = pieces[row]
        yb = pieces[row + 1]
        ma = pieces[row + 2]
        mb = pieces[row + 3]
        h = yb - ya
        a = 0.5 * h * (ma + mb)
        if not a > 0.0:
            continue
        if not math.isnan(left):
            # Waiting for the end of the gap: the first piece with mass starts it.
            return 0.5 * (left + ya)
        if cum + a >= target - tol:
            if cum + a <= target + tol:
                left = yb
            else:
                # Area from ya: ma·t + s·t²/2 = r with s the slope; this root form does
                # not cancel when s·r is small, and is exact for s = 0.
                r = target - cum
                s = np.divide(mb - ma, h)
                den = ma + math.sqrt(max(ma * ma + 2.0 * s * r, 0.0))
                t = np.divide(2.0 * r, den) if den > 0.0 else 0.0
                return ya + min(max(t, 0.0), h)
        cum += a
    return left


@jit
def mean_of_maximum(pieces: FloatArray, start: int, n: int, height: float) -> float:
    """Mean of the set where the aggregate reaches ``height`` (plateaus, else points)."""
    top = height - MOM_RTOL * height
    length = 0.0
    length_mid = 0.0
    n_pts = 0
    pt_sum = 0.0
    last = math.nan
    for k in range(n):
        row = start + k * N_PIECE
        ya = pieces[row]
        yb = pieces[row + 1]
        ma = pieces[row + 2]
        mb = pieces[row + 3]
        if ma >= top and mb >= top:
            length += yb - ya
            length_mid += (yb - ya) * (0.5 * (ya + yb))
        elif ma >= top or mb >= top:
            y = ya if ma >= top else yb
            # Pieces come in increasing y, so a peak shared by two pieces repeats
            # consecutively: count it once.
            if y != last:
                n_pts += 1
                pt_sum += y
                last = y
    if length > 0.0:
        return np.divide(length_mid, length)
    return np.divide(pt_sum, float(n_pts))


@jit
def sugeno_output(c: CompiledMamdani) -> float:
    """Σ_k S_k z_k(x) / Σ_k S_k (``wtaver``) or Σ_k S_k z_k(x) (``wtsum``) after :func:`fire`.

    ``S_k`` is the summed strength of the rules with consequent ``k`` (their weights
    included), ``z_k(x) = coef_k · x + c_k`` at the clipped inputs (MATLAB's Sugeno
    evaluation, Fuzzy Logic Toolbox, "Sugeno fuzzy inference"). With no rule firing,
    ``wtaver`` gives ``c.default`` (0/0 otherwise) and ``wtsum`` 0.
    """
    ftab = c.ftab
    fw = c.fwork
    n_in = c.n_inputs
    num = 0.0
    den = 0.0
    for s in range(c.n_slots):
        w = fw[c.w_strength + s]
        if w == 0.0:
            continue
        k = c.itab[c.i_slot_term + s]
        row = c.f_coef + k * (n_in + 1)
        z = ftab[row + n_in]
        for i in range(n_in):
            xi = min(max(fw[c.w_x + i], ftab[c.f_universe + 2 * i]), ftab[c.f_universe + 2 * i + 1])
            z += ftab[row + i] * xi
        num += w * z
        den += w
    if c.defuzz == DEFUZZ_WTSUM:
        return num
    if not den > 0.0:
        return c.default
    return np.divide(num, den)


@jit
def _infer_core(c: CompiledMamdani) -> float:
    """Inference on the inputs already stored at ``c.fwork[c.w_x:]``."""
    fw = c.fwork
    for i in range(c.n_inputs):
        if math.isnan(fw[c.w_x + i]):
            return math.nan
    fire(c)
    if c.defuzz >= DEFUZZ_WTAVER:
        return sugeno_output(c)
    n = aggregate_pieces(c)
    lo = c.ftab[c.f_bp]
    hi = c.ftab[c.f_bp + c.n_bp - 1]
    ref = 0.5 * (lo + hi)
    area, moment, height = integrate(fw, c.w_pieces, n, ref)
    if not area > 0.0:
        return c.default
    if c.defuzz == DEFUZZ_CENTROID:
        y = ref + np.divide(moment, area)
    elif c.defuzz == DEFUZZ_BISECTOR:
        y = bisector(fw, c.w_pieces, n, area)
    else:
        y = mean_of_maximum(fw, c.w_pieces, n, height)
    # Rounding must not push the result outside the universe.
    return min(max(y, lo), hi)


@jit
def infer(c: CompiledMamdani, inputs: FloatArray) -> float:
    """Crisp output of the compiled system for one input vector.

    Parameters
    ----------
    c:
        The compiled system (:meth:`MamdaniSystem.compile`); its scratch is overwritten.
    inputs:
        float64 array of length ``c.n_inputs``, in the order of the system's inputs.

    Returns
    -------
    float
        The defuzzified output; NaN if an input is NaN or the length is wrong.
    """
    if inputs.shape[0] != c.n_inputs:
        return math.nan
    for i in range(c.n_inputs):
        c.fwork[c.w_x + i] = inputs[i]
    return _infer_core(c)


@jit
def infer2(c: CompiledMamdani, x0: float, x1: float) -> float:
    """:func:`infer` for a two-input system without building an input array.

    Returns NaN if the system does not have exactly two inputs.
    """
    if c.n_inputs != 2:
        return math.nan
    c.fwork[c.w_x] = x0
    c.fwork[c.w_x + 1] = x1
    return _infer_core(c)


@jit
def infer_many(c: CompiledMamdani, inputs: FloatArray, out: FloatArray) -> None:
    """``out[k] = infer(c, inputs[k, :])`` for every row of the 2-D ``inputs``."""
    for k in range(inputs.shape[0]):
        for i in range(c.n_inputs):
            c.fwork[c.w_x + i] = inputs[k, i]
        out[k] = _infer_core(c)
