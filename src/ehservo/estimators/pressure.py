"""Acceleration from the load pressure, a = (A·p_L − k·x)/m (``controller.estimator.type = "pressure"``).

The force balance (4) without friction and load: the design model's A, k, m and the
measured p_L and x. Friction and any external force are unknown to it, so at rest the
estimate is biased by F/m (docs/design-notes.md §3); velocity must be measured.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import validate
from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext


@dataclasses.dataclass(frozen=True)
class PressureConfig:
    """No keys: the design model's A, k, m are used."""

    def __post_init__(self) -> None:
        validate(self, "controller.estimator")


class PressureParams(NamedTuple):
    A: float
    k: float
    m: float


@jit
def step(p: PressureParams, state: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    a = (p.A * c.p_L - p.k * c.x) / p.m  # eq. (4) with F = 0
    return Estimate(c.x, c.v, a, c.p_L, 0.0)


@ESTIMATORS.register("pressure")
class Pressure(Estimator):
    """Acceleration from the load pressure (friction unknown); velocity measured."""

    name = "pressure"
    Config = PressureConfig
    needs = frozenset({"x", "v", "p_L"})
    step = step

    @classmethod
    def provides(cls, config: Any, measured: frozenset[str]) -> frozenset[str]:
        return frozenset({"x", "v", "a", "p_L"})

    @classmethod
    def compile(cls, config: Any, ctx: EstimatorContext) -> PressureParams:
        d = ctx.design
        return PressureParams(A=d.A, k=d.k, m=d.m)
