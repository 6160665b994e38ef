"""Levant's robust exact differentiator, sampled form (``controller.estimator.type = "levant"``).

The arbitrary-order differentiator of A. Levant, "Higher-order sliding modes,
differentiation and output-feedback control", Int. J. Control 76(9-10), 2003, in its
non-recursive form, for a signal f whose n-th derivative is L-Lipschitz (``|f^(n+1)|`` ≤ L)::

    ż_i = −λ_{n−i}·L^{(i+1)/(n+1)}·|z_0 − f|^{(n−i)/(n+1)}·sgn(z_0 − f) + z_{i+1},  i = 0..n−1
    ż_n = −λ_0·L·sgn(z_0 − f)

discretised as M. Livne and A. Levant, "Proper discretization of homogeneous
differentiators", Automatica 50(8), 2014: one explicit step of the correction terms plus
the exact Taylor transport of the chain, z_i ← z_i + τ·v_i + Σ_{j>i} τ^{j−i}/(j−i)!·z_j,
which keeps the differentiator's homogeneous accuracy: without noise, after a finite
transient, ``|z_i − f^(i)|`` ≤ μ_i·L·τ^{n+1−i}; with noise of size ε, ~ L^{i/(n+1)}·ε^{(n+1−i)/(n+1)}.

Gives velocity and acceleration (order ≥ 2) from the measured position; the laws see the
measured position itself (``position = "measured"``) or z_0. The estimate the laws get at
t_k is the differentiator's state at t_k, transported from the samples up to t_{k−1}
(the scheme's update with sample k yields the state at t_{k+1}).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext
from ehservo.plant.base import Signal

#: λ_0..λ_n of the non-recursive form for n = 1..5 (Levant 2018, "Robust exact filtering
#: differentiators", Table 1; the n = 1, 2 values are Levant 2003's)
LAMBDAS = {
    1: (1.1, 1.5),
    2: (1.1, 2.12, 2.0),
    3: (1.1, 3.06, 4.16, 3.0),
    4: (1.1, 4.57, 9.30, 10.03, 5.0),
    5: (1.1, 6.75, 20.26, 32.24, 23.72, 7.0),
}
MAX_ORDER = max(LAMBDAS)
SOURCE = "Levant 2003 (IJC 76); Livne & Levant 2014 (Automatica 50)"


@dataclasses.dataclass(frozen=True)
class LevantConfig:
    """Keys ``controller.estimator.<name>``."""

    order: int = param(2, lo=1, hi=MAX_ORDER, source=SOURCE,
                       doc="differentiation order n (2 gives velocity and acceleration)")
    L: float = param(1000.0, unit="m/s^(n+1)", lo=0.0, lo_open=True, source="ehservo (tuned on paper-nominal)",
                     doc="Lipschitz constant of the n-th derivative of the position: a bound on |x^(n+1)|")
    position: str = param("measured", choices=("measured", "estimated"), source="ehservo",
                          doc="what the laws see as position: the measurement, or the differentiator's z_0")

    def __post_init__(self) -> None:
        validate(self, "controller.estimator")


class LevantParams(NamedTuple):
    n: float
    Ts: float
    gain: Any  # (n+1,): λ_{n−i}·L^{(i+1)/(n+1)}
    power: Any  # (n+1,): (n−i)/(n+1)
    taylor: Any  # (n+1, n+1): τ^{j−i}/(j−i)! for j > i
    estimated_position: float


@jit
def step(p: LevantParams, z: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    n = int(p.n)
    started = n + 1
    if z[started] == 0.0:  # at rest at the first measurement
        z[0] = c.x
        for i in range(1, n + 1):
            z[i] = 0.0
    # the state is the estimate at t_k (from the samples up to t_{k-1}); the update below, with
    # this sample's error, transports it to t_{k+1}
    z0 = z[0]
    z1 = z[1]
    z2 = z[2] if n >= 2 else np.nan
    if z[started] != 0.0:
        e = z[0] - c.x
        s = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
        ae = abs(e)
        for i in range(n + 1):  # ascending i: z_j (j > i) are still the old values when z_i is updated
            acc = z[i] - p.Ts * p.gain[i] * (ae ** p.power[i] if p.power[i] > 0.0 else 1.0) * s
            for j in range(i + 1, n + 1):
                acc += p.taylor[i, j] * z[j]
            z[i] = acc
    z[started] = 1.0
    x = z0 if p.estimated_position != 0.0 else c.x
    sig[0] = z0
    return Estimate(x, z1, z2, c.p_L, 0.0)


@ESTIMATORS.register("levant")
class Levant(Estimator):
    """Levant's robust exact differentiator of the measured position (sampled form)."""

    name = "levant"
    Config = LevantConfig
    n_state = MAX_ORDER + 2
    needs = frozenset({"x"})
    signals = (Signal("z0", "m", "the differentiator's position estimate"),)
    step = step

    @classmethod
    def provides(cls, config: LevantConfig, measured: frozenset[str]) -> frozenset[str]:
        out = {"x", "v"} | ({"a"} if config.order >= 2 else set())
        return frozenset(out | (measured & {"p_L"}))

    @classmethod
    def compile(cls, config: LevantConfig, ctx: EstimatorContext) -> LevantParams:
        return compile_params(config.order, config.L, ctx.Ts, config.position == "estimated")


def compile_params(n: int, L: float, Ts: float, estimated_position: bool = False) -> LevantParams:
    """The compiled parameters for order n, Lipschitz constant L and sample time Ts [s]."""
    lam = LAMBDAS[n]
    gain = np.array([lam[n - i] * L ** ((i + 1) / (n + 1)) for i in range(n + 1)])
    power = np.array([(n - i) / (n + 1) for i in range(n + 1)])
    taylor = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for j in range(i + 1, n + 1):
            taylor[i, j] = Ts ** (j - i) / math.factorial(j - i)
    return LevantParams(n=float(n), Ts=Ts, gain=gain, power=power, taylor=taylor,
                        estimated_position=1.0 if estimated_position else 0.0)
