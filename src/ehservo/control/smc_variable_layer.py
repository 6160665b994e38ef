"""Sliding-mode control with a time-varying boundary layer (law ``"smc-variable-layer"``).

Slotine's balance condition (Slotine 1984; Slotine & Li, *Applied Nonlinear Control*,
1991, §7.2) on the paper's sliding variable (10), S = λ²·e1 + 2λ·e2 + e3, e = x − x_d::

    K(x)  = K0 + k_F·F̂(x) + k_U·|û(x)|                               [m/s³]
    F̂(x)  = δ·(|â1·x| + |â2·ẋ| + |â3·ẍ|),   û(x) = b̂·u_eq = −λ²·e2 − 2λ·e3 − f̂(x) + x⃛_d
    K_d   = K(x_d)                                                  (the gain along the reference)
    φ̇ + λ_φ·φ       = β_d·K_d        if K_d ≥ λ_φ·φ/β_d            (balance condition, 7.46)
    φ̇ + λ_φ·φ/β_d²  = K_d/β_d        otherwise
    K̄     = max(K(x) − K_d + λ_φ·φ/β_d, 0)                         (7.45; = K − φ̇ for β_d = 1)
    u     = u_eq − b̂⁻¹·K̄·sat(S/φ)                                  (12), (20)

K(x) is the switching gain the sliding condition asks for (Slotine & Li 7.28, the
paper's (17) corrected in docs/design-notes.md §2.3: K ≥ β·(F + η) + (β − 1)·``|û|`` + β·D):
K0 [m/s³] covers the disturbance d of (5) (friction, load) and the reaching margin η;
F̂ is the bound of ``|f − f̂|`` when each coefficient of (5) is off by δ
(``DesignModel.f_bound``; δ is the design model's ``uncertainty``, 0.5 in the paper),
weighed by ``k_F`` (Slotine: β = √3 for ±50 %); û is the model-compensating part of
the control in m/s³, weighed by ``k_U`` (Slotine: β − 1 = 0.73 for ±50 %: the part of
û a gain error b/b̂ ≠ 1 leaves uncompensated). k_F = k_U = 0 gives a constant K and
layer (the paper's SMC with K = K0, φ = K0/λ_φ).
The balance condition makes the in-layer loop a first-order filter of S with
bandwidth λ_φ (inside the layer K̄·S/φ ≈ λ_φ·S), whatever K_d is: where the reference
asks for a large gain (fast motion) the layer widens instead of the loop gain rising,
so the in-layer pole never leaves the band the valve allows (docs/design-notes.md §1.3:
about 1000 s⁻¹ at the paper's 250 Hz valve). Slotine & Li choose λ_φ = λ; ehservo keeps
it separate (the paper's own in-layer pole is K/φ = 3500/3.5 = 1000 s⁻¹, and λ_φ = λ =
90 s⁻¹ would make φ eleven times thicker than the paper's layer).

β_d ≥ 1 is the gain margin of b̂ at the desired state (eq. 19); with β_d = 1 (default,
b̂ = nominal b) both branches are φ̇ + λ_φ·φ = K_d. Both branches have the same
equilibrium φ = β_d·K_d/λ_φ and approach it monotonically (fast when φ must grow, by
β_d² slower when it may shrink), so for K_d held over a sample the update

    φ_{k+1} = φ* + (φ_k − φ*)·exp(−a·Ts),   φ* = β_d·K_d/λ_φ,  a = λ_φ or λ_φ/β_d²

is the exact solution (the branch cannot change within the sample). At the first sample
φ starts at its equilibrium β_d·K(x_d(0))/λ_φ (Slotine & Li's initial condition).
:meth:`VariableLayerSMC.boundary_layer` reports the nominal layer at rest at x_d = 0,
β_d·K0/λ_φ; the layer in use is logged as ``phi``. K̄ is clipped at 0 (a negative
switching gain would push the state away from S = 0; it can only happen while φ lags a
rising K_d and the tracking error already makes K(x) < K_d).

What this law does and does not do: the steady-state error at rest is set by the in-layer
gain, e1 ≈ ``|d|``/(λ_φ·λ²), the same as the paper's SMC for the same K/φ. Its gain is in
robustness: K0 can be raised above the 1 kN load's ``|d|`` ≈ 6.4e3 m/s³ (with friction)
without raising the in-layer gain, so the load is held with a finite offset instead of
the fixed-layer SMC's drift (docs/controllers.md).

Defaults tuned by ehservo on ``paper-nominal`` and ``paper-disturbance``
(docs/controllers.md): K0 = 5000 m/s³, k_F = 0.5 and k_U = 0.73 (the layer is then
10 m/s² at rest at x_d = 0, 18 m/s² at the 50 mm hold and up to 114 m/s² at the peak
speed of the paper's moves); λ = 250 s⁻¹ and λ_φ = 500 s⁻¹. The in-layer loop starts a limit cycle (the
valve's lag) once λ·λ_φ exceeds about 1.5e5–2e5 s⁻² (measured); the defaults keep
λ·λ_φ = 1.25e5 s⁻², and the steady-state error at rest falls as 1/(λ_φ·λ²). A larger
k_F (Slotine's √3) adds chattering through the a2·``|ẋ|`` term of F̂ without a measurable gain.
k_U = β − 1 = 0.73 (Slotine's value for ±50 %) costs nothing measurable on the nominal
plant and is what keeps a plant with half the valve gain tracking (``--set
plant.k_v=2.5e-5``: RMS e1 0.71 mm on paper-nominal against 24 mm with k_U = 0); a plant
with 1.5 times the gain raises the in-layer gain to 1.5·λ_φ and limit-cycles at these
defaults (docs/controllers.md).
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
from ehservo.plant.design import DesignVector, f_hat

#: switching functions allowed here (sgn has no layer)
LAYER_SWITCHING = ("sat", "tanh")
PHI_STATE, STARTED_STATE = range(2)
SLOTINE = "Slotine & Li 1991, Applied Nonlinear Control §7.2"


@dataclasses.dataclass(frozen=True)
class VariableLayerConfig:
    """Gains of the variable-boundary-layer SMC (keys ``controller.smc-variable-layer.<name>``)."""

    K0: float = param(
        5000.0, unit="m/s^3", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md)",
        doc="switching gain at rest: covers the disturbance d (friction, load) and the margin eta",
    )
    k_F: float = param(
        0.5, lo=0.0, source="ehservo tuning; Slotine & Li use beta = sqrt(3) for ±50 %",
        doc="weight of the model-error bound F(x) = delta*(|a1 x| + |a2 v| + |a3 a|) in K(x)",
    )
    k_U: float = param(
        0.73, lo=0.0, source="Slotine & Li: beta - 1 = 0.73 for ±50 % (eq. 7.28)",
        doc="weight of |u_hat| = |b_hat*u_eq| in K(x): covers the gain error of b_hat",
    )
    lam: float = param(
        250.0, unit="1/s", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md); paper: 90",
        doc="sliding-surface pole (10)", key="lambda",
    )
    lambda_phi: float = param(
        500.0, unit="1/s", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md)",
        doc="bandwidth of the balance condition (the in-layer pole); Slotine & Li take lambda",
    )
    beta_d: float = param(
        1.0, lo=1.0, source=SLOTINE, doc="gain margin of b_hat at the desired state (eq. 19); 1 = b known",
    )
    switching: str = param(
        "sat", choices=LAYER_SWITCHING, source=SLOTINE, doc="switching function of S/phi (Slotine: sat)"
    )
    b_hat: str = param(
        "nominal", choices=B_HAT_RULES, source="docs/design-notes.md §3.2", doc="estimate of the control gain b"
    )
    b_uncertainty: float = param(
        0.5, lo=0.0, hi=1.0, hi_open=True, source="paper section 4", doc="relative bound of b for geometric-mean b̂"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.smc-variable-layer")

    def nominal_phi(self) -> float:
        """The layer at rest at x_d = 0: β_d·K0/λ_φ [m/s²]."""
        return self.beta_d * self.K0 / self.lambda_phi


class VariableLayerParams(NamedTuple):
    K0: float
    k_F: float
    k_U: float
    delta: float
    lam: float
    lambda_phi: float
    beta_d: float
    switching: float
    b_hat_factor: float
    decay_up: float  # exp(−λ_φ·Ts): φ rising towards its equilibrium
    decay_down: float  # exp(−λ_φ·Ts/β_d²): φ falling towards it
    design: DesignVector


@jit
def switching_gain(x: float, v: float, a: float, u_hat: float, K0: float, k_F: float, k_U: float, delta: float,
                   d: DesignVector) -> float:
    """K(x) = K0 + k_F·δ·(``|a1·x|`` + ``|a2·v|`` + ``|a3·a|``) + k_U·``|û|`` [m/s³] (û [m/s³]: b̂·u_eq)."""
    return K0 + k_F * delta * (abs(d.a1 * x) + abs(d.a2 * v) + abs(d.a3 * a)) + k_U * abs(u_hat)


@jit
def balance_update(phi: float, K_d: float, lambda_phi: float, beta_d: float, decay_up: float,
                   decay_down: float) -> float:
    """φ one sample later under the balance condition with K_d held (exact, see the module docstring)."""
    target = beta_d * K_d / lambda_phi
    decay = decay_up if K_d >= lambda_phi * phi / beta_d else decay_down
    return target + (phi - target) * decay


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("S", "m/s^2", "sliding variable (10)"),
    Signal("phi", "m/s^2", "boundary-layer thickness in use (balance condition)"),
    Signal("K_bar", "m/s^3", "modified switching gain K(x) - K(x_d) + lambda_phi*phi/beta_d"),
    Signal("u_eq", "V", "equivalent control (12)"),
    Signal("u_sw", "V", "switching control"),
    Signal("b_hat", "m/(s^3*V)", "estimate of the control gain b"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: VariableLayerParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_eq + u_sw [V]; logs S, φ, K̄, u_eq, u_sw, b̂."""
    d = p.design
    u_eq, _, S, b_hat = smc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, sign_of(m.u_prev), 0.0, p.lam, 1.0, 0, p.b_hat_factor, d
    )
    # along the reference the errors vanish: û(x_d) = −f̂(x_d) + x⃛_d
    K_d = switching_gain(m.x_d, m.v_d, m.a_d, -f_hat(m.x_d, m.v_d, m.a_d, d) + m.j_d, p.K0, p.k_F, p.k_U, p.delta, d)
    if state[STARTED_STATE] == 0.0:
        state[PHI_STATE] = p.beta_d * K_d / p.lambda_phi
        state[STARTED_STATE] = 1.0
    phi = state[PHI_STATE]
    K_x = switching_gain(m.x, m.v, m.a, b_hat * u_eq, p.K0, p.k_F, p.k_U, p.delta, d)
    K_bar = max(K_x - K_d + p.lambda_phi * phi / p.beta_d, 0.0)
    u_sw = -K_bar / b_hat * switch(S / phi, int(p.switching))
    state[PHI_STATE] = balance_update(phi, K_d, p.lambda_phi, p.beta_d, p.decay_up, p.decay_down)
    sig[SIG.S] = S
    sig[SIG.phi] = phi
    sig[SIG.K_bar] = K_bar
    sig[SIG.u_eq] = u_eq
    sig[SIG.u_sw] = u_sw
    sig[SIG.b_hat] = b_hat
    return u_eq + u_sw


@LAWS.register("smc-variable-layer")
class VariableLayerSMC(Law):
    """SMC with Slotine's time-varying boundary layer, φ̇ + λ_φ·φ = K(x_d)."""

    name = "smc-variable-layer"
    Config = VariableLayerConfig
    signals = SIGNALS
    n_state = 2
    step = step
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "K0": (1000.0, 30000.0, True), "lambda": (20.0, 300.0, True), "lambda_phi": (100.0, 3000.0, True),
        "k_F": (0.0, 2.0, False), "k_U": (0.0, 2.0, False),
    }

    @classmethod
    def compile(cls, config: VariableLayerConfig, ctx: CompileContext) -> VariableLayerParams:
        return VariableLayerParams(
            K0=config.K0, k_F=config.k_F, k_U=config.k_U, delta=ctx.design.uncertainty, lam=config.lam,
            lambda_phi=config.lambda_phi, beta_d=config.beta_d, switching=float(SWITCHING.index(config.switching)),
            b_hat_factor=SMCConfig(b_hat=config.b_hat, b_uncertainty=config.b_uncertainty).b_hat_factor(),
            decay_up=math.exp(-config.lambda_phi * ctx.Ts),
            decay_down=math.exp(-config.lambda_phi * ctx.Ts / config.beta_d**2),
            design=ctx.design.vector(),
        )

    @classmethod
    def boundary_layer(cls, config: VariableLayerConfig) -> float | None:
        """The nominal layer at rest at x_d = 0, β_d·K0/λ_φ (the layer in use is logged as ``phi``)."""
        return config.nominal_phi()
