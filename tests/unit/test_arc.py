"""Adaptive robust control (law ``"arc"``, ``control/arc.py``): Yao's ARC on the design model (5).

Oracles, in order:

- the identities the design rests on, checked on the compiled ``step``: with the estimates at the design
  model, u_a is the SMC's equivalent control (12); the closed-loop error equation
  ż = φᵀθ̃ + b·(u_s1 + u_s2) with the regressor written out here independently; Yao's two conditions (i), (ii)
  on both robust terms, and (i) tight at its worst case; the discrete projection (inside the box, non-expansive);
- on the design model (5) as a plant (``tests/integration/test_user_plant.py``: ``test-reduced``) with every
  coefficient off-nominal within ±50 % and the 1 kN load: the estimates stay in their bounds under adaptation
  a thousand times too fast; the error converges (Yao's theorem, part B) where the same law with Γ = 0 keeps
  an offset; the guaranteed transient z² ≤ e^{−2k_s·t}·z(0)² + (ε/k_s)(1 − e^{−2k_s·t}) (part A) holds with
  Γ = 0 (the deterministic robust controller) and with adaptation;
- conformance, a scenario, a two-worker batch and a small Monte Carlo through the package's machinery.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ehservo.analysis.conformance import check_law, random_meas
from ehservo.analysis.metrics import recovery_time, scalar_metrics, steady_state_errors
from ehservo.config.fields import fields_of
from ehservo.control.arc import (
    ARC,
    D_HAT,
    KAPPA_TANH,
    QUADRATIC,
    TANH,
    TH_B,
    ARCConfig,
    adapt,
    project,
    robust_term,
)
from ehservo.control.base import LAWS, CompileContext
from ehservo.control.smc import sign_of, smc_law
from ehservo.errors import ConfigError
from ehservo.plant.design import control_gain, f_hat
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.scenario import load_scenario
from ehservo.study.montecarlo import CoefficientFactors, realise_coefficients

DESIGN = Symmetric.design_model(SymmetricParams.default())
TS = 1e-3
#: the simulated plant's coefficients relative to the design model's: (a1, a2, a3, b), all within ±50 %
FACTORS = CoefficientFactors(f_a1=1.3, f_a2=0.7, f_a3=1.4, f_b=1.35)
#: every adaptation gain off (the law is then a deterministic robust controller)
NO_ADAPTATION = {"gamma_a1": 0.0, "gamma_a2": 0.0, "gamma_a3": 0.0, "gamma_b": 0.0, "gamma_d": 0.0}
ESTIMATES = ("th_a1", "th_a2", "th_a3", "th_b")
INTEGRATION = Path(__file__).resolve().parents[1] / "integration"


def arc_sets(**gains: float | str) -> list[str]:
    return ['controller.laws=["arc"]', *(f"controller.arc.{k}={v}" for k, v in gains.items())]


def compiled(config: ARCConfig | None = None) -> tuple[ARCConfig, Any]:
    config = ARCConfig() if config is None else config
    return config, ARC.compile(config, CompileContext(design=DESIGN, Ts=TS, n_samples=1))


def signals(sig: np.ndarray) -> dict[str, float]:
    return {s.name: float(sig[i]) for i, s in enumerate(ARC.signals)}


# --------------------------------------------------------------------------------------
# registration, configuration, conformance
# --------------------------------------------------------------------------------------
def test_registered_as_arc() -> None:
    assert LAWS.get("arc", "controller.laws") is ARC
    assert ARC.boundary_layer(ARCConfig()) is None  # a robust feedback, no layer


@pytest.mark.parametrize("robust", ["quadratic", "tanh"])
def test_conformance(robust: str) -> None:
    check_law(ARC, ARCConfig(robust=robust)).raise_on_failure()


def test_tunable_gains_are_config_keys_with_defaults_inside_their_bounds() -> None:
    infos = {i.key: i for i in fields_of(ARCConfig)}
    config = ARCConfig()
    for key, (lo, hi, _log) in ARC.tunable.items():
        assert lo <= getattr(config, infos[key].name) <= hi, key


@pytest.mark.parametrize(("key", "value"), [("eps", "0"), ("k_s", "-1"), ("robust", "cubic"), ("gamma_d", "-5")])
def test_a_bad_value_names_its_key(key: str, value: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario("paper-nominal", arc_sets(**{key: value}))
    assert err.value.key == f"controller.arc.{key}"


def test_an_uncertainty_of_one_is_refused() -> None:
    """b_min = (1 − δ)·g would be 0 and u_s divides by it."""
    with pytest.raises(ConfigError) as err:
        ARC.compile(ARCConfig(), CompileContext(design=dataclasses.replace(DESIGN, uncertainty=1.0), Ts=TS,
                                                n_samples=1))
    assert err.value.key == "design.uncertainty"


# --------------------------------------------------------------------------------------
# the identities of the design (compiled step, random measurements)
# --------------------------------------------------------------------------------------
def test_with_the_estimates_at_the_design_model_u_a_is_the_smc_equivalent_control() -> None:
    config, p = compiled()
    sig = np.zeros(len(ARC.signals))
    for m in random_meas(np.random.default_rng(1), 50):
        m = m._replace(u_prev=1.0)
        ARC.step(p, ARC.initial_state(config), m, sig)
        u_eq, _, S, b_hat = smc_law(m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, 1.0, 0.0, config.lam, 1.0, 0,
                                    1.0, DESIGN.vector())
        s = signals(sig)
        assert s["u_a"] == pytest.approx(u_eq, rel=1e-12, abs=1e-15)
        assert s["S"] == pytest.approx(S, rel=1e-12, abs=1e-12)
        assert s["b_hat"] == pytest.approx(b_hat, rel=1e-12)


def test_error_equation() -> None:
    """ż = φᵀθ̃ + b·(u_s1 + u_s2) on a plant (5) with coefficients θ·(design) and disturbance d, at random states
    and random estimates θ̂ in the box; ż is computed from the true model, φ = (−a1ⁿx, −a2ⁿẋ, −a3ⁿẍ, g·u_a, 1)."""
    config, p = compiled()
    rng = np.random.default_rng(2)
    dn = DESIGN.vector()
    lam = config.lam
    n_checked = 0
    for m in random_meas(rng, 200):
        theta = rng.uniform(0.5, 1.5, 4)
        d_true = rng.uniform(-config.d_max, config.d_max)
        est = np.concatenate([rng.uniform(0.5, 1.5, 4), [rng.uniform(-config.d_max, config.d_max)]])
        m = m._replace(u_prev=1.0)
        sig = np.zeros(len(ARC.signals))
        u = ARC.step(p, est.copy(), m, sig)
        if sign_of(u) != 1.0:  # the plant's b uses sgn(u); the law assumed sgn(u_prev) = +1
            continue
        n_checked += 1
        s = signals(sig)
        true = dataclasses.replace(DESIGN, a1=theta[0] * DESIGN.a1, a2=theta[1] * DESIGN.a2, a3=theta[2] * DESIGN.a3,
                                   b_gain=theta[3] * DESIGN.b_gain)
        tv = true.vector()
        b_true = control_gain(m.p_L, 1.0, tv)
        jerk = f_hat(m.x, m.v, m.a, tv) + b_true * u + d_true
        z_dot = jerk - m.j_d + 2.0 * lam * m.e3 + lam * lam * m.e2
        g = control_gain(m.p_L, 1.0, dn)
        regressor = np.array([-DESIGN.a1 * m.x, -DESIGN.a2 * m.v, -DESIGN.a3 * m.a, g * s["u_a"], 1.0])
        theta_tilde = np.concatenate([theta, [d_true]]) - est
        rhs = regressor @ theta_tilde + b_true * (s["u_s1"] + s["u_s2"])
        scale = np.abs(regressor * theta_tilde).sum() + abs(b_true * u) + abs(z_dot)
        assert z_dot == pytest.approx(rhs, abs=1e-11 * scale)
    assert n_checked > 50


@pytest.mark.parametrize("kind", [QUADRATIC, TANH])
def test_robust_term_meets_yaos_conditions(kind: int) -> None:
    """(i) z·(b·u_s2 + Δ) ≤ ε for every |Δ| ≤ h and b ≥ b_min; (ii) z·b·u_s2 ≤ 0."""
    rng = np.random.default_rng(3)
    for _ in range(20000):
        h = 10.0 ** rng.uniform(2, 6)
        eps = 10.0 ** rng.uniform(3, 9)
        b_min = 10.0 ** rng.uniform(3, 5)
        b = b_min * rng.uniform(1.0, 3.0)
        z = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-4, 4) * eps / h
        worst = h * math.copysign(1.0, z)  # the Δ that makes (i) hardest
        u_s2 = robust_term(z, h, eps, b_min, kind)
        assert z * b * u_s2 <= 0.0
        assert z * (b * u_s2 + worst) <= eps * (1.0 + 1e-12)


def test_condition_i_is_tight_for_the_quadratic_term() -> None:
    """At b = b_min and z = 2ε/h the bound −h²z²/(4ε) + h|z| ≤ ε is attained: ε is the exact worst case."""
    h, eps, b_min = 5e4, 2e7, 3e4
    z = 2.0 * eps / h
    assert z * (b_min * robust_term(z, h, eps, b_min, QUADRATIC) + h) == pytest.approx(eps, rel=1e-12)
    z_t = np.linspace(0.01, 10.0, 20001) * eps / h  # tanh: Polycarpou & Ioannou's κ makes the maximum ≤ ε
    worst = np.max(z_t * (b_min * np.array([robust_term(zz, h, eps, b_min, TANH) for zz in z_t]) + h))
    assert 0.99 * eps < worst <= eps
    assert KAPPA_TANH == pytest.approx(0.2785)


def test_discrete_projection_keeps_the_estimate_in_its_box_and_is_non_expansive() -> None:
    rng = np.random.default_rng(4)
    lo, hi = 0.5, 1.5
    for _ in range(20000):
        th_hat = rng.choice([lo, hi, rng.uniform(lo, hi)])
        th = rng.uniform(lo, hi)  # any true value inside the bounds
        rate = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-3, 4)
        new = adapt(th_hat, rate, lo, hi, TS)
        assert lo <= new <= hi
        assert abs(new - th) <= abs(th_hat + TS * rate - th) + 1e-15
        if lo < th_hat + TS * rate < hi:
            assert new == th_hat + TS * rate  # inside: plain explicit Euler
    assert project(hi, 1.0, lo, hi) == 0.0 and project(hi, -1.0, lo, hi) == -1.0
    assert project(lo, -1.0, lo, hi) == 0.0 and project(lo, 1.0, lo, hi) == 1.0


def test_the_state_starts_at_the_design_model() -> None:
    state = ARC.initial_state(ARCConfig())
    assert state.tolist() == [1.0, 1.0, 1.0, 1.0, 0.0]
    _, p = compiled()
    assert p.th_min[TH_B] == 1.0 - DESIGN.uncertainty and p.th_max[TH_B] == 1.0 + DESIGN.uncertainty
    assert (p.th_min[D_HAT], p.th_max[D_HAT]) == (-ARCConfig().d_max, ARCConfig().d_max)


# --------------------------------------------------------------------------------------
# on the design model (5) as a plant, coefficients off-nominal, 1 kN load from 0.7 s
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reduced_sets() -> list[str]:
    """Overrides making paper-disturbance run on model (5) itself with the coefficients FACTORS × nominal."""
    if str(INTEGRATION) not in sys.path:
        sys.path.insert(0, str(INTEGRATION))
    importlib.import_module("test_user_plant")  # registers "test-reduced": the design model (5) as a plant
    values = realise_coefficients(SymmetricParams.default(), FACTORS, Symmetric)
    sets = ["plant.model=test-reduced", "design.model=symmetric", *(f"plant.{k}={v!r}" for k, v in values.items())]
    sc = load_scenario("paper-disturbance", sets)
    plant, design = sc.plant_model.design_model(sc.plant), sc.design_model.design_model(sc.design)
    ratios = (plant.a1 / design.a1, plant.a2 / design.a2, plant.a3 / design.a3, float(plant.b(0.0) / design.b(0.0)))
    assert ratios == pytest.approx(dataclasses.astuple(FACTORS), rel=1e-9)
    return sets


def run_reduced(sets: list[str], *extra: str) -> Any:
    r = load_scenario("paper-disturbance", [*sets, *extra]).run()
    assert r.ok, r.message
    return r


def test_estimates_stay_within_their_bounds_under_hard_adaptation(reduced_sets: list[str]) -> None:
    """Γ a thousand times the defaults: every estimate runs into both of its bounds, and none ever leaves them."""
    cfg = ARCConfig()
    hard = {k: 1000.0 * v for k, v in zip(NO_ADAPTATION, cfg.gammas(), strict=True)}
    r = run_reduced(reduced_sets, *arc_sets(**hard))
    delta = DESIGN.uncertainty
    for name in ESTIMATES:
        th = r[name]
        assert np.all((th >= 1.0 - delta) & (th <= 1.0 + delta)), name
        assert th.min() == 1.0 - delta and th.max() == 1.0 + delta, name  # the projection was active
    assert np.all(np.abs(r["d_hat"]) <= cfg.d_max)
    assert np.abs(r["d_hat"]).max() == cfg.d_max


def test_adaptation_makes_the_error_converge_where_gamma_zero_keeps_an_offset(reduced_sets: list[str]) -> None:
    """Yao's theorem B: constant d (−7.1e3 m/s³ on this plant) and θ in the box ⇒ z → 0. Measured over the
    last 0.3 s (at rest at 0 after the return move): ARC 14 nm, the same law with Γ = 0 0.83 mm."""
    arc = run_reduced(reduced_sets, *arc_sets())
    drc = run_reduced(reduced_sets, *arc_sets(**NO_ADAPTATION))
    last = arc.t >= arc.t[-1] - 0.3
    e_arc = np.abs(arc["x"] - arc["x_ref"])[last].max()
    e_drc = np.abs(drc["x"] - drc["x_ref"])[last].max()
    assert e_arc < 0.1e-6
    assert e_drc > 0.5e-3
    assert np.abs(arc["S"][last]).max() < 0.01 * np.abs(drc["S"][last]).max()
    for name in ESTIMATES:  # Γ = 0: nothing moves
        assert np.all(drc[name] == 1.0)
    assert np.all(drc["d_hat"] == 0.0)


@pytest.mark.parametrize("eps", [2e6, 2e7])
@pytest.mark.parametrize("adaptation", ["off", "default"])
def test_guaranteed_transient(reduced_sets: list[str], eps: float, adaptation: str) -> None:
    """Yao's theorem A, z(t)² ≤ e^{−2k_s·t}·z(0)² + (ε/k_s)(1 − e^{−2k_s·t}), from a 10 mm initial error
    (z(0) = λ²·0.01 = 400 m/s²), sampled at 0.1 ms so the continuous-time bound applies. Measured: the
    largest |z|/bound is 0.95 (ε = 2e6) and 0.97 (ε = 2e7), just after the start."""
    cfg = ARCConfig()
    gains: dict[str, float] = {"eps": eps, **(NO_ADAPTATION if adaptation == "off" else {})}
    r = run_reduced(reduced_sets, *arc_sets(**gains), "controller.Ts=1e-4", "sim.h=1e-5", "sim.x0=0.01")
    z, t = r["S"], r.t
    assert z[0] == pytest.approx(cfg.lam**2 * 0.01)
    decay = np.exp(-2.0 * cfg.k_s * t)
    bound = np.sqrt(decay * z[0] ** 2 + eps / cfg.k_s * (1.0 - decay))
    assert np.all(np.abs(z) <= bound)
    assert np.abs(z[t > 0.1]).max() < math.sqrt(eps / cfg.k_s)  # past the initial error: inside √(ε/k_s)


# --------------------------------------------------------------------------------------
# the paper plant: scenario, batch, Monte Carlo
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def disturbed() -> Any:
    return load_scenario("paper-disturbance", arc_sets()).run()


def test_paper_disturbance(disturbed: Any) -> None:
    """Measured with the defaults (docs/controllers.md): max |e1| 30 µm before the step, peak 150 µm after it,
    recovered in 0.053 s, steady state < 1 nm; bounds with ~30 % margin. The paper's SMC + fuzzy PI: 277 µm,
    677 µm and 0.207 s."""
    r = disturbed
    assert r.ok, r.message
    assert {s.name for s in ARC.signals} <= set(r.signals)
    e = np.abs(r["x"] - r["x_ref"])
    onset = int(np.flatnonzero(r["F_ext"] > 0)[0])
    assert e[:onset].max() < 40e-6
    rec = recovery_time(r)
    assert rec is not None and rec["peak_abs_e1"] < 0.2e-3
    assert scalar_metrics(r, r.scenario.context())["recovery_time"] < 0.07
    assert steady_state_errors(r)[-1]["max_abs_e1"] < 1e-9
    # d̂ takes up the load: at the 50 mm hold, d of (5) is −(a3/m)·F for the 1 kN plus a static friction of at
    # most F_s either way (measured: d̂ = −5.32e3 m/s³, i.e. 1044 N)
    hold = (r.t > 1.0) & (r.t < 1.5)
    F_s = SymmetricParams.default()["F_s"]
    d_lo, d_hi = (float(DESIGN.disturbance(1000.0 + s * F_s, 0.0)) for s in (1.0, -1.0))
    assert np.all((r["d_hat"][hold] > d_lo) & (r["d_hat"][hold] < d_hi))


def test_runs_in_a_two_worker_batch_equal_to_single_runs() -> None:
    from ehservo.study.runner import run_batch

    base = load_scenario("paper-disturbance", ["sim.t_end=1.2", 'controller.laws=["arc"]'])
    variants: list[dict[str, Any]] = [{}, {"controller.arc.gamma_d": 4e4}]
    table = run_batch(base, variants, workers=2)
    assert list(table["status"]) == ["completed"] * len(variants)
    for i, ov in enumerate(variants):
        r = base.with_overrides(ov).run()
        assert table["rms_e1"][i] == pytest.approx(scalar_metrics(r, r.scenario.context())["rms_e1"], rel=1e-12)


def test_small_monte_carlo_passes() -> None:
    """±50 % coefficient draws (the paper's uncertainty): every one of these completes and keeps the steady-state
    and recovery claims (the 200-draw study is in docs/controllers.md)."""
    from ehservo.study.montecarlo import MonteCarloConfig, run_montecarlo

    table = run_montecarlo(MonteCarloConfig("paper-disturbance", n=4, seed=2024, sets=tuple(arc_sets())), workers=1)
    assert list(table["status"]) == ["completed"] * 4
    assert np.all(np.asarray(table["pass"], float) == 1.0)
    assert np.all(np.asarray(table["rms_e1"], float) < 50e-6)
