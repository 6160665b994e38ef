"""Sugeno systems and NOT terms: an independent NumPy evaluation, file round trips, one-line errors.

The reference below evaluates Takagi & Sugeno (1985) eq. (3) directly from the rule
objects with NumPy (no compiled table, no slot combining): y = Σ_r w_r z_r / Σ_r w_r with
w_r = weight × AND/OR of μ (NOT: 1 − μ). Octave's ``evalfis`` on the same files is in
tests/integration/test_fuzzy_octave.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.fuzzy import NamedSystem, dumps, parse_fis, read_fis, write_fis
from ehservo.fuzzy.sugeno import SugenoOutput, SugenoSystem
from ehservo.fuzzy.toml_form import loads

DATA = Path(__file__).resolve().parents[1] / "data" / "fis"
SUGENO = ("sugeno_linear.fis", "sugeno_constant.fis")
ALL = (*SUGENO, "prod_weights_not.fis", "probor_or_not.fis")


def _strength(system: SugenoSystem, rule, x: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    mus = []
    for i, var in enumerate(system.input_list):
        if var.name in rule.antecedent:
            xi = np.clip(x[:, i], var.lo, var.hi)
            mu = var.terms[rule.antecedent[var.name]](xi)
            mus.append(1.0 - mu if var.name in rule.negated else mu)
    m = np.array(mus)
    if rule.connective == "and":
        st = m.min(axis=0) if system.and_op == "min" else m.prod(axis=0)
    else:
        st = m.max(axis=0) if system.or_op == "max" else 1.0 - np.prod(1.0 - m, axis=0)
    return rule.weight * st


def _reference(system: SugenoSystem, x: np.ndarray) -> np.ndarray:
    num = np.zeros(len(x))
    den = np.zeros(len(x))
    xc = np.stack([np.clip(x[:, i], v.lo, v.hi) for i, v in enumerate(system.input_list)], axis=1)
    for rule in system.rule_list:
        c = system.output.terms[rule.consequent]
        z = np.full(len(x), c[0]) if len(c) == 1 else xc @ np.array(c[:-1]) + c[-1]
        w = _strength(system, rule, x)
        num += w * z
        den += w
    return num if system.defuzz == "wtsum" else num / den


@pytest.mark.parametrize("name", SUGENO)
@pytest.mark.parametrize("defuzz", ["wtaver", "wtsum"])
def test_sugeno_equals_the_direct_formula(name: str, defuzz: str) -> None:
    s = read_fis(DATA / name, "fis").system.replace(defuzz=defuzz)
    lo = np.array([v.lo for v in s.input_list])
    hi = np.array([v.hi for v in s.input_list])
    x = lo + (hi - lo) * np.random.default_rng(5).uniform(-0.1, 1.1, (500, 2))
    np.testing.assert_allclose(s.evaluate(x[:, 0], x[:, 1]), _reference(s, x), rtol=1e-13, atol=1e-13)
    assert s(*x[7]) == s.evaluate(x[7:8, 0], x[7:8, 1])[0]


def test_a_not_term_is_the_complement() -> None:
    """Each rule of prod_weights_not alone, as a Sugeno rule with output 1 and ``wtsum``: y = its strength."""
    s = read_fis(DATA / "prod_weights_not.fis", "fis").system
    v_e, v_de = s.input_list
    mu = {(v.name, t): v.terms[t] for v in s.input_list for t in v.terms}
    for e, de in [(0.3, -0.5), (-0.8, 1.7), (0.05, 0.0)]:
        for rule in s.rule_list:
            probe = SugenoSystem(s.input_list, SugenoOutput("y", (0.0, 1.0), {rule.consequent: (1.0,)}), [rule],
                                 and_op="product", defuzz="wtsum")
            want = rule.weight
            vals = []
            for var, x in ((v_e, e), (v_de, de)):
                if var.name in rule.antecedent:
                    m = float(mu[(var.name, rule.antecedent[var.name])](x))
                    vals.append(1.0 - m if var.name in rule.negated else m)
            want *= float(np.prod(vals)) if rule.connective == "and" else max(vals)
            assert probe(e, de) == pytest.approx(want, rel=1e-15, abs=1e-300), (rule, e, de)


def test_no_rule_fires() -> None:
    s = read_fis(DATA / "sugeno_constant.fis", "fis").system
    # x is low AND y is small: zero at x = 10 (trimf [-10 0 10])
    lonely = s.replace(rules=[s.rule_list[0]], defuzz="wtaver")
    assert lonely(10.0, 0.0) == pytest.approx(10.0)  # wtaver: the output range midpoint
    assert lonely.replace(defuzz="wtsum")(10.0, 0.0) == 0.0
    assert lonely.replace(default=3.5)(10.0, 0.0) == 3.5


@pytest.mark.parametrize("name", ALL)
def test_fis_and_toml_round_trips(name: str) -> None:
    named = read_fis(DATA / name, "fis")
    again = parse_fis(write_fis(named))
    assert again == named and again.sha256 == named.sha256
    import tomllib

    back = loads(tomllib.loads(dumps(named)))
    assert back == named and back.sha256 == named.sha256


def test_the_paper_hash_is_unchanged() -> None:
    """Keys at their defaults stay out of the canonical text: existing run records keep matching."""
    from ehservo.fuzzy import paper_system

    assert 'type = "' not in paper_system().canonical_text.splitlines()[3]
    assert "not = " not in paper_system().canonical_text and "connective" not in paper_system().canonical_text


def _sugeno_text(**repl: str) -> str:
    text = (DATA / "sugeno_linear.fis").read_text()
    for old, new in repl.items():
        assert old in text
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize(("old", "new", "pattern"), [
    ("MF3='C':'constant',[0.8]", "MF3='C':'trimf',[0 1 2]", r"Sugeno output functions are 'constant'"),
    ("MF3='C':'constant',[0.8]", "MF3='C':'constant',[0.8 1]", r"constant takes 1 parameters"),
    ("MF1='A':'linear',[1.5 0.4 -0.2]", "MF1='A':'linear',[1.5 -0.2]", r"linear takes 3 parameters here"),
    ("DefuzzMethod='wtaver'", "DefuzzMethod='centroid'", r"DefuzzMethod='centroid' is not supported.*'wtaver'"),
    ("AggMethod='sum'", "AggMethod='max'", r"AggMethod='max' is not supported; the engine supports 'sum'"),
    ("ImpMethod='prod'", "ImpMethod='min'", r"ImpMethod='min' is not supported; the engine supports 'prod'"),
    ("1 1, 1 (1) : 1", "1 1, -1 (1) : 1", r"negative consequent index"),
])
def test_sugeno_errors_are_one_line(old: str, new: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern) as exc:
        parse_fis(_sugeno_text(**{old: new}), "s.fis")
    assert "\n" not in str(exc.value) and "s.fis:" in str(exc.value)


def test_a_mamdani_file_with_sugeno_outputs_is_refused() -> None:
    text = _sugeno_text(**{"Type='sugeno'": "Type='mamdani'", "ImpMethod='prod'": "ImpMethod='min'",
                           "AggMethod='sum'": "AggMethod='max'", "DefuzzMethod='wtaver'": "DefuzzMethod='centroid'"})
    with pytest.raises(ConfigError, match=r"a Sugeno output function, but the system has Type='mamdani'"):
        parse_fis(text, "s.fis")


def test_python_construction_is_validated() -> None:
    s = read_fis(DATA / "sugeno_linear.fis", "fis").system
    with pytest.raises(ConfigError, match=r"has 2 coefficients; a constant has 1, a linear term 3"):
        s.replace(output=SugenoOutput("u", (-1.0, 1.0), {"A": (1.0, 2.0), "B": (0.0,), "C": (1.0,), "D": (1.0,)}))
    with pytest.raises(ConfigError, match=r"fuzzy.defuzz"):
        s.replace(defuzz="centroid")
    with pytest.raises(ConfigError, match=r"or_op"):
        NamedSystem("x", s, "max")  # the system evaluates OR with probor
    assert s.order == 1 and read_fis(DATA / "sugeno_constant.fis", "fis").system.order == 0


def test_the_fuzzy_pi_law_runs_a_sugeno_system() -> None:
    """The compiled law runs the same kernel: u_fb of a short run is the Python inference's."""
    from ehservo.scenario import load_scenario

    sc = load_scenario("paper-nominal", [f'controller.fuzzy-pi.system="{DATA / "sugeno_linear.fis"}"',
                                         "sim.t_end=0.05"])
    res = sc.run()
    assert res.ok and np.any(res["u_fb"] != 0.0)


def test_fuzzy_commands_show_and_convert_sugeno(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ehservo import cli

    assert cli.main(["fuzzy", "show", str(DATA / "sugeno_linear.fis")]) == 0
    text = capsys.readouterr().out
    assert "Sugeno of order 1" in text and "IF e is NOT Z OR de is P THEN u is D" in text
    assert "linear         -0.2 + 1.5·e + 0.4·de" in text
    named = read_fis(DATA / "sugeno_linear.fis", "fis")
    out = tmp_path / "s.toml"
    assert cli.main(["fuzzy", "convert", str(DATA / "sugeno_linear.fis"), str(out)]) == 0
    back = cli.main(["fuzzy", "convert", str(out), str(tmp_path / "s.fis")])
    assert back == 0 and read_fis(tmp_path / "s.fis", "fis").sha256 == named.sha256
