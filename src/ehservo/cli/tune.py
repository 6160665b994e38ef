"""``ehservo tune LAW``: robust gains by differential evolution over scenarios × Monte Carlo draws.

Writes ``OUT/tuned.toml`` (the first training scenario with the tuned gains, under the
tuning's ``[sensing]`` and ``[controller.estimator]``, every value resolved: a scenario
file that runs as it is; each gain also a ``--set``), ``OUT/tune.json`` (configuration,
gains, training and validation pass rates with Wilson intervals, convergence history,
the Pareto front), ``OUT/convergence.png``, ``OUT/pareto.csv`` and ``OUT/pareto.png``
(nominal RMS e1 against pass rate: the non-dominated candidates, a few validated on
fresh draws), ``OUT/validation/<scenario>.csv`` and ``failures_<scenario>.png`` (every
validation draw with its factors), and ``OUT/evaluations.csv`` (every evaluated
candidate: what ``--resume`` re-uses). Objective and method: :mod:`ehservo.study.tune`.

``ehservo tune --front-of DIR... --out OUT`` (no LAW) only draws the fronts saved by
earlier runs on one figure (``OUT/fronts.png``, ``fronts.csv``, ``fronts.json``); with a
LAW they are added to that run's ``pareto.png``.

Every run (training, validation, front) is on a rig of ``--sensing PROFILE`` (default
``rig``) with the estimator that fits the laws there; ``tuned.toml`` records both.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from pathlib import Path
from typing import Any

from ehservo.cli import codes
from ehservo.errors import ConfigError
from ehservo.outputs import write_files_atomically
from ehservo.study.compare import check_profile, parse_law
from ehservo.study.dask import dask_client, parse_dask_address
from ehservo.study.directories import output_directory
from ehservo.study.execution import add_execution_arguments, check_chunk_size, check_workers, interrupts_deferred
from ehservo.study.montecarlo import PAPER_UNCERTAINTY
from ehservo.study.rows import MAX_ROWS, parse_count, summary_json
from ehservo.study.tune import (
    DEFAULT_TUNE_SENSING,
    DEFAULT_VALIDATION_DRAWS,
    VALIDATION_SEED_OFFSET,
    TuneConfig,
    check_config,
    check_resume,
    tune,
)
from ehservo.study.tune_front import (
    DEFAULT_FRONT_DRAWS,
    DEFAULT_FRONT_POINTS,
    PARETO,
    check_fronts_comparable,
    front_points,
    load_front,
    pareto_csv,
    validate_front,
)
from ehservo.study.tune_results import Validation, gains_toml, tuned_sensing, validate
from ehservo.study.tune_space import parse_gain, parse_weights

NAME = "tune"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        NAME,
        help="optimise a law's gains for robustness under ±50 %% (differential evolution, validated on fresh draws)",
        description="Minimise w_failure*failure rate (claims, over scenarios x N draws; the same draws for every "
        "candidate) + w_rms*nominal RMS e1/40 um + w_effort*nominal u_rms/10 V with scipy's differential "
        "evolution, then validate the best gains on fresh draws (another seed).",
    )
    p.add_argument("law", nargs="?", default=None,
                   help="law choice as in 'ehservo compare' (smc+fuzzy, pid, stsmc+fuzzy-pi, ...); "
                   "omit it with --front-of to only draw saved fronts")
    p.add_argument("--scenarios", nargs="+", default=["paper-nominal", "paper-disturbance"], metavar="SCENARIO")
    p.add_argument("--draws", default="20", metavar="N", help="training draws per scenario (default 20; 0: nominal)")
    p.add_argument("--seed", type=int, default=2002, help="seed of the training draws and of DE (default 2002)")
    p.add_argument("--gain", action="append", default=[], metavar="KEY=LO:HI[:log]",
                   help="a gain and its bounds (KEY: K, smc.K or controller.smc.K); default: the laws' tunable")
    p.add_argument("--weights", default=None, metavar="failure=1,rms=0.1,effort=0", help="objective weights")
    p.add_argument("--maxiter", type=int, default=10, help="DE generations (default 10)")
    p.add_argument("--popsize", type=int, default=10, help="DE population multiplier (default 10: 10 x #gains)")
    p.add_argument("--tol", type=float, default=0.01, help="DE relative convergence tolerance (default 0.01)")
    p.add_argument("--validate", default=str(DEFAULT_VALIDATION_DRAWS), metavar="N",
                   help=f"fresh validation draws per scenario (default {DEFAULT_VALIDATION_DRAWS}; 0: skip)")
    p.add_argument("--validation-seed", type=int, default=None,
                   help=f"seed of the validation draws (default: --seed + {VALIDATION_SEED_OFFSET})")
    p.add_argument("--front-points", type=int, default=DEFAULT_FRONT_POINTS, metavar="K",
                   help=f"Pareto-front points validated on fresh draws, spread along the front (default "
                   f"{DEFAULT_FRONT_POINTS}; the tuned point keeps its --validate result)")
    p.add_argument("--front-validate", default=None, metavar="N",
                   help=f"fresh draws per scenario for each validated front point (default {DEFAULT_FRONT_DRAWS}, "
                   "at most --validate; 0: training front only)")
    p.add_argument("--front-of", nargs="+", default=[], metavar="DIR",
                   help="also draw the fronts saved in these 'ehservo tune --out' directories (put LAW first); "
                   "without LAW only draw them: OUT/fronts.png, fronts.csv")
    p.add_argument("--sensing", default=DEFAULT_TUNE_SENSING, metavar="PROFILE",
                   help="sensing profile of every run: ideal, rig, position-only or a profile .toml file "
                   f"(default {DEFAULT_TUNE_SENSING}); the estimator is the controller's if it fits, "
                   "else the laws' default")
    p.add_argument("--uncertainty", type=float, default=PAPER_UNCERTAINTY)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every scenario")
    p.add_argument("--resume", action="store_true", help="re-use OUT/evaluations.csv of an interrupted run")
    p.add_argument("--out", required=True, help="output directory")
    add_execution_arguments(p)
    p.set_defaults(func=run)


def _percent(rate: float, ci: Any) -> str:
    return f"{100 * rate:.2f} % (95 % CI {100 * ci[0]:.2f}-{100 * ci[1]:.2f} %)"


def _fronts(dirs: list[str]) -> list[dict[str, Any]]:
    """The saved fronts of ``--front-of``, labelled by law (and directory where a law appears twice)."""
    fronts = [load_front(d) for d in dirs]
    laws = [f["law"] for f in fronts]
    for f in fronts:
        if laws.count(f["law"]) > 1:
            f["label"] = f"{f['law']} ({f['directory']})"
    return fronts


def _draw_saved_fronts(args: argparse.Namespace) -> int:
    """``ehservo tune --front-of DIR... --out OUT`` without a law: one figure and one table of saved fronts."""
    for option, given in (("--gain", bool(args.gain)), ("--resume", args.resume)):
        if given:
            raise ConfigError(option, "only applies when tuning a law; name the law first")
    fronts = _fronts(args.front_of)
    check_fronts_comparable(fronts)
    with interrupts_deferred():  # a Ctrl-C halfway through importing matplotlib aborted the interpreter
        from ehservo.figures.pareto import plot_pareto
        from ehservo.figures.study import png_bytes
    with output_directory(args.out) as out:
        _write_saved_fronts(out, fronts, plot_pareto, png_bytes)
    return codes.OK


def _write_saved_fronts(out: Path, fronts: list[dict[str, Any]], plot_pareto: Any, png_bytes: Any) -> None:
    from ehservo import __version__

    seeds = {f["validation_seed"] for f in fronts}
    if len(seeds) > 1:
        print(f"{NAME}: note: the fronts were validated on different draws (seeds {sorted(map(str, seeds))})")
    rows = [p for f in fronts for p in f["points"]]
    sources = [{"directory": f["directory"], "law": f["law"], "configuration": f["configuration"],
                "validation_seed": f["validation_seed"]} for f in fronts]
    title = f"Pareto fronts under ±{100 * fronts[0]['uncertainty']:g} %: {', '.join(fronts[0]['scenarios'])}"
    write_files_atomically(out, {
        "fronts.csv": pareto_csv(rows),
        "fronts.json": summary_json({"version": __version__, "sources": sources, "points": rows}),
        "fronts.png": png_bytes(plot_pareto(fronts, title)),
    })
    for f in fronts:
        print(f"{NAME}: {f['label']}: {len(f['points'])} front points from {f['directory']}")
    print(f"{NAME}: wrote {out / 'fronts.png'}, fronts.csv and fronts.json")


def _print_limits(v: Validation) -> None:
    """One line per scenario: which claims the failing draws break, what fired, how failures spread over f_b."""
    for scenario, per in v.per_scenario.items():
        lim = per["limits"]
        if not lim["failed"]:
            continue
        claims = ", ".join(f"{k.removeprefix('pass_')} {n}" for k, n in lim["claims_failed"].items() if n)
        diags = ", ".join(f"{k} {d['failed']}" for k, d in lim["diagnostics"].items() if d["failed"])
        by = "; ".join(f"{name} " + "/".join(f"{100 * b['failed'] / b['runs']:.1f}" if b["runs"] else "-" for b in bins)
                       for name, bins in lim["by_factor"].items())
        print(f"  {scenario}: {lim['failed']} of {per['runs']} fail (claims broken: {claims or 'none'}; "
              f"not completed {lim['not_completed']}); diagnostics among them: {diags or 'none'}")
        print(f"    failure rate [%] per quarter of each factor's range (low -> high): {by}")


def run(args: argparse.Namespace) -> int:
    check_workers(args.workers)
    check_chunk_size(args.chunk_size, MAX_ROWS)
    if args.law is None:
        if not args.front_of:
            raise ConfigError("law", "name the law choice to tune (as in 'ehservo compare'), "
                              "or give --front-of DIR... to draw saved fronts")
        return _draw_saved_fronts(args)
    choice = parse_law(args.law, "law")
    config = TuneConfig(
        law=args.law, scenarios=tuple(args.scenarios), draws=parse_count(args.draws, "--draws", minimum=0),
        seed=args.seed, gains=tuple(parse_gain(g, choice) for g in args.gain), weights=parse_weights(args.weights),
        maxiter=args.maxiter, popsize=args.popsize, tol=args.tol, sets=tuple(args.set), uncertainty=args.uncertainty,
        sensing=check_profile(args.sensing, "--sensing"),
    )
    n_val = parse_count(args.validate, "--validate", minimum=0)
    n_front = (min(DEFAULT_FRONT_DRAWS, n_val) if args.front_validate is None
               else parse_count(args.front_validate, "--front-validate", minimum=0))
    if args.front_points < 0:
        raise ConfigError("--front-points", f"must be an integer >= 0, got {args.front_points}")
    val_seed = args.validation_seed if args.validation_seed is not None else config.seed + VALIDATION_SEED_OFFSET
    if (n_val or n_front) and val_seed == config.seed:
        raise ConfigError("--validation-seed", "must differ from --seed: validation needs fresh draws")
    others = _fronts(args.front_of)
    # the other fronts must be comparable with this one: checked before any simulation
    check_fronts_comparable([{"directory": "this run", "scenarios": list(config.scenarios),
                              "uncertainty": config.uncertainty, "sensing": config.sensing}, *others])
    if args.dask is not None:
        parse_dask_address(args.dask)
    # connect before the output directory is created; hold the one study lock of --out
    with dask_client(args.dask) if args.dask else contextlib.nullcontext() as client:
        if args.resume:
            check_resume(config, args.out)  # a damaged evaluations.csv: one line (before any compile), --out as it is
        check_config(config)  # a --set typo, an unrealisable --uncertainty, a law that does not compile: one line
        with output_directory(args.out, lock=True) as out:
            return _tune(args, config, choice, others, n_val, n_front, val_seed, out, client)


def _tune(args: argparse.Namespace, config: TuneConfig, choice: Any, others: list[dict[str, Any]], n_val: int,
          n_front: int, val_seed: int, out: Path, client: Any) -> int:
    print(f"{NAME}: {choice.name} (laws {'+'.join(choice.laws)}), gains "
          + ", ".join(g.text() for g in config.gains))
    sensing, estimator = tuned_sensing(config)
    print(f"{NAME}: sensing profile {sensing['profile']}, estimator {estimator['type']}")
    execution = {"workers": args.workers, "dask": client, "chunk_size": args.chunk_size,
                 "progress": not args.no_progress}
    t0 = time.perf_counter()
    result = tune(config, out_dir=out, resume=args.resume, **execution)
    t_train = time.perf_counter() - t0
    record = {**result.summary(), "wall_time_s": t_train}
    tr = record["training"]
    print(f"{NAME}: {len(result.history)} generations, {result.evaluations} candidates "
          f"({result.computed} simulated) in {t_train:.1f} s; {result.message}")
    print(f"{NAME}: best objective {result.objective:.4g}; training pass rate {100 * tr['pass_rate']:.1f} % "
          f"of {tr['draws_total']} (95 % CI {100 * tr['pass_rate_ci95'][0]:.1f}-{100 * tr['pass_rate_ci95'][1]:.1f} %),"
          f" nominal RMS e1 {tr['rms_e1'] * 1e6:.1f} um")
    comment = (f"ehservo tune {choice.name}: objective {result.objective:.6g}, seed {config.seed}, "
               f"sensing {sensing['profile']}, estimator {estimator['type']}")
    v: Validation | None = None
    if n_val:
        v = validate(config, result.gains, draws=n_val, seed=val_seed, out_dir=out, **execution)
        record["validation"] = v.summary()
        ci = record["validation"]["pass_rate_ci95"]
        comment += f"\nvalidation: pass rate {_percent(v.pass_rate, ci)} of {v.n_runs} fresh draws (seed {val_seed})"
        print(f"{NAME}: VALIDATION on {v.n_runs} fresh draws (seed {val_seed}): pass rate {_percent(v.pass_rate, ci)}")
        for scenario, per in v.per_scenario.items():
            print(f"  {scenario}: {_percent(per['pass_rate'], per['pass_rate_ci95'])} of {per['runs']}")
        _print_limits(v)
    validations = {}
    if n_front and args.front_points:
        validations = validate_front(result, points=args.front_points, draws=n_front, seed=val_seed, tuned=v,
                                     out_dir=out, **execution)
    rows = front_points(result, validations)
    record["pareto"] = {"validation_seed": val_seed, "draws_per_point": n_front, "points": rows}
    print(f"{NAME}: Pareto front (mean nominal RMS e1 vs training pass rate): {len(rows)} of "
          f"{len(result.candidates)} candidates")
    for row in rows:
        if row["validation"] is not None:
            val = row["validation"]
            by = ", ".join(f"{s} {r * 1e6:.1f}" for s, r in row["rms_e1_by_scenario"].items())
            gains = ", ".join(f"{k.rsplit('.', 1)[1]} {g:.4g}" for k, g in row["gains"].items())
            print(f"  {'tuned ' if row['tuned'] else 'front '} RMS e1 {row['rms_e1'] * 1e6:.1f} um ({by}); "
                  f"training {100 * row['train_pass_rate']:.1f} %, validated "
                  f"{_percent(val['pass_rate'], val['pass_rate_ci95'])} of {val['runs']}; {gains}")
    with interrupts_deferred():  # a Ctrl-C halfway through importing matplotlib aborted the interpreter
        from ehservo.figures.compare import plot_convergence
        from ehservo.figures.pareto import plot_pareto
        from ehservo.figures.study import plot_failure_vs_inputs, png_bytes
    from ehservo.study.tune_results import factor_names

    title = f"ehservo tune {choice.name}: Pareto front ({', '.join(config.scenarios)}; ±{100 * config.uncertainty:g} %)"
    fronts = [{"label": choice.name, "points": rows}, *others]
    cloud = [(e.rms_e1, 1.0 - e.failure_rate) for e in result.candidates]
    files: dict[str, str | bytes] = {
        "tuned.toml": gains_toml(config, result.gains, comment),
        "tune.json": summary_json(record),
        PARETO: pareto_csv(rows),
        "pareto.png": png_bytes(plot_pareto(fronts, title, cloud)),
    }
    if result.history:
        files["convergence.png"] = png_bytes(plot_convergence(result.history, f"ehservo tune {choice.name}"))
    if v is not None:
        per_file: dict[str, str | bytes] = {}
        for scenario, table in v.tables.items():
            stem = Path(scenario).stem
            per_file[f"{stem}.csv"] = table.csv_text()
            per_file[f"failures_{stem}.png"] = png_bytes(plot_failure_vs_inputs(table, factor_names()))
        write_files_atomically(out / "validation", per_file)
    write_files_atomically(out, files)
    for key, value in result.gains.items():
        print(f"  --set {key}={value!r}")
    print(f"{NAME}: wrote {out / 'tuned.toml'}, tune.json, pareto.csv, pareto.png and convergence.png"
          + (", validation/*.csv" if v is not None else ""))
    return codes.OK


__all__ = ["register", "run"]
