"""The page: a parameter panel on the left, the run's plots with its status and diagnostics on the right.

Component ids are constants here (the callbacks and the browser tests use them). Each
control is a pair of components with the same ``key``, the override key with its dots
written as slashes (:func:`dom_key`: ``plant/m``; dash 2 cannot route an id value
with a dot in it): a slider ``{"type": SLIDER, "key": ...}`` and the value itself
``{"type": VALUE, "key": ...}`` (a text box read like ``--set``, a menu or a switch).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from dash import dcc, html

from ehservo.dashboard.choices import AUTO, controller_choices, estimator_choices, profile_choices
from ehservo.dashboard.controls import (
    SECTION_CONTROLLER,
    SECTION_DESIGN,
    SECTION_GAINS,
    SECTION_PLANT,
    SECTION_SIM,
    Control,
)
from ehservo.dashboard.model import Model

VALUE = "value"
SLIDER = "slider"

SCENARIO = "scenario"
CONTROLLER = "controller"
#: the import-path box beside the controller menu (only with ``ehservo dashboard --allow-imports``)
CONTROLLER_PATH = "controller-path"
#: the rig's measurement chain (a shipped profile) and the estimator the controller runs
SENSING_PROFILE = "sensing-profile"
ESTIMATOR = "estimator"
#: the profile-file box beside the sensing menu (only with ``ehservo dashboard --allow-files DIR``)
SENSING_PATH = "sensing-path"
#: the line under the status: what the controller measures and which estimator runs
SENSING_LINE = "sensing"
DESCRIPTION = "description"
PANEL = "panel"
SLIDER_SPECS = "slider-specs"
SETTINGS = "settings"
PINS = "pins"
ALERT = "alert"
STATUS = "status"
DESIGN_RULE = "design-rule"
DIAGNOSTICS = "diagnostics"
METRICS = "metrics"
SIGNALS = "signals"
TIMING = "timing"
COMMAND = "command"
PIN = "pin"
CLEAR_PINS = "clear-pins"
PIN_LIST = "pin-list"
EXPORT_TOML = "export-toml"
EXPORT_CSV = "export-csv"
DOWNLOAD_TOML = "download-toml"
DOWNLOAD_CSV = "download-csv"
EXPORT_ALERT = "export-alert"
TOML_TEXT = "toml-text"
MC_N = "mc-n"
MC_SEED = "mc-seed"
MC_DELTA = "mc-uncertainty"
MC_VARY = "mc-vary"
MC_START = "mc-start"
MC_JOB = "mc-job"
MC_POLL = "mc-poll"
MC_PROGRESS = "mc-progress"
MC_PROGRESS_TEXT = "mc-progress-text"
MC_ALERT = "mc-alert"
MC_SUMMARY = "mc-summary"
MC_HIST = "mc-hist"
MC_COMMAND = "mc-command"
FUZZY = "fuzzy"
FUZZY_TRIGGER = "fuzzy-trigger"
TABS = "tabs"

#: Poll period of a running Monte Carlo [ms]: the bar moves smoothly without loading the server.
MC_POLL_MS = 300
#: The tabs' own style (dcc's default is a 50 px high tab): one line of text, so the plots keep the height.
TAB_STYLE = {"padding": "4px 12px", "lineHeight": "20px"}
#: Defaults of the Monte Carlo form (a quick look; the CLI is for the 10 000-run study).
MC_DEFAULT_N = 50
MC_DEFAULT_SEED = 1

SECTION_TITLES = {
    SECTION_GAINS: "Controller gains",
    SECTION_CONTROLLER: "Controller: sample time, estimator and sensors (controller.*, sensing.*)",
    SECTION_PLANT: "Plant — the SIMULATED plant (plant.*)",
    SECTION_DESIGN: "Design model — what the controller is DESIGNED on (design.*)",
    SECTION_SIM: "Simulation: duration, step, method (sim.*)",
}
SECTION_NOTES = {
    SECTION_PLANT: "Changes the plant only: the controller keeps its design (robustness).",
    SECTION_DESIGN: "Changes the model the controller's gains are computed from; the simulated plant stays.",
    SECTION_SIM: "The server limits the simulated time, integration steps (t_end/h) and logged rows of a run.",
}

CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif; margin: 0; color: #222;
       background: #f6f7f9; font-size: 13px; }
/* the page is one window high: the settings, the plots and the side cards each scroll on their own,
   so every plot panel is in view beside the settings (a 1280 x 720 window shows all of them) */
.app { display: flex; flex-direction: column; height: 100vh; min-height: 480px; }
.top { display: flex; align-items: center; gap: 16px; padding: 6px 14px; background: #1f3b57; color: white;
       flex: none; }
.top h1 { font-size: 16px; margin: 0; font-weight: 600; white-space: nowrap; }
.top .muted { color: #c8d3df; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
.main { display: flex; gap: 10px; padding: 8px; flex: 1; min-height: 0; }
.left { width: 390px; flex: none; background: white; border: 1px solid #dde; border-radius: 6px; padding: 8px 10px;
        overflow-y: auto; box-sizing: border-box; }
.right { flex: 1; min-width: 0; min-height: 0; display: flex; flex-direction: column; }
.tabs-parent { flex: 1; min-height: 0; display: flex; flex-direction: column; }
.tab-bar { flex: none; }
.tab-content { flex: 1; min-height: 0; overflow-y: auto; padding-top: 6px; }
.response { height: 100%; display: flex; flex-direction: column; }
.response > * { flex: none; }
.response > .resp-row { flex: 1; min-height: 0; }
.row.resp-row { display: flex; gap: 8px; align-items: stretch; }
.resp-row .plots { display: flex; flex-direction: column; min-height: 0; }
.resp-row .plots > * { flex: 1; min-height: 0; }
.resp-row .side { overflow-y: auto; }
.field-label { font-weight: 600; margin: 6px 0 2px; display: block; }
details { border-top: 1px solid #e3e6ea; padding: 4px 0; }
summary { font-weight: 600; cursor: pointer; padding: 4px 0; }
.group { color: #667; font-size: 11px; text-transform: uppercase; margin: 6px 0 2px; letter-spacing: .04em; }
.note { color: #667; font-size: 11px; margin: 2px 0 6px; }
.ctl { display: grid; grid-template-columns: 112px 1fr 126px; gap: 6px; align-items: center; padding: 1px 0; }
.ctl .name { overflow: hidden; text-overflow: ellipsis; white-space: nowrap; }
.ctl input[type=text] { width: 120px; font-size: 12px; padding: 2px 4px; border: 1px solid #bbc; border-radius: 3px; }
.ctl .noslider { color: #99a; font-size: 11px; }
.ctl .rc-slider, .ctl .dash-slider-container { margin: 0; }
.alert { background: #fde8e8; border: 1px solid #e0a0a0; color: #8a1c1c; padding: 8px 10px; border-radius: 5px;
         margin-bottom: 8px; font-weight: 600; white-space: pre-wrap; }
.status { padding: 5px 10px; border-radius: 5px; font-weight: 600; margin-bottom: 5px; }
.status.clean { background: #e6f4ea; color: #14532d; border: 1px solid #9bd3ad; }
.status.info { background: #e8f0fb; color: #1c3d6e; border: 1px solid #a9c3ea; }
.status.warning { background: #fff4d6; color: #6b4b00; border: 1px solid #e9c46a; }
.status.diverged, .status.rejected { background: #fde8e8; color: #8a1c1c; border: 1px solid #e0a0a0; }
.card { background: white; border: 1px solid #dde; border-radius: 6px; padding: 8px 10px; margin-bottom: 8px; }
.row { display: flex; gap: 10px; align-items: flex-start; }
.plots { flex: 1; min-width: 0; background: white; border: 1px solid #dde; border-radius: 6px; }
.side { width: 270px; flex: none; }
.side h3, .card h3 { font-size: 13px; margin: 2px 0 6px; }
.diag { margin: 3px 0; padding: 3px 6px; border-left: 4px solid #aab; }
.diag.warning { border-color: #e0a100; background: #fffaf0; }
.diag.info { border-color: #6a9be0; background: #f5f8fd; }
table.metrics { border-collapse: collapse; width: 100%; font-size: 12px; }
table.metrics td { padding: 1px 4px; border-bottom: 1px solid #eef; }
table.metrics td.v { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.toolbar { display: flex; gap: 6px; align-items: center; flex-wrap: wrap; margin-bottom: 5px; }
button { font-size: 12px; padding: 3px 8px; border: 1px solid #889; border-radius: 4px; background: white;
         cursor: pointer; }
button:hover { background: #eef3f8; }
code, pre { font-size: 11px; background: #f1f3f5; padding: 2px 4px; border-radius: 3px; }
pre { white-space: pre-wrap; word-break: break-all; max-height: 300px; overflow: auto; }
.muted { color: #667; }
.mc-form { display: grid; grid-template-columns: auto 110px auto 110px auto 80px; gap: 6px; align-items: center; }
.mc-form input { width: 100px; }
progress { width: 300px; height: 14px; }
.big { font-size: 16px; font-weight: 700; }
"""

INDEX = """<!DOCTYPE html>
<html>
<head>{%metas%}<title>{%title%}</title>{%favicon%}{%css%}<style>""" + CSS + """</style></head>
<body>{%app_entry%}<footer>{%config%}{%scripts%}{%renderer%}</footer></body>
</html>"""


def dom_key(key: str) -> str:
    """The page's name of an override key (``plant.m`` -> ``plant/m``); :func:`override_key` reverses it."""
    return key.replace(".", "/")


def override_key(dom: str) -> str:
    return dom.replace("/", ".")


#: dash >= 4 draws a number box inside a slider; ours is beside it in the value's units (the slider
#: position of a log slider is log10 of the value, which would only confuse)
_NO_BOX: dict[str, Any] = {"allow_direct_input": False} if "allow_direct_input" in dcc.Slider()._prop_names else {}


def _tip(c: Control) -> str:
    info = c.info
    lines = [f"{c.key}: {info.doc}", f"allowed: {info.range_text()}" + ("" if info.unit == "-" else f" {info.unit}")]
    if info.source:
        lines.append(f"source: {info.source}")
    return "\n".join(lines)


def control_row(c: Control) -> html.Div:
    """One control: name [unit], slider (where it has a range), value."""
    name = html.Span(c.label, className="name", title=_tip(c))
    if c.kind == "bool":
        value: Any = dcc.Checklist(id={"type": VALUE, "key": dom_key(c.key)},
                                   options=[{"label": " on", "value": "on"}], value=["on"] if c.value else [],
                                   inline=True)
        return html.Div([name, html.Span(), value], className="ctl")
    if c.kind == "choice":
        value = dcc.Dropdown(id={"type": VALUE, "key": dom_key(c.key)}, options=list(c.info.choices or ()),
                             value=c.value, clearable=False, style={"fontSize": "12px"})
        return html.Div([name, value, html.Span()], className="ctl")
    if c.slider is not None:
        s = c.slider
        slider: Any = dcc.Slider(id={"type": SLIDER, "key": dom_key(c.key)}, min=s.lo, max=s.hi, step=s.step,
                                 value=s.to_position(c.value), marks=None, updatemode="mouseup", **_NO_BOX)
    else:
        slider = html.Span("type a value", className="noslider", title="no finite range to slide over")
    value = html.Span(dcc.Input(id={"type": VALUE, "key": dom_key(c.key)}, type="text", value=c.text(),
                                debounce=True, spellCheck=False), title=_tip(c))
    return html.Div([name, slider, value], className="ctl")


def param_panel(controls: Sequence[Control]) -> list[Any]:
    """The sections of controls, each grouped by its table (law, valve, cylinder, ...)."""
    out: list[Any] = []
    for section in (SECTION_GAINS, SECTION_CONTROLLER, SECTION_PLANT, SECTION_DESIGN, SECTION_SIM):
        rows: list[Any] = []
        if section in SECTION_NOTES:
            rows.append(html.Div(SECTION_NOTES[section], className="note"))
        group = None
        for c in controls:
            if c.section != section:
                continue
            if c.group != group:
                group = c.group
                rows.append(html.Div(group, className="group"))
            rows.append(control_row(c))
        out.append(html.Details([html.Summary(SECTION_TITLES[section]), *rows], open=section == SECTION_GAINS,
                                id=f"section-{section}"))
    return out


def slider_specs(controls: Sequence[Control]) -> dict[str, Any]:
    return {dom_key(c.key): c.slider.to_dict() for c in controls if c.slider is not None}


def page(model: Model) -> html.Div:
    sc = model.base(model.initial)
    controls = model.controls(model.initial, "", model.default_profile, AUTO)
    left = html.Div([
        html.Label("Scenario", className="field-label", htmlFor=SCENARIO),
        dcc.Dropdown(id=SCENARIO, options=model.scenarios, value=model.initial, clearable=False),
        html.Div(sc.description, id=DESCRIPTION, className="note"),
        html.Label("Controller (a composite of laws, or one law alone)", className="field-label",
                   htmlFor=CONTROLLER),
        dcc.Dropdown(id=CONTROLLER, options=[{"value": v, "label": t} for v, t in controller_choices(sc)], value="",
                     clearable=False),
        *([dcc.Input(id=CONTROLLER_PATH, type="text", debounce=True, spellCheck=False, style={"width": "100%"},
                     placeholder="or a law by import path: package.module:Class (Enter)")]
          if model.policy.allow_imports else []),
        html.Div([
            html.Div([html.Label("Sensing (what the rig measures)", className="field-label", htmlFor=SENSING_PROFILE),
                      dcc.Dropdown(id=SENSING_PROFILE, options=[{"value": v, "label": t} for v, t in profile_choices()],
                                   value=model.default_profile, clearable=False)], style={"flex": "1"}),
            html.Div([html.Label("Estimator", className="field-label", htmlFor=ESTIMATOR),
                      dcc.Dropdown(id=ESTIMATOR, options=[{"value": v, "label": t} for v, t in estimator_choices()],
                                   value=AUTO, clearable=False)], style={"flex": "1"}),
        ], className="row"),
        *([dcc.Input(id=SENSING_PATH, type="text", debounce=True, spellCheck=False, style={"width": "100%"},
                     placeholder="or a profile file inside the allowed directory: NAME.toml (Enter)")]
          if model.policy.files_dir is not None else []),
        html.Div("ideal = true x, v, a, p_L (the paper's assumption); rig = an industrial axis (position and "
                 "chamber pressures with noise, converters, one sample of delay). auto = the controller's own "
                 "estimator if it fits the profile, else one that does.", className="note"),
        html.Div("Hover a name for its meaning, range and source. Text boxes read values like --set "
                 "(3e3, 0.5); press Enter or leave the box to apply.", className="note"),
        html.Div(param_panel(controls), id=PANEL),
    ], className="left")

    # the plots take the height the banner and the toolbar leave (the CSS's flex column): the figure has
    # no height of its own, and plotly.js fills the box (responsive) as the window changes
    response = html.Div([
        html.Div(id=ALERT, className="alert", role="alert", hidden=True),
        html.Div("starting…", id=STATUS, className="status info"),
        html.Div([
            html.Button("Pin this run", id=PIN), html.Button("Clear pins", id=CLEAR_PINS),
            html.Button("Export scenario TOML", id=EXPORT_TOML), html.Button("Export shown signals CSV",
                                                                              id=EXPORT_CSV),
            html.Span(id=TIMING, className="muted"),
        ], className="toolbar"),
        html.Div(id=EXPORT_ALERT, className="alert", role="alert", hidden=True),
        html.Div(id=PIN_LIST, className="note"),
        html.Div([
            html.Div(dcc.Graph(id=SIGNALS, config={"displaylogo": False, "responsive": True},
                               style={"height": "100%"}), className="plots"),
            html.Div([
                html.Div([html.H3("What runs"), html.Div(id=SENSING_LINE, className="note"),
                          html.Div(id=DESIGN_RULE, className="note")], className="card"),
                html.Div([html.H3("Diagnostics"), html.Div(id=DIAGNOSTICS)], className="card"),
                html.Div([html.H3("Metrics"), html.Div(id=METRICS)], className="card"),
                html.Div([html.H3("The same run from the command line"), html.Code(id=COMMAND)], className="card"),
                html.Details([html.Summary("Exported scenario TOML"), html.Pre(id=TOML_TEXT)], className="card"),
            ], className="side"),
        ], className="row resp-row"),
        dcc.Download(id=DOWNLOAD_TOML), dcc.Download(id=DOWNLOAD_CSV),
    ], className="response")

    montecarlo = html.Div([
        html.Div([
            html.H3("Monte Carlo of the current settings"),
            html.Div("Each run draws the coefficients a1, a2, a3, b of eq. (5) uniformly within ±δ and realises "
                     "them in the simulated plant (the controller keeps its design), or draws the parameters "
                     "of the vary lines instead; every run is on the sensing profile and estimator chosen on the "
                     "left; it runs in this server on one core.", className="note"),
            html.Div([
                html.Label("runs N", htmlFor=MC_N), dcc.Input(id=MC_N, type="text", value=str(MC_DEFAULT_N)),
                html.Label("seed", htmlFor=MC_SEED), dcc.Input(id=MC_SEED, type="text", value=str(MC_DEFAULT_SEED)),
                html.Label("uncertainty δ", htmlFor=MC_DELTA), dcc.Input(id=MC_DELTA, type="text", value="0.5"),
            ], className="mc-form"),
            html.Label("vary (optional, one per line: KEY=uniform:LO:HI, normal:MEAN:STD, lognormal:MEDIAN:SIGMA, "
                       "choice:A,B)", className="field-label", htmlFor=MC_VARY),
            dcc.Textarea(id=MC_VARY, value="", style={"width": "100%", "height": "48px"},
                         placeholder="e.g. plant.m=uniform:20:30"),
            html.Div([html.Button("Run Monte Carlo", id=MC_START),
                      html.Progress(id=MC_PROGRESS, value="0", max="1"),
                      html.Span(id=MC_PROGRESS_TEXT, className="muted")], className="toolbar"),
            html.Div(id=MC_ALERT, className="alert", role="alert", hidden=True),
            html.Div(id=MC_SUMMARY),
            html.Code(id=MC_COMMAND),
        ], className="card"),
        html.Div(dcc.Graph(id=MC_HIST, config={"displaylogo": False}), className="card"),
        dcc.Store(id=MC_JOB), dcc.Interval(id=MC_POLL, interval=MC_POLL_MS, disabled=True),
    ])

    right = html.Div(dcc.Tabs(id=TABS, value="response", children=[
        dcc.Tab(label="Response", value="response", children=response, style=TAB_STYLE, selected_style=TAB_STYLE),
        dcc.Tab(label="Monte Carlo", value="montecarlo", children=montecarlo, style=TAB_STYLE,
                selected_style=TAB_STYLE),
        dcc.Tab(label="Fuzzy map", value="fuzzy", children=html.Div(id=FUZZY), style=TAB_STYLE,
                selected_style=TAB_STYLE),
    ], className="tab-bar", parent_className="tabs-parent", content_className="tab-content"), className="right")

    return html.Div([
        html.Div([html.H1("ehservo design dashboard"),
                  html.Span("electro-hydraulic servo: SMC + fuzzy PI (Mihajlov et al. 2002) and more",
                            className="muted")], className="top"),
        html.Div([left, right], className="main"),
        dcc.Store(id=SLIDER_SPECS, data=slider_specs(controls)),
        dcc.Store(id=SETTINGS), dcc.Store(id=PINS, data=[]), dcc.Store(id=FUZZY_TRIGGER),
    ], className="app")
