"""Generate docs/scenario-format.md (every table and key of a scenario file) from the field metadata.

    python tools/scenario_format.py           # rewrite docs/scenario-format.md
    python tools/scenario_format.py --check   # exit 1 if the committed file differs from a fresh one

Every number a scenario takes is a :func:`ehservo.config.param` field of a frozen dataclass
(unit, range, default, source, description): the laws' ``Config`` classes, the plant
models' parameter sets, the estimators, the sensing channels, the references and the
disturbances. This script walks the registries (so a new law or reference type appears by
itself) and writes one Markdown table per table of the file, with the rows
``ehservo params`` and ``ehservo laws NAME`` print. ``tests/integration/test_first_contact.py``
fails when the committed file is stale.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "scenario-format.md"
HEADER = ("key", "unit", "range", "default", "source", "description")


def _cell(text: str) -> str:
    text = str(text).replace("|", "\\|").replace("\n", " ")
    return text if text.strip() else "–"


def _md_table(rows: Iterable[Sequence[str]], header: Sequence[str] = HEADER) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return [*out, ""]


def _builtin(registry: Any) -> list[tuple[str, Any]]:
    """The registry's built-in parts (a user's or a test's registered part is not documented here)."""
    return [(n, obj) for n, obj in registry.items() if getattr(obj, "__module__", "").startswith("ehservo.")]


def _rows(config_cls: type, prefix: str) -> list[list[str]]:
    from ehservo.cli.laws import key_rows

    return [[f"`{r[0]}`", *r[1:]] for r in key_rows(config_cls, prefix)]


def _first_line(doc: str | None) -> str:
    from ehservo.cli.laws import first_line

    return first_line(doc).replace("``", "`")


def _section_scenario() -> list[str]:
    return [
        "## `[scenario]`", "",
        *_md_table([["`scenario.name`", "-", "a string", "the file's stem", "ehservo",
                     "the name printed by every command and recorded in run.json"],
                    ["`scenario.description`", "-", "a string", "''", "ehservo", "one line shown by "
                     "`ehservo scenarios`"]]),
    ]


def _section_sim() -> list[str]:
    from ehservo.sim.engine import SimConfig

    return ["## `[sim]` — numerics", "", *_md_table(_rows(SimConfig, "sim"))]


def _plant_rows(model: Any, prefix: str) -> list[list[str]]:
    from ehservo.cli.laws import default_text

    params = model.Params.default()
    rows = []
    for symbol in params.symbols():
        info = params.field_info(symbol)
        rows.append([f"`{prefix}.{symbol}`", info.unit, info.range_text(), default_text(params[symbol]),
                     info.source, info.doc])
    return rows


def _section_plant() -> list[str]:
    from ehservo.plant.base import PLANTS

    names = [n for n, _ in _builtin(PLANTS)]
    lines = [
        "## `[plant]` — the simulated plant", "",
        "The plant that is simulated. `plant.<symbol>` overrides one parameter of the model's set "
        "(the defaults below are each model's default set, its data file where it has one).", "",
        *_md_table([
            ["`plant.model`", "-", "one of " + ", ".join(repr(n) for n in names) + ", or 'pkg.mod:Class'",
             "'symmetric'", "ehservo", "the plant model (ehservo.plant)"],
            ["`plant.file`", "-", "a parameter-set TOML file, relative to the scenario file", "(none)", "ehservo",
             "the parameter set to start from"],
        ]),
    ]
    for name, model in _builtin(PLANTS):
        lines += [f"### plant model `{name}`", "", _first_line(model.__doc__), "",
                  *_md_table(_plant_rows(model, "plant"))]
    return lines


def _section_design() -> list[str]:
    return [
        "## `[design]` — the model the controller was designed on", "",
        "The same symbols as `[plant]`, as `design.<symbol>`, with the same units, ranges and defaults. By "
        "default the design model is the scenario's *nominal* set (the plant's model and file, without the "
        "`plant.*` overrides) plus the `design.*` overrides; with `design.follows_plant = true` it is the "
        "simulated plant (plus `design.*`).", "",
        *_md_table([
            ["`design.model`", "-", "a plant model name or 'pkg.mod:Class'", "the plant's model", "ehservo",
             "the design model"],
            ["`design.file`", "-", "a parameter-set TOML file", "the plant's file (same model)", "ehservo",
             "the design parameter set to start from"],
            ["`design.follows_plant`", "-", "true or false", "false", "ehservo",
             "design on the simulated plant (re-designed for every plant of a study)"],
            ["`design.<symbol>`", "as `plant.<symbol>`", "as `plant.<symbol>`", "the nominal value", "ehservo",
             "one design parameter"],
        ]),
    ]


def _section_sensing() -> list[str]:
    from ehservo.sensing.chain import CHANNEL_TABLES, DEFAULT_PROFILE, profile_names

    lines = [
        "## `[sensing]` — the rig's measurement chain", "",
        "A profile gives every channel's values; the keys of the table override them. The defaults below "
        "are the fields' own (an ideal channel); a profile's values are printed by "
        "`ehservo params --scenario S` (docs/sensing.md).", "",
        *_md_table([
            ["`sensing.profile`", "-", "one of " + ", ".join(repr(p) for p in profile_names())
             + ", or a .toml file with a [sensing] table", repr(DEFAULT_PROFILE), "docs/sensing.md",
             "the measurement chain to start from"],
            ["`sensing.seed`", "-", "an integer in [0, 2^63 - 1]", "0", "ehservo", "seed of the measurement noise"],
            ["`sensing.delay`", "-", "0 or 1", "0", "docs/sensing.md", "samples of computation delay"],
        ]),
    ]
    for table, cls in CHANNEL_TABLES.items():
        lines += [f"### `[sensing.{table}]`", "", *_md_table(_rows(cls, f"sensing.{table}"))]
    return lines


def _section_controller() -> list[str]:
    from ehservo.control import COMPOSITES, LAWS
    from ehservo.control.composite import DEFAULT_TYPE, SamplingConfig
    from ehservo.control.sensor import DEFAULT_ESTIMATOR
    from ehservo.estimators.base import ESTIMATORS, QUANTITIES

    lines = [
        "## `[controller]`", "",
        "The laws whose outputs add, their sample time, one table per law and the estimator. Tables of "
        "registered laws that are not in use are validated and kept, but do not act (a `--set` of one is a "
        "warning). `ehservo laws NAME` prints the same rows.", "",
        *_md_table([
            ["`controller.type`", "-", "one of " + ", ".join(repr(c) for c in COMPOSITES), repr(DEFAULT_TYPE),
             "ehservo", "a built-in composite: " + "; ".join(f"{k} = {' + '.join(v)}" for k, v in COMPOSITES.items())],
            ["`controller.laws`", "-", "a list of law names or import paths 'pkg.mod:Class'", "(from type)",
             "ehservo", "the laws whose outputs add, in order (instead of type)"],
            *_rows(SamplingConfig, "controller"),
        ]),
    ]
    for name, law in _builtin(LAWS):
        needs = ", ".join(q for q in QUANTITIES if q in law.needs) or "nothing (open loop)"
        lines += [f"### `[controller.{name}]`", "", f"{_first_line(law.__doc__)} Needs from the estimator: {needs}.",
                  "", *_md_table(_rows(law.Config, f"controller.{name}"))]
    lines += [
        "### `[controller.estimator]`", "",
        "What turns the rig's measurements into the states the laws read (docs/estimators.md). "
        "`controller.estimator.type` is one of " + ", ".join(f"`{n}`" for n, _ in _builtin(ESTIMATORS))
        + f" or 'pkg.mod:Class' (default `{DEFAULT_ESTIMATOR}`, or the law's own observer); the other keys are "
        "the chosen estimator's:", "",
    ]
    for name, est in _builtin(ESTIMATORS):
        rows = _rows(est.Config, "controller.estimator")
        lines += [f"#### estimator `{name}`", "", _first_line(est.__doc__), ""]
        lines += _md_table(rows) if rows else ["No keys.", ""]
    return lines


def _section_reference() -> list[str]:
    from ehservo.inputs.reference import REFERENCES, Move, SCurveMove

    lines = [
        "## `[reference]` — the desired trajectory", "",
        "Required when a law in use reads the plant (a closed loop); an open-loop scenario needs none. "
        "`reference.type` chooses one of the types below; the other keys are that type's (**required** keys "
        "are marked). Switching the type with `--set reference.type=...` drops the previous type's keys.", "",
    ]
    for name, cls in _builtin(REFERENCES):
        required = set(getattr(cls, "_required", ()))
        rows = _rows(cls, "reference")
        for r in rows:
            if r[0].strip("`").split(".")[-1] in required:
                r[0] += " **required**"
        lines += [f"### `type = \"{name}\"`", "", _first_line(cls.__doc__), ""]
        if name == "sequence":
            lines += ["`reference.x0` is the start position; `[[reference.moves]]` is an array of tables, each a "
                      "polynomial move (`shape = \"quintic\"` or `\"septic\"`) or a jerk-limited one "
                      "(`shape = \"scurve\"`):", ""]
            lines += _md_table([r for r in rows if r[0].startswith("`reference.x0`")])
            lines += ["Polynomial move:", "", *_md_table(_rows(Move, "reference.moves[i]"))]
            lines += ["Jerk-limited move (`shape = \"scurve\"`):", "",
                      *_md_table(_rows(SCurveMove, "reference.moves[i]"))]
            continue
        lines += _md_table(rows) if rows else ["No keys.", ""]
    return lines


def _section_disturbance() -> list[str]:
    from ehservo.inputs.disturbance import DISTURBANCES

    lines = [
        "## `[disturbance]` — the external force", "",
        "Optional (default `type = \"none\"`). `disturbance.type` chooses one of the types below.", "",
    ]
    for name, cls in _builtin(DISTURBANCES):
        lines += [f"### `type = \"{name}\"`", "", _first_line(cls.__doc__), ""]
        if name == "sum":
            lines += ["`[[disturbance.parts]]`: an array of tables, each a force profile of one of the other "
                      "types (with its own `type`).", ""]
            continue
        rows = _rows(cls, "disturbance")
        lines += _md_table(rows) if rows else ["No keys.", ""]
    return lines


def render() -> str:
    """The whole of docs/scenario-format.md."""
    from ehservo.scenario import TABLES

    lines = [
        "# Scenario file format",
        "",
        "<!-- generated by tools/scenario_format.py from the field metadata: do not edit by hand; "
        "run `python tools/scenario_format.py` -->",
        "",
        "A scenario is one TOML file (or a built-in name, `ehservo scenarios`) with the tables "
        + ", ".join(f"`[{t}]`" for t in TABLES)
        + ". Every table is optional except `[reference]` in a closed loop; an unknown table or key is an "
        "error naming the closest valid one. Every key can be given on the command line as "
        "`--set table.key=value` (a TOML value; a bare word is a string). Relative file paths are relative "
        "to the scenario file. Ranges are inclusive `[ ]` or exclusive `( )`; units are SI. `plant.*` is "
        "always the simulated plant and `design.*` the model the controller was designed on.",
        "",
        "Example (an excerpt of the built-in `paper-nominal`):",
        "",
        "```toml",
        "[scenario]",
        'name = "my-run"',
        "[sim]",
        "t_end = 2.5",
        "h = 1e-4",
        "[controller]",
        'type = "smc+fuzzy"',
        "Ts = 1e-3",
        "[controller.smc]",
        "K = 3500.0",
        "[reference]",
        'type = "sequence"',
        "x0 = 0.0",
        "[[reference.moves]]",
        "to = 0.05",
        "start = 0.0",
        "duration = 0.5",
        "[[reference.moves]]",
        "to = 0.0",
        "start = 1.5",
        "duration = 0.5",
        "```",
        "",
    ]
    for section in (_section_scenario, _section_sim, _section_plant, _section_design, _section_sensing,
                    _section_controller, _section_reference, _section_disturbance):
        lines += section()
    while lines and not lines[-1]:
        lines.pop()
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if docs/scenario-format.md is stale")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        current = OUT.read_text(encoding="utf-8") if OUT.exists() else ""
        if current != text:
            print(f"{OUT.relative_to(ROOT)} is stale: run python tools/scenario_format.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text, encoding="utf-8")
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
