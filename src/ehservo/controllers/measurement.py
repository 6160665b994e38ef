"""What a controller sees: position sensor (quantisation, seeded noise) and acceleration estimates.

Noise is drawn in Python from a seeded generator before the run and passed to the
compiled loop as a table, so a run is reproducible from its seed whatever executes it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg

from ehservo._jit import jit
from ehservo.config import param, validate

ACCELERATION_SOURCES = ("state", "pressure", "differentiator")


@dataclasses.dataclass(frozen=True)
class MeasurementConfig:
    """Sensor options common to every controller (keys ``controller.<name>``)."""

    quantisation: float = param(
        0.0, unit="m", lo=0.0, source="ehservo", doc="position resolution (encoder count); 0 = ideal sensor"
    )
    noise_std: float = param(0.0, unit="m", lo=0.0, source="ehservo", doc="std of Gaussian position noise")
    seed: int = param(0, lo=0, source="ehservo", doc="seed of the position noise")
    acceleration: str = param(
        "state",
        choices=ACCELERATION_SOURCES,
        source="paper-notes §3",
        doc="how e3 gets the acceleration: true plant state, from load pressure (A·P_L − k·x)/m, "
        "or a filtered differentiator of measured position (which then also gives the velocity)",
    )
    omega_f: float = param(
        300.0, unit="rad/s", lo=0.0, lo_open=True, source="ehservo",
        doc="bandwidth of the differentiator (triple real pole); omega_f*Ts <= 0.5, or the held "
        "staircase input shows through in the acceleration",
    )

    def __post_init__(self) -> None:
        validate(self, "controller")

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


def acceleration_code(name: str) -> int:
    return ACCELERATION_SOURCES.index(name)
