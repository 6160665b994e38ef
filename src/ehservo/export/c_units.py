"""Where a unit's C comes from: the template beside its module, its numbers, the support it calls.

Where (docs/c-export.md, "add C to your law"): the file registered for the unit's name in
:data:`C_TEMPLATES` (``C_TEMPLATES.add("pd", Path(__file__).with_name("c") / "pd.c")``, from
``ehservo.extend``: a plugin whose C lives elsewhere), else, by convention, a law or estimator
class defined in ``pkg/mod.py`` has its C in ``pkg/mod.c``. The template defines one function,
for a law::

    static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)

and for an estimator::

    static void UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_channels *c, double u,
                          double *sig, PFX_estimate *e)

(and any ``static inline`` helpers named ``UNIT_...``). The assembler writes ``UNIT_params``
from the unit's compiled NamedTuple, field by field with the same names
(:func:`ehservo.export.c_model.param_fields`), and ``UNIT_state`` as ``double state[n_state]``
(the unit's state array, initialised from ``initial_state``) plus a scratch array per fuzzy
system. Replaced in the text: ``UNIT_`` by the unit's C prefix, ``PFX_`` by the export's,
``@NAME@`` by the number ``NAME`` of the unit's module (a mode code, a constant). A comment
``/* ehservo check: <C condition on p> ; <message> */`` adds a parameter check to ``init``.

Helpers the templates share are *support* blocks: ``.h`` files of ``static inline``
functions named ``ehs_*`` (the package's in ``ehservo/export/support``, a unit's beside its
module, e.g. ``ehservo/control/smc.h``); a block is included when a template (or another
included block) calls one of its functions.
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

from ehservo.config.fields import fields_of
from ehservo.config.registry import Registry
from ehservo.control.base import LAWS
from ehservo.errors import ConfigError
from ehservo.estimators.base import ESTIMATORS
from ehservo.export.c_model import CField, check_ident, fill, ident_of, param_fields

SUPPORT_DIR = Path(__file__).resolve().parent / "support"
HOW = "docs/c-export.md, 'add C to your law'"
_CALL = re.compile(r"\b(ehs_[A-Za-z0-9_]+)\s*\(")
_PROVIDES = re.compile(r"^static inline [^(\n]*?\b(ehs_[A-Za-z0-9_]+)\s*\(", re.M)
_CHECK = re.compile(r"/\*\s*ehservo check:\s*(.*?)\s*;\s*(.*?)\s*\*/", re.S)
_MEAS_USE = re.compile(r"\bm->([A-Za-z_][A-Za-z0-9_]*)")


@dataclasses.dataclass(frozen=True)
class Unit:
    """One law or the estimator of an export, with its C.

    ``member``: its member in the top-level params/state structs; ``ctype``: the prefix of
    its struct names (``<prefix>_<ctype>_params``); ``text``: the template with ``@NAME@``
    filled (``UNIT_``/``PFX_`` are replaced by the assembler).
    """

    kind: str
    name: str
    member: str
    ctype: str
    cls: type
    path: Path
    text: str
    params: tuple[CField, ...]
    state: tuple[CField, ...]
    signals: tuple[tuple[str, str, str], ...]
    checks: tuple[tuple[str, str], ...]
    notes: tuple[str, ...] = ()

    @property
    def where(self) -> str:
        return f"{self.cls.__module__}:{self.cls.__qualname__}"

    @property
    def uses(self) -> frozenset[str]:
        """The Meas fields a law's C reads (``m->name``)."""
        return frozenset(_MEAS_USE.findall(self.text))


def _module(cls: type) -> ModuleType:
    mod = sys.modules.get(cls.__module__)
    if mod is None or not getattr(mod, "__file__", None):
        raise ConfigError("export", f"{cls.__module__}:{cls.__qualname__} has no module file to look for its C beside")
    return mod


class CTemplates(Registry[Path]):
    """Unit name -> the file of its C template: registered laws' and estimators' only, existing files only.

    ``add(name, path)`` (or ``register(name)(path)``, the form :data:`COMPOSITES` uses)
    after the unit is registered under ``name``; a relative path is taken from the current
    directory, so a plugin names its file from its own: ``Path(__file__).parent / ...``.
    Registering the same file again (a module re-imported) is allowed; any other refusal is
    one :class:`ConfigError` keyed ``C_TEMPLATES['<name>']``.
    """

    def add(self, name: str, obj: str | os.PathLike[str]) -> Path:
        key = f"C_TEMPLATES[{name!r}]"
        if not isinstance(name, str) or not (name in LAWS or name in ESTIMATORS):
            raise ConfigError(key, f"{name!r} is not a registered law or estimator (register the unit first; "
                              f"laws: {', '.join(LAWS.names())}; estimators: {', '.join(ESTIMATORS.names())})")
        if not isinstance(obj, str | os.PathLike):
            raise ConfigError(key, f"must be the path of a .c template file, got {type(obj).__name__}")
        path = Path(obj).expanduser().resolve()
        if not path.is_file():
            raise ConfigError(key, f"{os.fspath(obj)!r} is not an existing file (the C template of {name!r}; "
                              f"a relative path is taken from the current directory {os.getcwd()!r})")
        existing = self._items.get(name)
        if existing is not None and existing != path:
            raise ConfigError(key, f"{name!r} already has its C in {existing} (one template per unit)")
        self._items[name] = path
        return path

    def register(self, name: str) -> Callable[[Any], Any]:
        """``C_TEMPLATES.register(name)(path)``: :meth:`add`, checked the same way."""

        def deco(obj: Any) -> Any:
            self.add(name, obj)
            return obj

        return deco


#: The C template of a law or estimator by its registered name (what a plugin adds; re-exported by
#: ehservo.extend). A unit not in it has its C beside its module (``pkg/mod.py`` -> ``pkg/mod.c``).
C_TEMPLATES = CTemplates("C template")


def _registered_as(cls: type, name: str) -> bool:
    """``cls`` is the law or estimator registered as ``name`` (a registered template is that unit's only)."""
    return any(name in reg and reg[name] is cls for reg in (LAWS, ESTIMATORS))


def template_path(cls: type, name: str) -> Path:
    """The file that holds the C of unit ``cls`` (registered as ``name``), existing or not.

    The file registered in :data:`C_TEMPLATES`, else the ``.c`` beside the class's module.
    """
    if name in C_TEMPLATES and _registered_as(cls, name):
        return C_TEMPLATES[name]
    return Path(str(_module(cls).__file__)).resolve().with_suffix(".c")


def module_tokens(mod: ModuleType | None) -> dict[str, Any]:
    """The numbers of a module by name (the values ``@NAME@`` may take in its C)."""
    if mod is None:
        return {}
    return {k: v for k, v in vars(mod).items() if isinstance(v, (int, float)) and not k.startswith("__")}


def _docs(config_cls: Any) -> dict[str, tuple[str, str]]:
    try:
        return {i.name: (i.unit, i.doc) for i in fields_of(config_cls)}
    except Exception:  # a user's Config that is not a param dataclass: no docs, nothing else lost
        return {}


def unit_for(kind: str, cls: Any, name: str, config: Any, params: Any, initial_state: Any, key: str) -> Unit:
    """The :class:`Unit` of a law (``kind`` "law") or an estimator; ConfigError saying how to add C if it has none."""
    path = template_path(cls, name)
    what = "law" if kind == "law" else "estimator"
    if not path.is_file():
        raise ConfigError(key, f"{what} {name!r} ({cls.__module__}:{cls.__qualname__}) has no C: add {path.name} "
                          f"beside {Path(str(_module(cls).__file__)).name}, or register its file with "
                          f"ehservo.extend.C_TEMPLATES.add({name!r}, path) ({HOW})")
    ident = ident_of(name)
    member = ident if kind == "law" else "est"
    ctype = ident if kind == "law" else f"est_{ident}"
    text = fill(path.read_text(encoding="utf-8"), module_tokens(_module(cls)), str(path))
    if "UNIT_step" not in text:
        raise ConfigError(key, f"{path}: defines no UNIT_step ({HOW})")
    pf, extra = param_fields(params, key, _docs(getattr(cls, "Config", None)))
    import numpy as np

    st = np.asarray(initial_state, float).ravel()
    state = (CField("state", st if st.size else np.zeros(1), doc=f"the {what}'s state (its Python state array)"),
             *extra)
    signals = tuple((s.name, s.unit, s.doc) for s in cls.signals)
    for s, _, _ in signals:
        check_ident(s, f"signal of {what} {name!r}", key)
    checks = tuple((c, msg) for c, msg in _CHECK.findall(text))
    notes: tuple[str, ...] = ()
    system, sha = getattr(config, "system_name", ""), getattr(config, "system_sha256", "")
    if system or sha:  # which fuzzy system the tables are (a .fis file the reader may look for)
        notes = (f"{name}: fuzzy system {system!r}" + (f" (SHA-256 {sha})" if sha else ""),)
    return Unit(kind, name, member, ctype, cls, path, text, pf, state, signals, checks, notes)


# --------------------------------------------------------------------------- support blocks
@dataclasses.dataclass(frozen=True)
class Support:
    """A ``.h`` of shared ``static inline ehs_*`` functions."""

    path: Path
    text: str
    provides: frozenset[str]
    calls: frozenset[str]


def _support(path: Path, tokens: Mapping[str, Any]) -> Support:
    text = fill(path.read_text(encoding="utf-8"), tokens, str(path))
    provides = frozenset(_PROVIDES.findall(text))
    return Support(path, text, provides, frozenset(_CALL.findall(text)) - provides)


def package_tokens() -> dict[str, Any]:
    """The numbers the package's support blocks use (fuzzy codes, tolerances, the b floor)."""
    from ehservo.fuzzy import inference, membership
    from ehservo.plant import design

    tokens: dict[str, Any] = {f"KIND_{n}": -1 for n in ("GAUSSIAN2", "BELL", "SIGMOID", "ZSHAPE", "SSHAPE")}
    tokens |= module_tokens(membership) | module_tokens(inference)
    tokens["B_FLOOR"] = design.B_FLOOR_FRACTION
    tokens["SIXTH"] = 1.0 / 6.0
    return tokens


def supports_for(units: Iterable[Unit], extra_text: str) -> list[Support]:
    """The support blocks the units' C (and ``extra_text``) calls, dependencies first."""
    pool: list[Support] = []
    tokens = package_tokens()
    dirs = [SUPPORT_DIR]
    for u in units:
        if u.path.parent not in dirs:
            dirs.append(u.path.parent)
    for d in dirs:
        for h in sorted(d.glob("*.h")):
            mod = sys.modules.get(_module_name_near(h)) if d != SUPPORT_DIR else None
            pool.append(_support(h, tokens if d == SUPPORT_DIR else module_tokens(mod)))
    by_fn: dict[str, Support] = {}
    for s in pool:
        for fn in s.provides:
            by_fn.setdefault(fn, s)
    order: list[Support] = []

    def need(fn: str, chain: tuple[str, ...]) -> None:
        s = by_fn.get(fn)
        if s is None:
            raise ConfigError("export", f"{chain[-1]} calls {fn}(), which no C support block defines ({HOW})")
        if s in order:
            return
        for other in sorted(s.calls):
            if other not in s.provides and by_fn.get(other) is not s:
                need(other, (*chain, s.path.name))
        if s not in order:
            order.append(s)

    for u in units:
        for fn in sorted(set(_CALL.findall(u.text))):
            need(fn, (u.path.name,))
    for fn in sorted(set(_CALL.findall(extra_text))):
        need(fn, ("the assembled step",))
    return order


def _module_name_near(h: Path) -> str:
    """The importable module name of the .py beside ``h`` with its stem (for its @NAME@ tokens), or ''."""
    py = h.with_suffix(".py").resolve()
    for name, mod in list(sys.modules.items()):
        f = getattr(mod, "__file__", None)
        if f and Path(f).resolve() == py:
            return name
    return ""
