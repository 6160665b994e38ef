"""Mamdani inference: exact defuzzification against closed forms and brute-force sampling,
compiled vs interpreted paths, conventions (clipping, NaN, no rule firing), validation."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehservo._jit import jit
from ehservo.errors import ConfigError
from ehservo.fuzzy import (
    Gaussian,
    LeftShoulder,
    LinguisticVariable,
    MamdaniSystem,
    RightShoulder,
    Rule,
    Singleton,
    Trapezoid,
    Triangle,
    fresh_workspace,
    infer,
    infer2,
    paper_fuzzy_pi,
    tables,
)
from ehservo.fuzzy import inference as inference_mod
from ehservo.fuzzy import membership as membership_mod
from ehservo.fuzzy.membership import MembershipFunction

# --------------------------------------------------------------------------- helpers

#: Samples of the brute-force reference (plus every breakpoint and its two sides).
BRUTE_N = 100_001
#: Offset used to sample both sides of a breakpoint (vertical edges).
EDGE_EPS = 1e-12


def one_input_system(out_terms: dict[str, MembershipFunction], rules: list[Rule], *,
                     universe: tuple[float, float] = (0.0, 1.0), **ops: str) -> MamdaniSystem:
    """A system with one input X on [0, 1] whose term "ON" is 1 everywhere, "RAMP" = x."""
    x = LinguisticVariable("X", (0.0, 1.0), {"ON": RightShoulder(0.0, 0.0), "RAMP": RightShoulder(0.0, 1.0)})
    y = LinguisticVariable("Y", universe, out_terms)
    return MamdaniSystem([x], y, rules, **ops)


def brute_strengths(system: MamdaniSystem, x: tuple[float, ...]) -> list[tuple[float, MembershipFunction]]:
    """Firing strength and consequent set of every rule, written independently of the engine."""
    mu = {}
    for var, xi in zip(system.input_list, x):
        xc = min(max(xi, var.lo), var.hi)
        mu[var.name] = {t: float(mf(np.array([xc]))[0]) for t, mf in var.terms.items()}
    out = []
    for rule in system.rule_list:
        vals = [mu[v][t] for v, t in rule.antecedent.items()]
        w = (min(vals) if system.and_op == "min" else float(np.prod(vals))) * rule.weight
        out.append((w, system.output.terms[rule.consequent]))
    return out


def brute_grid(system: MamdaniSystem, x: tuple[float, ...], n: int = BRUTE_N) -> np.ndarray:
    """A fine grid plus every breakpoint (both sides) and every clip-level crossing, so
    the sampled aggregate misses only the kinks where two sets intersect."""
    lo, hi = system.output.universe
    pts = [np.linspace(lo, hi, n)]
    for mf in system.output.terms.values():
        b = np.array(mf.breakpoints())
        pts += [b, b - EDGE_EPS, b + EDGE_EPS]
    if system.implication == "min":
        for w, mf in brute_strengths(system, x):
            a, b_, c, d = mf.trapezoid()
            pts.append(np.array([a + w * (b_ - a), d - w * (d - c)]))
    y = np.unique(np.concatenate(pts))
    return y[(y >= lo) & (y <= hi) & np.isfinite(y)]


def brute_aggregate(system: MamdaniSystem, x: tuple[float, ...], y: np.ndarray) -> np.ndarray:
    """Aggregate output set sampled on ``y``."""
    agg = np.zeros_like(y)
    for w, mf in brute_strengths(system, x):
        out = mf(y)
        implied = np.minimum(w, out) if system.implication == "min" else w * out
        agg = np.maximum(agg, implied) if system.aggregation == "max" else agg + implied
    return np.minimum(agg, 1.0)


def brute_defuzz(y: np.ndarray, m: np.ndarray, method: str) -> float:
    dy = np.diff(y)
    cell = 0.5 * dy * (m[1:] + m[:-1])
    area = cell.sum()
    if method == "centroid":
        mom = (dy * (m[:-1] * (2 * y[:-1] + y[1:]) + m[1:] * (y[:-1] + 2 * y[1:])) / 6).sum()
        return float(mom / area)
    if method == "bisector":
        cum = np.concatenate([[0.0], np.cumsum(cell)])
        k = int(np.searchsorted(cum, 0.5 * area))
        # Linear interpolation of the cumulative area inside the cell (error O(dy²)).
        f = (0.5 * area - cum[k - 1]) / (cum[k] - cum[k - 1])
        return float(y[k - 1] + f * (y[k] - y[k - 1]))
    top = m.max()
    at_top = m >= top * (1 - 1e-9)
    seg = at_top[1:] & at_top[:-1]
    if dy[seg].sum() > 1e3 * EDGE_EPS:  # plateaus (not a peak sampled at b ± eps)
        return float(((y[1:] + y[:-1]) / 2 * dy)[seg].sum() / dy[seg].sum())
    # Isolated maxima: one point each (the grid samples breakpoints 3 times).
    pts = y[at_top]
    groups = np.split(pts, np.where(np.diff(pts) > 1e-9)[0] + 1)
    return float(np.mean([g.mean() for g in groups]))


def random_mf(rng: np.random.Generator, lo: float, hi: float, *, vertical: bool,
              shoulders: bool) -> MembershipFunction:
    w = hi - lo
    kinds = ["tri", "trap"] + (["left", "right"] if shoulders else [])
    kind = kinds[int(rng.integers(len(kinds)))]
    n = {"tri": 3, "trap": 4, "left": 2, "right": 2}[kind]
    centre = rng.uniform(lo, hi)
    p = np.sort(centre + rng.uniform(-0.6, 0.6, n) * w)
    if vertical and rng.random() < 0.5:
        i = int(rng.integers(n - 1))
        p[i + 1] = p[i]
    if p[0] == p[-1]:
        p[-1] += 0.1 * w
    args = [float(v) for v in p]
    return {"tri": Triangle, "trap": Trapezoid, "left": LeftShoulder, "right": RightShoulder}[kind](*args)


def random_system(seed: int, *, n_inputs: int = 2, vertical: bool = True, weights: bool = True,
                  **ops: str) -> MamdaniSystem:
    """A random system: random universes, 2-3 sets per input, 3-5 output sets, random rules."""
    rng = np.random.default_rng(seed)
    inputs = []
    for i in range(n_inputs):
        lo = rng.uniform(-3, 1)
        hi = lo + rng.uniform(0.5, 4)
        terms = {f"T{t}": random_mf(rng, lo, hi, vertical=vertical, shoulders=True)
                 for t in range(int(rng.integers(2, 4)))}
        inputs.append(LinguisticVariable(f"x{i}", (lo, hi), terms))
    lo = rng.uniform(-2, 0)
    hi = lo + rng.uniform(0.5, 3)
    out_terms = {}
    grid = np.linspace(lo, hi, 1001)
    n_out = int(rng.integers(3, 6))
    while len(out_terms) < n_out:
        mf = random_mf(rng, lo, hi, vertical=vertical, shoulders=False)
        if mf(grid).sum() > 0:  # must have area on the universe
            out_terms[f"O{len(out_terms)}"] = mf
    out = LinguisticVariable("y", (lo, hi), out_terms)
    rules = []
    for combo in itertools.product(*[v.term_names for v in inputs]):
        if rng.random() < 0.75:
            ante = {v.name: t for v, t in zip(inputs, combo) if rng.random() < 0.85 or n_inputs == 1}
            if not ante:
                ante = {inputs[0].name: combo[0]}
            weight = float(rng.uniform(0.3, 1.0)) if weights and rng.random() < 0.3 else 1.0
            rules.append(Rule(ante, f"O{int(rng.integers(len(out_terms)))}", weight))
    if not rules:
        rules.append(Rule({inputs[0].name: inputs[0].term_names[0]}, "O0"))
    return MamdaniSystem(inputs, out, rules, **ops)


def random_inputs(system: MamdaniSystem, rng: np.random.Generator, n: int) -> list[tuple[float, ...]]:
    # A little outside the universes, to exercise clipping.
    return [tuple(float(rng.uniform(v.lo - 0.1 * (v.hi - v.lo), v.hi + 0.1 * (v.hi - v.lo)))
                  for v in system.input_list) for _ in range(n)]


# --------------------------------------------------------------------------- closed forms


def clipped_right_triangle_centroid(h: float) -> float:
    """Centroid of min(h, 1 - y) on [0, 1] (Triangle(0, 0, 1) clipped at h)."""
    area = h - h * h / 2
    moment = h * (1 - h) ** 2 / 2 + h * h / 2 - h**3 / 3
    return moment / area


@pytest.mark.parametrize("h", [1.0, 0.75, 0.5, 0.2, 0.01])
def test_clipped_vertical_edge_triangle_is_exact(h: float):
    # Rule weight h on an always-firing rule clips the output at h.
    sys_ = one_input_system({"A": Triangle(0.0, 0.0, 1.0)}, [Rule({"X": "ON"}, "A", h)])
    assert sys_(0.3) == pytest.approx(clipped_right_triangle_centroid(h), abs=1e-15)
    assert sys_.replace(defuzz="mom")(0.3) == pytest.approx((1 - h) / 2 if h < 1 else 0.0, abs=1e-15)
    # Product implication scales the triangle: the centroid stays at 1/3.
    assert sys_.replace(implication="product")(0.3) == pytest.approx(1 / 3, abs=1e-15)


def test_bisector_closed_forms():
    full = one_input_system({"A": Triangle(0.0, 0.0, 1.0)}, [Rule({"X": "ON"}, "A")], defuzz="bisector")
    assert full(0.5) == pytest.approx(1 - 1 / math.sqrt(2), abs=1e-15)
    # Rectangle-like plateau (trapezoid with vertical edges): bisector at its middle.
    box = one_input_system({"A": Trapezoid(0.2, 0.2, 0.6, 0.6)}, [Rule({"X": "ON"}, "A")],
                           defuzz="bisector")
    assert box(0.5) == pytest.approx(0.4, abs=1e-15)


def test_two_separated_sets_gap_conventions():
    terms = {"A": Triangle(-1.0, -0.75, -0.5), "B": Triangle(0.5, 0.75, 1.0)}
    rules = [Rule({"X": "ON"}, "A"), Rule({"X": "ON"}, "B")]
    sys_ = one_input_system(terms, rules, universe=(-1.0, 1.0))
    assert sys_(0.5) == pytest.approx(0.0, abs=1e-15)
    # Half the area is reached anywhere in the gap (-0.5, 0.5): its midpoint.
    assert sys_.replace(defuzz="bisector")(0.5) == pytest.approx(0.0, abs=1e-12)
    # Two isolated maxima of equal height: their mean.
    assert sys_.replace(defuzz="mom")(0.5) == pytest.approx(0.0, abs=1e-15)
    # Weaken B via the RAMP input (x = 0.4): centroid moves towards A, analytically.
    rules2 = [Rule({"X": "ON"}, "A"), Rule({"X": "RAMP"}, "B")]
    s2 = one_input_system(terms, rules2, universe=(-1.0, 1.0), implication="product")
    # Scaled triangles: areas 0.25·1 and 0.25·0.4, centroids -0.75 and 0.75.
    assert s2(0.4) == pytest.approx((-0.75 * 1 + 0.75 * 0.4) / 1.4, abs=1e-15)
    assert s2.replace(defuzz="mom")(0.4) == pytest.approx(-0.75, abs=1e-15)


def test_output_sets_are_truncated_to_the_universe():
    # Triangle centred on the upper end: only its rising half counts.
    sys_ = one_input_system({"A": Triangle(0.5, 1.0, 1.5)}, [Rule({"X": "ON"}, "A")])
    assert sys_(0.1) == pytest.approx((0.5 + 1.0 + 1.0) / 3, abs=1e-15)


def test_bounded_sum_closed_form():
    # Two identical always-firing rules at strength 0.75 on a box: sum 1.5, bounded to 1.
    terms = {"A": Trapezoid(0.0, 0.0, 0.5, 0.5), "B": Triangle(0.5, 0.5, 1.0)}
    rules = [Rule({"X": "ON"}, "A", 0.75), Rule({"X": "ON"}, "A", 0.75), Rule({"X": "ON"}, "B", 0.5)]
    s = one_input_system(terms, rules, aggregation="sum")
    # Box [0, 0.5] at height 1 (area 0.5, centroid 0.25) + triangle min(0.5, 2(1-y)) on
    # [0.5, 1]: plateau [0.5, 0.75] at 0.5 and ramp to 0 at 1.
    a2 = 0.25 * 0.5 + 0.5 * 0.25 * 0.5
    m2 = 0.5 * (0.75**2 - 0.5**2) / 2 + (0.5 * 0.25 / 2) * (0.75 + 0.25 / 3)
    assert s(0.3) == pytest.approx((0.5 * 0.25 + m2) / (0.5 + a2), abs=1e-14)


# --------------------------------------------------------------------------- conventions


def test_no_rule_fires_gives_documented_default():
    x = LinguisticVariable("X", (0.0, 1.0), {"LOW": Triangle(0.0, 0.0, 0.4)})
    y = LinguisticVariable("Y", (2.0, 6.0), {"A": Triangle(2.0, 3.0, 4.0)})
    s = MamdaniSystem([x], y, [Rule({"X": "LOW"}, "A")])
    assert s(0.9) == 4.0  # output universe midpoint
    assert s.replace(default=2.5)(0.9) == 2.5
    assert s(0.0) == pytest.approx(3.0, abs=1e-15)
    with pytest.raises(ConfigError) as exc:
        s.replace(default=7.0)
    assert exc.value.key == "fuzzy.default"
    assert "[2, 6]" in exc.value.message


def test_inputs_are_clipped_and_nan_propagates():
    s = paper_fuzzy_pi()
    assert s(-5.0, -7.0) == s(-1.0, -1.0)
    assert s(3.0, 0.2) == s(1.0, 0.2)
    assert math.isnan(s(math.nan, 0.0))
    assert math.isnan(s.evaluate(np.array([0.0, math.nan]), 0.0)[1])
    c = s.compile()
    assert math.isnan(infer(c, np.zeros(3)))  # wrong length: NaN, never a crash


def test_gaussian_inputs_are_supported():
    x = LinguisticVariable("X", (-3.0, 3.0), {"Z": Gaussian(0.0, 1.0)})
    y = LinguisticVariable("Y", (0.0, 1.0), {"A": Triangle(0.0, 0.0, 1.0)})
    s = MamdaniSystem([x], y, [Rule({"X": "Z"}, "A")])
    h = math.exp(-0.5 * 1.2**2)
    assert s(1.2) == pytest.approx(clipped_right_triangle_centroid(h), abs=1e-14)


def test_singleton_input_term():
    x = LinguisticVariable("X", (0.0, 1.0), {"S": Singleton(0.5), "ON": RightShoulder(0.0, 0.0)})
    y = LinguisticVariable("Y", (0.0, 1.0), {"A": Triangle(0.0, 0.0, 1.0), "B": Triangle(0.0, 1.0, 1.0)})
    s = MamdaniSystem([x], y, [Rule({"X": "S"}, "B"), Rule({"X": "ON"}, "A")])
    assert s(0.5) == pytest.approx(0.5, abs=1e-15)  # both fire: symmetric
    assert s(0.4) == pytest.approx(1 / 3, abs=1e-15)  # only A


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("change", "key", "text"),
    [
        ({"and_op": "mn"}, "fuzzy.and_op", "one of 'min', 'product'"),
        ({"implication": "clip"}, "fuzzy.implication", "one of 'min', 'product'"),
        ({"aggregation": "or"}, "fuzzy.aggregation", "one of 'max', 'sum'"),
        ({"defuzz": "centroids"}, "fuzzy.defuzz", "did you mean 'centroid'"),
    ],
)
def test_bad_operator_names(change, key, text):
    with pytest.raises(ConfigError) as exc:
        paper_fuzzy_pi().replace(**change)
    assert exc.value.key == key
    assert text in exc.value.message


def test_bad_rules_name_the_offending_entry():
    s = paper_fuzzy_pi()
    e, ce = s.input_list
    with pytest.raises(ConfigError) as exc:
        MamdaniSystem([e, ce], s.output, [Rule({"E": "Z"}, "PB")])
    assert exc.value.key == "fuzzy.rules[0].antecedent.E"
    assert "'N', 'P'" in exc.value.message
    with pytest.raises(ConfigError) as exc:
        MamdaniSystem([e, ce], s.output, [Rule({"E": "N"}, "PB"), Rule({"ERR": "N"}, "PB")])
    assert exc.value.key == "fuzzy.rules[1].antecedent"
    assert "'E', 'CE'" in exc.value.message
    with pytest.raises(ConfigError) as exc:
        MamdaniSystem([e, ce], s.output, [Rule({"E": "N"}, "XX")])
    assert exc.value.key == "fuzzy.rules[0].consequent"
    assert "'NB', 'N', 'P', 'PB'" in exc.value.message
    with pytest.raises(ConfigError) as exc:
        MamdaniSystem([e, ce], s.output, [])
    assert exc.value.key == "fuzzy.rules"
    with pytest.raises(ConfigError) as exc:
        MamdaniSystem([e, e], s.output, [Rule({"E": "N"}, "PB")])
    assert exc.value.key == "fuzzy.E"


def test_output_sets_must_be_piecewise_linear_with_area():
    x = LinguisticVariable("X", (0.0, 1.0), {"ON": RightShoulder(0.0, 0.0)})
    for bad, text in [(Gaussian(0.5, 0.1), "piecewise linear"), (Singleton(0.5), "zero area"),
                      (Triangle(2.0, 3.0, 4.0), "zero area")]:
        y = LinguisticVariable("Y", (0.0, 1.0), {"G": bad})
        with pytest.raises(ConfigError) as exc:
            MamdaniSystem([x], y, [Rule({"X": "ON"}, "G")])
        assert exc.value.key == "fuzzy.Y.terms.G"
        assert text in exc.value.message


def test_wrong_number_of_inputs():
    s = paper_fuzzy_pi()
    with pytest.raises(ConfigError, match="expected 2 input values"):
        s(0.1)
    with pytest.raises(ConfigError, match="expected 2 input arrays"):
        s.evaluate(np.zeros(3))
    assert math.isnan(infer2(one_input_system({"A": Triangle(0, 0, 1)}, [Rule({"X": "ON"}, "A")]).compile(),
                             0.1, 0.2))


# --------------------------------------------------------------------------- compiled structure


def test_compiled_tables_of_the_paper_system():
    t = tables(paper_fuzzy_pi().compile())
    np.testing.assert_allclose(t["bp"], [-1, -1 / 3, 1 / 3, 1], atol=1e-15)
    np.testing.assert_array_equal(t["rule_ante"], [[0, 0], [0, 1], [1, 0], [1, 1]])
    np.testing.assert_array_equal(t["rule_slot"], [3, 2, 1, 0])  # PB, P, N, NB
    # NB on [-1, -1/3]: 1 -> 0; N: 0 -> 1.
    np.testing.assert_allclose(t["out_lin"][0, 0], [1, 0], atol=1e-15)
    np.testing.assert_allclose(t["out_lin"][0, 1], [0, 1], atol=1e-15)
    assert not t["bp"].flags.writeable


def test_sum_with_clip_keeps_one_slot_per_rule():
    s = paper_fuzzy_pi(aggregation="sum")
    t = tables(s.compile())
    np.testing.assert_array_equal(t["rule_slot"], [0, 1, 2, 3])
    np.testing.assert_array_equal(t["slot_term"], [3, 2, 1, 0])


# --------------------------------------------------------------------------- brute force


OPS = [dict(and_op=a, implication=i, aggregation=g)
       for a in ("min", "product") for i in ("min", "product") for g in ("max", "sum")]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), ops=st.sampled_from(OPS),
       defuzz=st.sampled_from(["centroid", "bisector", "mom"]), n_inputs=st.integers(1, 3))
def test_exact_defuzzification_matches_brute_force(seed: int, ops: dict[str, str], defuzz: str,
                                                   n_inputs: int):
    s = random_system(seed, n_inputs=n_inputs, defuzz=defuzz, **ops)
    rng = np.random.default_rng(seed + 1)
    lo, hi = s.output.universe
    # Sampling error of the reference, estimated from two resolutions: O(dy²) for the
    # centroid and bisector, O(dy) at plateau ends for mom.
    base = 1e-9 * max(1.0, hi - lo) + (2 * (hi - lo) / BRUTE_N if defuzz == "mom" else 0.0)
    for x in random_inputs(s, rng, 4):
        y = brute_grid(s, x)
        m = brute_aggregate(s, x, y)
        got = s(*x)
        if m.max() == 0.0:
            assert got == pytest.approx(0.5 * (lo + hi), abs=0)
            continue
        if defuzz == "bisector":
            # Half the area may fall in a zero gap, where every point bisects.
            cum = np.concatenate([[0], np.cumsum(0.5 * np.diff(y) * (m[1:] + m[:-1]))])
            gap = y[np.abs(cum - 0.5 * cum[-1]) <= 1e-12 * cum[-1]]
            if gap.size > 1:
                assert gap.min() - base <= got <= gap.max() + base
                continue
        coarse = brute_defuzz(y, m, defuzz)
        y2 = brute_grid(s, x, 2 * BRUTE_N - 1)
        fine = brute_defuzz(y2, brute_aggregate(s, x, y2), defuzz)
        assert got == pytest.approx(fine, abs=base + 4 * abs(fine - coarse)), (x, got, fine, coarse)


@pytest.mark.parametrize("defuzz", ["centroid", "bisector", "mom"])
def test_paper_system_brute_force(defuzz: str):
    s = paper_fuzzy_pi(defuzz=defuzz)
    tol = 1e-8 if defuzz != "mom" else 4.0 / BRUTE_N
    for x in [(0.3, -0.2), (-0.7, 0.9), (0.05, 0.01), (1.0, 1.0), (-0.4, -0.4)]:
        y = brute_grid(s, x)
        assert s(*x) == pytest.approx(brute_defuzz(y, brute_aggregate(s, x, y), defuzz), abs=tol)


# --------------------------------------------------------------------------- the paths agree


@pytest.fixture
def interpreted(monkeypatch: pytest.MonkeyPatch) -> Callable[..., float]:
    """The pure-Python originals of every kernel (``func.py_func``), wired together."""
    for name in ("trapezoid_value", "gaussian_value", "mf_value"):
        monkeypatch.setattr(membership_mod, name, getattr(membership_mod, name).py_func)
    monkeypatch.setattr(inference_mod, "mf_value", membership_mod.mf_value)
    for name in ("fire", "aggregate_pieces", "integrate", "bisector", "mean_of_maximum", "_infer_core"):
        monkeypatch.setattr(inference_mod, name, getattr(inference_mod, name).py_func)
    return inference_mod.infer.py_func


@pytest.mark.parametrize("seed", range(6))
def test_compiled_and_interpreted_paths_agree(seed: int, interpreted: Callable[..., float]):
    ops = OPS[seed % len(OPS)]
    for defuzz in ("centroid", "bisector", "mom"):
        s = random_system(100 + seed, defuzz=defuzz, **ops)
        c = s.compile()
        for x in random_inputs(s, np.random.default_rng(seed), 5):
            xa = np.array(x)
            fast = infer(c, xa)
            slow = interpreted(fresh_workspace(c), xa)
            assert slow == pytest.approx(fast, abs=1e-13)
            assert s(*x) == fast


def test_evaluate_matches_scalar_calls_and_broadcasts():
    s = paper_fuzzy_pi()
    rng = np.random.default_rng(3)
    e = rng.uniform(-1.2, 1.2, (7, 5))
    ce = rng.uniform(-1.2, 1.2, (5,))
    out = s.evaluate(e, ce)
    assert out.shape == (7, 5)
    want = np.array([[s(e[i, j], ce[j]) for j in range(5)] for i in range(7)])
    np.testing.assert_array_equal(out, want)
    c = s.compile()
    np.testing.assert_array_equal([infer2(c, a, b) for a, b in zip(e[0], ce)], out[0])


@jit
def _user_loop(c, xs0, xs1):
    """A compiled caller, as the engine's loop will be."""
    acc = 0.0
    for i in range(xs0.shape[0]):
        acc += infer2(c, xs0[i], xs1[i])
    return acc


def test_infer2_is_callable_from_compiled_code():
    s = paper_fuzzy_pi()
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1, 1, (2, 200))
    assert _user_loop(s.compile(), a, b) == pytest.approx(float(s.evaluate(a, b).sum()), abs=1e-12)


def test_fully_interpreted_process_agrees():
    """With EHSERVO_DISABLE_JIT=1 nothing is compiled; the numbers must be the same."""
    code = textwrap.dedent("""
        import json, numpy as np
        from ehservo.fuzzy import paper_fuzzy_pi
        s = paper_fuzzy_pi()
        g = np.linspace(-1, 1, 5)
        print(json.dumps([float(s(a, b)) for a in g for b in g]))
    """)
    env = dict(os.environ, EHSERVO_DISABLE_JIT="1")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True, timeout=120)
    slow = json.loads(res.stdout)
    g = np.linspace(-1, 1, 5)
    s = paper_fuzzy_pi()
    np.testing.assert_allclose(slow, [s(a, b) for a in g for b in g], atol=1e-13, rtol=0)
