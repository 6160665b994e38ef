"""A configured built-in controller as a Python object (the :class:`Controller` protocol).

:class:`CompiledController` runs exactly the compiled ``controller_step`` the engine's
hot loop runs, one sample at a time, so Python code, the conformance check and the
scipy reference path exercise the same law as the fast engine.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ehservo.controllers.base import CTRL_SIGNALS, N_CTRL_SIGNALS, initial_controller_state
from ehservo.controllers.composite import ControllerSpec, controller_step
from ehservo.controllers.open_loop import OpenLoopConfig
from ehservo.params import PlantParams


class CompiledController:
    """A built-in controller with explicit state.

    Parameters
    ----------
    spec:
        The configuration (type, gains, sensor options).
    design:
        Plant parameters the controller is designed on (default: the paper's set).
    fuzzy_system:
        A :class:`~ehservo.fuzzy.MamdaniSystem` replacing the paper's fuzzy PI map.
    n_samples:
        Length of the pre-drawn sensor-noise and open-loop voltage tables (beyond it: no noise,
        the last voltage held).
    """

    def __init__(
        self,
        spec: ControllerSpec,
        design: PlantParams | None = None,
        fuzzy_system: Any = None,
        n_samples: int = 100_000,
    ) -> None:
        from ehservo.fuzzy import paper_fuzzy_pi

        self.spec = spec
        design = design or PlantParams.default()
        self._pd = design.vector()
        self._cv = spec.vector(design)
        self._fz = (fuzzy_system or paper_fuzzy_pi()).compile()
        self._dmat = spec.measurement.differentiator_matrices(spec.sampling.Ts)
        self._noise = spec.measurement.noise_table(n_samples)
        ol = spec.law(OpenLoopConfig)
        # tabulated once (a CSV signal would otherwise be re-read at every sample)
        self._u_open = ol.voltage(np.arange(n_samples) * spec.sampling.Ts) if ol is not None else np.zeros(n_samples)
        self.state = initial_controller_state()
        self._co = np.zeros(N_CTRL_SIGNALS)

    @property
    def Ts(self) -> float:
        return self.spec.sampling.Ts

    def reset(self) -> None:
        self.state = initial_controller_state()
        self._co = np.zeros(N_CTRL_SIGNALS)

    def step(self, k: int, y: np.ndarray, a: float, ref: np.ndarray) -> float:
        u_open = float(self._u_open[k]) if k < self._u_open.size else float(self._u_open[-1])
        noise = float(self._noise[k]) if k < self._noise.size else 0.0
        return float(
            controller_step(
                k, self._cv, self.state, np.asarray(y, float), float(a), np.asarray(ref, float), noise, u_open,
                self._fz, self._pd, self._dmat, self._co,
            )
        )

    def signals(self) -> dict[str, float]:
        names = set(self.spec.signal_names())
        return {n: float(self._co[i]) for i, (n, _) in enumerate(CTRL_SIGNALS) if n in names}
