"""A linear filtered differentiator of the measured position (``controller.estimator.type = "differentiator"``).

The filter x̂''' = ω³(x_m − x̂) − 3ω²·x̂' − 3ω·x̂'' (triple pole at −ω, unit DC gain),
discretised exactly for a sampled-and-held input, gives velocity and acceleration; the
position the laws see is the measurement itself. This is 0.2's
``controller.sensor.acceleration = "differentiator"``, unchanged.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg

from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.errors import ConfigError
from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext

# above this the differentiator reacts to each held step of its input: its acceleration
# estimate is then dominated by the staircase (measured: 6x too large at omega_f*Ts = 1)
MAX_OMEGA_TS = 0.5
STARTED = 3


@dataclasses.dataclass(frozen=True)
class DifferentiatorConfig:
    """Keys ``controller.estimator.<name>``."""

    omega_f: float = param(
        300.0, unit="rad/s", lo=0.0, lo_open=True, source="ehservo",
        doc="bandwidth of the differentiator (triple real pole); omega_f*Ts <= 0.5, or the held "
        "staircase input shows through in the acceleration",
    )

    def __post_init__(self) -> None:
        validate(self, "controller.estimator")


class DifferentiatorParams(NamedTuple):
    dmat: Any  # (12,): Ad (3×3 row-major), Bd (3)


def matrices(omega_f: float, Ts: float) -> np.ndarray:
    """Exact zero-order-hold discretisation [Ad (3×3, row-major), Bd (3)] at sample time Ts [s]."""
    w = omega_f
    Ac = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-(w**3), -3 * w**2, -3 * w]])
    Bc = np.array([[0.0], [0.0], [w**3]])
    M = np.zeros((4, 4))
    M[:3, :3] = Ac * Ts
    M[:3, 3:] = Bc * Ts
    E = scipy.linalg.expm(M)
    return np.concatenate([E[:3, :3].ravel(), E[:3, 3]])


@jit
def update(xf: np.ndarray, x_m: float, dmat: np.ndarray) -> None:
    """Advance the filter state xf = (x̂, v̂, â) by one sample with input x_m (in place)."""
    x0 = xf[0]
    x1 = xf[1]
    x2 = xf[2]
    xf[0] = dmat[0] * x0 + dmat[1] * x1 + dmat[2] * x2 + dmat[9] * x_m
    xf[1] = dmat[3] * x0 + dmat[4] * x1 + dmat[5] * x2 + dmat[10] * x_m
    xf[2] = dmat[6] * x0 + dmat[7] * x1 + dmat[8] * x2 + dmat[11] * x_m


@jit
def step(p: DifferentiatorParams, ss: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    if ss[STARTED] == 0.0:  # at rest at the first measurement
        ss[0] = c.x
        ss[1] = 0.0
        ss[2] = 0.0
    else:
        update(ss[0:3], c.x, p.dmat)
    ss[STARTED] = 1.0
    return Estimate(c.x, ss[1], ss[2], c.p_L, 0.0)


@ESTIMATORS.register("differentiator")
class Differentiator(Estimator):
    """Velocity and acceleration from a triple-pole filter of the measured position."""

    name = "differentiator"
    Config = DifferentiatorConfig
    n_state = 4
    needs = frozenset({"x"})
    step = step

    @classmethod
    def provides(cls, config: Any, measured: frozenset[str]) -> frozenset[str]:
        return frozenset({"x", "v", "a"} | (measured & {"p_L"}))

    @classmethod
    def check(cls, config: DifferentiatorConfig, Ts: float, prefix: str) -> None:
        if config.omega_f * Ts > MAX_OMEGA_TS:
            raise ConfigError(
                f"{prefix}.omega_f",
                f"must be <= {MAX_OMEGA_TS / Ts:g} rad/s at Ts = {Ts:g} s (omega_f*Ts <= {MAX_OMEGA_TS}), "
                f"got {config.omega_f:g}",
            )

    @classmethod
    def compile(cls, config: DifferentiatorConfig, ctx: EstimatorContext) -> DifferentiatorParams:
        return DifferentiatorParams(dmat=matrices(config.omega_f, ctx.Ts))
