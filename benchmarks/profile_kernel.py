"""Profile: where the lanes kernel's time goes, the plant's step against the sampled controller.

Run by hand:  python benchmarks/profile_kernel.py [--lanes 64] [--laws smc,smc+fuzzy] [--asm]

The workload of :mod:`bench_lanes` (``paper-disturbance``: 2.5 s at h = 1e-4 s, so 25,000
plant steps per run) on one prepared run, ``--lanes`` copies of its nominal plant, through
``ehservo.sim.engine.run_lanes`` with the full log (no judging, no Python per row). The kernel
time per lane is measured at three controller sample times Ts with the same h: the plant's
work is the same at each, the controller's (measurement chain, estimator, laws, actuation,
one logged row) scales with the number of samples, so a least-squares line through the
three points splits a run into

- the plant's RK steps over the lanes (``rk_lanes``): the intercept of SMC's line (its
  per-sample work does not change with Ts; the fuzzy PI's does, a little), printed per lane
  and step in ns and in CPU cycles, the same for every law on this plant, and
- the controller per lane and sample: the rest, divided by the number of samples.

From these it prints the floor that the plant's step alone puts on a Monte Carlo of the
paper-disturbance workload on this machine (runs/s with every core busy, nothing else done
per run) next to issue 18's goals. ``--asm`` compiles ``rk_lanes`` once more in a scratch
cache and prints its instruction mix (vector width, divisions, square roots, stack
spills), which says whether the step is vectorised and what bounds it.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

SCENARIO = "paper-disturbance"
#: controller sample times [s] measured (the paper's Ts = 1 ms is the middle one)
TS_VALUES = (2.5e-3, 1e-3, 5e-4)
#: issue 18's Monte Carlo goals [runs/s] on the 2-core machine
GOALS = {"smc+fuzzy": 1500.0, "smc": 3000.0}
REPEATS = 3


def _cpu_hz() -> float | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            m = re.search(r"cpu MHz\s*:\s*([\d.]+)", fh.read())
    except OSError:
        return None
    return float(m.group(1)) * 1e6 if m else None


def _time_lanes(law: str, ts: float, n_lanes: int) -> tuple[float, int, int]:
    """(best kernel seconds per lane, samples, plant steps) of ``n_lanes`` nominal lanes."""
    from ehservo.scenario import load_scenario
    from ehservo.sim.engine import lane_of, prepare, run_lanes

    sc = load_scenario(SCENARIO, [f"controller.type={law}", f"controller.Ts={ts}"])
    run = prepare(sc)
    lanes = [lane_of(run, sc)] * n_lanes
    run_lanes(run, lanes)  # compiles or loads the kernel
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        run_lanes(run, lanes)
        best = min(best, time.perf_counter() - t0)
    return best / n_lanes, run.n_samples, run.n_samples * run.n_sub


def _instruction_mix() -> None:
    """Count what ``rk_lanes`` runs (called in a fresh interpreter whose kernel cache is empty:
    a kernel loaded from a cache has no assembly to inspect)."""
    from ehservo.scenario import load_scenario
    from ehservo.sim.engine import lane_of, prepare, run_lanes

    sc = load_scenario(SCENARIO, ["controller.type=smc"])
    run = prepare(sc)
    run_lanes(run, [lane_of(run, sc)] * 8)
    asm = next(iter(run.module.rk_lanes.inspect_asm().values()), "")
    body = asm.split("PyNumber_Float")[0]  # the loop; the Python wrapper follows it
    ops: collections.Counter[str] = collections.Counter()
    for line in body.splitlines():
        m = re.match(r"\s+([a-z]\w*)\s+(.*)", line)
        if not m:
            continue
        width = "zmm" if "zmm" in m.group(2) else "ymm" if "ymm" in m.group(2) else "xmm" if "xmm" in m.group(2) else ""
        ops[f"{m.group(1)} {width}".strip()] += 1
    total = sum(ops.values())
    spills = sum(1 for line in body.splitlines() if "(%rsp)" in line)
    print(f"rk_lanes, one step of an 8-lane block: {total} instructions, {spills} touching the stack (spills), "
          f"{sum(v for k, v in ops.items() if k.endswith('zmm'))} on zmm (AVX-512, 8 doubles)")
    for key in ("vdivpd zmm", "vsqrtpd zmm", "vmulpd zmm", "vaddpd zmm", "vsubpd zmm"):
        print(f"  {key:12s} {ops.get(key, 0)}")
    scalar = {k: v for k, v in ops.items() if k.startswith(("vdivsd", "vsqrtsd", "vmulsd", "vaddsd", "call"))}
    print(f"  scalar arithmetic or calls in the function (its prologue included): {scalar or 'none'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, default=64, help="lanes per kernel call")
    parser.add_argument("--laws", default="smc,smc+fuzzy", help="controller.type values, comma separated")
    parser.add_argument("--asm", action="store_true", help="print rk_lanes' instruction mix (compiles it once more)")
    parser.add_argument("--asm-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.asm_only:
        _instruction_mix()
        return
    hz = _cpu_hz()
    cores = os.cpu_count() or 1
    print(f"load {os.getloadavg()[0]:.2f}, {cores} cores, {hz / 1e9:.2f} GHz" if hz else f"{cores} cores")
    laws = args.laws.split(",")
    plant = None
    for law in ["smc", *(x for x in laws if x != "smc")]:
        rows = [_time_lanes(law, ts, args.lanes) for ts in TS_VALUES]
        t = np.array([r[0] for r in rows])
        samples = np.array([r[1] for r in rows], dtype=float)
        steps = rows[0][2]
        if plant is None:
            _slope, plant = np.polyfit(samples, t, 1)
            ns_step = 1e9 * plant / steps
            cyc = f" = {ns_step * hz / 1e9:.0f} cycles" if hz else ""
            print(f"plant (rk_lanes, {args.lanes} lanes): {1e3 * plant:.3f} ms per run of {steps} steps, "
                  f"{ns_step:.1f} ns per lane-step{cyc}; alone it caps a {cores}-core Monte Carlo at "
                  f"{cores / plant:.0f} runs/s")
        if law not in laws:
            continue
        for ts, (sec, n_s, _) in zip(TS_VALUES, rows):
            print(f"{law:10s} Ts = {ts * 1e3:4.1f} ms: {n_s:5d} samples, {1e3 * sec:.3f} ms per lane, of which "
                  f"the controller + log {1e3 * (sec - plant):.3f} ms ({1e6 * (sec - plant) / n_s:.3f} us per "
                  f"lane-sample)")
        goal = GOALS.get(law)
        vs = f"; issue 18's goal: {goal:.0f} runs/s" if goal else ""
        print(f"{law:10s} kernel only, nothing judged, Ts = 1 ms: at most {cores / t[1]:.0f} runs/s on {cores} "
              f"cores{vs}")
    if args.asm:
        sys.stdout.flush()
        env = {**os.environ, "EHSERVO_CACHE_DIR": tempfile.mkdtemp(prefix="ehservo-asm-")}
        subprocess.run([sys.executable, __file__, "--asm-only"], env=env, check=True)


if __name__ == "__main__":
    main()
