"""Fitted parameters of :mod:`ehservo.analysis.identify`: coordinates, scales, bounds, ordered pairs."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ehservo.errors import ConfigError
from ehservo.plant.base import ParameterSet

#: (lower, upper) pairs a model requires in this order (lower <= upper), e.g. Coulomb below static friction
ORDERED_PAIRS = (("F_c", "F_s"), ("p_vap", "p_T"), ("p_T", "P_s"))


@dataclasses.dataclass(frozen=True)
class FitParameter:
    """One fitted parameter and its coordinate θ, 0 at the start value.

    θ = ln(value/start) (``log``), (value − start)/scale (linear, scale = ``|start|``), or, for
    the upper member of an ordered pair whose lower member is fitted too (``above``, e.g.
    F_s above F_c), θ = ln(gap/gap_0) with gap = value − lower. Starting at θ = 0 makes the
    optimiser's first trust region one unit: a factor e, or 100 % of the start value.
    """

    symbol: str
    unit: str
    start: float
    log: bool
    scale: float
    lo: float
    hi: float
    above: str | None = None
    gap0: float = 0.0

    @property
    def kind(self) -> str:
        if self.above is not None:
            return f"log({self.symbol} - {self.above})"
        return "log" if self.log else "linear"

    def theta(self, value: float, lower: float = 0.0) -> float:
        if self.above is not None:
            return math.log((value - lower) / self.gap0)
        return math.log(value / self.start) if self.log else (value - self.start) / self.scale

    def value(self, theta: float, lower: float = 0.0) -> float:
        if self.above is not None:
            return lower + self.gap0 * math.exp(theta)
        return self.start * math.exp(theta) if self.log else self.start + theta * self.scale

    def theta_bounds(self) -> tuple[float, float]:
        if self.above is not None:
            return -np.inf, np.inf
        if self.log:
            lo = math.log(self.lo / self.start) if self.lo > 0.0 else -np.inf
            hi = math.log(self.hi / self.start) if math.isfinite(self.hi) else np.inf
            return lo, hi
        return (self.lo - self.start) / self.scale, (self.hi - self.start) / self.scale


def fit_parameter(params: ParameterSet, symbol: str, bounds: tuple[float, float] | None = None,
                  fitted: Sequence[str] = ()) -> FitParameter:
    """How ``symbol`` is fitted: scale, start, bounds (from its range, narrowed by ``bounds`` and ordered pairs)."""
    info = type(params).field_info(symbol)
    if info.kind is not float:
        raise ConfigError("--fit", f"plant.{symbol} is not a number ({info.range_text()}); only numbers can be fitted")
    unused = getattr(params, "unused", None)
    if unused is not None and symbol in unused():
        raise ConfigError("--fit", f"plant.{symbol} has no effect with this parameter set's choices "
                          f"(e.g. valve_data = {params['valve_data']!r}, friction_model = "
                          f"{params['friction_model']!r}); fit the parameters that are in use")
    start = float(params[symbol])
    lo = -np.inf if info.lo is None else float(info.lo)
    hi = np.inf if info.hi is None else float(info.hi)
    if bounds is not None:
        b_lo, b_hi = bounds
        if not (b_lo < b_hi) or b_lo < lo or b_hi > hi:
            raise ConfigError("--bounds", f"plant.{symbol}: {b_lo:g}:{b_hi:g} must be an interval within its range "
                              f"{info.range_text()}")
        lo, hi = b_lo, b_hi
    symbols = set(type(params).symbols())
    above = None
    for low, high in ORDERED_PAIRS:
        if not {low, high} <= symbols:
            continue
        if symbol == low and high not in fitted:
            hi = min(hi, float(params[high]))
        elif symbol == high and low not in fitted:
            lo = max(lo, float(params[low]))
        elif symbol == high:
            above = low
    if not (lo <= start <= hi):
        raise ConfigError("--bounds", f"plant.{symbol}: the start value {start:g} lies outside {lo:g}:{hi:g}")
    info_lo_ok = info.lo is not None and info.lo >= 0.0
    log = info_lo_ok and start > 0.0
    if above is not None:
        gap = start - float(params[above])
        if not gap > 0.0:
            raise ConfigError("--fit", f"plant.{symbol} is fitted as plant.{above} + a positive gap, but its start "
                              f"value {start:g} is not above plant.{above} = {params[above]:g}; set a larger start")
        return FitParameter(symbol=symbol, unit=info.unit, start=start, log=True, scale=1.0, lo=lo, hi=hi,
                            above=above, gap0=gap)
    if not log and start == 0.0:
        raise ConfigError("--fit", f"plant.{symbol} starts at 0 and is fitted on a linear scale in units of its start "
                          f"value: give a typical magnitude with --set plant.{symbol}=...")
    if log and start <= lo:
        raise ConfigError("--fit", f"plant.{symbol}: the start value {start:g} must lie above its lower bound {lo:g}")
    return FitParameter(symbol=symbol, unit=info.unit, start=start, log=log, scale=1.0 if log else abs(start),
                        lo=lo, hi=hi)
