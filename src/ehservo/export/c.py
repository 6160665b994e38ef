"""Portable C99 for a scenario's controller: sensor stage, composite law, clamps, saturation.

:func:`generate` turns the configured controller of a :class:`~ehservo.scenario.Scenario`
into four C files, a README and the resolved scenario (``scenario.json``) (``ehservo export c``;
user guide: docs/c-export.md):

``<prefix>.h``
    the types (``<prefix>_params``, ``<prefix>_state``, ``<prefix>_inputs``,
    ``<prefix>_outputs``) and the API::

        int  <prefix>_init(<prefix>_state *s, const <prefix>_params *p);   /* 0 = ok */
        void <prefix>_step(<prefix>_state *s, const <prefix>_params *p,
                           const <prefix>_inputs *in, <prefix>_outputs *out);
        const <prefix>_params *<prefix>_params_default(void);

``<prefix>.c``
    the algorithm: the sensor stage of :mod:`ehservo.control.sensor`, one static
    function per law, the sum, the input saturation. No allocation, no mutable static
    data (every number that changes lives in the caller's ``<prefix>_state``), double
    precision, only ``<math.h>``.
``<prefix>_params.c``
    the numbers: the scenario's *compiled* law parameters (what the simulation's
    kernel runs with: gains, the design model (5), the fuzzy system's tables, an
    open-loop voltage table) as one ``static const`` initialiser.
``example_main.c``
    a host program that reads one line of inputs per sample and prints the command.

The C is a line-by-line port of the compiled Python laws, written so the same IEEE
operations happen in the same order (``min``/``max`` exactly as numba evaluates
Python's, no reassociation, no fused multiply-add): on a host with IEEE double
arithmetic and the same libm the C controller reproduces the simulation's command
bit for bit (tests/integration/test_export_c.py compares every sample of full paper
runs, ≤ 1e-12 V required).

Which law becomes which C: a registry maps a law class to an *emitter*, a function
``(config, params, ctx) -> CLaw`` returning the law's parameter and state fields (with
their values) and the body of its step in C. The built-in laws (smc, fuzzy-pi, pid,
open-loop) have emitters here; a user adds one for their own law with
:func:`register_emitter` in the law's own file (see docs/c-export.md, "your own law").
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import os
import re
import shutil
import subprocess
import tempfile
import textwrap
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ehservo.control import fuzzy_pi, open_loop, pid, smc
from ehservo.control.sensor import MEAS_SIGNALS
from ehservo.estimators.differentiator import matrices as differentiator_matrices
from ehservo.control.base import CompileContext, Law
from ehservo.errors import ConfigError, EhservoError
from ehservo.fuzzy import inference as _fz
from ehservo.fuzzy import membership as _mf
from ehservo.plant.design import B_FLOOR_FRACTION, DesignVector

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = [
    "CFLAGS",
    "DEFAULT_PREFIX",
    "INPUTS",
    "SHARED_FLAGS",
    "CController",
    "CExport",
    "CField",
    "CLaw",
    "CMember",
    "CStruct",
    "CompileError",
    "compile_shared",
    "ctypes_types",
    "design_field",
    "emitter_for",
    "fuzzy_fields",
    "generate",
    "register_emitter",
    "register_support",
    "write",
]

#: default name prefix of every C identifier the export defines
DEFAULT_PREFIX = "ehservo_ctrl"
#: flags the generated code is tested with (tests/integration/test_export_c.py)
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
#: extra warnings the generated code is also clean under
STRICT_WARNINGS = ("-Wshadow", "-Wconversion", "-Wsign-conversion", "-Wfloat-conversion", "-Wdouble-promotion",
                   "-Wstrict-prototypes", "-Wmissing-prototypes", "-Wcast-qual", "-Wundef")
#: flags for a shared library (ctypes)
SHARED_FLAGS = ("-fPIC", "-shared")

#: inputs of every export (struct ``<prefix>_inputs``): name, unit, meaning
INPUTS: tuple[tuple[str, str, str], ...] = (
    ("x", "m", "piston position as measured (the sensor stage quantises it if configured)"),
    ("v", "m/s", "piston velocity"),
    ("a", "m/s^2", "piston acceleration"),
    ("p_L", "Pa", "load pressure P_A - P_B"),
    ("x_d", "m", "reference position"),
    ("v_d", "m/s", "reference velocity"),
    ("a_d", "m/s^2", "reference acceleration"),
    ("j_d", "m/s^3", "reference jerk (third derivative)"),
)
#: fields of the Meas every law body sees as ``m->name`` (ehservo.control.base.Meas)
MEAS_FIELDS = ("k", "t", "x", "v", "a", "p_L", "e1", "e2", "e3", "x_d", "v_d", "a_d", "j_d", "u_prev")
SENSOR_OUTPUTS = tuple((s.name, s.unit, s.doc) for s in MEAS_SIGNALS)


@dataclasses.dataclass(frozen=True)
class _SensorStage:
    """The C sensor stage's numbers: position count, acceleration source, design A, k, m, differentiator.

    The C ports the estimators ``direct``, ``pressure`` and ``differentiator`` and the
    position count of the sensing profile; other estimators and the rig's converter
    figures are refused in one line (their C is the work of the export issue).
    """

    STATE: ClassVar[int] = 0
    PRESSURE: ClassVar[int] = 1
    DIFFERENTIATOR: ClassVar[int] = 2
    SOURCES: ClassVar[dict[str, str]] = {"direct": "state", "pressure": "pressure",
                                         "differentiator": "differentiator"}

    Ts: float
    quantisation: float
    noise_std: float
    acceleration: float
    A: float
    k: float
    m: float
    dmat: np.ndarray

    @property
    def source(self) -> str:
        return ("state", "pressure", "differentiator")[int(self.acceleration)]

    @classmethod
    def of(cls, sc: Scenario) -> _SensorStage:
        est = sc.controller.estimator
        if est.name not in cls.SOURCES:
            raise ConfigError("controller.estimator.type", f"estimator {est.name!r} has no C emitter yet; export c "
                              f"supports {', '.join(repr(n) for n in cls.SOURCES)}")
        se = sc.sensing
        pos = se.position
        unported = [f"sensing.position.{k}" for k in ("offset", "f_c", "bits") if getattr(pos, k)]
        if unported:
            raise ConfigError(unported[0], "the C sensor stage ports the position count only; set it to 0 for "
                              "export (the rig's transducer does the rest)")
        d = sc.design_model_numbers()
        source = cls.SOURCES[est.name]
        dmat = (differentiator_matrices(est.config.omega_f, sc.controller.Ts) if source == "differentiator"
                else np.zeros(12))
        return cls(sc.controller.Ts, pos.resolution, pos.noise_std,
                   float(("state", "pressure", "differentiator").index(source)), d.A, d.k, d.m, dmat)
TOP_OUTPUTS = (("u", "V", "command to apply (u_cmd saturated to +-u_max)"),
               ("u_cmd", "V", "sum of the laws' outputs, before the saturation"))

_C_TYPES = {"double": ctypes.c_double, "int": ctypes.c_int, "long long": ctypes.c_longlong}
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
#: most elements of one emitted array (a 1025 x 1025 lookup table fits; a 40 MB file is not a controller)
MAX_ARRAY = 2**21
#: longest prefix (C99 guarantees 31 significant characters of external names; the longest suffix is 15)
MAX_PREFIX = 16
#: nested parameter structs up to this many members are listed member by member in the README
MAX_README_STRUCT = 16


class CompileError(EhservoError):
    """The C compiler rejected the generated code (the message holds its output)."""


# --------------------------------------------------------------------------- data model
@dataclasses.dataclass(frozen=True)
class CMember:
    """One member of a generated struct.

    ``ctype`` is ``"double"``, ``"int"``, ``"long long"`` or the name of a support
    struct (``"design"``, ``"fz_layout"``: emitted as ``<prefix>_<name>``); ``length``
    0 is a scalar, n > 0 an array of n.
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
    """A parameter or state member with its value (a parameter's value, a state's value at init).

    ``value`` is a number, a sequence (for an array; ``length`` is then its length), or
    for a struct member a mapping / NamedTuple with the struct's member names.
    """

    name: str
    value: Any
    ctype: str = "double"
    doc: str = ""
    unit: str = ""

    @property
    def length(self) -> int:
        if self.ctype in _C_TYPES and isinstance(self.value, (Sequence, np.ndarray)):
            return max(len(self.value), 1)  # C has no zero-length arrays: pad with one element
        return 0

    def member(self) -> CMember:
        return CMember(self.name, self.ctype, self.length, self.doc, self.unit)


@dataclasses.dataclass(frozen=True)
class CLaw:
    """What an emitter returns: a law as C.

    Attributes
    ----------
    params, state:
        Members of ``<prefix>_<law>_params`` (with their values) and of
        ``<prefix>_<law>_state`` (with their values at ``init``).
    body:
        C statements of ``static double step(p, s, m, sig)``: ``p`` the law's const
        params, ``s`` its state (only if it has one), ``m`` the const
        ``<prefix>_meas *`` of this sample (``m->e1`` ... as :class:`~ehservo.control.base.Meas`),
        ``sig`` the array of its signals (``sig[i]`` in the order of ``Law.signals``);
        it returns the law's output [V]. Helpers: ``ehs_max2``/``ehs_min2`` (Python's
        ``max``/``min`` of two floats), and those of the named ``support`` blocks.
    uses:
        The :class:`Meas` fields the body reads (for the README: which measurements the
        controller needs).
    support:
        Names of support blocks the body needs (``"design"``, ``"smc"``, ``"mamdani"``
        or one added with :func:`register_support`).
    checks:
        ``(C condition on p, message)`` pairs that ``init`` checks (it returns the number
        of the first that fails).
    notes:
        Lines for the README.
    """

    params: tuple[CField, ...]
    body: str
    state: tuple[CField, ...] = ()
    uses: frozenset[str] = frozenset()
    support: tuple[str, ...] = ()
    checks: tuple[tuple[str, str], ...] = ()
    notes: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Support:
    """A block of C shared by laws: struct types for the header, static inline functions for the source."""

    name: str
    structs: tuple[CStruct, ...] = ()
    source: str = ""
    requires: tuple[str, ...] = ()


Emitter = Callable[[Any, Any, CompileContext], CLaw]
_EMITTERS: dict[type[Law], Emitter] = {}
_SUPPORT: dict[str, Support] = {}


def register_emitter(law: type[Law]) -> Callable[[Emitter], Emitter]:
    """Decorator: ``@register_emitter(MyLaw)`` on ``def emit(config, params, ctx) -> CLaw``.

    ``config`` is the law's configuration, ``params`` what ``MyLaw.compile(config, ctx)``
    returned (emit *these* numbers, so the C runs what the simulation runs), ``ctx`` the
    :class:`~ehservo.control.base.CompileContext`. The emitter is looked up by the exact
    class (a subclass with another step needs its own).
    """
    if not (isinstance(law, type) and issubclass(law, Law)):
        raise TypeError(f"register_emitter needs a Law subclass, got {law!r}")

    def deco(fn: Emitter) -> Emitter:
        _EMITTERS[law] = fn
        return fn

    return deco


def register_support(support: Support) -> Support:
    """Make a support block available to emitters by name (its C names must not clash with others)."""
    _SUPPORT[support.name] = support
    return support


def emitter_for(law: type[Law], key: str = "controller.laws") -> Emitter:
    """The emitter of ``law``; a :class:`ConfigError` naming ``key`` if it has none."""
    fn = _EMITTERS.get(law)
    if fn is None:
        where = f"{law.__module__}:{law.__qualname__}"
        raise ConfigError(
            key,
            f"law {law.name!r} ({where}) has no C emitter; register one with "
            "ehservo.export.c.register_emitter (docs/c-export.md, 'your own law')",
        )
    return fn


# --------------------------------------------------------------------------- C text helpers
def c_double(x: Any) -> str:
    """A double literal that reads back exactly (shortest round-trip repr; INFINITY for ±inf)."""
    v = float(x)
    if math.isnan(v):
        raise ConfigError("export", "cannot emit NaN as a controller parameter")
    if math.isinf(v):
        return "(double)INFINITY" if v > 0 else "-(double)INFINITY"
    return repr(v)


def _c_int(x: Any) -> str:
    if isinstance(x, float) and not x.is_integer():
        raise ConfigError("export", f"integer parameter has a fractional value {x!r}")
    v = int(x)
    if not -(2**31) < v < 2**31:
        raise ConfigError("export", f"integer parameter {v} does not fit a C int")
    return str(v)


def _as_mapping(value: Any) -> Mapping[str, Any]:
    if isinstance(value, Mapping):
        return value
    if hasattr(value, "_asdict"):
        return dict(value._asdict())
    raise ConfigError("export", f"a struct value must be a mapping or a NamedTuple, got {type(value).__name__}")


def _check_ident(name: str, what: str, key: str = "export") -> None:
    if not isinstance(name, str) or not _IDENT.match(name) or name in _C_KEYWORDS:
        raise ConfigError(key, f"{what} {name!r} is not a valid C identifier (a letter, then letters, digits, _)")


def _comment(text: str) -> str:
    """Text safe inside a C block comment (one line, no comment terminator)."""
    return " ".join(str(text).split()).replace("*/", "* /").replace("/*", "/ *")


def law_ident(name: str) -> str:
    """The C identifier of a law name ("fuzzy-pi" -> "fuzzy_pi")."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not ident or ident[0].isdigit() or ident in _C_KEYWORDS:
        ident = "law_" + ident
    return ident


def _fill(text: str, **values: Any) -> str:
    """Replace ``@NAME@`` tokens (C braces make str.format unusable)."""
    for k, v in values.items():
        text = text.replace(f"@{k}@", str(v))
    left = sorted(set(re.findall(r"@[A-Z_0-9]+@", text)))
    if left:
        raise AssertionError(f"unfilled template tokens {left}")
    return text


# --------------------------------------------------------------------------- support blocks
CORE_SOURCE = """\
/* Python's max(a, b) / min(a, b) as the simulation evaluates them: the first argument
   unless the second compares greater (less), so NaNs and signed zeros come out the same. */
static inline double ehs_max2(double a, double b) { return b > a ? b : a; }
static inline double ehs_min2(double a, double b) { return b < a ? b : a; }
"""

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

DESIGN_SOURCE = """\
/* sgn(dp)*sqrt(|dp|), linear for |dp| < dp_lam (ehservo.plant.valve.signed_sqrt) */
static inline double ehs_signed_sqrt(double dp, double dp_lam)
{
    const double a = fabs(dp);
    if (a >= dp_lam) {
        return copysign(sqrt(a), dp);
    }
    return dp / sqrt(dp_lam);
}

/* b of (5) [m/(s^3 V)] at load pressure P_L [Pa] and valve-opening sign sgn_xv
   (ehservo.plant.design.control_gain) */
static inline double ehs_control_gain(double P_L, double sgn_xv, const PFX_design *d)
{
    double root = ehs_signed_sqrt(d->P_s - sgn_xv * P_L, d->dp_lam);
    root = ehs_max2(root, sqrt(d->dp_lam) * @B_FLOOR@);
    return d->b_gain * root / d->sqrt_rho;
}

/* the known dynamics f = -a1 x - a2 v - a3 a [m/s^3] of (5) (ehservo.plant.design.f_hat) */
static inline double ehs_f_hat(double x, double v, double a, const PFX_design *d)
{
    return -d->a1 * x - d->a2 * v - d->a3 * a;
}
"""

SMC_SOURCE = """\
/* switching function of S/phi: 0 tanh (20), 1 sat, 2 sgn (14) (ehservo.control.smc.switch) */
static inline double ehs_switch(double s, int kind)
{
    if (kind == @TANH@) {
        return tanh(s);
    }
    if (kind == @SAT@) {
        return ehs_min2(ehs_max2(s, -1.0), 1.0);
    }
    return s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0);
}

/* sgn(u), sgn(0) = 0 (ehservo.control.smc.sign_of) */
static inline double ehs_sign_of(double u)
{
    return u > 0.0 ? 1.0 : (u < 0.0 ? -1.0 : 0.0);
}
"""

FZ_LAYOUT_STRUCT = CStruct(
    "fz_layout",
    tuple(
        CMember(name, "double" if name == "default" else "int")
        for name in _fz.CompiledMamdani._fields
        if name not in ("ftab", "itab", "fwork")
    ),
    "Sizes, operator codes and table offsets of a compiled Mamdani system (ehservo.fuzzy.inference."
    "CompiledMamdani); its tables are the arrays <name>_ftab, <name>_itab beside it, its scratch "
    "<name>_work in the state.",
)
# 'default' is a C keyword
FZ_LAYOUT_STRUCT = dataclasses.replace(
    FZ_LAYOUT_STRUCT,
    members=tuple(
        dataclasses.replace(m, name="default_value", doc="output when no rule fires") if m.name == "default" else m
        for m in FZ_LAYOUT_STRUCT.members
    ),
)

MAMDANI_SOURCE = """\
/* ---- exact Mamdani inference: a line-by-line port of ehservo.fuzzy.inference -------------
   (max-min or product inference, max or bounded-sum aggregation, exact centroid, bisector or
   mean of maximum of the piecewise-linear aggregate; see that module for the algorithm).
   c: layout, ftab/itab: the tables, fw: the scratch (written by every call). */
static inline double ehs_fz_trapezoid(double a, double b, double c, double d, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (x < a || x > d) {
        return 0.0;
    }
    if (x < b) {
        return (x - a) / (b - a);
    }
    if (x <= c) {
        return 1.0;
    }
    return (d - x) / (d - c);
}

static inline double ehs_fz_gaussian(double mean, double sigma, double x)
{
    const double z = (x - mean) / sigma;
    return exp(-0.5 * z * z);
}

/* MATLAB's smf and zmf (ehservo.fuzzy.membership.s_value, z_value) */
static inline double ehs_fz_s(double a, double b, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (x <= a) {
        return 0.0;
    }
    if (x <= 0.5 * (a + b)) {
        const double z = (x - a) / (b - a);
        return 2.0 * z * z;
    }
    if (x < b) {
        const double z = (x - b) / (b - a);
        return 1.0 - 2.0 * z * z;
    }
    return 1.0;
}

static inline double ehs_fz_z(double a, double b, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (x <= a) {
        return 1.0;
    }
    if (x <= 0.5 * (a + b)) {
        const double z = (x - a) / (b - a);
        return 1.0 - 2.0 * z * z;
    }
    if (x < b) {
        const double z = (x - b) / (b - a);
        return 2.0 * z * z;
    }
    return 0.0;
}

/* the smooth input sets (ehservo.fuzzy.membership.smooth_value) */
static inline double ehs_fz_smooth(int kind, double p0, double p1, double p2, double p3, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (kind == @KIND_GAUSSIAN2@) {
        double y = 1.0;
        if (x < p1) {
            y = ehs_fz_gaussian(p1, p0, x);
        }
        if (x > p3) {
            y *= ehs_fz_gaussian(p3, p2, x);
        }
        return y;
    }
    if (kind == @KIND_BELL@) {
        const double z = (x - p2) / p0;
        return 1.0 / (1.0 + pow(z * z, p1));
    }
    if (kind == @KIND_SIGMOID@) {
        const double t = p0 * (x - p1);
        double et;
        if (t >= 0.0) {
            return 1.0 / (1.0 + exp(-t));
        }
        et = exp(t);
        return et / (1.0 + et);
    }
    if (kind == @KIND_ZSHAPE@) {
        return ehs_fz_z(p0, p1, x);
    }
    if (kind == @KIND_SSHAPE@) {
        return ehs_fz_s(p0, p1, x);
    }
    /* pimf: S-shape up on [a, b], plateau, Z-shape down on [c, d] */
    if (x <= p2) {
        return ehs_fz_s(p0, p1, x);
    }
    return ehs_fz_z(p2, p3, x);
}

/* membership of x in a compiled set of code kind (ehservo.fuzzy.membership.mf_value) */
static inline double ehs_fz_mf(int kind, double p0, double p1, double p2, double p3, double x)
{
    if (kind == @KIND_TRAPEZOID@) {
        return ehs_fz_trapezoid(p0, p1, p2, p3, x);
    }
    if (kind == @KIND_GAUSSIAN@) {
        return ehs_fz_gaussian(p0, p1, x);
    }
    return ehs_fz_smooth(kind, p0, p1, p2, p3, x);
}

static inline void ehs_fz_fire(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw)
{
    const int n_in = c->n_inputs;
    const int nt = c->max_terms;
    for (int i = 0; i < n_in; ++i) {
        const double xi = ehs_min2(ehs_max2(fw[c->w_x + i], ftab[c->f_universe + 2 * i]),
                                   ftab[c->f_universe + 2 * i + 1]);
        for (int t = 0; t < nt; ++t) {
            const int kind = itab[c->i_kind + i * nt + t];
            if (kind >= 0) {
                const int q = c->f_par + (i * nt + t) * @N_MF_PAR@;
                fw[c->w_mu + i * nt + t] = ehs_fz_mf(kind, ftab[q], ftab[q + 1], ftab[q + 2], ftab[q + 3], xi);
            }
        }
    }
    for (int s = 0; s < c->n_slots; ++s) {
        fw[c->w_strength + s] = 0.0;
    }
    for (int r = 0; r < c->n_rules; ++r) {
        double st = 1.0;
        int slot;
        for (int i = 0; i < n_in; ++i) {
            const int t = itab[c->i_ante + r * n_in + i];
            if (t >= 0) {
                const double mu = fw[c->w_mu + i * nt + t];
                if (c->and_op == @AND_MIN@) {
                    st = ehs_min2(st, mu);
                } else {
                    st *= mu;
                }
            }
        }
        st *= ftab[c->f_weight + r];
        slot = c->w_strength + itab[c->i_slot + r];
        if (c->aggregation == @AGG_MAX@) {
            fw[slot] = ehs_max2(fw[slot], st);
        } else {
            fw[slot] += st;
        }
    }
}

/* the aggregate as linear pieces (y0, y1, m0, m1) at w_pieces; returns their number */
static inline int ehs_fz_aggregate(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw)
{
    const int clip = c->implication == @IMPL_MIN@;
    const int n_out = c->n_out_terms;
    const int ws0 = c->w_strength;
    const int fp = c->w_fp;
    const int fq = c->w_fq;
    const int sub = c->w_sub;
    const int lw = c->w_lw;
    const int l0 = c->w_l0;
    const int l1 = c->w_l1;
    const int pc = c->w_pieces;
    int n = 0;
    for (int j = 0; j < c->n_bp - 1; ++j) {
        const double y0 = ftab[c->f_bp + j];
        const double y1 = ftab[c->f_bp + j + 1];
        const double h = y1 - y0;
        const int lin = c->f_lin + j * n_out * 2;
        int na = 0;
        int ns;
        for (int s = 0; s < c->n_slots; ++s) {
            const double ws = fw[ws0 + s];
            if (ws > 0.0) {
                const int k = itab[c->i_slot_term + s];
                const double a0 = ftab[lin + 2 * k];
                const double a1 = ftab[lin + 2 * k + 1];
                if (a0 > 0.0 || a1 > 0.0) {
                    fw[lw + na] = ws;
                    fw[l0 + na] = a0;
                    fw[l1 + na] = a1;
                    na += 1;
                }
            }
        }
        if (na == 0) {
            continue;
        }
        /* sub-intervals: split where a clipped set crosses its clip level */
        ns = 1;
        fw[sub] = y0;
        if (clip) {
            for (int u = 0; u < na; ++u) {
                const double ws = fw[lw + u];
                const double a0 = fw[l0 + u];
                const double a1 = fw[l1 + u];
                if ((a0 < ws && ws < a1) || (a1 < ws && ws < a0)) {
                    const double t = y0 + h * ((ws - a0) / (a1 - a0));
                    int m = ns;
                    while (m > 1 && fw[sub + m - 1] > t) {
                        fw[sub + m] = fw[sub + m - 1];
                        m -= 1;
                    }
                    fw[sub + m] = t;
                    ns += 1;
                }
            }
        }
        fw[sub + ns] = y1;
        ns += 1;
        for (int m = 0; m < ns - 1; ++m) {
            const double p = fw[sub + m];
            const double q = fw[sub + m + 1];
            double tp;
            double tq;
            if (!(q > p)) {
                continue;
            }
            tp = (p - y0) / h;
            tq = (q - y0) / h;
            for (int u = 0; u < na; ++u) {
                const double ws = fw[lw + u];
                const double a0 = fw[l0 + u];
                const double d = fw[l1 + u] - a0;
                const double lp = a0 + d * tp;
                const double lq = a0 + d * tq;
                if (clip) {
                    fw[fp + u] = ehs_min2(ws, lp);
                    fw[fq + u] = ehs_min2(ws, lq);
                } else {
                    fw[fp + u] = ws * lp;
                    fw[fq + u] = ws * lq;
                }
            }
            if (na == 1 && c->aggregation == @AGG_MAX@) {
                const int row = pc + n * @N_PIECE@;
                fw[row] = p;
                fw[row + 1] = q;
                fw[row + 2] = fw[fp];
                fw[row + 3] = fw[fq];
                n += 1;
                continue;
            }
            if (c->aggregation == @AGG_MAX@) {
                /* upper envelope of na lines on [p, q] in t in [0, 1] */
                int cur = 0;
                double t0 = 0.0;
                for (int u = 1; u < na; ++u) {
                    if (fw[fp + u] > fw[fp + cur] || (fw[fp + u] == fw[fp + cur] && fw[fq + u] > fw[fq + cur])) {
                        cur = u;
                    }
                }
                for (;;) {
                    const double f0 = fw[fp + cur];
                    const double slope = fw[fq + cur] - f0;
                    double t1 = 1.0;
                    int nxt = -1;
                    double best = slope;
                    for (int u = 0; u < na; ++u) {
                        const double su = fw[fq + u] - fw[fp + u];
                        if (su > slope) {
                            const double tx = ehs_max2((f0 - fw[fp + u]) / (su - slope), t0);
                            if (tx < t1 || (tx == t1 && nxt >= 0 && su > best)) {
                                t1 = tx;
                                nxt = u;
                                best = su;
                            }
                        }
                    }
                    if (t1 > t0) {
                        const int row = pc + n * @N_PIECE@;
                        fw[row] = p + (q - p) * t0;
                        fw[row + 1] = t1 >= 1.0 ? q : p + (q - p) * t1;
                        fw[row + 2] = f0 + slope * t0;
                        fw[row + 3] = t1 >= 1.0 ? fw[fq + cur] : f0 + slope * t1;
                        n += 1;
                    }
                    if (nxt < 0) {
                        break;
                    }
                    cur = nxt;
                    t0 = t1;
                }
            } else {
                double sp = 0.0;
                double sq = 0.0;
                for (int u = 0; u < na; ++u) {
                    sp += fw[fp + u];
                    sq += fw[fq + u];
                }
                if ((sp > 1.0 && sq < 1.0) || (sp < 1.0 && sq > 1.0)) {
                    /* the bounded sum min(1, sum) bends where the sum crosses 1 */
                    const double t = p + (q - p) * ((1.0 - sp) / (sq - sp));
                    if (t > p) {
                        const int row = pc + n * @N_PIECE@;
                        fw[row] = p;
                        fw[row + 1] = t;
                        fw[row + 2] = ehs_min2(sp, 1.0);
                        fw[row + 3] = 1.0;
                        n += 1;
                    }
                    if (q > t) {
                        const int row = pc + n * @N_PIECE@;
                        fw[row] = t;
                        fw[row + 1] = q;
                        fw[row + 2] = 1.0;
                        fw[row + 3] = ehs_min2(sq, 1.0);
                        n += 1;
                    }
                } else {
                    const int row = pc + n * @N_PIECE@;
                    fw[row] = p;
                    fw[row + 1] = q;
                    fw[row + 2] = ehs_min2(sp, 1.0);
                    fw[row + 3] = ehs_min2(sq, 1.0);
                    n += 1;
                }
            }
        }
    }
    return n;
}

/* exact integral of mu, of (y - ref) mu, and max mu over n pieces */
static inline void ehs_fz_integrate(const double *pieces, int start, int n, double ref,
                                    double *area, double *moment, double *height)
{
    double ar = 0.0;
    double mo = 0.0;
    double he = 0.0;
    for (int k = 0; k < n; ++k) {
        const int row = start + k * @N_PIECE@;
        const double za = pieces[row] - ref;
        const double zb = pieces[row + 1] - ref;
        const double ma = pieces[row + 2];
        const double mb = pieces[row + 3];
        const double h = zb - za;
        ar += 0.5 * h * (ma + mb);
        mo += h * (ma * (2.0 * za + zb) + mb * (za + 2.0 * zb)) * @SIXTH@;
        he = ehs_max2(ehs_max2(he, ma), mb);
    }
    *area = ar;
    *moment = mo;
    *height = he;
}

static inline double ehs_fz_bisector(const double *pieces, int start, int n, double area)
{
    const double target = 0.5 * area;
    const double tol = @BISECT_RTOL@ * area;
    double cum = 0.0;
    double left = 0.0;
    int have_left = 0;
    for (int k = 0; k < n; ++k) {
        const int row = start + k * @N_PIECE@;
        const double ya = pieces[row];
        const double yb = pieces[row + 1];
        const double ma = pieces[row + 2];
        const double mb = pieces[row + 3];
        const double h = yb - ya;
        const double a = 0.5 * h * (ma + mb);
        if (!(a > 0.0)) {
            continue;
        }
        if (have_left) {
            return 0.5 * (left + ya);
        }
        if (cum + a >= target - tol) {
            if (cum + a <= target + tol) {
                left = yb;
                have_left = 1;
            } else {
                const double r = target - cum;
                const double s = (mb - ma) / h;
                const double den = ma + sqrt(ehs_max2(ma * ma + 2.0 * s * r, 0.0));
                const double t = den > 0.0 ? (2.0 * r) / den : 0.0;
                return ya + ehs_min2(ehs_max2(t, 0.0), h);
            }
        }
        cum += a;
    }
    return have_left ? left : (double)NAN;
}

static inline double ehs_fz_mean_of_maximum(const double *pieces, int start, int n, double height)
{
    const double top = height - @MOM_RTOL@ * height;
    double length = 0.0;
    double length_mid = 0.0;
    int n_pts = 0;
    double pt_sum = 0.0;
    double last = (double)NAN;
    for (int k = 0; k < n; ++k) {
        const int row = start + k * @N_PIECE@;
        const double ya = pieces[row];
        const double yb = pieces[row + 1];
        const double ma = pieces[row + 2];
        const double mb = pieces[row + 3];
        if (ma >= top && mb >= top) {
            length += yb - ya;
            length_mid += (yb - ya) * (0.5 * (ya + yb));
        } else if (ma >= top || mb >= top) {
            const double y = ma >= top ? ya : yb;
            if (y != last) {
                n_pts += 1;
                pt_sum += y;
                last = y;
            }
        }
    }
    if (length > 0.0) {
        return length_mid / length;
    }
    return pt_sum / (double)n_pts;
}

/* inference on the inputs already stored at fw[c->w_x ...] */
static inline double ehs_fz_infer_core(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw)
{
    double lo;
    double hi;
    double ref;
    double area;
    double moment;
    double height;
    double y;
    int n;
    for (int i = 0; i < c->n_inputs; ++i) {
        if (isnan(fw[c->w_x + i])) {
            return (double)NAN;
        }
    }
    ehs_fz_fire(c, ftab, itab, fw);
    n = ehs_fz_aggregate(c, ftab, itab, fw);
    lo = ftab[c->f_bp];
    hi = ftab[c->f_bp + c->n_bp - 1];
    ref = 0.5 * (lo + hi);
    ehs_fz_integrate(fw, c->w_pieces, n, ref, &area, &moment, &height);
    if (!(area > 0.0)) {
        return c->default_value;
    }
    if (c->defuzz == @DEFUZZ_CENTROID@) {
        y = ref + moment / area;
    } else if (c->defuzz == @DEFUZZ_BISECTOR@) {
        y = ehs_fz_bisector(fw, c->w_pieces, n, area);
    } else {
        y = ehs_fz_mean_of_maximum(fw, c->w_pieces, n, height);
    }
    /* rounding must not push the result outside the universe */
    return ehs_min2(ehs_max2(y, lo), hi);
}

/* crisp output for n_inputs inputs x[] (ehservo.fuzzy.inference.infer) */
static inline double ehs_fz_infer(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw,
                                  const double *x)
{
    for (int i = 0; i < c->n_inputs; ++i) {
        fw[c->w_x + i] = x[i];
    }
    return ehs_fz_infer_core(c, ftab, itab, fw);
}

/* crisp output of a two-input system (ehservo.fuzzy.inference.infer2); NaN for another size */
static inline double ehs_fz_infer2(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw,
                                   double x0, double x1)
{
    if (c->n_inputs != 2) {
        return (double)NAN;
    }
    fw[c->w_x] = x0;
    fw[c->w_x + 1] = x1;
    return ehs_fz_infer_core(c, ftab, itab, fw);
}
"""

LOOKUP_SOURCE = """\
/* interval i of the sorted breakpoints bp[n] holding x (clipped) and the fraction in it
   (ehservo.fuzzy.lookup.locate) */
static inline double ehs_locate(const double *bp, int n, double x, int *i)
{
    int lo;
    int hi;
    if (x <= bp[0]) {
        *i = 0;
        return 0.0;
    }
    if (x >= bp[n - 1]) {
        *i = n - 2;
        return 1.0;
    }
    lo = 0;
    hi = n - 1;
    while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (bp[mid] <= x) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    *i = lo;
    return (x - bp[lo]) / (bp[lo + 1] - bp[lo]);
}

/* bilinear interpolation of table[i * nc + j] at (x on rows[nr], y on cols[nc]), inputs clipped
   (ehservo.fuzzy.lookup.interp2) */
static inline double ehs_interp2(const double *rows, int nr, const double *cols, int nc, const double *table,
                                 double x, double y)
{
    int i;
    int j;
    double tx;
    double ty;
    double a;
    double b;
    if (isnan(x) || isnan(y)) {
        return (double)NAN;
    }
    tx = ehs_locate(rows, nr, x, &i);
    ty = ehs_locate(cols, nc, y, &j);
    a = (1.0 - ty) * table[i * nc + j] + ty * table[i * nc + j + 1];
    b = (1.0 - ty) * table[(i + 1) * nc + j] + ty * table[(i + 1) * nc + j + 1];
    return (1.0 - tx) * a + tx * b;
}
"""

register_support(Support("design", (DESIGN_STRUCT,), _fill(DESIGN_SOURCE, B_FLOOR=c_double(B_FLOOR_FRACTION))))


def _smooth_kinds() -> dict[str, int]:
    """The codes of the smooth input sets (-1 for a code this version of the fuzzy package lacks)."""
    names = ("GAUSSIAN2", "BELL", "SIGMOID", "ZSHAPE", "SSHAPE")
    return {f"KIND_{n}": int(getattr(_mf, f"KIND_{n}", -1)) for n in names}


def _mamdani_support() -> Support:
    return Support(
        "mamdani",
        (FZ_LAYOUT_STRUCT,),
        _fill(
            MAMDANI_SOURCE,
            KIND_TRAPEZOID=_mf.KIND_TRAPEZOID, KIND_GAUSSIAN=_mf.KIND_GAUSSIAN, **_smooth_kinds(),
            N_MF_PAR=_fz.N_MF_PAR, N_PIECE=_fz.N_PIECE, AND_MIN=_fz.AND_MIN,
            AGG_MAX=_fz.AGG_MAX, IMPL_MIN=_fz.IMPL_MIN, SIXTH=c_double(1.0 / 6.0),
            BISECT_RTOL=c_double(_fz.BISECT_RTOL), MOM_RTOL=c_double(_fz.MOM_RTOL),
            DEFUZZ_CENTROID=_fz.DEFUZZ_CENTROID, DEFUZZ_BISECTOR=_fz.DEFUZZ_BISECTOR,
        ),
    )


register_support(_mamdani_support())
register_support(Support("lookup", (), LOOKUP_SOURCE))
register_support(Support("smc", (), _fill(SMC_SOURCE, TANH=smc.TANH, SAT=smc.SAT), requires=("design",)))


def design_field(name: str, d: DesignVector, doc: str = "the design model (5)") -> CField:
    """A ``<prefix>_design`` member holding a :class:`DesignVector` (for ``ehs_control_gain``, ``ehs_f_hat``)."""
    return CField(name, d, "design", doc)


def fuzzy_fields(name: str, fz: _fz.CompiledMamdani, doc: str = "") -> tuple[tuple[CField, ...], tuple[CField, ...]]:
    """(params, state) fields of a compiled Mamdani system: ``name`` (layout), ``name_ftab``,
    ``name_itab``; state ``name_work``. Call ``ehs_fz_infer2(&p->name, p->name_ftab, p->name_itab,
    s->name_work, x0, x1)`` with support ``"mamdani"``."""
    layout = {m.name: getattr(fz, "default" if m.name == "default_value" else m.name) for m in FZ_LAYOUT_STRUCT.members}
    if np.any(np.abs(np.asarray(fz.itab)) >= 2**31):
        raise ConfigError("export", f"fuzzy system {name!r}: an int table entry does not fit a C int")
    params = (
        CField(name, layout, "fz_layout", doc or "compiled Mamdani system: layout"),
        CField(f"{name}_ftab", np.asarray(fz.ftab, float), "double", "its float tables"),
        CField(f"{name}_itab", np.asarray(fz.itab), "int", "its int tables"),
    )
    state = (CField(f"{name}_work", np.zeros(fz.fwork.size), "double", "scratch of the inference"),)
    return params, state


# --------------------------------------------------------------------------- built-in emitters
def _builtin_emitters() -> None:
    """Register the emitters of the built-in laws (called once, at import)."""
    @register_emitter(smc.SMC)
    def _emit_smc(config: Any, p: Any, ctx: CompileContext) -> CLaw:
        return CLaw(
            params=(
                CField("K", p.K, doc="switching gain", unit="m/s^3"),
                CField("lam", p.lam, doc="sliding-surface pole lambda", unit="1/s"),
                CField("phi", p.phi, doc="boundary-layer thickness", unit="m/s^2"),
                CField("switching", int(p.switching), "int",
                       doc=f"switching function: {smc.TANH} tanh, {smc.SAT} sat, {smc.SGN} sgn"),
                CField("b_hat_factor", p.b_hat_factor, doc="b_hat / b_nominal"),
                design_field("design", p.design),
            ),
            body="""\
const double lam = p->lam;
const double S = lam * lam * m->e1 + 2.0 * lam * m->e2 + m->e3;
const double b_hat = p->b_hat_factor * ehs_control_gain(m->p_L, ehs_sign_of(m->u_prev), &p->design);
const double u_eq = (-lam * lam * m->e2 - 2.0 * lam * m->e3 - ehs_f_hat(m->x, m->v, m->a, &p->design) + m->j_d)
                    / b_hat;
const double u_sw = -p->K / b_hat * ehs_switch(S / p->phi, p->switching);
sig[0] = S;
sig[1] = u_eq;
sig[2] = u_sw;
sig[3] = b_hat;
return u_eq + u_sw;""",
            uses=frozenset({"e1", "e2", "e3", "x", "v", "a", "j_d", "p_L", "u_prev"}),
            support=("smc",),
            checks=(("p->phi > 0.0", "smc.phi > 0"), ("p->b_hat_factor > 0.0", "smc.b_hat_factor > 0"),
                    (f"p->switching >= 0 && p->switching <= {smc.SGN}", "smc.switching is 0, 1 or 2")),
            notes=("b_hat is the nominal b of (5) at the measured p_L with sgn(x_v) from the previous u_cmd"
                   if config.b_hat == "nominal" else
                   f"b_hat = {config.b_hat_factor():.6g} x the nominal b (geometric mean of the +-"
                   f"{config.b_uncertainty:g} bounds)",),
        )

    @register_emitter(fuzzy_pi.FuzzyPI)
    def _emit_fuzzy_pi(config: Any, p: Any, ctx: CompileContext) -> CLaw:
        common = (
            CField("fuzzy_every", int(p.fuzzy_every), "int", doc="update every this many samples"),
            CField("u_fb_max", p.u_fb_max, doc="clamp of u_fb (anti-windup)", unit="V"),
        )
        checks = (("p->fuzzy_every >= 1", "fuzzy_pi.fuzzy_every >= 1"),
                  ("p->u_fb_max >= 0.0", "fuzzy_pi.u_fb_max >= 0"))
        system = _system_note(config)
        if float(getattr(p, "table_n", 0.0)) > 0.0:
            rows = np.asarray(p.tab_e1, float)
            cols = np.asarray(p.tab_e2, float)
            table = np.asarray(p.tab_du, float)
            return CLaw(
                params=(*common,
                        CField("tab_e1", rows, doc="row breakpoints: e1", unit="m"),
                        CField("tab_e2", cols, doc="column breakpoints: e2", unit="m/s"),
                        CField("tab_du", table.ravel(), doc="N_du*du(e1_i, e2_j), row-major", unit="V")),
                state=(CField("u_fb", 0.0, doc="fuzzy PI output", unit="V"),),
                body=_fill(FUZZY_TABLE_BODY, NR=rows.size, NC=cols.size),
                uses=frozenset({"e1", "e2", "k"}), support=("lookup",), checks=checks,
                notes=(f"N_du*du(e1, e2) from the {rows.size} x {cols.size} lookup table the scenario configures "
                       f"(controller.fuzzy-pi.table_n, bilinear, inputs clipped; scalings N_e1 = {p.N_e1:g} 1/m, "
                       f"N_e2 = {p.N_e2:g} s/m, N_du = {p.N_du:g} V are in the table){system}",),
            )
        fz_params, fz_state = fuzzy_fields("fz", p.fz, "the fuzzy map du(E, CE)")
        return CLaw(
            params=(
                CField("N_e1", p.N_e1, doc="position-error scaling", unit="1/m"),
                CField("N_e2", p.N_e2, doc="velocity-error scaling", unit="s/m"),
                CField("N_du", p.N_du, doc="output-increment scaling", unit="V"),
                *common,
                CField("E_lo", getattr(p, "E_lo", -1.0), doc="universe of E: lower end"),
                CField("E_hi", getattr(p, "E_hi", 1.0), doc="universe of E: upper end"),
                CField("CE_lo", getattr(p, "CE_lo", -1.0), doc="universe of CE: lower end"),
                CField("CE_hi", getattr(p, "CE_hi", 1.0), doc="universe of CE: upper end"),
                *fz_params,
            ),
            state=(CField("u_fb", 0.0, doc="fuzzy PI output", unit="V"), *fz_state),
            body="""\
if ((long long)m->k % (long long)p->fuzzy_every == 0) {
    const double E = ehs_min2(ehs_max2(p->N_e1 * m->e1, p->E_lo), p->E_hi);
    const double CE = ehs_min2(ehs_max2(p->N_e2 * m->e2, p->CE_lo), p->CE_hi);
    const double du = ehs_fz_infer2(&p->fz, p->fz_ftab, p->fz_itab, s->fz_work, E, CE);
    s->u_fb = ehs_min2(ehs_max2(s->u_fb + p->N_du * du, -p->u_fb_max), p->u_fb_max);
}
sig[0] = s->u_fb;
return s->u_fb;""",
            uses=frozenset({"e1", "e2", "k"}),
            support=("mamdani",),
            checks=(*checks, ("p->fz.n_inputs == 2", "fuzzy_pi.fz has two inputs")),
            notes=(f"du(E, CE) by exact Mamdani inference (the simulation's algorithm, no sampling){system}",),
        )

    @register_emitter(pid.PID)
    def _emit_pid(config: Any, p: Any, ctx: CompileContext) -> CLaw:
        return CLaw(
            params=(
                CField("Kp", p.Kp, doc="proportional gain", unit="V/m"),
                CField("Ki", p.Ki, doc="integral gain", unit="V/(m*s)"),
                CField("Kd", p.Kd, doc="derivative gain", unit="V*s/m"),
                CField("Tf", p.Tf, doc="derivative filter time constant", unit="s"),
                CField("Kff", p.Kff, doc="velocity feed-forward gain", unit="V/(m/s)"),
                CField("Ts", p.Ts, doc="sample time", unit="s"),
                CField("u_limit", p.u_limit, doc="saturation the anti-windup assumes", unit="V"),
            ),
            state=(CField("I", 0.0, doc="integral part", unit="V"), CField("D", 0.0, doc="derivative part", unit="V"),
                   CField("e_prev", 0.0, doc="previous error", unit="m")),
            body="""\
const double e = -m->e1; /* PID convention: error = reference - measurement */
const double u_p = p->Kp * e;
const double D_new = p->Tf / (p->Tf + p->Ts) * s->D + p->Kd / (p->Tf + p->Ts) * (e - s->e_prev);
double I_try = s->I + p->Ki * p->Ts * e;
const double u_try = p->Kff * m->v_d + u_p + I_try + D_new;
double u;
/* clamping anti-windup: hold the integral while it would push further into saturation */
if ((u_try > p->u_limit && e > 0.0) || (u_try < -p->u_limit && e < 0.0)) {
    I_try = s->I;
}
u = p->Kff * m->v_d + u_p + I_try + D_new;
s->I = I_try;
s->D = D_new;
s->e_prev = e;
sig[0] = u_p;
sig[1] = I_try;
sig[2] = D_new;
return u;""",
            uses=frozenset({"e1", "v_d"}),
            checks=(("p->Tf + p->Ts > 0.0", "pid.Tf + pid.Ts > 0"),),
        )

    @register_emitter(open_loop.OpenLoop)
    def _emit_open_loop(config: Any, p: Any, ctx: CompileContext) -> CLaw:
        u = np.asarray(p.u, float)
        return CLaw(
            params=(CField("u", u, doc="voltage of sample k (the last one held beyond the table)", unit="V"),),
            body="""\
const long long n = (long long)(sizeof p->u / sizeof p->u[0]);
const long long k = (long long)m->k;
(void)sig;
return k < n ? p->u[k] : p->u[n - 1];""",
            uses=frozenset({"k"}),
            notes=(f"open loop: a table of {u.size} voltages at the sample instants ({config.signal}), "
                   "for identification on the rig",),
        )


FUZZY_TABLE_BODY = """\
if ((long long)m->k % (long long)p->fuzzy_every == 0) {
    const double du = ehs_interp2(p->tab_e1, @NR@, p->tab_e2, @NC@, p->tab_du, m->e1, m->e2);
    s->u_fb = ehs_min2(ehs_max2(s->u_fb + du, -p->u_fb_max), p->u_fb_max);
}
sig[0] = s->u_fb;
return s->u_fb;"""


def _system_note(config: Any) -> str:
    """'; fuzzy system NAME (SHA-256 ...)' when the configuration records one."""
    name = getattr(config, "system_name", "")
    sha = getattr(config, "system_sha256", "")
    if not (name or sha):
        return ""
    return f"; fuzzy system {name!r}" + (f" (SHA-256 {sha})" if sha else "")


_builtin_emitters()


# --------------------------------------------------------------------------- the sensor stage
SENSOR_PARAMS = CStruct(
    "sensor_params",
    (
        CMember("Ts", doc="sample time: call <prefix>_step every Ts", unit="s"),
        CMember("quantisation", doc="position resolution; 0 = none", unit="m"),
        CMember("acceleration", "int", doc="velocity/acceleration source: 0 inputs v, a; 1 a from p_L; "
                "2 differentiator of x"),
        CMember("A", doc="piston area (design model)", unit="m^2"),
        CMember("k", doc="load spring stiffness (design model)", unit="N/m"),
        CMember("m", doc="moving mass (design model)", unit="kg"),
        CMember("dmat", length=12, doc="differentiator: Ad (3x3 row-major), Bd (3)"),
    ),
    "The sensor stage (ehservo.control.sensor).",
)
SENSOR_STATE = CStruct(
    "sensor_state",
    (CMember("xf", length=3, doc="differentiator state: x, v, a estimates", unit="m, m/s, m/s^2"),
     CMember("started", "int", doc="1 after the first sample")),
    "State of the sensor stage.",
)
assert (_SensorStage.STATE, _SensorStage.PRESSURE, _SensorStage.DIFFERENTIATOR) == (0, 1, 2)

SENSOR_SOURCE = """\
/* the position as an encoder with resolution q reports it (ehservo.control.sensor.quantise) */
static inline double ehs_quantise(double x, double q)
{
    if (q > 0.0) {
        return q * floor(x / q + 0.5);
    }
    return x;
}

/* the sensor stage (ehservo.control.sensor.measure, without the simulated noise) */
static void PFX_measure(const PFX_sensor_params *sp, PFX_sensor_state *ss, long long k, double u_prev,
                        const PFX_inputs *in, PFX_meas *m)
{
    const double x_m = ehs_quantise(in->x + 0.0, sp->quantisation); /* + 0.0: as the simulation's + noise */
    double v_m = in->v;
    double a_m;
    if (sp->acceleration == @PRESSURE@) { /* from load pressure, friction unknown */
        a_m = (sp->A * in->p_L - sp->k * x_m) / sp->m;
    } else {
        a_m = in->a;
    }
    if (sp->acceleration == @DIFFERENTIATOR@) { /* filtered differentiator of the measured position */
        if (ss->started == 0) {
            ss->xf[0] = x_m;
            ss->xf[1] = 0.0;
            ss->xf[2] = 0.0;
        } else {
            const double *d = sp->dmat;
            const double x0 = ss->xf[0];
            const double x1 = ss->xf[1];
            const double x2 = ss->xf[2];
            ss->xf[0] = d[0] * x0 + d[1] * x1 + d[2] * x2 + d[9] * x_m;
            ss->xf[1] = d[3] * x0 + d[4] * x1 + d[5] * x2 + d[10] * x_m;
            ss->xf[2] = d[6] * x0 + d[7] * x1 + d[8] * x2 + d[11] * x_m;
        }
        v_m = ss->xf[1];
        a_m = ss->xf[2];
    }
    ss->started = 1;
    m->k = (double)k;
    m->t = (double)k * sp->Ts;
    m->x = x_m;
    m->v = v_m;
    m->a = a_m;
    m->p_L = in->p_L;
    m->e1 = x_m - in->x_d;
    m->e2 = v_m - in->v_d;
    m->e3 = a_m - in->a_d;
    m->x_d = in->x_d;
    m->v_d = in->v_d;
    m->a_d = in->a_d;
    m->j_d = in->j_d;
    m->u_prev = u_prev;
}
"""


# --------------------------------------------------------------------------- the export
@dataclasses.dataclass(frozen=True)
class LawC:
    """One law of the export: its names and its C."""

    name: str
    ident: str
    cls: type[Law]
    signals: tuple[tuple[str, str, str], ...]
    c: CLaw


@dataclasses.dataclass(frozen=True)
class CExport:
    """A generated controller: its files and the layout of its structs (for :func:`ctypes_types`)."""

    prefix: str
    files: dict[str, str]
    structs: tuple[CStruct, ...]
    laws: tuple[LawC, ...]
    outputs: tuple[tuple[str, str, str], ...]
    needed: dict[str, str]
    Ts: float
    u_max: float
    scenario_name: str

    @property
    def library_sources(self) -> tuple[str, str]:
        """The two files that make the library (``<prefix>.c``, ``<prefix>_params.c``)."""
        return f"{self.prefix}.c", f"{self.prefix}_params.c"


def _needed_inputs(uses: set[str], accel: str) -> dict[str, str]:
    """Which inputs the controller's output depends on, and why."""
    need: dict[str, list[str]] = {}

    def add(name: str, why: str) -> None:
        if why not in need.setdefault(name, []):
            need[name].append(why)

    if {"x", "e1"} & uses:
        add("x", "position")
    if "e1" in uses:
        add("x_d", "position error")
    if {"v", "e2"} & uses:
        add("x" if accel == "differentiator" else "v", "velocity" + (" (differentiator of x)"
                                                                      if accel == "differentiator" else ""))
    if "e2" in uses:
        add("v_d", "velocity error")
    if {"a", "e3"} & uses:
        if accel == "state":
            add("a", "acceleration")
        elif accel == "pressure":
            add("p_L", "acceleration from the load pressure")
            add("x", "acceleration from the load pressure (spring)")
        else:
            add("x", "acceleration (differentiator of x)")
    if "e3" in uses:
        add("a_d", "acceleration error")
    if "p_L" in uses:
        add("p_L", "control gain b(p_L)")
    for f in ("x_d", "v_d", "a_d", "j_d"):
        if f in uses:
            add(f, "reference")
    return {name: "; ".join(need[name]) for name, _, _ in INPUTS if name in need}


def generate(sc: Scenario, prefix: str = DEFAULT_PREFIX) -> CExport:
    """The C export of ``sc``'s controller (nothing is written; see :func:`write`).

    Raises :class:`ConfigError` for a law without an emitter (naming the law and how to
    add one) or an invalid ``prefix``.
    """
    _check_ident(prefix, "prefix", "--prefix")
    if len(prefix) > MAX_PREFIX:
        raise ConfigError("--prefix", f"must be at most {MAX_PREFIX} characters, got {len(prefix)}")
    if prefix.startswith("ehs_"):
        raise ConfigError("--prefix", "must not start with 'ehs_' (the generated code's internal names)")
    spec = sc.controller
    sim = sc.sim
    n_samples = max(round(sim.t_end / spec.Ts), 1)
    design = sc.design_model_numbers()
    cc = spec.compile(design, n_samples + 1)
    ctx = CompileContext(design=design, Ts=spec.Ts, n_samples=n_samples + 1)
    laws: list[LawC] = []
    names: set[str] = {n for n, _, _ in (*TOP_OUTPUTS, *SENSOR_OUTPUTS)}
    for ls, params in zip(spec.laws, cc.params):
        emit = emitter_for(ls.law, f"controller.{ls.law.name}")
        claw = emit(ls.config, params, ctx)
        sig = tuple((s.name, s.unit, s.doc) for s in ls.law.signals)
        for s, _, _ in sig:
            _check_ident(s, f"signal of law {ls.law.name!r}")
            if s in names:
                raise ConfigError(f"controller.{ls.law.name}", f"signal {s!r} appears twice in the outputs")
            names.add(s)
        for f in (*claw.params, *claw.state):
            _check_ident(f.name, f"member of law {ls.law.name!r}")
        for s in claw.support:
            if s not in _SUPPORT:
                raise ConfigError(f"controller.{ls.law.name}", f"unknown C support block {s!r}")
        bad = claw.uses - set(MEAS_FIELDS)
        if bad:
            raise ConfigError(f"controller.{ls.law.name}", f"uses unknown measurement fields {sorted(bad)}")
        laws.append(LawC(ls.law.name, law_ident(ls.law.name), ls.law, sig, claw))
    idents = [lc.ident for lc in laws]
    if len(set(idents)) != len(idents) or {"sensor", "k", "u_prev", "u_max"} & set(idents):
        raise ConfigError("controller.laws", f"law names give clashing C names: {idents}")
    outputs = (*TOP_OUTPUTS, *SENSOR_OUTPUTS, *(s for lc in laws for s in lc.signals))
    uses: set[str] = set()
    for lc in laws:
        uses |= lc.c.uses
    stage = _SensorStage.of(sc)
    needed = _needed_inputs(uses, stage.source)
    g = _Gen(prefix, sc, laws, stage, outputs, needed, design.u_max)
    return CExport(
        prefix=prefix, files=g.files(), structs=g.structs(), laws=tuple(laws), outputs=outputs, needed=needed,
        Ts=spec.Ts, u_max=design.u_max, scenario_name=sc.name,
    )


def write(export: CExport, out_dir: str | Path, key: str = "--out") -> list[Path]:
    """Write the export's files into ``out_dir`` (all or none: :func:`ehservo.outputs.write_files_atomically`)."""
    from ehservo.outputs import check_output_dir, write_files_atomically

    out = check_output_dir(out_dir, key=key)
    write_files_atomically(out, export.files, key=key)
    return [out / name for name in export.files]


# --------------------------------------------------------------------------- text generation
class _Gen:
    def __init__(self, prefix: str, sc: Scenario, laws: list[LawC], sensor: Any,
                 outputs: tuple[tuple[str, str, str], ...], needed: dict[str, str], u_max: float) -> None:
        self.P = prefix
        self.sc = sc
        self.laws = laws
        self.sensor = sensor
        self.outputs = outputs
        self.needed = needed
        self.u_max = u_max
        self.support = self._support_order()
        self._structs = self._build_structs()

    # -- structure -------------------------------------------------------------------
    def _support_order(self) -> list[Support]:
        order: list[Support] = []

        def visit(name: str) -> None:
            s = _SUPPORT[name]
            for r in s.requires:
                visit(r)
            if s not in order:
                order.append(s)

        for lc in self.laws:
            for s in lc.c.support:
                visit(s)
        return order

    def law_structs(self, lc: LawC) -> tuple[CStruct | None, CStruct | None]:
        doc = f'law "{lc.name}" ({lc.cls.__module__}:{lc.cls.__qualname__})'
        ps = CStruct(f"{lc.ident}_params", tuple(f.member() for f in lc.c.params), f"Parameters of {doc}.")
        ss = CStruct(f"{lc.ident}_state", tuple(f.member() for f in lc.c.state), f"State of {doc}.")
        return (ps if ps.members else None), (ss if ss.members else None)

    def structs(self) -> tuple[CStruct, ...]:
        return self._structs

    def _build_structs(self) -> tuple[CStruct, ...]:
        out: list[CStruct] = [st for s in self.support for st in s.structs]
        out += [SENSOR_PARAMS, SENSOR_STATE]
        top_p = [CMember("u_max", doc="input saturation of the command (design model)", unit="V"),
                 CMember("sensor", "sensor_params")]
        top_s = [CMember("k", "long long", doc="samples since init"),
                 CMember("u_prev", doc="u_cmd of the previous sample", unit="V"),
                 CMember("sensor", "sensor_state")]
        for lc in self.laws:
            ps, ss = self.law_structs(lc)
            if ps is not None:
                out.append(ps)
                top_p.append(CMember(lc.ident, ps.name, doc=f'law "{lc.name}"'))
            if ss is not None:
                out.append(ss)
                top_s.append(CMember(lc.ident, ss.name, doc=f'law "{lc.name}"'))
        out.append(CStruct("params", tuple(top_p), "All parameters (const: pass <prefix>_params_default())."))
        out.append(CStruct("state", tuple(top_s), "All state (owned by the caller; set by <prefix>_init)."))
        out.append(CStruct("inputs", tuple(CMember(n, doc=d, unit=u) for n, u, d in INPUTS),
                           "Measurements and reference of one sample (SI units)."))
        out.append(CStruct("outputs", tuple(CMember(n, doc=d, unit=u) for n, u, d in self.outputs),
                           "Command and diagnostic signals of one sample (SI units)."))
        known = set(_C_TYPES) | {st.name for st in out}
        for st in out:
            for m in st.members:
                if m.ctype not in known:
                    raise ConfigError("export", f"member {st.name}.{m.name} has type {m.ctype!r}: not double, int, "
                                      "long long or a struct of the support blocks it names")
        return tuple(out)

    def files(self) -> dict[str, str]:
        P = self.P
        return {
            f"{P}.h": self.header(),
            f"{P}.c": self.source(),
            f"{P}_params.c": self.params_source(),
            "example_main.c": self.example(),
            "README.md": self.readme(),
            "scenario.json": self.scenario_json(),
        }

    # -- pieces ----------------------------------------------------------------------
    def sub(self, text: str) -> str:
        return text.replace("PFX_", self.P + "_")

    def provenance(self) -> str:
        from ehservo import __version__

        sc = self.sc
        laws = " + ".join(lc.name for lc in self.laws)
        return _comment(f"Generated by ehservo {__version__} (ehservo export c) from scenario '{sc.name}' "
                        f"({sc.source}): controller {laws}, Ts = {sc.controller.Ts:g} s.")

    def struct_text(self, st: CStruct) -> str:
        doc = _comment(st.doc.replace("<prefix>", self.P))
        lines = [f"/* {doc} */", "typedef struct {"] if doc else ["typedef struct {"]
        for m in st.members:
            ctype = m.ctype if m.ctype in _C_TYPES else f"{self.P}_{m.ctype}"
            decl = f"    {ctype} {m.name}" + (f"[{m.length}]" if m.length else "") + ";"
            note = _comment((m.doc + (f" [{m.unit}]" if m.unit else "")).replace("<prefix>", self.P))
            lines.append(f"{decl:<44} /* {note} */" if note else decl)
        lines.append(f"}} {self.P}_{st.name};")
        return "\n".join(lines)

    def header(self) -> str:
        P, U = self.P, self.P.upper()
        structs = "\n\n".join(self.struct_text(s) for s in self.structs())
        return f"""\
/* {self.provenance()}
   Portable C99: no allocation, no mutable static data, double precision. See README.md. */
#ifndef {U}_H
#define {U}_H

#ifdef __cplusplus
extern "C" {{
#endif

/* sample time [s]: call {P}_step once every {U}_TS seconds */
#define {U}_TS {c_double(self.sc.controller.Ts)}
/* acceleration sources of {P}_params.sensor.acceleration */
#define {U}_ACCEL_STATE {_SensorStage.STATE}
#define {U}_ACCEL_PRESSURE {_SensorStage.PRESSURE}
#define {U}_ACCEL_DIFFERENTIATOR {_SensorStage.DIFFERENTIATOR}

{structs}

/* Reset the state; returns 0, or the number (1, 2, ...) of the first parameter check that fails
   (README.md lists them). Call before the first sample. */
int {P}_init({P}_state *s, const {P}_params *p);

/* One controller sample: in = the measurements and the reference at t_k = k*Ts; out = the command
   to apply until t_(k+1) (out->u) and diagnostic signals. */
void {P}_step({P}_state *s, const {P}_params *p, const {P}_inputs *in, {P}_outputs *out);

/* The parameters of the scenario (read-only; copy the struct to change a value). */
const {P}_params *{P}_params_default(void);

#ifdef __cplusplus
}}
#endif

#endif /* {U}_H */
"""

    def law_function(self, lc: LawC) -> str:
        P = self.P
        ps, ss = self.law_structs(lc)
        args = []
        if ps is not None:
            args.append(f"const {P}_{ps.name} *p")
        if ss is not None:
            args.append(f"{P}_{ss.name} *s")
        args += [f"const {P}_meas *m", "double *sig"]
        body = textwrap.indent(textwrap.dedent(lc.c.body).strip("\n"), "    ")
        return (f"/* {_comment(f'law {lc.name!r} ({lc.cls.__module__}:{lc.cls.__qualname__})')} */\n"
                f"static double {P}_law_{lc.ident}({', '.join(args)})\n{{\n"
                f"    (void)m;\n    (void)sig;\n{body}\n}}\n")

    def source(self) -> str:
        P = self.P
        meas = "\n".join(f"    double {f};" for f in MEAS_FIELDS)
        support = "\n".join(self.sub(s.source) for s in self.support if s.source)
        laws = "\n".join(self.law_function(lc) for lc in self.laws)
        init_lines = ["    s->k = 0;", "    s->u_prev = 0.0;", "    s->sensor.xf[0] = 0.0;",
                      "    s->sensor.xf[1] = 0.0;", "    s->sensor.xf[2] = 0.0;", "    s->sensor.started = 0;"]
        for lc in self.laws:
            for f in lc.c.state:
                init_lines += self.assign(f"s->{lc.ident}.{f.name}", f)
        checks = self.checks()
        check_lines = []
        for i, (cond, msg) in enumerate(checks, 1):
            check_lines.append(f"    if (!({cond})) {{\n        return {i}; /* requires {_comment(msg)} */\n    }}")
        step_lines = []
        for lc in self.laws:
            ps, ss = self.law_structs(lc)
            args = ([f"&p->{lc.ident}"] if ps else []) + ([f"&s->{lc.ident}"] if ss else [])
            n = len(lc.signals)
            if n:
                step_lines.append(f"    {{\n        double sig[{n}];")
                step_lines.append(f"        u += {P}_law_{lc.ident}({', '.join([*args, '&m', 'sig'])});")
                step_lines += [f"        out->{name} = sig[j];".replace("[j]", f"[{j}]")
                               for j, (name, _, _) in enumerate(lc.signals)]
                step_lines.append("    }")
            else:
                step_lines.append(f"    u += {P}_law_{lc.ident}({', '.join([*args, '&m', '(double *)0'])});")
        sensor_src = self.sub(_fill(SENSOR_SOURCE, PRESSURE=_SensorStage.PRESSURE,
                                             DIFFERENTIATOR=_SensorStage.DIFFERENTIATOR))
        init_body = "\n".join(init_lines)
        checks_body = "\n".join(check_lines)
        step_body = "\n".join(step_lines)
        return f"""\
/* {self.provenance()}
   A line-by-line port of the compiled laws: the same IEEE double operations in the same order
   (compile without -ffast-math; with clang or on targets with fused multiply-add also use
   -ffp-contract=off) reproduce the simulation's command. */
#include <math.h>

#include "{P}.h"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* what every law sees at one sample (ehservo.control.base.Meas; SI units, errors = measured - reference) */
typedef struct {{
{meas}
}} {P}_meas;

{CORE_SOURCE}
{sensor_src}
{support}
{laws}
int {P}_init({P}_state *s, const {P}_params *p)
{{
{checks_body}
{init_body}
    return 0;
}}

void {P}_step({P}_state *s, const {P}_params *p, const {P}_inputs *in, {P}_outputs *out)
{{
    {P}_meas m;
    double u = 0.0;
    {P}_measure(&p->sensor, &s->sensor, s->k, s->u_prev, in, &m);
    out->x_meas = m.x;
    out->e1 = m.e1;
    out->e2 = m.e2;
    out->e3 = m.e3;
{step_body}
    out->u_cmd = u;
    out->u = ehs_min2(ehs_max2(u, -p->u_max), p->u_max);
    s->u_prev = u;
    s->k += 1;
}}
"""

    def checks(self) -> list[tuple[str, str]]:
        """(C condition, message) of every parameter check of init, in order."""
        D = _SensorStage.DIFFERENTIATOR
        checks = [("p->sensor.Ts > 0.0", "sensor.Ts > 0"),
                  ("p->sensor.quantisation >= 0.0", "sensor.quantisation >= 0"),
                  (f"p->sensor.acceleration >= 0 && p->sensor.acceleration <= {D}", "sensor.acceleration is 0, 1 or 2"),
                  ("p->sensor.m > 0.0", "sensor.m > 0"),
                  (f"p->sensor.acceleration != {D} || p->sensor.dmat[11] > 0.0",
                   "sensor.dmat is set if sensor.acceleration = 2 (export with controller.estimator.type = "
                   "'differentiator')"),
                  ("p->u_max >= 0.0", "u_max >= 0")]
        for lc in self.laws:
            checks += [(self.law_check(lc, c), m) for c, m in lc.c.checks]
        return checks

    def law_check(self, lc: LawC, cond: str) -> str:
        return re.sub(r"\bp->", f"p->{lc.ident}.", cond)

    def assign(self, target: str, f: CField) -> list[str]:
        if f.ctype not in _C_TYPES:
            raise ConfigError("export", f"state member {f.name!r}: only double/int arrays and scalars are supported")
        lit = c_double if f.ctype == "double" else _c_int
        if f.length:
            vals = np.asarray(f.value).ravel()
            if vals.size == 0:
                vals = np.zeros(1)
            if np.all(vals == vals[0]):
                return [f"    for (int i = 0; i < {vals.size}; ++i) {{\n        {target}[i] = {lit(vals[0])};\n    }}"]
            return [f"    {target}[{i}] = {lit(v)};" for i, v in enumerate(vals)]
        return [f"    {target} = {lit(f.value)};"]

    def init_value(self, ctype: str, value: Any, length: int, indent: str) -> str:
        """A C initialiser for one member."""
        if ctype in _C_TYPES:
            lit = c_double if ctype == "double" else _c_int
            if length:
                vals = np.asarray(value).ravel()
                if vals.size > MAX_ARRAY:
                    raise ConfigError("export", f"an array of {vals.size} values is too large (max {MAX_ARRAY})")
                if vals.size == 0:
                    vals = np.zeros(1)
                items = [lit(v) for v in vals]
                rows = [", ".join(items[i:i + 6]) for i in range(0, len(items), 6)]
                inner = (",\n" + indent + "    ").join(rows)
                return "{\n" + indent + "    " + inner + "\n" + indent + "}"
            return lit(value)
        st = next(s for s in self.structs() if s.name == ctype)
        return self.init_struct(st, _as_mapping(value), indent)

    def init_struct(self, st: CStruct, values: Mapping[str, Any], indent: str) -> str:
        missing = [m.name for m in st.members if m.name not in values]
        if missing:
            raise ConfigError("export", f"no value for {st.name} members {missing}")
        parts = []
        inner = indent + "    "
        for m in st.members:
            parts.append(f"{inner}.{m.name} = {self.init_value(m.ctype, values[m.name], m.length, inner)}")
        return "{\n" + ",\n".join(parts) + "\n" + indent + "}"

    def params_values(self) -> dict[str, Any]:
        sp = self.sensor
        values: dict[str, Any] = {
            "u_max": self.u_max,
            "sensor": {"Ts": sp.Ts, "quantisation": sp.quantisation, "acceleration": int(sp.acceleration),
                       "A": sp.A, "k": sp.k, "m": sp.m, "dmat": np.asarray(sp.dmat, float)},
        }
        for lc in self.laws:
            if lc.c.params:
                values[lc.ident] = {f.name: f.value for f in lc.c.params}
        return values

    def params_source(self) -> str:
        P = self.P
        top = next(s for s in self.structs() if s.name == "params")
        init = self.init_struct(top, self.params_values(), "    ")
        return f"""\
/* {self.provenance()}
   The scenario's compiled controller parameters (SI units). Regenerate with 'ehservo export c'
   rather than editing: derived numbers (design model, fuzzy tables) depend on each other. */
#include <math.h>

#include "{P}.h"

const {P}_params *{P}_params_default(void)
{{
    static const {P}_params params = {init};
    return &params;
}}
"""

    def example(self) -> str:
        P = self.P
        fields = ", ".join(f"&in.{n}" for n, _, _ in INPUTS)
        fmt = " ".join("%lf" for _ in INPUTS)
        return f"""\
/* Host example: reads one sample per line, '{" ".join(n for n, _, _ in INPUTS)}' (SI units),
   prints 'u u_cmd' per line. Build: cc -std=c99 -O2 example_main.c {P}.c {P}_params.c -lm */
#include <stdio.h>

#include "{P}.h"

int main(void)
{{
    {P}_state state;
    {P}_inputs in;
    {P}_outputs out;
    const {P}_params *params = {P}_params_default();
    int rc = {P}_init(&state, params);
    if (rc != 0) {{
        fprintf(stderr, "{P}_init: parameter check %d failed\\n", rc);
        return 1;
    }}
    while (scanf("{fmt}", {fields}) == {len(INPUTS)}) {{
        {P}_step(&state, params, &in, &out);
        printf("%.17g %.17g\\n", out.u, out.u_cmd);
    }}
    return 0;
}}
"""

    def param_rows(self, path: str, st: CStruct, values: Mapping[str, Any]) -> list[str]:
        """README rows of a parameter struct (small nested structs expanded, tables summarised)."""
        rows = []
        for mm in st.members:
            v = values[mm.name]
            name = f"{path}.{mm.name}"
            doc = mm.doc.replace("<prefix>", self.P)
            if mm.ctype not in _C_TYPES:
                sub = next(s for s in self.structs() if s.name == mm.ctype)
                if len(sub.members) <= MAX_README_STRUCT:
                    rows += self.param_rows(name, sub, _as_mapping(v))
                else:
                    rows.append(f"| `{name}` | (struct) | - | {doc} |")
                continue
            if mm.length:
                shown = f"({mm.length} values)"
            else:
                shown = c_double(v) if mm.ctype == "double" else str(int(v))
            rows.append(f"| `{name}` | {shown} | {mm.unit or '-'} | {doc} |")
        return rows

    def scenario_json(self) -> str:
        from ehservo.sim.result import to_jsonable

        return json.dumps(to_jsonable(self.sc.resolved_config()), indent=2, sort_keys=True) + "\n"

    def readme(self) -> str:
        P = self.P
        sc = self.sc
        spec = sc.controller
        laws = " + ".join(f"`{lc.name}`" for lc in self.laws)
        in_rows = "\n".join(
            f"| `{n}` | {u} | {d} | {'**yes**: ' + self.needed[n] if n in self.needed else 'no (set 0)'} |"
            for n, u, d in INPUTS
        )
        out_rows = "\n".join(f"| `{n}` | {u} | {d} |" for n, u, d in self.outputs)
        p_rows = []
        values = self.params_values()
        top = next(s for s in self.structs() if s.name == "params")
        for m in top.members:
            if m.name == "u_max":
                p_rows.append(f"| `u_max` | {c_double(values['u_max'])} | V | {m.doc} |")
                continue
            st = next(s for s in self.structs() if s.name == m.ctype)
            p_rows += self.param_rows(m.name, st, values[m.name])
        checks = [m for _, m in self.checks()]
        check_rows = "\n".join(f"{i}. {c}" for i, c in enumerate(checks, 1))
        notes = [n for lc in self.laws for n in lc.c.notes]
        if self.sensor.noise_std > 0.0:
            notes.append(f"the scenario simulates position noise (sensing.position.noise_std = "
                         f"{self.sensor.noise_std:g} m): that is the simulated sensor, not part of the controller; "
                         f"the C reads the real sensor")
        note_text = "\n".join(f"- {n}" for n in notes) or "- (none)"
        accel = self.sensor.source
        return f"""\
# Controller `{P}`: {laws} of scenario `{sc.name}`

{self.provenance()}

Portable C99 (no allocation, no mutable static data, double precision, only `<math.h>`). It is a
line-by-line port of ehservo's compiled controller: the sensor stage, each law, the sum u_cmd and
the input saturation u = clamp(u_cmd, ±u_max). With IEEE double arithmetic it reproduces the
simulation's command bit for bit (ehservo's tests compare full paper runs: ≤ 1e-12 V).

| file | content |
|---|---|
| `{P}.h` | types and API |
| `{P}.c` | the algorithm |
| `{P}_params.c` | the scenario's parameters (`{P}_params_default()`) |
| `example_main.c` | host example: inputs per line on stdin, `u u_cmd` per line out |
| `scenario.json` | the resolved scenario it was generated from |

## Build

```sh
cc -std=c99 -Wall -Wextra -Werror -pedantic -O2 -c {P}.c {P}_params.c
cc -std=c99 -O2 example_main.c {P}.c {P}_params.c -lm -o example   # host check
```

Compile without `-ffast-math`; with clang, or on a target with fused multiply-add, add
`-ffp-contract=off` for results identical to the simulation (they differ in the last bits otherwise,
which is harmless for control but breaks a bit-for-bit comparison). Link with `-lm`.

## Call it every Ts = {spec.Ts:g} s

```c
#include "{P}.h"

static {P}_state state; /* one per controller instance */
const {P}_params *params = {P}_params_default();

/* once, before the first sample */
if ({P}_init(&state, params) != 0) {{ /* a parameter check failed */ }}

/* every Ts (timer interrupt / RT task), right after sampling the sensors */
{P}_inputs in = {{ x, v, a, p_L, x_d, v_d, a_d, j_d }};
{P}_outputs out;
{P}_step(&state, params, &in, &out);
write_dac(out.u); /* hold until the next sample */
```

The simulation applies `out.u` at the sampling instant t_k = k·Ts and holds it until t_(k+1)
(zero-order hold, no computation delay); keep the real delay small against Ts. Sample k is counted
from `{P}_init` (the fuzzy PI's update period and an open-loop table use it). To change a parameter,
copy `*params` into your own `{P}_params` and edit it, then call `{P}_init` again (it checks them).

## Inputs (`{P}_inputs`, SI units)

Velocity and acceleration source of this export: **{accel}**
(`sensor.acceleration` = {int(self.sensor.acceleration)}: 0 = the inputs `v`, `a`; 1 = a = (A·p_L − k·x)/m
from the load pressure; 2 = a filtered differentiator of `x`, which then also gives the velocity).

| input | unit | meaning | needed |
|---|---|---|---|
{in_rows}

Inputs marked "no" do not change `u`; they only enter diagnostic outputs (e2, e3). The
reference x_d..j_d is the trajectory and its first three derivatives at t_k.

## Outputs (`{P}_outputs`, SI units)

| output | unit | meaning |
|---|---|---|
{out_rows}

## Parameters (`{P}_params_default()`)

| parameter | value | unit | meaning |
|---|---|---|---|
{chr(10).join(p_rows)}

`{P}_init` returns the number of the first of these requirements that fails (0 = all hold):

{check_rows}

## Notes

{note_text}
- The saturation uses the design model's valve range u_max = {self.u_max:g} V.
- Sensor noise is not part of the deployed controller: in the simulation it models the sensor;
  on the rig the sensor brings its own. Quantisation (`sensor.quantisation`) is applied to `x` as
  configured (idempotent if `x` already comes in encoder counts of that size).
"""


# --------------------------------------------------------------------------- building and loading
def ctypes_types(export: CExport) -> dict[str, type[ctypes.Structure]]:
    """ctypes mirrors of the export's structs, by struct name ("params", "state", "inputs", "outputs", ...).

    Built from the same member lists the header is written from; :class:`CController`
    checks them against the compiler's ``sizeof``/``offsetof`` when the library has the
    layout probe (:func:`compile_shared` adds it).
    """
    out: dict[str, type[ctypes.Structure]] = {}
    for st in export.structs:
        fields: list[tuple[str, Any]] = []
        for m in st.members:
            base: Any = _C_TYPES[m.ctype] if m.ctype in _C_TYPES else out[m.ctype]
            fields.append((m.name, base * m.length if m.length else base))
        out[st.name] = type(f"{export.prefix}_{st.name}", (ctypes.Structure,), {"_fields_": fields})
    return out


def layout_probe_source(export: CExport) -> str:
    """C source of ``size_t <prefix>_layout_probe(int i)``: sizeof and offsetof of every struct member, in order."""
    P = export.prefix
    items: list[str] = []
    for st in export.structs:
        items.append(f"sizeof({P}_{st.name})")
        items += [f"offsetof({P}_{st.name}, {m.name})" for m in st.members]
    body = ",\n        ".join(items)
    return f"""\
#include <stddef.h>

#include "{P}.h"

size_t {P}_layout_probe(int i);

size_t {P}_layout_probe(int i)
{{
    static const size_t table[] = {{
        {body}
    }};
    return (i >= 0 && (size_t)i < sizeof table / sizeof table[0]) ? table[i] : (size_t)-1;
}}
"""


def compile_shared(src_dir: str | Path, export: CExport, lib: str | Path | None = None, *, cc: str | None = None,
                   flags: Sequence[str] = CFLAGS, probe: bool = True) -> Path:
    """Compile the export in ``src_dir`` into a shared library (``cc`` or $CC, default ``cc``).

    With ``probe`` the layout probe is compiled in (from a temporary file) so
    :class:`CController` can check its ctypes mirrors. Raises :class:`CompileError` with
    the compiler's output.
    """
    src = Path(src_dir)
    compiler = cc or os.environ.get("CC") or "cc"
    if shutil.which(compiler) is None:
        raise CompileError(f"C compiler {compiler!r} not found (set $CC)")
    target = Path(lib) if lib is not None else src / f"lib{export.prefix}.so"
    with tempfile.TemporaryDirectory(prefix="ehservo-cbuild-") as tmp:
        sources = [str(src / name) for name in export.library_sources]
        if probe:
            pf = Path(tmp) / "layout_probe.c"
            pf.write_text(layout_probe_source(export), encoding="utf-8")
            sources.append(str(pf))
        cmd = [compiler, *flags, *SHARED_FLAGS, "-I", str(src), *sources, "-o", str(target), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise CompileError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")
    return target


class CController:
    """A compiled export loaded with ctypes, usable as the ``controller`` of
    :func:`ehservo.sim.engine.simulate_reference` (``reset()``, ``step(k, outputs, ref) -> u_cmd``).

    ``record=True`` keeps every sample's outputs (:meth:`recorded`).
    """

    def __init__(self, lib: str | Path, export: CExport, *, record: bool = False) -> None:
        self.export = export
        self.lib = ctypes.CDLL(str(Path(lib).resolve()))
        self.types = ctypes_types(export)
        P = export.prefix
        T = self.types
        self._init = getattr(self.lib, f"{P}_init")
        self._init.argtypes = [ctypes.POINTER(T["state"]), ctypes.POINTER(T["params"])]
        self._init.restype = ctypes.c_int
        self._step = getattr(self.lib, f"{P}_step")
        self._step.argtypes = [ctypes.POINTER(T["state"]), ctypes.POINTER(T["params"]),
                               ctypes.POINTER(T["inputs"]), ctypes.POINTER(T["outputs"])]
        self._step.restype = None
        default = getattr(self.lib, f"{P}_params_default")
        default.argtypes = []
        default.restype = ctypes.POINTER(T["params"])
        self._check_layout()
        self.params = T["params"]()
        ctypes.pointer(self.params)[0] = default()[0]  # a copy the caller may edit
        self.state = T["state"]()
        self.inputs = T["inputs"]()
        self.out = T["outputs"]()
        self.record = record
        self._rows: list[tuple[float, ...]] = []
        self._names = tuple(n for n, _, _ in export.outputs)
        self.reset()

    def _check_layout(self) -> None:
        probe = getattr(self.lib, f"{self.export.prefix}_layout_probe", None)
        if probe is None:
            return
        probe.argtypes = [ctypes.c_int]
        probe.restype = ctypes.c_size_t
        i = 0
        for st in self.export.structs:
            cls = self.types[st.name]
            got = [ctypes.sizeof(cls)] + [getattr(cls, m.name).offset for m in st.members]
            want = [probe(i + j) for j in range(len(got))]
            i += len(got)
            if got != want:
                raise CompileError(f"struct {st.name}: ctypes layout {got} != C layout {want}")

    def reset(self) -> None:
        rc = self._init(ctypes.byref(self.state), ctypes.byref(self.params))
        if rc != 0:
            raise ConfigError("export", f"{self.export.prefix}_init: parameter check {rc} failed")
        self._rows.clear()

    def step_inputs(self, *values: float) -> Any:
        """One sample from the inputs in :data:`INPUTS` order; returns the outputs struct."""
        for (name, _, _), v in zip(INPUTS, values, strict=True):
            setattr(self.inputs, name, float(v))
        self._step(ctypes.byref(self.state), ctypes.byref(self.params), ctypes.byref(self.inputs),
                   ctypes.byref(self.out))
        if self.record:
            self._rows.append(tuple(getattr(self.out, n) for n in self._names))
        return self.out

    def step(self, k: int, outputs: Sequence[float], ref: Sequence[float]) -> float:
        """The simulate_reference interface: plant outputs (x, v, a, p_L, ...), reference row (x_d..j_d)."""
        if k != self.state.k:
            raise ValueError(f"sample {k} out of order: the C controller is at sample {self.state.k}")
        out = self.step_inputs(outputs[0], outputs[1], outputs[2], outputs[3], ref[0], ref[1], ref[2], ref[3])
        return float(out.u_cmd)

    def recorded(self) -> dict[str, np.ndarray]:
        """The outputs of every sample since the last reset (``record=True``), by name."""
        arr = np.array(self._rows, float).reshape(-1, len(self._names))
        return {n: arr[:, j].copy() for j, n in enumerate(self._names)}
