"""Monte Carlo robustness studies: N perturbed plants under the nominally designed controller.

Default mode: the paper's uncertainty (section 4: "coefficients of state equations (5)
may fluctuate by 50 % around their nominal values"). Each run draws factors f_a1, f_a2,
f_a3, f_b independently and uniformly in [1 − δ, 1 + δ] (δ = ``uncertainty`` = 0.5) and
realises them through physical parameters of the *simulated* plant, so that its design
coefficients (5) are exactly the factors times the nominal ones, while the controller
keeps the nominal design model (``design.*`` is pinned to the nominal values):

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

Alternatively ``vary`` names parameters and distributions (``plant.k_v=uniform:2.5e-5:1e-4``).
A varied ``plant.*`` parameter changes the simulated plant only (the design model keeps
the nominal value); vary ``design.*`` to perturb the model instead.

Randomness: row i draws from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))``,
which is ``SeedSequence(seed).spawn(N)[i]``; the table records ``seed`` and ``spawn_key``
for every row, so :func:`replay` reproduces any row alone, and the table does not depend
on N's chunking or on the number of workers.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import secrets
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ehservo import __version__
from ehservo.batch import (
    FLAG_COLUMNS,
    METRIC_COLUMNS,
    BaseSpec,
    BatchTable,
    Progress,
    RunOptions,
    add_common_arguments,
    check_keys,
    check_workers,
    replay_variant,
    run_batch,
    status_counts,
    summary_json,
    variant_metrics,
    write_outputs,
)
from ehservo.config import parse_override
from ehservo.errors import ConfigError
from ehservo.params import PlantParams
from ehservo.plant.reduced import design_coefficients
from ehservo.result import Result

__all__ = [
    "COEFFICIENTS",
    "Choice",
    "CoefficientFactors",
    "LogNormal",
    "MonteCarloConfig",
    "Normal",
    "Uniform",
    "load_config",
    "parse_distribution",
    "parse_vary",
    "realise_coefficients",
    "replay",
    "run_montecarlo",
    "summarise",
]

#: The paper's relative fluctuation of the coefficients of (5), section 4.
PAPER_UNCERTAINTY = 0.5
COEFFICIENTS = ("a1", "a2", "a3", "b")
#: Plant symbols through which the coefficient factors are realised.
REALISED = ("k", "beta_e", "C_tp", "k_v")
MAX_SEED = 2**63 - 1
QUANTILE_LEVELS = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
# two-sided 95 % normal quantile, for the Wilson interval of the failure rate
Z95 = 1.959963984540054
# failure-rate plot: a bar label that would end beyond this fraction is written inside the bar
LABEL_INSIDE = 0.85
# inputs whose magnitude is outside this range get SI-prefixed tick labels (50 µ rather than 0.00005)
ENG_RANGE = (1e-2, 1e4)
MIN_FIG_WIDTH = 6.0  # inches: a single-panel figure still fits its title
DISTRIBUTION_FORMS = "uniform:LO:HI, normal:MEAN:STD, lognormal:MEDIAN:SIGMA, choice:A,B,C"


# ----------------------------------------------------------------------------- distributions
class Distribution(Protocol):
    """A one-dimensional distribution that draws from a numpy Generator."""

    def draw(self, rng: np.random.Generator) -> Any: ...

    def text(self) -> str: ...


@dataclasses.dataclass(frozen=True)
class Uniform:
    """Uniform on [lo, hi)."""

    lo: float
    hi: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.lo, self.hi))

    def text(self) -> str:
        return f"uniform:{self.lo!r}:{self.hi!r}"


@dataclasses.dataclass(frozen=True)
class Normal:
    """Normal with mean and standard deviation (draws may leave a parameter's range: error rows)."""

    mean: float
    std: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.normal(self.mean, self.std))

    def text(self) -> str:
        return f"normal:{self.mean!r}:{self.std!r}"


@dataclasses.dataclass(frozen=True)
class LogNormal:
    """Log-normal: median·exp(sigma·N(0, 1)); sigma is the standard deviation of ln(value)."""

    median: float
    sigma: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(self.median * math.exp(self.sigma * rng.standard_normal()))

    def text(self) -> str:
        return f"lognormal:{self.median!r}:{self.sigma!r}"


@dataclasses.dataclass(frozen=True)
class Choice:
    """One of the listed values with equal probability (numbers or words)."""

    values: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Any:
        return self.values[int(rng.integers(len(self.values)))]

    def text(self) -> str:
        return "choice:" + ",".join(str(v) for v in self.values)


def _numbers(key: str, form: str, parts: Sequence[str], n: int) -> list[float]:
    if len(parts) != n:
        raise ConfigError(key, f"{form} takes {n} numbers separated by ':'; allowed forms: {DISTRIBUTION_FORMS}")
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise ConfigError(key, f"{form}: {p!r} is not a number; allowed forms: {DISTRIBUTION_FORMS}") from None
        if not math.isfinite(v):
            raise ConfigError(key, f"{form}: {p!r} is not finite; allowed forms: {DISTRIBUTION_FORMS}")
        out.append(v)
    return out


def parse_distribution(key: str, text: str) -> Distribution:
    """Parse ``uniform:LO:HI``, ``normal:MEAN:STD``, ``lognormal:MEDIAN:SIGMA`` or ``choice:A,B,C`` strictly.

    Errors are :class:`ConfigError` naming ``key`` and listing the allowed forms.
    """
    name, sep, rest = text.strip().partition(":")
    if not sep:
        raise ConfigError(key, f"{text!r} is not a distribution; allowed forms: {DISTRIBUTION_FORMS}")
    name = name.lower()
    if name == "uniform":
        lo, hi = _numbers(key, "uniform", rest.split(":"), 2)
        if not lo < hi:
            raise ConfigError(key, f"uniform:LO:HI needs LO < HI, got {lo:g} and {hi:g}")
        return Uniform(lo, hi)
    if name == "normal":
        mean, std = _numbers(key, "normal", rest.split(":"), 2)
        if not std > 0:
            raise ConfigError(key, f"normal:MEAN:STD needs STD > 0, got {std:g}")
        return Normal(mean, std)
    if name == "lognormal":
        median, sigma = _numbers(key, "lognormal", rest.split(":"), 2)
        if not (median > 0 and sigma > 0):
            raise ConfigError(key, f"lognormal:MEDIAN:SIGMA needs MEDIAN > 0 and SIGMA > 0, got {median:g}, {sigma:g}")
        return LogNormal(median, sigma)
    if name == "choice":
        items = [v.strip() for v in rest.split(",")]
        if not rest.strip() or any(not v for v in items):
            raise ConfigError(key, f"choice:A,B,C needs one or more non-empty values, got {rest!r}")
        # each value is read like a --set value: numbers become numbers, words stay words
        return Choice(tuple(parse_override(f"v={v}")[1] for v in items))
    raise ConfigError(key, f"unknown distribution {name!r}; allowed forms: {DISTRIBUTION_FORMS}")


def parse_vary(text: str) -> tuple[str, Distribution]:
    """Parse one ``--vary KEY=DIST`` argument."""
    if "=" not in text:
        raise ConfigError(
            text, f"--vary must look like KEY=DIST, e.g. plant.k_v=uniform:2.5e-5:1e-4 ({DISTRIBUTION_FORMS})"
        )
    key, dist = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(text, "--vary needs a key before '='")
    return key, parse_distribution(key, dist)


# ----------------------------------------------------------------------------- coefficients
@dataclasses.dataclass(frozen=True)
class CoefficientFactors:
    """Relative values of the design coefficients (5) of the simulated plant: a_i = f_ai·a_i,nominal."""

    f_a1: float
    f_a2: float
    f_a3: float
    f_b: float


def realise_coefficients(nominal: PlantParams, factors: CoefficientFactors) -> dict[str, float]:
    """Plant parameters (symbol → value) whose eq.-(5) coefficients are ``factors`` × those of ``nominal``.

    The mass is kept; k, β_e, C_tp and k_v change as in the module docstring.

    Parameters
    ----------
    nominal:
        The nominal (simulated) plant.
    factors:
        Relative coefficients f_a1, f_a2, f_a3, f_b.

    Returns
    -------
    dict
        Plant symbol → value for ``k`` [N/m], ``beta_e`` [Pa], ``C_tp`` [m³/(s·Pa)], ``k_v`` [m/V].

    Raises
    ------
    ConfigError
        If the factors are not realisable (β_e would not be positive).
    """
    p = nominal.vector()
    _, a2, _ = design_coefficients(p)
    omega_h2 = 4.0 * p.beta_e * p.A**2 / (p.V_t * p.m)
    if not factors.f_a3 > 0:
        raise ConfigError("plant.C_tp", f"factor f_a3 must be > 0 to realise a1 through k, got {factors.f_a3}")
    f_k = factors.f_a1 / factors.f_a3
    f_beta = (a2 * factors.f_a2 - (p.k / p.m) * f_k) / omega_h2
    if not f_beta > 0:
        raise ConfigError(
            "plant.beta_e",
            f"factors f_a2 = {factors.f_a2:g}, f_a1/f_a3 = {f_k:g} are not realisable: the spring alone "
            f"exceeds a2 (beta_e factor {f_beta:g} <= 0)",
        )
    return {
        "k": p.k * f_k,
        "beta_e": p.beta_e * f_beta,
        "C_tp": p.C_tp * factors.f_a3 / f_beta,
        "k_v": p.k_v * factors.f_b / f_beta,
    }


def _check_uncertainty(nominal: PlantParams, delta: float) -> None:
    if not 0.0 < delta < 1.0:
        raise ConfigError("--uncertainty", f"must be a number in (0, 1), got {delta!r}")
    lo, hi = 1.0 - delta, 1.0 + delta
    try:  # worst case: a2 smallest while the spring share k/m is largest
        realise_coefficients(nominal, CoefficientFactors(hi, lo, lo, 1.0))
    except ConfigError as exc:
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
        Number of runs.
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
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ConfigError("--n", f"must be an integer >= 1, got {self.n!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ConfigError("--seed", f"must be an integer in [0, 2**63), got {self.seed!r}")
        keys = [k for k, _ in self.vary]
        dup = {k for k in keys if keys.count(k) > 1}
        if dup:
            raise ConfigError(sorted(dup)[0], "is varied twice")

    @property
    def mode(self) -> str:
        return "vary" if self.vary else "coefficients"

    def base(self) -> BaseSpec:
        """The base scenario with the design model pinned to its nominal values where the plant varies."""
        base = BaseSpec.load(self.scenario, self.sets)
        sc = base.scenario()
        if self.mode == "coefficients":
            _check_uncertainty(sc.plant, self.uncertainty)
            pins = {f"design.{s}": sc.design[s] for s in REALISED}
        else:
            check_keys(base, [k for k, _ in self.vary])
            pins = {f"design.{k.split('.', 1)[1]}": sc.design[k.split(".", 1)[1]] for k, _ in self.vary
                    if k.startswith("plant.")}
        return base.with_values(pins) if pins else base

    def draw(self, index: int, nominal: PlantParams) -> tuple[dict[str, Any], dict[str, Any]]:
        """(input columns, overrides) of row ``index``; ``nominal`` is the base scenario's plant."""
        ss = np.random.SeedSequence(self.seed, spawn_key=(index,))
        rng = np.random.default_rng(ss)
        inputs: dict[str, Any] = {"seed": self.seed, "spawn_key": index}
        if self.mode == "vary":
            return inputs, {key: dist.draw(rng) for key, dist in self.vary}
        lo, hi = 1.0 - self.uncertainty, 1.0 + self.uncertainty
        f = CoefficientFactors(*(float(rng.uniform(lo, hi)) for _ in COEFFICIENTS))
        inputs.update(dataclasses.asdict(f))
        return inputs, {f"plant.{k}": v for k, v in realise_coefficients(nominal, f).items()}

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
        """Inverse of :meth:`to_config` (e.g. from ``summary.json``)."""
        from ehservo.batch import PassCriteria

        opts = cfg.get("options", {})
        options = RunOptions(
            auto_step=bool(opts.get("auto_step", True)),
            snap_ts=bool(opts.get("snap_ts", False)),
            criteria=PassCriteria(**opts.get("criteria", {})),
        )
        return cls(
            scenario=str(cfg["scenario"]),
            n=int(cfg["n"]),
            seed=int(cfg["seed"]),
            sets=tuple(cfg.get("sets", ())),
            vary=tuple((k, parse_distribution(k, v)) for k, v in cfg.get("vary", {}).items()),
            uncertainty=float(cfg.get("uncertainty", PAPER_UNCERTAINTY)),
            options=options,
        )


def _plan(config: MonteCarloConfig, base: BaseSpec, indices: Sequence[int]) -> tuple[
    dict[str, list[Any]], list[dict[str, Any]]
]:
    nominal = base.scenario().plant
    inputs: dict[str, list[Any]] = {}
    variants = []
    for i in indices:
        row_in, ov = config.draw(i, nominal)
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
) -> BatchTable:
    """Run the Monte Carlo study; returns its table (``meta["montecarlo"]`` holds the configuration).

    With ``out_dir`` finished chunks are kept in ``out_dir/chunks`` and a restarted run
    resumes from them; :func:`write_results` writes the table, summary and plots.

    Parameters
    ----------
    config:
        The study (scenario, N, seed, perturbations).
    workers, out_dir, dask, chunk_size:
        Execution, as for :func:`ehservo.batch.run_batch`; they never change the table.
    progress:
        Show a progress bar on stderr.

    Returns
    -------
    BatchTable
        Columns ``index``, ``seed``, ``spawn_key``, the drawn factors (coefficient mode),
        the realised or varied parameters, then the batch's output columns.
    """
    base = config.base()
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


def replay_index(config: MonteCarloConfig, index: int) -> tuple[Result, dict[str, Any], dict[str, Any]]:
    """Re-run row ``index`` alone: (full result, its input columns, its overrides)."""
    if not 0 <= index < config.n:
        raise ConfigError("--replay", f"index must be in [0, {config.n}), got {index}")
    base = config.base()
    inputs, variants = _plan(config, base, [index])
    overrides = variants[0]
    result = replay_variant(base, overrides, config.options)
    return result, {k: v[0] for k, v in inputs.items()}, overrides


def replay(table: BatchTable, index: int) -> Result:
    """The full signals of row ``index`` of a Monte Carlo table, recomputed from its seed material.

    Raises :class:`ConfigError` if the recomputed draws differ from the row's recorded
    values (the table was made with another configuration or version).
    """
    row = table.row(index)
    config = MonteCarloConfig.from_config(table.meta["montecarlo"])
    result, inputs, overrides = replay_index(config, int(row["spawn_key"]))
    for key, value in {**inputs, **overrides}.items():
        recorded = row.get(key)
        if recorded != value and not (isinstance(value, str) and str(recorded) == value):
            raise ConfigError(key, f"replayed draw {value!r} differs from the table's {recorded!r} for row {index}")
    return result


def load_config(out_dir: str | Path) -> MonteCarloConfig:
    """The configuration recorded in ``out_dir/summary.json`` by a previous run."""
    path = Path(out_dir) / "summary.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return MonteCarloConfig.from_config(data["configuration"]["montecarlo"])
    except (OSError, KeyError, json.JSONDecodeError) as exc:
        raise ConfigError(str(path), f"no Monte Carlo configuration there: {exc}") from None


# ----------------------------------------------------------------------------- summary
def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the bounds are exactly 0 at k = 0 and 1 at k = n; floating point misses them by an ulp
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def summarise(table: BatchTable) -> dict[str, Any]:
    """Failure rate (with 95 % Wilson interval), per-flag pass rates and metric quantiles.

    A row fails unless it completed and its ``pass`` flag is 1. Quantiles are over
    completed rows, by the inverted-CDF rule (each is an observed value, so an infinite
    recovery time stays infinite instead of poisoning an interpolation).
    """
    n = len(table)
    counts = status_counts(table)
    completed = table["status"] == "completed"
    fails = int(np.sum(~(completed & (table["pass"] == 1.0))))
    out: dict[str, Any] = {
        "n": n,
        "status_counts": counts,
        "failure_rate": fails / n,
        "failure_rate_ci95": wilson_interval(fails, n),
        "pass_rates": {},
        "quantile_levels": list(QUANTILE_LEVELS),
        "quantiles": {},
        "non_finite": {},
    }
    for c in FLAG_COLUMNS:
        f = table[c.name]
        applicable = ~np.isnan(f)
        k = int(np.sum(f[applicable] == 1.0))
        m = int(np.sum(applicable))
        out["pass_rates"][c.name] = {"applicable": m, "pass": k, "rate": k / m if m else None}
    for c in METRIC_COLUMNS:
        v = table[c.name][completed]
        v = v[~np.isnan(v)]
        out["non_finite"][c.name] = int(np.sum(~np.isfinite(v)))
        if v.size:
            qs = np.quantile(v, QUANTILE_LEVELS, method="inverted_cdf")
            out["quantiles"][c.name] = {f"q{q:g}": float(x) for q, x in zip(QUANTILE_LEVELS, qs)}
    messages: dict[str, int] = {}
    for status, msg in zip(table["status"], table["message"]):
        if status in ("error", "exception"):
            messages[str(msg)] = messages.get(str(msg), 0) + 1
    out["error_messages"] = dict(sorted(messages.items(), key=lambda kv: -kv[1])[:10])
    return out


# ----------------------------------------------------------------------------- plots
def _png(fig: Any) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def _hist_ecdf(values: np.ndarray, scale: float, unit: str, title: str, limit: float | None, n_total: int) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_h, ax_e = fig.subplots(1, 2)
    finite = values[np.isfinite(values)] * scale
    n_inf = int(np.sum(np.isinf(values)))
    if finite.size:
        positive = finite[finite > 0]
        # a spread over more than two decades reads better on a log axis
        log = positive.size == finite.size and positive.size > 1 and positive.max() / positive.min() > 100
        bins: Any = np.geomspace(positive.min(), positive.max(), 40) if log else 40
        ax_h.hist(finite, bins=bins, color="tab:blue", alpha=0.8, edgecolor="white", linewidth=0.4)
        xs = np.sort(finite)
        ax_e.step(xs, np.arange(1, xs.size + 1) / n_total, where="post", color="tab:blue")
        if log:
            ax_h.set_xscale("log")
            ax_e.set_xscale("log")
    if limit is not None:
        for ax in (ax_h, ax_e):
            ax.axvline(limit * scale, color="tab:red", linestyle="--", label=f"limit {limit * scale:g} {unit}")
        ax_e.legend(loc="lower right")
    ax_h.set_xlabel(f"{title} [{unit}]")
    ax_h.set_ylabel("runs")
    ax_e.set_xlabel(f"{title} [{unit}]")
    ax_e.set_ylabel("fraction of all runs ≤ x")
    ax_e.set_ylim(0, 1.02)
    ax_e.grid(True, alpha=0.3)
    ax_h.grid(True, alpha=0.3)
    extra = f"; {n_inf} never (∞)" if n_inf else ""
    missing = n_total - finite.size - n_inf
    extra += f"; {missing} without a value (not completed)" if missing else ""
    stats = ""
    if values.size:
        q05, q50, q95 = np.quantile(values * scale, (0.05, 0.5, 0.95), method="inverted_cdf")
        stats = f"\nmedian {q50:.3g} {unit}, 5-95 % range {q05:.3g}-{q95:.3g} {unit}"
    fig.suptitle(f"{title} of {n_total} runs: {finite.size} with a finite value{extra}{stats}")
    return fig


def plot_metric(
    table: BatchTable, metric: str, *, scale: float = 1.0, unit: str = "", limit: float | None = None
) -> Any:
    """Histogram and ECDF of a metric column over completed rows (a Figure)."""
    completed = table["status"] == "completed"
    v = table[metric][completed]
    return _hist_ecdf(v[~np.isnan(v)], scale, unit or table.units.get(metric, "-"), metric, limit, len(table))


def plot_failure_rate(table: BatchTable, summary: Mapping[str, Any] | None = None) -> Any:
    """Bar chart: share of runs per status, and failure rate per claim flag, with 95 % intervals."""
    from matplotlib.figure import Figure

    summary = summary or summarise(table)
    n = len(table)
    labels, rates, lows, highs, colours = [], [], [], [], []
    for status, k in summary["status_counts"].items():
        if k == 0 and status != "completed":
            continue  # listed in the title instead
        lo, hi = wilson_interval(k, n)
        labels.append(f"status {status}")
        rates.append(k / n)
        # max(0, ...): the interval can miss the estimate by a rounding error
        lows.append(max(0.0, k / n - lo))
        highs.append(max(0.0, hi - k / n))
        colours.append("tab:green" if status == "completed" else "tab:gray")
    for name, pr in summary["pass_rates"].items():
        m = pr["applicable"]
        if not m:
            continue
        k = m - pr["pass"]
        lo, hi = wilson_interval(k, m)
        labels.append(f"fails {name}" + ("" if m == n else f" ({m} applicable)"))
        rates.append(k / m)
        lows.append(max(0.0, k / m - lo))
        highs.append(max(0.0, hi - k / m))
        colours.append("tab:red" if name == "pass" else "tab:orange")
    fig = Figure(figsize=(9.0, 0.55 * len(labels) + 1.8), layout="constrained")
    ax = fig.subplots()
    y = np.arange(len(labels))[::-1]
    ax.barh(y, rates, xerr=[lows, highs], color=colours, capsize=3)
    for yi, r, down, up in zip(y, rates, lows, highs):
        if r + up > LABEL_INSIDE:  # no room right of the error bar: write inside the bar, left of it
            ax.text(r - down - 0.015, yi, f"{100 * r:.1f} %", va="center", ha="right", color="white")
        else:
            ax.text(r + up + 0.015, yi, f"{100 * r:.1f} %", va="center")
    ax.set_yticks(y, labels)
    ax.set_xlim(0, 1)
    ax.set_xlabel("fraction of runs (error bars: 95 % Wilson interval)")
    lo, hi = summary["failure_rate_ci95"]
    absent = [s for s, k in summary["status_counts"].items() if k == 0 and s != "completed"]
    ax.set_title(
        f"Failure rate {100 * summary['failure_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %) of {n} runs\n"
        "failed = not completed, or a claim of the paper does not hold"
        + (f"\n(no runs {', '.join(absent)})" if absent else "")
    )
    ax.grid(True, axis="x", alpha=0.3)
    return fig


def plot_failure_vs_inputs(table: BatchTable, inputs: Sequence[str], bins: int = 10) -> Any:
    """Failure rate binned over each sampled input (which perturbation breaks the claims)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import EngFormatter, MaxNLocator

    fig = Figure(figsize=(max(3.4 * len(inputs), MIN_FIG_WIDTH) + 0.8, 3.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(inputs), sharey=True))
    failed = ~((table["status"] == "completed") & (table["pass"] == 1.0))
    for ax, name in zip(axes, inputs):
        x = table[name].astype(float)
        edges = np.linspace(np.nanmin(x), np.nanmax(x), bins + 1)
        which = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
        counts = [int(np.sum(which == b)) for b in range(bins)]
        rate = [failed[which == b].mean() if c else np.nan for b, c in enumerate(counts)]
        centres = 0.5 * (edges[1:] + edges[:-1])
        ax.bar(centres, rate, width=np.diff(edges) * 0.9, color="tab:red", alpha=0.8)
        for xc, c in zip(centres, counts):  # runs per bin: how much each bar is worth
            ax.text(xc, 1.01, str(c), ha="center", va="bottom", fontsize=7, color="0.35")
        unit = table.units.get(name, "-")
        span = float(np.nanmax(np.abs(x)))
        if not ENG_RANGE[0] <= span <= ENG_RANGE[1]:  # physical values like 5e-5 m/V: SI prefixes
            ax.xaxis.set_major_formatter(EngFormatter(unit="" if unit == "-" else unit))
            ax.set_xlabel(name)
        else:
            ax.set_xlabel(f"{name} [{unit}]")
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.set_ylim(0, 1.1)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("failure rate in bin")
    fig.suptitle("Failure rate against each sampled input (numbers: runs per bin)")
    return fig


def write_results(
    out_dir: str | Path, table: BatchTable, *, workers: int | str | None = None, wall_time: float | None = None
) -> dict[str, Any]:
    """Write table.csv (+ table.parquet), summary.json and the plots; returns the summary."""
    out = Path(out_dir)
    cfg = dict(table.meta.get("montecarlo", {}))
    summ = summarise(table)
    base = table.meta.get("base", {})
    record: dict[str, Any] = {
        "ehservo_version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "seed": cfg.get("seed"),
        **summ,
        "configuration": {"montecarlo": cfg, "base": base},
        "criteria": dict(table.meta.get("options", {}).get("criteria", {})),
        "execution": {"workers": workers, "wall_time_s": wall_time, **dict(table.meta.get("stats", {}))},
    }
    files: dict[str, str | bytes] = {"summary.json": summary_json(record)}
    crit = record["criteria"]
    files["rms_e1.png"] = _png(plot_metric(table, "rms_e1", scale=1e3, unit="mm"))
    if np.any(~np.isnan(table["recovery_time"])):
        files["recovery_time.png"] = _png(
            plot_metric(table, "recovery_time", scale=1e3, unit="ms", limit=crit.get("recovery_limit"))
        )
    files["failure_rate.png"] = _png(plot_failure_rate(table, summ))
    sampled = [c for c in table.names if c.startswith("f_")] or list(cfg.get("vary", {}))
    sampled = [c for c in sampled if table[c].dtype.kind == "f"]
    if sampled:
        files["failure_vs_inputs.png"] = _png(plot_failure_vs_inputs(table, sampled))
    write_outputs(out, table, files)
    return record


# ----------------------------------------------------------------------------- CLI
def add_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "montecarlo",
        help="Monte Carlo robustness study (default: ±50 %% on the coefficients of eq. 5, paper section 4)",
        description="Run N perturbed plants under the nominally designed controller; write table.csv, "
        "summary.json and plots. Without --vary, the coefficients a1, a2, a3, b of eq. (5) are drawn "
        "uniformly within ±uncertainty and realised through k, beta_e, C_tp and k_v of the simulated plant.",
    )
    add_common_arguments(p)
    p.add_argument("--n", type=int, default=100, help="number of runs (default 100)")
    p.add_argument("--seed", type=int, default=None, help="root seed (default: random, printed and recorded)")
    p.add_argument(
        "--vary", action="append", default=[], metavar="KEY=DIST", help=f"vary a parameter: {DISTRIBUTION_FORMS}"
    )
    p.add_argument("--uncertainty", type=float, default=PAPER_UNCERTAINTY,
                   help="relative fluctuation of the coefficients of eq. (5) (default 0.5, the paper's)")
    p.add_argument("--fixed-step", action="store_true",
                   help="keep sim.h even where the perturbed plant needs a smaller step (those runs become error rows)")
    p.add_argument("--replay", type=int, default=None, metavar="INDEX",
                   help="re-run row INDEX alone with full signals into OUT/replay_INDEX (same arguments as the run; "
                   "without --seed the configuration is read from OUT/summary.json)")
    p.set_defaults(func=_cmd_montecarlo)


def _config_from_args(args: argparse.Namespace) -> MonteCarloConfig:
    seed = args.seed if args.seed is not None else secrets.randbits(63)
    return MonteCarloConfig(
        scenario=args.scenario,
        n=args.n,
        seed=seed,
        sets=tuple(args.set),
        vary=tuple(parse_vary(v) for v in args.vary),
        uncertainty=args.uncertainty,
        options=RunOptions(auto_step=not args.fixed_step),
    )


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    check_workers(args.workers)
    if args.replay is not None:
        return _cmd_replay(args)
    config = _config_from_args(args)
    if args.seed is None:
        print(f"montecarlo: seed {config.seed} (drawn at random; pass --seed {config.seed} to repeat)")
    t0 = time.perf_counter()
    table = run_montecarlo(
        config,
        workers=args.workers,
        out_dir=args.out,
        dask=args.dask,
        chunk_size=args.chunk_size,
        progress=not args.no_progress,
    )
    wall = time.perf_counter() - t0
    workers = "dask " + str(args.dask) if args.dask else (args.workers or os.cpu_count() or 1)
    record = write_results(args.out, table, workers=workers, wall_time=wall)
    stats = table.meta["stats"]
    lo, hi = record["failure_rate_ci95"]
    counts = ", ".join(f"{k} {v}" for k, v in record["status_counts"].items() if v)
    print(
        f"montecarlo {config.scenario}: {config.n} runs in {wall:.1f} s ({config.n / wall:.1f} runs/s; "
        f"{stats['computed']} chunks computed, {stats['reused']} reused); {counts}; "
        f"failure rate {100 * record['failure_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %); "
        f"wrote {Path(args.out) / 'table.csv'}, summary.json and plots"
    )
    return 1 if record["status_counts"].get("exception") else 0


def _cmd_replay(args: argparse.Namespace) -> int:
    out = Path(args.out)
    config = _config_from_args(args) if args.seed is not None else load_config(out)
    if args.seed is None and config.scenario != args.scenario:
        raise ConfigError("scenario", f"{out / 'summary.json'} is a run of {config.scenario!r}, not {args.scenario!r}")
    if args.seed is None:
        config = dataclasses.replace(config, n=max(config.n, args.replay + 1))
    else:
        config = dataclasses.replace(config, n=max(args.n, args.replay + 1))
    result, inputs, overrides = replay_index(config, args.replay)
    base = config.base()
    metrics = variant_metrics(result, base, overrides, config.options) if result.ok else {}
    target = out / f"replay_{args.replay:05d}"
    result.save(target, metrics={"row": {**inputs, **overrides}, **metrics})
    print(f"replayed row {args.replay}: {result.message}; wrote {target / 'signals.csv'} and run.json")
    table_path = out / "table.csv"
    if table_path.exists():
        table = BatchTable.from_csv(table_path)
        rows = np.nonzero(table["index"] == args.replay)[0]
        if rows.size:
            row = table.row(int(rows[0]))
            diffs = [k for k, v in metrics.items() if not _same(row.get(k), v)]
            if diffs:
                what = ", ".join(diffs)
                print(f"ehservo: replay differs from {table_path} row {args.replay} in {what}", file=sys.stderr)
                return 1
            print(f"metrics equal {table_path} row {args.replay} exactly")
    return 0 if result.ok else 1


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)
