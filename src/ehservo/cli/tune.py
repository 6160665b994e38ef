"""``ehservo tune LAW``: robust gains by differential evolution over scenarios × Monte Carlo draws.

Writes ``OUT/tuned.toml`` (``[controller] laws`` + ``[controller.<law>]`` gains; a
loadable scenario file, each value also a ``--set``), ``OUT/tune.json`` (configuration,
gains, training and validation pass rates with Wilson intervals, convergence history),
``OUT/convergence.png`` and ``OUT/evaluations.csv`` (every evaluated candidate: what
``--resume`` re-uses). Objective and method: :mod:`ehservo.study.tune`.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from ehservo.cli import codes
from ehservo.errors import ConfigError
from ehservo.outputs import check_output_dir, write_files_atomically
from ehservo.study.compare import parse_law
from ehservo.study.execution import add_execution_arguments, check_chunk_size, check_workers
from ehservo.study.montecarlo import PAPER_UNCERTAINTY
from ehservo.study.runner import MAX_ROWS, parse_count, summary_json
from ehservo.study.tune import (
    DEFAULT_VALIDATION_DRAWS,
    VALIDATION_SEED_OFFSET,
    TuneConfig,
    gains_toml,
    parse_gain,
    parse_weights,
    tune,
    validate,
)

NAME = "tune"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        NAME,
        help="optimise a law's gains for robustness under ±50 %% (differential evolution, validated on fresh draws)",
        description="Minimise w_failure*failure rate (claims, over scenarios x N draws; the same draws for every "
        "candidate) + w_rms*nominal RMS e1/40 um + w_effort*nominal u_rms/10 V with scipy's differential "
        "evolution, then validate the best gains on fresh draws (another seed).",
    )
    p.add_argument("law", help="law choice as in 'ehservo compare' (smc+fuzzy, pid, super-twisting+fuzzy-pi, ...)")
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
    p.add_argument("--uncertainty", type=float, default=PAPER_UNCERTAINTY)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every scenario")
    p.add_argument("--resume", action="store_true", help="re-use OUT/evaluations.csv of an interrupted run")
    p.add_argument("--out", required=True, help="output directory")
    add_execution_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_workers(args.workers)
    check_chunk_size(args.chunk_size, MAX_ROWS)
    choice = parse_law(args.law, "law")
    config = TuneConfig(
        law=args.law, scenarios=tuple(args.scenarios), draws=parse_count(args.draws, "--draws", minimum=0),
        seed=args.seed, gains=tuple(parse_gain(g, choice) for g in args.gain), weights=parse_weights(args.weights),
        maxiter=args.maxiter, popsize=args.popsize, tol=args.tol, sets=tuple(args.set), uncertainty=args.uncertainty,
    )
    n_val = parse_count(args.validate, "--validate", minimum=0)
    val_seed = args.validation_seed if args.validation_seed is not None else config.seed + VALIDATION_SEED_OFFSET
    if n_val and val_seed == config.seed:
        raise ConfigError("--validation-seed", "must differ from --seed: validation needs fresh draws")
    out = check_output_dir(args.out)
    print(f"{NAME}: {choice.name} (laws {'+'.join(choice.laws)}), gains "
          + ", ".join(g.text() for g in config.gains))
    t0 = time.perf_counter()
    result = tune(config, out_dir=out, resume=args.resume, workers=args.workers, dask=args.dask,
                  chunk_size=args.chunk_size, progress=not args.no_progress)
    t_train = time.perf_counter() - t0
    record = {**result.summary(), "wall_time_s": t_train}
    tr = record["training"]
    print(f"{NAME}: {len(result.history)} generations, {result.evaluations} candidates "
          f"({result.computed} simulated) in {t_train:.1f} s; {result.message}")
    print(f"{NAME}: best objective {result.objective:.4g}; training pass rate {100 * tr['pass_rate']:.1f} % "
          f"of {tr['draws_total']} (95 % CI {100 * tr['pass_rate_ci95'][0]:.1f}-{100 * tr['pass_rate_ci95'][1]:.1f} %),"
          f" nominal RMS e1 {tr['rms_e1'] * 1e6:.1f} um")
    comment = f"ehservo tune {choice.name}: objective {result.objective:.6g}, seed {config.seed}"
    if n_val:
        v = validate(config, result.gains, draws=n_val, seed=val_seed, out_dir=out, workers=args.workers,
                     dask=args.dask, chunk_size=args.chunk_size, progress=not args.no_progress)
        record["validation"] = v.summary()
        lo, hi = record["validation"]["pass_rate_ci95"]
        comment += f"\nvalidation: pass rate {100 * v.pass_rate:.2f} % (95 % CI {100 * lo:.2f}-{100 * hi:.2f} %) " \
                   f"of {v.n_runs} fresh draws (seed {val_seed})"
        print(f"{NAME}: VALIDATION on {v.n_runs} fresh draws (seed {val_seed}): pass rate {100 * v.pass_rate:.2f} % "
              f"(95 % CI {100 * lo:.2f}-{100 * hi:.2f} %)")
    from ehservo.figures.compare import plot_convergence
    from ehservo.figures.study import png_bytes

    files: dict[str, str | bytes] = {
        "tuned.toml": gains_toml(config, result.gains, comment),
        "tune.json": summary_json(record),
    }
    if result.history:
        files["convergence.png"] = png_bytes(plot_convergence(result.history, f"ehservo tune {choice.name}"))
    write_files_atomically(out, files)
    for key, value in result.gains.items():
        print(f"  --set {key}={value!r}")
    print(f"{NAME}: wrote {out / 'tuned.toml'}, tune.json and convergence.png")
    return codes.OK


__all__ = ["register", "run"]
