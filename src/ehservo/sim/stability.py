"""Is a fixed step stable on this plant? The tableau's stability polynomial on the model's linearised modes.

An explicit Runge-Kutta step h is stable on a mode λ where ``|R(hλ)|`` <= 1 (R the tableau's
stability polynomial). :func:`check_step` refuses a ``sim.h`` that some mode of the plant
(at its rest point, :meth:`PlantModel.modes`) puts outside that region, in one line naming
the mode and the largest stable step (:func:`max_stable_step`, by bisection).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from ehservo.errors import ConfigError
from ehservo.plant.base import PlantModel
from ehservo.sim.integrators import ButcherTableau

#: stability test: ``|R(hλ)|`` may exceed 1 by this much (rounding of the polynomial)
STABILITY_TOL = 1e-12


#: bisection steps of max_stable_step (2^-60 of the initial bracket: far below any useful resolution)
BISECTION_STEPS = 60


def _stable(lam: np.ndarray, h: float, tab: ButcherTableau) -> bool:
    # extreme parameter values give |h·λ| ~ 1e300: the stability polynomial overflows to inf,
    # which is "unstable", the right answer; numpy's overflow warning would only be noise
    with np.errstate(all="ignore"):
        return bool(np.all(np.abs(tab.stability(h * np.asarray(lam, complex))) <= 1.0 + STABILITY_TOL))


def max_stable_step(model: type[PlantModel], p: Any, tab: ButcherTableau) -> tuple[float, str]:
    """The largest stable step [s] of ``tab`` on the model's estimated modes, and the limiting mode.

    Bisection on ``|R(h·λ)|`` <= 1 for every mode (each mode's stable set of h is an interval
    from 0 for explicit methods on decaying or lightly damped modes).
    """
    best, limiting = math.inf, ""
    for name, lam in model.modes(p).items():
        hi = 1.0
        if _stable(lam, hi, tab):
            continue
        # bracket geometrically first: a stiff mode (|λ| up to 1e300 with extreme values) has its
        # stable steps far below what BISECTION_STEPS halvings of [0, 1] resolve
        lo = hi
        while lo > 0.0 and not _stable(lam, lo, tab):
            hi, lo = lo, 0.5 * lo
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if _stable(lam, mid, tab):
                lo = mid
            else:
                hi = mid
        if lo < best:
            best, limiting = lo, name
    return best, limiting


def unstable_mode(model: type[PlantModel], p: Any, h: float, tab: ButcherTableau) -> str | None:
    """Name of the first mode on which ``tab`` is unstable at step h, or None (cheap)."""
    try:
        return _unstable_mode_cached(model, p, h, tab)  # type: ignore[arg-type]
    except TypeError:  # an unhashable parameter vector (a user's plant): not cached
        return _unstable_mode(model, p, h, tab)


def _unstable_mode(model: type[PlantModel], p: Any, h: float, tab: ButcherTableau) -> str | None:
    for name, lam in model.modes(p).items():
        if not _stable(lam, h, tab):
            return name
    return None


#: a batch checks each variant's step twice (auto step, then the run itself): the modes are
#: a pure function of the parameter values, so the second check is a lookup
_unstable_mode_cached = functools.lru_cache(maxsize=1024)(_unstable_mode)


def check_step(model: type[PlantModel], p: Any, h: float, tab: ButcherTableau) -> None:
    """Raise :class:`ConfigError` (key ``sim.h``) if the integrator is unstable at step h on a mode."""
    name = unstable_mode(model, p, h, tab)
    if name is not None:
        lam = model.modes(p)[name]
        h_max, _ = max_stable_step(model, p, tab)
        raise ConfigError(
            "sim.h",
            f"step {h:g} s is too large for {tab.name}: the {name} mode (|λ| = {np.max(np.abs(lam)):.4g} 1/s) "
            f"is unstable; use sim.h <= {h_max:.3g} s",
        )
