"""Parameter sweeps: 1-D and 2-D grids over any override key, as a table and a map.

``ehservo sweep SCENARIO --grid plant.omega_v=628:2513:6 --grid controller.Ts=2.5e-4:2e-3:4 --log controller.Ts``
runs every grid point (the product of the axes, first axis slowest) through
:func:`ehservo.study.runner.run_batch` and maps the chosen metric or pass flag over the grid
(:func:`metric_grid`, :func:`text_map`); the command draws it as a line (1-D) or a heat map
(2-D) with :func:`ehservo.figures.study.plot_sweep`. A grid point the
scenario rejects (e.g. a ``controller.Ts`` that is not a multiple of ``sim.h``, or does
not divide ``sim.t_end``) is an error row, drawn grey; ``--snap-ts`` snaps Ts to the ``h``
grid instead and the row's message says so.

Each point is ``base.with_overrides(point)``, with the scenario's one meaning per key: a
``plant.*`` axis changes the simulated plant only, so the controller keeps its design
model (a robustness sweep); sweep ``design.*`` as well, or set
``design.follows_plant = true``, for a controller re-designed at every point.

Grid values are rounded to 12 significant digits, so ``geomspace`` and ``linspace``
rounding noise (0.0005000000000000001) does not reach the scenario or the table.
"""

from __future__ import annotations

import dataclasses
import datetime
import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo.errors import ConfigError
from ehservo.outputs import write_files_atomically
from ehservo.scenario import Scenario
from ehservo.study.progress import Progress
from ehservo.study.rows import DIAG_COLUMNS, FLAG_COLUMNS, RunOptions, check_rows, metric_columns, summary_json
from ehservo.study.runner import check_keys, run_batch
from ehservo.study.summary import status_counts
from ehservo.study.table import BatchTable, parquet_available

__all__ = [
    "GRID_FORM",
    "MAX_AXES_PLOTTED",
    "STALE_PATTERNS",
    "GridAxis",
    "check_axes",
    "fmt",
    "grid_size",
    "grid_variants",
    "mappable_columns",
    "metric_grid",
    "parse_grid",
    "run_sweep",
    "text_map",
    "write_results",
]

SIGNIFICANT_DIGITS = 12
MAX_AXES_PLOTTED = 2
GRID_FORM = "KEY=START:STOP:NUM, e.g. plant.omega_v=628:2513:6"
#: Files of an earlier study in the same --out that a new one replaces or removes.
STALE_PATTERNS = ("*.png", "table.csv", "table.parquet", "summary.json")


def mappable_columns() -> tuple[str, ...]:
    """Columns a sweep can map (``--metric``): every registered metric, the pass flags, the diagnostics."""
    return tuple(c.name for c in metric_columns() + FLAG_COLUMNS + DIAG_COLUMNS)


@dataclasses.dataclass(frozen=True)
class GridAxis:
    """One axis of a sweep: ``num`` values from ``start`` to ``stop`` (inclusive), linear or logarithmic."""

    key: str
    start: float
    stop: float
    num: int
    log: bool = False

    def __post_init__(self) -> None:
        if self.num < 1:
            raise ConfigError(self.key, f"grid needs NUM >= 1 points, got {self.num}")
        check_rows(self.num, self.key)
        if self.log and not (self.start > 0 and self.stop > 0):
            raise ConfigError(self.key, f"a --log grid needs START > 0 and STOP > 0, got {self.start:g}:{self.stop:g}")

    def values(self) -> np.ndarray:
        """The grid values, rounded to ``SIGNIFICANT_DIGITS`` significant digits."""
        spacing = np.geomspace if self.log else np.linspace
        raw = spacing(self.start, self.stop, self.num)
        return np.array([float(f"{v:.{SIGNIFICANT_DIGITS}g}") for v in raw])

    def to_config(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def parse_grid(text: str, log_keys: Sequence[str] = ()) -> GridAxis:
    """Parse ``KEY=START:STOP:NUM`` strictly (errors name the key and the form)."""
    if "=" not in text:
        raise ConfigError(text, f"--grid must look like {GRID_FORM}")
    key, spec = (s.strip() for s in text.split("=", 1))
    parts = spec.split(":")
    if not key or len(parts) != 3:
        raise ConfigError(key or text, f"--grid must look like {GRID_FORM}, got {text!r}")
    try:
        start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(key, f"START and STOP must be numbers ({GRID_FORM}), got {spec!r}") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ConfigError(key, f"START and STOP must be finite, got {spec!r}")
    try:
        num = int(parts[2])
    except ValueError:
        raise ConfigError(key, f"NUM must be an integer >= 1 ({GRID_FORM}), got {parts[2]!r}") from None
    return GridAxis(key, start, stop, num, key in log_keys)


def grid_size(axes: Sequence[GridAxis]) -> int:
    """Number of grid points (the product of the axes' sizes)."""
    return math.prod(a.num for a in axes)


def grid_variants(axes: Sequence[GridAxis]) -> list[dict[str, Any]]:
    """Overrides of every grid point, first axis slowest."""
    check_rows(grid_size(axes), "--grid")
    values = [a.values() for a in axes]
    return [{a.key: float(v) for a, v in zip(axes, point)} for point in itertools.product(*values)]


def check_axes(base: Scenario, axes: Sequence[GridAxis]) -> None:
    """Refuse, before any run, a sweep without axes, with a key twice, too many points or an unknown key."""
    if not axes:
        raise ConfigError("--grid", f"a sweep needs at least one --grid {GRID_FORM}")
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ConfigError(dup, "appears in two --grid axes")
    check_rows(grid_size(axes), "--grid")
    check_keys(base, {a.key: float(a.values()[0]) for a in axes})


def run_sweep(
    base: Scenario,
    axes: Sequence[GridAxis],
    *,
    options: RunOptions | None = None,
    workers: int | None = None,
    out_dir: str | Path | None = None,
    dask: Any = None,
    chunk_size: int | None = None,
    progress: bool = False,
) -> BatchTable:
    """Run every grid point of ``axes`` on ``base``; one table row per point.

    Parameters
    ----------
    base:
        The base scenario.
    axes:
        The grid axes (product, first axis slowest); keys are checked before any run,
        and the grid may have at most :data:`~ehservo.study.runner.MAX_ROWS` points.
    options, workers, out_dir, dask, chunk_size, progress:
        As for :func:`ehservo.study.runner.run_batch`.

    Returns
    -------
    BatchTable
        One row per grid point; ``meta["sweep"]`` records the axes.
    """
    check_axes(base, axes)
    variants = grid_variants(axes)
    return run_batch(
        base,
        variants,
        options=options,
        workers=workers,
        out_dir=out_dir,
        dask=dask,
        chunk_size=chunk_size,
        progress=Progress(len(variants), "sweep", enabled=progress),
        meta={"sweep": {"axes": [a.to_config() for a in axes]}},
    )


def metric_grid(table: BatchTable, axes: Sequence[GridAxis], metric: str) -> tuple[np.ndarray, np.ndarray]:
    """(values, status) of ``metric`` reshaped to the grid (rows: first axis)."""
    shape = tuple(a.num for a in axes)
    return table[metric].reshape(shape), table["status"].reshape(shape)


def fmt(v: float) -> str:
    """A grid value or metric as a short label."""
    return f"{v:.4g}"


def text_map(table: BatchTable, axes: Sequence[GridAxis], metric: str) -> str:
    """The metric over the grid as aligned text (rows: first axis); empty for more than two axes."""
    values, status = metric_grid(table, axes, metric)
    if len(axes) == 1:
        return "\n".join(f"{axes[0].key} = {fmt(x)}: " + (fmt(v) if np.isfinite(v) else str(s))
                         for x, v, s in zip(axes[0].values(), values, status))
    if len(axes) != MAX_AXES_PLOTTED:
        return ""
    cells = [[(fmt(v) if np.isfinite(v) else str(s)) for v, s in zip(rv, rs)] for rv, rs in zip(values, status)]
    head = [f"{axes[0].key} \\ {axes[1].key}", *(fmt(x) for x in axes[1].values())]
    rows = [[fmt(y), *r] for y, r in zip(axes[0].values(), cells)]
    width = [max(len(r[j]) for r in [head, *rows]) for j in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(r, width)) for r in [head, *rows])


def write_results(out_dir: str | Path, table: BatchTable, axes: Sequence[GridAxis], metric: str,
                  *, wall_time: float | None = None, figures: Mapping[str, bytes] | None = None) -> dict[str, Any]:
    """Write table.csv (+ parquet), summary.json (grid, map of ``metric``) and ``figures``; returns the summary.

    ``figures``: file name -> PNG, drawn by the caller (``ehservo sweep`` draws sweep.png with
    :func:`ehservo.figures.study.plot_sweep` for at most :data:`MAX_AXES_PLOTTED` axes); they
    are written in the same group as the table. Files of an earlier study in ``out_dir``
    that this one does not write (e.g. the plots of a Monte Carlo study, or sweep.png of an
    earlier 2-D sweep when this one has three axes) are removed after the new ones are in place.
    """
    values, status = metric_grid(table, axes, metric)
    record: dict[str, Any] = {
        "ehservo_version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "design_rule": table.meta.get("design_rule"),
        "axes": [{**a.to_config(), "values": a.values().tolist()} for a in axes],
        "metric": metric,
        "map": values.tolist(),
        "status_map": status.tolist(),
        "status_counts": status_counts(table),
        "configuration": {"base": table.meta.get("base"), "options": table.meta.get("options")},
        "execution": {"wall_time_s": wall_time, **dict(table.meta.get("stats", {}))},
    }
    files: dict[str, str | bytes] = {"table.csv": table.csv_text(), "summary.json": summary_json(record)}
    if parquet_available():
        files["table.parquet"] = table.parquet_bytes()
    files.update(figures or {})
    write_files_atomically(out_dir, files, stale_patterns=STALE_PATTERNS)
    return record

