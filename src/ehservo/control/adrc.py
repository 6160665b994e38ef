"""Linear active disturbance rejection control (ADRC) for the third-order model (5). Law ``"adrc"``.

With an extended state observer (estimator ``"eso"``, :mod:`ehservo.estimators.eso`)
delivering x̂, v̂, â and the lumped disturbance d̂, the law cancels the estimated
dynamics and places the error dynamics by bandwidth parametrisation (Gao 2003):

    u = (k1·(x_d − x̂) + k2·(v_d − v̂) + k3·(a_d − â) + x⃛_d − f̂_known − d̂) / b̂
      = (−k1·e1 − k2·e2 − k3·e3 + x⃛_d − f̂_known − d̂) / b̂,

    k1 = ω_c³,  k2 = 3·ω_c²,  k3 = 3·ω_c        (the coefficients of (s + ω_c)³)

- ``model = "design"`` (default): f̂_known = f_hat(x̂, v̂, â) = −a1·x̂ − a2·v̂ − a3·â of
  model (5) and b̂ = b(p̂_L, sgn u_prev), the nominal b of (5) at the estimated (or
  measured) load pressure, as in the sliding-mode law; the ESO must then run its
  ``"design"`` model too (d̂ is the lumped d of (5));
- ``model = "integrator"``: the classic ADRC on the chain x⃛ = b0·u + d_tot: f̂_known = 0
  and b̂ = b0 (default: the design model's b at P_L = 0); the ESO must run its
  ``"integrator"`` model with the same b0 (d̂ lumps everything).

With exact estimates (x̂ = x, …, d̂ = d, b̂ = b) model (5) becomes x⃛ = x⃛_d − k1·e1 −
k2·e2 − k3·e3, i.e. (s + ω_c)³·e1 = 0: a triple real pole at −ω_c, whatever the plant's
coefficients and the (slow) disturbance.

Sampling (``placement``). The law runs at Ts with its command held, and at the paper's
Ts = 1 ms the known dynamics it cancels are fast (ω_h·Ts ≈ 0.52): the held cancellation
−f̂(x̂_k)/b̂ misses how f changes within the sample, and the sampled loop is no longer
(s + ω_c)³ (measured on model (5), step reference: the error leaves the analytic triple-pole
response by 14 % of the step at ω_c = 50 rad/s, 6.7 % at 100, 2.3 % at 200; the deviation
shrinks in proportion to Ts). ``placement = "discrete"`` (default) therefore writes the
same law on the exact zero-order-hold model of the error, ξ = [e1, e2, e3],
ξ_{k+1} = Φ·ξ_k + Γ·(b·u_k + d_k − x⃛_d + f(ξ_d)) (Φ, Γ of (5) or of the chain), as

    u = (−K·[e1, e2, e3] + x⃛_d − f̂(x_d, v_d, a_d) − d̂) / b̂,   eig(Φ − Γ·K) = exp(−ω_c·Ts) (triple),

K by Ackermann's formula (:func:`discrete_gains`): the sampled error then has exactly the
sampled image of (s + ω_c)³ (measured deviation from the analytic response 2.7e-5 of the
step at ω_c = 50 rad/s, 4.0e-4 at 100, 2.6e-3 at 200). ``placement = "continuous"`` is the
textbook law above with k1..k3, f̂ at the estimate (the two coincide as Ts → 0: continuous
K = k − (a1, a2, a3)).

Saturation: u is clamped to ±u_max of the design model. No anti-windup is needed: the
law has no integrator (it is static in the estimates), and the observer's only memory is
driven by the voltage that really acted (the estimator's ``u`` is the applied command
after saturation, DAC and delay), so while the valve saturates d̂ keeps estimating the
true disturbance instead of absorbing the part of the command that was not delivered.
(Where a composite adds other laws after this one, the controller's saturation still
acts on the total, and the observer still sees what was applied.)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, NamedTuple

import numpy as np
import scipy.linalg

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.control.smc import sign_of
from ehservo.errors import ConfigError
from ehservo.plant.design import DesignModel, DesignVector, control_gain, f_hat

MODELS = ("design", "integrator")
DESIGN, INTEGRATOR = range(len(MODELS))
PLACEMENTS = ("continuous", "discrete")
CONTINUOUS, DISCRETE = range(len(PLACEMENTS))
GAO_2003 = "Gao 2003, Scaling and bandwidth-parameterization based controller tuning, ACC"
#: default controller bandwidth [rad/s]: a quarter of the default ESO bandwidth (800 rad/s),
#: within Gao's ω_o = 3-10·ω_c, below the hydraulic resonance ω_h ≈ 522 rad/s of the paper's
#: plant. Measured on the full plant, paper-nominal, ideal sensing: RMS e1 15 µm (72 µm at 100 rad/s)
DEFAULT_OMEGA_C = 200.0
#: upper bound of ω_c·Ts, as the ESO's ω_o·Ts (:data:`ehservo.estimators.eso.MAX_OMEGA_O_TS`): the
#: sampled poles stay at z = e^{−ω_c·Ts} ≥ e^{−1}; beyond, the feedback approaches dead beat
MAX_OMEGA_C_TS = 1.0
#: what the law reads from Meas in each model (p_L only for the design model's b̂)
NEEDS_DESIGN = frozenset({"x", "v", "a", "d", "p_L"})
NEEDS_INTEGRATOR = frozenset({"x", "v", "a", "d"})


@dataclasses.dataclass(frozen=True)
class ADRCConfig:
    """Gains of the ADRC law (keys ``controller.adrc.<name>``)."""

    omega_c: float = param(
        DEFAULT_OMEGA_C, unit="rad/s", lo=0.0, lo_open=True, source=GAO_2003,
        doc="controller bandwidth: error dynamics (s + omega_c)^3",
    )
    model: str = param(
        "design", choices=MODELS, source="ehservo (design model 5) / Han 2009 (integrator chain)",
        doc="'design': cancel f_hat of (5) and use b(p_L); 'integrator': chain of integrators with b0 "
        "(the ESO must use the same model)",
    )
    b0: float = param(
        0.0, unit="m/(s^3*V)", lo=0.0, source="ehservo",
        doc="input gain of the integrator model; 0 = the design model's b at P_L = 0 (unused by 'design')",
    )
    placement: str = param(
        "discrete", choices=PLACEMENTS, source="Gao 2003 / Franklin, Powell & Workman §8.1.3",
        doc="'continuous': the textbook gains of (s + omega_c)^3 on a sampled law; 'discrete': the "
        "feedback placed on the ZOH model so the sampled error has its triple pole at exp(-omega_c*Ts)",
    )

    def __post_init__(self) -> None:
        validate(self, "controller.adrc")

    def gains(self) -> tuple[float, float, float]:
        """(k1 [1/s³], k2 [1/s²], k3 [1/s]): the coefficients of (s + ω_c)³ = s³ + k3·s² + k2·s + k1."""
        w = self.omega_c
        return w**3, 3.0 * w**2, 3.0 * w


class ADRCParams(NamedTuple):
    """Compiled ADRC: feedback gains g (on e1, e2, e3) and where f̂ is evaluated."""

    g1: float
    g2: float
    g3: float
    placement: float
    model: float
    b0: float
    u_max: float
    design: DesignVector


def nominal_b0(design: DesignModel) -> float:
    """The design model's b at P_L = 0 [m/(s³·V)] (the default b0 of the integrator model)."""
    return float(design.b(0.0, 1.0))


def plant_matrix(model: str, design: DesignModel) -> np.ndarray:
    """A of ξ̇ = A·ξ + e3·w, ξ = [x, v, a] (design model (5), or the chain of integrators)."""
    A = np.zeros((3, 3))
    A[0, 1] = A[1, 2] = 1.0
    if model == "design":
        A[2, :] = (-design.a1, -design.a2, -design.a3)
    return A


def discrete_gains(model: str, design: DesignModel, omega_c: float, Ts: float) -> np.ndarray:
    """Feedback K (3,) [1/s³, 1/s², 1/s] with eig(Φ − Γ·K) = exp(−ω_c·Ts) (triple), Ackermann.

    (Φ, Γ) is the exact zero-order-hold discretisation of ξ̇ = A·ξ + e3·w (w = b·u + d
    [m/s³], :func:`plant_matrix`); K = e3ᵀ·[Γ, ΦΓ, Φ²Γ]⁻¹·(Φ − z_c·I)³ (Franklin, Powell &
    Workman §8.1.3), computed in ξ̃ = diag(1, Ts, Ts²)·ξ for conditioning.
    """
    n = 3
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = plant_matrix(model, design) * Ts
    M[2, n] = Ts
    E = scipy.linalg.expm(M)
    D = np.diag([Ts ** -i for i in range(n)])
    D_inv = np.diag([Ts ** i for i in range(n)])
    Phi = D_inv @ E[:n, :n] @ D
    Gam = D_inv @ E[:n, n]
    ctrb = np.column_stack([np.linalg.matrix_power(Phi, i) @ Gam for i in range(n)])
    alpha = np.linalg.matrix_power(Phi - math.exp(-omega_c * Ts) * np.eye(n), n)
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    K_scaled = np.linalg.solve(ctrb.T, e_n) @ alpha
    return K_scaled @ D_inv


@jit
def adrc_law(
    e1: float, e2: float, e3: float, x: float, v: float, a: float, x_d: float, v_d: float, a_d: float,
    p_L: float, d_hat: float, jerk_d: float, sgn_xv: float, g1: float, g2: float, g3: float, placement: int,
    model: int, b0: float, d: DesignVector,
) -> tuple[float, float, float, float]:
    """(u_fb, u_ff, u_d [V], b̂ [m/(s³·V)]): u = u_fb + u_ff + u_d before the clamp.

    u_fb = −(g1·e1 + g2·e2 + g3·e3)/b̂, u_ff = (x⃛_d − f̂_known)/b̂, u_d = −d̂/b̂, with
    f̂_known = f_hat at the estimate (continuous placement: g = k of (s + ω_c)³) or at the
    reference (discrete placement: g = K of :func:`discrete_gains`, which already holds
    the known dynamics of the error), 0 for the integrator model.
    """
    if model == DESIGN:
        b_hat = control_gain(p_L, sgn_xv, d)
        if placement == CONTINUOUS:
            f_known = f_hat(x, v, a, d)
        else:
            f_known = f_hat(x_d, v_d, a_d, d)
    else:
        b_hat = b0
        f_known = 0.0
    u_fb = -(g1 * e1 + g2 * e2 + g3 * e3) / b_hat
    u_ff = (jerk_d - f_known) / b_hat
    u_d = -d_hat / b_hat
    return u_fb, u_ff, u_d, b_hat


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("u_fb", "V", "state feedback -(k1 e1 + k2 e2 + k3 e3)/b_hat"),
    Signal("u_ff", "V", "reference jerk and known dynamics (jerk_d - f_hat)/b_hat"),
    Signal("u_d", "V", "disturbance compensation -d_hat/b_hat"),
    Signal("b_hat", "m/(s^3*V)", "estimate of the control gain b"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: ADRCParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """The ADRC command [V], clamped to ±u_max; logs u_fb, u_ff, u_d, b̂."""
    u_fb, u_ff, u_d, b_hat = adrc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.x_d, m.v_d, m.a_d, m.p_L, m.d, m.j_d, sign_of(m.u_prev), p.g1, p.g2,
        p.g3, int(p.placement), int(p.model), p.b0, p.design,
    )
    sig[SIG.u_fb] = u_fb
    sig[SIG.u_ff] = u_ff
    sig[SIG.u_d] = u_d
    sig[SIG.b_hat] = b_hat
    return min(max(u_fb + u_ff + u_d, -p.u_max), p.u_max)


@LAWS.register("adrc")
class ADRC(Law):
    """Linear ADRC with bandwidth parametrisation on the estimates of an ESO (Gao 2003)."""

    name = "adrc"
    default_estimator = "eso"  # ADRC is defined with its extended state observer
    Config = ADRCConfig
    signals = SIGNALS
    step = step
    needs: ClassVar[frozenset[str]] = NEEDS_DESIGN
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {"omega_c": (20.0, 400.0, True)}

    @classmethod
    def needs_for(cls, config: Any) -> frozenset[str]:
        """What the law reads with ``config``: the integrator model does not need p_L."""
        return NEEDS_INTEGRATOR if getattr(config, "model", "design") == "integrator" else NEEDS_DESIGN

    @classmethod
    def check(cls, config: ADRCConfig, Ts: float, prefix: str) -> None:
        if config.omega_c * Ts > MAX_OMEGA_C_TS:
            raise ConfigError(
                f"{prefix}.omega_c",
                f"must be <= {MAX_OMEGA_C_TS / Ts:g} rad/s at Ts = {Ts:g} s (omega_c*Ts <= {MAX_OMEGA_C_TS:g}), "
                f"got {config.omega_c:g}",
            )

    @classmethod
    def compile(cls, config: ADRCConfig, ctx: CompileContext) -> ADRCParams:
        d = ctx.design
        if config.placement == "continuous":
            g1, g2, g3 = config.gains()
        else:
            g1, g2, g3 = (float(g) for g in discrete_gains(config.model, d, config.omega_c, ctx.Ts))
        return ADRCParams(
            g1=g1, g2=g2, g3=g3, placement=float(PLACEMENTS.index(config.placement)),
            model=float(MODELS.index(config.model)), b0=config.b0 if config.b0 > 0.0 else nominal_b0(d),
            u_max=d.u_max, design=d.vector(),
        )
