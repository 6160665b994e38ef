"""Benchmark: batch throughput (runs/s) against N, on local worker processes.

Run by hand:  python benchmarks/bench_batch.py [--workers 2] [--sizes 1 100 1000 10000] [--workload montecarlo]

Workloads (both on the paper-disturbance scenario, 2.5 s, h = 1e-4 s):

- ``montecarlo``: the default Monte Carlo study (a1, a2, a3, b of eq. 5 within ±50 %);
  a stiffer drawn plant gets a smaller step (auto step), so runs cost more on average
  than the nominal one;
- ``nominal``: the nominal plant with the switching gain K varied in 2500-4500 m/s³
  (every run at h = 1e-4 s: the kernel-bound throughput).

Each N starts a fresh pool (start-up included), runs the batch without writing chunks,
and reports wall time and runs/s; a least-squares fit wall = a + b·N shows the cost is
linear in N (a = fixed start-up, b = cost per run / workers).
"""

from __future__ import annotations

import argparse
import itertools
import os
import resource
import time

import numpy as np

from ehservo.scenario import load_scenario
from ehservo.study.execution import warm_up
from ehservo.study.montecarlo import MonteCarloConfig, run_montecarlo
from ehservo.study.runner import run_batch

SCENARIO = "paper-disturbance"
TARGET_N = 10_000
TARGET_S = 60.0
K_RANGE = (2500.0, 4500.0)  # m/s^3: the nominal workload's spread of the switching gain
SEED = 12345
FIT_MIN_N = 100  # below this the pool start-up dominates; the linear fit uses larger batches


def run_once(workload: str, n: int, workers: int) -> tuple[float, float, dict[str, int]]:
    """(wall [s], CPU seconds of this process and its finished children, status counts) of one batch."""
    cpu0 = _cpu()
    t0 = time.perf_counter()
    if workload == "montecarlo":
        table = run_montecarlo(MonteCarloConfig(SCENARIO, n=n, seed=SEED), workers=workers)
    else:
        base = load_scenario(SCENARIO)
        ks = np.linspace(*K_RANGE, n)
        table = run_batch(base, [{"controller.smc.K": float(k)} for k in ks], workers=workers)
    wall = time.perf_counter() - t0
    status = table["status"]
    return wall, _cpu() - cpu0, {s: int(np.sum(status == s)) for s in sorted(set(status.tolist()))}


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)  # pool workers, once they have exited
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 100, 1000, TARGET_N])
    parser.add_argument("--workload", choices=("montecarlo", "nominal"), nargs="+", default=["montecarlo", "nominal"])
    args = parser.parse_args()

    warm_up(load_scenario(SCENARIO))
    print(f"{os.cpu_count()} cores; W = {args.workers}. The load average is printed per batch: other processes "
          "on the machine slow the wall time; CPU time per run is the cost on an idle machine.")
    for workload in args.workload:
        print(f"workload {workload} ({SCENARIO}):")
        sizes, walls = [], []
        for n in args.sizes:
            load0 = os.getloadavg()[0]
            wall, cpu, counts = run_once(workload, n, args.workers)
            sizes.append(n)
            walls.append(wall)
            target = ""
            if n == TARGET_N:
                idle = cpu / args.workers
                target = (f"  [{'within' if wall <= TARGET_S else 'OVER'} the {TARGET_S:.0f} s target; "
                          f"CPU/W = {idle:.1f} s]")
            print(f"  N = {n:6d}: {wall:8.2f} s  {n / wall:8.1f} runs/s  CPU {1e3 * cpu / n:6.2f} ms per run  "
                  f"load {load0:.2f}->{os.getloadavg()[0]:.2f}  {counts}{target}")
        big = [i for i, n in enumerate(sizes) if n >= FIT_MIN_N]
        if len(big) >= 2:
            x = np.array([sizes[i] for i in big], float)
            y = np.array([walls[i] for i in big])
            A = np.column_stack([np.ones(x.size), x])
            (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
            resid = np.max(np.abs(A @ [a, b] - y) / y)
            print(f"  fit wall = a + b*N over N >= {FIT_MIN_N}: a = {a:.2f} s, b = {1e3 * b:.3f} ms per run "
                  f"({1 / b:.1f} runs/s); max relative residual {100 * resid:.1f} %")
            for i, j in itertools.pairwise(big):
                print(f"  wall(N={sizes[j]}) / wall(N={sizes[i]}) = {walls[j] / walls[i]:.2f} "
                      f"(linear cost: {sizes[j] / sizes[i]:.0f})")


if __name__ == "__main__":
    main()
