"""The single-rod (differential) cylinder plant model: parameters, closed-form checks, the paper's runs on it.

Checks (docs/single-rod-and-identification.md):

- with α = 1, equal dead volumes and matching parameters it is the symmetric plant: the paper's
  runs agree in x to far below 1e-9 m, and so do the design models;
- the steady velocity per direction equals the closed form of a differential cylinder on a
  4-way valve (with friction and an external force);
- the hydraulic natural frequency linearised from the model equals
  ω_h² = β_e·(A_A²/V_A + A_B²/V_B)/m at every position (plus k/m with a spring);
- a blocked piston's chamber pressures rise and fall as the orifice law integrates in closed form;
- chamber pressures stay above the cavitation pressure in a saturating open-loop reversal;
- the paper's SMC+FB, designed on the single-rod design model, tracks the paper's moves.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.optimize import brentq

import ehservo.plant.single_rod as sr
from ehservo.config.fields import fields_of
from ehservo.errors import ConfigError
from ehservo.plant.base import PLANTS
from ehservo.plant.friction import steady_state_friction
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.scenario import load_scenario
from ehservo.sim import integrators
from ehservo.sim.stability import check_step, max_stable_step

P_T = 1e5  # Pa: tank pressure of the matching set (the symmetric plant's pressures are above tank)


def matching_set() -> dict[str, Any]:
    """Single-rod parameters that make it the paper's symmetric plant (α = 1, V_A = V_B = V_t/2)."""
    sym = SymmetricParams.default()
    dead = sym["V_t"] / 2 - sym["A"] * sym["x_stop"]  # 2e-9 m^3: V_t is slightly more than the stroke volume
    out: dict[str, Any] = {
        "valve_data": "geometry", "relief": "none", "cavitation": "floor", "volumes": "constant", "alpha": 1.0,
        "P_s": sym["P_s"] + P_T, "p_T": P_T, "p_vap": 0.0, "C_i": sym["C_tp"], "C_eA": 0.0, "C_eB": 0.0,
        "C_vl": 0.0, "x_ul": 0.0, "dp_lam": sym["dp_lam"] / 2, "V_A0": dead, "V_B0": dead,
    }
    for s in ("A", "beta_e", "m", "k", "x_stop", "k_stop", "c_stop", "rho", "k_v", "omega_v", "xi_v", "C_d", "w",
              "xv_rate_max", "xv_max", "u_max", "friction_model", "F_s", "F_c", "sigma_0", "sigma_1", "sigma_2",
              "v_s", "v_eps"):
        out[s] = sym[s]
    return out


def _plant(**overrides: Any) -> sr.SingleRodParams:
    return sr.SingleRodParams.default().with_overrides(overrides)  # type: ignore[return-value]


# -- parameters ----------------------------------------------------------------------------
def test_registered_and_documented() -> None:
    assert PLANTS.get("single-rod", "plant.model") is sr.SingleRod
    p = sr.SingleRodParams.default()
    for row in p.describe():
        assert row["unit"] and row["range"] and row["source"] and row["doc"], row
    names = [s.name for s in sr.SingleRod.outputs]
    assert names == ["x", "v", "a", "p_L", "p_A", "p_B", "F_f"]


def test_class_defaults_are_the_example_rig_where_the_groups_are_ours() -> None:
    """The single-rod's own groups default to the example file's values (ValveParams keeps the paper's)."""
    file_set, field_set = sr.SingleRodParams.default(), sr.SingleRodParams()
    own = [i.key for g in ("supply", "valve_data", "cylinder", "initial") for i in fields_of(sr.GROUPS[g])]
    assert {s: file_set[s] for s in own} == {s: field_set[s] for s in own}


def test_datasheet_valve_is_the_geometry_valve_it_derives() -> None:
    ds = _plant()
    w, omega_v = ds.effective_valve()
    # Q_N through one edge at full opening and dp_N
    q = ds["C_d"] * w * ds["xv_max"] * math.sqrt(2 * ds["dp_N"] / ds["rho"])
    assert q == pytest.approx(ds["Q_N"], rel=1e-12)
    assert omega_v == pytest.approx(2 * math.pi * ds["f_90"], rel=1e-15)
    geo = ds.with_overrides({"valve_data": "geometry", "w": w, "omega_v": omega_v})
    assert geo.vector() == ds.vector()._replace(valve_data=geo.vector().valve_data)
    # the second-order spool has -90 deg at omega_v, whatever the damping
    s = 1j * omega_v
    assert np.angle(omega_v**2 / (s**2 + 2 * ds["xi_v"] * omega_v * s + omega_v**2), deg=True) == pytest.approx(-90)
    assert {"w", "omega_v", "C_d", "rho"} <= set(ds.unused())
    assert {"Q_N", "dp_N", "f_90"} <= set(geo.unused())


@pytest.mark.parametrize(
    "overrides,key",
    [
        ({"p_relief": 9e6}, "plant.p_relief"),
        ({"p_T": 2e7}, "plant.p_T"),
        ({"p_vap": 2e5}, "plant.p_vap"),
        ({"x_design": 0.2}, "plant.x_design"),
        ({"alpha": 1.5}, "plant.alpha"),
        ({"F_s": 100.0}, "plant.F_s"),
    ],
)
def test_cross_checks_name_the_key(overrides: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError) as err:
        _plant(**overrides)
    assert err.value.key == key


def test_rest_pressures_balance_the_spring() -> None:
    p = _plant()
    for x0 in (-0.05, 0.0, 0.07):
        y = sr.SingleRod.initial_state(p, x0)
        p_a, p_b = y[2], y[3]
        force = p["A"] * (p_a - p["alpha"] * p_b - (1 - p["alpha"]) * p["p_atm"])
        assert force == pytest.approx(p["k"] * x0, abs=1e-6)
        assert p_a + p_b == pytest.approx(p["P_s"] + p["p_T"], rel=1e-14)
    given = sr.SingleRod.initial_state(p.with_overrides({"p_A0": 4e6, "p_B0": 5e6}), 0.0)
    assert (given[2], given[3]) == (4e6, 5e6)


def test_default_rig_is_stable_at_the_paper_step_and_names_the_limiting_mode() -> None:
    v = _plant().vector()
    rk4 = integrators.get("rk4")
    check_step(sr.SingleRod, v, 1e-4, rk4)
    h_max, mode = max_stable_step(sr.SingleRod, v, rk4)
    assert mode == "cavitation" and 1e-4 < h_max < 2e-4
    with pytest.raises(ConfigError, match="cavitation mode"):
        check_step(sr.SingleRod, v, 2e-4, rk4)
    # without the smooth band the limit is the orifice mode (far above the paper's step)
    assert max_stable_step(sr.SingleRod, _plant(cavitation="floor").vector(), rk4)[0] > 4e-4


# -- alpha = 1: the symmetric plant --------------------------------------------------------
def test_matching_design_model_is_the_symmetric_one() -> None:
    mine = sr.SingleRod.design_model(_plant(**matching_set()))
    paper = Symmetric.design_model(SymmetricParams.default())
    for name in ("a1", "a2", "a3", "m", "k", "A", "b_gain", "rho", "P_s", "dp_lam", "u_max", "omega_h", "q_per_volt"):
        assert getattr(mine, name) == pytest.approx(getattr(paper, name), rel=1e-12), name


@pytest.mark.parametrize("name", ["paper-nominal", "paper-disturbance"])
@pytest.mark.parametrize("ctype", ["smc", "smc+fuzzy"])
def test_alpha_one_equals_the_symmetric_plant_over_the_paper_runs(name: str, ctype: str) -> None:
    paper = load_scenario(name, [f"controller.type={ctype}"]).run()
    sc = load_scenario(name, [f"controller.type={ctype}", "plant.model=single-rod", "design.follows_plant=true"])
    mine = sc.with_overrides({f"plant.{k}": v for k, v in matching_set().items()}).run()
    assert paper.ok and mine.ok
    assert np.max(np.abs(mine["x"] - paper["x"])) <= 1e-12  # measured <= 1e-16 m; the issue asks 1e-9
    assert np.max(np.abs(mine["p_L"] - paper["p_L"])) <= 1e-6 * paper.scenario.plant["P_s"]
    assert np.max(np.abs(mine["u"] - paper["u"])) <= 1e-9


# -- closed forms --------------------------------------------------------------------------
def _steady_velocity(p: Any, fp: Any, u: float, F_ext: float) -> float:
    """Steady piston velocity [m/s] of the differential cylinder at valve voltage u, external force F_ext.

    Extending: A·v = K·o·√(P_s − p_A), α·A·v = K·o·√(p_B − p_T) and the force balance
    A·(p_A − α·p_B − (1 − α)·p_atm) = F_f(v) + F_ext give (A·v/(K·o))²·(1 + α³) =
    P_s − α·p_T − (1 − α)·p_atm − (F_f + F_ext)/A; retracting, the roles of the edges swap:
    (A·|v|/(K·o))²·(1 + α³) = α·P_s − p_T + (1 − α)·p_atm − (|F_f| − F_ext)/A.
    """
    a, area = p.alpha, p.A
    ko = p.C_d * p.w * math.sqrt(2 / p.rho) * abs(p.k_v * u)

    def gap(speed: float) -> float:
        friction = abs(float(steady_state_friction(speed, fp)))
        if u > 0:
            q2 = (p.P_s - a * p.p_T - (1 - a) * p.p_atm - (friction + F_ext) / area) / (1 + a**3)
        else:
            q2 = (a * p.P_s - p.p_T + (1 - a) * p.p_atm - (friction - F_ext) / area) / (1 + a**3)
        return speed - ko / area * math.sqrt(q2)

    return math.copysign(brentq(gap, 1e-6, 5.0, xtol=1e-15, rtol=1e-15), u)


@pytest.mark.parametrize("u,F_ext", [(1.0, 0.0), (-1.0, 0.0), (1.0, 500.0), (-1.0, -500.0)])
def test_steady_velocity_per_direction_matches_the_closed_form(u: float, F_ext: float) -> None:
    sets = ["plant.k=0", "plant.C_i=0", "plant.C_vl=0", "controller.open-loop.signal=step",
            f"controller.open-loop.bias={u}", "controller.open-loop.amp=0", "sim.t_end=1.0"]
    if F_ext:
        sets += ["disturbance.type=step", "disturbance.t0=0", f"disturbance.F={F_ext}"]
    sc = load_scenario("ident-steps", sets)
    r = sc.run()
    expected = _steady_velocity(sc.plant.vector(), sc.plant.friction, u, F_ext)
    assert r["v"][-1] == pytest.approx(expected, rel=1e-6)  # measured <= 1.4e-8
    assert np.ptp(r["v"][-50:]) < 1e-6 * abs(expected)  # steady


def test_retraction_is_slower_than_extension_by_the_area_ratio() -> None:
    """No load, no friction: |v_ret|/v_ext = √((α·P_s − p_T + (1−α)p_atm)/(P_s − α·p_T − (1−α)p_atm)) ≈ √α."""
    p = _plant(F_s=0.0, F_c=0.0, sigma_2=0.0).vector()
    fp = _plant(F_s=0.0, F_c=0.0, sigma_2=0.0).friction
    ratio = -_steady_velocity(p, fp, -1.0, 0.0) / _steady_velocity(p, fp, 1.0, 0.0)
    e, r = sr.steady_velocity_factors(p)
    assert ratio == pytest.approx(math.sqrt((r + (1 - p.alpha) * p.p_atm) / (e - (1 - p.alpha) * p.p_atm)), rel=1e-9)
    assert ratio == pytest.approx(math.sqrt(p.alpha), rel=0.02)


def _jacobian(p: Any, y0: np.ndarray) -> np.ndarray:
    scales = sr.SingleRod.state_scales()
    J = np.zeros((y0.size, y0.size))
    for j in range(y0.size):
        h = 1e-10 * max(abs(y0[j]), scales[j])
        yp, ym = y0.copy(), y0.copy()
        yp[j] += h
        ym[j] -= h
        up, down = sr.derivatives(tuple(yp), 0.0, 0.0, p), sr.derivatives(tuple(ym), 0.0, 0.0, p)
        J[:, j] = (np.array(up) - np.array(down)) / (2 * h)
    return J


@pytest.mark.parametrize("k", [0.0, 16010.0])
def test_hydraulic_frequency_linearised_from_the_model_matches_the_closed_form(k: float) -> None:
    """At rest, valve closed, no leakage or friction: the (x, v, p_A, p_B) block has eigenvalues ±j·ω with
    ω² = β_e·(A_A²/V_A(x) + A_B²/V_B(x))/m + k/m."""
    params = _plant(friction_model="static", F_s=0.0, F_c=0.0, sigma_2=0.0, C_i=0.0, C_vl=0.0, k=k)
    p = params.vector()
    freqs = []
    for x in (-0.09, -0.05, 0.0, 0.05, 0.09):
        ev = np.linalg.eigvals(_jacobian(p, sr.SingleRod.initial_state(params, x))[:4, :4])
        omega = float(np.max(np.abs(ev.imag)))
        v_a = p.V_A0 + p.A * (p.x_stop + x)
        v_b = p.V_B0 + p.alpha * p.A * (p.x_stop - x)
        closed = math.sqrt((p.beta_e * (p.A**2 / v_a + (p.alpha * p.A) ** 2 / v_b) + k) / p.m)
        assert omega == pytest.approx(closed, rel=1e-7), x  # measured <= 1e-10
        assert np.max(np.abs(ev.real)) < 1e-6 * omega
        freqs.append(omega)
        if k == 0.0:
            assert sr.hydraulic_frequency(p, x) == pytest.approx(closed, rel=1e-14)
    assert freqs[0] > freqs[2] and freqs[4] > freqs[3]  # highest near the ends, lowest off-centre
    # the minimum lies where V_B/V_A = α^(3/2) (d/dx of A_A²/V_A + A_B²/V_B = 0)
    xs = np.linspace(-0.1, 0.1, 20001)
    x_min = xs[np.argmin([sr.hydraulic_frequency(p, x) for x in xs])]
    v_a, v_b = p.V_A0 + p.A * (p.x_stop + x_min), p.V_B0 + p.alpha * p.A * (p.x_stop - x_min)
    assert v_b / v_a == pytest.approx(p.alpha**1.5, rel=1e-3)


def test_design_model_omega_h_is_that_of_the_design_position() -> None:
    for x in (0.0, 0.04):
        params = _plant(x_design=x)
        assert sr.SingleRod.design_model(params).omega_h == pytest.approx(
            sr.hydraulic_frequency(params.vector(), x), rel=1e-14)


def test_blocked_piston_pressure_rate_is_the_orifice_flow_over_the_compliance() -> None:
    params = _plant(C_i=0.0, C_vl=0.0)
    p = params.vector()
    x_v, p_a, p_b = 2e-4, 4e6, 6e6
    for sign in (1.0, -1.0):
        y = (0.02, 0.0, p_a, p_b, 0.0, sign * x_v, 0.0)
        _, _, dpa, dpb, _, _, _ = sr.derivatives(y, 0.0, 0.0, p)
        v_a = p.V_A0 + p.A * (p.x_stop + 0.02)
        v_b = p.V_B0 + p.alpha * p.A * (p.x_stop - 0.02)
        kq = p.C_d * p.w * x_v * math.sqrt(2 / p.rho)
        if sign > 0:  # P->A and B->T
            assert dpa == pytest.approx(p.beta_e / v_a * kq * math.sqrt(p.P_s - p_a), rel=1e-12)
            assert dpb == pytest.approx(-p.beta_e / v_b * kq * math.sqrt(p_b - p.p_T), rel=1e-12)
        else:  # A->T and P->B
            assert dpa == pytest.approx(-p.beta_e / v_a * kq * math.sqrt(p_a - p.p_T), rel=1e-12)
            assert dpb == pytest.approx(p.beta_e / v_b * kq * math.sqrt(p.P_s - p_b), rel=1e-12)


def test_blocked_piston_pressures_follow_the_integrated_orifice_law() -> None:
    """A held piston (m = 1e12 kg) and a constant opening o: with s = √(P_s − p_A), ds/dt = −β_e·K·o/(2·V_A),
    so p_A(t) = P_s − (s(t1) − β_e·K·o·(t − t1)/(2·V_A))² once the spool has settled; p_B falls likewise
    towards p_T. Compared while every edge is turbulent and p_B is above the cavitation band."""
    u = 0.2  # V: 2 % opening, the spool settles within 15 ms (no rate limit), p_A reaches P_s in ~0.2 s
    sc = load_scenario("ident-steps", ["plant.m=1e12", "plant.C_i=0", "plant.C_vl=0", f"controller.open-loop.bias={u}",
                                       "controller.open-loop.amp=0", "sim.t_end=0.3"])
    r = sc.run()
    p = sc.plant.vector()
    assert np.max(np.abs(r["x"])) < 1e-9
    kq = p.C_d * p.w * p.k_v * u * math.sqrt(2 / p.rho)
    v_a, v_b = p.V_A0 + p.A * p.x_stop, p.V_B0 + p.alpha * p.A * p.x_stop
    i1 = int(np.searchsorted(r.t, 0.015))
    t = r.t[i1:] - r.t[i1]
    s_a = math.sqrt(p.P_s - r["p_A"][i1]) - p.beta_e * kq * t / (2 * v_a)
    s_b = math.sqrt(r["p_B"][i1] - p.p_T) - p.beta_e * kq * t / (2 * v_b)
    keep = (s_a > 0) & (s_b > 0) & (s_a**2 > p.dp_lam) & (s_b**2 > max(p.dp_lam, p.p_vap + p.dp_cav - p.p_T))
    assert keep.sum() > 50
    np.testing.assert_allclose(r["p_A"][i1:][keep], (p.P_s - s_a**2)[keep], rtol=1e-6)
    np.testing.assert_allclose(r["p_B"][i1:][keep], (p.p_T + s_b**2)[keep], rtol=1e-6)
    assert p.P_s - p.dp_lam < r["p_A"][-1] < p.P_s  # then it approaches the supply pressure (laminar edge)


# -- physical pressures ----------------------------------------------------------------------
@pytest.mark.parametrize("extra", [[], ["plant.cavitation=floor"], ["sim.h=1e-4"], ["plant.relief=none"]])
def test_no_chamber_pressure_below_the_cavitation_pressure_in_a_saturating_reversal(extra: list[str]) -> None:
    """+10 V for 0.12 s, then -10 V: a 100 kg load overruns the reversed valve and chamber A cavitates."""
    sc = load_scenario("ident-steps", ["controller.open-loop.bias=10", "controller.open-loop.amp=-20",
                                       "controller.open-loop.t0=0.12", "sim.t_end=0.6", "plant.m=100", *extra])
    r = sc.run()
    p_vap = sc.plant["p_vap"]
    assert r.ok
    assert min(r["p_A"].min(), r["p_B"].min()) >= p_vap
    assert r["p_A"].min() < p_vap + 1e3  # the limit was reached, so this tested something
    assert np.all(np.abs(r["x"]) <= sc.plant["x_stop"] * 1.01)
    # the relief valve returns flow above p_relief instead of to an ideal supply
    assert r["p_B"].max() < 1.25 * sc.plant["P_s"]


# -- the paper's controllers on the single-rod rig ------------------------------------------
@pytest.mark.parametrize("name", ["paper-nominal", "paper-disturbance"])
def test_paper_smc_fb_tracks_on_the_single_rod_design_model(name: str) -> None:
    sc = load_scenario(name, ["plant.model=single-rod"])
    assert sc.design_model is sr.SingleRod  # designed on the single-rod design model (5)
    r = sc.run()
    assert r.ok
    e = np.abs(r["x"] - r["x_ref"])
    hold = (r.t > 1.2) & (r.t < 1.5)
    assert np.max(e) < 3e-3  # measured 2.3 mm (nominal), 1.4 mm (disturbed): at the move's start
    assert np.max(e[hold]) < 10e-6  # measured 2.6 um, 4.2 um
    assert np.max(np.abs(r["u"])) < 0.5 * sc.plant["u_max"]
    assert min(r["p_A"].min(), r["p_B"].min()) > 10e5
