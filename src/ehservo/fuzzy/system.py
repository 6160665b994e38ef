"""The Mamdani system: validated description, compilation, and the Python-facing calls.

:class:`MamdaniSystem` is a frozen description (variables, rules, operators). It checks
every rule against the variables when built, and :meth:`MamdaniSystem.compile` turns it
into the array form the kernels of :mod:`ehservo.fuzzy.inference` run on. Scalar calls
(``system(e, ce)``) and vectorised calls (``system.evaluate(E, CE)``) go through the
same compiled kernel as the engine's hot loop, so there is a single implementation.

Output sets must be piecewise linear: a Gaussian output set is **rejected** (with a
:class:`~ehservo.errors.ConfigError`) rather than approximated, because the point of
this engine is an exact, resolution-free centroid. Approximate a Gaussian consequent
by a triangle or trapezoid if you need one. Gaussian *input* sets are fine.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ehservo.config import param, validate
from ehservo.errors import ConfigError
from ehservo.fuzzy.compiled import (
    AGG_MAX,
    AGGREGATION_CODES,
    AND_CODES,
    CONN_AND,
    CONN_OR,
    DEFUZZ_CODES,
    IMPL_MIN,
    IMPLICATION_CODES,
    NOT_BASE,
    OR_CODES,
    CompiledMamdani,
    fresh_workspace,
    pack,
)
from ehservo.fuzzy.inference import infer, infer2, infer_many
from ehservo.fuzzy.membership import Singleton
from ehservo.fuzzy.rules import Rule, RuleTable
from ehservo.fuzzy.variables import LinguisticVariable

FloatArray = npt.NDArray[np.float64]

_SRC = "Mamdani convention; paper section 5 uses min/min/max/centroid"


class Evaluable:
    """Scalar and vectorised evaluation through the compiled kernel (Mamdani and Sugeno systems).

    A subclass has ``inputs`` (a tuple of variables), ``rules`` (a tuple), a ``_compiled``
    cache field and :meth:`compile`.
    """

    inputs: Any
    rules: Any
    _compiled: CompiledMamdani | None

    def compile(self) -> CompiledMamdani:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    @property
    def rule_list(self) -> tuple[Rule, ...]:
        """The rules as a tuple (a :class:`RuleTable` is expanded at construction)."""
        assert isinstance(self.rules, tuple)
        return self.rules

    @property
    def input_list(self) -> tuple[LinguisticVariable, ...]:
        """The input variables as a tuple."""
        assert isinstance(self.inputs, tuple)
        return self.inputs

    @property
    def n_inputs(self) -> int:
        """Number of input variables."""
        return len(self.inputs)

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    @property
    def compiled(self) -> CompiledMamdani:
        """A cached :meth:`compile` result (shared scratch: not for concurrent threads)."""
        if self._compiled is None:
            object.__setattr__(self, "_compiled", self.compile())
        assert self._compiled is not None
        return self._compiled

    # ------------------------------------------------------------------ evaluation

    def __call__(self, *x: float) -> float:
        """Crisp output for scalar inputs, in the order of :attr:`inputs`."""
        if len(x) != self.n_inputs:
            raise ConfigError("fuzzy.inputs", f"expected {self.n_inputs} input values "
                              f"({', '.join(v.name for v in self.inputs)}), got {len(x)}")
        c = fresh_workspace(self.compiled)
        if self.n_inputs == 2:
            return float(infer2(c, float(x[0]), float(x[1])))
        return float(infer(c, np.array(x, dtype=np.float64)))

    def evaluate(self, *arrays: npt.ArrayLike) -> FloatArray:
        """Crisp outputs for arrays of inputs (broadcast together), one per input variable.

        Returns a float64 array of the broadcast shape.
        """
        if len(arrays) != self.n_inputs:
            raise ConfigError("fuzzy.inputs", f"expected {self.n_inputs} input arrays "
                              f"({', '.join(v.name for v in self.inputs)}), got {len(arrays)}")
        b = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in arrays))
        shape = b[0].shape
        pts = np.ascontiguousarray(np.stack([a.reshape(-1) for a in b], axis=1))
        out = np.empty(pts.shape[0])
        infer_many(fresh_workspace(self.compiled), pts, out)
        return out.reshape(shape)




@dataclasses.dataclass(frozen=True)
class MamdaniSystem(Evaluable):
    """A Mamdani fuzzy system (rules AND- or OR-connected, terms possibly negated).

    Parameters
    ----------
    inputs:
        Input variables, in call order.
    output:
        The output variable; its sets must be piecewise linear with positive area on its
        universe (sets are truncated to the universe).
    rules:
        A sequence of :class:`Rule` or a :class:`RuleTable`.
    and_op:
        ``"min"`` or ``"product"`` t-norm for the antecedent.
    implication:
        ``"min"`` (clip the consequent at the firing strength) or ``"product"`` (scale it).
    aggregation:
        ``"max"`` or ``"sum"`` (bounded sum, ``min(1, Σ)``).
    defuzz:
        ``"centroid"``, ``"bisector"`` or ``"mom"`` (mean of maximum), all exact.
    or_op:
        ``"max"`` or ``"probor"`` (``a + b − ab``) s-norm of OR-connected rules.
    default:
        Output when no rule fires (aggregate area 0); ``None`` means the midpoint of the
        output universe.
    """

    inputs: Sequence[LinguisticVariable]
    output: LinguisticVariable
    rules: Sequence[Rule] | RuleTable
    and_op: str = param("min", choices=tuple(AND_CODES), source=_SRC, doc="AND t-norm")
    implication: str = param("min", choices=tuple(IMPLICATION_CODES), source=_SRC, doc="implication")
    aggregation: str = param("max", choices=tuple(AGGREGATION_CODES), source=_SRC, doc="aggregation")
    defuzz: str = param("centroid", choices=tuple(DEFUZZ_CODES), source=_SRC, doc="defuzzification")
    default: float | None = None
    or_op: str = param("max", choices=tuple(OR_CODES), source="Fuzzy Logic Toolbox OrMethod", doc="OR s-norm")
    _compiled: CompiledMamdani | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False, hash=False)

    _config_prefix = "fuzzy"

    def __post_init__(self) -> None:
        validate(self)
        inputs = tuple(self.inputs) if isinstance(self.inputs, (list, tuple)) else (self.inputs,)
        if len(inputs) == 0:
            raise ConfigError("fuzzy.inputs", "must contain at least one LinguisticVariable")
        if not isinstance(self.output, LinguisticVariable):
            raise ConfigError("fuzzy.output", f"must be a LinguisticVariable, got {self.output!r}")
        names: list[str] = []
        for v in (*inputs, self.output):
            if not isinstance(v, LinguisticVariable):
                raise ConfigError("fuzzy.inputs", f"must be LinguisticVariable objects, got {v!r}")
            if v.name in names:
                raise ConfigError(f"fuzzy.{v.name}", "variable names must be unique")
            names.append(v.name)
        object.__setattr__(self, "inputs", inputs)
        rules = self.rules.to_rules() if isinstance(self.rules, RuleTable) else tuple(self.rules)
        if len(rules) == 0:
            raise ConfigError("fuzzy.rules", "must contain at least one Rule")
        object.__setattr__(self, "rules", rules)
        self._check_output()
        self._check_rules()
        if self.default is not None:
            d = self.default
            lo, hi = self.output.universe
            if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(float(d)) \
                    or not lo <= float(d) <= hi:
                raise ConfigError("fuzzy.default", f"must be None or a finite number in [{lo:g}, {hi:g}] "
                                  f"(the output universe), got {d!r}")
            object.__setattr__(self, "default", float(d))

    # ------------------------------------------------------------------ validation

    def _check_output(self) -> None:
        out = self.output
        lo, hi = out.universe
        for tname, mf in out.terms.items():
            where = f"fuzzy.{out.name}.terms.{tname}"
            if not mf.piecewise_linear:
                raise ConfigError(where, f"output sets must be piecewise linear (Triangle, Trapezoid, "
                                  f"LeftShoulder, RightShoulder) for the exact defuzzifier; got {mf!r}. "
                                  f"Approximate it by a Triangle or Trapezoid.")
            if isinstance(mf, Singleton):
                raise ConfigError(where, "a Singleton has zero area and cannot be an output set of a "
                                  "Mamdani system; use a narrow Triangle")
            if _area_on(mf.trapezoid(), lo, hi) <= 0.0:
                raise ConfigError(where, f"has zero area on the output universe [{lo:g}, {hi:g}]; its "
                                  f"support must overlap the universe")

    def _check_rules(self) -> None:
        by_name = {v.name: v for v in self.inputs}
        for r, rule in enumerate(self.rule_list):
            if not isinstance(rule, Rule):
                raise ConfigError(f"fuzzy.rules[{r}]", f"must be a Rule, got {rule!r}")
            for var, term in rule.antecedent.items():
                if var not in by_name:
                    choices = ", ".join(repr(n) for n in by_name)
                    raise ConfigError(f"fuzzy.rules[{r}].antecedent",
                                      f"unknown input variable {var!r}; must be one of {choices}")
                if term not in by_name[var].terms:
                    choices = ", ".join(repr(n) for n in by_name[var].terms)
                    raise ConfigError(f"fuzzy.rules[{r}].antecedent.{var}",
                                      f"unknown term {term!r}; must be one of {choices}")
            if rule.consequent not in self.output.terms:
                choices = ", ".join(repr(n) for n in self.output.terms)
                raise ConfigError(f"fuzzy.rules[{r}].consequent",
                                  f"unknown output term {rule.consequent!r}; must be one of {choices}")

    # ------------------------------------------------------------------ compilation

    def compile(self) -> CompiledMamdani:
        """The array form of the system for :func:`infer` / :func:`infer2`.

        Each call returns a new tuple with its own scratch arrays (use one per thread).
        """
        n_in = len(self.inputs)
        max_terms = max(len(v.terms) for v in self.input_list)
        in_universe = np.array([v.universe for v in self.input_list])
        in_kind = np.full((n_in, max_terms), -1, dtype=np.int64)
        in_par = np.zeros((n_in, max_terms, 4))
        for i, v in enumerate(self.input_list):
            for t, mf in enumerate(v.terms.values()):
                kind, par = mf.compiled()
                in_kind[i, t] = kind
                in_par[i, t, :] = par

        out = self.output
        lo, hi = out.universe
        out_terms = list(out.terms.values())
        pts = {lo, hi}
        for mf in out_terms:
            pts.update(min(max(b, lo), hi) for b in mf.breakpoints())
        bp = np.array(sorted(pts))
        n_int = bp.size - 1
        out_lin = np.zeros((n_int, len(out_terms), 2))
        for k, mf in enumerate(out_terms):
            for j in range(n_int):
                out_lin[j, k, 0] = mf.limit(float(bp[j]), +1)
                out_lin[j, k, 1] = mf.limit(float(bp[j + 1]), -1)

        n_rules = len(self.rule_list)
        rule_ante, rule_conn = antecedent_tables(self.input_list, self.rule_list)
        rule_weight = np.array([rule.weight for rule in self.rule_list])
        cons = np.array([out.term_names.index(rule.consequent) for rule in self.rule_list], dtype=np.int64)
        impl = IMPLICATION_CODES[self.implication]
        agg = AGGREGATION_CODES[self.aggregation]
        if agg == AGG_MAX or impl != IMPL_MIN:
            # max_r min(w_r, μ) = min(max_r w_r, μ), max_r w_r·μ = (max_r w_r)·μ and
            # Σ_r w_r·μ = (Σ_r w_r)·μ: one slot per output term is exact.
            slot_term = np.arange(len(out_terms), dtype=np.int64)
            rule_slot = cons
        else:
            # Σ_r min(w_r, μ) does not factor: one slot per rule.
            slot_term = cons.copy()
            rule_slot = np.arange(n_rules, dtype=np.int64)
        default = 0.5 * (lo + hi) if self.default is None else float(self.default)
        return pack(
            in_universe=in_universe,
            in_kind=in_kind,
            in_par=in_par,
            rule_ante=rule_ante,
            rule_weight=rule_weight,
            rule_slot=rule_slot,
            slot_term=slot_term,
            bp=bp,
            out_lin=out_lin,
            and_op=AND_CODES[self.and_op],
            implication=impl,
            aggregation=agg,
            defuzz=DEFUZZ_CODES[self.defuzz],
            default=default,
            or_op=OR_CODES[self.or_op],
            rule_conn=rule_conn,
        )

def antecedent_tables(inputs: Sequence[LinguisticVariable], rules: Sequence[Rule]
                      ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """``i_ante`` (term index, -1 don't care, ``NOT_BASE - t`` for NOT) and ``i_conn`` of the rules."""
    in_index = {v.name: i for i, v in enumerate(inputs)}
    ante = np.full((len(rules), len(inputs)), -1, dtype=np.int64)
    for r, rule in enumerate(rules):
        for var, term in rule.antecedent.items():
            t = inputs[in_index[var]].term_names.index(term)
            ante[r, in_index[var]] = NOT_BASE - t if var in rule.negated else t
    conn = np.array([CONN_OR if rule.connective == "or" else CONN_AND for rule in rules], dtype=np.int64)
    return ante, conn


def _area_on(trap: tuple[float, float, float, float], lo: float, hi: float) -> float:
    """Area of the generalised trapezoid restricted to ``[lo, hi]`` (exact)."""
    a, b, c, d = trap

    def seg(x0: float, x1: float, f0: float, f1: float) -> float:
        # Linear piece on [x0, x1] with values f0, f1, clipped to [lo, hi].
        u0, u1 = max(x0, lo), min(x1, hi)
        if not u1 > u0:
            return 0.0
        if math.isinf(x0) or math.isinf(x1):
            return (u1 - u0) * f0  # only plateaus are unbounded
        g0 = f0 + (f1 - f0) * (u0 - x0) / (x1 - x0)
        g1 = f0 + (f1 - f0) * (u1 - x0) / (x1 - x0)
        return 0.5 * (u1 - u0) * (g0 + g1)

    return seg(a, b, 0.0, 1.0) + seg(b, c, 1.0, 1.0) + seg(c, d, 1.0, 0.0)
