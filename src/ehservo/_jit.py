"""The one place that decides how equations are compiled, and where the compiled code is cached.

Physics and controller laws are written once, as plain functions on floats and numpy
arrays, and decorated with :func:`jit` (or :func:`jit_inline` for the small leaf
equations). The same function object serves both paths: called from Python it runs the
compiled code (and ``func.py_func`` is the readable interpreted original, used by tests
to check that the two agree), and the engine's compiled hot loop calls it directly.
Setting ``EHSERVO_DISABLE_JIT=1`` runs everything interpreted, for debugging.

**Caching.** numba's own disk cache (``cache=True``) has two flaws for this package:

1. *Stale code.* It stamps a function with its own file's modification time and size only,
   but a compiled function contains everything it calls (a law calls a helper module, the
   plant calls the valve); after an edit there numba serves the old code.
2. *Poisoned entries.* It stores every specialisation next to the function's source, with
   the argument types pickled by reference. A user plant that calls ``valve.load_flow``
   with its own parameter type made numba store that specialisation in the *package's*
   ``__pycache__``; every later process without the user's module then failed to unpickle
   the index (``ModuleNotFoundError: No module named 'myplant'``).

So every function compiled here gets its own cache (:func:`_attach_cache`):

- located under the ehservo cache root (:mod:`ehservo.cache`), never in the package or
  a user's source tree, in directories created 0700 and checked before anything is read
  (a directory another user could write would let them plant a pickle: code run as you);
- stamped with the digest of exactly what the function is compiled from
  (:func:`ehservo.cache.keys.function_location`): for a package function, its per-function
  closure (its file, and the files of the compiled functions, classes and module
  attributes it names, recursively, plus the constants it freezes), so editing a metric or
  a help text recompiles nothing; for a user's function, the closure of its module; for a
  generated kernel, its content (its name already covers its closure);
- computed lazily, at the function's first compilation, when every module it names has
  been imported; if a file of the closure changed since its code was imported (an edit
  during a long-running process), the function is compiled but not cached, so the older
  code in memory is never stored under the edited file's key;
- refusing to *store* a package function's specialisation whose signature names a type
  from outside the package and its libraries (a user's NamedTuple): that specialisation is
  compiled in the process (and, called from a kernel, linked into the kernel, whose cache
  is keyed by the user's code), so the package's cache holds only what every process can
  load. An index that still fails to load (damaged, or written by an older version) is a
  miss and is discarded, never an error.

**Private API.** numba has no public way to give one function a cache location or a source
stamp: ``NUMBA_CACHE_DIR`` is public but process-wide and still stamps by the function's own
file; ``NUMBA_CACHE_LOCATOR_CLASSES`` is process-wide, read once when numba is imported, and
takes the same private locator classes. :func:`_private_cache_class` is therefore the one
place that uses ``numba.core.caching`` (a ``FunctionCache`` subclass) and the dispatcher's
``_cache`` attribute, the same object ``cache=True`` sets. It checks that those exist; with
a numba that lacks them, functions are compiled without a disk cache (correct, slower),
never with numba's own keys.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import os
import pickle
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

from ehservo.cache.dirs import CacheDirError, secure_dir
from ehservo.cache.keys import foreign_modules, function_location, record_import

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("EHSERVO_DISABLE_JIT", "") not in ("", "0")
_INLINE = "never" if os.environ.get("EHSERVO_INLINE") == "never" else "always"

PACKAGE_ROOT = Path(__file__).resolve().parent

#: what a damaged, foreign or outdated cache entry raises while it is read: a miss, not an error
_UNREADABLE = (pickle.UnpicklingError, ImportError, AttributeError, EOFError, TypeError, ValueError, IndexError,
               KeyError)


class _RecordingUnpickler(pickle.Unpickler):
    """Unpickles our own just-pickled signature, recording the modules its classes come from."""

    def __init__(self, data: bytes) -> None:
        super().__init__(io.BytesIO(data))
        self.modules: set[str] = set()

    def find_class(self, module: str, name: str) -> Any:
        self.modules.add(module)
        return super().find_class(module, name)


def _signature_modules(sig: Any) -> set[str] | None:
    """Modules whose classes a signature's pickle refers to (None: it cannot be pickled)."""
    from numba.core.serialize import dumps

    try:
        rec = _RecordingUnpickler(dumps(sig))
        rec.load()
    except Exception:  # whatever pickling fails with, numba could not store the signature either
        return None
    return rec.modules


def _private_cache_class() -> type | None:
    """The cache class for :func:`_attach_cache`, or None if this numba lacks the internals it uses.

    The only use of numba's private caching API (see the module docstring for why).
    """
    try:
        from numba.core import caching
        from numba.core.dispatcher import Dispatcher

        function_cache = caching.FunctionCache
        impl_base = caching.CompileResultCacheImpl
        locator_base = caching._CacheLocator
        if not (hasattr(caching.Cache, "_index_key") and hasattr(caching.IndexDataCacheFile, "_load_index")
                and hasattr(Dispatcher, "enable_caching")):
            return None  # pragma: no cover - a numba whose caching is built differently
    except (ImportError, AttributeError):  # pragma: no cover - depends on the numba release
        return None

    class Locator(locator_base):  # type: ignore[misc, valid-type]
        def __init__(self, py_func: Any, path: Path, stamp: str) -> None:
            self._py_func = py_func
            self._lineno = py_func.__code__.co_firstlineno
            self._path = path
            self._stamp = stamp

        def ensure_cache_path(self) -> None:
            secure_dir(self._path)  # numba's own makes it with the umask and checks nothing

        def get_cache_path(self) -> str:
            return str(self._path)

        def get_source_stamp(self) -> str:
            return self._stamp

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:  # pragma: no cover - never looked up
            return None

    class Impl(impl_base):  # type: ignore[misc, valid-type]
        # CacheImpl.__init__ picks a locator from numba's process-wide list (or from
        # NUMBA_CACHE_LOCATOR_CLASSES); this one has exactly one, built from our location
        def __init__(self, py_func: Any) -> None:
            where = function_location(py_func)
            if where is None:
                raise _NotCacheable(f"{py_func.__qualname__} has no source file")
            self._lineno = py_func.__code__.co_firstlineno
            self._locator = Locator(py_func, where[0], where[1])
            modname = os.path.splitext(os.path.basename(inspect.getfile(py_func)))[0]
            self._filename_base = self.get_filename_base(f"{modname}.{py_func.__qualname__}",
                                                         getattr(sys, "abiflags", ""))

    class LazyCache(function_cache):  # type: ignore[misc, valid-type]
        """numba's FunctionCache, located and stamped at the first load or save, never raising."""

        _impl_class = Impl

        def __init__(self, py_func: Any) -> None:
            # Cache.__init__ computes the location and the stamp; that waits for _ready()
            self._name = repr(py_func)
            self._py_func = py_func
            self._enabled = True
            self._state: bool | None = None
            self._cache_path = ""
            self._package = _is_package(py_func)

        def _ready(self) -> bool:
            if self._state is None:
                enabled = self._enabled
                try:
                    super().__init__(self._py_func)
                    self._state = True
                except _NotCacheable:
                    self._state = False
                except Exception as exc:  # a refused directory, an unreadable source: compiled, not cached
                    self._state = False
                    if not isinstance(exc, CacheDirError):  # a refused root is reported once, by kernel_for
                        _warn_once(exc)
                self._enabled = enabled
            return bool(self._state) and self._enabled

        @property
        def cache_path(self) -> str:
            return self._cache_path

        def load_overload(self, sig: Any, target_context: Any) -> Any:
            if not self._ready():
                return None
            try:
                return super().load_overload(sig, target_context)
            except OSError:  # removed or unreadable meanwhile (`ehservo cache clear`): a miss
                return None
            except _UNREADABLE:
                self._discard_index()
                return None
            except Exception:  # e.g. a directory whose permissions changed meanwhile: caching never fails a run
                return None

        def save_overload(self, sig: Any, data: Any) -> None:
            if not self._ready():
                return
            if self._package:
                modules = _signature_modules((sig, getattr(getattr(data, "signature", None), "return_type", None)))
                if modules is None or foreign_modules(modules):
                    return  # a specialisation for a user's type: compiled here, never stored with the package
            try:
                super().save_overload(sig, data)
            except OSError:  # a full disk, a cleared directory: the code runs, uncached
                return
            except _UNREADABLE:  # the existing index could not be read: replaced by the next save
                self._discard_index()
            except Exception:  # e.g. a directory refused meanwhile: the code is compiled, only not stored
                return

        def flush(self) -> None:
            if self._ready():
                with contextlib.suppress(OSError):
                    super().flush()

        def _discard_index(self) -> None:
            # the index could not be read: remove it (only its owner can write here, so
            # it is a damaged or outdated entry of ours); the next save writes a fresh one
            with contextlib.suppress(OSError, AttributeError):
                os.unlink(self._cache_file._index_path)

    return LazyCache


class _NotCacheable(Exception):
    """A function numba cannot cache (no source file): compiled in memory only."""


_WARNED: set[str] = set()


def _warn_once(exc: BaseException) -> None:
    msg = f"ehservo: compiled code is not cached: {exc}"
    if msg not in _WARNED:
        _WARNED.add(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=2)


def _is_package(py_func: Any) -> bool:
    try:
        source = os.path.realpath(inspect.getfile(py_func))
    except TypeError:
        return False
    return source.startswith(str(PACKAGE_ROOT) + os.sep)


_CACHE_CLASS: type | None = None if _DISABLED else _private_cache_class()


def _attach_cache(dispatcher: Any) -> Any:
    """Give one dispatcher ehservo's disk cache (what ``cache=True`` does, with our location and key)."""
    if _CACHE_CLASS is not None:
        with contextlib.suppress(TypeError, OSError):
            record_import(inspect.getfile(dispatcher.py_func))  # before its stamp is computed, lazily
        dispatcher._cache = _CACHE_CLASS(dispatcher.py_func)
    return dispatcher


if not _DISABLED:
    import numba

    def jit(func: F) -> F:
        """Compile ``func`` in nopython mode, cached on disk (see the module docstring), without fast-math.

        fast-math is off on purpose: the reference-solver tests compare to 1e-8 m and
        NaN checks in the divergence detector must not be optimised away.
        """
        return cast(F, _attach_cache(numba.njit(nogil=True)(func)))

    def jit_inline(func: F) -> F:
        """:func:`jit` for small leaf equations, inlined into their callers at compile time.

        The equations take the whole parameter NamedTuple by value; inlining removes a
        copy of it per call in the hot loop.
        """
        return cast(F, _attach_cache(numba.njit(nogil=True, inline=_INLINE)(func)))  # type: ignore[call-overload]

else:  # pragma: no cover - debugging aid

    def jit(func: F) -> F:
        func.py_func = func  # type: ignore[attr-defined]
        return func

    jit_inline = jit
