"""Fuzzy rules: ``IF v1 is [NOT] T1 AND|OR v2 is [NOT] T2 … THEN out is C`` with an optional weight.

``NOT T`` has the membership ``1 − μ_T`` (Zadeh's complement; MATLAB's ``.fis`` writes it
as a negative index). ``OR`` rules combine their terms with the system's OR method
(``max`` or ``probor``, ``a + b − ab``); one rule has one connective, as in MATLAB.

Rules only name variables and terms; they are checked against the variables when a
:class:`~ehservo.fuzzy.system.MamdaniSystem` is built, so the error can say which rule
and which term is wrong. Inputs missing from an antecedent are "don't care".
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping, Sequence
from typing import Any

from ehservo.errors import ConfigError

#: Connectives between the terms of one rule.
CONNECTIVES = ("and", "or")


@dataclasses.dataclass(frozen=True)
class Rule:
    """One Mamdani rule.

    Parameters
    ----------
    antecedent:
        Mapping input-variable name -> term name, AND-connected (at least one entry).
    consequent:
        Term name of the output variable.
    weight:
        Multiplies the firing strength, in ``[0, 1]``.
    negated:
        Input-variable names of the antecedent whose term is negated (``NOT T``: ``1 − μ_T``).
    connective:
        ``"and"`` (the system's AND t-norm) or ``"or"`` (its OR s-norm) between the terms.
    """

    antecedent: Mapping[str, str]
    consequent: str
    weight: float = 1.0
    negated: frozenset[str] = frozenset()
    connective: str = "and"

    def __post_init__(self) -> None:
        if not isinstance(self.antecedent, Mapping) or len(self.antecedent) == 0:
            raise ConfigError("rule.antecedent", f"must be a non-empty mapping variable -> term, got "
                              f"{self.antecedent!r}")
        for var, term in self.antecedent.items():
            if not isinstance(var, str) or not isinstance(term, str):
                raise ConfigError("rule.antecedent", f"variable and term names must be strings, got "
                                  f"{var!r}: {term!r}")
        if not isinstance(self.consequent, str) or not self.consequent:
            raise ConfigError("rule.consequent", f"must be a term name (string), got {self.consequent!r}")
        w = self.weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(float(w)) \
                or not 0.0 <= float(w) <= 1.0:
            raise ConfigError("rule.weight", f"must be a finite number in [0, 1], got {w!r}")
        object.__setattr__(self, "weight", float(w))
        object.__setattr__(self, "antecedent", types.MappingProxyType(dict(self.antecedent)))
        if isinstance(self.negated, str) or not all(isinstance(v, str) for v in self.negated):
            raise ConfigError("rule.negated", f"must be a set of input-variable names, got {self.negated!r}")
        neg = frozenset(self.negated)
        extra = sorted(neg - set(self.antecedent))
        if extra:
            raise ConfigError("rule.negated", f"names {', '.join(map(repr, extra))}, which the antecedent does "
                              f"not use; must be among {', '.join(map(repr, self.antecedent))}")
        object.__setattr__(self, "negated", neg)
        if self.connective not in CONNECTIVES:
            raise ConfigError("rule.connective", f"must be one of {', '.join(map(repr, CONNECTIVES))}, got "
                              f"{self.connective!r}")

    def _key(self) -> tuple[Any, ...]:
        return (tuple(sorted(self.antecedent.items())), self.consequent, self.weight, tuple(sorted(self.negated)),
                self.connective)

    def __hash__(self) -> int:
        return hash(self._key())

    def __eq__(self, other: Any) -> bool:
        if not isinstance(other, Rule):
            return NotImplemented
        return self._key() == other._key()

    def __str__(self) -> str:
        ante = f" {self.connective.upper()} ".join(
            f"{v} is {'NOT ' if v in self.negated else ''}{t}" for v, t in self.antecedent.items())
        w = "" if self.weight == 1.0 else f" (weight {self.weight:g})"
        return f"IF {ante} THEN {self.consequent}{w}"


@dataclasses.dataclass(frozen=True)
class RuleTable:
    """A two-input rule table: ``table[i][j]`` is the consequent for rows term ``i``, cols term ``j``.

    Parameters
    ----------
    rows_var, cols_var:
        Names of the input variables indexing rows and columns.
    rows_terms, cols_terms:
        Term names labelling the rows and the columns.
    table:
        ``len(rows_terms)`` rows of ``len(cols_terms)`` consequent term names; ``None``
        (or ``""``) leaves the cell without a rule.
    """

    rows_var: str
    cols_var: str
    rows_terms: tuple[str, ...]
    cols_terms: tuple[str, ...]
    table: tuple[tuple[str | None, ...], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows_terms", tuple(self.rows_terms))
        object.__setattr__(self, "cols_terms", tuple(self.cols_terms))
        rows = tuple(tuple(r) for r in self.table)
        if len(rows) != len(self.rows_terms):
            raise ConfigError("rule_table.table", f"must have {len(self.rows_terms)} rows (one per rows "
                              f"term), got {len(rows)}")
        for i, r in enumerate(rows):
            if len(r) != len(self.cols_terms):
                raise ConfigError(f"rule_table.table[{i}]", f"must have {len(self.cols_terms)} entries (one "
                                  f"per cols term), got {len(r)}")
        if self.rows_var == self.cols_var:
            raise ConfigError("rule_table.cols_var", f"must differ from rows_var {self.rows_var!r}")
        object.__setattr__(self, "table", rows)

    def to_rules(self) -> tuple[Rule, ...]:
        """The rules, row by row (empty cells skipped)."""
        out = []
        for rt, row in zip(self.rows_terms, self.table):
            for ct, cons in zip(self.cols_terms, row):
                if cons:
                    out.append(Rule({self.rows_var: rt, self.cols_var: ct}, cons))
        return tuple(out)


def from_table(rows_terms: Sequence[str], cols_terms: Sequence[str],
               table: Sequence[Sequence[str | None]], *, rows_var: str, cols_var: str) -> tuple[Rule, ...]:
    """Rules of a two-input rule table (see :class:`RuleTable`).

    Examples
    --------
    >>> rules = from_table(["N", "P"], ["N", "P"], [["PB", "P"], ["N", "NB"]], rows_var="E", cols_var="CE")
    >>> print(rules[1])
    IF E is N AND CE is P THEN P
    """
    return RuleTable(rows_var, cols_var, tuple(rows_terms), tuple(cols_terms),
                     tuple(tuple(r) for r in table)).to_rules()
