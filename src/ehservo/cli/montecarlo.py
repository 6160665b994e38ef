"""``ehservo montecarlo``: a Monte Carlo robustness study, and ``--replay`` of any of its rows.

Writes ``OUT/table.csv`` (+ ``table.parquet`` with pyarrow), ``OUT/summary.json`` and the
plots; finished chunks are kept in ``OUT/chunks`` so an interrupted study resumes. With
``--replay INDEX`` the row is re-run alone with full signals into ``OUT/replay_NNNNN``
(the index in five digits: ``--replay 17`` writes ``OUT/replay_00017``) and its metrics are compared with the table's.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
import os
import secrets
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ehservo._signals import interrupts_deferred
from ehservo.cli import codes
from ehservo.errors import ConfigError
from ehservo.scenario import check_unused_keys
from ehservo.study.dask import dask_client, parse_dask_address
from ehservo.study.directories import output_directory
from ehservo.study.distributions import DISTRIBUTION_FORMS, parse_vary
from ehservo.study.execution import add_execution_arguments, check_chunk_size, check_workers, cpu_count, warm_up
from ehservo.study.montecarlo import (
    PAPER_UNCERTAINTY,
    MonteCarloConfig,
    load_config,
    replay_index,
    run_montecarlo,
    write_results,
)
from ehservo.study.rows import MAX_ROWS, RunOptions, parse_count
from ehservo.study.table import BatchTable
from ehservo.study.variants import metric_row

NAME = "montecarlo"
DEFAULT_N = 100


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        NAME,
        help="Monte Carlo robustness study (default: ±50 %% on the coefficients of eq. 5, paper section 4)",
        description="Run N perturbed plants under the nominally designed controller; write table.csv, "
        "summary.json and plots. Without --vary, the coefficients a1, a2, a3, b of eq. (5) are drawn "
        "uniformly within ±uncertainty and realised through k, beta_e, C_tp and k_v of the simulated plant "
        "(plant.* changes the simulated plant only; the controller keeps its design model).",
    )
    p.add_argument("scenario", help="built-in scenario name (see 'ehservo scenarios') or a TOML file")
    p.add_argument("--out", required=True, help="output directory (finished chunks are kept in OUT/chunks)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of the base scenario")
    add_execution_arguments(p)
    p.add_argument("--n", default=str(DEFAULT_N), metavar="N",
                   help=f"number of runs (default {DEFAULT_N}; at most {MAX_ROWS:,})")
    p.add_argument("--seed", type=int, default=None, help="root seed (default: random, printed and recorded)")
    p.add_argument(
        "--vary", action="append", default=[], metavar="KEY=DIST", help=f"vary a parameter: {DISTRIBUTION_FORMS}"
    )
    p.add_argument("--uncertainty", type=float, default=PAPER_UNCERTAINTY,
                   help="relative fluctuation of the coefficients of eq. (5) (default 0.5, the paper's)")
    p.add_argument("--fixed-step", action="store_true",
                   help="keep sim.h even where the perturbed plant needs a smaller step (those runs become error rows)")
    p.add_argument("--replay", default=None, metavar="INDEX",
                   help="re-run row INDEX alone with full signals into OUT/replay_NNNNN (five digits: --replay 17 "
                   "writes OUT/replay_00017; same arguments as the run; "
                   "without --seed the configuration is read from OUT/summary.json)")
    p.set_defaults(func=run)


def _config_from_args(args: argparse.Namespace) -> MonteCarloConfig:
    seed = args.seed if args.seed is not None else secrets.randbits(63)
    return MonteCarloConfig(
        scenario=args.scenario,
        n=parse_count(args.n, "--n"),
        seed=seed,
        sets=tuple(args.set),
        vary=tuple(parse_vary(v) for v in args.vary),
        uncertainty=args.uncertainty,
        options=RunOptions(auto_step=not args.fixed_step),
    )


def run(args: argparse.Namespace) -> int:
    check_workers(args.workers)
    check_chunk_size(args.chunk_size, MAX_ROWS)
    if args.dask is not None:
        parse_dask_address(args.dask)
    if args.replay is not None:
        return _replay(args)
    config = _config_from_args(args)
    base = config.base()  # a bad scenario, key or uncertainty: one line, before anything is written
    check_unused_keys(base, [k for k, _ in config.vary])  # a law not in use: the draws change nothing
    # connect before the output directory is created: a wrong --dask address writes nothing
    with dask_client(args.dask) if args.dask else contextlib.nullcontext() as client, \
            contextlib.ExitStack() as stack:
        warm_up(base)  # a law that does not compile: one line (not 10,000 rows that each say so)
        out = stack.enter_context(output_directory(args.out, lock=True))
        print(f"{NAME}: {base.design_rule()}")
        if args.seed is None:
            print(f"{NAME}: seed {config.seed} (drawn at random; pass --seed {config.seed} to repeat)")
        t0 = time.perf_counter()
        table = run_montecarlo(
            config,
            workers=args.workers,
            out_dir=out,
            dask=client,
            chunk_size=args.chunk_size,
            progress=not args.no_progress,
            base=base,
        )
        wall = time.perf_counter() - t0
        workers = "dask " + str(args.dask) if args.dask else (args.workers or cpu_count())
        with interrupts_deferred():  # a Ctrl-C halfway through importing matplotlib aborted the interpreter
            from ehservo.figures.study import montecarlo_figures

        record = write_results(out, table, workers=workers, wall_time=wall, figures=montecarlo_figures(table))
    stats = table.meta["stats"]
    lo, hi = record["failure_rate_ci95"]
    counts = ", ".join(f"{k} {v}" for k, v in record["status_counts"].items() if v)
    print(
        f"{NAME} {config.scenario}: {config.n} runs in {wall:.1f} s ({config.n / wall:.1f} runs/s; "
        f"{stats['computed']} chunks computed, {stats['reused']} reused); {counts}; "
        f"failure rate {100 * record['failure_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %); "
        f"wrote {out / 'table.csv'}, summary.json and plots"
    )
    return codes.FAILED if record["status_counts"].get("exception") else codes.OK


def _read_table(path: Path) -> BatchTable | None:
    """The study's table.csv if there is one, read safely; a damaged one is a ConfigError naming it."""
    from ehservo.config.files import read_csv_text, show_path

    if not os.path.lexists(path):
        return None
    text = read_csv_text(path, "--replay")
    shown = show_path(path)

    def damaged(why: str) -> ConfigError:
        return ConfigError("--replay", f"{shown} is not a table written by ehservo montecarlo: {why}; "
                           "remove it or give the --out of the study")

    lines = [line for line in io.StringIO(text, newline="") if not line.startswith("#")]
    try:
        rows = list(csv.reader(lines))
    except csv.Error:
        raise damaged("not readable as CSV") from None
    if not rows or "index" not in rows[0]:
        raise damaged("no header line with an index column")
    ragged = next((i for i, r in enumerate(rows) if len(r) != len(rows[0])), None)
    if ragged is not None:
        raise damaged(f"line {ragged + 1} has {len(rows[ragged])} cells, the header {len(rows[0])}")
    try:
        return BatchTable.from_lines(lines, kinds={"message": "str", "status": "str", "index": "int"})
    except (ValueError, IndexError):
        raise damaged("a cell is not a value of its column (the index must be an integer)") from None


def _replay(args: argparse.Namespace) -> int:
    from ehservo.analysis.report import summary
    from ehservo.cli.run import metric_line
    from ehservo.figures.common import figure_png, plot_result
    from ehservo.outputs import write_files_atomically

    index = parse_count(args.replay, "--replay", minimum=0, maximum=MAX_ROWS - 1)
    out = Path(args.out)
    if args.seed is not None:
        config = _config_from_args(args)
    else:
        config = load_config(out)
        if config.scenario != args.scenario:
            raise ConfigError(
                "scenario", f"{out / 'summary.json'} is a run of {config.scenario!r}, not {args.scenario!r}"
            )
    if index >= config.n:
        raise ConfigError("--replay", f"row {index} does not exist: the study has {config.n} rows, 0 to {config.n - 1}")
    table_path = out / "table.csv"
    table = _read_table(table_path)  # before the run: a damaged table costs one line and writes nothing
    base = config.base()
    with output_directory(out / f"replay_{index:05d}") as target:
        print(f"{NAME}: {base.design_rule()}")
        result, inputs, overrides = replay_index(config, index, base=base)
        metrics = metric_row(result, config.options.criteria) if result.ok else {}
        report = summary(result, result.scenario.context())
        write_files_atomically(target, {
            **result.files({"row": {**inputs, **overrides}, "row_values": metrics, **report}),
            "response.png": figure_png(plot_result(result, title=f"{config.scenario}, row {index}: {result.message}")),
        })
    print(f"replayed row {index}: {result.message}; wrote {target / 'signals.csv'}, run.json and response.png")
    verdict = {k: v for k, v in metrics.items() if k.startswith("pass")}
    if verdict:
        print("verdict: " + ", ".join(f"{k} {'yes' if v == 1.0 else 'no' if v == 0.0 else 'n/a'}"
                                      for k, v in verdict.items()))
    for d in report["diagnostics"]:
        print(f"{d['severity']}: {d['message']}")
    print(metric_line(report))
    if table is not None:
        rows = np.nonzero(table["index"] == index)[0]
        if rows.size:
            row = table.row(int(rows[0]))
            diffs = [k for k, v in metrics.items() if not _same(row.get(k), v)]
            if diffs:
                print(f"ehservo: replay differs from {table_path} row {index} in {', '.join(diffs)}", file=sys.stderr)
                return codes.FAILED
            print(f"metrics equal {table_path} row {index} exactly")
    return codes.OK if result.ok else codes.FAILED


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


__all__ = ["register", "run"]
