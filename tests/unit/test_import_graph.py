"""The import structure of ``src/ehservo``: no import cycles at any level, and no layer imports one above it.

Every import statement counts, wherever it stands: at module level, inside a function or a
method (a lazy import still makes the two modules depend on each other, and is a cycle the
day someone moves it to the top), and under ``if TYPE_CHECKING:`` (an annotation names the
other layer's type). ``from P import m`` where ``P.m`` is a module is an edge to ``P.m`` (the
package ``P`` itself is imported for any of its modules either way); ``from P import name``
of anything else is an edge to ``P``.

Every module of the package must sit in one of :data:`LAYERS`: a new package has to be placed
there, so the layer test covers it from its first commit.

What is not fixed yet is listed in :data:`ALLOWED_CYCLES` and :data:`ALLOWED_UPWARD`, each
entry with who removes it (issue 21, item 5). The lists only shrink: a new cycle or upward
import fails, and so does an entry that no longer occurs (delete it when you fix it).
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import networkx as nx
import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "ehservo"

#: The layers, bottom to top; a module may import its own layer and the layers below, never one above.
#: An entry is a package (with everything in it) or a module; the root ``ehservo`` is only its
#: ``__init__`` (the version, and lazy entry points named by string), not the whole package.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("ehservo", "ehservo.errors", "ehservo._signals", "ehservo.display"),
    ("ehservo.cache",),  # where compiled code is cached and what its keys cover
    ("ehservo._jit",),  # how equations are compiled (uses the cache)
    ("ehservo.config",),
    ("ehservo.outputs", "ehservo.plant", "ehservo.fuzzy"),
    ("ehservo.inputs", "ehservo.estimators"),  # references and disturbances; the estimators' protocol
    ("ehservo.sensing",),  # the measurement chain: channels of the estimators
    ("ehservo.control",),  # laws, the sensor stage (sensing + estimator)
    ("ehservo.sim",),
    ("ehservo.scenario",),
    ("ehservo.analysis",),
    ("ehservo.study",),
    ("ehservo.figures", "ehservo.export"),
    ("ehservo.dashboard",),
    ("ehservo.cli",),
    ("ehservo.extend", "ehservo.__main__"),  # the public extension API re-exports every layer
)

#: Import cycles not removed yet: each found cycle must lie inside one of these (module sets).
ALLOWED_CYCLES: dict[frozenset[str], str] = {}

#: Imports of a higher layer not removed yet: (importer, imported) -> who removes it.
ALLOWED_UPWARD: dict[tuple[str, str], str] = {}

#: Who may import matplotlib (at any level): the figures, the commands that draw, and the fuzzy
#: package's own plots of membership functions.
MATPLOTLIB_OK = ("ehservo.figures", "ehservo.cli", "ehservo.fuzzy.plotting")


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _imports(path: Path) -> set[str]:
    """Every module or package ``path`` imports, at every level (functions, TYPE_CHECKING included)."""
    modules = _modules()
    name = _module_name(path)
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            submodules = {f"{mod}.{a.name}" for a in node.names} & modules.keys()
            out |= submodules
            if len(submodules) < len(node.names):  # a name defined in ``mod`` itself
                out.add(mod)
    return out


@cache
def _graph() -> nx.DiGraph:
    modules = _modules()
    g = nx.DiGraph()
    for name, path in modules.items():
        g.add_node(name)
        for imp in _imports(path):
            if imp in modules and imp != name:
                g.add_edge(name, imp)
    return g


def _layer(module: str) -> int | None:
    """The index in :data:`LAYERS` of the longest entry that is ``module`` or a package above it (None: unplaced)."""
    parts = module.split(".")
    for n in range(len(parts), 1 if len(parts) > 1 else 0, -1):  # the root entry is the root module only
        prefix = ".".join(parts[:n])
        for i, layer in enumerate(LAYERS):
            if prefix in layer:
                return i
    return None


def _cycles() -> list[frozenset[str]]:
    return [frozenset(c) for c in nx.strongly_connected_components(_graph()) if len(c) > 1]


def _upward() -> list[tuple[str, str]]:
    up = []
    for a, b in _graph().edges:
        la, lb = _layer(a), _layer(b)
        if la is not None and lb is not None and lb > la:
            up.append((a, b))
    return sorted(up)


def test_the_graph_sees_function_level_and_type_checking_imports() -> None:
    """The reader itself: a lazy import and an annotation-only import are edges."""
    g = _graph()
    assert ("ehservo.cli.cache", "ehservo.cache.inventory") in g.edges  # inside run()
    assert ("ehservo.export.c_text", "ehservo.export.c_export") in g.edges  # under TYPE_CHECKING
    assert ("ehservo.cli.sweep", "ehservo.figures.study") in g.edges  # inside a helper, not ``ehservo.figures``


def test_every_module_is_in_a_layer() -> None:
    unplaced = [m for m in _modules() if _layer(m) is None]
    assert not unplaced, f"modules in no layer of LAYERS (add their package): {unplaced}"


def test_no_new_import_cycles() -> None:
    new = [sorted(c) for c in _cycles() if not any(c <= allowed for allowed in ALLOWED_CYCLES)]
    assert not new, f"import cycles (at any level: module, function, TYPE_CHECKING): {new}"


def test_no_new_upward_imports() -> None:
    new = [(a, b) for a, b in _upward() if (a, b) not in ALLOWED_UPWARD]
    assert not new, "imports of a higher layer (see LAYERS): " + ", ".join(f"{a} -> {b}" for a, b in new)


@pytest.mark.parametrize("kind", ["cycles", "upward"])
def test_the_allow_lists_only_hold_what_is_still_there(kind: str) -> None:
    """An entry fixed is deleted from its list, so the lists shrink to empty."""
    if kind == "cycles":
        found = _cycles()
        stale = [sorted(a) for a in ALLOWED_CYCLES if not any(c <= a and len(c) > 1 for c in found)]
    else:
        up = set(_upward())
        stale = [list(e) for e in ALLOWED_UPWARD if e not in up]
    assert not stale, f"fixed, remove from the allow-list: {stale}"


def test_matplotlib_only_where_figures_are_drawn() -> None:
    bad = []
    for name, path in _modules().items():
        if any(name == p or name.startswith(p + ".") for p in MATPLOTLIB_OK):
            continue
        if any(i.split(".")[0] == "matplotlib" for i in _imports(path)):
            bad.append(name)
    assert not bad, f"import matplotlib (at any level) outside {MATPLOTLIB_OK}: {bad}"


def test_only_the_cli_imports_the_dashboard() -> None:
    """The dashboard is a top layer beside the CLI (it needs the optional dash): nothing below imports it."""
    bad = [(a, b) for a, b in _graph().edges if b.startswith("ehservo.dashboard")
           and not a.startswith(("ehservo.dashboard", "ehservo.cli"))]
    assert not bad, f"a lower layer imports the dashboard: {bad}"
