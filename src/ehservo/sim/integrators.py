"""Fixed-step explicit Runge-Kutta integrators as data (Butcher tableaux).

One :class:`ButcherTableau` drives everything about a method: the compiled step (the
kernel generator writes the stages out from the coefficients, see :mod:`ehservo.sim.kernel`),
its stability polynomial R(z) (used by the step check on the plant's fastest modes) and
its reported order. Coefficients are exact fractions so the generated code can combine
the stages with one division by a common denominator, exactly as a hand-written RK4
``y + h/6·(k1 + 2k2 + 2k3 + k4)`` does.

Adding a method is one ``INTEGRATORS.register`` call, here or in a plugin (a user module
loaded with ``--plugin`` / ``EHSERVO_PLUGINS``, see :mod:`ehservo.extend`); ``sim.method``
then accepts its name. ``radau``, ``bdf`` and ``lsoda`` (:data:`VARIABLE_STEP`) are scipy's
variable-step solvers for a single run.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from fractions import Fraction

import numpy as np

from ehservo.config.registry import Registry

#: Butcher tableaux by name (``sim.method``); a plugin adds one with ``INTEGRATORS.register("name")(tableau)``.
INTEGRATORS: Registry[ButcherTableau] = Registry("integrator")


@dataclasses.dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta method.

    Attributes
    ----------
    name:
        Registry name (``sim.method``).
    a:
        Strictly lower-triangular stage matrix, row i = coefficients of k_0..k_{i-1}.
    b:
        Weights of the stages in the update.
    order:
        Classical order of accuracy (checked against a measured log-log slope in the tests).
    """

    name: str
    a: tuple[tuple[Fraction, ...], ...]
    b: tuple[Fraction, ...]
    order: int

    def __post_init__(self) -> None:
        s = len(self.b)
        if len(self.a) != s or any(len(row) != i for i, row in enumerate(self.a)):
            raise ValueError(f"{self.name}: a must be strictly lower triangular with {s} rows")
        if sum(self.b) != 1:
            raise ValueError(f"{self.name}: weights b must sum to 1 (consistency)")

    @property
    def stages(self) -> int:
        return len(self.b)

    @property
    def c(self) -> tuple[Fraction, ...]:
        """Stage times (row sums of a); the plant is autonomous, so only for documentation."""
        return tuple(sum(row, Fraction(0)) for row in self.a)

    @functools.cached_property
    def _stability_coefficients(self) -> np.ndarray:
        return self._compute_stability_coefficients()

    def stability_coefficients(self) -> np.ndarray:
        """Coefficients of R(z) = 1 + Σ_k (bᵀ A^{k-1} 1) z^k, lowest power first (computed once)."""
        return self._stability_coefficients.copy()

    def _compute_stability_coefficients(self) -> np.ndarray:
        s = self.stages
        A = np.array([[float(self.a[i][j]) if j < i else 0.0 for j in range(s)] for i in range(s)])
        b = np.array([float(x) for x in self.b])
        coeffs = [1.0]
        v = np.ones(s)
        for _ in range(s):
            coeffs.append(float(b @ v))
            v = A @ v
        return np.array(coeffs)

    def stability(self, z: np.ndarray) -> np.ndarray:
        """R(z): one step on y' = λy multiplies y by R(hλ); stable where ``|R|`` <= 1."""
        return np.polynomial.polynomial.polyval(z, self._stability_coefficients)

    def weights_over_denominator(self) -> tuple[int, tuple[int, ...]]:
        """(d, w) with b = w/d, integers: the update is y + (h/d)·Σ w_i k_i."""
        d = math.lcm(*(x.denominator for x in self.b))
        return d, tuple(int(x * d) for x in self.b)


def _f(*xs: int | str) -> tuple[Fraction, ...]:
    return tuple(Fraction(x) for x in xs)


RK4 = INTEGRATORS.register("rk4")(
    ButcherTableau("rk4", ((), _f("1/2"), _f(0, "1/2"), _f(0, 0, 1)), _f("1/6", "1/3", "1/3", "1/6"), 4)
)
HEUN = INTEGRATORS.register("heun")(ButcherTableau("heun", ((), _f(1)), _f("1/2", "1/2"), 2))
EULER = INTEGRATORS.register("euler")(ButcherTableau("euler", ((),), _f(1), 1))
RALSTON3 = INTEGRATORS.register("ralston3")(
    ButcherTableau("ralston3", ((), _f("1/2"), _f(0, "3/4")), _f("2/9", "1/3", "4/9"), 3)
)


#: ``sim.method`` names of scipy's variable-step solvers -> their ``solve_ivp`` method: a single run
#: goes through :func:`ehservo.sim.engine.simulate_reference` (the same plant and sampled controller)
VARIABLE_STEP = {"radau": "Radau", "bdf": "BDF", "lsoda": "LSODA"}


def method_names() -> tuple[str, ...]:
    """Every accepted ``sim.method``: the registered tableaux (plugins' too, as of now), then the scipy solvers.

    The field's choices, asked at each check (:func:`ehservo.config.fields.param`), so a tableau
    a plugin registers is accepted by name; an import path ``"package.module:TABLEAU"`` is
    accepted too (:func:`get`). The dashboard's menu offers exactly these names, and the page
    may send back only what its menu offers.
    """
    return (*INTEGRATORS.names(), *(n for n in VARIABLE_STEP if n not in INTEGRATORS))


def get(name: str, key: str = "sim.method") -> ButcherTableau:
    """The registered tableau ``name``, or the one an import path names (ConfigError naming ``key`` otherwise)."""
    return INTEGRATORS.get(name, key)  # the registry checks an imported object is a ButcherTableau
