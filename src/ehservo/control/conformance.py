"""The protocol check of a control law, and the check every law from outside the package gets on first use.

:func:`check_law_protocol` drives a :class:`~ehservo.control.base.Law`'s compiled ``step``
from Python over random finite :class:`~ehservo.control.base.Meas` and checks compile,
signal names, finite output, determinism, reset, the declared signals and state size
(the properties are listed in :mod:`ehservo.analysis.conformance`, whose ``check_law``
adds a simulation in the engine). It lives here, in the control layer, because
:func:`check_on_first_use` runs it when a user's law is first compiled
(:meth:`~ehservo.control.composite.ControllerSpec.compile`): compiled code does not check
bounds, so a law that writes beyond its signals would silently overwrite the next law's.
The estimators' counterpart, run at the same point for a user's estimator, is
:mod:`ehservo.estimators.conformance` (which holds the report and error types both share).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from ehservo.control.base import CompileContext, Law, Meas

# shared with the estimators' check (one layer down: the sensor stage runs it): the report, the error, the
# driver's sample count, time step and sentinel, the random ranges, the reserved signal names
from ehservo.estimators.conformance import (
    A_RANGE,
    N_SAMPLES,
    P_RANGE,
    RESERVED_SIGNALS,
    SENTINEL,
    TS,
    V_RANGE,
    X_RANGE,
    ConformanceError,
    ConformanceReport,
    _guard,
    guarded_buffers,
    signal_names_check,
)

__all__ = ["RESERVED_SIGNALS", "ConformanceError", "ConformanceReport", "check_law_protocol", "check_on_first_use",
           "first_use_checked", "random_meas"]

#: length of the saturating excursion before the reset check
EXCURSION_SAMPLES = 2000

# physical ranges of the random references (the paper's moves, generously)
XD_RANGE = 0.1  # m
VD_RANGE = 0.3  # m/s
AD_RANGE = 2.0  # m/s^2
JD_RANGE = 50.0  # m/s^3


def random_meas(rng: np.random.Generator, n: int, Ts: float = TS) -> list[Any]:
    """``n`` :class:`Meas` of consecutive samples with random finite values over the physical ranges.

    The chamber pressures p_A, p_B are drawn in [0, P_RANGE] after every other value (so
    the other values are the ones this generator drew before Meas had them).
    """
    rows = []
    for _ in range(n):
        x, v, a = rng.uniform(-X_RANGE, X_RANGE), rng.uniform(-V_RANGE, V_RANGE), rng.uniform(-A_RANGE, A_RANGE)
        p_L = rng.uniform(-P_RANGE, P_RANGE)
        x_d, v_d = rng.uniform(-XD_RANGE, XD_RANGE), rng.uniform(-VD_RANGE, VD_RANGE)
        a_d, j_d = rng.uniform(-AD_RANGE, AD_RANGE), rng.uniform(-JD_RANGE, JD_RANGE)
        rows.append((x, v, a, p_L, x_d, v_d, a_d, j_d))
    chambers = rng.uniform(0.0, P_RANGE, (n, 2))
    out = []
    for k, (x, v, a, p_L, x_d, v_d, a_d, j_d) in enumerate(rows):
        out.append(Meas(float(k), k * Ts, x, v, a, p_L, x - x_d, v - v_d, a - a_d, x_d, v_d, a_d, j_d, 0.0, 0.0,
                        float(chambers[k, 0]), float(chambers[k, 1])))
    return out


def _excursion(n: int, Ts: float = TS) -> list[Any]:
    """A long, saturating excursion: the piston held 0.1 m from a reference at rest at 0."""
    return [Meas(float(k), k * Ts, X_RANGE, 0.0, 0.0, 0.0, X_RANGE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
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
    state_buf, sig_buf = guarded_buffers(n_state, law.initial_state(config), n_sig)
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


def check_law_protocol(
    law_cls: type, config: Any = None, design: Any = None, *, n: int = N_SAMPLES, seed: int = 0,
    engine: Callable[[type, Any], tuple[bool, str]] | None = None, compile_errors: bool = False, Ts: float = TS,
) -> ConformanceReport:
    """Check a control law class against the protocol (see :mod:`ehservo.analysis.conformance`).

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
        A function ``(law_cls, config) -> (passed, detail)`` run as the "zero-order hold"
        check (:func:`ehservo.analysis.conformance.check_law` passes its simulation in the
        engine, which sits above this layer), or None.
    Ts:
        The sample time [s] the law is compiled and driven at (the scenario's, on first use).
    compile_errors:
        Raise numba's error when the step does not compile, instead of reporting it as
        the failed property "runs" (:func:`check_on_first_use`: the CLI names the user's
        file and line from it).
    """
    name = getattr(law_cls, "name", "") or getattr(law_cls, "__qualname__", repr(law_cls))
    checks: dict[str, tuple[bool, str]] = {}
    if not (isinstance(law_cls, type) and issubclass(law_cls, Law)):
        return ConformanceReport(f"law {name}", {"law class": (False, f"{law_cls!r} is not a Law subclass")})
    config = law_cls.Config() if config is None else config
    design = _default_design() if design is None else design
    rng = np.random.default_rng(seed)
    meas = random_meas(rng, n, Ts)
    ctx = CompileContext(design=design, Ts=Ts, n_samples=n + EXCURSION_SAMPLES)
    try:
        params = law_cls.compile(config, ctx)
        init = np.asarray(law_cls.initial_state(config), float)
        phi = law_cls.boundary_layer(config)
        law_cls.check(config, Ts, f"controller.{law_cls.name}")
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
    _guard(checks, "signal names", lambda: signal_names_check(law_cls.signals))
    try:
        first = _drive(law_cls, params, config, meas)
        second = _drive(law_cls, params, config, meas)
        excursion = _drive(law_cls, params, config, _excursion(EXCURSION_SAMPLES, Ts))
        after_excursion = _drive(law_cls, params, config, meas)
    except Exception as exc:
        if compile_errors and type(exc).__module__.startswith("numba"):
            raise  # the step does not compile: the caller reports that the way it reports it from a kernel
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
    if engine is not None:
        _guard(checks, "zero-order hold", lambda: engine(law_cls, config))
    return ConformanceReport(f"law {name}", checks)


#: the laws from outside the package already checked in this process
_CHECKED: set[type] = set()
_CHECKED_LOCK = threading.Lock()
#: set within first_use_checked(): the caller runs the protocol check itself
_SUSPENDED: contextvars.ContextVar[bool] = contextvars.ContextVar("ehservo_first_use_suspended", default=False)


@contextlib.contextmanager
def first_use_checked() -> Iterator[None]:
    """Within the block no first-use check runs: for :func:`ehservo.analysis.conformance.check_law`,
    which checks the protocol itself and then simulates the law to report the engine's property too."""
    token = _SUSPENDED.set(True)
    try:
        yield
    finally:
        _SUSPENDED.reset(token)


def check_on_first_use(law: type[Law], config: Any, design: Any, Ts: float = TS) -> None:
    """Check a law from outside the package the first time this process compiles it (with that config and design).

    Raises :class:`ConformanceError` (one line listing each failed property, e.g. a step
    that writes beyond its declared signals: compiled code does not check bounds). Once per
    law class and process (~10 ms after numba has compiled the step); the package's own
    laws are checked by the test suite instead. A law sets ``check_on_first_use = False``
    to skip it, at its own risk.
    """
    if law.__module__.split(".")[0] == "ehservo" or not getattr(law, "check_on_first_use", True):
        return
    if law in _CHECKED or _SUSPENDED.get():
        return
    check_law_protocol(law, config, design, compile_errors=True, Ts=Ts).raise_on_failure()
    with _CHECKED_LOCK:
        _CHECKED.add(law)
