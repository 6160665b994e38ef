"""Benchmark: Monte Carlo throughput (runs/s, metrics included) and its ratio to a baseline, in one run.

Run by hand:  python benchmarks/bench_montecarlo.py [--n 2000] [--workers 2] [--baseline-ref REF]

The workload is the issue's: ``ehservo montecarlo paper-disturbance`` (2.5 s at h = 1e-4 s,
±50 % on a1, a2, a3 and b of eq. (5), every run judged: metrics, diagnostics, claim flags),
through :func:`ehservo.study.montecarlo.run_montecarlo` as a user calls it. It prints

- the current code (variants that differ only in plant values run as lanes of one compiled
  call, :func:`ehservo.sim.engine.run_lanes`);
- the same code with one prepared run per variant (``EHSERVO_NO_LANES=1``: the per-variant
  path), to separate the lanes' gain from the rest;
- with ``--baseline-ref``: the package at that git revision (a temporary worktree, run in a
  subprocess on the same machine in the same invocation), e.g. the last release before the
  lanes: this is "today's path" of the issue;

and the ratios. Every configuration first runs a small warm-up batch so kernels are compiled
(the on-disk cache) and pool start-up is paid once; then it is timed on ``--n`` draws. Wall
time depends on other load on the machine (the load average is printed); CPU time per run
(this process and its finished workers) is the cost on an idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

SCENARIO = "paper-disturbance"
SEED = 2024
WARM_N = 40
TARGET_RUNS_PER_S = 1000.0

_CHILD = r"""
import json, os, resource, sys, time
from ehservo.study.montecarlo import MonteCarloConfig, run_montecarlo
n, workers, warm, seed = (int(a) for a in sys.argv[1:5])
SCENARIO = sys.argv[5]
def cpu():
    own = resource.getrusage(resource.RUSAGE_SELF); kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
run_montecarlo(MonteCarloConfig(SCENARIO, n=warm, seed=seed + 1), workers=workers)
c0, t0 = cpu(), time.perf_counter()
table = run_montecarlo(MonteCarloConfig(SCENARIO, n=n, seed=seed), workers=workers)
wall, used = time.perf_counter() - t0, cpu() - c0
passed = float(sum(1 for x in table["pass"] if x == 1.0)) / n
print(json.dumps({"wall": wall, "cpu": used, "pass_rate": passed}))
"""


def measure(n: int, workers: int, env: dict[str, str], pythonpath: str | None = None) -> dict[str, float]:
    """Run the workload in a fresh interpreter (so every configuration starts alike)."""
    env = {**os.environ, **env}
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    out = subprocess.run([sys.executable, "-c", _CHILD, str(n), str(workers), str(WARM_N), str(SEED), SCENARIO],
                         env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"benchmark child failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def _line(name: str, n: int, r: dict[str, float]) -> str:
    return (f"  {name:34s} {r['wall']:7.2f} s  {n / r['wall']:7.1f} runs/s  CPU {1e3 * r['cpu'] / n:6.2f} ms/run  "
            f"pass rate {100 * r['pass_rate']:.1f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--baseline-ref", default=None, help="git revision to compare with (e.g. 0c8a349)")
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores, W = {args.workers}, N = {args.n}, {SCENARIO}; load {os.getloadavg()[0]:.2f}")
    results: dict[str, dict[str, float]] = {}
    results["lanes (current)"] = measure(args.n, args.workers, {})
    print(_line("lanes (current)", args.n, results["lanes (current)"]), flush=True)
    results["per-variant (EHSERVO_NO_LANES=1)"] = measure(args.n, args.workers, {"EHSERVO_NO_LANES": "1"})
    print(_line("per-variant (EHSERVO_NO_LANES=1)", args.n, results["per-variant (EHSERVO_NO_LANES=1)"]), flush=True)
    if args.baseline_ref:
        repo = Path(__file__).resolve().parents[1]
        with tempfile.TemporaryDirectory() as tmp:
            tree = Path(tmp) / "baseline"
            subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", str(tree), args.baseline_ref],
                           check=True, capture_output=True)
            try:
                name = f"baseline {args.baseline_ref}"
                results[name] = measure(args.n, args.workers, {}, pythonpath=str(tree / "src"))
                print(_line(name, args.n, results[name]), flush=True)
            finally:
                subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)], check=False)
    cur = results["lanes (current)"]
    for name, r in results.items():
        if r is not cur:
            print(f"  speed-up of lanes over {name}: wall x{r['wall'] / cur['wall']:.2f}, "
                  f"CPU x{r['cpu'] / cur['cpu']:.2f}")
    rate = args.n / cur["wall"]
    print(f"  target {TARGET_RUNS_PER_S:.0f} runs/s: {'met' if rate >= TARGET_RUNS_PER_S else 'NOT met'} "
          f"({rate:.0f} runs/s; on an idle machine at most {args.workers * args.n / cur['cpu']:.0f} runs/s)")
    print(f"  load at the end {os.getloadavg()[0]:.2f}; peak RSS of this process "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
