"""Compiled Mamdani inference with exact defuzzification.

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
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ehservo._jit import jit
from ehservo.fuzzy.membership import mf_value

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

# Operator codes (stored in the compiled tuple; names are in the *_CODES mappings).
AND_MIN = 0
AND_PRODUCT = 1
IMPL_MIN = 0
IMPL_PRODUCT = 1
AGG_MAX = 0
AGG_SUM = 1
DEFUZZ_CENTROID = 0
DEFUZZ_BISECTOR = 1
DEFUZZ_MOM = 2

AND_CODES = {"min": AND_MIN, "product": AND_PRODUCT}
IMPLICATION_CODES = {"min": IMPL_MIN, "product": IMPL_PRODUCT}
AGGREGATION_CODES = {"max": AGG_MAX, "sum": AGG_SUM}
DEFUZZ_CODES = {"centroid": DEFUZZ_CENTROID, "bisector": DEFUZZ_BISECTOR, "mom": DEFUZZ_MOM}

#: Values within this fraction of the maximum height count as maximal for "mom".
MOM_RTOL = 1e-10
#: Half the area counts as reached at a piece end within this fraction of the area.
BISECT_RTOL = 1e-12

_SIXTH = 1.0 / 6.0
#: Parameters stored per membership function (``a, b, c, d`` or ``mean, sigma, -, -``).
N_MF_PAR = 4
#: Columns of a piece of the aggregate: ``y0, y1, m0, m1``.
N_PIECE = 4


class CompiledMamdani(NamedTuple):
    """A Mamdani system as three flat arrays, their layout, and int codes.

    Built by :meth:`ehservo.fuzzy.system.MamdaniSystem.compile`; pass it to
    :func:`infer` / :func:`infer2` (from Python or from other compiled code);
    :func:`tables` gives the same data as named, shaped arrays for reading.

    Why flat arrays: numba reference-counts each array it takes out of a tuple to pass
    to a call it does not inline (~3 ns per array per call here). With one array per
    table the bookkeeping cost more than the inference itself (0.9 µs vs 0.3 µs); three
    arrays make it negligible.

    Float tables ``ftab`` (offsets ``f_*``):

    ``f_universe``  (n_inputs, 2) input universes ``lo, hi`` (inputs are clipped to them);
    ``f_par``       (n_inputs, max_terms, 4) membership parameters;
    ``f_weight``    (n_rules,) rule weights;
    ``f_bp``        (n_bp,) sorted distinct breakpoints of the output sets on the output
    universe, both ends included;
    ``f_lin``       (n_bp - 1, n_out_terms, 2) value of each output set just right of
    ``bp[j]`` and just left of ``bp[j + 1]`` (each set is linear in between, so vertical
    edges are exact).

    Int tables ``itab`` (offsets ``i_*``):

    ``i_kind``      (n_inputs, max_terms) membership kind (``membership.KIND_*``), -1 pads
    inputs with fewer terms;
    ``i_ante``      (n_rules, n_inputs) antecedent term index per input, -1 = don't care;
    ``i_slot``      (n_rules,) output slot each rule feeds;
    ``i_slot_term`` (n_slots,) output term of each slot. With ``max`` aggregation (and with
    ``sum`` plus ``product`` implication) rules sharing a consequent are combined
    exactly into one slot per term; with ``sum`` plus ``min`` each rule has its own slot.

    Scratch ``fwork`` (offsets ``w_*``, overwritten by every call): ``w_x`` inputs,
    ``w_mu`` memberships, ``w_strength`` slot strengths, ``w_fp``/``w_fq`` implied values
    at the ends of a sub-interval, ``w_sub`` sub-interval boundaries, ``w_lw``/``w_l0``/
    ``w_l1`` strength and end values of each active set on the current interval,
    ``w_pieces`` the aggregate as ``max_pieces`` rows ``y0, y1, m0, m1``.
    """

    n_inputs: int
    max_terms: int
    n_rules: int
    n_slots: int
    n_out_terms: int
    n_bp: int
    max_pieces: int
    and_op: int
    implication: int
    aggregation: int
    defuzz: int
    default: float
    f_universe: int
    f_par: int
    f_weight: int
    f_bp: int
    f_lin: int
    i_kind: int
    i_ante: int
    i_slot: int
    i_slot_term: int
    w_x: int
    w_mu: int
    w_strength: int
    w_fp: int
    w_fq: int
    w_sub: int
    w_lw: int
    w_l0: int
    w_l1: int
    w_pieces: int
    ftab: FloatArray
    itab: IntArray
    fwork: FloatArray


def max_pieces(n_intervals: int, n_slots: int) -> int:
    """Upper bound on the number of linear pieces of the aggregate.

    Each output interval splits into at most ``n_slots + 1`` sub-intervals at clip
    crossings; on each, the upper envelope of ``n`` lines has at most ``n`` pieces (its
    slope increases at every switch) and the bounded sum at most 2.
    """
    return n_intervals * (n_slots + 1) * max(n_slots, 2)


def _concat(parts: list[npt.NDArray[np.generic]], dtype: type) -> tuple[npt.NDArray[np.generic], list[int]]:
    offsets = []
    pos = 0
    for p in parts:
        offsets.append(pos)
        pos += p.size
    flat = np.concatenate([np.ravel(p).astype(dtype) for p in parts]) if parts else np.zeros(0, dtype)
    return np.ascontiguousarray(flat), offsets


def pack(*, in_universe: FloatArray, in_kind: IntArray, in_par: FloatArray, rule_ante: IntArray,
         rule_weight: FloatArray, rule_slot: IntArray, slot_term: IntArray, bp: FloatArray,
         out_lin: FloatArray, and_op: int, implication: int, aggregation: int, defuzz: int,
         default: float) -> CompiledMamdani:
    """Lay the named tables out as a :class:`CompiledMamdani` (inverse of :func:`tables`)."""
    n_inputs, max_terms = in_kind.shape
    n_rules = rule_ante.shape[0]
    n_slots = slot_term.shape[0]
    n_bp = bp.shape[0]
    n_out_terms = out_lin.shape[1]
    npieces = max_pieces(n_bp - 1, n_slots)
    ftab, fo = _concat([in_universe, in_par, rule_weight, bp, out_lin], np.float64)
    itab, io = _concat([in_kind, rule_ante, rule_slot, slot_term], np.int64)
    sizes = [n_inputs, n_inputs * max_terms, n_slots, n_slots, n_slots, n_slots + 2, n_slots, n_slots,
             n_slots, npieces * N_PIECE]
    wo = [int(v) for v in np.concatenate([[0], np.cumsum(sizes)[:-1]])]
    return CompiledMamdani(
        n_inputs=n_inputs, max_terms=max_terms, n_rules=n_rules, n_slots=n_slots,
        n_out_terms=n_out_terms, n_bp=n_bp, max_pieces=npieces,
        and_op=and_op, implication=implication, aggregation=aggregation, defuzz=defuzz,
        default=float(default),
        f_universe=fo[0], f_par=fo[1], f_weight=fo[2], f_bp=fo[3], f_lin=fo[4],
        i_kind=io[0], i_ante=io[1], i_slot=io[2], i_slot_term=io[3],
        w_x=wo[0], w_mu=wo[1], w_strength=wo[2], w_fp=wo[3], w_fq=wo[4], w_sub=wo[5], w_lw=wo[6],
        w_l0=wo[7], w_l1=wo[8], w_pieces=wo[9],
        ftab=ftab.astype(np.float64), itab=itab.astype(np.int64),
        fwork=np.zeros(int(sum(sizes))),
    )


def tables(c: CompiledMamdani) -> dict[str, npt.NDArray[np.generic]]:
    """The tables of ``c`` as named, shaped (read-only) views, for inspection and tests."""
    n_int = c.n_bp - 1

    def f(off: int, shape: tuple[int, ...]) -> FloatArray:
        v = c.ftab[off:off + int(np.prod(shape))].reshape(shape)
        v.flags.writeable = False
        return v

    def i(off: int, shape: tuple[int, ...]) -> IntArray:
        v = c.itab[off:off + int(np.prod(shape))].reshape(shape)
        v.flags.writeable = False
        return v

    return {
        "in_universe": f(c.f_universe, (c.n_inputs, 2)),
        "in_par": f(c.f_par, (c.n_inputs, c.max_terms, N_MF_PAR)),
        "rule_weight": f(c.f_weight, (c.n_rules,)),
        "bp": f(c.f_bp, (c.n_bp,)),
        "out_lin": f(c.f_lin, (n_int, c.n_out_terms, 2)),
        "in_kind": i(c.i_kind, (c.n_inputs, c.max_terms)),
        "rule_ante": i(c.i_ante, (c.n_rules, c.n_inputs)),
        "rule_slot": i(c.i_slot, (c.n_rules,)),
        "slot_term": i(c.i_slot_term, (c.n_slots,)),
    }


def fresh_workspace(compiled: CompiledMamdani) -> CompiledMamdani:
    """A copy of ``compiled`` sharing its (read-only) tables but with its own scratch."""
    return compiled._replace(fwork=np.zeros_like(compiled.fwork))


# --------------------------------------------------------------------------- stages


@jit
def fire(c: CompiledMamdani) -> None:
    """Fuzzify the clipped inputs (every kind of :func:`~ehservo.fuzzy.membership.mf_value`) and combine the
    rule strengths into the slots."""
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
        st = 1.0
        for i in range(n_in):
            t = itab[c.i_ante + r * n_in + i]
            if t >= 0:
                m = fw[c.w_mu + i * nt + t]
                if c.and_op == AND_MIN:
                    st = min(st, m)
                else:
                    st *= m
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
def _infer_core(c: CompiledMamdani) -> float:
    """Inference on the inputs already stored at ``c.fwork[c.w_x:]``."""
    fw = c.fwork
    for i in range(c.n_inputs):
        if math.isnan(fw[c.w_x + i]):
            return math.nan
    fire(c)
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
