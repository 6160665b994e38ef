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
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.errors import EhservoError

if TYPE_CHECKING:
    from ehservo.control.base import Law
    from ehservo.plant.base import PlantModel

#: random samples the driver steps through
N_SAMPLES = 200
#: length of the saturating excursion before the reset check
EXCURSION_SAMPLES = 2000
#: sample time of the driver and of the engine check [s]
TS = 1e-3
#: integration steps per sample in the engine check (u must change only every this many rows)
ENGINE_SUBSTEPS = 10
#: samples simulated in the engine check
ENGINE_SAMPLES = 20
#: written into the element after the declared signals / state; must survive every step
SENTINEL = -7.75e300
#: random plant states per check_plant
N_PLANT_STATES = 50

# physical ranges of the random measurements (the paper's plant, generously)
X_RANGE = 0.1  # m, the stroke
V_RANGE = 0.5  # m/s
A_RANGE = 20.0  # m/s^2
P_RANGE = 1e7  # Pa, up to the supply pressure
XD_RANGE = 0.1  # m
VD_RANGE = 0.3  # m/s
AD_RANGE = 2.0  # m/s^2
JD_RANGE = 50.0  # m/s^3


class ConformanceError(EhservoError, AssertionError):
    """A law or plant model violates its protocol; the message lists every failed property."""


@dataclasses.dataclass(frozen=True)
class ConformanceReport:
    """Outcome per property: name → (passed, detail)."""

    subject: str
    checks: dict[str, tuple[bool, str]]

    @property
    def passed(self) -> bool:
        return all(ok for ok, _ in self.checks.values())

    def failures(self) -> list[str]:
        return [f"{name}: {detail}" for name, (ok, detail) in self.checks.items() if not ok]

    def raise_on_failure(self) -> None:
        """Raise :class:`ConformanceError` listing every failed property."""
        if not self.passed:
            raise ConformanceError(f"{self.subject} does not conform: " + "; ".join(self.failures()))


def _guard(checks: dict[str, tuple[bool, str]], name: str, fn: Callable[[], tuple[bool, str]]) -> None:
    """Run one check; an exception is that check's failure (a user's code may raise anything)."""
    try:
        checks[name] = fn()
    except Exception as exc:
        checks[name] = (False, f"raised {type(exc).__name__}: {exc}")


# --------------------------------------------------------------------------------------
# control laws
# --------------------------------------------------------------------------------------
def random_meas(rng: np.random.Generator, n: int, Ts: float = TS) -> list[Any]:
    """``n`` :class:`Meas` of consecutive samples with random finite values over the physical ranges."""
    from ehservo.control.base import Meas

    out = []
    for k in range(n):
        x, v, a = rng.uniform(-X_RANGE, X_RANGE), rng.uniform(-V_RANGE, V_RANGE), rng.uniform(-A_RANGE, A_RANGE)
        p_L = rng.uniform(-P_RANGE, P_RANGE)
        x_d, v_d = rng.uniform(-XD_RANGE, XD_RANGE), rng.uniform(-VD_RANGE, VD_RANGE)
        a_d, j_d = rng.uniform(-AD_RANGE, AD_RANGE), rng.uniform(-JD_RANGE, JD_RANGE)
        out.append(Meas(float(k), k * Ts, x, v, a, p_L, x - x_d, v - v_d, a - a_d, x_d, v_d, a_d, j_d, 0.0, 0.0))
    return out


def _excursion(n: int, Ts: float = TS) -> list[Any]:
    """A long, saturating excursion: the piston held 0.1 m from a reference at rest at 0."""
    from ehservo.control.base import Meas

    return [Meas(float(k), k * Ts, X_RANGE, 0.0, 0.0, 0.0, X_RANGE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            for k in range(n)]


@dataclasses.dataclass
class _Trace:
    u: np.ndarray
    sig: np.ndarray
    sig_guard_ok: bool
    state_guard_ok: bool
    unwritten: list[int]


def _drive(law: type[Law], params: Any, config: Any, meas: Sequence[Any]) -> _Trace:
    """One run of the law from a fresh initial state through ``meas`` (u_prev = its own last output, 0 at first).

    The state and the signals are views of arrays one longer than declared, whose extra
    element holds :data:`SENTINEL` (the kernel likewise hands each law a view).
    """
    n_sig, n_state = len(law.signals), int(law.n_state)
    state_buf = np.full(n_state + 1, SENTINEL)
    state_buf[:n_state] = np.asarray(law.initial_state(config), dtype=np.float64)
    sig_buf = np.full(n_sig + 1, SENTINEL)
    sig_buf[:n_sig] = np.nan  # every declared signal must be written by the first step
    state, sig = state_buf[:n_state], sig_buf[:n_sig]
    step = law.step
    u_prev = 0.0
    sig_guard = state_guard = True
    us, sigs = [], []
    unwritten: list[int] = []
    for i, m in enumerate(meas):
        u = step(params, state, m._replace(u_prev=u_prev), sig)
        if i == 0:
            unwritten = [j for j in range(n_sig) if np.isnan(sig[j])]
        u_prev = float(u)
        us.append(u_prev)
        sigs.append(sig.copy())
        sig_guard = sig_guard and bool(sig_buf[n_sig] == SENTINEL)
        state_guard = state_guard and bool(state_buf[n_state] == SENTINEL)
    return _Trace(
        u=np.asarray(us, dtype=float),
        sig=np.asarray(sigs, dtype=float).reshape(len(meas), n_sig),
        sig_guard_ok=sig_guard,
        state_guard_ok=state_guard,
        unwritten=unwritten,
    )


def _identical(a: _Trace, b: _Trace) -> bool:
    return bool(np.array_equal(a.u, b.u, equal_nan=True) and np.array_equal(a.sig, b.sig, equal_nan=True))


def _default_design() -> Any:
    from ehservo.plant.symmetric import Symmetric, SymmetricParams

    return Symmetric.design_model(SymmetricParams.default())


def _signal_names_check(law: type[Law]) -> tuple[bool, str]:
    from ehservo.control.composite import U_CMD
    from ehservo.control.sensor import MEAS_SIGNALS as SENSOR_SIGNALS

    names = [s.name for s in law.signals]
    reserved = {s.name for s in SENSOR_SIGNALS} | {U_CMD.name}
    dup = sorted({n for n in names if names.count(n) > 1})
    clash = sorted(set(names) & reserved)
    ok = not dup and not clash and all(isinstance(n, str) and n for n in names)
    return ok, f"duplicate signal names {dup}, names reserved by the sensor/controller {clash}"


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
    from ehservo.control.base import CompileContext, Law

    name = getattr(law_cls, "name", "") or getattr(law_cls, "__qualname__", repr(law_cls))
    checks: dict[str, tuple[bool, str]] = {}
    if not (isinstance(law_cls, type) and issubclass(law_cls, Law)):
        return ConformanceReport(f"law {name}", {"law class": (False, f"{law_cls!r} is not a Law subclass")})
    config = law_cls.Config() if config is None else config
    design = _default_design() if design is None else design
    rng = np.random.default_rng(seed)
    meas = random_meas(rng, n)
    ctx = CompileContext(design=design, Ts=TS, n_samples=n + EXCURSION_SAMPLES)
    try:
        params = law_cls.compile(config, ctx)
        init = np.asarray(law_cls.initial_state(config), float)
        phi = law_cls.boundary_layer(config)
        law_cls.check(config, TS, f"controller.{law_cls.name}")
    except Exception as exc:
        checks["compile"] = (False, f"raised {type(exc).__name__}: {exc}")
        return ConformanceReport(f"law {name}", checks)
    compile_ok = (
        isinstance(params, tuple)
        and init.shape == (int(law_cls.n_state),)
        and (phi is None or (isinstance(phi, (int, float)) and math.isfinite(phi) and phi > 0))
    )
    checks["compile"] = (
        compile_ok,
        f"compile must return a (Named)tuple (got {type(params).__name__}), initial_state must have n_state = "
        f"{law_cls.n_state} entries (got shape {init.shape}), boundary_layer None or > 0 (got {phi!r})",
    )
    _guard(checks, "signal names", lambda: _signal_names_check(law_cls))
    try:
        first = _drive(law_cls, params, config, meas)
        second = _drive(law_cls, params, config, meas)
        excursion = _drive(law_cls, params, config, _excursion(EXCURSION_SAMPLES))
        after_excursion = _drive(law_cls, params, config, meas)
    except Exception as exc:
        checks["runs"] = (False, f"step raised {type(exc).__name__}: {exc}")
        return ConformanceReport(f"law {name}", checks)
    bad_u = np.flatnonzero(~np.isfinite(first.u))
    bad_sig = np.flatnonzero(~np.all(np.isfinite(first.sig), axis=1)) if first.sig.size else np.array([], int)
    checks["finite"] = (
        bad_u.size == 0 and bad_sig.size == 0,
        f"non-finite output at samples {bad_u[:5].tolist()}, non-finite signals at samples {bad_sig[:5].tolist()}",
    )
    checks["deterministic"] = (_identical(first, second),
                               "outputs differ between identical input sequences from a fresh initial_state")
    checks["reset"] = (
        _identical(first, after_excursion),
        "a fresh initial_state does not restore the initial behaviour after a long saturating excursion "
        "(state kept outside the law's state array: in a global, or carried in its compiled parameters?)",
    )
    declared = [s.name for s in law_cls.signals]
    runs = (first, second, excursion, after_excursion)
    checks["signals"] = (
        all(t.sig_guard_ok for t in runs) and not first.unwritten,
        f"declares {len(declared)} signal(s) {declared}: "
        + ("step writes beyond them; " if not all(t.sig_guard_ok for t in runs) else "")
        + (f"never writes {[declared[j] for j in first.unwritten]}" if first.unwritten else ""),
    )
    checks["state size"] = (
        all(t.state_guard_ok for t in runs),
        f"declares n_state = {law_cls.n_state} but step writes beyond it",
    )
    if engine:
        _guard(checks, "zero-order hold", lambda: _engine_zoh(law_cls, config))
    return ConformanceReport(f"law {name}", checks)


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
    from ehservo.analysis.context import OperatingLimits
    from ehservo.plant.base import MEASURED, PlantModel
    from ehservo.plant.design import DesignModel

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
