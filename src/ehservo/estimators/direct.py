"""The measured channels as they are: no estimation (``controller.estimator.type = "direct"``).

With the ``ideal`` sensing profile this is what ehservo did before estimators existed
(``controller.sensor.acceleration = "state"``): the laws read the plant's true states.
On a rig it provides only what is measured (position, and the load pressure where there
are pressure transducers), so a law that needs velocity or acceleration is refused.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import validate
from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext


@dataclasses.dataclass(frozen=True)
class DirectConfig:
    """No keys: the channels pass through."""

    def __post_init__(self) -> None:
        validate(self, "controller.estimator")


class DirectParams(NamedTuple):
    unused: float


@jit
def step(p: DirectParams, state: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    return Estimate(c.x, c.v, c.a, c.p_L, 0.0)


@ESTIMATORS.register("direct")
class Direct(Estimator):
    """The measured channels, unchanged."""

    name = "direct"
    Config = DirectConfig
    needs = frozenset({"x"})
    step = step

    @classmethod
    def provides(cls, config: Any, measured: frozenset[str]) -> frozenset[str]:
        return frozenset(measured)

    @classmethod
    def compile(cls, config: Any, ctx: EstimatorContext) -> DirectParams:
        return DirectParams(0.0)
