"""Plotly figures of the dashboard, built as plain dicts (no dash; plotly.js draws them in the page).

Arrays go to the page as typed arrays (``{"dtype": "f8", "bdata": base64}``): exact float64,
a third of the JSON size, and read back in the browser as the very numbers plotted. Each
plotted signal is its SI value times the display scale in :data:`SCALES` (e.g. x in mm =
x [m] · 1e3), and each trace carries ``meta = {"signal", "run", "scale"}`` so a test can undo
that scale exactly. No figure computes physics: the values are the run's signals, the
limits are the plant model's declared operating limits, the band is the controller's
boundary layer, the fuzzy maps are the systems' own ``evaluate``.
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from typing import Any

import numpy as np

from ehservo.analysis.metrics import METRICS
from ehservo.dashboard.runs import RunView, control_parts
from ehservo.fuzzy.plotting import _curve
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.study.table import BatchTable

__all__ = ["MC_METRICS", "SCALES", "fuzzy_membership_figure", "fuzzy_surface_figure", "mc_figure",
           "signals_figure", "typed_array"]

#: Display scale and unit of each plotted signal (value shown = SI value · scale).
SCALES: dict[str, tuple[float, str]] = {
    "x": (1e3, "mm"), "x_ref": (1e3, "mm"), "e1": (1e6, "µm"), "u": (1.0, "V"), "u_cmd": (1.0, "V"),
    "S": (1.0, "m/s²"), "x_v": (1e3, "mm"), "p_L": (1e-6, "MPa"),
}
#: Monte Carlo histograms: the metrics (lengths [m] shown in µm, or in mm where a run reaches 1 mm).
MC_METRICS: tuple[str, ...] = ("rms_e1", "max_abs_e1", "ss_max_abs_e1", "max_abs_S")
#: A limit line is drawn where the signal comes within this fraction of the limit
#: (a ±10 V line would squash a ±2 V control signal into a sliver); every run that reaches
#: a limit is also flagged by its diagnostics, in the banner above the plots.
LIMIT_SHOWN_FROM = 0.8
#: Colours of pinned runs (the current run uses the panel's own colours).
PIN_COLOURS = ("#ff7f0e", "#7f7f7f", "#17becf", "#bcbd22", "#393b79", "#8c6d31")
#: Colours of the laws' parts of u (u itself is black), apart from the pins'.
PART_COLOURS = ("#9467bd", "#2ca02c", "#e377c2", "#8c564b", "#d62728")
#: Grid points per axis of the fuzzy map (as ``ehservo fuzzy surface``'s default).
SURFACE_N = 41

#: The six panels: (title, unit of the y axis, primary signal); row-major on a 3 × 2 grid.
PANELS = (
    ("position x and reference x_ref", "mm", "x"),
    ("tracking error e1 = x − x_ref", "µm", "e1"),
    ("control u and its parts", "V", "u"),
    ("sliding variable S and the boundary layer ±φ", "m/s²", "S"),
    ("valve opening x_v", "mm", "x_v"),
    ("load pressure p_L", "MPa", "p_L"),
)
_GAP_X = 0.07
_GAP_Y = 0.09


def typed_array(values: Any) -> dict[str, str]:
    """A float64 array as plotly.js's typed-array form (exact, compact)."""
    a = np.ascontiguousarray(np.asarray(values, dtype="<f8"))
    return {"dtype": "f8", "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def _axes(rows: int, cols: int, titles: Sequence[str], ylabels: Sequence[str], xlabel: str) -> dict[str, Any]:
    """Layout axes of a rows × cols grid sharing the x axis, with a title above each panel."""
    layout: dict[str, Any] = {"annotations": []}
    w = (1.0 - _GAP_X * (cols - 1)) / cols
    h = (1.0 - _GAP_Y * (rows - 1)) / rows
    for k in range(rows * cols):
        r, c = divmod(k, cols)
        n = "" if k == 0 else str(k + 1)
        x0 = c * (w + _GAP_X)
        y1 = 1.0 - r * (h + _GAP_Y)
        # axis types given: plotly.js would otherwise scan every value to guess (dates? categories?)
        layout[f"xaxis{n}"] = {"domain": [x0, x0 + w], "anchor": f"y{n}", "matches": "x" if k else None,
                               "title": {"text": xlabel} if r == rows - 1 else None, "showgrid": True,
                               "type": "linear"}
        layout[f"yaxis{n}"] = {"domain": [y1 - h, y1], "anchor": f"x{n}", "title": {"text": ylabels[k]},
                               "type": "linear"}
        layout["annotations"].append({"text": f"<b>{titles[k]}</b>", "xref": "paper", "yref": "paper",
                                      "x": x0 + w / 2, "y": y1 + 0.01, "xanchor": "center", "yanchor": "bottom",
                                      "showarrow": False, "font": {"size": 12}})
    return layout


def _trace(view: RunView, name: str, panel: int, run: str, label: str, scale: float | None = None,
           **style: Any) -> dict[str, Any]:
    scale = SCALES.get(name, (1.0, view.result.units[name]))[0] if scale is None else scale
    n = "" if panel == 0 else str(panel + 1)
    return {"type": "scatter", "mode": "lines", "x": typed_array(view.result.t),
            "y": typed_array(view.result[name] * scale), "name": label, "xaxis": f"x{n}", "yaxis": f"y{n}",
            "meta": {"signal": name, "run": run, "scale": scale}, "hovertemplate": "%{y:.4g}<extra>" + label
            + "</extra>", **style}


def _hline(panel: int, y: float, text: str) -> dict[str, Any]:
    n = "" if panel == 0 else str(panel + 1)
    return {"type": "line", "xref": f"x{n} domain", "x0": 0, "x1": 1, "yref": f"y{n}", "y0": y, "y1": y,
            "line": {"color": "#c00", "width": 1, "dash": "dash"},
            "label": {"text": text, "textposition": "end", "font": {"size": 10, "color": "#c00"}}}


def _limits(view: RunView) -> list[dict[str, Any]]:
    """Dashed lines at the end stops, the input saturation, the spool travel and the supply pressure,
    where the run comes near them (every run that hits one is also flagged by its diagnostics)."""
    lim = view.context.limits
    r = view.result
    shapes: list[dict[str, Any]] = []

    def near(name: str, limit: float) -> bool:
        return name in r and r[name].size > 0 and float(np.max(np.abs(r[name]))) >= LIMIT_SHOWN_FROM * abs(limit)

    if near("x", max(abs(lim.x_min), abs(lim.x_max))):
        shapes += [_hline(0, lim.x_max * 1e3, "end stop"), _hline(0, lim.x_min * 1e3, "end stop")]
    if near("u", lim.u_max):
        shapes += [_hline(2, lim.u_max, "u_max"), _hline(2, -lim.u_max, "−u_max")]
    if near("x_v", lim.xv_max):
        shapes += [_hline(4, lim.xv_max * 1e3, "travel"), _hline(4, -lim.xv_max * 1e3, "travel")]
    P_s = _supply_pressure(view)
    if P_s is not None and near("p_L", P_s):
        shapes += [_hline(5, P_s * 1e-6, "P_s"), _hline(5, -P_s * 1e-6, "−P_s")]
    return shapes


def _supply_pressure(view: RunView) -> float | None:
    params = view.scenario.plant
    return float(params["P_s"]) if "P_s" in params.symbols() else None


def signals_figure(view: RunView, pins: Sequence[tuple[str, RunView]] = ()) -> dict[str, Any]:
    """The six panels of one run, with pinned runs drawn dotted over it."""
    # a diverged run's last values may be ±1e308 or inf: scaled for display they overflow to inf, which
    # plotly leaves out; numpy's warning about it would only fill the server's log
    with np.errstate(over="ignore", invalid="ignore"):
        return _signals_figure(view, pins)


def _signals_figure(view: RunView, pins: Sequence[tuple[str, RunView]]) -> dict[str, Any]:
    r = view.result
    # e1 in µm while it stays below a millimetre (the paper's runs), in mm when a run loses track
    e1_scale, e1_unit = (1e3, "mm") if "e1" in r and r["e1"].size and np.max(np.abs(r["e1"])) >= 1e-3 else (
        SCALES["e1"])
    units = [e1_unit if p[2] == "e1" else p[1] for p in PANELS]
    layout = _axes(3, 2, [p[0] for p in PANELS], units, "t [s]")
    scales = {"e1": e1_scale}
    data: list[dict[str, Any]] = []
    if "x_ref" in r:
        data.append(_trace(view, "x_ref", 0, "current", "x_ref", line={"color": "black", "dash": "dash",
                                                                          "width": 1.2}))
    colours = {"x": "#1f77b4", "e1": "#d62728", "u": "black", "S": "#9467bd", "x_v": "#2ca02c", "p_L": "#8c564b"}
    for k, (_, _, name) in enumerate(PANELS):
        if name in r:
            data.append(_trace(view, name, k, "current", name, scales.get(name),
                               line={"color": colours[name], "width": 1.6}))
        if name == "u" and "u_cmd" in r and "u" in r and bool(np.any(r["u_cmd"] != r["u"])):
            data.append(_trace(view, "u_cmd", k, "current", "u_cmd (before saturation)",
                               line={"color": "#7f7f7f", "width": 1.0, "dash": "dot"}))
        if name == "u":
            for j, part in enumerate(control_parts(r)):
                if part not in SCALES:
                    data.append(_trace(view, part, k, "current", part,
                                       line={"color": PART_COLOURS[j % len(PART_COLOURS)], "width": 1.1}))
    for i, (label, pin) in enumerate(pins):
        colour = PIN_COLOURS[i % len(PIN_COLOURS)]
        first = True
        for k, (_, _, name) in enumerate(PANELS):
            if name in pin.result:  # one legend entry per pinned run; a click hides all its traces
                data.append(_trace(pin, name, k, f"pin{i + 1}", f"#{i + 1} {label}", scales.get(name),
                                   legendgroup=f"pin{i}", showlegend=first,
                                   line={"color": colour, "width": 1.3, "dash": "dot"}))
                first = False
    shapes = _limits(view)
    phi = view.context.boundary_layer
    if phi is not None and "S" in r:
        shapes.append({"type": "rect", "xref": "x4 domain", "x0": 0, "x1": 1, "yref": "y4", "y0": -phi, "y1": phi,
                       "fillcolor": "rgba(148,103,189,0.18)", "line": {"width": 0}, "layer": "below"})
    layout.update({
        "shapes": shapes, "height": 800, "margin": {"l": 60, "r": 20, "t": 70, "b": 50},
        "legend": {"orientation": "h", "y": 1.045, "yanchor": "bottom", "x": 0, "font": {"size": 11}},
        "uirevision": "keep",  # zoom and hidden traces survive a re-run
        "template": "plotly_white", "hovermode": "x unified",
    })
    return {"data": data, "layout": layout}


def _display(values: np.ndarray, unit: str) -> tuple[float, str]:
    """(scale, unit) to show values of an SI unit: a length in µm, or mm once a value reaches 1 mm."""
    if unit != "m":
        return 1.0, unit.replace("^2", "²")
    big = values.size > 0 and float(np.max(np.abs(values))) >= 1e-3
    return (1e3, "mm") if big else (1e6, "µm")


def mc_figure(table: BatchTable) -> dict[str, Any]:
    """Histograms of the Monte Carlo's metrics over its completed runs (same rows as ``table.csv``)."""
    completed = table["status"] == "completed"
    present = [m for m in MC_METRICS if m in table]
    columns = []
    for name in present:
        values = table[name][completed]
        values = values[np.isfinite(values)]
        columns.append((name, values, *_display(values, METRICS[name].unit)))
    titles = [f"{name} [{unit}]" for name, _, _, unit in columns]
    layout = _axes(1, len(present), titles, ["runs"] + [""] * (len(present) - 1), "")
    for k in range(len(present)):
        layout[f"xaxis{'' if k == 0 else k + 1}"]["matches"] = None
    data = []
    for k, (name, values, scale, unit) in enumerate(columns):
        n = "" if k == 0 else str(k + 1)
        data.append({"type": "histogram", "x": typed_array(values * scale), "name": name, "xaxis": f"x{n}",
                     "yaxis": f"y{n}", "meta": {"metric": name, "scale": scale, "unit": unit},
                     "marker": {"color": "#1f77b4"}, "showlegend": False,
                     "hovertemplate": f"%{{x}} {unit}: %{{y}} runs<extra>{METRICS[name].doc}</extra>"})
    layout.update({"height": 300, "margin": {"l": 50, "r": 20, "t": 40, "b": 40}, "template": "plotly_white",
                   "bargap": 0.05})
    return {"data": data, "layout": layout}


def fuzzy_surface_figure(law: str, system: MamdaniSystem, n: int = SURFACE_N) -> dict[str, Any]:
    """The input-output map of a two-input system as a 3-D surface (paper Fig. 4), normalised units."""
    v0, v1 = system.input_list
    g0 = np.linspace(v0.lo, v0.hi, n)
    g1 = np.linspace(v1.lo, v1.hi, n)
    a, b = np.meshgrid(g0, g1, indexing="ij")
    z = system.evaluate(a, b)
    trace = {"type": "surface", "x": g0.tolist(), "y": g1.tolist(), "z": z.T.tolist(), "colorscale": "Viridis",
             "colorbar": {"title": {"text": system.output.name}}, "name": law}
    scene = {"xaxis": {"title": {"text": v0.name}}, "yaxis": {"title": {"text": v1.name}},
             "zaxis": {"title": {"text": system.output.name}}, "camera": {"eye": {"x": 1.7, "y": 1.5, "z": 1.0}}}
    return {"data": [trace], "layout": {"scene": scene, "height": 460, "margin": {"l": 10, "r": 10, "t": 30, "b": 10},
                                        "uirevision": law}}


def fuzzy_membership_figure(law: str, system: MamdaniSystem) -> dict[str, Any]:
    """The membership functions of every input and of the output (paper Fig. 3)."""
    variables = [*system.input_list, system.output]
    roles = [f"input {k + 1}: {v.name}" for k, v in enumerate(system.input_list)] + [f"output: {system.output.name}"]
    layout = _axes(1, len(variables), roles, ["membership μ"] + [""] * (len(variables) - 1), "")
    data = []
    for k, var in enumerate(variables):
        layout[f"xaxis{'' if k == 0 else k + 1}"].update({"matches": None, "title": {"text": var.name}})
        layout[f"yaxis{'' if k == 0 else k + 1}"]["range"] = [-0.02, 1.1]
        n = "" if k == 0 else str(k + 1)
        for name in var.term_names:
            x, m = _curve(var, name)
            data.append({"type": "scatter", "mode": "lines", "x": x.tolist(), "y": m.tolist(), "name": name,
                         "xaxis": f"x{n}", "yaxis": f"y{n}", "showlegend": False,
                         "hovertemplate": f"{name}: μ=%{{y:.3f}}<extra></extra>"})
            peak = float(x[int(np.argmax(m))])
            layout["annotations"].append({"text": name, "x": peak, "y": 1.04, "xref": f"x{n}", "yref": f"y{n}",
                                          "showarrow": False, "font": {"size": 10}})
    layout.update({"height": 300, "margin": {"l": 50, "r": 20, "t": 40, "b": 40}, "template": "plotly_white"})
    return {"data": data, "layout": layout}
