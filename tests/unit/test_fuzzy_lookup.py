"""Lookup tables of a fuzzy system: the compiled bilinear interpolation, the breakpoint + matrix
layouts in physical units (CSV, JSON), the interpolation error against the exact map, and the
fuzzy PI with the table in the loop (``controller.fuzzy-pi.table_n``)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from ehservo.cli import codes, main
from ehservo.control.base import CompileContext
from ehservo.control.fuzzy_pi import FuzzyPI, FuzzyPIConfig, fuzzy_pi_table_update
from ehservo.errors import ConfigError
from ehservo.fuzzy import (
    N_DU,
    N_E1,
    N_E2,
    LookupTable,
    Scalings,
    interp2,
    interpolation_error,
    lookup_table,
    paper_fuzzy_pi,
    paper_system,
    read_fis,
)
from ehservo.fuzzy.lookup import MAX_TABLE_N, interp2_many, parse_csv
from ehservo.scenario import load_scenario

DATA = Path(__file__).resolve().parents[1] / "data" / "fis"
PAPER_SCALINGS = Scalings(N_E1, N_E2, N_DU)


# ----------------------------------------------------------------------------- interpolation


def _bilinear(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 0.3 - 1.7 * x + 2.5 * y + 0.9 * x * y


def test_interp2_reproduces_bilinear_functions_on_uneven_breakpoints() -> None:
    rows = np.array([-1.0, -0.2, 0.1, 0.7, 2.0])
    cols = np.array([-3.0, 0.0, 0.5, 4.0])
    r, c = np.meshgrid(rows, cols, indexing="ij")
    t = LookupTable("x", "y", "z", rows, cols, _bilinear(r, c), {}, {})
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1, 2, 500), rng.uniform(-3, 4, 500)
    np.testing.assert_allclose(t(x, y), _bilinear(x, y), rtol=0, atol=1e-13)
    # breakpoints give the entries exactly, also at the top ends
    assert np.array_equal(t(r, c), t.table)
    # inputs are clipped to the breakpoint ranges (Simulink's "Clip")
    assert t(-5.0, 9.0) == t.table[0, -1] and t(3.0, -7.0) == t.table[-1, 0]
    assert t(1.0, 100.0) == pytest.approx(_bilinear(np.array(1.0), np.array(4.0)), abs=1e-14)
    assert math.isnan(float(t(math.nan, 0.0))) and math.isnan(float(t(0.0, math.nan)))


def test_interp2_compiled_and_interpreted_agree() -> None:
    rows, cols = np.linspace(-1, 1, 7), np.linspace(-2, 2, 5)
    tab = np.random.default_rng(1).normal(size=(7, 5))
    for x, y in ((0.13, -1.7), (-1.0, 2.0), (1.0, -2.0), (0.5, 0.0), (3.0, -3.0)):
        assert interp2(rows, cols, tab, x, y) == interp2.py_func(rows, cols, tab, x, y)
    out = np.empty(3)
    interp2_many(rows, cols, tab, np.array([0.1, 0.2, 0.3]), np.array([0.0, 1.0, -1.0]), out)
    assert out[1] == interp2(rows, cols, tab, 0.2, 1.0)


def test_table_validation() -> None:
    with pytest.raises(ConfigError, match="row_breakpoints"):
        LookupTable("x", "y", "z", np.array([0.0, 0.0]), np.array([0.0, 1.0]), np.zeros((2, 2)), {}, {})
    with pytest.raises(ConfigError, match=r"table: must be a finite 2 x 3 matrix"):
        LookupTable("x", "y", "z", np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0]), np.zeros((3, 2)), {}, {})
    with pytest.raises(ConfigError, match=r"n: must be an integer in \[2, 1025\]"):
        lookup_table(paper_system(), 1)
    with pytest.raises(ConfigError, match="2 inputs"):
        lookup_table(read_fis(DATA / "smooth_inputs.fis", "k"), 5)
    with pytest.raises(ConfigError, match="N_du"):
        Scalings(1.0, 1.0, 0.0)


# ----------------------------------------------------------------------------- the table of the fuzzy PI


def test_physical_units_undo_the_input_scalings_and_apply_the_output_scaling() -> None:
    s = paper_fuzzy_pi()
    t = lookup_table(paper_system(), 9, PAPER_SCALINGS)
    g = np.linspace(-1, 1, 9)
    np.testing.assert_array_equal(t.row_breakpoints, g / N_E1)
    np.testing.assert_array_equal(t.column_breakpoints, g / N_E2)
    for i, j in ((0, 0), (2, 7), (8, 3)):
        assert t.table[i, j] == N_DU * s(g[i], g[j])  # row i = e1, column j = e2
    assert t.units == {"row_breakpoints": "m", "column_breakpoints": "m/s", "table": "V"}
    assert t.scalings == {"N_e1": N_E1, "N_e2": N_E2, "N_du": N_DU}
    assert (t.row_input, t.column_input, t.output) == ("e1", "e2", "du")
    assert t.system_sha256 == paper_system().sha256
    # normalised: the system's own names and units
    tn = lookup_table(paper_system(), 9)
    assert (tn.row_input, tn.column_input, tn.output) == ("E", "CE", "du") and tn.scalings == {}
    np.testing.assert_allclose(t.table, N_DU * tn.table, rtol=1e-15)


def test_csv_layout() -> None:
    t = lookup_table(paper_system(), 5, PAPER_SCALINGS)
    text = t.csv_text()
    lines = text.splitlines()
    assert len(lines) == 6 and all(len(line.split(",")) == 6 for line in lines)
    assert lines[0].split(",")[0] == ""  # the corner
    assert [float(v) for v in lines[0].split(",")[1:]] == t.column_breakpoints.tolist()  # e2 across
    assert [float(line.split(",")[0]) for line in lines[1:]] == t.row_breakpoints.tolist()  # e1 down
    rows, cols, tab = parse_csv(text)
    assert np.array_equal(rows, t.row_breakpoints) and np.array_equal(cols, t.column_breakpoints)
    assert np.array_equal(tab, t.table)  # 17 significant digits: exact
    # numpy reads it the way MATLAB's readmatrix does: NaN in the corner
    m = np.genfromtxt(text.splitlines(), delimiter=",")
    assert math.isnan(m[0, 0]) and np.array_equal(m[1:, 1:], t.table)


def test_json_layout() -> None:
    t = lookup_table(paper_system(), 5, PAPER_SCALINGS)
    d = json.loads(t.json_text())
    for key in ("row_breakpoints", "column_breakpoints", "table", "units", "scalings"):
        assert key in d
    assert d["table"][1][3] == t.table[1, 3] and len(d["table"]) == len(d["row_breakpoints"])
    assert d["units"]["table"] == "V" and d["scalings"]["N_e1"] == N_E1
    assert d["system"]["name"] == "paper" and d["system"]["variables"] == ["E", "CE", "du"]
    back = LookupTable.from_dict(d)
    assert np.array_equal(back.table, t.table) and back.to_dict() == d


#: The bilinear table against the exact paper map on the 1025 x 1025 grid (normalised Δu;
#: volts = × N_du). Documented in docs/fuzzy.md.
DOCUMENTED_ERRORS = {5: (9.28e-2, 1.58e-2), 9: (3.82e-2, 3.66e-3), 17: (1.31e-2, 9.57e-4),
                     33: (7.35e-3, 2.92e-4), 65: (4.77e-3, 9.60e-5)}


def test_interpolation_error_of_the_paper_map() -> None:
    s = paper_fuzzy_pi()
    last = (math.inf, math.inf)
    for n, (mx_doc, rms_doc) in DOCUMENTED_ERRORS.items():
        mx, rms = interpolation_error(s, n)
        assert mx == pytest.approx(mx_doc, rel=0.02) and rms == pytest.approx(rms_doc, rel=0.02), (n, mx, rms)
        assert mx < last[0] and rms < last[1]
        last = (mx, rms)
    # at the breakpoints the table is the map: the error is zero on the table's own grid
    assert interpolation_error(s, 9, dense=9) == (0.0, 0.0)


# ----------------------------------------------------------------------------- the table in the loop


def test_table_update_is_the_bilinear_increment() -> None:
    t = lookup_table(paper_system(), 9, PAPER_SCALINGS)
    r, c, tab = (np.array(a) for a in (t.row_breakpoints, t.column_breakpoints, t.table))
    for e1, e2 in ((1e-4, -3e-3), (r[2], c[5]), (1.0, -1.0)):
        want = float(t(e1, e2))
        assert fuzzy_pi_table_update(0.25, e1, e2, r, c, tab, 10.0) == pytest.approx(0.25 + want, abs=1e-17)
    assert fuzzy_pi_table_update(9.999, 1.0, 1.0, r, c, tab, 10.0) <= 10.0  # the clamp
    assert fuzzy_pi_table_update(0.0, r[2], c[5], r, c, tab, 10.0) == tab[2, 5]  # a breakpoint: the exact map


def test_compile_builds_the_table_of_the_configured_system() -> None:
    ctx = CompileContext(design=load_scenario("paper-nominal").design_model_numbers(), Ts=1e-3, n_samples=10)
    exact = FuzzyPI.compile(FuzzyPIConfig(), ctx)
    assert exact.table_n == 0.0 and exact.tab_du.shape == (0, 0)
    p = FuzzyPI.compile(FuzzyPIConfig(table_n=17, N_e1=1000.0), ctx)
    assert p.table_n == 17.0 and p.tab_du.shape == (17, 17)
    np.testing.assert_array_equal(p.tab_e1, np.linspace(-1, 1, 17) / 1000.0)
    assert p.tab_du[0, 0] == N_DU * paper_fuzzy_pi()(-1.0, -1.0)
    assert FuzzyPIConfig(table_n=MAX_TABLE_N).table_n == MAX_TABLE_N


def test_closed_loop_with_tables_converges_to_the_exact_loop() -> None:
    base = load_scenario("paper-nominal", ["sim.t_end=0.8"])
    exact = base.run()
    dev = {}
    for n in (5, 17, 129):
        r = base.with_overrides({"controller.fuzzy-pi.table_n": n}).run()
        assert r.ok
        assert r.scenario.resolved_config()["controller"]["fuzzy-pi"]["table_n"] == n
        dev[n] = float(np.max(np.abs(r["x"] - exact["x"])))
    assert dev[5] > dev[17] > dev[129] > 0.0
    assert dev[129] < 1e-7  # m, against a 50 mm move
    # the SMC-only part is untouched: without the fuzzy PI table_n changes nothing
    smc = base.with_overrides({"controller.type": "smc"})
    assert np.array_equal(smc.run()["x"], smc.with_overrides({"controller.fuzzy-pi.table_n": 5}).run()["x"])


# ----------------------------------------------------------------------------- the command line


def _cli(capsys, *argv: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_table_csv_and_json(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "t.csv"
    code, out, _ = _cli(capsys, "fuzzy", "table", "--n", "9", "--out", str(f))
    assert code == codes.OK
    assert "scalings: N_e1 = 1667 1/m, N_e2 = 50 s/m, N_du = 0.008 V" in out
    assert "max 0.000305" in out and "RMS 2.92" in out  # the 9 x 9 error in volts
    rows, cols, tab = parse_csv(f.read_text())
    want = lookup_table(paper_system(), 9, PAPER_SCALINGS)
    assert np.array_equal(tab, want.table) and np.array_equal(rows, want.row_breakpoints)
    j = tmp_path / "t.json"
    code, _, _ = _cli(capsys, "fuzzy", "table", "--n", "5", "--out", str(j), "--N-e1", "2000")
    assert code == codes.OK
    d = json.loads(j.read_text())
    assert d["scalings"] == {"N_e1": 2000.0, "N_e2": N_E2, "N_du": N_DU}
    assert d["row_breakpoints"][-1] == 1.0 / 2000.0
    # --scenario takes its scalings; --normalised none
    code, _, _ = _cli(capsys, "fuzzy", "table", "--scenario", "paper-nominal", "--set",
                      "controller.fuzzy-pi.N_du=0.01", "--n", "5", "--out", str(j))
    assert code == codes.OK and json.loads(j.read_text())["scalings"]["N_du"] == 0.01
    code, _, _ = _cli(capsys, "fuzzy", "table", str(DATA / "servo_3x3.fis"), "--normalised", "--n", "5",
                      "--out", str(tmp_path / "n.txt"), "--format", "csv")
    assert code == codes.OK
    rows, cols, _ = parse_csv((tmp_path / "n.txt").read_text())
    assert rows[0] == -2.0 and cols[-1] == 1.0  # the system's own universes


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--n", "1", "--out", "t.csv"], r"--n: must be an integer in \[2, 1025\]"),
        (["--n", "5", "--out", "t.txt"], r"--format: give --format csv or json"),
        (["--n", "5", "--out", "t.csv", "--N-e1", "-3"], r"--N-e1: must be a finite number in \(0, inf\)"),
        (["--n", "5", "--out", "t.csv", "--normalised", "--N-du", "1"], r"--normalised"),
        (["--n", "5", "--out", "t.csv", "--set", "a.b=1"], r"--set applies to --scenario"),
        ([str(DATA / "one_input.fis"), "--out", "t.csv"], r"needs a system with 2 inputs"),
    ],
)
def test_cli_table_errors(tmp_path: Path, capsys, argv: list[str], message: str) -> None:  # type: ignore[no-untyped-def]
    argv = [str(tmp_path / a) if a.startswith("t.") else a for a in argv]
    code, _, err = _cli(capsys, "fuzzy", "table", *argv)
    assert code == codes.USAGE
    assert re.search(message, err), err
    assert not any(tmp_path.iterdir())  # nothing written
