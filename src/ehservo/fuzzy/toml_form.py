"""ehservo's own text form of a fuzzy system (TOML): reading, and loading a system by name.

The canonical writer (:func:`dumps`) and :class:`NamedSystem` (a system with its file's
name, hashed through the canonical text) live in :mod:`ehservo.fuzzy.named`; they are
re-exported here.

The form (``ehservo fuzzy convert paper paper.toml`` writes this one)::

    [system]
    name = "paper"
    and_op = "min"            # "min" | "product"
    or_op = "max"             # "max" | "probor" (the s-norm of OR rules)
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
    not = ["CE"]              # optional: NOT CE is N (1 − μ)
    connective = "or"         # optional: "and" (default) | "or" (the system's or_op)
    then = "PB"
    weight = 1.0              # optional

A Sugeno system has ``type = "sugeno"`` in ``[system]``, ``and_op``, ``or_op``, ``defuzz``
= ``"wtaver"`` | ``"wtsum"`` (no ``implication``/``aggregation``), and output terms
``{ type = "constant", value = c }`` or ``{ type = "linear", coefficients = [a_1, …, a_n, c] }``.

A term's ``type`` names its class (:data:`MF_TYPES`) and the other keys are the class's
fields. Reading is strict: unknown keys (with the closest valid one), missing keys,
wrong types and invalid shapes are :class:`~ehservo.errors.ConfigError` naming the file
and the dotted path of the entry (``inputs[0].terms.N.b``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from ehservo.config.fields import closest
from ehservo.config.files import load_toml, show_path
from ehservo.errors import ConfigError
from ehservo.fuzzy.fis import read_fis
from ehservo.fuzzy.membership import MembershipFunction
from ehservo.fuzzy.named import (  # noqa: F401 - re-exported: the TOML form's writer and names
    _TYPE_OF,
    MF_TYPES,
    OR_METHODS,
    PAPER,
    NamedSystem,
    _key,
    dumps,
    mf_fields,
    write_toml,
)
from ehservo.fuzzy.rules import CONNECTIVES, Rule
from ehservo.fuzzy.sugeno import SugenoOutput, SugenoSystem
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.variables import LinguisticVariable

#: File suffixes :func:`load_system` reads.
SUFFIXES = (".fis", ".toml")

_SYSTEM_KEYS = ("name", "type", "and_op", "or_op", "implication", "aggregation", "defuzz", "default")
_SUGENO_SYSTEM_KEYS = ("name", "type", "and_op", "or_op", "defuzz", "default")
SYSTEM_TYPES = ("mamdani", "sugeno")
_TOP_KEYS = ("system", "inputs", "output", "rules")
_VAR_KEYS = ("name", "universe", "terms")
_RULE_KEYS = ("if", "not", "connective", "then", "weight")
#: a term as read (a membership function, Sugeno coefficients) and the variable made of such terms
_T = TypeVar("_T")
_V = TypeVar("_V")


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
        return read_fis(text, key)
    if suffix == ".toml":
        return read_toml(text, key)
    raise ConfigError(key, f"must be {PAPER!r} (the paper's fuzzy PI) or a file ending in .fis (MATLAB) or "
                      f".toml (ehservo's form), got {show_path(text)}")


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

    def term_table(self, value: Any, where: str, what: str, term: Callable[[Any, str], _T],
                   make: Callable[[str, tuple[float, float], dict[str, _T]], _V]) -> _V:
        """A variable's table (name, universe [lo, hi], terms): each term read by ``term``, the whole built by ``make``.

        ``what`` says what a term is, for the message of an empty or missing terms table.
        """
        v = self.table(value, where, _VAR_KEYS, _VAR_KEYS)
        name = self.string(v["name"], f"{where}.name")
        uni = v["universe"]
        if not isinstance(uni, list) or len(uni) != 2:
            raise self.error(f"{where}.universe", f"must be [lo, hi], got {uni!r}")
        lo, hi = (self.number(x, f"{where}.universe") for x in uni)
        terms_raw = v["terms"]
        if not isinstance(terms_raw, Mapping) or not terms_raw:
            raise self.error(f"{where}.terms", f"must be a non-empty table of term name -> {what}")
        terms = {str(t): term(f, f"{where}.terms.{_key(str(t))}") for t, f in terms_raw.items()}
        try:
            return make(name, (lo, hi), terms)
        except ConfigError as exc:
            raise self.error(where, str(exc)) from None

    def variable(self, value: Any, where: str) -> LinguisticVariable:
        return self.term_table(value, where, "membership function", self.mf, LinguisticVariable)

    def rule(self, value: Any, where: str) -> Rule:
        r = self.table(value, where, _RULE_KEYS, ("if", "then"))
        ante = r["if"]
        if not isinstance(ante, Mapping) or not ante:
            raise self.error(f"{where}.if", 'must be a non-empty table input -> term, e.g. { E = "N" }')
        for var, term in ante.items():
            self.string(term, f"{where}.if.{_key(str(var))}")
        weight = self.number(r.get("weight", 1.0), f"{where}.weight")
        neg = r.get("not", [])
        if not isinstance(neg, list) or not all(isinstance(v, str) for v in neg):
            raise self.error(f"{where}.not", f'must be a list of input names of the antecedent, e.g. ["E"], '
                             f'got {neg!r}')
        conn = r.get("connective", "and")
        if conn not in CONNECTIVES:
            raise self.error(f"{where}.connective", f"must be one of {', '.join(map(repr, CONNECTIVES))}, got {conn!r}")
        try:
            return Rule(dict(ante), self.string(r["then"], f"{where}.then"), weight, frozenset(neg), conn)
        except ConfigError as exc:
            raise self.error(where, str(exc)) from None

    def sugeno_output(self, value: Any, where: str, n_inputs: int) -> SugenoOutput:
        return self.term_table(value, where, "output function",
                               functools.partial(self.sugeno_term, n_inputs=n_inputs), SugenoOutput)

    def sugeno_term(self, f: Any, w: str, n_inputs: int) -> tuple[float, ...]:
        """A Sugeno output term: ``(c,)`` of a constant, ``(a_1, ..., a_n, c)`` of a linear function."""
        kind = f.get("type") if isinstance(f, Mapping) else None
        if kind == "constant":
            self.table(f, w, ("type", "value"), ("type", "value"))
            return (self.number(f["value"], f"{w}.value"),)
        if kind == "linear":
            self.table(f, w, ("type", "coefficients"), ("type", "coefficients"))
            c = f["coefficients"]
            if not isinstance(c, list) or len(c) != n_inputs + 1:
                raise self.error(f"{w}.coefficients", f"must be a list of {n_inputs + 1} numbers (one per "
                                 f"input, then the constant), got {c!r}")
            return tuple(self.number(x, f"{w}.coefficients") for x in c)
        raise self.error(w, 'a Sugeno output term is { type = "constant", value = c } or '
                         '{ type = "linear", coefficients = [a_1, ..., a_n, c] }')


def loads(data: Mapping[str, Any], origin: str = "<toml>", key: str = "fuzzy") -> NamedSystem:
    """The :class:`NamedSystem` of a parsed TOML form (``origin`` and ``key`` name it in errors)."""
    rd = _Reader(origin, key)
    top = rd.table(data, "", _TOP_KEYS, _TOP_KEYS)
    kind = top["system"].get("type", "mamdani") if isinstance(top["system"], Mapping) else "mamdani"
    if kind not in SYSTEM_TYPES:
        raise rd.error("system.type", f"must be one of {', '.join(map(repr, SYSTEM_TYPES))}, got {kind!r}")
    sugeno = kind == "sugeno"
    sys_t = rd.table(top["system"], "system", _SUGENO_SYSTEM_KEYS if sugeno else _SYSTEM_KEYS, ("name",))
    name = rd.string(sys_t["name"], "system.name")
    ops: dict[str, Any] = {}
    for k in ("and_op", "defuzz") if sugeno else ("and_op", "implication", "aggregation", "defuzz"):
        if k in sys_t:
            ops[k] = rd.string(sys_t[k], f"system.{k}")
    if "default" in sys_t:
        ops["default"] = rd.number(sys_t["default"], "system.default")
    or_op = rd.string(sys_t.get("or_op", "probor" if sugeno else "max"), "system.or_op")
    if or_op not in OR_METHODS:
        raise rd.error("system.or_op", f"must be one of {', '.join(map(repr, OR_METHODS))}, got {or_op!r}")
    inputs_raw = top["inputs"]
    if not isinstance(inputs_raw, list) or not inputs_raw:
        raise rd.error("inputs", "must be a non-empty array of tables [[inputs]]")
    inputs = [rd.variable(v, f"inputs[{i}]") for i, v in enumerate(inputs_raw)]
    rules_raw = top["rules"]
    if not isinstance(rules_raw, list) or not rules_raw:
        raise rd.error("rules", "must be a non-empty array of tables [[rules]]")
    rules = [rd.rule(r, f"rules[{i}]") for i, r in enumerate(rules_raw)]
    try:
        system: MamdaniSystem | SugenoSystem
        if sugeno:
            system = SugenoSystem(inputs, rd.sugeno_output(top["output"], "output", len(inputs)), rules,
                                  or_op=or_op, **ops)
        else:
            system = MamdaniSystem(inputs, rd.variable(top["output"], "output"), rules, or_op=or_op, **ops)
        return NamedSystem(name, system, or_op)
    except ConfigError as exc:
        # e.g. "fuzzy.rules[3].antecedent.E: unknown term ..." (rules[i] is the i-th [[rules]])
        raise rd.error("", str(exc).removeprefix("fuzzy.")) from None


def read_toml(path: str | os.PathLike[str], key: str) -> NamedSystem:
    """Read a fuzzy system in ehservo's TOML form (safely: :func:`ehservo.config.files.load_toml`)."""
    data = load_toml(path, key)
    return loads(data, show_path(path), key)
