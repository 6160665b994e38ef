"""Open loop (law ``"open-loop"``): a prescribed valve voltage, for identification experiments.

The voltage is evaluated at the controller samples t_k = k·Ts and held (zero-order
hold), exactly as a closed-loop controller's output would be, so rig data replayed from
a CSV table reaches the plant the way a real D/A converter delivers it.

Chirp (linear sweep): u(t) = bias + amp·sin(2π(f0·t + (f1 − f0)·t²/(2T))) for t ≤ T, then
bias + amp·sin(2π(f0·T + (f1 − f0)·T/2 + f1·(t − T))) (the sweep stays at f1).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.config.time import TIME_TOL
from ehservo.control.base import LAWS, CompileContext, Law, Meas
from ehservo.errors import ConfigError

SIGNALS = ("step", "sine", "chirp", "csv")


@dataclasses.dataclass(frozen=True)
class OpenLoopConfig:
    """A prescribed voltage u(t) (keys ``controller.open-loop.<name>``)."""

    signal: str = param("chirp", choices=SIGNALS, source="ehservo", doc="shape of u(t)")
    bias: float = param(0.0, unit="V", source="ehservo", doc="constant offset (before a step: the initial level)")
    amp: float = param(1.0, unit="V", source="ehservo", doc="step height or sine/chirp amplitude")
    t0: float = param(0.0, unit="s", lo=0.0, source="ehservo", doc="step time")
    freq: float = param(1.0, unit="Hz", lo=0.0, source="ehservo", doc="sine frequency")
    f0: float = param(0.5, unit="Hz", lo=0.0, source="ehservo", doc="chirp start frequency")
    f1: float = param(40.0, unit="Hz", lo=0.0, source="ehservo", doc="chirp end frequency")
    T: float = param(1.0, unit="s", lo=0.0, lo_open=True, source="ehservo", doc="chirp sweep duration")
    file: str = param(
        "", source="ehservo", path=True, doc="CSV file with columns t [s], u [V] (signal = 'csv')"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.open-loop")
        if self.signal == "csv" and not self.file:
            raise ConfigError("controller.open-loop.file", "signal = 'csv' needs a CSV file with columns t, u")

    def voltage(self, t: np.ndarray) -> np.ndarray:
        """u(t) [V] at the sample times t [s]."""
        t = np.asarray(t, dtype=float)
        if self.signal == "step":
            # the tolerance makes a step at t0 land on the sample k·Ts that equals t0 even when
            # k·Ts rounds just below it
            return self.bias + self.amp * (t >= self.t0 - TIME_TOL)
        if self.signal == "sine":
            return self.bias + self.amp * np.sin(2 * np.pi * self.freq * t)
        if self.signal == "chirp":
            tc = np.minimum(t, self.T)
            phase = self.f0 * tc + (self.f1 - self.f0) * tc**2 / (2 * self.T) + self.f1 * (t - tc)
            return self.bias + self.amp * np.sin(2 * np.pi * phase)
        return _csv_voltage(Path(self.file), t)


def _csv_voltage(path: Path, t: np.ndarray) -> np.ndarray:
    """Replay a (t, u) table with zero-order hold: the last row at or before each t."""
    from ehservo.inputs.tabulated import read_csv_columns  # the project's one strict CSV reader

    cols = read_csv_columns(path, ("t", "u"), "controller.open-loop.file", min_rows=1)
    tt, uu = cols["t"], cols["u"]
    # the tolerance lets a sample time k·Ts that rounds just below a table time hold that row
    idx = np.searchsorted(tt, t + TIME_TOL, side="right") - 1
    return np.where(idx < 0, uu[0], uu[np.clip(idx, 0, tt.size - 1)])


class OpenLoopParams(NamedTuple):
    u: Any  # (n_samples,) voltages [V] at the sample instants


@jit
def step(p: OpenLoopParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """The prescribed voltage of sample k (the last one held beyond the table)."""
    k = int(m.k)
    return p.u[k] if k < p.u.shape[0] else p.u[p.u.shape[0] - 1]


@LAWS.register("open-loop")
class OpenLoop(Law):
    """A prescribed voltage u(t), sampled and held."""

    name = "open-loop"
    Config = OpenLoopConfig
    needs = frozenset()  # reads only the sample index
    step = step

    @classmethod
    def compile(cls, config: OpenLoopConfig, ctx: CompileContext) -> OpenLoopParams:
        u = np.asarray(config.voltage(ctx.t_samples), float)
        if not np.all(np.isfinite(u)):
            raise ConfigError("controller.open-loop", "the prescribed voltage has non-finite values")
        return OpenLoopParams(u=np.ascontiguousarray(u))
