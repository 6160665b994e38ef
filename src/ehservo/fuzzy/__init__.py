"""Mamdani fuzzy inference with exact, resolution-free defuzzification, and Sugeno systems.

Build a system from :class:`LinguisticVariable` objects holding membership functions
(:class:`Triangle`, :class:`Trapezoid`, :class:`LeftShoulder`, :class:`RightShoulder`;
for inputs only also :class:`Gaussian`, :class:`Gaussian2`, :class:`Bell`, :class:`Sigmoid`,
:class:`ZShape`, :class:`SShape`, :class:`PiShape`, :class:`Singleton`) and :class:`Rule`
objects (or a :class:`RuleTable`), then call it::

    sys_ = paper_fuzzy_pi()
    sys_(0.2, -0.1)                # scalar
    sys_.evaluate(E_grid, CE_grid) # vectorised
    fz = sys_.compile()            # arrays for compiled code:
    infer2(fz, 0.2, -0.1)          # callable from other @jit functions

Rules may negate terms (``NOT T``: ``1 − μ``) and be OR-connected. :class:`SugenoSystem`
(order 0 and 1, weighted average or sum; :mod:`ehservo.fuzzy.sugeno`) compiles to the same
arrays and runs through the same kernels. See :mod:`ehservo.fuzzy.inference` for the
algorithm and its conventions. Files:
:func:`read_fis` / :func:`write_fis` (MATLAB ``.fis``), :func:`read_toml` / :func:`dumps`
(ehservo's TOML form), :func:`load_system` (``"paper"`` or either file); lookup tables:
:func:`lookup_table`, :func:`interp2` (:mod:`ehservo.fuzzy.lookup`). docs/fuzzy.md.
"""

from __future__ import annotations

from ehservo.fuzzy.fis import parse_fis, read_fis, write_fis
from ehservo.fuzzy.inference import CompiledMamdani, fresh_workspace, infer, infer2, tables
from ehservo.fuzzy.lookup import LookupTable, Scalings, interp2, interpolation_error, lookup_table
from ehservo.fuzzy.membership import (
    Bell,
    Gaussian,
    Gaussian2,
    LeftShoulder,
    MembershipFunction,
    PiShape,
    RightShoulder,
    Sigmoid,
    Singleton,
    SShape,
    Trapezoid,
    Triangle,
    ZShape,
)
from ehservo.fuzzy.named import NamedSystem, dumps
from ehservo.fuzzy.paper import N_DU, N_E1, N_E2, fuzzy_table, paper_fuzzy_pi, write_fuzzy_table
from ehservo.fuzzy.plotting import plot_membership, plot_surface
from ehservo.fuzzy.rules import Rule, RuleTable, from_table
from ehservo.fuzzy.sugeno import SugenoOutput, SugenoSystem
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.toml_form import load_system, paper_system, read_toml
from ehservo.fuzzy.variables import LinguisticVariable

__all__ = [
    "N_DU",
    "N_E1",
    "N_E2",
    "Bell",
    "CompiledMamdani",
    "Gaussian",
    "Gaussian2",
    "LeftShoulder",
    "LinguisticVariable",
    "LookupTable",
    "MamdaniSystem",
    "MembershipFunction",
    "NamedSystem",
    "PiShape",
    "RightShoulder",
    "Rule",
    "RuleTable",
    "SShape",
    "Scalings",
    "Sigmoid",
    "Singleton",
    "SugenoOutput",
    "SugenoSystem",
    "Trapezoid",
    "Triangle",
    "ZShape",
    "dumps",
    "fresh_workspace",
    "from_table",
    "fuzzy_table",
    "infer",
    "infer2",
    "interp2",
    "interpolation_error",
    "load_system",
    "lookup_table",
    "paper_fuzzy_pi",
    "paper_system",
    "parse_fis",
    "plot_membership",
    "plot_surface",
    "read_fis",
    "read_toml",
    "tables",
    "write_fis",
    "write_fuzzy_table",
]
