"""The dashboard's logic without a browser: controls from the metadata, page values to runs, exports, Monte Carlo.

The callbacks are plain functions (ehservo.dashboard.callbacks); these tests call them as the
page does and check the numbers against the package's own code paths: a page value means
what ``--set`` means, the plotted arrays are the run's signals times the display scale, the
exported TOML rebuilds the same scenario, the page's Monte Carlo is ``run_montecarlo``'s table.
"""

from __future__ import annotations

import base64
import math
import socket
import tomllib

import numpy as np
import pytest

pytest.importorskip("dash", reason="the dashboard extra is not installed (pip install '.[dashboard]')")
pytest.importorskip("tomli_w", reason="the dashboard extra is not installed (pip install '.[dashboard]')")

from ehservo.cli import main as cli
from ehservo.dashboard import callbacks as C
from ehservo.dashboard import figures as F
from ehservo.dashboard import layout as L
from ehservo.dashboard.model import (
    SECTION_DESIGN,
    SECTION_GAINS,
    SECTION_PLANT,
    SLIDER_DIGITS,
    Model,
    MonteCarloJob,
    Settings,
    Slider,
    controller_override,
    fuzzy_systems,
    mc_summary,
    monte_carlo_config,
    override_text,
    scenario_toml,
    shown_signals_csv,
)
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario, load_scenario
from ehservo.study.montecarlo import run_montecarlo
from ehservo.study.summary import pass_rates, summarise, wilson_interval

SCENARIO = "paper-nominal"


@pytest.fixture(scope="module")
def model() -> Model:
    return Model(SCENARIO)


def _page(model: Model, controller: str = "", **changes: str) -> tuple[list[dict[str, str]], list[object]]:
    """The ids and values the page sends: every control at the scenario's value, except ``changes``."""
    controls = model.controls(SCENARIO, controller)
    ids, values = [], []
    for c in controls:
        ids.append({"type": L.VALUE, "key": L.dom_key(c.key)})
        raw: object = (["on"] if c.value else []) if c.kind == "bool" else c.value if c.kind == "choice" else c.text()
        values.append(changes.get(c.key, raw))
    assert set(changes) <= {c.key for c in controls}
    return ids, values


def _decode(a: dict[str, str]) -> np.ndarray:
    assert a["dtype"] == "f8"
    return np.frombuffer(base64.b64decode(a["bdata"]), dtype="<f8")


def test_controls_come_from_the_metadata_and_keep_plant_and_design_apart(model: Model) -> None:
    controls = {c.key: c for c in model.controls(SCENARIO)}
    k = controls["controller.smc.K"]
    assert (k.section, k.info.unit, k.value, k.label) == (SECTION_GAINS, "m/s^3", 3500.0, "K [m/s^3]")
    assert k.info.range_text() == "a finite number in [0, inf)"
    plant_m, design_m = controls["plant.m"], controls["design.m"]
    assert (plant_m.section, design_m.section) == (SECTION_PLANT, SECTION_DESIGN)
    assert plant_m.info.unit == design_m.info.unit == "kg" and plant_m.value == design_m.value == 24.0
    assert controls["controller.smc.switching"].kind == "choice"
    assert "controller.fuzzy-pi.system_sha256" not in controls  # recorded, not a setting
    # a log slider spans two decades around the value, its ends on the step grid
    s = k.slider
    assert s is not None and s.scale == "log" and s.lo <= math.log10(3500.0) <= s.hi
    assert s.hi - s.lo == pytest.approx(2.0, abs=s.step + 1e-12)
    assert round(s.lo / s.step) == pytest.approx(s.lo / s.step, abs=1e-6)
    # an open upper bound is never offered: b_uncertainty must stay below 1
    bu = controls["controller.smc.b_uncertainty"].slider
    assert bu is not None and bu.scale == "linear" and bu.lo == 0.0 and bu.hi < 1.0
    # a zero without a scale (an ideal sensor) gets the text box only
    assert controls["controller.sensor.quantisation"].slider is None


def test_slider_positions() -> None:
    s = Slider("log", 2.54, 4.54, 0.01)
    assert s.to_position(3500.0) == pytest.approx(math.log10(3500.0))
    assert s.to_position(1e6) is None and s.to_position(-1.0) is None and s.to_position(float("nan")) is None
    assert Slider("linear", 0.0, 0.995, 0.005).to_position(0.5) == 0.5
    # the page's slider-to-box code (run in the browser tests) gets its rounding from the model
    assert f"toPrecision({SLIDER_DIGITS})" in C.SYNC_JS


def test_page_values_mean_what_set_means(model: Model) -> None:
    ids, values = _page(model, **{"controller.smc.K": "3e3", "plant.m": "36"})
    settings = model.settings(SCENARIO, "", dict(zip((L.override_key(i["key"]) for i in ids), values)))
    assert settings.overrides == (("controller.smc.K", 3000.0), ("plant.m", 36))  # only what differs
    sc = model.scenario(settings)
    assert sc.controller.law("smc").K == 3000.0
    assert sc.plant["m"] == 36.0 and sc.design["m"] == 24.0  # the controller keeps its design
    cli_sc = load_scenario(SCENARIO, settings.set_lines())
    assert cli_sc.resolved_config() == sc.resolved_config()
    assert settings.run_command() == ("ehservo run paper-nominal --out out --set controller.smc.K=3000.0 "
                                      "--set plant.m=36")
    design = model.settings(SCENARIO, "", {"design.m": "36"})
    assert model.scenario(design).design["m"] == 36.0 and model.scenario(design).plant["m"] == 24.0
    assert Settings.from_json(settings.to_json()) == settings


def test_controller_choice(model: Model) -> None:
    assert controller_override("") == {}
    assert controller_override("smc") == {"controller.type": "smc"}
    assert controller_override("stsmc") == {"controller.laws": ["stsmc"]}
    with pytest.raises(ConfigError, match=r"controller\.laws"):
        controller_override("no-such-law")
    keys = {c.key for c in model.controls(SCENARIO, "pid") if c.section == SECTION_GAINS}
    assert keys and all(k.startswith("controller.pid.") for k in keys)
    ids, values = _page(model, "pid")
    out = C.run_outputs(model, SCENARIO, "pid", ids, values, [])
    assert "controller pid" in out["status"] and "--set controller.type=pid" in out["command"]


def test_bad_values_are_one_visible_line(model: Model) -> None:
    for raw, message in (("-5", "plant.m: must be a finite number in (0, inf) kg, got -5.0"),
                         ("heavy", "plant.m: must be a finite number in (0, inf), got 'heavy' (str)"),
                         ("", "plant.m: is empty; must be a finite number in (0, inf)")):
        ids, values = _page(model, **{"plant.m": raw})
        with pytest.raises(ConfigError) as err:
            C.run_outputs(model, SCENARIO, "", ids, values, [])
        assert str(err.value) == message
        shown = C._guarded(lambda i=ids, v=values: C.run_outputs(model, SCENARIO, "", i, v, []), lambda m: m)()
        assert shown == message
    ids, values = _page(model, **{"controller.Ts": "0.00015"})  # not a whole number of integration steps
    with pytest.raises(ConfigError, match="Ts"):
        C.run_outputs(model, SCENARIO, "", ids, values, [])
    with pytest.raises(ConfigError, match="not a control"):
        model.settings(SCENARIO, "", {"controller.fuzzy-pi.system": "/etc/passwd"})
    with pytest.raises(ConfigError, match="not offered"):
        model.base("/etc/passwd")

    def bug() -> None:
        raise ZeroDivisionError("boom")

    assert C._guarded(bug, lambda m: m)().startswith("internal error (ZeroDivisionError: boom)")


def test_the_plotted_data_is_the_run(model: Model) -> None:
    ids, values = _page(model, **{"controller.smc.K": "3000"})
    out = C.run_outputs(model, SCENARIO, "", ids, values, [])
    r = load_scenario(SCENARIO, ["controller.smc.K=3000"]).run()
    traces = [t for t in out["figure"]["data"] if t["meta"]["run"] == "current"]
    names = {t["meta"]["signal"] for t in traces}
    assert {"x", "x_ref", "e1", "u", "u_eq", "u_sw", "u_fb", "S", "x_v", "p_L"} <= names
    for t in traces:
        name, scale = t["meta"]["signal"], t["meta"]["scale"]
        assert scale == F.SCALES.get(name, (1.0, ""))[0]
        np.testing.assert_array_equal(_decode(t["x"]), r.t)
        np.testing.assert_array_equal(_decode(t["y"]), r[name] * scale, err_msg=name)
    band = [s for s in out["figure"]["layout"]["shapes"] if s["type"] == "rect"]
    assert [(b["y0"], b["y1"]) for b in band] == [(-3.5, 3.5)]  # φ of controller.smc
    assert out["status"].startswith("completed: no diagnostics") and out["status_class"] == "status clean"
    # a pinned run is drawn dotted over the current one, from the same cache
    pins = C.pins_after(L.PIN, out["settings"], [])
    assert pins[0]["label"] == "smc.K=3000"
    again = C.run_outputs(model, SCENARIO, "", *_page(model), pins)
    dotted = [t for t in again["figure"]["data"] if t["meta"]["run"] == "pin1"]
    assert {t["meta"]["signal"] for t in dotted} == {"x", "e1", "u", "S", "x_v", "p_L"}
    e1 = next(t for t in dotted if t["meta"]["signal"] == "e1")
    np.testing.assert_array_equal(_decode(e1["y"]), r["e1"] * 1e6)
    assert C.pins_after(L.CLEAR_PINS, out["settings"], pins) == []
    with pytest.raises(ConfigError, match="no valid run"):
        C.pins_after(L.PIN, None, [])


def test_a_run_at_its_limits_is_flagged(model: Model) -> None:
    ids, values = _page(model, **{"plant.u_max": "0.5"})  # the plant's amplifier saturates at 0.5 V
    out = C.run_outputs(model, SCENARIO, "", ids, values, [])
    assert out["status"].startswith("completed WITH WARNINGS: saturation") and out["status_class"] == "status warning"
    assert any("saturat" in str(d.children) for d in out["diagnostics"])
    limits = [s["label"]["text"] for s in out["figure"]["layout"]["shapes"] if s["type"] == "line"]
    assert "u_max" in limits
    assert any(t["name"].startswith("u_cmd") for t in out["figure"]["data"])  # the command before saturation


def test_the_exported_toml_and_csv_repeat_the_run(model: Model, tmp_path) -> None:  # type: ignore[no-untyped-def]
    settings = model.settings(SCENARIO, "", {"controller.smc.K": "3000", "plant.m": "36"})
    download, text = C.export_toml(model, settings.to_json())
    assert download["filename"] == "paper-nominal-dashboard.toml" and download["content"] == text
    view = model.run(settings)
    assert text == scenario_toml(view.scenario, settings)
    assert "# same run: ehservo run paper-nominal" in text
    rebuilt = Scenario.from_table(tomllib.loads(text), "exported.toml")
    assert rebuilt.resolved_config() == view.scenario.resolved_config()
    path = tmp_path / "exported.toml"
    path.write_text(text)
    assert cli(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    csv_text = C.export_csv(model, settings.to_json())["content"]
    assert csv_text == shown_signals_csv(view.result)
    header = csv_text.splitlines()[0].split(",")
    assert header[:4] == ["t [s]", "x_ref [m]", "x [m]", "e1 [m]"] and "u_fb [V]" in header
    saved = (tmp_path / "run" / "signals.csv").read_text().splitlines()
    cols = saved[0].split(",")
    rows = [line.split(",") for line in saved[1:]]
    mine = [line.split(",") for line in csv_text.splitlines()[1:]]
    for j, name in enumerate(header):  # the same 17-digit text as `ehservo run` writes
        i = cols.index(name)
        assert [r[i] for r in rows] == [m[j] for m in mine], name
    with pytest.raises(ConfigError, match="fix the rejected value"):
        C.export_toml(model, None)


def test_override_text_reads_back_exactly() -> None:
    from ehservo.config.fields import parse_override

    for value in (3000.0, 1e-05, 1570.7963267948965, 36, True, "tanh", ["smc", "fuzzy-pi"], -0.0):
        text = override_text("controller.smc.K", value)
        assert parse_override(text) == ("controller.smc.K", value)


def test_the_monte_carlo_of_the_page_is_run_montecarlo(model: Model) -> None:
    settings = model.settings(SCENARIO, "", {"controller.smc.K": "3000"})
    config = monte_carlo_config(settings, "4", "11", "0.5", "")
    table = MonteCarloJob(config, config.base()).run_here()
    ref = run_montecarlo(config, workers=1)
    assert table.names == ref.names
    for name in ref.names:
        np.testing.assert_array_equal(table[name], ref[name], err_msg=name)
    s = mc_summary(table)
    assert s["passed"] == round(4 * (1 - summarise(ref)["failure_rate"]))
    assert s["pass_rate_ci95"] == wilson_interval(s["passed"], 4)
    assert s["claims"] == {k: v for k, v in pass_rates(ref).items() if k != "pass"}
    assert s["diagnostics"]["end_stop"] == int(np.sum(~np.isnan(ref["end_stop_time"])))
    fig = F.mc_figure(table)
    for trace in fig["data"]:
        name, scale = trace["meta"]["metric"], trace["meta"]["scale"]
        values = ref[name][(ref["status"] == "completed") & np.isfinite(ref[name])]
        if name in ("rms_e1", "max_abs_e1", "ss_abs_e1"):  # lengths: µm, or mm once a run reaches 1 mm
            assert scale == (1e3 if np.max(np.abs(values)) >= 1e-3 else 1e6)
        np.testing.assert_array_equal(_decode(trace["x"]), values * scale, err_msg=name)
    job = MonteCarloJob(config, config.base())
    assert job.command() == ("ehservo montecarlo paper-nominal --out mc --n 4 --seed 11 --uncertainty 0.5 "
                             "--set controller.smc.K=3000")
    for bad, key in ((("0", "1", "0.5", ""), "--n"), (("4", "-1", "0.5", ""), "--seed"),
                     (("4", "1", "lots", ""), "--uncertainty"), (("4", "1", "0.5", "plant.m=wide:1"), "plant.m")):
        with pytest.raises(ConfigError) as err:
            monte_carlo_config(settings, *bad)
        assert err.value.key == key


def test_the_page_polls_a_running_study(model: Model) -> None:
    settings = model.settings(SCENARIO, "", {})
    job_id = C.start_mc(model, settings.to_json(), "3", "5", "0.5", "")
    job = model.job(job_id)
    job._thread.join(timeout=120)
    out = C.poll_mc(model, job_id)
    assert out["done"] and out["error"] is None and out["value"] == "3" and out["max"] == "3"
    assert "pass rate" in str(out["summary"]) and out["command"].startswith("ehservo montecarlo paper-nominal")
    with pytest.raises(ConfigError, match="no such study"):
        C.poll_mc(model, "mc999")


def test_the_fuzzy_map_is_the_controllers(model: Model) -> None:
    sc = model.scenario(model.settings(SCENARIO, "", {}))
    [(law, system)] = fuzzy_systems(sc)
    assert law == "fuzzy-pi" and system is sc.controller.law("fuzzy-pi").named_system().system
    surface = F.fuzzy_surface_figure(law, system)["data"][0]
    z = np.array(surface["z"])
    x, y = np.array(surface["x"]), np.array(surface["y"])
    assert z[3, 7] == system(x[7], y[3])  # plotly's z[row = y][column = x]
    assert fuzzy_systems(model.scenario(model.settings(SCENARIO, "smc", {}))) == []
    sets = F.fuzzy_membership_figure(law, system)["data"]
    assert {t["name"] for t in sets} >= set(system.output.term_names)


def test_the_app_builds_its_page(model: Model) -> None:
    from ehservo.dashboard.application import create_app

    app = create_app(model=model, warm=False)
    text = str(app.layout)
    for ident in (L.SIGNALS, L.ALERT, L.STATUS, L.MC_START, L.EXPORT_TOML, L.EXPORT_CSV, L.PIN):
        assert f"'{ident}'" in text
    assert "design-rule" in text and "Plant — the SIMULATED plant" in text


def test_the_command_rejects_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli(["dashboard", "--port", "99999"]) == 2
    assert "--port: must be an integer in [0, 65535]" in capsys.readouterr().err
    assert cli(["dashboard", "no-such-scenario"]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert cli(["dashboard", "--host", "my box"]) == 2
    assert "--host: must be an IP address" in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        assert cli(["dashboard", "--port", str(taken.getsockname()[1])]) == 2
        err = capsys.readouterr().err
        assert "cannot listen on 127.0.0.1" in err and err.count("\n") == 1


def test_the_model_needs_no_dash() -> None:
    """The simulation-free logic imports without the web stack (dash and plotly come with the page)."""
    import ast
    from pathlib import Path

    import ehservo.dashboard.model as m

    tree = ast.parse(Path(m.__file__).read_text(encoding="utf-8"))
    top = {a.name.split(".")[0] for n in tree.body if isinstance(n, ast.Import) for a in n.names}
    top |= {(n.module or "").split(".")[0] for n in tree.body if isinstance(n, ast.ImportFrom)}
    assert not top & {"dash", "plotly", "flask", "matplotlib"}


def test_without_the_extra_the_command_says_what_to_install(monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "dash" else real(name, *a))
    assert cli(["dashboard"]) == 2
    assert capsys.readouterr().err == "ehservo: error: the dashboard needs dash: pip install 'ehservo[dashboard]'\n"
