"""The exact centroid against scikit-fuzzy (a test-only dependency).

scikit-fuzzy samples the output universe, so it is only a reference up to its
resolution; it adds the clip-level crossings to its grid but not the points where two
clipped sets intersect, so its centroid error is O(dx²). It supports ``min``/``product``
AND, ``min`` implication and ``max`` aggregation; it combines rules with the same
consequent at the term level (max of their strengths), which with min implication and
max aggregation is exactly the same as aggregating the rules one by one, so any rule
base can be compared.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ehservo.fuzzy import LinguisticVariable, MamdaniSystem, Rule, paper_fuzzy_pi
from ehservo.fuzzy.membership import MembershipFunction

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:skfuzzy")

skfuzzy = pytest.importorskip("skfuzzy")
ctrl = pytest.importorskip("skfuzzy.control")

#: Output-universe samples of the reference (dx = 1e-4 on the paper's [-1, 1]).
SKF_N = 20_001
#: Input-universe samples (inputs are interpolated linearly, exact at breakpoints).
SKF_N_IN = 2_001
AGREE_TOL = 1e-5


def _universe(var: LinguisticVariable, n: int, with_breakpoints: bool) -> np.ndarray:
    u = np.linspace(var.lo, var.hi, n)
    if with_breakpoints:
        bps = [b for mf in var.terms.values() for b in mf.breakpoints() if var.lo < b < var.hi]
        u = np.union1d(u, bps)
    return u


def _term(mf: MembershipFunction, u: np.ndarray) -> np.ndarray:
    return mf(u)


def to_skfuzzy(system: MamdaniSystem, n_out: int = SKF_N, *, out_breakpoints: bool = True):
    """The same system as a scikit-fuzzy ControlSystem."""
    ants = {}
    for var in system.input_list:
        u = _universe(var, SKF_N_IN, True)
        a = ctrl.Antecedent(u, var.name)
        for t, mf in var.terms.items():
            a[t] = _term(mf, u)
        ants[var.name] = a
    out = system.output
    uo = _universe(out, n_out, out_breakpoints)
    cons = ctrl.Consequent(uo, out.name, defuzzify_method=system.defuzz)
    for t, mf in out.terms.items():
        cons[t] = _term(mf, uo)
    and_func = np.fmin if system.and_op == "min" else np.multiply
    rules = []
    for r in system.rule_list:
        # skfuzzy's ~term is 1 − μ and | is its or_func: NOT and OR map one to one
        terms = [~ants[v][t] if v in r.negated else ants[v][t] for v, t in r.antecedent.items()]
        ante = terms[0]
        for extra in terms[1:]:
            ante = (ante | extra) if r.connective == "or" else (ante & extra)
        rules.append(ctrl.Rule(ante, cons[r.consequent], and_func=and_func, or_func=np.fmax))
    return ctrl.ControlSystem(rules)


def skf_compute(cs, system: MamdaniSystem, x: tuple[float, ...]) -> float | None:
    sim = ctrl.ControlSystemSimulation(cs, cache=False)
    for var, xi in zip(system.input_list, x):
        sim.input[var.name] = xi
    try:
        sim.compute()
    except (ValueError, AssertionError, KeyError):  # no rule fired: skfuzzy refuses
        return None
    if system.output.name not in sim.output:  # no rule fired (lenient mode)
        return None
    return float(sim.output[system.output.name])


def test_paper_system_agrees_with_skfuzzy_on_a_grid():
    s = paper_fuzzy_pi()
    cs = to_skfuzzy(s, out_breakpoints=False)  # 1/3 is not on the grid: the plain sampled case
    g = np.linspace(-1, 1, 9)
    worst = 0.0
    for e, ce in itertools.product(g, g):
        ref = skf_compute(cs, s, (e, ce))
        assert ref is not None
        worst = max(worst, abs(s(e, ce) - ref))
    assert worst <= AGREE_TOL
    print(f"paper system: max |exact - skfuzzy({SKF_N})| = {worst:.2e}")


def _random_pl_system(seed: int, and_op: str, not_or: bool = False) -> MamdaniSystem:
    """Random 2-input system of triangles/trapezoids/shoulders without vertical edges."""
    rng = np.random.default_rng(seed)
    from ehservo.fuzzy import LeftShoulder, RightShoulder, Trapezoid, Triangle

    def mf(lo: float, hi: float, shoulders: bool) -> MembershipFunction:
        w = hi - lo
        while True:
            kinds = ["tri", "trap"] + (["left", "right"] if shoulders else [])
            kind = kinds[int(rng.integers(len(kinds)))]
            n = {"tri": 3, "trap": 4, "left": 2, "right": 2}[kind]
            p = np.sort(rng.uniform(lo - 0.3 * w, hi + 0.3 * w, n))
            if np.min(np.diff(p)) < 1e-3 * w:
                continue  # keep edges sloped: skfuzzy cannot represent vertical ones
            if not shoulders and not (p[0] < hi and p[-1] > lo):
                continue
            cls = {"tri": Triangle, "trap": Trapezoid, "left": LeftShoulder, "right": RightShoulder}[kind]
            return cls(*[float(v) for v in p])

    inputs = []
    for i in range(2):
        lo = float(rng.uniform(-2, 0))
        hi = lo + float(rng.uniform(1, 3))
        inputs.append(LinguisticVariable(f"x{i}", (lo, hi), {f"T{t}": mf(lo, hi, True)
                                                             for t in range(int(rng.integers(2, 4)))}))
    lo = float(rng.uniform(-2, 0))
    hi = lo + float(rng.uniform(1, 3))
    out = LinguisticVariable("y", (lo, hi), {f"O{k}": mf(lo, hi, False) for k in range(int(rng.integers(3, 6)))})
    rules = [Rule({"x0": a, "x1": b}, f"O{int(rng.integers(len(out.terms)))}")
             for a, b in itertools.product(inputs[0].term_names, inputs[1].term_names) if rng.random() < 0.8]
    rules = rules or [Rule({"x0": "T0"}, "O0")]
    if not_or:  # negate a random subset of the terms, make every third rule an OR rule
        rules = [Rule(r.antecedent, r.consequent, r.weight,
                      frozenset(v for v in r.antecedent if rng.random() < 0.4), "or" if k % 3 == 0 else "and")
                 for k, r in enumerate(rules)]
    return MamdaniSystem(inputs, out, rules, and_op=and_op)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("not_or", [False, True])
def test_random_systems_agree_with_skfuzzy(seed: int, not_or: bool):
    """Also with NOT terms (1 − μ) and OR rules (max), which skfuzzy evaluates independently."""
    and_op = "min" if seed % 2 == 0 else "product"
    s = _random_pl_system(1000 + seed, and_op, not_or)
    cs = to_skfuzzy(s)
    rng = np.random.default_rng(seed)
    compared = 0
    worst = 0.0
    for _ in range(6):
        x = tuple(float(rng.uniform(v.lo, v.hi)) for v in s.input_list)
        ref = skf_compute(cs, s, x)
        got = s(*x)
        if ref is None:
            # skfuzzy raises when nothing fires; we return the documented default.
            assert got == pytest.approx(0.5 * sum(s.output.universe), abs=0)
            continue
        compared += 1
        worst = max(worst, abs(got - ref))
        assert got == pytest.approx(ref, abs=AGREE_TOL * max(1.0, s.output.hi - s.output.lo))
    assert compared > 0
    print(f"random system {seed} ({and_op} AND): {compared} points, max |exact - skfuzzy| = {worst:.2e}")


def test_skfuzzy_converges_to_the_exact_value_like_dx_squared():
    s = paper_fuzzy_pi()
    points = [(0.3, -0.2), (-0.7, 0.45), (0.05, 0.9)]
    # n - 1 not divisible by 3: the set peaks at ±1/3 are never grid points.
    ns = [101, 201, 401, 801, 1601]
    errs = []
    for n in ns:
        cs = to_skfuzzy(s, n, out_breakpoints=False)
        errs.append(max(abs(s(*x) - skf_compute(cs, s, x)) for x in points))
    dx = 2.0 / (np.array(ns) - 1)
    slope = np.polyfit(np.log(dx), np.log(errs), 1)[0]
    print("skfuzzy error vs dx:", dict(zip(ns, [f"{e:.2e}" for e in errs])), f"slope {slope:.2f}")
    assert all(b < a for a, b in itertools.pairwise(errs))
    assert 1.6 <= slope <= 2.4
    assert errs[-1] < 1e-5
