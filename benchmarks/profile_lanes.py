"""Profile: where one Monte Carlo row's time goes (cProfile, one process, warm kernel cache).

Run by hand:  python benchmarks/profile_lanes.py [--n 320] [--law smc+fuzzy] [--top 40]

The workload of :mod:`bench_lanes` (``paper-disturbance``, ±50 % on eq. (5)'s coefficients,
every row judged) on ``workers=1``, so the profile sees every Python call of a row: the
compiled lanes kernel is one entry (``run_lanes`` of the generated module), the rest is the
per-row Python (variant building, step checks, judging). A warm-up batch compiles or loads
the kernels first. The load average is printed: other processes change wall time.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time

SCENARIO = "paper-disturbance"
SEED = 2024
WARM_N = 40


def main() -> None:
    from ehservo.study.montecarlo import MonteCarloConfig, run_montecarlo

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=320, help="Monte Carlo rows profiled")
    parser.add_argument("--law", default="smc+fuzzy", help="controller.type")
    parser.add_argument("--top", type=int, default=40, help="entries printed per ordering")
    args = parser.parse_args()
    sets = ("controller.type=" + args.law,)
    run_montecarlo(MonteCarloConfig(SCENARIO, n=WARM_N, seed=SEED + 1, sets=sets), workers=1)
    profiler = cProfile.Profile()
    t0 = time.perf_counter()
    profiler.enable()
    run_montecarlo(MonteCarloConfig(SCENARIO, n=args.n, seed=SEED, sets=sets), workers=1)
    profiler.disable()
    wall = time.perf_counter() - t0
    print(f"load {os.getloadavg()[0]:.2f}: {args.n} rows in {wall:.2f} s, {args.n / wall:.1f} runs/s, "
          f"{1e3 * wall / args.n:.2f} ms/row (profiled)")
    stats = pstats.Stats(profiler)
    stats.sort_stats("cumulative").print_stats(args.top)
    stats.sort_stats("tottime").print_stats(args.top // 2)


if __name__ == "__main__":
    main()
