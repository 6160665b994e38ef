"""The paper's claims: every threshold written once, and the pure functions that judge them.

The thresholds (data) are read by the paper reproduction (``ehservo paper``: judged from
the four runs) and by the pass flags of batch tables, Monte Carlo and sweeps (judged per
run). :func:`evaluate_claims` judges claims 1, 2, 3, 4a, 4b and 4c from the four results
of the reproduction (:func:`ehservo.analysis.paper.run_paper`); it reads only the
results, their signals and their scenarios (``r.scenario``: boundary layer φ, name,
controller type), so any configuration (``--set plant.omega_v=...``) is judged the same
way. The statements and their justification are in docs/design-notes.md §5.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ehservo.analysis.metrics import overshoots, recovery_time, sliding_surface_stats, steady_state_errors
from ehservo.errors import ConfigError

if TYPE_CHECKING:  # annotations only: the claims read signals by name and never build a Result
    from ehservo.sim.result import Result

__all__ = [
    "CLAIM_IDS",
    "CONTROLLERS",
    "DISTURBANCE",
    "FACTOR_MIN",
    "NOMINAL",
    "OVERSHOOT_TOL",
    "PAPER_RECOVERY",
    "RECOVERY_MAX",
    "SCENARIOS",
    "SMC",
    "SMC_FAIL_ERROR",
    "SMC_FB",
    "SMC_STEADY_STATE",
    "SS_LIMIT",
    "PassCriteria",
    "claim_1",
    "claim_2",
    "claim_3",
    "claim_4a",
    "claim_4b",
    "claim_4c",
    "claims_markdown",
    "evaluate_claims",
    "result_key",
    "run_key",
]

#: Claim 1: "steady state error was reduced by factor bigger than 4" (paper §6).
FACTOR_MIN = 4.0
#: Steady-state ``|e1|`` of SMC alone on the paper plant: φ·atanh(5.10·F_f/K)/λ² ≈ 0.13 mm at the
#: Coulomb level (docs/design-notes.md §5; ehservo measures 0.153 mm). A single run "keeps
#: claim 1" when its steady-state error is below this divided by FACTOR_MIN.
SMC_STEADY_STATE = 0.13e-3  # m
#: Claim 1 for one run [m].
SS_LIMIT = SMC_STEADY_STATE / FACTOR_MIN
#: Claim 2: an overshoot below 1 nm counts as none: above the step-size sensitivity of x in
#: the nominal runs (max ``|Δx|`` < 1e-10 m between h = 1e-4 s and 5e-5 s) and three decades
#: below a fine encoder count (1 µm); the SMC+FB overshoots are 0.3-1.1 µm.
OVERSHOOT_TOL = 1e-9  # m
#: Claim 4a: "SMC cannot fulfill the given task": the error must reach at least 10 mm (20 %
#: of the 50 mm move) after the onset; the paper speaks of tens of mm.
SMC_FAIL_ERROR = 10e-3  # m
#: Claim 4b: the paper reads "approximately 0.3 s" off its Fig. 10 ...
PAPER_RECOVERY = 0.3  # s
#: ... the valve and the recovery criterion are ours (docs/design-notes.md §1, §5), so
#: anything up to 0.5 s counts as reproducing it, in ``ehservo paper`` and in every batch.
RECOVERY_MAX = 0.5  # s


@dataclasses.dataclass(frozen=True)
class PassCriteria:
    """Thresholds of the per-run pass flags (defaults: the paper's claims above).

    Attributes
    ----------
    ss_limit:
        Claim 1 [m]: the worst steady-state ``|e1|`` must be below this.
    recovery_limit:
        Claim 4 [s]: the disturbance is removed (``|e1|`` back below its pre-step level for
        good, the run settled before the step) within this time.
    """

    ss_limit: float = SS_LIMIT
    recovery_limit: float = RECOVERY_MAX


# --------------------------------------------------------------------------------------
# the runs the claims are judged from
# --------------------------------------------------------------------------------------
NOMINAL = "paper-nominal"
DISTURBANCE = "paper-disturbance"
SMC = "smc"
SMC_FB = "smc+fuzzy"
#: Built-in scenarios and controller types of the reproduction (2 x 2 runs).
SCENARIOS = (NOMINAL, DISTURBANCE)
CONTROLLERS = (SMC, SMC_FB)

#: Ids of the claims, in the order of docs/design-notes.md §5 (claim 4 split into its three statements).
CLAIM_IDS = ("1", "2", "3", "4a", "4b", "4c")


def run_key(scenario: str, controller: str) -> str:
    """Key of a run in the results dict and its directory name, e.g. ``"paper-nominal_smc"``."""
    return f"{scenario}_{controller}"


def _scenario_of(r: Result) -> Any:
    sc = r.scenario
    if sc is None:
        raise ConfigError(
            "results",
            "a result carries no scenario (e.g. one read back with Result.load); the claims are judged "
            "from simulated results (run_paper), which know their scenario",
        )
    return sc


def result_key(r: Result) -> str:
    """:func:`run_key` of a result, from its scenario's name and controller type."""
    sc = _scenario_of(r)
    return run_key(str(sc.name), str(sc.controller.type))


def _phi(r: Result) -> float:
    """Boundary layer φ [m/s²] of the result's controller, or :class:`ConfigError`."""
    phi = _scenario_of(r).controller.boundary_layer()
    if phi is None:
        raise ConfigError("controller.smc.phi", f"run {result_key(r)} has no boundary layer φ (no SMC law?)")
    return float(phi)


# --------------------------------------------------------------------------------------
# formatting
# --------------------------------------------------------------------------------------
def _mm(x: float | None) -> str:
    """A length [m] in the unit that reads best (mm, µm, nm); "∞" or "n/a" if not finite."""
    if x is None or not math.isfinite(x):
        return "∞" if x is not None and x > 0 else "n/a"
    if abs(x) >= 1e-4:
        return f"{x * 1e3:.3g} mm"
    if abs(x) >= 1e-7:
        return f"{x * 1e6:.3g} µm"
    return f"{x * 1e9:.3g} nm"


def _num(x: float) -> str:
    """Three significant digits, keeping trailing zeros below 10 (2.00) but no bare point (188)."""
    return f"{x:#.3g}" if abs(x) < 10 else f"{x:.3g}"


def _claim(cid: str, statement: str, paper: str, measured: dict[str, Any], passed: bool, text: str,
           runs: Sequence[Result]) -> dict[str, Any]:
    """One claim record; a claim fails if one of its runs did not complete, and says so."""
    keys = [result_key(r) for r in runs]
    measured["runs"] = {key: r.message for key, r in zip(keys, runs)}
    failed = [key for key, r in zip(keys, runs) if not r.ok]
    if failed:
        text = f"run(s) {', '.join(failed)} did not complete; " + text
    return {"id": cid, "statement": statement, "paper": paper, "measured": measured,
            "pass": bool(passed) and not failed, "summary": text}


# --------------------------------------------------------------------------------------
# the claims (docs/design-notes.md §5)
# --------------------------------------------------------------------------------------
def claim_1(smc: Result, fb: Result) -> dict[str, Any]:
    """Claim 1: the fuzzy PI divides the steady-state error of the SMC by more than :data:`FACTOR_MIN`."""
    ss_smc = steady_state_errors(smc)
    ss_fb = steady_state_errors(fb)
    e_smc = [w["mean_abs_e1"] for w in ss_smc]
    e_fb = [w["mean_abs_e1"] for w in ss_fb]
    ratio = [a / b if b > 0 else math.inf for a, b in zip(e_smc, e_fb)]
    passed = len(e_smc) == len(e_fb) > 0 and all(q > FACTOR_MIN for q in ratio)
    return _claim(
        "1",
        f"Adding the fuzzy PI reduces the steady-state error by a factor > {FACTOR_MIN:g} (nominal run): "
        "mean |e1| over the last half of each rest window, SMC vs SMC+FB; passes if the ratio exceeds "
        f"{FACTOR_MIN:g} in every rest window.",
        "By adding fuzzy controller, steady state error was reduced by factor bigger than 4 (§6, Fig. 6).",
        {
            "rest_windows_s": [[w["t0"], w["t1"]] for w in ss_smc],
            "smc_steady_state_abs_e1_m": e_smc,
            "smc_fb_steady_state_abs_e1_m": e_fb,
            "ratio": ratio,
        },
        passed,
        "; ".join(f"SMC {_mm(a)}, SMC+FB {_mm(b)}, ratio {q:.3g}" for a, b, q in zip(e_smc, e_fb, ratio))
        or "no rest window",
        (smc, fb),
    )


def claim_2(smc: Result, fb: Result) -> dict[str, Any]:
    """Claim 2: no SMC overshoot (<= :data:`OVERSHOOT_TOL`), some SMC+FB overshoot."""
    os_smc = [m["overshoot"] for m in overshoots(smc)]
    os_fb = [m["overshoot"] for m in overshoots(fb)]
    passed = (
        len(os_smc) > 0 and all(o <= OVERSHOOT_TOL for o in os_smc)
        and any(o > OVERSHOOT_TOL for o in os_fb)
    )
    return _claim(
        "2",
        "SMC follows the reference without overshoot in either direction, SMC+FB overshoots (nominal run): "
        f"overshoot beyond the target after each move; passes if every SMC overshoot is <= {OVERSHOOT_TOL:g} m "
        f"and some SMC+FB overshoot is > {OVERSHOOT_TOL:g} m.",
        "In the case of SMC, the cylinder follows the reference without overshoot, no matter of direction, "
        "which is not the case of SMC+FB (§6, Fig. 6).",
        {
            "tolerance_m": OVERSHOOT_TOL,
            "smc_overshoot_m": os_smc,
            "smc_fb_overshoot_m": os_fb,
        },
        passed,
        f"SMC {', '.join(_mm(o) if o > 0 else '0' for o in os_smc)}; "
        f"SMC+FB {', '.join(_mm(o) if o > 0 else '0' for o in os_fb)} "
        f"(moves {', '.join(str(k + 1) for k in range(max(len(os_smc), len(os_fb))))})",
        (smc, fb),
    )


def claim_3(smc: Result, fb: Result) -> dict[str, Any]:
    """Claim 3: both runs stay inside the boundary layer ``|S|`` <= φ."""
    phi, phi_fb = _phi(smc), _phi(fb)
    st_smc = sliding_surface_stats(smc, phi)
    st_fb = sliding_surface_stats(fb, phi_fb)
    passed = st_smc["max_abs_S"] <= phi and st_fb["max_abs_S"] <= phi_fb
    return _claim(
        "3",
        "Starting from e = 0, the state stays inside the boundary layer |S| <= φ with and without the fuzzy PI "
        "(nominal run); passes if max |S| <= φ in both runs.",
        "In both cases, the system state remains inside the boundary layer, starting from e = [0 0 0]^T (§6, Fig. 8).",
        {
            "phi_m_s2": phi,
            "smc_max_abs_S_m_s2": st_smc["max_abs_S"],
            "smc_fb_max_abs_S_m_s2": st_fb["max_abs_S"],
            "smc_time_outside_s": st_smc["time_outside_layer"],
            "smc_fb_time_outside_s": st_fb["time_outside_layer"],
        },
        passed,
        f"max|S|: SMC {_num(st_smc['max_abs_S'])}, SMC+FB {_num(st_fb['max_abs_S'])} m/s² (φ = {phi:g}); "
        f"time outside {st_smc['time_outside_layer']:.3g} s, {st_fb['time_outside_layer']:.3g} s",
        (smc, fb),
    )


def claim_4a(smc_d: Result) -> dict[str, Any]:
    """Claim 4a: under the step load the SMC alone loses the reference (``|e1|`` >= :data:`SMC_FAIL_ERROR`)."""
    rec = recovery_time(smc_d)
    onset = rec["onset"] if rec is not None else None
    peak = float(rec["peak_abs_e1_after_onset"]) if rec is not None else math.nan
    passed = rec is not None and peak >= SMC_FAIL_ERROR
    if rec is None:
        text = "no disturbance onset in the run"
    elif rec["recovered"]:
        text = f"SMC max|e1| {_mm(peak)}; recovers in {rec['recovery_time']:.3g} s"
    elif math.isinf(rec["time_below_level"]):
        text = (f"SMC max|e1| {_mm(rec['peak_abs_e1'])} in the rest window of the onset, "
                f"{_mm(peak)} by the end; never recovers")
    else:
        text = (f"SMC max|e1| {_mm(rec['peak_abs_e1'])} in the rest window of the onset, "
                f"{_mm(peak)} by the end; {rec['reason']}")
    return _claim(
        "4a",
        "With the +1 kN step load from 0.7 s, SMC alone cannot follow the reference: passes if max |e1| after "
        f"the onset is >= {SMC_FAIL_ERROR * 1e3:g} mm.",
        "The magnitude of disturbance is such that SMC cannot fulfill the given task (§6, Fig. 9).",
        {
            "onset_s": onset,
            "smc_peak_abs_e1_after_onset_m": peak,
            "smc_peak_abs_e1_in_onset_window_m": rec["peak_abs_e1"] if rec is not None else None,
            "smc_recovery_time_s": rec["recovery_time"] if rec is not None else None,
            "smc_recovered": bool(rec is not None and rec["recovered"]),
        },
        passed,
        text,
        (smc_d,),
    )


def claim_4b(fb_d: Result) -> dict[str, Any]:
    """Claim 4b: SMC+FB removes the disturbance within :data:`RECOVERY_MAX` (paper: about 0.3 s)."""
    rec = recovery_time(fb_d)
    t_rec = float(rec["recovery_time"]) if rec is not None else math.inf
    passed = rec is not None and math.isfinite(t_rec) and t_rec <= RECOVERY_MAX
    if rec is None:
        text = "no disturbance onset in the run"
    elif rec["settled"]:
        text = f"recovery {t_rec:.3g} s (paper ≈ {PAPER_RECOVERY:g} s); peak |e1| {_mm(rec['peak_abs_e1'])}"
    else:
        text = (f"{rec['reason']} (pre-step |e1| {_mm(rec['pre_step_level'])} > {_mm(rec['settle_limit'])}); "
                f"peak |e1| {_mm(rec['peak_abs_e1'])}")
    return _claim(
        "4b",
        "SMC+FB removes the +1 kN disturbance in about 0.3 s: time after the onset until |e1| is back below "
        "its pre-step level (max |e1| over the 0.1 s before the onset, at least 1 µm) for the rest of that rest "
        f"window (metrics.recovery_time); passes if finite and <= {RECOVERY_MAX:g} s.",
        f"Complete elimination of the additional disturbance was achieved in approximately {PAPER_RECOVERY:g} s "
        "(§6, Fig. 10).",
        {
            "paper_recovery_time_s": PAPER_RECOVERY,
            "smc_fb_recovery_time_s": t_rec,
            "smc_fb_pre_step_level_m": rec["pre_step_level"] if rec else None,
            "smc_fb_peak_abs_e1_m": rec["peak_abs_e1"] if rec else None,
        },
        passed,
        text,
        (fb_d,),
    )


def claim_4c(smc: Result, fb: Result, fb_d: Result) -> dict[str, Any]:
    """Claim 4c: after the disturbance the SMC+FB steady-state error is still below the SMC's / FACTOR_MIN."""
    windows_d = steady_state_errors(fb_d)
    ss_n = [w["mean_abs_e1"] for w in steady_state_errors(fb)]
    ss_d = [w["mean_abs_e1"] for w in windows_d]
    ss_smc = [w["mean_abs_e1"] for w in steady_state_errors(smc)]
    have = len(ss_n) == len(ss_d) == len(ss_smc) > 0
    last_d = ss_d[-1] if ss_d else math.nan
    last_n = ss_n[-1] if ss_n else math.nan
    last_smc = ss_smc[-1] if ss_smc else math.nan
    passed = have and last_d < last_smc / FACTOR_MIN
    return _claim(
        "4c",
        "After the disturbance, SMC+FB ends with a steady-state error as small as before: the mean |e1| over the "
        "last half of the last rest window of the disturbed SMC+FB run is compared with the nominal SMC+FB run "
        "(reported) and with the nominal SMC run; passes if it is below the nominal SMC value divided by "
        f"{FACTOR_MIN:g} (still the paper's improvement over SMC). A literal 'same' is not required: "
        "the SMC+FB error decays exponentially, so its value in a window depends on what happened before.",
        "Furthermore, steady state error is the same as without additional disturbance (§6, Fig. 10).",
        {
            "rest_windows_s": [[w["t0"], w["t1"]] for w in windows_d],
            "smc_fb_disturbed_steady_state_abs_e1_m": ss_d,
            "smc_fb_nominal_steady_state_abs_e1_m": ss_n,
            "smc_nominal_steady_state_abs_e1_m": ss_smc,
            "last_window_disturbed_over_nominal_smc_fb": last_d / last_n if last_n > 0 else math.inf,
            "last_window_smc_nominal_over_disturbed_smc_fb": last_smc / last_d if last_d > 0 else math.inf,
        },
        passed,
        f"last window: SMC+FB disturbed {_mm(last_d)} vs nominal {_mm(last_n)}; SMC nominal {_mm(last_smc)}",
        (smc, fb, fb_d),
    )


def evaluate_claims(results: Mapping[str, Result]) -> list[dict[str, Any]]:
    """Judge the paper's claims (docs/design-notes.md §5) from the reproduction's results.

    Pure: reads only the results (their signals and their scenarios). Claims whose runs
    are missing are left out, so the two nominal runs alone give claims 1-3.

    Parameters
    ----------
    results:
        Results keyed by :func:`run_key`: ``"paper-nominal_smc"``,
        ``"paper-nominal_smc+fuzzy"``, ``"paper-disturbance_smc"``,
        ``"paper-disturbance_smc+fuzzy"`` (any configuration, e.g. from
        :func:`ehservo.analysis.paper.run_paper` with overrides).

    Returns
    -------
    list of dict
        One entry per claim, in the order of :data:`CLAIM_IDS`, with ``id``,
        ``statement`` (what is measured and the pass rule), ``paper`` (the paper's
        words), ``measured`` (numbers, SI units in the key names), ``pass`` (bool) and
        ``summary`` (the numbers in one line).

    Raises
    ------
    ConfigError
        For a key that is not one of the four, or a result without a scenario.
    """
    known = {run_key(s, c) for s in SCENARIOS for c in CONTROLLERS}
    unknown = sorted(set(results) - known)
    if unknown:
        raise ConfigError(
            "results", f"unknown run key(s) {', '.join(unknown)}; expected some of {', '.join(sorted(known))}"
        )
    smc = results.get(run_key(NOMINAL, SMC))
    fb = results.get(run_key(NOMINAL, SMC_FB))
    smc_d = results.get(run_key(DISTURBANCE, SMC))
    fb_d = results.get(run_key(DISTURBANCE, SMC_FB))
    claims = []
    if smc is not None and fb is not None:
        claims += [claim_1(smc, fb), claim_2(smc, fb), claim_3(smc, fb)]
    if smc_d is not None:
        claims.append(claim_4a(smc_d))
    if fb_d is not None:
        claims.append(claim_4b(fb_d))
    if smc is not None and fb is not None and fb_d is not None:
        claims.append(claim_4c(smc, fb, fb_d))
    return claims


def claims_markdown(claims: Sequence[Mapping[str, Any]], title: str = "Claims of the paper, reproduced") -> str:
    """The claims as a Markdown table (id, claim and pass rule, paper, measured, verdict)."""

    def cell(text: str) -> str:
        return str(text).replace("|", "\\|").replace("\n", " ")

    lines = [f"# {title}", "", "| id | claim (what is measured, pass rule) | paper | measured | pass |",
             "|---|---|---|---|---|"]
    for c in claims:
        verdict = "**pass**" if c["pass"] else "**FAIL**"
        lines.append(f"| {c['id']} | {cell(c['statement'])} | {cell(c['paper'])} | {cell(c['summary'])} | {verdict} |")
    return "\n".join(lines) + "\n"
