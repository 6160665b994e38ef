"""ehservo: simulation and control of electro-hydraulic servo systems.

Reproduces and extends M. Mihajlov, V. Nikolić, D. Antić, "Position control of an
electro-hydraulic servo system using sliding mode control enhanced by fuzzy PI
controller", Facta Universitatis (Mech. Eng.) 1(9), 2002, pp. 1217-1230.

The main entry points are re-exported lazily (importing ``ehservo`` stays cheap):
``ehservo.load_scenario``, ``ehservo.simulate``, ``ehservo.linearize``,
``ehservo.summary`` (the report of a run: metrics with units, windows, diagnostics),
``ehservo.plot`` (a scope figure of a run), ``ehservo.load_result`` (a saved run with its
scenario). The package root is the facade above every layer: it names them, the layers
never import it.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.2.0"

_LAZY: dict[str, str | tuple[str, str]] = {
    "load_scenario": "ehservo.scenario",
    "simulate": "ehservo.sim.engine",
    "linearize": "ehservo.analysis.linearize",
    "summary": "ehservo.analysis.report",
    "load_result": "ehservo.scenario",
    "plot": ("ehservo.figures.common", "plot_result"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        where = _LAZY[name]
        module, attr = where if isinstance(where, tuple) else (where, name)
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'ehservo' has no attribute {name!r}")


__all__ = ["__version__", "linearize", "load_result", "load_scenario", "plot", "simulate", "summary"]
