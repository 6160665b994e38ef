"""``ehservo compare``: laws × scenarios (× an optional ±50 % Monte Carlo) in one table, with figures.

Writes ``OUT/table.csv`` (exact values, SI units), ``OUT/table.md`` (the same with units),
``OUT/runs/<scenario>.csv`` (every run: nominal and draws), ``OUT/compare.json`` (the
configuration), ``OUT/responses_<scenario>_<profile>.png`` (overlaid nominal responses
under each sensing profile) and, with ``--mc``, ``OUT/pass_rates.png``. Every (law,
scenario) runs under each ``--sensing`` profile (default ``rig,ideal``). Law-choice syntax
and the sensing axis: :mod:`ehservo.study.compare`.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from pathlib import Path
from typing import Any

from ehservo.cli import codes
from ehservo.outputs import write_files_atomically
from ehservo.study.compare import (
    DEFAULT_SCENARIOS,
    DEFAULT_SENSING,
    CompareConfig,
    default_laws,
    markdown_table,
    parse_law,
    parse_sensing,
    run_compare,
)
from ehservo.study.dask import dask_client, parse_dask_address
from ehservo.study.directories import directory_names, output_directory
from ehservo.study.execution import (
    add_execution_arguments,
    check_chunk_size,
    check_workers,
    interrupts_deferred,
    warm_up,
)
from ehservo.study.montecarlo import PAPER_UNCERTAINTY
from ehservo.study.rows import MAX_ROWS, parse_count, summary_json

NAME = "compare"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        NAME,
        help="compare control laws over scenarios (and a ±50 %% Monte Carlo) in one table",
        description="Run every law choice on every scenario (nominal plant) and, with --mc N, on N draws of the "
        "paper's ±50 % coefficient uncertainty (the same draws for every law). A law choice is a built-in "
        "composite (smc, smc+fuzzy, pid, fuzzy-pi) or a '+'-joined list of registered law names or import "
        "paths 'pkg.mod:Class' (e.g. smc+fuzzy-pi, stsmc+fuzzy-pi). Each runs under every --sensing "
        "profile (default: rig, then ideal), with the estimator that fits its laws there.",
    )
    p.add_argument("--laws", nargs="+", default=None, metavar="LAW",
                   help="law choices (default: smc smc+fuzzy pid fuzzy-pi and every other registered law)")
    p.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), metavar="SCENARIO",
                   help=f"built-in names or TOML files (default: {' '.join(DEFAULT_SCENARIOS)})")
    p.add_argument("--sensing", default=",".join(DEFAULT_SENSING), metavar="PROFILE[,PROFILE...]",
                   help="sensing profiles, comma-separated: ideal, rig, position-only or a profile .toml file "
                   f"(default {','.join(DEFAULT_SENSING)})")
    p.add_argument("--mc", default="0", metavar="N", help="Monte Carlo draws per law and scenario (default 0)")
    p.add_argument("--seed", type=int, default=2002, help="root seed of the draws (default 2002)")
    p.add_argument("--uncertainty", type=float, default=PAPER_UNCERTAINTY,
                   help="relative fluctuation of the coefficients of eq. (5) (default 0.5)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every scenario")
    p.add_argument("--no-figures", action="store_true", help="write the tables only")
    p.add_argument("--out", required=True, help="output directory")
    add_execution_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_workers(args.workers)
    check_chunk_size(args.chunk_size, MAX_ROWS)
    if args.dask is not None:
        parse_dask_address(args.dask)
    laws = tuple(args.laws) if args.laws else default_laws()
    for name in laws:
        parse_law(name)  # a bad name: one line before anything runs
    config = CompareConfig(laws=laws, scenarios=tuple(args.scenarios), mc=parse_count(args.mc, "--mc", minimum=0),
                           seed=args.seed, sets=tuple(args.set), uncertainty=args.uncertainty,
                           sensing=parse_sensing(args.sensing))
    from ehservo.scenario import load_scenario

    bases = [config.montecarlo(s).base() if config.mc else load_scenario(s, list(config.sets))
             for s in config.scenarios]
    names = directory_names(config.scenarios)
    # connect before the output directory is created, and hold the one study lock of --out
    # while writing (a montecarlo and a compare into one --out no longer replace each other's table)
    with dask_client(args.dask) if args.dask else contextlib.nullcontext() as client:
        for base in bases:
            for choice in config.choices():
                for profile in config.sensing:
                    # a law that does not compile, or no estimator that fits it: one line, up front
                    warm_up(base.with_overrides(config.overrides(base, choice, profile)))
        with output_directory(args.out, lock=True) as out:
            return _compare(args, config, names, client, out)


def _compare(args: argparse.Namespace, config: CompareConfig, names: dict[str, str], client: Any, out: Path) -> int:
    t0 = time.perf_counter()
    result = run_compare(config, workers=args.workers, dask=client, chunk_size=args.chunk_size, out_dir=out,
                         progress=not args.no_progress)
    wall = time.perf_counter() - t0
    md = markdown_table(result.table)
    files: dict[str, str | bytes] = {
        "table.csv": result.table.csv_text(),
        "table.md": md,
        "compare.json": summary_json({"configuration": config.to_config(), "wall_time_s": wall,
                                      "units": dict(result.table.units)}),
    }
    runs_files = {f"{names[scenario]}.csv": table.csv_text() for scenario, table in result.runs.items()}
    if not args.no_figures:
        files.update(_figures(config, result, names))
    write_files_atomically(out / "runs", runs_files)
    write_files_atomically(out, files)
    print(md, end="")
    n_runs = sum(len(t) for t in result.runs.values())
    print(f"{NAME}: {len(config.laws)} laws x {len(config.scenarios)} scenarios x {len(config.sensing)} sensing "
          f"profiles, {n_runs} runs in {wall:.1f} s; "
          f"wrote {out / 'table.csv'}, table.md" + ("" if args.no_figures else " and figures"))
    failed = any(s not in ("completed", "diverged") for s in result.table["status"])
    return codes.FAILED if failed else codes.OK


def _figures(config: CompareConfig, result: Any, names: dict[str, str]) -> dict[str, str | bytes]:
    with interrupts_deferred():  # a Ctrl-C halfway through importing matplotlib aborted the interpreter
        from ehservo.figures.compare import plot_pass_rates, plot_responses
        from ehservo.figures.study import png_bytes
    from ehservo.scenario import load_scenario

    files: dict[str, str | bytes] = {}
    profiles = directory_names(config.sensing)
    for scenario in config.scenarios:
        base = load_scenario(scenario, list(config.sets))
        for profile in config.sensing:
            runs, labels = [], []
            for choice in config.choices():
                sc = base.with_overrides(config.overrides(base, choice, profile))
                r = sc.run()
                label = f"{choice.name} [{sc.controller.estimator.ref}]"
                if r.t.size:
                    runs.append(r)
                    labels.append(label if r.ok else f"{label} ({r.status.value})")
            if runs:
                fig = plot_responses(runs, labels, f"{base.name}: nominal plant, sensing {profiles[profile]}")
                files[f"responses_{names[scenario]}_{profiles[profile]}.png"] = png_bytes(fig)
    if config.mc:
        files["pass_rates.png"] = png_bytes(plot_pass_rates(result.table))
    return files


__all__ = ["register", "run"]
