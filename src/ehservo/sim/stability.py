"""Is a fixed step stable on this plant? The tableau's stability polynomial on the model's linearised modes.

An explicit Runge-Kutta step h is stable on a mode λ where ``|R(hλ)|`` <= 1 (R the tableau's
stability polynomial). :func:`check_step` refuses a ``sim.h`` that some mode of the plant
(at its rest point, :meth:`PlantModel.modes`) puts outside that region, in one line naming
the mode and the largest stable step (:func:`max_stable_step`, by bisection).
"""

from __future__ import annotations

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
    key = _key(model, p, h, tab)
    try:
        return _CHECKED[key]
    except KeyError:
        pass
    except TypeError:  # an unhashable parameter vector (a user's plant): not cached
        return _unstable_mode(model, p, h, tab)
    answer = _unstable_mode(model, p, h, tab)
    _remember(key, answer)
    return answer


def _unstable_mode(model: type[PlantModel], p: Any, h: float, tab: ButcherTableau) -> str | None:
    for name, lam in model.modes(p).items():
        if not _stable(lam, h, tab):
            return name
    return None


#: variants the step check remembers: more than a study's chunk (prime_unstable_modes fills it per chunk)
STEP_CHECK_CACHE = 4096


#: (model, vector, h, tableau) -> unstable_mode's answer. A batch checks each variant's step twice
#: (auto step, then the run itself): the modes are a pure function of the parameter values, so
#: the second check is a lookup. The oldest entry goes first (a dict keeps insertion order).
_CHECKED: dict[tuple[Any, ...], str | None] = {}


#: tableaux the cache keys name by id (held here, so no other object can take one of those ids)
_TABLEAUX: dict[int, ButcherTableau] = {}


def _key(model: type[PlantModel], p: Any, h: float, tab: ButcherTableau) -> tuple[Any, ...]:
    # the tableau by identity: hashing its Fractions was ~0.1 ms of every Monte Carlo row's
    # lookups; an equal tableau that is another object only misses the cache (the registry
    # hands out one object per method)
    if _TABLEAUX.get(id(tab)) is not tab:
        if len(_TABLEAUX) >= STEP_CHECK_CACHE:  # many throwaway tableaux: forget them and their answers
            _TABLEAUX.clear()
            _CHECKED.clear()
        _TABLEAUX[id(tab)] = tab
    return (model, p, h, id(tab))


def _remember(key: tuple[Any, ...], answer: str | None) -> None:
    if len(_CHECKED) >= STEP_CHECK_CACHE:
        del _CHECKED[next(iter(_CHECKED))]
    _CHECKED[key] = answer


def prime_unstable_modes(model: type[PlantModel], ps: list[Any], h: float, tab: ButcherTableau) -> None:
    """Answer :func:`unstable_mode` for many parameter vectors at once, so each later call is a lookup.

    Why: a Monte Carlo row's step check spent ~0.25 ms in ``_stable``'s numpy calls on its few
    modes; here the modes of a whole chunk are evaluated in one ``tab.stability`` call. Each
    vector's answer is the one :func:`_unstable_mode` gives: the polynomial and ``abs`` act element
    by element (a mode's value does not depend on where it sits in the array), and the first
    unstable mode in the model's order is named. Unhashable vectors (a user's plant) are left to
    the ordinary call.
    """
    todo: list[tuple[tuple[Any, ...], list[tuple[str, int, int]]]] = []
    lams: list[np.ndarray] = []
    n = 0
    for p in ps:
        key = _key(model, p, h, tab)
        try:
            if key in _CHECKED:
                continue
        except TypeError:
            continue
        spans = []
        for name, lam in model.modes(p).items():
            arr = np.asarray(lam, complex).ravel()
            spans.append((name, n, n + arr.size))
            lams.append(arr)
            n += arr.size
        todo.append((key, spans))
    if not todo:
        return
    with np.errstate(all="ignore"):  # as in _stable: an overflow to inf is "unstable"
        ok = np.abs(tab.stability(h * np.concatenate(lams))) <= 1.0 + STABILITY_TOL
    for key, spans in todo:
        _remember(key, next((name for name, i0, i1 in spans if not np.all(ok[i0:i1])), None))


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
