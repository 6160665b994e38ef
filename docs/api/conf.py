"""Sphinx configuration of the ehservo API reference (built from the docstrings).

Build: ``python -m sphinx -b html docs/api docs/api/_build`` (CI: with ``-W --keep-going``,
``tests/integration/test_api_docs.py``). Each object is documented once, in the module that
defines it; a name re-exported elsewhere (``ehservo.extend``, ``ehservo.control``,
``ehservo.inputs.reference``, ...) links to that definition (see ``_resolve_reexport``).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import shutil
import sys
from pathlib import Path
from typing import Any, ClassVar

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx import addnodes
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[1] / "src"
if (SRC / "ehservo").is_dir():  # document this checkout, not an installed copy
    sys.path.insert(0, str(SRC))
# autosummary's pages are regenerated on every build: a stale page of a module that no longer
# exists would be a document in no toctree
shutil.rmtree(HERE / "generated", ignore_errors=True)

import ehservo  # noqa: E402

project = "ehservo"
author = "ehservo contributors"
release = version = ehservo.__version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.autosummary"]
templates_path = ["_templates"]
exclude_patterns = ["_build"]
html_theme = "alabaster"

# Unresolved references (numpy, typing, ...: no intersphinx, the build runs offline) are plain text.
nitpicky = False

autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {
    "members": True,
    "undoc-members": False,
    "show-inheritance": True,
    # document a module's own objects only: re-exports listed in ``__all__`` are documented
    # where they are defined (one target per object)
    "ignore-module-all": True,
    "member-order": "bysource",
}
autodoc_typehints = "description"
# annotations fill in the types of the documented parameters (and the return), not a second list
autodoc_typehints_description_target = "documented_params"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True

# Optional dependencies: mocked only when absent, so the reference builds without them.
_OPTIONAL = ("dash", "plotly", "pythonfmu", "fmpy", "dask", "distributed", "pyarrow", "pandas", "control")
autodoc_mock_imports = [m for m in _OPTIONAL if importlib.util.find_spec(m) is None]

napoleon_numpy_docstring = True
napoleon_google_docstring = False
# "Attributes" sections as :ivar: fields of the class, not a second target beside autodoc's
# description of the (dataclass) field
napoleon_use_ivar = True


# --------------------------------------------------------------------------------------
# re-exports: a name imported into a module links to the object's definition
# --------------------------------------------------------------------------------------
def _source(modname: str) -> ast.Module | None:
    spec = importlib.util.find_spec(modname)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return None
    return ast.parse(Path(spec.origin).read_text(encoding="utf-8"))


def definition(modname: str, name: str, _depth: int = 0) -> str | None:
    """Where ``modname.name`` is defined (``module.qualname``), following re-exports."""
    try:
        module = importlib.import_module(modname)
    except ImportError:
        return None
    if not hasattr(module, name) or _depth > 10:
        return None
    obj = getattr(module, name)
    if inspect.ismodule(obj):
        return obj.__name__
    target = getattr(obj, "py_func", obj)  # numba dispatchers
    if inspect.isclass(target) or inspect.isfunction(target):
        home = getattr(target, "__module__", None)
        if home and (home == "ehservo" or home.startswith("ehservo.")):
            return f"{home}.{target.__qualname__}"
        # an alias of a foreign object (``PlantVector = Any``): where the alias is assigned
    tree = _source(modname)
    if tree is None:
        return None
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                if (alias.asname or alias.name) == name:
                    return definition(node.module, alias.name, _depth + 1)
    return f"{modname}.{name}"


def _resolve_reexport(app, env, node, contnode):  # type: ignore[no-untyped-def]
    """``missing-reference``: ``pkg.Name`` (or ``Name`` seen from a module that imports it)
    resolves to the object's definition."""
    if node.get("refdomain") != "py":
        return None
    if "ehservo_reexport" in node:
        # a row of a re-export table must link: its definition is not documented (no docstring)
        logger.warning("%s: its definition %s is not documented", node["ehservo_reexport"], node["reftarget"],
                       location=node, type="ehservo", subtype="reexport")
        return None
    target = node["reftarget"].lstrip("~.")
    candidates = []
    if "." in target:
        modname, _, name = target.rpartition(".")
        candidates.append((modname, name))
    current = node.get("py:module")
    if current and "." not in target:
        candidates.append((current, target))
    domain = env.get_domain("py")
    for modname, name in candidates:
        if not (modname == "ehservo" or modname.startswith("ehservo.")):
            continue
        where = definition(modname, name)
        if where is None or where == f"{modname}.{name}":
            continue
        if where in domain.objects or where in domain.modules:
            node["reftarget"] = where
            node["refspecific"] = False
            return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], where, node, contnode)
    return None


def _summary(modname: str, name: str, where: str) -> str:
    """First line of the docstring of the object ``where`` names (data: its ``#:`` comment)."""
    from sphinx.pycode import ModuleAnalyzer

    obj = getattr(importlib.import_module(modname), name)
    doc = None
    if inspect.ismodule(obj) or inspect.isclass(obj) or callable(obj):
        doc = inspect.getdoc(getattr(obj, "py_func", obj))
    else:
        home, _, attr = where.rpartition(".")
        try:
            analyzer = ModuleAnalyzer.for_module(home)
            doc = "\n".join(analyzer.find_attr_docs().get(("", attr), []))
        except Exception:  # a summary is optional
            doc = None
    line = (doc or "").strip().split("\n\n")[0].replace("\n", " ")
    return line


class ReExports(SphinxDirective):
    """``.. reexports:: module``: a table of the names the module re-exports, each linked to
    its definition (no second target). A name defined in a private module (``_jit``) is
    documented here, under the re-exporting module's name."""

    required_arguments = 1
    option_spec: ClassVar[dict[str, Any]] = {"names": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        modname = self.arguments[0]
        module = importlib.import_module(modname)
        names = self.options.get("names", "").split() or list(module.__all__)
        rows, private, linked = [], [], {}
        for name in names:
            where = definition(modname, name)
            if where is None:
                raise self.error(f"{modname}.{name}: definition not found")
            if any(part.startswith("_") for part in where.split(".")):
                private.append(name)
                where = f"{modname}.{name}"
            linked[where] = f"{modname}.{name}"
            home = where.rpartition(".")[0] if not inspect.ismodule(getattr(module, name)) else where
            summary = _summary(modname, name, where)
            rows.append(f"   * - :py:obj:`{name} <{where}>`\n     - :py:mod:`{home}`\n     - {summary}")
        text = [".. list-table::", "   :header-rows: 1", "   :widths: 20 30 50", "",
                "   * - name", "     - defined in", "     - summary"]
        text += rows
        for name in private:
            text += ["", f".. autofunction:: {modname}.{name}"]
        container = nodes.container()
        lines = "\n".join(text).splitlines()
        self.state.nested_parse(StringList(lines, source=f"<reexports {modname}>"), self.content_offset, container)
        for ref in container.findall(addnodes.pending_xref):
            if ref["reftarget"] in linked:
                ref["ehservo_reexport"] = linked[ref["reftarget"]]
        return list(container.children)


class CommandHelp(SphinxDirective):
    """``.. command-help::``: the ``--help`` text of ``ehservo`` and of each of its commands."""

    def run(self) -> list[nodes.Node]:
        import argparse
        import os

        from ehservo.cli import build_parser

        saved = {k: os.environ.get(k) for k in ("COLUMNS", "NO_COLOR")}
        os.environ.update(COLUMNS="100", NO_COLOR="1")
        try:
            parser = build_parser()
            parser.prog = "ehservo"
            out: list[nodes.Node] = [nodes.literal_block(text=parser.format_help())]
            # argparse has no public way to list the subcommands' parsers
            sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
            for name, command in sorted(sub.choices.items()):
                section = nodes.section(ids=[nodes.make_id(f"command-{name}")])
                section += nodes.title(text=f"ehservo {name}")
                section += nodes.literal_block(text=command.format_help())
                out.append(section)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        return out


def _napoleon_not_on_data(app: Any) -> None:
    """Napoleon reads the first line of a data or attribute docstring as ``type: text``; in
    ehservo those (``#:`` comments) are prose ("columns of a channel's row: present, ..."), their
    types come from the annotations. Napoleon keeps converting every other docstring."""
    from sphinx.ext.napoleon import _process_docstring

    listeners = app.events.listeners["autodoc-process-docstring"]
    for listener in list(listeners):
        if listener.handler is _process_docstring:
            app.disconnect(listener.id)

    def process(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
        if what not in ("data", "attribute"):
            _process_docstring(app, what, name, obj, options, lines)
        # "v_peak, a_peak, j_peak:" in an Attributes section: one :ivar: field whose name has no
        # spaces (Sphinx would read "v_peak, a_peak," as the type of "j_peak")
        for i, line in enumerate(lines):
            if line.startswith(":ivar ") and ", " in line.split(":", 2)[1]:
                head, _, rest = line[1:].partition(":")
                lines[i] = ":" + head.replace(", ", ",") + ":" + rest

    app.connect("autodoc-process-docstring", process)


def setup(app: Any) -> None:
    _napoleon_not_on_data(app)
    app.connect("missing-reference", _resolve_reexport)
    app.add_directive("reexports", ReExports)
    app.add_directive("command-help", CommandHelp)
