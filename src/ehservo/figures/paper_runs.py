"""The paper's Figs. 6-12, drawn from the runs: tracking error, control signal, sliding surface, response.

Every function takes results and accepts ``labels=`` (one per result) so that runs of one
controller type can be told apart. Conventions: :mod:`ehservo.figures.common`; the index of
all figures: :mod:`ehservo.figures.paper`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.analysis.metrics import steady_state_errors
from ehservo.analysis.windows import SETTLE_FRACTION, disturbance_onset_index
from ehservo.errors import ConfigError
from ehservo.figures.common import (
    LAYER_COLOR,
    M_TO_MM,
    N_TO_KN,
    REFERENCE_STYLE,
    TALL,
    WIDE,
    WINDOW_COLOR,
    FloatArray,
    boundary_layer,
    check_results,
    draw_limits,
    e1,
    finish,
    mark_onset,
    mark_recovery,
    run_styles,
    time_axis,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ehservo.sim.result import Result

__all__ = ["plot_control", "plot_response", "plot_sliding_surface", "plot_tracking_error"]

#: 1e-10 m is two decades below the smallest steady-state error of the paper's runs.
LOG_ERROR_FLOOR = 1e-10

#: A sliding-surface axis turns symmetric-logarithmic (linear inside ±φ) when some
#: ``|S|`` exceeds this many φ: otherwise a disturbed SMC (``|S|`` in the hundreds) would squash
#: the boundary layer to a line.
SYMLOG_TRIGGER = 5.0

# -- Fig. 9: zoom inset ---------------------------------------------------------------
ZOOM_BEFORE, ZOOM_AFTER = 0.05, 0.30  # s around the disturbance onset
ZOOM_MARGIN = 1.3  # y half-range = this x the smallest peak |e1| of the runs in the window
#: Candidate places of the inset (axes fraction: x0, y0, width, height); the one covering
#: the fewest plotted points is used.
INSET_PLACES = (
    (0.06, 0.07, 0.36, 0.42),
    (0.58, 0.07, 0.36, 0.42),
    (0.06, 0.52, 0.36, 0.42),
    (0.58, 0.52, 0.36, 0.42),
)



# --------------------------------------------------------------------------------------
# Figs. 6, 10: tracking error
# --------------------------------------------------------------------------------------
def plot_tracking_error(
    results: Sequence[Result] | Result,
    labels: Sequence[str] | None = None,
    *,
    title: str = "Tracking error",
    log_panel: bool = True,
) -> Figure:
    """Tracking error e1 = x − x_d of each run [mm] (paper Figs. 6 and 10).

    The spans over which :func:`ehservo.analysis.metrics.steady_state_errors` averages
    (the last half of each rest window) are shaded; a disturbance recovery is marked.

    Parameters
    ----------
    results:
        The runs to compare (SMC dashed, SMC+FB solid).
    labels:
        One legend label per result (default: from the controller type).
    title:
        Figure title.
    log_panel:
        Add a second panel with ``|e1|`` [mm] on a logarithmic axis: the SMC+FB steady-state
        error is orders of magnitude below the SMC one and invisible on a linear axis.
    """
    from matplotlib.figure import Figure

    runs = check_results(results, ("x", "x_ref", "v_ref", "a_ref"))
    styles = run_styles(runs, labels)
    fig = Figure(figsize=WIDE, layout="constrained")
    axes = fig.subplots(2 if log_panel else 1, 1, sharex=True, squeeze=False)[:, 0]
    windows = steady_state_errors(runs[0])
    for k, ax in enumerate(axes):
        for n, w in enumerate(windows):
            t0 = w["t1"] - SETTLE_FRACTION * (w["t1"] - w["t0"])
            ax.axvspan(t0, w["t1"], color=WINDOW_COLOR, alpha=0.12,
                       label="steady-state window" if k == 0 and n == 0 else None)
    for r, style in zip(runs, styles):
        axes[0].plot(r.t, e1(r) * M_TO_MM, **style)
    axes[0].axhline(0.0, color="gray", linewidth=0.6)
    axes[0].set_ylabel("tracking error $e_1 = x - x_d$ [mm]")
    if log_panel:
        floor = LOG_ERROR_FLOOR * M_TO_MM
        for r, style in zip(runs, styles):
            axes[1].semilogy(r.t, np.maximum(np.abs(e1(r)) * M_TO_MM, floor), **(style | {"label": None}))
        axes[1].set_ylabel(f"$|e_1|$ [mm] (log, floor $10^{{{round(np.log10(floor))}}}$ mm)")
        axes[1].set_ylim(bottom=floor)
    for r, style in zip(runs, styles):
        mark_recovery(list(axes), r, style["label"], scale=M_TO_MM)
    for k, ax in enumerate(axes):
        mark_onset(ax, runs, label=k == 0)
        time_axis(ax, runs)
    axes[-1].set_xlabel("time $t$ [s]")
    finish(fig, axes[0], title)
    return fig


# --------------------------------------------------------------------------------------
# Figs. 7, 11: control signal
# --------------------------------------------------------------------------------------
#: Panel (a) of the control figures turns symmetric-logarithmic when max ``|u|`` < u_max / this.
LIMIT_SYMLOG_RATIO = 3.0
LIMIT_LINSCALE = 3.0  # its linear part is as tall as three decades of its logarithmic part
LIMIT_MARGIN = 1.15  # y range ±this·u_max: the limit lines inside the axes ...
LIMIT_MARGIN_LOG = 1.6  # ... and on the logarithmic part (0.2 decade)
NICE_MANTISSAS = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)  # of the linear range of panel (a)
#: The parts of the composite law drawn below u, one panel each: (signal, panel label).
CONTROL_PARTS = (
    ("u_eq", "(b) equivalent control $u_{eq}$ [V]"),
    ("u_sw", "(c) switching term $u_{sw}$ [V]"),
    ("u_fb", "(d) fuzzy PI $u_{fb}$ [V]"),
)


def _u_max(runs: Sequence[Result]) -> float | None:
    for r in runs:
        if r.scenario is not None:
            return float(r.scenario.context().limits.u_max)
    return None


def _nice_ceil(x: float) -> float:
    """The smallest of :data:`NICE_MANTISSAS` × 10^k that is >= x (x > 0)."""
    k = float(np.floor(np.log10(x)))
    return float(next(m * 10.0**k for m in NICE_MANTISSAS if m * 10.0**k >= x * (1.0 - 1e-12)))


def _limits_axis(ax: Axes, peak: float, limit: float, unit: str = "V") -> None:
    """y axis showing a signal of peak ``|value|`` ``peak`` and its limits ±``limit``.

    When the signal stays well inside its limits (peak < limit / ``LIMIT_SYMLOG_RATIO``)
    the axis is symmetric-logarithmic: linear around the signal, logarithmic out to the
    limits, so both the signal's shape and its headroom are visible.
    """
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    if peak > 0.0 and peak < limit / LIMIT_SYMLOG_RATIO:
        lin = _nice_ceil(1.1 * peak)
        ax.set_yscale("symlog", linthresh=lin, linscale=LIMIT_LINSCALE)
        pos = [float(v) for v in MaxNLocator(nbins=3, steps=[1, 2, 5, 10]).tick_values(0.0, lin) if 0 < v <= lin]
        ax.set_yticks(sorted({-limit, *(-v for v in pos), 0.0, *pos, limit}))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:g}"))
        ax.text(0.01, 0.97, f"linear inside ±{lin:g} {unit}, logarithmic beyond", transform=ax.transAxes,
                ha="left", va="top", fontsize=8, color="dimgray")
        ax.set_ylim(-LIMIT_MARGIN_LOG * limit, LIMIT_MARGIN_LOG * limit)
    else:
        ax.set_ylim(-LIMIT_MARGIN * limit, LIMIT_MARGIN * limit)


def plot_control(
    results: Sequence[Result] | Result,
    labels: Sequence[str] | None = None,
    *,
    title: str = "Control signal",
    u_max: float | None = None,
) -> Figure:
    """Valve voltage u of each run and the parts of the composite law (paper Figs. 7 and 11).

    (a) u [V] of every run against the saturation limits ±u_max (the axis linear around
    u and logarithmic out to the limits when u stays far inside them); (b) the equivalent
    control u_eq (eq. 12); (c) the switching term u_sw (eq. 20) and (d) the fuzzy PI
    output u_fb, on one common scale, so one sees the fuzzy PI taking over the work the
    switching term does in the SMC alone. u = u_eq + u_sw (+ u_fb) (eqs. 13, 21). Every
    panel draws each run in the same style (SMC dashed, SMC+FB solid), so the one legend
    holds for all of them. Panels of parts no run has are left out.

    Parameters
    ----------
    results:
        The runs (signal ``u``; ``u_eq``, ``u_sw``, ``u_fb`` where logged).
    labels:
        One legend label per result (default: from the controller type).
    title:
        Figure title.
    u_max:
        Saturation limit [V] (default: the first run's operating limit; none drawn if unknown).
    """
    from matplotlib.figure import Figure

    runs = check_results(results, ("u",))
    styles = run_styles(runs, labels)
    parts = [(name, label) for name, label in CONTROL_PARTS if any(name in r for r in runs)]
    u_max = _u_max(runs) if u_max is None else float(u_max)
    n_panels = 1 + len(parts)
    fig = Figure(figsize=(TALL[0], 1.6 + 2.0 * n_panels), layout="constrained")
    axes = list(fig.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0])
    ax_u = axes[0]
    for r, style in zip(runs, styles):
        ax_u.plot(r.t, r["u"], **style)
        for ax, (name, _) in zip(axes[1:], parts):
            if name in r:
                ax.plot(r.t, r[name], **(style | {"label": None}))
    ax_u.set_ylabel("(a) control $u$ [V]")
    if u_max is not None:
        draw_limits(ax_u, u_max, f"saturation $\\pm u_{{max}}$ = ±{u_max:g} V")
        _limits_axis(ax_u, max(float(np.max(np.abs(r["u"]))) for r in runs), u_max)
    for ax, (_, label) in zip(axes[1:], parts):
        ax.set_ylabel(label)
    small = [ax for ax, (name, _) in zip(axes[1:], parts) if name in ("u_sw", "u_fb")]
    if len(small) > 1:  # u_sw and u_fb on one scale: the fuzzy PI takes over the switching term's work
        lo = min(ax.get_ylim()[0] for ax in small)
        hi = max(ax.get_ylim()[1] for ax in small)
        for ax in small:
            ax.set_ylim(lo, hi)
    for ax in axes:
        ax.axhline(0.0, color="gray", linewidth=0.6)
        mark_onset(ax, runs, label=ax is ax_u)
        time_axis(ax, runs)
    axes[-1].set_xlabel("time $t$ [s]")
    finish(fig, ax_u, title)
    return fig


# --------------------------------------------------------------------------------------
# Figs. 8, 12: sliding surface
# --------------------------------------------------------------------------------------
def _symlog_ticks(phi: float, s_max: float) -> list[float]:
    """0, ±φ and the decades beyond φ up to s_max: readable ticks for a symlog axis."""
    decades = [10.0**k for k in range(int(np.floor(np.log10(phi))) + 1, int(np.ceil(np.log10(s_max))) + 1)]
    pos = [phi, *decades]
    return sorted([-v for v in pos] + [0.0] + pos)


def plot_sliding_surface(
    results: Sequence[Result] | Result,
    labels: Sequence[str] | None = None,
    *,
    title: str = "Sliding surface",
    phi: float | None = None,
) -> Figure:
    """Sliding function S = λ²e1 + 2λe2 + e3 of each run with the boundary layer ±φ (Figs. 8, 12).

    The layer is shaded. When some ``|S|`` exceeds ``SYMLOG_TRIGGER``·φ the axis is
    symmetric-logarithmic, linear inside ±φ, so the layer stays visible next to large
    excursions.

    Parameters
    ----------
    results:
        Runs with an SMC part (signal ``S`` [m/s²]).
    labels:
        One legend label per result (default: from the controller type).
    title:
        Figure title.
    phi:
        Boundary-layer thickness [m/s²] (default: the first result's controller's).
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    runs = check_results(results, ("S",))
    styles = run_styles(runs, labels)
    phi = boundary_layer(runs[0]) if phi is None else float(phi)
    if not phi > 0.0:
        raise ConfigError("phi", f"must be > 0 m/s², got {phi!r}")
    fig = Figure(figsize=(WIDE[0], WIDE[1] * 0.75), layout="constrained")
    ax = fig.subplots()
    ax.axhspan(-phi, phi, color=LAYER_COLOR, alpha=0.12, label=f"boundary layer $|S| \\leq \\varphi$ = {phi:g} m/s²")
    for sign in (-1.0, 1.0):
        ax.axhline(sign * phi, color=LAYER_COLOR, linewidth=1.0)
    for r, style in zip(runs, styles):
        ax.plot(r.t, r["S"], **style)
    s_max = max(float(np.max(np.abs(r["S"]))) for r in runs)
    if s_max > SYMLOG_TRIGGER * phi:
        ax.set_yscale("symlog", linthresh=phi, linscale=1.0)
        ax.set_yticks(_symlog_ticks(phi, s_max))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:g}"))
        ax.set_ylabel("sliding function $S$ [m/s²]\n(linear inside ±φ, logarithmic beyond)")
    else:
        ax.set_ylabel("sliding function $S$ [m/s²]")
        lim = max(s_max, phi) * 1.15  # the layer edges always in view, with a margin
        ax.set_ylim(-lim, lim)
    mark_onset(ax, runs)
    time_axis(ax, runs)
    ax.set_xlabel("time $t$ [s]")
    finish(fig, ax, title)
    return fig


# --------------------------------------------------------------------------------------
# Fig. 9: response under disturbance
# --------------------------------------------------------------------------------------
def _emptiest_place(ax: Axes, curves: Sequence[tuple[FloatArray, FloatArray]]) -> tuple[float, float, float, float]:
    """The place of :data:`INSET_PLACES` covering the fewest points of ``curves`` (data coordinates)."""
    pts = np.concatenate([np.column_stack((x, y)) for x, y in curves])
    frac = ax.transLimits.transform(pts)
    counts = [
        int(np.count_nonzero((frac[:, 0] >= x0) & (frac[:, 0] <= x0 + w) & (frac[:, 1] >= y0) & (frac[:, 1] <= y0 + h)))
        for x0, y0, w, h in INSET_PLACES
    ]
    return INSET_PLACES[int(np.argmin(counts))]


def _zoom_inset(ax: Axes, runs: Sequence[Result], styles: Sequence[dict[str, Any]]) -> None:
    """An inset around the disturbance onset, where x_d and the best-tracking run nearly coincide."""
    i_d = next((i for r in runs if (i := disturbance_onset_index(r)) is not None), None)
    if i_d is None:
        return
    t_d = float(runs[0].t[i_d])
    t0, t1 = max(t_d - ZOOM_BEFORE, 0.0), t_d + ZOOM_AFTER
    ref = runs[0]
    win = (ref.t >= t0) & (ref.t <= t1)
    peaks = [float(np.max(np.abs(e1(r)[(r.t >= t0) & (r.t <= t1)]), initial=0.0)) for r in runs]
    x_ref = ref["x_ref"][win] * M_TO_MM
    half = ZOOM_MARGIN * max(min(peaks) * M_TO_MM, 1e-6)
    y0, y1 = float(x_ref.min()) - half, float(x_ref.max()) + half
    curves = [(r.t, r["x"] * M_TO_MM) for r in runs] + [(ref.t, ref["x_ref"] * M_TO_MM)]
    inset = ax.inset_axes(_emptiest_place(ax, curves))
    for r, style in zip(runs, styles):
        inset.plot(r.t, r["x"] * M_TO_MM, **(style | {"label": None}))  # type: ignore[arg-type]
    inset.plot(ref.t, ref["x_ref"] * M_TO_MM,
               **(REFERENCE_STYLE | {"label": None, "zorder": 3}))  # type: ignore[arg-type]
    inset.axvline(t_d, color="tab:red", linestyle=":", linewidth=1.0)
    inset.set_xlim(t0, t1)
    inset.set_ylim(y0, y1)
    inset.tick_params(labelsize=7)
    inset.set_title("zoom around the onset: $x$ [mm]", fontsize=8, pad=2)
    inset.grid(True, alpha=0.3)
    ax.indicate_inset_zoom(inset, edgecolor="gray")


def plot_response(
    results: Sequence[Result] | Result,
    labels: Sequence[str] | None = None,
    *,
    title: str = "System response",
    zoom: bool = True,
) -> Figure:
    """Reference and piston position of each run, and the external force (paper Fig. 9).

    Top: x_d and x [mm] (SMC dashed, SMC+FB solid; x_d drawn on top); with ``zoom``, an
    inset around the disturbance onset shows x_d and the run that stays closest to it,
    which coincide at full scale. Bottom: F_ext [kN] of the first run.

    Parameters
    ----------
    results:
        The runs (signals ``x``, ``x_ref``, ``F_ext``).
    labels:
        One legend label per result (default: from the controller type).
    title:
        Figure title.
    zoom:
        Draw the inset (only when there is a disturbance onset).
    """
    from matplotlib.figure import Figure

    runs = check_results(results, ("x", "x_ref", "F_ext"))
    styles = run_styles(runs, labels)
    fig = Figure(figsize=(WIDE[0], WIDE[1] * 1.1), layout="constrained")
    ax_x, ax_f = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    for r, style in zip(runs, styles):
        ax_x.plot(r.t, r["x"] * M_TO_MM, **style)
    ax_x.plot(runs[0].t, runs[0]["x_ref"] * M_TO_MM, **(REFERENCE_STYLE | {"zorder": 3}))
    ax_x.set_ylabel("position $x$ [mm]")
    ax_f.plot(runs[0].t, runs[0]["F_ext"] * N_TO_KN, color="tab:red", linewidth=1.4)
    ax_f.set_ylabel("external force $F_{ext}$ [kN]")
    for ax in (ax_x, ax_f):
        mark_onset(ax, runs, label=ax is ax_x)
        time_axis(ax, runs)
    ax_f.set_xlabel("time $t$ [s]")
    if zoom:
        _zoom_inset(ax_x, runs, styles)
    finish(fig, ax_x, title)
    return fig

