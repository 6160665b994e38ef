"""Robust tuning of a law's gains: differential evolution over scenarios × Monte Carlo draws.

Objective of a candidate (gains g), over the training scenarios S and N draws of the
study's coefficient mode (±50 % on a1, a2, a3, b; :class:`~ehservo.study.montecarlo.MonteCarloConfig`)::

    J(g) = w_failure · (failed draws / (|S|·N))                 failure rate under the claims
         + w_rms     · mean_S(nominal RMS e1) / RMS_REFERENCE   (the paper's SMC+FB: ~40 µm)
         + w_effort  · mean_S(nominal u_rms) / U_REFERENCE      (10 V = u_max)

A draw *fails* unless it completes and keeps every applicable claim (the batch's
``pass`` flag, thresholds :class:`ehservo.analysis.claims.PassCriteria`). With N = 0 the
failure rate is that of the nominal runs. A candidate whose nominal run does not
complete gets :data:`NOMINAL_PENALTY` for its RMS term.

Sensing: every run of the objective, of the validation and of the front is on a rig of
sensing profile ``sensing`` (default ``rig``: the controller reads a 1 µm position
transducer and 16-bit pressure transducers with one sample of delay, not the true
states), placed there as :meth:`Scenario.under_sensing` does
(:func:`ehservo.study.compare.sensing_overrides`): the controller keeps its estimator
(the scenario's, or ``--set controller.estimator.*``) when it provides what the laws need
under the profile, else it runs the laws' default estimator or the first fallback
observer. ``tuned.toml`` (:func:`gains_toml`) is the first training scenario with the
tuned gains, its ``[sensing]`` table and the estimator that ran, so it loads and reruns
under the same sensing.

Common random numbers: every candidate sees the same draws (row i is the plant of
``SeedSequence(seed, spawn_key=(i,))``), so J is a deterministic function of g and
candidates are compared on the same plants.

Optimiser: :func:`scipy.optimize.differential_evolution` — maintained, derivative-free
(J is piecewise constant in its failure term), bounded, reproducible by ``seed=``, and
its ``workers=`` accepts a map-like callable: ours evaluates a whole generation as one
batch per scenario (candidates × (1 + N) rows) on the study executors (process pool or
Dask), so a generation runs in parallel. ``polish=False`` (a gradient polish is
meaningless on a failure rate), ``updating="deferred"`` (required with ``workers``).
Log-scaled gains are searched in log10.

Resume: every evaluated candidate is stored in ``OUT/evaluations.csv`` after each
generation (components, keyed by a hash of the configuration and the exact gain
values), and a generation's finished chunks in ``OUT/work``. A resumed run (same
configuration) replays DE from its seed: the same candidates come up in the same order,
their values are read instead of simulated, and the result is identical to an
uninterrupted run (tested), also with a larger ``maxiter`` than the interrupted one.

Validation: the tuned gains on *fresh* draws (another seed, default
:data:`DEFAULT_VALIDATION_DRAWS`), with the 95 % Wilson interval of the pass rate: the
number that counts, never the training draws. :func:`failure_profile` says what the
failing validation draws have in common (claims broken, diagnostics, factor ranges).

Pareto front: of every evaluated candidate, the non-dominated ones in (mean nominal RMS
e1, training failure rate) (:func:`pareto_indices`); :func:`validate_front` runs a few of
them, spread along the front, on the same fresh draws (docs/compare-and-tune.md, "Pareto
front").
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo.analysis.diagnostics import DIAGNOSTIC_COLUMNS
from ehservo.config.fields import fields_of
from ehservo.control.base import law_class
from ehservo.errors import ConfigError
from ehservo.outputs import write_files_atomically
from ehservo.scenario import Scenario
from ehservo.study.compare import LawChoice, check_profile, law_under_sensing, parse_law, sensing_sets
from ehservo.study.execution import directory_names
from ehservo.study.montecarlo import MAX_SEED, PAPER_UNCERTAINTY, CoefficientFactors, MonteCarloConfig
from ehservo.study.runner import FLAG_COLUMNS, STATUS_COMPLETED, RunOptions, run_batch
from ehservo.study.summary import failed_mask, wilson_interval
from ehservo.study.table import BatchTable

__all__ = [
    "DEFAULT_FRONT_DRAWS",
    "DEFAULT_FRONT_POINTS",
    "DEFAULT_TUNE_SENSING",
    "DEFAULT_VALIDATION_DRAWS",
    "GOAL_PASS_RATE",
    "PARETO",
    "RMS_REFERENCE",
    "U_REFERENCE",
    "Evaluation",
    "Gain",
    "TuneConfig",
    "TuneResult",
    "Validation",
    "Weights",
    "check_config",
    "check_fronts_comparable",
    "check_resume",
    "default_gains",
    "failure_profile",
    "front_picks",
    "front_points",
    "gains_toml",
    "load_front",
    "pareto_csv",
    "pareto_front",
    "pareto_indices",
    "parse_gain",
    "parse_weights",
    "tune",
    "tuned_scenario",
    "tuned_sensing",
    "validate",
    "validate_front",
]

#: The sensing profile of a tuning unless told otherwise: a typical industrial rig (issue 17).
DEFAULT_TUNE_SENSING = "rig"
#: Normalisation of the nominal RMS e1 [m]: the paper's SMC+FB on paper-nominal (39.9 µm).
RMS_REFERENCE = 40e-6
#: The robustness goal of issue 10: every claim kept in at least this share of the ±50 % draws,
#: with a nominal RMS e1 no worse than :data:`RMS_REFERENCE`.
GOAL_PASS_RATE = 0.95
#: Normalisation of u_rms [V]: u_max.
U_REFERENCE = 10.0
#: RMS term of a candidate whose nominal run did not complete (or is not finite).
NOMINAL_PENALTY = 1e3
DEFAULT_VALIDATION_DRAWS = 10_000
#: The validation seed, unless given: the training seed plus this (different draws).
VALIDATION_SEED_OFFSET = 1_000_003
EVALUATIONS = "evaluations.csv"
_MAGIC = "# ehservo-tune"


# ----------------------------------------------------------------------------- gains
@dataclasses.dataclass(frozen=True)
class Gain:
    """A tuned key (``controller.<law>.<key>``), its bounds, and whether it is searched in log scale."""

    key: str
    lo: float
    hi: float
    log: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise ConfigError(self.key, f"bounds must be finite with LO < HI, got {self.lo:g}:{self.hi:g}")
        if self.log and self.lo <= 0:
            raise ConfigError(self.key, f"a log-scaled gain needs LO > 0, got {self.lo:g}")

    def bounds(self) -> tuple[float, float]:
        return (math.log10(self.lo), math.log10(self.hi)) if self.log else (self.lo, self.hi)

    def value(self, u: float) -> float:
        """The gain for the optimiser's coordinate ``u`` (clipped into the bounds)."""
        v = 10.0 ** float(u) if self.log else float(u)
        return min(max(v, self.lo), self.hi)

    def text(self) -> str:
        return f"{self.key}={self.lo!r}:{self.hi!r}" + (":log" if self.log else "")


def _resolve_key(key: str, choice: LawChoice) -> str:
    """``K`` / ``smc.K`` / ``controller.smc.K`` → ``controller.smc.K`` (checked against the laws' configs)."""
    parts = key.split(".")
    if parts[0] == "controller":
        parts = parts[1:]
    tables = choice.tables()
    keys_of = {t: {i.key for i in fields_of(law_class(ref, "--gain").Config)} for t, ref in zip(tables, choice.laws)}
    if len(parts) == 1:
        owners = [t for t in tables if parts[0] in keys_of[t]]
        if len(owners) != 1:
            what = "no law" if not owners else f"several laws ({', '.join(owners)})"
            raise ConfigError("--gain", f"{key!r}: {what} of {choice.name!r} has this key; write LAW.KEY")
        return f"controller.{owners[0]}.{parts[0]}"
    if len(parts) == 2 and parts[0] in keys_of:
        if parts[1] not in keys_of[parts[0]]:
            raise ConfigError("--gain", f"{key!r}: law {parts[0]!r} has no key {parts[1]!r}; "
                              f"it has {', '.join(sorted(keys_of[parts[0]]))}")
        return f"controller.{parts[0]}.{parts[1]}"
    raise ConfigError("--gain", f"{key!r} is not a key of the laws of {choice.name!r} ({', '.join(tables)})")


def parse_gain(text: str, choice: LawChoice) -> Gain:
    """``KEY=LO:HI[:log]`` → :class:`Gain` (KEY as ``K``, ``smc.K`` or ``controller.smc.K``)."""
    key, sep, rest = str(text).partition("=")
    parts = rest.split(":")
    if not sep or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] not in ("log", "lin")):
        raise ConfigError("--gain", f"{text!r}: must look like KEY=LO:HI or KEY=LO:HI:log")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError("--gain", f"{text!r}: LO and HI must be numbers") from None
    return Gain(_resolve_key(key.strip(), choice), lo, hi, len(parts) == 3 and parts[2] == "log")


def default_gains(choice: LawChoice) -> tuple[Gain, ...]:
    """The gains each law declares tunable (``Law.tunable = {key: (lo, hi, log)}``)."""
    out = []
    for table, ref in zip(choice.tables(), choice.laws):
        for key, (lo, hi, log) in law_class(ref, "--gain").tunable.items():
            out.append(Gain(f"controller.{table}.{key}", float(lo), float(hi), bool(log)))
    if not out:
        raise ConfigError("--gain", f"the laws of {choice.name!r} declare no tunable gains; name them with --gain")
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class Weights:
    """Weights of the objective's terms (module docstring)."""

    failure: float = 1.0
    rms: float = 0.1
    effort: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError("--weights", f"{f.name} must be a finite number >= 0, got {v!r}")

    def objective(self, failure_rate: float, rms_e1: float, u_rms: float) -> float:
        rms_term = rms_e1 / RMS_REFERENCE if math.isfinite(rms_e1) else NOMINAL_PENALTY
        effort_term = u_rms / U_REFERENCE if math.isfinite(u_rms) else NOMINAL_PENALTY
        return self.failure * failure_rate + self.rms * rms_term + self.effort * effort_term


def parse_weights(text: str | None) -> Weights:
    """``failure=1,rms=0.1,effort=0`` (any subset; the rest keep their defaults)."""
    if not text:
        return Weights()
    names = {f.name for f in dataclasses.fields(Weights)}
    values: dict[str, float] = {}
    for item in text.split(","):
        k, sep, v = item.partition("=")
        k = k.strip()
        if not sep or k not in names:
            raise ConfigError("--weights", f"{item!r}: expected NAME=VALUE with NAME one of {', '.join(sorted(names))}")
        try:
            values[k] = float(v)
        except ValueError:
            raise ConfigError("--weights", f"{item!r}: {v!r} is not a number") from None
    return Weights(**values)


# ----------------------------------------------------------------------------- configuration
@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """Everything that determines a tuning result (the executors do not).

    ``law`` is a law choice (:func:`ehservo.study.compare.parse_law`); ``gains`` default
    to the laws' ``tunable`` declarations; ``sensing`` is the sensing profile every run is
    on (a shipped name or a profile ``.toml`` file, kept as an absolute path; default ``rig``).
    """

    law: str
    scenarios: tuple[str, ...] = ("paper-nominal", "paper-disturbance")
    draws: int = 20
    seed: int = 2002
    gains: tuple[Gain, ...] = ()
    weights: Weights = dataclasses.field(default_factory=Weights)
    maxiter: int = 10
    popsize: int = 10
    tol: float = 0.01
    sets: tuple[str, ...] = ()
    uncertainty: float = PAPER_UNCERTAINTY
    sensing: str = DEFAULT_TUNE_SENSING

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensing", check_profile(self.sensing, "--sensing"))
        sensing_sets(self.sets)  # --set sensing.profile is refused: --sensing chooses it
        if not self.scenarios:
            raise ConfigError("--scenarios", "name at least one scenario")
        for name, minimum in (("draws", 0), ("maxiter", 1), ("popsize", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
                raise ConfigError(f"--{name}", f"must be an integer >= {minimum}, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ConfigError("--seed", f"must be an integer in [0, 2**63), got {self.seed!r}")
        if not self.gains:
            object.__setattr__(self, "gains", default_gains(self.choice))
        keys = [g.key for g in self.gains]
        if len(set(keys)) != len(keys):
            raise ConfigError("--gain", "a gain is named twice")

    @property
    def choice(self) -> LawChoice:
        return parse_law(self.law, "law")

    def head(self, base: Scenario) -> dict[str, Any]:
        """The overrides of every run on ``base``: the laws, then the sensing profile and its estimator."""
        return law_under_sensing(base, self.choice, self.sensing, sensing_sets(self.sets))

    def evaluation_config(self) -> dict[str, Any]:
        """What one candidate's value depends on (its cache key includes the hash of this)."""
        return {"version": __version__, "laws": list(self.choice.laws), "scenarios": list(self.scenarios),
                "draws": self.draws, "seed": self.seed, "sets": list(self.sets), "uncertainty": self.uncertainty,
                "keys": [g.key for g in self.gains], "sensing": self.sensing}

    def to_config(self) -> dict[str, Any]:
        return {"law": self.law, "laws": list(self.choice.laws), "scenarios": list(self.scenarios),
                "draws": self.draws, "seed": self.seed, "gains": [g.text() for g in self.gains],
                "weights": dataclasses.asdict(self.weights), "maxiter": self.maxiter, "popsize": self.popsize,
                "tol": self.tol, "sets": list(self.sets), "uncertainty": self.uncertainty, "sensing": self.sensing}


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()


def rms_column(scenario: str) -> str:
    """Column of the nominal RMS e1 [m] on one scenario (``rms_e1@paper-nominal``)."""
    return f"rms_e1@{scenario}"


# ----------------------------------------------------------------------------- evaluation
@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Components of one candidate's objective."""

    gains: tuple[float, ...]
    n_fail: int
    n_runs: int
    rms_e1: float  # mean nominal RMS e1 over the scenarios [m] (NaN if a nominal run did not complete)
    u_rms: float  # mean nominal u_rms [V]
    rms_each: tuple[float, ...] = ()  # nominal RMS e1 [m] per scenario, in the configuration's order

    @property
    def failure_rate(self) -> float:
        return self.n_fail / self.n_runs


@dataclasses.dataclass
class Execution:
    """Where batches run (never changes a value)."""

    workers: int | None = None
    dask: Any = None
    chunk_size: int | None = None
    progress: bool = False


def evaluate_many(
    config: TuneConfig, candidates: Sequence[Mapping[str, float]], *, draws: int, seed: int,
    execution: Execution, work_dir: Path | None,
) -> list[Evaluation]:
    """Evaluate candidates (gain key → value) on ``draws`` draws of ``seed``: one batch per scenario."""
    n_rows = 1 + draws
    per: list[dict[str, list[Any]]] = [{"fail": [], "rms": [], "u": []} for _ in candidates]
    options = RunOptions(auto_step=True)
    for scenario in config.scenarios:
        mc = MonteCarloConfig(scenario=scenario, n=max(1, draws), seed=seed, sets=config.sets,
                              uncertainty=config.uncertainty)
        base: Scenario = mc.base()
        head = config.head(base)
        plants: list[dict[str, Any]] = [{}] + [mc.draw(i, base)[1] for i in range(draws)]
        variants = [{**head, **dict(c), **p} for c in candidates for p in plants]
        where = None if work_dir is None else work_dir / directory_names(config.scenarios)[scenario]
        table = run_batch(base, variants, options=options, workers=execution.workers, dask=execution.dask,
                          chunk_size=execution.chunk_size, out_dir=where, progress=execution.progress)
        failed = failed_mask(table)
        for j, acc in enumerate(per):
            rows = slice(j * n_rows, (j + 1) * n_rows)
            nominal = table.row(j * n_rows)
            ok = nominal["status"] == STATUS_COMPLETED
            acc["rms"].append(float(nominal["rms_e1"]) if ok else math.nan)
            acc["u"].append(float(nominal["u_rms"]) if ok else math.nan)
            acc["fail"].append(failed[rows][1:] if draws else failed[rows][:1])
    out = []
    for c, acc in zip(candidates, per):
        fails = np.concatenate(acc["fail"])
        out.append(Evaluation(tuple(float(v) for v in c.values()), int(np.sum(fails)), int(fails.size),
                              float(np.mean(acc["rms"])), float(np.mean(acc["u"])), tuple(acc["rms"])))
    return out


class _Cache:
    """Evaluated candidates by hash (configuration + exact gain values), persisted as CSV."""

    FIELDS = ("key", "n_fail", "n_runs", "rms_e1", "u_rms")

    def __init__(self, config: TuneConfig, path: Path | None, resume: bool) -> None:
        self.config_digest = _digest(config.evaluation_config())
        self.keys = [g.key for g in config.gains]
        self.rms_keys = [rms_column(s) for s in config.scenarios]
        self.path = path
        self.items: dict[str, Evaluation] = {}
        if path is not None and resume and path.exists():
            self._load(path)

    def key(self, gains: Sequence[float]) -> str:
        return _digest({"config": self.config_digest, "gains": [repr(float(g)) for g in gains]})[:32]

    def _load(self, path: Path) -> None:
        from ehservo.config.files import read_csv_text, show_path

        # the safe reader: not UTF-8, a FIFO or a device, or too large is one line, not a traceback
        lines = read_csv_text(path, "--resume").splitlines()
        shown = show_path(path)
        if not lines or lines[0] != f"{_MAGIC} {self.config_digest}":
            raise ConfigError("--resume", f"{shown} holds evaluations of another tuning configuration; "
                              "use another --out or run without --resume")
        try:
            reader = csv.DictReader(lines[1:], strict=True)
            fieldnames = reader.fieldnames or ()
        except csv.Error:
            fieldnames = ()
        missing = [k for k in (*self.FIELDS, *self.rms_keys, *self.keys) if k not in fieldnames]
        if missing:
            raise ConfigError("--resume", f"{shown} has no column {missing[0]!r} (written by another ehservo "
                              "version?); use another --out or run without --resume")
        try:
            for row in reader:
                gains = tuple(float(row[k]) for k in self.keys)
                e = Evaluation(gains, int(row["n_fail"]), int(row["n_runs"]), float(row["rms_e1"]),
                               float(row["u_rms"]), tuple(float(row[k]) for k in self.rms_keys))
                if not 0 <= e.n_fail <= e.n_runs or e.n_runs < 1 or len(row["key"]) != 32:
                    raise ValueError("counts out of range")
                self.items[row["key"]] = e
        except (ValueError, TypeError, csv.Error):  # a cell that is not its column's number (None: a short row)
            raise ConfigError("--resume", f"{shown} is damaged at line {reader.line_num + 1} (not a table this "
                              "command wrote); remove it or run without --resume") from None

    def save(self) -> None:
        if self.path is None:
            return
        buf = io.StringIO()
        buf.write(f"{_MAGIC} {self.config_digest}\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([*self.FIELDS, *self.rms_keys, *self.keys])
        for k, e in self.items.items():
            w.writerow([k, e.n_fail, e.n_runs, repr(e.rms_e1), repr(e.u_rms), *(repr(r) for r in e.rms_each),
                        *(repr(g) for g in e.gains)])
        write_files_atomically(self.path.parent, {self.path.name: buf.getvalue()})


# ----------------------------------------------------------------------------- optimisation
@dataclasses.dataclass(frozen=True)
class TuneResult:
    """The tuned gains, their training evaluation, the convergence history and the DE result."""

    config: TuneConfig
    gains: Mapping[str, float]
    objective: float
    training: Evaluation
    history: tuple[Mapping[str, Any], ...]
    evaluations: int
    computed: int
    message: str
    candidates: tuple[Evaluation, ...] = ()  # every candidate in evaluations.csv (incl. earlier runs' on resume)

    @property
    def front(self) -> tuple[Evaluation, ...]:
        """The non-dominated candidates (min nominal RMS e1, min training failure rate), by increasing RMS."""
        return tuple(pareto_front(self.candidates))

    def summary(self) -> dict[str, Any]:
        t = self.training
        k = t.n_runs - t.n_fail
        return {
            "version": __version__,
            "configuration": self.config.to_config(),
            "gains": dict(self.gains),
            "objective": self.objective,
            "training": {"draws_total": t.n_runs, "pass": k, "pass_rate": k / t.n_runs,
                         "pass_rate_ci95": wilson_interval(k, t.n_runs), "rms_e1": t.rms_e1, "u_rms": t.u_rms},
            "history": list(self.history),
            "candidates_evaluated": self.evaluations,
            "candidates_simulated": self.computed,
            "optimizer": self.message,
        }


class _EvaluationFailed(Exception):
    """Carries an evaluation's error through scipy (which re-raises TypeError and ValueError as RuntimeError)."""


def check_config(config: TuneConfig) -> None:
    """Everything about ``config`` that would fail inside the optimiser, checked before it starts.

    Every training scenario with the ``--set`` overrides and ``--uncertainty``, the law
    choice with each gain at both bounds, and that the laws compile (a short run): a
    ConfigError naming the key, before anything is written.
    """
    from ehservo.study.execution import warm_up

    for scenario in config.scenarios:
        mc = MonteCarloConfig(scenario=scenario, n=max(1, config.draws), seed=config.seed, sets=config.sets,
                              uncertainty=config.uncertainty)
        base: Scenario = mc.base()
        head = config.head(base)  # no estimator that gives the laws what they need under the profile: one line
        for corner in ("lo", "hi"):
            base.with_overrides({**head, **{g.key: getattr(g, corner) for g in config.gains}})
        warm_up(base.with_overrides(head))


def check_resume(config: TuneConfig, out_dir: str | Path) -> None:
    """Read ``out_dir/evaluations.csv`` as ``--resume`` will (damaged or foreign: ConfigError); writes nothing."""
    _Cache(config, Path(out_dir) / EVALUATIONS, resume=True)


def tune(
    config: TuneConfig,
    *,
    out_dir: str | Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    dask: Any = None,
    chunk_size: int | None = None,
    progress: bool = False,
    on_generation: Callable[[int], None] | None = None,
) -> TuneResult:
    """Optimise the gains of ``config.law`` by differential evolution (module docstring).

    With ``out_dir`` every evaluation is stored in ``out_dir/evaluations.csv`` after each
    generation; ``resume=True`` re-uses them (the result equals an uninterrupted run).
    ``on_generation(g)`` is called after generation g is stored (tests use it to interrupt).
    """
    from ehservo._signals import interrupts_deferred

    with interrupts_deferred():  # a Ctrl-C halfway through an import leaves the module broken
        from scipy.optimize import differential_evolution

    out = Path(out_dir) if out_dir is not None else None
    cache = _Cache(config, out / EVALUATIONS if out is not None else None, resume)
    execution = Execution(workers, dask, chunk_size, progress)
    gains = config.gains
    computed = 0
    evaluated: list[float] = []  # objective of every candidate of the current generation (for the mean)

    def decode(u: Iterable[float]) -> tuple[float, ...]:
        return tuple(g.value(x) for g, x in zip(gains, u))

    def objective_of(e: Evaluation) -> float:
        return config.weights.objective(e.failure_rate, e.rms_e1, e.u_rms)

    def evaluate(xs: Sequence[np.ndarray]) -> list[float]:
        nonlocal computed
        values = [decode(x) for x in xs]
        keys = [cache.key(v) for v in values]
        todo = list(dict.fromkeys(k for k in keys if k not in cache.items))
        if todo:
            first = {k: v for k, v in zip(keys, values)}
            cand = [dict(zip((g.key for g in gains), first[k])) for k in todo]
            work = out / "work" if out is not None else None
            for k, e in zip(todo, evaluate_many(config, cand, draws=config.draws, seed=config.seed,
                                                execution=execution, work_dir=work)):
                cache.items[k] = e
            computed += len(todo)
            cache.save()
        result = [objective_of(cache.items[k]) for k in keys]
        evaluated[:] = result
        return result

    def objective(x: np.ndarray) -> float:  # what DE calls per candidate; our map evaluates whole generations
        return evaluate([x])[0]

    failure: list[Exception] = []

    def mapper(func: Callable[[np.ndarray], float], xs: Iterable[np.ndarray]) -> list[float]:
        del func  # func(x) == objective(x); a generation is one batch instead of len(xs) calls
        try:
            return evaluate(list(xs))
        except (TypeError, ValueError) as exc:
            # scipy turns these into "RuntimeError: The map-like callable must be ..." (a
            # ConfigError is a ValueError): carry the original past it instead
            failure.append(exc)
            raise _EvaluationFailed from exc

    history: list[dict[str, Any]] = []

    def callback(intermediate_result: Any) -> None:
        best = cache.items[cache.key(decode(intermediate_result.x))]
        history.append({"generation": len(history) + 1, "best": float(intermediate_result.fun),
                        "mean": float(np.mean(evaluated)) if evaluated else math.nan,
                        "failure_rate": best.failure_rate, "rms_e1": best.rms_e1, "u_rms": best.u_rms,
                        "gains": dict(zip((g.key for g in gains), best.gains))})
        if on_generation is not None:
            on_generation(len(history))

    try:
        res = differential_evolution(
            objective, [g.bounds() for g in gains], seed=config.seed, maxiter=config.maxiter, popsize=config.popsize,
            tol=config.tol, polish=False, updating="deferred", workers=mapper, callback=callback,
            init="latinhypercube",
        )
    except _EvaluationFailed:
        raise failure[0] from None
    best_values = decode(res.x)
    best = cache.items[cache.key(best_values)]
    return TuneResult(config, dict(zip((g.key for g in gains), best_values)), float(res.fun), best,
                      tuple(history), len(cache.items), computed, str(res.message), tuple(cache.items.values()))


@dataclasses.dataclass(frozen=True)
class Validation:
    """The tuned gains on fresh draws: pass rate with its 95 % Wilson interval (all scenarios pooled)."""

    seed: int
    draws: int
    n_runs: int
    n_pass: int
    per_scenario: Mapping[str, Mapping[str, Any]]
    tables: Mapping[str, BatchTable] = dataclasses.field(default_factory=dict, compare=False, repr=False)

    @property
    def pass_rate(self) -> float:
        return self.n_pass / self.n_runs

    def summary(self) -> dict[str, Any]:
        return {"seed": self.seed, "draws_per_scenario": self.draws, "runs": self.n_runs, "pass": self.n_pass,
                "pass_rate": self.pass_rate, "pass_rate_ci95": wilson_interval(self.n_pass, self.n_runs),
                "per_scenario": dict(self.per_scenario)}


def validate(
    config: TuneConfig, gains: Mapping[str, float], *, draws: int, seed: int, out_dir: str | Path | None = None,
    workers: int | None = None, dask: Any = None, chunk_size: int | None = None, progress: bool = False,
    work: str = "validation",
) -> Validation:
    """Run ``gains`` on ``draws`` fresh draws (seed ``seed``) of every training scenario; chunks resume.

    Chunks go to ``out_dir/<work>/<scenario>``. Each scenario's table (with the drawn
    factors f_a1..f_b as input columns) is kept in ``tables``, and ``per_scenario`` holds
    its :func:`failure_profile` under ``"limits"``.
    """
    if draws < 1:
        raise ConfigError("--validate", f"needs at least 1 draw, got {draws}")
    if seed == config.seed:
        raise ConfigError("--validation-seed", "must differ from the training seed: fresh draws, not the same")
    per: dict[str, dict[str, Any]] = {}
    tables: dict[str, BatchTable] = {}
    n_pass = n_runs = 0
    for scenario in config.scenarios:
        mc = MonteCarloConfig(scenario=scenario, n=draws, seed=seed, sets=config.sets, uncertainty=config.uncertainty)
        base = mc.base()
        head = config.head(base)
        variants: list[dict[str, Any]] = []
        inputs: dict[str, list[Any]] = {}
        for i in range(draws):
            row_in, ov = mc.draw(i, base)
            variants.append({**head, **dict(gains), **ov})
            for k_in, v_in in row_in.items():
                inputs.setdefault(k_in, []).append(v_in)
        where = None if out_dir is None else Path(out_dir) / work / directory_names(config.scenarios)[scenario]
        table: BatchTable = run_batch(base, variants, inputs=inputs, options=RunOptions(auto_step=True),
                                      workers=workers, dask=dask, chunk_size=chunk_size, out_dir=where,
                                      progress=progress, meta={"tune": config.to_config(), "gains": dict(gains)})
        k = int(len(table) - np.sum(failed_mask(table)))
        per[scenario] = {"runs": len(table), "pass": k, "pass_rate": k / len(table),
                         "pass_rate_ci95": wilson_interval(k, len(table)),
                         "limits": failure_profile(table, config.uncertainty)}
        tables[scenario] = table
        n_pass += k
        n_runs += len(table)
    return Validation(seed, draws, n_runs, n_pass, per, tables)


#: Bins of each coefficient factor's range in :func:`failure_profile` (quarters).
FACTOR_BINS = 4


def failure_profile(table: BatchTable, uncertainty: float = PAPER_UNCERTAINTY) -> dict[str, Any]:
    """What the failing draws of a validation table have in common (the limits of a design).

    ``claims_failed``: per claim flag, the draws where it is 0 (a draw may break several;
    a draw that did not complete counts for every applicable one). ``diagnostics``: per
    diagnostic column, the draws where it fired, among the failed and the passed ones.
    ``by_factor``: per coefficient factor f_a1..f_b, its range [1 − δ, 1 + δ] cut into
    :data:`FACTOR_BINS` equal bins with the runs and failures of each — a failure rate that
    falls from the low bin to the high one is a design limited by that coefficient being small.
    """
    failed = failed_mask(table)
    out: dict[str, Any] = {
        "failed": int(np.sum(failed)),
        "not_completed": int(np.sum(table["status"] != STATUS_COMPLETED)),
        "claims_failed": {c.name: int(np.sum(table[c.name] == 0.0)) for c in FLAG_COLUMNS[:-1]},
    }
    diags: dict[str, dict[str, int]] = {}
    for name, _, _ in DIAGNOSTIC_COLUMNS:
        fired = np.nan_to_num(np.asarray(table[name], dtype=float), nan=0.0) > 0.0
        diags[name] = {"failed": int(np.sum(fired & failed)), "passed": int(np.sum(fired & ~failed))}
    out["diagnostics"] = diags
    edges = np.linspace(1.0 - uncertainty, 1.0 + uncertainty, FACTOR_BINS + 1)
    by: dict[str, list[dict[str, float]]] = {}
    for name in factor_names():
        if name not in table:
            continue
        which = np.clip(np.digitize(np.asarray(table[name], dtype=float), edges) - 1, 0, FACTOR_BINS - 1)
        by[name] = [{"lo": float(edges[b]), "hi": float(edges[b + 1]), "runs": int(np.sum(which == b)),
                     "failed": int(np.sum(failed & (which == b)))} for b in range(FACTOR_BINS)]
    out["by_factor"] = by
    return out


def factor_names() -> tuple[str, ...]:
    """The drawn coefficient factors' column names (``f_a1``, ``f_a2``, ``f_a3``, ``f_b``)."""
    return tuple(f.name for f in dataclasses.fields(CoefficientFactors))


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_value(value: Any) -> str:
    """A TOML value (tables inline) of what a scenario table holds: bool, int, float, str, list, table."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        return text if text in ("inf", "-inf", "nan") or any(c in text for c in ".eE") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string with the usual escapes is a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ConfigError("tuned.toml", f"cannot write a value of type {type(value).__name__}")


def tuned_sensing(config: TuneConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``[sensing]`` table and the resolved ``[controller.estimator]`` table the tuning ran with.

    Those of its first scenario (with ``--set``): the estimator is the one
    :func:`~ehservo.study.compare.sensing_overrides` chose for the laws under the profile,
    with every key filled in, so a rerun of ``tuned.toml`` estimates exactly as the tuning did.
    """
    from ehservo.scenario import load_scenario

    base = load_scenario(config.scenarios[0], list(config.sets))
    head = config.head(base)
    return dict(head["sensing"]), base.with_overrides(head).controller.estimator.to_config()


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


def _toml_table(table: Mapping[str, Any], name: str) -> list[str]:
    """``[name]`` with its values, then each sub-table as ``[name.sub]`` (arrays of tables inline)."""
    lines = [f"[{name}]"]
    lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items() if not isinstance(v, Mapping)]
    for k, v in table.items():
        if isinstance(v, Mapping):
            lines += ["", *_toml_table(v, f"{name}.{_toml_key(k)}")]
    return lines


def tuned_scenario(config: TuneConfig, gains: Mapping[str, float]) -> Scenario:
    """The first training scenario (with ``--set``) under the tuning's sensing and estimator, with ``gains``.

    Its nominal run is the run the objective scored on that scenario (tested).
    """
    from ehservo.scenario import load_scenario

    base = load_scenario(config.scenarios[0], list(config.sets))
    return base.with_overrides({**config.head(base), **dict(gains)})


def gains_toml(config: TuneConfig, gains: Mapping[str, float], comment: str = "") -> str:
    """The tuned design as a complete scenario file: :func:`tuned_scenario`, every value resolved.

    Tables ``[scenario]``, ``[sim]``, ``[plant]``, ``[design]``, ``[sensing]`` (the
    tuning's profile, every key), ``[controller]`` with ``laws``, ``[controller.estimator]``
    (the estimator the tuning ran, every key) and one ``[controller.<law>]`` table per law
    (the tuned gains), ``[reference]``, ``[disturbance]``. ``load_scenario(path).run()``
    is the tuning's nominal run of its first scenario, under the same sensing (tested);
    the ``[controller]`` tables can be pasted into another scenario, and each gain also
    works as ``--set controller.<law>.<key>=<value>`` (with ``--set sensing.profile=...``
    and ``--set controller.estimator.type=...``).
    """
    sc = tuned_scenario(config, gains)
    cfg = sc.resolved_config()
    cfg["scenario"] = {"name": sc.name, "description": f"{sc.name} with the gains of ehservo tune {config.choice.name} "
                       f"(sensing {sc.sensing.profile}, estimator {sc.controller.estimator.ref})"}
    lines = [f"# {line}" for line in comment.splitlines()] if comment else []
    for name, table in cfg.items():
        lines += [*_toml_table(table, name), ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- Pareto front
#: Front points validated on fresh draws (spread along the front), unless told otherwise.
DEFAULT_FRONT_POINTS = 4
#: Fresh draws per scenario for each validated front point, unless told otherwise.
DEFAULT_FRONT_DRAWS = 1000
PARETO = "pareto.csv"
#: Largest tune.json read back by :func:`load_front` (a front of a few hundred points is < 1 MiB).
MAX_SUMMARY_BYTES = 8 * 2**20


def pareto_indices(rms: Sequence[float], failure: Sequence[float]) -> list[int]:
    """Indices of the non-dominated points (min RMS, min failure rate), by increasing RMS.

    p dominates q if rms_p <= rms_q and failure_p <= failure_q with at least one strict.
    A point with a non-finite value (its nominal run did not complete) is never on the
    front; of several points with identical values the first is kept. O(n log n): sorted
    by (RMS, failure), a point is on the front iff its failure rate is below that of every
    point before it.
    """
    if len(rms) != len(failure):
        raise ValueError(f"{len(rms)} RMS values but {len(failure)} failure rates")
    finite = [i for i in range(len(rms)) if math.isfinite(rms[i]) and math.isfinite(failure[i])]
    out: list[int] = []
    lowest = math.inf
    for i in sorted(finite, key=lambda j: (rms[j], failure[j], j)):
        if failure[i] < lowest:
            out.append(i)
            lowest = failure[i]
    return out


def pareto_front(evaluations: Iterable[Evaluation]) -> list[Evaluation]:
    """The non-dominated evaluations (min mean nominal RMS e1, min training failure rate), by increasing RMS."""
    items = list(evaluations)
    idx = pareto_indices([e.rms_e1 for e in items], [e.failure_rate for e in items])
    return [items[i] for i in idx]


def front_picks(n: int, k: int) -> list[int]:
    """``k`` indices spread evenly over a front of ``n`` points, both ends included (all of them if k >= n)."""
    if k <= 0 or n <= 0:
        return []
    if k >= n:
        return list(range(n))
    if k == 1:
        return [n - 1]  # the most robust end
    return sorted({math.floor(j * (n - 1) / (k - 1) + 0.5) for j in range(k)})


def _validation_entry(v: Validation) -> dict[str, Any]:
    return {"seed": v.seed, "draws_per_scenario": v.draws, "runs": v.n_runs, "pass": v.n_pass,
            "pass_rate": v.pass_rate, "pass_rate_ci95": list(wilson_interval(v.n_pass, v.n_runs))}


def front_points(
    result: TuneResult, validations: Mapping[int, Validation] | None = None,
) -> list[dict[str, Any]]:
    """The front of ``result`` as JSON-ready rows (what ``tune.json["pareto"]`` and ``pareto.csv`` hold).

    Each row: ``law``, ``tuned`` (the candidate DE returned), ``rms_e1`` (mean nominal RMS
    e1 over the scenarios [m]) and ``rms_e1_by_scenario``, ``u_rms`` [V], the training
    ``train_runs``, ``train_pass``, ``train_pass_rate``, ``train_pass_ci95`` (95 % Wilson),
    ``validation`` (None, or the fresh-draw pass rate with its interval; ``validations``
    maps a front index to it) and ``gains``.
    """
    config = result.config
    keys = [g.key for g in config.gains]
    tuned_gains = tuple(result.gains[k] for k in keys)
    rows = []
    for i, e in enumerate(result.front):
        k = e.n_runs - e.n_fail
        v = (validations or {}).get(i)
        rows.append({
            "law": config.choice.name, "tuned": e.gains == tuned_gains, "rms_e1": e.rms_e1,
            "rms_e1_by_scenario": dict(zip(config.scenarios, e.rms_each)), "u_rms": e.u_rms,
            "train_runs": e.n_runs, "train_pass": k, "train_pass_rate": k / e.n_runs,
            "train_pass_ci95": list(wilson_interval(k, e.n_runs)),
            "validation": None if v is None else _validation_entry(v),
            "gains": dict(zip(keys, e.gains)),
        })
    return rows


def validate_front(
    result: TuneResult, *, points: int, draws: int, seed: int, tuned: Validation | None = None,
    out_dir: str | Path | None = None, workers: int | None = None, dask: Any = None,
    chunk_size: int | None = None, progress: bool = False,
) -> dict[int, Validation]:
    """Validate ``points`` front points (:func:`front_picks`) on ``draws`` fresh draws per scenario.

    All points see the same draws (seed ``seed``, the tuned gains' validation seed: common
    random numbers along the front). The tuned candidate, when on the front, is given its
    own validation ``tuned`` (more draws) instead of being run again. Chunks go to
    ``out_dir/front/<candidate hash>/<scenario>``, so an interrupted run resumes.
    """
    front = result.front
    keys = [g.key for g in result.config.gains]
    tuned_gains = tuple(result.gains[k] for k in keys)
    out: dict[int, Validation] = {}
    for i in front_picks(len(front), points):
        e = front[i]
        if e.gains == tuned_gains and tuned is not None:
            continue
        work = "front/" + _digest([repr(g) for g in e.gains])[:16]
        out[i] = validate(result.config, dict(zip(keys, e.gains)), draws=draws, seed=seed, out_dir=out_dir,
                          workers=workers, dask=dask, chunk_size=chunk_size, progress=progress, work=work)
    if tuned is not None:
        for i, e in enumerate(front):
            if e.gains == tuned_gains:
                out[i] = tuned
    return dict(sorted(out.items()))


def pareto_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The front rows (:func:`front_points`, possibly of several laws) as CSV, SI units, exact floats.

    Columns: ``law``, ``tuned`` (1/0), ``rms_e1`` [m], one ``rms_e1@<scenario>`` [m] per
    scenario, ``u_rms`` [V], ``train_runs``, ``train_pass``, ``train_pass_rate``,
    ``train_pass_lo``/``_hi``, ``val_runs``, ``val_pass``, ``val_pass_rate``,
    ``val_pass_lo``/``_hi`` (empty where not validated), then the gains (``controller.<law>.<key>``;
    empty for a law that does not have it).
    """
    scen = list(dict.fromkeys(s for r in rows for s in r["rms_e1_by_scenario"]))
    gain_keys = list(dict.fromkeys(k for r in rows for k in r["gains"]))
    head = ["law", "tuned", "rms_e1", *(rms_column(s) for s in scen), "u_rms", "train_runs", "train_pass",
            "train_pass_rate", "train_pass_lo", "train_pass_hi", "val_runs", "val_pass", "val_pass_rate",
            "val_pass_lo", "val_pass_hi", *gain_keys]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for r in rows:
        v = r["validation"]
        val = ["", "", "", "", ""] if v is None else [
            v["runs"], v["pass"], repr(float(v["pass_rate"])), *(repr(float(x)) for x in v["pass_rate_ci95"])]
        w.writerow([r["law"], int(bool(r["tuned"])), repr(float(r["rms_e1"])),
                    *(repr(float(r["rms_e1_by_scenario"][s])) if s in r["rms_e1_by_scenario"] else "" for s in scen),
                    repr(float(r["u_rms"])), r["train_runs"], r["train_pass"], repr(float(r["train_pass_rate"])),
                    *(repr(float(x)) for x in r["train_pass_ci95"]), *val,
                    *(repr(float(r["gains"][k])) if k in r["gains"] else "" for k in gain_keys)])
    return buf.getvalue()


def _num(x: Any) -> float:
    return math.nan if x is None else float(x)  # JSON null is how a NaN was saved


def _front_point(p: Mapping[str, Any]) -> dict[str, Any]:
    """One saved front row, type-checked (a KeyError/TypeError/ValueError if malformed)."""
    v = p["validation"]
    return {
        "law": str(p["law"]), "tuned": bool(p["tuned"]), "rms_e1": _num(p["rms_e1"]),
        "rms_e1_by_scenario": {str(s): _num(x) for s, x in dict(p["rms_e1_by_scenario"]).items()},
        "u_rms": _num(p["u_rms"]), "train_runs": int(p["train_runs"]), "train_pass": int(p["train_pass"]),
        "train_pass_rate": float(p["train_pass_rate"]),
        "train_pass_ci95": [float(x) for x in p["train_pass_ci95"]],
        "validation": None if v is None else {
            "seed": int(v["seed"]), "draws_per_scenario": int(v["draws_per_scenario"]), "runs": int(v["runs"]),
            "pass": int(v["pass"]), "pass_rate": float(v["pass_rate"]),
            "pass_rate_ci95": [float(x) for x in v["pass_rate_ci95"]]},
        "gains": {str(k): float(x) for k, x in dict(p["gains"]).items()},
    }


def load_front(directory: str | Path, key: str = "--front-of") -> dict[str, Any]:
    """The front saved by an earlier ``ehservo tune --out DIR`` (its ``tune.json``).

    Returns ``{"label", "law", "directory", "scenarios", "uncertainty", "sensing", "configuration",
    "validation_seed", "points"}`` (``sensing``: the profile it was tuned under; ``ideal`` for a
    tuning written before tune had one) (points as :func:`front_points` makes them); a directory
    without a front is one :class:`ConfigError` naming ``key``.
    """
    from ehservo.config.files import read_text

    path = Path(directory) / "tune.json"
    if not path.exists():
        raise ConfigError(key, f"{directory}: no tune.json; give the --out directory of an 'ehservo tune' run")
    try:
        record = json.loads(read_text(path, key, what="tune summary", max_bytes=MAX_SUMMARY_BYTES))
    except json.JSONDecodeError as exc:
        raise ConfigError(key, f"{path} is not valid JSON (line {exc.lineno})") from None
    pareto = record.get("pareto") if isinstance(record, dict) else None
    cfg = record.get("configuration") if isinstance(record, dict) else None
    if not isinstance(pareto, dict) or not isinstance(pareto.get("points"), list) or not isinstance(cfg, dict):
        raise ConfigError(key, f"{path} holds no Pareto front (written by an older ehservo tune); "
                          "run that tuning again")
    try:
        points = [_front_point(p) for p in pareto["points"]]
        law, scenarios = str(cfg["law"]), [str(s) for s in cfg["scenarios"]]
        uncertainty = float(cfg["uncertainty"])
        sensing = str(cfg.get("sensing", "ideal"))
    except (KeyError, TypeError, ValueError):
        raise ConfigError(key, f"{path}: its Pareto front is incomplete or malformed") from None
    return {"label": law, "law": law, "directory": str(directory), "scenarios": scenarios,
            "uncertainty": uncertainty, "sensing": sensing, "configuration": cfg,
            "validation_seed": pareto.get("validation_seed"), "points": points}


def check_fronts_comparable(fronts: Sequence[Mapping[str, Any]], key: str = "--front-of") -> None:
    """Refuse to put fronts of other scenarios, uncertainty or sensing on one figure (their pass rates differ).

    A front without ``sensing`` (a tuning before tune had one) counts as ``ideal``.
    """
    for f in fronts[1:]:
        for what in ("scenarios", "uncertainty", "sensing"):
            if f.get(what, "ideal") != fronts[0].get(what, "ideal"):
                raise ConfigError(key, f"{f['directory']} was tuned with {what} {f.get(what, 'ideal')!r}, "
                                  f"{fronts[0]['directory']} with {fronts[0].get(what, 'ideal')!r}: their pass rates "
                                  "are not comparable")
