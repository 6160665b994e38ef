"""The paper's figures 2-12, from results (and the models behind them).

============================  =====================================  ==========
function                      paper figure                           input
============================  =====================================  ==========
:func:`plot_friction`         Fig. 2 (friction–velocity)             parameters
:func:`plot_fuzzy_sets`       Fig. 3 (fuzzy sets, with scalings)     fuzzy PI config
:func:`plot_fuzzy_map`        Fig. 4 (fuzzy input-output map)        fuzzy PI config
:func:`plot_reference`        Fig. 5 (reference trajectory)          reference
:func:`plot_tracking_error`   Figs. 6, 10 (tracking error)           results
:func:`plot_control`          Figs. 7, 11 (control signal)           results
:func:`plot_sliding_surface`  Figs. 8, 12 (sliding surface)          results
:func:`plot_response`         Fig. 9 (response under disturbance)    results
============================  =====================================  ==========

:data:`FIGURES` lists the files ``ehservo paper`` writes and :func:`paper_figures` makes
them from the four runs of the reproduction. Figs. 2-5 are drawn by
:mod:`ehservo.figures.paper_models` (from the models), Figs. 6-12 by
:mod:`ehservo.figures.paper_runs` (from the runs). Conventions: :mod:`ehservo.figures.common`.
Every function taking results accepts ``labels=`` (one per result) so that runs of one
controller type can be told apart.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from ehservo.analysis.claims import CONTROLLERS, DISTURBANCE, NOMINAL, SMC_FB, run_key
from ehservo.errors import ConfigError
from ehservo.figures.paper_models import (
    lugre_sine_response,
    plot_friction,
    plot_fuzzy_map,
    plot_fuzzy_sets,
    plot_reference,
)
from ehservo.figures.paper_runs import plot_control, plot_response, plot_sliding_surface, plot_tracking_error

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ehservo.sim.result import Result

__all__ = [
    "FIGURES",
    "PAPER_FIGURES",
    "lugre_sine_response",
    "paper_figures",
    "plot_control",
    "plot_friction",
    "plot_fuzzy_map",
    "plot_fuzzy_sets",
    "plot_reference",
    "plot_response",
    "plot_sliding_surface",
    "plot_tracking_error",
]

#: (file name, what it shows) of every figure of ``ehservo paper``, in the order they are drawn.
FIGURES = (
    ("fig02_friction.png", "Fig. 2 friction-velocity description"),
    ("fig03_membership.png", "Fig. 3 fuzzy sets"),
    ("fig04_fuzzy_surface.png", "Fig. 4 fuzzy input-output map"),
    ("fig05_reference.png", "Fig. 5 reference trajectory"),
    ("fig06_tracking_error.png", "Fig. 6 tracking error, nominal"),
    ("fig07_control.png", "Fig. 7 control signal, nominal"),
    ("fig08_sliding_surface.png", "Fig. 8 sliding surface, nominal"),
    ("fig09_response_disturbance.png", "Fig. 9 response under disturbance"),
    ("fig10_error_disturbance.png", "Fig. 10 tracking error under disturbance"),
    ("fig11_control_disturbance.png", "Fig. 11 control signal under disturbance"),
    ("fig12_sliding_disturbance.png", "Fig. 12 sliding surface under disturbance"),
)

#: Floor of |e1| on logarithmic axes [m]: e1 is exactly 0 at t = 0 and crosses zero;

# --------------------------------------------------------------------------------------
# the reproduction's figures
# --------------------------------------------------------------------------------------
def paper_figures(results: Mapping[str, Result]) -> dict[str, Callable[[], Figure]]:
    """A maker (no arguments, returns the Figure) for every file of :data:`FIGURES`.

    Parameters
    ----------
    results:
        The four runs of the reproduction keyed by :func:`ehservo.analysis.claims.run_key`
        (:func:`ehservo.analysis.paper.run_paper`). Figs. 2-5 are drawn from the nominal
        SMC+FB run's scenario (its plant, fuzzy scalings and reference).
    """
    key = run_key(NOMINAL, SMC_FB)
    if key not in results or results[key].scenario is None:
        raise ConfigError("results", f"the paper figures need the run {key} with its scenario")
    nominal = [results[run_key(NOMINAL, c)] for c in CONTROLLERS]
    disturbed = [results[run_key(DISTURBANCE, c)] for c in CONTROLLERS]
    fb_d = results[run_key(DISTURBANCE, SMC_FB)]
    sc = results[key].scenario
    nom = "nominal parameters, without additional disturbance"
    dis = "+1 kN step load force from t = 0.7 s"
    makers: dict[str, Callable[[], Figure]] = {
        "fig02_friction.png": lambda: plot_friction(sc.plant),
        "fig03_membership.png": lambda: plot_fuzzy_sets(sc.controller.law("fuzzy-pi")),
        "fig04_fuzzy_surface.png": lambda: plot_fuzzy_map(sc.controller.law("fuzzy-pi")),
        "fig05_reference.png": lambda: plot_reference(sc.reference, sc.sim.t_end),
        "fig06_tracking_error.png": lambda: plot_tracking_error(nominal, title=f"Fig. 6  Tracking error ({nom})"),
        "fig07_control.png": lambda: plot_control(nominal, title=f"Fig. 7  Control signal ({nom})"),
        "fig08_sliding_surface.png": lambda: plot_sliding_surface(nominal, title=f"Fig. 8  Sliding surface ({nom})"),
        "fig09_response_disturbance.png": lambda: plot_response(disturbed, title=f"Fig. 9  System response ({dis})"),
        "fig10_error_disturbance.png": lambda: plot_tracking_error(
            [fb_d], title=f"Fig. 10  Tracking error of SMC+FB ({dis})"),
        "fig11_control_disturbance.png": lambda: plot_control(disturbed, title=f"Fig. 11  Control signal ({dis})"),
        "fig12_sliding_disturbance.png": lambda: plot_sliding_surface(
            disturbed, title=f"Fig. 12  Sliding surface ({dis})"),
    }
    assert list(makers) == [name for name, _ in FIGURES]
    return makers


class _PaperFigures:
    """The paper's Figs. 2-12 for :func:`ehservo.analysis.paper.reproduce` (its ``figures=``)."""

    names = FIGURES

    def png(self, results: Mapping[str, Result], name: str) -> bytes:
        from ehservo.figures.common import figure_png

        return figure_png(paper_figures(dict(results))[name]())


#: what ``ehservo paper`` draws: ``reproduce(out, figures=PAPER_FIGURES)``
PAPER_FIGURES = _PaperFigures()

