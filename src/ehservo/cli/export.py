"""``ehservo export c|fmu --scenario S --out DIR``: the scenario's controller as C99, its plant as an FMU.

``c`` writes ``<prefix>.h``, ``<prefix>.c``, ``<prefix>_params.c``, ``example_main.c``,
``README.md`` and ``scenario.json`` into DIR (all or none). See docs/c-export.md.
``fmu`` writes ``plant.fmu`` (and ``closed_loop.fmu`` with ``--closed-loop``), ``README.md``
and ``scenario.json`` (all or none): native C FMUs compiled here (no Python at run time), or with
``--python`` the pythonfmu FMUs that run ehservo in the host's Python. See docs/fmu.md.
"""

from __future__ import annotations

import argparse
from typing import Any

from ehservo.cli import codes

EPILOG = f"""\
exit status:
  {codes.OK}    the files were written
  {codes.USAGE}    bad input (scenario, --set, --prefix, --out, a law without a C emitter): one line
       names it; nothing is written
  {codes.INTERRUPTED}  interrupted (Ctrl-C); nothing is written
"""

FMU_EPILOG = f"""\
exit status:
  {codes.OK}    the files were written
  {codes.USAGE}    bad input (scenario, --set, --out, --closed-loop with an open-loop law; natively: a plant model
       without C, no C compiler; pythonfmu missing with --python): one line names it; nothing is written
  {codes.INTERRUPTED}  interrupted (Ctrl-C); nothing is written
"""


def _scenario_arguments(parser: argparse.ArgumentParser, example: str) -> None:
    """--scenario, --set and --out, which every export format takes."""
    parser.add_argument("--scenario", required=True, metavar="S",
                        help="built-in scenario name (see 'ehservo scenarios') or a scenario TOML file")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override a scenario key, e.g. {example}; repeatable")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "export",
        help="export the controller of a scenario as code for a real-time target",
        description="Export the configured controller of a scenario (sensor stage, laws, clamps, saturation).",
    )
    formats = p.add_subparsers(dest="format", required=True, metavar="FORMAT")
    c = formats.add_parser(
        "c",
        help="portable C99 (init/step pair, explicit state, const parameters) with a header and a README",
        description="Write the scenario's controller as portable C99: no allocation, no mutable static data, "
        "double precision; <prefix>.h, <prefix>.c, <prefix>_params.c (the compiled parameters), example_main.c, "
        "README.md (how to call it at Ts, units, which measurements it needs) and scenario.json.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_arguments(c, "controller.smc.K=3000 or controller.type=smc")
    c.add_argument("--prefix", default=None, metavar="NAME",
                   help="prefix of every C name (default ehservo_ctrl); a C identifier")
    c.set_defaults(func=run)
    f = formats.add_parser(
        "fmu",
        help="FMI 2.0 co-simulation FMU of the plant (and of the closed loop) for Simulink, OpenModelica, FMPy",
        description="Write the scenario's simulated plant as an FMI 2.0 co-simulation FMU (plant.fmu: inputs u, "
        "F_ext; outputs x, v, a, p_L, the other outputs and states), and with --closed-loop also the plant under the "
        "scenario's controller (closed_loop.fmu), with README.md and scenario.json. By default the FMUs are native: "
        "the plant's and the controller's C compiled here into a Linux x86-64 binary, sources inside, no Python and "
        "no file outside the FMU at run time. --python builds them with pythonfmu instead (docs/fmu.md).",
        epilog=FMU_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_arguments(f, "plant.m=30 or sim.h=5e-6")
    f.add_argument("--closed-loop", action="store_true",
                   help="also export the plant under the scenario's controller (Ts, zero-order hold) as "
                   "closed_loop.fmu")
    f.add_argument("--python", action="store_true",
                   help="build with pythonfmu: the FMU runs ehservo's compiled step in the Python that loads it "
                   "(needs ehservo there); for a plant model of your own without C, or a closed loop whose plant "
                   "parameters are tunable through FMI, which the native FMU does not have")
    f.set_defaults(func=run_fmu)


def run(args: argparse.Namespace) -> int:
    from ehservo.export import c as cexport
    from ehservo.outputs import write_files_atomically
    from ehservo.scenario import load_scenario
    from ehservo.study.directories import output_directory

    sc = load_scenario(args.scenario, args.set)
    prefix = args.prefix if args.prefix is not None else cexport.DEFAULT_PREFIX
    export = cexport.generate(sc, prefix=prefix)  # validates everything before anything is created
    with output_directory(args.out, key="--out") as out:  # a full disk leaves no empty --out behind
        write_files_atomically(out, export.files, key="--out")
    laws = " + ".join(lc.name for lc in export.laws)
    print(f"{sc.name}: wrote the {laws} controller (Ts = {export.Ts:g} s) as C99 to {out}: "
          + ", ".join(export.files))
    print("needs the measurements: " + ", ".join(f"{n} ({why})" for n, why in export.needed.items()))
    return codes.OK


def run_fmu(args: argparse.Namespace) -> int:
    from ehservo.export import fmu, fmu_interface, fmu_native_xml
    from ehservo.scenario import load_scenario
    from ehservo.study.directories import output_directory

    sc = load_scenario(args.scenario, args.set)
    python = bool(getattr(args, "python", False))
    build = fmu.generate if python else fmu_native_xml.generate
    export = build(sc, closed_loop=args.closed_loop)  # validates everything before anything is created
    with output_directory(args.out, key="--out") as out:  # a full disk leaves no empty --out behind
        paths = fmu_interface.write(export, out, key="--out")
    fmus = [p.name for p in paths if p.suffix == ".fmu"]
    print(f"{sc.name}: wrote {' and '.join(fmus)} (FMI 2.0 co-simulation, sim.h = {sc.sim.h:g} s, "
          f"Ts = {sc.controller.Ts:g} s) to {args.out}: " + ", ".join(p.name for p in paths))
    if python:
        print("the FMU runs ehservo in the Python that loads it: simulate it where ehservo is installed (README.md)")
    else:
        print("native C (binaries/linux64, sources/ inside): no Python and no file outside the FMU at run time")
    return codes.OK
