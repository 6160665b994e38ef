"""Adaptive robust control (ARC) on the design model (5), Yao's framework (law ``"arc"``).

Model (5) written linear in a parameter vector θ (docs/design-notes.md §2.1):

    x⃛ = θ1·φ1 + θ2·φ2 + θ3·φ3 + θ_b·g(P_L, sgn x_v)·u + d_n + Δ̃(t)
    φi = ∂f̂/∂θi:  φ1 = −a1ⁿ·x,  φ2 = −a2ⁿ·ẋ,  φ3 = −a3ⁿ·ẍ       (f̂ of the design model, eq. 5)

where aiⁿ and g (the b of (5) at the measured load pressure) are the design model's
nominal numbers, θ1..θ3 and θ_b the true coefficients relative to them (a_i = θi·aiⁿ,
b = θ_b·g), d_n [m/s³] the slowly varying part of the disturbance d of (5) and Δ̃ the
rest. Known bounds (the paper's "±50 % around their nominal values", section 4):
θi, θ_b ∈ [1 − δ, 1 + δ] with δ the design model's ``uncertainty``, d_n ∈ [−d_max, d_max],
``|Δ̃|`` ≤ δ_d.

With the sliding-type variable of the paper's SMC (10), z = S = λ²·e1 + 2λ·e2 + e3
(e = x − x_d), so that z = (p + λ)²·e1::

    ż = x⃛ − x⃛_d + 2λ·e3 + λ²·e2
    u = u_a + u_s1 + u_s2
    u_a  = (−λ²·e2 − 2λ·e3 − f̂(x; θ̂) + x⃛_d − d̂)/b̂,  b̂ = θ̂_b·g       (model compensation)
    u_s1 = −k_s·z/b_min,  b_min = (1 − δ)·g                        (linear stabilising feedback)
    u_s2 = −h²/(4ε)·z/b_min            (robust = "quadratic")      (robust feedback)
         = −(h/b_min)·tanh(κ·h·z/ε)    (robust = "tanh", κ = 0.2785)
    h    = Σ θ_M,i·|φi| + δ_d,  θ_M = θ_max − θ_min,  φ = (φ1, φ2, φ3, g·u_a, 1)
    θ̂̇   = Proj_θ̂(Γ·φ·z),  Γ = diag(γ_a1, γ_a2, γ_a3, γ_b, γ_d)

u_a is the SMC's equivalent control (12) (the same ``smc_law``) evaluated with the
estimated coefficients, minus d̂/b̂. Substituting gives the error equation

    ż = φᵀθ̃ + θ_b·g·(u_s1 + u_s2) + Δ̃,     θ̃ = θ − θ̂

(the b regressor g·u_a carries the part of the model compensation a gain error leaves
undone). h bounds ``|φᵀθ̃|`` + ``|Δ̃|`` because both θ and θ̂ lie in the box (``|θ̃i|`` ≤ θ_M,i); the
component-wise sum is never larger than Yao's ‖θ_M‖·‖φ‖. Both robust terms satisfy Yao's
two conditions (Yao & Tomizuka 1997; Yao et al. 2000):

    (i)  z·(θ_b·g·u_s2 + φᵀθ̃ + Δ̃) ≤ ε        (ii)  z·θ_b·g·u_s2 ≤ 0

(quadratic: −h²z²/(4ε) + ``h|z|`` ≤ ε; tanh: 0 ≤ ``|y|`` − y·tanh(κy/ε) ≤ ε, Polycarpou & Ioannou
1996), using θ_b/(1 − δ) ≥ 1. Hence, with V = z²/2 and θ̂ in the box (the projection):

- A (guaranteed transient, any adaptation gains, Γ = 0 included): V̇ ≤ −2k_s·V + ε, so
  z(t)² ≤ e^{−2k_s·t}·z(0)² + (ε/k_s)·(1 − e^{−2k_s·t}); from z(0) = 0, ``|z|`` ≤ √(ε/k_s) and
  ``|e1|`` ≤ √(ε/k_s)/λ² (the impulse response of 1/(p + λ)² is positive with area 1/λ²).
- B (asymptotic tracking): if from some time on Δ̃ = 0 (constant d_n and θ in the box),
  V + ½·θ̃ᵀΓ⁻¹θ̃ does not increase, and z → 0, hence e1 → 0.

Discontinuous projection (Yao & Tomizuka 1997): the rate's i-th component is set to 0
when θ̂i sits on its upper bound and the rate points out (or on its lower bound with
the rate below 0). Discretised at the controller sample Ts by explicit Euler, the
projected step can still overshoot a bound from inside the box, so the update is

    θ̂_{k+1} = min(max(θ̂_k + Ts·Proj(Γ·φ_k·z_k), θ_min), θ_max)

which equals the Euclidean projection of the Euler step onto the box: θ̂ stays inside
its bounds at every sample, exactly, and for diagonal Γ each component's step is
non-expansive, ``|θ̂_{k+1,i} − θi|`` ≤ ``|θ̂_{k,i} + Ts·Γi·φi·z − θi|`` for any θi in the bounds
(the discrete counterpart of θ̃ᵀ(Γ⁻¹Proj(Γτ) − τ) ≤ 0). u_k uses θ̂_k; θ̂_{k+1} is stored
for the next sample. Estimates start at the design model (θ̂ = 1, d̂ = 0).

The gain k_s is the guaranteed lower bound of the decay rate of z; the loop's actual
linear gain is (k_s + h²/(4ε))·b/b_min, i.e. twice that on the nominal plant (b_min is
half the nominal b). On the paper plant the valve lag limits this gain times λ as for
the layer laws (docs/controllers.md, "λ·K/φ"), which is why ε is large: the robust term
is sized for the largest h of the paper's moves (1.38e5 m/s³: gain 676 s⁻¹, λ·gain =
1.35e5 s⁻²; 222 s⁻¹ at rest), and the transient bound A is conservative (√(ε/k_s) =
447 m/s², ``|e1|`` ≤ 11 mm). Defaults tuned by ehservo on ``paper-nominal`` and
``paper-disturbance`` and checked under the paper's ±50 % (docs/controllers.md: 200 of
200 Monte Carlo draws keep the steady-state and recovery claims).

This is Yao's ARC applied to the reduced third-order design model every ehservo law is
designed on, with the SMC's z as the single design variable; it is not the three-step
pressure-level backstepping of Yao, Bu, Reedy & Chiu (2000) on the full-order model
(docs/controllers.md).

References: B. Yao, M. Tomizuka, "Adaptive robust control of SISO nonlinear systems in a
semi-strict feedback form", Automatica 33(5), 1997; B. Yao, F. Bu, J. Reedy,
G. T.-C. Chiu, "Adaptive robust motion control of single-rod hydraulic actuators: theory
and experiments", IEEE/ASME Trans. Mechatronics 5(1), 2000; M. M. Polycarpou,
P. A. Ioannou, "A robust adaptive nonlinear control design", Automatica 32(3), 1996.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.control.smc import sign_of, smc_law
from ehservo.errors import ConfigError
from ehservo.plant.design import DesignVector, f_hat

ROBUST = ("quadratic", "tanh")
QUADRATIC, TANH = range(len(ROBUST))
#: κ of 0 ≤ ``|y|`` − y·tanh(y/ε) ≤ κ·ε (Polycarpou & Ioannou 1996)
KAPPA_TANH = 0.2785
#: state: the relative coefficients θ1, θ2, θ3, θ_b and d̂ [m/s³]
TH_A1, TH_A2, TH_A3, TH_B, D_HAT = range(5)
N_THETA = 5
YAO = "Yao & Tomizuka 1997; Yao et al. 2000"
TUNED = "ehservo tuning (docs/controllers.md)"


@dataclasses.dataclass(frozen=True)
class ARCConfig:
    """Gains of the adaptive robust controller (keys ``controller.arc.<name>``)."""

    lam: float = param(
        200.0, unit="1/s", lo=0.0, lo_open=True, source=f"{TUNED}; paper's SMC: 90",
        doc="pole of z = S (10): z = (p + lambda)^2 e1", key="lambda",
    )
    k_s: float = param(
        100.0, unit="1/s", lo=0.0, source=f"{TUNED}; {YAO}",
        doc="linear feedback u_s1 = -k_s z / b_min: the guaranteed decay rate of z",
    )
    eps: float = param(
        2e7, unit="m^2/s^5", lo=0.0, lo_open=True, source=f"{TUNED}; {YAO}",
        doc="robust-term accuracy epsilon of condition (i): z*(b u_s2 + phi'theta~ + Delta) <= eps",
    )
    robust: str = param(
        "quadratic", choices=ROBUST, source=f"{YAO}; Polycarpou & Ioannou 1996",
        doc="robust term u_s2: -h^2 z/(4 eps b_min) or -(h/b_min) tanh(0.2785 h z/eps)",
    )
    gamma_a1: float = param(
        1e-4, unit="s^4/m^2", lo=0.0, source=TUNED, doc="adaptation gain of theta_1 = a1/a1_nominal",
    )
    gamma_a2: float = param(
        1e-4, unit="s^4/m^2", lo=0.0, source=TUNED, doc="adaptation gain of theta_2 = a2/a2_nominal",
    )
    gamma_a3: float = param(
        1e-4, unit="s^4/m^2", lo=0.0, source=TUNED, doc="adaptation gain of theta_3 = a3/a3_nominal",
    )
    gamma_b: float = param(
        3e-5, unit="s^4/m^2", lo=0.0, source=TUNED, doc="adaptation gain of theta_b = b/b_nominal",
    )
    gamma_d: float = param(
        8e4, unit="1/s^2", lo=0.0, source=TUNED,
        doc="adaptation gain of d_hat (sqrt(gamma_d): the rate at which d_hat follows a load step)",
    )
    d_max: float = param(
        1.5e4, unit="m/s^3", lo=0.0, source="ehservo: 3 x the 1 kN load's 5.1e3 m/s^3 (docs/design-notes.md §2.2)",
        doc="bound of the adapted disturbance |d_n| of (5)",
    )
    delta_d: float = param(
        0.0, unit="m/s^3", lo=0.0, source=YAO, doc="bound of the time-varying rest |Delta~| of d in h",
    )

    def __post_init__(self) -> None:
        validate(self, "controller.arc")

    def gammas(self) -> tuple[float, ...]:
        """Γ = diag(γ_a1, γ_a2, γ_a3, γ_b, γ_d) in the state's order."""
        return (self.gamma_a1, self.gamma_a2, self.gamma_a3, self.gamma_b, self.gamma_d)


class ARCParams(NamedTuple):
    lam: float
    k_s: float
    eps: float
    robust: float
    Ts: float
    gamma: np.ndarray  # Γ (diagonal) in the state's order
    th_min: np.ndarray  # θ_min in the state's order
    th_max: np.ndarray  # θ_max
    delta_d: float
    design: DesignVector
    only_a1: DesignVector  # the design with a2 = a3 = 0: f̂ of it is φ1
    only_a2: DesignVector
    only_a3: DesignVector


@jit
def scaled_design(d: DesignVector, s1: float, s2: float, s3: float) -> DesignVector:
    """The design model with its coefficients a1, a2, a3 multiplied by s1, s2, s3 (b's numbers unchanged)."""
    return DesignVector(s1 * d.a1, s2 * d.a2, s3 * d.a3, d.m, d.k, d.A, d.b_gain, d.sqrt_rho, d.P_s, d.dp_lam,
                        d.u_max)


@jit
def project(theta: float, rate: float, lo: float, hi: float) -> float:
    """Yao's discontinuous projection of one component's rate: 0 on a bound when it points out."""
    if (theta >= hi and rate > 0.0) or (theta <= lo and rate < 0.0):
        return 0.0
    return rate


@jit
def adapt(theta: float, rate: float, lo: float, hi: float, Ts: float) -> float:
    """One component of θ̂ one sample later: min(max(θ̂ + Ts·Proj(rate), θ_min), θ_max)."""
    return min(max(theta + Ts * project(theta, rate, lo, hi), lo), hi)


@jit
def robust_term(z: float, h: float, eps: float, b_min: float, kind: int) -> float:
    """u_s2 [V]: −h²·z/(4ε·b_min) (quadratic) or −(h/b_min)·tanh(κ·h·z/ε) (tanh)."""
    if kind == QUADRATIC:
        return -h * h * z / (4.0 * eps * b_min)
    return -h / b_min * math.tanh(KAPPA_TANH * h * z / eps)


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("S", "m/s^2", "z = S of (10), the ARC's design variable"),
    Signal("u_a", "V", "model compensation with the estimates (adaptive u_eq (12) - d_hat/b_hat)"),
    Signal("u_s1", "V", "linear stabilising feedback -k_s z/b_min"),
    Signal("u_s2", "V", "robust feedback (conditions (i), (ii))"),
    Signal("b_hat", "m/(s^3*V)", "estimate theta_b*g of the control gain b"),
    Signal("h_arc", "m/s^3", "bound h >= |phi' theta~| + |Delta~| of the robust term"),
    Signal("th_a1", "-", "estimate of a1/a1_nominal"),
    Signal("th_a2", "-", "estimate of a2/a2_nominal"),
    Signal("th_a3", "-", "estimate of a3/a3_nominal"),
    Signal("th_b", "-", "estimate of b/b_nominal"),
    Signal("d_hat", "m/s^3", "estimate of the disturbance d_n of (5)"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: ARCParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_a + u_s1 + u_s2 [V]; logs z (as S), u_a, u_s1, u_s2, b̂, h and the estimates."""
    d = p.design
    est = scaled_design(d, state[TH_A1], state[TH_A2], state[TH_A3])
    u_eq, _, z, b_hat = smc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, sign_of(m.u_prev), 0.0, p.lam, 1.0, 0, state[TH_B], est
    )
    d_hat = state[D_HAT]
    u_a = u_eq - d_hat / b_hat
    g = b_hat / state[TH_B]
    b_min = p.th_min[TH_B] * g
    phi1 = f_hat(m.x, m.v, m.a, p.only_a1)
    phi2 = f_hat(m.x, m.v, m.a, p.only_a2)
    phi3 = f_hat(m.x, m.v, m.a, p.only_a3)
    phi_b = g * u_a
    lo, hi = p.th_min, p.th_max
    h = p.delta_d + (hi[TH_A1] - lo[TH_A1]) * abs(phi1) + (hi[TH_A2] - lo[TH_A2]) * abs(phi2) + (
        hi[TH_A3] - lo[TH_A3]) * abs(phi3) + (hi[TH_B] - lo[TH_B]) * abs(phi_b) + (hi[D_HAT] - lo[D_HAT])
    u_s1 = -p.k_s * z / b_min
    u_s2 = robust_term(z, h, p.eps, b_min, int(p.robust))
    sig[SIG.S] = z
    sig[SIG.u_a] = u_a
    sig[SIG.u_s1] = u_s1
    sig[SIG.u_s2] = u_s2
    sig[SIG.b_hat] = b_hat
    sig[SIG.h_arc] = h
    sig[SIG.th_a1] = state[TH_A1]
    sig[SIG.th_a2] = state[TH_A2]
    sig[SIG.th_a3] = state[TH_A3]
    sig[SIG.th_b] = state[TH_B]
    sig[SIG.d_hat] = d_hat
    gm, Ts = p.gamma, p.Ts
    state[TH_A1] = adapt(state[TH_A1], gm[TH_A1] * phi1 * z, lo[TH_A1], hi[TH_A1], Ts)
    state[TH_A2] = adapt(state[TH_A2], gm[TH_A2] * phi2 * z, lo[TH_A2], hi[TH_A2], Ts)
    state[TH_A3] = adapt(state[TH_A3], gm[TH_A3] * phi3 * z, lo[TH_A3], hi[TH_A3], Ts)
    state[TH_B] = adapt(state[TH_B], gm[TH_B] * phi_b * z, lo[TH_B], hi[TH_B], Ts)
    state[D_HAT] = adapt(d_hat, gm[D_HAT] * z, lo[D_HAT], hi[D_HAT], Ts)  # its regressor is 1
    return u_a + u_s1 + u_s2


@LAWS.register("arc")
class ARC(Law):
    """Adaptive robust control (Yao) on the design model (5): projection adaptation + robust feedback."""

    name = "arc"
    Config = ARCConfig
    signals = SIGNALS
    n_state = N_THETA
    step = step
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "lambda": (50.0, 300.0, True), "k_s": (10.0, 1000.0, True), "eps": (1e5, 1e9, True),
        "gamma_d": (1e2, 1e6, True),
    }

    @classmethod
    def compile(cls, config: ARCConfig, ctx: CompileContext) -> ARCParams:
        delta = ctx.design.uncertainty
        if not 0.0 <= delta < 1.0:  # b_min = (1 − δ)·g must stay positive: u_s divides by it
            raise ConfigError("design.uncertainty", f"the ARC needs 0 <= uncertainty < 1, got {delta}")
        d = ctx.design.vector()
        rel_lo, rel_hi = 1.0 - delta, 1.0 + delta
        return ARCParams(
            lam=config.lam, k_s=config.k_s, eps=config.eps, robust=float(ROBUST.index(config.robust)), Ts=ctx.Ts,
            gamma=np.array(config.gammas(), dtype=np.float64),
            th_min=np.array([rel_lo, rel_lo, rel_lo, rel_lo, -config.d_max]),
            th_max=np.array([rel_hi, rel_hi, rel_hi, rel_hi, config.d_max]),
            delta_d=config.delta_d, design=d, only_a1=scaled_design(d, 1.0, 0.0, 0.0),
            only_a2=scaled_design(d, 0.0, 1.0, 0.0), only_a3=scaled_design(d, 0.0, 0.0, 1.0),
        )

    @classmethod
    def initial_state(cls, config: ARCConfig) -> np.ndarray:
        """θ̂ = 1 (the design model's coefficients), d̂ = 0."""
        state = np.ones(N_THETA)
        state[D_HAT] = 0.0
        return state
