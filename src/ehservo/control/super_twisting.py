"""Super-twisting second-order sliding mode on the paper's sliding variable (law ``"stsmc"``).

The sliding variable is the paper's (10), S = λ²·e1 + 2λ·e2 + e3 with e = x − x_d. On the
design model (5), x⃛ = f(x) + b·u + d, the equivalent control of (12) cancels the known
dynamics and leaves a first-order system in S for a virtual input v [m/s³]:

    u = u_eq + v/b̂,    u_eq = b̂⁻¹·(−λ²·e2 − 2λ·e3 − f̂(x) + x⃛_d)                (12)
    Ṡ = v + Δ(t),      Δ = (f − f̂) + (b − b̂)·u + d                            (perturbation)

and v is the super-twisting algorithm (Levant 1993)::

    v = −k1·|S|^½·sgn(S) + w,     ẇ = −k2·sgn(S)

For a perturbation with a bounded rate, ``|Δ̇|`` ≤ L (Lipschitz in time), it makes S = Ṡ = 0
in finite time with a *continuous* control (the discontinuity is hidden in the
integral w, which converges to −Δ): no boundary layer and no chattering of the ideal
law. ehservo derives both gains from L with the factors Levant recommends,
k1 = 1.5·√L and k2 = 1.1·L (``c1``, ``c2`` change them).

Reaching time (Moreno & Osorio 2012): with ζ = (``|S|^½``·sgn S, w + Δ) and a quadratic
form V = ζᵀPζ, P > 0, V̇ ≤ −γ·V^½ whenever Q = −(AᵀP + PA) − L·(ε·e₁e₁ᵀ + PBBᵀP/ε) > 0
for some ε > 0 (A = [[−k1/2, ½], [−k2, 0]], B = e₂; the last term bounds the
perturbation), so S = Ṡ = 0 is reached before T = 2·V(0)^½/γ,
γ = λ_min(Q)·λ_min(P)^½/λ_max(P). Without perturbation their P =
½·[[4k2 + k1², −k1], [−k1, 2]] proves it for Levant's factors; with the full perturbation
a quadratic V needs larger factors (e.g. c1 = 3, c2 = 2). Both bounds are checked on the
design model in ``tests/unit/test_laws_family.py``, as is the signature of finite-time
convergence: the algorithm is homogeneous of degree −1, so S₀ → κ²·S₀ multiplies the
unperturbed reaching time by κ (an asymptotic law would add a constant instead).

Discretisation at the sample time Ts (the law's output is held, zero-order hold): forward
Euler, v_k = −k1·``|S_k|^½``·sgn S_k + w_k and w_{k+1} = w_k − Ts·k2·sgn S_k. With sampling the
ideal S = Ṡ = 0 becomes a band ``|S|`` = O(k2·Ts²), ``|Ṡ|`` = O(k2·Ts) (Levant 1993: the accuracy
of second-order sliding is quadratic in the sample time). An implicit-Euler variant
(Brogliato, Polyakov & Efimov 2020, solved in closed form) was tried and rejected: its
integral is reset to −S_k/Ts whenever the prediction lands on S = 0, so under a constant
perturbation Δ it settles at S = Ts·Δ, first-order accuracy (measured on paper-nominal at
λ = 90 s⁻¹: 148 µm steady-state error for every L from 5e4 to 2e6 m/s⁴, against 2–25 µm
for the explicit form). Seeber & Andritsch
(Automatica 173, 2025) give a "proper" implicit discretisation that avoids this; it is
not implemented.

Anti-windup: w is clamped to ±``w_max`` [m/s³] (the plant saturates at ±u_max, which
the integral of a sign cannot see). b̂ is the SMC's (docs/design-notes.md §3.2): the
nominal b of (5) at the measured load pressure and the sign of the previous command.

Defaults tuned by ehservo on ``paper-nominal`` and ``paper-disturbance``
(docs/controllers.md): λ = 200 s⁻¹ (the paper's 90 s⁻¹ gives 2.3 times the RMS error) and
L = 7e4 m/s⁴, so k1 = 397 m^½/s², k2 = 7.7e4 m/s⁴. A larger L tracks more tightly during
moves but the sampled, valve-lagged loop chatters more (the steady-state band grows
with k2); a smaller L recovers the 1 kN step more slowly.

References: A. Levant, "Sliding order and sliding accuracy in sliding mode control",
Int. J. Control 58(6), 1993; A. Levant, "Robust exact differentiation via sliding mode
technique", Automatica 34(3), 1998 (gains 1.5·√L, 1.1·L); J. A. Moreno, M. Osorio,
"Strict Lyapunov functions for the super-twisting algorithm", IEEE TAC 57(4), 2012;
B. Brogliato, A. Polyakov, D. Efimov, "The implicit discretization of the supertwisting
sliding-mode control algorithm", IEEE TAC 65(8), 2020.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.control.smc import B_HAT_RULES, SMCConfig, sign_of, smc_law
from ehservo.plant.design import DesignVector

#: Levant's recommended factors (Levant 1998; Moreno & Osorio 2012): k1 = C1·√L, k2 = C2·L
C1_LEVANT, C2_LEVANT = 1.5, 1.1
W_STATE = 0


@dataclasses.dataclass(frozen=True)
class STSMCConfig:
    """Gains of the super-twisting controller (keys ``controller.stsmc.<name>``)."""

    lam: float = param(
        200.0, unit="1/s", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md); paper: 90",
        doc="sliding-surface pole (10)",
        key="lambda",
    )
    L: float = param(
        7e4, unit="m/s^4", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md)",
        doc="assumed bound of the perturbation rate |dΔ/dt| on S; sets k1 = c1·√L and k2 = c2·L",
    )
    c1: float = param(
        C1_LEVANT, lo=0.0, lo_open=True, source="Levant 1998; Moreno & Osorio 2012",
        doc="square-root gain factor: k1 = c1·√L",
    )
    c2: float = param(
        C2_LEVANT, lo=1.0, lo_open=True, source="Levant 1998; Moreno & Osorio 2012",
        doc="integral gain factor: k2 = c2·L (> 1: the integral must outgrow the perturbation rate)",
    )
    w_max: float = param(
        2e5, unit="m/s^3", lo=0.0, lo_open=True, source="ehservo (anti-windup)",
        doc="clamp of the integral term w (|Δ| of the paper's 1 kN load is 5.1e3 m/s^3)",
    )
    b_hat: str = param(
        "nominal", choices=B_HAT_RULES, source="docs/design-notes.md §3.2", doc="estimate of the control gain b"
    )
    b_uncertainty: float = param(
        0.5, lo=0.0, hi=1.0, hi_open=True, source="paper section 4", doc="relative bound of b for geometric-mean b̂"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.stsmc")

    @property
    def k1(self) -> float:
        """Square-root gain k1 = c1·√L [m^½/s²]."""
        return self.c1 * math.sqrt(self.L)

    @property
    def k2(self) -> float:
        """Integral gain k2 = c2·L [m/s⁴]."""
        return self.c2 * self.L


class STSMCParams(NamedTuple):
    lam: float
    k1: float
    k2: float
    w_max: float
    Ts: float
    b_hat_factor: float
    design: DesignVector


@jit
def sgn(x: float) -> float:
    """sgn(x) with sgn(0) = 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@jit
def super_twisting_explicit(S: float, w: float, k1: float, k2: float, Ts: float) -> tuple[float, float]:
    """(v, w⁺): forward-Euler super-twisting, v = −k1·``|S|^½``·sgn S + w, w⁺ = w − Ts·k2·sgn S."""
    s = sgn(S)
    return -k1 * math.sqrt(abs(S)) * s + w, w - Ts * k2 * s


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("S", "m/s^2", "sliding variable (10)"),
    Signal("w_st", "m/s^3", "super-twisting integral w (converges to minus the perturbation)"),
    Signal("u_eq", "V", "equivalent control (12)"),
    Signal("u_sw", "V", "super-twisting term v/b̂"),
    Signal("b_hat", "m/(s^3*V)", "estimate of the control gain b"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: STSMCParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_eq + v/b̂ [V]; logs S, w, u_eq, u_sw = v/b̂, b̂."""
    u_eq, _, S, b_hat = smc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, sign_of(m.u_prev), 0.0, p.lam, 1.0, 0, p.b_hat_factor,
        p.design,
    )
    w = state[W_STATE]
    v, w_new = super_twisting_explicit(S, w, p.k1, p.k2, p.Ts)
    state[W_STATE] = min(max(w_new, -p.w_max), p.w_max)
    u_sw = v / b_hat
    sig[SIG.S] = S
    sig[SIG.w_st] = w
    sig[SIG.u_eq] = u_eq
    sig[SIG.u_sw] = u_sw
    sig[SIG.b_hat] = b_hat
    return u_eq + u_sw


@LAWS.register("stsmc")
class SuperTwistingSMC(Law):
    """Super-twisting second-order sliding mode on the paper's S (Levant; Moreno & Osorio gains)."""

    name = "stsmc"
    Config = STSMCConfig
    signals = SIGNALS
    n_state = 1
    step = step
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "L": (1e4, 2e6, True), "lambda": (20.0, 300.0, True), "c1": (0.5, 4.0, False),
    }

    @classmethod
    def compile(cls, config: STSMCConfig, ctx: CompileContext) -> STSMCParams:
        return STSMCParams(
            lam=config.lam, k1=config.k1, k2=config.k2, w_max=config.w_max, Ts=ctx.Ts,
            b_hat_factor=SMCConfig(b_hat=config.b_hat, b_uncertainty=config.b_uncertainty).b_hat_factor(),
            design=ctx.design.vector(),
        )
