"""The command line: outputs, and clean one-line errors with exit status 2 for bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ehservo.cli import main

REQUIRED_COLUMNS = ["t", "x_ref", "x", "v", "a", "p_L", "x_v", "z", "u", "F_f", "F_ext"]


def _run(capsys, *argv: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_run_writes_signals_and_run_json(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "o"
    code, _, err = _run(capsys, "run", "paper-nominal", "--out", str(out), "--set", "sim.t_end=0.2")
    assert code == 0, err
    header = (out / "signals.csv").read_text().splitlines()[0].split(",")
    names = [h.split(" [")[0] for h in header]
    for col in [*REQUIRED_COLUMNS, "u_eq", "u_sw", "u_fb", "S"]:
        assert col in names
    assert "x [m]" in header and "p_L [Pa]" in header
    data = np.loadtxt(out / "signals.csv", delimiter=",", skiprows=1)
    assert data.shape == (201, len(header))
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "completed" and run["ehservo_version"]
    assert run["config"]["controller"]["type"] == "smc+fuzzy"
    assert run["config"]["sim"]["t_end"] == 0.2
    assert run["config"]["plant"]["P_s"] == 1.034e7
    assert math.isfinite(run["metrics"]["rms_e1"])


def test_run_smc_alone_has_no_fuzzy_signal(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    code, _, _ = _run(capsys, "run", "paper-nominal", "--out", str(tmp_path), "--set", "controller.type=smc",
                      "--set", "sim.t_end=0.1")
    assert code == 0
    header = (tmp_path / "signals.csv").read_text().splitlines()[0]
    assert "u_fb" not in header and "S [" in header


def test_chirp_open_loop_scenario(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    code, _, _ = _run(capsys, "run", "chirp-open-loop", "--out", str(tmp_path), "--set", "sim.t_end=0.3")
    assert code == 0
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["config"]["controller"]["signal"] == "chirp"


def test_params_and_scenarios_listing(capsys) -> None:  # type: ignore[no-untyped-def]
    code, out, _ = _run(capsys, "params")
    assert code == 0
    for sym in ("plant.P_s", "plant.sigma_0", "plant.k_v", "plant.omega_v", "plant.u_max"):
        assert sym in out
    assert "N/m" in out and "paper Table 1" in out
    code, out, _ = _run(capsys, "scenarios")
    assert code == 0 and "paper-nominal" in out and "paper-disturbance" in out


def test_fuzzy_table(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "t.csv"
    code, _, _ = _run(capsys, "fuzzy-table", "--n", "5", "--out", str(f))
    assert code == 0
    data = np.genfromtxt(f, delimiter=",", names=True)
    assert data.dtype.names == ("E", "CE", "du") and data.size == 25
    assert abs(data["du"][12]) < 1e-12  # centre of the grid: du(0, 0) = 0


BAD = [
    (["run", "no-such-scenario"], r"unknown scenario 'no-such-scenario'"),
    (["run", "paper-nominal", "--set", "plant.kv=1e-5"], r"plant\.kv: unknown key; did you mean 'plant\.k_v'"),
    (["run", "paper-nominal", "--set", "plant.m=-3"], r"plant\.m: must be a finite number in \(0, inf\) kg"),
    (["run", "paper-nominal", "--set", "plant.m=nan"], r"plant\.m: must be a finite number"),
    (["run", "paper-nominal", "--set", "plant.m=heavy"], r"plant\.m: must be a finite number .*'heavy'"),
    (["run", "paper-nominal", "--set", "controller.type=fuzzy"], r"controller\.type: unknown controller"),
    (["run", "paper-nominal", "--set", "controller.Ts=3.5e-4"], r"controller\.Ts: must be an integer multiple"),
    (["run", "paper-nominal", "--set", "sim.h=1e-3"], r"sim\.h: step .* too large"),
    (["run", "paper-nominal", "--set", "sim.methd=rk4"], r"sim\.methd: unknown key; did you mean 'sim\.method'"),
    (["run", "paper-nominal", "--set", "simulation.h=1e-5"], r"simulation: unknown key"),
    (["run", "paper-nominal", "--set", "noequals"], r"key=value"),
    (["params", "--file", "/nonexistent/p.toml"], r"cannot read parameter file"),
]


@pytest.mark.parametrize("argv,match", BAD)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path: Path, capsys, argv, match) -> None:  # type: ignore[no-untyped-def]
    import re

    out = tmp_path / "out"
    if argv[0] == "run":
        argv = [*argv[:2], "--out", str(out), *argv[2:]]
    code, _, err = _run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ehservo: error: "), err
    assert re.search(match, lines[0]), lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_malformed_and_missing_scenario_files(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller\ntype = 'smc'")
    code, _, err = _run(capsys, "run", str(bad), "--out", str(tmp_path / "o"))
    assert code == 2 and "malformed TOML" in err and len(err.strip().splitlines()) == 1
    code, _, err = _run(capsys, "run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"))
    assert code == 2 and "cannot read scenario file" in err
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[controller]\ntype = 'smc'\nK = 'big'\n")
    code, _, err = _run(capsys, "run", str(wrong), "--out", str(tmp_path / "o"))
    assert code == 2 and "controller.K" in err
    assert not (tmp_path / "o").exists()


SECTIONS = {
    "plant": ["m", "k", "P_s", "beta_e", "k_v", "omega_v", "C_d", "sigma_0", "x_stop"],
    "controller": ["K", "lambda", "phi", "N_e1", "N_e2", "N_du", "Ts", "Kp"],
    "sim": ["t_end", "h", "log_every"],
}
BAD_VALUES = st.sampled_from(["nan", "inf", "-inf", "-1.0", "'text'", "true", "[1, 2]", "-1e30"])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(section=st.sampled_from(sorted(SECTIONS)), data=st.data(), value=BAD_VALUES)
def test_property_bad_values_give_clean_errors(tmp_path_factory, capsys, section, data, value) -> None:  # type: ignore[no-untyped-def]
    key = data.draw(st.sampled_from(SECTIONS[section]))
    out = tmp_path_factory.mktemp("o") / "out"
    short = [] if (section, key) == ("sim", "t_end") else ["--set", "sim.t_end=0.05"]
    code = main(["run", "paper-nominal", "--out", str(out), *short, "--set", f"{section}.{key}={value}"])
    _, err = capsys.readouterr()
    if code == 0:  # every value drawn is invalid for every key drawn
        pytest.fail(f"{section}.{key}={value} was accepted")
    assert code == 2, err
    assert err.startswith("ehservo: error: ") and len(err.strip().splitlines()) == 1
    assert f"{section}.{key}" in err
    assert not out.exists()


@settings(max_examples=40, deadline=None)
@given(st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12))
def test_property_unknown_keys_are_rejected(name: str) -> None:
    from ehservo.errors import ConfigError
    from ehservo.params import PlantParams
    from ehservo.scenarios import load_scenario

    if name in PlantParams.symbols() or name == "file":
        return
    with pytest.raises(ConfigError, match=rf"plant\.{name}: unknown key"):
        load_scenario("paper-nominal", [f"plant.{name}=1.0"])


def test_diverged_run_exits_1_and_says_when(tmp_path: Path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from ehservo import engine

    original = engine.state_limits

    def tight(p):  # type: ignore[no-untyped-def]
        lim = original(p).copy()
        lim[0] = 0.01
        return lim

    monkeypatch.setattr(engine, "state_limits", tight)
    code, _, err = _run(capsys, "run", "paper-nominal", "--out", str(tmp_path))
    assert code == 1 and "diverged at t = " in err
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["status"] == "diverged"


def test_scenario_file_with_relative_data_files(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    d = tmp_path / "rig"
    d.mkdir()
    (d / "u.csv").write_text("t,u\n0.0,0.0\n0.01,0.5\n")
    (d / "load.csv").write_text("t,F\n0.0,0.0\n0.02,100.0\n")
    (d / "exp.toml").write_text(
        '[sim]\nt_end = 0.03\nh = 1e-4\n'
        '[controller]\ntype = "open-loop"\nsignal = "csv"\nfile = "u.csv"\n'
        '[disturbance]\ntype = "csv"\npath = "load.csv"\n'
    )
    code, _, err = _run(capsys, "run", str(d / "exp.toml"), "--out", str(tmp_path / "o"))
    assert code == 0, err
    data = np.genfromtxt(tmp_path / "o" / "signals.csv", delimiter=",", names=True)
    assert data["u_V"][11] == 0.5 and data["F_ext_N"][-1] == pytest.approx(100.0)
