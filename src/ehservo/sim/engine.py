"""The simulation engine: a continuous plant under a sampled controller.

``simulate(scenario)`` runs one :class:`~ehservo.scenario.Scenario` and returns a
:class:`~ehservo.sim.result.Result`. The engine only composes parts: the plant model
(states, equations, modes, limits), the controller (sensor stage + laws), the integrator
(a Butcher tableau) and the kernel generated for them (:mod:`ehservo.sim.kernel`). It
never names a state.

Timing (all times from integer ticks, never accumulated ``t += h``):

- the plant is integrated with a fixed step ``h``; integration step i spans
  [i·h, (i+1)·h); the external force is evaluated at i·h and held over the step;
- the controller runs every ``Ts = n_sub·h`` (``Ts`` must be an integer multiple of
  ``h``): at sample k, t_k = k·Ts, it reads the plant's outputs, computes u and the engine
  holds u (zero-order hold) until t_{k+1};
- rows are logged every ``log_every`` integration steps (default: one per controller
  sample, at the sample instant, before the step is taken).

After every step the state is checked: a non-finite value or a state far outside its
physical range stops the run, and the result says when and in which state. Ctrl-C
during a run stops the compiled loop within one controller sample (the loop runs in a
thread and polls an abort flag) and raises :class:`KeyboardInterrupt`: an interrupted
run never becomes a result.
"""

from __future__ import annotations

import dataclasses
import signal
import threading
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ehservo._signals import raises_interrupt
from ehservo.config.fields import param, validate
from ehservo.config.time import GRID_RTOL
from ehservo.errors import ConfigError, SimulationError
from ehservo.plant.base import PlantModel
from ehservo.sim import integrators, kernel
from ehservo.sim.integrators import ButcherTableau
from ehservo.sim.result import Result, Status
from ehservo.sim.stability import check_step

if TYPE_CHECKING:
    from ehservo.control.composite import ControllerSpec
    from ehservo.plant.base import ParameterSet
    from ehservo.plant.design import DesignModel
    from ehservo.sensing.chain import SensingConfig

#: the kernel thread is polled this often [s] for Ctrl-C
INTERRUPT_POLL = 0.05
#: runs shorter than this many right-hand-side evaluations (~0.2 s) run in the calling thread: they end
#: well within the promised second after Ctrl-C, and a thread costs ~0.3 ms (5 % of a paper run)
THREAD_MIN_EVALUATIONS = 4_000_000
#: lanes per compiled call: their logs are allocated together (16 paper runs: 8 MB)
LANES_PER_CALL = 16
#: refuse runs whose log would exceed this many values (160 MB in memory; a silent multi-GB CSV otherwise)
MAX_LOG_VALUES = 20_000_000


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Numerics of a run (keys ``sim.<name>``)."""

    t_end: float = param(
        2.5, unit="s", lo=0.0, lo_open=True, hi=3600.0, source="docs/design-notes.md §4", doc="duration"
    )
    h: float = param(
        1e-5, unit="s", lo=1e-8, hi=1e-2, source="docs/design-notes.md §4",
        doc="integration step (controller.Ts must be a multiple)",
    )
    method: str = param(
        "rk4", choices=integrators.method_names, import_paths=True, source="ehservo",
        doc="integrator: a fixed-step explicit Runge-Kutta tableau registered in ehservo.sim.integrators "
            "(a plugin may register more), or a variable-step scipy solver (radau, bdf, lsoda: a single run only, "
            "to sim.rtol and sim.atol_scale)",
    )
    log_every: int = param(
        0, lo=0, hi=10**9, source="ehservo",
        doc="log a row every this many integration steps (0 = once per controller sample)",
    )
    x0: float = param(0.0, unit="m", lo=-1.0, hi=1.0, source="docs/design-notes.md §4",
                      doc="initial piston position (at rest)")
    rtol: float = param(1e-8, lo=1e-13, hi=1e-2, source="ehservo",
                        doc="relative tolerance of a variable-step solver (sim.method = radau, bdf or lsoda)")
    atol_scale: float = param(
        1e-9, lo=1e-15, hi=1e-2, source="ehservo",
        doc="absolute tolerance of a variable-step solver, per state as a fraction of its typical magnitude",
    )

    def __post_init__(self) -> None:
        validate(self, "sim")
        if ":" in self.method:  # an import path: resolved now, so a wrong one is refused where it is set
            integrators.get(self.method)

    @property
    def variable_step(self) -> bool:
        """Whether ``method`` is one of scipy's variable-step solvers (:data:`integrators.VARIABLE_STEP`)."""
        return self.method in integrators.VARIABLE_STEP

    @property
    def tableau(self) -> ButcherTableau:
        """The fixed-step tableau; a variable-step method has none (ConfigError naming sim.method)."""
        if self.variable_step:
            raise ConfigError(
                "sim.method",
                f"{self.method!r} is a variable-step solver: only a single run uses it (ehservo run, Scenario.run); "
                f"studies, lanes, exports and the stepper need a fixed-step tableau, one of "
                f"{', '.join(repr(n) for n in integrators.INTEGRATORS.names())}",
            )
        return integrators.get(self.method)


class RunSpec(Protocol):
    """What the engine reads of a scenario; a :class:`~ehservo.scenario.Scenario` is one.

    The engine sits below the scenario builder: it names only what it reads (structurally
    typed), so the simulation layer imports nothing above it.
    """

    @property
    def name(self) -> str: ...
    @property
    def plant_model(self) -> type[PlantModel]: ...
    @property
    def plant(self) -> ParameterSet: ...
    @property
    def controller(self) -> ControllerSpec: ...
    @property
    def sensing(self) -> SensingConfig: ...
    @property
    def reference(self) -> Any: ...
    @property
    def disturbance(self) -> Any: ...
    @property
    def sim(self) -> SimConfig: ...
    def design_model_numbers(self) -> DesignModel: ...
    def sensing_plant_figures(self) -> tuple[tuple[str, ...], float | None, float]: ...


def ticks_per_sample(Ts: float, h: float) -> int:
    """n with Ts = n·h, or a :class:`ConfigError` if Ts is not an integer multiple of h."""
    n = round(Ts / h)
    if n < 1 or abs(n * h - Ts) > GRID_RTOL * Ts:
        raise ConfigError(
            "controller.Ts",
            f"must be an integer multiple of sim.h = {h:g} s, got {Ts:g} s (Ts/h = {Ts / h:.6g}); "
            f"nearest valid: {max(n, 1) * h:g} s",
        )
    return n














@dataclasses.dataclass(frozen=True)
class PreparedRun:
    """Everything the compiled kernel needs, as arrays (built once; reusable by batch runs)."""

    module: ModuleType
    y0: np.ndarray
    p: Any
    u_max: float
    sensor: Any
    sensor_state: np.ndarray
    law_params: tuple[Any, ...]
    law_states: tuple[np.ndarray, ...]
    ref: np.ndarray
    f_ext: np.ndarray
    n_sub: int
    n_samples: int
    log_every: int
    columns: tuple[tuple[str, str], ...]
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    limits: np.ndarray
    n_rows: int
    n_signals: int
    h: float
    stages: int

    def law_args(self) -> list[Any]:
        """(P0, S0, P1, S1, ...) with fresh copies of the states, so a prepared run can run again."""
        out: list[Any] = []
        for P, S in zip(self.law_params, self.law_states):
            out += [P, S.copy()]
        return out

    def args(self) -> tuple[Any, ...]:
        return (self.y0, self.p, self.u_max, self.sensor, self.sensor_state.copy(), *self.law_args(), self.ref,
                self.f_ext, self.h, self.n_sub, self.n_samples, self.log_every, self.limits)


def prepare(sc: RunSpec, *, reference_solver: bool = False) -> PreparedRun:
    """Validate the combination and tabulate inputs on the time grids (no simulation yet).

    A variable-step ``sim.method`` is refused (:attr:`SimConfig.tableau`: the compiled loop
    is fixed-step) unless ``reference_solver`` (:func:`simulate_reference`, which uses the
    kernel's functions but not its loop; its step check is then moot).
    """
    sim = sc.sim
    model = sc.plant_model
    Ts = sc.controller.Ts
    n_sub = ticks_per_sample(Ts, sim.h)
    n_samples = round(sim.t_end / Ts)
    if n_samples < 1 or abs(n_samples * Ts - sim.t_end) > GRID_RTOL * sim.t_end:
        raise ConfigError("sim.t_end", f"must be an integer multiple of controller.Ts = {Ts:g} s, got {sim.t_end:g} s")
    # the reference solver calls the kernel's output, controller and rhs functions only: any tableau will do
    tab = integrators.RK4 if reference_solver and sim.variable_step else sim.tableau
    p = sc.plant.vector()
    if not (reference_solver and sim.variable_step):
        check_step(model, p, sim.h, tab)
    n_steps = n_samples * n_sub
    log_every = sim.log_every or n_sub
    n_rows = n_steps // log_every + 1
    signals = sc.controller.signals()
    columns = kernel.log_columns(model, signals)
    if n_rows * len(columns) > MAX_LOG_VALUES:
        raise ConfigError(
            "sim.log_every",
            f"the log would hold {n_rows:,} rows x {len(columns)} signals (over {MAX_LOG_VALUES:,} values); "
            f"log less often (sim.log_every) or shorten sim.t_end",
        )
    t_samples = np.arange(n_samples + 1) * Ts
    ref = np.ascontiguousarray(np.asarray(sc.reference.evaluate(t_samples), float).T)
    f_ext = np.ascontiguousarray(np.asarray(sc.disturbance.force(np.arange(n_steps + 1) * sim.h), float))
    if not (np.all(np.isfinite(ref)) and np.all(np.isfinite(f_ext))):
        raise ConfigError("reference", "the reference or disturbance evaluates to non-finite values")
    cc = sc.controller.compile(sc.design_model_numbers(), n_samples + 1, sc.sensing, *sc.sensing_plant_figures())
    module = kernel.kernel_for(model, tuple(s.law for s in sc.controller.laws), tab, sc.controller.estimator.estimator)
    u_max = model.operating_limits(sc.plant).u_max
    limits = np.asarray(model.divergence_limits(p), float)
    y0 = np.asarray(model.initial_state(sc.plant, sim.x0), float)
    return PreparedRun(
        module=module, y0=y0, p=p, u_max=u_max, sensor=cc.sensor, sensor_state=cc.sensor_state,
        law_params=cc.params, law_states=cc.states, ref=ref, f_ext=f_ext, n_sub=n_sub, n_samples=n_samples,
        log_every=log_every, columns=columns, state_names=model.state_names(),
        state_units=tuple(s.unit for s in model.states), limits=limits, n_rows=n_rows, n_signals=len(signals),
        h=sim.h, stages=tab.stages,
    )


@dataclasses.dataclass(frozen=True)
class RawRun:
    """Output of the kernel: the logged table and how the run ended."""

    log: np.ndarray
    status: Status
    message: str
    y_final: np.ndarray
    t_fail: float | None = None
    #: a lane judged in the kernel: (accumulators, the limit-cycle rows) for :func:`ehservo.analysis.online.row_from`
    judged: tuple[np.ndarray, np.ndarray] | None = None


def _call(run: PreparedRun, log: np.ndarray, sig: np.ndarray, abort: np.ndarray) -> tuple[Any, ...]:
    return tuple(run.module.run(*run.args(), log, sig, abort))


def _interruptible(evaluations: int) -> bool:
    """Run in a helper thread (so Ctrl-C is seen within a sample) when long and in the main thread."""
    return (
        evaluations >= THREAD_MIN_EVALUATIONS
        and threading.current_thread() is threading.main_thread()
        and raises_interrupt(signal.getsignal(signal.SIGINT))
    )


def _evaluations(run: PreparedRun) -> int:
    return run.n_samples * run.n_sub * run.stages


def _run_abortable(call: Any, evaluations: int, abort: np.ndarray) -> Any:
    """``call()``, in a helper thread polled for Ctrl-C when it is long (it sets ``abort``, the kernel stops)."""
    if not _interruptible(evaluations):
        return call()
    box: list[Any] = []

    def target() -> None:
        try:
            box.append(call())
        except BaseException as exc:  # re-raised in the caller's thread
            box.append(exc)

    worker = threading.Thread(target=target, name="ehservo-kernel", daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(INTERRUPT_POLL)
    except KeyboardInterrupt:
        abort[0] = 1
        worker.join()
        raise
    out = box[0]
    if isinstance(out, BaseException):
        raise out
    return out


def _raw(run: PreparedRun, log: np.ndarray, n_log: int, fail_step: int, status: int, y: np.ndarray,
         limits: np.ndarray | None = None) -> RawRun:
    log = log[:n_log]
    if status == kernel.ABORTED:
        raise KeyboardInterrupt
    if status == kernel.COMPLETED:
        return RawRun(log, Status.COMPLETED, "completed", y)
    t = fail_step * run.h
    return RawRun(log, Status.DIVERGED, divergence_message(run, t, y, limits), y, t_fail=t)


def run_prepared(run: PreparedRun) -> RawRun:
    """Execute the compiled kernel on a prepared run (Ctrl-C stops it within one sample)."""
    log = np.full((run.n_rows, len(run.columns)), np.nan)
    sig = np.zeros(run.n_signals)
    abort = np.zeros(1, dtype=np.int64)
    n_log, fail_step, status, y = _run_abortable(lambda: _call(run, log, sig, abort), _evaluations(run), abort)
    return _raw(run, log, n_log, fail_step, status, y)


@dataclasses.dataclass(frozen=True)
class Lane:
    """What one lane of :func:`run_lanes` has of its own: the plant's values, initial state and limits."""

    p: Any
    y0: np.ndarray
    u_max: float
    limits: np.ndarray


def lane_of(run: PreparedRun, sc: RunSpec) -> Lane:
    """The lane of ``sc`` on the prepared run of a scenario that differs from it only in plant values.

    The caller guarantees that (same plant model, grid, integrator, reference, disturbance and
    compiled controller: :func:`ehservo.study.runner` groups variants by exactly that); here the
    variant's own step check runs, as :func:`prepare` would run it.
    """
    model = sc.plant_model
    p = sc.plant.vector()
    check_step(model, p, sc.sim.h, sc.sim.tableau)
    return Lane(
        p=p,
        y0=np.asarray(model.initial_state(sc.plant, sc.sim.x0), float),
        u_max=model.operating_limits(sc.plant).u_max,
        limits=np.asarray(model.divergence_limits(p), float),
    )


def lanes_supported(run: PreparedRun) -> bool:
    """Whether the plant's compiled vector is all floats (the lanes kernel passes it as a float matrix)."""
    return all(type(v) is float for v in run.p)


def run_lanes(run: PreparedRun, lanes: list[Lane], plan: Any = None, consts: np.ndarray | None = None) -> list[RawRun]:
    """Many runs in one compiled call: ``run`` with each lane's plant values, state copies and log.

    A structure of arrays (one row per lane) feeds the generated ``run_lanes``, which calls the
    same compiled loop as :func:`run_prepared` on each row, so every lane equals its single run
    bit for bit (tested) and the result does not depend on how lanes are grouped. Lanes run one
    after another in the call: a study parallelises over chunks of lanes on its process pool or
    Dask, where the per-lane metrics (Python) run in parallel too. Ctrl-C stops the call within
    one controller sample (:class:`KeyboardInterrupt`, no lane becomes a result).

    With a ``plan`` (:func:`ehservo.analysis.online.plan_of`) and each lane's ``consts`` (``plan.constants``) the
    kernel judges the rows while it runs instead of logging them: each RawRun has an empty
    log and ``judged`` set (:mod:`ehservo.analysis.online`).
    """
    if not lanes_supported(run):
        raise TypeError("the lanes kernel needs an all-float plant vector; run these variants one by one")
    out: list[RawRun] = []
    for i in range(0, len(lanes), LANES_PER_CALL):
        part = consts[i : i + LANES_PER_CALL] if consts is not None else None
        out += _run_lanes(run, lanes[i : i + LANES_PER_CALL], plan, part)
    return out


def _run_lanes(run: PreparedRun, lanes: list[Lane], plan: Any, consts: np.ndarray | None) -> list[RawRun]:
    if not lanes:
        return []
    n = len(lanes)
    Y0 = np.ascontiguousarray(np.stack([ln.y0 for ln in lanes]))
    PV = np.array([tuple(ln.p) for ln in lanes], dtype=float)
    UMAX = np.array([ln.u_max for ln in lanes], dtype=float)
    LIM = np.ascontiguousarray(np.stack([ln.limits for ln in lanes]))
    SS = np.repeat(run.sensor_state[None, :], n, axis=0)
    law_args: list[Any] = []
    for P, S in zip(run.law_params, run.law_states):
        law_args += [P, np.repeat(np.asarray(S, float)[None, :], n, axis=0)]
    judge = plan is not None
    # judged in the kernel: one scratch row per lane for log_row, instead of the full log
    LOG = np.full((n, 1 if judge else run.n_rows, len(run.columns)), np.nan)
    if judge:
        assert consts is not None
        ACC, JCOLS, JK, JPLAN, JMV = plan.initial(n), plan.cols, np.ascontiguousarray(consts), plan.plan, plan.mv
        LC = np.full((n, plan.lc_rows.size, 2), np.nan)
    else:
        ACC, JCOLS, JK = np.zeros((n, 0)), np.full(7, -1, dtype=np.int64), np.zeros((n, 7))
        JPLAN, JMV, LC = np.zeros((0, 4), dtype=np.int64), np.zeros((0, 3)), np.zeros((n, 0, 2))
    SIG = np.zeros((n, run.n_signals))
    NLOG = np.zeros(n, dtype=np.int64)
    FAIL = np.zeros(n, dtype=np.int64)
    STATUS = np.zeros(n, dtype=np.int64)
    YF = np.zeros_like(Y0)
    abort = np.zeros(1, dtype=np.int64)

    def call() -> None:
        run.module.run_lanes(Y0, PV, UMAX, run.sensor, SS, *law_args, run.ref, run.f_ext, run.h, run.n_sub,
                             run.n_samples, run.log_every, LIM, LOG, SIG, abort, NLOG, FAIL, STATUS, YF, ACC, JCOLS, JK,
                             JPLAN, JMV, LC)

    _run_abortable(call, n * _evaluations(run), abort)
    if judge:
        return [dataclasses.replace(_raw(run, LOG[i, :0], 0, int(FAIL[i]), int(STATUS[i]), YF[i].copy(), LIM[i]),
                                    judged=(ACC[i], LC[i])) for i in range(n)]
    return [_raw(run, LOG[i], int(NLOG[i]), int(FAIL[i]), int(STATUS[i]), YF[i].copy(), LIM[i]) for i in range(n)]


def divergence_message(run: PreparedRun, t: float, y: np.ndarray, limits: np.ndarray | None = None) -> str:
    limits = run.limits if limits is None else limits
    bad = next((j for j in range(y.size) if not abs(y[j]) <= limits[j]), 0)
    state = ", ".join(f"{n}={v:.4g} {u}" for n, v, u in zip(run.state_names, y, run.state_units))
    what = run.state_names[bad]
    why = ("is not finite" if not np.isfinite(y[bad])
           else f"left its range ±{limits[bad]:.3g} {run.state_units[bad]}")
    return f"diverged at t = {t:.6g} s: state {what} {why}; state: {state}"


def build_result(raw: RawRun, run: PreparedRun, sc: RunSpec, *, record_config: bool = True) -> Result:
    """Wrap a kernel output as a :class:`Result` with its scenario, status and provenance.

    ``record_config=False`` skips writing the resolved configuration into ``meta`` (batch rows
    are judged and dropped, never saved; their scenario stays available as ``r.scenario``).
    """
    signals = {name: raw.log[:, j].copy() for j, (name, _) in enumerate(run.columns)}
    units = dict(run.columns)
    return Result.create(signals, units, sc, raw.status, raw.message, record_config=record_config)


def simulate(sc: RunSpec) -> Result:
    """Simulate a scenario: its plant under its sampled controller (see the module docstring).

    With a variable-step ``sim.method`` (radau, bdf, lsoda) the same loop runs through
    :func:`simulate_reference` with scipy's solver to ``sim.rtol`` / ``sim.atol_scale``.
    """
    if sc.sim.variable_step:
        return simulate_reference(sc, solver=integrators.VARIABLE_STEP[sc.sim.method], rtol=sc.sim.rtol,
                                  atol_scale=sc.sim.atol_scale)
    run = prepare(sc)
    return build_result(run_prepared(run), run, sc)


def simulate_reference(sc: RunSpec, *, solver: str = "Radau", rtol: float = 1e-9, atol_scale: float = 1e-9,
                       controller: Any = None) -> Result:
    """The same closed loop, driven from Python between controller samples, for verification.

    ``solver`` is a ``scipy.integrate.solve_ivp`` method ("Radau", "LSODA", "BDF", "RK45",
    ...), restarted at every sample because u jumps there, with per-state absolute
    tolerances ``atol_scale`` × the state's typical magnitude; or ``"fixed"`` for the
    scenario's integrator at step ``sim.h`` (the force then held per step exactly as in
    :func:`simulate`). With scipy solvers the force is held at its value at each sample.
    ``controller`` may be a Python object with ``step(k, outputs, ref) -> u`` and
    ``reset()`` replacing the scenario's compiled controller. Logs once per sample.
    """
    from scipy.integrate import solve_ivp

    run = prepare(sc, reference_solver=True)
    mod = run.module
    p, u_max, sp, ss, law_args = run.p, run.u_max, run.sensor, run.sensor_state.copy(), run.law_args()
    ref, f_ext, h, n_sub, n_samples = run.ref, run.f_ext, run.h, run.n_sub, run.n_samples
    sig = np.zeros(run.n_signals)
    scales = sc.plant_model.state_scales()
    rows = np.full((n_samples + 1, len(run.columns)), np.nan)
    y = np.asarray(run.y0, float).copy()
    Ts = sc.controller.Ts
    u_prev = 0.0
    u = 0.0
    status, message = Status.COMPLETED, "completed"
    if controller is not None:
        controller.reset()
    n_state = y.size
    state_names = sc.plant_model.state_names()
    extra = [i for i, s in enumerate(sc.plant_model.outputs) if s.name not in state_names]
    for k in range(n_samples + 1):
        i0 = k * n_sub
        F_k = float(f_ext[i0])
        o = mod.output_array(y, F_k, p)
        if controller is None:
            u_cmd = float(mod.ctrl_step_array(k, o, ref[k], u_prev, u, sp, ss, sig, *law_args))
        else:
            u_cmd = float(controller.step(k, o, ref[k]))
            sig[-1] = u_cmd
        u_prev = u_cmd
        u = float(mod.actuate(sp, ss, u_cmd, u_max))
        row = rows[k]
        row[0] = k * Ts
        row[1:4] = ref[k][:3]
        row[4 : 4 + n_state] = y
        row[4 + n_state : 4 + n_state + len(extra)] = o[extra] if extra else []
        c = 4 + n_state + len(extra)
        row[c] = u
        row[c + 1] = F_k
        row[c + 2 :] = sig
        if k == n_samples:
            break
        if solver == "fixed":
            yy = tuple(y)
            for j in range(n_sub):
                yy = mod.rk_step(yy, u, f_ext[i0 + j], h, p)
                yy = sc.plant_model.project(yy, p) if sc.plant_model.project is not None else yy  # as the kernel
            y = np.array(yy)
            ok = bool(np.all(np.abs(y) <= run.limits))
            why = "" if ok else divergence_message(run, (k + 1) * Ts, y)
        else:
            def fun(t: float, yy: np.ndarray, u: float = u, F: float = F_k) -> np.ndarray:
                return mod.rhs(t, yy, u, F, p)

            sol = solve_ivp(fun, (k * Ts, (k + 1) * Ts), y, method=solver, rtol=rtol, atol=atol_scale * scales)
            ok = bool(sol.success) and bool(np.all(np.isfinite(sol.y[:, -1])))
            why = f"{solver} failed at t = {k * Ts:.6g} s: {sol.message}"
            if ok:
                y = sol.y[:, -1].copy()
                if sc.plant_model.project is not None:  # the plant's hard bounds, as the kernel applies them
                    y = np.array(sc.plant_model.project(tuple(y), p))
                if not np.all(np.abs(y) <= run.limits):
                    ok, why = False, divergence_message(run, (k + 1) * Ts, y)
        if not ok:
            status, message = Status.DIVERGED, why
            rows = rows[: k + 1]
            break
    signals = {name: rows[:, j].copy() for j, (name, _) in enumerate(run.columns)}
    return Result.create(signals, dict(run.columns), sc, status, message,
                         extra_meta={"solver": solver, "rtol": rtol, "atol_scale": atol_scale})


__all__ = [
    "GRID_RTOL",
    "Lane",
    "PreparedRun",
    "RunSpec",
    "SimConfig",
    "SimulationError",
    "build_result",
    "lane_of",
    "lanes_supported",
    "prepare",
    "run_lanes",
    "run_prepared",
    "simulate",
    "simulate_reference",
    "ticks_per_sample",
]
