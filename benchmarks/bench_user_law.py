"""Benchmark: compile time of a user's own control law, in a first and a second process.

Run by hand:  python benchmarks/bench_user_law.py

The law is the super-twisting law of ``tests/integration/test_user_law.py`` (defined outside
the package, named by import path). Each measurement is a fresh Python process running
paper-nominal with that law for 0.01 s: the first process with an empty kernel cache
compiles the generated kernel (and the law); the second loads both from numba's disk
cache. The built-in SMC+FB is measured the same way for comparison.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = """
import time
t0 = time.perf_counter()
from ehservo.scenario import load_scenario
sc = load_scenario("paper-nominal", {sets!r})
t1 = time.perf_counter()
sc.run()
t2 = time.perf_counter()
sc.run()
t3 = time.perf_counter()
print(f"{{t1 - t0:.3f}} {{t2 - t1:.3f}} {{t3 - t2:.4f}}")
"""


def measure(sets: list[str], env: dict[str, str]) -> tuple[float, float, float, float]:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", RUN.format(sets=sets)], env=env, capture_output=True, text=True,
                         check=True)
    wall = time.perf_counter() - t0
    imp, first, again = (float(x) for x in out.stdout.split())
    return wall, imp, first, again


def main() -> None:
    user = ['controller.laws=["test_user_law:SuperTwisting"]', "sim.t_end=0.01"]
    builtin = ["sim.t_end=0.01"]
    # each sequence shares one kernel cache: a user law on an empty cache, and (issue 18's goal,
    # <= 5 s) a user law after the package's own run, as after a user's first `ehservo paper`
    sequences = {
        "user law (test_user_law:SuperTwisting), empty cache": [("first process", user), ("second process", user)],
        "built-in SMC+FB, empty cache": [("first process", builtin), ("second process", builtin)],
        "a new user law after a built-in run (the plant's step cached)": [
            ("built-in SMC+FB first", builtin), ("user law first process", user), ("user law second", user)],
    }
    for label, steps in sequences.items():
        with tempfile.TemporaryDirectory() as cache:
            path = os.pathsep.join(p for p in (str(ROOT / "tests" / "integration"), os.environ.get("PYTHONPATH")) if p)
            env = {**os.environ, "EHSERVO_CACHE_DIR": cache, "PYTHONPATH": path}
            print(label)
            for which, sets in steps:
                wall, imp, first, again = measure(sets, env)
                print(f"  {which:36s} process {wall:6.2f} s; import+load {imp:5.2f} s; first run {first:6.2f} s; "
                      f"next run {1e3 * again:6.2f} ms")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
