"""Mamdani fuzzy inference with exact, resolution-free defuzzification.

Build a system from :class:`LinguisticVariable` objects holding membership functions
(:class:`Triangle`, :class:`Trapezoid`, :class:`LeftShoulder`, :class:`RightShoulder`,
:class:`Gaussian` (inputs only), :class:`Singleton` (inputs only)) and :class:`Rule`
objects (or a :class:`RuleTable`), then call it::

    sys_ = paper_fuzzy_pi()
    sys_(0.2, -0.1)                # scalar
    sys_.evaluate(E_grid, CE_grid) # vectorised
    fz = sys_.compile()            # arrays for compiled code:
    infer2(fz, 0.2, -0.1)          # callable from other @jit functions

See :mod:`ehservo.fuzzy.inference` for the algorithm and its conventions.
"""

from __future__ import annotations

from ehservo.fuzzy.inference import CompiledMamdani, fresh_workspace, infer, infer2, tables
from ehservo.fuzzy.membership import (
    Gaussian,
    LeftShoulder,
    MembershipFunction,
    RightShoulder,
    Singleton,
    Trapezoid,
    Triangle,
)
from ehservo.fuzzy.paper import N_DU, N_E1, N_E2, fuzzy_table, paper_fuzzy_pi, write_fuzzy_table
from ehservo.fuzzy.plotting import plot_membership, plot_surface
from ehservo.fuzzy.rules import Rule, RuleTable, from_table
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.variables import LinguisticVariable

__all__ = [
    "N_DU",
    "N_E1",
    "N_E2",
    "CompiledMamdani",
    "Gaussian",
    "LeftShoulder",
    "LinguisticVariable",
    "MamdaniSystem",
    "MembershipFunction",
    "RightShoulder",
    "Rule",
    "RuleTable",
    "Singleton",
    "Trapezoid",
    "Triangle",
    "fresh_workspace",
    "from_table",
    "fuzzy_table",
    "infer",
    "infer2",
    "paper_fuzzy_pi",
    "plot_membership",
    "plot_surface",
    "tables",
    "write_fuzzy_table",
]
