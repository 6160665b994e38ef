"""Distributions a study draws a parameter from: ``--vary KEY=uniform:LO:HI`` and its kin.

``uniform:LO:HI``, ``normal:MEAN:STD``, ``lognormal:MEDIAN:SIGMA``, ``choice:A,B,C``; each draws
from a :class:`numpy.random.Generator` the study seeds per row, so a row's value does not
depend on the number of rows or workers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from ehservo.config.fields import parse_override
from ehservo.errors import ConfigError

DISTRIBUTION_FORMS = "uniform:LO:HI, normal:MEAN:STD, lognormal:MEDIAN:SIGMA, choice:A,B,C"


class Distribution(Protocol):
    """A one-dimensional distribution that draws from a numpy Generator."""

    def draw(self, rng: np.random.Generator) -> Any: ...

    def text(self) -> str: ...


@dataclasses.dataclass(frozen=True)
class Uniform:
    """Uniform on [lo, hi)."""

    lo: float
    hi: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.lo, self.hi))

    def text(self) -> str:
        return f"uniform:{self.lo!r}:{self.hi!r}"


@dataclasses.dataclass(frozen=True)
class Normal:
    """Normal with mean and standard deviation (draws may leave a parameter's range: error rows)."""

    mean: float
    std: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.normal(self.mean, self.std))

    def text(self) -> str:
        return f"normal:{self.mean!r}:{self.std!r}"


@dataclasses.dataclass(frozen=True)
class LogNormal:
    """Log-normal: median·exp(sigma·N(0, 1)); sigma is the standard deviation of ln(value)."""

    median: float
    sigma: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(self.median * math.exp(self.sigma * rng.standard_normal()))

    def text(self) -> str:
        return f"lognormal:{self.median!r}:{self.sigma!r}"


@dataclasses.dataclass(frozen=True)
class Choice:
    """One of the listed values with equal probability (numbers or words)."""

    values: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Any:
        return self.values[int(rng.integers(len(self.values)))]

    def text(self) -> str:
        return "choice:" + ",".join(str(v) for v in self.values)


def _numbers(key: str, form: str, parts: Sequence[str], n: int) -> list[float]:
    if len(parts) != n:
        raise ConfigError(key, f"{form} takes {n} numbers separated by ':'; allowed forms: {DISTRIBUTION_FORMS}")
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise ConfigError(key, f"{form}: {p!r} is not a number; allowed forms: {DISTRIBUTION_FORMS}") from None
        if not math.isfinite(v):
            raise ConfigError(key, f"{form}: {p!r} is not finite; allowed forms: {DISTRIBUTION_FORMS}")
        out.append(v)
    return out


def parse_distribution(key: str, text: str) -> Distribution:
    """Parse ``uniform:LO:HI``, ``normal:MEAN:STD``, ``lognormal:MEDIAN:SIGMA`` or ``choice:A,B,C`` strictly.

    Errors are :class:`ConfigError` naming ``key`` and listing the allowed forms.
    """
    if not isinstance(text, str):
        raise ConfigError(str(key), f"a distribution must be a text ({DISTRIBUTION_FORMS}), got {text!r}")
    name, sep, rest = text.strip().partition(":")
    if not sep:
        raise ConfigError(key, f"{text!r} is not a distribution; allowed forms: {DISTRIBUTION_FORMS}")
    name = name.lower()
    if name == "uniform":
        lo, hi = _numbers(key, "uniform", rest.split(":"), 2)
        if not lo < hi:
            raise ConfigError(key, f"uniform:LO:HI needs LO < HI, got {lo:g} and {hi:g}")
        return Uniform(lo, hi)
    if name == "normal":
        mean, std = _numbers(key, "normal", rest.split(":"), 2)
        if not std > 0:
            raise ConfigError(key, f"normal:MEAN:STD needs STD > 0, got {std:g}")
        return Normal(mean, std)
    if name == "lognormal":
        median, sigma = _numbers(key, "lognormal", rest.split(":"), 2)
        if not (median > 0 and sigma > 0):
            raise ConfigError(key, f"lognormal:MEDIAN:SIGMA needs MEDIAN > 0 and SIGMA > 0, got {median:g}, {sigma:g}")
        return LogNormal(median, sigma)
    if name == "choice":
        items = [v.strip() for v in rest.split(",")]
        if not rest.strip() or any(not v for v in items):
            raise ConfigError(key, f"choice:A,B,C needs one or more non-empty values, got {rest!r}")
        # each value is read like a --set value: numbers become numbers, words stay words
        return Choice(tuple(parse_override(f"v={v}")[1] for v in items))
    raise ConfigError(key, f"unknown distribution {name!r}; allowed forms: {DISTRIBUTION_FORMS}")


def parse_vary(text: str) -> tuple[str, Distribution]:
    """Parse one ``--vary KEY=DIST`` argument."""
    if not isinstance(text, str):
        raise ConfigError("--vary", f"must be a text KEY=DIST ({DISTRIBUTION_FORMS}), got {text!r}")
    if "=" not in text:
        raise ConfigError(
            text, f"--vary must look like KEY=DIST, e.g. plant.k_v=uniform:2.5e-5:1e-4 ({DISTRIBUTION_FORMS})"
        )
    key, dist = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(text, "--vary needs a key before '='")
    return key, parse_distribution(key, dist)
