"""The paper's fuzzy PI block (section 5) and its input-output table (Fig. 4).

The paper prints the rules and the scalings but not the membership functions (its
Fig. 3 is missing from the text), so the sets are a reconstruction (docs/design-notes.md §3.4):
inputs E and CE on [-1, 1] with complementary ramps N and P, output Δu on [-1, 1] with
triangles NB, N, P, PB centred at -1, -1/3, 1/3, 1 and half-width 2/3 (NB and PB are
truncated by the universe). Every choice is a parameter of :func:`paper_fuzzy_pi`.

Rules (paper section 5)::

    E \\ CE   N    P
    N        PB   P
    P        N    NB

max-min inference, centre of gravity.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ehservo.errors import ConfigError
from ehservo.fuzzy.membership import LeftShoulder, RightShoulder, Triangle
from ehservo.fuzzy.rules import RuleTable
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.variables import LinguisticVariable

FloatArray = npt.NDArray[np.float64]

#: Position-error scaling E = N_E1·e1 [1/m] (paper section 6).
N_E1 = 1667.0
#: Velocity-error scaling CE = N_E2·e2 [s/m] (paper section 6).
N_E2 = 50.0
#: Output scaling u_fb(k) = u_fb(k-1) + N_DU·Δu [V] (paper section 6).
N_DU = 0.008

#: Output set names, from most negative to most positive.
OUTPUT_TERMS = ("NB", "N", "P", "PB")
#: Output set centres (docs/design-notes.md §3.4 reconstruction).
OUTPUT_CENTRES = (-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0)
#: Half-width of the output triangles (docs/design-notes.md §3.4 reconstruction).
OUTPUT_HALF_WIDTH = 2.0 / 3.0
#: Normalised universe of E, CE and Δu.
UNIVERSE = (-1.0, 1.0)
#: The rule table: rows E ∈ (N, P), columns CE ∈ (N, P).
RULE_TABLE = (("PB", "P"), ("N", "NB"))

#: Default number of grid points per axis of the Fig. 4 table.
DEFAULT_TABLE_N = 41
_MIN_TABLE_N = 2
#: Relative distance below which a triangle foot is identified with a set centre.
_SNAP_RTOL = 1e-12


def paper_fuzzy_pi(*, centres: Sequence[float] = OUTPUT_CENTRES, half_width: float = OUTPUT_HALF_WIDTH,
                   and_op: str = "min", implication: str = "min", aggregation: str = "max",
                   defuzz: str = "centroid") -> MamdaniSystem:
    """The paper's two-input Mamdani system Δu(E, CE), normalised to [-1, 1].

    Parameters
    ----------
    centres:
        Centres of the output triangles NB, N, P, PB.
    half_width:
        Half-width of every output triangle (> 0).
    and_op, implication, aggregation, defuzz:
        Operators (see :class:`MamdaniSystem`); the paper uses max-min and centroid.
    """
    if len(centres) != len(OUTPUT_TERMS):
        raise ConfigError("fuzzy.centres", f"must have {len(OUTPUT_TERMS)} values (NB, N, P, PB), "
                          f"got {len(centres)}")
    if isinstance(half_width, bool) or not isinstance(half_width, (int, float)) \
            or not math.isfinite(half_width) or half_width <= 0.0:
        raise ConfigError("fuzzy.half_width", f"must be a finite number in (0, inf), got {half_width!r}")
    ramps = {"N": LeftShoulder(UNIVERSE[0], UNIVERSE[1]), "P": RightShoulder(UNIVERSE[0], UNIVERSE[1])}
    e = LinguisticVariable("E", UNIVERSE, ramps)
    ce = LinguisticVariable("CE", UNIVERSE, ramps)
    cs = [float(c) for c in centres]
    du = LinguisticVariable(
        "du", UNIVERSE,
        {name: Triangle(_snap(c - half_width, cs), c, _snap(c + half_width, cs))
         for name, c in zip(OUTPUT_TERMS, cs)},
    )
    rules = RuleTable("E", "CE", ("N", "P"), ("N", "P"), RULE_TABLE)
    return MamdaniSystem((e, ce), du, rules, and_op=and_op, implication=implication,
                         aggregation=aggregation, defuzz=defuzz)


def _snap(x: float, points: Sequence[float]) -> float:
    """``x`` replaced by a point of ``points`` it equals up to rounding.

    ``1/3 - 2/3`` is one ulp away from ``-1/3``: without snapping the feet of one set and
    the peaks of its neighbours would be distinct breakpoints a few 1e-17 apart, which
    is harmless but costs the inference extra (empty) intervals.
    """
    for p in points:
        if abs(x - p) <= _SNAP_RTOL * max(1.0, abs(p)):
            return p
    return x


def fuzzy_table(n: int = DEFAULT_TABLE_N, system: MamdaniSystem | None = None
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The map Δu(E, CE) on an ``n × n`` grid over [-1, 1]² (the paper's Fig. 4).

    Returns
    -------
    E, CE, du:
        ``(n, n)`` arrays, ``E`` varying along axis 0 and ``CE`` along axis 1; ``du`` is
        the normalised increment, before the scaling ``N_DU``.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < _MIN_TABLE_N:
        raise ConfigError("n", f"must be an integer >= {_MIN_TABLE_N}, got {n!r}")
    sys_ = paper_fuzzy_pi() if system is None else system
    g = np.linspace(UNIVERSE[0], UNIVERSE[1], int(n))
    e, ce = np.meshgrid(g, g, indexing="ij")
    return e, ce, sys_.evaluate(e, ce)


def write_fuzzy_table(path: str | os.PathLike[str], n: int = DEFAULT_TABLE_N,
                      system: MamdaniSystem | None = None) -> Path:
    """Write :func:`fuzzy_table` as CSV with header ``E,CE,du``, atomically.

    The file is written to a temporary file in the same directory and moved into place
    with :func:`os.replace`, so a reader never sees a half-written table. Values use 17
    significant digits (round-trip exact).
    """
    e, ce, du = fuzzy_table(n, system)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write("E,CE,du\n")
            for a, b, c in zip(e.ravel(), ce.ravel(), du.ravel()):
                fh.write(f"{a:.17g},{b:.17g},{c:.17g}\n")
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target
