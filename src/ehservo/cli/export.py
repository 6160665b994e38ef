"""``ehservo export c --scenario S --out DIR``: the scenario's controller as portable C99.

Writes ``<prefix>.h``, ``<prefix>.c``, ``<prefix>_params.c``, ``example_main.c``,
``README.md`` and ``scenario.json`` into DIR (all or none). See docs/c-export.md.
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
    c.add_argument("--scenario", required=True, metavar="S",
                   help="built-in scenario name (see 'ehservo scenarios') or a scenario TOML file")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. controller.smc.K=3000 or controller.type=smc; repeatable")
    c.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    c.add_argument("--prefix", default=None, metavar="NAME",
                   help="prefix of every C name (default ehservo_ctrl); a C identifier")
    c.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ehservo.export import c as cexport
    from ehservo.outputs import check_output_dir, write_files_atomically
    from ehservo.scenario import load_scenario

    sc = load_scenario(args.scenario, args.set)
    prefix = args.prefix if args.prefix is not None else cexport.DEFAULT_PREFIX
    export = cexport.generate(sc, prefix=prefix)  # validates everything before anything is created
    out = check_output_dir(args.out, key="--out")
    write_files_atomically(out, export.files, key="--out")
    laws = " + ".join(lc.name for lc in export.laws)
    print(f"{sc.name}: wrote the {laws} controller (Ts = {export.Ts:g} s) as C99 to {out}: "
          + ", ".join(export.files))
    print("needs the measurements: " + ", ".join(f"{n} ({why})" for n, why in export.needed.items()))
    return codes.OK
