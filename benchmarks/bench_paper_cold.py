"""Benchmark: `ehservo paper` cold (numba compilation included) and warm.

Run by hand:  python benchmarks/bench_paper_cold.py

"Cold" points numba at an empty cache directory (NUMBA_CACHE_DIR) and the generated
kernels at an empty one (EHSERVO_CACHE_DIR), so every compiled function is compiled again,
as on a fresh install; "warm" reuses both. Target (issue 18): cold <= 10 s on the 2-core machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

TARGET_S = 10.0  # issue 18: a cold `ehservo paper` in <= 10 s


def run(out_dir: str, cache_dir: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, EHSERVO_CACHE_DIR=cache_dir + "-kernels", MPLBACKEND="Agg")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ehservo", "paper", "--out", out_dir], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "numba-cache")
        cold = run(os.path.join(tmp, "cold"), cache)
        warm = run(os.path.join(tmp, "warm"), cache)
    load = os.getloadavg()[0]
    print(f"ehservo paper: cold {cold:.1f} s (target <= {TARGET_S:.0f} s: {'met' if cold <= TARGET_S else 'MISSED'}), "
          f"warm {warm:.1f} s; compilation ~ {cold - warm:.1f} s; load average {load:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
