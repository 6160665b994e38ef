"""Double-ended cylinder and load: continuity (paper eq. 3), force balance (eq. 4), end stops.

States: piston position ``x`` [m] (0 = mid-stroke), velocity ``v`` [m/s], load pressure
``P_L`` = P_1 − P_2 [Pa].
"""

from __future__ import annotations

import dataclasses

from ehservo._jit import jit_inline as jit
from ehservo.config.fields import param, validate
from ehservo.plant.base import PlantVector

TABLE1 = "paper Table 1"
NOTES = "docs/design-notes.md §1"


@dataclasses.dataclass(frozen=True)
class CylinderParams:
    """Double-ended cylinder and load: continuity (3), force balance (4), end stops."""

    A: float = param(3.2673e-4, unit="m^2", lo=0.0, lo_open=True, source=TABLE1, doc="actuator ram area")
    V_t: float = param(6.535e-5, unit="m^3", lo=0.0, lo_open=True, source=TABLE1, doc="total actuator volume")
    beta_e: float = param(1e9, unit="Pa", lo=0.0, lo_open=True, source=TABLE1, doc="effective bulk modulus")
    C_tp: float = param(
        2e-12, unit="m^3/(s*Pa)", lo=0.0, source=TABLE1 + " (printed C_lp)", doc="total leakage coefficient"
    )
    m: float = param(24.0, unit="kg", lo=0.0, lo_open=True, source=TABLE1, doc="mass of actuator and load")
    k: float = param(16010.0, unit="N/m", lo=0.0, source=TABLE1, doc="load spring constant")
    x_stop: float = param(
        0.1, unit="m", lo=0.0, lo_open=True, source=NOTES + " (stroke V_t/A = 0.2 m, x=0 mid-stroke)",
        doc="end stops at x = +-x_stop",
    )
    k_stop: float = param(
        1e8, unit="N/m", lo=0.0, source=NOTES + " (stiff contact)", doc="end-stop contact stiffness"
    )
    c_stop: float = param(
        7e4, unit="N*s/m", lo=0.0, source="ehservo (about 0.7 of critical damping of m on k_stop)",
        doc="end-stop contact damping",
    )

    def __post_init__(self) -> None:
        validate(self, "plant")


@jit
def pressure_rate(Q_L: float, v: float, P_L: float, p: PlantVector) -> float:
    """dP_L/dt [Pa/s] from continuity, eq. (3): Q_L = A·v + C_tp·P_L + V_t/(4β_e)·dP_L/dt."""
    return 4.0 * p.beta_e / p.V_t * (Q_L - p.A * v - p.C_tp * P_L)


@jit
def end_stop_force(x: float, v: float, p: PlantVector) -> float:
    """Contact force of the end stops [N], opposing motion into the stop.

    A stiff spring-damper (k_stop, c_stop) acting only while the piston is past
    ±x_stop; the force only pushes (never pulls the piston into the stop), so the
    damping term is cut where it would make the total force change sign.
    """
    if x > p.x_stop:
        return max(p.k_stop * (x - p.x_stop) + p.c_stop * v, 0.0)
    if x < -p.x_stop:
        return min(p.k_stop * (x + p.x_stop) + p.c_stop * v, 0.0)
    return 0.0


@jit
def acceleration(x: float, v: float, P_L: float, F_f: float, F_ext: float, p: PlantVector) -> float:
    """Piston acceleration [m/s²] from the force balance, eq. (4).

    P_L·A = m·ẍ + k·x + F_f + F_ext (+ end-stop force). F_ext is an external load force
    entering like the spring (docs/design-notes.md §4).
    """
    return (P_L * p.A - p.k * x - F_f - F_ext - end_stop_force(x, v, p)) / p.m
