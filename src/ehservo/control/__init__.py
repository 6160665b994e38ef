"""Controllers: control laws (one module each), the sensor stage and composites of laws.

Built-in laws: ``smc`` (paper eqs. 10-20), ``fuzzy-pi`` (section 5), ``pid``,
``open-loop``; add one with a :class:`Law` subclass in one file (``docs/architecture.md``).
"""

from ehservo.control.base import LAWS, CompileContext, Law, Meas, law_class
from ehservo.control.composite import COMPOSITES, ControllerSpec

__all__ = ["COMPOSITES", "LAWS", "CompileContext", "ControllerSpec", "Law", "Meas", "law_class"]
