"""Generate the README's measured numbers from real runs, and check that they are current.

    python tools/readme.py            # recompute every section and rewrite README.md in place
    python tools/readme.py --check    # exit 1 if a deterministic section differs from a fresh run
    python tools/readme.py --only claims compare

Each generated section of README.md sits between ``<!-- BEGIN generated: NAME -->`` and
``<!-- END generated: NAME -->``; everything else is hand-written. Sections are
deterministic (same configuration, same seeds), so the test suite can regenerate them and
fail when the README and a fresh run disagree (``tests/integration/test_readme.py``).
Speed numbers are not generated here: they depend on the machine (see ``benchmarks/``).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARK = re.compile(r"(<!-- BEGIN generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- END generated: (?P=name) -->)",
                  re.S)

#: lengths below this are shown as "< 1 pm": their digits are rounding, not physics
TINY = 1e-12  # m
#: the Monte Carlo the README quotes: the paper's ±50 % coefficient uncertainty
MC_N = 1000
MC_SEED = 2002
#: controllers compared on the paper's scenarios (controller.type or laws), with their labels
COMPARED = (
    ("controller.type=smc", "SMC"),
    ("controller.type=smc+fuzzy", "SMC+FB (paper)"),
    ("controller.type=pid", "PID + FF"),
    ("controller.type=fuzzy-pi", "fuzzy PI alone"),
    ('controller.laws=["stsmc"]', "super-twisting"),
    ('controller.laws=["smc-integral"]', "SMC + integral in the layer"),
    ('controller.laws=["smc-variable-layer"]', "SMC, variable layer"),
    ('controller.laws=["smc-fuzzy-pd"]', "SMC + fuzzy PD"),
    ('controller.laws=["smc-fuzzy-tuning"]', "SMC, fuzzy-tuned K and φ"),
)
SCENARIOS = (("paper-nominal", "nominal"), ("paper-disturbance", "+1 kN at 0.7 s"))


def eng(x: float, unit: str = "m") -> str:
    """3 significant digits with an SI prefix (nm, µm, mm) for lengths; plain otherwise."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return "never"
    if unit == "m":
        a = abs(x)
        if a < TINY:
            return "< 1 pm"
        for scale, prefix in ((1e-3, "mm"), (1e-6, "µm"), (1e-9, "nm")):
            if a >= scale or scale == 1e-9:
                return f"{x / scale:.3g} {prefix}"
    return f"{x:.3g} {unit}"


def section_claims() -> str:
    from ehservo.analysis.claims import claims_markdown, evaluate_claims
    from ehservo.analysis.paper import run_paper

    text = claims_markdown(evaluate_claims(run_paper()))
    return "\n".join(line for line in text.splitlines() if not line.startswith("# ")).strip() + "\n"


def section_compare() -> str:
    from ehservo.analysis import metrics as M
    from ehservo.analysis.diagnostics import diagnose
    from ehservo.scenario import load_scenario

    rows = ["| scenario | controller | RMS e1 | max \\|e1\\| | steady state (`ss_mean_abs_e1`) | 1 kN recovery | "
            "warnings |",
            "|---|---|---|---|---|---|---|"]
    for name, label in SCENARIOS:
        for setting, clabel in COMPARED:
            sc = load_scenario(name, [setting])
            r = sc.run()
            ctx = sc.context()
            m = M.scalar_metrics(r, ctx)
            rec = M.recovery_time(r)
            t_rec = None if rec is None else rec["recovery_time"]
            rec_text = ("–" if t_rec is None else "not settled before" if math.isnan(t_rec)
                        else "never" if math.isinf(t_rec) else f"{t_rec:.3g} s")
            warns = ", ".join(d.code for d in diagnose(r, ctx) if d.severity == "warning") or "none"
            rows.append(f"| {label} | {clabel} | {eng(m['rms_e1'])} | {eng(m['max_abs_e1'])} | "
                        f"{eng(m['ss_mean_abs_e1'])} | {rec_text} | {warns} |")
    return "\n".join(rows) + "\n"


def section_montecarlo() -> str:
    from ehservo.study.montecarlo import MonteCarloConfig, run_montecarlo
    from ehservo.study.summary import pass_rates, wilson_interval

    table = run_montecarlo(MonteCarloConfig("paper-disturbance", n=MC_N, seed=MC_SEED), workers=2)
    n = len(table)
    passed = int(np.sum(table["pass"] == 1.0))
    lo, hi = wilson_interval(passed, n)
    stops = int(np.sum(np.nan_to_num(table["end_stop_time"], nan=0.0) > 0.0))
    diverged = int(np.sum(table["status"] == "diverged"))
    rates = pass_rates(table)

    def rate(flag: str) -> str:
        r = rates[flag]
        return "–" if r["rate"] is None else f"{100 * r['rate']:.1f} % of {r['applicable']}"

    return (
        f"| draws (seed {MC_SEED}) | keep all claims | 95 % interval | in layer before the load | "
        "steady state < SMC/4 | 1 kN removed within 0.5 s | end-stop contact | diverged |\n"
        "|---|---|---|---|---|---|---|---|\n"
        f"| {n} | {100 * passed / n:.1f} % | {100 * lo:.1f}–{100 * hi:.1f} % | {rate('pass_in_layer')} | "
        f"{rate('pass_steady_state')} | {rate('pass_recovery')} | {100 * stops / n:.1f} % | {diverged} |\n"
    )


#: designs compared across sensing profiles: (label, laws setting, estimator on the rig profiles)
SENSED = (
    ("SMC+FB (paper)", 'controller.laws=["smc", "fuzzy-pi"]', "eso"),
    ("SMC+FB, disturbance observer", 'controller.laws=["smc", "fuzzy-pi"]', "eso"),
    ("PID + FF", 'controller.laws=["pid"]', "direct"),
    ("super-twisting", 'controller.laws=["stsmc"]', "eso"),
    ("SMC + integral in the layer", 'controller.laws=["smc-integral"]', "eso"),
    ("ARC", 'controller.laws=["arc"]', "eso"),
    ("ADRC", 'controller.laws=["adrc"]', "eso"),
)
PROFILES = ("ideal", "rig", "position-only")


def section_sensing() -> str:
    """Each design under each sensing profile: what the controller measures decides what it achieves."""
    from ehservo.analysis import metrics as M
    from ehservo.analysis.diagnostics import diagnose
    from ehservo.scenario import load_scenario

    rows = ["| design | sensing | estimator | RMS e1 | steady state (`ss_mean_abs_e1`) | chattering | 1 kN: recovery | "
            "1 kN: max \\|e1\\| | warnings |", "|---|---|---|---|---|---|---|---|---|"]
    for label, laws, rig_est in SENSED:
        for profile in PROFILES:
            needs_d = "adrc" in laws or "disturbance observer" in label
            est = "eso" if needs_d else ("direct" if profile == "ideal" else rig_est)
            sets = [laws, f"sensing.profile={profile}", f"controller.estimator.type={est}"]
            if "disturbance observer" in label:
                sets.append("controller.smc.disturbance_observer=true")
            cells = []
            warns: list[str] = []
            for name in ("paper-nominal", "paper-disturbance"):
                sc = load_scenario(name, sets)
                r = sc.run()
                ctx = sc.context()
                m = M.scalar_metrics(r, ctx)
                warns += [d.code for d in diagnose(r, ctx) if d.severity == "warning" and d.code not in warns]
                if name == "paper-nominal":
                    cells += [eng(m["rms_e1"]), eng(m["ss_mean_abs_e1"]), f"{m['chattering']:.3g} V/s"]
                else:
                    rec = M.recovery_time(r)
                    t_rec = None if rec is None else rec["recovery_time"]
                    cells += ["–" if t_rec is None else "not settled" if math.isnan(t_rec)
                              else "never" if math.isinf(t_rec) else f"{t_rec:.3g} s", eng(m["max_abs_e1"])]
            rows.append(f"| {label} | {profile} | {est} | " + " | ".join(cells) + f" | {', '.join(warns) or 'none'} |")
    return "\n".join(rows) + "\n"


#: the estimators that give a sliding-mode law its x, v, a from the rig's measurements
RIG_ESTIMATORS = ("differentiator", "levant", "kalman", "eso")
ESTIMATED_DESIGN = 'controller.laws=["smc-integral"]'


def section_estimators() -> str:
    """Each estimator's error against the plant's true states, in the loop, under the rig profile."""
    from ehservo.scenario import load_scenario

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(x))))

    rows = ["| estimator | scenario | RMS x̂ − x | RMS v̂ − v | RMS â − a | max \\|â − a\\| | RMS e1 of the loop |",
            "|---|---|---|---|---|---|---|"]
    for est in RIG_ESTIMATORS:
        for name, label in SCENARIOS:
            r = load_scenario(name, [ESTIMATED_DESIGN, "sensing.profile=rig", f"controller.estimator.type={est}"]).run()
            dx = r["e1"] + r["x_ref"] - r["x"]
            dv = r["e2"] + r["v_ref"] - r["v"]
            da = r["e3"] + r["a_ref"] - r["a"]
            rows.append(f"| {est} | {label} | {eng(rms(dx))} | {rms(dv) * 1e3:.3g} mm/s | {rms(da):.3g} m/s² | "
                        f"{float(np.max(np.abs(da))):.3g} m/s² | {eng(rms(r['x'] - r['x_ref']))} |")
    return "\n".join(rows) + "\n"


SECTIONS: dict[str, Callable[[], str]] = {
    "sensing": section_sensing,
    "estimators": section_estimators,
    "claims": section_claims,
    "compare": section_compare,
    "montecarlo": section_montecarlo,
}


def current(text: str) -> dict[str, str]:
    """The generated sections as they stand in ``text``."""
    return {m.group("name"): m.group("body") for m in MARK.finditer(text)}


def render(text: str, fresh: dict[str, str]) -> str:
    def sub(m: re.Match[str]) -> str:
        name = m.group("name")
        return m.group(1) + fresh.get(name, m.group("body")) + m.group(4)

    return MARK.sub(sub, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of rewriting")
    parser.add_argument("--only", nargs="+", choices=sorted(SECTIONS), default=sorted(SECTIONS))
    args = parser.parse_args(argv)
    text = README.read_text(encoding="utf-8")
    have = current(text)
    fresh = {name: SECTIONS[name]() for name in args.only}
    if args.check:
        stale = [n for n in fresh if have.get(n) != fresh[n]]
        for n in stale:
            print(f"README section {n!r} differs from a fresh run:\n--- README\n{have.get(n)}\n--- fresh\n{fresh[n]}")
        return 1 if stale else 0
    missing = [n for n in fresh if n not in have]
    if missing:
        print(f"README has no markers for {missing}", file=sys.stderr)
        return 2
    README.write_text(render(text, fresh), encoding="utf-8")
    print(f"rewrote {', '.join(fresh)} in {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
