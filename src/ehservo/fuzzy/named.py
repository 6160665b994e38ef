"""A fuzzy system with its file's name, and its canonical text (ehservo's TOML form).

:class:`NamedSystem` is what every reader returns (:mod:`ehservo.fuzzy.fis`,
:mod:`ehservo.fuzzy.toml_form`) and what a run records: its **canonical text** is
:func:`dumps` — deterministic, every number in shortest round-trip form — and
:attr:`NamedSystem.sha256` hashes it, so a ``.fis`` file and its ``.toml`` conversion have
the same hash. The form is described in :mod:`ehservo.fuzzy.toml_form`. This module
imports neither reader, so both can import it (no import cycle).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import re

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
from ehservo.fuzzy.sugeno import SugenoOutput, SugenoSystem
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.variables import LinguisticVariable

#: The name of the built-in system (the paper's fuzzy PI, :func:`ehservo.fuzzy.paper_fuzzy_pi`).
PAPER = "paper"
#: OR methods a file may declare.
OR_METHODS = ("max", "probor")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")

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


@dataclasses.dataclass(frozen=True)
class NamedSystem:
    """A Mamdani or Sugeno system with the name its file gives it.

    Attributes
    ----------
    name:
        The system's name (``Name=`` of a ``.fis`` file, ``system.name`` of the TOML form).
    system:
        The system itself.
    or_op:
        The OR method the file declares (``"max"`` or ``"probor"``). A system with
        OR-connected rules evaluates with ``system.or_op``, which must then be the same;
        otherwise it only matters for writing the file back.
    """

    name: str
    system: MamdaniSystem | SugenoSystem
    or_op: str = "max"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or not self.name.isprintable():
            raise ConfigError("fuzzy.name", f"must be a non-empty printable string, got {self.name!r}")
        if not isinstance(self.system, (MamdaniSystem, SugenoSystem)):
            raise ConfigError("fuzzy.system", f"must be a MamdaniSystem or a SugenoSystem, got {self.system!r}")
        if self.or_op not in OR_METHODS:
            raise ConfigError("fuzzy.or_op", f"must be one of {', '.join(map(repr, OR_METHODS))}, got {self.or_op!r}")
        uses_or = any(r.connective == "or" for r in self.system.rule_list)
        if (uses_or or self.is_sugeno) and self.system.or_op != self.or_op:
            raise ConfigError("fuzzy.or_op", f"is {self.or_op!r} but the system evaluates OR with "
                              f"{self.system.or_op!r}; they must be the same")

    @property
    def is_sugeno(self) -> bool:
        """Whether the system is a Sugeno system."""
        return isinstance(self.system, SugenoSystem)

    @functools.cached_property
    def canonical_text(self) -> str:
        """The TOML form (:func:`dumps`): deterministic, numbers round-trip exact."""
        return dumps(self)

    @functools.cached_property
    def sha256(self) -> str:
        """SHA-256 (hex) of :attr:`canonical_text`: the system's identity in run records."""
        return hashlib.sha256(self.canonical_text.encode("utf-8")).hexdigest()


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


def _rule_lines(rule: Rule) -> list[str]:
    ante = ", ".join(f"{_key(v)} = {_str(t)}" for v, t in rule.antecedent.items())
    lines = ["", "[[rules]]", f"if = {{ {ante} }}"]
    if rule.negated:  # in antecedent order, so the text is deterministic
        lines.append("not = [" + ", ".join(_str(v) for v in rule.antecedent if v in rule.negated) + "]")
    if rule.connective != "and":
        lines.append(f"connective = {_str(rule.connective)}")
    lines.append(f"then = {_str(rule.consequent)}")
    if rule.weight != 1.0:
        lines.append(f"weight = {_num(rule.weight)}")
    return lines


def _sugeno_output_lines(out: SugenoOutput) -> list[str]:
    lines = ["[output]", f"name = {_str(out.name)}", f"universe = [{_num(out.lo)}, {_num(out.hi)}]", "",
             "[output.terms]"]
    for t, coef in out.terms.items():
        if len(coef) == 1:
            lines.append(f'{_key(t)} = {{ type = "constant", value = {_num(coef[0])} }}')
        else:
            lines.append(f'{_key(t)} = {{ type = "linear", coefficients = [{", ".join(_num(c) for c in coef)}] }}')
    return lines


def dumps(named: NamedSystem) -> str:
    """The TOML form of ``named`` (deterministic: it is hashed).

    Keys at their defaults (``type = "mamdani"``, a rule's ``not`` and ``connective``) are
    left out, so the text, and the hash, of a system without them is what it always was.
    """
    s = named.system
    if isinstance(s, SugenoSystem):
        lines = [
            "# Sugeno fuzzy system, ehservo's TOML form (docs/fuzzy.md)",
            "[system]",
            f"name = {_str(named.name)}",
            'type = "sugeno"',
            f"and_op = {_str(s.and_op)}",
            f"or_op = {_str(s.or_op)}",
            f"defuzz = {_str(s.defuzz)}",
        ]
    else:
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
    if isinstance(s, SugenoSystem):
        lines += ["", *_sugeno_output_lines(s.output)]
    else:
        lines += ["", *_var_lines(s.output, "[output]", "[output.terms]")]
    for rule in s.rule_list:
        lines += _rule_lines(rule)
    return "\n".join(lines) + "\n"


def write_toml(named: NamedSystem) -> str:
    """Alias of :func:`dumps` (the text to write to a ``.toml`` file)."""
    return dumps(named)


