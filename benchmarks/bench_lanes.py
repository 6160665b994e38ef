"""Benchmark: Monte Carlo throughput on the lanes kernel against sequential single runs, in one invocation.

Run by hand:  python benchmarks/bench_lanes.py [--n 2000] [--seq 200] [--workers 2]

The workload of issue 18: ``paper-disturbance`` (2.5 s at h = 1e-4 s, ±50 % on a1, a2, a3
and b of eq. (5)), every row judged (metrics, diagnostics, claim flags), through
:func:`ehservo.study.montecarlo.run_montecarlo` on ``--workers`` processes; once with the
paper's SMC + fuzzy PI and once with SMC alone (``controller.type=smc``). For each it also
times ``--seq`` sequential :meth:`Scenario.run` calls on the same draws in one process (the
issue's baseline: a single run, not judged) and ``Scenario.run`` + the row's judging, and
prints the ratios. Each configuration runs in a fresh interpreter after a warm-up batch
(kernels compiled or loaded from the cache, pool started). Wall time depends on the
machine's load: the load average is printed before and after each measurement, and so is the
CPU time per run (of every process of the study), which other processes change far less.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

SCENARIO = "paper-disturbance"
SEED = 2024
WARM_N = 40
GOALS = {"smc+fuzzy": (1500.0, 6.0), "smc": (3000.0, 0.0)}

# CPU seconds of this process and its finished children (the pool's workers, joined at the end
# of each study): unlike wall time, hardly changed by other processes on the machine
_CPU = r"""
import resource
def cpu():
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime
"""

_MC = _CPU + r"""
import json, sys, time
from ehservo.study.montecarlo import MonteCarloConfig, run_montecarlo
n, workers, warm, seed = (int(a) for a in sys.argv[1:5])
scenario, law = sys.argv[5], sys.argv[6]
sets = ("controller.type=" + law,)
run_montecarlo(MonteCarloConfig(scenario, n=warm, seed=seed + 1, sets=sets), workers=workers)
t0, c0 = time.perf_counter(), cpu()
table = run_montecarlo(MonteCarloConfig(scenario, n=n, seed=seed, sets=sets), workers=workers)
wall, cpu_s = time.perf_counter() - t0, cpu() - c0
print(json.dumps({"wall": wall, "cpu": cpu_s / n,
                  "completed": float(sum(1 for s in table["status"] if s == "completed")) / n}))
"""

_SEQ = _CPU + r"""
import json, sys, time
from ehservo.scenario import load_scenario
from ehservo.study.montecarlo import MonteCarloConfig
from ehservo.study.variants import metric_row
n, seed = int(sys.argv[1]), int(sys.argv[2])
scenario, law = sys.argv[3], sys.argv[4]
sets = ("controller.type=" + law,)
base = load_scenario(scenario, list(sets))
cfg = MonteCarloConfig(scenario, n=n, seed=seed, sets=sets)
scs = [base.with_overrides(cfg.draw(i, base)[1]) for i in range(n)]
scs[0].run()  # compile or load the kernel
t0, c0 = time.perf_counter(), cpu()
results = [sc.run() for sc in scs]
run_s, run_cpu = (time.perf_counter() - t0) / n, (cpu() - c0) / n
t0 = time.perf_counter()
for sc in scs:
    metric_row(sc.run())
judged_s = (time.perf_counter() - t0) / n
print(json.dumps({"run": run_s, "judged": judged_s, "run_cpu": run_cpu}))
"""


def _child(code: str, *args: object) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                         check=False, env={**os.environ})
    if out.returncode != 0:
        raise SystemExit(f"benchmark child failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="Monte Carlo runs per configuration")
    parser.add_argument("--seq", type=int, default=200, help="sequential Scenario.run() calls per configuration")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--law", action="append", choices=tuple(GOALS), help="controller(s) (default: both)")
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores, W = {args.workers}, N = {args.n}, sequential {args.seq}, {SCENARIO}")
    for law in args.law or list(GOALS):
        load0 = os.getloadavg()[0]
        seq = _child(_SEQ, args.seq, SEED, SCENARIO, law)
        mc = _child(_MC, args.n, args.workers, WARM_N, SEED, SCENARIO, law)
        rate = args.n / mc["wall"]
        ratio = rate * seq["run"]
        goal_rate, goal_ratio = GOALS[law]
        print(f"{law}: load {load0:.2f} -> {os.getloadavg()[0]:.2f}")
        print(f"  sequential Scenario.run()       {1e3 * seq['run']:7.2f} ms/run  {1 / seq['run']:7.1f} runs/s")
        print(f"  sequential run + judged row     {1e3 * seq['judged']:7.2f} ms/run  {1 / seq['judged']:7.1f} runs/s")
        print(f"  Monte Carlo, {args.workers} workers, judged  {1e3 / rate:7.2f} ms/run  {rate:7.1f} runs/s "
              f"({100 * mc['completed']:.1f} % completed)")
        print(f"  ratio to sequential Scenario.run(): x{ratio:.2f}; to sequential judged runs: "
              f"x{rate * seq['judged']:.2f}")
        print(f"  CPU per run: sequential Scenario.run() {1e3 * seq['run_cpu']:.2f} ms, Monte Carlo "
              f"{1e3 * mc['cpu']:.2f} ms (all processes): x{seq['run_cpu'] / mc['cpu']:.2f} per CPU second; "
              f"{args.workers} idle cores would give ~{args.workers / mc['cpu']:.0f} runs/s")
        verdict = "met" if rate >= goal_rate and ratio >= goal_ratio else "NOT met"
        print(f"  goal >= {goal_rate:.0f} runs/s" + (f" and >= {goal_ratio:.0f}x" if goal_ratio else "")
              + f": {verdict}")


if __name__ == "__main__":
    main()
