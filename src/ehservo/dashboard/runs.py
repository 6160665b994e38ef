"""One run as the page shows it, and what the page exports from it (signals CSV, scenario TOML, fuzzy maps)."""

from __future__ import annotations

import dataclasses

from ehservo import __version__
from ehservo.analysis.context import RunContext
from ehservo.analysis.diagnostics import Diagnostic
from ehservo.dashboard.settings import Settings
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.scenario import Scenario
from ehservo.sim.result import Result

__all__ = ["SHOWN_SIGNALS", "RunView", "control_parts", "fuzzy_systems", "scenario_toml", "shown_signals_csv"]

#: Signals the page plots and exports as CSV (those the run has, in this order).
SHOWN_SIGNALS = ("t", "x_ref", "x", "e1", "u", "u_cmd", "S", "x_v", "p_L")



@dataclasses.dataclass(frozen=True)
class RunView:
    """One run as the page shows it: the result, its context, metrics, diagnostics, and what it cost."""

    settings: Settings
    scenario: Scenario
    result: Result
    context: RunContext
    metrics: dict[str, float]
    diagnostics: list[Diagnostic]
    run_time: float

    @property
    def worst(self) -> str:
        """``diverged``, ``warning``, ``info`` or ``clean``: how prominently the page flags this run."""
        if not self.result.ok:
            return "diverged"
        severities = {d.severity for d in self.diagnostics}
        return "warning" if "warning" in severities else "info" if severities else "clean"


def shown_signals_csv(result: Result) -> str:
    """The plotted signals (plus each law's parts of u) as CSV, in the format of ``ehservo run``'s signals.csv."""
    names = [n for n in _shown_names(result)]
    sub = Result({n: result[n] for n in names}, {n: result.units[n] for n in names}, {})
    return sub.csv_text()


def _shown_names(result: Result) -> list[str]:
    parts = control_parts(result)
    base = [n for n in SHOWN_SIGNALS if n in result]
    i = base.index("u") + 1 if "u" in base else len(base)
    return base[:i] + [p for p in parts if p not in base] + base[i:]


def control_parts(result: Result) -> list[str]:
    """The laws' contributions to u in the run (u_eq, u_sw, u_fb, ...): controller signals in volts."""
    sc = result.scenario
    if sc is None:
        return []
    names = []
    for spec in sc.controller.laws:
        names += [s.name for s in spec.law.signals if s.unit == "V" and s.name in result]
    return names


def scenario_toml(sc: Scenario, settings: Settings) -> str:
    """The complete scenario as TOML (its resolved configuration): ``ehservo run FILE`` repeats the run exactly."""
    import tomli_w

    head = [
        f"# exported by the ehservo {__version__} dashboard from scenario {settings.scenario!r}",
        f"# changes: {settings.changes()}",
        f"# same run: {settings.run_command()}",
        "",
    ]
    return "\n".join(line.replace("\n", " ") if line else line for line in head) + tomli_w.dumps(
        sc.resolved_config())



def fuzzy_systems(sc: Scenario) -> list[tuple[str, MamdaniSystem]]:
    """The fuzzy systems the scenario's controller runs, as (law name, normalised system)."""
    out: list[tuple[str, MamdaniSystem]] = []
    for spec in sc.controller.laws:
        cfg = spec.config
        if hasattr(cfg, "named_system"):  # the fuzzy PI: the paper's system or one from a file
            out.append((spec.law.name, cfg.named_system().system))
        elif spec.law.name == "smc-fuzzy-pd":
            from ehservo.control.smc_fuzzy_pd import fuzzy_pd_system

            out.append((spec.law.name, fuzzy_pd_system(cfg.inference)))
        elif spec.law.name == "smc-fuzzy-tuning":
            from ehservo.control.smc_fuzzy_tuning import tuning_system

            out.append((spec.law.name, tuning_system()))
    return out
