"""The sensor stage: what every law sees (position sensor, velocity and acceleration sources, errors).

Runs once per sample before the laws, and turns the plant's measured outputs
(:data:`~ehservo.plant.base.MEASURED`: x, v, a, p_L) and the reference row into the
:class:`~ehservo.control.base.Meas` tuple, logging ``x_meas``, ``e1``, ``e2``, ``e3``.
Configured in ``[controller.sensor]``.

- position: quantised to an encoder count, plus seeded Gaussian noise (drawn in Python
  from the seed before the run and passed as a table, so a run is reproducible from its
  seed whatever executes it);
- velocity and acceleration: the true plant values (``acceleration = "state"``), the
  acceleration from the load pressure a = (A·p_L − k·x)/m with the design model's A, k, m
  (friction unknown), or a filtered differentiator of the measured position (which then
  also gives the velocity).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg

from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.control.base import CompileContext, Meas
from ehservo.errors import ConfigError
from ehservo.plant.base import Signal

ACCELERATION_SOURCES = ("state", "pressure", "differentiator")
STATE, PRESSURE, DIFFERENTIATOR = range(len(ACCELERATION_SOURCES))
# above this the differentiator reacts to each held step of its input: its acceleration
# estimate is then dominated by the staircase (measured: 6x too large at omega_f*Ts = 1)
MAX_DIFFERENTIATOR_OMEGA_TS = 0.5
#: state: the differentiator (x̂, v̂, â) and a started flag
N_SENSOR_STATE = 4
SIGNALS = (
    Signal("x_meas", "m", "measured position"),
    Signal("e1", "m", "position error x_meas - x_d"),
    Signal("e2", "m/s", "velocity error"),
    Signal("e3", "m/s^2", "acceleration error"),
)


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Sensor options common to every controller (keys ``controller.sensor.<name>``)."""

    quantisation: float = param(
        0.0, unit="m", lo=0.0, source="ehservo", doc="position resolution (encoder count); 0 = ideal sensor"
    )
    noise_std: float = param(0.0, unit="m", lo=0.0, source="ehservo", doc="std of Gaussian position noise")
    seed: int = param(0, lo=0, hi=2**63 - 1, source="ehservo", doc="seed of the position noise")
    acceleration: str = param(
        "state",
        choices=ACCELERATION_SOURCES,
        source="docs/design-notes.md §3",
        doc="how e3 gets the acceleration: true plant state, from load pressure (A·P_L − k·x)/m, "
        "or a filtered differentiator of measured position (which then also gives the velocity)",
    )
    omega_f: float = param(
        300.0, unit="rad/s", lo=0.0, lo_open=True, source="ehservo",
        doc="bandwidth of the differentiator (triple real pole); omega_f*Ts <= 0.5, or the held "
        "staircase input shows through in the acceleration",
    )

    def __post_init__(self) -> None:
        validate(self, "controller.sensor")

    def check(self, Ts: float, prefix: str) -> None:
        if self.acceleration == "differentiator" and self.omega_f * Ts > MAX_DIFFERENTIATOR_OMEGA_TS:
            raise ConfigError(
                f"{prefix}.omega_f",
                f"must be <= {MAX_DIFFERENTIATOR_OMEGA_TS / Ts:g} rad/s at Ts = {Ts:g} s "
                f"(omega_f*Ts <= {MAX_DIFFERENTIATOR_OMEGA_TS}), got {self.omega_f:g}",
            )

    def noise_table(self, n: int) -> np.ndarray:
        """Position noise [m] for samples 0..n−1 from ``seed`` (zeros when noise_std = 0)."""
        if self.noise_std == 0.0:
            return np.zeros(n)
        return np.random.default_rng(self.seed).normal(0.0, self.noise_std, n)

    def differentiator_matrices(self, Ts: float) -> np.ndarray:
        """Exact zero-order-hold discretisation of the differentiator at sample time Ts [s].

        The filter x̂''' = ω³(x_m − x̂) − 3ω²·x̂' − 3ω·x̂'' (triple pole at −ω, unit DC
        gain) gives position, velocity and acceleration estimates. Returned flat as
        [Ad (3×3, row-major), Bd (3)] for the compiled loop.
        """
        if self.acceleration != "differentiator":
            return np.zeros(12)  # unused; skips an expm per run (batch runs prepare thousands)
        w = self.omega_f
        Ac = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-(w**3), -3 * w**2, -3 * w]])
        Bc = np.array([[0.0], [0.0], [w**3]])
        M = np.zeros((4, 4))
        M[:3, :3] = Ac * Ts
        M[:3, 3:] = Bc * Ts
        E = scipy.linalg.expm(M)
        return np.concatenate([E[:3, :3].ravel(), E[:3, 3]])


class SensorParams(NamedTuple):
    """Compiled sensor parameters."""

    Ts: float
    quantisation: float
    acceleration: float
    A: float
    k: float
    m: float
    dmat: Any  # (12,) array
    noise: Any  # (n_samples,) array


def compile_sensor(config: SensorConfig, ctx: CompileContext) -> SensorParams:
    d = ctx.design
    return SensorParams(
        Ts=ctx.Ts,
        quantisation=config.quantisation,
        acceleration=float(ACCELERATION_SOURCES.index(config.acceleration)),
        A=d.A,
        k=d.k,
        m=d.m,
        dmat=config.differentiator_matrices(ctx.Ts),
        noise=config.noise_table(ctx.n_samples),
    )


@jit
def quantise(x: float, q: float) -> float:
    """Position as an encoder with resolution q [m] reports it (q = 0: exact)."""
    if q > 0.0:
        return q * math.floor(x / q + 0.5)
    return x


@jit
def differentiator_update(xf: np.ndarray, x_m: float, dmat: np.ndarray) -> None:
    """Advance the differentiator state xf = (x̂, v̂, â) by one sample with input x_m (in place)."""
    x0 = xf[0]
    x1 = xf[1]
    x2 = xf[2]
    xf[0] = dmat[0] * x0 + dmat[1] * x1 + dmat[2] * x2 + dmat[9] * x_m
    xf[1] = dmat[3] * x0 + dmat[4] * x1 + dmat[5] * x2 + dmat[10] * x_m
    xf[2] = dmat[6] * x0 + dmat[7] * x1 + dmat[8] * x2 + dmat[11] * x_m


@jit
def measure(sp: SensorParams, ss: np.ndarray, k: int, o: tuple, ref: np.ndarray, u_prev: float,
            sig: np.ndarray) -> Meas:
    """The :class:`Meas` of sample k from the plant outputs ``o`` (x, v, a, p_L, ...) and ``ref``."""
    noise = sp.noise[k] if k < sp.noise.shape[0] else 0.0
    x_m = quantise(o[0] + noise, sp.quantisation)
    v_m = o[1]
    if sp.acceleration == PRESSURE:  # from load pressure, friction unknown
        a_m = (sp.A * o[3] - sp.k * x_m) / sp.m
    else:
        a_m = o[2]
    if sp.acceleration == DIFFERENTIATOR:  # filtered differentiator of measured position
        if ss[3] == 0.0:
            ss[0] = x_m
            ss[1] = 0.0
            ss[2] = 0.0
        else:
            differentiator_update(ss[0:3], x_m, sp.dmat)
        v_m = ss[1]
        a_m = ss[2]
    ss[3] = 1.0
    e1 = x_m - ref[0]
    e2 = v_m - ref[1]
    e3 = a_m - ref[2]
    sig[0] = x_m
    sig[1] = e1
    sig[2] = e2
    sig[3] = e3
    return Meas(float(k), k * sp.Ts, x_m, v_m, a_m, o[3], e1, e2, e3, ref[0], ref[1], ref[2], ref[3], u_prev)
