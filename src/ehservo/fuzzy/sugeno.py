"""Takagi–Sugeno(–Kang) fuzzy systems of order zero and one.

A Sugeno rule's consequent is a function of the inputs, not a fuzzy set: a constant
``z = c`` (order zero) or a linear ``z = a_1·x_1 + … + a_n·x_n + c`` (order one). The
output is the weighted average of the rule outputs, weighted by the firing strengths
``w_r`` (rule weight × AND/OR of the antecedent memberships),

    y = Σ_r w_r z_r(x) / Σ_r w_r        ("wtaver"),     or     y = Σ_r w_r z_r(x)  ("wtsum"),

Takagi & Sugeno, IEEE Trans. SMC 15(1), 1985, eq. (3); MATLAB Fuzzy Logic Toolbox,
"Sugeno Fuzzy Models" (the ``.fis`` names). No integral is involved, so the result is
exact. With no rule firing, ``wtaver`` returns :attr:`SugenoSystem.default` (the
midpoint of the output range unless set; MATLAB does the same with a warning) and
``wtsum`` 0.

:class:`SugenoSystem` compiles to the same :class:`~ehservo.fuzzy.compiled.CompiledMamdani`
layout as a Mamdani system (its defuzzification code selects the Sugeno output), so the
compiled laws and the C export run it unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping, Sequence

import numpy as np

from ehservo.config import param, validate
from ehservo.errors import ConfigError
from ehservo.fuzzy.compiled import (
    AGG_SUM,
    AND_CODES,
    IMPL_PRODUCT,
    OR_CODES,
    SUGENO_DEFUZZ_CODES,
    CompiledMamdani,
    pack,
)
from ehservo.fuzzy.rules import Rule
from ehservo.fuzzy.system import Evaluable, antecedent_tables
from ehservo.fuzzy.variables import LinguisticVariable, NamedTerms

_SRC = "Takagi & Sugeno 1985; MATLAB Fuzzy Logic Toolbox .fis conventions"


@dataclasses.dataclass(frozen=True, eq=False)  # eq, hash, lo, hi, term_names: NamedTerms'
class SugenoOutput(NamedTerms):
    """The output of a Sugeno system: a name, a range and its rule-output functions.

    Parameters
    ----------
    name:
        The output's name (used in rules' consequents only through the term names).
    universe:
        ``(lo, hi)``, the output range; used for the no-rule-fires default and in files
        (the output is not clipped to it).
    terms:
        Term name -> coefficients: ``(c,)`` for a constant, ``(a_1, …, a_n, c)`` for a
        linear function of the ``n`` inputs (the ``.fis`` parameter order).
    """

    name: str
    universe: tuple[float, float]
    terms: Mapping[str, tuple[float, ...]]

    def __post_init__(self) -> None:
        # The range and names are checked like a Mamdani output (a throwaway variable).
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("output.name", f"must be a non-empty string, got {self.name!r}")
        try:
            lo, hi = (float(v) for v in self.universe)
        except (TypeError, ValueError):
            raise ConfigError(f"{self.name}.universe", f"must be a pair (lo, hi), got {self.universe!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(f"{self.name}.universe", f"must be finite with lo < hi, got {self.universe!r}")
        object.__setattr__(self, "universe", (lo, hi))
        if not isinstance(self.terms, Mapping) or not self.terms:
            raise ConfigError(f"{self.name}.terms", "must be a non-empty mapping term name -> coefficients")
        terms: dict[str, tuple[float, ...]] = {}
        for t, coef in self.terms.items():
            if not isinstance(t, str) or not t:
                raise ConfigError(f"{self.name}.terms", f"term names must be non-empty strings, got {t!r}")
            if isinstance(coef, (str, bytes)) or not isinstance(coef, Sequence) or len(coef) == 0:
                raise ConfigError(f"{self.name}.terms.{t}", f"must be a sequence of coefficients (c,) or "
                                  f"(a_1, ..., a_n, c), got {coef!r}")
            vals = []
            for v in coef:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                    raise ConfigError(f"{self.name}.terms.{t}", f"coefficients must be finite numbers, got {v!r}")
                vals.append(float(v))
            terms[t] = tuple(vals)
        object.__setattr__(self, "terms", types.MappingProxyType(terms))


@dataclasses.dataclass(frozen=True)
class SugenoSystem(Evaluable):
    """A Sugeno fuzzy system (order 0 or 1) with AND/OR rules and NOT terms.

    Parameters
    ----------
    inputs:
        Input variables, in call order (every membership-function kind).
    output:
        A :class:`SugenoOutput`; a linear term has one coefficient per input plus the constant.
    rules:
        :class:`~ehservo.fuzzy.rules.Rule` objects; the consequent names an output term.
    and_op, or_op:
        ``"min"``/``"product"`` and ``"max"``/``"probor"``.
    defuzz:
        ``"wtaver"`` (weighted average) or ``"wtsum"`` (weighted sum).
    default:
        ``wtaver`` output when no rule fires; ``None``: the midpoint of the output range.
    """

    inputs: Sequence[LinguisticVariable]
    output: SugenoOutput
    rules: Sequence[Rule]
    and_op: str = param("product", choices=tuple(AND_CODES), source=_SRC, doc="AND t-norm")
    or_op: str = param("probor", choices=tuple(OR_CODES), source=_SRC, doc="OR s-norm")
    defuzz: str = param("wtaver", choices=tuple(SUGENO_DEFUZZ_CODES), source=_SRC, doc="defuzzification")
    default: float | None = None
    _compiled: CompiledMamdani | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False, hash=False)

    _config_prefix = "fuzzy"

    def __post_init__(self) -> None:
        validate(self)
        inputs = tuple(self.inputs) if isinstance(self.inputs, (list, tuple)) else (self.inputs,)
        if not inputs or not all(isinstance(v, LinguisticVariable) for v in inputs):
            raise ConfigError("fuzzy.inputs", f"must be a non-empty sequence of LinguisticVariable, got {inputs!r}")
        if not isinstance(self.output, SugenoOutput):
            raise ConfigError("fuzzy.output", f"must be a SugenoOutput, got {self.output!r}")
        names = [v.name for v in inputs] + [self.output.name]
        for i, n in enumerate(names):
            if n in names[:i]:
                raise ConfigError(f"fuzzy.{n}", "variable names must be unique")
        object.__setattr__(self, "inputs", inputs)
        for t, coef in self.output.terms.items():
            if len(coef) not in (1, len(inputs) + 1):
                raise ConfigError(f"fuzzy.{self.output.name}.terms.{t}", f"has {len(coef)} coefficients; a "
                                  f"constant has 1, a linear term {len(inputs) + 1} (one per input, then the constant)")
        rules = tuple(self.rules)
        if not rules:
            raise ConfigError("fuzzy.rules", "must contain at least one Rule")
        object.__setattr__(self, "rules", rules)
        by_name = {v.name: v for v in inputs}
        for r, rule in enumerate(rules):
            if not isinstance(rule, Rule):
                raise ConfigError(f"fuzzy.rules[{r}]", f"must be a Rule, got {rule!r}")
            for var, term in rule.antecedent.items():
                if var not in by_name:
                    raise ConfigError(f"fuzzy.rules[{r}].antecedent", f"unknown input variable {var!r}; must be "
                                      "one of " + ", ".join(map(repr, by_name)))
                if term not in by_name[var].terms:
                    raise ConfigError(f"fuzzy.rules[{r}].antecedent.{var}", f"unknown term {term!r}; must be one "
                                      "of " + ", ".join(map(repr, by_name[var].terms)))
            if rule.consequent not in self.output.terms:
                raise ConfigError(f"fuzzy.rules[{r}].consequent", f"unknown output term {rule.consequent!r}; must "
                                  "be one of " + ", ".join(map(repr, self.output.terms)))
        if self.default is not None:
            d = self.default
            if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(float(d)):
                raise ConfigError("fuzzy.default", f"must be None or a finite number, got {d!r}")
            object.__setattr__(self, "default", float(d))

    @property
    def order(self) -> int:
        """0 if every output term is a constant, else 1."""
        return 0 if all(len(c) == 1 for c in self.output.terms.values()) else 1

    def coefficients(self) -> np.ndarray:
        """(n_terms, n_inputs + 1) coefficients, constants expanded to zero input coefficients."""
        n = self.n_inputs
        rows = [(0.0,) * n + c if len(c) == 1 else c for c in self.output.terms.values()]
        return np.array(rows, dtype=np.float64).reshape(len(rows), n + 1)

    def compile(self) -> CompiledMamdani:
        """The array form (a :class:`CompiledMamdani` whose ``defuzz`` selects the Sugeno output).

        Rules sharing a consequent are summed into one slot per output term, which is exact:
        Σ_r w_r z_k = z_k Σ_r w_r.
        """
        n_in = self.n_inputs
        max_terms = max(len(v.terms) for v in self.input_list)
        in_kind = np.full((n_in, max_terms), -1, dtype=np.int64)
        in_par = np.zeros((n_in, max_terms, 4))
        for i, v in enumerate(self.input_list):
            for t, mf in enumerate(v.terms.values()):
                in_kind[i, t], in_par[i, t, :] = mf.compiled()
        n_terms = len(self.output.terms)
        rule_ante, rule_conn = antecedent_tables(self.input_list, self.rule_list)
        cons = np.array([self.output.term_names.index(r.consequent) for r in self.rule_list], dtype=np.int64)
        lo, hi = self.output.universe
        return pack(
            in_universe=np.array([v.universe for v in self.input_list]), in_kind=in_kind, in_par=in_par,
            rule_ante=rule_ante, rule_weight=np.array([r.weight for r in self.rule_list]), rule_slot=cons,
            slot_term=np.arange(n_terms, dtype=np.int64), bp=np.array([lo, hi]),
            out_lin=np.zeros((1, n_terms, 2)), and_op=AND_CODES[self.and_op], implication=IMPL_PRODUCT,
            aggregation=AGG_SUM, defuzz=SUGENO_DEFUZZ_CODES[self.defuzz],
            default=0.5 * (lo + hi) if self.default is None else float(self.default),
            or_op=OR_CODES[self.or_op], rule_conn=rule_conn, out_coef=self.coefficients(),
        )
