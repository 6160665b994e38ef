"""The dashboard in a real headless browser (Debian's chromium + chromedriver, driven by Selenium).

The server is ``ehservo dashboard`` itself, started as a user starts it (a free port,
127.0.0.1). The plotted data is read back from the page (the plotly div's ``data``: the
float64 arrays the server sent) and checked against runs of the command line:

- the page loads with no console errors;
- at a 1280 x 720 window every plot panel is inside the viewport beside the settings, without
  scrolling; the u axis stays within ±(u_max + margin) when the SMC's parts of u reach kilovolts
  (they get an axis of their own); a PID gets no empty S panel, and a Kd slider that changes the run;
- moving a slider (keyboard on its thumb) changes the value beside it, and the plotted data
  becomes exactly the run with that value;
- the exported scenario TOML, run with ``ehservo run``, reproduces every plotted signal bit
  for bit, and the exported CSV equals that run's signals.csv;
- a Monte Carlo from the page gives the table of ``ehservo montecarlo`` with the same seed
  (pass count and every histogram value);
- a bad value shows the validation message in a visible alert, the page stays whole;
- the page opens on the ``rig`` sensing profile with the estimator that fits (the command it
  shows says so), ``ideal`` is one choice away and is ``ehservo run`` of the scenario bit for
  bit, and an estimator that cannot serve the laws on the rig is a one-line alert.

Set ``EHSERVO_DASHBOARD_SCREENSHOTS=DIR`` to save screenshots of the views there (docs/img; all of them
with ``-m "slow or not slow"``). Two checks beyond the issue's list are marked slow (CI runs them).
Skips, saying why, where chromium, chromedriver, selenium or dash is missing.
"""

from __future__ import annotations

import base64
import csv
import io
import math
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
if not (os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER)):
    pytest.skip("chromium and chromium-driver are not installed (apt-get install chromium chromium-driver)",
                allow_module_level=True)
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install '.[test]')")
pytest.importorskip("dash", reason="dash is not installed (pip install '.[dashboard]')")

from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

from ehservo.cli import main as cli  # noqa: E402
from ehservo.dashboard.figures import U_MARGIN  # noqa: E402

#: the first start compiles the scenario's kernel when the cache is cold (5-60 s on a busy 2-core machine)
START_TIMEOUT_S = 300
#: one page update (a run is ~10-30 ms, the page's round trip a little more)
UPDATE_TIMEOUT_S = 30
MC_TIMEOUT_S = 120
SHOTS = os.environ.get("EHSERVO_DASHBOARD_SCREENSHOTS")
#: the browser window [px] of every test: the size issue 22's user found 4 of 6 plots in view at
#: (headless chromium leaves a viewport of about 1280 x 577 in it: the page must fit that)
WINDOW = (1280, 720)
#: a tenth of the plant's valve gain in the design model: the SMC's equivalent control and switching
#: term then run to ~2 kV before the ±10 V saturation (the "u panel at ±2000 V" of issue 22)
LOW_DESIGN_GAIN = "5e-06"
#: the smallest a panel's plotting area may be [px high] and the settings column [px wide]
MIN_PANEL_PX = 60
MIN_SETTINGS_PX = 300
#: arrow-key steps of the Kd slider (each 1/200 of 0 ... 5 V·s/m)
KD_STEPS = 8

#: where each panel of the signals figure is on the screen, and its y axis: from plotly's own layout
PANEL_BOXES = """
const gd = document.querySelector('#signals .js-plotly-plot');
if (!gd || !gd._fullLayout) { return null; }
const fl = gd._fullLayout, box = gd.getBoundingClientRect();
return Object.keys(fl).filter(k => /^yaxis[0-9]*$/.test(k)).map(k => {
    const ya = fl[k], xa = fl[ya.anchor.replace('x', 'xaxis')] || fl.xaxis;
    return {axis: k, overlaying: ya.overlaying || null, range: ya.range, top: box.top + ya._offset,
            bottom: box.top + ya._offset + ya._length, left: box.left + xa._offset,
            right: box.left + xa._offset + xa._length};
});
"""

#: the plotted traces as the server sent them: name, meta (signal, scale) and the y values
READ_TRACES = """
const gd = document.querySelector(arguments[0] + ' .js-plotly-plot');
if (!gd || !gd.data) { return null; }
const arr = a => (a && a.bdata !== undefined) ? {b64: a.bdata, dtype: a.dtype} : {list: Array.from(a || [])};
return gd.data.map(t => ({name: t.name, meta: t.meta || null, x: arr(t.x), y: arr(t.y)}));
"""


def _values(a: dict[str, Any]) -> np.ndarray:
    if "b64" in a:
        assert a["dtype"] == "f8"
        return np.frombuffer(base64.b64decode(a["b64"]), dtype="<f8")
    return np.asarray(a["list"], dtype=float)


@pytest.fixture(scope="module")
def server() -> Iterator[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "ehservo", "dashboard", "paper-nominal", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    url = None
    lines = []
    t0 = time.monotonic()
    assert proc.stdout is not None
    while time.monotonic() - t0 < START_TIMEOUT_S:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
        if m:
            url = m.group(1)
            break
    if url is None:
        proc.kill()
        pytest.fail("the dashboard did not start:\n" + "".join(lines))
    yield url
    proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    assert proc.returncode == 0, out
    assert "Traceback" not in out, out


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    downloads = tmp_path_factory.mktemp("downloads")
    opts = Options()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={WINDOW[0]},{WINDOW[1]}", "--disable-extensions", "--no-first-run"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    opts.add_experimental_option("prefs", {"download.default_directory": str(downloads),
                                           "download.prompt_for_download": False})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.execute_cdp_cmd("Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)})
    driver.downloads = downloads  # type: ignore[attr-defined]
    yield driver
    driver.quit()


def _load(browser: Any, url: str) -> None:
    browser.get(url)
    _wait(browser, lambda d: "completed" in d.find_element(By.ID, "status").text, START_TIMEOUT_S)
    _wait(browser, lambda d: _traces(d) is not None)


def _wait(browser: Any, cond: Any, timeout: float = UPDATE_TIMEOUT_S) -> Any:
    return WebDriverWait(browser, timeout, poll_frequency=0.1).until(cond)


def _traces(browser: Any, where: str = "#signals") -> list[dict[str, Any]] | None:
    return browser.execute_script(READ_TRACES, where)


def _current(traces: list[dict[str, Any]]) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """signal -> (t, plotted values, display scale) of the current run."""
    return {t["meta"]["signal"]: (_values(t["x"]), _values(t["y"]), t["meta"]["scale"])
            for t in traces if t["meta"] and t["meta"].get("run") == "current"}


def _errors(browser: Any) -> list[dict[str, Any]]:
    return [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]


def _control(browser: Any, key: str, kind: str = "value") -> Any:
    # a pattern-matching id is a JSON text, which no CSS selector escapes cleanly
    ident = f'{{"key":"{key.replace(".", "/")}","type":"{kind}"}}'
    element = browser.execute_script("return document.getElementById(arguments[0])", ident)
    assert element is not None, f"no {kind} control {key} on the page"
    return element


def _settled(browser: Any, read: Any, old: str, quiet_s: float = 1.0) -> str:
    """A value once it has changed from ``old`` and then stayed the same for ``quiet_s``."""
    _wait(browser, lambda d: read() != old)
    last, since = read(), time.monotonic()
    while time.monotonic() - since < quiet_s:
        time.sleep(0.1)
        now = read()
        if now != last:
            last, since = now, time.monotonic()
    return str(last)


def _type(box: Any, *keys: str) -> None:
    """Replace a text box's content as a person does (React ignores a programmatic clear())."""
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys(Keys.BACKSPACE, *keys)


def _read_csv(text: str) -> dict[str, np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    names = [h.split(" [")[0] for h in rows[0]]
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return {n: data[:, i] for i, n in enumerate(names)}


def _shot(browser: Any, name: str) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(Path(SHOTS) / f"dashboard-{name}.png"))


def _download(browser: Any, suffix: str, before: set[str]) -> Path:
    folder: Path = browser.downloads

    def ready(_: Any) -> Path | bool:
        new = [p for p in folder.iterdir() if p.name not in before and p.suffix == suffix]
        return new[0] if new else False

    return _wait(browser, ready)


def _choose(browser: Any, ident: str, label: str) -> None:
    """Pick a menu entry as a person does: open the menu, click the entry whose text starts with ``label``."""
    browser.find_element(By.ID, ident).click()
    option = _wait(browser, lambda d: next((o for o in d.find_elements(By.CSS_SELECTOR, "[role=option]")
                                            if o.is_displayed() and o.text.strip().startswith(label)), False))
    option.click()


def _page_command(browser: Any, out: Path) -> list[str]:
    """The ``ehservo run`` command the page shows, writing to ``out`` (argv without the program name)."""
    argv = shlex.split(browser.find_element(By.ID, "command").text)
    argv[argv.index("--out") + 1] = str(out)
    assert argv[:2] == ["ehservo", "run"], argv
    return argv[1:]


def test_the_page_loads_without_console_errors(server: str, browser: Any) -> None:
    _load(browser, server)
    shown = _current(_traces(browser) or [])
    assert {"x", "x_ref", "e1", "u", "u_eq", "u_sw", "u_fb", "S", "x_v", "p_L"} <= set(shown)
    status = browser.find_element(By.ID, "status").text
    # a person who opens the dashboard sees what a rig would do: the rig's sensors, the observer that fits
    assert status.startswith("completed: no diagnostics") and "sensing rig, estimator eso" in status, status
    assert browser.find_element(By.ID, "sensing").text.startswith("sensing 'rig': x (count 1e-06 m")
    command = browser.find_element(By.ID, "command").text
    assert "--set sensing.profile=rig --set controller.estimator.type=eso" in command
    assert browser.find_element(By.ID, "alert").get_attribute("hidden") is not None
    _shot(browser, "response")
    assert _errors(browser) == []


def _viewport(browser: Any) -> tuple[int, int]:
    width, height = browser.execute_script("return [window.innerWidth, window.innerHeight]")
    return int(width), int(height)


def _panels(browser: Any) -> list[dict[str, Any]]:
    return browser.execute_script(PANEL_BOXES) or []


def _u_axis(browser: Any) -> dict[str, Any]:
    """The y axis of the u panel (the axis the current run's u is drawn on)."""
    traces = browser.execute_script("return document.querySelector('#signals .js-plotly-plot').data"
                                    ".map(t => [t.meta && t.meta.run, t.meta && t.meta.signal, t.yaxis])")
    axis = next(a for run, name, a in traces if run == "current" and name == "u")
    return next(p for p in _panels(browser) if p["axis"] == "yaxis" + axis[1:])


def test_every_panel_is_in_view_at_1280x720(server: str, browser: Any) -> None:
    _load(browser, server)
    width, height = _viewport(browser)
    assert width == WINDOW[0] and height <= WINDOW[1]
    panels = [p for p in _panels(browser) if not p["overlaying"]]
    assert len(panels) == 6  # x, e1, u, S, x_v, p_L of the paper's SMC + fuzzy PI
    for p in panels:  # the whole plotting area of each, without scrolling
        assert 0 <= p["left"] < p["right"] <= width and 0 <= p["top"] < p["bottom"] <= height, p
        assert p["bottom"] - p["top"] >= MIN_PANEL_PX, p
    assert browser.execute_script("return [window.scrollY, document.documentElement.scrollHeight]") == [0, height]
    # the settings stay beside the plots, not under them
    left = browser.find_element(By.CSS_SELECTOR, ".left").rect
    assert left["x"] >= 0 and left["width"] >= MIN_SETTINGS_PX and left["x"] + left["width"] <= min(
        p["left"] for p in panels)
    assert _control(browser, "controller.smc.K").is_displayed()
    assert _errors(browser) == []


def test_the_u_axis_is_set_by_the_applied_control(server: str, browser: Any) -> None:
    _load(browser, server)
    u_max = 10.0  # plant.u_max of the paper's scenarios
    bound = u_max * (1.0 + U_MARGIN)
    lo, hi = _u_axis(browser)["range"]
    u = _current(_traces(browser) or [])["u"][1]
    assert -bound <= lo < float(np.min(u)) and float(np.max(u)) < hi <= bound, (lo, hi)
    # the controller designed on a valve of a tenth of the plant's gain: u_eq, u_sw to kilovolts
    browser.execute_script("document.getElementById('section-design').open = true")
    box = _control(browser, "design.k_v")
    browser.execute_script("arguments[0].scrollIntoView({block: 'center'})", box)  # in the settings' own scroll
    _type(box, LOW_DESIGN_GAIN, Keys.ENTER)
    status = browser.find_element(By.ID, "status")
    _wait(browser, lambda d: "WITH WARNINGS" in status.text and "saturation" in status.text)
    _wait(browser, lambda d: "design.k_v=" in d.find_element(By.ID, "command").text)
    time.sleep(0.5)  # plotly draws after the data arrives
    shown = _current(_traces(browser) or [])
    assert min(float(np.max(np.abs(shown[p][1]))) for p in ("u_eq", "u_sw")) > 100 * u_max
    u_axis = _u_axis(browser)
    assert u_axis["range"] == pytest.approx([-bound, bound])  # before: -3057 ... 491 V, u a flat line
    parts = next(p for p in _panels(browser) if p["overlaying"])  # the parts on their own axis, right
    assert parts["top"] == u_axis["top"] and max(abs(v) for v in parts["range"]) > 100 * u_max
    _shot(browser, "parts")  # with the design section open: the changed k_v in view
    _type(box, "5e-05", Keys.ENTER)  # back to the design's own gain
    _wait(browser, lambda d: "completed: no diagnostics" in status.text)
    browser.execute_script("document.getElementById('section-design').open = false")
    assert _errors(browser) == []


def test_pid_has_no_empty_panel_and_a_kd_slider(server: str, browser: Any, tmp_path: Path) -> None:
    _load(browser, server)
    status = browser.find_element(By.ID, "status")
    _choose(browser, "controller", "pid")
    _wait(browser, lambda d: "controller pid" in status.text and "completed" in status.text, START_TIMEOUT_S)
    _wait(browser, lambda d: "u_d" in _current(_traces(d) or []))
    time.sleep(0.5)
    panels = _panels(browser)
    traced = set(browser.execute_script("return document.querySelector('#signals .js-plotly-plot').data"
                                        ".map(t => t.yaxis.replace('y', 'yaxis'))"))
    assert {p["axis"] for p in panels} == traced and len(panels) == 5  # the PID logs no S: no S panel
    titles = browser.execute_script("return document.querySelector('#signals .js-plotly-plot')._fullLayout"
                                    ".annotations.map(a => a.text)")
    assert not any("sliding" in t for t in titles), titles
    width, height = _viewport(browser)
    assert all(0 <= p["top"] and p["bottom"] <= height and p["right"] <= width for p in panels)
    # Kd has a slider (0 by default had a text box only); moving it changes the run
    box = _control(browser, "controller.pid.Kd")
    assert box.get_attribute("value") == "0.0"
    before = _current(_traces(browser) or [])
    thumb = _control(browser, "controller.pid.Kd", "slider").find_element(By.CSS_SELECTOR, "[role=slider]")
    browser.execute_script("arguments[0].scrollIntoView({block: 'center'}); arguments[0].focus()", thumb)
    for _ in range(KD_STEPS):
        thumb.send_keys(Keys.ARROW_RIGHT)
    value = _settled(browser, lambda: box.get_attribute("value"), "0.0")
    assert float(value) == pytest.approx(KD_STEPS * 5.0 / 200), value  # a linear slider over 0 ... 5 V·s/m
    _wait(browser, lambda d: f"controller.pid.Kd={value}" in d.find_element(By.ID, "command").text)
    argv = _page_command(browser, tmp_path / "kd")
    assert cli(argv) == 0
    ref = _read_csv((tmp_path / "kd" / "signals.csv").read_text())
    _wait(browser, lambda d: np.array_equal(_current(_traces(d) or [])["u_d"][1], ref["u_d"]))
    after = _current(_traces(browser) or [])
    assert not np.any(before["u_d"][1]) and np.any(after["u_d"][1])
    assert not np.array_equal(after["e1"][1], before["e1"][1])
    _shot(browser, "pid")
    _choose(browser, "controller", "as in the scenario")
    _wait(browser, lambda d: "controller smc+fuzzy" in status.text)
    assert _errors(browser) == []


def test_moving_a_slider_changes_the_plotted_data(server: str, browser: Any, tmp_path: Path) -> None:
    _load(browser, server)
    before = _current(_traces(browser) or [])
    box = _control(browser, "controller.smc.K")
    assert box.get_attribute("value") == "3500.0"
    thumb = _control(browser, "controller.smc.K", "slider").find_element(By.CSS_SELECTOR, "[role=slider]")
    browser.execute_script("arguments[0].focus()", thumb)  # a click would also move it to the pointer
    for _ in range(5):
        thumb.send_keys(Keys.ARROW_RIGHT)
    value = _settled(browser, lambda: box.get_attribute("value"), "3500.0")
    # the box holds 10**p for a slider position p on the 0.01-decade grid, 4 significant digits
    # (log10(3500) = 3.544 lies between positions: dash 4 goes 3.55 … 3.59 = 3890.0 in five steps)
    p = round(math.log10(float(value)) / 0.01) * 0.01
    assert float(value) == float(f"{10 ** p:.4g}") and 3.55 <= p <= 3.595, value
    _wait(browser, lambda d: f"controller.smc.K={value}" in d.find_element(By.ID, "command").text)
    argv = _page_command(browser, tmp_path / "k")
    assert argv[1:2] == ["paper-nominal"] and "sensing.profile=rig" in argv  # on the rig, as plotted
    assert cli(argv) == 0
    ref = _read_csv((tmp_path / "k" / "signals.csv").read_text())
    # the plotted run becomes exactly the command line's run with that gain
    _wait(browser, lambda d: np.array_equal(_current(_traces(d) or [])["e1"][1], ref["e1"] * 1e6))
    after = _current(_traces(browser) or [])
    assert not np.array_equal(after["e1"][1], before["e1"][1])
    for name, (t, y, scale) in after.items():
        np.testing.assert_array_equal(t, ref["t"])
        np.testing.assert_array_equal(y, ref[name] * scale, err_msg=name)
    assert f"controller.smc.K={value}" in browser.find_element(By.ID, "command").text
    assert _errors(browser) == []


def test_the_exported_toml_reproduces_the_shown_signals(server: str, browser: Any, tmp_path: Path) -> None:
    _load(browser, server)
    browser.find_element(By.CSS_SELECTOR, "#section-plant summary").click()
    old = _current(_traces(browser) or [])["x"][1]
    box = _control(browser, "plant.m")
    _type(box, "96", Keys.ENTER)  # four times the load the controller was designed for
    _wait(browser, lambda d: not np.array_equal(_current(_traces(d) or [])["x"][1], old))
    shown = _current(_traces(browser) or [])
    seen = {p.name for p in browser.downloads.iterdir()}
    browser.find_element(By.ID, "export-toml").click()
    toml = _download(browser, ".toml", seen)
    browser.find_element(By.ID, "export-csv").click()
    csv_file = _download(browser, ".csv", seen)
    text = toml.read_text()
    assert "\nm = 96.0" in text.split("[design]")[0] and "\nm = 24.0" in text.split("[design]")[1]
    assert cli(["run", str(toml), "--out", str(tmp_path / "run")]) == 0
    ref = _read_csv((tmp_path / "run" / "signals.csv").read_text())
    assert len(shown) >= 10
    for name, (t, y, scale) in shown.items():
        np.testing.assert_array_equal(t, ref["t"])
        np.testing.assert_array_equal(y, ref[name] * scale, err_msg=name)
    exported = _read_csv(csv_file.read_text())
    assert set(shown) <= set(exported)
    for name, values in exported.items():
        np.testing.assert_array_equal(values, ref[name], err_msg=name)
    browser.find_element(By.ID, "pin").click()
    _wait(browser, lambda d: "#1 plant.m=96" in d.find_element(By.ID, "pin-list").text)
    _type(box, "24", Keys.ENTER)  # back to the design's mass: the pinned heavy run stays, dotted
    _wait(browser, lambda d: any(t["meta"] and t["meta"]["run"] == "pin1" for t in _traces(d) or [])
          and np.array_equal(_current(_traces(d) or [])["x"][1], old))
    pinned = [t for t in _traces(browser) or [] if t["meta"] and t["meta"]["run"] == "pin1"]
    np.testing.assert_array_equal(_values(next(t for t in pinned if t["meta"]["signal"] == "x")["y"]),
                                  ref["x"] * 1e3)
    browser.execute_script("document.getElementById('section-plant').open = false")
    _shot(browser, "pinned")
    assert _errors(browser) == []


def test_a_monte_carlo_from_the_page_matches_the_cli(server: str, browser: Any, tmp_path: Path) -> None:
    _load(browser, server)
    browser.find_element(By.XPATH, "//*[contains(@class,'tab') and normalize-space()='Monte Carlo']").click()
    for ident, value in (("mc-n", "6"), ("mc-seed", "7")):
        _type(browser.find_element(By.ID, ident), value)
    browser.find_element(By.ID, "mc-start").click()
    _wait(browser, lambda d: "pass rate" in d.find_element(By.ID, "mc-summary").text, MC_TIMEOUT_S)
    _wait(browser, lambda d: _traces(d, "#mc-hist"))
    _shot(browser, "montecarlo")
    command = browser.find_element(By.ID, "mc-command").text
    argv = shlex.split(command)
    assert argv[argv.index("--n") + 1] == "6" and argv[argv.index("--seed") + 1] == "7", command
    assert argv[:3] == ["ehservo", "montecarlo", "paper-nominal"] and "--seed" in argv and "7" in argv
    out = tmp_path / "mc"
    argv[argv.index("--out") + 1] = str(out)
    assert cli([*argv[1:], "--workers", "1", "--no-progress"]) == 0
    lines = [line for line in (out / "table.csv").read_text().splitlines() if not line.startswith("#")]
    rows = list(csv.DictReader(lines))
    table = {name.split(" [")[0]: np.array([float(r[name]) for r in rows]) for name in rows[0]
             if name.split(" [")[0] in ("pass", "rms_e1", "max_abs_e1", "ss_max_abs_e1", "max_abs_S")}
    status = [r[next(n for n in rows[0] if n.startswith("status"))] for r in rows]
    n_pass = int(np.sum(table["pass"] == 1.0))
    assert f"({n_pass} of 6 runs pass" in browser.find_element(By.ID, "mc-interval").text
    counts = ", ".join(f"{s} {status.count(s)}" for s in dict.fromkeys(status))
    assert browser.find_element(By.ID, "mc-status").text == f"status: {counts}"
    for trace in _traces(browser, "#mc-hist") or []:
        name, scale = trace["meta"]["metric"], trace["meta"]["scale"]
        values = table[name][np.isfinite(table[name])]
        np.testing.assert_array_equal(_values(trace["x"]), values * scale, err_msg=name)
    assert _errors(browser) == []


def test_ideal_is_one_choice_away_and_is_ehservo_run(server: str, browser: Any, tmp_path: Path) -> None:
    _load(browser, server)
    rig = _current(_traces(browser) or [])
    status = browser.find_element(By.ID, "status")
    _choose(browser, "sensing-profile", "ideal")
    _wait(browser, lambda d: "sensing ideal, estimator direct" in status.text and "completed" in status.text)
    _wait(browser, lambda d: not np.array_equal(_current(_traces(d) or [])["e1"][1], rig["e1"][1]))
    assert cli(["run", "paper-nominal", "--out", str(tmp_path / "ideal")]) == 0  # the scenario as published
    ref = _read_csv((tmp_path / "ideal" / "signals.csv").read_text())
    shown = _current(_traces(browser) or [])
    for name, (t, y, scale) in shown.items():
        np.testing.assert_array_equal(t, ref["t"])
        np.testing.assert_array_equal(y, ref[name] * scale, err_msg=name)
    assert "--set sensing.profile=ideal" in browser.find_element(By.ID, "command").text
    _shot(browser, "ideal")
    # an estimator that cannot give the SMC its velocity and acceleration on the rig: one line, no run
    _choose(browser, "sensing-profile", "rig")
    _wait(browser, lambda d: "sensing rig, estimator eso" in status.text)
    _choose(browser, "estimator", "direct")
    alert = browser.find_element(By.ID, "alert")
    _wait(browser, lambda d: alert.is_displayed() and "law 'smc' needs velocity (v), acceleration (a)" in alert.text)
    assert alert.text.startswith("controller.estimator.type: ") and "\n" not in alert.text.strip()
    assert "Traceback" not in browser.page_source
    _choose(browser, "estimator", "auto")
    _wait(browser, lambda d: not alert.is_displayed() and "sensing rig, estimator eso" in status.text)
    assert _errors(browser) == []


def test_a_bad_value_shows_a_visible_message(server: str, browser: Any) -> None:
    _load(browser, server)
    browser.find_element(By.CSS_SELECTOR, "#section-plant summary").click()
    box = _control(browser, "plant.m")
    alert = browser.find_element(By.ID, "alert")
    for bad, expected in (("-5", "plant.m: must be a finite number in (0, inf) kg, got -5.0"),
                          ("heavy", "plant.m: must be a finite number in (0, inf), got 'heavy' (str)")):
        _type(box, bad, Keys.ENTER)
        _wait(browser, lambda d, text=expected: alert.is_displayed() and text in alert.text)
        assert "NOT RUN" in browser.find_element(By.ID, "status").text
        assert _traces(browser) is not None  # the last valid plots stay
    _shot(browser, "rejected")
    _type(box, "24", Keys.ENTER)
    _wait(browser, lambda d: not alert.is_displayed() and "completed" in d.find_element(By.ID, "status").text)
    assert "Traceback" not in browser.page_source
    assert _errors(browser) == []


@pytest.mark.slow  # the status logic is tested without a browser too (test_dashboard_callbacks.py)
def test_a_run_at_a_limit_is_flagged(server: str, browser: Any) -> None:
    _load(browser, server)
    browser.find_element(By.CSS_SELECTOR, "#section-plant summary").click()
    _type(_control(browser, "plant.u_max"), "0.5", Keys.ENTER)  # an amplifier that saturates at 0.5 V
    status = browser.find_element(By.ID, "status")
    _wait(browser, lambda d: "WITH WARNINGS: saturation" in status.text)
    assert "status warning" in (status.get_attribute("class") or "")
    assert "saturat" in browser.find_element(By.ID, "diagnostics").text
    names = {t["name"] for t in _traces(browser) or []}
    assert "u_cmd" in names  # the command before saturation, dotted
    browser.execute_script("document.getElementById('section-plant').open = false")
    _shot(browser, "warning")
    assert _errors(browser) == []


@pytest.mark.slow
def test_the_fuzzy_map_of_the_controller(server: str, browser: Any) -> None:
    _load(browser, server)
    browser.find_element(By.XPATH, "//*[contains(@class,'tab') and normalize-space()='Fuzzy map']").click()
    _wait(browser, lambda d: _traces(d, "#fuzzy-surface-fuzzy-pi"))
    surface = _traces(browser, "#fuzzy-surface-fuzzy-pi") or []
    assert len(surface) == 1
    sets = _traces(browser, "#fuzzy-sets-fuzzy-pi") or []
    from ehservo.fuzzy.toml_form import load_system

    paper = load_system("paper", "fuzzy").system
    terms = {t for var in (*paper.input_list, paper.output) for t in var.term_names}
    assert {t["name"] for t in sets} == terms
    time.sleep(1.0)  # the 3-D surface draws in WebGL after the data arrives
    _shot(browser, "fuzzy")
    assert _errors(browser) == []
