"""The one place that decides how equations are compiled.

Physics and controller laws are written once, as plain functions on floats and numpy
arrays, and decorated with :func:`jit` (or :func:`jit_inline` for the small leaf
equations). The same function object serves both paths: called from Python it runs the
compiled code (and ``func.py_func`` is the readable interpreted original, used by tests
to check that the two agree), and the engine's compiled hot loop calls it directly.
Setting ``EHSERVO_DISABLE_JIT=1`` runs everything interpreted, for debugging.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("EHSERVO_DISABLE_JIT", "") not in ("", "0")
_INLINE = "never" if os.environ.get("EHSERVO_INLINE") == "never" else "always"

if not _DISABLED:
    import numba

    def jit(func: F) -> F:
        """Compile ``func`` in nopython mode, cached on disk, without fast-math.

        fast-math is off on purpose: the reference-solver tests compare to 1e-8 m and
        NaN checks in the divergence detector must not be optimised away.
        """
        return cast(F, numba.njit(cache=True, nogil=True)(func))

    def jit_inline(func: F) -> F:
        """:func:`jit` for small leaf equations, inlined into their callers at compile time.

        The equations take the whole parameter NamedTuple by value; inlining removes a
        copy of it per call in the hot loop.
        """
        return cast(F, numba.njit(cache=True, nogil=True, inline=_INLINE)(func))  # type: ignore[call-overload]

else:  # pragma: no cover - debugging aid

    def jit(func: F) -> F:
        func.py_func = func  # type: ignore[attr-defined]
        return func

    jit_inline = jit
