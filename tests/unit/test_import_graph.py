"""The import structure of ``src/ehservo``: no cycles, and lower layers never import upper ones.

Only module-level imports count (imports inside functions are deliberate, lazy, and
cannot form an import-time cycle); ``if TYPE_CHECKING:`` blocks are skipped.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "ehservo"

#: package -> packages it must not import at module level (the layers, bottom to top:
#: config/errors -> plant, fuzzy, inputs -> control -> sim -> scenario -> analysis -> study, figures -> cli)
FORBIDDEN = {
    "ehservo.config": ("ehservo.plant", "ehservo.control", "ehservo.sim", "ehservo.scenario", "ehservo.study",
                       "ehservo.cli", "ehservo.figures"),
    "ehservo.plant": ("ehservo.control", "ehservo.sim", "ehservo.scenario", "ehservo.study", "ehservo.cli",
                      "ehservo.figures"),
    "ehservo.control": ("ehservo.sim", "ehservo.scenario", "ehservo.study", "ehservo.cli", "ehservo.figures"),
    "ehservo.sim": ("ehservo.scenario", "ehservo.study", "ehservo.cli", "ehservo.figures"),
    "ehservo.scenario": ("ehservo.study", "ehservo.cli", "ehservo.figures"),
    "ehservo.study": ("ehservo.cli",),
    "ehservo.fuzzy": ("ehservo.sim", "ehservo.scenario", "ehservo.study", "ehservo.cli"),
    "ehservo.dashboard": ("ehservo.cli",),
}
#: simulation code never imports a plotting library at module level
NO_MATPLOTLIB = ("ehservo.config", "ehservo.plant", "ehservo.control", "ehservo.sim", "ehservo.scenario",
                 "ehservo.study", "ehservo.analysis")


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _top_level_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    pkg = _module_name(path) if path.name == "__init__.py" else _module_name(path).rsplit(".", 1)[0]

    def visit(nodes: list[ast.stmt]) -> None:
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                    mod = f"{base}.{node.module}" if node.module else base
                else:
                    mod = node.module or ""
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names)
            elif isinstance(node, (ast.If, ast.Try)):
                visit(node.body)
                visit(getattr(node, "orelse", []))
                for h in getattr(node, "handlers", []):
                    visit(h.body)

    visit(tree.body)
    return out


def _graph() -> nx.DiGraph:
    modules = {_module_name(p): p for p in SRC.rglob("*.py")}
    g = nx.DiGraph()
    for name, path in modules.items():
        g.add_node(name)
        for imp in _top_level_imports(path):
            if imp in modules and imp != name:
                g.add_edge(name, imp)
    return g


def test_no_import_cycles() -> None:
    g = _graph()
    cycles = [sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1]
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_layers(package: str) -> None:
    g = _graph()
    bad = [
        (a, b)
        for a, b in g.edges
        if (a == package or a.startswith(package + "."))
        and any(b == f or b.startswith(f + ".") for f in FORBIDDEN[package])
    ]
    assert not bad, f"{package} imports an upper layer: {bad}"


def test_simulation_code_does_not_import_matplotlib() -> None:
    bad = []
    for path in SRC.rglob("*.py"):
        name = _module_name(path)
        if any(name == p or name.startswith(p + ".") for p in NO_MATPLOTLIB):
            if any(i.split(".")[0] == "matplotlib" for i in _top_level_imports(path)):
                bad.append(name)
    assert not bad, f"import matplotlib at module level: {bad}"


def test_only_the_cli_imports_the_dashboard() -> None:
    """The dashboard is a top layer beside the CLI (it needs the optional dash): nothing below imports it."""
    g = _graph()
    bad = [(a, b) for a, b in g.edges if b.startswith("ehservo.dashboard")
           and not a.startswith(("ehservo.dashboard", "ehservo.cli"))]
    assert not bad, f"a lower layer imports the dashboard: {bad}"
