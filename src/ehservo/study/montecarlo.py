"""Monte Carlo robustness studies: N perturbed plants under the nominally designed controller.

Default mode: the paper's uncertainty (section 4: "coefficients of state equations (5)
may fluctuate by 50 % around their nominal values"). Each run draws factors f_a1, f_a2,
f_a3, f_b independently and uniformly in [1 − δ, 1 + δ] (δ = ``uncertainty`` = 0.5) and
realises them through physical parameters of the *simulated* plant, so that its design
coefficients (5) — as the plant model computes them
(:meth:`~ehservo.plant.base.PlantModel.design_model`) — are exactly the factors times
the nominal ones:

=====================  ==========================================================
mass                   f_m = 1 (the moving mass is known)
a3 = 4β_e·C_tp/V_t     f_a3 = f_β·f_C
a1 = a3·k/m            k scaled by f_k = f_a1/f_a3
a2 = k/m + ω_h²        β_e scaled by f_β = (a2·f_a2 − (k/m)·f_k)/ω_h², ω_h² = 4β_eA²/(V_t·m)
b ∝ β_e·k_v            C_tp scaled by f_C = f_a3/f_β, k_v by f_b/f_β
=====================  ==========================================================

(b keeps its dependence on P_L: the factor holds at every load pressure.) f_β must be
positive; with δ < 1 that holds whenever (1 − δ)·a2 > (k/m)·(1 + δ)/(1 − δ), which is
checked up front (δ = 0.5 leaves a wide margin: ω_h² ≈ 408·k/m).

The realised values are ``plant.*`` overrides, and a ``plant.*`` key changes the
simulated plant only: the controller keeps the design model of the scenario (its nominal
parameter set plus ``design.*``), by the scenario's one rule (``scenario.design_rule()``),
not by anything this module does. A scenario with ``design.follows_plant = true``
re-designs the controller for every drawn plant instead.

Alternatively ``vary`` names parameters and distributions (``plant.k_v=uniform:2.5e-5:1e-4``);
vary ``design.*`` to perturb the model instead of the plant.

Randomness: row i draws from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))``,
which is ``SeedSequence(seed).spawn(N)[i]``; the table records ``seed`` and ``spawn_key``
for every row, so :func:`replay` reproduces any row alone, and the table does not depend
on N, the chunking or the number of workers.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo.errors import ConfigError
from ehservo.outputs import write_files_atomically
from ehservo.plant.base import PLANTS, ParameterSet, PlantModel
from ehservo.scenario import Scenario, load_scenario
from ehservo.sim.result import Result
from ehservo.study.distributions import Distribution, parse_distribution
from ehservo.study.progress import Progress
from ehservo.study.rows import RunOptions, check_rows, summary_json
from ehservo.study.runner import check_base, check_keys, run_batch
from ehservo.study.summary import summarise
from ehservo.study.table import BatchTable, parquet_available
from ehservo.study.variants import replay_variant

__all__ = [
    "COEFFICIENTS",
    "MAX_SEED",
    "PAPER_UNCERTAINTY",
    "STALE_PATTERNS",
    "CoefficientFactors",
    "MonteCarloConfig",
    "input_units",
    "load_config",
    "realise_coefficients",
    "replay",
    "replay_index",
    "run_montecarlo",
    "write_results",
]

#: The paper's relative fluctuation of the coefficients of (5), section 4.
PAPER_UNCERTAINTY = 0.5
COEFFICIENTS = ("a1", "a2", "a3", "b")
MAX_SEED = 2**63 - 1
#: Largest summary.json read back (``--replay``): a summary is a few KiB.
SUMMARY_MAX_BYTES = 16 * 1024 * 1024
_REQUIRED = object()
#: Files of an earlier study in the same --out that a new one replaces or removes.
STALE_PATTERNS = ("*.png", "table.csv", "table.parquet", "summary.json")


# ----------------------------------------------------------------------------- distributions
















# ----------------------------------------------------------------------------- coefficients
@dataclasses.dataclass(frozen=True)
class CoefficientFactors:
    """Relative values of the design coefficients (5) of the simulated plant: a_i = f_ai·a_i,nominal."""

    f_a1: float
    f_a2: float
    f_a3: float
    f_b: float


def _model_of(params: ParameterSet) -> type[PlantModel]:
    for _, model in PLANTS.items():
        if isinstance(model, type) and issubclass(model, PlantModel) and model.Params is type(params):
            return model
    raise ConfigError("plant.model", f"no registered plant model has parameters of type {type(params).__name__}")


def realise_coefficients(
    nominal: ParameterSet, factors: CoefficientFactors, model: type[PlantModel] | None = None
) -> dict[str, float]:
    """Plant parameters (symbol → value) whose eq.-(5) coefficients are ``factors`` × those of ``nominal``.

    The plant model realises them (:meth:`~ehservo.plant.base.PlantModel.realise_factors`:
    by default the mass is kept and k, β_e, C_tp and k_v change as in the module docstring).

    Parameters
    ----------
    nominal:
        The nominal (simulated) plant's parameters.
    factors:
        Relative coefficients f_a1, f_a2, f_a3, f_b.
    model:
        The plant model (default: the registered model of ``nominal``'s parameter type).

    Returns
    -------
    dict
        Plant symbol → value for ``k`` [N/m], ``beta_e`` [Pa], ``C_tp`` [m³/(s·Pa)], ``k_v`` [m/V].

    Raises
    ------
    ConfigError
        If the factors are not realisable (β_e would not be positive), or the plant model
        has no parameters to realise them through.
    """
    model = model or _model_of(nominal)
    return model.realise_factors(nominal, factors.f_a1, factors.f_a2, factors.f_a3, factors.f_b)


def _check_uncertainty(delta: float) -> None:
    if isinstance(delta, bool) or not isinstance(delta, int | float) or not 0.0 < delta < 1.0:
        raise ConfigError("--uncertainty", f"must be a number in (0, 1), got {delta!r}")


def _check_realisable(model: type[PlantModel], nominal: ParameterSet, delta: float) -> None:
    _check_uncertainty(delta)
    lo, hi = 1.0 - delta, 1.0 + delta
    try:  # worst case: a2 smallest while the spring share k/m is largest
        realise_coefficients(nominal, CoefficientFactors(hi, lo, lo, 1.0), model)
    except ConfigError as exc:
        if exc.key == "plant.model":
            raise
        raise ConfigError("--uncertainty", f"±{delta:g} is not realisable on this plant: {exc.message}") from None


# ----------------------------------------------------------------------------- configuration
@dataclasses.dataclass(frozen=True)
class MonteCarloConfig:
    """Everything that determines a Monte Carlo table (the worker count does not).

    Attributes
    ----------
    scenario:
        Built-in scenario name or scenario file.
    n:
        Number of runs (at most :data:`~ehservo.study.runner.MAX_ROWS`).
    seed:
        Root entropy of the ``SeedSequence`` (an integer in [0, 2**63)).
    sets:
        ``key=value`` overrides of the base scenario.
    vary:
        ``(key, distribution)`` pairs; empty = the paper's coefficient uncertainty.
    uncertainty:
        δ of the coefficient mode: factors uniform in [1 − δ, 1 + δ].
    options:
        How each run is executed (the default reduces ``sim.h`` where a stiffer
        perturbed plant needs it, instead of an error row).
    """

    scenario: str
    n: int
    seed: int
    sets: tuple[str, ...] = ()
    vary: tuple[tuple[str, Distribution], ...] = ()
    uncertainty: float = PAPER_UNCERTAINTY
    options: RunOptions = dataclasses.field(default_factory=lambda: RunOptions(auto_step=True))

    def __post_init__(self) -> None:
        if isinstance(self.scenario, os.PathLike):
            object.__setattr__(self, "scenario", os.fspath(self.scenario))
        if not isinstance(self.scenario, str):
            raise ConfigError("scenario", f"must be a built-in scenario name or a file path, got {self.scenario!r}")
        if not isinstance(self.options, RunOptions):
            raise ConfigError("options", f"must be a RunOptions, got {type(self.options).__name__}")
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ConfigError("--n", f"must be an integer >= 1, got {self.n!r}")
        check_rows(self.n, "--n")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ConfigError("--seed", f"must be an integer in [0, 2**63), got {self.seed!r}")
        keys = [k for k, _ in self.vary]
        dup = {k for k in keys if keys.count(k) > 1}
        if dup:
            raise ConfigError(sorted(dup)[0], "is varied twice")

    @property
    def mode(self) -> str:
        return "vary" if self.vary else "coefficients"

    def base(self) -> Scenario:
        """The base scenario (``--set`` applied), checked against the perturbations before any run."""
        if self.mode == "coefficients":
            _check_uncertainty(self.uncertainty)
        sc = load_scenario(self.scenario, list(self.sets))
        if self.mode == "coefficients":
            _check_realisable(sc.plant_model, sc.plant, self.uncertainty)
            varied = [f"plant.{k}" for k in sc.plant_model.FACTOR_SYMBOLS]
        else:
            check_keys(sc, self.draw(0, sc)[1])
            varied = [k for k, _ in self.vary]
        check_base(sc, self.options, varied)  # e.g. an unreadable open-loop CSV: one line, not N error rows
        return sc

    def draw(self, index: int, base: Scenario) -> tuple[dict[str, Any], dict[str, Any]]:
        """(input columns, overrides) of row ``index``; ``base`` is the base scenario (its plant is nominal)."""
        ss = np.random.SeedSequence(self.seed, spawn_key=(index,))
        rng = np.random.default_rng(ss)
        inputs: dict[str, Any] = {"seed": self.seed, "spawn_key": index}
        if self.mode == "vary":
            return inputs, {key: dist.draw(rng) for key, dist in self.vary}
        lo, hi = 1.0 - self.uncertainty, 1.0 + self.uncertainty
        f = CoefficientFactors(*(float(rng.uniform(lo, hi)) for _ in COEFFICIENTS))
        inputs.update(dataclasses.asdict(f))
        realised = realise_coefficients(base.plant, f, base.plant_model)
        return inputs, {f"plant.{k}": v for k, v in realised.items()}

    def to_config(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "n": self.n,
            "seed": self.seed,
            "sets": list(self.sets),
            "mode": self.mode,
            "vary": {k: d.text() for k, d in self.vary},
            "uncertainty": self.uncertainty,
            "options": self.options.to_config(),
        }

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> MonteCarloConfig:
        """Inverse of :meth:`to_config` (e.g. from ``summary.json``); a wrong entry is a :class:`ConfigError`."""
        if not isinstance(cfg, Mapping):
            raise ConfigError("montecarlo", f"the configuration must be a table, got {type(cfg).__name__}")

        def entry(name: str, kind: type, default: Any = _REQUIRED) -> Any:
            if name not in cfg:
                if default is _REQUIRED:
                    raise ConfigError(f"montecarlo.{name}", "missing")
                return default
            value = cfg[name]
            ok = isinstance(value, kind) and not (isinstance(value, bool) and kind is not bool)
            if kind is float and isinstance(value, int) and not isinstance(value, bool):
                ok = True
            if not ok:
                raise ConfigError(f"montecarlo.{name}", f"must be {kind.__name__}, got {value!r}")
            return value

        sets = entry("sets", list, [])
        vary = entry("vary", dict, {})
        options = entry("options", dict, {})
        if not all(isinstance(x, str) for x in sets):
            raise ConfigError("montecarlo.sets", f"must be a list of 'key=value' texts, got {sets!r}")
        try:
            run_options = RunOptions.from_config(options, default_auto_step=True)
        except (TypeError, ValueError) as exc:
            raise ConfigError("montecarlo.options", f"not valid run options ({type(exc).__name__})") from None
        return cls(
            scenario=entry("scenario", str),
            n=entry("n", int),
            seed=entry("seed", int),
            sets=tuple(sets),
            vary=tuple((str(k), parse_distribution(str(k), v)) for k, v in vary.items()),
            uncertainty=float(entry("uncertainty", float, PAPER_UNCERTAINTY)),
            options=run_options,
        )


def _plan(
    config: MonteCarloConfig, base: Scenario, indices: Sequence[int]
) -> tuple[dict[str, list[Any]], list[dict[str, Any]]]:
    inputs: dict[str, list[Any]] = {}
    variants = []
    for i in indices:
        row_in, ov = config.draw(i, base)
        for k, v in row_in.items():
            inputs.setdefault(k, []).append(v)
        variants.append(ov)
    return inputs, variants


def input_units() -> dict[str, str]:
    """Units of the input columns (all dimensionless)."""
    return {"seed": "-", "spawn_key": "-", **{f"f_{c}": "-" for c in COEFFICIENTS}}


def run_montecarlo(
    config: MonteCarloConfig,
    *,
    workers: int | None = None,
    out_dir: str | Path | None = None,
    dask: Any = None,
    chunk_size: int | None = None,
    progress: bool = False,
    base: Scenario | None = None,
) -> BatchTable:
    """Run the Monte Carlo study; returns its table (``meta["montecarlo"]`` holds the configuration).

    With ``out_dir`` finished chunks are kept in ``out_dir/chunks`` and a restarted run
    resumes from them; :func:`write_results` writes the table, summary and plots.

    Parameters
    ----------
    config:
        The study (scenario, N, seed, perturbations).
    workers, out_dir, dask, chunk_size:
        Execution, as for :func:`ehservo.study.runner.run_batch`; they never change the table.
    progress:
        Show a progress bar on stderr.
    base:
        ``config.base()`` if already built (it is checked there).

    Returns
    -------
    BatchTable
        Columns ``index``, ``seed``, ``spawn_key``, the drawn factors (coefficient mode),
        the realised or varied parameters, then the batch's output columns.
    """
    base = base if base is not None else config.base()
    inputs, variants = _plan(config, base, range(config.n))
    return run_batch(
        base,
        variants,
        inputs=inputs,
        input_units=input_units(),
        options=config.options,
        workers=workers,
        chunk_size=chunk_size,
        out_dir=out_dir,
        dask=dask,
        progress=Progress(config.n, "montecarlo", enabled=progress),
        meta={"montecarlo": config.to_config()},
    )


def replay_index(
    config: MonteCarloConfig, index: int, base: Scenario | None = None
) -> tuple[Result, dict[str, Any], dict[str, Any]]:
    """Re-run row ``index`` alone: (full result, its input columns, its overrides).

    ``base`` is ``config.base()`` if already built.
    """
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < config.n:
        raise ConfigError(
            "--replay", f"row {index!r} does not exist: the study has {config.n} rows, 0 to {config.n - 1}"
        )
    base = base if base is not None else config.base()
    inputs, variants = _plan(config, base, [index])
    overrides = variants[0]
    result = replay_variant(base, overrides, config.options)
    return result, {k: v[0] for k, v in inputs.items()}, overrides


def replay(table: BatchTable, index: int) -> Result:
    """The full signals of row ``index`` of a Monte Carlo table, recomputed from its seed material.

    Raises :class:`ConfigError` if the recomputed draws differ from the row's recorded
    values (the table was made with another configuration or version).
    """
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= index < len(table):
        raise ConfigError("--replay", f"row {index!r} does not exist: the table has {len(table)} rows")
    if "montecarlo" not in table.meta or "spawn_key" not in table:
        raise ConfigError("--replay", "the table is not a Monte Carlo table (no configuration or spawn_key column)")
    index = int(index)
    row = table.row(index)
    config = MonteCarloConfig.from_config(table.meta["montecarlo"])
    result, inputs, overrides = replay_index(config, int(row["spawn_key"]))
    for key, value in {**inputs, **overrides}.items():
        recorded = row.get(key)
        if recorded != value and not (isinstance(value, str) and str(recorded) == value):
            raise ConfigError(key, f"replayed draw {value!r} differs from the table's {recorded!r} for row {index}")
    return result


def load_config(out_dir: str | Path) -> MonteCarloConfig:
    """The configuration recorded in ``out_dir/summary.json`` by a previous run.

    The file is read safely (:func:`ehservo.config.files.read_text`: a regular file of at
    most :data:`SUMMARY_MAX_BYTES`); anything wrong with it is one :class:`ConfigError`
    naming the file and what is wrong, never its contents.
    """
    from ehservo.config.files import read_text, show_path

    path = Path(out_dir) / "summary.json"
    shown = show_path(path)
    text = read_text(path, "--replay", what="Monte Carlo summary", max_bytes=SUMMARY_MAX_BYTES)
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:
        where = f" (line {exc.lineno})" if isinstance(exc, json.JSONDecodeError) else ""
        raise ConfigError("--replay", f"{shown} is not valid JSON{where}; it is not the summary of a "
                          "Monte Carlo run") from None
    configuration = data.get("configuration") if isinstance(data, dict) else None
    cfg = configuration.get("montecarlo") if isinstance(configuration, dict) else None
    if cfg is None:
        raise ConfigError("--replay", f"{shown} has no configuration.montecarlo table: it is not the summary "
                          "of a Monte Carlo run")
    try:
        return MonteCarloConfig.from_config(cfg)
    except ConfigError as exc:
        raise ConfigError("--replay", f"{shown}: configuration.{exc.key or 'montecarlo'}: {exc.message}") from None


# ----------------------------------------------------------------------------- outputs
def sampled_inputs(table: BatchTable) -> list[str]:
    """The drawn inputs of a Monte Carlo table (the factors ``f_*``, else the varied keys) that are numbers."""
    cfg = dict(table.meta.get("montecarlo", {}))
    sampled = [c for c in table.names if c.startswith("f_")] or list(cfg.get("vary", {}))
    return [c for c in sampled if c in table and table[c].dtype.kind == "f"]


def write_results(
    out_dir: str | Path, table: BatchTable, *, workers: int | str | None = None, wall_time: float | None = None,
    figures: Mapping[str, bytes] | None = None,
) -> dict[str, Any]:
    """Write table.csv (+ table.parquet), summary.json and ``figures`` atomically; returns the summary.

    ``figures``: file name -> PNG, drawn by the caller (``ehservo montecarlo`` draws the plots of
    :func:`ehservo.figures.study.montecarlo_figures`), written in the same group as the table.
    Files of an earlier study in ``out_dir`` that this one does not write (a plot it does not
    draw, a Parquet table without pyarrow now) are removed after the new ones are in place.
    """
    cfg = dict(table.meta.get("montecarlo", {}))
    summ = summarise(table)
    record: dict[str, Any] = {
        "ehservo_version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "seed": cfg.get("seed"),
        "design_rule": table.meta.get("design_rule"),
        **summ,
        "configuration": {"montecarlo": cfg, "base": table.meta.get("base", {})},
        "criteria": dict(table.meta.get("options", {}).get("criteria", {})),
        "execution": {"workers": workers, "wall_time_s": wall_time, **dict(table.meta.get("stats", {}))},
    }
    files: dict[str, str | bytes] = {"table.csv": table.csv_text(), "summary.json": summary_json(record)}
    if parquet_available():
        files["table.parquet"] = table.parquet_bytes()
    files.update(figures or {})
    write_files_atomically(out_dir, files, stale_patterns=STALE_PATTERNS)
    return record

