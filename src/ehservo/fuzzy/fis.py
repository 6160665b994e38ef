"""MATLAB's ``.fis`` text format: read (strictly) and write Mamdani and Sugeno systems.

The format (Fuzzy Logic Toolbox ``readfis``/``writefis``, also read by GNU Octave's
fuzzy-logic-toolkit)::

    [System]
    Name='paper'
    Type='mamdani'
    Version=2.0
    NumInputs=2
    NumOutputs=1
    NumRules=4
    AndMethod='min'
    OrMethod='max'
    ImpMethod='min'
    AggMethod='max'
    DefuzzMethod='centroid'

    [Input1]
    Name='E'
    Range=[-1 1]
    NumMFs=2
    MF1='N':'trimf',[-1 -1 1]
    MF2='P':'trimf',[-1 1 1]

    [Output1]
    ...

    [Rules]
    1 1, 4 (1) : 1

A rule line lists one membership-function index per input (0 = the input does not
matter), then one per output, the weight in parentheses and the connective (1 = AND,
2 = OR). Lines starting with ``%`` or ``#`` and blank lines are ignored.

What the engine runs, and therefore what is read (anything else is a
:class:`~ehservo.errors.ConfigError` naming the file, the line and what is supported):

* ``Type='mamdani'`` or ``Type='sugeno'``, one output;
* ``AndMethod`` ``min``/``prod``; ``ImpMethod`` ``min``/``prod``; ``AggMethod`` ``max``
  (MATLAB's ``sum`` is the plain sum of the implied sets, which the exact engine does
  not compute, and ``probor`` neither); ``DefuzzMethod`` ``centroid``, ``bisector``,
  ``mom`` — all computed exactly, without sampling;
* input sets ``trimf``, ``trapmf``, ``linzmf``, ``linsmf`` (exact, piecewise linear) and
  ``gaussmf``, ``gauss2mf``, ``gbellmf``, ``sigmf``, ``zmf``, ``smf``, ``pimf`` (closed
  form); output sets only the piecewise-linear ones (``trimf``, ``trapmf``, ``linzmf``,
  ``linsmf``), which is what makes the centroid exact;
* rules with weights in [0, 1], AND or OR connectives, NOT (a negative index: ``-k`` is
  NOT term ``k``, membership ``1 − μ_k``). A Mamdani OR rule with ``OrMethod='max'`` is
  read as one rule per antecedent term, which is exact with max aggregation
  (max_i(w·μ_i) = w·max_i μ_i) and keeps the canonical text of such files as it was;
  otherwise OR rules are evaluated as such with the ``OrMethod``. Hedges (fractional
  indices) are errors;
* Sugeno: ``AndMethod`` ``min``/``prod``, ``OrMethod`` ``max``/``probor``, ``ImpMethod='prod'``,
  ``AggMethod='sum'`` (what MATLAB writes; the only meaning a Sugeno system has),
  ``DefuzzMethod`` ``wtaver``/``wtsum``; output functions ``constant`` ``[c]`` and
  ``linear`` ``[a_1 … a_n c]`` (:mod:`ehservo.fuzzy.sugeno`).

Shoulders: a ``trapmf [a b c d]`` whose plateau reaches the end of the universe
(``b <= lo``, or ``c >= hi``), a ``trimf [a a c]`` with ``a <= lo`` (or ``trimf [a c c]``
with ``c >= hi``), ``linzmf`` and ``linsmf`` are read as a
:class:`~ehservo.fuzzy.membership.LeftShoulder` / :class:`~ehservo.fuzzy.membership.RightShoulder`:
the same function on the universe, where every set is evaluated (inputs are clipped to
it, output sets truncated to it). The writer writes a shoulder as a ``trapmf`` whose
plateau extends one universe width beyond the end (``LeftShoulder(-1, 1)`` on [-1, 1] is
``trapmf [-5 -3 -1 1]``), which MATLAB and Octave read (Octave's toolkit refuses vertical
edges), so ``parse_fis(write_fis(s)) == s`` for every system the reader produces and for
the paper's system (tested). A set that is 1 on the whole universe reads as a
``LeftShoulder``.

Differences from MATLAB/Octave's *evaluation* (not the file): inputs outside the range
are clipped to it (MATLAB warns, Octave extrapolates the sets), and the output is
computed exactly rather than on a sampled output universe (MATLAB 101 points by
default); see ``tests/integration/test_fuzzy_octave.py`` for the agreement.
"""

from __future__ import annotations

import functools
import math
import os
import re
from dataclasses import dataclass, field

from ehservo.config.fields import closest
from ehservo.config.files import read_text, show_path
from ehservo.errors import ConfigError
from ehservo.fuzzy.fis_writer import _fnum, _vec, write_fis  # noqa: F401 - write_fis re-exported
from ehservo.fuzzy.membership import (
    Bell,
    Gaussian,
    Gaussian2,
    LeftShoulder,
    MembershipFunction,
    PiShape,
    RightShoulder,
    Sigmoid,
    SShape,
    Trapezoid,
    Triangle,
    ZShape,
)
from ehservo.fuzzy.named import NamedSystem
from ehservo.fuzzy.rules import Rule
from ehservo.fuzzy.sugeno import SugenoOutput, SugenoSystem
from ehservo.fuzzy.system import MamdaniSystem, _area_on
from ehservo.fuzzy.variables import LinguisticVariable

#: Largest .fis file read. MATLAB's are a few KiB; a file within the counts below is under
#: 64 KiB, and 1 MiB held 57,600 rules, whose table took 239 s.
MAX_FIS_BYTES = 256 * 1024
#: Most rules, membership functions per variable and inputs accepted: every evaluation of
#: the system costs one pass over the rules (``fuzzy table`` makes a million of them; 900
#: rules took 55 s), and MATLAB's own systems stay well below these.
MAX_RULES = 256
MAX_MFS = 32
MAX_INPUTS = 8

#: Membership-function types read for inputs, with their number of parameters.
INPUT_MF_TYPES = {
    "trimf": 3, "trapmf": 4, "linzmf": 2, "linsmf": 2,
    "gaussmf": 2, "gauss2mf": 4, "gbellmf": 3, "sigmf": 2, "zmf": 2, "smf": 2, "pimf": 4,
}
#: Membership-function types read for the output (piecewise linear: the exact centroid).
OUTPUT_MF_TYPES = ("trimf", "trapmf", "linzmf", "linsmf")

AND_METHODS = {"min": "min", "prod": "product"}
IMP_METHODS = {"min": "min", "prod": "product"}
AGG_METHODS = {"max": "max"}
DEFUZZ_METHODS = ("centroid", "bisector", "mom")
OR_METHODS = ("max", "probor")
SUGENO_DEFUZZ = ("wtaver", "wtsum")
SUGENO_OUTPUT_TYPES = ("constant", "linear")

_SYSTEM_REQUIRED = ("Name", "Type", "NumInputs", "NumOutputs", "NumRules", "AndMethod", "OrMethod",
                    "ImpMethod", "AggMethod", "DefuzzMethod")
_SYSTEM_KEYS = ("Name", "Type", "Version", *_SYSTEM_REQUIRED[1:])
_VAR_KEYS = ("Name", "Range", "NumMFs")

_HEADER = re.compile(r"\[(?P<name>[^\]]*)\]")
_SECTION = re.compile(r"(?P<kind>System|Input|Output|Rules)(?P<num>[1-9][0-9]*)?")
_KEY_VALUE = re.compile(r"(?P<key>[A-Za-z][A-Za-z0-9_]*)\s*=\s*(?P<value>.*)")
_MF_LINE = re.compile(r"MF(?P<idx>[0-9]+)\s*=\s*'(?P<name>[^']*)'\s*:\s*'(?P<type>[^']*)'\s*,\s*\[(?P<params>[^\]]*)\]")
_STRING = re.compile(r"'(?P<s>[^']*)'")
_INT = re.compile(r"[0-9]+")
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_RULE = re.compile(r"(?P<ante>[^,]*),(?P<cons>[^(]*)\((?P<w>[^)]*)\)\s*:\s*(?P<conn>\S*)")
_INDEX = re.compile(r"-?[0-9]+")


@dataclass
class _Section:
    name: str
    line: int
    entries: dict[str, tuple[str, int]] = field(default_factory=dict)
    mfs: list[tuple[int, str, str, str, int]] = field(default_factory=list)
    rules: list[tuple[str, int]] = field(default_factory=list)


class _Parser:
    """One parse of one file; every error names ``origin:line``."""

    def __init__(self, text: str, origin: str, key: str) -> None:
        self.text = text
        self.origin = origin
        self.key = key

    def error(self, line: int | None, message: str) -> ConfigError:
        where = f"{self.origin}:{line}" if line else self.origin
        return ConfigError(self.key, f"{where}: {message}")

    # -- lexical ---------------------------------------------------------------
    def sections(self) -> dict[str, _Section]:
        out: dict[str, _Section] = {}
        cur: _Section | None = None
        for n, raw in enumerate(self.text.splitlines(), 1):
            s = raw.strip()
            if not s or s[0] in "%#":
                continue
            h = _HEADER.fullmatch(s)
            if h:
                name = h.group("name").strip()
                m = _SECTION.fullmatch(name)
                if not m or (m.group("kind") in ("System", "Rules")) != (m.group("num") is None):
                    raise self.error(n, f"unknown section [{name}]; a .fis file has [System], [Input1] .. "
                                     "[InputN], [Output1] and [Rules]")
                if name in out:
                    raise self.error(n, f"section [{name}] appears twice (first on line {out[name].line})")
                if not out and name != "System":
                    raise self.error(n, f"[{name}] before [System]: a .fis file starts with [System]")
                cur = out[name] = _Section(name, n)
                continue
            if cur is None:
                raise self.error(n, "text before [System]: a .fis file starts with [System]")
            if cur.name == "Rules":
                cur.rules.append((s, n))
                continue
            if not cur.name.startswith("System"):
                mf = _MF_LINE.fullmatch(s)
                if mf:
                    cur.mfs.append((int(mf.group("idx")), mf.group("name"), mf.group("type"), mf.group("params"), n))
                    continue
                if s.startswith("MF"):
                    raise self.error(n, "malformed membership function; expected MFk='name':'type',[p1 p2 ...]")
            kv = _KEY_VALUE.fullmatch(s)
            if not kv:
                raise self.error(n, f"malformed line in [{cur.name}]; expected Key=value")
            k = kv.group("key")
            if k in cur.entries:
                raise self.error(n, f"duplicate key {k} in [{cur.name}] (first on line {cur.entries[k][1]})")
            cur.entries[k] = (kv.group("value").strip(), n)
        if "System" not in out:
            raise self.error(None, "no [System] section: not a .fis file")
        return out

    # -- values ------------------------------------------------------------------
    def check_keys(self, sec: _Section, allowed: tuple[str, ...], required: tuple[str, ...]) -> None:
        for k, (_, n) in sec.entries.items():
            if k not in allowed:
                hint = closest(k, allowed)
                raise self.error(n, f"unknown key {k} in [{sec.name}]" + (f"; did you mean {hint}?" if hint else "")
                                 + " Valid keys: " + ", ".join(allowed))
        for k in required:
            if k not in sec.entries:
                raise self.error(sec.line, f"[{sec.name}] has no {k}")

    def string(self, sec: _Section, k: str) -> str:
        value, n = sec.entries[k]
        m = _STRING.fullmatch(value)
        if not m:
            raise self.error(n, f"{k} must be a quoted string like {k}='...', got {value!r}")
        if not m.group("s"):
            raise self.error(n, f"{k} must not be empty")
        return m.group("s")

    def integer(self, sec: _Section, k: str) -> int:
        value, n = sec.entries[k]
        if not _INT.fullmatch(value):
            raise self.error(n, f"{k} must be a non-negative integer, got {value!r}")
        return int(value)

    def number(self, text: str, n: int, what: str) -> float:
        t = text.strip()
        if not _NUMBER.fullmatch(t):
            raise self.error(n, f"malformed number {t!r} in {what}")
        x = float(t)
        if not math.isfinite(x):
            raise self.error(n, f"number {t!r} in {what} is out of range")
        return x

    def vector(self, text: str, n: int, what: str) -> list[float]:
        t = text.strip()
        parts = re.split(r"\s*,\s*|\s+", t) if t else []
        if any(p == "" for p in parts):
            raise self.error(n, f"malformed list [{text}] in {what}")
        return [self.number(p, n, what) for p in parts]

    def method(self, sec: _Section, k: str, allowed: tuple[str, ...], extra: str = "") -> str:
        value = self.string(sec, k)
        if value not in allowed:
            raise self.error(sec.entries[k][1], f"{k}='{value}' is not supported; the engine supports "
                             + ", ".join(f"'{a}'" for a in allowed) + (f" ({extra})" if extra else ""))
        return value

    # -- structure -----------------------------------------------------------------
    def variable(self, sec: _Section, role: str) -> tuple[LinguisticVariable, list[int]]:
        self.check_keys(sec, _VAR_KEYS, _VAR_KEYS)
        name = self.string(sec, "Name")
        rtext, rline = sec.entries["Range"]
        if not (rtext.startswith("[") and rtext.endswith("]")):
            raise self.error(rline, f"Range must be [lo hi], got {rtext!r}")
        rng = self.vector(rtext[1:-1], rline, "Range")
        if len(rng) != 2 or not rng[0] < rng[1]:
            raise self.error(rline, f"Range must be [lo hi] with lo < hi, got {rtext}")
        lo, hi = rng
        num = self.integer(sec, "NumMFs")
        if num > MAX_MFS:
            raise self.error(sec.entries["NumMFs"][1], f"NumMFs={num}: at most {MAX_MFS} membership functions per "
                             "variable")
        if num != len(sec.mfs):
            raise self.error(sec.entries["NumMFs"][1], f"NumMFs={num} but [{sec.name}] lists {len(sec.mfs)} "
                             "membership functions")
        if num == 0:
            raise self.error(sec.entries["NumMFs"][1], f"[{sec.name}] needs at least one membership function")
        terms: dict[str, MembershipFunction] = {}
        lines: list[int] = []
        for j, (idx, tname, mtype, ptext, n) in enumerate(sec.mfs, 1):
            if idx != j:
                raise self.error(n, f"expected MF{j} next in [{sec.name}], got MF{idx}")
            if not tname:
                raise self.error(n, f"MF{j} has an empty name")
            if tname in terms:
                raise self.error(n, f"two membership functions of [{sec.name}] are named '{tname}' "
                                 f"(first on line {lines[list(terms).index(tname)]})")
            params = self.vector(ptext, n, f"MF{j} parameters")
            terms[tname] = self.mf(mtype, params, lo, hi, role, f"MF{j} '{tname}'", n)
            lines.append(n)
        try:
            var = LinguisticVariable(name, (lo, hi), terms)
        except ConfigError as exc:  # pragma: no cover - the checks above come first
            raise self.error(sec.line, str(exc)) from None
        return var, lines

    def sugeno_output(self, sec: _Section, n_in: int) -> SugenoOutput:
        self.check_keys(sec, _VAR_KEYS, _VAR_KEYS)
        name = self.string(sec, "Name")
        rtext, rline = sec.entries["Range"]
        rng = self.vector(rtext[1:-1], rline, "Range") if rtext.startswith("[") and rtext.endswith("]") else []
        if len(rng) != 2 or not rng[0] < rng[1]:
            raise self.error(rline, f"Range must be [lo hi] with lo < hi, got {rtext!r}")
        num = self.integer(sec, "NumMFs")
        if num != len(sec.mfs) or num == 0 or num > MAX_MFS:
            raise self.error(sec.entries["NumMFs"][1], f"NumMFs={num}: [{sec.name}] lists {len(sec.mfs)} output "
                             f"functions (1 to {MAX_MFS} allowed)")
        terms: dict[str, tuple[float, ...]] = {}
        for j, (idx, tname, mtype, ptext, n) in enumerate(sec.mfs, 1):
            if idx != j:
                raise self.error(n, f"expected MF{j} next in [{sec.name}], got MF{idx}")
            if not tname or tname in terms:
                raise self.error(n, f"MF{j} needs a name of its own, got '{tname}'")
            p = self.vector(ptext, n, f"MF{j} parameters")
            want = {"constant": 1, "linear": n_in + 1}.get(mtype)
            if want is None:
                raise self.error(n, f"MF{j} '{tname}' of a Sugeno output is {mtype}; Sugeno output functions are "
                                 "'constant' [c] or 'linear' [a_1 ... a_n c]")
            if len(p) != want:
                raise self.error(n, f"MF{j} '{tname}': {mtype} takes {want} parameters here (NumInputs={n_in}), "
                                 f"got {len(p)}")
            terms[tname] = tuple(p)
        return SugenoOutput(name, (rng[0], rng[1]), terms)

    def mf(self, mtype: str, p: list[float], lo: float, hi: float, role: str, what: str, n: int
           ) -> MembershipFunction:
        if role == "output" and mtype in SUGENO_OUTPUT_TYPES:
            raise self.error(n, f"{what} of the output is {mtype}, a Sugeno output function, but the system has "
                             "Type='mamdani'; set Type='sugeno' or use fuzzy sets "
                             + ", ".join(OUTPUT_MF_TYPES))
        if role == "output" and mtype not in OUTPUT_MF_TYPES:
            known = mtype in INPUT_MF_TYPES
            raise self.error(n, f"{what} of the output is {mtype}: "
                             + ("output sets must be piecewise linear for the exact centroid: "
                                if known else "not a supported membership function; output sets may be ")
                             + ", ".join(OUTPUT_MF_TYPES) + " (inputs may also use "
                             + ", ".join(t for t in INPUT_MF_TYPES if t not in OUTPUT_MF_TYPES) + ")")
        if mtype not in INPUT_MF_TYPES:
            hint = closest(mtype, INPUT_MF_TYPES)
            raise self.error(n, f"{what}: membership function type '{mtype}' is not supported"
                             + (f" (did you mean '{hint}'?)" if hint else "") + "; inputs may use "
                             + ", ".join(INPUT_MF_TYPES) + "; the output " + ", ".join(OUTPUT_MF_TYPES))
        want = INPUT_MF_TYPES[mtype]
        if len(p) != want:
            raise self.error(n, f"{what}: {mtype} takes {want} parameters, got {len(p)}")
        try:
            mf = _make_mf(mtype, p, lo, hi)
        except ConfigError as exc:
            raise self.error(n, f"{what}: invalid {mtype} {_vec(p)}: {exc.message}") from None
        if role == "output" and _area_on(mf.trapezoid(), lo, hi) <= 0.0:
            raise self.error(n, f"{what} has zero area on the output range [{_fnum(lo)} {_fnum(hi)}]")
        return mf

    def rules(self, sec: _Section, inputs: list[LinguisticVariable], output: LinguisticVariable | SugenoOutput,
              or_method: str, agg: str, split_or: bool) -> tuple[list[Rule], list[int]]:
        out: list[Rule] = []
        lines: list[int] = []
        n_in = len(inputs)
        for text, n in sec.rules:
            m = _RULE.fullmatch(text)
            if not m:
                raise self.error(n, f"malformed rule {text!r}; expected one index per input, a comma, the output "
                                 "index, (weight) : connective, e.g. '1 2, 3 (1) : 1'")
            ante = self.indices(m.group("ante"), n, "antecedent")
            cons = self.indices(m.group("cons"), n, "consequent")
            if len(ante) != n_in:
                raise self.error(n, f"the rule has {len(ante)} antecedent indices; the system has {n_in} inputs")
            if len(cons) != 1:
                raise self.error(n, f"the rule has {len(cons)} consequent indices; the system has 1 output")
            weight = self.number(m.group("w"), n, "the rule weight")
            if not 0.0 <= weight <= 1.0:
                raise self.error(n, f"rule weight must be in [0, 1], got {m.group('w').strip()}")
            conn = m.group("conn")
            if conn not in ("1", "2"):
                raise self.error(n, f"the connective must be 1 (AND) or 2 (OR), got {conn!r}")
            if cons[0] < 0:
                raise self.error(n, "a negative consequent index (NOT of the output) is not supported: MATLAB "
                                 "evaluates it as the complement of an output set, which has no Sugeno meaning and "
                                 "an unbounded support in Mamdani; define the complement as an output set")
            if all(i == 0 for i in ante):
                raise self.error(n, "the rule has no antecedent (every input index is 0)")
            for i, (idx, var) in enumerate(zip(ante, inputs), 1):
                if abs(idx) > len(var.terms):
                    raise self.error(n, f"input {i} ('{var.name}') has {len(var.terms)} membership functions, "
                                     f"the rule uses {abs(idx)}")
            if cons[0] == 0:
                raise self.error(n, "the rule has no consequent (output index 0): it has no effect; remove it")
            if cons[0] > len(output.terms):
                raise self.error(n, f"the output ('{output.name}') has {len(output.terms)} membership functions, "
                                 f"the rule uses {cons[0]}")
            then = output.term_names[cons[0] - 1]
            used = [(var.name, var.term_names[abs(idx) - 1]) for idx, var in zip(ante, inputs) if idx != 0]
            neg = frozenset(var.name for idx, var in zip(ante, inputs) if idx < 0)
            if conn == "2" and len(used) > 1 and split_or:
                for var_name, term in used:
                    out.append(Rule({var_name: term}, then, weight, neg & {var_name}))
                    lines.append(n)
            else:
                out.append(Rule(dict(used), then, weight, neg, "or" if conn == "2" and len(used) > 1 else "and"))
                lines.append(n)
        return out, lines

    def indices(self, text: str, n: int, what: str) -> list[int]:
        toks = text.split()
        for t in toks:
            if not _INDEX.fullmatch(t):
                if _NUMBER.fullmatch(t):
                    raise self.error(n, f"{what} index {t} is fractional (a hedge such as 'very'); hedges are not "
                                     "supported")
                raise self.error(n, f"malformed {what} index {t!r}")
        return [int(t) for t in toks]

    # -- the whole file --------------------------------------------------------------
    def parse(self) -> NamedSystem:
        secs = self.sections()
        system = secs["System"]
        self.check_keys(system, _SYSTEM_KEYS, _SYSTEM_REQUIRED)
        name = self.string(system, "Name")
        ftype = self.string(system, "Type")
        if ftype.lower() not in ("mamdani", "sugeno"):
            raise self.error(system.entries["Type"][1], f"Type='{ftype}' is not supported: the engine runs "
                             "Type='mamdani' and Type='sugeno' systems")
        sugeno = ftype.lower() == "sugeno"
        if "Version" in system.entries:
            vtext, vline = system.entries["Version"]
            if self.number(vtext, vline, "Version") != 2.0:
                raise self.error(vline, f"Version={vtext} is not supported; expected Version=2.0")
        n_in = self.integer(system, "NumInputs")
        n_out = self.integer(system, "NumOutputs")
        n_rules = self.integer(system, "NumRules")
        if n_in < 1:
            raise self.error(system.entries["NumInputs"][1], "NumInputs must be at least 1")
        if n_in > MAX_INPUTS:
            raise self.error(system.entries["NumInputs"][1], f"NumInputs={n_in}: at most {MAX_INPUTS} inputs")
        if n_rules > MAX_RULES:
            raise self.error(system.entries["NumRules"][1], f"NumRules={n_rules}: at most {MAX_RULES} rules (each "
                             "evaluation of the system costs one pass over them)")
        if n_out != 1:
            raise self.error(system.entries["NumOutputs"][1], f"NumOutputs={n_out} is not supported: the engine's "
                             "systems have one output (split the file into one system per output)")
        and_m = self.method(system, "AndMethod", tuple(AND_METHODS))
        or_m = self.method(system, "OrMethod", OR_METHODS)
        if sugeno:
            self.method(system, "ImpMethod", ("prod",), "a Sugeno rule's output is its strength times its function")
            self.method(system, "AggMethod", ("sum",), "a Sugeno system sums the weighted rule outputs")
            dfz = self.method(system, "DefuzzMethod", SUGENO_DEFUZZ, "weighted average or weighted sum")
            imp_m = agg_m = ""
        else:
            imp_m = self.method(system, "ImpMethod", tuple(IMP_METHODS))
            agg_m = self.method(system, "AggMethod", tuple(AGG_METHODS),
                                "MATLAB's 'sum' is the plain sum of the implied sets, 'probor' the probabilistic OR; "
                                "the exact engine aggregates with max")
            dfz = self.method(system, "DefuzzMethod", DEFUZZ_METHODS, "all exact; 'som'/'lom' are not implemented")
        expected = {f"Input{i}" for i in range(1, n_in + 1)} | {"Output1", "System", "Rules"}
        for sname, sec in secs.items():
            if sname not in expected:
                raise self.error(sec.line, f"unexpected section [{sname}]: NumInputs={n_in}, NumOutputs={n_out}")
        for sname in sorted(expected - set(secs)):
            raise self.error(None, f"missing section [{sname}]")
        inputs = [self.variable(secs[f"Input{i}"], "input")[0] for i in range(1, n_in + 1)]
        output: LinguisticVariable | SugenoOutput
        if sugeno:
            output = self.sugeno_output(secs["Output1"], n_in)
        else:
            output, _ = self.variable(secs["Output1"], "output")
        names = [v.name for v in (*inputs, output)]
        for i, v in enumerate(names):
            if v in names[:i]:
                sec = secs[f"Input{i + 1}"] if i < n_in else secs["Output1"]
                raise self.error(sec.entries["Name"][1], f"variable name '{v}' is used twice; names must be unique")
        rsec = secs["Rules"]
        if len(rsec.rules) != n_rules:
            raise self.error(system.entries["NumRules"][1], f"NumRules={n_rules} but [Rules] (line {rsec.line}) "
                             f"has {len(rsec.rules)} rules")
        if n_rules == 0:
            raise self.error(system.entries["NumRules"][1], "the system has no rules")
        rules, _ = self.rules(rsec, inputs, output, or_m, agg_m, split_or=not sugeno and or_m == "max")
        try:
            if isinstance(output, SugenoOutput):
                ss = SugenoSystem(inputs, output, rules, and_op=AND_METHODS[and_m], or_op=or_m, defuzz=dfz)
                return NamedSystem(name, ss, or_m)
            ms = MamdaniSystem(inputs, output, rules, and_op=AND_METHODS[and_m], implication=IMP_METHODS[imp_m],
                               aggregation=AGG_METHODS[agg_m], defuzz=dfz, or_op=or_m)
            return NamedSystem(name, ms, or_m)
        except ConfigError as exc:  # pragma: no cover - every check above comes first
            raise self.error(None, str(exc)) from None


def _make_mf(mtype: str, p: list[float], lo: float, hi: float) -> MembershipFunction:
    """The membership function of a .fis entry (shoulders recognised, see the module docstring)."""
    if mtype == "trimf":
        tri = Triangle(*p)
        a, b, c = p
        if a == b and a <= lo:
            return LeftShoulder(a, c)
        if b == c and c >= hi:
            return RightShoulder(a, b)
        return tri
    if mtype == "trapmf":
        trap = Trapezoid(*p)
        a, b, c, d = p
        if b <= lo:
            return LeftShoulder(c, d)
        if c >= hi:
            return RightShoulder(a, b)
        return trap
    if mtype == "linzmf":
        return LeftShoulder(*p)
    if mtype == "linsmf":
        return RightShoulder(*p)
    if mtype == "gaussmf":
        return Gaussian(p[1], p[0])
    if mtype == "gauss2mf":
        return Gaussian2(*p)
    if mtype == "gbellmf":
        return Bell(*p)
    if mtype == "sigmf":
        return Sigmoid(*p)
    if mtype == "zmf":
        return ZShape(*p)
    if mtype == "smf":
        return SShape(*p)
    return PiShape(*p)  # pimf (the caller checked the type)


@functools.lru_cache(maxsize=64)
def _parse_cached(text: str, origin: str, key: str) -> NamedSystem:
    return _Parser(text, origin, key).parse()


def parse_fis(text: str, origin: str = "<fis>", key: str = "fis") -> NamedSystem:
    """The system in ``.fis`` text; errors are ``ConfigError(key, "origin:line: ...")``."""
    return _parse_cached(text, origin, key)


def read_fis(path: str | os.PathLike[str], key: str) -> NamedSystem:
    """Read a ``.fis`` file safely (:func:`ehservo.config.files.read_text`) and parse it strictly.

    Parameters
    ----------
    path:
        The file.
    key:
        The option or configuration key that named it (e.g. ``controller.fuzzy-pi.system``).
    """
    text = read_text(path, key, what="FIS file", max_bytes=MAX_FIS_BYTES)
    return parse_fis(text, show_path(path), key)
