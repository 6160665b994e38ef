"""One registry mechanism for every pluggable part, and the plugins that add to them.

(``control.base.LAWS``, ``estimators.base.ESTIMATORS``, ``plant.base.PLANTS``,
``inputs.reference.REFERENCES``, ``inputs.disturbance.DISTURBANCES``,
``sim.integrators.INTEGRATORS``, :data:`COMMANDS`, ``export.c_units.C_TEMPLATES`` (the file of a
law's or estimator's C, by its name); all re-exported by :mod:`ehservo.extend`.)

A :class:`Registry` maps a name to a class (or object). A component is added with the
:meth:`Registry.register` decorator inside its own module, so adding a part touches one
file. A user's own part needs no registration at all: anywhere a name is accepted, an
import path ``"package.module:ClassName"`` is accepted too, and the object is imported
on demand (its module is then what identifies it, e.g. for compiled-kernel caching).

Lookups of unknown names raise :class:`~ehservo.errors.ConfigError` naming the key and
suggesting the closest registered name.

**Plugins.** A user module that registers parts by name (``@LAWS.register("pd-ff")``) is
a *plugin*: it must be imported before a name is looked up, in every process that looks
names up. Three ways name one, all imported by :func:`load_plugins`:

- the CLI's global option ``--plugin MODULE`` (repeatable);
- the environment variable :data:`PLUGIN_ENV` (``EHSERVO_PLUGINS``), module names
  separated by ``os.pathsep``;
- an entry point in the group :data:`PLUGIN_GROUP` (``ehservo.plugins``) of an installed
  distribution (``[project.entry-points."ehservo.plugins"] mine = "mypkg.laws"``).

A plugin is a dotted module name, or a path to a ``.py`` file (its directory is put on
``sys.path`` and it is imported by its stem, so its classes pickle by reference). The
environment variable and the entry points are loaded by the first lookup in any registry
(so a Python script, and every process a study starts, sees them too); the CLI loads all
three before it builds its parser, and passes the list of loaded plugins to its study
workers (:func:`loaded_plugins`). A plugin that cannot be imported is one
:class:`~ehservo.errors.ConfigError` naming the plugin and where it was named.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, Generic, TypeVar

from ehservo._signals import interrupts_deferred
from ehservo.config.fields import closest
from ehservo.errors import ConfigError

T = TypeVar("T")

#: the entry-point group of plugins an installed distribution provides
PLUGIN_GROUP = "ehservo.plugins"
#: the environment variable naming plugin modules (os.pathsep-separated)
PLUGIN_ENV = "EHSERVO_PLUGINS"

#: plugin as named -> where it was named ("--plugin", "EHSERVO_PLUGINS", "entry point ..."), in load order
_PLUGINS: dict[str, str] = {}
#: the environment variable and the entry points have been loaded in this process
_DEFAULTS_LOADED = False


def _is_path(spec: str) -> bool:
    return spec.endswith(".py") or os.sep in spec or (os.altsep is not None and os.altsep in spec)


def _plugin_module(spec: str, source: str) -> str:
    """The module name of plugin ``spec``; a ``.py`` path puts its directory on sys.path first."""
    if _is_path(spec):
        path = Path(spec).expanduser()
        if path.suffix != ".py" or not path.is_file():
            raise ConfigError(source, f"plugin {spec!r} is not a Python file (a module name like mypkg.laws, "
                              f"or the path of an existing .py file)")
        if not path.stem.isidentifier():
            raise ConfigError(source, f"plugin file {spec!r}: its name {path.stem!r} is not a Python identifier, "
                              f"so it cannot be imported as a module")
        folder = str(path.resolve().parent)
        if folder not in sys.path:
            sys.path.insert(0, folder)
        return path.stem
    if not spec or not all(part.isidentifier() for part in spec.split(".")):
        raise ConfigError(source, f"plugin {spec!r} is not a module name (dotted identifiers, e.g. mypkg.laws) "
                          f"or the path of a .py file")
    return spec


def _import_plugin(spec: str, source: str) -> None:
    name = _plugin_module(spec, source)
    try:
        with interrupts_deferred():  # a Ctrl-C inside an import leaves it half done
            importlib.import_module(name)
    except ModuleNotFoundError as exc:
        missing = exc.name or name
        why = (f"no module named {missing!r} (is its directory on PYTHONPATH? a .py path works too)"
               if missing == name or name.startswith(missing + ".") else f"it imports a missing module: {exc}")
        raise ConfigError(source, f"cannot import plugin {spec!r}: {why}") from None
    except SyntaxError as exc:
        where = f"{exc.filename} line {exc.lineno}" if exc.filename else name
        raise ConfigError(source, f"plugin {spec!r} has a syntax error ({where}): {exc.msg}") from None
    except ConfigError as exc:  # a plugin that looks a name up or registers badly while it is imported
        raise ConfigError(source, f"importing plugin {spec!r} failed: {exc}") from None
    except Exception as exc:  # the plugin raised while it was imported: its error, in one line
        raise ConfigError(source, f"importing plugin {spec!r} failed: {type(exc).__name__}: {exc}") from None
    # a file by its absolute path: the workers (a Dask worker elsewhere too) need not share our directory
    _PLUGINS.setdefault(str(Path(spec).expanduser().resolve()) if _is_path(spec) else spec, source)


def load_plugins(plugins: Iterable[str] = (), source: str = "--plugin") -> None:
    """Import the plugin modules ``plugins`` (names or ``.py`` paths; each once), after the default ones.

    ``source`` names where they came from, for errors (``"--plugin"``). The defaults, the
    :data:`PLUGIN_ENV` variable and the :data:`PLUGIN_GROUP` entry points, are loaded first
    (once per process). Raises :class:`ConfigError` keyed by the source of the first plugin
    that cannot be imported.
    """
    load_default_plugins()
    for spec in plugins:
        if spec not in _PLUGINS and not (_is_path(spec) and str(Path(spec).expanduser().resolve()) in _PLUGINS):
            _import_plugin(spec, source)


def env_plugins() -> list[str]:
    """The plugins named by the environment variable :data:`PLUGIN_ENV` (empty parts ignored)."""
    return [part.strip() for part in os.environ.get(PLUGIN_ENV, "").split(os.pathsep) if part.strip()]


def load_default_plugins() -> None:
    """Import the :data:`PLUGIN_GROUP` entry points and the :data:`PLUGIN_ENV` plugins, once per process."""
    global _DEFAULTS_LOADED
    if _DEFAULTS_LOADED:
        return
    _DEFAULTS_LOADED = True  # first: a plugin that looks a name up while it is imported must not recurse
    for ep in importlib.metadata.entry_points(group=PLUGIN_GROUP):
        where = f"entry point {ep.name!r} = {ep.value!r} (group {PLUGIN_GROUP})"
        module = ep.value.partition(":")[0].strip()
        if module in _PLUGINS:
            continue
        _import_plugin(module, where)
        if ":" in ep.value:  # "pkg.mod:attr": importing the module registers; the attribute must exist too
            try:
                ep.load()
            except Exception as exc:
                raise ConfigError(where, f"cannot load it: {type(exc).__name__}: {exc}") from None
    for spec in env_plugins():
        if spec not in _PLUGINS:
            _import_plugin(spec, PLUGIN_ENV)


def loaded_plugins() -> tuple[str, ...]:
    """The plugins imported in this process, as named (for study workers to import the same)."""
    return tuple(_PLUGINS)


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
            module = str(getattr(obj, "__module__", "") or "")
            if not self._loaded and module.split(".")[0] != "ehservo":
                # a user's part: the built-ins first, so that reusing a built-in name is refused here, in
                # the user's import (one line), not later inside the built-in module's own import
                self._load_builtins()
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

    def add(self, name: str, obj: T) -> T:
        """Register ``obj`` (an object, e.g. a metric record) as ``name``; a name registered before is an error.

        For parts that are objects rather than classes, where :meth:`register`'s "the same
        definition re-imported" test (module and qualified name) cannot tell two apart.
        Loads nothing: a module can add its own parts while it is being imported.
        """
        if name in self._items:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._items[name] = obj
        return obj

    def discard(self, name: str) -> None:
        """Forget ``name`` if registered (a test's scratch part; a session that unloads a plugin)."""
        self._items.pop(name, None)

    def values(self) -> list[T]:
        """The registered parts, in registration order."""
        self._load_builtins()
        return list(self._items.values())

    def _load_builtins(self) -> None:
        if not self._loaded:
            self._loaded = True
            with interrupts_deferred():  # a Ctrl-C inside an import left it half done (RuntimeError, traceback)
                for mod in self._builtin_modules:
                    importlib.import_module(mod)
            # after the built-ins, so a plugin that reuses a built-in name is the one refused
            load_default_plugins()

    def names(self) -> list[str]:
        """Registered names, in registration order."""
        self._load_builtins()
        return list(self._items)

    def __contains__(self, name: object) -> bool:
        self._load_builtins()
        return isinstance(name, str) and name in self._items

    def __getitem__(self, name: str) -> T:
        """The part registered as ``name`` (KeyError otherwise; :meth:`get` names the setting instead)."""
        self._load_builtins()
        return self._items[name]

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


#: Commands a plugin adds to the CLI, by name: an object (a class or module) with
#: ``register(subparsers)``, which adds its parser and sets ``func`` to a
#: ``run(args) -> int`` returning a code of :mod:`ehservo.cli.codes` (the built-in commands'
#: protocol; ``ehservo --plugin mymod mycommand ...``).
COMMANDS: Registry[Any] = Registry("command")
