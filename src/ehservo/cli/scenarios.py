"""``ehservo scenarios``: list the built-in scenarios with their descriptions."""

from __future__ import annotations

import argparse
from typing import Any

from ehservo.cli import codes


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("scenarios", help="list the built-in scenarios",
                              description="List the built-in scenarios (names usable with 'ehservo run'). Your own "
                              "scenario is a TOML file: every table and key (unit, range, default) is in "
                              "docs/scenario-format.md.")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ehservo.scenario import builtin_descriptions

    desc = builtin_descriptions()
    width = max((len(n) for n in desc), default=0)
    for name, text in desc.items():
        print(f"{name.ljust(width)}  {text}")
    return codes.OK
