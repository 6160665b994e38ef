"""Rest-to-rest moves and sequences of them: quintic, septic, jerk-limited S-curve.

Every move starts and ends at rest (zero velocity and acceleration, for the septic and the
S-curve also zero jerk at the ends), so a plant at rest can follow it from t = 0; the paper's
reference is a :class:`Sequence` of two quintic moves (:func:`ehservo.inputs.reference.paper_reference`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np
import numpy.polynomial.polynomial as npoly
from numpy.typing import ArrayLike

from ehservo.config import param, to_mapping, validate
from ehservo.errors import ConfigError
from ehservo.inputs.base import N_DERIVATIVES, TIME_TOL, FloatArray, TypedTable, as_times, held_at

__all__ = ["Move", "Quintic", "SCurve", "SCurveMove", "Septic", "Sequence"]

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
    out = held_at(t, x0)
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
class Quintic(TypedTable):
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
        return _polynomial_move(as_times(t), self.x0, self.x1, self.t0, self.duration, self._shape)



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
class SCurve(TypedTable):
    """Jerk-limited rest-to-rest move (7 segments, piecewise-constant jerk).

    The jerk is +J, 0, −J (acceleration phase), 0 (cruise), −J, 0, +J (deceleration),
    with segment lengths chosen to be time-optimal under ``|ẋ|`` ≤ v_max, ``|ẍ|`` ≤ a_max,
    ``|x⃛|`` ≤ j_max. Short moves do not reach v_max (no cruise) and possibly not a_max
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
        t = as_times(t)
        out = held_at(t, self.x0)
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
    exactly when the previous one ends, within :data:`~ehservo.inputs.base.TIME_TOL`); between moves the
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
        t = as_times(t)
        out = held_at(t, self.x0)
        for piece in self._pieces:
            active = t >= piece.t0
            out[:, active] = piece.evaluate(t[active])
        return out

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`~ehservo.inputs.reference.reference_from_config`)."""
        return {"type": self._type, "x0": self.x0, "moves": [m.to_config() for m in self.moves]}


