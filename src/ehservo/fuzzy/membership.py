"""Membership functions: frozen, validated, vectorised, and compilable.

Every piecewise-linear shape (triangle, trapezoid, shoulders, singleton) is stored by the
compiled engine as one generalised trapezoid ``(a, b, c, d)`` whose ends may be
infinite, so the fuzzifier has a single branch-light kernel (:func:`trapezoid_value`)
and the exact defuzzifier can read the breakpoints directly. The smooth shapes —
:class:`Gaussian`, :class:`Gaussian2`, :class:`Bell`, :class:`Sigmoid`, :class:`ZShape`,
:class:`SShape`, :class:`PiShape` (MATLAB's gaussmf, gauss2mf, gbellmf, sigmf, zmf, smf,
pimf) — are not piecewise linear; they are allowed for inputs only (see
:mod:`ehservo.fuzzy.system`), where they are evaluated in closed form (exact up to
rounding: an input's membership is one number, nothing is sampled).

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
#: Kind code of a two-sided Gaussian ``(sigma1, mean1, sigma2, mean2)`` (MATLAB gauss2mf).
KIND_GAUSSIAN2 = 2
#: Kind code of a generalised bell ``(width, slope, centre, -)`` (MATLAB gbellmf).
KIND_BELL = 3
#: Kind code of a sigmoid ``(slope, centre, -, -)`` (MATLAB sigmf).
KIND_SIGMOID = 4
#: Kind code of a Z-shaped spline ``(a, b, -, -)`` (MATLAB zmf).
KIND_ZSHAPE = 5
#: Kind code of an S-shaped spline ``(a, b, -, -)`` (MATLAB smf).
KIND_SSHAPE = 6
#: Kind code of a Pi-shaped spline ``(a, b, c, d)`` (MATLAB pimf).
KIND_PISHAPE = 7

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
def s_value(a: float, b: float, x: float) -> float:
    """MATLAB's smf: 0 up to ``a``, quadratic up to 1/2 at the midpoint, quadratic up to 1 at ``b``."""
    if x != x:
        return math.nan
    if x <= a:
        return 0.0
    if x <= 0.5 * (a + b):
        z = np.divide(x - a, b - a)
        return 2.0 * z * z
    if x < b:
        z = np.divide(x - b, b - a)
        return 1.0 - 2.0 * z * z
    return 1.0


@jit
def z_value(a: float, b: float, x: float) -> float:
    """MATLAB's zmf: 1 up to ``a``, quadratic down to 1/2 at the midpoint, quadratic down to 0 at ``b``."""
    if x != x:
        return math.nan
    if x <= a:
        return 1.0
    if x <= 0.5 * (a + b):
        z = np.divide(x - a, b - a)
        return 1.0 - 2.0 * z * z
    if x < b:
        z = np.divide(x - b, b - a)
        return 2.0 * z * z
    return 0.0


@jit
def smooth_value(kind: int, p0: float, p1: float, p2: float, p3: float, x: float) -> float:
    """Membership of ``x`` in a smooth (not piecewise-linear) input set of code ``kind``.

    The formulas are MATLAB's (and the Octave fuzzy-logic-toolkit's); the sigmoid is
    written so that neither branch can overflow.
    """
    if x != x:
        return math.nan
    if kind == KIND_GAUSSIAN2:
        y = 1.0
        if x < p1:
            y = gaussian_value(p1, p0, x)
        if x > p3:
            y *= gaussian_value(p3, p2, x)
        return y
    if kind == KIND_BELL:
        z = np.divide(x - p2, p0)
        return np.divide(1.0, 1.0 + (z * z) ** p1)
    if kind == KIND_SIGMOID:
        t = p0 * (x - p1)
        if t >= 0.0:
            return np.divide(1.0, 1.0 + math.exp(-t))
        et = math.exp(t)
        return np.divide(et, 1.0 + et)
    if kind == KIND_ZSHAPE:
        return z_value(p0, p1, x)
    if kind == KIND_SSHAPE:
        return s_value(p0, p1, x)
    # KIND_PISHAPE: S-shape up on [a, b], plateau, Z-shape down on [c, d]
    if x <= p2:
        return s_value(p0, p1, x)
    return z_value(p2, p3, x)


@jit
def mf_value(kind: int, p0: float, p1: float, p2: float, p3: float, x: float) -> float:
    """Membership of ``x`` for a compiled membership function of code ``kind``."""
    if kind == KIND_TRAPEZOID:
        return trapezoid_value(p0, p1, p2, p3, x)
    if kind == KIND_GAUSSIAN:
        return gaussian_value(p0, p1, x)
    return smooth_value(kind, p0, p1, p2, p3, x)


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


class _Smooth(MembershipFunction):
    """Common part of the smooth input shapes (continuous, not piecewise linear)."""

    piecewise_linear: ClassVar[bool] = False
    _kind: ClassVar[int]

    def _params(self) -> tuple[float, float, float, float]:
        raise NotImplementedError

    def compiled(self) -> tuple[int, tuple[float, float, float, float]]:
        """Kind code and the four parameters of the compiled kernel."""
        return self._kind, self._params()

    def trapezoid(self) -> tuple[float, float, float, float]:
        """Not defined: the shape is not piecewise linear."""
        raise TypeError(f"a {type(self).__name__} is not piecewise linear")

    def breakpoints(self) -> tuple[float, ...]:
        """Not defined: the shape is not piecewise linear."""
        raise TypeError(f"a {type(self).__name__} is not piecewise linear")

    def limit(self, y: float, side: int) -> float:
        """The value at ``y`` (the shape is continuous)."""
        return float(self(np.array([y]))[0])


def _numbers(obj: Any, names: tuple[str, ...]) -> tuple[float, ...]:
    cls = type(obj).__name__
    vals = tuple(_check_number(cls, n, getattr(obj, n)) for n in names)
    for n, v in zip(names, vals):
        object.__setattr__(obj, n, v)
    return vals


@dataclasses.dataclass(frozen=True)
class Gaussian2(_Smooth):
    """Two-sided Gaussian (MATLAB ``gauss2mf [sigma1 mean1 sigma2 mean2]``).

    The left half of ``Gaussian(mean1, sigma1)`` below ``mean1``, the right half of
    ``Gaussian(mean2, sigma2)`` above ``mean2``, 1 in between (their product where
    ``mean1 > mean2``, as MATLAB computes it). Input sets only.
    """

    sigma1: float
    mean1: float
    sigma2: float
    mean2: float

    _kind: ClassVar[int] = KIND_GAUSSIAN2

    def __post_init__(self) -> None:
        s1, _, s2, _ = _numbers(self, ("sigma1", "mean1", "sigma2", "mean2"))
        for name, v in (("sigma1", s1), ("sigma2", s2)):
            if v <= 0.0:
                raise ConfigError(f"Gaussian2.{name}", f"must be a finite number in (0, inf), got {v!r}")

    def _params(self) -> tuple[float, float, float, float]:
        return self.sigma1, self.mean1, self.sigma2, self.mean2


@dataclasses.dataclass(frozen=True)
class Bell(_Smooth):
    """Generalised bell ``1 / (1 + |(x - centre)/width|^(2·slope))`` (MATLAB ``gbellmf [a b c]``).

    ``width != 0`` (its sign does not matter), ``slope > 0``. Input sets only.
    """

    width: float
    slope: float
    centre: float

    _kind: ClassVar[int] = KIND_BELL

    def __post_init__(self) -> None:
        w, b, _ = _numbers(self, ("width", "slope", "centre"))
        if w == 0.0:
            raise ConfigError("Bell.width", "must be a finite non-zero number, got 0")
        if b <= 0.0:
            raise ConfigError("Bell.slope", f"must be a finite number in (0, inf), got {b!r}")

    def _params(self) -> tuple[float, float, float, float]:
        return self.width, self.slope, self.centre, 0.0


@dataclasses.dataclass(frozen=True)
class Sigmoid(_Smooth):
    """Sigmoid ``1 / (1 + exp(-slope·(x - centre)))`` (MATLAB ``sigmf [a c]``); input sets only.

    ``slope > 0`` opens to the right, ``slope < 0`` to the left.
    """

    slope: float
    centre: float

    _kind: ClassVar[int] = KIND_SIGMOID

    def __post_init__(self) -> None:
        a, _ = _numbers(self, ("slope", "centre"))
        if a == 0.0:
            raise ConfigError("Sigmoid.slope", "must be a finite non-zero number, got 0 (a constant 1/2)")

    def _params(self) -> tuple[float, float, float, float]:
        return self.slope, self.centre, 0.0, 0.0


@dataclasses.dataclass(frozen=True)
class ZShape(_Smooth):
    """Z-shaped spline (MATLAB ``zmf [a b]``): 1 up to ``a``, 0 from ``b`` (``a < b``); input sets only."""

    a: float
    b: float

    _kind: ClassVar[int] = KIND_ZSHAPE

    def __post_init__(self) -> None:
        a, b = _numbers(self, ("a", "b"))
        if not a < b:
            raise ConfigError("ZShape.b", f"must be > a, got a={a:g}, b={b:g}")

    def _params(self) -> tuple[float, float, float, float]:
        return self.a, self.b, 0.0, 0.0


@dataclasses.dataclass(frozen=True)
class SShape(_Smooth):
    """S-shaped spline (MATLAB ``smf [a b]``): 0 up to ``a``, 1 from ``b`` (``a < b``); input sets only."""

    a: float
    b: float

    _kind: ClassVar[int] = KIND_SSHAPE

    def __post_init__(self) -> None:
        a, b = _numbers(self, ("a", "b"))
        if not a < b:
            raise ConfigError("SShape.b", f"must be > a, got a={a:g}, b={b:g}")

    def _params(self) -> tuple[float, float, float, float]:
        return self.a, self.b, 0.0, 0.0


@dataclasses.dataclass(frozen=True)
class PiShape(_Smooth):
    """Pi-shaped spline (MATLAB ``pimf [a b c d]``): S-shape up on ``[a, b]``, 1 on ``[b, c]``,
    Z-shape down on ``[c, d]`` (``a < b <= c < d``); input sets only."""

    a: float
    b: float
    c: float
    d: float

    _kind: ClassVar[int] = KIND_PISHAPE

    def __post_init__(self) -> None:
        names = ("a", "b", "c", "d")
        vals = _numbers(self, names)
        _check_order("PiShape", names, vals)
        if vals[0] == vals[1]:
            raise ConfigError("PiShape.b", f"must be > a, got a=b={vals[0]:g}")
        if vals[2] == vals[3]:
            raise ConfigError("PiShape.d", f"must be > c, got c=d={vals[2]:g}")

    def _params(self) -> tuple[float, float, float, float]:
        return self.a, self.b, self.c, self.d
