"""A conformance check for controllers (built-in or a user's own), in the spirit of Gymnasium's ``check_env``.

``check_controller(ctrl)`` exercises a :class:`~ehservo.controllers.base.Controller` and
returns a report; ``assert_conforms(ctrl)`` raises :class:`ConformanceError` listing every
failed property. The properties:

- **sample time**: ``Ts`` is a positive finite number;
- **finite**: finite outputs (and signals) for finite inputs, over random states and
  references drawn from a seeded generator, spanning the plant's physical ranges;
- **deterministic**: the same input sequence after ``reset()`` gives bit-identical outputs;
- **reset**: ``reset()`` restores the initial behaviour even after a long, saturating run
  (no state hidden outside what reset clears);
- **sample-time scaling**: a controller whose output depends on Ts (integrators) is
  exercised at its own Ts; the engine check confirms the held output changes only at
  sample instants k·Ts when simulated.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ehservo.controllers.base import Controller
from ehservo.errors import EhservoError


class ConformanceError(EhservoError, AssertionError):
    """A controller violates the protocol; the message lists every failed property."""


@dataclasses.dataclass(frozen=True)
class ConformanceReport:
    """Outcome per property: name → (passed, detail)."""

    checks: dict[str, tuple[bool, str]]

    @property
    def passed(self) -> bool:
        return all(ok for ok, _ in self.checks.values())

    def failures(self) -> list[str]:
        return [f"{name}: {detail}" for name, (ok, detail) in self.checks.items() if not ok]


def _random_inputs(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, float, np.ndarray]]:
    out = []
    for _ in range(n):
        y = np.array([
            rng.uniform(-0.1, 0.1),  # x [m], the stroke
            rng.uniform(-0.5, 0.5),  # v [m/s]
            rng.uniform(-1e7, 1e7),  # p_L [Pa], up to the supply pressure
            rng.uniform(-2e-4, 2e-4),  # z [m]
            rng.uniform(-5e-4, 5e-4),  # x_v [m]
            rng.uniform(-0.04, 0.04),  # v_v [m/s]
        ])
        a = float(rng.uniform(-20.0, 20.0))
        ref = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3), rng.uniform(-2, 2), rng.uniform(-50, 50)])
        out.append((y, a, ref))
    return out


def _run(ctrl: Controller, inputs: list[tuple[np.ndarray, float, np.ndarray]]) -> np.ndarray:
    ctrl.reset()
    return np.array([ctrl.step(k, y, a, ref) for k, (y, a, ref) in enumerate(inputs)])


def check_controller(ctrl: Controller, n: int = 200, seed: int = 0, engine_check: Any = None) -> ConformanceReport:
    """Check a controller against the protocol (see the module docstring).

    ``engine_check`` is an optional callable returning ``(ok, detail)`` for the simulated
    zero-order-hold check; :func:`check_builtin` supplies it for built-in controllers.
    """
    checks: dict[str, tuple[bool, str]] = {}
    Ts = ctrl.Ts
    checks["sample time"] = (
        isinstance(Ts, float) and math.isfinite(Ts) and Ts > 0,
        f"Ts = {Ts!r} must be a positive finite float [s]",
    )
    rng = np.random.default_rng(seed)
    inputs = _random_inputs(rng, n)
    try:
        u1 = _run(ctrl, inputs)
        sig_ok = all(math.isfinite(v) for v in ctrl.signals().values())
        checks["finite"] = (
            bool(np.all(np.isfinite(u1))) and sig_ok,
            "non-finite output or signal for finite inputs",
        )
        u2 = _run(ctrl, inputs)
        checks["deterministic"] = (bool(np.array_equal(u1, u2)), "outputs differ between identical runs after reset")
        # a long saturating excursion, then reset: must behave as new
        ctrl.reset()
        far = inputs[0][0].copy()
        far[0] = 0.1
        for k in range(2000):
            ctrl.step(k, far, 0.0, np.zeros(4))
        u3 = _run(ctrl, inputs)
        checks["reset"] = (bool(np.array_equal(u1, u3)), "reset() does not restore the initial behaviour")
    except Exception as exc:  # a user's controller may raise anything; report it as a failure
        checks["runs"] = (False, f"raised {type(exc).__name__}: {exc}")
    if engine_check is not None:
        checks["zero-order hold"] = engine_check()
    return ConformanceReport(checks)


def check_builtin(spec: Any, design: Any = None) -> ConformanceReport:
    """The conformance check of a built-in controller configuration, including the engine's ZOH check."""
    from ehservo.controllers.compiled import CompiledController
    from ehservo.engine import SimConfig, simulate
    from ehservo.params import PlantParams
    from ehservo.inputs.reference import paper_reference

    design = design or PlantParams.default()

    def zoh() -> tuple[bool, str]:
        Ts = spec.sampling.Ts
        h = Ts / 10
        r = simulate(design, spec, paper_reference(), sim=SimConfig(t_end=20 * Ts, h=h, log_every=1))
        idx = np.nonzero(np.diff(r["u"]))[0] + 1
        ok = bool(np.all(idx % 10 == 0)) and r.ok
        return ok, f"u changed between samples at rows {idx[idx % 10 != 0][:5].tolist()}"

    return check_controller(CompiledController(spec, design), engine_check=zoh)


def assert_conforms(ctrl: Controller, **kwargs: Any) -> None:
    """Raise :class:`ConformanceError` if :func:`check_controller` finds a violation."""
    report = check_controller(ctrl, **kwargs)
    if not report.passed:
        raise ConformanceError("controller does not conform: " + "; ".join(report.failures()))
