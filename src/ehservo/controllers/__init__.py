"""Controllers: sliding-mode (paper eqs. 10-20), incremental fuzzy PI (section 5), their sum (21), PID, open loop.

Configure with :meth:`ControllerSpec.from_config` (``controller.type`` and gains), run in
the engine, or step from Python with :class:`CompiledController`; check any controller
with :func:`check_controller`.
"""

from ehservo.controllers.base import Controller
from ehservo.controllers.compiled import CompiledController
from ehservo.controllers.composite import CONTROLLER_TYPES, ControllerSpec
from ehservo.controllers.conformance import ConformanceError, assert_conforms, check_builtin, check_controller
from ehservo.controllers.fuzzy_pi import FuzzyPIConfig
from ehservo.controllers.measurement import MeasurementConfig
from ehservo.controllers.open_loop import OpenLoopConfig
from ehservo.controllers.pid import PIDConfig
from ehservo.controllers.smc import SMCConfig

__all__ = [
    "CONTROLLER_TYPES",
    "CompiledController",
    "ConformanceError",
    "Controller",
    "ControllerSpec",
    "FuzzyPIConfig",
    "MeasurementConfig",
    "OpenLoopConfig",
    "PIDConfig",
    "SMCConfig",
    "assert_conforms",
    "check_builtin",
    "check_controller",
]
