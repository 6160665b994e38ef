"""Benchmark: one paper-disturbance SMC+FB run, compiled engine vs what a Python user would write.

Run by hand:  python benchmarks/bench_paper_run.py [--repeat 20]

Compares, in the same process and on the same equations (the generated kernel's compiled
``rhs`` and ``ctrl_step``, which call the plant model's and the laws' own functions):

1. ``run_prepared`` (the compiled kernel alone) and ``Scenario.run()`` (preparation,
   kernel, result), warm;
2. ``engine.simulate_reference(solver="LSODA", rtol=1e-8)``: scipy's ``solve_ivp``
   restarted at every 1 ms controller sample (u jumps there), the way a Python user
   writes a sampled loop;
3. python-control (if installed): first an attempt to express the sampled loop as an
   interconnection of the continuous plant with a discrete controller; python-control
   refuses mixed time bases, so then the same per-sample restart loop with
   ``control.input_output_response`` of a ``NonlinearIOSystem``;

and prints the speed ratios, plus the accuracy of the scenario's step (h = 1e-4 s)
against h = 1e-5 s and against LSODA.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ehservo.analysis.report import summary
from ehservo.scenario import Scenario, load_scenario
from ehservo.sim import engine

SCENARIO = "paper-disturbance"
FINE_H = 1e-5  # s: the reference step for the accuracy check
RTOL = 1e-8
ATOL_SCALE = 1e-8  # absolute tolerance per state = this × its typical magnitude


def timed(fn: Callable[[], Any], repeat: int) -> tuple[float, float, Any]:
    """(best, median) wall time [s] of ``repeat`` calls, and the last output."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), out


def python_control_attempt(sc: Scenario) -> str:
    """Try to build the sampled loop in python-control; return what happened."""
    import control as ct

    Ts = sc.controller.Ts
    plant = ct.nlsys(lambda t, x, u, params: np.zeros(6), lambda t, x, u, params: x,
                     inputs=["u"], outputs=[f"y{i}" for i in range(6)], states=6, name="plant")
    ctrl = ct.nlsys(None, lambda t, x, u, params: np.zeros(1), inputs=[f"y{i}" for i in range(6)],
                    outputs=["u"], dt=Ts, name="ctrl")
    try:
        ct.interconnect([plant, ctrl], inputs=[], outputs=["y0"])
    except Exception as exc:  # python-control raises ValueError for mixed time bases
        return f"cannot express the sampled loop: interconnect(continuous plant, dt={Ts:g} controller) -> " \
               f"{type(exc).__name__}: {exc}"
    return "interconnect accepted a continuous plant with a discrete controller (unexpected)"


def python_control_loop(sc: Scenario) -> tuple[np.ndarray, str]:
    """The closed loop with ``control.input_output_response`` restarted at every sample (LSODA, rtol 1e-8)."""
    import control as ct

    run = engine.prepare(sc)
    p, mod = run.p, run.module
    n = sc.plant_model.n_states()

    def upd(t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        return mod.rhs(t, x, float(u[0]), float(u[1]), p)  # type: ignore[no-any-return]

    plant = ct.nlsys(upd, None, inputs=["u", "F_ext"], states=n, outputs=n, name="servo")
    Ts = sc.controller.Ts
    y = run.y0.copy()
    ss, law_args = run.sensor_state.copy(), run.law_args()
    sig = np.zeros(run.n_signals)
    xs = np.empty(run.n_samples + 1)
    atol = ATOL_SCALE * sc.plant_model.state_scales()
    u_prev = 0.0
    for k in range(run.n_samples + 1):
        F = float(run.f_ext[k * run.n_sub])
        o = mod.output_array(y, F, p)
        u = mod.ctrl_step_array(k, o, run.ref[k], u_prev, run.sensor, ss, sig, *law_args)
        u_prev = u
        u = min(max(u, -run.u_max), run.u_max)
        xs[k] = y[0]
        if k == run.n_samples:
            break
        resp = ct.input_output_response(
            plant, [k * Ts, (k + 1) * Ts], [[u, u], [F, F]], y,
            solve_ivp_method="LSODA", solve_ivp_kwargs={"rtol": RTOL, "atol": atol},
        )
        y = np.asarray(resp.states)[:, -1].copy()
    return xs, f"control {ct.__version__}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="timed repetitions of the fast paths")
    parser.add_argument("--no-python-control", action="store_true")
    args = parser.parse_args()

    sc = load_scenario(SCENARIO)
    print(f"{SCENARIO}: SMC+FB, h = {sc.sim.h:g} s, Ts = {sc.controller.Ts:g} s, "
          f"t_end = {sc.sim.t_end:g} s; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    t0 = time.perf_counter()
    sc.run()
    print(f"first run (numba compile or cache load): {time.perf_counter() - t0:.2f} s")

    run = engine.prepare(sc)
    k_best, k_med, _ = timed(lambda: engine.run_prepared(run), args.repeat)
    p_best, p_med, _ = timed(lambda: engine.prepare(sc), args.repeat)
    s_best, s_med, fast = timed(sc.run, args.repeat)
    ctx = sc.context()
    m_best, m_med, _ = timed(lambda: summary(fast, ctx), args.repeat)
    print(f"  kernel only (run_prepared)    best {k_best * 1e3:8.2f} ms   median {k_med * 1e3:8.2f} ms")
    print(f"  prepare                       best {p_best * 1e3:8.2f} ms   median {p_med * 1e3:8.2f} ms")
    print(f"  full Scenario.run()           best {s_best * 1e3:8.2f} ms   median {s_med * 1e3:8.2f} ms")
    print(f"  metrics.summary               best {m_best * 1e3:8.2f} ms   median {m_med * 1e3:8.2f} ms")

    t_ls, _, lsoda = timed(
        lambda: engine.simulate_reference(sc, solver="LSODA", rtol=RTOL, atol_scale=ATOL_SCALE),
        1,
    )
    print(f"  scipy LSODA loop (rtol 1e-8)  {t_ls:8.2f} s   -> {t_ls / k_best:7.0f}x the kernel, "
          f"{t_ls / s_best:7.0f}x the full run")

    if not args.no_python_control:
        try:
            import control  # noqa: F401
        except ImportError:
            print("  python-control: not installed (pip install control)")
        else:
            print(f"  python-control: {python_control_attempt(sc)}")
            t_pc, _, (x_pc, version) = timed(lambda: python_control_loop(sc), 1)
            dx = np.max(np.abs(x_pc - fast["x"]))
            print(f"  python-control {version}: input_output_response restarted per sample (LSODA, rtol 1e-8) "
                  f"{t_pc:8.2f} s -> {t_pc / k_best:7.0f}x the kernel, {t_pc / s_best:7.0f}x the full run; "
                  f"max |x - x_ehservo| = {dx:.2e} m")

    fine = sc.with_overrides({"sim.h": FINE_H}).run()
    dx_fine = np.max(np.abs(fast["x"] - fine["x"]))
    dx_ls = np.max(np.abs(fast["x"] - lsoda["x"]))
    dx_fine_ls = np.max(np.abs(fine["x"] - lsoda["x"]))
    m_fast, m_fine = summary(fast, ctx), summary(fine, fine.scenario.context())
    print(f"accuracy of h = {sc.sim.h:g} s (at the {fast.t.size} samples):")
    print(f"  max |x(h) - x(h = {FINE_H:g})|   = {dx_fine:.2e} m")
    print(f"  max |x(h) - x(LSODA)|          = {dx_ls:.2e} m   (h = {FINE_H:g} vs LSODA: {dx_fine_ls:.2e} m)")
    print(f"  rms_e1 {m_fast['rms_e1']:.6e} vs {m_fine['rms_e1']:.6e} m; recovery_time "
          f"{m_fast['disturbance']['recovery_time']:.3f} vs {m_fine['disturbance']['recovery_time']:.3f} s")


if __name__ == "__main__":
    main()
