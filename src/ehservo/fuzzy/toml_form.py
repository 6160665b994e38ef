"""ehservo's own text form of a fuzzy system (TOML), its canonical hash, and loading by name.

A :class:`NamedSystem` is a :class:`~ehservo.fuzzy.system.MamdaniSystem` with the name a
file gives it (MATLAB's ``Name=``) and the OR method a ``.fis`` file declares (kept for
the round trip; the engine has no OR rules). Its **canonical text** is :func:`dumps` —
deterministic, every number in shortest round-trip form — and :attr:`NamedSystem.sha256`
hashes it, so a ``.fis`` file and its ``.toml`` conversion have the same hash, which is
what a run records as the fuzzy system it used.

The form (``ehservo fuzzy convert paper paper.toml`` writes this one)::

    [system]
    name = "paper"
    and_op = "min"            # "min" | "product"
    or_op = "max"             # "max" | "probor" (recorded only)
    implication = "min"       # "min" | "product"
    aggregation = "max"       # "max" | "sum" (bounded sum min(1, Σ))
    defuzz = "centroid"       # "centroid" | "bisector" | "mom"
    # default = 0.0           # output when no rule fires (default: universe midpoint)

    [[inputs]]
    name = "E"
    universe = [-1.0, 1.0]

    [inputs.terms]
    N = { type = "left-shoulder", a = -1.0, b = 1.0 }
    P = { type = "right-shoulder", a = -1.0, b = 1.0 }

    [output]
    name = "du"
    universe = [-1.0, 1.0]

    [output.terms]
    NB = { type = "triangle", a = -1.6666666666666667, b = -1.0, c = -0.33333333333333337 }

    [[rules]]
    if = { E = "N", CE = "N" }
    then = "PB"
    weight = 1.0              # optional

A term's ``type`` names its class (:data:`MF_TYPES`) and the other keys are the class's
fields. Reading is strict: unknown keys (with the closest valid one), missing keys,
wrong types and invalid shapes are :class:`~ehservo.errors.ConfigError` naming the file
and the dotted path of the entry (``inputs[0].terms.N.b``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import re
from collections.abc import Mapping
from typing import Any

from ehservo.config.fields import closest
from ehservo.config.files import load_toml, show_path
from ehservo.errors import ConfigError
from ehservo.fuzzy.membership import (
    Bell,
    Gaussian,
    Gaussian2,
    LeftShoulder,
    MembershipFunction,
    PiShape,
    RightShoulder,
    Sigmoid,
    Singleton,
    SShape,
    Trapezoid,
    Triangle,
    ZShape,
)
from ehservo.fuzzy.rules import Rule
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.variables import LinguisticVariable

#: The name of the built-in system (the paper's fuzzy PI, :func:`ehservo.fuzzy.paper_fuzzy_pi`).
PAPER = "paper"
#: OR methods a file may declare (recorded: rules are AND-connected in the engine).
OR_METHODS = ("max", "probor")
#: File suffixes :func:`load_system` reads.
SUFFIXES = (".fis", ".toml")

#: TOML ``type`` of each membership-function class; the other keys are its fields.
MF_TYPES: dict[str, type[MembershipFunction]] = {
    "triangle": Triangle,
    "trapezoid": Trapezoid,
    "left-shoulder": LeftShoulder,
    "right-shoulder": RightShoulder,
    "singleton": Singleton,
    "gaussian": Gaussian,
    "gaussian2": Gaussian2,
    "bell": Bell,
    "sigmoid": Sigmoid,
    "z-shape": ZShape,
    "s-shape": SShape,
    "pi-shape": PiShape,
}
_TYPE_OF = {cls: name for name, cls in MF_TYPES.items()}

_SYSTEM_KEYS = ("name", "and_op", "or_op", "implication", "aggregation", "defuzz", "default")
_TOP_KEYS = ("system", "inputs", "output", "rules")
_VAR_KEYS = ("name", "universe", "terms")
_RULE_KEYS = ("if", "then", "weight")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


@dataclasses.dataclass(frozen=True)
class NamedSystem:
    """A Mamdani system with the name its file gives it.

    Attributes
    ----------
    name:
        The system's name (``Name=`` of a ``.fis`` file, ``system.name`` of the TOML form).
    system:
        The system itself.
    or_op:
        The OR method a ``.fis`` file declares (``"max"`` or ``"probor"``); the engine
        has no OR-connected rules, so it only matters for writing the file back.
    """

    name: str
    system: MamdaniSystem
    or_op: str = "max"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or not self.name.isprintable():
            raise ConfigError("fuzzy.name", f"must be a non-empty printable string, got {self.name!r}")
        if not isinstance(self.system, MamdaniSystem):
            raise ConfigError("fuzzy.system", f"must be a MamdaniSystem, got {self.system!r}")
        if self.or_op not in OR_METHODS:
            raise ConfigError("fuzzy.or_op", f"must be one of {', '.join(map(repr, OR_METHODS))}, got {self.or_op!r}")

    @functools.cached_property
    def canonical_text(self) -> str:
        """The TOML form (:func:`dumps`): deterministic, numbers round-trip exact."""
        return dumps(self)

    @functools.cached_property
    def sha256(self) -> str:
        """SHA-256 (hex) of :attr:`canonical_text`: the system's identity in run records."""
        return hashlib.sha256(self.canonical_text.encode("utf-8")).hexdigest()


@functools.lru_cache(maxsize=1)
def paper_system() -> NamedSystem:
    """The paper's fuzzy PI (:func:`ehservo.fuzzy.paper_fuzzy_pi`) named ``"paper"``."""
    from ehservo.fuzzy.paper import paper_fuzzy_pi

    return NamedSystem(PAPER, paper_fuzzy_pi())


def load_system(spec: str | os.PathLike[str], key: str) -> NamedSystem:
    """The system ``"paper"`` or the one in a ``.fis`` / ``.toml`` file (by suffix).

    Parameters
    ----------
    spec:
        ``"paper"`` or a file path ending in ``.fis`` or ``.toml``.
    key:
        The option or configuration key that named it (every error names it).
    """
    text = os.fspath(spec)
    if text == PAPER:
        return paper_system()
    suffix = os.path.splitext(text)[1].lower()
    if suffix == ".fis":
        from ehservo.fuzzy.fis import read_fis

        return read_fis(text, key)
    if suffix == ".toml":
        return read_toml(text, key)
    raise ConfigError(key, f"must be {PAPER!r} (the paper's fuzzy PI) or a file ending in .fis (MATLAB) or "
                      f".toml (ehservo's form), got {show_path(text)}")


# ----------------------------------------------------------------------------- writing


def _str(s: str) -> str:
    out = ['"']
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _key(s: str) -> str:
    return s if _BARE_KEY.fullmatch(s) else _str(s)


def _num(x: float) -> str:
    return repr(float(x))


def mf_fields(mf: MembershipFunction) -> dict[str, float]:
    """The fields of a membership function by name (its TOML keys besides ``type``)."""
    return {f.name: float(getattr(mf, f.name)) for f in dataclasses.fields(mf)}  # type: ignore[arg-type]


def _mf_text(mf: MembershipFunction) -> str:
    kind = _TYPE_OF.get(type(mf))
    if kind is None:
        raise ConfigError("fuzzy", f"membership function {mf!r} has no TOML form (a class of its own); "
                          f"the form knows {', '.join(MF_TYPES)}")
    parts = [f"type = {_str(kind)}"] + [f"{k} = {_num(v)}" for k, v in mf_fields(mf).items()]
    return "{ " + ", ".join(parts) + " }"


def _var_lines(var: LinguisticVariable, header: str, sub: str) -> list[str]:
    lines = [header, f"name = {_str(var.name)}", f"universe = [{_num(var.lo)}, {_num(var.hi)}]", "", sub]
    lines += [f"{_key(t)} = {_mf_text(mf)}" for t, mf in var.terms.items()]
    return lines


def dumps(named: NamedSystem) -> str:
    """The TOML form of ``named`` (deterministic: it is hashed)."""
    s = named.system
    lines = [
        "# Mamdani fuzzy system, ehservo's TOML form (docs/fuzzy.md)",
        "[system]",
        f"name = {_str(named.name)}",
        f"and_op = {_str(s.and_op)}",
        f"or_op = {_str(named.or_op)}",
        f"implication = {_str(s.implication)}",
        f"aggregation = {_str(s.aggregation)}",
        f"defuzz = {_str(s.defuzz)}",
    ]
    if s.default is not None:
        lines.append(f"default = {_num(s.default)}")
    for var in s.input_list:
        lines += ["", *_var_lines(var, "[[inputs]]", "[inputs.terms]")]
    lines += ["", *_var_lines(s.output, "[output]", "[output.terms]")]
    for rule in s.rule_list:
        ante = ", ".join(f"{_key(v)} = {_str(t)}" for v, t in rule.antecedent.items())
        lines += ["", "[[rules]]", f"if = {{ {ante} }}", f"then = {_str(rule.consequent)}"]
        if rule.weight != 1.0:
            lines.append(f"weight = {_num(rule.weight)}")
    return "\n".join(lines) + "\n"


def write_toml(named: NamedSystem) -> str:
    """Alias of :func:`dumps` (the text to write to a ``.toml`` file)."""
    return dumps(named)


# ----------------------------------------------------------------------------- reading


class _Reader:
    """Strict access to the parsed TOML with errors naming ``origin`` and the dotted path."""

    def __init__(self, origin: str, key: str) -> None:
        self.origin = origin
        self.key = key

    def error(self, where: str, message: str) -> ConfigError:
        return ConfigError(self.key, f"{self.origin}: {where}: {message}" if where else f"{self.origin}: {message}")

    def table(self, value: Any, where: str, allowed: tuple[str, ...], required: tuple[str, ...]) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.error(where, f"must be a table, got {type(value).__name__}")
        for k in value:
            if k not in allowed:
                hint = closest(str(k), allowed)
                raise self.error(f"{where}.{k}" if where else str(k), "unknown key"
                                 + (f"; did you mean {hint!r}?" if hint else "")
                                 + " Valid keys: " + ", ".join(allowed))
        for k in required:
            if k not in value:
                raise self.error(where, f"missing key {k!r}")
        return value

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(where, f"must be a non-empty string, got {value!r}")
        return value

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
            raise self.error(where, f"must be a finite number, got {value!r}")
        return float(value)

    def mf(self, value: Any, where: str) -> MembershipFunction:
        if not isinstance(value, Mapping) or "type" not in value:
            raise self.error(where, "must be a table { type = ..., <parameters> }, e.g. "
                             '{ type = "triangle", a = -1.0, b = 0.0, c = 1.0 }')
        kind = value["type"]
        if kind not in MF_TYPES:
            hint = closest(str(kind), MF_TYPES)
            raise self.error(f"{where}.type", f"unknown membership function {kind!r}"
                             + (f" (did you mean {hint!r}?)" if hint else "")
                             + "; must be one of " + ", ".join(map(repr, MF_TYPES)))
        cls = MF_TYPES[kind]
        names = tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]
        self.table(value, where, ("type", *names), ("type", *names))
        args = [self.number(value[n], f"{where}.{n}") for n in names]
        try:
            return cls(*args)
        except ConfigError as exc:
            raise self.error(where, str(exc)) from None

    def variable(self, value: Any, where: str) -> LinguisticVariable:
        v = self.table(value, where, _VAR_KEYS, _VAR_KEYS)
        name = self.string(v["name"], f"{where}.name")
        uni = v["universe"]
        if not isinstance(uni, list) or len(uni) != 2:
            raise self.error(f"{where}.universe", f"must be [lo, hi], got {uni!r}")
        lo, hi = (self.number(x, f"{where}.universe") for x in uni)
        terms_raw = v["terms"]
        if not isinstance(terms_raw, Mapping) or not terms_raw:
            raise self.error(f"{where}.terms", "must be a non-empty table of term name -> membership function")
        terms = {str(t): self.mf(mf, f"{where}.terms.{_key(str(t))}") for t, mf in terms_raw.items()}
        try:
            return LinguisticVariable(name, (lo, hi), terms)
        except ConfigError as exc:
            raise self.error(where, str(exc)) from None

    def rule(self, value: Any, where: str) -> Rule:
        r = self.table(value, where, _RULE_KEYS, ("if", "then"))
        ante = r["if"]
        if not isinstance(ante, Mapping) or not ante:
            raise self.error(f"{where}.if", 'must be a non-empty table input -> term, e.g. { E = "N" }')
        for var, term in ante.items():
            self.string(term, f"{where}.if.{_key(str(var))}")
        weight = self.number(r.get("weight", 1.0), f"{where}.weight")
        try:
            return Rule(dict(ante), self.string(r["then"], f"{where}.then"), weight)
        except ConfigError as exc:
            raise self.error(where, str(exc)) from None


def loads(data: Mapping[str, Any], origin: str = "<toml>", key: str = "fuzzy") -> NamedSystem:
    """The :class:`NamedSystem` of a parsed TOML form (``origin`` and ``key`` name it in errors)."""
    rd = _Reader(origin, key)
    top = rd.table(data, "", _TOP_KEYS, _TOP_KEYS)
    sys_t = rd.table(top["system"], "system", _SYSTEM_KEYS, ("name",))
    name = rd.string(sys_t["name"], "system.name")
    ops: dict[str, Any] = {}
    for k in ("and_op", "implication", "aggregation", "defuzz"):
        if k in sys_t:
            ops[k] = rd.string(sys_t[k], f"system.{k}")
    if "default" in sys_t:
        ops["default"] = rd.number(sys_t["default"], "system.default")
    or_op = rd.string(sys_t.get("or_op", "max"), "system.or_op")
    if or_op not in OR_METHODS:
        raise rd.error("system.or_op", f"must be one of {', '.join(map(repr, OR_METHODS))}, got {or_op!r}")
    inputs_raw = top["inputs"]
    if not isinstance(inputs_raw, list) or not inputs_raw:
        raise rd.error("inputs", "must be a non-empty array of tables [[inputs]]")
    inputs = [rd.variable(v, f"inputs[{i}]") for i, v in enumerate(inputs_raw)]
    output = rd.variable(top["output"], "output")
    rules_raw = top["rules"]
    if not isinstance(rules_raw, list) or not rules_raw:
        raise rd.error("rules", "must be a non-empty array of tables [[rules]]")
    rules = [rd.rule(r, f"rules[{i}]") for i, r in enumerate(rules_raw)]
    try:
        system = MamdaniSystem(inputs, output, rules, **ops)
        return NamedSystem(name, system, or_op)
    except ConfigError as exc:
        # e.g. "fuzzy.rules[3].antecedent.E: unknown term ..." (rules[i] is the i-th [[rules]])
        raise rd.error("", str(exc).removeprefix("fuzzy.")) from None


def read_toml(path: str | os.PathLike[str], key: str) -> NamedSystem:
    """Read a fuzzy system in ehservo's TOML form (safely: :func:`ehservo.config.files.load_toml`)."""
    data = load_toml(path, key)
    return loads(data, show_path(path), key)
