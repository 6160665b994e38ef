"""Membership functions, variables and rules: values, edge conventions, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehservo.errors import ConfigError
from ehservo.fuzzy import (
    Gaussian,
    LeftShoulder,
    LinguisticVariable,
    RightShoulder,
    Rule,
    RuleTable,
    Singleton,
    Trapezoid,
    Triangle,
    from_table,
)


def test_triangle_values():
    mf = Triangle(-1.0, 0.5, 2.0)
    x = np.array([-2.0, -1.0, -0.25, 0.5, 1.25, 2.0, 3.0])
    np.testing.assert_allclose(mf(x), [0.0, 0.0, 0.5, 1.0, 0.5, 0.0, 0.0], atol=1e-15)


def test_trapezoid_values():
    mf = Trapezoid(0.0, 1.0, 2.0, 4.0)
    x = np.array([-1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(mf(x), [0, 0, 0.5, 1, 1, 1, 0.5, 0, 0], atol=1e-15)


def test_shoulders():
    left = LeftShoulder(-1.0, 1.0)
    right = RightShoulder(-1.0, 1.0)
    x = np.array([-5.0, -1.0, -0.5, 0.0, 0.5, 1.0, 5.0])
    np.testing.assert_allclose(left(x), [1, 1, 0.75, 0.5, 0.25, 0, 0], atol=1e-15)
    np.testing.assert_allclose(right(x), [0, 0, 0.25, 0.5, 0.75, 1, 1], atol=1e-15)
    # The paper's inputs: complementary ramps.
    xs = np.linspace(-1, 1, 101)
    np.testing.assert_allclose(left(xs) + right(xs), 1.0, atol=1e-15)


def test_vertical_edges_take_the_plateau_value():
    up = Triangle(0.0, 0.0, 1.0)  # vertical left edge
    down = Triangle(0.0, 1.0, 1.0)  # vertical right edge
    np.testing.assert_allclose(up(np.array([-1e-12, 0.0, 0.25, 1.0])), [0, 1, 0.75, 0])
    np.testing.assert_allclose(down(np.array([0.0, 0.75, 1.0, 1.0 + 1e-12])), [0, 0.75, 1, 0])
    step = LeftShoulder(0.5, 0.5)
    np.testing.assert_allclose(step(np.array([0.4, 0.5, 0.6])), [1, 1, 0])
    rstep = RightShoulder(0.5, 0.5)
    np.testing.assert_allclose(rstep(np.array([0.4, 0.5, 0.6])), [0, 1, 1])


def test_one_sided_limits_at_vertical_edges():
    up = Triangle(0.0, 0.0, 1.0)
    assert up.limit(0.0, -1) == 0.0
    assert up.limit(0.0, +1) == 1.0
    assert up.limit(1.0, -1) == 0.0
    tr = Trapezoid(0.0, 1.0, 2.0, 2.0)
    assert tr.limit(2.0, -1) == 1.0
    assert tr.limit(2.0, +1) == 0.0
    assert tr.limit(0.5, -1) == tr.limit(0.5, +1) == 0.5


def test_singleton_and_gaussian():
    s = Singleton(0.25)
    np.testing.assert_array_equal(s(np.array([0.0, 0.25, 0.5])), [0.0, 1.0, 0.0])
    g = Gaussian(1.0, 0.5)
    x = np.array([0.0, 1.0, 1.5])
    np.testing.assert_allclose(g(x), np.exp(-0.5 * ((x - 1.0) / 0.5) ** 2), rtol=1e-15)
    assert not g.piecewise_linear


def test_call_keeps_shape_and_propagates_nan():
    mf = Triangle(0.0, 1.0, 2.0)
    x = np.array([[0.5, 1.0], [math.nan, 1.5]])
    out = mf(x)
    assert out.shape == (2, 2)
    assert math.isnan(out[1, 0])
    np.testing.assert_allclose(out[0], [0.5, 1.0])
    assert mf(1.5).shape == ()


@settings(max_examples=60, deadline=None)
@given(pts=st.lists(st.floats(-10, 10, allow_nan=False), min_size=4, max_size=4),
       x=st.floats(-20, 20, allow_nan=False))
def test_trapezoid_matches_piecewise_formula(pts: list[float], x: float):
    a, b, c, d = sorted(pts)
    if a == d:
        return
    mf = Trapezoid(a, b, c, d)
    got = float(mf(np.array([x]))[0])
    if x < a or x > d:
        want = 0.0
    elif b <= x <= c:
        want = 1.0
    elif x < b:
        want = (x - a) / (b - a)
    else:
        want = (d - x) / (d - c)
    assert got == pytest.approx(want, abs=1e-12)
    assert 0.0 <= got <= 1.0


@pytest.mark.parametrize(
    ("make", "key"),
    [
        (lambda: Triangle(1.0, 0.0, 2.0), "Triangle.a"),
        (lambda: Triangle(0.0, 3.0, 2.0), "Triangle.b"),
        (lambda: Triangle(0.0, math.nan, 2.0), "Triangle.b"),
        (lambda: Triangle(0.0, 0.0, 0.0), "Triangle.c"),
        (lambda: Trapezoid(0.0, 1.0, 0.5, 2.0), "Trapezoid.b"),
        (lambda: Trapezoid(0.0, 1.0, 2.0, math.inf), "Trapezoid.d"),
        (lambda: LeftShoulder(1.0, 0.0), "LeftShoulder.a"),
        (lambda: RightShoulder("0", 1.0), "RightShoulder.a"),
        (lambda: Gaussian(0.0, 0.0), "Gaussian.sigma"),
        (lambda: Gaussian(0.0, -1.0), "Gaussian.sigma"),
        (lambda: Singleton(math.nan), "Singleton.x0"),
        (lambda: Triangle(True, 1.0, 2.0), "Triangle.a"),
    ],
)
def test_bad_parameters_raise_config_error_naming_the_field(make, key):
    with pytest.raises(ConfigError) as exc:
        make()
    assert exc.value.key == key
    assert "must" in exc.value.message


def test_order_error_message_names_the_rule():
    with pytest.raises(ConfigError, match=r"a <= b <= c; got a=1, b=0, c=2"):
        Triangle(1.0, 0.0, 2.0)


def test_variable_validation_and_lookup():
    v = LinguisticVariable("E", (-1, 1), {"N": LeftShoulder(-1, 1), "P": RightShoulder(-1, 1)})
    assert v.universe == (-1.0, 1.0)
    assert v.term_names == ("N", "P")
    assert v.index("P") == 1
    with pytest.raises(ConfigError, match=r"unknown term 'Z'; must be one of 'N', 'P'"):
        v.index("Z")
    with pytest.raises(ConfigError) as exc:
        LinguisticVariable("E", (1, -1), {"N": LeftShoulder(-1, 1)})
    assert exc.value.key == "E.universe"
    with pytest.raises(ConfigError) as exc:
        LinguisticVariable("E", (-1, math.nan), {"N": LeftShoulder(-1, 1)})
    assert exc.value.key == "E.universe"
    with pytest.raises(ConfigError) as exc:
        LinguisticVariable("E", (-1, 1), {})
    assert exc.value.key == "E.terms"
    with pytest.raises(ConfigError) as exc:
        LinguisticVariable("E", (-1, 1), {"N": (0, 1, 2)})
    assert exc.value.key == "E.terms.N"
    # Frozen and hashable, and the terms cannot be changed behind its back.
    assert hash(v) == hash(LinguisticVariable("E", (-1, 1), dict(v.terms)))
    with pytest.raises(TypeError):
        v.terms["Z"] = Triangle(0, 1, 2)


def test_rules_and_tables():
    r = Rule({"E": "N", "CE": "P"}, "PB", 0.5)
    assert str(r) == "IF E is N AND CE is P THEN PB (weight 0.5)"
    with pytest.raises(ConfigError) as exc:
        Rule({"E": "N"}, "PB", 1.5)
    assert exc.value.key == "rule.weight"
    assert "[0, 1]" in exc.value.message
    with pytest.raises(ConfigError) as exc:
        Rule({}, "PB")
    assert exc.value.key == "rule.antecedent"
    rules = from_table(["N", "P"], ["N", "Z", "P"], [["A", None, "B"], ["C", "D", ""]],
                       rows_var="E", cols_var="CE")
    assert [(dict(x.antecedent), x.consequent) for x in rules] == [
        ({"E": "N", "CE": "N"}, "A"),
        ({"E": "N", "CE": "P"}, "B"),
        ({"E": "P", "CE": "N"}, "C"),
        ({"E": "P", "CE": "Z"}, "D"),
    ]
    with pytest.raises(ConfigError) as exc:
        RuleTable("E", "CE", ("N", "P"), ("N", "P"), (("A", "B"),))
    assert exc.value.key == "rule_table.table"
    with pytest.raises(ConfigError) as exc:
        RuleTable("E", "CE", ("N", "P"), ("N", "P"), (("A", "B"), ("C",)))
    assert exc.value.key == "rule_table.table[1]"
