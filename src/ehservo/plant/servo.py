"""The full simulation model of the servo system: state layout and right-hand side.

Combines the valve (eqs. 1-2), the cylinder (eqs. 3-4) and friction (eqs. 6-7). This
module owns the state vector; every other part of ehservo refers to states through the
names and indices defined here.

=====  ======  ============  =================================  =========
index  name    unit          meaning                            scale
=====  ======  ============  =================================  =========
0      x       m             piston position (0 = mid-stroke)   0.1
1      v       m/s           piston velocity                    1
2      p_L     Pa            load pressure P_1 − P_2            1e7
3      z       m             LuGre bristle deflection           1e-4
4      x_v     m             spool position                     5e-4
5      v_v     m/s           spool velocity                     0.05
=====  ======  ============  =================================  =========

The scales are typical magnitudes, used for error norms and the divergence check
(states span ten orders of magnitude, so absolute tolerances must be per state).
"""

from __future__ import annotations

import numpy as np

from ehservo._jit import jit, jit_inline
from ehservo.params import PlantVector
from ehservo.plant.cylinder import acceleration, pressure_rate
from ehservo.plant.friction import friction
from ehservo.plant.valve import load_flow, spool_derivatives

STATE_NAMES = ("x", "v", "p_L", "z", "x_v", "v_v")
STATE_UNITS = ("m", "m/s", "Pa", "m", "m", "m/s")
STATE_SCALES = np.array([0.1, 1.0, 1e7, 1e-4, 5e-4, 0.05])
N_STATES = len(STATE_NAMES)
IX, IV, IP, IZ, IXV, IVV = range(N_STATES)


def initial_state(x0: float = 0.0) -> np.ndarray:
    """Initial state: at rest at position ``x0`` [m], zero pressure, relaxed bristles, spool centred."""
    y = np.zeros(N_STATES)
    y[IX] = x0
    return y


@jit_inline
def derivatives(y: tuple, u: float, F_ext: float, p: PlantVector) -> tuple:
    """dy/dt of the full plant for the state as a 6-tuple (the engine's hot path).

    ``u`` [V] is the valve voltage (saturated inside), ``F_ext`` [N] the external load
    force. Tuples stay in registers in compiled code; arrays would cost loads, stores and
    reference counting at every stage of the integrator.
    """
    x, v, P_L, z, x_v, v_v = y
    F_f, dz = friction(v, z, p)
    dxv, dvv = spool_derivatives(x_v, v_v, u, p)
    return (
        v,
        acceleration(x, v, P_L, F_f, F_ext, p),
        pressure_rate(load_flow(x_v, P_L, p), v, P_L, p),
        dz,
        dxv,
        dvv,
    )


@jit_inline
def as_tuple(y: np.ndarray) -> tuple:
    """The state array as the 6-tuple :func:`derivatives` takes."""
    return (y[0], y[1], y[2], y[3], y[4], y[5])


@jit_inline
def rhs_into(y: np.ndarray, u: float, F_ext: float, p: PlantVector, dy: np.ndarray) -> None:
    """Write dy/dt of the full plant into ``dy`` (array form of :func:`derivatives`)."""
    d = derivatives(as_tuple(y), u, F_ext, p)
    for j in range(N_STATES):
        dy[j] = d[j]


@jit
def rhs(t: float, y: np.ndarray, u: float, F_ext: float, p: PlantVector) -> np.ndarray:
    """dy/dt of the full plant, argument order (t, x, u, params) as everywhere in ehservo.

    The model is time-invariant; ``t`` is accepted for solver interfaces.
    """
    dy = np.empty(N_STATES)
    rhs_into(y, u, F_ext, p, dy)
    return dy


@jit
def plant_outputs(y: np.ndarray, F_ext: float, p: PlantVector) -> tuple[float, float]:
    """Acceleration a [m/s²] and friction force F_f [N] at state ``y`` (for logging and sensors).

    Neither depends on the valve voltage, so they are defined at a sample instant.
    """
    F_f, _ = friction(y[IV], y[IZ], p)
    return acceleration(y[IX], y[IV], y[IP], F_f, F_ext, p), F_f
