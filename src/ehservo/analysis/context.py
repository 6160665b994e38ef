"""What an analysis needs to know about a run besides its signals: :class:`RunContext`, :class:`OperatingLimits`.

Both are declared below the analysis (``RunContext`` in :mod:`ehservo.sim.context`, built by
``Scenario.context()``; ``OperatingLimits`` by the plant) and named here too, where analysis
code and user metrics read them.
"""

from __future__ import annotations

from ehservo.plant.parameters import OperatingLimits
from ehservo.sim.context import RunContext

__all__ = ["OperatingLimits", "RunContext"]
