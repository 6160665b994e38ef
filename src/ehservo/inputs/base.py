"""What every reference trajectory is: the :class:`Reference` protocol and its conventions.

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
* :func:`ehservo.inputs.reference.reference_from_config` is the strict TOML loader and
  ``to_config()`` its inverse.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ehservo.config.fields import to_mapping

FloatArray = NDArray[np.float64]

__all__ = ["N_DERIVATIVES", "TIME_TOL", "FloatArray", "Reference", "TypedTable", "as_times", "held_at"]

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
        """The configuration table that :func:`~ehservo.inputs.reference.reference_from_config` turns into ``self``."""
        ...


def as_times(t: ArrayLike) -> FloatArray:
    """``t`` as a 1-D float array (a scalar becomes one sample)."""
    arr = np.atleast_1d(np.asarray(t, dtype=np.float64))
    if arr.ndim != 1:
        raise ValueError(f"t must be a 1-D array of times [s], got shape {arr.shape}")
    return arr


def held_at(t: FloatArray, x: float) -> FloatArray:
    """A reference at rest at ``x`` [m] for every time in ``t``."""
    out = np.zeros((N_DERIVATIVES, t.size))
    out[0] = x
    return out


class TypedTable:
    """A reference or disturbance whose configuration table is its ``type`` and its own fields.

    The inverse of its registry's loader (``reference_from_config``,
    ``disturbance_from_config``): one definition of that table for every such input.
    """

    _type: ClassVar[str]

    def to_config(self) -> dict[str, Any]:
        """Configuration table: ``type`` and every field (inverse of the registry's loader)."""
        return {"type": self._type, **to_mapping(self)}

