"""The one place that decides how equations are compiled.

Physics and controller laws are written once, as plain functions on floats and numpy
arrays, and decorated with :func:`jit` (or :func:`jit_inline` for the small leaf
equations). The same function object serves both paths: called from Python it runs the
compiled code (and ``func.py_func`` is the readable interpreted original, used by tests
to check that the two agree), and the engine's compiled hot loop calls it directly.
Setting ``EHSERVO_DISABLE_JIT=1`` runs everything interpreted, for debugging.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("EHSERVO_DISABLE_JIT", "") not in ("", "0")
_INLINE = "never" if os.environ.get("EHSERVO_INLINE") == "never" else "always"

PACKAGE_ROOT = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def package_source_hash() -> str:
    """SHA-256 over every source file of the ehservo package (once per process).

    numba's disk cache checks only the file a function is defined in; a compiled function
    also contains everything it calls from other files (the law calls the fuzzy engine, the
    plant calls the valve), so an edit there would be served stale from the cache. Every
    cached ehservo function is therefore keyed by the whole package's source instead.
    """
    h = hashlib.sha256()
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        h.update(str(path.relative_to(PACKAGE_ROOT)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _key_numba_cache_by_package() -> None:
    """Put locators in front of numba's that stamp ehservo's files with :func:`package_source_hash`."""
    try:
        from numba.core import caching

        bases = [caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator]
        impl = caching.CacheImpl
    except AttributeError:  # pragma: no cover - a numba without these: its own (per-file) keys apply
        return

    def locator(base: Any) -> Any:
        class PackageKeyed(base):
            def get_source_stamp(self) -> Any:
                return package_source_hash()

            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                if not os.path.abspath(py_file).startswith(str(PACKAGE_ROOT) + os.sep):
                    return None
                return super().from_function(py_func, py_file)

        PackageKeyed.__name__ = f"EhservoPackageKeyed{base.__name__}"
        return PackageKeyed

    if not any(getattr(c, "__name__", "").startswith("EhservoPackageKeyed") for c in impl._locator_classes):
        impl._locator_classes[0:0] = [locator(b) for b in bases]


if not _DISABLED:
    import numba

    _key_numba_cache_by_package()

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
