"""Sliding-mode control with integral action inside the boundary layer (law ``"smc-integral"``).

The conditional integrator of Seshagiri & Khalil (2005) on the paper's sliding variable
S₀ = λ²·e1 + 2λ·e2 + e3 (10), e = x − x_d:

    s    = S₀ + k_i·σ                                     (the law's sliding variable)
    σ̇    = −k_i·σ + φ·sat(s/φ)                            (conditional integrator)
    u    = u_eq − b̂⁻¹·K·switch(s/φ)                       (12), (20)

Inside the layer (``|s|`` < φ) the integrator equation is σ̇ = −k_i·σ + s = S₀: σ is the
integral of S₀, so at an equilibrium S₀ = 0 and a constant disturbance leaves **no**
offset (at rest e2 = e3 = 0, hence e1 = S₀/λ² = 0); the switching term then holds the
disturbance with k_i·σ. Outside the layer σ̇ = −k_i·σ ± φ: σ stays within ±φ/k_i and
decays towards its bound instead of winding up, so the reaching phase is that of the
plain SMC (the integrator "integrates only inside the layer"). Linearised in the layer
(sat, b̂ = b) the loop on S₀ has the characteristic polynomial p² + (K/φ)·p + (K/φ)·k_i:
k_i = K/(4φ) would be critically damped.

Requirements (Seshagiri & Khalil): K must exceed the disturbance ``|d|`` of (5) for the
state to reach the layer at all, since the integral's contribution k_i·σ is part of
the same saturated term (``|k_i·σ|`` ≤ φ). The paper's 1 kN load gives ``|d|`` ≈ 5.1e3 m/s³
plus friction, above the paper's K = 3500 m/s³, hence K = 8000 m/s³ here.

Tuning (docs/controllers.md): on the paper plant the in-layer loop starts a limit cycle
(the valve's lag) once λ·K/φ exceeds about 1.5e5 s⁻² (measured, the same for the variable
layer); the defaults λ = 180 s⁻¹, K/φ = 500 s⁻¹ keep the paper's product λ·K/φ =
90·1000 = 9e4 s⁻², trading the in-layer pole for a faster surface. k_i = 400 s⁻¹ puts
the in-layer poles at −250 ± 370j s⁻¹ (damping 0.56).

Discretisation at Ts with the saturated input held over the sample (exact for the
linear part): σ_{k+1} = e^{−k_i·Ts}·σ_k + (1 − e^{−k_i·Ts})/k_i · φ·sat(s_k/φ). It keeps
``|σ|`` ≤ φ/k_i exactly, and inside the layer it is σ_{k+1} = σ_k + (1 − e^{−k_i·Ts})/k_i·S₀_k,
an integrator of S₀ with gain ≈ Ts.

Signals: ``S`` is the law's sliding variable s (the one φ bounds, so the boundary-layer
metrics mean what they mean for the paper's SMC), ``S0`` the paper's S₀, ``sigma`` the
integrator state. Defaults tuned by ehservo on ``paper-nominal`` and
``paper-disturbance`` (docs/controllers.md).

References: S. Seshagiri, H. K. Khalil, "Robust output feedback regulation of minimum-phase
nonlinear systems using conditional integrators", Automatica 41(1), 2005; H. K. Khalil,
*Nonlinear Systems*, 3rd ed., 2002, §14.1 (sliding-mode regulation with integral control).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.control.smc import B_HAT_RULES, SWITCHING, SMCConfig, sign_of, smc_law, switch
from ehservo.plant.design import DesignVector

#: switching functions allowed here (sgn has no layer for the integrator to work in)
LAYER_SWITCHING = ("sat", "tanh")
SIGMA_STATE = 0
KHALIL = "Seshagiri & Khalil 2005"


@dataclasses.dataclass(frozen=True)
class IntegralSMCConfig:
    """Gains of the conditional-integrator SMC (keys ``controller.smc-integral.<name>``)."""

    K: float = param(
        8000.0, unit="m/s^3", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md)",
        doc="switching gain; must exceed |d| (the 1 kN load: ≈ 6.4e3 with friction)",
    )
    lam: float = param(
        180.0, unit="1/s", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md); paper: 90",
        doc="sliding-surface pole (10)", key="lambda",
    )
    phi: float = param(
        16.0, unit="m/s^2", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md)",
        doc="boundary-layer thickness on s = S0 + k_i*sigma",
    )
    k_i: float = param(
        400.0, unit="1/s", lo=0.0, lo_open=True, source=f"ehservo tuning; {KHALIL} (their k0)",
        doc="integrator gain; the integral is bounded by phi/k_i",
    )
    switching: str = param(
        "sat", choices=LAYER_SWITCHING, source=KHALIL, doc="switching function of s/phi (Seshagiri & Khalil: sat)"
    )
    b_hat: str = param(
        "nominal", choices=B_HAT_RULES, source="docs/design-notes.md §3.2", doc="estimate of the control gain b"
    )
    b_uncertainty: float = param(
        0.5, lo=0.0, hi=1.0, hi_open=True, source="paper section 4", doc="relative bound of b for geometric-mean b̂"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.smc-integral")


class IntegralSMCParams(NamedTuple):
    K: float
    lam: float
    phi: float
    k_i: float
    switching: float
    b_hat_factor: float
    decay: float  # exp(−k_i·Ts)
    gain: float  # (1 − exp(−k_i·Ts))/k_i [s]
    design: DesignVector


@jit
def conditional_integrator(sigma: float, s: float, phi: float, decay: float, gain: float) -> float:
    """σ one sample later: σ⁺ = decay·σ + gain·φ·sat(s/φ) (exact for the held input)."""
    return decay * sigma + gain * phi * min(max(s / phi, -1.0), 1.0)


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("S", "m/s^2", "the law's sliding variable s = S0 + k_i*sigma"),
    Signal("S0", "m/s^2", "the paper's sliding variable (10)"),
    Signal("sigma", "m/s", "conditional integrator (integral of S0 inside the layer)"),
    Signal("u_eq", "V", "equivalent control (12)"),
    Signal("u_sw", "V", "switching control"),
    Signal("b_hat", "m/(s^3*V)", "estimate of the control gain b"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: IntegralSMCParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_eq + u_sw [V]; logs s (as S), S0, σ, u_eq, u_sw, b̂."""
    u_eq, _, S0, b_hat = smc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, sign_of(m.u_prev), 0.0, p.lam, p.phi, 0, p.b_hat_factor,
        p.design,
    )
    sigma = state[SIGMA_STATE]
    s = S0 + p.k_i * sigma
    u_sw = -p.K / b_hat * switch(s / p.phi, int(p.switching))
    state[SIGMA_STATE] = conditional_integrator(sigma, s, p.phi, p.decay, p.gain)
    sig[SIG.S] = s
    sig[SIG.S0] = S0
    sig[SIG.sigma] = sigma
    sig[SIG.u_eq] = u_eq
    sig[SIG.u_sw] = u_sw
    sig[SIG.b_hat] = b_hat
    return u_eq + u_sw


@LAWS.register("smc-integral")
class IntegralSMC(Law):
    """SMC with a conditional integrator inside the boundary layer (Seshagiri & Khalil 2005)."""

    name = "smc-integral"
    Config = IntegralSMCConfig
    signals = SIGNALS
    n_state = 1
    step = step
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "K": (1000.0, 30000.0, True), "lambda": (20.0, 300.0, True), "phi": (0.5, 50.0, True),
        "k_i": (1.0, 500.0, True),
    }

    @classmethod
    def compile(cls, config: IntegralSMCConfig, ctx: CompileContext) -> IntegralSMCParams:
        decay = math.exp(-config.k_i * ctx.Ts)
        return IntegralSMCParams(
            K=config.K, lam=config.lam, phi=config.phi, k_i=config.k_i,
            switching=float(SWITCHING.index(config.switching)),
            b_hat_factor=SMCConfig(b_hat=config.b_hat, b_uncertainty=config.b_uncertainty).b_hat_factor(),
            decay=decay, gain=-math.expm1(-config.k_i * ctx.Ts) / config.k_i, design=ctx.design.vector(),
        )

    @classmethod
    def boundary_layer(cls, config: IntegralSMCConfig) -> float | None:
        """φ [m/s²], on the law's sliding variable s = S₀ + k_i·σ (logged as ``S``)."""
        return config.phi
