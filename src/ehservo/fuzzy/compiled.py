"""The array form of a fuzzy system (:class:`CompiledMamdani`) and its operator codes.

The kernels of :mod:`ehservo.fuzzy.inference` (and their C port,
``export/support/mamdani.h``) run on it; :meth:`ehservo.fuzzy.system.MamdaniSystem.compile`
and :meth:`ehservo.fuzzy.sugeno.SugenoSystem.compile` build it. A Sugeno system uses the
same layout (so a law holding a ``CompiledMamdani`` runs either): its defuzzification code
is ``DEFUZZ_WTAVER`` or ``DEFUZZ_WTSUM``, its rule strengths are summed per output term
(``AGG_SUM``) and ``f_coef`` holds each output term's coefficients.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

AND_MIN = 0
AND_PRODUCT = 1
IMPL_MIN = 0
IMPL_PRODUCT = 1
AGG_MAX = 0
AGG_SUM = 1
DEFUZZ_CENTROID = 0
DEFUZZ_BISECTOR = 1
DEFUZZ_MOM = 2
#: Sugeno: Σ w_k z_k / Σ w_k and Σ w_k z_k (MATLAB's 'wtaver', 'wtsum'), z_k the output term's value.
DEFUZZ_WTAVER = 3
DEFUZZ_WTSUM = 4
OR_MAX = 0
OR_PROBOR = 1
#: Rule connectives (``i_conn``).
CONN_AND = 0
CONN_OR = 1
#: ``i_ante`` codes: -1 = the input does not matter; ``NOT_BASE - t`` (<= -2) = NOT term ``t``.
ANTE_ANY = -1
NOT_BASE = -2

AND_CODES = {"min": AND_MIN, "product": AND_PRODUCT}
IMPLICATION_CODES = {"min": IMPL_MIN, "product": IMPL_PRODUCT}
AGGREGATION_CODES = {"max": AGG_MAX, "sum": AGG_SUM}
DEFUZZ_CODES = {"centroid": DEFUZZ_CENTROID, "bisector": DEFUZZ_BISECTOR, "mom": DEFUZZ_MOM}
SUGENO_DEFUZZ_CODES = {"wtaver": DEFUZZ_WTAVER, "wtsum": DEFUZZ_WTSUM}
OR_CODES = {"max": OR_MAX, "probor": OR_PROBOR}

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
    edges are exact);
    ``f_coef``      Sugeno only (empty for Mamdani): (n_out_terms, n_inputs + 1) output
    term ``k`` is ``z_k = Σ_i coef[k, i]·x_i + coef[k, n_inputs]`` (MATLAB's ``linear``;
    ``constant`` has zero input coefficients).

    Int tables ``itab`` (offsets ``i_*``):

    ``i_kind``      (n_inputs, max_terms) membership kind (``membership.KIND_*``), -1 pads
    inputs with fewer terms;
    ``i_ante``      (n_rules, n_inputs) antecedent term index per input, -1 = don't care,
    ``NOT_BASE - t`` = NOT term ``t`` (membership ``1 − μ_t``);
    ``i_conn``      (n_rules,) connective of each rule (``CONN_AND``, ``CONN_OR``);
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
    or_op: int
    default: float
    f_universe: int
    f_par: int
    f_weight: int
    f_bp: int
    f_lin: int
    f_coef: int
    i_kind: int
    i_ante: int
    i_conn: int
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
         default: float, or_op: int = OR_MAX, rule_conn: IntArray | None = None,
         out_coef: FloatArray | None = None) -> CompiledMamdani:
    """Lay the named tables out as a :class:`CompiledMamdani` (inverse of :func:`tables`).

    ``rule_conn`` defaults to AND for every rule, ``out_coef`` (Sugeno) to none.
    """
    if rule_conn is None:
        rule_conn = np.full(rule_ante.shape[0], CONN_AND, dtype=np.int64)
    if out_coef is None:
        out_coef = np.zeros((0, in_kind.shape[0] + 1))
    n_inputs, max_terms = in_kind.shape
    n_rules = rule_ante.shape[0]
    n_slots = slot_term.shape[0]
    n_bp = bp.shape[0]
    n_out_terms = out_lin.shape[1]
    npieces = max_pieces(n_bp - 1, n_slots)
    ftab, fo = _concat([in_universe, in_par, rule_weight, bp, out_lin, out_coef], np.float64)
    itab, io = _concat([in_kind, rule_ante, rule_slot, slot_term, rule_conn], np.int64)
    sizes = [n_inputs, n_inputs * max_terms, n_slots, n_slots, n_slots, n_slots + 2, n_slots, n_slots,
             n_slots, npieces * N_PIECE]
    wo = [int(v) for v in np.concatenate([[0], np.cumsum(sizes)[:-1]])]
    return CompiledMamdani(
        n_inputs=n_inputs, max_terms=max_terms, n_rules=n_rules, n_slots=n_slots,
        n_out_terms=n_out_terms, n_bp=n_bp, max_pieces=npieces,
        and_op=and_op, implication=implication, aggregation=aggregation, defuzz=defuzz, or_op=or_op,
        default=float(default),
        f_universe=fo[0], f_par=fo[1], f_weight=fo[2], f_bp=fo[3], f_lin=fo[4], f_coef=fo[5],
        i_kind=io[0], i_ante=io[1], i_slot=io[2], i_slot_term=io[3], i_conn=io[4],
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
        "out_coef": f(c.f_coef, (c.n_out_terms if c.defuzz >= DEFUZZ_WTAVER else 0, c.n_inputs + 1)),
        "in_kind": i(c.i_kind, (c.n_inputs, c.max_terms)),
        "rule_ante": i(c.i_ante, (c.n_rules, c.n_inputs)),
        "rule_slot": i(c.i_slot, (c.n_rules,)),
        "slot_term": i(c.i_slot_term, (c.n_slots,)),
        "rule_conn": i(c.i_conn, (c.n_rules,)),
    }


def fresh_workspace(compiled: CompiledMamdani) -> CompiledMamdani:
    """A copy of ``compiled`` sharing its (read-only) tables but with its own scratch."""
    return compiled._replace(fwork=np.zeros_like(compiled.fwork))

