"""ehservo: simulation and control of electro-hydraulic servo systems.

Reproduces and extends M. Mihajlov, V. Nikolić, D. Antić, "Position control of an
electro-hydraulic servo system using sliding mode control enhanced by fuzzy PI
controller", Facta Universitatis (Mech. Eng.) 1(9), 2002, pp. 1217-1230.

The main entry points are re-exported lazily (importing ``ehservo`` stays cheap):
``ehservo.load_scenario``, ``ehservo.simulate``, ``ehservo.linearize``.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.2.0"

_LAZY = {
    "load_scenario": "ehservo.scenario",
    "simulate": "ehservo.sim.engine",
    "linearize": "ehservo.analysis.linearize",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ehservo' has no attribute {name!r}")


__all__ = ["__version__", "linearize", "load_scenario", "simulate"]
