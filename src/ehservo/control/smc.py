"""Sliding-mode control with a fixed boundary layer, paper eqs. (10)-(14) and (20). Law ``"smc"``.

::

    S    = λ²·e1 + 2λ·e2 + e3                                   (10)
    u_eq = b̂⁻¹·(−λ²·e2 − 2λ·e3 − f̂(x) + x⃛_d)                    (12, with the third
                                                                   derivative: design-notes §2)
    u_sw = −b̂⁻¹·K·switch(S/φ),  switch = tanh | sat | sgn        (14), (20)

with e = x − x_d and f̂ = −â1·x − â2·ẋ − â3·ẍ from the design model (5).

b̂ (docs/design-notes.md §3): by default the nominal b of (5) at the measured load
pressure, with sgn(x_v) taken from the previous control output (the law would otherwise
depend on its own result). The paper's rule b̂ = √(b_min·b_max) with ±50 % bounds is
available as ``b_hat = "geometric-mean"``: it is 0.866·b_nominal, so the true gain exceeds
the estimate by 15 %, and then the error dynamics outside the boundary layer have a real
unstable root (+110 s⁻¹ at b/b̂ = 1.155): on the full plant the state leaves the layer
after about 0.125 s and swings between the end stops. ehservo offers it so users can see
that, not as a recommended setting.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.plant.design import DesignVector, control_gain, f_hat

SWITCHING = ("tanh", "sat", "sgn")
TANH, SAT, SGN = range(len(SWITCHING))
B_HAT_RULES = ("nominal", "geometric-mean")
PAPER = "paper section 6"


@dataclasses.dataclass(frozen=True)
class SMCConfig:
    """Gains of the sliding-mode controller (keys ``controller.smc.<name>``), paper defaults."""

    K: float = param(3500.0, unit="m/s^3", lo=0.0, source=PAPER, doc="switching gain")
    lam: float = param(90.0, unit="1/s", lo=0.0, lo_open=True, source=PAPER, doc="sliding-surface pole", key="lambda")
    phi: float = param(3.5, unit="m/s^2", lo=0.0, lo_open=True, source=PAPER, doc="boundary-layer thickness")
    switching: str = param("tanh", choices=SWITCHING, source="paper eqs. (14), (20)", doc="switching function")
    b_hat: str = param(
        "nominal", choices=B_HAT_RULES, source="docs/design-notes.md §3", doc="estimate of the control gain b"
    )
    b_uncertainty: float = param(
        0.5, lo=0.0, hi=1.0, hi_open=True, source="paper section 4", doc="relative bound of b for geometric-mean b̂"
    )
    disturbance_observer: bool = param(
        False, source="issue 17; docs/estimators.md (adrc / disturbance observer)",
        doc="subtract the estimator's disturbance estimate d̂ in the equivalent control: "
        "u_eq = b̂⁻¹(−λ²e2 − 2λe3 − f̂ − d̂ + x⃛_d) (needs an estimator providing d, e.g. 'eso')",
    )

    def __post_init__(self) -> None:
        validate(self, "controller.smc")

    def b_hat_factor(self) -> float:
        """b̂ / b_nominal: 1, or √((1−δ)(1+δ)) for the paper's geometric mean of the bounds (9)."""
        if self.b_hat == "nominal":
            return 1.0
        d = self.b_uncertainty
        return math.sqrt((1.0 - d) * (1.0 + d))


class SMCParams(NamedTuple):
    K: float
    lam: float
    phi: float
    switching: float
    b_hat_factor: float
    design: DesignVector
    dob: float = 0.0


@jit
def switch(s: float, kind: int) -> float:
    """Switching function of S/φ: 0 = tanh (20), 1 = sat (linear inside the layer), 2 = sgn (14)."""
    if kind == TANH:
        return math.tanh(s)
    if kind == SAT:
        return min(max(s, -1.0), 1.0)
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


@jit
def smc_law(
    e1: float, e2: float, e3: float, x: float, v: float, a: float, jerk_d: float, P_L: float, sgn_xv: float,
    K: float, lam: float, phi: float, switching: int, b_hat_factor: float, d: DesignVector,
) -> tuple[float, float, float, float]:
    """(u_eq [V], u_sw [V], S [m/s²], b̂ [m/(s³·V)]) of eqs. (10), (12), (20).

    ``x, v, a`` are the measured states, ``jerk_d`` = x⃛_d [m/s³], ``d`` the design model.
    """
    S = lam * lam * e1 + 2.0 * lam * e2 + e3
    b_hat = b_hat_factor * control_gain(P_L, sgn_xv, d)
    u_eq = (-lam * lam * e2 - 2.0 * lam * e3 - f_hat(x, v, a, d) + jerk_d) / b_hat
    u_sw = -K / b_hat * switch(S / phi, switching)
    return u_eq, u_sw, S, b_hat


@jit
def sign_of(u: float) -> float:
    """sgn(u) with sgn(0) = 0 (the valve-opening sign assumed from the previous command)."""
    return 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("S", "m/s^2", "sliding variable (10)"),
    Signal("u_eq", "V", "equivalent control (12)"),
    Signal("u_sw", "V", "switching control (20)"),
    Signal("b_hat", "m/(s^3*V)", "estimate of the control gain b"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: SMCParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_eq + u_sw [V]; logs S, u_eq, u_sw, b̂."""
    u_eq, u_sw, S, b_hat = smc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, sign_of(m.u_prev), p.K, p.lam, p.phi, int(p.switching),
        p.b_hat_factor, p.design,
    )
    if p.dob != 0.0:  # disturbance observer: −d̂/b̂ in u_eq (the default branch is untouched)
        u_eq -= m.d / b_hat
    sig[SIG.S] = S
    sig[SIG.u_eq] = u_eq
    sig[SIG.u_sw] = u_sw
    sig[SIG.b_hat] = b_hat
    return u_eq + u_sw


@LAWS.register("smc")
class SMC(Law):
    """Sliding-mode control with a fixed boundary layer (eqs. 10-14, 20)."""

    name = "smc"
    Config = SMCConfig
    signals = SIGNALS
    step = step
    needs: ClassVar[frozenset[str]] = frozenset({"x", "v", "a", "p_L"})
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "K": (500.0, 20000.0, True), "lambda": (20.0, 300.0, True), "phi": (0.5, 50.0, True),
    }

    @classmethod
    def compile(cls, config: SMCConfig, ctx: CompileContext) -> SMCParams:
        return SMCParams(
            K=config.K, lam=config.lam, phi=config.phi, switching=float(SWITCHING.index(config.switching)),
            b_hat_factor=config.b_hat_factor(), design=ctx.design.vector(),
            dob=1.0 if config.disturbance_observer else 0.0,
        )

    @classmethod
    def needs_for(cls, config: SMCConfig) -> frozenset[str]:
        """What the law reads with ``config``: also the disturbance estimate d with the observer on."""
        return cls.needs | {"d"} if getattr(config, "disturbance_observer", False) else cls.needs

    @classmethod
    def boundary_layer(cls, config: SMCConfig) -> float | None:
        return config.phi
