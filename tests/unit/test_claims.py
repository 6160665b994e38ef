"""Tests of ehservo.analysis.claims on made-up signals: each claim's pass rule, identity and failure modes.

Results are built from numpy signals on the paper's scenarios (no simulation), so each
claim can be pushed just over and just under its threshold.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from ehservo.analysis import claims as C
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario, load_scenario
from ehservo.sim.result import Result, Status

DT = 1e-3  # s
T = np.round(np.arange(0.0, 2.5 + DT / 2, DT), 12)
ONSET = 0.7  # s: the paper's step load
UNITS = {"t": "s", "x_ref": "m", "v_ref": "m/s", "a_ref": "m/s^2", "x": "m", "S": "m/s^2", "F_ext": "N", "u": "V"}


@functools.cache
def _scenario(name: str, ctype: str, phi: float = 3.5) -> Scenario:
    sc = load_scenario(name)
    return sc.with_overrides({"controller.type": ctype, "controller.smc.phi": phi})


def _rest(t: np.ndarray) -> np.ndarray:
    """True in the rest windows of the paper's reference (0.5-1.5 s, after 2.0 s)."""
    return ((t >= 0.5) & (t <= 1.5)) | (t >= 2.0)


def _result(
    ctype: str,
    e1: float | np.ndarray = 0.0,
    *,
    name: str = C.NOMINAL,
    S: float | np.ndarray = 0.0,
    phi: float = 3.5,
    status: Status = Status.COMPLETED,
    scenario: bool = True,
) -> Result:
    sc = _scenario(name, ctype, phi)
    ref = np.asarray(sc.reference.evaluate(T), float)
    F = sc.disturbance.force(T)
    signals = {
        "t": T, "x_ref": ref[0], "v_ref": ref[1], "a_ref": ref[2], "x": ref[0] + np.broadcast_to(e1, T.shape),
        "S": np.broadcast_to(np.asarray(S, float), T.shape).copy(), "F_ext": np.asarray(F, float), "u": 0.0 * T,
    }
    message = "completed" if status is Status.COMPLETED else "diverged at t = 1 s"
    r = Result.create(signals, UNITS, sc, status, message)
    return r if scenario else Result(signals=r.signals, units=r.units, meta=r.meta)


def _pair(e_smc: float | np.ndarray, e_fb: float | np.ndarray, **kw: object) -> tuple[Result, Result]:
    return _result(C.SMC, e_smc, **kw), _result(C.SMC_FB, e_fb, **kw)  # type: ignore[arg-type]


# -- claim 1 ----------------------------------------------------------------------------------
@pytest.mark.parametrize(("e_fb", "passes"), [(1.0e-4 / 4.1, True), (1.0e-4 / 3.9, False)])
def test_claim_1_needs_a_factor_above_4_in_every_rest_window(e_fb: float, passes: bool) -> None:
    c = C.claim_1(*_pair(1.0e-4, e_fb))
    assert c["pass"] is passes
    assert len(c["measured"]["ratio"]) == 2
    assert c["measured"]["ratio"][0] == pytest.approx(1.0e-4 / e_fb)


def test_claim_1_reports_both_errors_in_readable_units() -> None:
    c = C.claim_1(*_pair(1.5e-4, 3e-9))
    assert "0.15 mm" in c["summary"] and "3 nm" in c["summary"]


# -- claim 2 ----------------------------------------------------------------------------------
def _overshoot_after_first_move(size: float) -> np.ndarray:
    """e1 that overshoots the first move's target (50 mm, upwards) by ``size`` during the following rest."""
    return np.where((T > 0.6) & (T < 0.8), size, 0.0)


@pytest.mark.parametrize(("smc_over", "passes"), [(0.5e-9, True), (2e-9, False)])
def test_claim_2_tolerates_overshoots_below_1_nm(smc_over: float, passes: bool) -> None:
    c = C.claim_2(*_pair(_overshoot_after_first_move(smc_over), _overshoot_after_first_move(3e-7)))
    assert c["pass"] is passes
    assert c["measured"]["smc_overshoot_m"][0] == pytest.approx(smc_over, rel=1e-6)
    assert "moves 1, 2" in c["summary"]


def test_claim_2_fails_when_smc_fb_does_not_overshoot() -> None:
    assert not C.claim_2(*_pair(0.0, 0.0))["pass"]


# -- claim 3: φ from the result's controller ----------------------------------------------------
@pytest.mark.parametrize(("phi", "passes"), [(3.5, False), (4.0, True)])
def test_claim_3_reads_phi_from_the_scenario(phi: float, passes: bool) -> None:
    smc, fb = _pair(0.0, 0.0, S=3.6, phi=phi)
    c = C.claim_3(smc, fb)
    assert c["pass"] is passes
    assert c["measured"]["phi_m_s2"] == phi
    assert c["measured"]["smc_time_outside_s"] == (0.0 if passes else pytest.approx(2.5, abs=2 * DT))


# -- claims 4a, 4b --------------------------------------------------------------------------------
def _after_onset(profile: np.ndarray) -> np.ndarray:
    return np.where(T >= ONSET, profile, 0.0)


def test_claim_4a_passes_when_the_smc_loses_the_reference() -> None:
    smc_d = _result(C.SMC, _after_onset(-0.02 * (T - ONSET)), name=C.DISTURBANCE)
    c = C.claim_4a(smc_d)
    assert c["pass"]
    assert c["measured"]["onset_s"] == pytest.approx(ONSET)
    assert c["measured"]["smc_peak_abs_e1_after_onset_m"] == pytest.approx(0.02 * (T[-1] - ONSET))
    assert not c["measured"]["smc_recovered"]
    assert "never recovers" in c["summary"]


def test_claim_4a_fails_without_a_disturbance() -> None:
    c = C.claim_4a(_result(C.SMC, 0.0))
    assert not c["pass"] and "no disturbance onset" in c["summary"]


@pytest.mark.parametrize(("tau", "passes"), [(0.02, True), (0.2, False)])
def test_claim_4b_judges_the_recovery_time(tau: float, passes: bool) -> None:
    """|e1| = 1 mm·exp(−(t − 0.7)/τ) drops below the 1 µm floor after τ·ln(1000)."""
    fb_d = _result(C.SMC_FB, _after_onset(-1e-3 * np.exp(-(T - ONSET) / tau)), name=C.DISTURBANCE)
    c = C.claim_4b(fb_d)
    t_rec = c["measured"]["smc_fb_recovery_time_s"]
    assert t_rec == pytest.approx(tau * math.log(1000.0), abs=DT) if passes else (t_rec > C.RECOVERY_MAX)
    assert c["pass"] is passes
    assert c["measured"]["smc_fb_pre_step_level_m"] == pytest.approx(1e-6)  # the floor


# -- all together ----------------------------------------------------------------------------------
def _four() -> dict[str, Result]:
    return {
        C.run_key(C.NOMINAL, C.SMC): _result(C.SMC, np.where(T < 1.6, -1.5e-4, 1.5e-4)),  # lags: no overshoot
        C.run_key(C.NOMINAL, C.SMC_FB): _result(C.SMC_FB, _overshoot_after_first_move(3e-7) + 1e-9),
        C.run_key(C.DISTURBANCE, C.SMC): _result(C.SMC, _after_onset(-0.02 * (T - ONSET)), name=C.DISTURBANCE),
        C.run_key(C.DISTURBANCE, C.SMC_FB): _result(
            C.SMC_FB, _after_onset(-1e-3 * np.exp(-(T - ONSET) / 0.02)), name=C.DISTURBANCE),
    }


def test_evaluate_claims_gives_every_claim_in_order() -> None:
    claims = C.evaluate_claims(_four())
    assert [c["id"] for c in claims] == list(C.CLAIM_IDS)
    assert all(c["pass"] for c in claims), [c["summary"] for c in claims if not c["pass"]]
    assert set(claims[5]["measured"]["runs"]) == {"paper-nominal_smc", "paper-nominal_smc+fuzzy",
                                                   "paper-disturbance_smc+fuzzy"}


def test_evaluate_claims_leaves_out_claims_whose_runs_are_missing() -> None:
    runs = _four()
    assert [c["id"] for c in C.evaluate_claims({k: runs[k] for k in list(runs)[:2]})] == ["1", "2", "3"]
    assert [c["id"] for c in C.evaluate_claims({k: runs[k] for k in list(runs)[2:]})] == ["4a", "4b"]


def test_unknown_run_key_is_an_error() -> None:
    with pytest.raises(ConfigError, match="unknown run key"):
        C.evaluate_claims({"paper-nominal_pid": _result(C.SMC)})


def test_a_result_without_scenario_is_an_error() -> None:
    smc, fb = _result(C.SMC, 1e-4, scenario=False), _result(C.SMC_FB, 1e-6)
    with pytest.raises(ConfigError, match="no scenario"):
        C.claim_1(smc, fb)


def test_a_run_that_did_not_complete_fails_its_claims_and_says_so() -> None:
    smc = _result(C.SMC, 1.5e-4, status=Status.DIVERGED)
    c = C.claim_1(smc, _result(C.SMC_FB, 1e-9))
    assert not c["pass"]
    assert c["summary"].startswith("run(s) paper-nominal_smc did not complete")
    assert c["measured"]["runs"]["paper-nominal_smc"].startswith("diverged")


def test_claims_markdown_is_one_table_row_per_claim() -> None:
    md = C.claims_markdown(C.evaluate_claims(_four()))
    rows = [line for line in md.splitlines() if line.startswith("| ") and not line.startswith("| id")]
    assert len(rows) == len(C.CLAIM_IDS)
    assert all(row.count(" | ") == 4 for row in rows)  # pipes inside cells are escaped
    assert "**pass**" in rows[0]


def test_the_thresholds_are_the_documented_ones() -> None:
    assert C.SS_LIMIT == C.SMC_STEADY_STATE / C.FACTOR_MIN
    assert C.PassCriteria().recovery_limit == C.RECOVERY_MAX == 0.5
