"""Linear extended state observer (ESO) on the design model (5). Estimator ``"eso"``.

The lumped disturbance d of model (5),

    x⃛ = −a1·x − a2·ẋ − a3·ẍ + b(P_L)·u + d,                                  (5)

is made a fourth state with ḋ = 0 (Han 2009; Gao 2003), and the observer estimates
z = [x̂, v̂, â, d̂] from the measured position alone. Two observer models (``model``):

- ``"design"`` (default): the known part of (5) is in the observer,

      ż = A_d·z + e3·b(P_L, sgn u)·u,   A_d = [[0, 1, 0, 0], [0, 0, 1, 0], [−a1, −a2, −a3, 1], [0, 0, 0, 0]],

  so d̂ estimates the lumped d of (5) itself (friction, load, model error);
- ``"integrator"``: the classic ADRC chain of integrators x⃛ = b0·u + d_tot,

      ż = A_i·z + e3·b0·u,   A_i = [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]],

  and d̂ lumps everything else: d_tot = −a1·x − a2·ẋ − a3·ẍ + (b − b0)·u + d.

Discrete form (Miklosovic, Radke & Gao 2006, "current discrete ESO"): the observer model
is discretised exactly for a zero-order-held input at compile time (scipy ``expm``:
Φ = e^{A·Ts}, Γ = ∫₀^Ts e^{A·s}ds·e3) and corrected with the measurement of the same
sample (a *current* estimator, Franklin, Powell & Workman, *Digital Control of Dynamic
Systems*, 3rd ed., §8.2.2):

    z⁻_k = Φ·ẑ_{k−1} + Γ·β_{k−1}·u_{k−1}          (β = b(P_L, sgn u) or b0)
    ẑ_k  = z⁻_k + L·(x_m,k − C·z⁻_k),   C = [1, 0, 0, 0]

so the estimation error obeys e_k = (I − L·C)·Φ·e_{k−1}. L is placed by Ackermann's
formula for the pair (Φ, C·Φ) (:func:`ackermann_current`) with all four eigenvalues of
(I − L·C)·Φ at z = exp(−ω_o·Ts): the sampled image of the continuous bandwidth
parametrisation (all observer poles at s = −ω_o; Gao 2003).

What the observer uses: the measured position (the only correction); the load pressure,
for b(P_L) of the prediction, is the measured p_L when the sensing profile delivers it
(passed through unchanged as the estimate), otherwise the estimate from the design
model's force balance, p̂_L = (m·â + k·x̂)/A (friction and load unknown, so it is
biased by F/A). b is the nominal b of (5) at the p_L of the previous sample (the start
of the interval over which u acted) with sgn(u), as in the sliding-mode law.

The first sample initialises ẑ = [x_m, 0, 0, 0] (the plant is taken at rest).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import numpy as np
import scipy.linalg

from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.errors import ConfigError
from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext
from ehservo.plant.base import Signal
from ehservo.plant.design import DesignModel, DesignVector, control_gain

MODELS = ("design", "integrator")
DESIGN, INTEGRATOR = range(len(MODELS))
#: observer order: x, v, a and the extended state d
N_Z = 4
#: state layout: ẑ (4), started flag, p_L of the previous sample [Pa]
Z0, STARTED, P_PREV = 0, N_Z, N_Z + 1
N_STATE = N_Z + 2

GAO_2003 = "Gao 2003, Scaling and bandwidth-parameterization based controller tuning, ACC"
MIKLOSOVIC_2006 = "Miklosovic, Radke & Gao 2006, Discrete implementation of the ESO, ACC"
#: upper bound of ω_o·Ts (docs/estimators.md, "## eso"): the placed poles stay at
#: z = e^{−ω_o·Ts} ≥ e^{−1} = 0.37. Beyond it the observer approaches dead-beat (z → 0), its
#: d̂ becomes a four-sample finite difference of the position (noise gain x_m → d̂ of the
#: design model at Ts = 1 ms, measured: 1.4e7 at ω_o = 400, 1.3e8 at 800, 2.7e8 at 1000,
#: 8.5e8 (m/s³)/m at 1500 rad/s) and the "bandwidth" ω_o loses its continuous meaning (it
#: approaches the Nyquist rate π/Ts).
MAX_OMEGA_O_TS = 1.0
#: default observer bandwidth [rad/s]: 4× the default ADRC ω_c (Gao 2003 suggests 3-10×);
#: ω_o·Ts = 0.8 at the paper's Ts = 1 ms. Measured on the full plant (paper-disturbance, SMC
#: with the disturbance observer, docs/estimators.md): RMS e1 38 µm at 800 against 53 µm at 400
DEFAULT_OMEGA_O = 800.0


@dataclasses.dataclass(frozen=True)
class ESOConfig:
    """Options of the extended state observer (keys ``controller.estimator.<name>``)."""

    model: str = param(
        "design", choices=MODELS, source="ehservo (design model 5) / Han 2009 (integrator chain)",
        doc="observer model: 'design' = the known part of (5) in the observer, d̂ is the lumped d of (5); "
        "'integrator' = the ADRC chain x''' = b0·u + d, d̂ lumps everything",
    )
    omega_o: float = param(
        DEFAULT_OMEGA_O, unit="rad/s", lo=0.0, lo_open=True, source=GAO_2003,
        doc=f"observer bandwidth: all four poles at -omega_o (discrete: exp(-omega_o*Ts)); "
        f"omega_o*Ts <= {MAX_OMEGA_O_TS:g}",
    )
    b0: float = param(
        0.0, unit="m/(s^3*V)", lo=0.0, source="ehservo",
        doc="input gain of the integrator model; 0 = the design model's b at P_L = 0 (unused by 'design')",
    )

    def __post_init__(self) -> None:
        validate(self, "controller.estimator")


class ESOParams(NamedTuple):
    """Compiled ESO: ZOH matrices, current-estimator gain, model flags and the design model."""

    Phi: np.ndarray  # (4, 4) e^{A·Ts}
    Gam: np.ndarray  # (4,) ∫₀^Ts e^{A·s}ds·e3 (per unit jerk input β·u)
    L: np.ndarray  # (4,) current-estimator gain
    model: float
    b0: float
    use_p_L: float
    design: DesignVector


def observer_matrix(model: str, design: DesignModel) -> np.ndarray:
    """Continuous system matrix A of the extended model (4×4, z = [x, v, a, d]) [SI]."""
    A = np.zeros((N_Z, N_Z))
    A[0, 1] = A[1, 2] = A[2, 3] = 1.0
    if model == "design":
        A[2, :3] = (-design.a1, -design.a2, -design.a3)
    return A


def zoh(A: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Φ, Γ) of ż = A·z + e3·w at sample time Ts [s].

    One matrix exponential of the augmented matrix [[A, e3], [0, 0]]·Ts (Van Loan).
    """
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * Ts
    M[2, n] = Ts
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n].copy()


def ackermann_current(Phi: np.ndarray, C: np.ndarray, pole: float) -> np.ndarray:
    """Gain L of a current estimator with every eigenvalue of (I − L·C)·Φ at ``pole``.

    (I − L·C)·Φ = Φ − L·(C·Φ), so this is Ackermann's formula for the pair (Φ, C·Φ):
    L = α(Φ)·O⁻¹·e_n with α(z) = (z − pole)^n and O = [C·Φ; C·Φ²; …; C·Φⁿ] (Franklin,
    Powell & Workman §8.2.2). ``C`` is the (n,) output row.
    """
    n = Phi.shape[0]
    rows = []
    M = Phi.copy()
    for _ in range(n):
        rows.append(C @ M)
        M = M @ Phi
    O = np.array(rows)
    alpha = np.linalg.matrix_power(Phi - pole * np.eye(n), n)
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return alpha @ np.linalg.solve(O, e_n)


def eso_matrices(model: str, design: DesignModel, omega_o: float, Ts: float) -> tuple[np.ndarray, np.ndarray,
                                                                                      np.ndarray]:
    """(Φ, Γ, L) of the discrete ESO with its four poles at exp(−ω_o·Ts).

    Computed in the scaled state z̃ = diag(1, Ts, Ts², Ts³)·z (every component in metres),
    which keeps the observability matrix well conditioned (its entries span Ts³/6 ≈ 1e-10
    otherwise at Ts = 1 ms), and transformed back: L = D·L̃, D = diag(1, Ts⁻¹, Ts⁻², Ts⁻³).
    """
    Phi, Gam = zoh(observer_matrix(model, design), Ts)
    D = np.diag([Ts ** -i for i in range(N_Z)])
    D_inv = np.diag([Ts ** i for i in range(N_Z)])
    C = np.zeros(N_Z)
    C[0] = 1.0
    L_scaled = ackermann_current(D_inv @ Phi @ D, C, math.exp(-omega_o * Ts))
    return Phi, Gam, D @ L_scaled


def nominal_b0(design: DesignModel) -> float:
    """The design model's b at P_L = 0 [m/(s³·V)] (the default b0 of the integrator model)."""
    return float(design.b(0.0, 1.0))


@jit
def _sign(u: float) -> float:
    """sgn(u), sgn(0) = 0 (the valve-opening sign of the applied command)."""
    return 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)


@jit
def step(p: ESOParams, state: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    """ẑ_k from ẑ_{k−1}, the applied voltage u [V] of [t_{k−1}, t_k) and the measured x of sample k.

    Logs d_hat [m/s³] and the innovation x_m − x̂⁻ [m].
    """
    innovation = 0.0
    if state[STARTED] == 0.0:
        state[Z0] = c.x
        state[Z0 + 1] = 0.0
        state[Z0 + 2] = 0.0
        state[Z0 + 3] = 0.0
        state[STARTED] = 1.0
    else:
        if p.model == DESIGN:
            w = control_gain(state[P_PREV], _sign(u), p.design) * u
        else:
            w = p.b0 * u
        z0 = state[Z0]
        z1 = state[Z0 + 1]
        z2 = state[Z0 + 2]
        z3 = state[Z0 + 3]
        P = p.Phi
        x_pred = P[0, 0] * z0 + P[0, 1] * z1 + P[0, 2] * z2 + P[0, 3] * z3 + p.Gam[0] * w
        innovation = c.x - x_pred
        state[Z0] = x_pred + p.L[0] * innovation
        for i in range(1, N_Z):  # no allocation in the hot loop
            state[Z0 + i] = (P[i, 0] * z0 + P[i, 1] * z1 + P[i, 2] * z2 + P[i, 3] * z3 + p.Gam[i] * w
                             + p.L[i] * innovation)
    x = state[Z0]
    v = state[Z0 + 1]
    a = state[Z0 + 2]
    d = state[Z0 + 3]
    if p.use_p_L != 0.0:
        p_L = c.p_L
    else:  # force balance of the design model, friction and load unknown
        p_L = (p.design.m * a + p.design.k * x) / p.design.A
    state[P_PREV] = p_L
    sig[0] = d
    sig[1] = innovation
    return Estimate(x, v, a, p_L, d)


@ESTIMATORS.register("eso")
class ESO(Estimator):
    """Linear extended state observer on model (5) (design or integrator-chain model)."""

    name = "eso"
    Config = ESOConfig
    signals = (
        Signal("d_hat", "m/s^3", "estimated lumped disturbance of (5) (integrator model: total disturbance)"),
        Signal("innovation", "m", "measured position minus predicted position"),
    )
    n_state = N_STATE
    needs: ClassVar[frozenset[str]] = frozenset({"x"})
    step = step

    @classmethod
    def provides(cls, config: ESOConfig, measured: frozenset[str]) -> frozenset[str]:
        return frozenset({"x", "v", "a", "p_L", "d"})

    @classmethod
    def compile(cls, config: ESOConfig, ctx: EstimatorContext) -> ESOParams:
        Phi, Gam, L = eso_matrices(config.model, ctx.design, config.omega_o, ctx.Ts)
        return ESOParams(
            Phi=Phi, Gam=Gam, L=L, model=float(MODELS.index(config.model)),
            b0=config.b0 if config.b0 > 0.0 else nominal_b0(ctx.design),
            use_p_L=1.0 if "p_L" in ctx.sensing.measured else 0.0, design=ctx.design.vector(),
        )

    @classmethod
    def check(cls, config: ESOConfig, Ts: float, prefix: str) -> None:
        if config.omega_o * Ts > MAX_OMEGA_O_TS:
            raise ConfigError(
                f"{prefix}.omega_o",
                f"must be <= {MAX_OMEGA_O_TS / Ts:g} rad/s at Ts = {Ts:g} s (omega_o*Ts <= {MAX_OMEGA_O_TS:g}), "
                f"got {config.omega_o:g}",
            )
