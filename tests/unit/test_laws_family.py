"""The controller family of the paper's field (issue 10, part 1): each law's defining property on the design
model (5), the conformance check, and runs through a scenario, a batch and a Monte Carlo.

Laws: ``stsmc`` (super-twisting), ``smc-variable-layer`` (Slotine's balance condition), ``smc-integral``
(conditional integrator), ``smc-fuzzy-pd`` (fuzzy PD in the feed-forward branch), ``smc-fuzzy-tuning``
(fuzzy-scheduled K and φ). The modules are imported explicitly (registering them), so the tests do not depend
on the registry's list of built-in modules.

The reduced-model tests run each law's compiled ``step`` in a small Python loop on the design model (5)
itself (:func:`run_on_design_model`): the plant is x⃛ = −a1·x − a2·ẋ − a3·ẍ + b(P_L, sgn u)·u + Δ(t) with
the design model's own numbers, so f̂ = f and b̂ = b up to the sign of u the law assumes, and Δ(t) is the
only perturbation a test adds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ehservo.control.smc_fuzzy_pd as fpd_mod
import ehservo.control.smc_fuzzy_tuning as ft_mod
import ehservo.control.smc_integral as ci_mod
import ehservo.control.smc_variable_layer as vl_mod
import ehservo.control.super_twisting as st_mod
from ehservo.analysis.metrics import recovery_time, scalar_metrics, steady_state_errors
from ehservo.control.base import LAWS, CompileContext, Law, Meas
from ehservo.control.smc import SMC, SMCConfig
from ehservo.inputs.reference import Quintic
from ehservo.plant.design import control_gain
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.scenario import load_scenario

LAW_CLASSES: tuple[type[Law], ...] = (
    st_mod.SuperTwistingSMC,
    vl_mod.VariableLayerSMC,
    ci_mod.IntegralSMC,
    fpd_mod.FuzzyPDSMC,
    ft_mod.FuzzyTuningSMC,
)
NAMES = tuple(law.name for law in LAW_CLASSES)
DESIGN = Symmetric.design_model(SymmetricParams.default())
#: |d| of (5) for a constant 1 kN load: (a3/m)·F [m/s³]
D_1KN = DESIGN.a3 / DESIGN.m * 1000.0


def import_path(law: type[Law]) -> str:
    """``module:Class`` (resolvable in any worker process, registered or not)."""
    return f"{law.__module__}:{law.__qualname__}"


# --------------------------------------------------------------------------------------
# a law on the design model (5)
# --------------------------------------------------------------------------------------
class DesignRun:
    """Samples of one run on the design model: times, states, the law's signals and outputs."""

    def __init__(self, law: type[Law], t: np.ndarray, y: np.ndarray, sig: np.ndarray, u: np.ndarray,
                 ref: np.ndarray) -> None:
        self.t, self.y, self.u, self.ref = t, y, u, ref
        self._sig = {s.name: sig[:, i] for i, s in enumerate(law.signals)}

    def __getitem__(self, name: str) -> np.ndarray:
        return self._sig[name]

    @property
    def e1(self) -> np.ndarray:
        return self.y[:, 0] - self.ref[0]


def run_on_design_model(
    law: type[Law], config: Any, *, Ts: float, t_end: float, e0: tuple[float, float, float] = (0.0, 0.0, 0.0),
    n_sub: int = 1, perturbation: Callable[[float], float] | None = None, reference: Any = None,
) -> DesignRun:
    """Run ``law`` at sample time Ts (zero-order hold) on the design model (5), RK4 with Ts/n_sub.

    The reference is at rest at 0 unless given; ``e0`` is the initial error (x, ẋ, ẍ) − reference;
    ``perturbation(t)`` [m/s³] is added to x⃛ (the d(t) of eq. 5).
    """
    d = DESIGN.vector()
    n = round(t_end / Ts)
    params = law.compile(config, CompileContext(design=DESIGN, Ts=Ts, n_samples=n + 1))
    state = np.asarray(law.initial_state(config), float).copy()
    sig = np.zeros(len(law.signals))
    t = np.arange(n + 1) * Ts
    ref = np.zeros((4, n + 1)) if reference is None else reference.evaluate(t)
    pert = perturbation if perturbation is not None else (lambda _t: 0.0)
    a1, a2, a3, m, k, A = d.a1, d.a2, d.a3, d.m, d.k, d.A

    def f(tt: float, y: tuple[float, float, float], u: float) -> tuple[float, float, float]:
        x, v, a = y
        b = control_gain((m * a + k * x) / A, 1.0 if u > 0 else (-1.0 if u < 0 else 0.0), d)
        return (v, a, -a1 * x - a2 * v - a3 * a + b * u + pert(tt))

    y = (ref[0, 0] + e0[0], ref[1, 0] + e0[1], ref[2, 0] + e0[2])
    out_y, out_sig, out_u = np.zeros((n + 1, 3)), np.zeros((n + 1, sig.size)), np.zeros(n + 1)
    h = Ts / n_sub
    u_prev = 0.0
    for i in range(n + 1):
        x, v, a = y
        xd, vd, ad, jd = ref[:, i]
        m_i = Meas(float(i), t[i], x, v, a, (m * a + k * x) / A, x - xd, v - vd, a - ad, xd, vd, ad, jd, u_prev, 0.0)
        u = float(law.step(params, state, m_i, sig))
        out_y[i], out_sig[i], out_u[i] = y, sig, u
        u_prev = u
        for j in range(n_sub if i < n else 0):
            tt = t[i] + j * h
            k1 = f(tt, y, u)
            k2 = f(tt + h / 2, tuple(y[q] + h / 2 * k1[q] for q in range(3)), u)
            k3 = f(tt + h / 2, tuple(y[q] + h / 2 * k2[q] for q in range(3)), u)
            k4 = f(tt + h, tuple(y[q] + h * k3[q] for q in range(3)), u)
            y = tuple(y[q] + h / 6 * (k1[q] + 2 * k2[q] + 2 * k3[q] + k4[q]) for q in range(3))
    return DesignRun(law, t, out_y, out_sig, out_u, ref)


def reaching_time(t: np.ndarray, S: np.ndarray, tol: float) -> float:
    """First time after which |S| ≤ tol for the rest of the run (inf if it never gets there)."""
    above = np.flatnonzero(np.abs(S) > tol)
    if above.size == 0:
        return float(t[0])
    return math.inf if above[-1] == S.size - 1 else float(t[above[-1] + 1])


# --------------------------------------------------------------------------------------
# every law: registration, conformance, scenario, batch, Monte Carlo
# --------------------------------------------------------------------------------------
def test_laws_are_registered_under_their_names() -> None:
    for law in LAW_CLASSES:
        assert LAWS.get(law.name, "controller.laws") is law
    assert "super-twisting" not in NAMES  # tests/integration/test_user_law.py owns that name


@pytest.mark.parametrize("law", LAW_CLASSES, ids=NAMES)
def test_conformance(law: type[Law]) -> None:
    conformance = pytest.importorskip("ehservo.analysis.conformance")
    conformance.check_law(law).raise_on_failure()


@pytest.mark.parametrize("law", LAW_CLASSES, ids=NAMES)
def test_tunable_gains_are_config_keys_with_defaults_inside_their_bounds(law: type[Law]) -> None:
    from ehservo.config.fields import fields_of

    infos = {i.key: i for i in fields_of(law.Config)}
    config = law.Config()
    assert law.tunable
    for key, (lo, hi, _log) in law.tunable.items():
        assert key in infos, key
        assert lo < hi
        assert lo <= getattr(config, infos[key].name) <= hi, key


@pytest.fixture(scope="module")
def disturbed() -> dict[str, Any]:
    """Each law alone (defaults) on paper-disturbance: the nominal move, then +1 kN from 0.7 s."""
    return {law.name: load_scenario("paper-disturbance", [f'controller.laws=["{law.name}"]']).run()
            for law in LAW_CLASSES}


# measured with the defaults (docs/controllers.md); the bounds leave ~30 % margin
# name: (max |e1| before the step [m], peak |e1| after it [m], last-window steady-state |e1| [m])
SCENARIO_BOUNDS = {
    "stsmc": (10e-6, 0.9e-3, 5e-6),
    "smc-variable-layer": (75e-6, 0.35e-3, 0.25e-3),
    "smc-integral": (22e-6, 0.35e-3, 1e-9),
    "smc-fuzzy-pd": (35e-6, 0.45e-3, 0.15e-3),
    "smc-fuzzy-tuning": (75e-6, 0.37e-3, 0.25e-3),
}


@pytest.mark.parametrize("name", NAMES)
def test_each_law_runs_through_a_scenario_and_holds_the_1kN_load(disturbed: dict[str, Any], name: str) -> None:
    """Every law completes paper-disturbance with its signals logged; unlike the paper's SMC alone (which
    drifts 77 mm under the load, docs/design-notes.md §5.1) each one holds the load within a fraction of a mm."""
    r = disturbed[name]
    assert r.ok, r.message
    assert r.scenario.controller.law_names == (name,)
    law = LAWS.get(name, "controller.laws")
    assert {s.name for s in law.signals} <= set(r.signals)
    pre_max, peak_max, ss_max = SCENARIO_BOUNDS[name]
    e = np.abs(r["x"] - r["x_ref"])
    onset = int(np.flatnonzero(r["F_ext"] > 0)[0])
    assert e[:onset].max() < pre_max
    rec = recovery_time(r)
    assert rec is not None and rec["peak_abs_e1"] < peak_max
    assert steady_state_errors(r)[-1]["max_abs_e1"] < ss_max
    if law.boundary_layer(law.Config()) is not None:  # the state stays in its layer until the step
        phi = r["phi"][:onset] if "phi" in r.signals else law.boundary_layer(law.Config())
        assert np.all(np.abs(r["S"][:onset]) <= phi)


def test_laws_with_integral_action_recover_from_the_step(disturbed: dict[str, Any]) -> None:
    """stsmc (its integral w) and smc-integral (σ) remove the load offset: recovered within the claim's 0.5 s."""
    for name, limit in (("stsmc", 0.15), ("smc-integral", 0.1)):
        r = disturbed[name]
        assert scalar_metrics(r, r.scenario.context())["recovery_time"] < limit, name


def test_each_law_runs_in_a_two_worker_batch_equal_to_single_runs() -> None:
    study = pytest.importorskip("ehservo.study")
    base = load_scenario("paper-disturbance", ["sim.t_end=1.2"])
    variants = [{"controller.laws": [import_path(law)]} for law in LAW_CLASSES]
    table = study.run_batch(base, variants, workers=2)
    assert list(table["status"]) == ["completed"] * len(LAW_CLASSES)
    for i, ov in enumerate(variants):
        r = base.with_overrides(ov).run()
        assert table["rms_e1"][i] == pytest.approx(scalar_metrics(r, r.scenario.context())["rms_e1"], rel=1e-12)


# the first law's Monte Carlo in the default run, the others in the slow set (~16 s each cold: every law
# compiles its own lanes kernel; CI runs both sets)
@pytest.mark.parametrize("law", [pytest.param(law, marks=() if i == 0 else pytest.mark.slow, id=law.name)
                                 for i, law in enumerate(LAW_CLASSES)])
def test_each_law_runs_a_monte_carlo(law: type[Law]) -> None:
    study = pytest.importorskip("ehservo.study")
    sets = (f'controller.laws=["{import_path(law)}"]', "sim.t_end=1.2")
    table = study.run_montecarlo(study.MonteCarloConfig("paper-disturbance", n=2, seed=10, sets=sets), workers=1)
    assert len(table) == 2
    assert set(table["status"]) <= {"completed", "diverged"}
    assert np.all(np.isfinite(table["rms_e1"]))


# --------------------------------------------------------------------------------------
# stsmc: finite-time convergence of S and Ṡ (Levant; Moreno & Osorio)
# --------------------------------------------------------------------------------------
ST_TS = 1e-5  # near-continuous sampling, so the sampled law follows the theory of the continuous one


def _mo_gamma(c1: float, c2: float, P: np.ndarray, delta: float) -> float:
    """γ of V̇ ≤ −γ·V^½ for V = ζᵀPζ on the L-normalised algorithm (L = 1) with |ρ| ≤ delta (0 or 1).

    ζ̇ = (A·ζ + B·ρ̃)/|ζ1|, A = [[−c1/2, ½], [−c2, 0]], |ρ̃| ≤ delta·|ζ1|, and 2|ζ1|·|BᵀPζ| ≤
    ε·ζ1² + (BᵀPζ)²/ε give V̇ ≤ −ζᵀQζ/|ζ1| with Q below; γ = λ_min(Q)·λ_min(P)^½/λ_max(P).
    """
    A = np.array([[-c1 / 2.0, 0.5], [-c2, 0.0]])
    b = P @ np.array([0.0, 1.0])
    e1 = np.outer([1.0, 0.0], [1.0, 0.0])
    eps = np.logspace(-3, 5, 4001) if delta > 0 else np.array([1.0])
    q = max(np.linalg.eigvalsh(-(A.T @ P + P @ A) - delta * (e * e1 + np.outer(b, b) / e)).min() for e in eps)
    lp = np.linalg.eigvalsh(P)
    assert lp.min() > 0 and q > 0, "no strict Lyapunov function for these gains"
    return float(q * math.sqrt(lp.min()) / lp.max())


def _mo_bound(c1: float, c2: float, P: np.ndarray, delta: float, L: float, S0: float, x2_0: float) -> float:
    """Upper bound 2·V(ζ0)^½/γ of the reaching time [s]; x = L·x' normalises the gains to L = 1."""
    z = np.array([math.copysign(math.sqrt(abs(S0) / L), S0), x2_0 / L])
    return 2.0 * math.sqrt(float(z @ P @ z)) / _mo_gamma(c1, c2, P, delta)


def test_super_twisting_reaches_S_zero_within_the_moreno_osorio_bound() -> None:
    """Unperturbed, Levant's gains (k1 = 1.5√L, k2 = 1.1L): S reaches its sampling band in finite time, below
    the bound of Moreno & Osorio's Lyapunov function P = ½[[4k2 + k1², −k1], [−k1, 2]] (gains normalised)."""
    cfg = st_mod.STSMCConfig()
    run = run_on_design_model(st_mod.SuperTwistingSMC, cfg, Ts=ST_TS, t_end=0.05, e0=(1e-4, 0.0, 0.0))
    S0 = run["S"][0]
    assert S0 == pytest.approx(cfg.lam**2 * 1e-4)
    T = reaching_time(run.t, run["S"], 1e-4 * S0)
    c1, c2 = cfg.c1, cfg.c2
    P = 0.5 * np.array([[4 * c2 + c1**2, -c1], [-c1, 2.0]])
    bound = _mo_bound(c1, c2, P, 0.0, cfg.L, S0, 0.0)
    assert 0.0 < T < bound  # measured 0.013 s against a bound of 0.34 s
    # S = Ṡ = 0 from then on: S settles in the O(k2·Ts²) band, the integral w (= Ṡ there) within O(k2·Ts)
    tail = run.t > 2.0 * T
    assert np.abs(run["S"][tail]).max() < 2.0 * cfg.k2 * ST_TS**2
    assert np.abs(run["w_st"][tail]).max() < 2.0 * cfg.k2 * ST_TS


def test_super_twisting_reaching_time_scales_as_homogeneity_says() -> None:
    """The algorithm is homogeneous of degree −1 (S weight 2, w weight 1): S0 → κ²·S0 with the tolerance
    scaled alike multiplies the reaching time by κ. An exponentially convergent law would give the same time
    (log(S0/tol) is invariant), so this is the signature of finite-time convergence."""
    cfg = st_mod.STSMCConfig()
    kappa = 3.0
    times = []
    for scale in (1.0, kappa**2):
        run = run_on_design_model(st_mod.SuperTwistingSMC, cfg, Ts=ST_TS, t_end=0.06, e0=(1e-4 * scale, 0.0, 0.0))
        times.append(reaching_time(run.t, run["S"], 1e-4 * run["S"][0]))
    assert times[1] / times[0] == pytest.approx(kappa, rel=0.02)  # measured 3.002


def test_super_twisting_rejects_a_lipschitz_perturbation_in_finite_time() -> None:
    """With Δ(t) = 3000 + 2000·sin(25t) m/s³ (|Δ̇| ≤ 5e4 < L = 7e4 m/s⁴): S = Ṡ = 0 is reached in finite time and
    kept, the integral w converging to −Δ(t). With c1 = 3, c2 = 2 a quadratic strict Lyapunov function exists
    for the full perturbation and bounds the reaching time; Levant's 1.5/1.1 converge too (no quadratic proof)."""
    def pert(t: float) -> float:
        return 3000.0 + 2000.0 * math.sin(25.0 * t)

    P = np.array([[114.0, -30.0], [-30.0, 47.4]])  # found numerically for c1 = 3, c2 = 2; checked in _mo_gamma
    for cfg, bounded in ((st_mod.STSMCConfig(c1=3.0, c2=2.0), True), (st_mod.STSMCConfig(), False)):
        run = run_on_design_model(st_mod.SuperTwistingSMC, cfg, Ts=ST_TS, t_end=0.2, e0=(1e-4, 0.0, 0.0),
                                  perturbation=pert)
        S = run["S"]
        T = reaching_time(run.t, S, 1e-3)
        assert T < 0.12
        if bounded:
            assert T < _mo_bound(cfg.c1, cfg.c2, P, 1.0, cfg.L, S[0], pert(0.0))  # 0.032 s vs 0.61 s
        tail = run.t > T + 0.01
        assert np.abs(S[tail]).max() < 5.0 * cfg.k2 * ST_TS**2
        w_plus_delta = run["w_st"][tail] + np.array([pert(t) for t in run.t[tail]])
        assert np.abs(w_plus_delta).max() < 3.0 * cfg.k2 * ST_TS  # Ṡ = −k1·|S|^½·sgn S + w + Δ ≈ 0


def test_super_twisting_integral_is_clamped() -> None:
    cfg = st_mod.STSMCConfig(w_max=100.0)
    p = st_mod.SuperTwistingSMC.compile(cfg, CompileContext(DESIGN, 1e-3, 10))
    state, sig = np.zeros(1), np.zeros(len(st_mod.SuperTwistingSMC.signals))
    for k in range(50):
        st_mod.SuperTwistingSMC.step(p, state, Meas(k, k * 1e-3, 0.01, 0, 0, 0, 0.01, 0, 0, 0, 0, 0, 0, 0.0, 0.0), sig)
    assert state[0] == -100.0


# --------------------------------------------------------------------------------------
# smc-variable-layer: φ follows the balance condition
# --------------------------------------------------------------------------------------
def _K_of(cfg: Any, x: float, v: float, a: float, u_hat: float) -> float:
    d = DESIGN
    return cfg.K0 + cfg.k_F * d.uncertainty * (abs(d.a1 * x) + abs(d.a2 * v) + abs(d.a3 * a)) + cfg.k_U * abs(u_hat)


def _balance_rhs(cfg: Any, phi: float, K_d: float) -> float:
    """Slotine & Li (7.46): φ̇ for the current φ and K_d."""
    lam, beta = cfg.lambda_phi, cfg.beta_d
    if K_d >= lam * phi / beta:
        return -lam * phi + beta * K_d
    return -lam / beta**2 * phi + K_d / beta


@pytest.mark.parametrize("beta_d", [1.0, 1.5])
def test_variable_layer_follows_the_balance_condition(beta_d: float) -> None:
    """On the design model along a fast move, the logged φ is the solution of φ̇ + λ_φ·φ = β_d·K(x_d) (or its
    slow branch) integrated independently: exactly (1e-10) for K_d held per sample, and within 5 % of the
    continuous-time condition with K_d(x_d(t)); the state stays inside the varying layer."""
    cfg = vl_mod.VariableLayerConfig(beta_d=beta_d)
    ref = Quintic(0.0, 0.05, 0.01, 0.3)
    Ts = 1e-3
    run = run_on_design_model(vl_mod.VariableLayerSMC, cfg, Ts=Ts, t_end=0.5, n_sub=10, reference=ref)
    d = DESIGN

    def K_d(t: np.ndarray) -> np.ndarray:
        xd, vd, ad, jd = ref.evaluate(t)  # û(x_d) = −f̂(x_d) + x⃛_d: the errors vanish on the reference
        return np.array([_K_of(cfg, x, v, a, d.a1 * x + d.a2 * v + d.a3 * a + j) for x, v, a, j in zip(xd, vd, ad, jd)])

    K_samples = K_d(run.t)
    phi0 = beta_d * K_samples[0] / cfg.lambda_phi
    held = [phi0]
    for k in range(run.t.size - 1):
        Kk = K_samples[k]
        sol = solve_ivp(lambda _t, p, Kk=Kk: [_balance_rhs(cfg, p[0], Kk)], (run.t[k], run.t[k + 1]), [held[-1]],
                        method="DOP853", rtol=1e-12, atol=1e-12)
        held.append(float(sol.y[0, -1]))
    np.testing.assert_allclose(run["phi"], held, rtol=1e-10)
    fine = np.linspace(0.0, run.t[-1], 50001)  # K_d(x_d(t)) on a 10 µs grid, interpolated
    K_fine = K_d(fine)
    cont = solve_ivp(lambda t, p: [_balance_rhs(cfg, p[0], float(np.interp(t, fine, K_fine)))], (0.0, run.t[-1]),
                     [phi0], t_eval=run.t, rtol=1e-9, atol=1e-9, max_step=1e-4)
    np.testing.assert_allclose(run["phi"], cont.y[0], rtol=0.05)
    assert run["phi"].max() > 10 * run["phi"][0]  # the layer really varies (10 → 181 m/s² at β_d = 1)
    assert np.all(np.abs(run["S"]) <= run["phi"])
    # the modified gain K̄ = max(K(x) − K(x_d) + λ_φ·φ/β_d, 0), K(x) at the measured state with û = b̂·u_eq
    x, v, a = run.y.T
    u_hat = run["b_hat"] * run["u_eq"]
    K_x = np.array([_K_of(cfg, x[k], v[k], a[k], u_hat[k]) for k in range(run.t.size)])
    K_bar = np.maximum(K_x - K_samples + cfg.lambda_phi * run["phi"] / beta_d, 0.0)
    np.testing.assert_allclose(run["K_bar"], K_bar, rtol=1e-9)
    assert vl_mod.VariableLayerSMC.boundary_layer(cfg) == pytest.approx(beta_d * cfg.K0 / cfg.lambda_phi)


def test_variable_layer_keeps_the_in_layer_gain_at_lambda_phi() -> None:
    """At rest under a constant disturbance d the law settles where K̄·S/φ = d with K̄ = λ_φ·φ: S = d/λ_φ
    (sat, inside the layer), whatever K0 is: the balance condition fixes the in-layer pole."""
    for K0 in (5000.0, 10000.0):
        cfg = vl_mod.VariableLayerConfig(K0=K0, k_F=0.0, k_U=0.0)
        run = run_on_design_model(vl_mod.VariableLayerSMC, cfg, Ts=1e-3, t_end=0.3, n_sub=10,
                                  perturbation=lambda _t: 2000.0)
        assert run["S"][-1] == pytest.approx(2000.0 / cfg.lambda_phi, rel=1e-3)


# --------------------------------------------------------------------------------------
# smc-integral: integrates only inside the layer; no offset under a constant disturbance
# --------------------------------------------------------------------------------------
def test_conditional_integrator_integrates_only_inside_the_layer() -> None:
    """Driven with S0 sweeping through and far beyond the layer: inside (|s| < φ) σ advances by exactly
    (1 − e^{−k_i·Ts})/k_i·S0 (an integral of S0); outside it moves by the same amount whatever |S0| is (it
    does not integrate S0) and stays within ±φ/k_i."""
    law, cfg, Ts = ci_mod.IntegralSMC, ci_mod.IntegralSMCConfig(), 1e-3
    p = law.compile(cfg, CompileContext(DESIGN, Ts, 100))
    gain = -math.expm1(-cfg.k_i * Ts) / cfg.k_i
    state, sig = np.zeros(1), np.zeros(len(law.signals))
    lam2 = cfg.lam**2
    e1s = np.concatenate([np.linspace(-3, 3, 150), np.full(40, 50.0), np.linspace(3, -3, 150)]) * cfg.phi / lam2
    inside = outside = 0
    for k, e1 in enumerate(e1s):
        sigma = state[0]
        law.step(p, state, Meas(k, k * Ts, e1, 0, 0, 0, e1, 0, 0, 0, 0, 0, 0, 0.0, 0.0), sig)
        s, S0 = sig[0], sig[1]
        assert S0 == pytest.approx(lam2 * e1) and s == pytest.approx(S0 + cfg.k_i * sigma)
        if abs(s) < cfg.phi:
            inside += 1
            assert state[0] - sigma == pytest.approx(gain * S0, rel=1e-9, abs=1e-15)
        else:
            outside += 1
            assert state[0] == pytest.approx(math.exp(-cfg.k_i * Ts) * sigma + math.copysign(gain * cfg.phi, s))
        assert abs(state[0]) <= cfg.phi / cfg.k_i * (1 + 1e-12)
    assert inside > 20 and outside > 40


def test_conditional_integrator_removes_a_constant_disturbance_offset() -> None:
    """Design model with the 1 kN load as a constant d: the plain SMC with the same K, λ, φ holds a predicted
    offset e1 = φ·d/(K·λ²) (sat, in the layer); the conditional integrator drives e1 to zero."""
    cfg = ci_mod.IntegralSMCConfig()
    d = -D_1KN  # the load pushes towards −x
    runs = {}
    for law, c in ((ci_mod.IntegralSMC, cfg),
                   (SMC, SMCConfig(K=cfg.K, lam=cfg.lam, phi=cfg.phi, switching="sat"))):
        runs[law.name] = run_on_design_model(law, c, Ts=1e-3, t_end=0.4, n_sub=10, perturbation=lambda _t: d)
    predicted = cfg.phi * d / (cfg.K * cfg.lam**2)
    assert runs["smc"].e1[-1] == pytest.approx(predicted, rel=1e-3)  # ≈ −31 µm
    assert abs(runs["smc-integral"].e1[-1]) < 1e-6 * abs(predicted)
    ci = runs["smc-integral"]
    assert cfg.k_i * ci["sigma"][-1] == pytest.approx(-ci["S0"][-1] + ci["S"][-1], abs=1e-9)
    assert abs(ci["S"][-1]) < cfg.phi  # held in the layer by the integral: s = k_i·σ = φ·d/K
    assert ci["S"][-1] == pytest.approx(cfg.phi * d / cfg.K, rel=1e-3)


# --------------------------------------------------------------------------------------
# smc-fuzzy-pd: the odd fuzzy map and what the PD adds
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("inference", fpd_mod.INFERENCE)
def test_fuzzy_pd_map_is_odd_symmetric(inference: str) -> None:
    system = fpd_mod.fuzzy_pd_system(inference)
    g = np.linspace(-1.0, 1.0, 81)
    E, CE = np.meshgrid(g, g, indexing="ij")
    M = system.evaluate(E, CE)
    np.testing.assert_allclose(M, -system.evaluate(-E, -CE), atol=1e-12, rtol=0)
    assert abs(system(0.0, 0.0)) < 1e-15
    assert np.abs(M).max() == pytest.approx(5.0 / 6.0)  # centroid of the truncated end sets
    if inference == "product":  # monotone in both inputs
        assert np.diff(M, axis=0).min() > -1e-12 and np.diff(M, axis=1).min() > -1e-12
        assert (system(1e-6, 0.0) - system(-1e-6, 0.0)) / 2e-6 == pytest.approx(2.0 / 3.0, rel=1e-5)


def test_fuzzy_pd_output_is_odd_in_the_errors_and_saturates() -> None:
    fz = fpd_mod.fuzzy_pd_system().compile()
    cfg = fpd_mod.FuzzyPDSMCConfig()
    rng = np.random.default_rng(5)
    for e1, e2 in rng.uniform(-1e-3, 1e-3, (50, 2)) * [1.0, 100.0]:
        u = fpd_mod.fuzzy_pd(e1, e2, cfg.N_e1, cfg.N_e2, cfg.N_u, fz)
        assert u == pytest.approx(-fpd_mod.fuzzy_pd(-e1, -e2, cfg.N_e1, cfg.N_e2, cfg.N_u, fz), abs=1e-15)
        assert abs(u) <= 5.0 / 6.0 * cfg.N_u + 1e-15
    assert fpd_mod.fuzzy_pd(1.0, 1.0, cfg.N_e1, cfg.N_e2, cfg.N_u, fz) == pytest.approx(-5.0 / 6.0 * cfg.N_u)
    assert fpd_mod.fuzzy_pd(1e-5, 0.0, cfg.N_e1, cfg.N_e2, cfg.N_u, fz) < 0.0  # x beyond x_d: push back


def test_fuzzy_pd_stiffens_the_sliding_mode_against_a_constant_disturbance() -> None:
    """Design model, constant d: at rest (S = λ²·e1) the SMC settles where K·tanh(S/φ) = d (docs/design-notes.md
    §3.1) and the SMC with the fuzzy PD where K·tanh(S/φ) + b·N_u·Φ(N_e1·e1, 0) = d: the PD's stiffness
    b·N_u·N_e1·Φ(E)/E ≈ b·(2/3)·N_u·N_e1 divides the offset by about 7 here."""
    cfg = fpd_mod.FuzzyPDSMCConfig(N_e2=0.0)
    d = 300.0
    runs = {law.name: run_on_design_model(law, c, Ts=1e-3, t_end=0.4, n_sub=10, perturbation=lambda _t: d)
            for law, c in ((fpd_mod.FuzzyPDSMC, cfg), (SMC, SMCConfig()))}
    e_smc, e_fpd = runs["smc"].e1[-1], runs["smc-fuzzy-pd"].e1[-1]
    assert e_smc == pytest.approx(cfg.phi * math.atanh(d / cfg.K) / cfg.lam**2, rel=1e-6)
    b = float(DESIGN.b(0.0))
    phi_map = fpd_mod.fuzzy_pd_system()(cfg.N_e1 * e_fpd, 0.0)
    assert cfg.K * math.tanh(cfg.lam**2 * e_fpd / cfg.phi) + b * cfg.N_u * phi_map == pytest.approx(d, rel=1e-5)
    assert runs["smc-fuzzy-pd"]["u_fpd"][-1] == pytest.approx(-cfg.N_u * phi_map, rel=1e-9)
    assert 0.0 < e_fpd < e_smc / 6.0


# --------------------------------------------------------------------------------------
# smc-fuzzy-tuning: K and φ within their bounds, growing with |S|
# --------------------------------------------------------------------------------------
def test_fuzzy_tuning_map_grows_with_the_distance_from_the_surface() -> None:
    system = ft_mod.tuning_system()
    A, R = np.meshgrid(np.linspace(0, 1, 101), np.linspace(-1, 1, 41), indexing="ij")
    M = system.evaluate(A, R)
    assert np.diff(M, axis=0).min() >= -1e-12  # non-decreasing in |S| at every rate
    assert M.min() >= 0.0 and M.max() <= 1.0
    assert system(0.0, 0.0) == pytest.approx(0.0, abs=1e-12)  # on the surface: K_min, φ_min
    assert system(1.0, 1.0) == pytest.approx(1.0)  # far and moving away: K_max, φ_max
    assert system(1.0, -1.0) < system(1.0, 0.0) < system(1.0, 1.0)  # approaching: less gain


def test_fuzzy_tuned_gain_and_layer_stay_within_bounds_and_grow_with_S() -> None:
    """Random measurements across the physical ranges: K and φ always within their bounds; at a fixed rate
    (a constant S, so Ṡ = 0 after the first sample) K and φ grow with |S| up to K_max, φ_max."""
    law, cfg, Ts = ft_mod.FuzzyTuningSMC, ft_mod.FuzzyTuningConfig(), 1e-3
    p = law.compile(cfg, CompileContext(DESIGN, Ts, 10))
    conformance = pytest.importorskip("ehservo.analysis.conformance")
    state, sig = np.zeros(law.n_state), np.zeros(len(law.signals))
    for m in conformance.random_meas(np.random.default_rng(3), 500):
        law.step(p, state, m, sig)
        assert cfg.K_min <= sig[2] <= cfg.K_max and cfg.phi_min <= sig[3] <= cfg.phi_max
        assert 0.0 <= sig[1] <= 1.0
    Ks, phis = [], []
    for S in np.linspace(0.0, 2.0 * cfg.S_n, 41):
        state[:] = law.initial_state(cfg)
        e1 = S / cfg.lam**2
        for k in range(2):
            law.step(p, state, Meas(k, k * Ts, e1, 0, 0, 0, e1, 0, 0, 0, 0, 0, 0, 0.0, 0.0), sig)
        Ks.append(sig[2])
        phis.append(sig[3])
    assert np.all(np.diff(Ks) >= -1e-9) and np.all(np.diff(phis) >= -1e-12)
    assert Ks[0] == pytest.approx(cfg.K_min) and phis[0] == pytest.approx(cfg.phi_min)
    assert Ks[-1] > 0.6 * cfg.K_max


def test_fuzzy_tuning_holds_a_disturbance_larger_than_K_min() -> None:
    """Design model, d = 1.5·K_min suddenly from 0.1 s: with K fixed at K_min the SMC cannot hold it and the
    error grows without bound; the fuzzy tuning raises K above |d| and holds a finite offset."""
    cfg = ft_mod.FuzzyTuningConfig()
    d = 1.5 * cfg.K_min

    def pert(t: float) -> float:
        return d if t >= 0.1 else 0.0

    tuned = run_on_design_model(ft_mod.FuzzyTuningSMC, cfg, Ts=1e-3, t_end=0.5, n_sub=10, perturbation=pert)
    fixed = run_on_design_model(SMC, SMCConfig(K=cfg.K_min, lam=cfg.lam, phi=cfg.phi_min), Ts=1e-3, t_end=0.5,
                                n_sub=10, perturbation=pert)
    assert tuned["K"][-1] > d and tuned["K"][0] == pytest.approx(cfg.K_min)
    assert abs(tuned.e1[-1]) < 0.5e-3 and abs(tuned.e1[-1] - tuned.e1[-50]) < 1e-9  # settled
    assert abs(fixed.e1[-1]) > 20 * abs(tuned.e1[-1])  # drifting away
