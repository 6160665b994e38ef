"""What every ehservo figure shares: styles, labels, markers, the legend, PNG output, a scope.

Every function builds a :class:`matplotlib.figure.Figure` without pyplot (no global
state, no display backend needed) and never calls ``show()``; save it with
``fig.savefig`` or :func:`figure_png`. matplotlib is imported inside the functions, so
importing :mod:`ehservo.figures` costs nothing until a figure is drawn, and the
simulation code never imports this package.

Conventions (paper §6):

- a run's style and label come from its controller type
  (``r.scenario.controller.type``): SMC dashed, SMC+FB solid (the paper's Fig. 6
  convention); ``labels=`` names the runs explicitly, and runs that would look alike (same
  type) get distinct colours, so ``plot_tracking_error([r1, r2], labels=["m=24", "m=48"])``
  tells them apart;
- lengths in mm in every panel of a figure (the paper's moves are 50 mm, its errors
  fractions of a mm); the axis label says so;
- the onset of an external disturbance (first change of ``F_ext``) is a vertical dotted
  line;
- one legend below the panels (outside them, so it never hides a curve), valid for every
  panel: a colour means the same run everywhere.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ehservo.analysis import windows
from ehservo.analysis.metrics import recovery_time
from ehservo.analysis.windows import disturbance_onset
from ehservo.errors import ConfigError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ehservo.sim.result import Result

__all__ = [
    "DPI",
    "M_TO_MM",
    "STYLES",
    "boundary_layer",
    "check_results",
    "controller_type",
    "figure_png",
    "finish",
    "mark_onset",
    "mark_recovery",
    "plot_result",
    "plot_signals",
    "run_label",
    "run_styles",
    "time_axis",
]

FloatArray = npt.NDArray[np.float64]

M_TO_MM = 1e3  # lengths are plotted in mm: the paper's moves are 50 mm, its errors fractions of a mm
N_TO_KN = 1e-3  # the paper's disturbance is "1 kN"
DPI = 150  # PNG resolution: readable labels at the figure sizes below without multi-MB files
WIDE = (8.0, 5.6)  # inches: two stacked time-series panels
TALL = (8.0, 7.6)  # inches: three or four stacked panels
PANEL_HEIGHT = 1.9  # inches per panel of plot_signals
LEGEND_COLUMNS = 3  # entries per row of the legend below the panels

#: Line style per controller type: SMC dashed, SMC+FB solid (paper §6, Fig. 6).
STYLES: dict[str, dict[str, Any]] = {
    "smc": {"label": "SMC", "linestyle": "--", "color": "tab:orange", "linewidth": 1.6},
    "smc+fuzzy": {"label": "SMC+FB", "linestyle": "-", "color": "tab:blue", "linewidth": 1.4},
}
#: Style of a run whose controller type has no entry in :data:`STYLES`.
OTHER_STYLE: dict[str, Any] = {"linestyle": "-.", "linewidth": 1.4}
#: Colours given, in order, to runs that would otherwise look alike (same type, or no
#: style of their own); none of them is a marker colour below.
RUN_COLORS = ("tab:blue", "tab:orange", "tab:brown", "black", "tab:pink", "tab:olive", "tab:cyan", "tab:gray",
              "navy", "darkgoldenrod")
REFERENCE_STYLE: dict[str, Any] = {"label": "reference $x_d$", "linestyle": ":", "color": "black", "linewidth": 1.4}
ONSET_STYLE: dict[str, Any] = {"linestyle": ":", "color": "tab:red", "linewidth": 1.2}
LIMIT_STYLE: dict[str, Any] = {"linestyle": "-.", "color": "tab:red", "linewidth": 1.0}
LAYER_COLOR = "tab:green"
RECOVERY_COLOR = "tab:purple"  # recovery instant and the pre-step error level it is judged against
WINDOW_COLOR = "tab:gray"  # shading of the steady-state averaging windows


def figure_png(fig: Figure, dpi: int = DPI) -> bytes:
    """Render a figure to PNG bytes (for an atomic write)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


# --------------------------------------------------------------------------------------
# runs: identity, labels, styles
# --------------------------------------------------------------------------------------
def controller_type(r: Result) -> str:
    """The controller type of a result's scenario (``"smc"``, ``"smc+fuzzy"``, ...), or ``""`` without one."""
    sc = r.scenario
    return str(sc.controller.type) if sc is not None else ""


def run_label(r: Result) -> str:
    """Legend label of a run from its controller type: ``"SMC"``, ``"SMC+FB"``, the type itself, or ``"run"``."""
    ctype = controller_type(r)
    return str(STYLES.get(ctype, {}).get("label", ctype or "run"))


def _labels(results: Sequence[Result], labels: Sequence[str] | None) -> list[str]:
    if labels is None:
        return [run_label(r) for r in results]
    out = [str(lab) for lab in labels]
    if len(out) != len(results):
        raise ConfigError("labels", f"got {len(out)} label(s) for {len(results)} result(s); give one per result")
    return out


def run_styles(results: Sequence[Result], labels: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """matplotlib line keywords (label, linestyle, colour, width) of each run.

    The style follows the controller type (:data:`STYLES`); ``labels`` replaces the
    labels (one per result). Runs that would be drawn alike (same colour and line style)
    get the next colour of :data:`RUN_COLORS` not used by another run, so that every run
    in a figure can be told apart.
    """
    names = _labels(results, labels)
    styles = []
    for r, name in zip(results, names):
        style = dict(STYLES.get(controller_type(r), OTHER_STYLE))
        style["label"] = name
        styles.append(style)
    used = {s.get("color") for s in styles}
    seen: set[tuple[Any, Any]] = set()
    spare = (c for c in RUN_COLORS if c not in used)
    for style in styles:
        look = (style.get("color"), style.get("linestyle"))
        if look in seen or style.get("color") is None:
            style["color"] = next(spare, None)
            look = (style["color"], style.get("linestyle"))
        seen.add(look)
    return styles


def boundary_layer(r: Result) -> float:
    """φ [m/s²] of a result's controller (``r.scenario.controller.boundary_layer()``), or :class:`ConfigError`."""
    phi = r.scenario.controller.boundary_layer() if r.scenario is not None else None
    if phi is None:
        raise ConfigError(
            "phi", "the result has no boundary layer φ (no scenario, or no SMC law); pass phi= explicitly"
        )
    return float(phi)


def _is_result(obj: Any) -> bool:
    return hasattr(obj, "signals") and hasattr(obj, "units")


def check_results(results: Sequence[Result] | Result, needs: Sequence[str] = ()) -> list[Result]:
    """The results as a list, or :class:`ConfigError` if there are none or one lacks a needed signal."""
    out: list[Result] = [results] if _is_result(results) else list(results)  # type: ignore[list-item, arg-type]
    if not out:
        raise ConfigError("results", "need at least one result to plot")
    for r in out:
        missing = [n for n in needs if n not in r]
        if missing:
            raise ConfigError(
                "results", f"a {run_label(r)} result has no signal(s) {', '.join(missing)}; "
                f"available: {', '.join(r.names)}"
            )
    return out


def e1(r: Result) -> FloatArray:
    """Tracking error e1 = x − x_ref [m] (the metrics' own, :func:`ehservo.analysis.windows.e1`)."""
    return windows.e1(r)


# --------------------------------------------------------------------------------------
# markers, axes, legend
# --------------------------------------------------------------------------------------
def mark_onset(ax: Axes, results: Sequence[Result], *, label: bool = True) -> float | None:
    """Vertical line at the first disturbance onset among the results (none if no disturbance); returns it."""
    onsets = [t for r in results if (t := disturbance_onset(r)) is not None]
    if not onsets:
        return None
    ax.axvline(min(onsets), **ONSET_STYLE, label="disturbance onset" if label else None)
    return min(onsets)


def mark_recovery(axes: Sequence[Axes], r: Result, label: str, *, scale: float = 1.0) -> None:
    """Recovery from a disturbance (:func:`ehservo.analysis.metrics.recovery_time`).

    A vertical line at the instant ``|e1|`` is back below its pre-step level for good, and
    that level (times ``scale``, e.g. :data:`M_TO_MM`) on the last panel when there are
    several (the logarithmic one). Nothing if the run has no onset or did not recover.
    """
    rec = recovery_time(r)
    if rec is None or not np.isfinite(rec["recovery_time"]):
        return
    t_rec = rec["onset"] + rec["recovery_time"]
    text = f"{label} recovered after {rec['recovery_time']:.3g} s"
    for k, ax in enumerate(axes):
        ax.axvline(t_rec, color=RECOVERY_COLOR, linestyle="--", linewidth=1.0, label=text if k == 0 else None)
    if len(axes) > 1:
        axes[-1].hlines(rec["pre_step_level"] * scale, rec["onset"], t_rec, color=RECOVERY_COLOR, linestyle=":",
                        linewidth=1.4, label="pre-step level of $|e_1|$")


def draw_limits(ax: Axes, value: float, label: str | None) -> None:
    """Horizontal lines at ±value (e.g. ±u_max), one legend entry."""
    for sign in (1.0, -1.0):
        ax.axhline(sign * value, **LIMIT_STYLE, label=label if sign > 0 else None)


def time_axis(ax: Axes, results: Sequence[Result]) -> None:
    """x range [0, longest run], light grid."""
    t_end = max(float(r.t[-1]) for r in results if r.t.size)
    ax.set_xlim(0.0, t_end)
    ax.grid(True, alpha=0.3)


def finish(fig: Figure, ax: Axes, title: str | None) -> None:
    """Title, and one legend below the panels (outside them, so it never hides a curve).

    Entries of ``ax`` come first, then those only other panels have (by label); panels
    with their own legend, and inset axes, are skipped.
    """
    if title:
        fig.suptitle(title)
    handles, labels = ax.get_legend_handles_labels()
    for other in fig.axes:
        if other is ax or other.get_legend() is not None or getattr(other, "_ehservo_inset", False):
            continue
        for h, lab in zip(*other.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(handles), LEGEND_COLUMNS),
                   fontsize=9, frameon=False)


# --------------------------------------------------------------------------------------
# a scope: any signals of any runs
# --------------------------------------------------------------------------------------
#: Signals whose unit is a length (or a length over time) are shown in mm, like the paper figures.
_MM_UNITS = {"m": "mm", "m/s": "mm/s", "m/s^2": "mm/s²", "m/s^3": "mm/s³"}
#: Signals shown in mm: positions and their errors (not S, whose unit m/s² is the paper's for φ).
_MM_SIGNALS = {"x", "x_ref", "x_meas", "e1", "x_v", "z", "v", "v_ref", "e2", "a", "a_ref", "e3", "v_v"}


def _signal_scale(name: str, unit: str) -> tuple[float, str]:
    if name in _MM_SIGNALS and unit in _MM_UNITS:
        return M_TO_MM, _MM_UNITS[unit]
    return 1.0, unit.replace("^2", "²").replace("^3", "³")


def plot_signals(
    results: Sequence[Result] | Result,
    signals: Sequence[str | Sequence[str]] | str,
    labels: Sequence[str] | None = None,
    *,
    title: str | None = None,
) -> Figure:
    """A scope: one panel per signal, the runs overlaid, sharing the time axis.

    Parameters
    ----------
    results:
        One result or several (each in its own style, see :func:`run_styles`).
    signals:
        Signal names, one panel each (``["x", "e1", "u"]``); an entry that is a tuple
        or list of names draws them in one panel (``["x", ("u_sw", "u_fb")]``), told apart
        by line width and a label suffix. Lengths are shown in mm. A run without a
        signal has no line in its panel; a signal no run has is an error.
    labels:
        One legend label per result (default: from the controller type).
    title:
        Figure title (default: none).

    Returns
    -------
    Figure
    """
    from matplotlib.figure import Figure

    panels: list[tuple[str, ...]] = [
        (s,) if isinstance(s, str) else tuple(s) for s in ([signals] if isinstance(signals, str) else signals)
    ]
    if not panels or any(not p for p in panels):
        raise ConfigError("signals", "name at least one signal per panel, e.g. ['x', 'u']")
    runs = check_results(results)
    for name in (n for p in panels for n in p):
        if not any(name in r for r in runs):
            raise ConfigError(
                "signals", f"no result has a signal {name!r}; available: {', '.join(dict.fromkeys(runs[0].names))}"
            )
    styles = run_styles(runs, labels)
    fig = Figure(figsize=(WIDE[0], 1.2 + PANEL_HEIGHT * len(panels)), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, names in zip(axes, panels):
        units = []
        for j, name in enumerate(names):
            owner = next(r for r in runs if name in r)
            scale, unit = _signal_scale(name, owner.units.get(name, "-"))
            units.append(unit)
            for r, style in zip(runs, styles):
                if name not in r:  # e.g. u_fb of an SMC run: that run has no line in this panel
                    continue
                label = style["label"] if len(names) == 1 else f"{name} ({style['label']})"
                width = style.get("linewidth", 1.4) * (1.0 + 0.6 * j)  # grouped signals: wider, lighter
                ax.plot(r.t, np.asarray(r[name], float) * scale,
                        **(style | {"label": label, "linewidth": width, "alpha": 1.0 if j == 0 else 0.6}))
        shown = sorted(set(units), key=units.index)
        ax.set_ylabel(f"{', '.join(names)} [{', '.join(shown)}]")
        if len(names) > 1:
            ax.legend(loc="best", fontsize=8)
        time_axis(ax, runs)
        mark_onset(ax, runs, label=ax is axes[0])
    axes[-1].set_xlabel("time $t$ [s]")
    finish(fig, axes[0], title)
    return fig


def plot_result(r: Result, *signals: str | Sequence[str], **kwargs: Any) -> Figure:
    """A scope-like figure of one run (``ehservo.plot``): the named signals over time, one panel each.

    If none are named: x_ref and x in one panel (mm), and u [V] below. Name the panels to
    draw others, e.g. ``ehservo.plot(r, "x", ("u_sw", "u_fb"))``; a law's logged ``e1`` is
    the error the controller saw (from its measurements), the metrics' e1 = x − x_ref the
    true one. ``kwargs`` go to :func:`plot_signals`.
    """
    default: list[str | Sequence[str]] = [("x_ref", "x") if "x_ref" in r else "x", "u"]
    return plot_signals([r], list(signals) or default, **kwargs)

