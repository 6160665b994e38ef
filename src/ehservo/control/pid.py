"""PID position controller (law ``"pid"``): the industrial baseline to compare the paper's law against.

Discrete parallel form at the controller sample time Ts, on the error e = x_d − x_m:

    u = Kff·ẋ_d + Kp·e + I + D
    I(k) = I(k−1) + Ki·Ts·e(k)                     (skipped while saturated the same way: clamping anti-windup)
    D(k) = Tf/(Tf+Ts)·D(k−1) + Kd/(Tf+Ts)·(e(k) − e(k−1))   (first-order filtered derivative, backward Euler)

Velocity feed-forward Kff [V/(m/s)] defaults to the inverse no-load valve-cylinder gain
A/(k_v·C_d·w·√(P_s/ρ)) of the design model, which is what a rig engineer sets first.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.plant.design import DesignModel

I_STATE, D_STATE, E_PREV = range(3)


@dataclasses.dataclass(frozen=True)
class PIDConfig:
    """PID gains (keys ``controller.pid.<name>``).

    Defaults tuned by ehservo on the paper scenarios (with velocity feed-forward): RMS error
    41 µm on paper-nominal, 1 kN recovered in 0.27 s; the loop starts to ring from Kp ≈ 800 V/m
    (hydraulic resonance at 522 rad/s).
    """

    Kp: float = param(500.0, unit="V/m", lo=0.0, source="ehservo tuning", doc="proportional gain")
    Ki: float = param(5000.0, unit="V/(m*s)", lo=0.0, source="ehservo tuning", doc="integral gain")
    Kd: float = param(0.0, unit="V*s/m", lo=0.0, source="ehservo tuning", doc="derivative gain")
    Tf: float = param(1e-3, unit="s", lo=0.0, lo_open=True, source="ehservo", doc="derivative filter time constant")
    velocity_ff: bool = param(
        True, source="ehservo", doc="add the no-load velocity feed-forward A/(k_v·C_d·w·√(P_s/ρ))·ẋ_d"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.pid")


class PIDParams(NamedTuple):
    Kp: float
    Ki: float
    Kd: float
    Tf: float
    Kff: float
    Ts: float
    u_limit: float


def velocity_feedforward_gain(design: DesignModel) -> float:
    """Inverse no-load velocity gain of valve and cylinder [V/(m/s)]: A / Q_L(1 V, P_L = 0), eq. (2)."""
    return design.A / design.q_per_volt


@jit
def pid_update(
    e: float, v_d: float, I: float, D: float, e_prev: float, Kp: float, Ki: float, Kd: float, Tf: float,
    Kff: float, Ts: float, u_limit: float,
) -> tuple[float, float, float, float]:
    """(u [V], new I, new D, u_p) for error e [m] and desired velocity v_d [m/s]."""
    u_p = Kp * e
    D_new = Tf / (Tf + Ts) * D + Kd / (Tf + Ts) * (e - e_prev)
    I_try = I + Ki * Ts * e
    u_try = Kff * v_d + u_p + I_try + D_new
    # clamping anti-windup: hold the integral while it would push further into saturation
    if (u_try > u_limit and e > 0.0) or (u_try < -u_limit and e < 0.0):
        I_try = I
    return Kff * v_d + u_p + I_try + D_new, I_try, D_new, u_p


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (Signal("u_p", "V", "proportional part"), Signal("u_i", "V", "integral part"),
           Signal("u_d", "V", "derivative part"))
SIG = signal_slots(SIGNALS)


@jit
def step(p: PIDParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """The PID output [V]; logs u_p, u_i, u_d."""
    e = -m.e1  # PID convention: error = reference − measurement
    u, I, D, u_p = pid_update(
        e, m.v_d, state[I_STATE], state[D_STATE], state[E_PREV], p.Kp, p.Ki, p.Kd, p.Tf, p.Kff, p.Ts, p.u_limit
    )
    state[I_STATE] = I
    state[D_STATE] = D
    state[E_PREV] = e
    sig[SIG.u_p] = u_p
    sig[SIG.u_i] = I
    sig[SIG.u_d] = D
    return u


@LAWS.register("pid")
class PID(Law):
    """PID with clamping anti-windup, filtered derivative and velocity feed-forward."""

    name = "pid"
    Config = PIDConfig
    signals = SIGNALS
    n_state = 3
    needs = frozenset({"x"})  # e1 and the reference's v_d: a position loop
    step = step
    # Ki up to 3e5: robust tunings pushed the old 5e4 bound; from Ki ≈ 2e5 the loop loses stability (Kp 180-500)
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {"Kp": (50.0, 2000.0, True), "Ki": (100.0, 3e5, True)}
    # the span of the dashboard's Kd slider: Kd = 0 (PI + feed-forward) gives a slider no scale; on
    # paper-nominal RMS e1 is 41 µm at Kd 0-0.3 V·s/m, 46 µm at 1, 222 µm at 2 (the loop rings), 484 µm at 5
    spans: ClassVar[dict[str, tuple[float, float]]] = {"Kd": (0.0, 5.0)}

    @classmethod
    def compile(cls, config: PIDConfig, ctx: CompileContext) -> PIDParams:
        d = ctx.design
        return PIDParams(
            Kp=config.Kp, Ki=config.Ki, Kd=config.Kd, Tf=config.Tf,
            Kff=velocity_feedforward_gain(d) if config.velocity_ff else 0.0, Ts=ctx.Ts, u_limit=d.u_max,
        )
