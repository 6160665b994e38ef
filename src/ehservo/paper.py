"""Reproduction of Mihajlov, Nikolić, Antić (2002): runs, figures and the paper's claims.

``ehservo paper --out DIR`` (or :func:`reproduce`) runs the built-in scenarios
``paper-nominal`` and ``paper-disturbance`` with ``controller.type`` = ``"smc"`` and
``"smc+fuzzy"`` (four runs) and writes into DIR::

    fig02_friction.png ... fig12_sliding_disturbance.png   the paper's Figs. 2-12
    runs/<scenario>_<controller>/signals.csv, run.json     each run (Result.save)
    runs/<scenario>_<controller>/metrics.json              its metrics.summary
    claims.json, claims.md                                 the claims, measured and judged

Every file is written atomically (complete or absent). The claims are those of
paper-notes §5; :func:`evaluate_claims` judges them from the four results and is pure,
so any configuration (``--set plant.omega_v=...``) can be judged the same way.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ehservo import __version__
from ehservo.errors import ConfigError
from ehservo.metrics import (
    disturbance_onset,
    overshoots,
    recovery_time,
    sliding_surface_stats,
    steady_state_errors,
    summary,
)
from ehservo.result import Result, to_jsonable, write_files_atomically

NOMINAL = "paper-nominal"
DISTURBANCE = "paper-disturbance"
SMC = "smc"
SMC_FB = "smc+fuzzy"
SCENARIOS = (NOMINAL, DISTURBANCE)
CONTROLLERS = (SMC, SMC_FB)

# -- thresholds of the claims (paper §6, paper-notes §5) ------------------------------------
#: Claim 1: "steady state error was reduced by factor bigger than 4" (paper §6).
FACTOR_MIN = 4.0
#: Claim 2: an overshoot below 1 nm counts as none. It is above the step-size
#: sensitivity of x in the nominal runs (max |Δx| < 1e-10 m between h = 1e-4 s and
#: 5e-5 s) and three decades below a fine encoder count (1 µm); the SMC+FB overshoots
#: are 0.3-1.1 µm.
OVERSHOOT_TOL = 1e-9  # m
#: Claim 4a: "SMC cannot fulfill the given task": the error must reach at least 10 mm
#: (20 % of the 50 mm move) after the onset; the paper speaks of tens of mm.
SMC_FAIL_ERROR = 10e-3  # m
#: Claim 4b: the paper reads "approximately 0.3 s" off its Fig. 10; the valve and the
#: recovery criterion are ours (paper-notes §1, metrics.recovery_time), so anything up to
#: 0.5 s counts as reproducing it, and the measured value is reported next to 0.3 s.
PAPER_RECOVERY = 0.3  # s
RECOVERY_MAX = 0.5  # s

#: Ids of the claims, in the order of paper-notes §5 (claim 4 split into its three statements).
CLAIM_IDS = ("1", "2", "3", "4a", "4b", "4c")

#: (file name, what it shows); the order is the order of the progress steps.
FIGURES = (
    ("fig02_friction.png", "Fig. 2 friction-velocity description"),
    ("fig03_membership.png", "Fig. 3 fuzzy sets"),
    ("fig04_fuzzy_surface.png", "Fig. 4 fuzzy input-output map"),
    ("fig05_reference.png", "Fig. 5 reference trajectory"),
    ("fig06_tracking_error.png", "Fig. 6 tracking error, nominal"),
    ("fig07_control.png", "Fig. 7 control signal, nominal"),
    ("fig08_sliding_surface.png", "Fig. 8 sliding surface, nominal"),
    ("fig09_response_disturbance.png", "Fig. 9 response under disturbance"),
    ("fig10_error_disturbance.png", "Fig. 10 tracking error under disturbance"),
    ("fig11_control_disturbance.png", "Fig. 11 control signal under disturbance"),
    ("fig12_sliding_disturbance.png", "Fig. 12 sliding surface under disturbance"),
)
CLAIMS_JSON = "claims.json"
CLAIMS_MD = "claims.md"
RUNS_DIR = "runs"
DEFAULT_OUT = "paper-output"


def run_key(scenario: str, controller: str) -> str:
    """Key of a run in the results dict and its directory name, e.g. ``"paper-nominal_smc"``."""
    return f"{scenario}_{controller}"


# --------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------
def _check_overrides(overrides: Sequence[str]) -> list[str]:
    out = []
    for text in overrides:
        key = text.split("=", 1)[0].strip()
        if key == "controller.type":
            raise ConfigError(
                "controller.type",
                "is set by the paper reproduction (it runs both 'smc' and 'smc+fuzzy'); remove this override",
            )
        out.append(text)
    return out


def load_paper_scenarios(overrides: Sequence[str] = ()) -> dict[str, Any]:
    """The four scenarios of the reproduction, keyed by :func:`run_key`, with ``overrides`` applied to all."""
    from ehservo.scenarios import load_scenario

    extra = _check_overrides(overrides)
    return {
        run_key(s, c): load_scenario(s, [*extra, f"controller.type={c}"]) for s in SCENARIOS for c in CONTROLLERS
    }


def run_paper(overrides: Sequence[str] = ()) -> dict[str, Result]:
    """Run the four paper configurations (no files written), keyed by :func:`run_key`."""
    return {key: sc.run() for key, sc in load_paper_scenarios(overrides).items()}


# --------------------------------------------------------------------------------------
# claims
# --------------------------------------------------------------------------------------
def _phi(r: Result) -> float:
    phi = (r.meta.get("config", {}).get("controller", {}) or {}).get("phi")
    if phi is None:
        raise ConfigError("controller.phi", "a result records no boundary layer φ (not an SMC run?)")
    return float(phi)


def _key_of(r: Result) -> str:
    """:func:`run_key` of a result, from the scenario name and controller type it records."""
    config = r.meta.get("config", {}) or {}
    name = (config.get("scenario", {}) or {}).get("name", "?")
    return run_key(str(name), str((config.get("controller", {}) or {}).get("type", "?")))


def _mm(x: float | None) -> str:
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
    keys = [_key_of(r) for r in runs]
    measured["runs"] = {key: r.message for key, r in zip(keys, runs)}
    failed = [key for key, r in zip(keys, runs) if not r.ok]
    if failed:
        text = f"run(s) {', '.join(failed)} did not complete; " + text
    return {"id": cid, "statement": statement, "paper": paper, "measured": measured,
            "pass": bool(passed) and not failed, "summary": text}


def _claim_1(smc: Result, fb: Result) -> dict[str, Any]:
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


def _claim_2(smc: Result, fb: Result) -> dict[str, Any]:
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
        f"SMC+FB {', '.join(_mm(o) if o > 0 else '0' for o in os_fb)} (moves 1, 2)",
        (smc, fb),
    )


def _claim_3(smc: Result, fb: Result) -> dict[str, Any]:
    phi = _phi(smc)
    st_smc = sliding_surface_stats(smc, phi)
    st_fb = sliding_surface_stats(fb, _phi(fb))
    passed = st_smc["max_abs_S"] <= phi and st_fb["max_abs_S"] <= _phi(fb)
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


def _claim_4a(smc_d: Result) -> dict[str, Any]:
    onset = disturbance_onset(smc_d) if "F_ext" in smc_d else None
    e = np.abs(smc_d["x"] - smc_d["x_ref"])
    peak = float(e[smc_d.t >= onset].max()) if onset is not None and np.any(smc_d.t >= onset) else math.nan
    rec = recovery_time(smc_d) or {}
    passed = onset is not None and peak >= SMC_FAIL_ERROR
    if onset is None:
        text = "no disturbance onset in the run"
    elif math.isfinite(rec.get("recovery_time", math.inf)):
        text = f"SMC max|e1| {_mm(peak)}; recovers in {rec['recovery_time']:.3g} s"
    else:
        text = (f"SMC max|e1| {_mm(rec.get('peak_abs_e1'))} in the rest window of the onset, "
                f"{_mm(peak)} by the end; never recovers")
    return _claim(
        "4a",
        "With the +1 kN step load from 0.7 s, SMC alone cannot follow the reference: passes if max |e1| after "
        f"the onset is >= {SMC_FAIL_ERROR * 1e3:g} mm.",
        "The magnitude of disturbance is such that SMC cannot fulfill the given task (§6, Fig. 9).",
        {
            "onset_s": onset,
            "smc_peak_abs_e1_after_onset_m": peak,
            "smc_peak_abs_e1_in_onset_window_m": rec.get("peak_abs_e1"),
            "smc_recovery_time_s": rec.get("recovery_time"),
            "smc_recovered": bool(math.isfinite(rec.get("recovery_time", math.inf))),
        },
        passed,
        text,
        (smc_d,),
    )


def _claim_4b(fb_d: Result) -> dict[str, Any]:
    rec = recovery_time(fb_d)
    t_rec = rec["recovery_time"] if rec is not None else math.inf
    passed = rec is not None and math.isfinite(t_rec) and t_rec <= RECOVERY_MAX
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
        f"recovery {t_rec:.3g} s (paper ≈ {PAPER_RECOVERY:g} s); peak |e1| {_mm(rec['peak_abs_e1'] if rec else None)}"
        if rec is not None
        else "no disturbance onset in the run",
        (fb_d,),
    )


def _claim_4c(smc: Result, fb: Result, fb_d: Result) -> dict[str, Any]:
    ss_n = [w["mean_abs_e1"] for w in steady_state_errors(fb)]
    ss_d = [w["mean_abs_e1"] for w in steady_state_errors(fb_d)]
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
            "rest_windows_s": [[w["t0"], w["t1"]] for w in steady_state_errors(fb_d)],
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
    """Judge the paper's claims (paper-notes §5) from the reproduction's results.

    Pure: reads only the results. Claims whose runs are missing are left out, so the
    two nominal runs alone give claims 1-3.

    Parameters
    ----------
    results:
        Results keyed by :func:`run_key`: ``"paper-nominal_smc"``,
        ``"paper-nominal_smc+fuzzy"``, ``"paper-disturbance_smc"``,
        ``"paper-disturbance_smc+fuzzy"`` (any configuration, e.g. from
        :func:`run_paper` with overrides).

    Returns
    -------
    list of dict
        One entry per claim, with ``id``, ``statement`` (what is measured and the pass
        rule), ``paper`` (the paper's words), ``measured`` (numbers, SI units in the
        key names), ``pass`` (bool) and ``summary`` (the numbers in one line).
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
        claims += [_claim_1(smc, fb), _claim_2(smc, fb), _claim_3(smc, fb)]
    if smc_d is not None:
        claims.append(_claim_4a(smc_d))
    if fb_d is not None:
        claims.append(_claim_4b(fb_d))
    if smc is not None and fb is not None and fb_d is not None:
        claims.append(_claim_4c(smc, fb, fb_d))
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


# --------------------------------------------------------------------------------------
# the whole reproduction
# --------------------------------------------------------------------------------------
class _Progress:
    """One line per step on a stream: ``[ 3/16] running paper-disturbance smc ... 0.31 s``."""

    def __init__(self, total: int, stream: TextIO | None) -> None:
        self.total = total
        self.stream = stream
        self.k = 0
        self.timings: dict[str, float] = {}

    def step(self, what: str, func: Callable[[], Any]) -> Any:
        self.k += 1
        width = len(str(self.total))
        if self.stream is not None:
            print(f"[{self.k:>{width}}/{self.total}] {what} ...", end="", file=self.stream, flush=True)
        t0 = time.perf_counter()
        try:
            out = func()
        except BaseException:
            if self.stream is not None:
                print(" failed", file=self.stream, flush=True)  # end the line before the error is printed
            raise
        dt = time.perf_counter() - t0
        self.timings[what] = dt
        if self.stream is not None:
            print(f" {dt:.2f} s", file=self.stream, flush=True)
        return out


def _write(out: Path, files: Mapping[str, str | bytes]) -> None:
    try:
        write_files_atomically(out, files)
    except OSError as exc:
        raise ConfigError("--out", f"cannot write into {out}: {exc.strerror or exc}") from None


FIG3_TITLE = "Fig. 3  Fuzzy values of the controller inputs (a, b) and output (c)"
FIG4_TITLE = "Fig. 4  Input-output map of the fuzzy PI controller"


def _retitled(fig: Any, title: str, *, axes: bool = False) -> Any:
    """Give a figure of :mod:`ehservo.fuzzy` the paper's figure number (as suptitle, or as
    the title of its first axes when it has a single plot and a colour bar)."""
    if axes:
        fig.axes[0].set_title(title)
    else:
        fig.suptitle(title)
    return fig


def _figure_makers(scenarios: Mapping[str, Any], results: Mapping[str, Result]) -> dict[str, Callable[[], Any]]:
    from ehservo import plots
    from ehservo.fuzzy import paper_fuzzy_pi, plot_membership, plot_surface

    nominal = [results[run_key(NOMINAL, c)] for c in CONTROLLERS]
    disturbed = [results[run_key(DISTURBANCE, c)] for c in CONTROLLERS]
    fb_d = results[run_key(DISTURBANCE, SMC_FB)]
    sc = scenarios[run_key(NOMINAL, SMC_FB)]
    nom = "nominal parameters, without additional disturbance"
    dis = "+1 kN step load force from t = 0.7 s"
    return {
        "fig02_friction.png": lambda: plots.plot_friction(sc.plant),
        "fig03_membership.png": lambda: _retitled(plot_membership(paper_fuzzy_pi()), FIG3_TITLE),
        "fig04_fuzzy_surface.png": lambda: _retitled(plot_surface(paper_fuzzy_pi()), FIG4_TITLE, axes=True),
        "fig05_reference.png": lambda: plots.plot_reference(sc.reference, sc.sim.t_end),
        "fig06_tracking_error.png": lambda: plots.plot_tracking_error(nominal, title=f"Fig. 6  Tracking error ({nom})"),
        "fig07_control.png": lambda: plots.plot_control(nominal, title=f"Fig. 7  Control signal ({nom})"),
        "fig08_sliding_surface.png": lambda: plots.plot_sliding_surface(
            nominal, title=f"Fig. 8  Sliding surface ({nom})"),
        "fig09_response_disturbance.png": lambda: plots.plot_response(
            disturbed, title=f"Fig. 9  System response ({dis})"),
        "fig10_error_disturbance.png": lambda: plots.plot_tracking_error(
            [fb_d], title=f"Fig. 10  Tracking error of SMC+FB ({dis})"),
        "fig11_control_disturbance.png": lambda: plots.plot_control(
            disturbed, title=f"Fig. 11  Control signal ({dis})"),
        "fig12_sliding_disturbance.png": lambda: plots.plot_sliding_surface(
            disturbed, title=f"Fig. 12  Sliding surface ({dis})"),
    }


def reproduce(
    out_dir: str | Path = DEFAULT_OUT,
    progress: bool = True,
    overrides: Sequence[str] = (),
    *,
    stream: TextIO | None = None,
) -> dict[str, Any]:
    """Run the paper's four configurations and write figures, per-run files and the claims.

    Parameters
    ----------
    out_dir:
        Output directory (created). Files are listed in the module docstring.
    progress:
        Print one line per step (what, and how long it took [s]) on ``stream``.
    overrides:
        ``key=value`` overrides applied to both scenarios (not ``controller.type``),
        e.g. ``["plant.omega_v=376.99"]`` to judge the claims for another valve.
    stream:
        Where progress goes (default ``sys.stderr``).

    Returns
    -------
    dict
        ``out_dir``, ``files`` (written, relative to out_dir), ``claims`` (as in
        claims.json), ``all_pass``, ``metrics`` and ``results`` (by :func:`run_key`),
        ``timings`` (step → s) and ``total_s``.
    """
    from ehservo.plots import figure_png

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{out} exists and is not a directory")
    t_start = time.perf_counter()
    scenarios = load_paper_scenarios(overrides)  # validate every override before any work
    prog = _Progress(len(scenarios) + len(FIGURES) + 1, (stream or sys.stderr) if progress else None)
    results: dict[str, Result] = {}
    metrics: dict[str, Any] = {}
    written: list[str] = []

    for key, sc in scenarios.items():
        def run_one(key: str = key, sc: Any = sc) -> None:
            r = sc.run()
            m = summary(r, sc)
            run_dir = out / RUNS_DIR / key
            try:
                r.save(run_dir, metrics=m)
            except OSError as exc:
                raise ConfigError("--out", f"cannot write into {run_dir}: {exc.strerror or exc}") from None
            _write(run_dir, {"metrics.json": json.dumps(to_jsonable(m), indent=2) + "\n"})
            results[key] = r
            metrics[key] = m

        prog.step(f"running {sc.name} {sc.controller.type}", run_one)
        written += [f"{RUNS_DIR}/{key}/{name}" for name in ("signals.csv", "run.json", "metrics.json")]

    makers = _figure_makers(scenarios, results)
    for name, what in FIGURES:
        def draw(name: str = name) -> None:
            _write(out, {name: figure_png(makers[name]())})

        prog.step(f"drawing {name} ({what})", draw)
        written.append(name)

    def judge() -> list[dict[str, Any]]:
        claims = evaluate_claims(results)
        record = {
            "ehservo_version": __version__,
            "overrides": list(overrides),
            "all_pass": all(c["pass"] for c in claims),
            "runs": {k: r.message for k, r in results.items()},
            "claims": claims,
        }
        _write(out, {CLAIMS_JSON: json.dumps(to_jsonable(record), indent=2) + "\n", CLAIMS_MD: claims_markdown(claims)})
        return claims

    claims: list[dict[str, Any]] = prog.step(f"judging the claims ({CLAIMS_JSON}, {CLAIMS_MD})", judge)
    written += [CLAIMS_JSON, CLAIMS_MD]
    return {
        "out_dir": out,
        "files": written,
        "claims": claims,
        "all_pass": all(c["pass"] for c in claims),
        "metrics": metrics,
        "results": results,
        "timings": prog.timings,
        "total_s": time.perf_counter() - t_start,
    }


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------
EXIT_OK, EXIT_CLAIM_FAILED = 0, 1


def _cmd_paper(args: argparse.Namespace) -> int:
    report = reproduce(args.out, progress=not args.quiet, overrides=args.set or [])
    for c in report["claims"]:
        print(f"claim {c['id']:<3} {'pass' if c['pass'] else 'FAIL'}  {c['summary']}")
    print(f"wrote {len(report['files'])} files into {report['out_dir']} in {report['total_s']:.1f} s")
    return EXIT_OK if report["all_pass"] else EXIT_CLAIM_FAILED


def register_cli(subparsers: Any) -> None:
    """Add ``ehservo paper --out DIR [--set KEY=VALUE ...] [--quiet]`` to the CLI.

    Exit status 0 if every claim passes, 1 if some claim fails (the files are written
    either way), 2 for bad input.
    """
    p = subparsers.add_parser(
        "paper",
        help="reproduce the paper: 4 runs, Figs. 2-12, claims.json/claims.md",
        description="Run paper-nominal and paper-disturbance with SMC and SMC+FB, draw the paper's figures and "
        "judge its claims. Exit status 1 if a claim fails.",
    )
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT!r})")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override applied to both scenarios, e.g. plant.omega_v=376.99 (not controller.type)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_paper)


__all__ = [
    "CLAIM_IDS",
    "FIGURES",
    "claims_markdown",
    "evaluate_claims",
    "load_paper_scenarios",
    "register_cli",
    "reproduce",
    "run_key",
    "run_paper",
]
