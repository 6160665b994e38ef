"""The dashboard's logic without a browser: controls from the metadata, page values to runs, exports, Monte Carlo.

The callbacks are plain functions (ehservo.dashboard.callbacks); these tests call them as the
page does and check the numbers against the package's own code paths: a page value means
what ``--set`` means, the plotted arrays are the run's signals times the display scale, the
exported TOML rebuilds the same scenario, the page's Monte Carlo is ``run_montecarlo``'s table.
"""

from __future__ import annotations

import base64
import functools
import math
import re
import socket
import tomllib
import types
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("dash", reason="the dashboard extra is not installed (pip install '.[dashboard]')")
pytest.importorskip("tomli_w", reason="the dashboard extra is not installed (pip install '.[dashboard]')")

from ehservo.cli import main as cli
from ehservo.dashboard import callbacks as C
from ehservo.dashboard import figures as F
from ehservo.dashboard import layout as L
from ehservo.dashboard.choices import controller_override
from ehservo.dashboard.controls import SECTION_DESIGN, SECTION_GAINS, SECTION_PLANT, SLIDER_DIGITS, Slider
from ehservo.dashboard.model import Model
from ehservo.dashboard.montecarlo import MonteCarloJob, mc_summary, monte_carlo_config
from ehservo.dashboard.runs import fuzzy_systems, scenario_toml, shown_signals_csv
from ehservo.dashboard.security import Limits, Policy
from ehservo.dashboard.settings import Settings, override_text
from ehservo.errors import ConfigError
from ehservo.estimators import ESTIMATORS
from ehservo.scenario import Scenario, load_scenario
from ehservo.study.montecarlo import run_montecarlo
from ehservo.study.summary import pass_rates, summarise, wilson_interval

SCENARIO = "paper-nominal"
#: what the page's default (rig, auto) adds to every run of the paper's SMC + fuzzy PI: the rig measures
#: no velocity or acceleration, so auto runs the laws' observer
RIG = ["sensing.profile=rig", "controller.estimator.type=eso"]
RIG_SETS = " ".join(f"--set {s}" for s in RIG)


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
    # a zero without a scale (an ideal sensor) gets the text box only; the rig's encoder count a slider
    assert {c.key: c for c in model.controls(SCENARIO, "", "ideal")}["sensing.position.resolution"].slider is None
    assert controls["sensing.position.resolution"].value == 1e-6 and controls["sensing.position.resolution"].slider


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
    # only what differs, after the sensing and estimator choice (always recorded: the run assumes them)
    assert settings.overrides == (("sensing.profile", "rig"), ("controller.estimator.type", "eso"),
                                  ("controller.smc.K", 3000.0), ("plant.m", 36))
    sc = model.scenario(settings)
    assert sc.controller.law("smc").K == 3000.0
    assert sc.plant["m"] == 36.0 and sc.design["m"] == 24.0  # the controller keeps its design
    cli_sc = load_scenario(SCENARIO, settings.set_lines())
    assert cli_sc.resolved_config() == sc.resolved_config()
    assert settings.run_command() == (f"ehservo run paper-nominal --out out {RIG_SETS} "
                                      "--set controller.smc.K=3000.0 --set plant.m=36")
    assert settings.changes() == "smc.K=3000.0, plant.m=36 (rig, eso)"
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


def _shown(out: dict[str, Any]) -> dict[str, tuple[np.ndarray, float]]:
    """signal -> (the plotted values of the current run, their display scale)."""
    return {t["meta"]["signal"]: (_decode(t["y"]), t["meta"]["scale"]) for t in out["figure"]["data"]
            if t["meta"]["run"] == "current"}


def test_the_page_opens_on_a_rig_with_the_estimator_that_fits(model: Model) -> None:
    from ehservo.dashboard.application import create_app
    from ehservo.sensing.chain import profile_names

    assert model.default_profile == "rig"
    layout = create_app(model=model, warm=False).layout
    menus = {c.id: c for c in layout._traverse() if getattr(c, "id", None) in (L.SENSING_PROFILE, L.ESTIMATOR)}
    assert (menus[L.SENSING_PROFILE].value, menus[L.ESTIMATOR].value) == ("rig", "auto")
    assert [o["value"] for o in menus[L.SENSING_PROFILE].options] == profile_names()
    assert [o["value"] for o in menus[L.ESTIMATOR].options] == ["auto", *sorted(ESTIMATORS.names())]
    out = C.run_outputs(model, SCENARIO, "", *_page(model), [])  # the page's first request: rig, auto
    rig = load_scenario(SCENARIO).under_sensing("rig")  # what compare and tune run under the rig
    assert rig.controller.estimator.ref == "eso"
    view = model.run(model.from_page(out["settings"]))
    assert view.scenario.resolved_config() == rig.resolved_config()
    r = rig.run()
    for name, (y, scale) in _shown(out).items():
        np.testing.assert_array_equal(y, r[name] * scale, err_msg=name)
    assert RIG_SETS in out["command"]
    assert "sensing rig, estimator eso" in out["status"]
    assert out["sensing"] == f"{rig.sensing.describe()} — the controller runs estimator eso (auto: fits the laws " \
        "under this profile)"
    # the scenario's own profile is the page's default where the scenario (or a --set line) names one
    assert Model(SCENARIO, ["sensing.profile=position-only", "controller.estimator.type=eso"]).default_profile == \
        "position-only"


def test_ideal_is_ehservo_run_under_ideal_bit_for_bit(model: Model, tmp_path: Path) -> None:
    out = C.run_outputs(model, SCENARIO, "", *_page_under(model, "ideal"), [], "ideal", "auto")
    assert "--set sensing.profile=ideal --set controller.estimator.type=direct" in out["command"]
    assert cli(["run", SCENARIO, "--out", str(tmp_path / "ideal")]) == 0  # the scenario as published: ideal
    saved = (tmp_path / "ideal" / "signals.csv").read_text().splitlines()
    cols = [c.split(" [")[0] for c in saved[0].split(",")]
    data = np.array([[float(v) for v in line.split(",")] for line in saved[1:]])
    shown = _shown(out)
    assert {"x", "e1", "u", "p_L"} <= set(shown)
    r = load_scenario(SCENARIO).run()
    for name, (y, scale) in shown.items():
        np.testing.assert_array_equal(y, r[name] * scale, err_msg=name)
        # ehservo run's signals.csv holds the same numbers (17 significant digits: exact)
        np.testing.assert_array_equal(r[name], data[:, cols.index(name)], err_msg=name)
    # the rig is another run; the panel shows the rig's transducers
    rig = C.run_outputs(model, SCENARIO, "", *_page(model), [])
    assert not np.array_equal(_shown(rig)["e1"][0], shown["e1"][0])
    assert {c.key: c.value for c in model.controls(SCENARIO, "", "rig")}["sensing.position.resolution"] == 1e-6


def _page_under(model: Model, profile: str, estimator: str = "auto",
                controller: str = "") -> tuple[list[dict[str, str]], list[object]]:
    """The page's ids and values after the sensing menu (and estimator menu) rebuilt the panel."""
    ids, values = [], []
    for c in model.controls(SCENARIO, controller, profile, estimator):
        ids.append({"type": L.VALUE, "key": L.dom_key(c.key)})
        values.append((["on"] if c.value else []) if c.kind == "bool" else c.value if c.kind == "choice" else c.text())
    return ids, values


def test_the_estimators_controls_follow_the_choice(model: Model) -> None:
    def keys(estimator: str) -> set[str]:
        return {c.key.removeprefix("controller.estimator.") for c in model.controls(SCENARIO, "", "rig", estimator)
                if c.key.startswith("controller.estimator.")}

    from ehservo.config.fields import fields_of
    from ehservo.estimators.base import estimator_class

    for name in ("eso", "kalman", "levant"):
        assert keys(name) == {i.key for i in fields_of(estimator_class(name, "x").Config)
                              if i.choices is not None or i.kind in (float, int, bool)}, name
    assert keys("auto") == keys("eso") and "omega_o" in keys("eso") and "omega_o" not in keys("kalman")
    s = model.settings(SCENARIO, "", {"controller.estimator.omega_o": "400"}, "rig", "eso")
    assert model.scenario(s).controller.estimator.config.omega_o == 400.0
    assert model.from_page(s.to_json()) == s
    assert "--set controller.estimator.omega_o=400" in s.run_command()
    with pytest.raises(ConfigError, match="not a control"):  # another estimator's key
        model.settings(SCENARIO, "", {"controller.estimator.omega_o": "400"}, "rig", "kalman")
    out = C.run_outputs(model, SCENARIO, "", *_page_under(model, "rig", "kalman"), [], "rig", "kalman")
    assert "estimator kalman" in out["status"] and "runs estimator kalman" in out["sensing"]
    assert "(auto" not in out["sensing"] and "--set controller.estimator.type=kalman" in out["command"]


def test_a_choice_not_offered_is_refused_in_one_line(model: Model, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    name, hit = _marker(tmp_path, monkeypatch)
    profile_file = tmp_path / "mine.toml"
    profile_file.write_text("[sensing]\ndelay = 0\n")
    ids, values = _page(model)
    cases = [
        # the list: the package's estimators and any the server's process registered (a test's own, here)
        (("rig", "no-such-estimator"), "controller.estimator.type: must be auto or a registered estimator: "),
        (("rig", f"{name}:X"), "controller.estimator.type: must be auto or a registered estimator"),
        (("rig", None), "controller.estimator.type: must be auto or a registered estimator"),
        (("no-such-profile", "auto"), "sensing.profile: must be a sensing profile this dashboard offers: ideal, "
                                      "position-only, rig"),
        ((str(profile_file), "auto"), "sensing.profile: must be a sensing profile this dashboard offers"),
        (("../../etc/passwd", "auto"), "sensing.profile: must be a sensing profile this dashboard offers"),
        ((None, "auto"), "sensing.profile: must be a sensing profile this dashboard offers"),
        # a registered estimator that cannot serve the laws under the profile: the engine's own line
        (("rig", "direct"), "controller.estimator.type: law 'smc' needs velocity (v), acceleration (a), which "
                            "estimator 'direct' does not provide with sensing profile 'rig'"),
    ]
    for (profile, estimator), message in cases:
        shown = C._guarded(lambda p=profile, e=estimator: C.run_outputs(model, SCENARIO, "", ids, values, [], p, e),
                           lambda m: m)()
        assert isinstance(shown, str) and shown.startswith(message) and "\n" not in shown, shown
        assert str(tmp_path) not in shown and name not in shown
        panel = C._guarded(lambda p=profile, e=estimator: C.panel(model, SCENARIO, "", p, e), lambda m: m)()
        assert isinstance(panel, str) and panel.startswith(message), panel
        record = {"scenario": SCENARIO, "sets": [], "overrides": [["sensing.profile", profile],
                                                                   ["controller.estimator.type", estimator]]}
        with pytest.raises(ConfigError):
            model.from_page(record)
    listed = C._guarded(lambda: C.run_outputs(model, SCENARIO, "", ids, values, [], "rig", "no-such-estimator"),
                        lambda m: m)()
    assert all(f"{n}," in listed or listed.endswith(n)
               for n in ("differentiator", "direct", "eso", "kalman", "levant", "pressure")), listed
    with pytest.raises(ConfigError, match="profile files are not accepted"):
        C.add_profile_file(model, str(profile_file), [])
    assert not hit.exists() and name not in sys.modules


def test_profile_files_only_inside_the_allowed_directory(tmp_path: Path) -> None:
    from ehservo.sensing.chain import PROFILES_DIR

    allowed = tmp_path / "allowed"
    allowed.mkdir()
    text = (PROFILES_DIR / "rig.toml").read_text().replace("delay = 1", "delay = 0")
    (allowed / "my-rig.toml").write_text(text)
    (tmp_path / "outside.toml").write_text(text)
    (allowed / "escape.toml").symlink_to(tmp_path / "outside.toml")
    m = Model(SCENARIO, policy=Policy(files_dir=allowed))
    options, value = C.add_profile_file(m, "my-rig.toml", [{"value": "rig", "label": "rig"}])
    assert value == str((allowed / "my-rig.toml").resolve()) and options[-1] == {"value": value,
                                                                                 "label": "my-rig.toml (file)"}
    s = m.settings(SCENARIO, "", {}, value)
    sc = m.scenario(s)
    assert sc.sensing.delay == 0 and sc.sensing.pressure.mode == "chambers"
    assert m.from_page(s.to_json()) == s and s.changes() == "as in the scenario (my-rig.toml, eso)"
    for outside in (str(tmp_path / "outside.toml"), "../outside.toml", "escape.toml", "missing.toml"):
        with pytest.raises(ConfigError) as err:
            m.settings(SCENARIO, "", {}, outside)
        assert str(err.value) == ("sensing.profile: must be an existing file inside the directory the server allows "
                                  "(--allow-files)")
    (allowed / "not-a-profile.toml").write_text("[plant]\nm = 1.0\n")
    with pytest.raises(ConfigError, match=r"sensing\.profile"):
        C.add_profile_file(m, "not-a-profile.toml", [])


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
    with pytest.raises(ConfigError, match="not one this dashboard offers") as err:
        model.base("/etc/passwd")
    assert "/etc/passwd" not in str(err.value)  # the value sent is not echoed

    def bug() -> None:
        raise FileNotFoundError("/home/someone/.token: boom")

    shown = C._guarded(bug, lambda m: m)()
    assert shown == "internal error (FileNotFoundError); the server log has the details"  # its text stays in the log


def test_the_plotted_data_is_the_run(model: Model) -> None:
    ids, values = _page(model, **{"controller.smc.K": "3000"})
    out = C.run_outputs(model, SCENARIO, "", ids, values, [])
    r = load_scenario(SCENARIO, [*RIG, "controller.smc.K=3000"]).run()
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
    pins = C.pins_after(model, L.PIN, out["settings"], [])
    assert pins[0]["label"] == "smc.K=3000 (rig, eso)"
    again = C.run_outputs(model, SCENARIO, "", *_page(model), pins)
    dotted = [t for t in again["figure"]["data"] if t["meta"]["run"] == "pin1"]
    assert {t["meta"]["signal"] for t in dotted} == {"x", "e1", "u", "S", "x_v", "p_L"}
    e1 = next(t for t in dotted if t["meta"]["signal"] == "e1")
    np.testing.assert_array_equal(_decode(e1["y"]), r["e1"] * 1e6)
    assert C.pins_after(model, L.CLEAR_PINS, out["settings"], pins) == []
    with pytest.raises(ConfigError, match="no valid run"):
        C.pins_after(model, L.PIN, None, [])


def test_a_run_at_its_limits_is_flagged(model: Model) -> None:
    ids, values = _page(model, **{"plant.u_max": "0.5"})  # the plant's amplifier saturates at 0.5 V
    out = C.run_outputs(model, SCENARIO, "", ids, values, [])
    assert out["status"].startswith("completed WITH WARNINGS: saturation") and out["status_class"] == "status warning"
    assert any("saturat" in str(d.children) for d in out["diagnostics"])
    limits = [s["label"]["text"] for s in out["figure"]["layout"]["shapes"] if s["type"] == "line"]
    assert "u_max" in limits
    assert any(t["name"].startswith("u_cmd") for t in out["figure"]["data"])  # the command before saturation


#: design.k_v at a tenth of the plant's: the controller's model gain is 10x too low, so its equivalent
#: control and switching term run to ~2 kV before the ±10 V saturation (issue 22's "u panel at ±2000 V")
LOW_DESIGN_GAIN = {"design.k_v": "5e-6"}


def _axis(layout: dict[str, Any], trace: dict[str, Any]) -> dict[str, Any]:
    """The layout entry of a trace's y axis (``y3`` -> ``yaxis3``)."""
    return layout["yaxis" + trace["yaxis"][1:]]


def _u_panel(out: dict[str, Any]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """(the u axis, the current run's traces of that panel by signal)."""
    fig = out["figure"]
    current = {t["meta"]["signal"]: t for t in fig["data"] if t["meta"]["run"] == "current"}
    return _axis(fig["layout"], current["u"]), current


def test_the_u_axis_is_the_applied_control_and_the_parts_never_squash_it(model: Model) -> None:
    # the paper's run: every part fits on the u axis, which the applied u and u_cmd set
    out = C.run_outputs(model, SCENARIO, "", *_page(model), [])
    u_axis, traces = _u_panel(out)
    u = _decode(traces["u"]["y"])
    u_max = load_scenario(SCENARIO).plant["u_max"]
    bound = u_max * (1.0 + F.U_MARGIN)
    lo, hi = u_axis["range"]
    assert -bound <= lo < float(np.min(u)) and float(np.max(u)) < hi <= bound and u_axis["autorange"] is False
    assert all(traces[p]["yaxis"] == traces["u"]["yaxis"] for p in ("u_eq", "u_sw", "u_fb"))
    # a design gain 10x too low: u_eq and u_sw reach kilovolts, u_cmd too; the applied u stays at ±u_max
    out = C.run_outputs(model, SCENARIO, "", *_page(model, **LOW_DESIGN_GAIN), [])
    u_axis, traces = _u_panel(out)
    layout = out["figure"]["layout"]
    lo, hi = u_axis["range"]
    assert (lo, hi) == (-bound, bound)  # the run saturates both ways: the axis ends u_max·(1 + margin) out
    peaks = {p: float(np.max(np.abs(_decode(traces[p]["y"])))) for p in ("u_eq", "u_sw", "u_cmd")}
    assert min(peaks.values()) > 100 * u_max, peaks  # what squashed u to a flat line before
    for part in ("u_eq", "u_sw", "u_fb"):
        own = _axis(layout, traces[part])
        assert own["overlaying"] == traces["u"]["yaxis"] and own["side"] == "right" and "range" not in own
    assert traces["u_cmd"]["yaxis"] == traces["u"]["yaxis"]  # u_cmd is clipped by the u axis, with a note
    notes = [a["text"] for a in layout["annotations"]]
    assert f"u_cmd beyond the axis: peak {peaks['u_cmd']:.4g} V" in notes
    assert "parts of u: right axis" in " ".join(notes)


def test_u_range_is_the_span_of_u_and_u_cmd_within_the_margin(model: Model) -> None:
    view = model.run(model.settings(SCENARIO, "", {}))
    u_max = view.context.limits.u_max

    def run(**signals: np.ndarray) -> Any:  # a run as u_range reads it: its limits and its signals
        return types.SimpleNamespace(context=view.context, result=signals)

    span = 1.5  # of u from -0.5 to 1 V: the axis adds U_PAD of it each side
    assert F.u_range(run(u=np.array([-0.5, 1.0]), u_cmd=np.array([-0.5, 1.0]))) == pytest.approx(
        [-0.5 - F.U_PAD * span, 1.0 + F.U_PAD * span])
    bound = u_max * (1.0 + F.U_MARGIN)
    assert F.u_range(run(u=np.array([-u_max, u_max]), u_cmd=np.array([-3e3, 2e3]))) == pytest.approx([-bound, bound])
    # a pin's u counts (it is drawn on the same axis)
    assert F.u_range(run(u=np.array([0.0, 1.0])), [run(u=np.array([-2.0, 0.0]))])[0] < -2.0
    # a diverged run's u: nothing finite to scale by, so plotly scales the axis itself
    assert F.u_range(run(u=np.array([np.nan, np.inf, -np.inf]))) is None


@pytest.mark.parametrize("controller, expected", [
    ("", ["x", "e1", "u", "S", "x_v", "p_L"]),
    ("smc", ["x", "e1", "u", "S", "x_v", "p_L"]),
    ("pid", ["x", "e1", "u", "x_v", "p_L"]),
    ("fuzzy-pi", ["x", "e1", "u", "x_v", "p_L"]),
])
def test_a_panel_only_for_a_signal_the_run_logs(model: Model, controller: str, expected: list[str]) -> None:
    out = C.run_outputs(model, SCENARIO, controller, *_page(model, controller), [])
    fig = out["figure"]
    layout = fig["layout"]
    current = [t for t in fig["data"] if t["meta"]["run"] == "current"]
    primary = {t["meta"]["signal"]: t["yaxis"] for t in current if t["meta"]["signal"] in dict.fromkeys(expected)}
    assert list(primary) == expected  # in page order, and S only where the law logs it
    # every axis has a curve: no panel is an empty frame, and every panel has its title
    axes = {k for k in layout if k.startswith("yaxis")}
    assert axes == {"yaxis" + t["yaxis"][1:] for t in fig["data"]}
    titles = [a["text"] for a in layout["annotations"] if a.get("yref") == "paper"]
    assert len(titles) == len(expected) and ("sliding" in " ".join(titles)) == ("S" in expected)
    band = [shape for shape in layout["shapes"] if shape["type"] == "rect"]  # ±φ, on the S panel
    assert [b["yref"] for b in band] == ([primary["S"]] if "S" in expected else [])
    # the x axis is labelled under the lowest panel of each column, and only there
    labelled = sorted(k for k in layout if k.startswith("xaxis") and layout[k]["showticklabels"])
    assert len(labelled) == min(F.PANEL_COLUMNS, len(expected))
    assert layout.get("height") is None  # the page's plot area gives the height


def test_every_gain_a_law_declares_gets_a_slider(model: Model) -> None:
    from ehservo.control.base import LAWS

    for name in LAWS.names():
        law = LAWS[name]
        declared = {**law.tunable, **getattr(law, "spans", {})}
        controls = {c.key: c for c in model.controls(SCENARIO, name) if c.section == SECTION_GAINS}
        for key in declared:
            c = controls[f"controller.{name}.{key}"]
            assert c.slider is not None, c.key
            assert c.slider.to_position(c.value) is not None, c.key  # the slider shows the scenario's value
    kd = {c.key: c for c in model.controls(SCENARIO, "pid")}["controller.pid.Kd"]
    assert (kd.value, kd.slider) == (0.0, Slider("linear", 0.0, 5.0, 5.0 / 200))  # Kd = 0 had a text box only


def test_kd_from_the_page_changes_the_run(model: Model) -> None:
    off = C.run_outputs(model, SCENARIO, "pid", *_page(model, "pid"), [])
    on = C.run_outputs(model, SCENARIO, "pid", *_page(model, "pid", **{"controller.pid.Kd": "1.0"}), [])
    assert "--set controller.pid.Kd=1.0" in on["command"]
    r = load_scenario(SCENARIO, [*RIG[:1], "controller.type=pid", "controller.pid.Kd=1.0"]).run()
    shown_on, shown_off = _shown(on), _shown(off)
    np.testing.assert_array_equal(shown_on["u_d"][0], r["u_d"])
    assert not np.any(shown_off["u_d"][0]) and np.any(shown_on["u_d"][0])
    assert not np.array_equal(shown_on["e1"][0], shown_off["e1"][0])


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
        if name in ("rms_e1", "max_abs_e1", "ss_max_abs_e1"):  # lengths: µm, or mm once a run reaches 1 mm
            assert scale == (1e3 if np.max(np.abs(values)) >= 1e-3 else 1e6)
        np.testing.assert_array_equal(_decode(trace["x"]), values * scale, err_msg=name)
    job = MonteCarloJob(config, config.base())
    assert job.command() == ("ehservo montecarlo paper-nominal --out mc --n 4 --seed 11 --uncertainty 0.5 "
                             f"{RIG_SETS} --set controller.smc.K=3000")
    assert job.base.sensing.profile == "rig" and job.base.controller.estimator.ref == "eso"  # the page's rig
    # ... and under the profile chosen on the page (ideal: the paper's own assumption)
    ideal = monte_carlo_config(model.settings(SCENARIO, "", {}, "ideal"), "4", "11", "0.5", "")
    assert ideal.base().sensing.profile == "ideal" and "sensing.profile=ideal" in MonteCarloJob(
        ideal, ideal.base()).command()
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


def test_a_failed_study_shows_one_line_without_its_text(monkeypatch: pytest.MonkeyPatch) -> None:
    import ehservo.dashboard.montecarlo as M

    m = Model(SCENARIO)
    settings = m.settings(SCENARIO, "", {}).to_json()
    for raised, shown in ((FileNotFoundError("/home/me/.token"), "internal error (FileNotFoundError); the server "
                                                                  "log has the details"),
                          (ConfigError("reference.path", "cannot read /home/me/.token"),
                           "reference.path: cannot read <path>")):
        def fail(*_a: object, exc: Exception = raised, **_k: object) -> None:
            raise exc

        monkeypatch.setattr(M, "run_batch", fail)
        job_id = C.start_mc(m, settings, "2", "1", "0.5", "")
        m.job(job_id)._thread.join(timeout=60)
        out = C.poll_mc(m, job_id)
        assert out["done"] and out["error"] == shown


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

    import ehservo.dashboard as d

    for name in ("model", "controls", "choices", "settings", "runs", "montecarlo", "security"):
        tree = ast.parse((Path(d.__file__).parent / f"{name}.py").read_text(encoding="utf-8"))
        top = {a.name.split(".")[0] for n in tree.body if isinstance(n, ast.Import) for a in n.names}
        top |= {(n.module or "").split(".")[0] for n in tree.body if isinstance(n, ast.ImportFrom)}
        assert not top & {"dash", "plotly", "flask", "matplotlib"}, name


def test_without_the_extra_the_command_says_what_to_install(monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "dash" else real(name, *a))
    assert cli(["dashboard"]) == 2
    assert capsys.readouterr().err == "ehservo: error: the dashboard needs dash: pip install 'ehservo[dashboard]'\n"


# ----------------------------------------------------------------------------- the trust boundary
# docs/dashboard.md, "Security model": the page is untrusted; these call the model and callbacks as a
# hand-crafted request would (tests/integration/test_dashboard_security.py sends the same to a live server).

def _marker(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[str, Path]:
    """A module on sys.path that writes a file when imported: the proof that nothing imported it."""
    name = f"ehservo_marker_{abs(hash(str(tmp_path))) % 10**8}"
    hit = tmp_path / "imported"
    (tmp_path / f"{name}.py").write_text(f"open({str(hit)!r}, 'w').write('x')\nclass X:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return name, hit


def test_an_import_path_from_the_page_is_refused_before_anything_is_imported(
        model: Model, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    name, hit = _marker(tmp_path, monkeypatch)
    path = f"{name}:X"
    attempts = [
        lambda: controller_override(path),
        lambda: model.base(SCENARIO, path),
        lambda: C.panel(model, SCENARIO, path),
        lambda: C.run_outputs(model, SCENARIO, path, [], [], []),
        lambda: model.from_page({"scenario": SCENARIO, "sets": [], "overrides": [["controller.laws", [path]]]}),
        lambda: model.from_page({"scenario": SCENARIO, "sets": [], "overrides": [["controller.type", path]]}),
        lambda: model.from_page({"scenario": SCENARIO, "sets": [f"controller.laws=[{path!r}]"], "overrides": []}),
        lambda: C.pins_after(model, L.PIN, {"scenario": SCENARIO, "sets": [],
                                            "overrides": [["controller.laws", [path]]]}, []),
        lambda: C.start_mc(model, {"scenario": SCENARIO, "sets": [], "overrides": [["plant.model", path]]},
                           "2", "1", "0.5", ""),
        lambda: C.export_toml(model, {"scenario": SCENARIO, "sets": [], "overrides": [["disturbance.type", path]]}),
        lambda: C.fuzzy_view(model, {"scenario": SCENARIO, "sets": [], "overrides": [["sim.method", path]]}),
        lambda: C.controller_menu(model, path),
    ]
    refused = 0
    for attempt in attempts:
        try:
            result = attempt()
        except ConfigError as exc:
            refused += 1
            assert "\n" not in C._message(exc)
        else:  # the page's own (sets were replaced by the server's): nothing of the path in it
            assert path not in str(result)
    assert refused >= len(attempts) - 1
    assert not hit.exists() and name not in sys.modules
    # the person who started the server can allow them: then the law is imported and used
    from ehservo.control.base import LAWS

    smc = LAWS.get("smc", "controller.laws")
    smc_path = f"{smc.__module__}:{smc.__qualname__}"
    with pytest.raises(ConfigError, match="import paths"):
        controller_override(smc_path)
    assert controller_override(smc_path, Policy(allow_imports=True)) == {"controller.laws": [smc_path]}
    with pytest.raises(ConfigError, match="not a control law"):  # allowed, imported, and still checked
        controller_override(path, Policy(allow_imports=True))
    assert hit.exists()


def test_with_allow_imports_the_page_may_name_a_law_by_import_path(model: Model) -> None:
    from ehservo.control.base import LAWS
    from ehservo.dashboard.application import create_app

    smc = LAWS.get("smc", "controller.laws")
    path = f"{smc.__module__}:{smc.__qualname__}"
    menu = [{"value": "", "label": "as in the scenario"}]
    with pytest.raises(ConfigError, match="import paths"):
        C.add_import_path(model, SCENARIO, path, menu)
    assert f"'{L.CONTROLLER_PATH}'" not in str(create_app(model=model, warm=False).layout)
    open_model = Model(SCENARIO, policy=Policy(allow_imports=True))
    assert f"'{L.CONTROLLER_PATH}'" in str(create_app(model=open_model, warm=False).layout)
    options, value = C.add_import_path(open_model, SCENARIO, f" {path} ", menu)
    assert value == path and options == [*menu, {"value": path, "label": f"{path} (import path)"}]
    settings = open_model.settings(SCENARIO, path, {f"controller.{smc.name}.K": "3000"})
    assert open_model.from_page(settings.to_json()) == settings
    assert open_model.scenario(settings).controller.laws[0].law is smc
    with pytest.raises(ConfigError, match="not a control law"):
        C.add_import_path(open_model, SCENARIO, "os:getcwd", menu)


def test_the_page_may_set_only_the_keys_of_its_panel(model: Model, tmp_path: Path) -> None:
    secret = tmp_path / "token.csv"
    secret.write_text("t,x\nTOKEN-4711,0\n")
    valid = model.settings(SCENARIO, "pid", {"controller.pid.Kp": "123.0", "plant.m": "30"})
    assert model.from_page(valid.to_json()) == valid  # what the server wrote comes back unchanged
    page = valid.to_json()
    page["sets"] = [f"reference.path={secret}"]  # the page's word on the start-up --set lines is ignored
    assert model.from_page(page).sets == ()
    attacks = [
        [["reference", {"type": "csv", "path": str(secret)}]],
        [["reference.type", "csv"], ["reference.path", str(secret)]],
        [["plant.file", str(secret)]],
        [["design.file", str(secret)]],
        [["controller.fuzzy-pi.system", str(secret)]],
        [["controller.laws", ["open-loop"]], ["controller.open-loop.file", str(secret)]],
        [["disturbance", {"type": "csv", "path": str(secret)}]],
        [["controller.smc.K", 3000.0], ["controller.smc.K", 1.0]],  # a key twice: not a record the server wrote
        [["controller.type", "pid"], ["controller.laws", ["smc"]]],
        [["controller.laws", ["smc", "fuzzy-pi"]]],
        [["plant.m", -1.0]],  # a key of the panel, outside its declared range
        [["sim.method", "rk45"]],
        [["scenario.name", "x"]],
        [["sensing.profile", str(secret)]],
        [["sensing.profile", "../../tmp/x.toml"]],
        [["controller.estimator.type", "os:getcwd"]],
        [["controller.estimator", {"type": "eso", "omega_o": 1.0}]],  # only a type: the keys are the panel's
        [["sensing.seed", 3]],  # the profile's, not a control
    ]
    for overrides in attacks:
        with pytest.raises(ConfigError) as err:
            model.from_page({"scenario": SCENARIO, "sets": [], "overrides": overrides})
        text = C._message(err.value)
        assert "TOKEN" not in text and str(tmp_path) not in text, text
    for scenario in (str(secret), "../paper-nominal", "builtin:paper-nominal"):
        with pytest.raises(ConfigError, match="not one this dashboard offers"):
            model.from_page({"scenario": scenario, "sets": [], "overrides": []})
    assert len(attacks) == 18


def test_files_only_inside_the_allowed_directory(tmp_path: Path) -> None:
    import shutil

    data = Path(__file__).parents[1] / "data" / "fis"
    allowed = tmp_path / "allowed"
    allowed.mkdir()
    shutil.copy(data / "servo_3x3.fis", allowed / "mine.fis")
    (allowed / "escape.fis").symlink_to(data / "servo_3x3.fis")  # inside by name, outside in fact
    key = "controller.fuzzy-pi.system"
    closed = Model(SCENARIO)
    assert key not in {c.key for c in closed.controls(SCENARIO)}
    with pytest.raises(ConfigError, match="not a control"):
        closed.settings(SCENARIO, "", {key: "mine.fis"})
    m = Model(SCENARIO, policy=Policy(files_dir=allowed))
    assert m.controls(SCENARIO)[0].key != key and key in {c.key for c in m.controls(SCENARIO)}
    s = m.settings(SCENARIO, "", {key: "mine.fis"})
    assert s.overrides[-1:] == ((key, str((allowed / "mine.fis").resolve())),)
    assert m.scenario(s).controller.law("fuzzy-pi").system_name
    messages = set()
    for outside in (str(data / "servo_3x3.fis"), "../allowed/../../etc/passwd", "escape.fis", "missing.fis",
                    "/etc/hostname"):
        with pytest.raises(ConfigError) as err:
            m.settings(SCENARIO, "", {key: outside})
        messages.add(str(err.value))
    assert messages == {f"{key}: must be an existing file inside the directory the server allows (--allow-files)"}
    assert key not in dict(m.settings(SCENARIO, "", {key: "paper"}).overrides)  # the built-in name is no file
    with pytest.raises(ConfigError, match="--allow-files: must be an existing directory"):
        Policy(files_dir=tmp_path / "nope")


def test_work_limits_are_checked_before_anything_runs(tmp_path: Path) -> None:
    import time

    limits = Limits(max_sim_time=10.0, max_steps=200_000, max_samples=20_000, max_rows=20_000, max_pins=2,
                    max_mc_runs=50, max_mc_steps=1_000_000)
    m = Model(SCENARIO, policy=Policy(limits=limits))
    cases = [({"sim.t_end": "600"}, "sim.t_end", "--max-sim-time"),
             ({"sim.t_end": "5.0", "sim.h": "1e-5"}, "sim.h", "--max-steps"),  # 500 000 steps
             ({"sim.t_end": "5.0", "controller.Ts": "1e-4"}, "controller.Ts", "--max-samples"),  # 50 000
             ({"sim.log_every": "1"}, "sim.log_every", "--max-rows")]  # 25 000 rows
    for values, key, flag in cases:
        t0 = time.perf_counter()
        with pytest.raises(ConfigError) as err:
            m.settings(SCENARIO, "", values)
        assert err.value.key == key and flag in str(err.value)
        assert time.perf_counter() - t0 < 0.5  # refused from the numbers alone
    # a hand-made record is refused in run() too, not only where the page's values are read
    with pytest.raises(ConfigError, match="--max-sim-time"):
        m.run(Settings(SCENARIO, (), (("sim.t_end", 600.0),)))
    assert not m.is_cached(Settings(SCENARIO, (), (("sim.t_end", 600.0),)))
    ok = m.settings(SCENARIO, "", {"sim.t_end": "3.0"})
    assert m.scenario(ok).sim.t_end == 3.0  # under the limits: the page may lengthen the run
    # pins: counted before any pinned run is rebuilt or run
    pin = {"label": "x", "settings": m.settings(SCENARIO, "", {"controller.smc.K": "3001.0"}).to_json()}
    with pytest.raises(ConfigError, match=r"3 pinned runs is over this dashboard's limit of 2.*--max-pins"):
        C.run_outputs(m, SCENARIO, "", [], [], [pin, pin, pin])
    assert not m.is_cached(Settings.from_json(pin["settings"]))
    with pytest.raises(ConfigError, match="--max-pins"):
        C.pins_after(m, L.PIN, ok.to_json(), [pin, pin])
    with pytest.raises(ConfigError, match="cannot read"):
        C.run_outputs(m, SCENARIO, "", [], [], ["not a pin"])  # type: ignore[list-item]  # as a page may send
    # Monte Carlo: runs, and runs x steps (25 000 steps per paper-nominal run)
    with pytest.raises(ConfigError, match=r"--n: must be an integer in \[1, 50\]"):
        m.start_monte_carlo(ok, "51", "1", "0.5", "")
    with pytest.raises(ConfigError, match="--max-mc-steps"):
        m.start_monte_carlo(m.settings(SCENARIO, "", {}), "41", "1", "0.5", "")
    for vary in ("sim.t_end=uniform:1:100", "plant.file=choice:/etc/passwd", "reference.path=choice:a,b"):
        with pytest.raises(ConfigError, match="--vary: may vary"):
            m.start_monte_carlo(ok, "2", "1", "0.5", vary)
    assert not m.jobs
    # the server's own scenario over a limit: refused at start, naming the flag to raise
    with pytest.raises(ConfigError, match=r"the scenario paper-nominal.*--max-sim-time"):
        Model(SCENARIO, policy=Policy(limits=Limits(max_sim_time=1.0)))


def test_overflowing_values_are_one_line_errors(model: Model) -> None:
    """plant.k_v=1e308 (an OverflowError in the page's slider, issue 20) and its kin: one line, or a run."""
    tiny = math.ulp(0.0)
    # was an OverflowError while building the page; now the scenario itself refuses a model (5) with an infinite b
    with pytest.raises(ConfigError, match=r"plant\.k_v: .*plant\.k_v=1e\+?308: they give a non-finite b_gain"):
        Model(SCENARIO, ["plant.k_v=1e308"]).warm()
    heavy = Model(SCENARIO, ["plant.m=1e308"])  # a finite model whose slider (two decades around it) would overflow
    m = next(c for c in heavy.controls(SCENARIO) if c.key == "plant.m")
    assert m.value == 1e308 and m.slider is None
    wide = Model(SCENARIO, ["plant.P_s=1e308"])  # a finite model whose run diverges at once, to 1e140 m/s
    view = wide.run(Settings(SCENARIO, ("plant.P_s=1e308",)))
    assert view.worst == "diverged"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # its huge last values overflow when scaled: no warning in the server's log
        assert F.signals_figure(view)["data"]
    with pytest.raises(ConfigError, match=r"plant\.A: the model's numbers cannot be computed with plant\.A=1e\+?308"):
        Model(SCENARIO, ["plant.A=1e308"]).warm()
    outcomes: dict[str, int] = {}
    for c in model.controls(SCENARIO):
        if c.section not in (SECTION_PLANT, SECTION_DESIGN) or c.kind != "float":
            continue
        for value in ("1e308", repr(tiny)):
            try:
                view = model.run(model.settings(SCENARIO, "", {c.key: value}))
                outcome = view.worst
            except ConfigError as exc:  # naming the key, or what it breaks (sim.h: the step is unstable, ...)
                assert "\n" not in str(exc) and re.match(r"[\w.-]+: ", str(exc)), str(exc)
                outcome = "refused"
            outcomes[outcome] = outcomes.get(outcome, 0) + 1
    assert outcomes.get("refused", 0) > 5 and sum(outcomes.values()) > 60, outcomes


def test_error_text_is_one_line_without_paths() -> None:
    from ehservo.dashboard.security import one_line

    shown = one_line("reference.path: cannot read '/home/me/.ssh/id_rsa' (see ~/notes/x.txt, ./a/b, "
                     "C:\\Users\\me\\t.csv)\nline two\x1b[31m")
    assert shown == "reference.path: cannot read '<path>' (see <path>, <path>, <path>) line two [31m"
    for keep in ("controller.smc.K: must be a finite number in [0, inf) m/s^3, got -1.0",
                 "controller.Ts: must be an integer multiple of sim.h (Ts/h = 1.5); |λ| = 3e4 1/s, N/(m/s)"):
        assert one_line(keep) == keep  # units and ratios are no paths
    assert len(one_line("x" * 10_000)) == 400


def test_host_and_origin_are_checked() -> None:
    from ehservo.dashboard.security import allowed_hosts, host_allowed, origin_allowed

    local = allowed_hosts("127.0.0.1")
    assert local == {"localhost", "127.0.0.1", "::1"}
    for host in ("127.0.0.1:8050", "localhost:1", "LOCALHOST.", "[::1]:8050", "::1"):
        assert host_allowed(host, local), host
    for bad in (None, "", "evil.example", "evil.example:8050", "127.0.0.1.evil.example", "localhost.evil.example",
                 "10.0.0.5:8050", "[::2]:1"):
        assert not host_allowed(bad, local), bad
    lan = allowed_hosts("0.0.0.0", ["rig-pc", "10.0.0.5"])
    assert lan == {"localhost", "127.0.0.1", "::1", "0.0.0.0", "rig-pc", "10.0.0.5"}  # not every name of the host
    assert allowed_hosts("10.0.0.5") == local | {"10.0.0.5"}
    assert origin_allowed(None, local) and origin_allowed("http://127.0.0.1:8050", local)
    for origin in ("null", "http://evil.example", "https://127.0.0.1.evil.example", "file://", "javascript:1"):
        assert not origin_allowed(origin, local), origin
    with pytest.raises(ConfigError, match="--allow-host"):
        allowed_hosts("127.0.0.1", ["http://x/"])


def test_the_app_refuses_other_hosts_and_unreadable_requests(model: Model) -> None:
    import json

    from ehservo.dashboard.application import create_app

    client = create_app(model=model, warm=False).server.test_client()
    assert client.get("/", headers={"Host": "127.0.0.1:8050"}).status_code == 200
    for headers in ({"Host": "evil.example:8050"}, {"Host": "127.0.0.1", "Origin": "http://evil.example"}):
        r = client.get("/", headers=headers)
        assert r.status_code == 403 and r.get_data(as_text=True).count("\n") == 1
        r = client.post("/_dash-update-component", headers=headers, json={"output": "pin-list.children"})
        assert r.status_code == 403
    ok = {"Host": "127.0.0.1:8050", "Origin": "http://127.0.0.1:8050"}
    for body in ({}, {"output": "no-such.children", "outputs": [], "inputs": []}, [1, 2]):
        r = client.post("/_dash-update-component", headers=ok, data=json.dumps(body), content_type="application/json")
        text = r.get_data(as_text=True)
        assert r.status_code == 400 and "Traceback" not in text and text.count("\n") == 1, text
    big = client.post("/_dash-update-component", headers=ok, data=b"x" * (3 * 1024 * 1024),
                      content_type="application/json")
    assert big.status_code == 413
    r = client.post("/_dash-update-component", headers=ok, json={
        "output": "pin-list.children", "outputs": {"id": "pin-list", "property": "children"},
        "inputs": [{"id": "pins", "property": "data", "value": []}], "changedPropIds": ["pins.data"]})
    assert r.status_code == 200  # the page's own requests pass


def test_the_command_checks_its_security_flags(capsys: pytest.CaptureFixture[str]) -> None:
    for args, message in ((["--max-steps", "lots"], "--max-steps: must be an integer, got 'lots'"),
                          (["--max-sim-time", "inf"], "--max-sim-time: must be a finite number"),
                          (["--max-pins", "-1"], "--max-pins: must be an integer in [0, 1e15]"),
                          (["--allow-files", "/no/such/dir"], "--allow-files: must be an existing directory"),
                          (["--allow-host", "a b"], "--allow-host: must be a host name"),
                          (["--max-sim-time", "1"], "over this dashboard's limit of 1 s"),
                          (["--set", "plant.A=1e308", "--port", "0"], "plant.A: the model's numbers cannot")):
        assert cli(["dashboard", *args]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err, err


def test_any_json_in_any_argument_is_a_one_line_refusal(model: Model) -> None:
    """What a hand-crafted request can put in each argument of each callback: never an exception of another kind
    (which would be an "internal error" and a traceback in the server's log)."""
    S = SCENARIO
    valid = model.settings(S, "", {}).to_json()
    weird: list[object] = [
        None, 1, -1.5, True, "", "x", S, [], [1], {}, {"a": 1}, [{"key": 1}], [{"type": "value", "key": "plant/m"}],
        {"scenario": S, "sets": "x", "overrides": "y"}, {"scenario": S, "sets": [], "overrides": [[1, 2]]},
        {"scenario": S, "sets": [], "overrides": [["plant.m"]]}, {"scenario": [S], "sets": [], "overrides": []},
        {"scenario": S, "sets": [], "overrides": [["plant.m", [1]]]},
        {"scenario": S, "sets": [], "overrides": [["controller.smc.switching", 3]]},
        {"scenario": S, "sets": [], "overrides": [["controller.laws", "smc"]]},
        {"scenario": S, "sets": [], "overrides": [["controller.type", ["smc"]]]},
        "a" * 100_000, 10**400, math.nan, math.inf,
    ]
    calls: list[tuple[str, Callable[[], object]]] = []
    for a in weird:
        calls += [("menu", lambda a=a: C.controller_menu(model, a)), ("panel", lambda a=a: C.panel(model, a, "")),
                  ("controller", lambda a=a: C.panel(model, S, a)),
                  ("pin", lambda a=a: C.pins_after(model, L.PIN, a, [])),
                  ("pins", lambda a=a: C.pins_after(model, L.PIN, None, a)), ("pin list", lambda a=a: C.pin_list(a)),
                  ("toml", lambda a=a: C.export_toml(model, a)), ("csv", lambda a=a: C.export_csv(model, a)),
                  ("fuzzy", lambda a=a: C.fuzzy_view(model, a)), ("poll", lambda a=a: C.poll_mc(model, a)),
                  ("import", lambda a=a: C.add_import_path(model, S, a, a)),
                  ("value", lambda a=a: C.run_outputs(model, S, "", [{"type": "value", "key": "plant/m"}], [a], [])),
                  ("id", lambda a=a: C.run_outputs(model, S, "", [a], ["24"], [])),
                  ("pinned", lambda a=a: C.run_outputs(model, S, "", [], [], [{"label": a, "settings": a}])),
                  ("profile", lambda a=a: C.run_outputs(model, S, "", [], [], [], a)),
                  ("estimator", lambda a=a: C.run_outputs(model, S, "", [], [], [], "rig", a)),
                  ("sensing panel", lambda a=a: C.panel(model, S, "", a, a)),
                  ("profile file", lambda a=a: C.add_profile_file(model, a, a))]
        for pos in range(5):
            run_args: list[Any] = [S, "", [], [], []]
            run_args[pos] = a
            calls.append((f"run[{pos}]", functools.partial(C.run_outputs, model, *run_args)))
        for pos in (1, 2, 3):  # N, seed, δ (a valid study runs: 2 runs)
            mc_args: list[Any] = [valid, "2", "1", "0.5", ""]
            mc_args[pos] = a
            calls.append((f"mc[{pos}]", functools.partial(C.start_mc, model, *mc_args)))
    failures = []
    for name, call in calls:
        try:
            call()
        except ConfigError as exc:
            assert "\n" not in C._message(exc)
        except Exception as exc:
            failures.append((name, type(exc).__name__))
        for job in list(model.jobs.values()):  # one study at a time: let a started one finish
            job._thread.join(timeout=60)
            assert job.error is None or not job.error.startswith("internal"), (name, job.error)
    assert not failures and len(calls) == 25 * 26


def test_a_menu_takes_only_what_it_offers(model: Model) -> None:
    """sim.method takes an import path in a file or --set; the page may send only the menu's names."""
    with pytest.raises(ConfigError, match=r"^sim\.method: must be one of the menu's 'rk4'") as err:
        model.settings(SCENARIO, "", {"sim.method": "ehservo.sim.integrators:RK4"})
    assert "\n" not in str(err.value)
    assert model.scenario(model.settings(SCENARIO, "", {"sim.method": "heun"})).sim.method == "heun"
