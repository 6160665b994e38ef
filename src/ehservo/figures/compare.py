"""Figures of ``ehservo compare`` and ``ehservo tune``: overlaid responses, pass-rate bars, convergence.

matplotlib is imported inside the functions (as in the other figure modules).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.figures.common import (
    LEGEND_COLUMNS,
    RUN_COLORS,
    WIDE,
    check_results,
    finish,
    mark_onset,
    run_styles,
    time_axis,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ehservo.sim.result import Result
    from ehservo.study.table import BatchTable

__all__ = ["ERROR_FLOOR", "plot_convergence", "plot_pass_rates", "plot_responses"]

#: lower end of the logarithmic error axis [m]: below a nanometre an error is rounding, not tracking
ERROR_FLOOR = 1e-9
M_TO_UM = 1e6


def plot_responses(results: Sequence[Result], labels: Sequence[str], title: str) -> Figure:
    """The true tracking error ``|x − x_ref|`` [µm] of several laws on one scenario (log axis), and their u [V].

    Why not x over the reference: ten laws tracking a 50 mm move to within micrometres are
    one line on a millimetre axis. The error spans orders of magnitude between laws, so it is
    drawn on a logarithmic axis (floored at :data:`ERROR_FLOOR`); the legend sits below the
    panels (never over a curve). The error is the plant's true one (x − x_ref), not the
    ``e1`` a law logs from its measurements or estimates.
    """
    from matplotlib.figure import Figure

    runs = check_results(results, ("x", "x_ref", "u"))
    styles = run_styles(runs, labels)
    fig = Figure(figsize=(WIDE[0], WIDE[1] + 0.25 * (len(runs) // LEGEND_COLUMNS)), layout="constrained")
    ax_e, ax_u = fig.subplots(2, 1, sharex=True)
    for r, style in zip(runs, styles):
        err = np.abs(np.asarray(r["x"], float) - np.asarray(r["x_ref"], float))
        ax_e.semilogy(r.t, np.maximum(err, ERROR_FLOOR) * M_TO_UM, **style)
        ax_u.plot(r.t, np.asarray(r["u"], float), **(style | {"label": None}))
    ax_e.set_ylim(bottom=ERROR_FLOOR * M_TO_UM)
    ax_e.set_ylabel(f"$|x - x_d|$ [µm] (log, floor {ERROR_FLOOR * M_TO_UM:g} µm)")
    ax_u.set_ylabel("control $u$ [V]")
    ax_u.set_xlabel("time $t$ [s]")
    for k, ax in enumerate((ax_e, ax_u)):
        mark_onset(ax, runs, label=k == 0)
        time_axis(ax, runs)
    finish(fig, ax_e, title)
    return fig


def plot_pass_rates(table: BatchTable) -> Figure:
    """Monte Carlo pass rate per scenario (groups) and law (bars), with 95 % Wilson whiskers."""
    from matplotlib.figure import Figure

    # a bar per law, or per (law, sensing profile) when the table has several profiles
    profiles = table["sensing"].tolist() if "sensing" in table else [""] * len(table)
    several = len(set(profiles)) > 1
    keys = [f"{law} ({Path(p).stem})" if several else law for law, p in zip(table["law"].tolist(), profiles)]
    laws = list(dict.fromkeys(keys))
    scenarios = list(dict.fromkeys(table["scenario"].tolist()))
    key_col = np.asarray(keys)
    fig = Figure(figsize=(max(WIDE[0], 1.4 * len(scenarios) * max(1, len(laws)) / 3), 4.2), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / max(1, len(laws))
    x = np.arange(len(scenarios))
    for j, law in enumerate(laws):
        rate, lo, hi = [], [], []
        for s in scenarios:
            i = int(np.nonzero((key_col == law) & (table["scenario"] == s))[0][0])
            rate.append(100 * table["mc_pass_rate"][i])
            lo.append(100 * table["mc_pass_lo"][i])
            hi.append(100 * table["mc_pass_hi"][i])
        r = np.asarray(rate)
        err = np.vstack([r - np.asarray(lo), np.asarray(hi) - r])
        ax.bar(x + (j - (len(laws) - 1) / 2) * width, r, width, yerr=err, capsize=3, label=law,
               color=RUN_COLORS[j % len(RUN_COLORS)], alpha=0.85, ecolor="black")
    n = int(table["mc_n"][0]) if len(table) else 0
    ax.set_xticks(x, scenarios, rotation=15, ha="right")
    ax.set_ylim(0, 105)
    ax.set_ylabel("keeps every claim [% of draws]")
    ax.set_title(f"Monte Carlo pass rate under ±50 % coefficients ({n} draws; whiskers: 95 % Wilson interval)",
                 fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncols=min(4, len(laws)))
    return fig


def plot_convergence(history: Sequence[Mapping[str, Any]], title: str) -> Figure:
    """Best objective and mean over the trial candidates per generation; below: the best one's failure rate and RMS."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(WIDE[0], 5.2), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    gen = [h["generation"] for h in history]
    ax1.plot(gen, [h["best"] for h in history], "o-", label="best")
    ax1.plot(gen, [h["mean"] for h in history], "s--", alpha=0.7, label="mean of the generation's trial candidates")
    ax1.set_ylabel("objective [-]")
    ax1.set_yscale("log" if all(h["mean"] > 0 for h in history) else "linear")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax1.set_title(title, fontsize=10)
    ax2.plot(gen, [100 * h["failure_rate"] for h in history], "o-", color="tab:red", label="failure rate (training)")
    ax2.set_ylabel("failure rate [%]", color="tab:red")
    ax3 = ax2.twinx()
    ax3.plot(gen, [h["rms_e1"] * 1e6 for h in history], "s-", color="tab:green", label="nominal RMS e1")
    ax3.set_ylabel("nominal RMS e1 [µm]", color="tab:green")
    ax2.set_xlabel("generation")
    ax2.grid(alpha=0.3)
    return fig
