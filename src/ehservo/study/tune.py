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
observer. ``tuned.toml`` (:func:`~ehservo.study.tune_results.gains_toml`) is the first training scenario with the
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
number that counts, never the training draws. :func:`~ehservo.study.tune_results.failure_profile` says what the
failing validation draws have in common (claims broken, diagnostics, factor ranges).

Pareto front: of every evaluated candidate, the non-dominated ones in (mean nominal RMS
e1, training failure rate) (:func:`pareto_indices`); :func:`~ehservo.study.tune_front.validate_front` runs a few of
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
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo.errors import ConfigError
from ehservo.outputs import write_files_atomically
from ehservo.scenario import Scenario
from ehservo.study.compare import LawChoice, check_profile, law_under_sensing, parse_law, sensing_sets
from ehservo.study.directories import directory_names
from ehservo.study.montecarlo import MAX_SEED, PAPER_UNCERTAINTY, MonteCarloConfig
from ehservo.study.rows import STATUS_COMPLETED, RunOptions
from ehservo.study.runner import run_batch
from ehservo.study.summary import failed_mask, wilson_interval
from ehservo.study.tune_space import (
    Gain,
    Weights,
    default_gains,
)

__all__ = [
    "DEFAULT_TUNE_SENSING",
    "DEFAULT_VALIDATION_DRAWS",
    "GOAL_PASS_RATE",
    "Evaluation",
    "TuneConfig",
    "TuneResult",
    "check_config",
    "check_resume",
    "pareto_front",
    "pareto_indices",
    "tune",
]

#: The sensing profile of a tuning unless told otherwise: a typical industrial rig (issue 17).
DEFAULT_TUNE_SENSING = "rig"
#: The robustness goal of issue 10: every claim kept in at least this share of the ±50 % draws,
#: with a nominal RMS e1 no worse than :data:`RMS_REFERENCE`.
GOAL_PASS_RATE = 0.95
DEFAULT_VALIDATION_DRAWS = 10_000
#: The validation seed, unless given: the training seed plus this (different draws).
VALIDATION_SEED_OFFSET = 1_000_003
EVALUATIONS = "evaluations.csv"
_MAGIC = "# ehservo-tune"


# ----------------------------------------------------------------------------- gains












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


























# ----------------------------------------------------------------------------- Pareto front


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


















