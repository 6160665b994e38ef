"""After a tuning: the tuned gains on fresh draws, what the failing draws share, the tuned scenario as TOML.

:func:`validate` runs the tuned gains on *fresh* draws (another seed): the pass rate with its
95 % Wilson interval is the number that counts, never the training draws.
:func:`failure_profile` says what the failing draws have in common (claims broken,
diagnostics, factor ranges); :func:`gains_toml` writes ``tuned.toml``, a complete scenario
with the tuned gains, its ``[sensing]`` table and the estimator that ran.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.analysis.diagnostics import DIAGNOSTIC_COLUMNS
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario
from ehservo.study.directories import directory_names
from ehservo.study.montecarlo import PAPER_UNCERTAINTY, CoefficientFactors, MonteCarloConfig
from ehservo.study.rows import FLAG_COLUMNS, STATUS_COMPLETED, RunOptions
from ehservo.study.runner import run_batch
from ehservo.study.summary import failed_mask, wilson_interval
from ehservo.study.table import BatchTable
from ehservo.study.tune import TuneConfig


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
