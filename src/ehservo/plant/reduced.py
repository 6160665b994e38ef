"""The reduced third-order design model, paper eq. (5), with corrected coefficients.

Neglecting valve dynamics (x_v = k_v·u) and combining eqs. (1)-(4):

    x⃛ = −a1·x − a2·ẋ − a3·ẍ + b(x)·u + d(t)

with (paper-notes §2; the paper misplaces a /m on a3 and drops it from d)

    a1 = 4β_e·C_tp·k/(V_t·m)          [1/s³]
    a2 = k/m + 4β_e·A²/(V_t·m)        [1/s²]
    a3 = 4β_e·C_tp/V_t                [1/s]
    b  = 4β_e·A/(V_t·m)·k_v·C_d·w·√((P_s − sgn(x_v)·P_L)/ρ)   [m/(s³·V)]
    d  = −(4β_e·C_tp/(V_t·m))·F − (1/m)·dF/dt                  [m/s³]

where F is the total force opposing motion other than the spring (friction + external).
This is what the controllers use; it is not the simulation model (``servo``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ehservo._jit import jit
from ehservo.params import PlantParams, PlantVector
from ehservo.plant.valve import signed_sqrt


@jit
def design_coefficients(p: PlantVector) -> tuple[float, float, float]:
    """(a1 [1/s³], a2 [1/s²], a3 [1/s]) of eq. (5), corrected (a3 without the paper's /m)."""
    c = 4.0 * p.beta_e / p.V_t
    a1 = c * p.C_tp * p.k / p.m
    a2 = p.k / p.m + c * p.A * p.A / p.m
    a3 = c * p.C_tp
    return a1, a2, a3


@jit
def control_gain(P_L: float, sgn_xv: float, p: PlantVector) -> float:
    """b of eq. (5) [m/(s³·V)] at load pressure P_L [Pa] and valve-opening sign sgn_xv.

    The square root is the same regularised one as the plant's orifice (2); b is
    kept strictly positive so a controller can divide by it.
    """
    root = signed_sqrt(p.P_s - sgn_xv * P_L, p.dp_lam)
    root = max(root, math.sqrt(p.dp_lam) * 1e-3)  # floor: b > 0 even if |P_L| > P_s
    return 4.0 * p.beta_e * p.A / (p.V_t * p.m) * p.k_v * p.C_d * p.w * root / math.sqrt(p.rho)


@jit
def f_hat(x: float, v: float, a: float, p: PlantVector) -> float:
    """The known part of the dynamics f = −a1·x − a2·ẋ − a3·ẍ [m/s³], eq. (5)."""
    a1, a2, a3 = design_coefficients(p)
    return -a1 * x - a2 * v - a3 * a


@dataclasses.dataclass(frozen=True)
class DesignModel:
    """Numbers of the design model (5) for one parameter set, with the paper's uncertainty bounds.

    Attributes are in SI units: ``a1`` [1/s³], ``a2`` [1/s²], ``a3`` [1/s], ``m`` [kg],
    ``k`` [N/m], ``A`` [m²]; ``uncertainty`` is the relative fluctuation of every
    coefficient (0.5 in the paper: "±50 % around their nominal values").
    """

    a1: float
    a2: float
    a3: float
    m: float
    k: float
    A: float
    vector: PlantVector
    uncertainty: float = 0.5

    @classmethod
    def from_params(cls, params: PlantParams, uncertainty: float = 0.5) -> DesignModel:
        p = params.vector()
        a1, a2, a3 = design_coefficients(p)
        return cls(a1=a1, a2=a2, a3=a3, m=p.m, k=p.k, A=p.A, vector=p, uncertainty=uncertainty)

    def b(self, P_L: np.ndarray | float, sgn_xv: np.ndarray | float = 1.0) -> np.ndarray:
        """Control gain b [m/(s³·V)] at load pressure P_L [Pa], vectorised."""
        P, s = np.broadcast_arrays(np.asarray(P_L, float), np.asarray(sgn_xv, float))
        out = np.empty(P.shape)
        flat_p, flat_s, flat_o = P.ravel(), s.ravel(), out.ravel()
        for i in range(flat_p.size):
            flat_o[i] = control_gain(flat_p[i], flat_s[i], self.vector)
        return out

    def disturbance(self, F: np.ndarray | float, dF_dt: np.ndarray | float) -> np.ndarray:
        """d(t) of eq. (5) [m/s³] for a force F [N] opposing motion and its rate dF/dt [N/s] (corrected)."""
        return -(self.a3 / self.m) * np.asarray(F, float) - np.asarray(dF_dt, float) / self.m

    @property
    def omega_h(self) -> float:
        """Hydraulic natural frequency √(4β_e·A²/(V_t·m)) [rad/s]."""
        p = self.vector
        return math.sqrt(4.0 * p.beta_e * p.A**2 / (p.V_t * p.m))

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
        """Bound F ≥ |f − f̂| [m/s³] when each a_i is off by ±uncertainty: δ·Σ|a_i·x_i| (paper-notes §2)."""
        return self.uncertainty * (
            np.abs(self.a1 * np.asarray(x)) + np.abs(self.a2 * np.asarray(v)) + np.abs(self.a3 * np.asarray(a))
        )

    def required_gain(self, F: float, eta: float, U: float, D: float, P_L: float = 0.0) -> float:
        """Smallest switching gain K [m/s³] meeting the sliding condition, eq. (17), corrected.

        K ≥ β·(F + η) + (β − 1)·b̂·|U| + β·D, with b̂ = √(b_min·b_max) (eq. 9); the paper
        omits the β on D (paper-notes §2). ``U`` [V] bounds |u_eq|, ``D`` [m/s³] bounds |d|.
        """
        b_min, b_max = self.b_bounds(P_L)
        b_hat = math.sqrt(b_min * b_max)
        return self.beta * (F + eta) + (self.beta - 1.0) * b_hat * abs(U) + self.beta * D
