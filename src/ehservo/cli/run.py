"""``ehservo run SCENARIO --out DIR``: simulate one scenario, write its signals, metrics and diagnostics.

Prints the scenario's design rule (what ``plant.*`` and ``design.*`` mean), the run's
status, each diagnostic on its own line (``warning: ...`` / ``info: ...``) and a one-line
metric summary; writes ``signals.csv`` (or ``signals.parquet`` with ``--signals parquet``)
and ``run.json`` (resolved configuration, status, the run's report: metrics with units,
windows, diagnostics) into ``DIR``, and with ``--plot`` a scope figure ``response.png``;
all of them together or none.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from ehservo._signals import interrupts_deferred
from ehservo.cli import codes
from ehservo.display import length
from ehservo.errors import ConfigError
from ehservo.sim.result import SIGNAL_FORMATS

#: most logged values `run` writes: ~24 bytes each in signals.csv (17 significant digits),
#: so about 0.5 GB of CSV and 160 MB of log in memory (the engine's own limit is for memory only)
MAX_CSV_VALUES = 20_000_000
CSV_BYTES_PER_VALUE = 24

EPILOG = f"""\
exit status:
  {codes.OK}    the run completed (diagnostics are printed; warnings do not fail the run)
  {codes.FAILED}    the run diverged: signals.csv and run.json are still written (up to the
       failure) and the message says when and in which state
  {codes.USAGE}    bad input (scenario, --set, --out): one line names it; nothing is written
  {codes.WARNINGS}    the run completed with warning diagnostics, under --strict (e.g. a reference
       outside the stroke: warned about before the run, the piston stops at the end stop)
  {codes.INTERRUPTED}  interrupted (Ctrl-C or SIGTERM); nothing is written
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "run",
        help="run one scenario and write signals.csv and run.json",
        description="Simulate one scenario and write signals.csv and run.json (configuration, status, metrics, "
        "diagnostics) into --out.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="built-in scenario name (see 'ehservo scenarios') or a scenario TOML file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override a scenario key, e.g. plant.m=30 (the simulated plant only), design.m=30 (the controller's "
        "design model only), controller.smc.K=3000; repeatable",
    )
    p.add_argument("--signals", choices=SIGNAL_FORMATS, default="csv",
                   help="format of the signal table: csv (17 significant digits, exact; default) or parquet "
                   "(needs pyarrow: pip install 'ehservo[parquet]'; ~5x smaller, exact doubles)")
    p.add_argument("--plot", nargs="*", metavar="SIGNAL", default=None,
                   help="also write response.png, a scope figure: x_ref and x, then u by default, or one panel per "
                   "SIGNAL named (e.g. --plot x u_sw u_fb S)")
    p.add_argument("--strict", action="store_true",
                   help=f"exit with status {codes.WARNINGS} if the run has warning diagnostics; a --set of a key "
                   f"of a law not in use is an error (exit {codes.USAGE}) instead of a warning")
    p.set_defaults(func=run)


def metric_line(report: dict[str, Any]) -> str:
    """One line of the report's metrics: RMS e1, max |e1|, steady state (last rest: mean; worst: max), the range of u.

    The names are the registered metrics' (``rms_e1``, ``max_abs_e1``, ``ss_mean_abs_e1``,
    ``ss_max_abs_e1``), the same numbers ``compare``, the studies and the README show.
    """
    m = report.get("metrics", {})
    if report.get("loop") == "open":
        parts = ["open loop (no tracking metrics)"]
    else:
        parts = []
        if "rms_e1" in m:
            parts.append(f"RMS e1 {length(float(m['rms_e1']))}")
            parts.append(f"max|e1| {length(float(m['max_abs_e1']))}")
        if "ss_mean_abs_e1" in m:
            parts.append(f"steady state mean |e1| {length(float(m['ss_mean_abs_e1']))} (last rest), "
                         f"worst {length(float(m['ss_max_abs_e1']))}")
        else:
            parts.append("steady state: no rest window")
    if "u_range" in report:
        lo, hi = report["u_range"]
        parts.append(f"u in [{float(lo):.3g}, {float(hi):.3g}] V")
    return "metrics: " + ", ".join(parts)


def scope_png(result: Any, signals: list[str]) -> bytes:
    """The scope figure of ``ehservo.plot`` as PNG bytes."""
    with interrupts_deferred():  # importing matplotlib must not stop halfway
        from ehservo.figures.common import figure_png, plot_result

    return figure_png(plot_result(result, *signals, title=f"{result.scenario.name}: {result.message}"))


def check_log_size(prepared: Any) -> None:
    """Refuse a run whose signals.csv would be unreasonably large (ConfigError naming the size)."""
    rows, cols = prepared.n_rows, len(prepared.columns)
    values = rows * cols
    if values > MAX_CSV_VALUES:
        size = values * CSV_BYTES_PER_VALUE / 1e9
        raise ConfigError(
            "sim.log_every",
            f"the run would log {rows:,} rows x {cols} signals = {values:,} values (a signals.csv of about "
            f"{size:.1f} GB and {values * 8 / 1e9:.1f} GB in memory); `run` writes at most {MAX_CSV_VALUES:,} "
            "values: log less often (sim.log_every = a multiple of the steps per sample) or shorten sim.t_end",
        )


def stroke_warning(sc: Any, prepared: Any) -> str | None:
    """One line if the reference leaves the plant's stroke (the piston will sit at an end stop), else None."""
    lim = sc.plant_model.operating_limits(sc.plant)
    x_ref = prepared.ref[:, 0]
    outside = (x_ref > lim.x_max) | (x_ref < lim.x_min)
    if not outside.any():
        return None
    k = int(np.argmax(outside))
    hi, lo = float(x_ref.max()), float(x_ref.min())
    extreme = hi if hi - lim.x_max >= lim.x_min - lo else lo
    return (
        f"reference: x_ref leaves the stroke ({length(lim.x_min)}, {length(lim.x_max)}) of the plant at "
        f"t = {k * sc.controller.Ts:.6g} s and reaches {length(extreme)}: the piston will stop at an end stop "
        f"(a warning; --strict makes it exit status {codes.WARNINGS})"
    )


def run(args: argparse.Namespace) -> int:
    from ehservo.analysis.diagnostics import WARNING
    from ehservo.analysis.report import summary
    from ehservo.outputs import write_files_atomically
    from ehservo.scenario import load_scenario
    from ehservo.sim.engine import build_result, prepare, run_prepared, simulate
    from ehservo.study.directories import output_directory

    # the scenario and its combination with the numerics are validated first (cheap: a bad
    # --set creates nothing), the output directory next, before any simulation (a bad
    # --out costs one line, not a run)
    sc = load_scenario(args.scenario, args.set, strict=args.strict)
    with interrupts_deferred():  # compiling or loading the kernel: a Ctrl-C inside numba's callbacks was lost
        # sim.method = radau, bdf, lsoda: scipy's solver between the samples (simulate), no compiled loop
        prepared = prepare(sc, reference_solver=sc.sim.variable_step)
    check_log_size(prepared)
    logged = [name for name, _ in prepared.columns]
    for name in args.plot or ():
        if name not in logged:  # before the run: a typo costs one line, not a run
            raise ConfigError("--plot", f"the run logs no signal {name!r}; it logs: {', '.join(logged)}")
    warning = stroke_warning(sc, prepared)
    with output_directory(args.out, key="--out") as out:
        print(sc.design_rule())
        if warning is not None:
            print(f"ehservo: warning: {warning}", file=sys.stderr)
        result = simulate(sc) if sc.sim.variable_step else build_result(run_prepared(prepared), prepared, sc)
        report = summary(result, result.scenario.context())
        files = result.files(report, signals=args.signals)
        if args.plot is not None:
            files["response.png"] = scope_png(result, args.plot)
        write_files_atomically(out, files)
    print(f"{sc.name}: {result.message}; wrote {', '.join(str(out / name) for name in files)}")
    for d in report["diagnostics"]:
        print(f"{d['severity']}: {d['message']}")
    print(metric_line(report))
    if not result.ok:
        print(f"ehservo: {result.message}", file=sys.stderr)
        return codes.FAILED
    if args.strict and any(d["severity"] == WARNING for d in report["diagnostics"]):
        return codes.WARNINGS
    return codes.OK
