"""The Kalman filter on the design model (5) (``ehservo.estimators.kalman``, issue 17): its defining properties.

The filter's compiled ``step`` runs in a Python loop on the *discrete design model itself*: its own Φ and Γ
(exact for a zero-order-held u), b(P_L, sgn u) of eq. (5) at the true load pressure, process noise drawn from
its own Q_d and measurement noise from its own R (numpy, seeded). On that model the filter is optimal, so

1. its normalised estimation-error squared (NEES, with the steady-state posterior covariance) lies in the χ²
   band over Monte Carlo runs, and leaves it when the filter is told a 10× wrong Q (negative controls);
2. without noise it converges to the true states;
3. a measured load pressure lowers the velocity and acceleration error variance;
4. bad configuration is a one-line ConfigError naming the key.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.stats

from ehservo.config.fields import from_mapping
from ehservo.errors import ConfigError
from ehservo.estimators.base import Channels, EstimatorContext, SensingSummary, estimator_class
from ehservo.estimators.kalman import (
    Kalman,
    KalmanConfig,
    KalmanDesign,
    continuous_model,
    pressure_row,
    step,
)
from ehservo.plant.design import DesignModel, control_gain
from ehservo.plant.symmetric import Symmetric, SymmetricParams

DESIGN = Symmetric.design_model(SymmetricParams.default())
TS = 1e-3
#: issue 17's encoder: 1 µm resolution (uniform, q/√12) and 0.5 µm Gaussian noise [m]
STD_X = math.hypot(1e-6 / math.sqrt(12.0), 0.5e-6)
#: a load-pressure error of 20 kPa: 0.1 % of a 20 MPa transducer span [Pa]
STD_P = 2e4
RIG = SensingSummary(frozenset({"x", "p_L"}), {"x": STD_X, "p_L": STD_P})
POSITION_ONLY = SensingSummary(frozenset({"x"}), {"x": STD_X})
SENSINGS = {"x+p_L": RIG, "x": POSITION_ONLY}
#: NEES Monte Carlo: runs, samples counted, samples of burn-in before them (the slowest error mode of the
#: position-only filter decays by e⁻¹ in ≈ 10 samples: 200 samples leave < 1e-8 of the start-up error)
N_RUNS, N_COUNTED, N_BURN = 50, 300, 200
N_STATES = 4
#: two-sided 95 % band of the run-averaged NEES
CONFIDENCE = 0.95


def ctx_of(sensing: SensingSummary, design: DesignModel = DESIGN) -> EstimatorContext:
    return EstimatorContext(design=design, Ts=TS, sensing=sensing)


def p_L_of(z: np.ndarray) -> float:
    """Load pressure of model (5)'s force balance, A·p_L = m·a + k·x + F [Pa]."""
    return float(pressure_row(DESIGN) @ z)


def sign(u: float) -> float:
    return 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)


def cov_sqrt(C: np.ndarray) -> np.ndarray:
    """L with L·Lᵀ = C for a symmetric positive semi-definite C (eigen-decomposition: Q_d is ill-conditioned)."""
    w, V = np.linalg.eigh(C)
    return V * np.sqrt(np.clip(w, 0.0, None))


def simulate(
    ss: KalmanDesign, n: int, rng: np.random.Generator | None, z0: np.ndarray, u: np.ndarray | None = None,
    R: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Truth z_k (n×4) of the discrete design model and measurements (x, p_L) of it, noisy when ``rng``.

    z_{k+1} = Φ·z_k + Γ·b(p_L,k, sgn u_k)·u_k + w_k, w ~ N(0, Q_d); y = (x, p_L) + v, v ~ N(0, R) (R 2×2:
    the x and p_L variances; defaults to the filter's own).
    """
    u = np.zeros(n) if u is None else u
    d = DESIGN.vector()
    if R is None:
        R = np.diag([ss.R[0, 0], ss.R[1, 1] if ss.use_pressure else 0.0])
    w = np.zeros((n, N_STATES)) if rng is None else rng.standard_normal((n, N_STATES)) @ cov_sqrt(ss.Q).T
    z = np.zeros((n, N_STATES))
    z[0] = z0
    for k in range(n - 1):
        bu = control_gain(p_L_of(z[k]), sign(u[k]), d) * u[k] if u[k] != 0.0 else 0.0
        z[k + 1] = ss.Phi @ z[k] + ss.Gamma * bu + w[k]
    y_x = z[:, 0].copy()
    y_p = z @ pressure_row(DESIGN)
    if rng is not None:
        y_x += math.sqrt(R[0, 0]) * rng.standard_normal(n)
        y_p += math.sqrt(R[1, 1]) * rng.standard_normal(n)
    return z, y_x, y_p


def run_filter(
    config: KalmanConfig, ctx: EstimatorContext, y_x: np.ndarray, y_p: np.ndarray, u: np.ndarray | None = None,
    step_fn: object = step,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(estimates n×5: x, v, a, p_L, d; posterior states n×4; signals n×4) of the compiled filter on y.

    At sample k the step gets the u that acted over [t_{k−1}, t_k), i.e. u[k−1] (0 at k = 0).
    """
    n = y_x.size
    u = np.zeros(n) if u is None else u
    params = Kalman.compile(config, ctx)
    state = Kalman.initial_state(config).copy()
    sig = np.zeros(len(Kalman.signals))
    p_meas = y_p if "p_L" in ctx.sensing.measured else np.full(n, np.nan)
    est, post, sigs = np.zeros((n, 5)), np.zeros((n, N_STATES)), np.zeros((n, sig.size))
    for k in range(n):
        c = Channels(float(k), k * TS, float(y_x[k]), math.nan, math.nan, float(p_meas[k]))
        u_applied = float(u[k - 1]) if k > 0 else 0.0
        est[k] = step_fn(params, state, c, u_applied, sig)  # type: ignore[operator]
        post[k] = state[:N_STATES]
        sigs[k] = sig
    return est, post, sigs


# --------------------------------------------------------------------------------------------------------------
# the unit's declarations and its discretisation
# --------------------------------------------------------------------------------------------------------------
def test_declarations_and_registration() -> None:
    assert estimator_class("kalman", "controller.estimator.type") is Kalman
    assert Kalman.needs == frozenset({"x"})
    for measured in (frozenset({"x"}), frozenset({"x", "p_L"})):
        assert Kalman.provides(KalmanConfig(), measured) == frozenset({"x", "v", "a", "p_L", "d"})
    assert Kalman.initial_state(KalmanConfig()).shape == (Kalman.n_state,)
    assert not Kalman.initial_state(KalmanConfig()).any()


def test_discretisation_is_exact() -> None:
    """Γ = ∫ e^{Aτ}·B dτ and Q_d = ∫ e^{Aτ}·G·Q_c·Gᵀ·e^{Aᵀτ} dτ over Ts, against adaptive quadrature."""
    cfg = KalmanConfig()
    ss = Kalman.steady_state(cfg, ctx_of(RIG))
    A_c, B, G = continuous_model(DESIGN)
    Qc = np.diag([cfg.q_j, cfg.q_F])
    expm = scipy.linalg.expm
    gamma, _ = scipy.integrate.quad_vec(lambda tau: expm(A_c * tau) @ B, 0.0, TS, epsabs=0.0, epsrel=1e-12)
    Q, _ = scipy.integrate.quad_vec(
        lambda tau: expm(A_c * tau) @ G @ Qc @ G.T @ expm(A_c.T * tau), 0.0, TS, epsabs=0.0, epsrel=1e-12
    )
    np.testing.assert_allclose(ss.Phi, expm(A_c * TS), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ss.Gamma, gamma, rtol=1e-9, atol=1e-20)
    scale = np.sqrt(np.outer(np.diag(Q), np.diag(Q)))  # entries relative to their variances
    assert np.max(np.abs(ss.Q - Q) / scale) < 1e-9
    # the steady state: P⁻ solves the Riccati equation, P⁺ = (I − K·H)·P⁻, both positive definite
    P, H, R = ss.P_prior, ss.H, ss.R
    riccati = ss.Phi @ P @ ss.Phi.T - ss.Phi @ P @ H.T @ np.linalg.solve(H @ P @ H.T + R, H @ P @ ss.Phi.T) + ss.Q
    scale_p = np.sqrt(np.outer(np.diag(P), np.diag(P)))
    assert np.max(np.abs(riccati - P) / scale_p) < 1e-6
    np.testing.assert_allclose(ss.P_post, (np.eye(N_STATES) - ss.K @ H) @ P, rtol=1e-6, atol=0.0)
    assert np.all(np.linalg.eigvalsh(ss.P_post / np.sqrt(np.outer(np.diag(ss.P_post), np.diag(ss.P_post)))) > 0)


def test_compiled_step_matches_the_interpreted_one() -> None:
    ss = Kalman.steady_state(KalmanConfig(), ctx_of(RIG))
    rng = np.random.default_rng(3)
    u = 0.2 * np.sin(2 * np.pi * 5.0 * np.arange(60) * TS)
    _, y_x, y_p = simulate(ss, 60, rng, np.array([1e-3, 0.0, 0.0, 100.0]), u)
    fast = run_filter(KalmanConfig(), ctx_of(RIG), y_x, y_p, u)
    slow = run_filter(KalmanConfig(), ctx_of(RIG), y_x, y_p, u, step_fn=step.py_func)  # type: ignore[attr-defined]
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-18)


# --------------------------------------------------------------------------------------------------------------
# (1) NEES in its χ² band, and out of it for a 10× wrong Q
# --------------------------------------------------------------------------------------------------------------
def mean_nees(sensing: SensingSummary, filter_config: KalmanConfig, seed: int) -> float:
    """Run- and time-averaged NEES of the filter ``filter_config`` on the model of the default config.

    The truth has the *default* noise (Q_d, R of ``KalmanConfig()``); ε_k = eᵀ·P⁺⁻¹·e with the filter's own
    steady-state posterior P⁺. u = 0: the model is then exactly linear-Gaussian, where the NEES is χ²(n).
    """
    truth = Kalman.steady_state(KalmanConfig(), ctx_of(sensing))
    filt = Kalman.steady_state(filter_config, ctx_of(sensing))
    P_inv = np.linalg.inv(filt.P_post)
    rng = np.random.default_rng(seed)
    n = N_BURN + N_COUNTED
    total = 0.0
    for _ in range(N_RUNS):
        z, y_x, y_p = simulate(truth, n, rng, np.zeros(N_STATES))
        _, post, _ = run_filter(filter_config, ctx_of(sensing), y_x, y_p)
        e = (z - post)[N_BURN:]
        total += float(np.einsum("ki,ij,kj->", e, P_inv, e))
    return total / (N_RUNS * N_COUNTED)


def nees_band() -> tuple[float, float]:
    """Two-sided band of the run-average of NEES at one time: χ²(N·n)/N. The time average over correlated
    samples has the same mean and a smaller spread, so the band is conservative for a consistent filter."""
    dof = N_RUNS * N_STATES
    lo, hi = scipy.stats.chi2.ppf([(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2], dof)
    return lo / N_RUNS, hi / N_RUNS


@pytest.mark.parametrize("channels", list(SENSINGS))
def test_nees_lies_in_its_chi2_band(channels: str) -> None:
    lo, hi = nees_band()
    nees = mean_nees(SENSINGS[channels], KalmanConfig(), seed=17)
    assert lo < nees < hi, (nees, lo, hi)


@pytest.mark.parametrize("channels", list(SENSINGS))
@pytest.mark.parametrize("factor", [10.0, 0.1])
def test_nees_leaves_the_band_when_q_is_wrong(channels: str, factor: float) -> None:
    """Negative control: told a 10× too large (too small) Q, the filter claims too much (too little) error."""
    lo, hi = nees_band()
    cfg = KalmanConfig(q_F=KalmanConfig().q_F * factor, q_j=KalmanConfig().q_j * factor)
    nees = mean_nees(SENSINGS[channels], cfg, seed=17)
    assert (nees < lo) if factor > 1 else (nees > hi), (nees, lo, hi)


# --------------------------------------------------------------------------------------------------------------
# (2) without noise it converges to the true states
# --------------------------------------------------------------------------------------------------------------
#: start-up transient allowed [samples]: the position-only filter's slowest error mode decays by e⁻¹ in
#: ≈ 10 samples at the defaults, so 700 samples take a 300 N start-up error of F̂ to round-off
N_TRANSIENT = 700
N_CONVERGE = 1000


@pytest.mark.parametrize("sensing", [SensingSummary.ideal(), RIG, POSITION_ONLY], ids=["ideal", "rig", "x"])
def test_noise_free_estimate_converges_to_the_true_states(sensing: SensingSummary) -> None:
    """The filter starts at x from the first measurement, v = a = F = 0; the truth moves under a 5 Hz
    voltage with b(P_L, sgn u) of (5) and carries a 300 N force; after the transient the errors are round-off."""
    cfg = KalmanConfig()
    ss = Kalman.steady_state(cfg, ctx_of(sensing))
    u = 0.05 * np.sin(2 * np.pi * 5.0 * np.arange(N_CONVERGE) * TS) + 0.01
    z0 = np.array([2e-3, 0.0, 0.0, 300.0])
    z, y_x, y_p = simulate(ss, N_CONVERGE, None, z0, u)
    assert np.max(np.abs(z @ pressure_row(DESIGN))) < 0.5 * DESIGN.P_s  # b varies, stays off its floor
    est, post, sigs = run_filter(cfg, ctx_of(sensing), y_x, y_p, u)
    # k = 0: x̂ from the measurement, v̂ = â = F̂ = 0 (no correction yet)
    np.testing.assert_array_equal(post[0], [y_x[0], 0.0, 0.0, 0.0])
    err = np.abs(post - z)[N_TRANSIENT:]
    # round-off of each state, relative to its range over the run
    tol = 1e-9 * np.ptp(z, axis=0) + np.array([1e-15, 1e-12, 1e-9, 1e-6])
    assert np.all(err.max(axis=0) < tol), (err.max(axis=0), tol)
    np.testing.assert_allclose(est[N_TRANSIENT:, 3], (z @ pressure_row(DESIGN))[N_TRANSIENT:], rtol=1e-8)
    np.testing.assert_allclose(est[N_TRANSIENT:, 4], -DESIGN.a3 / DESIGN.m * z[N_TRANSIENT:, 3], rtol=1e-8)
    np.testing.assert_allclose(sigs[N_TRANSIENT:, 0], z[N_TRANSIENT:, 3], rtol=1e-8)
    assert np.max(np.abs(sigs[N_TRANSIENT:, 2])) < 1e-12  # the position innovation vanishes


def test_b_held_over_the_sample_costs_little_against_the_continuous_model() -> None:
    """The filter holds b(p̂_L, sgn u) over each interval; the continuous (5) lets b follow P_L(t) within it
    (RK4, Ts/10). Noise-free, after the transient the estimate stays within 1 nm, 1 µm/s, 1e-4 m/s² and 0.1 N
    of it (measured: 0.2 nm, 0.11 µm/s, 6e-5 m/s², 2e-3 N)."""
    A_c, B, _ = continuous_model(DESIGN)
    d = DESIGN.vector()
    n, n_sub = N_CONVERGE, 10
    h = TS / n_sub
    u = 0.05 * np.sin(2 * np.pi * 5.0 * np.arange(n) * TS) + 0.01

    def f(z: np.ndarray, uk: float) -> np.ndarray:
        return A_c @ z + B * control_gain(p_L_of(z), sign(uk), d) * uk

    z, truth = np.array([2e-3, 0.0, 0.0, 300.0]), np.zeros((n, N_STATES))
    for k in range(n):
        truth[k] = z
        for _ in range(n_sub):
            k1 = f(z, u[k])
            k2 = f(z + h / 2 * k1, u[k])
            k3 = f(z + h / 2 * k2, u[k])
            k4 = f(z + h * k3, u[k])
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    for sensing in (RIG, POSITION_ONLY):
        _, post, _ = run_filter(KalmanConfig(), ctx_of(sensing), truth[:, 0], truth @ pressure_row(DESIGN), u)
        err = np.abs(post - truth)[N_TRANSIENT:].max(axis=0)
        assert np.all(err < [1e-9, 1e-6, 1e-4, 0.1]), err


# --------------------------------------------------------------------------------------------------------------
# (3) a measured load pressure lowers the velocity and acceleration error
# --------------------------------------------------------------------------------------------------------------
#: model error of the jerk equation where the pressure's benefit is large [m²/s⁵] (100× the default)
Q_J_LARGE = 1e3


@pytest.mark.parametrize("q_j", [KalmanConfig().q_j, Q_J_LARGE], ids=["default-q_j", "large-q_j"])
def test_pressure_lowers_velocity_and_acceleration_error_variance(q_j: float) -> None:
    """The same noisy runs (the model's process noise, a moving axis, rig measurement errors) filtered with x
    alone and with x + p_L. The variance ratio is what the two filters' P⁺ predict: 0.92 (v) and 0.93 (a) at
    the default q_j, where the model already predicts p_L well; 0.35 and 0.13 when the jerk equation carries
    100× more model error (the pressure then measures what the model cannot predict)."""
    cfg = KalmanConfig(q_j=q_j)
    ss_p = Kalman.steady_state(cfg, ctx_of(RIG))
    ss_x = Kalman.steady_state(cfg, ctx_of(POSITION_ONLY))
    rng = np.random.default_rng(2024)
    n, runs, burn = 1200, 12, N_BURN
    u = 0.05 * np.sin(2 * np.pi * 3.0 * np.arange(n) * TS)
    err_p, err_x = [], []
    for _ in range(runs):
        z, y_x, y_p = simulate(ss_p, n, rng, np.array([0.0, 0.0, 0.0, 200.0]), u)
        err_p.append((run_filter(cfg, ctx_of(RIG), y_x, y_p, u)[1] - z)[burn:])
        err_x.append((run_filter(cfg, ctx_of(POSITION_ONLY), y_x, y_p, u)[1] - z)[burn:])
    var_p, var_x = np.var(np.concatenate(err_p), axis=0), np.var(np.concatenate(err_x), axis=0)
    for j in (1, 2):  # velocity, acceleration
        assert var_p[j] < var_x[j]
        # the same data through both filters: the ratio is sharper than either variance (seeds 1-3: ±0.01)
        assert var_p[j] / var_x[j] == pytest.approx(ss_p.P_post[j, j] / ss_x.P_post[j, j], abs=0.03)
        assert var_p[j] == pytest.approx(ss_p.P_post[j, j], rel=0.1)
        assert var_x[j] == pytest.approx(ss_x.P_post[j, j], rel=0.1)


def test_unmeasured_or_unused_pressure_is_never_read() -> None:
    """Position-only sensing delivers p_L = NaN; with ``use_pressure = false`` a measured p_L is ignored."""
    cfg = KalmanConfig()
    ss = Kalman.steady_state(cfg, ctx_of(RIG))
    _, y_x, y_p = simulate(ss, 300, np.random.default_rng(5), np.array([0.0, 0.0, 0.0, 100.0]))
    est_x, _, _ = run_filter(cfg, ctx_of(POSITION_ONLY), y_x, y_p)
    est_off, _, sig_off = run_filter(KalmanConfig(use_pressure=False), ctx_of(RIG), y_x, y_p)
    assert np.all(np.isfinite(est_x))
    np.testing.assert_array_equal(est_x, est_off)
    assert not sig_off[:, 3].any()
    assert not Kalman.steady_state(KalmanConfig(use_pressure=False), ctx_of(RIG)).use_pressure


# --------------------------------------------------------------------------------------------------------------
# (4) configuration errors
# --------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"q_F": 0.0}, r"^controller\.estimator\.q_F: must be a finite number in \(0, inf\) N\^2/s, got 0\.0$"),
        ({"q_j": -1.0}, r"^controller\.estimator\.q_j: must be a finite number in \[0, inf\) m\^2/s\^5, got -1\.0$"),
        ({"r_x_min": math.inf}, r"^controller\.estimator\.r_x_min: must be a finite number"),
        ({"r_p_min": 0.0}, r"^controller\.estimator\.r_p_min: must be a finite number in \(0, inf\) Pa\^2"),
        ({"use_pressure": "yes"}, r"^controller\.estimator\.use_pressure: must be true or false, got 'yes'$"),
    ],
)
def test_config_errors_name_the_key(kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern) as info:
        KalmanConfig(**kwargs)  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


def test_unknown_key_suggests_the_right_one() -> None:
    with pytest.raises(ConfigError, match=r"^controller\.estimator\.qF: unknown key; did you mean "
                                          r"'controller\.estimator\.q_F'\?") as info:
        from_mapping(KalmanConfig, {"qF": 1e5}, "controller.estimator")
    assert "\n" not in str(info.value)


def test_unobservable_force_is_refused_naming_the_fix() -> None:
    """Without leakage (a3 = 0, hence a1 = 0) F does not act on x in (5): position alone cannot see it."""
    no_leakage = dataclasses.replace(DESIGN, a1=0.0, a3=0.0)
    with pytest.raises(ConfigError, match=r"^controller\.estimator: .*not observable.*use_pressure = true") as info:
        Kalman.compile(KalmanConfig(), ctx_of(POSITION_ONLY, no_leakage))
    assert "\n" not in str(info.value)
    Kalman.compile(KalmanConfig(), ctx_of(RIG, no_leakage))  # the load pressure makes F observable
