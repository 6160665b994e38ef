"""Bode and pole-zero figures of a linearised plant, and the sampled loop's L, S, T, Nyquist and step check.

Both take a named ``control.StateSpace`` (:func:`ehservo.analysis.linearize.linearize`)
and pick channels by name, e.g. ``("u", "x")`` for valve voltage → piston position.
matplotlib only, no pyplot (see :mod:`ehservo.figures.common`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.figures.common import DPI, figure_png

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: the valve + cylinder channels drawn by default: (input, output)
CHANNELS = (("u", "x"), ("u", "v"))
#: frequency range of the Bode plot [Hz]
F_MIN, F_MAX = 0.1, 2000.0


def _index(names: Sequence[str], name: str, what: str) -> int:
    if name not in names:
        raise ValueError(f"the model has no {what} {name!r} ({', '.join(names)})")
    return list(names).index(name)


def channel(sys: Any, inp: str, out: str) -> Any:
    """The SISO subsystem ``inp`` → ``out`` of a named StateSpace."""
    return sys[_index(sys.output_labels, out, "output"), _index(sys.input_labels, inp, "input")]


def frequency_response(sys: Any, inp: str, out: str, f: np.ndarray) -> np.ndarray:
    """Complex response of ``inp`` → ``out`` at the frequencies f [Hz]."""
    siso = channel(sys, inp, out)
    return np.array([complex(siso(2j * math.pi * fi)) for fi in np.asarray(f, float)])


def bode_figure(sys: Any, channels: Sequence[tuple[str, str]] = CHANNELS, units: dict[str, str] | None = None,
                title: str | None = None, marks: dict[str, float] | None = None) -> Figure:
    """Magnitude [dB] and phase [deg] against frequency [Hz] of each channel; ``marks``: label → frequency [Hz]."""
    from matplotlib.figure import Figure

    units = units or {}
    f = np.logspace(math.log10(F_MIN), math.log10(F_MAX), 800)
    fig = Figure(figsize=(7.5, 3.2 * len(channels)), layout="constrained")
    axes = fig.subplots(2 * len(channels), 1, sharex=True, height_ratios=[2, 1] * len(channels))
    for k, (inp, out) in enumerate(channels):
        H = frequency_response(sys, inp, out, f)
        am, ap = axes[2 * k], axes[2 * k + 1]
        am.semilogx(f, 20 * np.log10(np.abs(H)), color="C0")
        ap.semilogx(f, np.degrees(np.unwrap(np.angle(H))), color="C1")
        unit = f"{units.get(out, '?')}/{units.get(inp, '?')}"
        am.set_ylabel(f"|{out}/{inp}| [dB re 1 {unit}]")
        ap.set_ylabel("phase [deg]")
        for ax in (am, ap):
            ax.grid(True, which="both", alpha=0.3)
            for label, fm in (marks or {}).items():
                ax.axvline(fm, color="0.5", ls=":", lw=1)
                if ax is am:
                    ax.annotate(label, (fm, 1.0), xycoords=("data", "axes fraction"), ha="left", va="top",
                                fontsize=8, color="0.3", rotation=90)
    axes[-1].set_xlabel("frequency [Hz]")
    if title:
        fig.suptitle(title)
    return fig


def pole_zero_figure(sys: Any, channels: Sequence[tuple[str, str]] = CHANNELS, title: str | None = None) -> Figure:
    """Poles of the plant (x) and the zeros of each channel (o), full view and a zoom on the slow modes."""
    from matplotlib.figure import Figure

    poles = np.asarray(sys.poles())
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    full, zoom = fig.subplots(1, 2)
    slow = poles[np.abs(poles) < 0.5 * np.max(np.abs(poles))] if poles.size else poles
    for ax in (full, zoom):
        ax.plot(poles.real, poles.imag, "x", ms=9, mew=2, color="k", label="poles")
        for k, (inp, out) in enumerate(channels):
            z = np.asarray(channel(sys, inp, out).zeros())
            z = z[np.isfinite(z)]
            ax.plot(z.real, z.imag, "o", mfc="none", ms=8 + 3 * k, mew=1.5, color=f"C{k}",
                    label=f"zeros {inp} -> {out}")
        ax.axhline(0, color="0.6", lw=0.8)
        ax.axvline(0, color="0.6", lw=0.8)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("Re s [1/s]")
        ax.set_ylabel("Im s [rad/s]")
    full.set_title("all modes")
    if slow.size:
        r = 1.3 * float(np.max(np.abs(slow))) or 1.0
        zoom.set_xlim(-r, 0.15 * r)
        zoom.set_ylim(-r, r)
    zoom.set_title("slow modes (zoom)")
    full.legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def frequency_pngs(sys: Any, units: dict[str, str], title: str, marks: dict[str, float] | None = None,
                   channels: Sequence[tuple[str, str]] = CHANNELS) -> dict[str, bytes]:
    """``bode.png`` and ``pole-zero.png`` as bytes (for an atomic write)."""
    return {
        "bode.png": figure_png(bode_figure(sys, channels, units, title, marks), dpi=DPI),
        "pole-zero.png": figure_png(pole_zero_figure(sys, channels, title), dpi=DPI),
    }


# --------------------------------------------------------------------------------------
# the sampled closed loop (ehservo linearize --closed-loop)
# --------------------------------------------------------------------------------------
def loop_figure(model: Any, title: str | None = None) -> Figure:
    """``|L|``, ∠L, ``|S|`` and ``|T|`` against frequency up to Nyquist, margins marked (a ``LoopModel``)."""
    from matplotlib.figure import Figure

    sens = model.sensitivities()
    mg = model.margins()
    f, L, S, T = sens["f"], sens["L"], sens["S"], sens["T"]
    fig = Figure(figsize=(7.5, 8.0), layout="constrained")
    am, ap, ast = fig.subplots(3, 1, sharex=True, height_ratios=[2, 1.2, 2])
    am.semilogx(f, 20 * np.log10(np.abs(L)), color="C0", label="|L| loop (broken at the valve input)")
    am.axhline(0.0, color="0.5", lw=0.8)
    ap.semilogx(f, np.degrees(np.unwrap(np.angle(L))), color="C1")
    for deg in (-180.0, -540.0, 180.0):
        ap.axhline(deg, color="0.5", lw=0.8, ls=":")
    ast.semilogx(f, 20 * np.log10(np.abs(S)), color="C2", label=f"|S| = |1/(1+L)|, peak {mg['peak_S']:.3g}")
    ast.semilogx(f, 20 * np.log10(np.abs(T)), color="C3", label=f"|T| = |L/(1+L)|, peak {mg['peak_T']:.3g}")
    ast.axhline(20 * math.log10(2.0), color="0.5", lw=0.8, ls=":", label="|S| = 2 (6 dB)")
    for fc in mg.get("crossovers_hz", []):
        for ax in (am, ap):
            ax.axvline(fc, color="0.6", lw=0.8, ls="--")
    gm = mg["gain_margin"]
    gm_text = f"GM {gm:.3g} ({mg['gain_margin_db']:.2f} dB)" if mg["gain_margin_db"] is not None else f"GM {gm:g}"
    pm_text = (f"PM {mg['phase_margin_deg']:.3g} deg at {mg['crossover_hz']:.4g} Hz" if mg["crossover_hz"]
               else "no crossover")
    am.set_title(f"{gm_text}, {pm_text}, delay margin {1e3 * mg['delay_margin_s']:.3g} ms "
                 f"({mg['delay_margin_samples']:.3g} samples)", fontsize=9)
    am.set_ylabel("|L| [dB]")
    ap.set_ylabel("phase of L [deg]")
    ast.set_ylabel("[dB]")
    ast.set_xlabel(f"frequency [Hz] (Nyquist {0.5 / model.Ts:g} Hz)")
    for ax in (am, ap, ast):
        ax.grid(True, which="both", alpha=0.3)
    am.legend(loc="lower left", fontsize=8)
    ast.legend(loc="lower left", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def nyquist_figure(model: Any, title: str | None = None) -> Figure:
    """L(e^{jωTs}) for ω from 0 to Nyquist (and its mirror), the unit circle and −1; full and zoomed."""
    from matplotlib.figure import Figure

    sens = model.sensitivities()
    L = sens["L"]
    fig = Figure(figsize=(10, 4.6), layout="constrained")
    full, zoom = fig.subplots(1, 2)
    th = np.linspace(0, 2 * math.pi, 400)
    for ax in (full, zoom):
        ax.plot(L.real, L.imag, color="C0", label="L, 0.1 Hz .. Nyquist")
        ax.plot(L.real, -L.imag, color="C0", ls=":", lw=0.8, label="mirror (negative frequencies)")
        ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8, label="|L| = 1")
        ax.plot([-1], [0], "x", color="C3", ms=10, mew=2, label="-1")
        ax.set_aspect("equal", adjustable="datalim" if ax is full else "box")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("Re L")
        ax.set_ylabel("Im L")
    zoom.set_xlim(-3, 1)
    zoom.set_ylim(-2, 2)
    zoom.set_title("near -1", fontsize=9)
    full.set_title("whole curve", fontsize=9)
    zoom.legend(loc="upper right", fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


def step_check_figure(check: dict[str, Any], title: str | None = None) -> Figure:
    """δx of the nonlinear sampled loop and of the linear model for a small reference step."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax, ae = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    t = 1e3 * check["t"]
    a = check["amplitude"]
    ax.plot(t, 1e6 * check["nonlinear"], color="C0", lw=2.2, label="nonlinear sampled loop (kernel)")
    ax.plot(t, 1e6 * check["linear"], color="C1", ls="--", label="linear discrete model")
    ax.set_ylabel("δx [µm]")
    ax.set_title(f"reference step of {1e6 * a:.3g} µm: max difference {100 * check['relative_error']:.3g} % of the "
                 "peak", fontsize=9)
    ae.plot(t, 1e6 * (check["nonlinear"] - check["linear"]), color="C2")
    ae.set_ylabel("difference [µm]")
    ae.set_xlabel("time since the step [ms]")
    for axx in (ax, ae):
        axx.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def loop_pngs(model: Any, check: dict[str, Any], title: str) -> dict[str, bytes]:
    """``loop-bode.png``, ``nyquist.png`` and ``step-check.png`` as bytes (for an atomic write)."""
    return {
        "loop-bode.png": figure_png(loop_figure(model, title), dpi=DPI),
        "nyquist.png": figure_png(nyquist_figure(model, title), dpi=DPI),
        "step-check.png": figure_png(step_check_figure(check, title), dpi=DPI),
    }
