"""Cylinder friction: the LuGre dynamic model (paper eqs. 6-7) and a static alternative.

State: the LuGre bristle deflection ``z`` [m]. Inputs: piston velocity ``v`` [m/s].
Output: friction force ``F_f`` [N], positive when it opposes positive motion.

All functions take the parameters as a plant model's generated parameter vector ``p`` (or
plain floats) and are compiled with :func:`ehservo._jit.jit`; the same functions run
in the engine's compiled loop and when called from Python.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ehservo._jit import jit_inline as jit
from ehservo.config.fields import param, validate
from ehservo.errors import ConfigError
from ehservo.plant.base import PlantVector
from ehservo.plant.vecmath import exp_nonpos, tanh

TABLE1 = "paper Table 1"
NOTES = "docs/design-notes.md §1"

FRICTION_MODELS = ("lugre", "static")


@dataclasses.dataclass(frozen=True)
class FrictionParams:
    """Cylinder friction: LuGre (6)-(7), or a static Stribeck model."""

    friction_model: str = param(
        "lugre", choices=FRICTION_MODELS, source="paper section 3", doc="friction model"
    )
    F_s: float = param(260.0, unit="N", lo=0.0, source=TABLE1, doc="static (break-away) friction")
    F_c: float = param(200.0, unit="N", lo=0.0, source=TABLE1, doc="Coulomb friction")
    sigma_0: float = param(
        1.2e6, unit="N/m", lo=0.0, lo_open=True, source=TABLE1 + " (unit printed m/s)", doc="bristle stiffness"
    )
    sigma_1: float = param(
        300.0, unit="N*s/m", lo=0.0, source=TABLE1 + " (printed sigma_1e)", doc="bristle damping"
    )
    sigma_2: float = param(
        60.0, unit="N*s/m", lo=0.0, source=TABLE1 + " (printed F_visc; k_v in eq. 6)", doc="viscous friction"
    )
    v_s: float = param(0.1, unit="m/s", lo=0.0, lo_open=True, source=TABLE1, doc="Stribeck velocity")
    v_eps: float = param(
        1e-4, unit="m/s", lo=0.0, lo_open=True, source="ehservo",
        doc="static model only: width of the tanh that replaces sgn(v) (an ODE cannot integrate a jump)",
    )

    def __post_init__(self) -> None:
        validate(self, "plant")
        if self.F_s < self.F_c:
            raise ConfigError(
                "plant.F_s", f"static friction must be >= Coulomb friction F_c = {self.F_c:g} N, got {self.F_s:g}"
            )

LUGRE = FRICTION_MODELS.index("lugre")
STATIC = FRICTION_MODELS.index("static")


@jit
def stribeck_curve(v: float, F_c: float, F_s: float, v_s: float) -> float:
    """Magnitude of the steady sliding friction without viscous part [N] (eq. 7, σ0·g(v)).

    The exponential is :func:`~ehservo.plant.vecmath.exp_nonpos` (a libm call would keep the
    Monte Carlo lanes from vectorising); :func:`stribeck_curve_array` applies it to arrays.
    """
    r = v / v_s
    return F_c + (F_s - F_c) * exp_nonpos(-(r * r))


@jit
def stribeck_curve_array(v: np.ndarray, F_c: float, F_s: float, v_s: float) -> np.ndarray:
    """:func:`stribeck_curve` of every element of a 1-D array (the same arithmetic as the simulation)."""
    out = np.empty(v.size)
    for i in range(v.size):
        out[i] = stribeck_curve(v[i], F_c, F_s, v_s)
    return out


@jit
def lugre_dz_at(v: float, z: float, s: float, p: PlantVector) -> float:
    """:func:`lugre_dz` given the Stribeck value s = σ0·g(v) [N] (computed once per call of :func:`friction`)."""
    g = s / p.sigma_0
    return v - abs(v) * z / g


@jit
def lugre_dz(v: float, z: float, p: PlantVector) -> float:
    """Bristle-deflection rate dz/dt [m/s], eq. (7): dz/dt = v − ``|v|``·z/g(v)."""
    return lugre_dz_at(v, z, stribeck_curve(v, p.F_c, p.F_s, p.v_s), p)


@jit
def lugre_force(v: float, z: float, dz: float, p: PlantVector) -> float:
    """LuGre friction force [N], eq. (6): F_f = σ0·z + σ1·dz/dt + σ2·v."""
    return p.sigma_0 * z + p.sigma_1 * dz + p.sigma_2 * v


@jit
def static_force_at(v: float, s: float, p: PlantVector) -> float:
    """:func:`static_force` given the Stribeck value s [N]."""
    return tanh(v / p.v_eps) * s + p.sigma_2 * v


@jit
def static_force(v: float, p: PlantVector) -> float:
    """Static Coulomb + Stribeck + viscous friction [N].

    sgn(v) is replaced by tanh(v/v_eps): a fixed-step integrator cannot integrate the
    jump of an ideal Coulomb law (it would chatter at v = 0).
    """
    return static_force_at(v, stribeck_curve(v, p.F_c, p.F_s, p.v_s), p)


@jit
def friction(v: float, z: float, p: PlantVector) -> tuple[float, float]:
    """Friction force [N] and dz/dt [m/s] for the selected model.

    The static model has no internal state: its dz/dt is 0 so z stays at its initial value.
    Both models share one Stribeck value: where the lanes evaluate both branches (as a
    select, the model being a per-lane value) that is one exp per stage instead of two.
    """
    s = stribeck_curve(v, p.F_c, p.F_s, p.v_s)
    if p.friction_model == STATIC:
        return static_force_at(v, s, p), 0.0
    dz = lugre_dz_at(v, z, s, p)
    return lugre_force(v, z, dz, p), dz


def steady_state_friction(v: np.ndarray | float, fp: FrictionParams) -> np.ndarray:
    """The steady-state friction-velocity curve [N] (paper Fig. 2), vectorised.

    At constant velocity the LuGre state settles at z_ss = sgn(v)·g(v), so
    F_ss = sgn(v)·σ0·g(v) + σ2·v — the Stribeck curve plus viscous friction.
    """
    v = np.asarray(v, dtype=float)
    g = stribeck_curve_array(np.ascontiguousarray(v.ravel()), fp.F_c, fp.F_s, fp.v_s).reshape(v.shape)
    return np.sign(v) * g + fp.sigma_2 * v
