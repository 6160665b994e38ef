"""The protocol check of a state estimator, and the check every estimator from outside the package gets on first use.

:func:`check_estimator_protocol` compiles an :class:`~ehservo.estimators.base.Estimator`
on an :class:`~ehservo.estimators.base.EstimatorContext` (a random one: the paper's design
model, every channel measured with random error figures, a random computation delay; or
the scenario's) and drives its compiled ``step`` from Python over random finite
:class:`~ehservo.estimators.base.Channels` and voltages. Properties:

- **compile**: ``compile`` returns a (Named)tuple, ``initial_state`` has ``n_state``
  entries, ``check`` accepts the configuration, ``needs`` is a subset of
  :data:`~ehservo.estimators.base.CHANNELS` and ``provides`` of
  :data:`~ehservo.estimators.base.QUANTITIES`;
- **signal names**: unique, and not one the sensor stage or the controller logs;
- **provides**: every quantity the estimator claims to provide is finite at every sample;
- **finite**: every declared signal is finite at every sample;
- **deterministic**: the same inputs from a fresh ``initial_state`` give bit-identical estimates and signals;
- **signals**: ``step`` writes every declared signal and nothing beyond them, **state
  size**: nothing beyond its state (the driver passes views of arrays one longer than
  declared, as the kernel does, and checks a sentinel in the extra element survives:
  compiled code does not check bounds, so an estimator writing beyond its signals would
  overwrite the first law's).

It lives in the estimators layer so that the sensor stage (:mod:`ehservo.control.sensor`)
can run it when a user's estimator is first compiled (:func:`check_on_first_use`), as
:mod:`ehservo.control.conformance` does for a user's law; the report and error types and
the random ranges both checks use are defined here, the lower of the two layers.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from ehservo.errors import EhservoError
from ehservo.estimators.base import (
    CHANNELS,
    PASS_THROUGH,
    QUANTITIES,
    Channels,
    Estimator,
    EstimatorContext,
    SensingSummary,
)

__all__ = ["ConformanceError", "ConformanceReport", "check_estimator_protocol", "check_on_first_use",
           "first_use_checked", "random_channels", "random_context"]

#: random samples the driver steps through
N_SAMPLES = 200
#: sample time of the driver [s] (the paper's controller's)
TS = 1e-3
#: written into the element after the declared signals / state; must survive every step
SENTINEL = -7.75e300

# physical ranges of the random measurements (the paper's plant, generously)
X_RANGE = 0.1  # m, the stroke
V_RANGE = 0.5  # m/s
A_RANGE = 20.0  # m/s^2
P_RANGE = 1e7  # Pa, up to the supply pressure (p_L in ±P_RANGE, the chamber pressures in [0, P_RANGE])
U_RANGE = 10.0  # V, the paper's ±10 V valve input

#: typical measurement-error figures [SI unit of the channel] a random context scales (by 0.1 .. 10): the
#: rig profile's position noise (5e-7 m) and pressure noise (8e3 Pa, per transducer), and for the channels
#: it has no transducer for, a tachometer's 1e-3 m/s and an accelerometer's 0.1 m/s²
TYPICAL_STD = {"x": 5e-7, "v": 1e-3, "a": 0.1, "p_L": 8e3, "p_A": 8e3, "p_B": 8e3}
#: decades a random context's error figure spans about the typical one
STD_DECADES = 1.0

#: signals the sensor stage and the controller log: a unit's must not shadow them (a test keeps them in step)
RESERVED_SIGNALS = ("x_meas", "e1", "e2", "e3", "u_cmd")


class ConformanceError(EhservoError, AssertionError):
    """A law, estimator or plant model violates its protocol; the message lists every failed property."""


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
        checks[name] = (False, f"raised {type(exc).__name__}: {_one_line(exc)}")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def random_channels(rng: np.random.Generator, n: int, Ts: float = TS) -> list[Channels]:
    """``n`` :class:`Channels` of consecutive samples, every channel finite and random over the physical ranges."""
    out = []
    for k in range(n):
        x, v, a = rng.uniform(-X_RANGE, X_RANGE), rng.uniform(-V_RANGE, V_RANGE), rng.uniform(-A_RANGE, A_RANGE)
        p_L = rng.uniform(-P_RANGE, P_RANGE)
        p_A, p_B = rng.uniform(0.0, P_RANGE), rng.uniform(0.0, P_RANGE)
        out.append(Channels(float(k), k * Ts, x, v, a, p_L, p_A, p_B))
    return out


def random_context(rng: np.random.Generator, design: Any = None, Ts: float = TS) -> EstimatorContext:
    """A context with every channel measured, random error figures about :data:`TYPICAL_STD`, a random delay."""
    design = _default_design() if design is None else design
    std = {c: TYPICAL_STD[c] * 10.0 ** rng.uniform(-STD_DECADES, STD_DECADES) for c in CHANNELS}
    return EstimatorContext(design=design, Ts=Ts, sensing=SensingSummary(frozenset(CHANNELS), std,
                                                                          int(rng.integers(0, 2))))


def _default_design() -> Any:
    from ehservo.plant.symmetric import Symmetric, SymmetricParams

    return Symmetric.design_model(SymmetricParams.default())


@dataclasses.dataclass
class _Trace:
    est: np.ndarray  # (n, 5): the Estimate of every sample
    sig: np.ndarray
    sig_guard_ok: bool
    state_guard_ok: bool
    unwritten: list[int]


def _drive(est: type[Estimator], params: Any, config: Any, chans: Sequence[Channels], u: np.ndarray) -> _Trace:
    """One run from a fresh initial state through ``chans`` with the voltages ``u`` [V].

    The state and the signals are views of arrays one longer than declared, whose extra
    element holds :data:`SENTINEL` (the kernel likewise hands the estimator views).
    """
    n_sig, n_state = len(est.signals), int(est.n_state)
    state_buf, sig_buf = guarded_buffers(n_state, est.initial_state(config), n_sig)
    state, sig = state_buf[:n_state], sig_buf[:n_sig]
    step = est.step
    sig_guard = state_guard = True
    rows, sigs = [], []
    unwritten: list[int] = []
    for i, c in enumerate(chans):
        e = step(params, state, c, float(u[i]), sig)
        if i == 0:
            unwritten = [j for j in range(n_sig) if np.isnan(sig[j])]
        rows.append(tuple(float(getattr(e, q)) for q in QUANTITIES))
        sigs.append(sig.copy())
        sig_guard = sig_guard and bool(sig_buf[n_sig] == SENTINEL)
        state_guard = state_guard and bool(state_buf[n_state] == SENTINEL)
    return _Trace(np.asarray(rows, float).reshape(len(chans), len(QUANTITIES)),
                  np.asarray(sigs, float).reshape(len(chans), n_sig), sig_guard, state_guard, unwritten)


def guarded_buffers(n_state: int, initial_state: Any, n_sig: int) -> tuple[np.ndarray, np.ndarray]:
    """(state, signal) buffers of a unit under test, each one element longer than declared.

    The extra element holds :data:`SENTINEL`, so a write beyond the declaration shows; the
    signals start NaN, so a declared signal the first step does not write shows too. The
    unit gets views of the declared lengths (as the kernel hands it).
    """
    state_buf = np.full(n_state + 1, SENTINEL)
    state_buf[:n_state] = np.asarray(initial_state, dtype=np.float64)
    sig_buf = np.full(n_sig + 1, SENTINEL)
    sig_buf[:n_sig] = np.nan
    return state_buf, sig_buf


def signal_names_check(signals: Sequence[Any]) -> tuple[bool, str]:
    """A unit's signal names: non-empty strings, none twice, none the sensor stage or controller logs."""
    names = [s.name for s in signals]
    dup = sorted({n for n in names if names.count(n) > 1})
    clash = sorted(set(names) & set(RESERVED_SIGNALS))
    ok = not dup and not clash and all(isinstance(n, str) and n for n in names)
    return ok, f"duplicate signal names {dup}, names reserved by the sensor/controller {clash}"


def _samples(bad: np.ndarray) -> list[int]:
    """The first few sample indices of a boolean row mask, for a message."""
    return [int(i) for i in np.flatnonzero(bad)[:5]]


def check_estimator_protocol(
    est_cls: type, config: Any = None, design: Any = None, *, ctx: EstimatorContext | None = None,
    n: int = N_SAMPLES, seed: int = 0, Ts: float = TS, compile_errors: bool = False,
) -> ConformanceReport:
    """Check an estimator class against the protocol (the properties of the module docstring).

    ``config``: an instance of ``est_cls.Config`` (default: the defaults); ``ctx``: the
    context to compile on (default: :func:`random_context` on ``design``, the paper's plant
    by default, at ``Ts`` [s]); ``n``, ``seed``: random samples and their generator's seed;
    ``compile_errors``: raise numba's error when the step does not compile instead of
    reporting the failed property "runs" (:func:`check_on_first_use`: the CLI names the
    user's file and line from it).
    """
    name = getattr(est_cls, "name", "") or getattr(est_cls, "__qualname__", repr(est_cls))
    subject = f"estimator {name}"
    checks: dict[str, tuple[bool, str]] = {}
    if not (isinstance(est_cls, type) and issubclass(est_cls, Estimator)):
        return ConformanceReport(subject, {"estimator class": (False, f"{est_cls!r} is not an Estimator subclass")})
    rng = np.random.default_rng(seed)
    try:
        config = est_cls.Config() if config is None else config
        ctx = random_context(rng, design, Ts) if ctx is None else ctx
        params = est_cls.compile(config, ctx)
        init = np.asarray(est_cls.initial_state(config), float)
        est_cls.check(config, ctx.Ts, "controller.estimator")
        provides = frozenset(est_cls.provides(config, ctx.sensing.measured))
    except Exception as exc:
        checks["compile"] = (False, f"raised {type(exc).__name__}: {_one_line(exc)}")
        return ConformanceReport(subject, checks)
    needs = frozenset(est_cls.needs)
    # an estimator that hands on the measured set (direct) names p_A, p_B too: they reach the laws from the chain,
    # not from its Estimate, so they are allowed and not checked
    allowed = set(QUANTITIES) | set(PASS_THROUGH)
    checks["compile"] = (
        isinstance(params, tuple) and init.shape == (int(est_cls.n_state),) and needs <= set(CHANNELS)
        and provides <= allowed,
        f"compile must return a (Named)tuple (got {type(params).__name__}), initial_state must have n_state = "
        f"{est_cls.n_state} entries (got shape {init.shape}), needs must be of {CHANNELS} (got {sorted(needs)}), "
        f"provides of {QUANTITIES} (got {sorted(provides)})",
    )
    _guard(checks, "signal names", lambda: signal_names_check(est_cls.signals))
    chans = random_channels(rng, n, ctx.Ts)
    u = rng.uniform(-U_RANGE, U_RANGE, n)
    try:
        first = _drive(est_cls, params, config, chans, u)
        second = _drive(est_cls, params, config, chans, u)
    except Exception as exc:
        if compile_errors and type(exc).__module__.startswith("numba"):
            raise  # the step does not compile: the caller reports that the way it reports it from a kernel
        checks["runs"] = (False, f"step raised {type(exc).__name__}: {_one_line(exc)}")
        return ConformanceReport(subject, checks)
    cols = [QUANTITIES.index(q) for q in QUANTITIES if q in provides]
    bad = {q: _samples(~np.isfinite(first.est[:, QUANTITIES.index(q)])) for q in QUANTITIES if q in provides}
    bad = {q: ks for q, ks in bad.items() if ks}
    checks["provides"] = (
        bool(np.all(np.isfinite(first.est[:, cols]))),
        "claims to provide " + ", ".join(q for q in sorted(provides) if q in QUANTITIES) + " but returns non-finite "
        + ", ".join(f"{q} at samples {ks}" for q, ks in bad.items()),
    )
    bad_sig = ~np.all(np.isfinite(first.sig), axis=1) if first.sig.size else np.zeros(n, bool)
    checks["finite"] = (not bad_sig.any(), f"non-finite signals at samples {_samples(bad_sig)}")
    checks["deterministic"] = (
        bool(np.array_equal(first.est, second.est, equal_nan=True)
             and np.array_equal(first.sig, second.sig, equal_nan=True)),
        "estimates differ between identical input sequences from a fresh initial_state "
        "(state kept outside the estimator's state array: in a global, or in its compiled parameters?)",
    )
    declared = [s.name for s in est_cls.signals]
    beyond = not (first.sig_guard_ok and second.sig_guard_ok)
    checks["signals"] = (
        not beyond and not first.unwritten,
        f"declares {len(declared)} signal(s) {declared}: "
        + ("step writes beyond them (into the next unit's signals); " if beyond else "")
        + (f"never writes {[declared[j] for j in first.unwritten]}" if first.unwritten else ""),
    )
    checks["state size"] = (first.state_guard_ok and second.state_guard_ok,
                            f"declares n_state = {est_cls.n_state} but step writes beyond it")
    return ConformanceReport(subject, checks)


#: the estimators from outside the package already checked in this process
_CHECKED: set[type] = set()
_CHECKED_LOCK = threading.Lock()
#: set within first_use_checked(): the caller runs the protocol check itself
_SUSPENDED: contextvars.ContextVar[bool] = contextvars.ContextVar("ehservo_estimator_first_use_suspended",
                                                                  default=False)


@contextlib.contextmanager
def first_use_checked() -> Iterator[None]:
    """Within the block no estimator's first-use check runs (a caller that checks the protocol itself)."""
    token = _SUSPENDED.set(True)
    try:
        yield
    finally:
        _SUSPENDED.reset(token)


def check_on_first_use(est: type[Estimator], config: Any, ctx: EstimatorContext) -> None:
    """Check an estimator from outside the package the first time this process compiles it (on ``ctx``).

    Raises :class:`ConformanceError` (one line naming the estimator and each failed
    property, e.g. a step that writes beyond its declared signals, or a NaN for a quantity
    it claims to provide). Once per estimator class and process, as for a law
    (:func:`ehservo.control.conformance.check_on_first_use`); the package's own estimators
    are checked by the test suite instead. An estimator sets ``check_on_first_use = False``
    to skip it, at its own risk.
    """
    if est.__module__.split(".")[0] == "ehservo" or not getattr(est, "check_on_first_use", True):
        return
    if est in _CHECKED or _SUSPENDED.get():
        return
    check_estimator_protocol(est, config, ctx=ctx, compile_errors=True).raise_on_failure()
    with _CHECKED_LOCK:
        _CHECKED.add(est)
