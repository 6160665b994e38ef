"""Conformance checks for control laws and plant models (built-in or a user's), like Gymnasium's ``check_env``.

:func:`check_law` exercises a :class:`~ehservo.control.base.Law`'s compiled ``step``
through a small Python driver (the same call the generated kernel makes: ``step(params,
state, meas, sig)``), over random finite :class:`~ehservo.control.base.Meas` drawn from a
seeded generator across the physical ranges (x ±0.1 m, v ±0.5 m/s, a ±20 m/s²,
p_L ±1e7 Pa, a reference up to jerk ±50 m/s³). Properties:

- **compile**: ``initial_state`` has ``n_state`` entries, ``compile`` returns a tuple,
  ``boundary_layer`` is None or a positive finite number, the signal names are unique and
  do not shadow the sensor's signals or ``u_cmd``;
- **finite**: a finite float output and finite signals for finite inputs;
- **deterministic**: the same input sequence from a fresh ``initial_state`` gives
  bit-identical outputs and signals;
- **reset**: a fresh ``initial_state`` restores the initial behaviour even after a long,
  saturating excursion run with the same compiled parameters (no state hidden outside the
  law's state array: in a global, or carried from call to call in the parameters, which
  a batch reuses; scratch space overwritten by every call is fine);
- **signals**: ``step`` writes every declared signal and nothing beyond them (the driver
  passes a view of an array one longer than declared, as the kernel does, and checks a
  sentinel in the extra element survives: compiled code does not check bounds, so a law
  writing too many signals would overwrite the next law's);
- **state size**: likewise for the state array;
- **zero-order hold**: simulated in the engine (``sim.log_every = 1``), the applied u
  changes only at sample instants k·Ts.

:func:`check_plant` checks a :class:`~ehservo.plant.base.PlantModel`: finite derivatives
and outputs at the initial state and at random states within the states' scales, outputs
starting with x, v, a, p_L, an idempotent projection (if the model has one), one
divergence limit per state, finite modes, a finite design model and sane operating limits.

:func:`check_all` runs both over every registered law (:data:`ehservo.control.LAWS`) and
plant model (:data:`ehservo.plant.base.PLANTS`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

# the law checks live in the control layer (a user's law gets them on first use); re-exported here
from ehservo.control.conformance import (
    N_SAMPLES,
    TS,
    ConformanceError,
    ConformanceReport,
    _guard,
    check_law_protocol,
    first_use_checked,
    random_meas,
)

if TYPE_CHECKING:
    from ehservo.control.base import Law
    from ehservo.plant.base import PlantModel

#: random plant states per check_plant
N_PLANT_STATES = 50
#: integration steps per sample in the engine check (u must change only every this many rows)
ENGINE_SUBSTEPS = 10
#: samples simulated in the engine check
ENGINE_SAMPLES = 20


def _engine_zoh(law: type[Law], config: Any) -> tuple[bool, str]:
    """Simulate the law alone on the paper's plant and first move; u may change only at k·Ts."""
    from ehservo.config.fields import to_mapping
    from ehservo.control.base import LAWS
    from ehservo.inputs.reference import paper_reference
    from ehservo.scenario import scenario

    table: dict[str, Any] = {"laws": [LAWS.name_of(law)], "Ts": TS}
    # the ideal chain measures states, not disturbances: an observer gives d
    if "d" in (law.needs if config is None else law.needs_for(config)):
        table["estimator"] = {"type": "eso"}
    if config is not None:
        table[law.name] = to_mapping(config)
    sc = scenario(
        sim={"t_end": ENGINE_SAMPLES * TS, "h": TS / ENGINE_SUBSTEPS, "log_every": 1},
        controller=table,
        reference=paper_reference().to_config(),
    )
    with first_use_checked():  # check_law reports the protocol itself; here only the engine's property
        r = sc.run()
    if not r.ok:
        return False, f"the simulation did not complete: {r.message}"
    idx = np.nonzero(np.diff(r["u"]))[0] + 1
    off = idx[idx % ENGINE_SUBSTEPS != 0]
    times = r.t[off[:5]].tolist()
    return off.size == 0, f"u changed between sample instants at t = {times} s"


def check_law(
    law_cls: type, config: Any = None, design: Any = None, *, n: int = N_SAMPLES, seed: int = 0,
    engine: bool = True,
) -> ConformanceReport:
    """Check a control law class against the protocol (see the module docstring).

    :func:`ehservo.control.conformance.check_law_protocol` (which a user's law also gets on
    first use) plus, with ``engine``, the zero-order-hold check: a short simulation.

    Parameters
    ----------
    law_cls:
        A :class:`~ehservo.control.base.Law` subclass (registered or not).
    config:
        Its configuration (an instance of ``law_cls.Config``); default: the defaults.
    design:
        The :class:`~ehservo.plant.design.DesignModel` to compile against; default: the
        paper's plant.
    n, seed:
        Number of random samples and the seed of their generator.
    engine:
        Also run the zero-order-hold check in the engine (a short simulation).
    """
    return check_law_protocol(law_cls, config, design, n=n, seed=seed, engine=_engine_zoh if engine else None)


# --------------------------------------------------------------------------------------
# plant models
# --------------------------------------------------------------------------------------
def _finite_tuple(values: Any, n: int) -> bool:
    t = tuple(values)
    return len(t) == n and all(math.isfinite(float(v)) for v in t)


def _random_states(model: type[PlantModel], rng: np.random.Generator, n: int) -> list[tuple[float, ...]]:
    scales = model.state_scales()
    return [tuple(float(v) for v in rng.uniform(-scales, scales)) for _ in range(n)]


def check_plant(model_cls: type, *, n: int = N_PLANT_STATES, seed: int = 0) -> ConformanceReport:
    """Check a plant model class against the protocol (see the module docstring)."""
    from ehservo.plant.base import MEASURED, PlantModel
    from ehservo.plant.design import DesignModel
    from ehservo.plant.parameters import OperatingLimits

    name = getattr(model_cls, "name", "") or getattr(model_cls, "__qualname__", repr(model_cls))
    subject = f"plant {name}"
    checks: dict[str, tuple[bool, str]] = {}
    if not (isinstance(model_cls, type) and issubclass(model_cls, PlantModel)):
        return ConformanceReport(subject, {"plant class": (False, f"{model_cls!r} is not a PlantModel subclass")})
    try:
        params = model_cls.Params.default()
        p = params.vector()
        n_states = model_cls.n_states()
    except Exception as exc:
        return ConformanceReport(subject, {"parameters": (False, f"raised {type(exc).__name__}: {exc}")})
    scales = model_cls.state_scales()
    checks["states"] = (
        n_states > 0 and bool(np.all(np.isfinite(scales)) and np.all(scales > 0))
        and len(set(model_cls.state_names())) == n_states and "x" in model_cls.state_names(),
        "states must be named uniquely (one of them 'x') with positive finite scales",
    )
    names = tuple(s.name for s in model_cls.outputs)
    checks["outputs"] = (names[: len(MEASURED)] == MEASURED, f"outputs must start with {MEASURED}, got {names}")
    u_max = float(model_cls.operating_limits(params).u_max)

    def derivatives_at_rest() -> tuple[bool, str]:
        y0 = tuple(float(v) for v in model_cls.initial_state(params, 0.0))
        bad = [(u, F) for u in (0.0, u_max, -u_max) for F in (0.0, 1000.0)
               if not _finite_tuple(model_cls.derivatives(y0, u, F, p), n_states)]
        return not bad, f"non-finite derivatives at the initial state for (u, F_ext) in {bad}"

    def derivatives_random() -> tuple[bool, str]:
        rng = np.random.default_rng(seed)
        bad = []
        for y in _random_states(model_cls, rng, n):
            u = float(rng.uniform(-u_max, u_max))
            if not _finite_tuple(model_cls.derivatives(y, u, 0.0, p), n_states):
                bad.append(y)
        return not bad, f"non-finite derivatives at {len(bad)} random states within the scales, e.g. {bad[:1]}"

    def outputs_finite() -> tuple[bool, str]:
        rng = np.random.default_rng(seed + 1)
        states = [tuple(float(v) for v in model_cls.initial_state(params, 0.0)), *_random_states(model_cls, rng, n)]
        bad = [y for y in states if not _finite_tuple(model_cls.output(y, 0.0, p), len(names))]
        return not bad, f"output is not {len(names)} finite values at {len(bad)} states, e.g. {bad[:1]}"

    def divergence_limits() -> tuple[bool, str]:
        lim = np.asarray(model_cls.divergence_limits(p), float)
        y0 = np.asarray(model_cls.initial_state(params, 0.0), float)
        ok = lim.shape == (n_states,) and bool(np.all(lim > 0)) and bool(np.all(np.abs(y0) <= lim))
        return ok, f"need one positive limit per state ({n_states}) containing the initial state, got {lim!r}"

    def modes() -> tuple[bool, str]:
        m = model_cls.modes(p)
        bad = [k for k, lam in m.items() if np.asarray(lam).size == 0 or not np.all(np.isfinite(np.asarray(lam)))]
        return bool(m) and not bad, f"modes must be a non-empty dict of finite eigenvalues; bad: {bad}"

    def design_model() -> tuple[bool, str]:
        dm = model_cls.design_model(params)
        values = [float(getattr(dm, f.name)) for f in dataclasses.fields(dm)]
        ok = (isinstance(dm, DesignModel) and all(math.isfinite(v) for v in values)
              and bool(np.all(np.isfinite(dm.poles()))) and float(dm.b(0.0)) > 0)
        return ok, f"design model must be a DesignModel with finite numbers, finite poles and b > 0, got {dm!r}"

    def operating_limits() -> tuple[bool, str]:
        lim = model_cls.operating_limits(params)
        vals = [float(getattr(lim, f.name)) for f in dataclasses.fields(lim)]
        ok = (isinstance(lim, OperatingLimits) and all(math.isfinite(v) for v in vals) and lim.x_min < lim.x_max
              and lim.u_max > 0)
        return ok, f"operating limits must be finite with x_min < x_max and u_max > 0, got {lim!r}"

    def projection() -> tuple[bool, str]:
        if model_cls.project is None:
            return True, ""
        rng = np.random.default_rng(seed + 2)
        bad = []
        for y in _random_states(model_cls, rng, n):
            once = tuple(model_cls.project(y, p))
            if not _finite_tuple(once, n_states) or tuple(model_cls.project(once, p)) != once:
                bad.append(y)
        return not bad, f"project must return {n_states} finite values and be idempotent; fails at {bad[:1]}"

    for label, fn in (
        ("finite derivatives at rest", derivatives_at_rest),
        ("finite derivatives", derivatives_random),
        ("finite outputs", outputs_finite),
        ("projection", projection),
        ("divergence limits", divergence_limits),
        ("modes", modes),
        ("design model", design_model),
        ("operating limits", operating_limits),
    ):
        _guard(checks, label, fn)
    return ConformanceReport(subject, checks)


# --------------------------------------------------------------------------------------
# everything registered
# --------------------------------------------------------------------------------------
def check_all(*, engine: bool = True) -> dict[str, ConformanceReport]:
    """:func:`check_law` for every registered law and :func:`check_plant` for every registered plant model."""
    from ehservo.control.base import LAWS
    from ehservo.plant.base import PLANTS

    out: dict[str, ConformanceReport] = {}
    for name, law in LAWS.items():
        out[f"law {name}"] = check_law(law, engine=engine)
    for name, model in PLANTS.items():
        out[f"plant {name}"] = check_plant(model)
    return out


__all__ = [
    "ConformanceError",
    "ConformanceReport",
    "check_all",
    "check_law",
    "check_plant",
    "random_meas",
]
