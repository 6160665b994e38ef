"""The compiled form shared by every controller: parameters, state and logged signals.

A controller is a *description* (frozen config dataclasses) plus an explicit *state*
array; nothing is hidden in the object. For the compiled loop, a configured controller
is flattened into :class:`CtrlVector` (floats, one NamedTuple type for every controller,
so the engine compiles once), the state lives in a float array laid out by the
``CS_*`` indices, and each sample writes its internal signals into an array laid out by
``CTRL_SIGNALS``.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np


class CtrlVector(NamedTuple):
    """Flattened controller configuration for the compiled loop (see ``composite``)."""

    Ts: float
    use_smc: float
    use_fuzzy: float
    use_pid: float
    open_loop: float
    K: float
    lam: float
    phi: float
    switching: float
    b_hat_factor: float
    N_e1: float
    N_e2: float
    N_du: float
    fuzzy_every: float
    u_fb_max: float
    Kp: float
    Ki: float
    Kd: float
    Tf: float
    Kff: float
    u_limit: float
    quantisation: float
    acceleration: float


# controller state layout
CS_U_PREV, CS_U_FB, CS_PID_I, CS_PID_D, CS_PID_E, CS_XF0, CS_XF1, CS_XF2, CS_STARTED = range(9)
N_CTRL_STATE = 9

# logged controller signals: name, unit
CTRL_SIGNALS: tuple[tuple[str, str], ...] = (
    ("x_meas", "m"),
    ("e1", "m"),
    ("e2", "m/s"),
    ("e3", "m/s^2"),
    ("S", "m/s^2"),
    ("u_eq", "V"),
    ("u_sw", "V"),
    ("u_fb", "V"),
    ("b_hat", "m/(s^3*V)"),
    ("u_p", "V"),
    ("u_i", "V"),
    ("u_d", "V"),
    ("u_cmd", "V"),
)
(CO_X_MEAS, CO_E1, CO_E2, CO_E3, CO_S, CO_U_EQ, CO_U_SW, CO_U_FB, CO_B_HAT, CO_U_P, CO_U_I, CO_U_D,
 CO_U_CMD) = range(len(CTRL_SIGNALS))
N_CTRL_SIGNALS = len(CTRL_SIGNALS)


def initial_controller_state() -> np.ndarray:
    """Controller state at reset: previous output, u_fb, PID integral and filter all zero."""
    return np.zeros(N_CTRL_STATE)


class Controller(Protocol):
    """What the engine needs from a controller (the Python-level protocol).

    The engine calls :meth:`step` once per sample k (t_k = k·Ts) with the true plant state
    ``y`` (layout of :mod:`ehservo.plant.servo`), its acceleration ``a`` [m/s²] and the
    reference row (x_d, ẋ_d, ẍ_d, x⃛_d), and holds the returned voltage [V] until the next
    sample. All state must be explicit and restored by :meth:`reset`.
    """

    @property
    def Ts(self) -> float: ...

    def reset(self) -> None: ...

    def step(self, k: int, y: np.ndarray, a: float, ref: np.ndarray) -> float: ...

    def signals(self) -> dict[str, float]: ...
