"""Reference trajectories: desired position and its first three derivatives.

The sliding-mode controller of the paper (eq. 12, corrected in docs/design-notes.md §2) needs the
*third* derivative of the desired position, so every reference returns four rows

====  =========  ========
row   quantity   unit
====  =========  ========
0     x_d        m
1     ẋ_d        m/s
2     ẍ_d        m/s²
3     x⃛_d        m/s³
====  =========  ========

from :meth:`Reference.evaluate`, vectorised over a time array (the engine evaluates the
reference once on the whole controller sample grid ``t = k·Ts``).

Conventions
-----------
* Times are in s, positions in m. Every reference is a frozen dataclass whose numbers are
  :func:`ehservo.config.param` fields, validated on construction.
* Piecewise references are **right-continuous**: at a junction (the start or end of a
  move) the value of the segment that *starts* there is returned. A sampled controller
  holds that value over the following sample, so this is the consistent choice for a
  zero-order hold. At t = t0 + duration a move already returns its target exactly, with
  zero derivatives.
* Outside a move, the reference is held constant (zero derivatives).
* :func:`reference_from_config` is the strict TOML loader and ``to_config()`` its inverse.

The paper's reference (docs/design-notes.md §4) is :func:`paper_reference`; :func:`check_feasibility`
estimates the control voltage a reference needs from the reduced design model (paper
eq. 5), which is how the paper chose its velocity and acceleration limits ("taking into
account u_max = 10 V", paper §6).
"""

from __future__ import annotations

import array
import csv
import dataclasses
import difflib
import io
import math
import os
import re
from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np
import numpy.polynomial.polynomial as npoly
from numpy.typing import ArrayLike, NDArray

from ehservo.config import check_value, fields_of, param, to_mapping, unknown_key_error, validate
from ehservo.config.registry import Registry
from ehservo.errors import ConfigError

FloatArray = NDArray[np.float64]

__all__ = [
    "TIME_TOL",
    "Constant",
    "CsvReference",
    "Feasibility",
    "Move",
    "Quintic",
    "Reference",
    "SCurve",
    "SCurveMove",
    "Septic",
    "Sequence",
    "Sine",
    "Step",
    "check_feasibility",
    "paper_reference",
    "read_csv_columns",
    "reference_from_config",
]

#: Tolerance [s] when comparing times that were computed by different arithmetic (a move
#: start written in a file against the end of the previous move, ``start + duration``).
#: Far below any useful step size (≥ 1e-7 s) and far above double rounding at t ≤ 1e4 s
#: (≈ 2e-12 s), so it only forgives rounding, never a real overlap.
TIME_TOL = 1e-9

#: Number of rows returned by :meth:`Reference.evaluate`: x, ẋ, ẍ, x⃛.
N_DERIVATIVES = 4


@runtime_checkable
class Reference(Protocol):
    """What the engine and the controllers need from a reference trajectory."""

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x, ẋ, ẍ, x⃛) at times ``t`` [s]; shape ``(4, len(t))``, SI units."""
        ...

    def to_config(self) -> dict[str, Any]:
        """The configuration table that :func:`reference_from_config` turns back into ``self``."""
        ...


def _as_times(t: ArrayLike) -> FloatArray:
    """``t`` as a 1-D float array (a scalar becomes one sample)."""
    arr = np.atleast_1d(np.asarray(t, dtype=np.float64))
    if arr.ndim != 1:
        raise ValueError(f"t must be a 1-D array of times [s], got shape {arr.shape}")
    return arr


def _hold(t: FloatArray, x: float) -> FloatArray:
    """A reference at rest at ``x`` [m] for every time in ``t``."""
    out = np.zeros((N_DERIVATIVES, t.size))
    out[0] = x
    return out


# --------------------------------------------------------------------------------------
# Rest-to-rest polynomial moves
# --------------------------------------------------------------------------------------

# Normalised shapes s(τ) on τ ∈ [0, 1] with s(0) = 0, s(1) = 1 (numpy coefficient order,
# lowest degree first). Each is the unique polynomial of minimal degree whose first
# derivatives vanish at both ends: up to the 2nd (quintic, 6 conditions → degree 5) or
# the 3rd (septic, 8 conditions → degree 7). Derivatives are taken with polyder, so no
# hand-derived coefficients beyond these two lines.
_QUINTIC_SHAPE = np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0])
_SEPTIC_SHAPE = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


def _polynomial_move(
    t: FloatArray, x0: float, x1: float, t0: float, duration: float, shape: FloatArray
) -> FloatArray:
    """Evaluate x0 + (x1 − x0)·s((t − t0)/duration) and its derivatives; held outside."""
    out = _hold(t, x0)
    # Compare with the same float t0 + duration as ``end_time``, so that evaluating at
    # end_time gives the hold (τ computed from it can round to just below 1).
    after = t >= t0 + duration
    inside = (t >= t0) & ~after
    out[0, after] = x1  # exactly the target, not x0 + Δx rounded
    dx = x1 - x0
    ti = (t[inside] - t0) / duration
    coef = shape
    for order in range(N_DERIVATIVES):
        # d^n/dt^n s((t - t0)/T) = s^(n)(τ) / T^n
        out[order, inside] = dx * npoly.polyval(ti, coef) / duration**order
        coef = np.asarray(npoly.polyder(coef), dtype=np.float64)
    out[0, inside] += x0
    return out


@dataclasses.dataclass(frozen=True)
class Quintic:
    """Rest-to-rest 5th-order polynomial move (zero velocity and acceleration at both ends).

    x(t) = x0 + (x1 − x0)·(10τ³ − 15τ⁴ + 6τ⁵), τ = (t − t0)/duration, held at x0 before t0
    and at x1 after t0 + duration. Peak velocity 1.875·Δx/T, peak acceleration
    (10/√3)·Δx/T² ≈ 5.7735·Δx/T²; the jerk jumps from 0 to 60·Δx/T³ at both ends.

    Parameters
    ----------
    x0, x1:
        Start and target position [m].
    t0:
        Start time [s].
    duration:
        Duration T of the move [s], > 0.
    """

    x0: float = param(0.0, unit="m", doc="start position", source="docs/design-notes.md §4")
    x1: float = param(0.05, unit="m", doc="target position", source="docs/design-notes.md §4")
    t0: float = param(0.0, unit="s", lo=0.0, doc="start time", source="docs/design-notes.md §4")
    duration: float = param(0.5, unit="s", lo=0.0, lo_open=True, doc="duration", source="docs/design-notes.md §4")

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "quintic"
    _required: ClassVar[tuple[str, ...]] = ("x1", "duration")
    _shape: ClassVar[FloatArray] = _QUINTIC_SHAPE

    def __post_init__(self) -> None:
        validate(self)

    @property
    def end_time(self) -> float:
        """Time [s] from which the reference is constant."""
        return self.t0 + self.duration

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³]) at times ``t`` [s], shape (4, len(t))."""
        return _polynomial_move(_as_times(t), self.x0, self.x1, self.t0, self.duration, self._shape)

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`reference_from_config`)."""
        return {"type": self._type, **to_mapping(self)}


@dataclasses.dataclass(frozen=True)
class Septic(Quintic):
    """Rest-to-rest 7th-order polynomial move: also zero jerk at both ends (continuous jerk).

    x(t) = x0 + Δx·(35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷). Peak velocity 2.1875·Δx/T (higher than the
    quintic's 1.875), the price of a jerk that starts and ends at zero. Same parameters as
    :class:`Quintic`.
    """

    _type: ClassVar[str] = "septic"
    _shape: ClassVar[FloatArray] = _SEPTIC_SHAPE


# --------------------------------------------------------------------------------------
# Jerk-limited S-curve
# --------------------------------------------------------------------------------------


def _accel_phase(v: float, a_max: float, j_max: float) -> tuple[float, float]:
    """Jerk time and total duration [s] of a jerk-limited rise from rest to velocity v.

    If v·j_max ≥ a_max² the acceleration reaches a_max (trapezoidal acceleration);
    otherwise it peaks at √(v·j_max) < a_max (triangular acceleration).
    """
    if v * j_max >= a_max * a_max:
        t_j = a_max / j_max
        return t_j, v / a_max + t_j
    t_j = math.sqrt(v / j_max)
    return t_j, 2.0 * t_j


@dataclasses.dataclass(frozen=True)
class SCurve:
    """Jerk-limited rest-to-rest move (7 segments, piecewise-constant jerk).

    The jerk is +J, 0, −J (acceleration phase), 0 (cruise), −J, 0, +J (deceleration),
    with segment lengths chosen to be time-optimal under |ẋ| ≤ v_max, |ẍ| ≤ a_max,
    |x⃛| ≤ j_max. Short moves do not reach v_max (no cruise) and possibly not a_max
    either (no constant-acceleration segments). The duration follows from the limits
    (:attr:`duration`). The profile is point-symmetric about its midpoint, and the second
    half is evaluated as the mirror image of the first measured from the target, so the
    target is reached exactly (no accumulated rounding).

    Parameters
    ----------
    x0, x1:
        Start and target position [m].
    t0:
        Start time [s].
    v_max, a_max, j_max:
        Velocity [m/s], acceleration [m/s²] and jerk [m/s³] limits, > 0.
    """

    x0: float = param(0.0, unit="m", doc="start position")
    x1: float = param(0.05, unit="m", doc="target position")
    t0: float = param(0.0, unit="s", lo=0.0, doc="start time")
    v_max: float = param(0.2, unit="m/s", lo=0.0, lo_open=True, doc="velocity limit")
    a_max: float = param(1.0, unit="m/s^2", lo=0.0, lo_open=True, doc="acceleration limit")
    j_max: float = param(20.0, unit="m/s^3", lo=0.0, lo_open=True, doc="jerk limit")

    # Derived in __post_init__: jerk time, acceleration-phase time, cruise time [s].
    _t_j: float = dataclasses.field(init=False, repr=False, compare=False, default=0.0)
    _t_a: float = dataclasses.field(init=False, repr=False, compare=False, default=0.0)
    _t_v: float = dataclasses.field(init=False, repr=False, compare=False, default=0.0)
    _v_peak: float = dataclasses.field(init=False, repr=False, compare=False, default=0.0)

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "scurve"
    _required: ClassVar[tuple[str, ...]] = ("x1", "v_max", "a_max", "j_max")

    def __post_init__(self) -> None:
        validate(self)
        dist = abs(self.x1 - self.x0)
        vm, am, jm = self.v_max, self.a_max, self.j_max
        if dist == 0.0:
            t_j = t_a = t_v = v_peak = 0.0
        else:
            t_j, t_a = _accel_phase(vm, am, jm)
            # A symmetric rise from 0 to v covers v·t_a/2, so rise + fall cover v·t_a.
            if dist >= vm * t_a:
                v_peak = vm
                t_v = dist / vm - t_a
            else:
                t_v = 0.0
                # v_max not reached: peak velocity v with v·t_a(v) = dist. First assume
                # a_max is reached: v²/a + v·a/j = dist (a quadratic in v) ...
                v_peak = 0.5 * am * (-am / jm + math.sqrt((am / jm) ** 2 + 4.0 * dist / am))
                if v_peak * jm < am * am:
                    # ... else the acceleration is triangular: 2·v·√(v/j) = dist.
                    v_peak = (dist * dist * jm / 4.0) ** (1.0 / 3.0)
                t_j, t_a = _accel_phase(v_peak, am, jm)
        object.__setattr__(self, "_t_j", t_j)
        object.__setattr__(self, "_t_a", t_a)
        object.__setattr__(self, "_t_v", t_v)
        object.__setattr__(self, "_v_peak", v_peak)

    @property
    def duration(self) -> float:
        """Total duration [s] of the move, derived from the limits."""
        return 2.0 * self._t_a + self._t_v

    @property
    def end_time(self) -> float:
        """Time [s] at which the target is reached (and from which it is held)."""
        return self.t0 + self.duration

    @property
    def switch_times(self) -> tuple[float, ...]:
        """The 8 segment boundaries [s] (start, 6 jerk switches, end); some may coincide."""
        t_j, t_a, t_v = self._t_j, self._t_a, self._t_v
        lengths = (t_j, t_a - 2.0 * t_j, t_j, t_v, t_j, t_a - 2.0 * t_j, t_j)
        return (self.t0, *(self.t0 + float(c) for c in np.cumsum(lengths)))

    @property
    def v_peak(self) -> float:
        """Peak velocity [m/s] actually reached (≤ v_max)."""
        return self._v_peak

    @property
    def a_peak(self) -> float:
        """Peak acceleration [m/s²] actually reached (≤ a_max)."""
        return self.j_max * self._t_j

    def _first_half(self, tau: FloatArray) -> FloatArray:
        """Distance, velocity, acceleration, jerk of the unsigned profile for 0 ≤ τ ≤ T/2."""
        t_j, t_a, jm = self._t_j, self._t_a, self.j_max
        starts = np.array([0.0, t_j, t_a - t_j, t_a])
        jerks = np.array([jm, 0.0, -jm, 0.0])
        # State (s, v, a) at the start of each segment, in closed form. Written from the
        # known end values (a_peak = J·t_j, v_peak, the symmetric rise covering
        # v_peak·t_a/2) rather than by chaining differences of segment start times:
        # t_a − (t_a − t_j) is not exactly t_j, and the residual acceleration (~1e-14)
        # would otherwise grow the cruise velocity over a long cruise.
        a_pk, v_pk = jm * t_j, self._v_peak
        d_mid = t_a - 2.0 * t_j  # constant-acceleration time
        s0 = np.array(
            [
                0.0,
                jm * t_j**3 / 6.0,
                jm * t_j**3 / 6.0 + 0.5 * jm * t_j**2 * d_mid + 0.5 * a_pk * d_mid**2,
                0.5 * v_pk * t_a,
            ]
        )
        v0 = np.array([0.0, 0.5 * jm * t_j**2, v_pk - 0.5 * jm * t_j**2, v_pk])
        a0 = np.array([0.0, a_pk, a_pk, 0.0])
        seg = np.searchsorted(starts[1:], tau, side="right")
        dt = tau - starts[seg]
        j = jerks[seg]
        out = np.empty((N_DERIVATIVES, tau.size))
        out[0] = s0[seg] + v0[seg] * dt + a0[seg] * dt**2 / 2.0 + j * dt**3 / 6.0
        out[1] = v0[seg] + a0[seg] * dt + j * dt**2 / 2.0
        out[2] = a0[seg] + j * dt
        out[3] = j
        return out

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³]) at times ``t`` [s], shape (4, len(t)).

        At the jerk switching instants the jerk takes one of its one-sided values.
        """
        t = _as_times(t)
        out = _hold(t, self.x0)
        total = self.duration
        after = t >= self.end_time  # the same float as end_time: exact target there
        active = (t >= self.t0) & ~after
        out[0, after] = self.x1
        sign = 1.0 if self.x1 >= self.x0 else -1.0
        tau = t - self.t0
        first = active & (tau <= 0.5 * total)
        second = active & ~first
        h1 = self._first_half(tau[first])
        out[0, first] = self.x0 + sign * h1[0]
        out[1:, first] = sign * h1[1:]
        # Mirror: s(T−τ) = D − s(τ), v even, a odd, jerk even about the midpoint.
        h2 = self._first_half(np.maximum(total - tau[second], 0.0))  # ≥ 0 despite rounding
        out[0, second] = self.x1 - sign * h2[0]
        out[1, second] = sign * h2[1]
        out[2, second] = -sign * h2[2]
        out[3, second] = sign * h2[3]
        return out

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`reference_from_config`)."""
        return {"type": self._type, **to_mapping(self)}


# --------------------------------------------------------------------------------------
# Sequences of moves
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Move:
    """One polynomial move of a :class:`Sequence`, from the previous target to ``to``.

    Parameters
    ----------
    to:
        Target position [m].
    start:
        Start time [s].
    duration:
        Duration [s], > 0.
    shape:
        ``"quintic"`` (zero v, a at the ends) or ``"septic"`` (also zero jerk).
    """

    to: float = param(0.05, unit="m", doc="target position")
    start: float = param(0.0, unit="s", lo=0.0, doc="start time")
    duration: float = param(0.5, unit="s", lo=0.0, lo_open=True, doc="duration")
    shape: str = param("quintic", choices=("quintic", "septic"), doc="polynomial shape")

    _config_prefix: ClassVar[str] = "move"
    _required: ClassVar[tuple[str, ...]] = ("to", "start", "duration")

    def __post_init__(self) -> None:
        validate(self)

    def piece(self, x_from: float) -> Quintic:
        """The reference of this move starting at position ``x_from`` [m]."""
        cls = Septic if self.shape == "septic" else Quintic
        return cls(x0=x_from, x1=self.to, t0=self.start, duration=self.duration)

    def to_config(self) -> dict[str, Any]:
        """Configuration table of the move (an entry of ``moves``)."""
        return to_mapping(self)


@dataclasses.dataclass(frozen=True)
class SCurveMove:
    """One jerk-limited move of a :class:`Sequence` (``shape = "scurve"`` in a file).

    Parameters
    ----------
    to:
        Target position [m].
    start:
        Start time [s].
    v_max, a_max, j_max:
        Limits [m/s], [m/s²], [m/s³], > 0; the duration follows from them.
    """

    to: float = param(0.05, unit="m", doc="target position")
    start: float = param(0.0, unit="s", lo=0.0, doc="start time")
    v_max: float = param(0.2, unit="m/s", lo=0.0, lo_open=True, doc="velocity limit")
    a_max: float = param(1.0, unit="m/s^2", lo=0.0, lo_open=True, doc="acceleration limit")
    j_max: float = param(20.0, unit="m/s^3", lo=0.0, lo_open=True, doc="jerk limit")

    _config_prefix: ClassVar[str] = "move"
    _required: ClassVar[tuple[str, ...]] = ("to", "start", "v_max", "a_max", "j_max")

    def __post_init__(self) -> None:
        validate(self)

    def piece(self, x_from: float) -> SCurve:
        """The reference of this move starting at position ``x_from`` [m]."""
        return SCurve(
            x0=x_from, x1=self.to, t0=self.start, v_max=self.v_max, a_max=self.a_max, j_max=self.j_max
        )

    def to_config(self) -> dict[str, Any]:
        """Configuration table of the move (an entry of ``moves``)."""
        return {"shape": "scurve", **to_mapping(self)}


@dataclasses.dataclass(frozen=True)
class Sequence:
    """A sequence of moves with holds between them, starting at rest at ``x0``.

    Each move starts from the previous target. Moves must not overlap (a move may start
    exactly when the previous one ends, within :data:`TIME_TOL`); between moves the
    position is held.

    Parameters
    ----------
    x0:
        Initial position [m].
    moves:
        :class:`Move` and :class:`SCurveMove` items in time order (at least one).
    """

    x0: float = param(0.0, unit="m", doc="initial position")
    moves: tuple[Move | SCurveMove, ...] = ()

    _pieces: tuple[Quintic | SCurve, ...] = dataclasses.field(
        init=False, repr=False, compare=False, default=()
    )

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "sequence"

    def __post_init__(self) -> None:
        validate(self)
        pre = self._config_prefix
        moves = tuple(self.moves)
        object.__setattr__(self, "moves", moves)
        if not moves:
            raise ConfigError(f"{pre}.moves", "must contain at least one move")
        pieces: list[Quintic | SCurve] = []
        x_from = self.x0
        for i, move in enumerate(moves):
            if not isinstance(move, (Move, SCurveMove)):
                raise ConfigError(f"{pre}.moves[{i}]", f"must be a Move or SCurveMove, got {move!r}")
            piece = move.piece(x_from)
            if pieces and piece.t0 < pieces[-1].end_time - TIME_TOL:
                raise ConfigError(
                    f"{pre}.moves[{i}].start",
                    f"move {i} starts at {piece.t0:g} s, before move {i - 1} ends at "
                    f"{pieces[-1].end_time:g} s; moves must not overlap "
                    f"(start must be >= {pieces[-1].end_time:g} s)",
                )
            pieces.append(piece)
            x_from = move.to
        object.__setattr__(self, "_pieces", tuple(pieces))

    @property
    def pieces(self) -> tuple[Quintic | SCurve, ...]:
        """The single-move references, each starting where the previous one ends."""
        return self._pieces

    @property
    def end_time(self) -> float:
        """Time [s] at which the last move ends."""
        return self._pieces[-1].end_time

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³]) at times ``t`` [s], shape (4, len(t)).

        Each sample takes the value of the last move that has started; since a move holds
        its target until the next one starts, this equals the pieces exactly.
        """
        t = _as_times(t)
        out = _hold(t, self.x0)
        for piece in self._pieces:
            active = t >= piece.t0
            out[:, active] = piece.evaluate(t[active])
        return out

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`reference_from_config`)."""
        return {"type": self._type, "x0": self.x0, "moves": [m.to_config() for m in self.moves]}


# --------------------------------------------------------------------------------------
# Periodic and constant references
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Sine:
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
        t = _as_times(t)
        w = 2.0 * math.pi * self.frequency
        arg = w * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        amp = self.amplitude
        return np.stack([self.offset + amp * s, amp * w * c, -amp * w**2 * s, -amp * w**3 * c])

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`reference_from_config`)."""
        return {"type": self._type, **to_mapping(self)}


@dataclasses.dataclass(frozen=True)
class Constant:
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
        return _hold(_as_times(t), self.x0)

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`reference_from_config`)."""
        return {"type": self._type, **to_mapping(self)}


@dataclasses.dataclass(frozen=True)
class Step:
    """A set-point step x0 -> x1 at t0, as a Simulink Step block gives it: discontinuous.

    x_d = x0 before t0 and x1 from t0 on (right-continuous, like every piecewise
    reference here); ẋ_d = ẍ_d = x⃛_d = 0 everywhere. The derivative of a jump is an
    impulse that a sampled reference cannot carry, so the feedforward of the laws that
    use the derivatives (SMC's x⃛_d, ARC) sees nothing of the step and the feedback sees
    the whole jump at once: the error jumps by |x1 − x0|, the valve saturates and the
    response is the loop's large-signal step response, not tracking. That is what a
    step test on a rig measures, so the step is not smoothed behind the user's back;
    :func:`check_feasibility` reports it as infeasible and building one with x1 ≠ x0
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
        t = _as_times(t)
        out = _hold(t, self.x0)
        out[0, t >= self.t0] = self.x1
        return out

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`reference_from_config`)."""
        return {"type": self._type, **to_mapping(self)}


# --------------------------------------------------------------------------------------
# Tabulated reference
# --------------------------------------------------------------------------------------


def load_csv_path(obj: Any, columns: SequenceABC[str], min_rows: int) -> dict[str, FloatArray]:
    """Validate the ``path`` field of a CSV-backed frozen dataclass, make it absolute, read ``columns``.

    Shared by :class:`CsvReference` and :class:`ehservo.inputs.disturbance.CsvForce` (call from
    ``__post_init__``); errors name ``<prefix>.path``.
    """
    if isinstance(obj.path, os.PathLike):
        object.__setattr__(obj, "path", os.fspath(obj.path))
    validate(obj)
    where = f"{obj._config_prefix}.path"
    if not obj.path:
        raise ConfigError(where, f"must name a CSV file with columns {', '.join(columns)}")
    object.__setattr__(obj, "path", os.path.abspath(obj.path))
    return read_csv_columns(obj.path, columns, where, min_rows=min_rows)


#: A header cell shown in messages: a short column name. Anything else (``root:x:0:0:...``
#: of a wrong file) is file content and is never echoed.
_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_ .()\[\]/-]{0,31}")


def read_csv_columns(
    path: str | os.PathLike[str], columns: SequenceABC[str], where: str, min_rows: int = 2
) -> dict[str, FloatArray]:
    """Read named numeric columns from a CSV file with a header line, strictly and safely.

    Extra columns are ignored. The first requested column is a time that must be strictly
    increasing. The file is read with :func:`ehservo.config.files.read_csv_text`: a regular
    file (never a FIFO or a device), at most :data:`~ehservo.config.files.MAX_CSV_BYTES`,
    UTF-8; it is parsed row by row into float arrays. Messages name the file, the line and
    the column, never the file's contents (only header cells that look like column names).

    Parameters
    ----------
    path:
        The CSV file.
    columns:
        Column names to return; the first is the time column [s].
    where:
        Configuration key used in error messages (e.g. ``"reference.path"``).
    min_rows:
        Minimum number of data rows.

    Returns
    -------
    dict
        Column name → float array.

    Raises
    ------
    ConfigError
        Missing/unreadable file, not a regular file, too large, not UTF-8, no header,
        missing column, non-numeric or non-finite value, too few rows, time not strictly
        increasing.
    """
    from ehservo.config.files import read_csv_text, show_path

    shown = show_path(path)
    try:
        os.stat(path)
    except FileNotFoundError:
        raise ConfigError(where, f"file not found: {shown}") from None
    except (OSError, ValueError):
        pass  # read_csv_text says what is wrong
    text = read_csv_text(path, where)
    reader = csv.reader(io.StringIO(text, newline=""), skipinitialspace=True)
    header: list[str] | None = None
    index: dict[str, int] = {}
    values: dict[str, array.array[float]] = {name: array.array("d") for name in columns}
    lines = array.array("q")
    try:
        for row in reader:
            if not any(c.strip() for c in row):
                continue
            if header is None:
                header = [c.strip() for c in row]
                index = _column_index(header, columns, where, shown)
                continue
            line = reader.line_num
            lines.append(line)
            for name, j in index.items():
                if j >= len(row):
                    raise ConfigError(where, f"{shown} line {line}: missing value for column {name!r}")
                try:
                    v = float(row[j])
                except ValueError:
                    raise ConfigError(where, f"{shown} line {line}: column {name!r} is not a number") from None
                if not math.isfinite(v):
                    raise ConfigError(where, f"{shown} line {line}: column {name!r} must be finite, got {v!r}")
                values[name].append(v)
    except csv.Error as exc:
        raise ConfigError(where, f"{shown} line {reader.line_num}: not readable as CSV ({exc})") from None
    if header is None:
        raise ConfigError(where, f"{shown} is empty; expected a header line naming {', '.join(columns)}")
    if len(lines) < min_rows:
        raise ConfigError(where, f"{shown} has {len(lines)} data rows; at least {min_rows} are needed")
    cols = {name: np.frombuffer(values[name], dtype=float).copy() for name in columns}
    t = cols[columns[0]]
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise ConfigError(
            where,
            f"{shown} line {lines[i + 1]}: column {columns[0]!r} must be strictly increasing "
            f"({float(t[i]):g} then {float(t[i + 1]):g})",
        )
    return cols


def _column_index(header: list[str], columns: SequenceABC[str], where: str, shown: str) -> dict[str, int]:
    """Position of each wanted column in the header (errors never echo cells that are not column names)."""
    names = [c for c in header if _COLUMN_NAME.fullmatch(c)]
    for name in columns:
        if name in header:
            continue
        if all(_is_number(c) for c in header):
            raise ConfigError(
                where, f"{shown} has no header line: the first line must name the columns ({', '.join(columns)})"
            )
        if len(names) < len(header):
            raise ConfigError(
                where,
                f"{shown} has no column {name!r}: its first line is not a header of column names "
                f"(it must name the columns {', '.join(columns)}; is it a CSV file?)",
            )
        hint = difflib.get_close_matches(name, names, n=1, cutoff=0.5)
        raise ConfigError(
            where,
            f"{shown} has no column {name!r} (columns: {', '.join(names)})"
            + (f"; did you mean {hint[0]!r}?" if hint else ""),
        )
    return {name: header.index(name) for name in columns}


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


#: Degree of the interpolating spline of :class:`CsvReference`: 5 gives a continuous
#: (piecewise quadratic) third derivative and reproduces quintic polynomials exactly.
_CSV_SPLINE_DEGREE = 5


@dataclasses.dataclass(frozen=True)
class CsvReference:
    """Reference tabulated in a CSV file with columns ``t`` [s] and ``x`` [m].

    The derivatives up to the third come from a quintic interpolating spline
    (``scipy.interpolate.make_interp_spline(k=5)``, not-a-knot ends). Outside the table
    the first/last position is held with zero derivatives (from the last time on, as for
    the moves), so a table that does not start and end at rest gives jumps in the
    derivatives there. The spline interpolates: noisy data give noisy derivatives (smooth
    the data first), and a tabulated kink (e.g. a move followed by a hold, where the jerk
    jumps) makes the spline's jerk ring near it. A table sampled from a single quintic
    move reproduces it to rounding (see the tests for measured tolerances).

    Parameters
    ----------
    path:
        The CSV file (a header line naming ``t`` and ``x`` is required; other columns are
        ignored). At least 6 rows; ``t`` strictly increasing, all values finite. Stored as
        an absolute path.
    """

    path: str = param("", doc="CSV file with columns t [s], x [m]")

    _t: FloatArray = dataclasses.field(
        init=False, repr=False, compare=False, default_factory=lambda: np.empty(0)
    )
    _x: FloatArray = dataclasses.field(
        init=False, repr=False, compare=False, default_factory=lambda: np.empty(0)
    )
    _splines: tuple[Any, ...] = dataclasses.field(init=False, repr=False, compare=False, default=())

    _config_prefix: ClassVar[str] = "reference"
    _type: ClassVar[str] = "csv"
    _required: ClassVar[tuple[str, ...]] = ("path",)

    def __post_init__(self) -> None:
        from scipy.interpolate import make_interp_spline

        cols = load_csv_path(self, ("t", "x"), min_rows=_CSV_SPLINE_DEGREE + 1)
        t, x = cols["t"], cols["x"]
        spline = make_interp_spline(t, x, k=_CSV_SPLINE_DEGREE)
        splines = tuple(spline.derivative(n) if n else spline for n in range(N_DERIVATIVES))
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_x", x)
        object.__setattr__(self, "_splines", splines)

    @property
    def end_time(self) -> float:
        """Last time [s] of the table (held afterwards)."""
        return float(self._t[-1])

    def evaluate(self, t: ArrayLike) -> FloatArray:
        """Desired (x [m], ẋ [m/s], ẍ [m/s²], x⃛ [m/s³]) at times ``t`` [s], shape (4, len(t))."""
        t = _as_times(t)
        out = np.zeros((N_DERIVATIVES, t.size))
        before = t < self._t[0]
        # Right-continuous like the moves: from the last tabulated time on, held at rest.
        after = t >= self._t[-1]
        inside = ~(before | after)
        out[0, before] = self._x[0]
        out[0, after] = self._x[-1]
        for n, spl in enumerate(self._splines):
            out[n, inside] = spl(t[inside])
        return out

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`reference_from_config`)."""
        return {"type": self._type, "path": self.path}


# --------------------------------------------------------------------------------------
# Strict loading
# --------------------------------------------------------------------------------------

_C = TypeVar("_C")


def _rekeyed(err: ConfigError, old: str, new: str) -> ConfigError:
    """``err`` with the key prefix ``old`` (a class's default prefix) replaced by ``new``."""
    key = err.key
    if old != new and (key == old or key.startswith((old + ".", old + "["))):
        return ConfigError(new + key[len(old) :], err.message)
    return err


def require_table(table: Any, prefix: str) -> Mapping[str, Any]:
    """``table`` if it is a mapping, else a :class:`ConfigError` naming ``prefix``."""
    if not isinstance(table, Mapping):
        raise ConfigError(prefix, f"must be a table, got {table!r} ({type(table).__name__})")
    return table


def choice_error(where: str, value: Any, choices: SequenceABC[str]) -> ConfigError:
    """The error for ``value`` not among ``choices``, suggesting the closest one."""
    hint = difflib.get_close_matches(value, list(choices), n=1, cutoff=0.5) if isinstance(value, str) else []
    return ConfigError(
        where,
        f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}"
        + (f" (did you mean {hint[0]!r}?)" if hint else ""),
    )


def choose_type(table: Mapping[str, Any], prefix: str, types: SequenceABC[str]) -> str:
    """The value of ``table["type"]``, checked against ``types`` (with a suggestion)."""
    where = f"{prefix}.type"
    if "type" not in table:
        raise ConfigError(where, "missing; must be one of " + ", ".join(repr(t) for t in types))
    kind = table["type"]
    if not isinstance(kind, str) or kind not in types:
        raise choice_error(where, kind, types)
    return kind


def load_fields(
    cls: type[_C],
    table: Mapping[str, Any],
    prefix: str,
    *,
    ignore: SequenceABC[str] = ("type",),
    extra: Mapping[str, Any] | None = None,
) -> _C:
    """Build the :func:`~ehservo.config.param` dataclass ``cls`` from ``table``, strictly.

    Unknown keys (with a suggestion), missing required keys (``cls._required``), wrong
    types and out-of-range values raise :class:`ConfigError` naming ``prefix.key``. Keys in
    ``ignore`` are accepted and skipped (they were handled by the caller); ``extra`` are
    further constructor arguments. Cross-field errors raised by the constructor under
    the class's default prefix are re-keyed to ``prefix``.
    """
    table = require_table(table, prefix)
    keys = {i.key for i in fields_of(cls)}
    for key in table:
        if key not in keys and key not in ignore:
            same = [k for k in keys if isinstance(key, str) and k.lower() == key.lower()]
            if same:  # difflib's suggestion is case-sensitive: "f" would not find "F"
                raise ConfigError(
                    f"{prefix}.{key}",
                    f"unknown key; did you mean '{prefix}.{same[0]}'? (keys are case-sensitive)",
                )
            raise unknown_key_error(prefix, str(key), keys | set(ignore))
    missing = [k for k in getattr(cls, "_required", ()) if k not in table]
    if missing:
        # every key the type still needs, in one line, each with its meaning, range and an example value
        infos_ = {i.key: i for i in fields_of(cls)}
        parts = []
        for key in missing:
            info = infos_[key]
            unit = "" if info.unit == "-" else f" [{info.unit}]"
            parts.append(f"{prefix}.{key} ({info.doc}{unit}, {info.range_text()}, e.g. {info.default!r})")
        kind = getattr(cls, "_type", "")
        what = f"type {kind!r}" if kind else cls.__name__
        raise ConfigError(
            f"{prefix}.{missing[0]}",
            f"missing required key{'s' if len(missing) > 1 else ''}: {what} needs " + ", ".join(parts),
        )
    infos = {i.key: i for i in fields_of(cls)}
    kwargs = {infos[k].name: check_value(infos[k], v, f"{prefix}.{k}") for k, v in table.items() if k in keys}
    kwargs.update(extra or {})
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise _rekeyed(err, getattr(cls, "_config_prefix", prefix), prefix) from None


_MOVE_SHAPES = ("quintic", "septic", "scurve")


def _move_from_config(table: Any, where: str) -> Move | SCurveMove:
    table = require_table(table, where)
    shape = table.get("shape", "quintic")
    if not isinstance(shape, str) or shape not in _MOVE_SHAPES:
        raise choice_error(f"{where}.shape", shape, _MOVE_SHAPES)
    if shape == "scurve":
        if "duration" in table:
            raise ConfigError(
                f"{where}.duration",
                "not used by shape 'scurve': its duration follows from v_max, a_max, j_max",
            )
        return load_fields(SCurveMove, table, where, ignore=("shape",))
    for key in ("v_max", "a_max", "j_max"):
        if key in table:
            raise ConfigError(f"{where}.{key}", f"only used by shape 'scurve' (this move is {shape!r})")
    return load_fields(Move, table, where, ignore=())


def _sequence_from_config(table: Mapping[str, Any], prefix: str) -> Sequence:
    for key in table:
        if key not in ("type", "x0", "moves"):
            raise unknown_key_error(prefix, str(key), ("type", "x0", "moves"))
    if "moves" not in table:
        raise ConfigError(f"{prefix}.moves", "missing: a sequence needs [[reference.moves]] tables")
    raw = table["moves"]
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{prefix}.moves", f"must be a non-empty array of tables, got {raw!r}")
    moves = tuple(_move_from_config(m, f"{prefix}.moves[{i}]") for i, m in enumerate(raw))
    return load_fields(Sequence, table, prefix, ignore=("type", "moves"), extra={"moves": moves})


#: Reference types by ``reference.type`` (the project's one registry mechanism); a user's own class
#: (with ``evaluate(t) -> (4, n)``, ``to_config()`` and param fields) is named by import path "pkg.mod:Class".
REFERENCES: Registry[type] = Registry("reference type")
for _name, _cls in (("quintic", Quintic), ("septic", Septic), ("scurve", SCurve), ("sequence", Sequence),
                    ("sine", Sine), ("constant", Constant), ("step", Step), ("csv", CsvReference)):
    REFERENCES.register(_name)(_cls)


def reference_from_config(
    table: Mapping[str, Any], prefix: str = "reference", *, base_dir: str | os.PathLike[str] | None = None
) -> Reference:
    """Build a reference from its configuration table, strictly.

    Parameters
    ----------
    table:
        The ``[reference]`` table; ``type`` is one of ``"quintic"``, ``"septic"``,
        ``"scurve"``, ``"sequence"``, ``"sine"``, ``"constant"``, ``"step"``, ``"csv"``; the other keys
        are the class's fields (a sequence has ``x0`` and an array of ``moves`` tables
        with ``to``, ``start``, ``duration``, ``shape`` or, for ``shape = "scurve"``,
        ``v_max``, ``a_max``, ``j_max``).
    prefix:
        Key prefix used in error messages.
    base_dir:
        Directory that a relative CSV ``path`` is relative to (e.g. the scenario file's
        directory); default the current directory.

    Returns
    -------
    Reference

    Raises
    ------
    ConfigError
        Unknown type or key (with the closest valid one), missing key, wrong type, NaN,
        infinite or out-of-range value, overlapping moves, unreadable CSV file.
    """
    table = require_table(table, prefix)
    if isinstance(table.get("type"), str) and ":" in table["type"]:  # a user's own reference class
        user: Reference = load_fields(REFERENCES.get(table["type"], f"{prefix}.type"), table, prefix)
        return user
    kind = choose_type(table, prefix, tuple(REFERENCES.names()))
    if kind == "sequence":
        return _sequence_from_config(table, prefix)
    if kind == "csv" and base_dir is not None and isinstance(table.get("path"), str):
        table = {**table, "path": os.path.join(os.fspath(base_dir), table["path"])}
    ref: Reference = load_fields(REFERENCES.get(kind, f"{prefix}.type"), table, prefix)
    return ref


def paper_reference() -> Sequence:
    """The paper's reference (docs/design-notes.md §4).

    Rest-to-rest quintic 0 → 0.05 m over 0.5 s from t = 0, hold, back to 0 over 0.5 s
    starting at 1.5 s (the paper's runs last 2.5 s).
    """
    return Sequence(
        x0=0.0,
        moves=(
            Move(to=0.05, start=0.0, duration=0.5, shape="quintic"),
            Move(to=0.0, start=1.5, duration=0.5, shape="quintic"),
        ),
    )


# --------------------------------------------------------------------------------------
# Feasibility against the input saturation
# --------------------------------------------------------------------------------------

#: Velocity step [m/s] of the central difference for the friction slope dF_f/dv: well
#: below the Stribeck velocity (0.1 m/s; truncation error ∝ (δv/v_s)²) and well above
#: rounding (∝ ε·F_s/δv ≈ 3e-8 N·s/m).
_FRICTION_DV = 1e-6

#: Window [s] used for a reference that never moves (Constant): its demand is constant.
_REST_WINDOW = 1.0


@dataclasses.dataclass(frozen=True)
class Feasibility:
    """Control voltage a reference needs, estimated with the reduced design model.

    Attributes
    ----------
    u_peak:
        Peak |u| over the window [V] (``inf`` if the load pressure would reach the supply
        pressure, i.e. the force exceeds the stall force).
    t_peak:
        Time of the peak [s].
    u_max:
        Saturation limit of the valve input [V].
    fits:
        ``u_peak <= u_max``.
    margin:
        ``u_max / u_peak`` (> 1 means headroom; ``inf`` for a reference at rest at 0).
    v_peak, a_peak, j_peak:
        Peak |ẋ_d| [m/s], |ẍ_d| [m/s²], |x⃛_d| [m/s³].
    reasons:
        Why the reference is infeasible besides the voltage (it leaves the stroke, or it
        does not start where the plant is at rest); empty when it fits.
    t, u:
        The evaluation grid [s] and the voltage along it [V] (for plotting).
    """

    u_peak: float
    t_peak: float
    u_max: float
    fits: bool
    margin: float
    v_peak: float
    a_peak: float
    j_peak: float
    reasons: tuple[str, ...] = ()
    t: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(0), repr=False, compare=False)
    u: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(0), repr=False, compare=False)


#: a reference "starts at the plant's rest state" within these tolerances (position [m],
#: velocity [m/s], acceleration [m/s²]): far below a fine encoder count and anything a
#: trajectory generator produces on purpose
START_TOL = (1e-9, 1e-9, 1e-9)


def _friction_slope(v: FloatArray, friction: Any) -> FloatArray:
    """dF_f/dv of the steady-state friction [N·s/m], away from the jump at v = 0.

    The Stribeck curve is odd in v, so its slope is even: it is evaluated on the positive
    side at max(|v|, 2δv), which gives the one-sided limit at v = 0 instead of the
    infinite slope of the sign jump (see :func:`check_feasibility`).
    """
    from ehservo.plant.friction import steady_state_friction

    w = np.maximum(np.abs(v), 2.0 * _FRICTION_DV)
    hi = np.asarray(steady_state_friction(w + _FRICTION_DV, friction), dtype=np.float64)
    lo = np.asarray(steady_state_friction(w - _FRICTION_DV, friction), dtype=np.float64)
    return (hi - lo) / (2.0 * _FRICTION_DV)


def check_feasibility(
    reference: Reference,
    params: Any = None,
    t_end: float | None = None,
    n: int = 2001,
    *,
    disturbance: Any = None,
    x0: float | None = None,
    model: Any = None,
) -> Feasibility:
    """Estimate the control voltage ``reference`` needs and whether the plant can follow it.

    With the reduced design model (paper eq. 5, corrected: docs/design-notes.md §2),
    x⃛ = −a1·x − a2·ẋ − a3·ẍ + b·u + d, the voltage that makes the plant follow the
    reference exactly is

        u = (x⃛_d + a1·x_d + a2·ẋ_d + a3·ẍ_d − d) / b(P_L, sgn x_v),

    with the load pressure from the force balance P_L = (m·ẍ_d + k·x_d + F_f(ẋ_d) + F_ext)/A,
    the steady-state (Stribeck + viscous) friction F_f, the external force F_ext of
    ``disturbance`` (if given) and d = −(a3/m)·(F_f + F_ext) − (dF_f/dt + dF_ext/dt)/m.
    Since x_v = k_v·u and b > 0, sgn x_v = sgn(numerator). dF_f/dt = (dF_f/dv)·ẍ_d by the
    chain rule; the impulses of jumps (friction at a velocity reversal, a step force) are
    ignored — the plant absorbs them as finite transients — so such a jump shows as a jump
    of u between its one-sided values.

    Besides the voltage, a reference is infeasible if it leaves the stroke (the end stops
    of the plant model's operating limits) or if it does not start at the plant's initial
    state: the plant starts at rest at ``x0``, so x_d(0) = x0, ẋ_d(0) = ẍ_d(0) = 0 are
    required (a sine with phase 0 demands 0.126 m/s at t = 0 from a piston at rest).

    Parameters
    ----------
    reference:
        The reference to check.
    params:
        Plant parameters (a ParameterSet of ``model``); default the paper's set.
    t_end:
        End of the window [0, t_end] [s]; default the reference's ``end_time`` (one
        period for a :class:`Sine`; 1 s for a reference that never moves).
    n:
        Number of evaluation points (≥ 2).
    disturbance:
        External force profile (``force(t) -> N``) to include; default none.
    x0:
        Initial piston position [m]; default x_d(0) (no start check on position).
    model:
        Plant model class (default the symmetric plant of the paper).

    Returns
    -------
    Feasibility
    """
    # Imported here, not at module level: the plant modules are heavier (numba) and the
    # references must stay usable (and importable by them) without the plant stack.
    from ehservo.plant.friction import steady_state_friction
    from ehservo.plant.symmetric import Symmetric

    model = model or Symmetric
    p = model.Params.default() if params is None else params
    if t_end is None:
        end = float(getattr(reference, "end_time", math.nan))
        if math.isinf(end) and isinstance(reference, Sine):
            end = reference.period
        if not math.isfinite(end):
            raise ConfigError("t_end", "this reference has no end time; pass t_end [s] > 0")
        t_end = end if end > 0.0 else _REST_WINDOW
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0.0):
        raise ConfigError("t_end", f"must be a finite number in (0, inf) s, got {t_end!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ConfigError("n", f"must be an integer in [2, inf), got {n!r}")

    dm = model.design_model(p)
    limits = model.operating_limits(p)
    t = np.linspace(0.0, float(t_end), n)
    x, v, a, j = reference.evaluate(t)
    friction = np.asarray(steady_state_friction(v, p.friction), dtype=np.float64)
    dfriction_dt = _friction_slope(v, p.friction) * a
    if disturbance is not None:
        f_ext = np.asarray(disturbance.force(t), dtype=np.float64)
        df_ext = np.gradient(f_ext, t)
        df_ext[np.abs(np.diff(f_ext, prepend=f_ext[0])) > 0] = 0.0  # a jump's impulse is ignored (see above)
        df_ext[np.abs(np.diff(f_ext, append=f_ext[-1])) > 0] = 0.0
    else:
        f_ext = np.zeros_like(t)
        df_ext = np.zeros_like(t)
    load = friction + f_ext
    p_load = (dm.m * a + dm.k * x + load) / dm.A
    d = np.asarray(dm.disturbance(load, dfriction_dt + df_ext), dtype=np.float64)
    numerator = j + dm.a1 * x + dm.a2 * v + dm.a3 * a - d
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.asarray(dm.b(p_load, np.sign(numerator)), dtype=np.float64)
        valid = np.isfinite(b) & (b > 0.0) & (np.abs(p_load) < dm.P_s)
        # |P_L| >= P_s: no valve opening can produce the flow, the reference is infeasible.
        u = np.where(valid, numerator / np.where(valid, b, 1.0), np.inf)
    k_peak = int(np.argmax(np.abs(u)))
    u_peak = float(abs(u[k_peak]))
    u_max = float(limits.u_max)
    reasons = []
    if float(np.max(x)) > limits.x_max or float(np.min(x)) < limits.x_min:
        reasons.append(
            f"the reference leaves the stroke [{limits.x_min * 1e3:g}, {limits.x_max * 1e3:g}] mm "
            f"(it spans [{float(np.min(x)) * 1e3:.4g}, {float(np.max(x)) * 1e3:.4g}] mm)"
        )
    # a step inside the window, or at t = 0 (x_d(0) is already the level after it)
    if getattr(reference, "discontinuous", False) and (np.ptp(x) > 0.0 or getattr(reference, "x0", x[0]) != x[0]):
        reasons.append("the reference jumps (a step): no plant follows a jump, and its zero derivatives say "
                       "nothing of the voltage it takes; use a quintic, septic or scurve move")
    start = float(x[0]) if x0 is None else float(x0)
    for name, value, target, tol, unit in (
        ("x_d(0)", float(x[0]), start, START_TOL[0], "m"),
        ("v_d(0)", float(v[0]), 0.0, START_TOL[1], "m/s"),
        ("a_d(0)", float(a[0]), 0.0, START_TOL[2], "m/s^2"),
    ):
        if abs(value - target) > tol:
            reasons.append(f"the plant starts at rest at x0 = {start:g} m but {name} = {value:.4g} {unit}")
    return Feasibility(
        u_peak=u_peak,
        t_peak=float(t[k_peak]),
        u_max=u_max,
        fits=bool(u_peak <= u_max) and not reasons,
        margin=u_max / u_peak if u_peak > 0.0 else math.inf,
        v_peak=float(np.max(np.abs(v))),
        a_peak=float(np.max(np.abs(a))),
        j_peak=float(np.max(np.abs(j))),
        reasons=tuple(reasons),
        t=t,
        u=u,
    )
