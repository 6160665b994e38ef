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

__all__ = ["MC_METRICS", "PANELS", "SCALES", "U_MARGIN", "fuzzy_membership_figure", "fuzzy_surface_figure",
           "mc_figure", "shown_panels", "signals_figure", "typed_array", "u_range"]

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

#: The panels: (signal, title, unit of the y axis) in page order, row-major on a grid of
#: :data:`PANEL_COLUMNS` columns. A panel is drawn only where the run logs its signal (a PID logs
#: no S): an empty axis would say nothing and take the room of one that does.
PANELS = (
    ("x", "position x and reference x_ref", "mm"),
    ("e1", "tracking error e1 = x − x_ref", "µm"),
    ("u", "control u", "V"),
    ("S", "sliding variable S, boundary layer ±φ", "m/s²"),
    ("x_v", "valve opening x_v", "mm"),
    ("p_L", "load pressure p_L", "MPa"),
)
#: Two columns: six panels in three rows fit beside the settings at 1280 px wide.
PANEL_COLUMNS = 2
#: The u axis ends at most this fraction beyond ±u_max: the applied u is within ±u_max, and u_cmd
#: beyond that is the saturation the banner reports (a note in the panel names its peak).
U_MARGIN = 0.1
#: Room above and below the plotted u, as a fraction of its span (the curve does not touch the frame).
U_PAD = 0.05
#: Traces the panel title names need no legend entry: the legend keeps to what a title cannot say
#: (x_ref dashed, u_cmd dotted, the laws' parts, the pins), one row above the panels.
_TITLED = frozenset({"x", "e1", "u", "S", "x_v", "p_L"})
#: The top margin [px] holds the first row's panel titles and the legend's rows, each row as wide as
#: the figure beside the settings at a 1280 px window (an estimate: the server does not know the width;
#: a legend entry is its symbol and its text)
TITLE_PX = 28
LEGEND_ROW_PX = 18
LEGEND_WIDTH_PX = 540
LEGEND_SYMBOL_PX = 46
LEGEND_CHAR_PX = 6
#: Right margin [px]: room for plotly's tool bar, upright, beside the panels
RIGHT_MARGIN_PX = 34
_GAP_X = 0.09
_GAP_Y = 0.1


def typed_array(values: Any) -> dict[str, str]:
    """A float64 array as plotly.js's typed-array form (exact, compact)."""
    a = np.ascontiguousarray(np.asarray(values, dtype="<f8"))
    return {"dtype": "f8", "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def _axes(rows: int, cols: int, titles: Sequence[str], ylabels: Sequence[str], xlabel: str) -> dict[str, Any]:
    """Layout axes of a grid of ``len(titles)`` panels (row-major, at most rows × cols) sharing the x axis,
    with a title above each panel; the x axis is labelled under the lowest panel of each column."""
    layout: dict[str, Any] = {"annotations": []}
    n_panels = len(titles)
    w = (1.0 - _GAP_X * (cols - 1)) / cols
    h = (1.0 - _GAP_Y * (rows - 1)) / rows
    for k in range(n_panels):
        r, c = divmod(k, cols)
        n = "" if k == 0 else str(k + 1)
        x0 = c * (w + _GAP_X)
        y1 = 1.0 - r * (h + _GAP_Y)
        lowest = k + cols >= n_panels  # no panel below it: its x axis carries the labels
        # axis types given: plotly.js would otherwise scan every value to guess (dates? categories?)
        layout[f"xaxis{n}"] = {"domain": [x0, x0 + w], "anchor": f"y{n}", "matches": "x" if k else None,
                               "title": {"text": xlabel} if lowest and xlabel else None, "showgrid": True,
                               "showticklabels": lowest, "type": "linear"}
        layout[f"yaxis{n}"] = {"domain": [y1 - h, y1], "anchor": f"x{n}", "title": {"text": ylabels[k]},
                               "type": "linear"}
        layout["annotations"].append({"text": f"<b>{titles[k]}</b>", "xref": "paper", "yref": "paper",
                                      "x": x0 + w / 2, "y": y1 + 0.005, "xanchor": "center", "yanchor": "bottom",
                                      "showarrow": False, "font": {"size": 12}})
    return layout


def _suffix(axis: int) -> str:
    """Plotly's name suffix of axis number ``axis`` (0-based): ``""``, ``"2"``, ..."""
    return "" if axis == 0 else str(axis + 1)


def _trace(view: RunView, name: str, panel: int, run: str, label: str, scale: float | None = None,
           yaxis: int | None = None, **style: Any) -> dict[str, Any]:
    scale = SCALES.get(name, (1.0, view.result.units[name]))[0] if scale is None else scale
    return {"type": "scatter", "mode": "lines", "x": typed_array(view.result.t),
            "y": typed_array(view.result[name] * scale), "name": label, "xaxis": f"x{_suffix(panel)}",
            "yaxis": f"y{_suffix(panel if yaxis is None else yaxis)}",
            "meta": {"signal": name, "run": run, "scale": scale}, "hovertemplate": "%{y:.4g}<extra>" + label
            + "</extra>", **style}


def _hline(panel: int, y: float, text: str) -> dict[str, Any]:
    n = _suffix(panel)
    return {"type": "line", "xref": f"x{n} domain", "x0": 0, "x1": 1, "yref": f"y{n}", "y0": y, "y1": y,
            "line": {"color": "#c00", "width": 1, "dash": "dash"},
            "label": {"text": text, "textposition": "end", "font": {"size": 10, "color": "#c00"}}}


def _legend_rows(data: Sequence[dict[str, Any]]) -> int:
    """How many rows the legend of these traces takes (at least one, for the top margin)."""
    width = sum(LEGEND_SYMBOL_PX + LEGEND_CHAR_PX * len(t["name"]) for t in data if t.get("showlegend", True))
    return max(1, -(-width // LEGEND_WIDTH_PX))


def _note(panel: int, text: str) -> dict[str, Any]:
    """A small note in a panel's lower left corner (over the curves, on a light background)."""
    n = _suffix(panel)
    return {"text": text, "xref": f"x{n} domain", "yref": f"y{n} domain", "x": 0.01, "y": 0.02, "xanchor": "left",
            "yanchor": "bottom", "showarrow": False, "font": {"size": 10, "color": "#555"},
            "bgcolor": "rgba(255,255,255,0.8)"}


def _limits(view: RunView, where: dict[str, int]) -> list[dict[str, Any]]:
    """Dashed lines at the end stops, the input saturation, the spool travel and the supply pressure,
    where the run comes near them (every run that hits one is also flagged by its diagnostics);
    ``where``: the panel of each shown signal."""
    lim = view.context.limits
    r = view.result
    shapes: list[dict[str, Any]] = []

    def near(name: str, limit: float) -> bool:
        return (name in where and r[name].size > 0
                and float(np.max(np.abs(r[name]))) >= LIMIT_SHOWN_FROM * abs(limit))

    if near("x", max(abs(lim.x_min), abs(lim.x_max))):
        shapes += [_hline(where["x"], lim.x_max * 1e3, "end stop"), _hline(where["x"], lim.x_min * 1e3, "end stop")]
    if near("u", lim.u_max):
        shapes += [_hline(where["u"], lim.u_max, "u_max"), _hline(where["u"], -lim.u_max, "−u_max")]
    if near("x_v", lim.xv_max):
        shapes += [_hline(where["x_v"], lim.xv_max * 1e3, "travel"), _hline(where["x_v"], -lim.xv_max * 1e3, "travel")]
    P_s = _supply_pressure(view)
    if P_s is not None and near("p_L", P_s):
        shapes += [_hline(where["p_L"], P_s * 1e-6, "P_s"), _hline(where["p_L"], -P_s * 1e-6, "−P_s")]
    return shapes


def _supply_pressure(view: RunView) -> float | None:
    params = view.scenario.plant
    return float(params["P_s"]) if "P_s" in params.symbols() else None


def shown_panels(view: RunView) -> list[str]:
    """The signals of the panels drawn for a run: those of :data:`PANELS` it logs, in page order."""
    r = view.result
    return [name for name, _, _ in PANELS if name in r and r[name].size > 0]


def _peak(values: np.ndarray) -> float:
    """Largest finite |value| (0 for none): a diverged run's inf and NaN say nothing about a scale."""
    finite = values[np.isfinite(values)]
    return float(np.max(np.abs(finite))) if finite.size else 0.0


def u_range(view: RunView, pins: Sequence[RunView] = ()) -> list[float] | None:
    """The u axis: the span of the applied u and of u_cmd (the current run's and the pins' u), clipped to
    ±u_max·(1 + :data:`U_MARGIN`); None where no u has a finite value (plotly then scales itself).

    The laws' parts of u are not in it: an SMC's equivalent control and switching term may be
    thousands of volts before the amplifier saturates, which would squash the applied u to a line.
    """
    bound = max([view.context.limits.u_max, *(p.context.limits.u_max for p in pins)]) * (1.0 + U_MARGIN)
    arrays = [view.result[n] for n in ("u", "u_cmd") if n in view.result]
    arrays += [p.result["u"] for p in pins if "u" in p.result]
    finite = [a[np.isfinite(a)] for a in arrays]
    finite = [a for a in finite if a.size]
    if not finite:
        return None
    lo = max(min(float(np.min(a)) for a in finite), -bound)
    hi = min(max(float(np.max(a)) for a in finite), bound)
    pad = U_PAD * max(hi - lo, abs(hi), abs(lo), np.finfo(float).tiny)
    return [max(lo - pad, -bound), min(hi + pad, bound)]


def signals_figure(view: RunView, pins: Sequence[tuple[str, RunView]] = ()) -> dict[str, Any]:
    """The panels of one run (:func:`shown_panels`), with pinned runs drawn dotted over it."""
    # a diverged run's last values may be ±1e308 or inf: scaled for display they overflow to inf, which
    # plotly leaves out; numpy's warning about it would only fill the server's log
    with np.errstate(over="ignore", invalid="ignore"):
        return _signals_figure(view, pins)


def _signals_figure(view: RunView, pins: Sequence[tuple[str, RunView]]) -> dict[str, Any]:
    r = view.result
    names = shown_panels(view)
    where = {name: k for k, name in enumerate(names)}
    meta = {name: (title, unit) for name, title, unit in PANELS}
    # e1 in µm while it stays below a millimetre (the paper's runs), in mm when a run loses track
    e1_scale, e1_unit = (1e3, "mm") if "e1" in where and _peak(r["e1"]) >= 1e-3 else SCALES["e1"]
    scales = {"e1": e1_scale}
    parts = [p for p in control_parts(r) if p not in SCALES]
    u_axis = u_range(view, [p for _, p in pins])
    # the parts on the u axis where they fit in it, else on an axis of their own on the right of the panel
    parts_apart = "u" in where and u_axis is not None and any(
        _peak(r[p]) > max(abs(u_axis[0]), abs(u_axis[1])) for p in parts)
    titles = [meta[n][0] for n in names]
    if "u" in where:
        titles[where["u"]] = ("control u, u_cmd; parts of u: right axis" if parts_apart else
                              "control u, u_cmd and the laws' parts of u" if parts else "control u, u_cmd")
    units = [e1_unit if n == "e1" else meta[n][1] for n in names]
    rows = -(-len(names) // PANEL_COLUMNS)
    layout = _axes(rows, PANEL_COLUMNS, titles, units, "t [s]")
    data: list[dict[str, Any]] = []
    colours = {"x": "#1f77b4", "e1": "#d62728", "u": "black", "S": "#9467bd", "x_v": "#2ca02c", "p_L": "#8c564b"}
    for name in names:
        k = where[name]
        if name == "x" and "x_ref" in r:
            data.append(_trace(view, "x_ref", k, "current", "x_ref", line={"color": "black", "dash": "dash",
                                                                              "width": 1.2}))
        data.append(_trace(view, name, k, "current", name, scales.get(name), showlegend=name not in _TITLED,
                           line={"color": colours[name], "width": 1.6}))
        if name != "u":
            continue
        if "u_cmd" in r and bool(np.any(r["u_cmd"] != r["u"])):
            # u_cmd differs from u by the converter's quantisation on a rig, and by the saturation
            peak = _peak(r["u_cmd"])
            off = u_axis is not None and peak > max(abs(u_axis[0]), abs(u_axis[1]))
            data.append(_trace(view, "u_cmd", k, "current", "u_cmd",
                               line={"color": "#7f7f7f", "width": 1.0, "dash": "dot"}))
            if off:  # a note in the panel, not in the legend: a long legend entry takes a row of its own
                layout["annotations"].append(_note(k, f"u_cmd beyond the axis: peak {peak:.4g} V"))
        own = len(names) if parts_apart else None  # the parts' axis: the one after the panels' axes
        for j, part in enumerate(parts):
            data.append(_trace(view, part, k, "current", part, yaxis=own,
                               line={"color": PART_COLOURS[j % len(PART_COLOURS)], "width": 1.1}))
        if u_axis is not None:
            layout[f"yaxis{_suffix(k)}"].update({"range": u_axis, "autorange": False})
        if parts_apart:
            # tick labels inside the panel: outside they would sit on the next column's axis labels
            layout[f"yaxis{_suffix(len(names))}"] = {
                "overlaying": f"y{_suffix(k)}", "anchor": f"x{_suffix(k)}", "side": "right", "type": "linear",
                "showgrid": False, "zeroline": False, "ticklabelposition": "inside",
                "tickfont": {"color": PART_COLOURS[0], "size": 10}}
    for i, (label, pin) in enumerate(pins):
        colour = PIN_COLOURS[i % len(PIN_COLOURS)]
        first = True
        for name in names:
            if name in pin.result:  # one legend entry per pinned run; a click hides all its traces
                data.append(_trace(pin, name, where[name], f"pin{i + 1}", f"#{i + 1} {label}", scales.get(name),
                                   legendgroup=f"pin{i}", showlegend=first,
                                   line={"color": colour, "width": 1.3, "dash": "dot"}))
                first = False
    shapes = _limits(view, where)
    phi = view.context.boundary_layer
    if phi is not None and "S" in where:
        n = _suffix(where["S"])
        shapes.append({"type": "rect", "xref": f"x{n} domain", "x0": 0, "x1": 1, "yref": f"y{n}", "y0": -phi,
                       "y1": phi, "fillcolor": "rgba(148,103,189,0.18)", "line": {"width": 0}, "layer": "below"})
    layout.update({
        # no height: the figure fills the page's plot area, which takes the window's height
        "shapes": shapes, "autosize": True,
        "margin": {"l": 56, "r": RIGHT_MARGIN_PX, "t": TITLE_PX + LEGEND_ROW_PX * _legend_rows(data), "b": 36},
        "modebar": {"orientation": "v"},  # in the right margin: across the top it would cover the legend
        # the legend in the top margin, above the panels' titles: never over a curve
        "legend": {"orientation": "h", "yref": "container", "y": 1.0, "yanchor": "top", "xref": "container", "x": 0,
                   "font": {"size": 10}},
        "uirevision": "keep",  # zoom and hidden traces survive a re-run
        "template": "plotly_white", "hovermode": "x unified", "font": {"size": 11},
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
