"""Command-line interface: ``ehservo paper | run | params | scenarios | fuzzy-table | ...``.

Errors caused by input (bad TOML, unknown keys, out-of-range values, missing files)
print one line ``ehservo: error: <key>: <what is wrong and what is allowed>`` and exit
with status 2; nothing is written. A run that diverges writes its (complete) files,
reports when and in which state, and exits with status 1.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from ehservo import __version__
from ehservo.errors import EhservoError

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

Handler = Callable[[argparse.Namespace], int]


def _cmd_params(args: argparse.Namespace) -> int:
    from ehservo.params import PlantParams

    params = PlantParams.from_toml(args.file) if args.file else PlantParams.default()
    rows = params.describe()
    cols = ("symbol", "value", "unit", "range", "source")
    width = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols}
    print("  ".join(c.ljust(width[c]) for c in cols) + "  description")
    for r in rows:
        print("  ".join(str(r[c]).ljust(width[c]) for c in cols) + "  " + r["doc"])
    return EXIT_OK


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from ehservo.scenarios import builtin_descriptions

    desc = builtin_descriptions()
    w = max(len(n) for n in desc)
    for name, text in desc.items():
        print(f"{name.ljust(w)}  {text}")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from ehservo.metrics import summary
    from ehservo.scenarios import load_scenario

    scenario = load_scenario(args.scenario, args.set or [])
    result = scenario.run()
    metrics = summary(result, scenario)
    result.save(args.out, metrics=metrics)
    print(f"{scenario.name}: {result.message}; wrote {Path(args.out) / 'signals.csv'} and run.json")
    if not result.ok:
        print(f"ehservo: {result.message}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _cmd_fuzzy_table(args: argparse.Namespace) -> int:
    from ehservo.errors import ConfigError
    from ehservo.fuzzy import write_fuzzy_table

    if args.n < 2:
        raise ConfigError("--n", f"grid size must be an integer >= 2, got {args.n}")
    write_fuzzy_table(args.out, args.n)
    print(f"wrote {args.out} ({args.n}x{args.n} grid of the paper's fuzzy PI map)")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ehservo",
        description="Electro-hydraulic servo simulation and control (Mihajlov et al. 2002 and beyond).",
    )
    parser.add_argument("--version", action="version", version=f"ehservo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("params", help="print every plant parameter with value, unit, range and source")
    p.add_argument("--file", help="a parameter-set TOML file instead of the paper's set")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_scenarios)

    p = sub.add_parser("run", help="run one scenario and write signals.csv and run.json")
    p.add_argument("scenario", help="built-in scenario name (see 'ehservo scenarios') or a TOML file")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override, e.g. controller.type=smc")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("fuzzy-table", help="write the paper's fuzzy PI map du(E, CE) as a CSV lookup table")
    p.add_argument("--n", type=int, default=21, help="grid points per axis over [-1, 1] (default 21)")
    p.add_argument("--out", required=True, help="output CSV file")
    p.set_defaults(func=_cmd_fuzzy_table)

    _register_extra(sub)
    return parser


def _register_extra(sub: argparse._SubParsersAction) -> None:
    """Commands defined in other modules (paper reproduction, batch runs)."""
    for module_name in ("ehservo.paper", "ehservo.batch"):
        try:
            module = __import__(module_name, fromlist=["register_cli"])
        except ImportError as exc:
            if exc.name != module_name:
                raise
            continue
        module.register_cli(sub)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Handler = args.func
    try:
        return func(args)
    except EhservoError as exc:
        print(f"ehservo: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("ehservo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
