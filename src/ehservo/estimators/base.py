"""What a state estimator is, what it reads and what it gives the laws.

Between the measurement chain (:mod:`ehservo.sensing`: what the rig's transducers and
converters deliver) and the control laws sits one **estimator**: it turns the measured
channels of sample k into the states the laws use. An estimator is one class (an
:class:`Estimator` subclass) in one module, registered by name in :data:`ESTIMATORS` or
named by import path (``"mypkg.obs:MyObserver"``), configured in ``[controller.estimator]``
(``type = "<name>"`` plus its own keys). It owns

- its configuration: a frozen :func:`~ehservo.config.param` dataclass ``Config``;
- ``needs``: the measured channels it reads (a subset of :data:`CHANNELS`) and
  ``provides(config, measured)``: what it estimates from them (a subset of
  :data:`QUANTITIES`; ``d`` is the lumped disturbance of model (5));
- ``compile(config, ctx) -> params`` (its own NamedTuple), on the design model (5) and
  the measurement-error figures of the sensing profile in ``ctx`` (never the simulated plant);
- its state size ``n_state`` and its own logged ``signals``;
- a compiled ``step(params, state, c: Channels, u: float, sig) -> Estimate``: ``c`` is
  what the chain measured at sample k, ``u`` [V] the voltage applied to the valve during
  the last sample interval [t_{k−1}, t_k) (after saturation, the DAC and any computation
  delay: the controller knows it, and an observer must predict with what really acted).

A law declares what it needs (``Law.needs``, from :data:`QUANTITIES`, and the measured
chamber pressures of :data:`PASS_THROUGH`, which reach the laws unestimated); the
controller checks at configuration time that the estimator provides it (and the sensing
measures the pass-through channels) and refuses the combination in one line naming the fix.

Timing of one sample k: the chain samples the plant at t_k, the estimator steps (it may
use c of sample k: a *current* estimator), the laws step on its estimate, the command is
saturated, converted by the DAC and applied at t_k (or t_{k+1} with one sample of delay).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ehservo.config.fields import Signal
from ehservo.config.registry import Registry
from ehservo.plant.design import DesignModel

#: measured channels a sensing profile may deliver (SI: m, m/s, m/s², Pa); p_A, p_B are the two chamber
#: transducers' readings (sensing.pressure.mode = "chambers" only, whose p_L is p_A − alpha·p_B)
CHANNELS = ("x", "v", "a", "p_L", "p_A", "p_B")
#: quantities an estimator may provide: the states of (5), the load pressure, the lumped disturbance d [m/s³]
QUANTITIES = ("x", "v", "a", "p_L", "d")
#: measured channels a law may read from Meas as the chain delivered them (no estimator in between): the
#: chamber pressures [Pa]. A law that reads them lists them in ``Law.needs``; the sensing must measure them.
PASS_THROUGH = ("p_A", "p_B")
#: what each quantity is, for messages
DESCRIPTIONS = {
    "x": "position", "v": "velocity", "a": "acceleration", "p_L": "load pressure",
    "d": "disturbance estimate (the lumped d of model 5)",
    "p_A": "measured chamber pressure A", "p_B": "measured chamber pressure B",
}

#: Estimators by name (``controller.estimator.type``); a plugin adds one with ``@ESTIMATORS.register("name")``.
ESTIMATORS: Registry[type[Estimator]] = Registry(
    "estimator",
    builtin_modules=(
        "ehservo.estimators.direct",
        "ehservo.estimators.pressure",
        "ehservo.estimators.differentiator",
        "ehservo.estimators.levant",
        "ehservo.estimators.kalman",
        "ehservo.estimators.eso",
    ),
)


class Channels(NamedTuple):
    """What the measurement chain delivered at sample k (SI units).

    ``k`` sample index, ``t`` [s], ``x`` [m], ``v`` [m/s], ``a`` [m/s²], ``p_L`` [Pa] (load
    pressure: one differential transducer, or p_A − alpha·p_B of the chamber transducers),
    ``p_A``, ``p_B`` [Pa] (the chamber transducers' readings; sensing.pressure.mode = "chambers").
    A channel the sensing profile does not have is NaN: the configuration check makes
    sure no estimator or law reads it (a NaN reaching the valve would be a bug, and it shows).
    p_A and p_B come last and default to NaN so that code building Channels by position
    from Python keeps working (compiled code must pass every field: numba ignores defaults).
    """

    k: float
    t: float
    x: float
    v: float
    a: float
    p_L: float
    p_A: float = math.nan
    p_B: float = math.nan


class Estimate(NamedTuple):
    """An estimator's output at sample k: states of model (5), load pressure, disturbance.

    ``x`` [m], ``v`` [m/s], ``a`` [m/s²], ``p_L`` [Pa], ``d`` [m/s³] (the lumped
    disturbance of eq. 5; 0.0 from an estimator that does not estimate it). A quantity not
    in the estimator's ``provides`` may be anything (NaN by convention).
    """

    x: float
    v: float
    a: float
    p_L: float
    d: float


@dataclasses.dataclass(frozen=True)
class SensingSummary:
    """What an estimator may know about the measurement chain when it compiles.

    ``measured``: the channels the profile delivers; ``std``: channel -> standard
    deviation of its measurement error [SI unit of the channel] (noise, resolution and ADC
    step as uniform quantisation q²/12, combined); ``delay``: computation delay in samples.
    """

    measured: frozenset[str]
    std: Mapping[str, float]
    delay: int = 0

    @classmethod
    def ideal(cls) -> SensingSummary:
        return cls(frozenset(CHANNELS), {c: 0.0 for c in CHANNELS}, 0)


@dataclasses.dataclass(frozen=True)
class EstimatorContext:
    """What an estimator may use to compile: the design model (5), the sample time [s], the sensing."""

    design: DesignModel
    Ts: float
    sensing: SensingSummary


class Estimator:
    """Base class of state estimators (class-level declarations only; never instantiated)."""

    name: ClassVar[str] = ""
    Config: ClassVar[type]
    signals: ClassVar[tuple[Signal, ...]] = ()
    n_state: ClassVar[int] = 0
    #: measured channels the estimator reads (a subset of CHANNELS)
    needs: ClassVar[frozenset[str]] = frozenset({"x"})
    #: compiled ``step(params, state, c: Channels, u, sig) -> Estimate``
    step: ClassVar[Any]

    @classmethod
    def provides(cls, config: Any, measured: frozenset[str]) -> frozenset[str]:
        """What the estimator estimates when the chain delivers ``measured`` (default: x)."""
        return frozenset({"x"})

    @classmethod
    def compile(cls, config: Any, ctx: EstimatorContext) -> tuple[Any, ...]:
        raise NotImplementedError

    @classmethod
    def check(cls, config: Any, Ts: float, prefix: str) -> None:
        """Cross-checks that need the sample time (raise :class:`ConfigError` naming ``prefix.key``)."""

    @classmethod
    def initial_state(cls, config: Any) -> np.ndarray:
        return np.zeros(cls.n_state)

    @classmethod
    def source_files(cls) -> tuple[str, ...]:
        """Files the compiled code of this estimator depends on (for the kernel cache key).

        Its transitive closure, as for a law (:func:`ehservo.cache.keys.dependency_files`).
        """
        from ehservo.cache.keys import dependency_files

        return dependency_files(cls)


def estimator_class(name: str, key: str) -> type[Estimator]:
    """The estimator registered as ``name``, or imported from ``"module:Class"``; ConfigError naming ``key``."""
    return ESTIMATORS.get_unit(name, key, Estimator, "estimator",
                               "an estimator (a subclass of ehservo.estimators.Estimator)")


def missing_text(missing: frozenset[str] | set[str]) -> str:
    """'acceleration (a), velocity (v)' for a message."""
    return ", ".join(f"{DESCRIPTIONS[q]} ({q})" for q in (*QUANTITIES, *PASS_THROUGH) if q in missing)
