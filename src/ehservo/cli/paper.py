"""``ehservo paper``: reproduce the paper (4 runs, Figs. 2-12, claims.json and claims.md).

Exit status (:mod:`ehservo.cli.codes`): 0 if every claim holds, 1 if some claim fails
(the files are written either way), 2 for bad input (nothing written), 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
from typing import Any

from ehservo.cli import codes

DEFAULT_OUT = "paper-output"  # the same as ehservo.analysis.paper.DEFAULT_OUT (not imported: --help stays light)


def register(subparsers: Any) -> None:
    """Add ``ehservo paper [--out DIR] [--set KEY=VALUE ...] [--quiet]``."""
    p = subparsers.add_parser(
        "paper",
        help="reproduce the paper: 4 runs, Figs. 2-12, claims.json/claims.md",
        description="Run paper-nominal and paper-disturbance with SMC and SMC+FB, draw the paper's figures and "
        "judge its claims. Exit status 1 if a claim fails (the files are written either way), 2 for bad input.",
    )
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT!r})")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override applied to both scenarios, e.g. plant.omega_v=376.99 (not controller.type)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Reproduce, print one line per claim and where the files went; the exit code says whether all claims hold."""
    from ehservo.analysis.paper import reproduce
    from ehservo.figures.paper import PAPER_FIGURES

    report = reproduce(args.out, args.set or [], progress=not args.quiet, figures=PAPER_FIGURES)
    for c in report["claims"]:
        print(f"claim {c['id']:<3} {'pass' if c['pass'] else 'FAIL'}  {c['summary']}")
    print(f"wrote {len(report['files'])} files into {report['out_dir']} in {report['total_s']:.1f} s")
    return codes.OK if report["all_pass"] else codes.FAILED
