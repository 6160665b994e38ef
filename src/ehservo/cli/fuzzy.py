"""``ehservo fuzzy show|surface|table|convert``: inspect, draw the map of, tabulate and convert fuzzy systems.

A SYSTEM is ``paper`` (the paper's fuzzy PI, the default), a MATLAB ``.fis`` file or a
``.toml`` file in ehservo's form; ``--scenario`` takes the system (and, for ``table``,
the scalings N_e1, N_e2, N_du) of a scenario's ``[controller.fuzzy-pi]`` instead.

* ``show``: operators, every input's and the output's sets, the rules (and, for two
  inputs, the rule table), the system's name and SHA-256 (what ``run.json`` records);
* ``surface --out map.png``: the input-output map as a PNG (``--sets sets.png`` also
  draws the membership functions);
* ``table --n N --out t.csv|t.json``: the N × N lookup table in physical units (e1 [m],
  e2 [m/s] -> N_du·Δu [V]; ``--normalised`` for the system's own units), and the
  interpolation error of that N against the exact map; layouts in docs/fuzzy.md;
* ``convert IN OUT``: ``.fis`` <-> ``.toml`` (``paper`` as IN exports the paper's system).
"""

from __future__ import annotations

import argparse
import io
import math
from pathlib import Path
from typing import Any

from ehservo.cli import codes

#: default breakpoints per axis of ``fuzzy table``
DEFAULT_TABLE_N = 17
#: default grid points per axis of ``fuzzy surface``
DEFAULT_SURFACE_N = 41
MAX_SURFACE_N = 401
FORMATS = ("csv", "json")
_SYSTEM_HELP = "'paper' (default), a MATLAB .fis file or an ehservo .toml fuzzy system"


def _source_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("system", nargs="?", default=None, help=_SYSTEM_HELP)
    p.add_argument("--scenario", help="take the system (and scalings) from this scenario's [controller.fuzzy-pi]")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of --scenario, e.g. controller.fuzzy-pi.N_e1=2000; repeatable")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "fuzzy",
        help="fuzzy systems (paper, .fis, .toml): show | surface (a PNG of the map) | table | convert",
        description="Fuzzy systems: 'paper' (the paper's fuzzy PI), MATLAB .fis files and ehservo's .toml form.",
    )
    sub = p.add_subparsers(dest="fuzzy_command", required=True, metavar="SUBCOMMAND")

    s = sub.add_parser("show", help="print the sets, the rules, the operators and the system's hash",
                       description="Print the system's operators, sets and rules, its name and SHA-256.")
    _source_args(s)
    s.set_defaults(func=run_show)

    s = sub.add_parser("surface", help="write the input-output map as a PNG figure",
                       description="Write the map of a two-input system as a PNG (normalised inputs).")
    _source_args(s)
    s.add_argument("--out", required=True, metavar="FILE.png", help="the PNG file to write")
    s.add_argument("--n", type=int, default=DEFAULT_SURFACE_N,
                   help=f"grid points per axis, 2..{MAX_SURFACE_N} (default {DEFAULT_SURFACE_N})")
    s.add_argument("--kind", choices=("surface", "contour"), default="surface", help="3-D surface or contour map")
    s.add_argument("--sets", metavar="FILE.png", help="also write the membership functions as a PNG")
    s.set_defaults(func=run_surface)

    from ehservo.fuzzy.lookup import MAX_TABLE_N, MIN_TABLE_N

    s = sub.add_parser(
        "table", help="write the N x N lookup table (CSV or JSON) in physical units",
        description="Write the N x N lookup table of a two-input system: breakpoints e1 [m] (rows) and e2 [m/s] "
        "(columns), entries N_du*du [V] (the fuzzy PI's increment of u_fb), and print its interpolation error "
        "against the exact map. CSV: empty corner, first row the e2 breakpoints, first column the e1 breakpoints. "
        "JSON: row_breakpoints, column_breakpoints, table, units, scalings.",
    )
    _source_args(s)
    s.add_argument("--n", type=int, default=DEFAULT_TABLE_N,
                   help=f"breakpoints per axis, {MIN_TABLE_N}..{MAX_TABLE_N} (default {DEFAULT_TABLE_N})")
    s.add_argument("--out", required=True, metavar="FILE", help="the table file (.csv or .json)")
    s.add_argument("--format", choices=FORMATS, help="csv or json (default: from the --out suffix)")
    s.add_argument("--N-e1", dest="N_e1", type=float, help="position-error scaling [1/m] (default: paper or "
                   "--scenario)")
    s.add_argument("--N-e2", dest="N_e2", type=float, help="velocity-error scaling [s/m]")
    s.add_argument("--N-du", dest="N_du", type=float, help="output-increment scaling [V]")
    s.add_argument("--normalised", action="store_true",
                   help="tabulate in the system's own units (no scalings)")
    s.set_defaults(func=run_table)

    s = sub.add_parser("convert", help="convert a fuzzy system between .fis and .toml",
                       description="Convert IN (paper, .fis or .toml) to OUT (.fis or .toml, by suffix).")
    s.add_argument("input", metavar="IN", help=_SYSTEM_HELP)
    s.add_argument("output", metavar="OUT", help="the file to write (.fis or .toml)")
    s.set_defaults(func=run_convert)


# ----------------------------------------------------------------------------- sources


def _source(args: argparse.Namespace, key: str = "SYSTEM") -> tuple[Any, Any]:
    """(named system, FuzzyPIConfig or None) from SYSTEM or --scenario."""
    from ehservo.errors import ConfigError
    from ehservo.fuzzy.toml_form import PAPER, load_system

    if args.scenario is not None:
        if args.system is not None:
            raise ConfigError("--scenario", "give a SYSTEM or --scenario, not both")
        from ehservo.scenario import load_scenario

        sc = load_scenario(args.scenario, args.set)
        cfg = sc.controller.law("fuzzy-pi")
        if cfg is None:
            raise ConfigError("--scenario", f"scenario {sc.name!r} does not run the fuzzy PI (controller type "
                              f"{sc.controller.type!r}); set controller.type=smc+fuzzy or give a SYSTEM")
        return cfg.named_system(), cfg
    if args.set:
        raise ConfigError("--set", "--set applies to --scenario")
    return load_system(args.system or PAPER, key), None


def _output_file(path: str, key: str, suffixes: tuple[str, ...] = ()) -> Path:
    from ehservo.errors import ConfigError
    from ehservo.outputs import check_output_dir

    target = Path(path)
    if path == "" or target.name == "":
        raise ConfigError(key, f"must name a file, got {path!r}")
    if suffixes and target.suffix.lower() not in suffixes:
        raise ConfigError(key, f"must end in {' or '.join(suffixes)}, got {path!r}")
    check_output_dir(target.parent, key=key)
    if target.is_dir():
        raise ConfigError(key, f"{path} is a directory; give the file to write")
    return target


def _write(target: Path, data: bytes, key: str) -> None:
    from ehservo.outputs import atomic_write_bytes

    atomic_write_bytes(target, data, key=key)


# ----------------------------------------------------------------------------- show


def _g(x: float) -> str:
    return f"{x:.6g}"


def _mf_text(mf: Any) -> str:
    from ehservo.fuzzy.toml_form import _TYPE_OF, mf_fields

    kind = _TYPE_OF.get(type(mf), type(mf).__name__)
    return f"{kind:<15}" + " ".join(f"{k}={_g(v)}" for k, v in mf_fields(mf).items())


def _sugeno_term(coef: tuple[float, ...], inputs: Any) -> str:
    if len(coef) == 1:
        return f"{'constant':<15}{_g(coef[0])}"
    terms = " ".join(f"{'+' if a >= 0 else '-'} {_g(abs(a))}·{v.name}" for a, v in zip(coef, inputs))
    return f"{'linear':<15}{_g(coef[-1])} {terms}"


def show_lines(named: Any) -> list[str]:
    """The text of ``fuzzy show``."""
    s = named.system
    none_fires = (f", no rule fires -> {_g(s.default)}" if s.default is not None else
                  ", no rule fires -> the output universe midpoint")
    if named.is_sugeno:
        lines = [
            f"system {named.name!r}: Sugeno of order {s.order}, {s.n_inputs} inputs, {len(s.rule_list)} rules",
            f"  sha256 {named.sha256}",
            f"  AND {s.and_op}, OR {s.or_op}, output {s.defuzz}"
            + (" (weighted average" + none_fires + ")" if s.defuzz == "wtaver" else " (weighted sum)"),
        ]
    else:
        lines = [
            f"system {named.name!r}: Mamdani, {s.n_inputs} inputs, {len(s.rule_list)} rules",
            f"  sha256 {named.sha256}",
            f"  AND {s.and_op}, OR {s.or_op}, implication {s.implication}, aggregation {s.aggregation}, "
            f"defuzzification {s.defuzz}" + none_fires,
        ]
    for i, var in enumerate(s.input_list, 1):
        lines.append(f"input {i} {var.name} on [{_g(var.lo)}, {_g(var.hi)}] (inputs are clipped to it)")
        width = max(len(t) for t in var.terms)
        lines += [f"  {t:<{width}}  {_mf_text(mf)}" for t, mf in var.terms.items()]
    out = s.output
    width = max(len(t) for t in out.terms)
    if named.is_sugeno:
        lines.append(f"output {out.name}, range [{_g(out.lo)}, {_g(out.hi)}] (rule output functions)")
        lines += [f"  {t:<{width}}  {_sugeno_term(c, s.input_list)}" for t, c in out.terms.items()]
    else:
        lines.append(f"output {out.name} on [{_g(out.lo)}, {_g(out.hi)}] (sets truncated to it)")
        lines += [f"  {t:<{width}}  {_mf_text(mf)}" for t, mf in out.terms.items()]
    lines.append("rules:")
    n = len(s.rule_list)
    for k, rule in enumerate(s.rule_list, 1):
        ante = f" {rule.connective.upper()} ".join(
            f"{v} is {'NOT ' if v in rule.negated else ''}{t}" for v, t in rule.antecedent.items())
        w = "" if rule.weight == 1.0 else f" (weight {_g(rule.weight)})"
        lines.append(f"  {k:>{len(str(n))}}. IF {ante} THEN {s.output.name} is {rule.consequent}{w}")
    lines += _rule_table(s)
    return lines


def _rule_table(s: Any) -> list[str]:
    """The rule table of a two-input system whose rules are all full, unweighted and distinct."""
    if s.n_inputs != 2:
        return []
    a, b = s.input_list
    cells: dict[tuple[str, str], str] = {}
    for rule in s.rule_list:
        if len(rule.antecedent) != 2 or rule.weight != 1.0 or rule.negated or rule.connective != "and":
            return []
        key = (rule.antecedent[a.name], rule.antecedent[b.name])
        if key in cells:
            return []
        cells[key] = rule.consequent
    rows = [[f"{a.name} \\ {b.name}", *b.term_names]]
    rows += [[ta, *(cells.get((ta, tb), "-") for tb in b.term_names)] for ta in a.term_names]
    width = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    return ["rule table:"] + ["  " + "  ".join(x.rjust(w) for x, w in zip(r, width)) for r in rows]


def run_show(args: argparse.Namespace) -> int:
    named, _ = _source(args)
    print("\n".join(show_lines(named)))
    return codes.OK


# ----------------------------------------------------------------------------- surface


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=150)
    return buf.getvalue()


def run_surface(args: argparse.Namespace) -> int:
    from ehservo.errors import ConfigError
    from ehservo.fuzzy.plotting import plot_membership, plot_surface

    if not 2 <= args.n <= MAX_SURFACE_N:
        raise ConfigError("--n", f"must be an integer in [2, {MAX_SURFACE_N}], got {args.n}")
    named, _ = _source(args)
    if named.system.n_inputs != 2:
        raise ConfigError("SYSTEM", f"a surface needs a system with 2 inputs, {named.name!r} has "
                          f"{named.system.n_inputs}")
    target = _output_file(args.out, "--out", (".png",))
    sets = _output_file(args.sets, "--sets", (".png",)) if args.sets else None
    fig = plot_surface(named.system, args.n, kind=args.kind)
    fig.suptitle(f"fuzzy system {named.name!r}", fontsize=9)
    _write(target, _png(fig), "--out")
    print(f"wrote {target} ({args.kind} of {named.name!r} on a {args.n}x{args.n} grid)")
    if sets is not None:
        _write(sets, _png(plot_membership(named.system)), "--sets")
        print(f"wrote {sets} (membership functions of {named.name!r})")
    return codes.OK


# ----------------------------------------------------------------------------- table


def _scalings(args: argparse.Namespace, cfg: Any) -> Any:
    from ehservo.control.fuzzy_pi import FuzzyPIConfig
    from ehservo.errors import ConfigError
    from ehservo.fuzzy.lookup import Scalings

    given = {k: getattr(args, k) for k in ("N_e1", "N_e2", "N_du") if getattr(args, k) is not None}
    if args.normalised:
        if given:
            raise ConfigError("--normalised", "tabulates without scalings; do not give --N-e1/--N-e2/--N-du")
        return None
    base = cfg if cfg is not None else FuzzyPIConfig
    values = {k: given.get(k, getattr(base, k)) for k in ("N_e1", "N_e2", "N_du")}
    for k, v in values.items():
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"--{k.replace('_', '-')}", f"must be a finite number in (0, inf), got {v!r}")
    return Scalings(**values)


def run_table(args: argparse.Namespace) -> int:
    from ehservo.errors import ConfigError
    from ehservo.fuzzy.lookup import ERROR_GRID_N, MAX_TABLE_N, MIN_TABLE_N, interpolation_error, lookup_table

    if not MIN_TABLE_N <= args.n <= MAX_TABLE_N:
        raise ConfigError("--n", f"must be an integer in [{MIN_TABLE_N}, {MAX_TABLE_N}], got {args.n}")
    named, cfg = _source(args)
    if named.system.n_inputs != 2:
        raise ConfigError("SYSTEM", f"a 2-D lookup table needs a system with 2 inputs, {named.name!r} has "
                          f"{named.system.n_inputs}")
    scal = _scalings(args, cfg)
    fmt = args.format or Path(args.out).suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError("--format", f"give --format csv or json, or an --out file ending in .csv or .json; got "
                          f"{args.out!r}")
    target = _output_file(args.out, "--out")
    tab = lookup_table(named, args.n, scal)
    text = tab.csv_text() if fmt == "csv" else tab.json_text()
    err_max, err_rms = interpolation_error(named.system, args.n)
    _write(target, text.encode("utf-8"), "--out")
    r, c = tab.row_breakpoints, tab.column_breakpoints
    u = tab.units
    print(f"wrote {target} ({fmt}: {args.n}x{args.n} table of {named.name!r}; rows {tab.row_input} "
          f"[{_g(r[0])}, {_g(r[-1])}] {u['row_breakpoints']}, columns {tab.column_input} [{_g(c[0])}, {_g(c[-1])}] "
          f"{u['column_breakpoints']}, entries {u['table']})")
    if scal is not None:
        print(f"scalings: N_e1 = {_g(scal.N_e1)} 1/m, N_e2 = {_g(scal.N_e2)} s/m, N_du = {_g(scal.N_du)} V")
    k = 1.0 if scal is None else scal.N_du
    unit = "" if scal is None else " V"
    print(f"bilinear interpolation error against the exact map ({ERROR_GRID_N} x {ERROR_GRID_N} grid): "
          f"max {_g(err_max * k)}{unit}, "
          f"RMS {_g(err_rms * k)}{unit}" + ("" if scal is None else
                                             f" (normalised: max {_g(err_max)}, RMS {_g(err_rms)})"))
    return codes.OK


# ----------------------------------------------------------------------------- convert


def run_convert(args: argparse.Namespace) -> int:
    from ehservo.fuzzy.fis import write_fis
    from ehservo.fuzzy.toml_form import dumps, load_system

    target = _output_file(args.output, "OUT", (".fis", ".toml"))
    named = load_system(args.input, "IN")
    text = write_fis(named) if target.suffix.lower() == ".fis" else dumps(named)
    _write(target, text.encode("utf-8"), "OUT")
    print(f"wrote {target} (system {named.name!r}, sha256 {named.sha256[:16]}…)")
    return codes.OK


def run(args: argparse.Namespace) -> int:  # pragma: no cover - argparse requires a subcommand
    return codes.USAGE
