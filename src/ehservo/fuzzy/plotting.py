"""Figures of a fuzzy system: membership functions (paper Fig. 3) and its map (Fig. 4).

matplotlib is imported inside the functions, so importing :mod:`ehservo.fuzzy` does not
need it; the functions build a :class:`matplotlib.figure.Figure` without pyplot (no
global state, no backend needed) and never call ``show()``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ehservo.errors import ConfigError
from ehservo.fuzzy.sugeno import SugenoSystem
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.variables import LinguisticVariable

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Samples per universe when drawing a membership function (breakpoints are added).
_CURVE_SAMPLES = 801
_MIN_SURFACE_N = 2
_PANEL_SIZE = (4.2, 3.2)
_N_TICKS = 5


def _curve(var: LinguisticVariable, mf_name: str) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Points to draw one set; each breakpoint appears twice (left/right values) so
    vertical edges are drawn vertical rather than slanted."""
    mf = var.terms[mf_name]
    y = np.linspace(var.lo, var.hi, _CURVE_SAMPLES)
    if not mf.piecewise_linear:
        return y, mf(y)
    bps = [b for b in mf.breakpoints() if var.lo <= b <= var.hi]
    xs = list(y)
    vals = list(mf(y))
    for b in bps:
        xs += [b, b]
        vals += [mf.limit(b, -1) if b > var.lo else float(mf(np.array([b]))[0]),
                 mf.limit(b, +1) if b < var.hi else float(mf(np.array([b]))[0])]
    order = np.argsort(np.array(xs), kind="stable")
    xa = np.array(xs)[order]
    va = np.array(vals)[order]
    return xa, va


def _plot_variable(ax: Axes, var: LinguisticVariable, title: str) -> None:
    for name in var.term_names:
        x, m = _curve(var, name)
        (line,) = ax.plot(x, m, lw=1.6, label=name)
        peak = x[int(np.argmax(m))]
        # Keep labels of sets peaking at a universe end inside the axes.
        ha = "left" if peak <= var.lo else "right" if peak >= var.hi else "center"
        ax.annotate(name, (peak, 1.03), ha=ha, va="bottom", fontsize=10, fontweight="bold",
                    color=line.get_color())
    ax.set_xlim(var.lo, var.hi)
    ax.set_ylim(-0.02, 1.15)
    ax.set_xlabel(var.name)
    ax.set_ylabel("membership μ")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    # Sets are labelled at their peaks; a legend would cover the curves.
    ax.set_xticks(np.linspace(var.lo, var.hi, _N_TICKS))


def plot_membership(system: MamdaniSystem | SugenoSystem) -> Figure:
    """The membership functions of every input and of the output (paper Fig. 3).

    One panel per input, then one for the output (not for a Sugeno system, whose output
    terms are functions, not sets); each set is labelled.
    """
    from matplotlib.figure import Figure

    sugeno = isinstance(system, SugenoSystem)
    variables: list[LinguisticVariable] = [*system.input_list]
    if not isinstance(system, SugenoSystem):
        variables.append(system.output)
    fig = Figure(figsize=(_PANEL_SIZE[0] * len(variables), _PANEL_SIZE[1]), layout="constrained")
    axes = fig.subplots(1, len(variables), squeeze=False)[0]
    for k, (ax, var) in enumerate(zip(axes, variables)):
        role = "output" if k == len(variables) - 1 and not sugeno else f"input {k + 1}"
        _plot_variable(ax, var, f"({chr(ord('a') + k)}) {role} {var.name}")
    fig.suptitle("Fuzzy sets of the inputs" if sugeno else "Fuzzy sets of the inputs and the output")
    return fig


def plot_surface(system: MamdaniSystem | SugenoSystem, n: int = 41, *, kind: str = "surface") -> Figure:
    """The input-output map of a two-input system (paper Fig. 4).

    Parameters
    ----------
    system:
        A system with exactly two inputs.
    n:
        Grid points per axis (>= 2).
    kind:
        ``"surface"`` (3-D) or ``"contour"`` (filled contour with isolines).
    """
    from matplotlib.figure import Figure

    if system.n_inputs != 2:
        raise ConfigError("fuzzy.inputs", f"plot_surface needs exactly 2 inputs, got {system.n_inputs}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < _MIN_SURFACE_N:
        raise ConfigError("n", f"must be an integer >= {_MIN_SURFACE_N}, got {n!r}")
    if kind not in ("surface", "contour"):
        raise ConfigError("kind", f"must be one of 'surface', 'contour', got {kind!r}")
    v0, v1 = system.input_list
    g0 = np.linspace(v0.lo, v0.hi, int(n))
    g1 = np.linspace(v1.lo, v1.hi, int(n))
    a, b = np.meshgrid(g0, g1, indexing="ij")
    z = system.evaluate(a, b)
    fig = Figure(figsize=(6.4, 5.0), layout="constrained")
    title = f"Input-output map {system.output.name}({v0.name}, {v1.name})"
    if kind == "surface":
        ax = fig.add_subplot(projection="3d")
        surf = ax.plot_surface(a, b, z, cmap="viridis", edgecolor="k", linewidth=0.15, antialiased=True)
        ax.set_zlabel(system.output.name)
        # look from the (+E, +CE) corner: the raised (−1, −1) corner then stands at the back
        ax.view_init(elev=22, azim=35)
        fig.colorbar(surf, ax=ax, shrink=0.6, label=system.output.name)
    else:
        ax = fig.add_subplot()
        cs = ax.contourf(a, b, z, levels=21, cmap="viridis")
        ax.contour(a, b, z, levels=11, colors="k", linewidths=0.4)
        fig.colorbar(cs, ax=ax, label=system.output.name)
    ax.set_xlabel(v0.name)
    ax.set_ylabel(v1.name)
    ax.set_title(title)
    return fig
