"""Controllers compared honestly: laws × scenarios (× an optional Monte Carlo), one table.

A *law choice* names what runs in ``[controller]``; the syntax (:func:`parse_law`):

- a built-in composite name (``controller.type``): ``smc``, ``smc+fuzzy``, ``pid``,
  ``fuzzy-pi``, ``open-loop`` (:data:`ehservo.control.composite.COMPOSITES`); these are
  matched first, so ``smc+fuzzy`` is the paper's SMC+FB;
- otherwise a ``+``-joined list of law names, each a registered law
  (``ehservo laws``) or an import path ``package.module:Class``, summed in that order:
  ``smc+fuzzy-pi`` (= ``smc+fuzzy``), ``stsmc+fuzzy-pi``,
  ``smc+mypkg.laws:MyLaw``. (``+`` cannot occur in a module path, so the split is unambiguous.)

Each choice runs as ``scenario.with_overrides({"controller.laws": [...]})``: the
scenario's own gain tables (``[controller.smc]``, ...) apply to the laws that have one,
the others run with their defaults; ``--set controller.<law>.<key>=...`` changes them.

Sensing axis: each (law, scenario) runs under every profile of ``sensing`` (default
:data:`DEFAULT_SENSING`: ``rig``, then ``ideal`` as its own rows), as
:meth:`Scenario.under_sensing` puts it there (:func:`sensing_overrides`): the
``[sensing]`` table becomes ``{profile = ...}`` (plus any ``--set sensing.*`` key, applied
on top of every profile), and the controller keeps its estimator when it provides what the
laws need under that profile, else it runs the laws' default estimator or the first
fallback observer. The row records the profile (``sensing``), the estimator that ran
(``estimator``) and the exact overrides (``overrides``, JSON), so
``load_scenario(scenario, sets).with_overrides(json.loads(row["overrides"])).run()`` is
that row's nominal run.

For each scenario one batch (:func:`ehservo.study.runner.run_batch`) holds, per law, the
nominal run and ``mc`` Monte Carlo draws of the study's coefficient mode (±50 % on a1,
a2, a3, b: :class:`ehservo.study.montecarlo.MonteCarloConfig`), under each sensing
profile. The draws are the same for every law and profile (common random numbers: row i
of every law is the plant ``SeedSequence(seed, spawn_key=(i,))``; the transducer noise is
that of the profile's ``sensing.seed``, the same for every law and draw), so differences
between laws are differences of the laws, not of the luck of the draw. Every row is the single-run code path, so a
table value equals the metric of ``sc.with_overrides(...).run()`` exactly.

The table has one row per (law, scenario, sensing profile): nominal metrics (RMS and max ``|e1|``, worst
steady state, overshoot, recovery time, u_rms, chattering = total variation of u per
second), diagnostics of the nominal run (end-stop time, saturation fraction, time
outside the boundary layer, limit-cycle frequency: NaN where they did not occur), the
nominal pass flag, and the Monte Carlo pass rate with its 95 % Wilson interval.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.config.fields import parse_override, set_dotted
from ehservo.control.base import LAWS, law_class
from ehservo.control.composite import COMPOSITES
from ehservo.display import duration, length
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario, load_scenario
from ehservo.sensing.chain import SensingConfig, profile_names
from ehservo.study.directories import directory_names
from ehservo.study.montecarlo import PAPER_UNCERTAINTY, MonteCarloConfig
from ehservo.study.progress import Progress
from ehservo.study.rows import STATUS_COMPLETED, STATUS_DIVERGED, RunOptions
from ehservo.study.runner import run_batch
from ehservo.study.summary import failed_mask, wilson_interval
from ehservo.study.table import KIND_FLOAT, KIND_INT, KIND_STR, BatchTable, as_column

__all__ = [
    "BUILTIN_LAWS",
    "COLUMNS",
    "DEFAULT_SCENARIOS",
    "DEFAULT_SENSING",
    "CompareConfig",
    "LawChoice",
    "check_profile",
    "default_laws",
    "markdown_table",
    "parse_law",
    "parse_sensing",
    "run_compare",
    "sensing_overrides",
    "sensing_sets",
]

#: The built-in choices that always exist.
BUILTIN_LAWS = ("smc", "smc+fuzzy", "pid", "fuzzy-pi")
#: Built-in scenarios of the comparison (issue 10).
DEFAULT_SCENARIOS = (
    "paper-nominal",
    "paper-disturbance",
    "paper-disturbance-negative",
    "sine-tracking",
    "long-stroke",
    "chirp-disturbance",
)
#: Sensing profiles of a comparison unless told otherwise: a typical industrial rig first, the
#: ideal sensor (the controller reads the true x, v, a, p_L at once) as its own rows.
DEFAULT_SENSING = ("rig", "ideal")
#: Registered laws that are parts of the built-in choices (or not a controller to compare).
_NOT_ALONE = {"smc", "fuzzy-pi", "pid", "open-loop"}

#: Nominal metric columns copied from the batch row, and the diagnostic columns.
NOMINAL_METRICS = ("rms_e1", "max_abs_e1", "ss_mean_abs_e1", "ss_max_abs_e1", "overshoot", "recovery_time", "u_rms",
                   "chattering")
DIAGNOSTICS = ("end_stop_time", "saturation_fraction", "outside_layer_time", "limit_cycle_freq")

#: (name, unit, meaning) of every column of the comparison table, in order.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("law", "-", "the law choice as given (--laws)"),
    ("laws", "-", "controller.laws it runs, '+'-joined"),
    ("scenario", "-", "scenario"),
    ("sensing", "-", "sensing profile the row ran under (--sensing)"),
    ("estimator", "-", "controller.estimator.type that ran (the controller's own if it fits the profile, else the "
     "laws' default or a fallback observer)"),
    ("status", "-", "status of the nominal run"),
    ("rms_e1", "m", "RMS of e1 (nominal run)"),
    ("max_abs_e1", "m", "max |e1|"),
    ("ss_mean_abs_e1", "m", "steady state: mean |e1| over the last half of the last rest window"),
    ("ss_max_abs_e1", "m", "worst steady state: max |e1| over the last half of every rest window"),
    ("overshoot", "m", "largest overshoot beyond a move's target"),
    ("recovery_time", "s", "disturbance recovery time (inf: never; NaN: no disturbance)"),
    ("u_rms", "V", "RMS of the applied control u (control effort)"),
    ("chattering", "V/s", "total variation of u per second"),
    ("end_stop_time", "s", "diagnostic: time beyond an end stop (NaN: none)"),
    ("saturation_fraction", "-", "diagnostic: fraction of samples saturated (NaN: below 1 %)"),
    ("outside_layer_time", "s", "diagnostic: time with |S| > phi (NaN: never or no layer)"),
    ("limit_cycle_freq", "Hz", "diagnostic: frequency of a sustained oscillation at rest (NaN: none)"),
    ("pass", "-", "nominal run keeps every applicable claim (1/0)"),
    ("mc_n", "-", "Monte Carlo draws (0: none)"),
    ("mc_pass", "-", "draws that completed and kept every applicable claim"),
    ("mc_pass_rate", "-", "mc_pass / mc_n"),
    ("mc_pass_lo", "-", "95 % Wilson interval, lower bound"),
    ("mc_pass_hi", "-", "95 % Wilson interval, upper bound"),
    ("mc_end_stop_rate", "-", "fraction of draws that touched an end stop"),
    ("mc_diverged", "-", "draws that diverged"),
    ("overrides", "-", "JSON overrides of the nominal run on the scenario with --set: "
     "load_scenario(scenario, sets).with_overrides(json.loads(overrides)).run() is that run"),
)
_STR_COLUMNS = {"law", "laws", "scenario", "sensing", "estimator", "status", "overrides"}
_INT_COLUMNS = {"mc_n", "mc_pass", "mc_diverged"}


# ----------------------------------------------------------------------------- law choices
@dataclasses.dataclass(frozen=True)
class LawChoice:
    """A law choice: the name as given and the ``controller.laws`` it runs."""

    name: str
    laws: tuple[str, ...]

    def overrides(self) -> dict[str, Any]:
        return {"controller.laws": list(self.laws)}

    def tables(self) -> tuple[str, ...]:
        """The ``[controller.<table>]`` name of each law (its class attribute ``name``)."""
        return tuple(law_class(ref, "--laws").name for ref in self.laws)


def parse_law(text: str, key: str = "--laws") -> LawChoice:
    """A law choice from its name (syntax in the module docstring); ConfigError naming ``key``."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(key, f"a law choice must be a non-empty name, got {text!r}")
    text = text.strip()
    if text in COMPOSITES:
        return LawChoice(text, tuple(COMPOSITES[text]))
    parts = tuple(p.strip() for p in text.split("+"))
    if any(not p for p in parts):
        raise ConfigError(key, f"{text!r}: empty law name between '+' signs")
    for part in parts:
        law_class(part, key)  # a registered name or an importable module:Class, else a ConfigError
    return LawChoice(text, parts)


def default_laws() -> tuple[str, ...]:
    """The built-in choices plus every other registered law (e.g. the SMC variants, when present)."""
    extra = sorted(n for n in LAWS.names() if n not in _NOT_ALONE)
    return BUILTIN_LAWS + tuple(extra)


# ----------------------------------------------------------------------------- sensing
def check_profile(name: Any, key: str = "--sensing") -> str:
    """A sensing profile: a shipped name, or a profile ``.toml`` file (returned as an absolute path).

    Checked as the scenario loader reads it (the whole ``[sensing]`` table); a ConfigError
    naming ``key`` and the allowed names otherwise.
    """
    allowed = f"one of {', '.join(profile_names())} or a profile .toml file"
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(key, f"a sensing profile must be {allowed}, got {name!r}")
    name = name.strip()
    if name not in profile_names():
        if not name.endswith(".toml"):
            raise ConfigError(key, f"unknown sensing profile {name!r}; {allowed}")
        name = str(Path(name).resolve())
    try:
        SensingConfig.from_config({"profile": name})
    except ConfigError as exc:
        raise ConfigError(key, exc.message if exc.key == "sensing.profile" else str(exc)) from None
    return name


def parse_sensing(text: str | Sequence[str], key: str = "--sensing") -> tuple[str, ...]:
    """``rig,ideal`` (or a list of names) → checked profiles, in order; none twice."""
    items = text.split(",") if isinstance(text, str) else [str(x) for x in text]
    names = tuple(check_profile(x, key) for x in items)
    if not names:
        raise ConfigError(key, f"name at least one sensing profile ({', '.join(profile_names())})")
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise ConfigError(key, f"{dup[0]!r} is named twice")
    return names


def sensing_sets(sets: Sequence[str], key: str = "--set") -> dict[str, Any]:
    """The ``sensing.*`` keys among ``--set`` texts: applied on top of every profile of a study.

    ``sensing.profile`` (or the whole table) is refused: the study's profile option chooses it.
    """
    out: dict[str, Any] = {}
    for text in sets:
        k, v = parse_override(text)
        if k in ("sensing", "sensing.profile"):
            raise ConfigError(key, f"{k} is chosen by --sensing (a profile name or file), not by --set")
        if k.startswith("sensing."):
            out[k] = v
    return out


def _base_dir(source: str) -> Path | None:
    """Where relative paths of a scenario are read from (as :mod:`ehservo.scenario` does)."""
    return None if source.startswith(("builtin:", "<")) else Path(source).parent


def sensing_overrides(sc: Scenario, profile: str, sets: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The overrides that put ``sc`` on a rig of sensing ``profile``, its estimator chosen to fit the laws.

    Those of :meth:`Scenario.under_sensing` (``{"sensing": {"profile": ...}}`` and, when the
    controller's own estimator does not provide what the laws need under the profile,
    ``{"controller.estimator": {"type": ...}}``), with the ``sensing.*`` keys of ``sets``
    (:func:`sensing_sets`) in the sensing table; equal to ``under_sensing`` without them (tested).
    """
    table: dict[str, Any] = {"profile": profile}
    for key, value in (sets or {}).items():
        set_dotted(table, key.removeprefix("sensing."), value)
    sensing = SensingConfig.from_config(table, _base_dir(sc.source))
    est = sc.controller.estimator_for(sensing)
    out: dict[str, Any] = {"sensing": table}
    if est != sc.controller.estimator.ref:
        out["controller.estimator"] = {"type": est}
    return out


def law_under_sensing(base: Scenario, choice: LawChoice, profile: str,
                      sets: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The overrides of ``choice`` on ``base`` under ``profile``: its laws, then :func:`sensing_overrides`.

    The laws are put on the base under ideal sensing first (only to read the controller's
    estimator: a scenario whose own sensing lacks what the laws need is no error here).
    """
    probe = base.with_overrides({**choice.overrides(), "sensing": {"profile": "ideal"}})
    return {**choice.overrides(), **sensing_overrides(probe, profile, sets)}


# ----------------------------------------------------------------------------- configuration
@dataclasses.dataclass(frozen=True)
class CompareConfig:
    """What determines a comparison table (execution does not).

    Attributes
    ----------
    laws:
        Law choices (:func:`parse_law`).
    scenarios:
        Built-in scenario names or scenario files.
    mc:
        Monte Carlo draws per (law, scenario); 0 = nominal runs only.
    seed:
        Root seed of the draws (the same draws for every law and scenario).
    sets:
        ``key=value`` overrides applied to every scenario.
    uncertainty:
        δ of the coefficient mode (±50 % by default, the paper's).
    sensing:
        Sensing profiles every (law, scenario) runs under (:func:`sensing_overrides`): shipped
        names (``ideal``, ``rig``, ``position-only``) or profile ``.toml`` files (kept as
        absolute paths). Default: ``rig``, then ``ideal``.
    """

    laws: tuple[str, ...] = BUILTIN_LAWS
    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    mc: int = 0
    seed: int = 2002
    sets: tuple[str, ...] = ()
    uncertainty: float = PAPER_UNCERTAINTY
    sensing: tuple[str, ...] = DEFAULT_SENSING

    def __post_init__(self) -> None:
        if not self.laws:
            raise ConfigError("--laws", "name at least one law")
        if not self.scenarios:
            raise ConfigError("--scenarios", "name at least one scenario")
        if isinstance(self.mc, bool) or not isinstance(self.mc, int) or self.mc < 0:
            raise ConfigError("--mc", f"must be an integer >= 0, got {self.mc!r}")
        for what, items in (("--laws", self.laws), ("--scenarios", self.scenarios)):
            dup = sorted({x for x in items if list(items).count(x) > 1})
            if dup:
                raise ConfigError(what, f"{dup[0]!r} is named twice")
        if not isinstance(self.sensing, str | Sequence):
            raise ConfigError("--sensing", f"must be a list of sensing profiles (or 'rig,ideal'), got {self.sensing!r}")
        object.__setattr__(self, "sensing", parse_sensing(self.sensing))
        sensing_sets(self.sets)  # --set sensing.profile is refused: --sensing chooses it

    def choices(self) -> list[LawChoice]:
        return [parse_law(name) for name in self.laws]

    def montecarlo(self, scenario: str) -> MonteCarloConfig:
        """The Monte Carlo of one scenario (its draws; ``n`` at least 1 so it validates)."""
        return MonteCarloConfig(scenario=scenario, n=max(1, self.mc), seed=self.seed, sets=self.sets,
                                uncertainty=self.uncertainty)

    def to_config(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def overrides(self, base: Scenario, choice: LawChoice, profile: str) -> dict[str, Any]:
        """The overrides of the nominal run of ``choice`` under ``profile`` on ``base`` (the scenario with ``sets``)."""
        return law_under_sensing(base, choice, profile, sensing_sets(self.sets))


@dataclasses.dataclass(frozen=True)
class CompareResult:
    """The comparison table and the per-scenario batch tables (every run: nominal and draws)."""

    table: BatchTable
    runs: Mapping[str, BatchTable]


def _scenario_rows(
    config: CompareConfig, choices: Sequence[LawChoice], base: Scenario, mc: MonteCarloConfig
) -> tuple[list[dict[str, Any]], dict[str, list[Any]], dict[tuple[str, str], dict[str, Any]]]:
    """Variants of one scenario's batch: per law and sensing profile the nominal run, then the draws.

    The same draws for every law and profile. Also returns the nominal overrides per (law, profile).
    """
    draws = [mc.draw(i, base) for i in range(config.mc)]
    variants: list[dict[str, Any]] = []
    inputs: dict[str, list[Any]] = {"law": [], "sensing": [], "estimator": [], "draw": []}
    nominal: dict[tuple[str, str], dict[str, Any]] = {}
    for choice in choices:
        for profile in config.sensing:
            head = config.overrides(base, choice, profile)
            nominal[(choice.name, profile)] = head
            est = base.with_overrides(head).controller.estimator.ref  # the estimator that runs
            for i, (_, ov) in enumerate([({}, {}), *draws]):
                variants.append({**head, **ov})
                inputs["law"].append(choice.name)
                inputs["sensing"].append(profile)
                inputs["estimator"].append(est)
                inputs["draw"].append(i - 1)  # -1: the nominal run
    return variants, inputs, nominal


def _aggregate(choice: LawChoice, scenario: str, profile: str, runs: BatchTable,
               overrides: Mapping[str, Any]) -> dict[str, Any]:
    rows = runs.select((runs["law"] == choice.name) & (runs["sensing"] == profile))
    nominal = rows.row(int(np.nonzero(rows["draw"] == -1)[0][0]))
    out: dict[str, Any] = {"law": choice.name, "laws": "+".join(choice.laws), "scenario": scenario,
                           "sensing": profile, "estimator": nominal["estimator"], "status": nominal["status"],
                           "overrides": json.dumps(dict(overrides), sort_keys=True)}
    for name in (*NOMINAL_METRICS, *DIAGNOSTICS, "pass"):
        out[name] = float(nominal[name])
    draws = rows.select(rows["draw"] >= 0)
    n = len(draws)
    k = n - int(np.sum(failed_mask(draws))) if n else 0
    lo, hi = wilson_interval(k, n)
    end_stop = draws["end_stop_time"] if n else np.zeros(0)
    out.update({
        "mc_n": n,
        "mc_pass": k,
        "mc_pass_rate": k / n if n else math.nan,
        "mc_pass_lo": lo,
        "mc_pass_hi": hi,
        "mc_end_stop_rate": float(np.mean(np.nan_to_num(end_stop) > 0)) if n else math.nan,
        "mc_diverged": int(np.sum(draws["status"] == STATUS_DIVERGED)) if n else 0,
    })
    return out


def run_compare(
    config: CompareConfig,
    *,
    workers: int | None = None,
    dask: Any = None,
    chunk_size: int | None = None,
    out_dir: str | Path | None = None,
    progress: bool = False,
) -> CompareResult:
    """Run the comparison; returns the table (one row per law × scenario × sensing profile) and every run.

    With ``out_dir`` finished chunks are kept in ``out_dir/runs/<scenario>/chunks``, so an
    interrupted comparison resumes. Execution (``workers``, ``dask``, ``chunk_size``) never
    changes the table.
    """
    choices = config.choices()
    options = RunOptions(auto_step=True)  # as the Monte Carlo; a no-op on a plant the step suits
    records: list[dict[str, Any]] = []
    runs: dict[str, BatchTable] = {}
    names = directory_names(config.scenarios)
    for scenario in config.scenarios:
        mc = config.montecarlo(scenario)
        base = mc.base() if config.mc else load_scenario(scenario, list(config.sets))
        variants, inputs, nominal = _scenario_rows(config, choices, base, mc)
        where = None if out_dir is None else Path(out_dir) / "runs" / names[scenario]
        table = run_batch(
            base, variants, inputs=inputs, input_units={"law": "-", "sensing": "-", "estimator": "-", "draw": "-"},
            options=options,
            workers=workers, dask=dask, chunk_size=chunk_size, out_dir=where,
            progress=Progress(len(variants), f"compare {scenario}", enabled=progress),
            meta={"compare": config.to_config(), "scenario": scenario},
        )
        runs[scenario] = table
        records.extend(_aggregate(choice, scenario, profile, table, nominal[(choice.name, profile)])
                       for choice in choices for profile in config.sensing)
    cols: dict[str, np.ndarray] = {}
    for name, _, _ in COLUMNS:
        kind = KIND_STR if name in _STR_COLUMNS else KIND_INT if name in _INT_COLUMNS else KIND_FLOAT
        cols[name] = as_column([r[name] for r in records], kind)
    units = {name: unit for name, unit, _ in COLUMNS}
    return CompareResult(BatchTable(cols, units, {"compare": config.to_config()}), runs)


# ----------------------------------------------------------------------------- markdown
def _diagnostics(r: Mapping[str, Any]) -> str:
    parts = []
    if r["end_stop_time"] > 0:
        parts.append(f"end stop {duration(r['end_stop_time'])}")
    if r["saturation_fraction"] > 0:
        parts.append(f"saturated {100 * r['saturation_fraction']:.2g} %")
    if r["outside_layer_time"] > 0:
        parts.append(f"outside layer {duration(r['outside_layer_time'])}")
    if r["limit_cycle_freq"] > 0:
        parts.append(f"limit cycle {r['limit_cycle_freq']:.3g} Hz")
    return ", ".join(parts) or "none"


def _pass_rate(r: Mapping[str, Any]) -> str:
    if not r["mc_n"]:
        return "–"
    rate = (f"{100 * r['mc_pass_rate']:.1f} % ({100 * r['mc_pass_lo']:.0f}–{100 * r['mc_pass_hi']:.0f} %) "
            f"of {r['mc_n']}")
    if r["mc_end_stop_rate"] > 0:
        rate += f"; end stop {100 * r['mc_end_stop_rate']:.0f} %"
    return rate


def _profile_label(profile: str) -> str:
    """A shipped profile by name, a profile file by its file name."""
    return profile if profile in profile_names() else Path(profile).name


def markdown_table(table: BatchTable) -> str:
    """The comparison table as Markdown, values with units; the Monte Carlo column with its 95 % interval.

    ``sensing`` is the profile the row ran under, ``estimator`` what gave the laws their states.
    """
    head = ["scenario", "law", "sensing", "estimator", "RMS e1", "max \\|e1\\|", "steady state (mean, last rest)",
            "steady state (worst)", "overshoot",
            "recovery", "u_rms [V]", "chattering [V/s]", "diagnostics (nominal)", "pass (nominal)",
            "Monte Carlo pass rate (95 % CI)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table.to_records():
        ok = r["status"] == STATUS_COMPLETED
        cells = [
            r["scenario"], r["law"], _profile_label(r["sensing"]), r["estimator"],
            length(r["rms_e1"]), length(r["max_abs_e1"]), length(r["ss_mean_abs_e1"]), length(r["ss_max_abs_e1"]),
            length(r["overshoot"]),
            duration(r["recovery_time"]),
            f"{r['u_rms']:.3g}" if ok else "–", f"{r['chattering']:.3g}" if ok else "–",
            _diagnostics(r) if ok else r["status"],
            ("yes" if r["pass"] == 1 else "no") if ok else "no",
            _pass_rate(r),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
