"""Parameter sweeps: 1-D and 2-D grids over any override key, as a table and a map.

``ehservo sweep SCENARIO --grid plant.omega_v=628:2513:6 --grid controller.Ts=2.5e-4:2e-3:4 --log controller.Ts``
runs every grid point (the product of the axes, first axis slowest) through
:func:`ehservo.batch.run_batch` and draws the chosen metric or pass flag as a line (1-D)
or a heat map (2-D). A grid point the scenario rejects (e.g. a ``controller.Ts`` that is
not a multiple of ``sim.h``, or does not divide ``sim.t_end``) is an error row, drawn
grey; ``--snap-ts`` snaps Ts to the ``h`` grid instead and the row's message says so.

Overrides have ``--set`` semantics: a ``plant.*`` value changes the design model too,
unless the scenario pins ``design.*`` (add ``--set design.k_v=5e-5`` for a robustness
sweep where the controller keeps its nominal model).

Grid values are rounded to 12 significant digits, so ``geomspace`` and ``linspace``
rounding noise (0.0005000000000000001) does not reach the scenario or the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import itertools
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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
    run_batch,
    status_counts,
    summary_json,
    write_outputs,
)
from ehservo.errors import ConfigError

__all__ = ["GridAxis", "grid_variants", "metric_grid", "parse_grid", "plot_sweep", "run_sweep"]

SIGNIFICANT_DIGITS = 12
MAX_AXES_PLOTTED = 2
GRID_FORM = "KEY=START:STOP:NUM, e.g. plant.omega_v=628:2513:6"
# log colour scale for a positive metric spanning more than this ratio
LOG_SPAN = 100.0
# heat-map cells whose normalised value exceeds this are bright (viridis): label them in black
BRIGHT_CELL = 0.6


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


def grid_variants(axes: Sequence[GridAxis]) -> list[dict[str, Any]]:
    """Overrides of every grid point, first axis slowest."""
    values = [a.values() for a in axes]
    return [{a.key: float(v) for a, v in zip(axes, point)} for point in itertools.product(*values)]


def run_sweep(
    base: BaseSpec,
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
        The grid axes (product, first axis slowest); keys are checked before any run.
    options, workers, out_dir, dask, chunk_size, progress:
        As for :func:`ehservo.batch.run_batch`.

    Returns
    -------
    BatchTable
        One row per grid point; ``meta["sweep"]`` records the axes.
    """
    if not axes:
        raise ConfigError("--grid", f"a sweep needs at least one --grid {GRID_FORM}")
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ConfigError(keys[0], "appears in two --grid axes")
    check_keys(base, keys)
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


def _fmt(v: float) -> str:
    return f"{v:.4g}"


# short names of the claim flags, for labelling failed cells of a "pass" map
_CLAIM_SHORT = {"pass_in_layer": "layer", "pass_steady_state": "steady", "pass_recovery": "recovery"}


def _failed_claims(table: BatchTable, axes: Sequence[GridAxis]) -> list[list[list[str]]]:
    """Per grid cell, the short names of the claim flags that fail."""
    shape = tuple(a.num for a in axes)
    flags = {short: table[name].reshape(shape) for name, short in _CLAIM_SHORT.items()}
    return [[[short for short, f in flags.items() if f[i, j] == 0.0] for j in range(shape[1])]
            for i in range(shape[0])]


def plot_sweep(table: BatchTable, axes: Sequence[GridAxis], metric: str, *, title: str = "") -> Any:
    """Line plot (1-D) or heat map (2-D) of a metric or pass flag over the grid (a Figure).

    Pass flags are drawn as categories (pass / fail / diverged / error); other metrics
    with a colour scale (logarithmic when positive and spanning more than two decades).
    Cells without a value (error or diverged rows) are grey and labelled.
    """
    from matplotlib.figure import Figure

    if not 1 <= len(axes) <= MAX_AXES_PLOTTED:
        raise ConfigError("--grid", f"can plot 1 or 2 axes, got {len(axes)} (the table has every point)")
    is_flag = metric in {c.name for c in FLAG_COLUMNS}
    values, status = metric_grid(table, axes, metric)
    unit = table.units.get(metric, "-")
    label = metric if unit == "-" else f"{metric} [{unit}]"
    source = str(table.meta.get("base", {}).get("source", "")).removeprefix("builtin:")
    what = "claims 1 (steady), 3 (layer), 4 (recovery) of the paper hold" if metric == "pass" else metric
    title = title or f"{source}: {what}\nover {' × '.join(a.key for a in axes)}"
    if len(axes) == 1:
        fig = Figure(figsize=(8.0, 4.5), layout="constrained")
        ax = fig.subplots()
        x = axes[0].values()
        ok = ~np.isnan(values)
        ax.plot(x[ok], values[ok], "o-", color="tab:blue")
        for xi, st in zip(x[~ok], status[~ok]):
            ax.axvline(xi, color="0.6", linestyle=":")
            ax.annotate(st, (xi, 0.5), xycoords=("data", "axes fraction"), rotation=90, color="0.4", ha="right")
        if axes[0].log:
            ax.set_xscale("log")
        if is_flag:
            ax.set_yticks([0, 1], ["fail", "pass"])
            ax.set_ylim(-0.2, 1.2)
        elif np.all(values[ok] > 0) and ok.sum() > 1 and values[ok].max() / values[ok].min() > LOG_SPAN:
            ax.set_yscale("log")
        ax.set_xlabel(_axis_label(table, axes[0]))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.set_title(title)
        return fig

    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize

    fig = Figure(figsize=(1.3 * axes[1].num + 3.5, 0.8 * axes[0].num + 2.2), layout="constrained")
    ax = fig.subplots()
    ny, nx = values.shape
    if is_flag:
        # categories: 0 fail, 1 pass, 2 diverged, 3 error/exception
        cat = np.where(np.isnan(values), 3.0, values)
        cat = np.where(status == "diverged", 2.0, cat)
        cmap = ListedColormap(["tab:red", "tab:green", "darkred", "0.75"])
        im = ax.imshow(cat, cmap=cmap, norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5, 3.5], 4), origin="lower", aspect="auto")
        names = {0.0: "fail", 1.0: "pass", 2.0: "diverged", 3.0: "error"}
        failed = _failed_claims(table, axes) if metric == "pass" else None
        for i in range(ny):
            for j in range(nx):
                text = names[float(cat[i, j])]
                if failed is not None and cat[i, j] == 0.0 and failed[i][j]:
                    text += "\n" + ", ".join(failed[i][j])
                ax.text(j, i, text, ha="center", va="center", fontsize=9,
                        color="white" if cat[i, j] in (0.0, 2.0) else "black")
        cbar = fig.colorbar(im, ax=ax, ticks=[0, 1, 2, 3])
        cbar.ax.set_yticklabels(["fail", "pass", "diverged", "error"])
    else:
        ok = np.isfinite(values)
        v = values[ok]
        positive = v.size > 1 and np.all(v > 0)
        norm: Normalize
        if positive and v.max() / v.min() > LOG_SPAN:
            norm = LogNorm(v.min(), v.max())
        elif v.size:
            norm = Normalize(v.min(), v.max())
        else:
            norm = Normalize(0, 1)
        masked = np.ma.masked_invalid(values)
        viridis = colormaps["viridis"].with_extremes(bad="0.75")
        im = ax.imshow(masked, cmap=viridis, norm=norm, origin="lower", aspect="auto")
        for i in range(ny):
            for j in range(nx):
                finite = bool(np.isfinite(values[i, j]))
                text = _fmt(values[i, j]) if finite else str(status[i, j])
                # dark text on the bright end of viridis, white on the dark end
                bright = finite and float(norm(values[i, j])) > BRIGHT_CELL
                ax.text(j, i, text, ha="center", va="center", fontsize=8,
                        color="black" if bright or not finite else "white")
        fig.colorbar(im, ax=ax, label=label)
    ax.set_xticks(range(nx), _tick_labels(table, axes, 1))
    ax.set_yticks(range(ny), _tick_labels(table, axes, 0))
    ax.set_xlabel(_axis_label(table, axes[1]))
    ax.set_ylabel(_axis_label(table, axes[0]))
    ax.set_title(title)
    return fig


def _axis_label(table: BatchTable, axis: GridAxis) -> str:
    unit = table.units.get(axis.key, "-")
    return axis.key if unit == "-" else f"{axis.key} [{unit}]"


def _tick_labels(table: BatchTable, axes: Sequence[GridAxis], k: int) -> list[str]:
    """Grid values of axis k; a snapped controller.Ts also shows the value the runs used."""
    labels = [_fmt(v) for v in axes[k].values()]
    if axes[k].key != "controller.Ts":
        return labels
    used = np.moveaxis(table["Ts"].reshape(tuple(a.num for a in axes)), k, 0)
    for i, v in enumerate(axes[k].values()):
        u = used[i][np.isfinite(used[i])]
        if u.size and not np.isclose(u[0], v, rtol=1e-9, atol=0.0):
            labels[i] += f"\n(run at {_fmt(float(u[0]))})"
    return labels


def _png(fig: Any) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def write_results(out_dir: str | Path, table: BatchTable, axes: Sequence[GridAxis], metric: str,
                  *, wall_time: float | None = None) -> dict[str, Any]:
    """Write table.csv (+ parquet), summary.json (grid, map of ``metric``) and sweep.png; returns the summary."""
    values, status = metric_grid(table, axes, metric)
    record: dict[str, Any] = {
        "ehservo_version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "axes": [{**a.to_config(), "values": a.values().tolist()} for a in axes],
        "metric": metric,
        "map": values.tolist(),
        "status_map": status.tolist(),
        "status_counts": status_counts(table),
        "configuration": {"base": table.meta.get("base"), "options": table.meta.get("options")},
        "execution": {"wall_time_s": wall_time, **dict(table.meta.get("stats", {}))},
    }
    files: dict[str, str | bytes] = {"summary.json": summary_json(record)}
    if len(axes) <= MAX_AXES_PLOTTED:
        files["sweep.png"] = _png(plot_sweep(table, axes, metric))
    write_outputs(Path(out_dir), table, files)
    return record


# ----------------------------------------------------------------------------- CLI
METRIC_NAMES = tuple(c.name for c in METRIC_COLUMNS + FLAG_COLUMNS)


def add_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="1-D/2-D parameter sweep over any override key: table.csv and a line plot or heat map",
        description="Run every point of a grid over override keys (plant.*, controller.*, sim.*) and map a metric.",
    )
    add_common_arguments(p)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:NUM", required=True,
                   help="a grid axis, e.g. plant.omega_v=628:2513:6 (repeat for 2-D)")
    p.add_argument("--log", action="append", default=[], metavar="KEY", help="space this axis logarithmically")
    p.add_argument("--metric", default="pass", choices=METRIC_NAMES, help="metric or pass flag to map (default pass)")
    p.add_argument("--snap-ts", action="store_true", help="snap controller.Ts to a multiple of sim.h (else error rows)")
    p.add_argument("--auto-step", action="store_true",
                   help="reduce sim.h where a point's plant needs it for stability (else error rows)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    check_workers(args.workers)
    axes = [parse_grid(g, args.log) for g in args.grid]
    unknown_log = set(args.log) - {a.key for a in axes}
    if unknown_log:
        raise ConfigError("--log", f"{sorted(unknown_log)[0]} is not a --grid key")
    base = BaseSpec.load(args.scenario, args.set)
    t0 = time.perf_counter()
    table = run_sweep(
        base,
        axes,
        options=RunOptions(auto_step=args.auto_step, snap_ts=args.snap_ts),
        workers=args.workers,
        out_dir=args.out,
        dask=args.dask,
        chunk_size=args.chunk_size,
        progress=not args.no_progress,
    )
    wall = time.perf_counter() - t0
    record = write_results(args.out, table, axes, args.metric, wall_time=wall)
    counts = ", ".join(f"{k} {v}" for k, v in record["status_counts"].items() if v)
    print(f"sweep {args.scenario}: {len(table)} points in {wall:.1f} s; {counts}; "
          f"wrote {Path(args.out) / 'table.csv'}, summary.json" + (" and sweep.png" if len(axes) <= 2 else ""))
    print(_text_map(table, axes, args.metric))
    return 1 if record["status_counts"].get("exception") else 0


def _text_map(table: BatchTable, axes: Sequence[GridAxis], metric: str) -> str:
    """The metric over the grid as aligned text (rows: first axis)."""
    values, status = metric_grid(table, axes, metric)
    if len(axes) == 1:
        return "\n".join(f"{axes[0].key} = {_fmt(x)}: " + (_fmt(v) if np.isfinite(v) else str(s))
                         for x, v, s in zip(axes[0].values(), values, status))
    if len(axes) != MAX_AXES_PLOTTED:
        return ""
    cells = [[(_fmt(v) if np.isfinite(v) else str(s)) for v, s in zip(rv, rs)] for rv, rs in zip(values, status)]
    head = [f"{axes[0].key} \\ {axes[1].key}", *(_fmt(x) for x in axes[1].values())]
    rows = [[_fmt(y), *r] for y, r in zip(axes[0].values(), cells)]
    width = [max(len(r[j]) for r in [head, *rows]) for j in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(r, width)) for r in [head, *rows])
