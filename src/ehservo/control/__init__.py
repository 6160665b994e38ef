"""Controllers: control laws (one module each), the sensor stage and composites of laws.

Built-in laws (``ehservo laws`` lists them with their signals and keys): ``smc`` (paper
eqs. 10-20), ``fuzzy-pi`` (section 5), ``pid``, ``open-loop``, ``stsmc`` (super-twisting),
``smc-variable-layer``, ``smc-integral``, ``smc-fuzzy-pd``, ``smc-fuzzy-tuning``, ``arc``
(adaptive robust) and ``adrc``. Add one with a :class:`Law` subclass in one file outside the
package, importing :mod:`ehservo.extend` (``docs/architecture.md``, "Add a control law").
"""

from ehservo.control.base import LAWS, CompileContext, Law, Meas, law_class, signal_slots
from ehservo.control.composite import COMPOSITES, ControllerSpec

__all__ = ["COMPOSITES", "LAWS", "CompileContext", "ControllerSpec", "Law", "Meas", "law_class", "signal_slots"]
