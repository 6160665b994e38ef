"""Fit-quality figures of ``ehservo identify``: measured vs simulated signals and residuals.

One figure per experiment (:func:`plot_fit`): the valve voltage on top, then for every
fitted signal a panel with the measured samples and the simulated signal at the estimate
(position in mm, pressures in bar) and, below it, the residual in units of the stated
sensor noise with the ±2σ band, so a misfit shows as structure outside the band and a
good fit as white noise inside it. Built without pyplot (see :mod:`ehservo.figures.common`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.figures.common import WIDE, figure_png, finish

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ehservo.analysis.identify import FitResult, Trace

__all__ = ["fit_figures", "fit_pngs", "plot_fit"]

#: display scale and unit per signal
DISPLAY = {"x": (1e3, "mm"), "p_A": (1e-5, "bar"), "p_B": (1e-5, "bar"), "p_L": (1e-5, "bar")}
MEASURED_STYLE: dict[str, Any] = {"linestyle": "none", "marker": ".", "markersize": 1.5, "color": "tab:gray",
                                  "label": "measured"}
SIMULATED_STYLE: dict[str, Any] = {"linestyle": "-", "linewidth": 1.0, "color": "tab:blue", "label": "simulated (fit)"}
RESIDUAL_STYLE: dict[str, Any] = {"linestyle": "-", "linewidth": 0.6, "color": "tab:red"}
BAND_SIGMA = 2.0  # the residual panels shade +-2 sigma of the stated noise
PANEL_HEIGHT = 1.5  # inches


def plot_fit(trace: Trace, *, title: str | None = None) -> Figure:
    """Measured vs simulated signals of one experiment and their residuals (r/σ)."""
    from matplotlib.figure import Figure

    signals = list(trace.measured)
    n_rows = 1 + 2 * len(signals)
    fig = Figure(figsize=(WIDE[0], 1.2 + PANEL_HEIGHT * n_rows), layout="constrained")
    ratios = [0.8] + [1.0, 0.7] * len(signals)
    axes = fig.subplots(n_rows, 1, sharex=True, squeeze=False, gridspec_kw={"height_ratios": ratios})[:, 0]
    axes[0].plot(trace.t, trace.u, color="black", linewidth=0.8, drawstyle="steps-post", label="valve voltage u")
    axes[0].set_ylabel("u [V]")
    for i, s in enumerate(signals):
        scale, unit = DISPLAY.get(s, (1.0, "-"))
        ax, axr = axes[1 + 2 * i], axes[2 + 2 * i]
        ax.plot(trace.t, trace.measured[s] * scale, **MEASURED_STYLE)
        ax.plot(trace.t, trace.simulated[s] * scale, **SIMULATED_STYLE)
        ax.set_ylabel(f"{s} [{unit}]")
        sigma = trace.noise[s]
        res = trace.residual(s) / sigma
        axr.axhspan(-BAND_SIGMA, BAND_SIGMA, color="tab:green", alpha=0.15, linewidth=0,
                    label=f"±{BAND_SIGMA:g}σ of the stated noise")
        axr.plot(trace.t, res, **RESIDUAL_STYLE, label="residual (sim − meas)/σ")
        rms = float(np.sqrt(np.mean(res**2))) if res.size else float("nan")
        axr.set_ylabel(f"{s} res. [σ]")
        axr.text(0.995, 0.95, f"RMS {rms:.3g}σ (σ = {sigma * scale:.3g} {unit})", transform=axr.transAxes,
                 ha="right", va="top", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time $t$ [s]")
    axes[-1].set_xlim(float(trace.t[0]), float(trace.t[-1]))
    finish(fig, axes[1] if len(axes) > 1 else axes[0], title or f"identification fit: {trace.name}")
    return fig


def fit_figures(result: FitResult) -> dict[str, Figure]:
    """One :func:`plot_fit` figure per experiment, by file name ``fit-<experiment>.png``."""
    return {f"fit-{t.name}.png": plot_fit(t) for t in result.traces}


def fit_pngs(result: FitResult) -> dict[str, bytes]:
    """The fit figures rendered to PNG bytes (for an atomic write)."""
    return {name: figure_png(fig) for name, fig in fit_figures(result).items()}
