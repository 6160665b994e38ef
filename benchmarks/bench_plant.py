"""Benchmark: the 2.5 s open-loop chirp, compiled fixed-step RK4 vs scipy LSODA on the same equations.

Run by hand:  python benchmarks/bench_plant.py

Both paths call the same compiled right-hand side (the generated kernel's ``rhs``, which
calls ``ehservo.plant.symmetric.derivatives``); the
scipy path is what a Python user would write without ehservo: ``solve_ivp(LSODA,
rtol=1e-8)`` restarted at every 1 ms sample, since the valve voltage is held (ZOH) and
jumps there. Prints wall times, the speed ratio and the accuracy of each against a tight
Radau solution.
"""

from __future__ import annotations

import time

import numpy as np

from ehservo.scenario import load_scenario
from ehservo.sim.engine import simulate, simulate_reference


def best_of(fn, n: int) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    best, out = float("inf"), None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    sc = load_scenario("chirp-open-loop")  # 2.5 s, h = 1e-5 s, Ts = 1 ms
    t0 = time.perf_counter()
    simulate(sc)
    cold = time.perf_counter() - t0
    t_fast, fast = best_of(lambda: simulate(sc), 5)
    t_lsoda, lsoda = best_of(lambda: simulate_reference(sc, solver="LSODA", rtol=1e-8, atol_scale=1e-8), 1)
    print("2.5 s open-loop chirp (0.1 V + 0.6 V, 0.5 -> 40 Hz over 1 s), ZOH at 1 ms")
    print(f"  ehservo RK4 h=1e-5 s (compiled): {t_fast * 1e3:9.1f} ms  (first call incl. cache load {cold:.2f} s)")
    print(f"  scipy LSODA rtol=1e-8 per sample: {t_lsoda * 1e3:9.1f} ms")
    print(f"  speed ratio LSODA / ehservo:     {t_lsoda / t_fast:9.1f} x")
    ref = simulate_reference(sc, solver="Radau", rtol=1e-10, atol_scale=1e-10)
    for name, r in (("RK4", fast), ("LSODA", lsoda)):
        print(f"  max |x - x_Radau(rtol 1e-10)| {name:5s}: {np.max(np.abs(r['x'] - ref['x'])):.2e} m")  # type: ignore[index]


if __name__ == "__main__":
    main()
