"""``ehservo identify DATA.csv [...] --model M --fit a,b,c --out DIR``: fit plant parameters to measured data.

Each DATA file is one experiment: columns ``t`` [s], ``u`` [V] (the valve voltage the rig
received) and ``x`` [m], optionally ``p_A``, ``p_B`` or ``p_L`` [Pa]; bracketed units in
the header are ignored, so the ``signals.csv`` of ``ehservo run`` is accepted as it is.
The plant model is simulated on the recorded voltage and the ``--fit`` parameters are
adjusted by least squares (``ehservo.analysis.identify``). Writes into DIR:

- ``fitted.toml``: a ``[plant]`` table with the fitted values (for a scenario file; each
  line also works as ``--set plant.<key>=<value>``), 95 % intervals in comments;
- ``params.toml``: the complete parameter set with the fitted values (``plant.file``);
- ``report.json``: estimates, intervals, correlations, reduced χ², residual RMS per signal,
  warnings and the settings;
- ``fit-<experiment>.png`` and ``fit-<experiment>.csv``: measured vs simulated, residuals.

See ``docs/single-rod-and-identification.md`` for the experiments that identify what.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from typing import Any

from ehservo.cli import codes
from ehservo.errors import ConfigError

EPILOG = f"""\
example (a round trip without a rig):
  ehservo run ident-chirp --out d1 --set plant.beta_e=1.3e9
  ehservo run ident-steps --out d2 --set plant.beta_e=1.3e9
  ehservo identify d1/signals.csv d2/signals.csv --model single-rod --fit beta_e,Q_N,f_90 \\
      --add-noise --initial-pressure model --out fit1

exit status:
  {codes.OK}    the fit converged (warnings, e.g. a parameter that is not identifiable, are printed)
  {codes.FAILED}    the optimiser stopped without converging (the files are still written)
  {codes.USAGE}    bad input (a file, column, parameter, --set, --out): one line names it; nothing is written
  {codes.WARNINGS}    the fit converged with warnings, under --strict
  {codes.INTERRUPTED}  interrupted (Ctrl-C); nothing is written
"""

STALE = ("fit-*.png", "fit-*.csv")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "identify",
        help="fit plant parameters to measured data (least squares on the simulated plant)",
        description="Fit chosen plant parameters to measured experiments (CSV: t, u, x and optionally p_A/p_B or "
        "p_L) by simulating the plant on the recorded valve voltage; report estimates with 95 % intervals, "
        "correlations and identifiability warnings, and write the fitted parameters as TOML.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("data", nargs="+", metavar="DATA.csv", help="measured experiments (one CSV file each)")
    p.add_argument("--model", default="single-rod", help="plant model: single-rod (default), symmetric, or an "
                   "import path 'pkg.mod:Class'")
    p.add_argument("--fit", required=True, metavar="SYM,SYM,...",
                   help="parameters to fit, e.g. Q_N,f_90,beta_e,F_c,sigma_2 (see 'ehservo params')")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--set", action="append", default=[], metavar="plant.SYM=VALUE",
                   help="a plant parameter held at a value (or, for a fitted one, its start value); repeatable")
    p.add_argument("--params", metavar="FILE", help="a parameter-set TOML file to start from (default: the "
                   "model's defaults)")
    p.add_argument("--noise", default="", metavar="SIG=STD,...",
                   help="sensor noise (one standard deviation) per signal the residuals are scaled by; default "
                   "x=1e-6 (m), p_A=p_B=p_L=5e3 (Pa)")
    p.add_argument("--signals", metavar="SIG,...", help="signals to fit (default: x and the measured pressures)")
    p.add_argument("--column", action="append", default=[], metavar="SIG=COLUMN",
                   help="take a signal from another column, e.g. x=x_meas; repeatable")
    p.add_argument("--offsets", default="", metavar="SIG,...",
                   help="signals whose constant sensor offset is estimated per experiment (default: none)")
    p.add_argument("--no-x0", action="store_true", help="do not estimate the initial position (start exactly at "
                   "the first position sample)")
    p.add_argument("--initial-pressure", choices=("measured", "model"), default="measured",
                   help="start at the first measured chamber pressures and estimate their shifts (default), or "
                   "use the model's rule (exact for data the model generated)")
    p.add_argument("--bounds", action="append", default=[], metavar="SYM=LO:HI",
                   help="narrower bounds for a fitted parameter (default: its range); repeatable")
    p.add_argument("--h", type=float, default=None, metavar="S",
                   help="largest integration step of the replay [s] (default 1e-5; the step divides the sample time)")
    p.add_argument("--method", default="rk4", help="integration method of the replay (default rk4)")
    p.add_argument("--max-nfev", type=int, default=None, metavar="N", help="at most N optimiser evaluations")
    p.add_argument("--starts", type=int, default=1, metavar="N",
                   help="fit from N start points (the given one and N-1 spread over the ranges) and keep the lowest "
                   "chi2 (default 1; a fit that fails the chi2 test tries 4 more on its own)")
    p.add_argument("--add-noise", action="store_true",
                   help="add Gaussian noise of the --noise levels to the data first (synthetic round trips)")
    p.add_argument("--seed", type=int, default=0, help="seed of --add-noise and of the spread --starts (default 0)")
    p.add_argument("--strict", action="store_true",
                   help=f"exit with status {codes.WARNINGS} if the fit has warnings (e.g. not identifiable)")
    p.set_defaults(func=run)


def _pairs(items: list[str], option: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        for part in (p.strip() for p in item.split(",")):
            if not part:
                continue
            if "=" not in part:
                raise ConfigError(option, f"expected NAME=VALUE, got {part!r}")
            k, v = (s.strip() for s in part.split("=", 1))
            if not k or not v:
                raise ConfigError(option, f"expected NAME=VALUE, got {part!r}")
            out[k] = v
    return out


def _number(text: str, option: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(option, f"{name}: {text!r} is not a number") from None


def _list(text: str | None) -> list[str]:
    return [s.strip() for s in (text or "").split(",") if s.strip()]


def _sets(items: list[str]) -> dict[str, Any]:
    from ehservo.config.fields import parse_override

    out: dict[str, Any] = {}
    for text in items:
        key, value = parse_override(text)
        if not key.startswith("plant.") or key.count(".") != 1:
            raise ConfigError("--set", f"{key}: identify takes plant parameters only, as plant.<symbol>=<value>")
        name = key.split(".", 1)[1]
        if name in ("model", "file"):
            raise ConfigError("--set", f"{key}: use --model and --params")
        out[name] = value
    return out


def _bounds(items: list[str]) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    for sym, text in _pairs(items, "--bounds").items():
        if ":" not in text:
            raise ConfigError("--bounds", f"{sym}: expected LO:HI, got {text!r}")
        lo, hi = text.split(":", 1)
        out[sym] = (_number(lo, "--bounds", sym), _number(hi, "--bounds", sym))
    return out


def safe_name(name: str) -> str:
    """An experiment name usable in a file name."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "experiment"


def run(args: argparse.Namespace) -> int:
    from ehservo.analysis import identify as ident
    from ehservo.outputs import write_files_atomically
    from ehservo.study.directories import output_directory
    from ehservo.study.execution import interrupts_deferred

    fit = _list(args.fit)
    noise = {k: _number(v, "--noise", k) for k, v in _pairs([args.noise], "--noise").items()}
    columns = _pairs(args.column, "--column")
    experiments = [ident.read_experiment(path, columns, key="DATA") for path in args.data]
    experiments = [dataclasses.replace(e, name=safe_name(e.name)) for e in experiments]
    if args.add_noise:
        experiments = ident.add_noise(experiments, {**ident.DEFAULT_NOISE, **noise}, seed=args.seed)
    if args.max_nfev is not None and args.max_nfev < 1:
        raise ConfigError("--max-nfev", f"must be a positive integer, got {args.max_nfev}")
    if not 1 <= args.starts <= 100:
        raise ConfigError("--starts", f"must be an integer in [1, 100], got {args.starts}")
    if args.h is not None and not (1e-8 <= args.h <= 1e-2):
        raise ConfigError("--h", f"must be within [1e-8, 1e-2] s, got {args.h:g}")
    problem = ident.Problem(
        args.model, experiments, fit, sets=_sets(args.set), param_file=args.params, noise=noise,
        signals=_list(args.signals) or None, h=args.h, method=args.method, offsets=_list(args.offsets),
        estimate_x0=not args.no_x0, bounds=_bounds(args.bounds), initial_pressure=args.initial_pressure,
    )
    with interrupts_deferred():  # a Ctrl-C halfway through importing matplotlib aborted the interpreter
        from ehservo.figures.identify import fit_pngs
    # created only now that the inputs are valid, and removed again if the fit fails or is interrupted
    with output_directory(args.out, key="--out") as out:
        for e in problem.experiments:
            print(f"{e.name}: {e.n} samples at {e.Ts * 1e3:.6g} ms from {e.source}; fitting "
                  f"{', '.join(problem.signals[e.name])}")
        print(f"fitting {', '.join(fit)} of plant model {args.model!r} (--model) ...", flush=True)
        result = ident.identify(problem, max_nfev=args.max_nfev, starts=args.starts, seed=args.seed)
        files: dict[str, str | bytes] = {
            "fitted.toml": result.fitted_toml(),
            "params.toml": result.params_toml(),
            "report.json": json.dumps(result.report(), indent=2) + "\n",
        }
        for t in result.traces:
            files[f"fit-{t.name}.csv"] = result.traces_csv(t)
        files.update(fit_pngs(result))
        write_files_atomically(out, files, key="--out", stale_patterns=STALE)
    print(result.table())
    print(f"reduced chi2 {result.s2:.4g} ({result.n_residuals} residuals, {result.dof} degrees of freedom); "
          f"{result.nfev} optimiser evaluations, {problem.n_evaluations} replays of each experiment in all; "
          f"{result.message}")
    mis = result.settings["misfit"]
    print(f"misfit tests: chi2 p = {mis['chi2_p_high']:.3g} (small: residuals above the noise), residual whiteness "
          f"(Ljung-Box, corrected) p = {mis['p_min_corrected']:.3g}; the initial state re-linearised "
          f"{result.settings['relinearisations']} time(s) at the estimate")
    if len(result.settings["starts"]["runs"]) > 1:
        print(result.settings["starts"]["summary"])
    for name, rms in result.signal_rms.items():
        print(f"  {name}: RMS residual " + ", ".join(f"{s} {v:.3g} ({v / problem.noise[s]:.3g} sigma)"
                                                   for s, v in rms.items()))
    for w in result.warnings:
        print(f"warning: {w}")
    print("as --set: " + " ".join(result.set_lines()))
    print(f"wrote {', '.join(sorted(files))} into {out}")
    if not result.success:
        print(f"ehservo: the fit did not converge: {result.message}", file=sys.stderr)
        return codes.FAILED
    if args.strict and result.warnings:
        return codes.WARNINGS
    return codes.OK
