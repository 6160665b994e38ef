"""Figures of studies: Monte Carlo distributions and failure rates, sweep lines and heat maps.

Every function returns a :class:`matplotlib.figure.Figure` (never shown, no pyplot
state); matplotlib is imported inside the functions, so importing this module is cheap.
:func:`png_bytes` renders a figure for :func:`ehservo.outputs.write_files_atomically`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.display import MM_FROM
from ehservo.errors import ConfigError
from ehservo.figures.common import figure_png
from ehservo.study.montecarlo import sampled_inputs
from ehservo.study.rows import FLAG_COLUMNS
from ehservo.study.summary import failed_mask, summarise, wilson_interval
from ehservo.study.sweep import MAX_AXES_PLOTTED, GridAxis, fmt, metric_grid
from ehservo.study.table import BatchTable

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "montecarlo_figures",
    "plot_failure_rate",
    "plot_failure_vs_inputs",
    "plot_metric",
    "plot_sweep",
    "png_bytes",
]

#: resolution of the study PNG files [dots per inch]: their labels are larger than the paper figures'
DPI = 110
#: failure-rate plot: a bar label that would end beyond this fraction is written inside the bar
LABEL_INSIDE = 0.85
#: inputs whose magnitude is outside this range get SI-prefixed tick labels (50 µ rather than 0.00005)
ENG_RANGE = (1e-2, 1e4)
MIN_FIG_WIDTH = 6.0  # inches: a single-panel figure still fits its title
#: histograms: more than two decades between the smallest and largest positive value → log axis
LOG_DECADES_RATIO = 100.0
HIST_BINS = 40
#: sweep maps: log colour (or y) scale for a positive metric spanning more than this ratio
LOG_SPAN = 100.0
#: heat-map cells whose normalised value exceeds this are bright (viridis): label them in black
BRIGHT_CELL = 0.6
# short names of the claim flags, for labelling failed cells of a "pass" map
_CLAIM_SHORT = {"pass_in_layer": "layer", "pass_steady_state": "steady", "pass_recovery": "recovery"}


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes at the study plots' resolution (:func:`ehservo.figures.common.figure_png`)."""
    return figure_png(fig, dpi=DPI)


# ----------------------------------------------------------------------------- Monte Carlo
def montecarlo_figures(table: BatchTable) -> dict[str, bytes]:
    """The plots of a Monte Carlo table as PNG files, by file name (what ``ehservo montecarlo`` writes).

    rms_e1.png and recovery_time.png (where the table has them), failure_rate.png, and
    failure_vs_inputs.png over the drawn inputs (:func:`ehservo.study.montecarlo.sampled_inputs`).
    """
    crit = dict(table.meta.get("options", {}).get("criteria", {}))
    files: dict[str, bytes] = {}
    if "rms_e1" in table:
        files["rms_e1.png"] = png_bytes(plot_metric(table, "rms_e1", scale=1e3, unit="mm"))
    if "recovery_time" in table and np.any(~np.isnan(table["recovery_time"])):
        files["recovery_time.png"] = png_bytes(
            plot_metric(table, "recovery_time", scale=1e3, unit="ms", limit=crit.get("recovery_limit"))
        )
    files["failure_rate.png"] = png_bytes(plot_failure_rate(table, summarise(table)))
    sampled = sampled_inputs(table)
    if sampled:
        files["failure_vs_inputs.png"] = png_bytes(plot_failure_vs_inputs(table, sampled))
    return files


def _hist_ecdf(values: np.ndarray, scale: float, unit: str, title: str, limit: float | None, n_total: int) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_h, ax_e = fig.subplots(1, 2)
    finite = values[np.isfinite(values)] * scale
    n_inf = int(np.sum(np.isinf(values)))
    if finite.size:
        positive = finite[finite > 0]
        # a spread over more than two decades reads better on a log axis
        log = positive.size == finite.size and positive.size > 1 and positive.max() / positive.min() > LOG_DECADES_RATIO
        bins: Any = np.geomspace(positive.min(), positive.max(), HIST_BINS) if log else HIST_BINS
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
    extra += f"; {missing} without a value (not completed, or not applicable)" if missing else ""
    stats = ""
    if values.size:
        q05, q50, q95 = np.quantile(values * scale, (0.05, 0.5, 0.95), method="inverted_cdf")
        stats = f"\nmedian {q50:.3g} {unit}, 5-95 % range {q05:.3g}-{q95:.3g} {unit}"
    fig.suptitle(f"{title} of {n_total} runs: {finite.size} with a finite value{extra}{stats}")
    return fig


def plot_metric(
    table: BatchTable, metric: str, *, scale: float = 1.0, unit: str = "", limit: float | None = None
) -> Figure:
    """Histogram and ECDF of a metric column over completed rows."""
    completed = table["status"] == "completed"
    v = table[metric][completed]
    return _hist_ecdf(v[~np.isnan(v)], scale, unit or table.units.get(metric, "-"), metric, limit, len(table))


def plot_failure_rate(table: BatchTable, summary: Mapping[str, Any] | None = None) -> Figure:
    """Bar chart: share of runs per status, and failure rate per claim flag, with 95 % intervals."""
    from matplotlib.figure import Figure

    summary = summary or summarise(table)
    n = len(table)
    labels: list[str] = []
    rates: list[float] = []
    lows: list[float] = []
    highs: list[float] = []
    colours: list[str] = []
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


def plot_failure_vs_inputs(table: BatchTable, inputs: Sequence[str], bins: int = 10) -> Figure:
    """Failure rate binned over each sampled input (which perturbation breaks the claims)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import EngFormatter, MaxNLocator

    fig = Figure(figsize=(max(3.4 * len(inputs), MIN_FIG_WIDTH) + 0.8, 3.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(inputs), sharey=True))
    failed = failed_mask(table)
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


# ----------------------------------------------------------------------------- sweeps
def _failed_claims(table: BatchTable, axes: Sequence[GridAxis]) -> list[list[list[str]]]:
    """Per grid cell, the short names of the claim flags that fail."""
    shape = tuple(a.num for a in axes)
    flags = {short: table[name].reshape(shape) for name, short in _CLAIM_SHORT.items()}
    return [[[short for short, f in flags.items() if f[i, j] == 0.0] for j in range(shape[1])]
            for i in range(shape[0])]


def _axis_label(table: BatchTable, axis: GridAxis) -> str:
    unit = table.units.get(axis.key, "-")
    return axis.key if unit == "-" else f"{axis.key} [{unit}]"


def _tick_labels(table: BatchTable, axes: Sequence[GridAxis], k: int) -> list[str]:
    """Grid values of axis k; a snapped controller.Ts also shows the value the runs used."""
    labels = [fmt(v) for v in axes[k].values()]
    if axes[k].key != "controller.Ts":
        return labels
    used = np.moveaxis(table["Ts"].reshape(tuple(a.num for a in axes)), k, 0)
    for i, v in enumerate(axes[k].values()):
        u = used[i][np.isfinite(used[i])]
        if u.size and not np.isclose(u[0], v, rtol=1e-9, atol=0.0):
            labels[i] += f"\n(run at {fmt(float(u[0]))})"
    return labels


def _readable_unit(values: np.ndarray, unit: str) -> tuple[float, str]:
    """(scale, unit) to draw a metric in: lengths in µm or mm, sub-second times in ms, else as stored.

    A tracking error of 40 µm on an axis in metres reads "4.0" under a "1e-5" offset.
    """
    finite = np.abs(values[np.isfinite(values)])
    top = float(finite.max()) if finite.size else 0.0
    if unit == "m":
        return (1e3, "mm") if top >= MM_FROM else (1e6, "µm")
    if unit == "s" and 0.0 < top < 1.0:
        return 1e3, "ms"
    return 1.0, unit


def plot_sweep(table: BatchTable, axes: Sequence[GridAxis], metric: str, *, title: str = "") -> Figure:
    """Line plot (1-D) or heat map (2-D) of a metric or pass flag over the grid.

    Pass flags are drawn as categories (pass / fail / diverged / error); other metrics
    with a colour scale (logarithmic when positive and spanning more than two decades).
    Cells without a value (error or diverged rows) are grey and labelled.
    """
    from matplotlib.figure import Figure

    if not 1 <= len(axes) <= MAX_AXES_PLOTTED:
        raise ConfigError("--grid", f"can plot 1 or 2 axes, got {len(axes)} (the table has every point)")
    is_flag = metric in {c.name for c in FLAG_COLUMNS}
    values, status = metric_grid(table, axes, metric)
    scale, unit = _readable_unit(values, table.units.get(metric, "-"))
    values = values * scale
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
        finite = values[ok & np.isfinite(values)]
        if is_flag:
            ax.set_yticks([0, 1], ["fail", "pass"])
            ax.set_ylim(-0.2, 1.2)
        elif finite.size > 1 and np.all(finite > 0) and finite.max() / finite.min() > LOG_SPAN:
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
                finite_cell = bool(np.isfinite(values[i, j]))
                text = fmt(values[i, j]) if finite_cell else str(status[i, j])
                # dark text on the bright end of viridis, white on the dark end
                bright = finite_cell and float(norm(values[i, j])) > BRIGHT_CELL
                ax.text(j, i, text, ha="center", va="center", fontsize=8,
                        color="black" if bright or not finite_cell else "white")
        fig.colorbar(im, ax=ax, label=label)
    ax.set_xticks(range(nx), _tick_labels(table, axes, 1))
    ax.set_yticks(range(ny), _tick_labels(table, axes, 0))
    ax.set_xlabel(_axis_label(table, axes[1]))
    ax.set_ylabel(_axis_label(table, axes[0]))
    ax.set_title(title)
    return fig
