"""The reduced third-order design model, paper eq. (5), with corrected coefficients.

Neglecting valve dynamics (x_v = k_v·u) and combining eqs. (1)-(4):

    x⃛ = −a1·x − a2·ẋ − a3·ẍ + b(x)·u + d(t)

with (docs/design-notes.md §2; the paper misplaces a /m on a3 and drops it from d)

    a1 = 4β_e·C_tp·k/(V_t·m)          [1/s³]
    a2 = k/m + 4β_e·A²/(V_t·m)        [1/s²]
    a3 = 4β_e·C_tp/V_t                [1/s]
    b  = 4β_e·A/(V_t·m)·k_v·C_d·w·√((P_s − sgn(x_v)·P_L)/ρ)   [m/(s³·V)]
    d  = −(4β_e·C_tp/(V_t·m))·F − (1/m)·dF/dt                  [m/s³]

where F is the total force opposing motion other than the spring (friction + external).

This is what controllers are designed on; it is not a simulation model. Every plant
model derives its :class:`DesignModel` from its own parameters
(:meth:`~ehservo.plant.base.PlantModel.design_model`), so a law never reads a plant's
parameter vector: it compiles the numbers it needs from the design model into its own
parameters (the :class:`DesignVector` below, for the compiled helpers).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.plant.valve import signed_sqrt

#: b is floored at this fraction of its value at a laminar-transition pressure drop, so a
#: controller can always divide by it even if ``|P_L|`` > P_s (which a bad plant can reach).
B_FLOOR_FRACTION = 1e-3


class DesignVector(NamedTuple):
    """The design model's numbers for compiled laws (SI units, see :class:`DesignModel`).

    A numba-friendly tuple of :class:`DesignModel`'s numbers by the same names (numba cannot
    take a dataclass), plus :data:`DERIVED_FIELDS`; :meth:`DesignModel.vector` fills it by name.
    """

    a1: float
    a2: float
    a3: float
    m: float
    k: float
    A: float
    b_gain: float
    sqrt_rho: float
    P_s: float
    dp_lam: float
    u_max: float


#: DesignVector fields that are not DesignModel fields: √ρ, taken once at compile time
DERIVED_FIELDS = frozenset({"sqrt_rho"})


@jit
def control_gain(P_L: float, sgn_xv: float, d: DesignVector) -> float:
    """b of eq. (5) [m/(s³·V)] at load pressure P_L [Pa] and valve-opening sign sgn_xv.

    The square root is the same regularised one as the plant's orifice (2); b is kept
    strictly positive (``B_FLOOR_FRACTION``) so a controller can divide by it.
    """
    root = signed_sqrt(d.P_s - sgn_xv * P_L, d.dp_lam)
    root = max(root, math.sqrt(d.dp_lam) * B_FLOOR_FRACTION)
    return d.b_gain * root / d.sqrt_rho


@jit
def f_hat(x: float, v: float, a: float, d: DesignVector) -> float:
    """The known part of the dynamics f = −a1·x − a2·ẋ − a3·ẍ [m/s³], eq. (5)."""
    return -d.a1 * x - d.a2 * v - d.a3 * a


@dataclasses.dataclass(frozen=True)
class DesignModel:
    """Numbers of the design model (5) for one parameter set, with the paper's uncertainty bounds.

    Attributes are in SI units: ``a1`` [1/s³], ``a2`` [1/s²], ``a3`` [1/s], ``m`` [kg],
    ``k`` [N/m], ``A`` [m²], ``b_gain`` = 4β_e·A/(V_t·m)·k_v·C_d·w [m^2.5/(s³·V·kg^0.5)]
    (b = b_gain·√(Δp/ρ)), ``rho`` [kg/m³], ``P_s`` [Pa], ``dp_lam`` [Pa] (the orifice's
    laminar region), ``u_max`` [V], ``omega_h`` [rad/s], ``q_per_volt`` [m³/(s·V)]: the
    steady no-load valve flow per volt (for velocity feed-forward); ``uncertainty`` is the
    relative fluctuation of every coefficient (0.5 in the paper: "±50 % around their
    nominal values").
    """

    a1: float
    a2: float
    a3: float
    m: float
    k: float
    A: float
    b_gain: float
    rho: float
    P_s: float
    dp_lam: float
    u_max: float
    omega_h: float
    q_per_volt: float
    uncertainty: float = 0.5

    def vector(self) -> DesignVector:
        """The compiled form (what laws put into their parameters).

        Filled by field name, so the two declarations cannot pair a number with the wrong
        slot: every :class:`DesignVector` field is a field of this class, except the ones
        in :data:`DERIVED_FIELDS`, computed here once rather than per sample in a law.
        """
        values = {name: getattr(self, name) for name in DesignVector._fields if name not in DERIVED_FIELDS}
        values["sqrt_rho"] = math.sqrt(self.rho)
        return DesignVector(**values)

    def b(self, P_L: np.ndarray | float, sgn_xv: np.ndarray | float = 1.0) -> np.ndarray:
        """Control gain b [m/(s³·V)] at load pressure P_L [Pa], vectorised."""
        P, s = np.broadcast_arrays(np.asarray(P_L, float), np.asarray(sgn_xv, float))
        dv = self.vector()
        out = np.array([control_gain(float(pp), float(ss), dv) for pp, ss in zip(P.ravel(), s.ravel())])
        return out.reshape(P.shape)

    def disturbance(self, F: np.ndarray | float, dF_dt: np.ndarray | float) -> np.ndarray:
        """d(t) of eq. (5) [m/s³] for a force F [N] opposing motion and its rate dF/dt [N/s] (corrected)."""
        return -(self.a3 / self.m) * np.asarray(F, float) - np.asarray(dF_dt, float) / self.m

    def poles(self) -> np.ndarray:
        """Open-loop poles of (5): roots of s³ + a3·s² + a2·s + a1 [1/s]."""
        return np.roots([1.0, self.a3, self.a2, self.a1])

    @property
    def beta(self) -> float:
        """Gain margin β = √(b_max/b_min), eq. (19), for b within ±uncertainty."""
        return math.sqrt((1.0 + self.uncertainty) / (1.0 - self.uncertainty))

    def b_bounds(self, P_L: float = 0.0, sgn_xv: float = 1.0) -> tuple[float, float]:
        """(b_min, b_max) [m/(s³·V)], eq. (8), for b within ±uncertainty of its nominal value."""
        b = float(self.b(P_L, sgn_xv))
        return (1.0 - self.uncertainty) * b, (1.0 + self.uncertainty) * b

    def f_bound(self, x: np.ndarray | float, v: np.ndarray | float, a: np.ndarray | float) -> np.ndarray:
        """Bound F ≥ ``|f − f̂|`` [m/s³] when each a_i is off by ±uncertainty: δ·``Σ|a_i·x_i|`` (design-notes §2)."""
        return self.uncertainty * (
            np.abs(self.a1 * np.asarray(x)) + np.abs(self.a2 * np.asarray(v)) + np.abs(self.a3 * np.asarray(a))
        )

    def required_gain(self, F: float, eta: float, U: float, D: float, P_L: float = 0.0) -> float:
        """Smallest switching gain K [m/s³] meeting the sliding condition, eq. (17), corrected.

        K ≥ β·(F + η) + (β − 1)·b̂·``|U|`` + β·D, with b̂ = √(b_min·b_max) (eq. 9); the paper
        omits the β on D (design-notes §2). ``U`` [V] bounds ``|u_eq|``, ``D`` [m/s³] bounds ``|d|``.
        """
        b_min, b_max = self.b_bounds(P_L)
        b_hat = math.sqrt(b_min * b_max)
        return self.beta * (F + eta) + (self.beta - 1.0) * b_hat * abs(U) + self.beta * D
