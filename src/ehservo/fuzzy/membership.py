"""Membership functions: frozen, validated, vectorised, and compilable.

Every piecewise-linear shape (triangle, trapezoid, shoulders, singleton) is stored by the
compiled engine as one generalised trapezoid ``(a, b, c, d)`` whose ends may be
infinite, so the fuzzifier has a single branch-light kernel (:func:`trapezoid_value`)
and the exact defuzzifier can read the breakpoints directly. The Gaussian is the only
shape that is not piecewise linear; it is allowed for inputs only (see
:mod:`ehservo.fuzzy.system`).

Conventions at vertical edges (``a == b`` or ``c == d``): the set takes the value of its
plateau *at* the edge, i.e. it is closed (``Triangle(0, 0, 1)(0) == 1``). The
defuzzifier integrates, so the value at a single point never changes its result.

Parameters are plain numbers in whatever unit the variable uses (SI-agnostic).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from ehservo._jit import jit
from ehservo.errors import ConfigError

#: Kind code of a generalised trapezoid ``(a, b, c, d)``, ends possibly infinite.
KIND_TRAPEZOID = 0
#: Kind code of a Gaussian ``(mean, sigma, -, -)``.
KIND_GAUSSIAN = 1

FloatArray = npt.NDArray[np.float64]


@jit
def trapezoid_value(a: float, b: float, c: float, d: float, x: float) -> float:
    """Membership of ``x`` in the generalised trapezoid ``a <= b <= c <= d``.

    0 outside ``[a, d]``, 1 on ``[b, c]``, linear on the flanks; a NaN input gives NaN.
    Ends may be ``±inf`` (shoulders). The flank formulas are only reached when the flank
    has positive width, so vertical edges never divide by zero.

    ``np.divide`` instead of ``/``: it cannot raise, so numba emits no exception path
    and callers need no reference counting around the call (see
    :mod:`ehservo.fuzzy.inference`).
    """
    if x != x:
        return math.nan
    if x < a or x > d:
        return 0.0
    if x < b:
        return np.divide(x - a, b - a)
    if x <= c:
        return 1.0
    return np.divide(d - x, d - c)


@jit
def gaussian_value(mean: float, sigma: float, x: float) -> float:
    """``exp(-((x - mean) / sigma)² / 2)``; NaN in, NaN out."""
    z = np.divide(x - mean, sigma)
    return math.exp(-0.5 * z * z)


@jit
def mf_value(kind: int, p0: float, p1: float, p2: float, p3: float, x: float) -> float:
    """Membership of ``x`` for a compiled membership function of code ``kind``."""
    if kind == KIND_GAUSSIAN:
        return gaussian_value(p0, p1, x)
    return trapezoid_value(p0, p1, p2, p3, x)


@jit
def _mf_eval_array(kind: int, p0: float, p1: float, p2: float, p3: float, x: FloatArray,
                   out: FloatArray) -> None:
    for i in range(x.shape[0]):
        out[i] = mf_value(kind, p0, p1, p2, p3, x[i])


def _check_number(cls: str, field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{cls}.{field}", f"must be a finite number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ConfigError(f"{cls}.{field}", f"must be a finite number, got {value!r}")
    return out


def _check_order(cls: str, names: tuple[str, ...], values: tuple[float, ...]) -> None:
    """Check ``values`` are non-decreasing; the error names the first offending field."""
    order = " <= ".join(names)
    shown = ", ".join(f"{n}={v:g}" for n, v in zip(names, values))
    for i in range(len(values) - 1):
        if values[i] > values[i + 1]:
            raise ConfigError(f"{cls}.{names[i]}", f"must satisfy {order}; got {shown}")


class MembershipFunction:
    """Base class of the membership functions.

    Subclasses are frozen dataclasses. ``mf(x)`` evaluates elementwise on an array (or
    scalar) and returns a float64 array of the same shape, using the same compiled
    kernel as the inference engine.
    """

    #: Whether the shape is piecewise linear (required for output sets).
    piecewise_linear: ClassVar[bool] = True

    def compiled(self) -> tuple[int, tuple[float, float, float, float]]:
        """Kind code and the four parameters used by the compiled engine."""
        return KIND_TRAPEZOID, self.trapezoid()

    def trapezoid(self) -> tuple[float, float, float, float]:
        """The equivalent generalised trapezoid ``(a, b, c, d)`` (ends may be infinite)."""
        raise NotImplementedError

    def breakpoints(self) -> tuple[float, ...]:
        """The finite abscissae where the shape changes slope (sorted, may repeat)."""
        return tuple(v for v in self.trapezoid() if math.isfinite(v))

    def limit(self, y: float, side: int) -> float:
        """One-sided limit of the membership at ``y``: from the right if ``side > 0``.

        Used when compiling output sets, so a set with a vertical edge is represented by
        the exact values on each side of the edge.
        """
        a, b, c, d = self.trapezoid()
        if side > 0:
            if y < a or y >= d:
                return 0.0
            if y < b:
                return (y - a) / (b - a)
            if y < c:
                return 1.0
            return (d - y) / (d - c)
        if y <= a or y > d:
            return 0.0
        if y <= b:
            return (y - a) / (b - a)
        if y <= c:
            return 1.0
        return (d - y) / (d - c)

    def __call__(self, x: npt.ArrayLike) -> FloatArray:
        """Membership of every element of ``x`` (float64 array of the same shape)."""
        arr = np.asarray(x, dtype=np.float64)
        flat = np.ascontiguousarray(arr.reshape(-1))
        out = np.empty_like(flat)
        kind, (p0, p1, p2, p3) = self.compiled()
        _mf_eval_array(kind, p0, p1, p2, p3, flat, out)
        return out.reshape(arr.shape)


@dataclasses.dataclass(frozen=True)
class Triangle(MembershipFunction):
    """Triangle with feet ``a``, ``c`` and peak ``b`` (``a <= b <= c``, ``a < c``).

    ``a == b`` or ``b == c`` gives a right triangle with a vertical edge.
    """

    a: float
    b: float
    c: float

    def __post_init__(self) -> None:
        vals = tuple(_check_number("Triangle", n, getattr(self, n)) for n in ("a", "b", "c"))
        for n, v in zip(("a", "b", "c"), vals):
            object.__setattr__(self, n, v)
        _check_order("Triangle", ("a", "b", "c"), vals)
        if vals[0] == vals[2]:
            raise ConfigError("Triangle.c", f"must be > a (zero width; use Singleton), got a=c={vals[0]:g}")

    def trapezoid(self) -> tuple[float, float, float, float]:
        """``(a, b, b, c)``."""
        return self.a, self.b, self.b, self.c


@dataclasses.dataclass(frozen=True)
class Trapezoid(MembershipFunction):
    """Trapezoid with feet ``a``, ``d`` and plateau ``[b, c]`` (``a <= b <= c <= d``, ``a < d``)."""

    a: float
    b: float
    c: float
    d: float

    def __post_init__(self) -> None:
        names = ("a", "b", "c", "d")
        vals = tuple(_check_number("Trapezoid", n, getattr(self, n)) for n in names)
        for n, v in zip(names, vals):
            object.__setattr__(self, n, v)
        _check_order("Trapezoid", names, vals)
        if vals[0] == vals[3]:
            raise ConfigError("Trapezoid.d", f"must be > a (zero width; use Singleton), got a=d={vals[0]:g}")

    def trapezoid(self) -> tuple[float, float, float, float]:
        """``(a, b, c, d)``."""
        return self.a, self.b, self.c, self.d


@dataclasses.dataclass(frozen=True)
class LeftShoulder(MembershipFunction):
    """1 for ``x <= a``, linear down to 0 at ``b``, 0 beyond (``a <= b``; ``a == b`` is a step)."""

    a: float
    b: float

    def __post_init__(self) -> None:
        vals = tuple(_check_number("LeftShoulder", n, getattr(self, n)) for n in ("a", "b"))
        for n, v in zip(("a", "b"), vals):
            object.__setattr__(self, n, v)
        _check_order("LeftShoulder", ("a", "b"), vals)

    def trapezoid(self) -> tuple[float, float, float, float]:
        """``(-inf, -inf, a, b)``."""
        return -math.inf, -math.inf, self.a, self.b


@dataclasses.dataclass(frozen=True)
class RightShoulder(MembershipFunction):
    """0 for ``x <= a``, linear up to 1 at ``b``, 1 beyond (``a <= b``).

    With ``a == b`` (a step) the value at ``x == a`` is 1 (the closed-plateau convention).
    """

    a: float
    b: float

    def __post_init__(self) -> None:
        vals = tuple(_check_number("RightShoulder", n, getattr(self, n)) for n in ("a", "b"))
        for n, v in zip(("a", "b"), vals):
            object.__setattr__(self, n, v)
        _check_order("RightShoulder", ("a", "b"), vals)

    def trapezoid(self) -> tuple[float, float, float, float]:
        """``(a, b, inf, inf)``."""
        return self.a, self.b, math.inf, math.inf


@dataclasses.dataclass(frozen=True)
class Singleton(MembershipFunction):
    """1 at exactly ``x0``, 0 elsewhere (zero area: usable as an input term only)."""

    x0: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "x0", _check_number("Singleton", "x0", self.x0))

    def trapezoid(self) -> tuple[float, float, float, float]:
        """``(x0, x0, x0, x0)``."""
        return self.x0, self.x0, self.x0, self.x0


@dataclasses.dataclass(frozen=True)
class Gaussian(MembershipFunction):
    """``exp(-((x - mean)/sigma)²/2)`` with ``sigma > 0``. Not piecewise linear."""

    mean: float
    sigma: float

    piecewise_linear: ClassVar[bool] = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _check_number("Gaussian", "mean", self.mean))
        sigma = _check_number("Gaussian", "sigma", self.sigma)
        if sigma <= 0.0:
            raise ConfigError("Gaussian.sigma", f"must be a finite number in (0, inf), got {sigma!r}")
        object.__setattr__(self, "sigma", sigma)

    def compiled(self) -> tuple[int, tuple[float, float, float, float]]:
        """Kind code and ``(mean, sigma, 0, 0)``."""
        return KIND_GAUSSIAN, (self.mean, self.sigma, 0.0, 0.0)

    def trapezoid(self) -> tuple[float, float, float, float]:
        """Not defined: a Gaussian is not piecewise linear."""
        raise TypeError("a Gaussian is not piecewise linear")

    def breakpoints(self) -> tuple[float, ...]:
        """Not defined: a Gaussian is not piecewise linear."""
        raise TypeError("a Gaussian is not piecewise linear")

    def limit(self, y: float, side: int) -> float:
        """The value at ``y`` (a Gaussian is continuous)."""
        return math.exp(-0.5 * ((y - self.mean) / self.sigma) ** 2)
