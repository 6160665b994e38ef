"""``ehservo linearize SCENARIO [--set ...] [--at-time T | --at x=...,v=...] --out DIR``: a linear model.

Linearises the scenario's plant (``ehservo.analysis.linearize``) and writes into DIR:

- ``linear.json``: A, B, C, D with state, input and output names and units, the operating
  point (and its state derivative), the finite-difference steps and their check;
- ``poles.json`` / ``poles.csv``: each pole with natural frequency, damping and the state
  dominating its mode;
- ``bode.png`` and ``pole-zero.png``: valve + cylinder, u -> x and u -> v.

With ``--closed-loop``: the sampled closed loop (plant + ZOH + the scenario's discrete
controller, estimator and sensor stage) linearised at rest at ``--x-op``
(``ehservo.analysis.linearize_loop``): ``loop.json`` (margins, closed-loop poles, the
matrices), ``loop-bode.png`` (L, S, T), ``nyquist.png`` and ``step-check.png`` (a small
reference step of the nonlinear loop against the linear model).

Needs python-control: ``pip install 'ehservo[control]'``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from ehservo.cli import codes
from ehservo.errors import ConfigError

EPILOG = f"""\
operating point (one of):
  (default)         steady sliding at 0.01 m/s at sim.x0 (smooth: spool open, piston moving)
  --at v=0.02,x=0   steady sliding at that velocity/position (only x, v, F_ext given)
  --at x=..,v=..,p_L=..,z=..,x_v=..,v_v=..[,u=..,F_ext=..]   an explicit state (every state)
  --at-time T       the state, u and F_ext of a run of the scenario at time T [s]

closed loop (--closed-loop): at rest at --x-op (default sim.x0) with the reference held there

examples:
  ehservo linearize paper-nominal --out lin
  ehservo linearize paper-nominal --closed-loop --set controller.type=pid --out loop-pid
  ehservo linearize paper-nominal --at-time 0.1 --out lin-move
  ehservo linearize chirp-open-loop --set plant.m=48 --at v=0.05 --out lin-heavy

exit status:
  {codes.OK}    written
  {codes.USAGE}    bad input (scenario, --set, --at, --out) or python-control missing; nothing is written
  {codes.WARNINGS}    written, but the point is on or near a non-smooth spot (under --strict)
  {codes.INTERRUPTED}  interrupted (Ctrl-C); nothing is written
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "linearize",
        help="linearise the plant at an operating point: A, B, C, D, poles, Bode and pole-zero plots",
        description="Linearise a scenario's plant by central finite differences of its compiled equations at an "
        "operating point; write the state-space matrices (named, with units), the poles with damping and "
        "natural frequency, and Bode and pole-zero plots of valve + cylinder (u -> x, u -> v). Needs "
        "python-control (pip install 'ehservo[control]').",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="built-in scenario name (see 'ehservo scenarios') or a scenario TOML file")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. plant.m=48 (repeatable)")
    at = p.add_mutually_exclusive_group()
    at.add_argument("--at-time", type=float, default=None, metavar="T",
                    help="linearise at the state of a run of the scenario at time T [s]")
    at.add_argument("--at", default=None, metavar="NAME=VALUE,...",
                    help="an explicit operating point (every state, optionally u, F_ext), or x, v, F_ext only for "
                    "steady sliding")
    p.add_argument("--rel-step", type=float, default=None, metavar="R",
                   help="relative finite-difference step (of each state's scale; default 1e-6)")
    p.add_argument("--closed-loop", action="store_true",
                   help="linearise the sampled closed loop (plant + ZOH + controller) at rest instead: margins, "
                   "S and T, Nyquist, and a small-step check against the nonlinear loop")
    p.add_argument("--x-op", type=float, default=None, metavar="X",
                   help="rest position of the closed loop [m] (default sim.x0); only with --closed-loop")
    p.add_argument("--step", type=float, default=1e-6, metavar="M",
                   help="reference step of the check [m] (default 1e-6); only with --closed-loop")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--strict", action="store_true",
                   help=f"exit with status {codes.WARNINGS} if the point is on or near a non-smooth spot")
    p.set_defaults(func=run)


def _point(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for part in (s.strip() for s in text.split(",")):
        if not part:
            continue
        if "=" not in part:
            raise ConfigError("--at", f"expected NAME=VALUE, got {part!r}")
        k, v = (s.strip() for s in part.split("=", 1))
        try:
            out[k] = float(v)
        except ValueError:
            raise ConfigError("--at", f"{k}: {v!r} is not a number") from None
        if not math.isfinite(out[k]):
            raise ConfigError("--at", f"{k}: must be finite, got {v!r}")
    if not out:
        raise ConfigError("--at", "give at least one NAME=VALUE")
    return out


def _poles_csv(rows: list[dict[str, Any]]) -> str:
    cols = ("real", "imag", "omega_n", "f_n", "damping", "dominant_state")
    lines = ["real [1/s],imag [rad/s],omega_n [rad/s],f_n [Hz],damping [-],dominant_state"]
    for r in rows:
        lines.append(",".join(f"{r[c]:.10g}" if isinstance(r[c], float) else str(r[c]) for c in cols))
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from ehservo.analysis import linearize as lin
    from ehservo.outputs import write_files_atomically
    from ehservo.scenario import load_scenario
    from ehservo.study.directories import output_directory
    from ehservo.study.execution import interrupts_deferred

    if args.closed_loop:
        return run_closed_loop(args)
    if args.x_op is not None:
        raise ConfigError("--x-op", "is the rest position of --closed-loop; give --closed-loop, or --at for the plant")
    lin._control()  # a missing optional dependency is a one-line error before any work
    sc = load_scenario(args.scenario, args.set)
    at: Any = None
    if args.at_time is not None:
        at = args.at_time
    elif args.at is not None:
        at = _point(args.at)
    rel = lin.REL_STEP if args.rel_step is None else args.rel_step
    # checked (and created) before the work, removed again if anything below fails: a usage
    # error found late (an operating point outside the stroke, ...) leaves no empty --out
    with output_directory(args.out, key="--out") as out:
        J = lin.jacobians(sc, at, rel)
        ss = J.state_space(name=sc.name or "plant")
        poles = J.poles()
        units = {**dict(zip(J.states, J.state_units)), **dict(zip(J.outputs, J.output_units)), "u": "V", "F_ext": "N"}
        p = sc.plant
        marks: dict[str, float] = {}
        design = sc.plant_model.design_model(p)
        marks["omega_h"] = design.omega_h / (2 * math.pi)
        try:
            marks["omega_v"] = float(p["omega_v"]) / (2 * math.pi)
        except ConfigError:
            pass
        with interrupts_deferred():  # a Ctrl-C halfway through importing matplotlib aborted the interpreter
            from ehservo.figures.frequency import frequency_pngs

        title = f"{sc.name}: {J.point.how}"
        files: dict[str, str | bytes] = {
            "linear.json": json.dumps({"scenario": sc.name, **J.to_jsonable()}, indent=2) + "\n",
            "poles.json": json.dumps({"scenario": sc.name, "poles": poles,
                                      "analytic": {"omega_h": design.omega_h,
                                                   "design_model_poles": [[z.real, z.imag] for z in design.poles()]}},
                                     indent=2) + "\n",
            "poles.csv": _poles_csv(poles),
            **frequency_pngs(ss, units, title, marks),
        }
        write_files_atomically(out, files, key="--out")
    print(f"operating point: {J.point.how}")
    print("  " + ", ".join(f"{k}={v:.6g} {units[k]}" for k, v in J.point.as_dict(J.states).items()))
    print(f"{'pole [1/s]':>30}  {'omega_n [rad/s]':>15}  {'f_n [Hz]':>9}  {'damping':>8}  mode")
    for r in poles:
        s = complex(r["real"], r["imag"])
        print(f"{s.real:>14.6g} {s.imag:+14.6g}j  {r['omega_n']:>15.6g}  {r['f_n']:>9.4g}  {r['damping']:>8.4f}  "
              f"{r['dominant_state']}")
    print(f"analytic omega_h = sqrt(4 beta_e A^2/(V_t m)) = {design.omega_h:.6g} rad/s")
    print(f"finite differences: rel_step {rel:g}, step sensitivity {J.sensitivity:.2g}, "
          f"forward/backward asymmetry {J.asymmetry:.2g}")
    for w in J.warnings():
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {', '.join(sorted(files))} into {out}")
    if args.strict and J.warnings():
        return codes.WARNINGS
    return codes.OK


#: duration of the small-step check [s]
CHECK_DURATION = 0.1
#: the step check fails (a warning) above this relative difference
CHECK_TOL = 0.01


def run_closed_loop(args: argparse.Namespace) -> int:
    """``--closed-loop``: the linearised sampled loop, its margins and the step check."""
    from ehservo.analysis import linearize_loop as ll
    from ehservo.outputs import write_files_atomically
    from ehservo.scenario import load_scenario
    from ehservo.study.directories import output_directory
    from ehservo.study.execution import interrupts_deferred

    if args.at is not None or args.at_time is not None:
        raise ConfigError("--at", "the closed loop is linearised at rest: use --x-op, not --at/--at-time")
    if not (math.isfinite(args.step) and 0.0 < abs(args.step) <= 1e-3):
        raise ConfigError("--step", f"must be a non-zero step of at most 1e-3 m (small-signal), got {args.step:g}")
    sc = load_scenario(args.scenario, args.set)
    rel = 1e-6 if args.rel_step is None else args.rel_step
    with output_directory(args.out, key="--out") as out:
        model = ll.linearize_loop(sc, args.x_op, rel_step=rel)
        check = ll.verify_step(sc, model, args.step, CHECK_DURATION)
        mg = model.margins()
        with interrupts_deferred():
            from ehservo.figures.frequency import loop_pngs

        laws = "+".join(s.law.name for s in sc.controller.laws)
        title = f"{sc.name}: {laws}, sampled loop at rest at x = {model.x_op:g} m"
        data = {"scenario": sc.name, "laws": laws, **model.to_jsonable(),
                "step_check": {"amplitude": args.step, "duration": CHECK_DURATION,
                               "relative_error": check["relative_error"]}}
        files: dict[str, str | bytes] = {"loop.json": json.dumps(data, indent=2, default=float) + "\n",
                                         **loop_pngs(model, check, title)}
        write_files_atomically(out, files, key="--out")
    print(f"sampled closed loop of {sc.name!r} ({laws}, Ts = {model.Ts:g} s) at rest at x = {model.x_op:g} m: "
          f"{model.Phi.shape[0]} plant + {model.Ac.shape[0]} controller states")
    print(f"  {'stable' if mg['stable'] else 'UNSTABLE'} (largest |z| {mg['spectral_radius']:.6g})")
    gm_db = f" ({mg['gain_margin_db']:.3g} dB)" if mg["gain_margin_db"] is not None else ""
    print(f"  gain margin {mg['gain_margin']:.4g}{gm_db}; phase margin {mg['phase_margin_deg']:.4g} deg at "
          f"{mg['crossover_hz'] or float('nan'):.4g} Hz; delay margin {1e3 * mg['delay_margin_s']:.4g} ms "
          f"({mg['delay_margin_samples']:.3g} samples)")
    print(f"  peak |S| {mg['peak_S']:.4g} at {mg['peak_S_hz']:.4g} Hz; peak |T| {mg['peak_T']:.4g}; "
          f"bandwidth of T {mg['bandwidth_T_hz'] or float('nan'):.4g} Hz")
    print(f"  check: a {args.step:g} m reference step of the nonlinear loop differs from the linear model by "
          f"{100 * check['relative_error']:.3g} % of its peak")
    warnings = list(model.notes)
    if check["relative_error"] > CHECK_TOL:
        warnings.append(f"the nonlinear loop differs from the linear model by {100 * check['relative_error']:.3g} % "
                        "(> 1 %): the step is not small-signal here (try a smaller --step) or the point is not smooth")
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {', '.join(sorted(files))} into {out}")
    if args.strict and warnings:
        return codes.WARNINGS
    return codes.OK
