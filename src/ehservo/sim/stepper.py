"""Step a plant, or a scenario's whole closed loop, from outside the engine's loop.

The engine (:mod:`ehservo.sim.engine`) owns the time loop of a run. A co-simulation master
(an FMU host such as Simulink, OpenModelica or FMPy: docs/fmu.md) owns it instead: it sets
the inputs, asks for a step of length dt, reads the outputs. These steppers give it the
engine's own arithmetic, never a copy of it:

- one integration step is the generated kernel's ``rk_step`` (the scenario's Butcher
  tableau over the plant model's compiled ``derivatives``), followed by the model's
  ``project`` where it has one, exactly as in the kernel's loop;
- the voltage is saturated to ±u_max (the plant's input limit) before it reaches the
  plant, as the loop saturates the controller's sum;
- after every integration step the state is tested against the model's divergence limits
  (a non-finite value fails the test), and a failed test raises :class:`SimulationError`;
- a controller sample (:class:`ClosedLoopStepper`) is the kernel's ``ctrl_step_array``:
  the sensor stage and every law, on the engine's compiled parameters
  (:func:`ehservo.sim.engine.prepare`).

Time is an integer count of integration steps (``ticks``); t = ticks·h is never accumulated.
The inputs (voltage, external force) are held over each call of ``step``.

The integration loop over n steps is compiled with numba when the kernel is (it takes the
kernel's ``rk_step`` as an argument). It is deliberately not cached on disk: numba keys a
function that receives another compiled function by that function's identity in the
process, so a disk cache would gain an entry per process (measured); compiling it costs
~0.3 s once per process.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo._jit import _DISABLED as _JIT_DISABLED
from ehservo.config.time import GRID_RTOL
from ehservo.errors import ConfigError, SimulationError
from ehservo.plant.base import ParameterSet, PlantModel
from ehservo.sim import integrators, kernel
from ehservo.sim.engine import RunSpec, prepare, ticks_per_sample
from ehservo.sim.stability import check_step

if TYPE_CHECKING:
    from ehservo.control.base import Law

__all__ = ["ClosedLoopStepper", "PlantStepper", "steps_in"]

#: the largest number of integration steps one call may take (a 1 h step at h = 1e-8 s is 3.6e11: a typo)
MAX_STEPS_PER_CALL = 10**10


def _loop_projected(rk_step: Any, project: Any, y: Any, u: float, F: float, h: float, n: int, p: Any,
                    lim: np.ndarray) -> tuple[Any, int]:
    # the kernel's inner loop: step, project, one fused range test (NaN fails every comparison)
    for i in range(n):
        y = project(rk_step(y, u, F, h, p), p)
        for q in range(len(y)):
            if not abs(y[q]) <= lim[q]:
                return y, i + 1
    return y, 0


def _loop_free(rk_step: Any, y: Any, u: float, F: float, h: float, n: int, p: Any,
               lim: np.ndarray) -> tuple[Any, int]:
    for i in range(n):
        y = rk_step(y, u, F, h, p)
        for q in range(len(y)):
            if not abs(y[q]) <= lim[q]:
                return y, i + 1
    return y, 0


if _JIT_DISABLED:  # pragma: no cover - debugging aid (EHSERVO_DISABLE_JIT=1)
    _advance_projected, _advance_free = _loop_projected, _loop_free
else:
    import numba

    _advance_projected = numba.njit(nogil=True)(_loop_projected)
    _advance_free = numba.njit(nogil=True)(_loop_free)


def steps_in(dt: float, h: float, key: str = "step size", t: float = 0.0) -> int:
    """n with dt = n·h, or a :class:`ConfigError`.

    ``dt`` [s] is a communication step starting at time ``t`` [s], ``h`` [s] the integration
    step. The tolerance is :data:`~ehservo.config.time.GRID_RTOL` of dt plus the rounding of a
    step computed as a difference of two times near t (a master's t_(k+1) − t_k).
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ConfigError(key, f"must be a positive, finite time step, got {dt!r} s")
    n = round(dt / h)
    if n < 1 or abs(n * h - dt) > GRID_RTOL * dt + 4 * math.ulp(abs(t) + dt):
        raise ConfigError(
            key,
            f"must be an integer multiple of the integration step h = {h:g} s, got {dt:.17g} s "
            f"(dt/h = {dt / h:.6g}); nearest valid: {max(n, 1) * h:g} s",
        )
    if n > MAX_STEPS_PER_CALL:
        raise ConfigError(key, f"{dt:g} s is {n:,} integration steps of {h:g} s; at most {MAX_STEPS_PER_CALL:,}")
    return n


class PlantStepper:
    """A plant model with its parameters, advanced by the engine's integration step.

    Parameters
    ----------
    model, params:
        The plant model and its parameter set (as ``sc.plant_model``, ``sc.plant``).
    h:
        Integration step [s]; checked against the model's modes like ``sim.h``.
    method:
        Integrator (``sim.method``).
    x0:
        Initial piston position [m] (at rest), like ``sim.x0``.
    laws:
        The law classes of the scenario, only to share its generated kernel module (and
        its disk cache) with ``ehservo run``; the laws are not used.
    """

    def __init__(self, model: type[PlantModel], params: ParameterSet, *, h: float, method: str = "rk4",
                 x0: float = 0.0, laws: tuple[type[Law], ...] = ()) -> None:
        tab = integrators.get(method)
        self.model = model
        self.params = params
        self.p = params.vector()
        self.h = float(h)
        self.method = method
        check_step(model, self.p, self.h, tab)
        self.module: ModuleType = kernel.kernel_for(model, laws, tab)
        #: input saturation [V] (the loop's ±u_max)
        self.u_max = float(model.operating_limits(params).u_max)
        self.limits = np.ascontiguousarray(np.asarray(model.divergence_limits(self.p), float))
        self.x0 = float(x0)
        self.state_names = model.state_names()
        self.state_units = tuple(s.unit for s in model.states)
        self.output_names = tuple(s.name for s in model.outputs)
        self.output_units = tuple(s.unit for s in model.outputs)
        self.reset()

    @classmethod
    def from_scenario(cls, sc: RunSpec) -> PlantStepper:
        """The simulated plant of ``sc`` (``plant.*``, ``sim.h``, ``sim.method``, ``sim.x0``)."""
        return cls(sc.plant_model, sc.plant, h=sc.sim.h, method=sc.sim.method, x0=sc.sim.x0,
                   laws=tuple(s.law for s in sc.controller.laws))

    def reset(self) -> None:
        """Back to rest at x0, at t = 0."""
        self._y = tuple(float(v) for v in self.model.initial_state(self.params, self.x0))
        self.ticks = 0
        self.u_applied = 0.0

    @property
    def t(self) -> float:
        """Time [s] since the start (ticks·h)."""
        return self.ticks * self.h

    @property
    def y(self) -> np.ndarray:
        """The state vector (a copy), in the order of ``model.states``."""
        return np.array(self._y, float)

    def saturate(self, u: float) -> float:
        """u [V] clipped to ±u_max, the same expression as the kernel's input saturation."""
        return min(max(float(u), -self.u_max), self.u_max)

    def outputs(self, F_ext: float) -> np.ndarray:
        """The model's outputs (``output_names``: x, v, a, p_L, ...) at the current state and force F_ext [N]."""
        return np.asarray(self.module.output_array(self.y, float(F_ext), self.p), float)

    def step(self, u: float, F_ext: float, n_steps: int) -> None:
        """Advance ``n_steps`` integration steps with u [V] (saturated) and F_ext [N] held.

        Raises :class:`SimulationError` (and keeps the state at the failed step) when the
        state leaves the model's divergence limits.
        """
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        u_sat = self.saturate(u)
        self.u_applied = u_sat
        if n_steps == 0:
            return
        F = float(F_ext)
        if self.model.project is not None:
            y, failed = _advance_projected(self.module.rk_step, self.model.project, self._y, u_sat, F, self.h,
                                           int(n_steps), self.p, self.limits)
        else:
            y, failed = _advance_free(self.module.rk_step, self._y, u_sat, F, self.h, int(n_steps), self.p,
                                      self.limits)
        self._y = tuple(float(v) for v in y)
        self.ticks += int(failed) if failed else int(n_steps)
        if failed:
            raise SimulationError(self.divergence_message())

    def divergence_message(self) -> str:
        """What left its range, and the state (as the engine's message)."""
        y = self.y
        bad = next((j for j in range(y.size) if not abs(y[j]) <= self.limits[j]), 0)
        state = ", ".join(f"{n}={v:.4g} {u}" for n, v, u in zip(self.state_names, y, self.state_units))
        why = ("is not finite" if not np.isfinite(y[bad])
               else f"left its range ±{self.limits[bad]:.3g} {self.state_units[bad]}")
        return f"diverged at t = {self.t:.6g} s: state {self.state_names[bad]} {why}; state: {state}"


class ClosedLoopStepper:
    """A scenario's plant under its sampled controller (sensor stage + laws, zero-order hold).

    Built from :func:`ehservo.sim.engine.prepare`, so the controller is compiled exactly as
    for ``ehservo run``. The controller samples at ticks k·n_sub (t_k = k·Ts), reading the
    plant's outputs with the force of that instant, and its saturated command is held until
    the next sample; a ``step`` may span any whole number of integration steps (fewer or
    more than one sample). The reference is the scenario's, tabulated on the sample grid in
    blocks as the run proceeds (the scenario's whole run per block), plus ``x_ref_offset``
    [m] added to the reference position at each sample.
    """

    def __init__(self, sc: RunSpec) -> None:
        run = prepare(sc)
        self.scenario = sc
        self.plant = PlantStepper.from_scenario(sc)
        self.module = run.module
        self.Ts = sc.controller.Ts
        self.n_sub = ticks_per_sample(self.Ts, sc.sim.h)
        self._sp = run.sensor
        self._sensor_state0 = run.sensor_state.copy()
        self._law_params = run.law_params
        self._law_states0 = tuple(s.copy() for s in run.law_states)
        self._block = run.ref.shape[0]
        self._ref_blocks: dict[int, np.ndarray] = {0: run.ref}
        self.signals = sc.controller.signals()
        self.signal_names = tuple(s.name for s in self.signals)
        self.reset()

    def reset(self) -> None:
        """Back to the start: plant at rest at x0, controller states as compiled, no sample taken."""
        self.plant.reset()
        self._ss = self._sensor_state0.copy()
        self._law_args: list[Any] = []
        for P, S in zip(self._law_params, self._law_states0):
            self._law_args += [P, S.copy()]
        self.sig = np.zeros(len(self.signals))
        self.u_prev = 0.0
        self.u = 0.0
        self.k_last = -1
        self.ref_row = np.zeros(self._ref_blocks[0].shape[1])

    @property
    def ticks(self) -> int:
        return self.plant.ticks

    @property
    def t(self) -> float:
        return self.plant.t

    def reference(self, k: int) -> np.ndarray:
        """The scenario's reference row (x_d, v_d, a_d, j_d) at sample k (a copy)."""
        b, j = divmod(k, self._block)
        block = self._ref_blocks.get(b)
        if block is None:
            t = np.arange(b * self._block, (b + 1) * self._block) * self.Ts
            block = np.ascontiguousarray(np.asarray(self.scenario.reference.evaluate(t), float).T)
            if not np.all(np.isfinite(block)):
                raise SimulationError(f"the reference is not finite between t = {t[0]:g} s and {t[-1]:g} s")
            self._ref_blocks = {b: block, 0: self._ref_blocks[0]}
        return block[j].copy()

    def _sample(self, F_ext: float, x_ref_offset: float) -> None:
        k = self.plant.ticks // self.n_sub
        ref = self.reference(k)
        ref[0] += x_ref_offset
        o = self.plant.outputs(F_ext)
        u_cmd = float(self.module.ctrl_step_array(k, o, ref, self.u_prev, self.u, self._sp, self._ss, self.sig,
                                                  *self._law_args))
        self.u_prev = u_cmd
        self.u = float(self.module.actuate(self._sp, self._ss, u_cmd, self.plant.u_max))
        self.ref_row = ref
        self.k_last = k

    def step(self, F_ext: float, n_steps: int, x_ref_offset: float = 0.0) -> None:
        """Advance ``n_steps`` integration steps with F_ext [N] held, sampling the controller on its grid."""
        remaining = int(n_steps)
        while remaining > 0:
            phase = self.plant.ticks % self.n_sub
            if phase == 0 and self.k_last != self.plant.ticks // self.n_sub:
                self._sample(F_ext, x_ref_offset)
            n = min(remaining, self.n_sub - phase)
            self.plant.step(self.u, F_ext, n)
            remaining -= n
