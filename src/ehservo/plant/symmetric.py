"""The paper's plant: a double-ended (symmetric) cylinder driven by a servo-proportional valve.

Combines the valve (eqs. 1-2), the cylinder (eqs. 3-4) and friction (eqs. 6-7);
registered as plant model ``"symmetric"`` (the default).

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

Outputs: x, v, a (acceleration), p_L (the :data:`~ehservo.plant.base.MEASURED` four)
and the friction force F_f.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ehservo._jit import jit_inline
from ehservo.plant.base import PLANTS, ParameterSet, PlantModel, PlantVector, Signal, StateInfo, make_vector
from ehservo.plant.cylinder import CylinderParams, acceleration, pressure_rate
from ehservo.plant.design import DesignModel
from ehservo.plant.friction import STATIC, FrictionParams, friction
from ehservo.plant.parameters import OperatingLimits
from ehservo.plant.valve import SupplyParams, ValveParams, load_flow, spool_derivatives, spool_project

#: divergence: a state beyond this multiple of its physical range means the run blew up
DIVERGENCE_MULTIPLE = 100.0
#: through an end stop: more than this multiple of x_stop (the stops are stiff springs)
STOP_OVERTRAVEL = 2.0
#: the valve voltage for the no-load flow gain (flow per volt)
UNIT_VOLTAGE = 1.0  # V

GROUPS = {"supply": SupplyParams, "valve": ValveParams, "cylinder": CylinderParams, "friction": FrictionParams}
SymmetricVector = make_vector("SymmetricVector", GROUPS, __name__)


class SymmetricParams(ParameterSet):
    """Parameters of the symmetric plant: supply, valve, cylinder/load and friction (paper Table 1)."""

    GROUPS = GROUPS
    Vector = SymmetricVector
    DEFAULT_FILE = "mihajlov2002.toml"
    __slots__ = ()


@jit_inline
def derivatives(y: tuple, u: float, F_ext: float, p: PlantVector) -> tuple:
    """dy/dt of the full plant for the state 6-tuple (the engine's hot path).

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
def output(y: tuple, F_ext: float, p: PlantVector) -> tuple:
    """(x [m], v [m/s], a [m/s²], p_L [Pa], F_f [N]) at state ``y``.

    None depends on the valve voltage, so they are defined at a sample instant.
    """
    x, v, P_L, z, _x_v, _v_v = y
    F_f, _ = friction(v, z, p)
    return (x, v, acceleration(x, v, P_L, F_f, F_ext, p), P_L, F_f)


@jit_inline
def project(y: tuple, p: PlantVector) -> tuple:
    """Hold the spool state within its rate limit and its travel stop after each step.

    The ODE stops accelerating the spool at either limit (``spool_derivatives``), but one
    integration step can still carry the state past it: a velocity left above the rate
    limit would keep the spool moving at the full rate after the command asks it to slow
    down, and a position left beyond the stop (eq. (1)'s hard travel limit) would have to
    travel back before the port could close, a wind-up a real spool does not have
    (``valve.spool_project``).
    """
    x, v, P_L, z, x_v, v_v = y
    xs, vs = spool_project(x_v, v_v, p)
    return (x, v, P_L, z, xs, vs)


@PLANTS.register("symmetric")
class Symmetric(PlantModel):
    """Double-ended cylinder, servo-proportional valve, LuGre friction, end stops (the paper's plant)."""

    name = "symmetric"
    Params = SymmetricParams
    states = (
        StateInfo("x", "m", 0.1, "piston position (0 = mid-stroke)"),
        StateInfo("v", "m/s", 1.0, "piston velocity"),
        StateInfo("p_L", "Pa", 1e7, "load pressure P_1 - P_2"),
        StateInfo("z", "m", 1e-4, "LuGre bristle deflection"),
        StateInfo("x_v", "m", 5e-4, "spool position"),
        StateInfo("v_v", "m/s", 0.05, "spool velocity"),
    )
    outputs = (
        Signal("x", "m", "piston position"),
        Signal("v", "m/s", "piston velocity"),
        Signal("a", "m/s^2", "piston acceleration"),
        Signal("p_L", "Pa", "load pressure"),
        Signal("F_f", "N", "friction force"),
    )
    derivatives = derivatives
    output = output
    project = project

    @classmethod
    def modes(cls, p: Any) -> dict[str, np.ndarray]:
        """Estimated eigenvalues [1/s] of the fastest dynamics, each at its worst case.

        The flow stiffness is linearised with the spool fully open in the orifice's
        laminar region (its steepest slope); the hydraulic mode is that of the design
        model (5).
        """
        modes: dict[str, np.ndarray] = {
            "valve": np.roots([1.0, 2 * p.xi_v * p.omega_v, p.omega_v**2]),
            "end stop": np.roots([p.m, p.c_stop, p.k_stop]),
        }
        c = 4 * p.beta_e / p.V_t
        flow_slope = p.C_d * p.w * p.xv_max / math.sqrt(p.rho) / math.sqrt(p.dp_lam)
        modes["orifice pressure"] = np.array([-c * (flow_slope + p.C_tp)])
        modes["hydraulic"] = _design_model(p, 0.5).poles()
        modes["bristles"] = np.roots([p.m, p.sigma_1 + p.sigma_2, p.sigma_0 + p.k])
        if p.friction_model == STATIC:
            modes["static friction"] = np.array([-(p.F_s / p.v_eps + p.sigma_2) / p.m])
        return modes

    @classmethod
    def divergence_limits(cls, p: Any) -> np.ndarray:
        M = DIVERGENCE_MULTIPLE
        return np.array(
            [
                STOP_OVERTRAVEL * p.x_stop,
                M,  # m/s
                M * p.P_s,
                M * max(p.F_s, p.F_c) / p.sigma_0,  # the LuGre state never exceeds g(v) <= F_s/sigma_0
                M * p.xv_max,
                M * max(p.xv_rate_max, p.omega_v * p.xv_max),
            ]
        )

    @classmethod
    def operating_limits(cls, params: ParameterSet) -> OperatingLimits:
        return OperatingLimits(
            x_min=-params["x_stop"], x_max=params["x_stop"], u_max=params["u_max"], xv_max=params["xv_max"],
            xv_rate_max=params["xv_rate_max"],
        )

    @classmethod
    def design_model(cls, params: ParameterSet, uncertainty: float = 0.5) -> DesignModel:
        return _design_model(params.vector(), uncertainty)


def _design_model(p: Any, uncertainty: float) -> DesignModel:
    """Model (5) from the compiled parameters (the coefficients as printed, a3 and d corrected)."""
    c = 4.0 * p.beta_e / p.V_t
    return DesignModel(
        a1=c * p.C_tp * p.k / p.m,
        a2=p.k / p.m + c * p.A * p.A / p.m,
        a3=c * p.C_tp,
        m=p.m,
        k=p.k,
        A=p.A,
        b_gain=4.0 * p.beta_e * p.A / (p.V_t * p.m) * p.k_v * p.C_d * p.w,
        rho=p.rho,
        P_s=p.P_s,
        dp_lam=p.dp_lam,
        u_max=p.u_max,
        omega_h=math.sqrt(4.0 * p.beta_e * p.A**2 / (p.V_t * p.m)),
        q_per_volt=load_flow(p.k_v * UNIT_VOLTAGE, 0.0, p) / UNIT_VOLTAGE,
        uncertainty=uncertainty,
    )
