"""References that are not moves: a sine, a constant, a step."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ehservo.config import param, validate
from ehservo.inputs.base import FloatArray, TypedTable, as_times, held_at

__all__ = ["Constant", "Sine", "Step"]

# --------------------------------------------------------------------------------------
# Periodic and constant references
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Sine(TypedTable):
    """Sinusoidal reference x(t) = offset + amplitude·sin(2π·frequency·t + phase).

    Note that it does not start at rest unless the phase is ±π/2: from a state at rest the
    tracking error is then not zero at t = 0.

    Parameters
    ----------
    amplitude:
        Amplitude [m], ≥ 0.
    frequency:
        Frequency [Hz], > 0.
    offset:
        Mean position [m].
    phase:
        Phase at t = 0 [rad].
    """

    amplitude: float = param(0.01, unit="m", lo=0.0, doc="amplitude")
    frequency: float = param(1.0, unit="Hz", lo=0.0, lo_open=True, doc="frequency")
    offset: float = param(0.0, unit="m", doc="mean position")
    phase: float = param(0.0, unit="rad", doc="phase at t = 0")

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "sine"
    _required: ClassVar[tuple[str, ...]] = ("amplitude", "frequency")

    def __post_init__(self) -> None:
        validate(self)

    @property
    def end_time(self) -> float:
        """A sine never comes to rest: ``inf``."""
        return math.inf

    @property
    def period(self) -> float:
        """Period [s]."""
        return 1.0 / self.frequency

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³]) at times ``t`` [s], shape (4, len(t))."""
        t = as_times(t)
        w = 2.0 * math.pi * self.frequency
        arg = w * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        amp = self.amplitude
        return np.stack([self.offset + amp * s, amp * w * c, -amp * w**2 * s, -amp * w**3 * c])



@dataclasses.dataclass(frozen=True)
class Constant(TypedTable):
    """Constant reference (regulation to a set point).

    Parameters
    ----------
    x0:
        Set point [m].
    """

    x0: float = param(0.0, unit="m", doc="set point")

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "constant"
    _required: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        validate(self)

    @property
    def end_time(self) -> float:
        """Constant from the start: 0 s."""
        return 0.0

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], 0, 0, 0) at times ``t`` [s], shape (4, len(t))."""
        return held_at(as_times(t), self.x0)



@dataclasses.dataclass(frozen=True)
class Step(TypedTable):
    """A set-point step x0 -> x1 at t0, as a Simulink Step block gives it: discontinuous.

    x_d = x0 before t0 and x1 from t0 on (right-continuous, like every piecewise
    reference here); ẋ_d = ẍ_d = x⃛_d = 0 everywhere. The derivative of a jump is an
    impulse that a sampled reference cannot carry, so the feedforward of the laws that
    use the derivatives (SMC's x⃛_d, ARC) sees nothing of the step and the feedback sees
    the whole jump at once: the error jumps by ``|x1 − x0|``, the valve saturates and the
    response is the loop's large-signal step response, not tracking. That is what a
    step test on a rig measures, so the step is not smoothed behind the user's back;
    :func:`~ehservo.inputs.feasibility.check_feasibility` reports it as infeasible and building one with x1 ≠ x0
    warns (:class:`~ehservo.errors.ConfigWarning`). For a move the plant can follow,
    use ``quintic``/``septic`` (rest-to-rest polynomials) or ``scurve`` (limited v, a, jerk).

    Parameters
    ----------
    x0:
        Position before the step [m].
    x1:
        Position from t0 on [m].
    t0:
        Step time [s] (0: the run starts with the jump; the plant starts at rest at sim.x0).
    """

    x0: float = param(0.0, unit="m", source="ehservo", doc="position before the step")
    x1: float = param(0.001, unit="m", source="ehservo", doc="position from t0 on")
    t0: float = param(0.1, unit="s", lo=0.0, source="ehservo", doc="step time")

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "step"
    _required: ClassVar[tuple[str, ...]] = ("x1",)
    #: the reference jumps: its derivatives (zero) do not describe it
    discontinuous: ClassVar[bool] = True

    def __post_init__(self) -> None:
        validate(self)
        if self.x1 != self.x0:
            import warnings

            from ehservo.errors import ConfigWarning

            warnings.warn(ConfigWarning("reference.type", (
                f"'step' jumps by {abs(self.x1 - self.x0):g} m at t = {self.t0:g} s with zero derivatives: the "
                "error jumps, the valve saturates and the run is a large-signal step response; for a move the "
                "plant can follow use type = 'quintic', 'septic' or 'scurve'")), stacklevel=2)

    @property
    def end_time(self) -> float:
        """Time [s] from which the reference is constant: the step time."""
        return self.t0

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], 0, 0, 0) at times ``t`` [s], shape (4, len(t)): x0 before t0, x1 from t0 on."""
        t = as_times(t)
        out = held_at(t, self.x0)
        out[0, t >= self.t0] = self.x1
        return out



