"""State estimators: from the measured channels of the rig to the states the laws use.

One module per estimator, registered in :data:`~ehservo.estimators.base.ESTIMATORS`
(``controller.estimator.type``): ``direct`` (the measured channels as they are),
``pressure`` (acceleration from the load pressure), ``differentiator`` (a linear
triple-pole filter of position), ``levant`` (Levant's robust exact differentiator),
``kalman`` (on the design model 5), ``eso`` (an extended state observer). See
``docs/estimators.md``.
"""

from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext

__all__ = ["ESTIMATORS", "Channels", "Estimate", "Estimator", "EstimatorContext"]
