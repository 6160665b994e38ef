"""``ehservo sweep``: a 1-D/2-D parameter sweep over any override key, as a table and a map.

Writes ``OUT/table.csv`` (+ ``table.parquet`` with pyarrow), ``OUT/summary.json`` and
``OUT/sweep.png`` (a line plot or heat map of ``--metric``), and prints the map as text;
finished chunks are kept in ``OUT/chunks`` so an interrupted sweep resumes.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Sequence
from typing import Any

from ehservo._signals import interrupts_deferred
from ehservo.cli import codes
from ehservo.errors import ConfigError
from ehservo.scenario import check_unused_keys, load_scenario
from ehservo.study.dask import dask_client, parse_dask_address
from ehservo.study.directories import output_directory
from ehservo.study.execution import add_execution_arguments, check_chunk_size, check_workers, warm_up
from ehservo.study.rows import MAX_ROWS, RunOptions
from ehservo.study.runner import check_base
from ehservo.study.sweep import (
    GRID_FORM,
    MAX_AXES_PLOTTED,
    GridAxis,
    check_axes,
    mappable_columns,
    parse_grid,
    run_sweep,
    text_map,
    write_results,
)
from ehservo.study.table import BatchTable

NAME = "sweep"
DEFAULT_METRIC = "pass"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        NAME,
        help="1-D/2-D parameter sweep over any override key: table.csv and a line plot or heat map",
        description="Run every point of a grid over override keys (plant.*, design.*, controller.*, sim.*) and map "
        "a metric. plant.* changes the simulated plant only (the controller keeps its design model); sweep design.* "
        "too, or set design.follows_plant = true, to re-design the controller at every point.",
    )
    p.add_argument("scenario", help="built-in scenario name (see 'ehservo scenarios') or a TOML file")
    p.add_argument("--out", required=True, help="output directory (finished chunks are kept in OUT/chunks)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of the base scenario")
    add_execution_arguments(p)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:NUM", required=True,
                   help=f"a grid axis, {GRID_FORM} (repeat for 2-D; at most {MAX_ROWS:,} points in all)")
    p.add_argument("--log", action="append", default=[], metavar="KEY", help="space this axis logarithmically")
    p.add_argument("--metric", default=DEFAULT_METRIC, choices=mappable_columns(),
                   help=f"metric, pass flag or diagnostic column to map (default {DEFAULT_METRIC})")
    p.add_argument("--snap-ts", action="store_true", help="snap controller.Ts to a multiple of sim.h (else error rows)")
    p.add_argument("--auto-step", action="store_true",
                   help="reduce sim.h where a point's plant needs it for stability (else error rows)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_workers(args.workers)
    check_chunk_size(args.chunk_size, MAX_ROWS)
    if args.dask is not None:
        parse_dask_address(args.dask)
    axes = [parse_grid(g, args.log) for g in args.grid]
    unknown_log = set(args.log) - {a.key for a in axes}
    if unknown_log:
        raise ConfigError("--log", f"{sorted(unknown_log)[0]} is not a --grid key")
    base = load_scenario(args.scenario, args.set)
    check_axes(base, axes)  # before anything is written
    check_unused_keys(base, [a.key for a in axes])  # a grid over a law not in use: every point the same
    options = RunOptions(auto_step=args.auto_step, snap_ts=args.snap_ts)
    check_base(base, options, [a.key for a in axes])  # an error every point would have: one line
    # connect before the output directory is created: a wrong --dask address writes nothing
    with dask_client(args.dask) if args.dask else contextlib.nullcontext() as client, \
            contextlib.ExitStack() as stack:
        warm_up(base)  # a law that does not compile: one line, not a table of rows that each say so
        out = stack.enter_context(output_directory(args.out, lock=True))
        print(f"{NAME}: {base.design_rule()}")
        t0 = time.perf_counter()
        table = run_sweep(
            base,
            axes,
            options=options,
            workers=args.workers,
            out_dir=out,
            dask=client,
            chunk_size=args.chunk_size,
            progress=not args.no_progress,
        )
        wall = time.perf_counter() - t0
        record = write_results(out, table, axes, args.metric, wall_time=wall,
                               figures=_figures(table, axes, args.metric))
    counts = ", ".join(f"{k} {v}" for k, v in record["status_counts"].items() if v)
    plotted = " and sweep.png" if len(axes) <= MAX_AXES_PLOTTED else ""
    print(f"{NAME} {args.scenario}: {len(table)} points in {wall:.1f} s; {counts}; "
          f"wrote {out / 'table.csv'}, summary.json{plotted}")
    print(text_map(table, axes, args.metric))
    return codes.FAILED if record["status_counts"].get("exception") else codes.OK


def _figures(table: BatchTable, axes: Sequence[GridAxis], metric: str) -> dict[str, bytes]:
    """sweep.png: the map of ``metric`` as a line (1-D) or a heat map (2-D); none for more axes."""
    if len(axes) > MAX_AXES_PLOTTED:
        return {}
    with interrupts_deferred():  # a Ctrl-C halfway through importing matplotlib aborted the interpreter
        from ehservo.figures.study import plot_sweep, png_bytes

    return {"sweep.png": png_bytes(plot_sweep(table, axes, metric))}


__all__ = ["register", "run"]
