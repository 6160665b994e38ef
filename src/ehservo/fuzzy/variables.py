"""Linguistic variables: a named universe ``[lo, hi]`` with named fuzzy terms.

An input value outside the universe is **clipped to the universe before fuzzification**
(the usual convention of fuzzy controllers with normalised inputs, and what
scikit-fuzzy does with ``clip_to_bounds=True``). For an output variable the universe is
the integration domain of the defuzzifier: output sets are truncated to it, not
renormalised.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Iterator, Mapping
from typing import Any

from ehservo.errors import ConfigError
from ehservo.fuzzy.membership import MembershipFunction


class NamedTerms:
    """What a fuzzy variable and a Sugeno output share: a name, a universe ``(lo, hi)`` and terms in order.

    A base of frozen dataclasses declared with ``eq=False`` (so that this equality and hash
    are theirs, not generated): two are equal when one's class is the other's (or a subclass)
    and name, universe and terms are equal. The terms are a read-only mapping proxy, so they
    are compared as dicts and hashed by their items.
    """

    name: str
    universe: tuple[float, float]
    terms: Mapping[str, Any]

    def __hash__(self) -> int:
        return hash((self.name, self.universe, tuple(self.terms.items())))

    def __eq__(self, other: Any) -> bool:
        if not isinstance(other, NamedTerms) or not (isinstance(other, type(self)) or isinstance(self, type(other))):
            return NotImplemented
        return (self.name, self.universe, dict(self.terms)) == (other.name, other.universe, dict(other.terms))

    @property
    def lo(self) -> float:
        """Lower end of the universe."""
        return self.universe[0]

    @property
    def hi(self) -> float:
        """Upper end of the universe."""
        return self.universe[1]

    @property
    def term_names(self) -> tuple[str, ...]:
        """Term names in definition order."""
        return tuple(self.terms)


@dataclasses.dataclass(frozen=True, eq=False)  # eq and hash: NamedTerms'
class LinguisticVariable(NamedTerms):
    """A fuzzy variable.

    Parameters
    ----------
    name:
        Variable name, used in rules (e.g. ``"E"``).
    universe:
        ``(lo, hi)`` with ``lo < hi``, both finite.
    terms:
        Mapping from term name (e.g. ``"N"``) to its :class:`MembershipFunction`;
        the order is kept and defines the term indices of the compiled system.
    """

    name: str
    universe: tuple[float, float]
    terms: Mapping[str, MembershipFunction]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("variable.name", f"must be a non-empty string, got {self.name!r}")
        where = self.name
        try:
            lo_raw, hi_raw = self.universe
        except (TypeError, ValueError):
            raise ConfigError(f"{where}.universe", f"must be a pair (lo, hi), got {self.universe!r}") from None
        bounds = []
        for label, v in (("lo", lo_raw), ("hi", hi_raw)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ConfigError(f"{where}.universe", f"{label} must be a finite number, got {v!r}")
            bounds.append(float(v))
        lo, hi = bounds
        if not lo < hi:
            raise ConfigError(f"{where}.universe", f"must satisfy lo < hi, got ({lo:g}, {hi:g})")
        object.__setattr__(self, "universe", (lo, hi))
        if not isinstance(self.terms, Mapping) or len(self.terms) == 0:
            raise ConfigError(f"{where}.terms", "must be a non-empty mapping of term name -> membership function")
        for tname, mf in self.terms.items():
            if not isinstance(tname, str) or not tname:
                raise ConfigError(f"{where}.terms", f"term names must be non-empty strings, got {tname!r}")
            if not isinstance(mf, MembershipFunction):
                raise ConfigError(
                    f"{where}.terms.{tname}", f"must be a MembershipFunction (Triangle, ...), got {mf!r}"
                )
        # A read-only copy keeps the dataclass honestly frozen.
        object.__setattr__(self, "terms", types.MappingProxyType(dict(self.terms)))

    def index(self, term: str) -> int:
        """Index of ``term`` (raises :class:`ConfigError` listing the valid terms)."""
        names = self.term_names
        if term not in names:
            choices = ", ".join(repr(n) for n in names)
            raise ConfigError(f"{self.name}", f"unknown term {term!r}; must be one of {choices}")
        return names.index(term)

    def __iter__(self) -> Iterator[str]:
        return iter(self.terms)
