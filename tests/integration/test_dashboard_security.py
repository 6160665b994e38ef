"""The dashboard's trust boundary, against a live server (docs/dashboard.md, "Security model"; issue 20).

``ehservo dashboard`` is started as a user starts it (127.0.0.1, a free port) and sent
hand-crafted POSTs to Dash's ``/_dash-update-component`` endpoint, encoded as the page's
renderer encodes them (the callback's ``output`` string from ``/_dash-dependencies``, the
``outputs``, ``inputs`` and ``state`` lists with ids, properties and values). No browser is
needed: that is the point, a request need not come from the page. Checked:

- an import path, in every callback that takes a controller or settings, is refused and no
  module is imported (a marker module on the server's path writes a file when imported);
- a file path (csv reference, parameter file, .fis, open-loop CSV, a scenario file) is
  refused (the CSV is a valid reference: a server that read it would have run it), and
  neither the file's contents nor its path appear in any response;
- a request whose Host header (DNS rebinding) or Origin is not this server's gets 403;
- an over-limit simulated time, too many pins and an oversized Monte Carlo are refused in
  well under a second;
- malformed requests get a one-line 400; the server logs no traceback for any of it.
"""

from __future__ import annotations

import http.client
import json
import os
import re
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("dash", reason="the dashboard extra is not installed (pip install '.[dashboard]')")

#: the first start may compile the scenario's kernel (a cold cache on a busy 2-core machine)
START_TIMEOUT_S = 300
#: a refused request is answered from the numbers alone: no run, no import, no file
REFUSED_WITHIN_S = 2.0
SCENARIO = "paper-nominal"


@dataclass
class Live:
    """A running dashboard and what the attacks must not reach."""

    host: str
    port: int
    deps: dict[str, dict[str, Any]]
    marker_module: str
    marker_file: Path
    secret_dir: Path
    secret_csv: Path
    token: str
    log: list[str] = field(default_factory=list)
    responses: list[str] = field(default_factory=list)

    def request(self, method: str, path: str, body: bytes | None = None,
                headers: dict[str, str] | None = None) -> tuple[int, str, float]:
        conn = http.client.HTTPConnection(self.host, self.port, timeout=60)
        hdrs = {"Host": f"{self.host}:{self.port}", **(headers or {})}
        if body is not None:
            hdrs.setdefault("Content-Type", "application/json")
        t0 = time.perf_counter()
        try:
            conn.request(method, path, body=body, headers=hdrs)
            resp = conn.getresponse()
            text = resp.read().decode("utf-8", "replace")
        finally:
            conn.close()
        elapsed = time.perf_counter() - t0
        self.responses.append(text)
        return resp.status, text, elapsed

    def callback(self, first_output: str, inputs: list[Any], state: list[Any] | None = None,
                 headers: dict[str, str] | None = None) -> tuple[int, dict[str, Any], float]:
        """POST one callback as the renderer does; returns the status, the response's props by id, the time."""
        dep = self.deps[first_output]
        outputs = []
        for part in dep["output"].strip(".").split("..."):
            ident, prop = part.rsplit(".", 1)
            outputs.append({"id": ident, "property": prop})
        changed = []
        for item in inputs:
            for one in item if isinstance(item, list) else [item]:
                key = one["id"] if isinstance(one["id"], str) else json.dumps(one["id"], sort_keys=True)
                changed.append(f"{key}.{one['property']}")
        body = {"output": dep["output"], "outputs": outputs if len(outputs) > 1 else outputs[0],
                "inputs": inputs, "state": state or [], "changedPropIds": changed[:1]}
        status, text, elapsed = self.request("POST", "/_dash-update-component", json.dumps(body).encode(), headers)
        props: dict[str, Any] = {}
        if status == 200 and text:
            props = json.loads(text).get("response", {})
        return status, props, elapsed


def _value_inputs(values: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The run callback's pattern-matched inputs and states for override keys and their page values."""
    ids = [{"type": "value", "key": k.replace(".", "/")} for k in values]
    return ([{"id": i, "property": "value", "value": v} for i, v in zip(ids, values.values())],
            [{"id": i, "property": "id", "value": i} for i in ids])


def _settings(overrides: list[list[Any]], sets: list[str] | None = None,
              scenario: str = SCENARIO) -> dict[str, Any]:
    return {"scenario": scenario, "sets": sets or [], "overrides": overrides}


def run_request(live: Live, values: dict[str, Any] | None = None, pins: Any = None, controller: str = "",
                scenario: str = SCENARIO, headers: dict[str, str] | None = None, profile: Any = "rig",
                estimator: Any = "auto") -> tuple[int, dict[str, Any], float]:
    inputs, states = _value_inputs(values or {})
    return live.callback("signals.figure", [inputs, {"id": "pins", "property": "data", "value": pins or []}],
                         [states, {"id": "scenario", "property": "value", "value": scenario},
                          {"id": "controller", "property": "value", "value": controller},
                          {"id": "sensing-profile", "property": "value", "value": profile},
                          {"id": "estimator", "property": "value", "value": estimator}], headers)


def panel_request(live: Live, controller: Any = "", profile: Any = "rig",
                  estimator: Any = "auto") -> tuple[int, dict[str, Any], float]:
    return live.callback("panel.children", [{"id": "scenario", "property": "value", "value": SCENARIO},
                                            {"id": "controller", "property": "value", "value": controller},
                                            {"id": "sensing-profile", "property": "value", "value": profile},
                                            {"id": "estimator", "property": "value", "value": estimator}])


def alert(props: dict[str, Any], component: str = "alert") -> str:
    shown = props.get(component, {})
    return str(shown.get("children", "")) if not shown.get("hidden", True) else ""


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    root = tmp_path_factory.mktemp("dashboard-security")
    probe_dir = root / "probe"
    probe_dir.mkdir()
    marker_module = f"ehservo_probe_{secrets.token_hex(4)}"
    marker_file = root / "IMPORTED"
    (probe_dir / f"{marker_module}.py").write_text(
        f"open({str(marker_file)!r}, 'w').write('imported')\nclass X:\n    name = 'x'\n", encoding="utf-8")
    secret_dir = root / "private"
    secret_dir.mkdir()
    token = f"TOKEN_{secrets.token_hex(8)}"
    secret_csv = secret_dir / "reference.csv"
    # a valid reference (a server that read it would run it, so a refusal is the proof it was not used),
    # with the token as a column name: any echo of the file would show it
    rows = "".join(f"{0.5 * i:g},{0.01 * min(i, 6 - i):g},1\n" for i in range(7))
    secret_csv.write_text(f"t,x,{token}\n{rows}", encoding="utf-8")
    secret_csv.chmod(0o600)
    (secret_dir / "scenario.toml").write_text(
        f'[reference]\ntype = "csv"\npath = "{secret_csv}"\n', encoding="utf-8")
    # the server can import the marker (it is on its path): only the trust boundary keeps it from doing so
    env = {**os.environ, "PYTHONUNBUFFERED": "1",
           "PYTHONPATH": os.pathsep.join(p for p in (str(probe_dir), os.environ.get("PYTHONPATH", "")) if p)}
    proc = subprocess.Popen([sys.executable, "-m", "ehservo", "dashboard", SCENARIO, "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=root)
    assert proc.stdout is not None
    log: list[str] = []
    url = None
    t0 = time.monotonic()
    while time.monotonic() - t0 < START_TIMEOUT_S:
        line = proc.stdout.readline()
        if not line:
            break
        log.append(line)
        m = re.search(r"at http://(127\.0\.0\.1):(\d+)/", line)
        if m:
            url = (m.group(1), int(m.group(2)))
            break
    if url is None:
        proc.kill()
        pytest.fail("the dashboard did not start:\n" + "".join(log))
    reader = threading.Thread(target=lambda: log.extend(iter(proc.stdout.readline, "")), daemon=True)  # type: ignore[union-attr]
    reader.start()
    conn = http.client.HTTPConnection(*url, timeout=60)
    conn.request("GET", "/_dash-dependencies", headers={"Host": f"{url[0]}:{url[1]}"})
    deps_list = json.loads(conn.getresponse().read())
    conn.close()
    deps = {d["output"].strip(".").split("...")[0].rsplit("@", 1)[0]: d for d in deps_list}
    server = Live(url[0], url[1], deps, marker_module, marker_file, secret_dir, secret_csv, token, log)
    yield server
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    reader.join(timeout=5)
    out = "".join(log)
    assert proc.returncode == 0, out
    assert "Traceback" not in out, out  # no request made the server fail, not even in its log
    assert not marker_file.exists(), "a request made the server import the marker module"
    assert all(token not in r for r in server.responses)


def _refused(status: int, props: dict[str, Any], component: str = "alert") -> str:
    """The one-line message a refused callback shows (and that it is one)."""
    assert status == 200, (status, props)
    text = alert(props, component)
    assert text and "\n" not in text and "Traceback" not in text, props
    return text


def test_an_import_path_is_refused_and_nothing_is_imported(live: Live) -> None:
    path = f"{live.marker_module}:X"
    cases: list[tuple[str, Any]] = []
    # the controller menu and panel take the names the page offers
    s, p, _ = panel_request(live, controller=path)
    assert s == 200 and "import paths" in str(p["panel"]["children"])
    # nor as the estimator, in the menu, the run or a pinned record (only registered names)
    s, p, _ = panel_request(live, estimator=path)
    assert s == 200 and "must be auto or a registered estimator" in str(p["panel"]["children"])
    cases.append(("run estimator", run_request(live, estimator=path)))
    for key, est in (("controller.estimator.type", path), ("controller.estimator", {"type": path})):
        cases.append((f"pin {key}", run_request(live, pins=[{"label": "x", "settings": _settings([[key, est]])}])))
    s, p, _ = live.callback("controller.options", [{"id": "scenario", "property": "value", "value": path}])
    assert s == 200 and "not one this dashboard offers" in str(p["description"]["children"])
    # the run: as the controller, and inside pinned settings (every key that takes a registered name)
    cases.append(("run controller", run_request(live, controller=path)))
    for key, value in (("controller.laws", [path]), ("controller.type", path), ("plant.model", path),
                       ("design.model", path), ("disturbance.type", path), ("reference.type", path),
                       ("sim.method", path)):
        pin = {"label": "x", "settings": _settings([[key, value]])}
        cases.append((f"pin {key}", run_request(live, pins=[pin])))
    for name, (status, props, elapsed) in cases:
        _refused(status, props)
        assert elapsed < REFUSED_WITHIN_S, name
    # the page's record of the start-up --set lines is not the server's: replaced, so nothing to import
    pin = {"label": "x", "settings": _settings([], sets=[f"controller.laws=['{path}']"])}
    status, props, _ = run_request(live, pins=[pin])
    assert status == 200 and not alert(props) and props["status"]["children"].startswith("completed")
    # pin, export, Monte Carlo and fuzzy-map requests take settings from the page: each is rebuilt
    bad = _settings([["controller.laws", [path]]])
    s, p, _ = live.callback("pins.data", [{"id": "pin", "property": "n_clicks", "value": 1},
                                          {"id": "clear-pins", "property": "n_clicks", "value": None}],
                            [{"id": "settings", "property": "data", "value": bad},
                             {"id": "pins", "property": "data", "value": []}])
    _refused(s, p, "export-alert")
    s, p, _ = live.callback("download-toml.data", [{"id": "export-toml", "property": "n_clicks", "value": 1}],
                            [{"id": "settings", "property": "data", "value": bad}])
    _refused(s, p, "export-alert")
    s, p, _ = live.callback("download-csv.data", [{"id": "export-csv", "property": "n_clicks", "value": 1}],
                            [{"id": "settings", "property": "data", "value": _settings([["plant.model", path]])}])
    _refused(s, p, "export-alert")
    for settings, vary in ((bad, ""), (_settings([]), f"plant.model=choice:{path}")):
        s, p, _ = live.callback("mc-job.data", [{"id": "mc-start", "property": "n_clicks", "value": 1}], [
            {"id": "settings", "property": "data", "value": settings},
            {"id": "mc-n", "property": "value", "value": "2"}, {"id": "mc-seed", "property": "value", "value": "1"},
            {"id": "mc-uncertainty", "property": "value", "value": "0.5"},
            {"id": "mc-vary", "property": "value", "value": vary}])
        _refused(s, p, "mc-alert")
    s, p, _ = live.callback("fuzzy.children", [{"id": "fuzzy-trigger", "property": "data",
                                                "value": {"settings": _settings([["controller.type", path]])}}])
    assert s == 200 and "controller menu" in str(p["fuzzy"]["children"])
    assert not live.marker_file.exists()
    assert live.marker_module not in "".join(live.log)  # not even a failed import attempt in the log


def test_a_file_path_is_refused_and_never_read(live: Live) -> None:
    csv = str(live.secret_csv)
    pinned: list[list[list[Any]]] = [
        [["reference", {"type": "csv", "path": csv}]],
        [["reference.type", "csv"], ["reference.path", csv]],
        [["disturbance", {"type": "csv", "path": csv}]],
        [["plant.file", csv]],
        [["design.file", csv]],
        [["controller.fuzzy-pi.system", csv]],
        [["controller.laws", ["open-loop"]], ["controller.open-loop.signal", "csv"],
         ["controller.open-loop.file", csv]],
    ]
    texts = []
    for overrides in pinned:
        status, props, elapsed = run_request(live, pins=[{"label": "x", "settings": _settings(overrides)}])
        texts.append(_refused(status, props))
        assert elapsed < REFUSED_WITHIN_S
    # as a value of the panel (the page has no such control without --allow-files)
    for values, controller in (({"controller.fuzzy-pi.system": csv}, ""),
                               ({"controller.open-loop.file": csv}, "open-loop")):
        status, props, _ = run_request(live, values, controller=controller)
        texts.append(_refused(status, props))
    # as a scenario: only the server's own and the built-in ones are offered
    for scenario in (str(live.secret_dir / "scenario.toml"), csv):
        status, props, _ = run_request(live, scenario=scenario)
        texts.append(_refused(status, props))
        s, p, _ = live.callback("controller.options", [{"id": "scenario", "property": "value", "value": scenario}])
        texts.append(str(p["description"]["children"]))
    s, p, _ = live.callback("mc-job.data", [{"id": "mc-start", "property": "n_clicks", "value": 1}], [
        {"id": "settings", "property": "data", "value": _settings([])},
        {"id": "mc-n", "property": "value", "value": "2"}, {"id": "mc-seed", "property": "value", "value": "1"},
        {"id": "mc-uncertainty", "property": "value", "value": "0.5"},
        {"id": "mc-vary", "property": "value", "value": f"reference.path=choice:{csv}"}])
    texts.append(_refused(s, p, "mc-alert"))
    # as a sensing profile: only the shipped names (the server has no --allow-files), nothing is read
    profile = live.secret_dir / "profile.toml"
    profile.write_text(f"# {live.token}\n[sensing]\ndelay = 0\n", encoding="utf-8")
    for name in (str(profile), "../private/profile.toml", "private/profile.toml"):
        status, props, elapsed = run_request(live, profile=name)
        texts.append(_refused(status, props))
        assert texts[-1].startswith("sensing.profile: must be a sensing profile this dashboard offers: ideal, "
                                    "position-only, rig") and elapsed < REFUSED_WITHIN_S
        s, p, _ = panel_request(live, profile=name)
        texts.append(str(p["panel"]["children"]))
        pin = {"label": "x", "settings": _settings([["sensing.profile", name]])}
        texts.append(_refused(*run_request(live, pins=[pin])[:2]))
    assert len(texts) == 23
    for text in texts:
        assert live.token not in text and str(live.secret_dir) not in text, text
    assert all(live.token not in r and str(live.secret_dir) not in r for r in live.responses)


def test_a_wrong_host_or_origin_is_refused(live: Live) -> None:
    for name in (f"127.0.0.1:{live.port}", f"localhost:{live.port}", f"[::1]:{live.port}"):
        status, _, _ = live.request("GET", "/", headers={"Host": name})
        assert status == 200, name
    for headers in ({"Host": f"evil.example:{live.port}"}, {"Host": f"127.0.0.1.evil.example:{live.port}"},
                    {"Host": f"192.0.2.7:{live.port}"}, {"Origin": "http://evil.example"}, {"Origin": "null"}):
        status, text, _ = live.request("GET", "/", headers=headers)
        assert status == 403 and text.count("\n") == 1, (headers, status, text)
        status, props, elapsed = run_request(live, {"sim.t_end": "3.0"}, headers=headers)
        assert status == 403 and not props and elapsed < REFUSED_WITHIN_S
        status, _, _ = live.request("GET", "/_dash-layout", headers=headers)
        assert status == 403


def test_an_over_limit_simulated_time_is_refused_quickly(live: Live) -> None:
    # 600 s at h = 1e-5 (6e7 steps): 16.5 s and 1.2 GB on the server before issue 20
    status, props, elapsed = run_request(live, {"sim.t_end": "600", "sim.h": "1e-5"})
    text = _refused(status, props)
    assert text.startswith("sim.t_end: 600 s of simulated time is over this dashboard's limit of 60 s")
    assert "--max-sim-time" in text and elapsed < REFUSED_WITHIN_S, elapsed
    status, props, elapsed = run_request(live, {"sim.t_end": "50", "sim.h": "1e-5"})  # 5e6 steps
    assert "--max-steps" in _refused(status, props) and elapsed < REFUSED_WITHIN_S
    pin = {"label": "x", "settings": _settings([["sim.t_end", 600.0]])}
    status, props, elapsed = run_request(live, pins=[pin])
    assert "--max-sim-time" in _refused(status, props) and elapsed < REFUSED_WITHIN_S
    s, p, elapsed = live.callback("mc-job.data", [{"id": "mc-start", "property": "n_clicks", "value": 1}], [
        {"id": "settings", "property": "data", "value": _settings([])},
        {"id": "mc-n", "property": "value", "value": "100000"}, {"id": "mc-seed", "property": "value", "value": "1"},
        {"id": "mc-uncertainty", "property": "value", "value": "0.5"},
        {"id": "mc-vary", "property": "value", "value": ""}])
    assert "--n: must be an integer in [1, 2000]" in _refused(s, p, "mc-alert") and elapsed < REFUSED_WITHIN_S
    # within the limits the same request runs
    status, props, _ = run_request(live, {"sim.t_end": "3.0"})
    assert status == 200 and not alert(props) and props["status"]["children"].startswith("completed")


def test_pins_over_the_limit_are_refused(live: Live) -> None:
    good = {"label": "K", "settings": _settings([["controller.smc.K", 3001.0]])}
    status, props, elapsed = run_request(live, pins=[good] * 20)
    text = _refused(status, props)
    assert text.startswith("pin: 20 pinned runs is over this dashboard's limit of 6") and "--max-pins" in text
    assert elapsed < REFUSED_WITHIN_S
    status, props, _ = run_request(live, pins=[good] * 6)  # at the limit: drawn
    assert status == 200 and not alert(props)
    assert len([t for t in props["signals"]["figure"]["data"] if t["meta"]["run"] == "pin6"]) > 0
    s, p, _ = live.callback("pins.data", [{"id": "pin", "property": "n_clicks", "value": 1},
                                          {"id": "clear-pins", "property": "n_clicks", "value": None}],
                            [{"id": "settings", "property": "data", "value": good["settings"]},
                             {"id": "pins", "property": "data", "value": [good] * 6}])
    assert "--max-pins" in _refused(s, p, "export-alert")


def test_malformed_requests_get_one_line(live: Live) -> None:
    for body in (b"not json", b"{}", b"[]", json.dumps({"output": "no-such.children"}).encode(),
                 json.dumps({"output": "pin-list.children", "inputs": "x"}).encode()):
        status, text, _ = live.request("POST", "/_dash-update-component", body)
        assert status == 400 and text.count("\n") == 1 and "Traceback" not in text, (body, status, text)
    status, props, _ = run_request(live, {"plant.m": {"$gt": 1}})
    assert "plant.m" in _refused(status, props)
