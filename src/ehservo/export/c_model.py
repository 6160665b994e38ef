"""The data model of the C export: struct members, values, C literals, and a unit's numbers as C fields.

A unit's compiled parameters (its NamedTuple) become the members of its C parameter struct
field by field, with the same names (:func:`param_fields`): a float is a ``double``, an int
an ``int``, an array a ``double``/``int`` array (row-major), a
:class:`~ehservo.plant.design.DesignVector` the ``<prefix>_design`` struct and a
:class:`~ehservo.fuzzy.inference.CompiledMamdani` its layout plus its two tables (its
scratch goes to the unit's state: parameters are ``const``).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ehservo.errors import ConfigError, EhservoError
from ehservo.fuzzy import inference as _fz
from ehservo.plant.design import DesignVector

C_TYPES = ("double", "int", "long long")
C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
#: most elements of one emitted array (a 1025 x 1025 lookup table fits; a 40 MB file is not a controller)
MAX_ARRAY = 2**21


class CompileError(EhservoError):
    """The C compiler rejected the generated code (the message holds its output)."""


@dataclasses.dataclass(frozen=True)
class CMember:
    """One member of a generated struct.

    ``ctype`` is ``"double"``, ``"int"``, ``"long long"`` or the name of another generated
    struct (``"design"``, ``"fz_layout"``: emitted as ``<prefix>_<name>``); ``length`` 0 is a
    scalar, n > 0 an array of n.
    """

    name: str
    ctype: str = "double"
    length: int = 0
    doc: str = ""
    unit: str = ""


@dataclasses.dataclass(frozen=True)
class CStruct:
    """A struct of the generated header, ``<prefix>_<name>``."""

    name: str
    members: tuple[CMember, ...]
    doc: str = ""


@dataclasses.dataclass(frozen=True)
class CField:
    """A member with its value (a parameter's value, a state's value at init).

    ``value`` is a number, a sequence (an array; ``length`` is its length), or for a struct
    member a mapping / NamedTuple with the struct's member names.
    """

    name: str
    value: Any
    ctype: str = "double"
    doc: str = ""
    unit: str = ""

    @property
    def length(self) -> int:
        if self.ctype in C_TYPES and isinstance(self.value, (Sequence, np.ndarray)):
            return max(len(self.value), 1)  # C has no zero-length arrays: pad with one element
        return 0

    def member(self) -> CMember:
        return CMember(self.name, self.ctype, self.length, self.doc, self.unit)


# --------------------------------------------------------------------------- C text helpers
def c_double(x: Any) -> str:
    """A double literal that reads back exactly (shortest round-trip repr; INFINITY for ±inf)."""
    v = float(x)
    if math.isnan(v):
        raise ConfigError("export", "cannot emit NaN as a controller parameter")
    if math.isinf(v):
        return "(double)INFINITY" if v > 0 else "-(double)INFINITY"
    return repr(v)


def c_int(x: Any) -> str:
    if isinstance(x, float) and not x.is_integer():
        raise ConfigError("export", f"integer parameter has a fractional value {x!r}")
    v = int(x)
    if not -(2**31) < v < 2**31:
        raise ConfigError("export", f"integer parameter {v} does not fit a C int")
    return str(v)


def as_mapping(value: Any) -> Mapping[str, Any]:
    if isinstance(value, Mapping):
        return value
    if hasattr(value, "_asdict"):
        return dict(value._asdict())
    raise ConfigError("export", f"a struct value must be a mapping or a NamedTuple, got {type(value).__name__}")


def check_ident(name: str, what: str, key: str = "export") -> None:
    if not isinstance(name, str) or not _IDENT.match(name) or name in C_KEYWORDS:
        raise ConfigError(key, f"{what} {name!r} is not a valid C identifier (a letter, then letters, digits, _)")


def comment(text: str) -> str:
    """Text safe inside a C block comment (one line, no comment terminator)."""
    return " ".join(str(text).split()).replace("*/", "* /").replace("/*", "/ *")


def ident_of(name: str) -> str:
    """The C identifier of a unit name ("fuzzy-pi" -> "fuzzy_pi")."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not ident or ident[0].isdigit() or ident in C_KEYWORDS:
        ident = "law_" + ident
    return ident


def fill(text: str, values: Mapping[str, Any], where: str = "template") -> str:
    """Replace ``@NAME@`` tokens (C braces make str.format unusable); every token must have a value."""
    def one(mt: re.Match[str]) -> str:
        name = mt.group(1)
        if name not in values:
            raise ConfigError("export", f"{where}: no value for the token @{name}@")
        v = values[name]
        if isinstance(v, bool):
            return "1" if v else "0"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        if isinstance(v, (float, np.floating)):
            return c_double(v)
        raise ConfigError("export", f"{where}: token @{name}@ is {v!r}, not a number")

    return re.sub(r"@([A-Za-z_][A-Za-z0-9_]*)@", one, text)


# --------------------------------------------------------------------------- structured values
DESIGN_STRUCT = CStruct(
    "design",
    (
        CMember("a1", doc="coefficient of x in (5)", unit="1/s^3"),
        CMember("a2", doc="coefficient of dx/dt in (5)", unit="1/s^2"),
        CMember("a3", doc="coefficient of d2x/dt2 in (5)", unit="1/s"),
        CMember("m", doc="moving mass", unit="kg"),
        CMember("k", doc="load spring stiffness", unit="N/m"),
        CMember("A", doc="piston area", unit="m^2"),
        CMember("b_gain", doc="4*beta_e*A/(V_t*m)*k_v*C_d*w (b = b_gain*sqrt(dp/rho))", unit="m^2.5/(s^3*V*kg^0.5)"),
        CMember("sqrt_rho", doc="sqrt of the oil density", unit="(kg/m^3)^0.5"),
        CMember("P_s", doc="supply pressure", unit="Pa"),
        CMember("dp_lam", doc="laminar region of the orifice law", unit="Pa"),
        CMember("u_max", doc="valve input range", unit="V"),
    ),
    "The design model (5) the controller was designed on (ehservo.plant.design.DesignVector).",
)
assert tuple(m.name for m in DESIGN_STRUCT.members) == DesignVector._fields

# 'default' is a C keyword: the layout member is default_value
FZ_LAYOUT_STRUCT = CStruct(
    "fz_layout",
    tuple(
        CMember("default_value", "double", doc="output when no rule fires") if name == "default"
        else CMember(name, "int")
        for name in _fz.CompiledMamdani._fields
        if name not in ("ftab", "itab", "fwork")
    ),
    "Sizes, operator codes and table offsets of a compiled Mamdani system (ehservo.fuzzy.inference."
    "CompiledMamdani); its tables are the arrays <name>_ftab, <name>_itab beside it, its scratch "
    "<name>_work in the state.",
)
#: structs a unit's parameter value may be, by the value's type
VALUE_STRUCTS = {"design": DESIGN_STRUCT, "fz_layout": FZ_LAYOUT_STRUCT}


def fuzzy_fields(name: str, fz: _fz.CompiledMamdani, doc: str = "") -> tuple[tuple[CField, ...], tuple[CField, ...]]:
    """(params, state) of a compiled Mamdani system: ``name`` (layout), ``name_ftab``, ``name_itab``;
    state ``name_work``. C: ``ehs_fz_infer2(&p->name, p->name_ftab, p->name_itab, s->name_work, x0, x1)``."""
    layout = {m.name: getattr(fz, "default" if m.name == "default_value" else m.name) for m in FZ_LAYOUT_STRUCT.members}
    if np.any(np.abs(np.asarray(fz.itab)) >= 2**31):
        raise ConfigError("export", f"fuzzy system {name!r}: an int table entry does not fit a C int")
    params = (
        CField(name, layout, "fz_layout", doc or "compiled Mamdani system: layout"),
        CField(f"{name}_ftab", np.asarray(fz.ftab, float), "double", "its float tables"),
        CField(f"{name}_itab", np.asarray(fz.itab), "int", "its int tables"),
    )
    state = (CField(f"{name}_work", np.zeros(np.asarray(fz.fwork).size), "double", "scratch of the inference"),)
    return params, state


def param_fields(params: Any, where: str, docs: Mapping[str, tuple[str, str]] | None = None
                 ) -> tuple[tuple[CField, ...], tuple[CField, ...]]:
    """(params, extra state) of a unit's compiled NamedTuple, field by field (module docstring).

    ``docs``: field name -> (unit, doc) for the README, where known.
    """
    docs = docs or {}
    if not hasattr(params, "_asdict"):
        raise ConfigError(where, "compiled parameters must be a NamedTuple to export as C, got "
                          f"{type(params).__name__}")
    out: list[CField] = []
    extra: list[CField] = []
    for name, value in params._asdict().items():
        check_ident(name, "parameter", where)
        unit, doc = docs.get(name, ("", ""))
        if isinstance(value, DesignVector):
            out.append(CField(name, value, "design", doc or "the design model (5)"))
        elif isinstance(value, _fz.CompiledMamdani):
            p, s = fuzzy_fields(name, value, doc)
            out += p
            extra += s
        elif isinstance(value, np.ndarray):
            kind = "double" if value.dtype.kind == "f" else "int"
            out.append(CField(name, np.ascontiguousarray(value).ravel(), kind, doc or f"array {value.shape}", unit))
        elif isinstance(value, (bool, np.bool_)):
            out.append(CField(name, 1.0 if value else 0.0, "double", doc, unit))
        elif isinstance(value, (int, np.integer)):
            out.append(CField(name, int(value), "int", doc, unit))
        elif isinstance(value, (float, np.floating)):
            out.append(CField(name, float(value), "double", doc, unit))
        else:
            raise ConfigError(where, f"parameter {name!r} is a {type(value).__name__}: the C export takes numbers, "
                              "arrays, a DesignVector or a CompiledMamdani")
    if not out:
        out.append(CField("unused", 0.0, doc="(the unit has no parameters; C has no empty structs)"))
    return tuple(out), tuple(extra)


def literal(ctype: str, value: Any) -> str:
    return c_double(value) if ctype == "double" else c_int(value)


def array_values(value: Any) -> np.ndarray:
    vals = np.asarray(value).ravel()
    if vals.size > MAX_ARRAY:
        raise ConfigError("export", f"an array of {vals.size} values is too large (max {MAX_ARRAY})")
    return vals if vals.size else np.zeros(1)
