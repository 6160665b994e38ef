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
them from the four runs of the reproduction. Conventions: :mod:`ehservo.figures.common`.
Every function taking results accepts ``labels=`` (one per result) so that runs of one
controller type can be told apart.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.analysis.claims import CONTROLLERS, DISTURBANCE, NOMINAL, SMC_FB, run_key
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
from ehservo.plant.friction import lugre_dz, lugre_force, steady_state_friction

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ehservo.plant.base import ParameterSet
    from ehservo.sim.result import Result

__all__ = [
    "FIGURES",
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

# -- Figs. 3, 4: fuzzy PI -------------------------------------------------------------
FUZZY_TICKS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # 5 ticks per normalised axis: labels never overlap
FIG3_TITLE = "Fig. 3  Fuzzy values of the controller inputs (a, b) and output (c)"
FIG4_TITLE = "Fig. 4  Input-output map of the fuzzy PI controller"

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
# Fig. 2: friction
# --------------------------------------------------------------------------------------
def lugre_sine_response(
    params: ParameterSet, v_mean: float, v_amp: float, freq: float
) -> tuple[FloatArray, FloatArray]:
    """LuGre friction under a prescribed velocity v(t) = v_mean + v_amp·sin(2π·freq·t).

    Integrates the bristle state z of eq. (7) from z = 0 with scipy's LSODA (z is
    stiff at speed: its rate is σ0·|v|/g(v) ≈ 10³ 1/s) over ``LUGRE_PERIODS`` periods
    and returns the last period, after the start-up transient.

    Parameters
    ----------
    params:
        Plant parameters with a friction group (only the friction ones are used).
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


def plot_friction(params: ParameterSet | None = None) -> Figure:
    """The friction–velocity description (paper Fig. 2) and the LuGre model's dynamics.

    (a) The steady-state curve F_ss(v) = sgn(v)·(F_c + (F_s − F_c)·e^{−(v/v_s)²}) + σ2·v
    (:func:`ehservo.plant.friction.steady_state_friction`); (b) the dynamic model under a
    slow velocity reversal: the force lags the velocity (pre-sliding, the loop around
    v = 0); (c) friction lag in sliding around the Stribeck velocity, a loop that
    widens with frequency, which no static map can produce.

    Parameters
    ----------
    params:
        Plant parameters with a ``friction`` group (default: the paper's
        :class:`~ehservo.plant.symmetric.SymmetricParams`), e.g. ``scenario.plant``.
    """
    from matplotlib.figure import Figure

    if params is None:
        from ehservo.plant.symmetric import SymmetricParams

        params = SymmetricParams.default()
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
# Figs. 3, 4: the fuzzy PI
# --------------------------------------------------------------------------------------
def _fuzzy_config(config: Any) -> Any:
    if config is None:
        from ehservo.control.fuzzy_pi import FuzzyPIConfig

        return FuzzyPIConfig()
    return config


def _scalings(config: Any) -> tuple[tuple[str, str, float, str], ...]:
    """Per fuzzy variable (E, CE, du): axis label with its scaling, physical quantity, factor to it, its unit."""
    return (
        (f"$E = N_{{e1}}\\,e_1$,  $N_{{e1}}$ = {config.N_e1:g} 1/m", "position error $e_1$", 1e3 / config.N_e1,
         "mm"),
        (f"$CE = N_{{e2}}\\,e_2$,  $N_{{e2}}$ = {config.N_e2:g} s/m", "velocity error $e_2$", 1e3 / config.N_e2,
         "mm/s"),
        (f"$du$;  $u_{{fb}}(k) = u_{{fb}}(k-1) + N_{{du}}\\,du$,  $N_{{du}}$ = {config.N_du:g} V",
         "increment of $u_{fb}$ per sample", 1e3 * config.N_du, "mV"),
    )


def _scaled(factor: float) -> tuple[Callable[[Any], Any], Callable[[Any], Any]]:
    """Forward and inverse of multiplying by ``factor`` (for a secondary axis)."""

    def forward(x: Any) -> Any:
        return x * factor

    def inverse(y: Any) -> Any:
        return y / factor

    return forward, inverse


def plot_fuzzy_sets(config: Any = None) -> Figure:
    """The fuzzy sets of E, CE and du (paper Fig. 3), with the scalings that connect them to the loop.

    Each normalised axis names its scaling (E = N_e1·e1, CE = N_e2·e2, u_fb increment
    N_du·du) and has a second axis on top in physical units (e1 [mm], e2 [mm/s], Δu_fb
    [mV]) for the given configuration.

    Parameters
    ----------
    config:
        A :class:`~ehservo.control.fuzzy_pi.FuzzyPIConfig` (``scenario.controller.law("fuzzy-pi")``;
        default: the paper's scalings).
    """
    from ehservo.fuzzy import paper_fuzzy_pi, plot_membership

    config = _fuzzy_config(config)
    fig = plot_membership(paper_fuzzy_pi())
    fig.set_size_inches(14.0, 4.2)
    for ax, (label, quantity, factor, unit) in zip(fig.axes, _scalings(config)):
        ax.set_xlabel(label)
        ax.set_xticks(FUZZY_TICKS)
        top = ax.secondary_xaxis("top", functions=_scaled(factor))
        top.set_xlabel(f"{quantity} [{unit}]", fontsize=9)
        top.tick_params(labelsize=8)
        ax.set_title(ax.get_title(), fontsize=11, pad=4)
    fig.suptitle(FIG3_TITLE)
    return fig


def plot_fuzzy_map(config: Any = None, n: int = 41) -> Figure:
    """The input-output map du(E, CE) of the fuzzy PI (paper Fig. 4), axes named with their scalings.

    Five ticks per axis (the nine of the default 3-D axes overlap), and the scalings of
    the given configuration in the axis labels.

    Parameters
    ----------
    config:
        A :class:`~ehservo.control.fuzzy_pi.FuzzyPIConfig` (default: the paper's scalings).
    n:
        Grid points per axis.
    """
    from ehservo.fuzzy import paper_fuzzy_pi, plot_surface

    config = _fuzzy_config(config)
    fig = plot_surface(paper_fuzzy_pi(), n=n)
    fig.set_size_inches(7.6, 6.0)
    ax: Any = fig.axes[0]  # a 3-D Axes (set_zticks, set_zlabel)
    (e_label, _, _, _), (ce_label, _, _, _), _ = _scalings(config)
    ax.set_xticks(FUZZY_TICKS)
    ax.set_yticks(FUZZY_TICKS)
    ax.set_zticks(FUZZY_TICKS[1:-1])  # du of the map stays within ±0.72
    ax.set_xlabel(e_label.replace(",  ", "\n"), labelpad=10)
    ax.set_ylabel(ce_label.replace(",  ", "\n"), labelpad=10)
    ax.set_zlabel("$du$", labelpad=4)
    fig.axes[-1].set_ylabel("$du$")  # the colour bar
    ax.tick_params(labelsize=8, pad=1)
    ax.set_title(f"{FIG4_TITLE}\n($u_{{fb}}$ increment per sample $= N_{{du}}\\,du$, $N_{{du}}$ = {config.N_du:g} V)",
                 fontsize=11)
    return fig


# --------------------------------------------------------------------------------------
# Fig. 5: reference
# --------------------------------------------------------------------------------------
def plot_reference(reference: Any, t_end: float, n_points: int = 2501) -> Figure:
    """The reference trajectory and its derivatives (paper Fig. 5), all in mm.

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
    ref = np.asarray(reference.evaluate(t), dtype=float) * M_TO_MM
    rows = (
        (ref[0], "position $x_d$ [mm]"),
        (ref[1], "velocity $\\dot x_d$ [mm/s]"),
        (ref[2], "acceleration $\\ddot x_d$ [mm/s²]"),
        (ref[3], "jerk $\\dddot x_d$ [mm/s³]"),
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
        Add a second panel with |e1| [mm] on a logarithmic axis: the SMC+FB steady-state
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
#: Panel (a) of the control figures turns symmetric-logarithmic when max |u| < u_max / this.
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
    """y axis showing a signal of peak |value| ``peak`` and its limits ±``limit``.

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

    The layer is shaded. When some |S| exceeds ``SYMLOG_TRIGGER``·φ the axis is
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
