"""Double-ended cylinder and load: continuity (paper eq. 3), force balance (eq. 4), end stops.

States: piston position ``x`` [m] (0 = mid-stroke), velocity ``v`` [m/s], load pressure
``P_L`` = P_1 − P_2 [Pa].
"""

from __future__ import annotations

from ehservo._jit import jit_inline as jit
from ehservo.params import PlantVector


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
    entering like the spring (paper-notes §4).
    """
    return (P_L * p.A - p.k * x - F_f - F_ext - end_stop_force(x, v, p)) / p.m
