"""The paper's Figs. 2-5, drawn from the models behind the runs: friction, the fuzzy PI, the reference.

Conventions: :mod:`ehservo.figures.common`; the index of all figures: :mod:`ehservo.figures.paper`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.errors import ConfigError
from ehservo.figures.common import M_TO_MM, TALL, FloatArray
from ehservo.plant.friction import lugre_dz, lugre_force, steady_state_friction

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ehservo.plant.base import ParameterSet

__all__ = ["lugre_sine_response", "plot_friction", "plot_fuzzy_map", "plot_fuzzy_sets", "plot_reference"]

# -- Fig. 2: friction -----------------------------------------------------------------
V_RANGE = 0.5  # m/s: ±5 Stribeck velocities, where the Stribeck dip has flattened out
N_CURVE = 2001  # samples of the steady-state curve
#: Velocity reversal v = A·sin(2πft): amplitude [m/s] (3 v_s) and frequencies [Hz], slow
#: against the bristle dynamics (σ0·``|v|``/g ≈ 10³ 1/s) so the loop is the model's lag only.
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


# --------------------------------------------------------------------------------------
# Fig. 2: friction
# --------------------------------------------------------------------------------------
def lugre_sine_response(
    params: ParameterSet, v_mean: float, v_amp: float, freq: float
) -> tuple[FloatArray, FloatArray]:
    """LuGre friction under a prescribed velocity v(t) = v_mean + v_amp·sin(2π·freq·t).

    Integrates the bristle state z of eq. (7) from z = 0 with scipy's LSODA (z is
    stiff at speed: its rate is σ0·``|v|``/g(v) ≈ 10³ 1/s) over ``LUGRE_PERIODS`` periods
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
    v, F : numpy.ndarray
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

