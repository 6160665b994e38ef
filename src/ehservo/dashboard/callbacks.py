"""What the page does, as plain functions (tested without a browser), and their wiring to the page.

Every callback runs inside :func:`_guarded`: an :class:`~ehservo.errors.EhservoError` (a
rejected value: its message names the key and the allowed range) becomes the text of a
visible alert, and any other exception becomes a one-line "internal error" alert with the
traceback in the server's log — never a traceback in the page or a broken page. Every
message goes through :func:`~ehservo.dashboard.security.one_line`: one line, no filesystem path.

Everything a callback receives is the browser's, so untrusted: the settings records the
page keeps (current run, pins) are rebuilt by :meth:`Model.from_page` before they are used,
and the number of pins is checked against the server's limit before anything runs.
"""

from __future__ import annotations

import functools
import math
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import dash
from dash import ALL, MATCH, Input, Output, State, ctx, html

from ehservo.analysis.metrics import METRICS
from ehservo.dashboard import figures
from ehservo.dashboard import layout as L
from ehservo.dashboard.choices import AUTO, DEFAULT_PROFILE, controller_choices
from ehservo.dashboard.controls import SLIDER_DIGITS, check_values
from ehservo.dashboard.model import Model
from ehservo.dashboard.montecarlo import mc_summary
from ehservo.dashboard.runs import RunView, fuzzy_systems, scenario_toml, shown_signals_csv
from ehservo.dashboard.security import one_line
from ehservo.dashboard.settings import Settings
from ehservo.errors import ConfigError, EhservoError

NO = dash.no_update

#: Metrics shown beside the plots (all registered ones; NaN = does not apply to this run).
SIDE_METRICS = tuple(METRICS)


# ----------------------------------------------------------------------------- display
def show_value(value: float, unit: str) -> str:
    """A metric for people: lengths in mm/µm/nm, times in ms below a second, else 4 significant digits."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if not math.isfinite(value):
        return f"{value} {unit}"
    a = abs(value)
    if unit == "m":
        if a >= 1e-4 or a == 0.0:
            return f"{value * 1e3:.4g} mm"
        if a >= 1e-7:
            return f"{value * 1e6:.4g} µm"
        return f"{value * 1e9:.4g} nm"
    if unit == "s" and 0 < a < 1.0:
        return f"{value * 1e3:.4g} ms"
    return f"{value:.4g}" + ("" if unit in ("-", "") else f" {unit}")


def profile_label(profile: str) -> str:
    """A profile as the page names it: a shipped name, or a profile file's name (not the server's directory)."""
    return profile.replace("\\", "/").rsplit("/", 1)[-1]


def status_line(view: RunView) -> tuple[str, str]:
    """(text, css class) of the banner above the plots: how the run ended and the worst diagnostic."""
    sc = view.scenario
    what = (f"{sc.name}, controller {sc.controller.type}, sensing {profile_label(sc.sensing.profile)}, "
            f"estimator {sc.controller.estimator.ref}")
    worst = view.worst
    if worst == "diverged":
        return f"DIVERGED — {view.result.message} ({what})", "status diverged"
    warnings = [d.code.replace("_", " ") for d in view.diagnostics if d.severity == "warning"]
    if worst == "warning":
        return f"completed WITH WARNINGS: {', '.join(warnings)} ({what})", "status warning"
    if worst == "info":
        return f"completed; notes below ({what})", "status info"
    return f"completed: no diagnostics ({what})", "status clean"


def sensing_line(view: RunView, estimator: Any = AUTO) -> str:
    """What the controller measures (``SensingConfig.describe``) and which estimator runs, in one line."""
    sc = view.scenario
    est = sc.controller.estimator.ref
    how = " (auto: fits the laws under this profile)" if estimator == AUTO else ""
    text = sc.sensing.describe().replace(f"'{sc.sensing.profile}'", f"'{profile_label(sc.sensing.profile)}'")
    return f"{text} — the controller runs estimator {est}{how}"


def diagnostics_view(view: RunView) -> list[Any]:
    if not view.diagnostics:
        return [html.Div("none: the run met no limit and shows no limit cycle", className="muted")]
    return [html.Div(f"{d.severity}: {d.message}", className=f"diag {d.severity}", title=d.code)
            for d in view.diagnostics]


def metrics_view(view: RunView) -> html.Table:
    rows = []
    for name in SIDE_METRICS:
        m = METRICS[name]
        rows.append(html.Tr([html.Td(name, title=m.doc), html.Td(show_value(view.metrics[name], m.unit),
                                                                 className="v", id=f"metric-{name}")]))
    return html.Table(html.Tbody(rows), className="metrics")


# ----------------------------------------------------------------------------- plain callbacks
def controller_menu(model: Model, scenario: str) -> tuple[list[dict[str, str]], str, str]:
    """Options and value of the controller menu, and the description, for a scenario."""
    sc = model.base(scenario)
    return [{"value": v, "label": t} for v, t in controller_choices(sc)], "", sc.description


def add_import_path(model: Model, scenario: str, path: Any, options: Any) -> tuple[list[dict[str, str]], str]:
    """The controller menu with a law named by import path added and chosen (``--allow-imports`` only).

    The path is imported and checked here (:func:`controller_override` refuses it unless the
    server allows imports), so a path that is no law is a one-line error, not a menu entry.
    """
    if not isinstance(path, str) or not path.strip():
        raise ConfigError("controller.laws", "type an import path package.module:Class and press Enter")
    path = path.strip()
    model.base(scenario, path)
    shown = [{"value": str(o.get("value", "")), "label": str(o.get("label", ""))} for o in options
             if isinstance(o, Mapping) and o.get("value") != path] if isinstance(options, list) else []
    return [*shown, {"value": path, "label": f"{path} (import path)"}], path


def add_profile_file(model: Model, path: Any, options: Any) -> tuple[list[dict[str, str]], str]:
    """The sensing menu with a profile file added and chosen (``--allow-files DIR`` only, a file inside DIR).

    The file is checked where it lies (:meth:`~ehservo.dashboard.security.Policy.file_value`)
    and read as a profile here, so a file that is none is a one-line error, not a menu entry.
    """
    if model.policy.files_dir is None:
        raise ConfigError("sensing.profile", "profile files are not accepted from the page (the server's "
                          "--allow-files DIR flag allows files inside DIR)")
    if not isinstance(path, str) or not path.strip().endswith(".toml"):
        raise ConfigError("sensing.profile", "type the name of a .toml profile file inside the allowed directory "
                          "and press Enter")
    value = model.policy.file_value("sensing.profile", path)
    model.base(model.initial, "", value)  # reads it as a profile: one line if it is none
    shown = [{"value": str(o.get("value", "")), "label": str(o.get("label", ""))} for o in options
             if isinstance(o, Mapping) and o.get("value") != value] if isinstance(options, list) else []
    return [*shown, {"value": value, "label": f"{profile_label(value)} (file)"}], value


def panel(model: Model, scenario: str, controller: str | None, profile: Any = DEFAULT_PROFILE,
          estimator: Any = AUTO) -> tuple[list[Any], dict[str, Any]]:
    controls = model.controls(scenario, controller, profile, estimator)
    return L.param_panel(controls), L.slider_specs(controls)


def run_outputs(model: Model, scenario: str, controller: str | None, ids: Sequence[Any], values: Sequence[Any],
                pins: Sequence[Mapping[str, Any]] | None, profile: Any = DEFAULT_PROFILE,
                estimator: Any = AUTO) -> dict[str, Any]:
    """Read the page, run, and build everything shown about the run (raises ConfigError for a bad value)."""
    t0 = time.perf_counter()
    if not isinstance(ids, Sequence) or not isinstance(values, Sequence) or len(ids) != len(values):
        raise ConfigError("page", "sent inputs the server cannot read; reload the page")
    pin_list_ = _pins(pins)
    model.limits.check_pins(len(pin_list_))  # before any run: 20 pins cost nothing to refuse
    settings = model.settings(scenario, controller, check_values(zip(ids, values)), profile, estimator)
    pinned_settings = [model.from_page(p.get("settings")) for p in pin_list_]  # all checked before any runs
    cached = model.is_cached(settings)
    view = model.run(settings)
    pinned = [(ps.changes(), model.run(ps)) for ps in pinned_settings]
    figure = figures.signals_figure(view, pinned)
    text, css = status_line(view)
    total = time.perf_counter() - t0
    run = "the run was cached" if cached else f"run {view.run_time * 1e3:.0f} ms"
    timing = f"server: {run}, whole update {total * 1e3:.0f} ms"
    return {
        "figure": figure, "status": text, "status_class": css, "design_rule": view.scenario.design_rule(),
        "sensing": sensing_line(view, estimator),
        "diagnostics": diagnostics_view(view), "metrics": metrics_view(view), "settings": settings.to_json(),
        "command": settings.run_command(), "timing": timing, "seconds": total,
    }


def _pins(pins: Any) -> list[Mapping[str, Any]]:
    if pins is None:
        return []
    if not isinstance(pins, list) or not all(isinstance(p, Mapping) for p in pins):
        raise ConfigError("pin", "the page sent pins the server cannot read; clear the pins")
    return pins


def pins_after(model: Model, trigger: str | None, settings: Any, pins: Any) -> list[dict[str, Any]]:
    """The pins after a click on Pin (the current run added) or Clear; at most the server's limit."""
    if trigger == L.CLEAR_PINS:
        return []
    current = [dict(p) for p in _pins(pins)]
    if trigger != L.PIN:
        return current
    if settings is None:
        raise ConfigError("pin", "there is no valid run to pin: fix the rejected value first")
    model.limits.check_pins(len(current) + 1)
    s = model.from_page(settings)
    return [*current, {"label": s.changes(), "settings": s.to_json()}]


def pin_list(pins: Any) -> list[Any]:
    pins = _pins(pins)
    if not pins:
        return []
    return ["pinned (dotted): "] + [html.Span(f"#{i + 1} {p.get('label', '')}   ", style={
        "color": figures.PIN_COLOURS[i % len(figures.PIN_COLOURS)], "fontWeight": 600}) for i, p in enumerate(pins)]


def _current(model: Model, settings: Any) -> tuple[Settings, RunView]:
    if settings is None:
        raise ConfigError("export", "there is no valid run to export: fix the rejected value first")
    s = model.from_page(settings)
    return s, model.run(s)


def export_toml(model: Model, settings: Any) -> tuple[dict[str, Any], str]:
    """The current settings as a complete scenario TOML (download and page text)."""
    s, view = _current(model, settings)
    text = scenario_toml(view.scenario, s)
    return {"content": text, "filename": f"{view.scenario.name}-dashboard.toml", "type": "application/toml"}, text


def export_csv(model: Model, settings: Any) -> dict[str, Any]:
    """The shown signals as CSV, in the format of ``ehservo run``'s signals.csv."""
    _, view = _current(model, settings)
    return {"content": shown_signals_csv(view.result), "filename": f"{view.scenario.name}-signals.csv",
            "type": "text/csv"}


def start_mc(model: Model, settings: Any, n: Any, seed: Any, delta: Any, vary: Any) -> str:
    if settings is None:
        raise ConfigError("montecarlo", "the current settings are not valid: fix the rejected value first")
    return model.start_monte_carlo(model.from_page(settings), n, seed, delta, vary)


def poll_mc(model: Model, job_id: Any) -> dict[str, Any]:
    """Progress of a study, and when it is done its pass rate, interval, status counts and histograms."""
    job = model.job(job_id)
    done, total = job.progress.done, job.config.n
    out: dict[str, Any] = {"value": str(done), "max": str(total), "done": not job.running,
                           "text": f"{done}/{total} runs" + ("" if job.running else f" in {job.wall:.1f} s"),
                           "summary": NO, "figure": NO, "command": NO, "error": None}
    if job.running:
        return out
    if job.table is None:
        out["error"] = one_line(job.error or "the study did not finish")  # shown as returned, not via _guarded
        return out
    s = mc_summary(job.table)
    lo, hi = s["pass_rate_ci95"]
    counts = ", ".join(f"{k} {v}" for k, v in s["status_counts"].items() if v)
    out["summary"] = [
        html.Div([html.Span(f"pass rate {100 * s['pass_rate']:.1f} % ", className="big", id="mc-pass-rate"),
                  html.Span(f"({s['passed']} of {s['n']} runs pass; 95 % Wilson interval "
                            f"{100 * lo:.1f}–{100 * hi:.1f} %)", id="mc-interval")]),
        html.Div(f"status: {counts}", className="muted", id="mc-status"),
        html.Div(f"every run on sensing {profile_label(job.base.sensing.profile)} with estimator "
                 f"{job.base.controller.estimator.ref}, as the page's settings", className="muted", id="mc-sensing"),
        html.Div("claims: " + ", ".join(
            f"{k.removeprefix('pass_')} {v['pass']}/{v['applicable']}" if v["applicable"] else
            f"{k.removeprefix('pass_')} n/a" for k, v in s["claims"].items()), id="mc-claims"),
        html.Div("diagnostics fired in: " + (", ".join(f"{k.replace('_', ' ')} {v} runs"
                                                       for k, v in s["diagnostics"].items() if v) or "no run"),
                 id="mc-diagnostics"),
        html.Div("A run passes when it completed and every applicable claim of the paper holds (steady-state "
                 "error, boundary layer, recovery), as in ehservo montecarlo.", className="note"),
    ]
    out["figure"] = figures.mc_figure(job.table)
    out["command"] = job.command()
    return out


@functools.lru_cache(maxsize=16)
def _fuzzy_figures(law: str, system: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    return figures.fuzzy_surface_figure(law, system), figures.fuzzy_membership_figure(law, system)


def fuzzy_view(model: Model, settings: Any) -> list[Any]:
    if settings is None:
        return [html.Div("the current settings are not valid: fix the rejected value first", className="muted")]
    sc = model.scenario(model.from_page(settings))
    systems = fuzzy_systems(sc)
    if not systems:
        return [html.Div(f"the controller {sc.controller.type} has no fuzzy system", className="card muted")]
    out: list[Any] = []
    for law, system in systems:
        surface, sets = _fuzzy_figures(law, system)
        out.append(html.Div([
            html.H3(f"{law}: the map {system.output.name}({', '.join(v.name for v in system.input_list)}) and its "
                    "sets (normalised units; the law scales them, e.g. E = N_e1·e1)"),
            html.Div([
                html.Div(dash.dcc.Graph(figure=surface, id=f"fuzzy-surface-{law}"), style={"flex": "1"}),
                html.Div(dash.dcc.Graph(figure=sets, id=f"fuzzy-sets-{law}"), style={"flex": "1.4"}),
            ], className="row"),
        ], className="card"))
    return out


# ----------------------------------------------------------------------------- in the page
#: Slider moved: its value (10**position on a log slider, 4 significant digits as ``Slider``
#: documents) goes into the text box, which the run callback reads. Text edited: the slider
#: moves there if the value is on it. The box is the value; the slider only writes into it.
SYNC_JS = """
function(position, text, specs) {
    const NO = window.dash_clientside.no_update;
    const trig = window.dash_clientside.callback_context.triggered;
    if (!trig || !trig.length || !specs) { return [NO, NO]; }
    const pid = trig[0].prop_id;
    const id = JSON.parse(pid.slice(0, pid.lastIndexOf(".")));
    const s = specs[id.key];
    if (!s) { return [NO, NO]; }
    if (id.type === "slider") {
        if (position === null || position === undefined) { return [NO, NO]; }
        const p = Math.min(Math.max(position, s.lo), s.hi);
        const v = s.scale === "log" ? Math.pow(10, p) : p;
        if (s.integer) { return [String(Math.round(v)), NO]; }
        let t = String(Number(v.toPrecision(DIGITS)));
        if (/^-?[0-9]+$/.test(t)) { t += ".0"; }
        return [t, NO];
    }
    const v = Number(text);
    if (typeof text !== "string" || text.trim() === "" || !isFinite(v)) { return [NO, NO]; }
    if (s.scale === "log" && v <= 0) { return [NO, NO]; }
    const p = s.scale === "log" ? Math.log10(v) : v;
    const tol = 1e-9 * Math.max(1, Math.abs(s.hi - s.lo));
    return (p >= s.lo - tol && p <= s.hi + tol) ? [NO, p] : [NO, NO];
}
""".replace("DIGITS", str(SLIDER_DIGITS))

FUZZY_GATE_JS = """
function(settings, tab) {
    return tab === "fuzzy" ? {"settings": settings} : window.dash_clientside.no_update;
}
"""


# ----------------------------------------------------------------------------- wiring
def _message(exc: BaseException) -> str:
    return one_line(exc)


def _guarded(func: Callable[..., Any], on_error: Callable[[str], Any]) -> Callable[..., Any]:
    """Run a callback; a rejected value or any failure becomes ``on_error(message)``, never a traceback.

    An unexpected exception's text stays in the server's log: it may quote a path or data.
    """

    @functools.wraps(func)
    def wrapper(*args: Any) -> Any:
        try:
            return func(*args)
        except EhservoError as exc:
            return on_error(_message(exc))
        except Exception as exc:
            traceback.print_exc(file=sys.stderr)
            return on_error(f"internal error ({type(exc).__name__}); the server log has the details")

    return wrapper


def register(app: dash.Dash, model: Model) -> None:
    """Wire the plain functions above to the page's components."""

    @app.callback(Output(L.CONTROLLER, "options"), Output(L.CONTROLLER, "value"), Output(L.DESCRIPTION, "children"),
                  Input(L.SCENARIO, "value"), prevent_initial_call=True)
    def _menu(scenario: str) -> Any:
        return _guarded(lambda: controller_menu(model, scenario), lambda m: (NO, NO, m))()

    if model.policy.allow_imports:
        @app.callback(Output(L.CONTROLLER, "options", allow_duplicate=True),
                      Output(L.CONTROLLER, "value", allow_duplicate=True),
                      Output(L.DESCRIPTION, "children", allow_duplicate=True),
                      Input(L.CONTROLLER_PATH, "value"), State(L.SCENARIO, "value"), State(L.CONTROLLER, "options"),
                      prevent_initial_call=True)
        def _import_path(path: Any, scenario: str, options: Any) -> Any:
            return _guarded(lambda: (*add_import_path(model, scenario, path, options), NO),
                            lambda m: (NO, NO, m))()

    if model.policy.files_dir is not None:
        @app.callback(Output(L.SENSING_PROFILE, "options"), Output(L.SENSING_PROFILE, "value"),
                      Output(L.ALERT, "children", allow_duplicate=True),
                      Output(L.ALERT, "hidden", allow_duplicate=True), Input(L.SENSING_PATH, "value"),
                      State(L.SENSING_PROFILE, "options"), prevent_initial_call=True)
        def _profile_file(path: Any, options: Any) -> Any:
            return _guarded(lambda: (*add_profile_file(model, path, options), "", True),
                            lambda m: (NO, NO, m, False))()

    @app.callback(Output(L.PANEL, "children"), Output(L.SLIDER_SPECS, "data"),
                  Input(L.SCENARIO, "value"), Input(L.CONTROLLER, "value"), Input(L.SENSING_PROFILE, "value"),
                  Input(L.ESTIMATOR, "value"), prevent_initial_call=True)
    def _panel(scenario: str, controller: str, profile: Any, estimator: Any) -> Any:
        return _guarded(lambda: panel(model, scenario, controller, profile, estimator),
                        lambda m: (html.Div(m, className="alert"), NO))()

    # in the page: a round trip to the server here would delay every run behind it
    app.clientside_callback(SYNC_JS, Output({"type": L.VALUE, "key": MATCH}, "value"),
                            Output({"type": L.SLIDER, "key": MATCH}, "value"),
                            Input({"type": L.SLIDER, "key": MATCH}, "value"),
                            Input({"type": L.VALUE, "key": MATCH}, "value"),
                            State(L.SLIDER_SPECS, "data"), prevent_initial_call=True)

    # the fuzzy map is drawn when its tab is open: a slider move elsewhere sends no request for it
    app.clientside_callback(FUZZY_GATE_JS, Output(L.FUZZY_TRIGGER, "data"), Input(L.SETTINGS, "data"),
                            Input(L.TABS, "value"))

    run_out = [Output(L.SIGNALS, "figure"), Output(L.STATUS, "children"), Output(L.STATUS, "className"),
               Output(L.DESIGN_RULE, "children"), Output(L.DIAGNOSTICS, "children"), Output(L.METRICS, "children"),
               Output(L.SETTINGS, "data"), Output(L.COMMAND, "children"), Output(L.TIMING, "children"),
               Output(L.SENSING_LINE, "children"), Output(L.ALERT, "children"), Output(L.ALERT, "hidden")]

    @app.callback(*run_out, Input({"type": L.VALUE, "key": ALL}, "value"), Input(L.PINS, "data"),
                  State({"type": L.VALUE, "key": ALL}, "id"), State(L.SCENARIO, "value"), State(L.CONTROLLER, "value"),
                  State(L.SENSING_PROFILE, "value"), State(L.ESTIMATOR, "value"))
    def _run(values: list[Any], pins: Any, ids: list[Any], scenario: str, controller: str, profile: Any,
             estimator: Any) -> Any:
        def ok() -> Any:
            o = run_outputs(model, scenario, controller, ids, values, pins, profile, estimator)
            return (o["figure"], o["status"], o["status_class"], o["design_rule"], o["diagnostics"], o["metrics"],
                    o["settings"], o["command"], o["timing"], o["sensing"], "", True)

        def bad(message: str) -> Any:
            return (NO, "NOT RUN: a value was rejected (the plots show the last valid settings)", "status rejected",
                    NO, NO, NO, None, NO, NO, NO, message, False)

        return _guarded(ok, bad)()

    @app.callback(Output(L.PINS, "data"), Output(L.EXPORT_ALERT, "children", allow_duplicate=True),
                  Output(L.EXPORT_ALERT, "hidden", allow_duplicate=True),
                  Input(L.PIN, "n_clicks"), Input(L.CLEAR_PINS, "n_clicks"),
                  State(L.SETTINGS, "data"), State(L.PINS, "data"), prevent_initial_call=True)
    def _pins(_a: Any, _b: Any, settings: Any, pins: Any) -> Any:
        return _guarded(lambda: (pins_after(model, ctx.triggered_id, settings, pins), "", True),
                        lambda m: (NO, m, False))()

    @app.callback(Output(L.PIN_LIST, "children"), Input(L.PINS, "data"))
    def _pin_list(pins: Any) -> Any:
        return _guarded(lambda: pin_list(pins), lambda m: m)()

    @app.callback(Output(L.DOWNLOAD_TOML, "data"), Output(L.TOML_TEXT, "children"),
                  Output(L.EXPORT_ALERT, "children", allow_duplicate=True),
                  Output(L.EXPORT_ALERT, "hidden", allow_duplicate=True),
                  Input(L.EXPORT_TOML, "n_clicks"), State(L.SETTINGS, "data"), prevent_initial_call=True)
    def _toml(_n: Any, settings: Any) -> Any:
        return _guarded(lambda: (*export_toml(model, settings), "", True), lambda m: (NO, NO, m, False))()

    @app.callback(Output(L.DOWNLOAD_CSV, "data"), Output(L.EXPORT_ALERT, "children", allow_duplicate=True),
                  Output(L.EXPORT_ALERT, "hidden", allow_duplicate=True),
                  Input(L.EXPORT_CSV, "n_clicks"), State(L.SETTINGS, "data"), prevent_initial_call=True)
    def _csv(_n: Any, settings: Any) -> Any:
        return _guarded(lambda: (export_csv(model, settings), "", True), lambda m: (NO, m, False))()

    @app.callback(Output(L.MC_JOB, "data"), Output(L.MC_POLL, "disabled"), Output(L.MC_ALERT, "children"),
                  Output(L.MC_ALERT, "hidden"), Output(L.MC_SUMMARY, "children", allow_duplicate=True),
                  Output(L.MC_PROGRESS_TEXT, "children", allow_duplicate=True),
                  Input(L.MC_START, "n_clicks"), State(L.SETTINGS, "data"), State(L.MC_N, "value"),
                  State(L.MC_SEED, "value"), State(L.MC_DELTA, "value"), State(L.MC_VARY, "value"),
                  prevent_initial_call=True)
    def _mc_start(_n: Any, settings: Any, n: Any, seed: Any, delta: Any, vary: Any) -> Any:
        return _guarded(lambda: (start_mc(model, settings, n, seed, delta, vary), False, "", True, [], "starting…"),
                        lambda m: (NO, NO, m, False, NO, NO))()

    @app.callback(Output(L.MC_PROGRESS, "value"), Output(L.MC_PROGRESS, "max"),
                  Output(L.MC_PROGRESS_TEXT, "children", allow_duplicate=True),
                  Output(L.MC_SUMMARY, "children", allow_duplicate=True), Output(L.MC_HIST, "figure"),
                  Output(L.MC_COMMAND, "children"), Output(L.MC_POLL, "disabled", allow_duplicate=True),
                  Output(L.MC_ALERT, "children", allow_duplicate=True),
                  Output(L.MC_ALERT, "hidden", allow_duplicate=True),
                  Input(L.MC_POLL, "n_intervals"), State(L.MC_JOB, "data"), prevent_initial_call=True)
    def _mc_poll(_n: Any, job_id: Any) -> Any:
        def ok() -> Any:
            o = poll_mc(model, job_id)
            failed = o["error"] is not None
            return (o["value"], o["max"], o["text"], o["summary"], o["figure"], o["command"], o["done"],
                    o["error"] or "", not failed)

        return _guarded(ok, lambda m: (NO, NO, NO, NO, NO, NO, True, m, False))()

    @app.callback(Output(L.FUZZY, "children"), Input(L.FUZZY_TRIGGER, "data"), prevent_initial_call=True)
    def _fuzzy(trigger: Any) -> Any:
        settings = trigger.get("settings") if isinstance(trigger, Mapping) else None
        return _guarded(lambda: fuzzy_view(model, settings), lambda m: [html.Div(m, className="alert")])()
