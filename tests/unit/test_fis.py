"""MATLAB .fis files and ehservo's TOML form: round trips, strict errors naming file:line, the
smooth input shapes, and the fuzzy PI's ``system`` key (resolved against the scenario file,
recorded in run.json by name and SHA-256)."""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ehservo.cli import codes, main
from ehservo.control.fuzzy_pi import FuzzyPIConfig, fuzzy_pi_update
from ehservo.errors import ConfigError
from ehservo.fuzzy import (
    Bell,
    Gaussian,
    Gaussian2,
    LeftShoulder,
    LinguisticVariable,
    MamdaniSystem,
    NamedSystem,
    PiShape,
    RightShoulder,
    Rule,
    Sigmoid,
    Singleton,
    SShape,
    Trapezoid,
    Triangle,
    ZShape,
    dumps,
    load_system,
    paper_system,
    parse_fis,
    read_fis,
    read_toml,
    write_fis,
)
from ehservo.fuzzy.toml_form import loads
from ehservo.scenario import Scenario, load_scenario

DATA = Path(__file__).resolve().parents[1] / "data" / "fis"
FIXTURES = sorted(p.name for p in DATA.glob("*.fis"))

BASE = """\
[System]
Name='t'
Type='mamdani'
Version=2.0
NumInputs=2
NumOutputs=1
NumRules=2
AndMethod='min'
OrMethod='max'
ImpMethod='min'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='a'
Range=[0 1]
NumMFs=2
MF1='lo':'trimf',[-1 0 1]
MF2='hi':'trimf',[0 1 2]

[Input2]
Name='b'
Range=[-1 1]
NumMFs=2
MF1='n':'trapmf',[-3 -2 -0.5 0.5]
MF2='p':'gaussmf',[0.4 1]

[Output1]
Name='y'
Range=[0 10]
NumMFs=2
MF1='small':'trimf',[0 2 6]
MF2='big':'trapmf',[4 6 8 10]

[Rules]
1 1, 1 (1) : 1
2 2, 2 (0.5) : 1
"""
#: line numbers in BASE
L_NUMRULES, L_AND, L_OR, L_IMP, L_AGG, L_DEFUZZ = 7, 8, 9, 10, 11, 12
L_NAME_A, L_RANGE_A, L_MF_A2, L_NAME_B, L_MF_OUT2, L_RULES, L_RULE1, L_RULE2 = 15, 16, 19, 22, 33, 35, 36, 37


def _parse(text: str) -> NamedSystem:
    return parse_fis(text, "my.fis", "controller.fuzzy-pi.system")


def _line(n: int, new: str, text: str = BASE) -> str:
    lines = text.splitlines()
    lines[n - 1] = new
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- reading and round trips


def test_base_is_read_as_written() -> None:
    lines = BASE.splitlines()
    assert lines[L_AGG - 1] == "AggMethod='max'" and lines[L_AND - 1] == "AndMethod='min'"
    assert lines[L_RULE2 - 1] == "2 2, 2 (0.5) : 1" and lines[L_RULES - 1] == "[Rules]"
    assert lines[L_NAME_B - 1] == "Name='b'" and lines[L_MF_A2 - 1].startswith("MF2='hi'")
    ns = _parse(BASE)
    s = ns.system
    assert ns.name == "t" and s.and_op == "min" and s.defuzz == "centroid"
    assert [v.name for v in s.input_list] == ["a", "b"] and s.output.name == "y"
    a, b = s.input_list
    assert a.terms["lo"] == Triangle(-1, 0, 1)
    assert b.terms["n"] == LeftShoulder(-0.5, 0.5)  # plateau reaches below the range
    assert b.terms["p"] == Gaussian(mean=1.0, sigma=0.4)  # gaussmf [sigma c]
    assert s.output.terms["big"] == Trapezoid(4, 6, 8, 10)  # 0 at the end of [0 10]: not a shoulder
    assert s.rule_list == (Rule({"a": "lo", "b": "n"}, "small"), Rule({"a": "hi", "b": "p"}, "big", 0.5))


@pytest.mark.parametrize("name", FIXTURES)
def test_fixture_round_trips(name: str) -> None:
    ns = read_fis(DATA / name, "fis")
    assert parse_fis(write_fis(ns)) == ns
    assert loads(tomllib.loads(dumps(ns))) == ns
    assert parse_fis(write_fis(ns)).sha256 == ns.sha256 == loads(tomllib.loads(dumps(ns))).sha256


def test_paper_system_round_trips_and_the_fixture_is_it() -> None:
    p = paper_system()
    assert parse_fis(write_fis(p)) == p
    assert loads(tomllib.loads(dumps(p))) == p
    text = (DATA / "paper.fis").read_text()
    assert "\n".join(line for line in text.splitlines() if not line.startswith("%")) + "\n" == write_fis(p)
    # shoulders are written as trapmf with the plateau beyond the range (Octave refuses vertical edges)
    assert "MF1='N':'trapmf',[-5 -3 -1 1]" in write_fis(p)


def test_matlab_vertical_edges_are_shoulders_and_evaluate_identically() -> None:
    text = _line(L_MF_A2 - 1, "MF1='lo':'trimf',[0 0 1]")
    text = _line(L_MF_A2, "MF2='hi':'trimf',[0 1 1]", text)
    a = _parse(text).system.input_list[0]
    assert a.terms["lo"] == LeftShoulder(0, 1) and a.terms["hi"] == RightShoulder(0, 1)
    x = np.linspace(0, 1, 101)
    np.testing.assert_array_equal(a.terms["lo"](x), Triangle(0, 0, 1)(x))
    np.testing.assert_array_equal(a.terms["hi"](x), Triangle(0, 1, 1)(x))
    # linzmf / linsmf (MATLAB R2022b) are shoulders too
    text = _line(L_MF_A2 - 1, "MF1='lo':'linzmf',[0.2 0.6]")
    assert _parse(text).system.input_list[0].terms["lo"] == LeftShoulder(0.2, 0.6)


def test_comments_blank_lines_crlf_and_bom() -> None:
    text = "% a comment\n# another\n\n" + BASE.replace("\n", "\r\n")
    assert _parse(text) == _parse(BASE)


def test_or_rules_are_one_rule_per_term() -> None:
    ns = _parse(_line(L_RULE2, "2 2, 2 (0.5) : 2"))
    s = ns.system
    assert s.rule_list[1:] == (Rule({"a": "hi"}, "big", 0.5), Rule({"b": "p"}, "big", 0.5))
    # exact: the OR rule fires with w·max(μ_hi(a), μ_p(b)) under max aggregation
    terms = {v.name: v.terms for v in s.input_list}
    y = np.linspace(0.0, 10.0, 200_001)
    for a, b in ((0.7, 0.3), (0.2, 0.9), (0.5, -0.4)):
        st_and = min(float(terms["a"]["lo"](a)), float(terms["b"]["n"](b)))
        st_or = 0.5 * max(float(terms["a"]["hi"](a)), float(terms["b"]["p"](b)))
        agg = np.maximum(np.minimum(st_and, s.output.terms["small"](y)), np.minimum(st_or, s.output.terms["big"](y)))
        assert s(a, b) == pytest.approx(np.trapezoid(y * agg, y) / np.trapezoid(agg, y), abs=1e-7)
    # a one-term OR rule is an AND rule
    assert _parse(_line(L_RULE2, "2 0, 2 (0.5) : 2")).system.rule_list[1] == Rule({"a": "hi"}, "big", 0.5)


def test_prod_methods_map_to_the_engines_names() -> None:
    text = _line(L_AND, "AndMethod='prod'")
    text = _line(L_IMP, "ImpMethod='prod'", text)
    text = _line(L_DEFUZZ, "DefuzzMethod='mom'", text)
    s = _parse(text).system
    assert (s.and_op, s.implication, s.defuzz) == ("product", "product", "mom")
    assert "AndMethod='prod'" in write_fis(_parse(text))


@pytest.mark.parametrize(
    ("line", "new", "pattern"),
    [
        (L_MF_OUT2, "MF2='big':'gbellmf',[2 4 8]", r"output is gbellmf: output sets must be piecewise linear.*trimf"),
        (L_MF_OUT2, "MF2='big':'gaussmf',[1 8]", r"piecewise linear"),
        (L_MF_OUT2, "MF2='big':'dsigmf',[1 2 3 4]", r"not a supported membership function"),
        (L_MF_A2, "MF2='hi':'dsigmf',[1 2 3 4]", r"type 'dsigmf' is not supported.*gbellmf"),
        (L_MF_A2, "MF2='hi':'trimf',[0 2 1]", r"invalid trimf \[0 2 1\]: must satisfy a <= b <= c"),
        (L_MF_A2, "MF2='hi':'trimf',[0 1]", r"trimf takes 3 parameters, got 2"),
        (L_MF_A2, "MF2='lo':'trimf',[0 1 2]", r"two membership functions .* named 'lo' \(first on line 18\)"),
        (L_MF_A2, "MF3='hi':'trimf',[0 1 2]", r"expected MF2 next"),
        (L_MF_A2, "MF2='hi':'trimf',[0 1x 2]", r"malformed number '1x'"),
        (L_MF_A2, "MF2='hi':'trimf',[0 1 inf]", r"malformed number 'inf'"),
        (L_MF_A2, "MF2='hi':'trimf',[0 1 NaN]", r"malformed number 'NaN'"),
        (L_MF_A2, "MF2='hi':'trimf',[0 1 1_0]", r"malformed number '1_0'"),
        (L_MF_A2, "MF2='hi' 'trimf'", r"malformed membership function"),
        (L_RANGE_A, "Range=[1 0]", r"Range must be \[lo hi\] with lo < hi"),
        (L_RANGE_A, "Range=[0 1 2]", r"Range must be \[lo hi\]"),
        (L_RANGE_A, "Range=0 1", r"Range must be \[lo hi\]"),
        (L_RANGE_A, "Ranges=[0 1]", r"unknown key Ranges in \[Input1\]; did you mean Range\?"),
        (L_RANGE_A, "Name='b'", r"duplicate key Name in \[Input1\] \(first on line 15\)"),
        (L_RANGE_A, "Range [0 1]", r"malformed line in \[Input1\]"),
        (L_AGG, "AggMethod='sum'", r"AggMethod='sum' is not supported.*plain sum"),
        (L_AGG, "AggMethod='probor'", r"AggMethod='probor' is not supported"),
        (L_DEFUZZ, "DefuzzMethod='som'", r"DefuzzMethod='som' is not supported; the engine supports 'centroid'"),
        (L_DEFUZZ, "DefuzzMethod='wtaver'", r"not supported"),
        (L_AND, "AndMethod='algebraic_product'", r"AndMethod='algebraic_product' is not supported"),
        (L_OR, "OrMethod='min'", r"OrMethod='min' is not supported"),
        (L_IMP, "ImpMethod='max'", r"ImpMethod='max' is not supported"),
        (2, "Name=t", r"Name must be a quoted string"),
        (3, "Type='tsk'", r"Type='tsk' is not supported: the engine runs Type='mamdani' and Type='sugeno'"),
        (4, "Version=3.0", r"Version=3.0 is not supported"),
        (6, "NumOutputs=2", r"NumOutputs=2 is not supported"),
        (5, "NumInputs=x", r"NumInputs must be a non-negative integer"),
        (5, "NumInputs=0", r"NumInputs must be at least 1"),
        (L_NUMRULES, "NumRules=3", r"NumRules=3 but \[Rules\] \(line 35\) has 2 rules"),
        (L_RULE1, "1 1, 1 (1) : 3", r"connective must be 1 \(AND\) or 2 \(OR\)"),
        (L_RULE1, "-3 1, 1 (1) : 1", r"input 1 \('a'\) has 2 membership functions, the rule uses 3"),
        (L_RULE1, "1 1, -1 (1) : 1", r"negative consequent index \(NOT of the output\) is not supported"),
        (L_RULE1, "1.2 1, 1 (1) : 1", r"fractional \(a hedge"),
        (L_RULE1, "3 1, 1 (1) : 1", r"input 1 \('a'\) has 2 membership functions, the rule uses 3"),
        (L_RULE1, "1 1, 3 (1) : 1", r"the output \('y'\) has 2 membership functions"),
        (L_RULE1, "1 1, 0 (1) : 1", r"no consequent"),
        (L_RULE1, "0 0, 1 (1) : 1", r"no antecedent"),
        (L_RULE1, "1 1, 1 (1.5) : 1", r"rule weight must be in \[0, 1\]"),
        (L_RULE1, "1 1 1, 1 (1) : 1", r"3 antecedent indices; the system has 2 inputs"),
        (L_RULE1, "1 1, 1 1 (1) : 1", r"2 consequent indices"),
        (L_RULE1, "1 1 1 (1) : 1", r"malformed rule"),
        (L_RULE1, "1 x, 1 (1) : 1", r"malformed antecedent index 'x'"),
        (13, "[Inputs1]", r"unknown section \[Inputs1\]"),
        (13, "[Input3]", r"unexpected section \[Input3\]"),
        (13, "[System]", r"section \[System\] appears twice \(first on line 1\)"),
    ],
)
def test_errors_name_the_file_and_line(line: int, new: str, pattern: str) -> None:
    with pytest.raises(ConfigError) as exc:
        _parse(_line(line, new))
    err = exc.value
    assert err.key == "controller.fuzzy-pi.system"
    assert err.message.startswith(f"my.fis:{line}: "), err.message
    assert re.search(pattern, err.message), err.message
    assert "\n" not in str(err)


def test_or_rule_with_probor_is_evaluated_with_probor() -> None:
    text = _line(L_OR, "OrMethod='probor'", _line(L_RULE2, "2 2, 2 (0.5) : 2"))
    ns = _parse(text)
    rule = ns.system.rule_list[1]
    assert rule.connective == "or" and ns.system.or_op == "probor"
    assert "2 2, 2 (0.5) : 2" in write_fis(ns) and parse_fis(write_fis(ns)) == ns
    # with max the OR rule is split into one rule per term (exact, the canonical text unchanged)
    split = _parse(_line(L_RULE2, "2 2, 2 (0.5) : 2"))
    assert len(split.system.rule_list) == len(ns.system.rule_list) + 1
    # probor is fine (recorded) when no rule uses OR
    ns = _parse(_line(L_OR, "OrMethod='probor'"))
    assert ns.or_op == "probor" and "OrMethod='probor'" in write_fis(ns)


def test_structural_errors() -> None:
    with pytest.raises(ConfigError, match=r"my.fis: no \[System\] section"):
        _parse("% nothing\n")
    with pytest.raises(ConfigError, match=r"my.fis:1: text before \[System\]"):
        _parse("Name='x'\n" + BASE)
    with pytest.raises(ConfigError, match=r"my.fis:1: \[Input1\] before \[System\]"):
        _parse("[Input1]\n")
    with pytest.raises(ConfigError, match=r"my.fis: missing section \[Input2\]"):
        _parse("\n".join(line for n, line in enumerate(BASE.splitlines(), 1) if not 21 <= n <= 26))
    with pytest.raises(ConfigError, match=r"my.fis:1: \[System\] has no NumRules"):
        _parse(BASE.replace("NumRules=2\n", ""))
    with pytest.raises(ConfigError, match=rf"my.fis:{L_NAME_B}: variable name 'a' is used twice"):
        _parse(_line(L_NAME_B, "Name='a'"))
    with pytest.raises(ConfigError, match=r"my.fis: missing section \[Input3\]"):
        _parse(_line(5, "NumInputs=3"))
    with pytest.raises(ConfigError, match=r"my.fis:21: unexpected section \[Input2\]: NumInputs=1"):
        _parse(_line(5, "NumInputs=1"))


def test_reading_is_safe(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"cannot read FIS file .*: No such file"):
        read_fis(tmp_path / "missing.fis", "--x")
    with pytest.raises(ConfigError, match=r"is a directory, not a regular file"):
        read_fis(tmp_path, "--x")
    bad = tmp_path / "latin1.fis"
    bad.write_bytes(BASE.replace("Name='t'", "Name='\xe9'").encode("latin-1"))
    with pytest.raises(ConfigError, match=r"not UTF-8 text"):
        read_fis(bad, "--x")
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "pipe.fis"
        os.mkfifo(fifo)
        with pytest.raises(ConfigError, match=r"FIFO"):
            read_fis(fifo, "--x")


def test_writer_refuses_what_fis_cannot_hold() -> None:
    s = paper_system().system
    with pytest.raises(ConfigError, match=r"bounded sum"):
        write_fis(NamedSystem("x", s.replace(aggregation="sum")))
    with pytest.raises(ConfigError, match=r"default=0.5 has no .fis equivalent"):
        write_fis(NamedSystem("x", s.replace(default=0.5)))
    x = LinguisticVariable("X", (0.0, 1.0), {"S": Singleton(0.5), "A": RightShoulder(0.0, 1.0)})
    single = MamdaniSystem([x], s.output, [Rule({"X": "S"}, "P")])
    with pytest.raises(ConfigError, match=r"Singleton has no .fis equivalent"):
        write_fis(NamedSystem("x", single))
    with pytest.raises(ConfigError, match=r"cannot be written to a .fis file"):
        write_fis(NamedSystem("it's", s))


# ----------------------------------------------------------------------------- smooth input shapes


def _matlab(kind: str, p: list[float], x: np.ndarray) -> np.ndarray:
    """The formulas of MATLAB's (and Octave's) membership functions."""
    if kind == "gauss2mf":
        s1, c1, s2, c2 = p
        f1 = np.where(x <= c1, np.exp(-((x - c1) ** 2) / (2 * s1**2)), 1.0)
        f2 = np.where(x <= c2, 1.0, np.exp(-((x - c2) ** 2) / (2 * s2**2)))
        return f1 * f2
    if kind == "gbellmf":
        a, b, c = p
        return 1 / (1 + np.abs((x - c) / a) ** (2 * b))
    if kind == "sigmf":
        a, c = p
        return 1 / (1 + np.exp(-a * (x - c)))

    def smf(a: float, b: float) -> np.ndarray:
        m = (a + b) / 2
        return np.select([x <= a, x <= m, x < b], [0.0, 2 * ((x - a) / (b - a)) ** 2,
                                                    1 - 2 * ((x - b) / (b - a)) ** 2], 1.0)

    def zmf(a: float, b: float) -> np.ndarray:
        m = (a + b) / 2
        return np.select([x <= a, x <= m, x < b], [1.0, 1 - 2 * ((x - a) / (b - a)) ** 2,
                                                    2 * ((x - b) / (b - a)) ** 2], 0.0)

    if kind == "smf":
        return smf(*p)
    if kind == "zmf":
        return zmf(*p)
    a, b, c, d = p
    return smf(a, b) * zmf(c, d)  # pimf


@pytest.mark.parametrize(
    ("mf", "kind", "p"),
    [
        (Gaussian2(0.5, -0.5, 0.3, 0.5), "gauss2mf", [0.5, -0.5, 0.3, 0.5]),
        (Gaussian2(0.5, 0.5, 0.3, -0.5), "gauss2mf", [0.5, 0.5, 0.3, -0.5]),  # means crossed: the product
        (Bell(0.5, 2.0, 0.1), "gbellmf", [0.5, 2.0, 0.1]),
        (Bell(-0.5, 1.5, 0.1), "gbellmf", [-0.5, 1.5, 0.1]),
        (Sigmoid(4.0, 0.2), "sigmf", [4.0, 0.2]),
        (Sigmoid(-3.0, -0.2), "sigmf", [-3.0, -0.2]),
        (ZShape(-1.0, 1.0), "zmf", [-1.0, 1.0]),
        (SShape(-0.5, 1.5), "smf", [-0.5, 1.5]),
        (PiShape(-1.5, -0.5, 0.5, 1.5), "pimf", [-1.5, -0.5, 0.5, 1.5]),
        (PiShape(-1.0, 0.0, 0.0, 1.0), "pimf", [-1.0, 0.0, 0.0, 1.0]),
    ],
)
def test_smooth_shapes_are_matlabs_formulas(mf, kind, p) -> None:  # type: ignore[no-untyped-def]
    x = np.linspace(-2.5, 2.5, 1001)
    np.testing.assert_allclose(mf(x), _matlab(kind, p, x), rtol=1e-13, atol=1e-15)
    assert math.isnan(float(mf(math.nan)))
    assert not mf.piecewise_linear


def test_sigmoid_does_not_overflow() -> None:
    x = np.array([-1e6, -800.0, 0.0, 800.0, 1e6])
    np.testing.assert_array_equal(Sigmoid(1.0, 0.0)(x), [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(Sigmoid(-1.0, 0.0)(x), [1.0, 1.0, 0.5, 0.0, 0.0])


@pytest.mark.parametrize(
    ("make", "key"),
    [
        (lambda: Gaussian2(0.0, 0.0, 1.0, 1.0), "Gaussian2.sigma1"),
        (lambda: Gaussian2(1.0, 0.0, -1.0, 1.0), "Gaussian2.sigma2"),
        (lambda: Bell(0.0, 2.0, 0.0), "Bell.width"),
        (lambda: Bell(1.0, 0.0, 0.0), "Bell.slope"),
        (lambda: Sigmoid(0.0, 0.0), "Sigmoid.slope"),
        (lambda: ZShape(1.0, 1.0), "ZShape.b"),
        (lambda: SShape(2.0, 1.0), "SShape.b"),
        (lambda: PiShape(0.0, 0.0, 1.0, 2.0), "PiShape.b"),
        (lambda: PiShape(0.0, 1.0, 2.0, 2.0), "PiShape.d"),
        (lambda: PiShape(0.0, 2.0, 1.0, 3.0), "PiShape.b"),
        (lambda: Sigmoid(math.inf, 0.0), "Sigmoid.slope"),
    ],
)
def test_smooth_shape_validation(make, key) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError) as exc:
        make()
    assert exc.value.key == key


def test_smooth_inputs_infer_like_brute_force() -> None:
    s = read_fis(DATA / "smooth_inputs.fis", "fis").system
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = [rng.uniform(v.lo, v.hi) for v in s.input_list]
        mu = {v.name: {t: float(mf(xi)) for t, mf in v.terms.items()} for v, xi in zip(s.input_list, x)}
        y = np.linspace(s.output.lo, s.output.hi, 200_001)
        agg = np.zeros_like(y)
        for r in s.rule_list:
            st = min(mu[v][t] for v, t in r.antecedent.items()) * r.weight
            agg = np.maximum(agg, np.minimum(st, s.output.terms[r.consequent](y)))
        want = np.trapezoid(y * agg, y) / np.trapezoid(agg, y)
        assert s(*x) == pytest.approx(want, abs=1e-6)


def test_smooth_shapes_are_refused_as_output_sets() -> None:
    y = LinguisticVariable("Y", (0.0, 1.0), {"A": Bell(0.2, 2.0, 0.5)})
    x = LinguisticVariable("X", (0.0, 1.0), {"A": Triangle(0.0, 0.5, 1.0)})
    with pytest.raises(ConfigError, match="piecewise linear"):
        MamdaniSystem([x], y, [Rule({"X": "A"}, "A")])


# ----------------------------------------------------------------------------- TOML form


def test_toml_form_is_strict(tmp_path: Path) -> None:
    good = tomllib.loads(dumps(paper_system()))

    def bad(mutate, pattern: str) -> None:  # type: ignore[no-untyped-def]
        data = tomllib.loads(dumps(paper_system()))
        mutate(data)
        with pytest.raises(ConfigError) as exc:
            loads(data, "s.toml", "--x")
        assert exc.value.key == "--x"
        assert exc.value.message.startswith("s.toml: "), exc.value.message
        assert re.search(pattern, exc.value.message), exc.value.message

    assert loads(good) == paper_system()
    bad(lambda d: d["system"].update(defuz="mom"), r"system.defuz: unknown key; did you mean 'defuzz'\?")
    bad(lambda d: d.pop("rules"), r"missing key 'rules'")
    bad(lambda d: d["system"].update(defuzz="cog"), r"defuzz.*one of 'centroid', 'bisector', 'mom'")
    bad(lambda d: d["system"].update(or_op="min"), r"system.or_op: must be one of 'max', 'probor'")
    bad(lambda d: d["inputs"][1]["terms"]["N"].update(type="triangel"),
        r"inputs\[1\].terms.N.type: unknown membership function 'triangel' \(did you mean 'triangle'\?\)")
    bad(lambda d: d["inputs"][0]["terms"]["N"].update(a="x"), r"inputs\[0\].terms.N.a: must be a finite number")
    bad(lambda d: d["inputs"][0]["terms"]["N"].update(c=1.0), r"inputs\[0\].terms.N.c: unknown key")
    bad(lambda d: d["inputs"][0]["terms"]["N"].update(a=2.0), r"inputs\[0\].terms.N: LeftShoulder.a: must satisfy")
    bad(lambda d: d["inputs"][0].update(universe=[1.0]), r"inputs\[0\].universe: must be \[lo, hi\]")
    bad(lambda d: d["output"]["terms"].update(NB={"type": "gaussian", "mean": 0.0, "sigma": 1.0}),
        r"piecewise linear")
    bad(lambda d: d["rules"][2].update(then="PBB"), r"rules\[2\].consequent: unknown output term 'PBB'")
    bad(lambda d: d["rules"][1]["if"].update(E="Z"), r"rules\[1\].antecedent.E: unknown term 'Z'")
    bad(lambda d: d["rules"][0].update(weight=2.0), r"rules\[0\]: rule.weight: must be a finite number in \[0, 1\]")
    bad(lambda d: d.update(extra={}), r"extra: unknown key")
    f = tmp_path / "p.toml"
    f.write_text(dumps(paper_system()))
    assert read_toml(f, "--x") == paper_system()
    f.write_text("[system\n")
    with pytest.raises(ConfigError, match="malformed TOML"):
        read_toml(f, "--x")


def test_load_system_by_name_and_suffix(tmp_path: Path) -> None:
    assert load_system("paper", "k") is paper_system()
    assert load_system(DATA / "servo_3x3.fis", "k").name == "servo3x3"
    with pytest.raises(ConfigError, match=r"must be 'paper' .* or a file ending in .fis \(MATLAB\) or .toml"):
        load_system("papers", "k")
    with pytest.raises(ConfigError, match=r"k: must be 'paper'"):
        load_system(tmp_path / "x.json", "k")


# ----------------------------------------------------------------------------- the fuzzy PI's system key


def _scenario_dir(tmp_path: Path, system: str, extra: str = "") -> Path:
    d = tmp_path / "case"
    d.mkdir(exist_ok=True)
    (d / "paper.fis").write_text(write_fis(paper_system()))
    (d / "servo.fis").write_text((DATA / "servo_3x3.fis").read_text())
    f = d / "sc.toml"
    f.write_text(f'[sim]\nt_end = 0.3\nh = 1e-4\n[controller]\ntype = "smc+fuzzy"\n[controller.fuzzy-pi]\n'
                 f'system = "{system}"\n{extra}'
                 '[reference]\ntype = "sequence"\nx0 = 0.0\n'
                 '[[reference.moves]]\nto = 0.002\nstart = 0.05\nduration = 0.1\nshape = "quintic"\n')
    return f


def test_default_system_is_the_paper_and_is_recorded() -> None:
    cfg = FuzzyPIConfig()
    assert (cfg.system, cfg.system_name, cfg.system_sha256) == ("paper", "paper", paper_system().sha256)
    resolved = load_scenario("paper-nominal").resolved_config()["controller"]["fuzzy-pi"]
    assert resolved["system"] == "paper" and resolved["system_sha256"] == paper_system().sha256
    assert resolved["table_n"] == 0


def test_a_fis_file_relative_to_the_scenario_runs_and_is_recorded(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    f = _scenario_dir(tmp_path, "paper.fis")
    sc = load_scenario(f)
    cfg = sc.controller.law("fuzzy-pi")
    assert cfg.system == str(f.parent / "paper.fis") and cfg.system_sha256 == paper_system().sha256
    # the same system from the file runs bit-identically to the built-in one
    builtin = sc.with_overrides({"controller.fuzzy-pi.system": "paper"})
    r_file, r_builtin = sc.run(), builtin.run()
    assert np.array_equal(r_file["u_fb"], r_builtin["u_fb"]) and np.any(r_file["u_fb"] != 0)
    # run.json records the path, the name and the hash; the record rebuilds the scenario
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out)]) == codes.OK
    capsys.readouterr()
    rec = json.loads((out / "run.json").read_text())["config"]["controller"]["fuzzy-pi"]
    assert rec["system"] == str(f.parent / "paper.fis")
    assert rec["system_name"] == "paper" and rec["system_sha256"] == paper_system().sha256
    again = Scenario.from_table(sc.resolved_config(), "<record>")
    assert again.controller.law("fuzzy-pi") == cfg


def test_another_system_changes_the_run_and_its_record(tmp_path: Path) -> None:
    sc = load_scenario(_scenario_dir(tmp_path, "servo.fis"))
    cfg = sc.controller.law("fuzzy-pi")
    assert cfg.system_name == "servo3x3"
    r = sc.run()
    ref = sc.with_overrides({"controller.fuzzy-pi.system": "paper"}).run()
    assert r.ok and not np.array_equal(r["u_fb"], ref["u_fb"])
    # its inputs are clipped to its own universes ([-2, 2] and [-1, 1]), not to ±1
    fz = read_fis(DATA / "servo_3x3.fis", "k").system
    got = fuzzy_pi_update(0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1e9, fz.compile(), -2.0, 2.0, -1.0, 1.0)
    assert got == pytest.approx(fz(1.0, 0.0), abs=1e-15)
    got = fuzzy_pi_update(0.0, 5.0, -7.0, 1.0, 1.0, 1.0, 1e9, fz.compile(), -2.0, 2.0, -1.0, 1.0)
    assert got == pytest.approx(fz(2.0, -1.0), abs=1e-15)


def test_recorded_hash_and_name_are_checked(tmp_path: Path) -> None:
    f = _scenario_dir(tmp_path, "paper.fis")
    sc = load_scenario(f)
    resolved = sc.resolved_config()
    (f.parent / "paper.fis").write_text(write_fis(NamedSystem("paper", paper_system().system.replace(defuzz="mom"))))
    with pytest.raises(ConfigError) as exc:
        Scenario.from_table(resolved, "<record>")
    assert exc.value.key == "controller.fuzzy-pi.system_sha256"
    assert "changed since the configuration was written" in exc.value.message
    # the scenario loaded before the edit refuses to compile the edited file
    with pytest.raises(ConfigError, match=r"changed since the scenario was loaded"):
        sc.run()
    with pytest.raises(ConfigError) as exc:
        FuzzyPIConfig(system_name="other")
    assert exc.value.key == "controller.fuzzy-pi.system_name"
    # an empty recorded value accepts the file as it is
    resolved["controller"]["fuzzy-pi"]["system_sha256"] = ""
    assert Scenario.from_table(resolved, "<record>").controller.law("fuzzy-pi").system_sha256 != paper_system().sha256


def test_system_key_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as exc:
        load_scenario(_scenario_dir(tmp_path, "missing.fis"))
    assert exc.value.key == "controller.fuzzy-pi.system" and "No such file" in exc.value.message
    with pytest.raises(ConfigError, match=r"controller.fuzzy-pi.system: must be 'paper'"):
        FuzzyPIConfig(system="Paper")
    three = tmp_path / "three.fis"
    three.write_text((DATA / "smooth_inputs.fis").read_text())
    with pytest.raises(ConfigError, match=r"the fuzzy PI needs a system with 2 inputs .* has 3: x, y, z"):
        FuzzyPIConfig(system=str(three))
    with pytest.raises(ConfigError, match=r"table_n: must be 0 \(exact inference\) or an integer in \[2, 1025\]"):
        FuzzyPIConfig(table_n=1)
    with pytest.raises(ConfigError, match=r"table_n"):
        FuzzyPIConfig(table_n=5000)
    bad = tmp_path / "bad.fis"
    bad.write_text(_line(L_AGG, "AggMethod='sum'"))
    with pytest.raises(ConfigError) as exc:
        FuzzyPIConfig(system=str(bad))
    assert exc.value.key == "controller.fuzzy-pi.system"
    assert exc.value.message.startswith(f"{bad}:{L_AGG}: AggMethod='sum'")


# ----------------------------------------------------------------------------- the command line


def _cli(capsys, *argv: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_show(capsys) -> None:  # type: ignore[no-untyped-def]
    code, out, _ = _cli(capsys, "fuzzy", "show")
    assert code == codes.OK
    assert paper_system().sha256 in out
    assert "IF E is N AND CE is N THEN du is PB" in out
    assert re.search(r"E \\ CE\s+N\s+P\n\s+N\s+PB\s+P\n\s+P\s+N\s+NB", out), out
    code, out, _ = _cli(capsys, "fuzzy", "show", str(DATA / "smooth_inputs.fis"))
    assert code == codes.OK and "pi-shape" in out and "rule table" not in out
    code, out, _ = _cli(capsys, "fuzzy", "show", "--scenario", "paper-nominal")
    assert code == codes.OK and "system 'paper'" in out
    code, _, err = _cli(capsys, "fuzzy", "show", "nope.fis")
    assert code == codes.USAGE and "SYSTEM: cannot read FIS file nope.fis" in err
    code, _, err = _cli(capsys, "fuzzy", "show", "paper", "--scenario", "paper-nominal")
    assert code == codes.USAGE and "not both" in err


def test_cli_convert(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    fis, toml_f, back = tmp_path / "p.fis", tmp_path / "p.toml", tmp_path / "q.fis"
    assert _cli(capsys, "fuzzy", "convert", "paper", str(fis))[0] == codes.OK
    assert _cli(capsys, "fuzzy", "convert", str(fis), str(toml_f))[0] == codes.OK
    code, out, _ = _cli(capsys, "fuzzy", "convert", str(toml_f), str(back))
    assert code == codes.OK and paper_system().sha256[:16] in out
    assert back.read_text() == fis.read_text() == write_fis(paper_system())
    assert read_toml(toml_f, "k") == paper_system()
    code, _, err = _cli(capsys, "fuzzy", "convert", "paper", str(tmp_path / "p.json"))
    assert code == codes.USAGE and "OUT: must end in .fis or .toml" in err


def test_cli_surface(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    png, sets = tmp_path / "m.png", tmp_path / "s.png"
    code, out, _ = _cli(capsys, "fuzzy", "surface", str(DATA / "servo_3x3.fis"), "--out", str(png), "--n", "11",
                        "--kind", "contour", "--sets", str(sets))
    assert code == codes.OK, out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and sets.read_bytes()[:4] == b"\x89PNG"
    code, _, err = _cli(capsys, "fuzzy", "surface", str(DATA / "one_input.fis"), "--out", str(png))
    assert code == codes.USAGE and "needs a system with 2 inputs" in err
    code, _, err = _cli(capsys, "fuzzy", "surface", "--out", str(tmp_path / "m.svg"))
    assert code == codes.USAGE and "--out: must end in .png" in err
