"""Writing MATLAB's ``.fis`` text format (the reader and the format: :mod:`ehservo.fuzzy.fis`)."""

from __future__ import annotations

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
    SShape,
    Trapezoid,
    Triangle,
    ZShape,
)
from ehservo.fuzzy.named import NamedSystem
from ehservo.fuzzy.sugeno import SugenoOutput, SugenoSystem

#: .fis names of the AND and implication operators, by the engine's name.
AND_NAMES = {"min": "min", "product": "prod"}
IMP_NAMES = {"min": "min", "product": "prod"}


def _fnum(x: float) -> str:
    """Shortest round-trip text of ``x``, without a trailing ``.0`` (``-1``, ``0.5``, ``1e-05``)."""
    r = repr(float(x))
    return r[:-2] if r.endswith(".0") else r


def _vec(p: list[float] | tuple[float, ...]) -> str:
    return "[" + " ".join(_fnum(v) for v in p) + "]"


def _mf_entry(mf: MembershipFunction, lo: float, hi: float, where: str) -> tuple[str, list[float]]:
    """The .fis type and parameters of ``mf`` on the universe ``[lo, hi]``."""
    if isinstance(mf, Triangle):
        return "trimf", [mf.a, mf.b, mf.c]
    if isinstance(mf, Trapezoid):
        return "trapmf", [mf.a, mf.b, mf.c, mf.d]
    w = hi - lo
    if isinstance(mf, LeftShoulder):  # the plateau extended one universe width beyond lo
        m = min(lo, mf.a) - w
        return "trapmf", [m - w, m, mf.a, mf.b]
    if isinstance(mf, RightShoulder):
        m = max(hi, mf.b) + w
        return "trapmf", [mf.a, mf.b, m, m + w]
    if isinstance(mf, Gaussian):
        return "gaussmf", [mf.sigma, mf.mean]
    if isinstance(mf, Gaussian2):
        return "gauss2mf", [mf.sigma1, mf.mean1, mf.sigma2, mf.mean2]
    if isinstance(mf, Bell):
        return "gbellmf", [mf.width, mf.slope, mf.centre]
    if isinstance(mf, Sigmoid):
        return "sigmf", [mf.slope, mf.centre]
    if isinstance(mf, ZShape):
        return "zmf", [mf.a, mf.b]
    if isinstance(mf, SShape):
        return "smf", [mf.a, mf.b]
    if isinstance(mf, PiShape):
        return "pimf", [mf.a, mf.b, mf.c, mf.d]
    raise ConfigError("fis", f"{where}: {type(mf).__name__} has no .fis equivalent")


def _name(s: str, where: str) -> str:
    if "'" in s or not s.isprintable():
        raise ConfigError("fis", f"{where} {s!r} cannot be written to a .fis file (no quotes or control characters)")
    return s


def write_fis(named: NamedSystem) -> str:
    """The ``.fis`` text of ``named`` (MATLAB's layout; numbers in shortest round-trip form)."""
    s = named.system
    if s.default is not None:
        raise ConfigError("fis", f"default={s.default!r} has no .fis equivalent (MATLAB returns the midpoint of the "
                          "output range when no rule fires); set default=None")
    if isinstance(s, SugenoSystem):
        ops = [f"AndMethod='{AND_NAMES[s.and_op]}'", f"OrMethod='{s.or_op}'",
               "ImpMethod='prod'", "AggMethod='sum'", f"DefuzzMethod='{s.defuzz}'"]
    else:
        if s.aggregation != "max":
            raise ConfigError("fis", f"aggregation {s.aggregation!r} (the bounded sum) has no .fis equivalent: "
                              "MATLAB's 'sum' is the plain sum")
        ops = [f"AndMethod='{AND_NAMES[s.and_op]}'", f"OrMethod='{named.or_op}'",
               f"ImpMethod='{IMP_NAMES[s.implication]}'", "AggMethod='max'", f"DefuzzMethod='{s.defuzz}'"]
    lines = [
        "[System]",
        f"Name='{_name(named.name, 'the system name')}'",
        f"Type='{'sugeno' if isinstance(s, SugenoSystem) else 'mamdani'}'",
        "Version=2.0",
        f"NumInputs={s.n_inputs}",
        "NumOutputs=1",
        f"NumRules={len(s.rule_list)}",
        *ops,
    ]
    for i, var in enumerate(s.input_list, 1):
        lines += ["", f"[Input{i}]", f"Name='{_name(var.name, 'variable name')}'", f"Range={_vec(var.universe)}",
                  f"NumMFs={len(var.terms)}"]
        for j, (tname, mf) in enumerate(var.terms.items(), 1):
            mtype, params = _mf_entry(mf, var.lo, var.hi, f"{var.name}.{tname}")
            lines.append(f"MF{j}='{_name(tname, 'term name')}':'{mtype}',{_vec(params)}")
    out = s.output
    lines += ["", "[Output1]", f"Name='{_name(out.name, 'variable name')}'", f"Range={_vec(out.universe)}",
              f"NumMFs={len(out.terms)}"]
    if isinstance(out, SugenoOutput):
        for j, (tname, coef) in enumerate(out.terms.items(), 1):
            kind = "constant" if len(coef) == 1 else "linear"
            lines.append(f"MF{j}='{_name(tname, 'term name')}':'{kind}',{_vec(coef)}")
    else:
        for j, (tname, mf) in enumerate(out.terms.items(), 1):
            mtype, params = _mf_entry(mf, out.lo, out.hi, f"{out.name}.{tname}")
            lines.append(f"MF{j}='{_name(tname, 'term name')}':'{mtype}',{_vec(params)}")
    lines += ["", "[Rules]"]
    for rule in s.rule_list:
        idx = []
        for var in s.input_list:
            if var.name not in rule.antecedent:
                idx.append("0")
                continue
            k = var.term_names.index(rule.antecedent[var.name]) + 1
            idx.append(str(-k if var.name in rule.negated else k))
        cons = out.term_names.index(rule.consequent) + 1
        lines.append(f"{' '.join(idx)}, {cons} ({_fnum(rule.weight)}) : {2 if rule.connective == 'or' else 1}")
    return "\n".join(lines) + "\n"
