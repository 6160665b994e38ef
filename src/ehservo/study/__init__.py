"""Studies: many variants of one scenario — batches, Monte Carlo robustness studies, parameter sweeps.

A base scenario is a :class:`~ehservo.scenario.Scenario`; a variant is
``base.with_overrides(overrides)``, the one scenario builder (so a variant means what
``ehservo run BASE --set ...`` means). Modules:

- :mod:`~ehservo.study.table`: :class:`BatchTable`, the frozen result table (CSV, Parquet);
- :mod:`~ehservo.study.execution`: chunks, the resumable chunk store, local and Dask
  executors, the progress bar;
- :mod:`~ehservo.study.runner`: run options, one variant (:func:`run_variant`,
  :func:`replay_variant`), a whole batch (:func:`run_batch`), the output columns;
- :mod:`~ehservo.study.summary`: status counts, Wilson intervals, pass rates, quantiles;
- :mod:`~ehservo.study.montecarlo`: seeded perturbations of the plant, replay of any row;
- :mod:`~ehservo.study.sweep`: 1-D/2-D grids over override keys.

Figures are in :mod:`ehservo.figures.study`; the commands in :mod:`ehservo.cli.montecarlo`
and :mod:`ehservo.cli.sweep`. Nothing here imports matplotlib.
"""

from __future__ import annotations

from ehservo.study.dask import DaskExecutor
from ehservo.study.execution import LocalExecutor
from ehservo.study.montecarlo import MonteCarloConfig, realise_coefficients, replay, run_montecarlo
from ehservo.study.progress import Progress
from ehservo.study.rows import MAX_ROWS, STATUSES, RunOptions, output_columns
from ehservo.study.runner import BaseSpec, PassCriteria, run_batch
from ehservo.study.summary import status_counts, summarise, wilson_interval
from ehservo.study.sweep import GridAxis, parse_grid, run_sweep
from ehservo.study.table import BatchTable, Column
from ehservo.study.variants import metric_row, replay_variant, run_variant

__all__ = [
    "MAX_ROWS",
    "STATUSES",
    "BaseSpec",
    "BatchTable",
    "Column",
    "DaskExecutor",
    "GridAxis",
    "LocalExecutor",
    "MonteCarloConfig",
    "PassCriteria",
    "Progress",
    "RunOptions",
    "metric_row",
    "output_columns",
    "parse_grid",
    "realise_coefficients",
    "replay",
    "replay_variant",
    "run_batch",
    "run_montecarlo",
    "run_sweep",
    "run_variant",
    "status_counts",
    "summarise",
    "wilson_interval",
]
