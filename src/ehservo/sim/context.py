"""The facts about a run that its analysis needs besides the signals: limits, boundary layer, x0, Ts, loop.

Metrics and diagnostics are pure functions of a :class:`~ehservo.sim.result.Result` and a
:class:`RunContext`. The scenario builds it (``Scenario.context()``: the plant model's
limits, the controller's own answer to "what is my boundary layer"), so generic analysis
code never imports a specific plant or controller. It lives beside the result, in the
simulation layer, because both the scenario (which builds it) and the analysis (which
reads it) sit above.
"""

from __future__ import annotations

import dataclasses

from ehservo.plant.parameters import OperatingLimits

__all__ = ["OperatingLimits", "RunContext"]


@dataclasses.dataclass(frozen=True)
class RunContext:
    """Scenario facts an analysis of one run may use.

    Attributes
    ----------
    limits:
        The simulated plant's :class:`OperatingLimits`.
    boundary_layer:
        Thickness φ [m/s²] of the controller's boundary layer on the sliding variable ``S``,
        or None when no law of the controller has one.
    x0:
        Initial piston position [m] (the plant starts at rest there).
    Ts:
        Controller sample time [s].
    closed_loop:
        Whether a law of the controller reads the plant's measurements. An open-loop run
        (a chirp, an identification input) tracks nothing: the metrics and diagnostics of
        tracking (e1, steady state, overshoot, recovery, limit cycle at rest, the reference
        checks) do not apply to it.
    """

    limits: OperatingLimits
    boundary_layer: float | None
    x0: float
    Ts: float
    closed_loop: bool = True
