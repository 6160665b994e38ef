"""Issue 22, silent traps of a first contact: each was a run that "completed" or a help text that misled.

None of these tests compiles a kernel: they stop at loading, validating or printing.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ehservo.cli import codes, main
from ehservo.errors import ConfigError
from ehservo.scenario import builtin_names, is_closed_loop, load_scenario, scenario


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# -- 1. a closed-loop scenario file without [reference] -------------------------------------------


@pytest.mark.parametrize("text", ["", '[controller]\ntype = "pid"\n', "[sim]\nt_end = 0.01\n"])
def test_scenario_file_without_reference_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "o"
    code, stdout, err = _run(capsys, "run", str(path), "--out", str(out))
    assert code == codes.USAGE
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ehservo: error: reference: missing table")
    assert "[reference]" in lines[0] and "type = " in lines[0] and "reference.type=constant" in lines[0]
    assert not out.exists() and "completed" not in stdout


def test_reference_given_by_set_or_not_needed_loads(tmp_path: Path) -> None:
    empty = tmp_path / "empty.toml"
    empty.write_text("", encoding="utf-8")
    sc = load_scenario(empty, ["reference.type=constant", "reference.x0=0.001"])
    assert sc.reference.to_config() == {"type": "constant", "x0": 0.001}
    # an open-loop experiment tracks nothing: no reference needed
    open_loop = tmp_path / "ol.toml"
    open_loop.write_text('[controller]\ntype = "open-loop"\n', encoding="utf-8")
    assert not is_closed_loop(load_scenario(open_loop))
    # a closed-loop law put on an open-loop scenario needs one again
    with pytest.raises(ConfigError) as info:
        load_scenario(open_loop, ["controller.type=smc"])
    assert info.value.key == "reference"
    # every built-in scenario loads (the open-loop ones have no [reference])
    for name in builtin_names():
        load_scenario(name)
    # tables built in Python keep the documented default (a constant reference at sim.x0)
    assert scenario(controller={"type": "smc"}).reference.to_config() == {"type": "constant", "x0": 0.0}


# -- 2. a --set of a key of a law not in use -----------------------------------------------------

UNUSED = ["--set", "controller.smc.K=3000", "--set", "controller.type=pid"]


def test_set_of_a_law_not_in_use_warns_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["params", "--scenario", "paper-nominal", *UNUSED], ["params", *UNUSED]):
        code, _, err = _run(capsys, *argv)
        assert code == codes.OK
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("ehservo: warning: controller.smc.K: law 'smc' is not in use")
        assert "pid" in lines[0]
    # a key of a law in use says nothing
    code, _, err = _run(capsys, "params", "--scenario", "paper-nominal", "--set", "controller.smc.K=3000")
    assert code == codes.OK and err == ""
    with pytest.warns(UserWarning, match="controller.fuzzy-pi.N_e1: law 'fuzzy-pi' is not in use"):
        sc = load_scenario("paper-nominal", ["controller.type=smc", "controller.fuzzy-pi.N_e1=1000"])
    assert sc.controller.law_names == ("smc",)


def test_set_of_a_law_not_in_use_is_an_error_under_strict(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    code, _, err = _run(capsys, "run", "paper-nominal", "--strict", "--out", str(out), *UNUSED)
    assert code == codes.USAGE
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ehservo: error: controller.smc.K: law 'smc' is not in use")
    assert not out.exists()
    with pytest.raises(ConfigError) as info:
        load_scenario("paper-nominal", ["controller.smc.K=3000", "controller.type=pid"], strict=True)
    assert info.value.key == "controller.smc.K"


# -- 3. a .fis whose input universes do not cover the normalised inputs [-1, 1] --------------------

DATA = Path(__file__).resolve().parents[1] / "data" / "fis"


def _fis_with_input_range(tmp_path: Path, lo: float, hi: float) -> Path:
    """The paper's system with both input universes [lo, hi] (the output left as it is)."""
    inputs, output = (DATA / "paper.fis").read_text(encoding="utf-8").split("[Output1]")
    path = tmp_path / f"u_{lo:g}_{hi:g}.fis"
    path.write_text(inputs.replace("Range=[-1 1]", f"Range=[{lo:g} {hi:g}]") + "[Output1]" + output,
                    encoding="utf-8")
    return path


def test_fis_universe_on_one_side_of_zero_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ehservo.control.fuzzy_pi import FuzzyPIConfig

    fis = _fis_with_input_range(tmp_path, 0.0, 10.0)
    out = tmp_path / "o"
    code, _, err = _run(capsys, "run", "paper-nominal", "--out", str(out),
                        "--set", f'controller.fuzzy-pi.system="{fis}"')
    assert code == codes.USAGE and not out.exists()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ehservo: error: controller.fuzzy-pi.system: input 1 'E'")
    assert "[0, 10]" in lines[0] and "[-1, 1]" in lines[0]
    with pytest.raises(ConfigError, match=r"universe \[0, 10\]"):
        FuzzyPIConfig(system=str(fis))
    # the paper's own file, and wider universes, are accepted silently
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        FuzzyPIConfig(system=str(DATA / "paper.fis"))
        FuzzyPIConfig(system=str(_fis_with_input_range(tmp_path, -2.0, 2.0)))


def test_fis_universe_narrower_than_normalised_inputs_warns(tmp_path: Path) -> None:
    from ehservo.control.fuzzy_pi import FuzzyPIConfig

    with pytest.warns(UserWarning) as record:
        FuzzyPIConfig(system=str(_fis_with_input_range(tmp_path, -0.5, 0.5)))
    texts = [str(w.message) for w in record]
    assert len(texts) == 2 and all("universe [-0.5, 0.5]" in t for t in texts)
    assert "input 1 'E'" in texts[0] and "input 2 'CE'" in texts[1]


# -- 4. help and docs that disagree with the program; references --------------------------------


def test_set_reference_type_drops_the_old_type_keys_and_names_the_new_ones() -> None:
    # paper-nominal's reference is a sequence (x0, moves): switching the type used to fail on reference.x0
    with pytest.raises(ConfigError) as info:
        load_scenario("paper-nominal", ["reference.type=sine"])
    assert info.value.key == "reference.amplitude"
    assert "type 'sine' needs reference.amplitude" in info.value.message and "reference.frequency" in info.value.message
    assert "x0" not in info.value.message
    sc = load_scenario("paper-nominal", ["reference.type=sine", "reference.amplitude=0.002", "reference.frequency=2"])
    assert sc.reference.to_config() == {"type": "sine", "amplitude": 0.002, "frequency": 2.0, "offset": 0.0,
                                        "phase": 0.0}
    # the same type keeps the file's keys; disturbance.type switches the same way
    assert load_scenario("paper-nominal", ["reference.type=sequence"]).reference == load_scenario(
        "paper-nominal").reference
    assert load_scenario("paper-disturbance", ["disturbance.type=none"]).disturbance.to_config() == {"type": "none"}


def test_step_reference_is_an_honest_step_with_a_warning() -> None:
    import numpy as np

    from ehservo.inputs.feasibility import check_feasibility
    from ehservo.inputs.reference import Step

    with pytest.warns(UserWarning, match="'step' jumps by 0.002 m at t = 0.1 s"):
        sc = load_scenario("paper-nominal", ["reference.type=step", "reference.x1=0.002", "reference.t0=0.1"])
    ref = sc.reference
    assert isinstance(ref, Step) and ref.to_config() == {"type": "step", "x0": 0.0, "x1": 0.002, "t0": 0.1}
    values = ref.evaluate(np.array([0.0, 0.0999, 0.1, 0.5]))
    assert values[0].tolist() == [0.0, 0.0, 0.002, 0.002] and not values[1:].any()
    feas = check_feasibility(ref)
    assert not feas.fits and any("jumps" in r for r in feas.reasons)
    with pytest.warns(UserWarning):
        at_start = Step(x1=0.002, t0=0.0)
    assert not check_feasibility(at_start).fits
    assert check_feasibility(Step(x0=0.001, x1=0.001)).fits  # no jump: a constant, no warning either


def test_help_names_the_real_subcommands_and_directories(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    fuzzy = next(line for line in out.splitlines() if line.strip().startswith("fuzzy"))
    assert "surface" in fuzzy and "plot," not in fuzzy
    with pytest.raises(SystemExit):
        main(["montecarlo", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "replay_00017" in out and "replay_INDEX" not in out


def test_plot_draws_what_its_docstring_says() -> None:
    import numpy as np

    import ehservo
    from ehservo.figures.common import plot_result
    from ehservo.sim.result import Result

    t = np.linspace(0.0, 1.0, 11)
    r = Result({"t": t, "x": 0 * t, "x_ref": t, "u": t}, {"t": "s", "x": "m", "x_ref": "m", "u": "V"},
               {"status": "completed"})
    labels = [ax.get_ylabel() for ax in ehservo.plot(r).axes]
    assert labels == ["x_ref, x [mm]", "u [V]"]
    assert [ax.get_ylabel() for ax in ehservo.plot(r, "x", ("x_ref", "u")).axes] == ["x [mm]", "x_ref, u [mm, V]"]
    assert "x_ref and x in one panel" in (plot_result.__doc__ or "") and "e1" in (plot_result.__doc__ or "")


def test_result_repr_is_one_short_line() -> None:
    import numpy as np

    from ehservo.sim.result import Result, Status

    t = np.linspace(0.0, 2.5, 25001)
    signals = {"t": t, "x": np.zeros_like(t), "x_ref": 1e-6 * np.sin(t), "u": np.zeros_like(t)}
    units = {"t": "s", "x": "m", "x_ref": "m", "u": "V"}
    r = Result.create(signals, units, load_scenario("paper-nominal"), Status.COMPLETED, "completed")
    text = repr(r)
    assert text == "<Result paper-nominal: completed, 2.5 s, 25001 rows, 4 signals>"
    assert str(r) == text
    ol = Result.create(signals, units, load_scenario("chirp-open-loop"), Status.DIVERGED, "diverged at t = 1 s")
    assert repr(ol) == "<Result chirp-open-loop: diverged, 2.5 s, 25001 rows, 4 signals>"


def test_a_saved_run_loads_back_with_its_scenario(tmp_path: Path) -> None:
    import ehservo
    from ehservo.sim.result import Result

    sc = load_scenario("paper-nominal", ["sim.t_end=0.05"])
    r = sc.run()
    report = ehservo.summary(r, sc.context())
    r.save(tmp_path / "o", report=report)
    plain = Result.load(tmp_path / "o")
    assert plain.scenario is None and plain.meta["metrics"] == json.loads(json.dumps(report["metrics"]))
    back = ehservo.load_result(tmp_path / "o")
    assert back.scenario is not None and back.scenario.resolved_config() == sc.resolved_config()
    assert all(np.array_equal(back[k], r[k]) for k in r)  # bit for bit
    with pytest.raises(ConfigError, match="report"):
        r.files({"status": "x"})  # a report key that is the record's own


def test_an_open_loop_run_is_not_judged_as_tracking(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 22: chirp-open-loop printed RMS e1 23 mm and a 'limit cycle at rest' that was its own 40 Hz input."""
    assert main(["run", "chirp-open-loop", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("open loop:")
    assert "open loop (no tracking metrics)" in out and "RMS e1" not in out and "limit cycle" not in out
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["loop"] == "open" and "rms_e1" not in run["metrics"] and "u_rms" in run["metrics"]


def test_sweep_and_montecarlo_over_a_law_not_in_use_warn(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import ehservo.cli.montecarlo as mc_cli
    import ehservo.cli.sweep as sweep_cli

    def stop(*args: object, **kwargs: object) -> None:  # stop right after the checks: nothing runs
        raise ConfigError("test", "stopped")

    monkeypatch.setattr(sweep_cli, "check_base", stop)
    monkeypatch.setattr(mc_cli, "warm_up", stop)
    pid = ["--set", "controller.type=pid"]
    for argv in (["sweep", "paper-nominal", *pid, "--grid", "controller.smc.K=1000:5000:3"],
                 ["montecarlo", "paper-nominal", *pid, "--vary", "controller.smc.K=uniform:1000:5000", "--n", "2",
                  "--seed", "1"]):
        code, _, err = _run(capsys, *argv, "--out", str(tmp_path / "o"))
        lines = err.strip().splitlines()
        assert code == codes.USAGE and lines[-1] == "ehservo: error: test: stopped", err
        assert lines[0].startswith("ehservo: warning: controller.smc.K: law 'smc' is not in use"), err
        assert not (tmp_path / "o").exists()


def test_run_plot_and_parquet(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 22: single runs wrote CSV only (23 MB for 5 s at every step) and no figure."""
    import ehservo
    from ehservo.sim.result import Result

    out = tmp_path / "o"
    assert main(["run", "paper-nominal", "--out", str(out), "--set", "sim.t_end=0.3", "--signals", "parquet",
                 "--plot", "x", "u_sw", "u_fb"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["response.png", "run.json", "signals.parquet"]
    assert (out / "response.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    back = ehservo.load_result(out)
    fresh = load_scenario("paper-nominal", ["sim.t_end=0.3"]).run()
    assert all(np.array_equal(back[k], fresh[k]) for k in fresh) and back.units == dict(fresh.units)
    assert back.scenario is not None
    # a signal the run does not log: one line before the run, nothing written
    capsys.readouterr()
    assert main(["run", "paper-nominal", "--out", str(tmp_path / "p"), "--plot", "x_hat"]) == codes.USAGE
    err = capsys.readouterr().err
    assert "--plot" in err and "'x_hat'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p").exists()
    # a damaged Parquet table is one line, not a pyarrow traceback
    (out / "signals.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(ConfigError, match="not a saved ehservo result"):
        Result.load(out)
