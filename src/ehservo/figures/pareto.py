"""Pareto fronts of ``ehservo tune``: nominal RMS e1 against the pass rate under ±50 %, one or several laws.

matplotlib is imported inside the function (as in the other figure modules).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ehservo.figures.common import RUN_COLORS, WIDE
from ehservo.study.tune import GOAL_PASS_RATE
from ehservo.study.tune_space import RMS_REFERENCE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_pareto"]

#: x axis in log scale when the plotted RMS values span more than this ratio
LOG_SPAN = 10.0
#: margin below the lowest plotted pass rate [percentage points]
Y_MARGIN = 3.0
#: the pass-rate axis never starts above this [%], so the 95 % goal line is always visible
Y_TOP_START = 90.0
UM = 1e6  # m → µm
#: extra figure height for the legend below the axes [inches]
LEGEND_HEIGHT = 1.0


def plot_pareto(
    fronts: Sequence[Mapping[str, Any]], title: str, cloud: Sequence[tuple[float, float]] | None = None,
) -> Figure:
    """Front per law: training staircase (hollow), fresh-draw validated points with 95 % Wilson bars (filled).

    ``fronts``: ``{"label", "points"}`` with points as :func:`ehservo.study.tune_front.front_points`
    makes them (``rms_e1`` [m], ``train_pass_rate``, ``validation``, ``tuned``). ``cloud``:
    (mean nominal RMS e1 [m], training pass rate) of every evaluated candidate, drawn in grey
    (one law's run). The goal region (pass rate >= 95 %, RMS <= 40 µm) is shaded.
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig = Figure(figsize=(WIDE[0], WIDE[1] + LEGEND_HEIGHT), layout="constrained")
    ax = fig.subplots()
    xs: list[float] = []
    ys: list[float] = []
    handles: list[Any] = []
    grey = [(r * UM, 100 * p) for r, p in (cloud or ()) if math.isfinite(r)]
    draws: set[int] = set()
    for j, front in enumerate(fronts):
        color = RUN_COLORS[j % len(RUN_COLORS)]
        pts = [p for p in front["points"] if math.isfinite(p["rms_e1"])]
        if not pts:
            continue
        x = [p["rms_e1"] * UM for p in pts]
        y = [100 * p["train_pass_rate"] for p in pts]
        xs += x
        ys += y
        # the attainable set is above and right of each point: a staircase, not a line between points
        (line,) = ax.plot(x, y, drawstyle="steps-post", marker="o", markerfacecolor="none", color=color, alpha=0.8,
                          zorder=2, label=f"{front['label']} ({pts[0]['train_runs']} training runs)")
        handles.append(line)
        val = [p for p in pts if p["validation"] is not None]
        if val:
            vx = [p["rms_e1"] * UM for p in val]
            vy = [100 * p["validation"]["pass_rate"] for p in val]
            lo = [vy[i] - 100 * p["validation"]["pass_rate_ci95"][0] for i, p in enumerate(val)]
            hi = [100 * p["validation"]["pass_rate_ci95"][1] - vy[i] for i, p in enumerate(val)]
            draws |= {p["validation"]["draws_per_scenario"] for p in val}
            ax.errorbar(vx, vy, yerr=[lo, hi], fmt="o", color=color, capsize=3, zorder=3)
            ys += [v - d for v, d in zip(vy, lo)]
        for p in pts:
            if p["tuned"]:
                v = p["validation"]
                yt = 100 * (v["pass_rate"] if v is not None else p["train_pass_rate"])
                ax.plot([p["rms_e1"] * UM], [yt], marker="*", markersize=14, color=color, markeredgecolor="black",
                        zorder=4, linestyle="none")
    ref = RMS_REFERENCE * UM
    goal = 100 * GOAL_PASS_RATE
    y_lo = max(0.0, min([goal, Y_TOP_START, *ys]) - Y_MARGIN)
    ax.set_ylim(y_lo, 100.5)
    shown = [g for g in grey if g[1] >= y_lo]  # candidates below the fronts' range would only stretch the x axis
    if shown:
        handles.append(ax.scatter([g[0] for g in shown], [g[1] for g in shown], s=8, color="0.75", zorder=1,
                                  label=f"evaluated candidates (training; {len(shown)} of {len(grey)} shown)"))
        xs += [g[0] for g in shown]
    positive = [x for x in xs if x > 0]
    if positive and max(positive) / min(positive) > LOG_SPAN:
        ax.set_xscale("log")
    ax.axvline(ref, color="tab:green", linestyle="--", linewidth=1)
    ax.axhline(goal, color="tab:green", linestyle="--", linewidth=1)
    x_left = ax.get_xlim()[0]
    ax.fill_between([x_left, ref], goal, 100.5, color="tab:green", alpha=0.08, zorder=0)
    ax.set_xlim(left=x_left)
    # what the marker styles mean, once for every law
    handles += [
        Line2D([], [], marker="o", markerfacecolor="none", color="0.3", label="training front (staircase)"),
        Line2D([], [], marker="o", color="0.3", linestyle="none",
               label=f"validated on fresh draws ({'/'.join(map(str, sorted(draws))) or 'none'} per scenario), 95 % CI"),
        Line2D([], [], marker="*", markersize=12, color="0.6", markeredgecolor="black", linestyle="none",
               label="tuned (best objective)"),
        Patch(color="tab:green", alpha=0.2, label=f"goal: >= {goal:g} %, RMS <= {ref:g} µm (paper's SMC+FB)"),
    ]
    ax.set_xlabel("nominal RMS e1, mean over the tuning scenarios [µm]")
    ax.set_ylabel("keeps every claim [% of draws]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=7)
    return fig
