"""Servo-proportional valve: spool dynamics (paper eq. 1) and orifice flow (eq. 2).

States: spool position ``x_v`` [m] and spool velocity ``v_v`` [m/s]. Input: voltage
``u`` [V], saturated at ±u_max.
"""

from __future__ import annotations

import math

from ehservo._jit import jit_inline as jit
from ehservo.params import PlantVector


@jit
def saturate(u: float, limit: float) -> float:
    """Clip ``u`` to [−limit, limit]."""
    return min(max(u, -limit), limit)


@jit
def spool_derivatives(x_v: float, v_v: float, u: float, p: PlantVector) -> tuple[float, float]:
    """d(x_v)/dt [m/s] and d(v_v)/dt [m/s²] of the spool, eq. (1) in the time domain.

    ẍ_v = ω_v²·(k_v·sat(u) − x_v) − 2ξ_v·ω_v·ẋ_v, with two limits the paper lists:
    - rate limit: the spool moves no faster than ``xv_rate_max``; the velocity state
      stops growing at the limit (no wind-up), so the limit releases at once;
    - travel limit: see :func:`spool_opening` (the port cannot open further).
    """
    x_cmd = p.k_v * saturate(u, p.u_max)
    acc = p.omega_v * p.omega_v * (x_cmd - x_v) - 2.0 * p.xi_v * p.omega_v * v_v
    if (v_v >= p.xv_rate_max and acc > 0.0) or (v_v <= -p.xv_rate_max and acc < 0.0):
        acc = 0.0
    return saturate(v_v, p.xv_rate_max), acc


@jit
def spool_opening(x_v: float, p: PlantVector) -> float:
    """Effective port opening [m]: the spool position limited to the travel ±xv_max."""
    return saturate(x_v, p.xv_max)


@jit
def signed_sqrt(dp: float, dp_lam: float) -> float:
    """sgn(Δp)·√|Δp| [√Pa], made linear for |Δp| < dp_lam.

    The square root of (2) has infinite slope at Δp = 0 (load pressure reaching the
    supply pressure, e.g. against an end stop), which would make the pressure equation
    infinitely stiff; below ``dp_lam`` the flow is laminar-like, linear in Δp, and
    matches the turbulent law in value at Δp = ±dp_lam. The sign lets flow reverse
    when |P_L| exceeds P_s instead of producing a NaN.
    """
    a = abs(dp)
    if a >= dp_lam:
        return math.copysign(math.sqrt(a), dp)
    return dp / math.sqrt(dp_lam)


@jit
def load_flow(x_v: float, P_L: float, p: PlantVector) -> float:
    """Load flow Q_L [m³/s], eq. (2): Q_L = C_d·w·x_v·√((P_s − sgn(x_v)·P_L)/ρ)."""
    xo = spool_opening(x_v, p)
    s = 1.0 if xo > 0.0 else (-1.0 if xo < 0.0 else 0.0)
    return p.C_d * p.w * xo * signed_sqrt(p.P_s - s * P_L, p.dp_lam) / math.sqrt(p.rho)
