"""``ehservo linearize SCENARIO [--set ...] [--at-time T | --at x=...,v=...] --out DIR``: a linear model.

Linearises the scenario's plant (``ehservo.analysis.linearize``) and writes into DIR:

- ``linear.json``: A, B, C, D with state, input and output names and units, the operating
  point (and its state derivative), the finite-difference steps and their check;
- ``poles.json`` / ``poles.csv``: each pole with natural frequency, damping and the state
  dominating its mode;
- ``bode.png`` and ``pole-zero.png``: valve + cylinder, u -> x and u -> v.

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

examples:
  ehservo linearize paper-nominal --out lin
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
    from ehservo.study.execution import interrupts_deferred, output_directory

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
