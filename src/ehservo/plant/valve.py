"""Servo-proportional valve: spool dynamics (paper eq. 1) and orifice flow (eq. 2).

States: spool position ``x_v`` [m] and spool velocity ``v_v`` [m/s]. Input: voltage
``u`` [V], saturated at ±u_max.
"""

from __future__ import annotations

import dataclasses
import math

from ehservo._jit import jit_inline as jit
from ehservo.config.fields import param, validate
from ehservo.plant.parameters import PlantVector

TABLE1 = "paper Table 1"
NOTES = "docs/design-notes.md §1"


@dataclasses.dataclass(frozen=True)
class SupplyParams:
    """Hydraulic supply and fluid."""

    P_s: float = param(1.034e7, unit="Pa", lo=0.0, lo_open=True, source=TABLE1, doc="supply pressure")
    rho: float = param(840.0, unit="kg/m^3", lo=0.0, lo_open=True, source=TABLE1, doc="fluid mass density")

    def __post_init__(self) -> None:
        validate(self, "plant")


@dataclasses.dataclass(frozen=True)
class ValveParams:
    """Servo-proportional valve: 2nd-order spool dynamics (1) and orifice flow (2)."""

    k_v: float = param(
        5e-5, unit="m/V", lo=0.0, lo_open=True, source=NOTES + " (D633-class valve)", doc="valve gain x_v/u"
    )
    omega_v: float = param(
        2.0 * math.pi * 250.0, unit="rad/s", lo=0.0, lo_open=True, source=NOTES + " (2*pi*250)",
        doc="valve natural frequency",
    )
    xi_v: float = param(0.7, unit="-", lo=0.0, lo_open=True, source=NOTES, doc="valve damping ratio")
    C_d: float = param(0.6, unit="-", lo=0.0, hi=1.0, lo_open=True, source=TABLE1, doc="discharge coefficient")
    w: float = param(0.022, unit="m", lo=0.0, lo_open=True, source=TABLE1, doc="spool area gradient")
    xv_rate_max: float = param(
        0.5e-3 / 12e-3,
        unit="m/s",
        lo=0.0,
        lo_open=True,
        source=NOTES + " (full travel in 12 ms)",
        doc="spool rate limit",
    )
    xv_max: float = param(
        5e-4, unit="m", lo=0.0, lo_open=True, source=NOTES + " (k_v * u_max)", doc="spool travel limit"
    )
    u_max: float = param(10.0, unit="V", lo=0.0, lo_open=True, source="paper section 6", doc="input saturation")
    dp_lam: float = param(
        1e6,
        unit="Pa",
        lo=0.0,
        lo_open=True,
        source="ehservo (numerical regularisation)",
        doc="orifice laminar-transition pressure drop: below it flow is linear in the pressure drop, "
        "which bounds the stiffness of the sqrt in (2) near P_L = +-P_s",
    )

    def __post_init__(self) -> None:
        validate(self, "plant")


@jit
def saturate(u: float, limit: float) -> float:
    """Clip ``u`` to [−limit, limit]."""
    return min(max(u, -limit), limit)


@jit
def spool_derivatives(x_v: float, v_v: float, u: float, p: PlantVector) -> tuple[float, float]:
    """d(x_v)/dt [m/s] and d(v_v)/dt [m/s²] of the spool, eq. (1) in the time domain.

    ẍ_v = ω_v²·(k_v·sat(u) − x_v) − 2ξ_v·ω_v·ẋ_v, with two limits the paper lists:

    - rate limit: the spool moves no faster than ``xv_rate_max``; the velocity state
      stops growing at the limit, and the plant model projects it back onto the limit
      after every integration step (:func:`spool_project`), so there is no wind-up and
      the limit releases as soon as the spool force reverses;
    - travel limit: a hard mechanical stop at ±``xv_max`` on the spool *state* (eq. (1)
      describes the free spool; a real spool that meets its stop stays there). At the
      stop and not moving away from it (x_v ≥ xv_max with v_v ≥ 0, or the mirror
      image), the spool does not move outward (dx_v/dt = 0) and the stop's reaction
      cancels an outward acceleration, so no state runs past the travel and there is
      no wind-up: the spool leaves the stop as soon as the force of (1) points inward,
      without first "coming back" from beyond it. :func:`spool_project` clamps the
      position and removes an outward velocity after every integration step (an
      inelastic contact: one explicit step may still carry the state past the stop).
    """
    x_cmd = p.k_v * saturate(u, p.u_max)
    acc = p.omega_v * p.omega_v * (x_cmd - x_v) - 2.0 * p.xi_v * p.omega_v * v_v
    if (v_v >= p.xv_rate_max and acc > 0.0) or (v_v <= -p.xv_rate_max and acc < 0.0):
        acc = 0.0
    dxv = saturate(v_v, p.xv_rate_max)
    # the travel stop of (1): in contact (at or past the stop, not moving away) the spool stands still
    # outward and the stop takes any outward force; an inward force releases it at once
    at_top = x_v >= p.xv_max and v_v >= 0.0
    at_bottom = x_v <= -p.xv_max and v_v <= 0.0
    if (at_top and acc > 0.0) or (at_bottom and acc < 0.0):
        acc = 0.0
    if at_top or at_bottom:
        dxv = 0.0
    return dxv, acc


@jit
def spool_project(x_v: float, v_v: float, p: PlantVector) -> tuple[float, float]:
    """The spool state (x_v [m], v_v [m/s]) held within its limits after an integration step.

    Rate limit: the velocity state clipped to ±``xv_rate_max`` (the ODE stops accelerating
    at the limit, but one step can still carry the state past it; left there, the spool
    would keep moving at the full rate until the force reversed). Travel stop of eq. (1):
    the position clipped to ±``xv_max`` and an outward velocity at the stop set to 0 (the
    spool hits a hard stop and stays; a state beyond it would have to travel back before
    the port could close, the wind-up a real spool does not have).
    """
    v = saturate(v_v, p.xv_rate_max)
    x = saturate(x_v, p.xv_max)
    if (x >= p.xv_max and v > 0.0) or (x <= -p.xv_max and v < 0.0):
        v = 0.0
    return x, v


@jit
def spool_opening(x_v: float, p: PlantVector) -> float:
    """Effective port opening [m]: the spool position limited to the travel ±xv_max.

    The state itself stays within the travel after every step (:func:`spool_project`);
    this bound is for the Runge-Kutta stages in between, which may overshoot the stop.
    """
    return saturate(x_v, p.xv_max)


@jit
def signed_sqrt(dp: float, dp_lam: float) -> float:
    """sgn(Δp)·``√|Δp|`` [√Pa], made linear for ``|Δp|`` < dp_lam.

    The square root of (2) has infinite slope at Δp = 0 (load pressure reaching the
    supply pressure, e.g. against an end stop), which would make the pressure equation
    infinitely stiff; below ``dp_lam`` the flow is laminar-like, linear in Δp, and
    matches the turbulent law in value at Δp = ±dp_lam. The sign lets flow reverse
    when ``|P_L|`` exceeds P_s instead of producing a NaN.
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
