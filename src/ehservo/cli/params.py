"""``ehservo params``: the simulated plant and the controller's design model, side by side.

One row per parameter symbol: the plant value (``plant.<symbol>``), the design value
(``design.<symbol>``), unit, allowed range and source, with rows where the two differ
marked ``*``. Without ``--scenario`` the plant model's defaults are shown; ``--file``
starts the plant (and, as always, the nominal design) from a parameter file. The
scenario's measurement chain (``sensing.*``, docs/sensing.md) follows: every key with its
value, unit and range, and the sources of the profile's figures.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ehservo.cli import codes

COLUMNS = ("symbol", "plant", "design", "unit", "range", "source")
DIFFERS = "*"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "params",
        help="print plant and design parameters side by side (value, unit, range, source)",
        description="Print every parameter of the simulated plant (plant.*) and of the model the controller is "
        "designed on (design.*), with unit, range and source; '*' marks rows where they differ.",
    )
    p.add_argument("--scenario", help="a built-in scenario name or scenario file (default: the model defaults)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. plant.m=48 or design.m=48; repeatable")
    p.add_argument("--file", help="a parameter-set TOML file for the plant (and the nominal design)")
    p.set_defaults(func=run)


def _value(params: Any, symbol: str) -> tuple[bool, Any]:
    """(present, value) of ``symbol`` in a parameter set (another model may not have it)."""
    if symbol in params.symbols():
        return True, params[symbol]
    return False, None


def _text(present: bool, value: Any) -> str:
    if not present:
        return "-"
    return value if isinstance(value, str) else f"{value:.6g}"


def rows(sc: Any) -> list[dict[str, str]]:
    """One row per symbol of the plant and design parameter sets (plant's symbols first)."""
    symbols = list(sc.plant.symbols())
    symbols += [s for s in sc.design.symbols() if s not in symbols]
    out = []
    for s in symbols:
        in_plant, pv = _value(sc.plant, s)
        in_design, dv = _value(sc.design, s)
        owner = sc.plant if in_plant else sc.design
        info = owner.field_info(s)
        out.append(
            {
                "mark": DIFFERS if (in_plant != in_design or pv != dv) else "",
                "symbol": s,
                "plant": _text(in_plant, pv),
                "design": _text(in_design, dv),
                "unit": info.unit,
                "range": info.range_text(),
                "source": info.source,
                "doc": info.doc,
            }
        )
    return out


def format_rows(table: Sequence[dict[str, str]]) -> list[str]:
    width = {c: max(len(c), *(len(r[c]) for r in table)) for c in COLUMNS}
    lines = ["  " + "  ".join(c.ljust(width[c]) for c in COLUMNS) + "  description"]
    for r in table:
        lines.append(f"{r['mark'] or ' '} " + "  ".join(r[c].ljust(width[c]) for c in COLUMNS) + "  " + r["doc"])
    return lines


def run(args: argparse.Namespace) -> int:
    from ehservo.config.fields import parse_override
    from ehservo.errors import ConfigError
    from ehservo.scenario import Scenario, check_unused_keys, load_scenario

    overrides: dict[str, Any] = {}
    if args.file is not None and not args.file.strip():
        raise ConfigError("--file", "must name a parameter-set TOML file, got ''")
    if args.file:
        # relative to the working directory, whatever the scenario file's location
        path = Path(args.file)
        overrides["plant.file"] = str(path if path.is_absolute() else path.absolute())
    overrides.update(parse_override(s) for s in args.set)
    base = load_scenario(args.scenario) if args.scenario else Scenario.from_table({}, "<defaults>")
    sc = base.with_overrides(overrides)
    check_unused_keys(sc, overrides)  # a key of a law not in use: one warning line
    design_how = "follows the plant" if sc.design_follows_plant else "nominal"
    print(f"scenario: {sc.name if args.scenario else '(none: plant model defaults)'}; plant model "
          f"{sc.plant_model.name!r}, design model {sc.design_model.name!r} ({design_how})")
    print(sc.design_rule())
    print(f"keys: plant.<symbol> = simulated plant, design.<symbol> = controller design model; "
          f"{DIFFERS} = plant and design differ")
    for line in format_rows(rows(sc)):
        print(line)
    for line in sensing_lines(sc):
        print(line)
    return codes.OK


def sensing_lines(sc: Any) -> list[str]:
    """The measurement chain: one line per ``sensing.*`` key, then the profile's sources."""
    from ehservo.config.fields import fields_of
    from ehservo.sensing.chain import CHANNEL_TABLES, profile_names, profile_sources

    se = sc.sensing
    lines = ["", se.describe(), f"  sensing.profile = {se.profile!r} (shipped: {', '.join(profile_names())})",
             f"  sensing.seed = {se.seed}", f"  sensing.delay = {se.delay} (samples of computation delay, 0 or 1)"]
    table = []
    for name, cls in CHANNEL_TABLES.items():
        cfg = getattr(se, name)
        for info in fields_of(cls):
            value = getattr(cfg, info.name)
            shown = (str(value).lower() if isinstance(value, bool)
                     else value if isinstance(value, str) else f"{value:.6g}")
            table.append([f"sensing.{name}.{info.key}", shown,
                          info.unit, info.range_text(), info.doc])
    width = [max(len(str(r[i])) for r in table) for i in range(4)]
    lines += ["  " + "  ".join(str(r[i]).ljust(width[i]) for i in range(4)) + "  " + r[4] for r in table]
    if se.profile in profile_names():
        lines.append(f"sources of profile {se.profile!r}:")
        lines += [f"  {k}: {v}" for k, v in profile_sources(se.profile).items()]
    return lines
