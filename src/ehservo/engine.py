"""The simulation engine: a continuous plant under a sampled controller.

``simulate(...)`` composes a plant (parameters), a controller, a reference, a disturbance
and numerics into one run and returns a :class:`~ehservo.result.Result`.

Timing (all times from integer ticks, never accumulated ``t += h``):

- the plant is integrated with a fixed step ``h``; integration step i spans
  [i·h, (i+1)·h); the external force is evaluated at i·h and held over the step;
- the controller runs every ``Ts = n_sub·h`` (``Ts`` must be an integer multiple of
  ``h``): at sample k, t_k = k·Ts, it reads the state, computes u and the engine holds u
  (zero-order hold) until t_{k+1};
- rows are logged every ``log_every`` integration steps (default: one per controller
  sample, at the sample instant, before the step is taken).

The hot loop (``_run_kernel``) is compiled with numba and calls the very same equation
functions (``plant.servo.derivatives``, ``controllers.composite.controller_step``) that
Python code calls; ``simulate_reference`` runs the same controller with scipy's stiff
solvers between samples, for verification and as the baseline a Python user would write.

After every step the state is checked: a non-finite value or a state far outside its
physical range stops the run, and the result says when and in which state.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo._jit import jit, jit_inline
from ehservo.config import param, to_mapping, validate
from ehservo.controllers.base import CTRL_SIGNALS, N_CTRL_SIGNALS, Controller, initial_controller_state
from ehservo.controllers.composite import ControllerSpec, controller_step
from ehservo.controllers.open_loop import OpenLoopConfig
from ehservo.inputs.disturbance import NoForce
from ehservo.errors import ConfigError
from ehservo.fuzzy import paper_fuzzy_pi
from ehservo.params import PlantParams, PlantVector
from ehservo.plant.reduced import design_coefficients
from ehservo.plant.servo import (
    N_STATES,
    STATE_NAMES,
    STATE_UNITS,
    as_tuple,
    derivatives,
    initial_state,
    plant_outputs,
)
from ehservo.result import Result, Status
from ehservo.inputs.reference import Constant

METHODS = ("rk4", "heun", "euler")
METHOD_ORDER = {"rk4": 4, "heun": 2, "euler": 1}

# logged plant/reference signals (controller signals follow, see controllers.base)
BASE_SIGNALS: tuple[tuple[str, str], ...] = (
    ("t", "s"),
    ("x_ref", "m"),
    ("v_ref", "m/s"),
    ("a_ref", "m/s^2"),
    ("x", "m"),
    ("v", "m/s"),
    ("a", "m/s^2"),
    ("p_L", "Pa"),
    ("x_v", "m"),
    ("v_v", "m/s"),
    ("z", "m"),
    ("u", "V"),
    ("F_f", "N"),
    ("F_ext", "N"),
)
N_BASE = len(BASE_SIGNALS)
ALL_SIGNALS = BASE_SIGNALS + CTRL_SIGNALS

# divergence: a state beyond these multiples of its physical range means the run blew up
_DIVERGENCE_MULTIPLE = 100.0


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Numerics of a run (keys ``sim.<name>``)."""

    t_end: float = param(2.5, unit="s", lo=0.0, lo_open=True, hi=3600.0, source="paper-notes §4", doc="duration")
    h: float = param(
        1e-5, unit="s", lo=1e-8, hi=1e-2, source="paper-notes §4",
        doc="integration step (controller.Ts must be a multiple)",
    )
    method: str = param("rk4", choices=METHODS, source="ehservo", doc="fixed-step integrator")
    log_every: int = param(
        0, lo=0, source="ehservo", doc="log a row every this many integration steps (0 = once per controller sample)"
    )
    x0: float = param(0.0, unit="m", lo=-1.0, hi=1.0, source="paper-notes §4", doc="initial piston position")

    def __post_init__(self) -> None:
        validate(self, "sim")


def ticks_per_sample(Ts: float, h: float) -> int:
    """n with Ts = n·h, or a :class:`ConfigError` if Ts is not an integer multiple of h."""
    n = round(Ts / h)
    if n < 1 or abs(n * h - Ts) > 1e-9 * Ts:
        raise ConfigError(
            "controller.Ts",
            f"must be an integer multiple of sim.h = {h:g} s, got {Ts:g} s (Ts/h = {Ts / h:.6g}); "
            f"nearest valid: {max(n, 1) * h:g} s",
        )
    return n


def _stability_function(z: np.ndarray, method: str) -> np.ndarray:
    if method == "rk4":
        return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    if method == "heun":
        return 1 + z + z**2 / 2
    return 1 + z


def fastest_modes(p: PlantVector) -> dict[str, np.ndarray]:
    """Estimated eigenvalues [1/s] of the plant's fastest dynamics, by mode.

    Used to reject a step ``h`` the integrator cannot take stably; each estimate is a
    local linearisation at its worst case (spool fully open for the flow stiffness).
    """
    modes: dict[str, np.ndarray] = {}
    modes["valve"] = np.roots([1.0, 2 * p.xi_v * p.omega_v, p.omega_v**2])
    modes["end stop"] = np.roots([p.m, p.c_stop, p.k_stop])
    c = 4 * p.beta_e / p.V_t
    flow_slope = p.C_d * p.w * p.xv_max / math.sqrt(p.rho) / math.sqrt(p.dp_lam)
    modes["orifice pressure"] = np.array([-c * (flow_slope + p.C_tp)])
    a1, a2, a3 = design_coefficients(p)  # the hydraulic mode is that of the design model (5)
    modes["hydraulic"] = np.roots([1.0, a3, a2, a1])
    modes["bristles"] = np.roots([p.m, p.sigma_1 + p.sigma_2, p.sigma_0 + p.k])
    if p.friction_model == 1.0:
        modes["static friction"] = np.array([-(p.F_s / p.v_eps + p.sigma_2) / p.m])
    return modes


def _stable(lam: np.ndarray, h: float, method: str) -> bool:
    return bool(np.all(np.abs(_stability_function(h * lam.astype(complex), method)) <= 1.0 + 1e-12))


def max_stable_step(p: PlantVector, method: str) -> tuple[float, str]:
    """The largest stable step [s] of ``method`` on the plant's estimated modes, and the limiting mode.

    Found by bisection on the method's stability function |R(h·λ)| <= 1 for every mode of
    :func:`fastest_modes` (each mode's stable set of h is an interval from 0 for these
    explicit methods on decaying or lightly damped modes).
    """
    best, limiting = math.inf, ""
    for name, lam in fastest_modes(p).items():
        hi = 1.0
        if _stable(lam, hi, method):
            continue
        lo = 0.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if _stable(lam, mid, method):
                lo = mid
            else:
                hi = mid
        if lo < best:
            best, limiting = lo, name
    return best, limiting


def unstable_mode(p: PlantVector, h: float, method: str) -> str | None:
    """Name of the first plant mode on which ``method`` is unstable at step h, or None (cheap)."""
    for name, lam in fastest_modes(p).items():
        if not _stable(lam, h, method):
            return name
    return None


def check_step(p: PlantVector, h: float, method: str) -> None:
    """Raise :class:`ConfigError` if the integrator is unstable at step h on a plant mode."""
    for name, lam in fastest_modes(p).items():
        if not _stable(lam, h, method):
            h_max, _ = max_stable_step(p, method)
            raise ConfigError(
                "sim.h",
                f"step {h:g} s is too large for {method}: the {name} mode (|λ| = {np.max(np.abs(lam)):.4g} 1/s) "
                f"is unstable; use sim.h <= {h_max:.3g} s",
            )


@jit_inline
def _axpy(y, c, k):  # type: ignore[no-untyped-def]
    """y + c·k for 6-tuples (the state layout of plant.servo)."""
    return (y[0] + c * k[0], y[1] + c * k[1], y[2] + c * k[2], y[3] + c * k[3], y[4] + c * k[4], y[5] + c * k[5])


@jit_inline
def _rk_step(y, u, F, h, p, method):  # type: ignore[no-untyped-def]
    """One step h from the state tuple y (0 = RK4, 1 = Heun, 2 = explicit Euler); returns the new tuple."""
    k1 = derivatives(y, u, F, p)
    if method == 2:
        return _axpy(y, h, k1)
    if method == 1:
        k2 = derivatives(_axpy(y, h, k1), u, F, p)
        return _axpy(_axpy(y, 0.5 * h, k1), 0.5 * h, k2)
    k2 = derivatives(_axpy(y, 0.5 * h, k1), u, F, p)
    k3 = derivatives(_axpy(y, 0.5 * h, k2), u, F, p)
    k4 = derivatives(_axpy(y, h, k3), u, F, p)
    s = (
        k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0],
        k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1],
        k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2],
        k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3],
        k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4],
        k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5],
    )
    return _axpy(y, h / 6.0, s)


@jit_inline
def _bad_state(y, limits):  # type: ignore[no-untyped-def]
    """Index of the first non-finite or out-of-range state (tuple or array y), or −1."""
    for j in range(len(limits)):
        if not (abs(y[j]) <= limits[j]):  # also catches NaN
            return j
    return -1


@jit
def _log_row(row, t, ref, y, a, F_f, F_ext, u, co):  # type: ignore[no-untyped-def]
    """One log row: the BASE_SIGNALS in their order, then the controller signals."""
    row[0] = t
    row[1] = ref[0]
    row[2] = ref[1]
    row[3] = ref[2]
    row[4] = y[0]
    row[5] = y[1]
    row[6] = a
    row[7] = y[2]
    row[8] = y[4]
    row[9] = y[5]
    row[10] = y[3]
    row[11] = u
    row[12] = F_f
    row[13] = F_ext
    for j in range(co.shape[0]):
        row[N_BASE + j] = co[j]


@jit
def _run_kernel(  # type: ignore[no-untyped-def]
    y0, p, pd, cv, cs, ref, f_ext, u_open, noise, fz, dmat, h, n_sub, n_samples, log_every, method, limits, log
):
    """The compiled hot loop. Returns (rows logged, failed step or −1, index of bad state, final y).

    ``ref`` has shape (n_samples + 1, 4); ``f_ext`` length n_samples·n_sub + 1; ``log`` is
    preallocated (rows, len(ALL_SIGNALS)).
    """
    ya = y0.copy()  # the state as an array, for the controller and the logs (updated per sample)
    y = as_tuple(ya)
    co = np.zeros(log.shape[1] - N_BASE)
    u_max = p.u_max
    n_log = 0
    to_log = 0  # integration steps until the next logged row (a countdown: no modulo per step)
    for k in range(n_samples + 1):
        i0 = k * n_sub
        for j in range(N_STATES):
            ya[j] = y[j]
        a, F_f = plant_outputs(ya, f_ext[i0], p)
        u_cmd = controller_step(k, cv, cs, ya, a, ref[k], noise[k], u_open[k], fz, pd, dmat, co)
        u = min(max(u_cmd, -u_max), u_max)
        if k == n_samples:
            if to_log == 0 and n_log < log.shape[0]:
                _log_row(log[n_log], i0 * h, ref[k], ya, a, F_f, f_ext[i0], u, co)
                n_log += 1
            break
        for j in range(n_sub):
            i = i0 + j
            if to_log == 0:
                if n_log < log.shape[0]:
                    if j > 0:
                        for q in range(N_STATES):
                            ya[q] = y[q]
                        a, F_f = plant_outputs(ya, f_ext[i], p)
                    _log_row(log[n_log], i * h, ref[k], ya, a, F_f, f_ext[i], u, co)
                    n_log += 1
                to_log = log_every
            to_log -= 1
            y = _rk_step(y, u, f_ext[i], h, p, method)
            # one fused test per step (NaN fails every comparison); locate the state only on failure
            if not (
                abs(y[0]) <= limits[0] and abs(y[1]) <= limits[1] and abs(y[2]) <= limits[2]
                and abs(y[3]) <= limits[3] and abs(y[4]) <= limits[4] and abs(y[5]) <= limits[5]
            ):
                bad = _bad_state(y, limits)
                for q in range(N_STATES):
                    ya[q] = y[q]
                return n_log, i + 1, bad, ya
    for q in range(N_STATES):
        ya[q] = y[q]
    return n_log, -1, -1, ya


def state_limits(p: PlantVector) -> np.ndarray:
    """Bounds beyond which a state means the run diverged (far outside any physical motion)."""
    M = _DIVERGENCE_MULTIPLE
    return np.array(
        [
            2.0 * p.x_stop,  # through an end stop
            M,  # m/s
            M * p.P_s,
            M * max(p.F_s, p.F_c) / p.sigma_0,  # the LuGre state never exceeds g(v) <= F_s/sigma_0
            M * p.xv_max,
            M * max(p.xv_rate_max, p.omega_v * p.xv_max),
        ]
    )


@dataclasses.dataclass(frozen=True)
class PreparedRun:
    """Everything the compiled kernel needs, as arrays (built once; reusable by batch runs)."""

    y0: np.ndarray
    p: PlantVector
    pd: PlantVector
    cv: Any
    ref: np.ndarray
    f_ext: np.ndarray
    u_open: np.ndarray
    noise: np.ndarray
    fz: Any
    dmat: np.ndarray
    h: float
    n_sub: int
    n_samples: int
    log_every: int
    method: int
    limits: np.ndarray
    n_rows: int


def prepare(
    plant: PlantParams,
    controller: ControllerSpec,
    reference: Any = None,
    disturbance: Any = None,
    sim: SimConfig | None = None,
    *,
    design: PlantParams | None = None,
    fuzzy_system: Any = None,
) -> PreparedRun:
    """Validate the combination and tabulate inputs on the time grids (no simulation yet)."""
    sim = sim or SimConfig()
    reference = reference if reference is not None else Constant(sim.x0)
    disturbance = disturbance if disturbance is not None else NoForce()
    design = design or plant
    Ts = controller.sampling.Ts
    n_sub = ticks_per_sample(Ts, sim.h)
    n_samples = round(sim.t_end / Ts)
    if n_samples < 1 or abs(n_samples * Ts - sim.t_end) > 1e-9 * sim.t_end:
        raise ConfigError(
            "sim.t_end", f"must be an integer multiple of controller.Ts = {Ts:g} s, got {sim.t_end:g} s"
        )
    p = plant.vector()
    check_step(p, sim.h, sim.method)
    n_steps = n_samples * n_sub
    k = np.arange(n_samples + 1)
    t_samples = k * Ts
    ref = np.ascontiguousarray(np.asarray(reference.evaluate(t_samples), float).T)
    f_ext = np.asarray(disturbance.force(np.arange(n_steps + 1) * sim.h), float)
    if not (np.all(np.isfinite(ref)) and np.all(np.isfinite(f_ext))):
        raise ConfigError("reference", "the reference or disturbance evaluates to non-finite values")
    ol = controller.law(OpenLoopConfig)
    u_open = ol.voltage(t_samples) if ol is not None else np.zeros(n_samples + 1)
    if not np.all(np.isfinite(u_open)):
        raise ConfigError("controller", "the prescribed voltage has non-finite values")
    log_every = sim.log_every or n_sub
    n_rows = n_steps // log_every + 1
    fz = (fuzzy_system or paper_fuzzy_pi()).compile()
    return PreparedRun(
        y0=initial_state(sim.x0),
        p=p,
        pd=design.vector(),
        cv=controller.vector(design),
        ref=ref,
        f_ext=f_ext,
        u_open=np.asarray(u_open, float),
        noise=controller.measurement.noise_table(n_samples + 1),
        fz=fz,
        dmat=controller.measurement.differentiator_matrices(Ts),
        h=sim.h,
        n_sub=n_sub,
        n_samples=n_samples,
        log_every=log_every,
        method=METHODS.index(sim.method),
        limits=state_limits(p),
        n_rows=n_rows,
    )


@dataclasses.dataclass(frozen=True)
class RawRun:
    """Output of the kernel: the logged table and how the run ended."""

    log: np.ndarray
    status: Status
    message: str
    y_final: np.ndarray


def run_prepared(run: PreparedRun) -> RawRun:
    """Execute the compiled kernel on a prepared run."""
    log = np.full((run.n_rows, len(ALL_SIGNALS)), np.nan)
    cs = initial_controller_state()
    n_log, fail_step, bad, y = _run_kernel(
        run.y0, run.p, run.pd, run.cv, cs, run.ref, run.f_ext, run.u_open, run.noise, run.fz, run.dmat,
        run.h, run.n_sub, run.n_samples, run.log_every, run.method, run.limits, log,
    )
    log = log[:n_log]
    if fail_step < 0:
        return RawRun(log, Status.COMPLETED, "completed", y)
    return RawRun(log, Status.DIVERGED, divergence_message(fail_step * run.h, y, bad, run.limits), y)


def divergence_message(t: float, y: np.ndarray, bad: int, limits: np.ndarray) -> str:
    state = ", ".join(f"{n}={v:.4g} {u}" for n, v, u in zip(STATE_NAMES, y, STATE_UNITS))
    what = STATE_NAMES[bad]
    why = "is not finite" if not np.isfinite(y[bad]) else f"left its range ±{limits[bad]:.3g} {STATE_UNITS[bad]}"
    return f"diverged at t = {t:.6g} s: state {what} {why}; state: {state}"


def build_result(
    raw: RawRun,
    controller: ControllerSpec,
    config: dict[str, Any],
) -> Result:
    """Wrap a kernel output as a :class:`Result` with the controller's own signals and provenance."""
    keep = {name for name, _ in BASE_SIGNALS} | set(controller.signal_names())
    signals = {}
    units = {}
    for j, (name, unit) in enumerate(ALL_SIGNALS):
        if name in keep:
            signals[name] = raw.log[:, j].copy()
            units[name] = unit
    meta = {
        "ehservo_version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "status": raw.status.value,
        "message": raw.message,
        "config": config,
    }
    return Result(signals=signals, units=units, meta=meta)


def simulate(
    plant: PlantParams | None = None,
    controller: ControllerSpec | None = None,
    reference: Any = None,
    disturbance: Any = None,
    sim: SimConfig | None = None,
    *,
    design: PlantParams | None = None,
    fuzzy_system: Any = None,
    config: dict[str, Any] | None = None,
) -> Result:
    """Simulate the full plant under a sampled controller; see the module docstring for timing.

    Parameters
    ----------
    plant:
        The simulated plant (default: the paper's :meth:`PlantParams.default`).
    controller:
        The controller (default: the paper's SMC+FB).
    reference, disturbance:
        Objects with ``evaluate(t) -> (4, n)`` and ``force(t) -> (n,)`` (default: hold x0, no force).
    sim:
        Numerics.
    design:
        Parameters the controller was designed for (default: ``plant``); differ for robustness studies.
    config:
        Resolved configuration to record in the result (the scenario loader fills it).
    """
    plant = plant or PlantParams.default()
    controller = controller or ControllerSpec.from_config({"type": "smc+fuzzy"})
    sim = sim or SimConfig()
    run = prepare(plant, controller, reference, disturbance, sim, design=design, fuzzy_system=fuzzy_system)
    raw = run_prepared(run)
    if config is None:
        config = {
            "plant": plant.to_flat(),
            "controller": controller.to_config(),
            "sim": to_mapping(sim),
            "reference": _describe(reference),
            "disturbance": _describe(disturbance),
        }
    return build_result(raw, controller, config)


def _describe(obj: Any) -> Any:
    if obj is None:
        return None
    to_config = getattr(obj, "to_config", None)
    return to_config() if callable(to_config) else repr(obj)


def simulate_reference(
    plant: PlantParams | None = None,
    controller: ControllerSpec | Controller | None = None,
    reference: Any = None,
    disturbance: Any = None,
    sim: SimConfig | None = None,
    *,
    design: PlantParams | None = None,
    solver: str = "Radau",
    rtol: float = 1e-9,
    atol_scale: float = 1e-9,
) -> Result:
    """The same closed loop, driven from Python, between controller samples.

    ``controller`` is a :class:`ControllerSpec` (run through :class:`CompiledController`, the
    same compiled law as :func:`simulate`) or any object following the
    :class:`~ehservo.controllers.base.Controller` protocol (a user's own controller).
    ``solver`` is a ``scipy.integrate.solve_ivp`` method ("Radau", "LSODA", "BDF", "RK45",
    ...), restarted at every sample because u jumps there, with per-state absolute
    tolerances ``atol_scale`` × the state's typical magnitude; or ``"fixed"`` for the
    engine's fixed-step integrator ``sim.method`` at step ``sim.h`` (the external force
    then held per step exactly as in :func:`simulate`). With scipy solvers the force is
    held at its value at each sample (exact for steps at sample instants). Logs once per
    sample. This is the verification path, and how a Python user would otherwise write it.
    """
    from scipy.integrate import solve_ivp

    from ehservo.controllers.compiled import CompiledController
    from ehservo.plant.servo import STATE_SCALES, rhs

    plant = plant or PlantParams.default()
    if controller is None:
        controller = ControllerSpec.from_config({"type": "smc+fuzzy"})
    sim = sim or SimConfig()
    if isinstance(controller, ControllerSpec):
        spec = controller
        ctrl: Controller = CompiledController(spec, design or plant, n_samples=round(sim.t_end / spec.sampling.Ts) + 1)
    else:
        ctrl = controller
        spec = ControllerSpec.from_config({"type": "open-loop", "Ts": ctrl.Ts, "signal": "step", "amp": 0.0})
    run = prepare(plant, spec, reference, disturbance, sim, design=design)
    ctrl.reset()
    Ts = ctrl.Ts
    y = run.y0.copy()
    rows = np.full((run.n_samples + 1, len(ALL_SIGNALS)), np.nan)
    co = np.zeros(N_CTRL_SIGNALS)
    names = [n for n, _ in CTRL_SIGNALS]
    atol = atol_scale * np.asarray(STATE_SCALES)
    status, message = Status.COMPLETED, "completed"
    p = run.p
    for k in range(run.n_samples + 1):
        i0 = k * run.n_sub
        F_k = float(run.f_ext[i0])
        a, F_f = plant_outputs(y, F_k, p)
        u = min(max(ctrl.step(k, y, a, run.ref[k]), -p.u_max), p.u_max)
        for name, value in ctrl.signals().items():
            if name in names:
                co[names.index(name)] = value
        _log_row(rows[k], k * Ts, run.ref[k], y, a, F_f, F_k, u, co)
        if k == run.n_samples:
            break
        if solver == "fixed":
            yt = tuple(y)
            for j in range(run.n_sub):
                yt = _rk_step(yt, u, run.f_ext[i0 + j], run.h, p, run.method)
            y = np.array(yt)
            ok = _bad_state(y, run.limits) < 0
            why = "" if ok else divergence_message((k + 1) * Ts, y, max(_bad_state(y, run.limits), 0), run.limits)
        else:
            def fun(t: float, yy: np.ndarray, u: float = u, F: float = F_k) -> np.ndarray:
                return rhs(t, yy, u, F, p)

            sol = solve_ivp(fun, (k * Ts, (k + 1) * Ts), y, method=solver, rtol=rtol, atol=atol)
            ok = bool(sol.success) and bool(np.all(np.isfinite(sol.y[:, -1])))
            why = f"reference solver failed at t = {k * Ts:.6g} s: {sol.message}"
            if ok:
                y = sol.y[:, -1].copy()
        if not ok:
            status, message = Status.DIVERGED, why
            rows = rows[: k + 1]
            break
    raw = RawRun(rows, status, message, y)
    return build_result(raw, spec, {"solver": solver, "rtol": rtol, "atol_scale": atol_scale})


__all__ = [
    "ALL_SIGNALS",
    "METHODS",
    "N_STATES",
    "SimConfig",
    "check_step",
    "max_stable_step",
    "prepare",
    "run_prepared",
    "simulate",
    "simulate_reference",
    "unstable_mode",
]
