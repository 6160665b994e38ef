"""exp and tanh for the plant's equations, written so that LLVM vectorises them.

Why: the Monte Carlo lanes (:mod:`ehservo.sim.lanes`) step the plant over a block of lanes in
one loop, which LLVM turns into AVX-512 code, except for calls into libm. pip's llvmlite has
no vector math library (SVML), so every ``np.exp``/``np.tanh`` of the friction model became
eight scalar calls per vector, and with the friction model a per-lane value both the LuGre
and the static branch are evaluated (as a select): three libm calls per lane and stage,
~70 % of the plant step (measured: issue 18). These functions are plain arithmetic (floor,
integer shifts and a bit cast, + − × ÷), so they vectorise, and they are what the single run
computes too: one code path, a single run is a lane of one.

Accuracy (``tests/unit/test_vecmath.py``): exp within 1 ulp of ``np.exp``, tanh within 3 ulp of ``np.tanh``, on their
whole range, subnormal results included; NaN propagates. No fused multiply-add is formed
(numba compiles without fast-math), so the same operations in C give the same bits.
"""

from __future__ import annotations

import math

import numpy as np

from ehservo._jit import jit_inline

#: ln 2 split as in fdlibm: k·LN2_HI is exact for ``|k|`` < 2^11, so x − k·ln 2 loses nothing
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
INV_LN2 = 1.44269504088896338700e00
#: exp(x) for x below this is 0 in double precision (exp(-745.14) is half the smallest subnormal)
EXP_MIN_ARG = -746.0
#: the largest k with 2^-k a normal number
_K1_MAX = 1022


#: Taylor coefficients 1/(i+1)! of (exp(r) − 1)/r, i = 0..12
_A = tuple(1.0 / math.factorial(i + 1) for i in range(13))


@jit_inline
def _expm1_reduced(r: float) -> float:
    """exp(r) − 1 for ``|r|`` <= ln(2)/2, Taylor to degree 13 (truncation < 1e-18 relative).

    Horner for the four leading terms (where rounding matters), Estrin's tree for the small
    rest: the friction's exp lies on the critical path of every Runge-Kutta stage of a single
    (scalar) run, and a 13-step Horner chain of dependent multiply-adds cost ~3 ms per paper
    run more than libm's exp (measured); the tree halves that chain.
    """
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12 = _A
    r2 = r * r
    r4 = r2 * r2
    high = ((a4 + a5 * r) + (a6 + a7 * r) * r2) + ((a8 + a9 * r) + (a10 + a11 * r) * r2 + a12 * r4) * r4
    return r * (a0 + r * (a1 + r * (a2 + r * (a3 + r * high))))


@jit_inline
def _reduce(x: float) -> tuple[float, float, float]:
    """(r, 2^-k, k) with x = −k·ln 2 + r, ``|r|`` <= ln(2)/2, for EXP_MIN_ARG <= x <= 0 (NaN stays NaN in r)."""
    kf = -math.floor(x * INV_LN2 + 0.5)
    r = (x + kf * LN2_HI) + kf * LN2_LO
    k = int(kf) if kf == kf else 0  # NaN: any k, r carries the NaN
    # 2^-k from its exponent bits (a bit cast vectorises where ldexp or a float ** would not),
    # as 2^-k1 · 2^-k2 with both factors normal: their product is exact down to 2^-1074
    k1 = min(k, _K1_MAX)
    s = np.int64((1023 - k1) << 52).view(np.float64) * np.int64((1023 - (k - k1)) << 52).view(np.float64)
    return r, s, kf


@jit_inline
def exp_nonpos(x: float) -> float:
    """exp(x) for x <= 0 (NaN for NaN); within 1 ulp of ``np.exp``, vectorisable (module docstring)."""
    x = EXP_MIN_ARG if x < EXP_MIN_ARG else x
    r, s, _ = _reduce(x)
    # one rounding at the end: s is a power of two (p·s exact unless the result is subnormal)
    return (1.0 + _expm1_reduced(r)) * s


@jit_inline
def expm1_nonpos(x: float) -> float:
    """exp(x) − 1 for x <= 0, accurate near 0 (no cancellation); vectorisable."""
    x = EXP_MIN_ARG if x < EXP_MIN_ARG else x
    r, s, _ = _reduce(x)
    q = _expm1_reduced(r)
    # 2^-k·(1 + q) − 1 = (2^-k − 1) + 2^-k·q: the first term is exact for k <= 53, k = 0 leaves q itself
    return (s - 1.0) + s * q


@jit_inline
def tanh(y: float) -> float:
    """tanh(y) = sgn(y)·(1 − e^(``−2|y|``))/(1 + e^(``−2|y|``)) via expm1 (no cancellation near 0); vectorisable."""
    e = expm1_nonpos(-2.0 * abs(y))
    return math.copysign(-e / (2.0 + e), y)
