"""Steady-state Kalman filter on the design model (5), estimator ``"kalman"``.

State z = [x, v, a, F]: position [m], velocity [m/s], acceleration [m/s²] and the lumped
force F [N] opposing motion other than the spring (friction + external load), modelled as
a random walk. With model (5) and its disturbance d = −(a3/m)·F − (1/m)·dF/dt
(:mod:`ehservo.plant.design`):

    ẋ = v,   v̇ = a
    ȧ = −a1·x − a2·v − a3·a + b(P_L)·u − (a3/m)·F − w_F/m + w_j          (5)
    Ḟ = w_F

w_F (density ``q_F`` [N²/s]) drives the force walk and, through −Ḟ/m, the jerk too (a
force step moves the acceleration by −ΔF/m at once); w_j (density ``q_j`` [m²/s⁵]) is white
model error of the jerk equation. Measurements at t_k:

    y_x   = x + n_x                                variance max(std_x², r_x_min)
    y_p_L = (m·a + k·x + F)/A + n_p                variance max(std_p_L², r_p_min)

(the second is the force balance A·p_L = m·ẍ + k·x + F), the pressure only when the
sensing profile measures p_L and ``use_pressure`` is on.

Discretisation (at compile time, exact for a zero-order-held u): Φ = e^{A_c·Ts} and the
input column Γ = ∫₀^Ts e^{A_c·τ}·B dτ (B = [0, 0, 1, 0]: Γ per unit b) from one matrix
exponential; the process covariance Q_d = ∫₀^Ts e^{A_c·τ}·G·Q_c·Gᵀ·e^{A_c^T·τ} dτ exactly by
Van Loan's method (C. F. Van Loan, "Computing integrals involving the matrix
exponential", IEEE TAC 23(3), 1978): expm([[−A_c, G·Q_c·Gᵀ], [0, A_cᵀ]]·Ts) = [[·, Φ⁻¹·Q_d],
[0, Φᵀ]].

Form: **current estimator with a steady-state gain**. The gain K = P⁻·Hᵀ·(H·P⁻·Hᵀ + R)⁻¹
comes from the prior covariance P⁻ that solves the discrete algebraic Riccati equation
(:func:`scipy.linalg.solve_discrete_are`), computed once: a fixed-gain filter is what a
1 kHz rig controller runs (no covariance propagation, no matrix inverse per sample, no
numerical drift of P), and model (5) is linear except for b(P_L), which enters only the
input term — so b is evaluated every sample in the prediction, at the estimated load
pressure and sgn(x_v) = sgn(u) (as the SMC does, eq. 5), and leaves Φ, Q_d, H and hence the
gain unchanged. At sample k the step

1. predicts the posterior of k−1 to t_k with the voltage that acted over [t_{k−1}, t_k)
   (the ``u`` the kernel passes: after saturation, DAC and delay):
   z⁻_k = Φ·ẑ_{k−1} + Γ·b(p̂_L,k−1, sgn u)·u;
2. corrects with the measurements of sample k: ẑ_k = z⁻_k + K·(y_k − H·z⁻_k);
3. returns ẑ_k (so the laws act on an estimate that has seen y_k: the *current* form,
   one sample fresher than a predictor).

This is the textbook "correct, output, predict with the applied u" loop with the
prediction done at the start of the next sample, when that u is known. At k = 0 the
estimate is x from the first measurement and v = a = F = 0, not corrected: the
steady-state gain belongs to the steady-state prior, and applied to this one a measured
p_L (which at start-up carries the whole unknown F) would move x̂ by several µm. Outputs: x̂, v̂, â,
p̂_L = (m·â + k·x̂ + F̂)/A and d̂ = −(a3/m)·F̂ (the random walk has E[Ḟ] = 0).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, NamedTuple

import numpy as np
import scipy.linalg

from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.errors import ConfigError
from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext
from ehservo.plant.base import Signal
from ehservo.plant.design import DesignVector, control_gain

PREFIX = "controller.estimator"
#: state: z = [x, v, a, F] (the posterior of the last sample) and a started flag
N_Z = 4
STARTED = N_Z
N_STATE = N_Z + 1
#: measurement rows: position, load pressure (the gain has a zero column when p_L is unused)
N_Y = 2

#: Default force-walk density [N²/s]: F spreads by √(q_F·t), 1 kN in 100 s. The walk moves
#: the acceleration by −w_F/m, so it sets the floor of the â error; at 1e4 the posterior std
#: of â is 0.21 m/s² (x + p_L, 0.58 µm and 20 kPa errors, paper axis) and a 1 kN load step
#: is within 10 % after 5 samples (12 with x only). The "1 kN per 1 ms sample" walk (1e9)
#: would track a step at once but leaves 34 m/s² of noise on â. Chosen in closed loop on the
#: full plant (LuGre friction, valve dynamics, the rig chain; docs/estimators.md): against
#: 1e5 with q_j = 1e3 it cut the paper-nominal RMS e1 of smc-integral under rig sensing from
#: 58 to 10 µm and the command's total variation from 71 to 2 V/s.
Q_F_DEFAULT = 1.0e4
#: Default white jerk model-error density [m²/s⁵]: an acceleration random walk of
#: √(q_j·Ts) = 0.1 m/s² per 1 ms sample (a load-pressure rate error of (m/A)·√(q_j·Ts) =
#: 7 kPa per sample on the paper axis). Kept small: slow model error is absorbed by the
#: force walk F, and a large q_j lets the fast model error of (5) (the valve lag it
#: neglects, seen in the load-pressure innovation) through to â, which the laws then
#: amplify (measured with q_j = 1e3: 153 kPa p_L innovations, 4× the sensor's).
Q_J_DEFAULT = 10.0
#: Floor of the position variance [m²]: (10 nm)², a decade below the finest transducers'
#: resolution (0.1 µm, issue 17), so an ideal sensor (std 0) still gives a positive R.
R_X_MIN_DEFAULT = 1.0e-16
#: Floor of the load-pressure variance [Pa²]: (10 Pa)², a decade below the ADC step of a
#: 16-bit converter on a 40 MPa range (610 Pa/√12 ≈ 180 Pa).
R_P_MIN_DEFAULT = 1.0e2
#: the steady-state error dynamics (I − K·H)·Φ must contract at least this much per sample:
#: a spectral radius closer to 1 means a mode the measurements do not see
MAX_ERROR_RADIUS = 1.0 - 1e-9
#: largest residual of the Riccati equation accepted, relative to √(P_ii·P_jj)
RICCATI_TOL = 1e-6
SOURCE = "ehservo.estimators.kalman (docs/estimators.md)"


@dataclasses.dataclass(frozen=True)
class KalmanConfig:
    """Noise model of the Kalman filter (keys ``controller.estimator.<name>``)."""

    q_F: float = param(
        Q_F_DEFAULT, unit="N^2/s", lo=0.0, lo_open=True, source=SOURCE,
        doc="density of the random walk of the lumped force F (friction + load); larger tracks load "
        "steps faster and makes the acceleration estimate noisier",
    )
    q_j: float = param(
        Q_J_DEFAULT, unit="m^2/s^5", lo=0.0, source=SOURCE,
        doc="density of white model error on the jerk equation of model (5)",
    )
    r_x_min: float = param(
        R_X_MIN_DEFAULT, unit="m^2", lo=0.0, lo_open=True, source=SOURCE,
        doc="floor of the position measurement variance (so an ideal sensor gives a well-posed filter)",
    )
    r_p_min: float = param(
        R_P_MIN_DEFAULT, unit="Pa^2", lo=0.0, lo_open=True, source=SOURCE,
        doc="floor of the load-pressure measurement variance",
    )
    use_pressure: bool = param(
        True, source=SOURCE, doc="correct with the measured load pressure when the sensing profile has p_L",
    )

    def __post_init__(self) -> None:
        validate(self, PREFIX)


@dataclasses.dataclass(frozen=True)
class KalmanDesign:
    """The filter's discrete model and steady state (SI units; state order x, v, a, F).

    ``Phi`` (4×4) transition over Ts; ``Gamma`` (4,) input column per unit b [per m/(s³·V)·V]
    (z⁺ = Φ·z + Γ·b·u); ``Q`` (4×4) process covariance over Ts; ``H`` (n_y×4) and ``R``
    (n_y×n_y) the measurement rows used (x, then p_L if used); ``P_prior`` / ``P_post``
    the steady-state covariance before / after a correction; ``K`` (4×n_y) the gain.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: np.ndarray
    P_prior: np.ndarray
    P_post: np.ndarray
    K: np.ndarray
    use_pressure: bool


class KalmanParams(NamedTuple):
    """Compiled parameters: flat row-major matrices for the compiled step."""

    phi: Any  # (16,) Φ row-major
    gamma: Any  # (4,) Γ per unit b
    gain: Any  # (8,) K row-major, 4×2: column 0 position, column 1 load pressure (0 if unused)
    h_p: Any  # (4,) load-pressure row (k/A, 0, m/A, 1/A) [Pa per state unit]
    use_p: float  # 1.0: correct with the measured p_L
    d_per_F: float  # −a3/m [m/(s³·N)]: d̂ = d_per_F·F̂
    design: DesignVector


def continuous_model(design: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_c, B, G) of model (5) with the force walk: ż = A_c·z + B·b·u + G·[w_j, w_F]."""
    a1, a2, a3, m = design.a1, design.a2, design.a3, design.m
    A_c = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [-a1, -a2, -a3, -a3 / m],
        [0.0, 0.0, 0.0, 0.0],
    ])
    B = np.array([0.0, 0.0, 1.0, 0.0])
    G = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, -1.0 / m], [0.0, 1.0]])
    return A_c, B, G


def discretise(design: Any, Ts: float, q_j: float, q_F: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Γ, Q_d) over Ts [s]: ZOH input column and Van Loan's exact process covariance."""
    A_c, B, G = continuous_model(design)
    n = A_c.shape[0]
    zoh = np.zeros((n + 1, n + 1))
    zoh[:n, :n] = A_c * Ts
    zoh[:n, n] = B * Ts
    E = scipy.linalg.expm(zoh)
    Phi, Gamma = E[:n, :n], E[:n, n].copy()
    van_loan = np.zeros((2 * n, 2 * n))
    van_loan[:n, :n] = -A_c * Ts
    van_loan[:n, n:] = G @ np.diag([q_j, q_F]) @ G.T * Ts
    van_loan[n:, n:] = A_c.T * Ts
    V = scipy.linalg.expm(van_loan)
    Q = V[n:, n:].T @ V[:n, n:]
    return Phi, Gamma, 0.5 * (Q + Q.T)


def pressure_row(design: Any) -> np.ndarray:
    """Load pressure p_L = (m·a + k·x + F)/A as a row on z = [x, v, a, F] [Pa per unit]."""
    inv_A = 1.0 / design.A
    return np.array([design.k * inv_A, 0.0, design.m * inv_A, inv_A])


def steady_state(config: KalmanConfig, ctx: EstimatorContext) -> KalmanDesign:
    """The discrete model, the DARE's steady-state covariances and the gain; ConfigError if ill-posed."""
    d = ctx.design
    Phi, Gamma, Q = discretise(d, ctx.Ts, config.q_j, config.q_F)
    use_p = config.use_pressure and "p_L" in ctx.sensing.measured
    std = ctx.sensing.std
    rows = [np.array([1.0, 0.0, 0.0, 0.0])]
    var = [max(float(std.get("x", 0.0)) ** 2, config.r_x_min)]
    if use_p:
        rows.append(pressure_row(d))
        var.append(max(float(std.get("p_L", 0.0)) ** 2, config.r_p_min))
    H, R = np.array(rows), np.diag(var)
    hint = (
        "measure the load pressure (a sensing profile with p_L) and set "
        f"{PREFIX}.use_pressure = true, or raise {PREFIX}.q_F"
    )
    # Solved in units of the measurement: x in σ_x, v in σ_x/Ts, a in σ_x/Ts², F in m·σ_x/Ts², each
    # measurement in its own σ. In SI the problem spans ~30 decades (R_x = 1e-16 m² against F in kN),
    # and scipy's QZ reordering then fails or loses digits (residual 1e-5 at the ideal floors).
    sx = math.sqrt(R[0, 0])
    t = np.array([sx, sx / ctx.Ts, sx / ctx.Ts**2, d.m * sx / ctx.Ts**2])
    r = np.sqrt(np.diag(R))
    Phi_s, H_s, Q_s = Phi * t[None, :] / t[:, None], H * t[None, :] / r[:, None], Q / np.outer(t, t)
    try:
        P = np.outer(t, t) * scipy.linalg.solve_discrete_are(Phi_s.T, H_s.T, Q_s, np.eye(r.size))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ConfigError(
            PREFIX,
            f"the Kalman filter has no steady state on this design model ({exc}): a state is not observable "
            f"from the measured channels; {hint}",
        ) from exc
    P = 0.5 * (P + P.T)
    if np.all(np.isfinite(P)):
        residual = Phi @ P @ Phi.T - Phi @ P @ H.T @ np.linalg.solve(H @ P @ H.T + R, H @ P @ Phi.T) + Q - P
        scale = np.sqrt(np.abs(np.outer(np.diag(P), np.diag(P))))
        worst = float(np.max(np.abs(residual) / np.where(scale > 0.0, scale, 1.0)))
        if not worst <= RICCATI_TOL:
            raise ConfigError(
                PREFIX,
                f"the Kalman filter's Riccati equation is ill-conditioned here (relative residual {worst:.2g}); "
                f"raise {PREFIX}.r_x_min or {PREFIX}.r_p_min",
            )
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T  # P·Hᵀ·S⁻¹ (S, P symmetric)
    I_KH = np.eye(N_Z) - K @ H
    P_post = I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form: symmetric, positive
    radius = float(np.max(np.abs(np.linalg.eigvals(I_KH @ Phi)))) if np.all(np.isfinite(P)) else math.inf
    if not radius <= MAX_ERROR_RADIUS:
        raise ConfigError(
            PREFIX,
            f"the Kalman filter's estimation error does not decay (spectral radius {radius:.12g}): "
            f"a state is not observable from the measured channels; {hint}",
        )
    return KalmanDesign(Phi, Gamma, Q, H, R, P, 0.5 * (P_post + P_post.T), K, bool(use_p))


@jit
def _sign(u: float) -> float:
    """sgn(u) with sgn(0) = 0: the valve-opening sign of model (5) with x_v = k_v·u."""
    return 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)


@jit
def step(p: KalmanParams, s: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    """Predict the last posterior to t_k with ``u`` [V], correct with sample k, return the estimate.

    Logs F̂ [N], d̂ [m/s³], the position innovation [m] and the load-pressure innovation
    [Pa] (0 when p_L is not used).
    """
    h = p.h_p
    # k = 0: x from the measurement, v = a = F = 0, output as they are (no correction: the
    # steady-state gain belongs to the steady-state prior, not to this one)
    w = 1.0
    if s[STARTED] == 0.0:
        z0, z1, z2, z3 = c.x, 0.0, 0.0, 0.0
        w = 0.0
    else:
        x, v, a, F = s[0], s[1], s[2], s[3]
        p_L = h[0] * x + h[1] * v + h[2] * a + h[3] * F
        bu = control_gain(p_L, _sign(u), p.design) * u
        f = p.phi
        g = p.gamma
        z0 = f[0] * x + f[1] * v + f[2] * a + f[3] * F + g[0] * bu
        z1 = f[4] * x + f[5] * v + f[6] * a + f[7] * F + g[1] * bu
        z2 = f[8] * x + f[9] * v + f[10] * a + f[11] * F + g[2] * bu
        z3 = f[12] * x + f[13] * v + f[14] * a + f[15] * F + g[3] * bu
    innov_x = c.x - z0
    innov_p = 0.0
    if p.use_p != 0.0:
        innov_p = c.p_L - (h[0] * z0 + h[1] * z1 + h[2] * z2 + h[3] * z3)
    k = p.gain
    s[0] = z0 + w * (k[0] * innov_x + k[1] * innov_p)
    s[1] = z1 + w * (k[2] * innov_x + k[3] * innov_p)
    s[2] = z2 + w * (k[4] * innov_x + k[5] * innov_p)
    s[3] = z3 + w * (k[6] * innov_x + k[7] * innov_p)
    s[STARTED] = 1.0
    p_L_hat = h[0] * s[0] + h[1] * s[1] + h[2] * s[2] + h[3] * s[3]
    d_hat = p.d_per_F * s[3]
    sig[0] = s[3]
    sig[1] = d_hat
    sig[2] = innov_x
    sig[3] = innov_p
    return Estimate(s[0], s[1], s[2], p_L_hat, d_hat)


@ESTIMATORS.register("kalman")
class Kalman(Estimator):
    """Steady-state current Kalman filter on model (5) with a random-walk lumped force."""

    name = "kalman"
    Config = KalmanConfig
    signals = (
        Signal("kf_F", "N", "estimated lumped force F (friction + load)"),
        Signal("kf_d", "m/s^3", "estimated disturbance d = -(a3/m)*F of model (5)"),
        Signal("kf_innov_x", "m", "position innovation y_x - x_prior"),
        Signal("kf_innov_p_L", "Pa", "load-pressure innovation (0 when p_L is not used)"),
    )
    n_state = N_STATE
    needs: ClassVar[frozenset[str]] = frozenset({"x"})
    step = step

    @classmethod
    def provides(cls, config: Any, measured: frozenset[str]) -> frozenset[str]:
        """x, v, a, p_L and d from position alone (p_L from the model when it is not measured)."""
        return frozenset({"x", "v", "a", "p_L", "d"})

    @classmethod
    def steady_state(cls, config: KalmanConfig, ctx: EstimatorContext) -> KalmanDesign:
        """The discrete model, steady-state covariances and gain (for tests and reports)."""
        return steady_state(config, ctx)

    @classmethod
    def compile(cls, config: KalmanConfig, ctx: EstimatorContext) -> KalmanParams:
        ss = steady_state(config, ctx)
        gain = np.zeros((N_Z, N_Y))
        gain[:, : ss.K.shape[1]] = ss.K
        d = ctx.design
        return KalmanParams(
            phi=np.ascontiguousarray(ss.Phi).ravel(),
            gamma=np.ascontiguousarray(ss.Gamma),
            gain=gain.ravel(),
            h_p=pressure_row(d),
            use_p=1.0 if ss.use_pressure else 0.0,
            d_per_F=-d.a3 / d.m,
            design=d.vector(),
        )
