"""The command line: outputs, exit codes, and clean one-line errors with exit status 2 for bad input."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ehservo.cli import codes, main
from ehservo.plant.symmetric import Symmetric, SymmetricParams

REQUIRED_COLUMNS = ["t", "x_ref", "x", "v", "a", "p_L", "x_v", "z", "u", "F_f", "F_ext"]


def _run(capsys, *argv: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_run_writes_signals_and_run_json(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "o"
    code, stdout, err = _run(capsys, "run", "paper-nominal", "--out", str(out), "--set", "sim.t_end=0.2")
    assert code == codes.OK, err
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
    assert math.isfinite(run["metrics"]["rms_e1"]) and run["metric_units"]["rms_e1"] == "m"
    assert run["diagnostics"] == []  # a clean run: recorded, and empty
    # what was printed: the design rule, the status, the one-line metric summary
    lines = stdout.splitlines()
    assert lines[0].startswith("plant.* = simulated plant, design.* = ")
    assert any(line.startswith("paper-nominal: completed") for line in lines)
    summary = [line for line in lines if line.startswith("metrics: ")]
    assert len(summary) == 1 and "RMS e1" in summary[0] and "max|e1|" in summary[0]
    assert "steady state" in summary[0] and "u in [" in summary[0]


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
    assert run["config"]["controller"]["open-loop"]["signal"] == "chirp"


def _warning_scenario(tmp_path: Path) -> Path:
    """A reference that does not start where the plant rests: a warning diagnostic, not a failure."""
    f = tmp_path / "offset.toml"
    f.write_text('[sim]\nt_end = 0.05\nh = 1e-4\n[controller]\ntype = "smc"\n'
                 '[reference]\ntype = "constant"\nx0 = 0.002\n')
    return f


def test_warnings_are_printed_and_fail_only_under_strict(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    f = _warning_scenario(tmp_path)
    code, out, _ = _run(capsys, "run", str(f), "--out", str(tmp_path / "a"))
    assert code == codes.OK
    warnings = [line for line in out.splitlines() if line.startswith("warning: ")]
    assert any("reference does not start at the initial state" in w for w in warnings), out
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    recorded = {d["code"]: d for d in run["diagnostics"]}
    assert recorded["reference_start"]["severity"] == "warning"
    assert len(warnings) == sum(d["severity"] == "warning" for d in recorded.values())
    code, _, _ = _run(capsys, "run", str(f), "--out", str(tmp_path / "b"), "--strict")
    assert code == codes.WARNINGS == 3
    assert (tmp_path / "b" / "run.json").is_file()  # written all the same
    # a clean run under --strict is OK
    code, _, _ = _run(capsys, "run", "paper-nominal", "--out", str(tmp_path / "c"), "--set", "sim.t_end=0.1",
                      "--strict")
    assert code == codes.OK


def test_run_help_documents_the_exit_codes(capsys) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SystemExit) as exc:
        main(["run", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "exit status:" in out
    for code, word in ((codes.OK, "completed"), (codes.FAILED, "diverged"), (codes.USAGE, "bad input"),
                       (codes.WARNINGS, "--strict"), (codes.INTERRUPTED, "interrupted")):
        assert re.search(rf"^\s+{code}\s+.*{re.escape(word)}", out, re.MULTILINE), (code, out)


def test_params_and_scenarios_listing(capsys) -> None:  # type: ignore[no-untyped-def]
    code, out, _ = _run(capsys, "params")
    assert code == 0
    symbols = [line[2:].split()[0] for line in out.splitlines() if line[:2] in ("  ", "* ")]
    for sym in ("P_s", "sigma_0", "k_v", "omega_v", "u_max"):
        assert sym in symbols
    assert "N/m" in out and "paper Table 1" in out
    assert "plant.* = simulated plant" in out  # the design rule line
    assert not any(line.startswith("* ") for line in out.splitlines())  # nominal: nothing differs
    code, out, _ = _run(capsys, "scenarios")
    assert code == 0 and "paper-nominal" in out and "paper-disturbance" in out


def _param_row(out: str, symbol: str) -> list[str]:
    for line in out.splitlines():
        cells = line[2:].split()
        if line[:2] in ("  ", "* ") and cells and cells[0] == symbol:
            return [line[0], *cells]
    raise AssertionError(f"no row for {symbol}:\n{out}")


@pytest.mark.parametrize(
    "sets,plant_m,design_m,marked",
    [
        ([], "24", "24", False),
        (["plant.m=48"], "48", "24", True),
        (["design.m=48"], "24", "48", True),
        (["plant.m=48", "design.follows_plant=true"], "48", "48", False),
    ],
)
def test_params_shows_plant_and_design_side_by_side(capsys, sets, plant_m, design_m, marked) -> None:  # type: ignore[no-untyped-def]
    argv = ["params", "--scenario", "paper-nominal"]
    for s in sets:
        argv += ["--set", s]
    code, out, _ = _run(capsys, *argv)
    assert code == 0
    row = _param_row(out, "m")
    assert row[2:5] == [plant_m, design_m, "kg"]
    assert (row[0] == "*") is marked
    assert _param_row(out, "k_v")[0] == " "  # only the row that differs is marked
    if marked:
        assert "plant differs from design in: m" in out
    if "design.follows_plant=true" in sets:
        assert "design follows the plant" in out


def test_params_from_a_parameter_file(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    tables = SymmetricParams.default().with_overrides({"m": 30.0}).to_mapping()
    lines = []
    for group, table in tables.items():
        lines.append(f"[{group}]")
        lines += [f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v!r}" for k, v in table.items()]
    f = tmp_path / "rig.toml"
    f.write_text("\n".join(lines) + "\n")
    code, out, _ = _run(capsys, "params", "--file", str(f))
    assert code == 0
    # the file is the plant and, as the nominal set, the design
    assert _param_row(out, "m")[:5] == [" ", "m", "30", "30", "kg"]


def test_laws_listing_and_one_law(capsys) -> None:  # type: ignore[no-untyped-def]
    from ehservo.control import COMPOSITES, LAWS

    code, out, _ = _run(capsys, "laws")
    assert code == 0
    for name in LAWS.names():
        assert re.search(rf"^\s+{re.escape(name)}\s", out, re.MULTILINE), name
    for ctype in COMPOSITES:
        assert ctype in out
    code, out, _ = _run(capsys, "laws", "smc")
    assert code == 0
    for key in ("controller.smc.K", "controller.smc.lambda", "controller.smc.phi", "controller.smc.switching",
                "controller.Ts",
                "controller.type", "controller.laws"):
        assert re.search(rf"^\s+{re.escape(key)}\s", out, re.MULTILINE), key
    k_row = next(line for line in out.splitlines() if line.strip().startswith("controller.smc.K "))
    assert "m/s^3" in k_row and "3500" in k_row and "paper section 6" in k_row and "switching gain" in k_row
    assert "[0, inf)" in k_row
    code, out, _ = _run(capsys, "laws", "fuzzy-pi")
    assert code == 0 and "controller.fuzzy-pi.N_e1" in out and "u_fb" in out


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
    (["run", "paper-nominal", "--set", "design.foo=1"], r"design\.foo: unknown key"),
    (["run", "paper-nominal", "--set", "controller.type=fuzzy"], r"controller\.type: unknown controller"),
    (["run", "paper-nominal", "--set", "controller.K=3000"],
     r"controller\.K: unknown key; each law has its own table: did you mean 'controller\.smc\.K'"),
    (["run", "paper-nominal", "--set", "controller.Ts=3.5e-4"], r"controller\.Ts: must be an integer multiple"),
    (["run", "paper-nominal", "--set", "sim.h=1e-3"], r"sim\.h: step .* too large"),
    (["run", "paper-nominal", "--set", "sim.methd=rk4"], r"sim\.methd: unknown key; did you mean 'sim\.method'"),
    (["run", "paper-nominal", "--set", "simulation.h=1e-5"], r"simulation: unknown key"),
    (["run", "paper-nominal", "--set", "noequals"], r"key=value"),
    (["params", "--file", "/nonexistent/p.toml"], r"cannot read parameter file"),
    (["params", "--set", "design.foo=1"], r"design\.foo: unknown key"),
    (["laws", "smx"], r"laws: unknown control law 'smx' \(did you mean 'smc'\?\)"),
    (["fuzzy-table", "--n", "1"], r"--n: grid size must be an integer in \[2, 2001\], got 1"),
    (["fuzzy-table", "--n", "5000"], r"--n: grid size must be an integer in \[2, 2001\], got 5000"),
]


@pytest.mark.parametrize("argv,match", BAD)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path: Path, capsys, argv, match) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "out"
    if argv[0] == "run":
        argv = [*argv[:2], "--out", str(out), *argv[2:]]
    if argv[0] == "fuzzy-table":
        argv = [*argv, "--out", str(out / "t.csv")]
    code, _, err = _run(capsys, *argv)
    assert code == codes.USAGE
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ehservo: error: "), err
    assert re.search(match, lines[0]), lines[0]
    assert "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("bad_out", ["file", "under-file"])
def test_bad_out_is_reported_before_simulating(tmp_path: Path, capsys, bad_out: str) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "a-file"
    f.write_text("not a directory")
    target = f if bad_out == "file" else f / "sub"
    code, out, err = _run(capsys, "run", "paper-nominal", "--out", str(target))
    assert code == codes.USAGE
    assert err.startswith("ehservo: error: --out: ") and len(err.strip().splitlines()) == 1
    assert "completed" not in out  # nothing was simulated
    assert f.read_text() == "not a directory"


def test_malformed_and_missing_scenario_files(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller\ntype = 'smc'")
    code, _, err = _run(capsys, "run", str(bad), "--out", str(tmp_path / "o"))
    assert code == 2 and "malformed TOML" in err and len(err.strip().splitlines()) == 1
    code, _, err = _run(capsys, "run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"))
    assert code == 2 and "cannot read TOML file" in err and "missing.toml" in err and len(err.strip().splitlines()) == 1
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[controller]\ntype = 'smc'\n[controller.smc]\nK = 'big'\n")
    code, _, err = _run(capsys, "run", str(wrong), "--out", str(tmp_path / "o"))
    assert code == 2 and "controller.smc.K" in err
    old_style = tmp_path / "old.toml"
    old_style.write_text("[controller]\ntype = 'smc'\nK = 3000.0\n")
    code, _, err = _run(capsys, "run", str(old_style), "--out", str(tmp_path / "o"))
    assert code == 2 and "controller.K" in err and "did you mean 'controller.smc.K'" in err
    assert not (tmp_path / "o").exists()


SECTIONS = {
    "plant": ["m", "k", "P_s", "beta_e", "k_v", "omega_v", "C_d", "sigma_0", "x_stop"],
    "design": ["m", "k", "P_s", "beta_e", "k_v", "C_d", "sigma_0"],
    "controller": ["smc.K", "smc.lambda", "smc.phi", "fuzzy-pi.N_e1", "fuzzy-pi.N_e2", "fuzzy-pi.N_du", "Ts",
                   "pid.Kp", "estimator.type"],
    "sensing": ["position.resolution", "position.noise_std", "pressure.f_c", "delay", "seed"],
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
@given(prefix=st.sampled_from(["plant", "design"]),
       name=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12))
def test_property_unknown_keys_are_rejected(prefix: str, name: str) -> None:
    from ehservo.errors import ConfigError
    from ehservo.scenario import load_scenario

    if name in SymmetricParams.symbols() or name in ("file", "model", "follows_plant"):
        return
    with pytest.raises(ConfigError, match=rf"^{prefix}\.{name}: unknown key"):
        load_scenario("paper-nominal", [f"{prefix}.{name}=1.0"])


def test_run_records_one_meaning_per_key(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    code, out, _ = _run(capsys, "run", "paper-nominal", "--out", str(tmp_path), "--set", "sim.t_end=0.05",
                        "--set", "plant.m=48")
    assert code == 0
    assert "plant differs from design in: m" in out.splitlines()[0]
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["config"]["plant"]["m"] == 48.0 and run["config"]["design"]["m"] == 24.0


def test_diverged_run_exits_1_and_says_when(tmp_path: Path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    original = Symmetric.divergence_limits.__func__  # type: ignore[attr-defined]

    def tight(cls, p):  # type: ignore[no-untyped-def]
        lim = original(cls, p).copy()
        lim[0] = 0.01
        return lim

    monkeypatch.setattr(Symmetric, "divergence_limits", classmethod(tight))
    code, _, err = _run(capsys, "run", "paper-nominal", "--out", str(tmp_path))
    assert code == codes.FAILED and "diverged at t = " in err and "state x " in err
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["status"] == "diverged"
    assert (tmp_path / "signals.csv").is_file()  # the files are written all the same


def test_scenario_file_with_relative_data_files(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    d = tmp_path / "rig"
    d.mkdir()
    (d / "u.csv").write_text("t,u\n0.0,0.0\n0.01,0.5\n")
    (d / "load.csv").write_text("t,F\n0.0,0.0\n0.02,100.0\n")
    (d / "exp.toml").write_text(
        '[sim]\nt_end = 0.03\nh = 1e-4\n'
        '[controller]\ntype = "open-loop"\n[controller.open-loop]\nsignal = "csv"\nfile = "u.csv"\n'
        '[disturbance]\ntype = "csv"\npath = "load.csv"\n'
    )
    code, _, err = _run(capsys, "run", str(d / "exp.toml"), "--out", str(tmp_path / "o"))
    assert code == 0, err
    data = np.genfromtxt(tmp_path / "o" / "signals.csv", delimiter=",", names=True)
    assert data["u_V"][11] == 0.5 and data["F_ext_N"][-1] == pytest.approx(100.0)
