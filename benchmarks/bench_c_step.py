"""Benchmark: one controller step of each exported law in C (median and worst of 10^6 calls, µs).

Run by hand::

    python benchmarks/bench_c_step.py [--calls 1000000] [--scenario paper-disturbance] [--profile rig]
                                      [--precision double|single|both] [--laws smc arc ...]

For each law (with the estimator it runs with under the profile: tests/integration/
test_export_c_units.py's choice; plus the paper's SMC + fuzzy PI composite) the scenario's
controller is exported (``ehservo export c``), compiled with ``cc -std=c99 -O2`` into a small
host program that calls ``<prefix>_step`` ``--calls`` times on a stream of inputs and times every
call with ``clock_gettime(CLOCK_MONOTONIC)``. The stream: the scenario's reference on the sample
grid with a measured position off it by a 50 µm sine and a load pressure of ±2 MPa (the step's
cost does not depend on the plant; no simulation is run), cycled. Reported: the median, the
99.9th and 99.999th percentiles and the worst call [µs], how many calls took over 10 µs, and the
cost of an empty timing pair (subtracted from nothing: the figures are what a task would see,
timer included). On a general-purpose OS the worst call is the process being descheduled
(milliseconds on a loaded machine), not the controller: pin and isolate a core (``taskset``,
``chrt -f``) for a real-time figure.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ehservo.export import c as cexport
from ehservo.scenario import Scenario, load_scenario

#: the estimator each law runs with under the rig profile (x and p_L measured)
RIG_ESTIMATOR = {
    "smc": "levant", "fuzzy-pi": "differentiator", "pid": "direct", "open-loop": "direct", "stsmc": "eso",
    "smc-variable-layer": "kalman", "smc-integral": "eso", "smc-fuzzy-pd": "levant", "smc-fuzzy-tuning": "kalman",
    "arc": "kalman", "adrc": "eso",
}
#: the composites timed besides each law alone: the paper's SMC+FB on the Kalman filter and on the ESO
COMPOSITES = {"smc+fuzzy-pi/kalman": ('["smc", "fuzzy-pi"]', "kalman"),
              "smc+fuzzy-pi/eso": ('["smc", "fuzzy-pi"]', "eso")}

MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "@P@.h"

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static int cmp(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    long n_calls = atol(argv[1]);
    FILE *f = fopen(argv[2], "rb");
    long n_rows;
    double *rows;
    double *dt = malloc((size_t)n_calls * sizeof *dt);
    double *empty = malloc((size_t)n_calls * sizeof *empty);
    @P@_state s;
    @P@_outputs out;
    const @P@_params *p = @P@_params_default();
    double sink = 0.0;
    (void)argc;
    fseek(f, 0, SEEK_END);
    n_rows = ftell(f) / (long)(8 * sizeof(double));
    fseek(f, 0, SEEK_SET);
    rows = malloc((size_t)n_rows * 8 * sizeof *rows);
    if (fread(rows, sizeof(double), (size_t)n_rows * 8, f) != (size_t)n_rows * 8) return 2;
    fclose(f);
    if (@P@_init(&s, p) != 0) return 3;
    for (long i = 0; i < n_calls; ++i) {
        const double *r = rows + 8 * (i % n_rows);
        @P@_inputs in;
        double t0, t1;
        in.x = r[0]; in.v = r[1]; in.a = r[2]; in.p_L = r[3];
        in.x_d = r[4]; in.v_d = r[5]; in.a_d = r[6]; in.j_d = r[7];
        if (i % n_rows == 0) @P@_init(&s, p); /* the stream restarts: so does the controller */
        t0 = now_us();
        @P@_step(&s, p, &in, &out);
        t1 = now_us();
        dt[i] = t1 - t0;
        sink += (double)out.u;
        t0 = now_us();
        t1 = now_us();
        empty[i] = t1 - t0;
    }
    long over = 0;
    for (long i = 0; i < n_calls; ++i) {
        over += dt[i] > 10.0;
    }
    qsort(dt, (size_t)n_calls, sizeof *dt, cmp);
    qsort(empty, (size_t)n_calls, sizeof *empty, cmp);
    printf("%.4f %.4f %.4f %.4f %.4f %ld %g\n", dt[n_calls / 2], dt[(long)(0.999 * (double)n_calls)],
           dt[(long)(0.99999 * (double)n_calls)], dt[n_calls - 1], empty[n_calls / 2], over, sink);
    return 0;
}
"""


def input_stream(sc: Scenario) -> np.ndarray:
    """(n, 8): measured x, v, a, p_L and x_d, v_d, a_d, j_d on the sample grid (module docstring)."""
    Ts = sc.controller.Ts
    n = round(sc.sim.t_end / Ts) + 1
    t = np.arange(n) * Ts
    ref = np.asarray(sc.reference.evaluate(t), dtype=np.float64)
    w = 2.0 * np.pi * 3.0
    x = ref[0] + 50e-6 * np.sin(w * t)
    v = ref[1] + 50e-6 * w * np.cos(w * t)
    a = ref[2] - 50e-6 * w**2 * np.sin(w * t)
    p_L = 2e6 * np.sin(2.0 * np.pi * 1.3 * t)
    return np.ascontiguousarray(np.column_stack([x, v, a, p_L, *ref]))


def bench(label: str, sets: list[str], scenario: str, precision: str, calls: int, tmp: Path) -> tuple[float, ...]:
    """(median, 99.9 %, 99.999 %, worst, empty timer pair [µs], calls over 10 µs) of one export."""
    sc = load_scenario(scenario, sets)
    ex = cexport.generate(sc, precision=precision)
    d = tmp / f"{label.replace('/', '_').replace('+', '_')}-{precision}"
    cexport.write(ex, d)
    (d / "bench_main.c").write_text(MAIN.replace("@P@", ex.prefix))
    exe = d / "bench"
    subprocess.run(["cc", "-std=c99", "-O2", "-I", str(d), str(d / "bench_main.c"), *(str(d / s) for s in
                    ex.library_sources), "-lm", "-o", str(exe)], check=True)
    data = d / "inputs.bin"
    input_stream(sc).astype(np.float64).tofile(data)
    out = subprocess.run([str(exe), str(calls), str(data)], capture_output=True, text=True, check=True).stdout
    med, p999, p99999, worst, empty, over, _ = (float(v) for v in out.split())
    return med, p999, p99999, worst, empty, over


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=1_000_000)
    ap.add_argument("--scenario", default="paper-disturbance")
    ap.add_argument("--profile", default="rig", choices=("ideal", "rig"))
    ap.add_argument("--precision", default="double", choices=("double", "single", "both"))
    ap.add_argument("--laws", nargs="*", default=[*RIG_ESTIMATOR, *COMPOSITES])
    args = ap.parse_args()
    precisions = ("double", "single") if args.precision == "both" else (args.precision,)
    print(f"{args.scenario}, sensing profile {args.profile}, {args.calls} calls per row [µs]")
    print("| law | estimator | precision | median | 99.9 % | 99.999 % | worst | calls > 10 µs | (empty timer pair) |")
    print("|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="ehservo-bench-c-") as tmp:
        for label in args.laws:
            if label in COMPOSITES:
                laws, est = COMPOSITES[label]
            else:
                laws = f'["{label}"]'
                est = RIG_ESTIMATOR[label] if args.profile == "rig" else ("eso" if label == "adrc" else "direct")
            sets = [f"controller.laws={laws}", f"sensing.profile={args.profile}", f"controller.estimator.type={est}"]
            for prec in precisions:
                med, p999, p5, worst, empty, over = bench(label, sets, args.scenario, prec, args.calls, Path(tmp))
                name = label.split("/")[0]
                print(f"| {name} | {est} | {prec} | {med:.3f} | {p999:.3f} | {p5:.2f} | {worst:.0f} | {int(over)} | "
                      f"{empty:.3f} |", flush=True)


if __name__ == "__main__":
    main()
