"""``ehservo laws [NAME]``: the registered control laws, or one law's configuration keys.

``ehservo laws`` lists every registered law (name, logged signals, state size,
description) and the built-in composites (``controller.type``). ``ehservo laws NAME``
(a registered name or an import path ``pkg.mod:Class``) lists the law's keys
``controller.<law>.<key>`` with unit, allowed range, default, source and description,
then what it needs from the estimator and the controller's own keys. ``ehservo laws
--estimators`` lists the estimators (what each reads and provides, and its keys
``controller.estimator.<key>``); ``ehservo laws NAME`` with an estimator's name describes it.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from ehservo.cli import codes

KEY_COLUMNS = ("key", "unit", "range", "default", "source", "description")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "laws",
        help="list the registered control laws, or one law's configuration keys",
        description="Without NAME: list the registered control laws and the built-in composites. With NAME: "
        "list the law's keys controller.<law>.<key> (unit, range, default, source, description), the sensor keys "
        "and controller.Ts/type/laws.",
    )
    p.add_argument("name", nargs="?", help="a registered law or estimator name, or an import path "
                   "'package.module:Class'")
    p.add_argument("--estimators", action="store_true",
                   help="list the estimators (controller.estimator.type): what they read, provide, and their keys")
    p.set_defaults(func=run)


def first_line(doc: str | None) -> str:
    """The first line of a docstring ('' if none)."""
    return (doc or "").strip().splitlines()[0] if (doc or "").strip() else ""


def default_text(value: Any) -> str:
    """A default value as a scenario file writes it (``true``, ``'text'``, ``3500``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _table(rows: Sequence[Sequence[str]], header: Sequence[str]) -> list[str]:
    """Left-aligned columns; the last column is not padded."""
    width = [max(len(header[j]), *(len(r[j]) for r in rows)) if rows else len(header[j])
             for j in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(width[j]) if j < len(cells) - 1 else c for j, c in enumerate(cells)).rstrip()

    return [line(header), *(line(r) for r in rows)]


def key_rows(config_cls: type, prefix: str) -> list[list[str]]:
    """One row per key of a param dataclass: key, unit, range, default, source, description.

    What ``ehservo laws NAME`` prints, and tools/scenario_format.py writes into
    docs/scenario-format.md.
    """
    from ehservo.config.fields import fields_of

    return [[f"{prefix}.{i.key}", i.unit, i.range_text(), default_text(i.default), i.source, i.doc]
            for i in fields_of(config_cls)]


_first_line, _default_text, _key_rows = first_line, default_text, key_rows


def list_laws() -> list[str]:
    from ehservo.control import COMPOSITES, LAWS

    rows = []
    for name, law in LAWS.items():
        signals = ", ".join(s.name for s in law.signals) or "-"
        rows.append([name, signals, str(law.n_state), _first_line(law.__doc__)])
    lines = ["registered control laws (controller.laws = [...]; details: ehservo laws NAME):"]
    lines += ["  " + s for s in _table(rows, ("name", "signals", "states", "description"))]
    lines.append("built-in composites (controller.type; the laws' outputs add):")
    lines += ["  " + s for s in _table([[n, " + ".join(laws)] for n, laws in COMPOSITES.items()],
                                       ("type", "laws"))]
    return lines


def describe_law(name: str) -> list[str]:
    from ehservo.control import COMPOSITES, law_class
    from ehservo.control.composite import DEFAULT_TYPE, SamplingConfig
    from ehservo.estimators.base import ESTIMATORS, PASS_THROUGH, QUANTITIES

    law = law_class(name, "laws")
    prefix = f"controller.{law.name}"
    lines = [f"law {law.name!r}: {_first_line(law.__doc__)}", f"state size: {law.n_state}"]
    signals = [[s.name, s.unit, s.doc] for s in law.signals]
    lines.append("logged signals:" if signals else "logged signals: none")
    if signals:
        lines += ["  " + s for s in _table(signals, ("signal", "unit", "description"))]
    lines.append(f"keys ([{prefix}]):")
    lines += ["  " + s for s in _table(_key_rows(law.Config, prefix), KEY_COLUMNS)]
    lines.append(f"needs (from the estimator): {', '.join(q for q in QUANTITIES if q in law.needs) or 'nothing'}")
    measured = [q for q in PASS_THROUGH if q in law.needs]
    if measured:
        lines.append(f"reads as measured (sensing.pressure.mode = 'chambers'): {', '.join(measured)}")
    lines.append("estimator ([controller.estimator], type = ...): " + ", ".join(ESTIMATORS.names())
                 + " (ehservo laws --estimators lists their keys)")
    lines.append("controller keys ([controller]):")
    ctrl = _key_rows(SamplingConfig, "controller")
    ctrl.append(["controller.type", "-", "one of " + ", ".join(repr(c) for c in COMPOSITES),
                 repr(DEFAULT_TYPE), "ehservo", "a built-in composite of laws"])
    ctrl.append(["controller.laws", "-", "a list of law names or import paths 'pkg.mod:Class'", "(from type)",
                 "ehservo", "the laws whose outputs add, in order (instead of type)"])
    lines += ["  " + s for s in _table(ctrl, KEY_COLUMNS)]
    return lines


def describe_estimators(names: Sequence[str] | None = None) -> list[str]:
    from ehservo.estimators.base import CHANNELS, ESTIMATORS, QUANTITIES, estimator_class

    lines = ["estimators (controller.estimator.type = NAME; docs/estimators.md):"]
    for name in names or ESTIMATORS.names():
        est = estimator_class(name, "laws")
        cfg = est.Config()
        provides = est.provides(cfg, frozenset(CHANNELS))
        lines.append(f"  {est.name}: {_first_line(est.__doc__)}")
        lines.append(f"    reads (measured): {', '.join(c for c in CHANNELS if c in est.needs) or 'nothing'}; "
                     f"provides with every channel measured: {', '.join(q for q in QUANTITIES if q in provides)}")
        rows = _key_rows(est.Config, "controller.estimator")
        if rows:
            lines += ["    " + s for s in _table(rows, KEY_COLUMNS)]
    return lines


def run(args: argparse.Namespace) -> int:
    from ehservo.estimators.base import ESTIMATORS

    if args.estimators:
        lines = describe_estimators([args.name] if args.name else None)
    elif args.name and args.name in ESTIMATORS.names():
        lines = describe_estimators([args.name])
    else:
        lines = describe_law(args.name) if args.name else list_laws()
    for line in lines:
        print(line)
    return codes.OK
