"""Benchmark: one inference of the paper's fuzzy PI system, ehservo vs scikit-fuzzy.

Run by hand::

    python benchmarks/bench_fuzzy.py [--calls 2000000] [--skf-calls 300] [--skf-n 2001]

ehservo is timed the way the engine uses it: ``infer2`` called from a compiled loop,
with fresh inputs at every call (the loop reads them from an array, so the cost of
producing them is excluded). scikit-fuzzy is timed the way a user would call it:
``ControlSystemSimulation(ctrl, cache=False)`` and ``compute()`` with fresh inputs each
call, on a universe of ``--skf-n`` samples. Both results are compared on the same inputs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ehservo._jit import jit
from ehservo.fuzzy import infer2, paper_fuzzy_pi

#: Seed of the input stream (reproducible timings and differences).
SEED = 20020917
#: Inputs are drawn a little beyond [-1, 1] so clipping is exercised too.
INPUT_SPAN = 1.1
#: Repetitions of the compiled timing; the best is reported (least disturbed).
REPEATS = 5


@jit
def _loop(c, e, ce, out):  # type: ignore[no-untyped-def]
    """``out[i] = Δu(e[i], ce[i])``, as the controller's compiled loop calls it."""
    for i in range(e.shape[0]):
        out[i] = infer2(c, e[i], ce[i])


def _skfuzzy_system(n: int):  # type: ignore[no-untyped-def]
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    u = np.linspace(-1.0, 1.0, n)
    e = ctrl.Antecedent(u, "E")
    ce = ctrl.Antecedent(u, "CE")
    du = ctrl.Consequent(u, "du", defuzzify_method="centroid")
    for v in (e, ce):
        v["N"] = fuzz.trimf(u, [-1.0, -1.0, 1.0])
        v["P"] = fuzz.trimf(u, [-1.0, 1.0, 1.0])
    hw = 2.0 / 3.0
    for name, c in zip(("NB", "N", "P", "PB"), (-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0)):
        du[name] = fuzz.trimf(u, [c - hw, c, c + hw])
    rules = [
        ctrl.Rule(e["N"] & ce["N"], du["PB"]),
        ctrl.Rule(e["N"] & ce["P"], du["P"]),
        ctrl.Rule(e["P"] & ce["N"], du["N"]),
        ctrl.Rule(e["P"] & ce["P"], du["NB"]),
    ]
    return ctrl, ctrl.ControlSystem(rules)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--calls", type=int, default=2_000_000, help="compiled calls")
    parser.add_argument("--skf-calls", type=int, default=300, help="scikit-fuzzy calls")
    parser.add_argument("--skf-n", type=int, default=2001, help="scikit-fuzzy universe samples")
    args = parser.parse_args()

    rng = np.random.default_rng(SEED)
    e = rng.uniform(-INPUT_SPAN, INPUT_SPAN, args.calls)
    ce = rng.uniform(-INPUT_SPAN, INPUT_SPAN, args.calls)
    out = np.empty(args.calls)
    system = paper_fuzzy_pi()
    c = system.compile()
    _loop(c, e[:10], ce[:10], out[:10])  # compile / load from cache outside the timing
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        _loop(c, e, ce, out)
        best = min(best, time.perf_counter() - t0)
    ns_ours = best / args.calls * 1e9

    ctrl, cs = _skfuzzy_system(args.skf_n)
    m = args.skf_calls
    ref = np.empty(m)
    t0 = time.perf_counter()
    for i in range(m):
        sim = ctrl.ControlSystemSimulation(cs, cache=False)
        sim.input["E"] = e[i]
        sim.input["CE"] = ce[i]
        sim.compute()
        ref[i] = sim.output["du"]
    ns_skf = (time.perf_counter() - t0) / m * 1e9

    diff = float(np.max(np.abs(out[:m] - ref)))
    print(f"paper fuzzy PI, fresh inputs in [-{INPUT_SPAN}, {INPUT_SPAN}]², seed {SEED}")
    print(f"  ehservo infer2 in a compiled loop : {ns_ours:10.1f} ns/call  (best of {REPEATS} x "
          f"{args.calls} calls, exact centroid)")
    print(f"  scikit-fuzzy compute()            : {ns_skf:10.1f} ns/call  ({m} calls, "
          f"universe {args.skf_n} points, cache=False)")
    print(f"  speed ratio                       : {ns_skf / ns_ours:10.0f} x")
    print(f"  max |ehservo - skfuzzy|           : {diff:10.2e}  (skfuzzy's sampling error, dx = "
          f"{2.0 / (args.skf_n - 1):.0e})")


if __name__ == "__main__":
    main()
