"""Figures: results (and the models behind them) → :class:`matplotlib.figure.Figure`.

Every function builds a Figure without pyplot (no global state, no display backend
needed) and never calls ``show()``; save it with ``fig.savefig`` or
:func:`figure_png`. matplotlib is imported inside the functions, so importing
:mod:`ehservo.plots` does not import matplotlib until a figure is drawn.

Conventions shared by the paper figures (paper §6):

- SMC dashed, SMC+FB solid (the paper's Fig. 6 convention); the run's controller type is
  read from ``result.meta["config"]["controller"]["type"]``;
- positions and position errors in mm where that reads better (the axis label says so);
- the boundary layer ±φ is drawn on every sliding-surface plot;
- the onset of an external disturbance (first change of ``F_ext``) is marked with a
  vertical dotted line.

============================  =====================================  ==========
function                      paper figure                           input
============================  =====================================  ==========
:func:`plot_friction`         Fig. 2 (friction–velocity)             parameters
:func:`plot_reference`        Fig. 5 (reference trajectory)          reference
:func:`plot_tracking_error`   Figs. 6, 10 (tracking error)           results
:func:`plot_control`          Figs. 7, 11 (control signal)           results
:func:`plot_sliding_surface`  Figs. 8, 12 (sliding surface)          results
:func:`plot_response`         Fig. 9 (response under disturbance)    results
============================  =====================================  ==========

Figs. 3 and 4 (fuzzy sets and map) are :func:`ehservo.fuzzy.plot_membership` and
:func:`ehservo.fuzzy.plot_surface`.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ehservo.errors import ConfigError
from ehservo.metrics import SETTLE_FRACTION, disturbance_onset, recovery_time, steady_state_errors
from ehservo.params import PlantParams
from ehservo.plant.friction import lugre_dz, lugre_force, steady_state_friction
from ehservo.result import Result

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = npt.NDArray[np.float64]

M_TO_MM = 1e3  # positions are plotted in mm: the paper's moves are 50 mm, its errors fractions of a mm
N_TO_KN = 1e-3  # the paper's disturbance is "1 kN"
DPI = 150  # PNG resolution: readable labels at the figure sizes below without multi-MB files
WIDE = (8.0, 5.6)  # inches: two stacked time-series panels
TALL = (8.0, 7.6)  # inches: four stacked panels (reference)

#: Line style per controller type: SMC dashed, SMC+FB solid (paper §6, Fig. 6).
STYLES: dict[str, dict[str, Any]] = {
    "smc": {"label": "SMC", "linestyle": "--", "color": "tab:orange", "linewidth": 1.6},
    "smc+fuzzy": {"label": "SMC+FB", "linestyle": "-", "color": "tab:blue", "linewidth": 1.4},
}
REFERENCE_STYLE: dict[str, Any] = {"label": "reference $x_d$", "linestyle": ":", "color": "black", "linewidth": 1.4}
ONSET_STYLE: dict[str, Any] = {"linestyle": ":", "color": "tab:red", "linewidth": 1.2}
LAYER_COLOR = "tab:green"
RECOVERY_COLOR = "tab:purple"  # recovery instant and the pre-step error level it is judged against
WINDOW_COLOR = "tab:gray"  # shading of the steady-state averaging windows
LEGEND_COLUMNS = 3  # entries per row of the legend below the panels

#: Floor of |e1| on logarithmic axes [m]: e1 is exactly 0 at t = 0 and crosses zero;
#: 1e-10 m is two decades below the smallest steady-state error of the paper's runs.
LOG_ERROR_FLOOR = 1e-10

#: A sliding-surface axis turns symmetric-logarithmic (linear inside ±φ) when some
#: |S| exceeds this many φ: otherwise a disturbed SMC (|S| in the hundreds) would squash
#: the boundary layer to a line.
SYMLOG_TRIGGER = 5.0

# -- Fig. 2: friction -----------------------------------------------------------------
V_RANGE = 0.5  # m/s: ±5 Stribeck velocities, where the Stribeck dip has flattened out
N_CURVE = 2001  # samples of the steady-state curve
#: Velocity reversal v = A·sin(2πft): amplitude [m/s] (3 v_s) and frequencies [Hz], slow
#: against the bristle dynamics (σ0·|v|/g ≈ 10³ 1/s) so the loop is the model's lag only.
REVERSAL_AMPLITUDE = 0.3
REVERSAL_FREQUENCIES = (0.5, 5.0)
#: Friction lag in sliding (Canudas de Wit et al. 1995, Fig. 4): v = v_m + A·sin(2πft)
#: around the Stribeck velocity, never reversing; the loop widens with frequency.
LAG_MEAN, LAG_AMPLITUDE = 0.1, 0.05  # m/s
LAG_FREQUENCIES = (1.0, 10.0, 25.0)  # Hz
LUGRE_PERIODS = 2  # simulate two periods and plot the second, after the start-up transient
LUGRE_POINTS = 1201  # output samples of the plotted period
LUGRE_RTOL, LUGRE_ATOL = 1e-8, 1e-13  # z is ~1e-4 m; atol 1e-13 m resolves it to 1e-9 relative
LUGRE_STEPS_PER_PERIOD = 400  # max solver step = period/400: the sine is resolved whatever LSODA guesses
ARROW_SPAN = 0.02  # fraction of a period spanned by the direction arrows drawn on each loop


def figure_png(fig: Figure, dpi: int = DPI) -> bytes:
    """Render a figure to PNG bytes (for an atomic write)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def controller_type(r: Result) -> str:
    """The controller type a result was run with (``"smc"``, ``"smc+fuzzy"``, ...), or ``""``."""
    config = r.meta.get("config", {}) or {}
    return str((config.get("controller", {}) or {}).get("type", ""))


def run_style(r: Result) -> dict[str, Any]:
    """matplotlib line keywords of a result (label, linestyle, colour) from its controller type."""
    ctype = controller_type(r)
    return dict(STYLES.get(ctype, {"label": ctype or "run", "linestyle": "-.", "linewidth": 1.4}))


def boundary_layer(r: Result) -> float:
    """φ [m/s²] recorded in a result's configuration, or :class:`ConfigError`."""
    config = r.meta.get("config", {}) or {}
    phi = (config.get("controller", {}) or {}).get("phi")
    if phi is None:
        raise ConfigError("controller.phi", "the result records no boundary layer φ; pass phi= explicitly")
    return float(phi)


def _check_results(results: Sequence[Result], needs: Sequence[str] = ()) -> list[Result]:
    out = list(results)
    if not out:
        raise ConfigError("results", "need at least one result to plot")
    for r in out:
        missing = [n for n in needs if n not in r]
        if missing:
            raise ConfigError(
                "results", f"a {run_style(r)['label']} result has no signal(s) {', '.join(missing)}; "
                f"available: {', '.join(r.names)}"
            )
    return out


def _mark_onset(ax: Axes, results: Sequence[Result], *, label: bool = True) -> None:
    """Vertical line at the first disturbance onset among the results (none if no disturbance)."""
    onsets = [t for r in results if "F_ext" in r and (t := disturbance_onset(r)) is not None]
    if onsets:
        ax.axvline(min(onsets), **ONSET_STYLE, label="disturbance onset" if label else None)


def _mark_recovery(axes: Sequence[Axes], r: Result) -> None:
    """Recovery from a disturbance (:func:`ehservo.metrics.recovery_time`): a vertical line at
    the instant |e1| is back below its pre-step level for good, and that level on a log panel."""
    rec = recovery_time(r) if "F_ext" in r else None
    if rec is None or not np.isfinite(rec["recovery_time"]):
        return
    t_rec = rec["onset"] + rec["recovery_time"]
    label = f"{run_style(r)['label']} recovered after {rec['recovery_time']:.3g} s"
    for k, ax in enumerate(axes):
        ax.axvline(t_rec, color=RECOVERY_COLOR, linestyle="--", linewidth=1.0, label=label if k == 0 else None)
    if len(axes) > 1:
        axes[-1].hlines(rec["pre_step_level"], rec["onset"], t_rec, color=RECOVERY_COLOR, linestyle=":",
                        linewidth=1.4, label="pre-step level of $|e_1|$")


def _time_axis(ax: Axes, results: Sequence[Result]) -> None:
    t_end = max(float(r.t[-1]) for r in results)
    ax.set_xlim(0.0, t_end)
    ax.grid(True, alpha=0.3)


def _e1(r: Result) -> FloatArray:
    return np.asarray(r["x"] - r["x_ref"], dtype=float)


# --------------------------------------------------------------------------------------
# Fig. 2: friction
# --------------------------------------------------------------------------------------
def lugre_sine_response(
    params: PlantParams, v_mean: float, v_amp: float, freq: float
) -> tuple[FloatArray, FloatArray]:
    """LuGre friction under a prescribed velocity v(t) = v_mean + v_amp·sin(2π·freq·t).

    Integrates the bristle state z of eq. (7) from z = 0 with scipy's LSODA (z is
    stiff at speed: its rate is σ0·|v|/g(v) ≈ 10³ 1/s) over ``LUGRE_PERIODS`` periods
    and returns the last period, after the start-up transient.

    Parameters
    ----------
    params:
        Plant parameters (only the friction ones are used).
    v_mean, v_amp:
        Mean and amplitude of the velocity [m/s].
    freq:
        Frequency [Hz].

    Returns
    -------
    v, F:
        Velocity [m/s] and friction force F_f [N] of eq. (6) over one period.
    """
    from scipy.integrate import solve_ivp

    if not freq > 0.0:
        raise ConfigError("freq", f"must be > 0 Hz, got {freq!r}")
    p = params.vector()
    omega = 2.0 * np.pi * freq
    period = 1.0 / freq

    def velocity(t: float) -> float:
        return v_mean + v_amp * float(np.sin(omega * t))

    def dz(t: float, z: FloatArray) -> list[float]:
        return [float(lugre_dz(velocity(t), float(z[0]), p))]

    sol = solve_ivp(
        dz, (0.0, LUGRE_PERIODS * period), [0.0], method="LSODA", rtol=LUGRE_RTOL, atol=LUGRE_ATOL,
        dense_output=True, max_step=period / LUGRE_STEPS_PER_PERIOD,
    )
    t = np.linspace((LUGRE_PERIODS - 1) * period, LUGRE_PERIODS * period, LUGRE_POINTS)
    z = sol.sol(t)[0]
    v = v_mean + v_amp * np.sin(omega * t)
    F = np.array([lugre_force(vi, zi, lugre_dz(vi, zi, p), p) for vi, zi in zip(v, z)])
    return v, F


def _loop(ax: Axes, v: FloatArray, F: FloatArray, label: str) -> None:
    """Draw one friction loop with arrows showing the direction of traversal.

    The arrows sit at the two phases where v passes its mean (start and middle of the
    period), which is where the branches of a LuGre loop are furthest apart.
    """
    (line,) = ax.plot(v, F, linewidth=1.4, label=label)
    n = v.size
    step = max(1, int(ARROW_SPAN * n))
    for i in (0, n // 2):
        ax.annotate("", xy=(v[i + step], F[i + step]), xytext=(v[i], F[i]),
                    arrowprops={"arrowstyle": "-|>", "color": line.get_color(), "lw": 1.4, "mutation_scale": 14})


def plot_friction(params: PlantParams | None = None) -> Figure:
    """The friction–velocity description (paper Fig. 2) and the LuGre model's dynamics.

    (a) The steady-state curve F_ss(v) = sgn(v)·(F_c + (F_s − F_c)·e^{−(v/v_s)²}) + σ2·v
    (:func:`ehservo.plant.friction.steady_state_friction`); (b) the dynamic model under a
    slow velocity reversal: the force lags the velocity (pre-sliding, the loop around
    v = 0); (c) friction lag in sliding around the Stribeck velocity, a loop that
    widens with frequency, which no static map can produce.

    Parameters
    ----------
    params:
        Plant parameters (default: the paper's :meth:`PlantParams.default`).
    """
    from matplotlib.figure import Figure

    params = params or PlantParams.default()
    fp = params.friction
    fig = Figure(figsize=(13.0, 4.2), layout="constrained")
    ax_ss, ax_rev, ax_lag = fig.subplots(1, 3)
    v = np.linspace(-V_RANGE, V_RANGE, N_CURVE)
    F_ss = steady_state_friction(v, fp)
    ax_ss.plot(v, F_ss, color="black", linewidth=1.6, label="steady state $F_{ss}(v)$")
    ax_ss.axhline(fp.F_s, color="tab:red", linestyle=":", linewidth=1.0, label=f"$F_s$ = {fp.F_s:g} N")
    ax_ss.axhline(fp.F_c, color="tab:purple", linestyle=":", linewidth=1.0, label=f"$F_c$ = {fp.F_c:g} N")
    ax_ss.axhline(-fp.F_s, color="tab:red", linestyle=":", linewidth=1.0)
    ax_ss.axhline(-fp.F_c, color="tab:purple", linestyle=":", linewidth=1.0)
    for sign in (-1.0, 1.0):
        ax_ss.axvline(sign * fp.v_s, color="gray", linestyle="--", linewidth=0.8,
                      label=f"$\\pm v_s$ = ±{fp.v_s:g} m/s" if sign > 0 else None)
    ax_ss.set_title("(a) steady state (LuGre at constant velocity)")
    ax_ss.legend(loc="lower right", fontsize=8)

    v_rev = np.linspace(-REVERSAL_AMPLITUDE, REVERSAL_AMPLITUDE, N_CURVE)
    ax_rev.plot(v_rev, steady_state_friction(v_rev, fp), color="black", linestyle="--", linewidth=1.0,
                label="steady state")
    for f in REVERSAL_FREQUENCIES:
        vv, FF = lugre_sine_response(params, 0.0, REVERSAL_AMPLITUDE, f)
        _loop(ax_rev, vv, FF, f"LuGre, {f:g} Hz")
    ax_rev.set_title(f"(b) velocity reversal, $v = {REVERSAL_AMPLITUDE:g}\\,\\sin 2\\pi f t$ m/s")
    ax_rev.legend(loc="lower right", fontsize=8)

    v_lag = np.linspace(LAG_MEAN - LAG_AMPLITUDE, LAG_MEAN + LAG_AMPLITUDE, N_CURVE)
    ax_lag.plot(v_lag, steady_state_friction(v_lag, fp), color="black", linestyle="--", linewidth=1.0,
                label="steady state")
    for f in LAG_FREQUENCIES:
        vv, FF = lugre_sine_response(params, LAG_MEAN, LAG_AMPLITUDE, f)
        _loop(ax_lag, vv, FF, f"LuGre, {f:g} Hz")
    ax_lag.set_title(f"(c) friction lag, $v = {LAG_MEAN:g} + {LAG_AMPLITUDE:g}\\,\\sin 2\\pi f t$ m/s")
    ax_lag.legend(loc="upper right", fontsize=8)

    for ax in (ax_ss, ax_rev, ax_lag):
        ax.set_xlabel("velocity $v$ [m/s]")
        ax.set_ylabel("friction force $F_f$ [N]")
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fig. 2  Friction–velocity description (LuGre model, Table 1 parameters)")
    return fig


# --------------------------------------------------------------------------------------
# Fig. 5: reference
# --------------------------------------------------------------------------------------
def plot_reference(reference: Any, t_end: float, n_points: int = 2501) -> Figure:
    """The reference trajectory and its derivatives (paper Fig. 5).

    Parameters
    ----------
    reference:
        Any object with ``evaluate(t) -> (4, n)`` returning x_d [m], ẋ_d [m/s],
        ẍ_d [m/s²] and x⃛_d [m/s³] (e.g. ``scenario.reference``).
    t_end:
        End of the plotted span [s].
    n_points:
        Evaluation points (the derivatives are piecewise polynomials; the default
        resolves 1 ms).
    """
    from matplotlib.figure import Figure

    if not t_end > 0.0:
        raise ConfigError("t_end", f"must be > 0 s, got {t_end!r}")
    t = np.linspace(0.0, t_end, int(n_points))
    ref = np.asarray(reference.evaluate(t), dtype=float)
    rows = (
        (ref[0] * M_TO_MM, "position $x_d$ [mm]"),
        (ref[1], "velocity $\\dot x_d$ [m/s]"),
        (ref[2], "acceleration $\\ddot x_d$ [m/s²]"),
        (ref[3], "jerk $\\dddot x_d$ [m/s³]"),
    )
    fig = Figure(figsize=TALL, layout="constrained")
    axes = fig.subplots(len(rows), 1, sharex=True)
    for ax, (y, label) in zip(axes, rows):
        ax.plot(t, y, color="black", linewidth=1.4)
        ax.set_ylabel(label)
        ax.set_xlim(0.0, t_end)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time $t$ [s]")
    fig.suptitle("Fig. 5  Reference trajectory (quintic rest-to-rest moves)")
    return fig


# --------------------------------------------------------------------------------------
# Figs. 6, 10: tracking error
# --------------------------------------------------------------------------------------
def plot_tracking_error(results: Sequence[Result], *, title: str = "Tracking error", log_panel: bool = True) -> Figure:
    """Tracking error e1 = x − x_d of each run (paper Figs. 6 and 10).

    The spans over which :func:`ehservo.metrics.steady_state_errors` averages (the last
    half of each rest window) are shaded.

    Parameters
    ----------
    results:
        The runs to compare (SMC dashed, SMC+FB solid).
    title:
        Figure title.
    log_panel:
        Add a second panel with |e1| on a logarithmic axis [m]: the SMC+FB steady-state
        error is orders of magnitude below the SMC one and invisible on a linear axis.
    """
    from matplotlib.figure import Figure

    runs = _check_results(results, ("x", "x_ref", "v_ref", "a_ref"))
    fig = Figure(figsize=WIDE, layout="constrained")
    axes = fig.subplots(2 if log_panel else 1, 1, sharex=True, squeeze=False)[:, 0]
    windows = steady_state_errors(runs[0])
    for k, ax in enumerate(axes):
        for n, w in enumerate(windows):
            t0 = w["t1"] - SETTLE_FRACTION * (w["t1"] - w["t0"])
            ax.axvspan(t0, w["t1"], color=WINDOW_COLOR, alpha=0.12,
                       label="steady-state window" if k == 0 and n == 0 else None)
    for r in runs:
        axes[0].plot(r.t, _e1(r) * M_TO_MM, **run_style(r))
    axes[0].axhline(0.0, color="gray", linewidth=0.6)
    axes[0].set_ylabel("tracking error $e_1 = x - x_d$ [mm]")
    if log_panel:
        for r in runs:
            style = run_style(r) | {"label": None}
            axes[1].semilogy(r.t, np.maximum(np.abs(_e1(r)), LOG_ERROR_FLOOR), **style)
        axes[1].set_ylabel(f"$|e_1|$ [m] (log, floor {LOG_ERROR_FLOOR:g} m)")
        axes[1].set_ylim(bottom=LOG_ERROR_FLOOR)
    for r in runs:
        _mark_recovery(list(axes), r)
    for k, ax in enumerate(axes):
        _mark_onset(ax, runs, label=k == 0)
        _time_axis(ax, runs)
    axes[-1].set_xlabel("time $t$ [s]")
    _finish(fig, axes[0], title)
    return fig


# --------------------------------------------------------------------------------------
# Figs. 7, 11: control signal
# --------------------------------------------------------------------------------------
#: Colour of each part of the composite law; the run's linestyle (SMC dashed, SMC+FB
#: solid) tells the controllers apart.
PART_COLORS = {"u_eq": "tab:gray", "u_sw": "tab:green", "u_fb": "tab:red"}
PART_LABELS = {"u_eq": "$u_{eq}$", "u_sw": "$u_{sw}$", "u_fb": "$u_{fb}$"}


def plot_control(results: Sequence[Result], *, title: str = "Control signal") -> Figure:
    """Valve voltage u of each run and the parts of the composite law (paper Figs. 7 and 11).

    (a) u [V] of every run; (b) the equivalent control u_eq (eq. 12); (c) the small
    corrective parts, u_sw (eq. 20) and u_fb (fuzzy PI), on their own scale, so one sees
    the fuzzy PI taking over the work the switching term does in the SMC alone.
    u = u_eq + u_sw (+ u_fb) (eqs. 13, 21). SMC dashed, SMC+FB solid.
    """
    from matplotlib.figure import Figure

    runs = _check_results(results, ("u",))
    fig = Figure(figsize=TALL, layout="constrained")
    ax_u, ax_eq, ax_small = fig.subplots(3, 1, sharex=True)
    for r in runs:
        ax_u.plot(r.t, r["u"], **run_style(r))
        style = run_style(r)
        for name, ax in (("u_eq", ax_eq), ("u_sw", ax_small), ("u_fb", ax_small)):
            if name in r:
                ax.plot(r.t, r[name], linestyle=style["linestyle"], linewidth=style["linewidth"],
                        color=PART_COLORS[name], label=f"{PART_LABELS[name]} ({style['label']})")
    ax_u.set_ylabel("(a) control $u$ [V]")
    ax_eq.set_ylabel("(b) $u_{eq}$ [V]")
    ax_small.set_ylabel("(c) $u_{sw}$, $u_{fb}$ [V]")
    for ax in (ax_eq, ax_small):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    for ax in (ax_u, ax_eq, ax_small):
        ax.axhline(0.0, color="gray", linewidth=0.6)
        _mark_onset(ax, runs, label=ax is ax_u)
        _time_axis(ax, runs)
    ax_small.set_xlabel("time $t$ [s]")
    _finish(fig, ax_u, title)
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
    results: Sequence[Result], *, title: str = "Sliding surface", phi: float | None = None
) -> Figure:
    """Sliding function S = λ²e1 + 2λe2 + e3 of each run with the boundary layer ±φ (Figs. 8, 12).

    The layer is shaded. When some |S| exceeds ``SYMLOG_TRIGGER``·φ the axis is
    symmetric-logarithmic, linear inside ±φ, so the layer stays visible next to large
    excursions.

    Parameters
    ----------
    results:
        Runs with an SMC part (signal ``S`` [m/s²]).
    title:
        Figure title.
    phi:
        Boundary-layer thickness [m/s²] (default: the one recorded in the first result).
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    runs = _check_results(results, ("S",))
    phi = boundary_layer(runs[0]) if phi is None else float(phi)
    if not phi > 0.0:
        raise ConfigError("phi", f"must be > 0 m/s², got {phi!r}")
    fig = Figure(figsize=(WIDE[0], WIDE[1] * 0.75), layout="constrained")
    ax = fig.subplots()
    ax.axhspan(-phi, phi, color=LAYER_COLOR, alpha=0.12, label=f"boundary layer $|S| \\leq \\varphi$ = {phi:g} m/s²")
    for sign in (-1.0, 1.0):
        ax.axhline(sign * phi, color=LAYER_COLOR, linewidth=1.0)
    for r in runs:
        ax.plot(r.t, r["S"], **run_style(r))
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
    _mark_onset(ax, runs)
    _time_axis(ax, runs)
    ax.set_xlabel("time $t$ [s]")
    _finish(fig, ax, title)
    return fig


# --------------------------------------------------------------------------------------
# Fig. 9: response under disturbance
# --------------------------------------------------------------------------------------
def plot_response(results: Sequence[Result], *, title: str = "System response") -> Figure:
    """Reference and piston position of each run, and the external force (paper Fig. 9).

    Top: x_d and x [mm] (SMC dashed, SMC+FB solid); bottom: F_ext [kN] of the first run.
    """
    from matplotlib.figure import Figure

    runs = _check_results(results, ("x", "x_ref", "F_ext"))
    fig = Figure(figsize=WIDE, layout="constrained")
    ax_x, ax_f = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    ax_x.plot(runs[0].t, runs[0]["x_ref"] * M_TO_MM, **REFERENCE_STYLE)
    for r in runs:
        ax_x.plot(r.t, r["x"] * M_TO_MM, **run_style(r))
    ax_x.set_ylabel("position $x$ [mm]")
    ax_f.plot(runs[0].t, runs[0]["F_ext"] * N_TO_KN, color="tab:red", linewidth=1.4)
    ax_f.set_ylabel("external force $F_{ext}$ [kN]")
    for ax in (ax_x, ax_f):
        _mark_onset(ax, runs, label=ax is ax_x)
        _time_axis(ax, runs)
    ax_f.set_xlabel("time $t$ [s]")
    _finish(fig, ax_x, title)
    return fig


def _finish(fig: Figure, ax: Axes, title: str) -> None:
    """Title, and one legend below the panels (outside them, so it never hides a curve).

    Entries of ``ax`` come first, then those only other panels have; panels with their
    own legend are skipped.
    """
    fig.suptitle(title)
    handles, labels = ax.get_legend_handles_labels()
    for other in fig.axes:
        if other is ax or other.get_legend() is not None:
            continue
        for h, lab in zip(*other.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(handles), LEGEND_COLUMNS),
                   fontsize=9, frameon=False)


__all__ = [
    "STYLES",
    "boundary_layer",
    "controller_type",
    "figure_png",
    "lugre_sine_response",
    "plot_control",
    "plot_friction",
    "plot_reference",
    "plot_response",
    "plot_sliding_surface",
    "plot_tracking_error",
    "run_style",
]
