"""Figures of results: the paper's Figs. 2-12 and a scope for any signals.

:mod:`ehservo.figures.common` holds what every figure shares (styles by controller
type, explicit ``labels=``, markers, the legend below the panels, :func:`figure_png`)
and :func:`plot_signals`; :mod:`ehservo.figures.paper` the paper's figures. matplotlib
is imported only when a figure is drawn; the simulation code never imports this package.
"""

from __future__ import annotations

from ehservo.figures.common import STYLES, figure_png, plot_signals, run_label, run_styles
from ehservo.figures.paper import (
    FIGURES,
    lugre_sine_response,
    paper_figures,
    plot_control,
    plot_friction,
    plot_fuzzy_map,
    plot_fuzzy_sets,
    plot_reference,
    plot_response,
    plot_sliding_surface,
    plot_tracking_error,
)

__all__ = [
    "FIGURES",
    "STYLES",
    "figure_png",
    "lugre_sine_response",
    "paper_figures",
    "plot_control",
    "plot_friction",
    "plot_fuzzy_map",
    "plot_fuzzy_sets",
    "plot_reference",
    "plot_response",
    "plot_signals",
    "plot_sliding_surface",
    "plot_tracking_error",
    "run_label",
    "run_styles",
]
