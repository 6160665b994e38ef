"""Bode and pole-zero figures of a linearised plant (``ehservo linearize``).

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
