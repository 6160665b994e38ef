"""External force profiles F_ext(t) [N] acting on the piston.

The external force enters the force balance like the spring load (docs/design-notes.md §4):

    P_L·A = m·ẍ + k·x + F_f + F_ext,

so a positive F_ext opposes positive x motion (a load pushing towards −x). Every profile
is a frozen dataclass with a vectorised :meth:`Disturbance.force` and ``to_config()``
(the inverse of :func:`disturbance_from_config`). The engine evaluates the force at the
integration grid and holds it piecewise constant over each step (docs/design-notes.md §4:
evaluating a step inside an RK stage would cost an order of accuracy).

Switching times and the grid
----------------------------
The engine computes times from integer ticks, t = k·h, never by accumulating ``t += h``.
Even so k·h is a rounded product: e.g. with h = 1e-6 s, 5·h evaluates to
4.9999999999999996e-06 < 5e-6. A step "at t0" compared as ``t >= t0`` would then switch
one whole step late on some grids and not others. Profiles that jump therefore switch at
``t >= t0 − TIME_EPS`` with :data:`TIME_EPS` = 1e-9 s: far larger than the rounding of
k·h (≈ 1e-16·t) and far smaller than any useful step (≥ 1e-7 s), so it selects exactly the
sample whose nominal time is t0.

The paper's disturbance (paper §6) is :func:`paper_disturbance`: +1 kN from t = 0.7 s.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ehservo.config import param, unknown_key_error, validate
from ehservo.config.registry import Registry
from ehservo.errors import ConfigError
from ehservo.inputs.base import TypedTable, as_times
from ehservo.inputs.loading import choose_type, load_fields, require_table
from ehservo.inputs.tabulated import load_csv_path

FloatArray = NDArray[np.float64]

__all__ = [
    "TIME_EPS",
    "CsvForce",
    "Disturbance",
    "NoForce",
    "RampForce",
    "SineForce",
    "StepForce",
    "SumForce",
    "disturbance_from_config",
    "paper_disturbance",
]

#: Tolerance [s] of switching times: a jump at t0 applies from samples t >= t0 − TIME_EPS
#: (see the module docstring for why).
TIME_EPS = 1e-9


@runtime_checkable
class Disturbance(Protocol):
    """What the engine needs from an external force profile."""

    def force(self, t: ArrayLike) -> FloatArray:
        """External force [N] at times ``t`` [s]; shape ``(len(t),)``."""
        ...

    def to_config(self) -> dict[str, Any]:
        """The configuration table that :func:`disturbance_from_config` turns back into ``self``."""
        ...


def _switched_on(t: FloatArray, t0: float) -> NDArray[np.bool_]:
    """Samples at or after the switching time t0 [s], by the :data:`TIME_EPS` rule."""
    return t >= t0 - TIME_EPS


@dataclasses.dataclass(frozen=True)
class NoForce:
    """No external force."""

    _type: ClassVar[str] = "none"
    _config_prefix: ClassVar[str] = "disturbance"
    _required: ClassVar[tuple[str, ...]] = ()

    def force(self, t: ArrayLike) -> FloatArray:
        """Zero force [N] at times ``t`` [s]."""
        return np.zeros(as_times(t).size)

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`disturbance_from_config`)."""
        return {"type": self._type}


@dataclasses.dataclass(frozen=True)
class StepForce(TypedTable):
    """Step force: 0 before t0, F from t0 on (applied at samples t >= t0 − TIME_EPS).

    Parameters
    ----------
    t0:
        Step time [s], ≥ 0.
    F:
        Force after the step [N] (positive opposes positive motion).
    """

    t0: float = param(0.7, unit="s", lo=0.0, doc="step time", source="paper §6")
    F: float = param(1000.0, unit="N", doc="force after the step", source="paper §6")

    _type: ClassVar[str] = "step"
    _config_prefix: ClassVar[str] = "disturbance"
    _required: ClassVar[tuple[str, ...]] = ("t0", "F")

    def __post_init__(self) -> None:
        validate(self)

    def force(self, t: ArrayLike) -> FloatArray:
        """Force [N] at times ``t`` [s]."""
        return np.where(_switched_on(as_times(t), self.t0), self.F, 0.0)



@dataclasses.dataclass(frozen=True)
class RampForce(TypedTable):
    """Ramp: 0 before t0, linear to F at t1, held at F afterwards (continuous).

    Parameters
    ----------
    t0, t1:
        Start and end of the ramp [s], 0 ≤ t0 < t1.
    F:
        Final force [N].
    """

    t0: float = param(0.0, unit="s", lo=0.0, doc="ramp start")
    t1: float = param(1.0, unit="s", lo=0.0, doc="ramp end (> t0)")
    F: float = param(1000.0, unit="N", doc="final force")

    _type: ClassVar[str] = "ramp"
    _config_prefix: ClassVar[str] = "disturbance"
    _required: ClassVar[tuple[str, ...]] = ("t0", "t1", "F")

    def __post_init__(self) -> None:
        validate(self)
        if not self.t1 > self.t0:
            raise ConfigError(f"{self._config_prefix}.t1", f"must be > t0 = {self.t0:g} s, got {self.t1:g} s")

    def force(self, t: ArrayLike) -> FloatArray:
        """Force [N] at times ``t`` [s]."""
        t = as_times(t)
        frac = np.clip((t - self.t0) / (self.t1 - self.t0), 0.0, 1.0)
        return self.F * frac



@dataclasses.dataclass(frozen=True)
class SineForce(TypedTable):
    """Sinusoidal force switched on at t0: offset + amplitude·sin(2π·f·(t − t0)) for t ≥ t0.

    Zero before t0; with a non-zero offset it jumps at t0 (same :data:`TIME_EPS` rule as
    :class:`StepForce`).

    Parameters
    ----------
    amplitude:
        Amplitude [N], ≥ 0.
    frequency:
        Frequency [Hz], > 0.
    t0:
        Switch-on time [s], ≥ 0.
    offset:
        Mean force [N].
    """

    amplitude: float = param(100.0, unit="N", lo=0.0, doc="amplitude")
    frequency: float = param(1.0, unit="Hz", lo=0.0, lo_open=True, doc="frequency")
    t0: float = param(0.0, unit="s", lo=0.0, doc="switch-on time")
    offset: float = param(0.0, unit="N", doc="mean force")

    _type: ClassVar[str] = "sine"
    _config_prefix: ClassVar[str] = "disturbance"
    _required: ClassVar[tuple[str, ...]] = ("amplitude", "frequency")

    def __post_init__(self) -> None:
        validate(self)

    def force(self, t: ArrayLike) -> FloatArray:
        """Force [N] at times ``t`` [s]."""
        t = as_times(t)
        value = self.offset + self.amplitude * np.sin(2.0 * math.pi * self.frequency * (t - self.t0))
        return np.where(_switched_on(t, self.t0), value, 0.0)



@dataclasses.dataclass(frozen=True)
class CsvForce:
    """Force tabulated in a CSV file with columns ``t`` [s] and ``F`` [N].

    Linear interpolation; the first/last value is held outside the table. ``t`` must be
    strictly increasing (represent a jump by two close times), at least 2 rows, all
    values finite; other columns are ignored.

    Parameters
    ----------
    path:
        The CSV file (header line required); stored as an absolute path.
    """

    path: str = param("", doc="CSV file with columns t [s], F [N]")

    _t: FloatArray = dataclasses.field(
        init=False, repr=False, compare=False, default_factory=lambda: np.empty(0)
    )
    _f: FloatArray = dataclasses.field(
        init=False, repr=False, compare=False, default_factory=lambda: np.empty(0)
    )

    _type: ClassVar[str] = "csv"
    _config_prefix: ClassVar[str] = "disturbance"
    _required: ClassVar[tuple[str, ...]] = ("path",)

    def __post_init__(self) -> None:
        cols = load_csv_path(self, ("t", "F"), min_rows=2)
        object.__setattr__(self, "_t", cols["t"])
        object.__setattr__(self, "_f", cols["F"])

    def force(self, t: ArrayLike) -> FloatArray:
        """Force [N] at times ``t`` [s] (np.interp holds the end values outside the table)."""
        return np.interp(as_times(t), self._t, self._f)

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`disturbance_from_config`)."""
        return {"type": self._type, "path": self.path}


@dataclasses.dataclass(frozen=True)
class SumForce:
    """Sum of several force profiles.

    Parameters
    ----------
    parts:
        The profiles to add (at least one).
    """

    parts: tuple[Disturbance, ...] = ()

    _type: ClassVar[str] = "sum"
    _config_prefix: ClassVar[str] = "disturbance"

    def __post_init__(self) -> None:
        parts = tuple(self.parts)
        object.__setattr__(self, "parts", parts)
        if not parts:
            raise ConfigError(f"{self._config_prefix}.parts", "must contain at least one profile")
        for i, part in enumerate(parts):
            if not isinstance(part, Disturbance):
                raise ConfigError(
                    f"{self._config_prefix}.parts[{i}]", f"must be a force profile, got {part!r}"
                )

    def force(self, t: ArrayLike) -> FloatArray:
        """Total force [N] at times ``t`` [s]."""
        t = as_times(t)
        total = np.zeros(t.size)
        for part in self.parts:
            total += part.force(t)
        return total

    def to_config(self) -> dict[str, Any]:
        """Configuration table (inverse of :func:`disturbance_from_config`)."""
        return {"type": self._type, "parts": [p.to_config() for p in self.parts]}


#: Force profiles by ``disturbance.type`` (the project's one registry mechanism); a user's own class is
#: named by import path "pkg.mod:Class".
DISTURBANCES: Registry[type] = Registry("disturbance type")
for _name, _cls in (("none", NoForce), ("step", StepForce), ("ramp", RampForce), ("sine", SineForce),
                    ("csv", CsvForce), ("sum", SumForce)):
    DISTURBANCES.register(_name)(_cls)


def disturbance_from_config(
    table: Mapping[str, Any],
    prefix: str = "disturbance",
    *,
    base_dir: str | os.PathLike[str] | None = None,
) -> Disturbance:
    """Build a force profile from its configuration table, strictly.

    Parameters
    ----------
    table:
        The ``[disturbance]`` table; ``type`` is one of ``"none"``, ``"step"``,
        ``"ramp"``, ``"sine"``, ``"csv"``, ``"sum"``; other keys are the class's fields.
        A sum has an array of ``[[disturbance.parts]]`` tables, each a profile.
    prefix:
        Key prefix used in error messages.
    base_dir:
        Directory that a relative CSV ``path`` is relative to; default the current one.

    Returns
    -------
    Disturbance

    Raises
    ------
    ConfigError
        Unknown type or key (with the closest valid one), missing key, wrong type, NaN,
        infinite or out-of-range value, t1 <= t0, unreadable CSV file.
    """
    table = require_table(table, prefix)
    if isinstance(table.get("type"), str) and ":" in table["type"]:  # a user's own force profile
        user: Disturbance = load_fields(DISTURBANCES.get(table["type"], f"{prefix}.type"), table, prefix)
        return user
    kind = choose_type(table, prefix, tuple(DISTURBANCES.names()))
    if kind == "sum":
        for key in table:
            if key not in ("type", "parts"):
                raise unknown_key_error(prefix, str(key), ("type", "parts"))
        raw = table.get("parts")
        if not isinstance(raw, list) or not raw:
            raise ConfigError(f"{prefix}.parts", f"must be a non-empty array of tables, got {raw!r}")
        parts = tuple(
            disturbance_from_config(part, f"{prefix}.parts[{i}]", base_dir=base_dir)
            for i, part in enumerate(raw)
        )
        return SumForce(parts=parts)
    if kind == "csv" and base_dir is not None and isinstance(table.get("path"), str):
        table = {**table, "path": os.path.join(os.fspath(base_dir), table["path"])}
    dist: Disturbance = load_fields(DISTURBANCES.get(kind, f"{prefix}.type"), table, prefix)
    return dist


def paper_disturbance() -> StepForce:
    """The paper's disturbance (paper §6): a +1 kN step from t = 0.7 s."""
    return StepForce(t0=0.7, F=1000.0)
