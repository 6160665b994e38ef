"""One registry mechanism for every pluggable part: laws, plant models, references, disturbances, integrators.

(``control.base.LAWS``, ``plant.base.PLANTS``, ``inputs.reference.REFERENCES``,
``inputs.disturbance.DISTURBANCES``, ``sim.integrators.INTEGRATORS``.)

A :class:`Registry` maps a name to a class (or object). A component is added with the
:meth:`Registry.register` decorator inside its own module, so adding a part touches one
file. A user's own part needs no registration at all: anywhere a name is accepted, an
import path ``"package.module:ClassName"`` is accepted too, and the object is imported
on demand (its module is then what identifies it, e.g. for compiled-kernel caching).

Lookups of unknown names raise :class:`~ehservo.errors.ConfigError` naming the key and
suggesting the closest registered name.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar

from ehservo._signals import interrupts_deferred
from ehservo.config.fields import closest
from ehservo.errors import ConfigError

T = TypeVar("T")


class Registry(Generic[T]):
    """Name → component, with import-path fall-back and "did you mean" errors.

    Parameters
    ----------
    kind:
        What the registry holds, for messages (e.g. ``"control law"``).
    builtin_modules:
        Modules imported on first lookup so that their ``@register`` decorators have run
        (the built-in parts register themselves where they are defined).
    """

    def __init__(self, kind: str, builtin_modules: tuple[str, ...] = ()) -> None:
        self.kind = kind
        self._builtin_modules = builtin_modules
        self._items: dict[str, T] = {}
        self._loaded = False

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: register the decorated class or object under ``name``."""

        def deco(obj: T) -> T:
            if name in self._items and self._items[name] is not obj:
                existing = self._items[name]
                same = getattr(existing, "__qualname__", None) == getattr(obj, "__qualname__", None) and getattr(
                    existing, "__module__", None
                ) == getattr(obj, "__module__", None)
                if not same:  # a module re-imported (e.g. reloaded) may re-register the same definition
                    raise ValueError(f"{self.kind} {name!r} is already registered")
            self._items[name] = obj
            return obj

        return deco

    def _load_builtins(self) -> None:
        if not self._loaded:
            self._loaded = True
            with interrupts_deferred():  # a Ctrl-C inside an import left it half done (RuntimeError, traceback)
                for mod in self._builtin_modules:
                    importlib.import_module(mod)

    def names(self) -> list[str]:
        """Registered names, in registration order."""
        self._load_builtins()
        return list(self._items)

    def __contains__(self, name: object) -> bool:
        self._load_builtins()
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def items(self) -> list[tuple[str, T]]:
        self._load_builtins()
        return list(self._items.items())

    def get_unit(self, name: Any, key: str, base: type, what: str, described: str,
                 required: tuple[str, ...] = ("Config", "step")) -> T:
        """:meth:`get`, checked to be a named subclass of ``base`` defining ``required`` (laws, estimators).

        ``what`` names the kind in messages ("law"), ``described`` says what it must be ("a control
        law (a subclass of ehservo.control.Law)"); each failure is one ConfigError on ``key``.
        """
        unit = self.get(name, key)
        if not (isinstance(unit, type) and issubclass(unit, base)):
            raise ConfigError(key, f"{name!r} is not {described}")
        if not getattr(unit, "name", ""):
            raise ConfigError(key, f"{what} {name!r} has no name (set the class attribute 'name')")
        for attr in required:
            if not hasattr(unit, attr):
                raise ConfigError(key, f"{what} {name!r} defines no {attr!r}")
        return unit

    def get(self, name: Any, key: str) -> T:
        """The component called ``name`` (a registered name or ``"module:attr"``); ``key`` names the setting."""
        self._load_builtins()
        if not isinstance(name, str) or not name:
            raise ConfigError(key, f"must be the name of a {self.kind} (one of {self._choices()}), got {name!r}")
        if name in self._items:
            return self._items[name]
        if ":" in name:
            return self._import(name, key)
        hint = closest(name, self._items)
        raise ConfigError(
            key,
            f"unknown {self.kind} {name!r}"
            + (f" (did you mean {hint!r}?)" if hint else "")
            + f"; registered: {self._choices()}, or an import path 'package.module:Name'",
        )

    def name_of(self, obj: Any) -> str:
        """The registered name of ``obj``, or its import path ``module:qualname``."""
        self._load_builtins()
        for name, item in self._items.items():
            if item is obj:
                return name
        return f"{obj.__module__}:{obj.__qualname__}"

    def _choices(self) -> str:
        return ", ".join(repr(n) for n in self._items)

    def _import(self, path: str, key: str) -> T:
        module_name, _, attr = path.partition(":")
        form = f"an import path 'package.module:Name' (got {path!r})"
        parts = [*module_name.split("."), *attr.split(".")]
        if not module_name or not attr or not all(p.isidentifier() for p in parts):  # ":POnly", "a..b:X", "m:"
            raise ConfigError(key, f"{self.kind} must be a registered name or {form}")
        try:
            with interrupts_deferred():
                module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ConfigError(key, f"cannot import module {module_name!r} for {self.kind} {path!r}: {exc}") from None
        except SyntaxError as exc:
            where = f"{exc.filename} line {exc.lineno}" if exc.filename else module_name
            raise ConfigError(key, f"module {module_name!r} for {self.kind} {path!r} has a syntax error "
                              f"({where}): {exc.msg}") from None
        except Exception as exc:  # the user's module raised while it was imported: its error, in one line
            raise ConfigError(key, f"importing module {module_name!r} for {self.kind} {path!r} failed: "
                              f"{type(exc).__name__}: {exc}") from None
        obj: Any = module
        for part in attr.split("."):
            try:
                obj = getattr(obj, part)
            except AttributeError:
                raise ConfigError(key, f"module {module_name!r} has no {attr!r} (for {self.kind} {path!r})") from None
            except Exception as exc:  # a module __getattr__ that raises
                raise ConfigError(key, f"{path!r}: reading {part!r} of module {module_name!r} failed: "
                                  f"{type(exc).__name__}: {exc}") from None
        self._check_kind(obj, path, key)
        return obj

    def _check_kind(self, obj: Any, path: str, key: str) -> None:
        """An imported object must be what the registered ones are: a class like theirs (``os:system`` is not a law).

        The registered parts are classes sharing a base (``Law``, ``Disturbance``, ...): an
        imported one must be a subclass of their closest common base. Registries of other
        objects (instances) only need an object of a registered one's type.
        """
        items = list(self._items.values())
        if not items:
            return
        if all(isinstance(i, type) for i in items):
            first: type = items[0]  # type: ignore[assignment]
            common = [c for c in first.__mro__ if c is not object and all(issubclass(i, c) for i in items)]  # type: ignore[arg-type]
            if not isinstance(obj, type):
                raise ConfigError(key, f"{path!r} is a {type(obj).__name__}, not a {self.kind} class"
                                  + (f" (a subclass of {common[0].__name__})" if common else ""))
            if common and not issubclass(obj, common[0]):
                raise ConfigError(key, f"{path!r} is not a {self.kind}: a {self.kind} class derives from "
                                  f"{common[0].__module__}.{common[0].__qualname__}")
            return
        kinds = {type(i) for i in items}
        if isinstance(obj, type) or not any(isinstance(obj, k) for k in kinds):
            raise ConfigError(key, f"{path!r} is a {type(obj).__name__}, not a {self.kind} "
                              f"(one of the types {', '.join(sorted(k.__name__ for k in kinds))})")
