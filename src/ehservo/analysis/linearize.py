"""Linearise a scenario's plant at an operating point: a named ``control.StateSpace``.

``linearize(scenario, at=...)`` differentiates the *compiled* right-hand side and outputs
of the scenario's plant model (the generated kernel's ``rhs(t, y, u, F, p)`` and
``output_array(y, F, p)``, the same code every run integrates) by central finite
differences and returns

    dδy/dt = A·δy + B·[δu, δF_ext],     δout = C·δy + D·[δu, δF_ext]

with the model's state names, inputs ``u`` [V] and ``F_ext`` [N] and the model's outputs
(x, v, a, p_L, ...). python-control is an optional dependency (``pip install
'ehservo[control]'``); :func:`jacobians` gives the same matrices as numpy arrays without it.

Operating point (``at``):

- ``None`` (default): **steady sliding** at :data:`DEFAULT_VELOCITY` at the scenario's
  initial position ``sim.x0`` (see :func:`sliding_point`);
- a number ``T`` [s]: the state and the held valve voltage and force of a run of the
  scenario at the logged time ``T``;
- a mapping by name: either *every* state (plus optionally ``u`` and ``F_ext``, default
  0), an explicit point; or only some of ``x``, ``v``, ``F_ext``: steady sliding at that
  velocity and position, the other states and ``u`` solved for;
- an :class:`OperatingPoint`.

Non-smooth spots. The plant is not differentiable everywhere: the orifice flow switches
with sgn(x_v) at a closed spool, LuGre friction has ``|v|`` at v = 0 (at rest the bristles act
as a stiff spring: presliding), the valve voltage saturates at ±u_max and the spool
velocity has a rate limit. A Jacobian across such a spot depends on the step and means
little; steady sliding at a small velocity is smooth in every state (the spool is a little
open, the piston moves, nothing is at a limit), which is why it is the default. Every
linearisation reports its **step sensitivity** (:attr:`Jacobians.sensitivity`): the
largest relative change of any entry when the steps are multiplied and divided by
:data:`SENSITIVITY_FACTOR` (a spot *near* the point), and its **asymmetry**
(:attr:`Jacobians.asymmetry`): forward against backward differences, O(step) where the
plant is smooth but O(1) on a kink *at* the point, which central differences alone would
hide (they average the two slopes of ``|v|`` or sgn(x_v) whatever the step).
:meth:`Jacobians.warnings` turns both into messages.

Steps. State i is perturbed by ±``rel_step``·scale_i, where scale_i is the state's
declared typical magnitude (:class:`~ehservo.plant.base.StateInfo`): states span ten
orders of magnitude (p_L ~ 1e7 Pa, z ~ 1e-4 m), so one absolute step would be far too
small for some and too large for others. ``u`` is perturbed by ``rel_step``·u_max and
``F_ext`` by ``rel_step``·:data:`FORCE_SCALE`. The default ``rel_step`` = 1e-6 balances
the truncation error of central differences (∝ step², ~1e-12 relative) against rounding
(∝ 1e-16/step, ~1e-10 relative); on the paper's plant at steady sliding the matrices
change by less than 1e-6 (relative) for steps from 1e-7 to 1e-5
(``tests/integration/test_linearize.py``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.errors import ConfigError, EhservoError

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

#: default operating point: steady sliding at this piston velocity [m/s] (small, but far
#: enough from v = 0 that LuGre friction is smooth and the spool is clearly open)
DEFAULT_VELOCITY = 0.01
#: default relative finite-difference step (of each state's scale, of u_max, of FORCE_SCALE)
REL_STEP = 1e-6
#: scale of the external force for its finite-difference step [N]
FORCE_SCALE = 1e3
#: the step sensitivity compares steps multiplied and divided by this factor
SENSITIVITY_FACTOR = 10.0
#: entries smaller than this fraction of the largest (scaled) entry count as zero in the sensitivity
SENSITIVITY_FLOOR = 1e-9
#: a step sensitivity above this is reported as a warning (a non-smooth spot nearby)
SENSITIVITY_WARN = 1e-4
#: forward and backward differences differing by more than this (relative) mark a kink at the point
KINK_WARN = 1e-2
#: steady sliding: residual of the solved derivatives, relative to each state's scale per second
SLIDING_TOL = 1e-9

INPUTS = ("u", "F_ext")
INPUT_UNITS = ("V", "N")

CONTROL_MISSING = "python-control is not installed: pip install 'ehservo[control]'"


def _control() -> Any:
    try:
        import control
    except ImportError:
        raise EhservoError(CONTROL_MISSING) from None
    return control


@dataclasses.dataclass(frozen=True)
class OperatingPoint:
    """A state (by the model's state order), the valve voltage u [V] and the force F_ext [N].

    ``how`` says where it comes from (for reports); ``dy`` is the state derivative at the
    point: the linear model describes small deviations only where it is ~0 (an equilibrium)
    or, for steady sliding, zero except dx/dt.
    """

    y: np.ndarray
    u: float
    F_ext: float
    how: str
    dy: np.ndarray

    def as_dict(self, names: tuple[str, ...]) -> dict[str, float]:
        return {**{n: float(v) for n, v in zip(names, self.y)}, "u": self.u, "F_ext": self.F_ext}


@dataclasses.dataclass(frozen=True)
class Jacobians:
    """The linearisation as numpy arrays, with names, units, operating point and step check."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    state_units: tuple[str, ...]
    outputs: tuple[str, ...]
    output_units: tuple[str, ...]
    point: OperatingPoint
    rel_step: float
    sensitivity: float
    asymmetry: float
    scales: np.ndarray

    def warnings(self) -> list[str]:
        """What makes this linearisation doubtful (a kink at or near the point, a point that is not steady)."""
        out = []
        if self.asymmetry > KINK_WARN:
            out.append(f"forward and backward differences differ by {self.asymmetry:.3g} (relative): the point "
                       f"sits on a non-smooth spot (closed spool, v = 0, saturation or rate limit)")
        if self.sensitivity > SENSITIVITY_WARN:
            out.append(f"the Jacobians change by {self.sensitivity:.3g} (relative) with the step: a non-smooth "
                       f"spot is near the point")
        return out

    @property
    def inputs(self) -> tuple[str, ...]:
        return INPUTS

    def state_space(self, name: str = "plant") -> Any:
        """The named ``control.StateSpace`` (needs python-control)."""
        ct = _control()
        return ct.ss(self.A, self.B, self.C, self.D, states=list(self.states), inputs=list(INPUTS),
                     outputs=list(self.outputs), name=name)

    def poles(self) -> list[dict[str, Any]]:
        """Eigenvalues of A with natural frequency, damping and the state dominating each mode.

        The dominant state is the largest component of the eigenvector in scaled states
        (each divided by its typical magnitude), so it names the mode: "x_v" for the valve,
        "p_L"/"v" for the hydraulic pair, "z" for the bristles.
        """
        return pole_table(self.A, self.states, self.scales)

    def to_jsonable(self) -> dict[str, Any]:
        units = dict(zip(self.states, self.state_units))
        return {
            "states": [{"name": n, "unit": u} for n, u in zip(self.states, self.state_units)],
            "inputs": [{"name": n, "unit": u} for n, u in zip(INPUTS, INPUT_UNITS)],
            "outputs": [{"name": n, "unit": u} for n, u in zip(self.outputs, self.output_units)],
            "operating_point": {
                "how": self.point.how,
                "values": self.point.as_dict(self.states),
                "units": {**units, "u": "V", "F_ext": "N"},
                "state_derivative": {n: float(d) for n, d in zip(self.states, self.point.dy)},
            },
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "matrix_units": "A[i][j]: unit(state i)/(s*unit(state j)); B[i][j]: unit(state i)/(s*unit(input j)); "
            "C[i][j]: unit(output i)/unit(state j); D[i][j]: unit(output i)/unit(input j)",
            "finite_differences": {
                "method": "central",
                "rel_step": self.rel_step,
                "steps": "rel_step * each state's scale, rel_step * u_max for u, rel_step * 1e3 N for F_ext",
                "sensitivity": self.sensitivity,
                "asymmetry": self.asymmetry,
                "asymmetry_definition": "largest relative difference of an entry between forward and backward "
                "differences (O(step) where smooth, O(1) on a kink)",
                "warnings": self.warnings(),
                "sensitivity_definition": f"largest relative change of an entry for steps x{SENSITIVITY_FACTOR:g} "
                f"and /{SENSITIVITY_FACTOR:g}",
            },
        }


def pole_table(A: np.ndarray, names: tuple[str, ...], scales: np.ndarray) -> list[dict[str, Any]]:
    """Eigenvalues of A (sorted by natural frequency) with ω_n [rad/s], f_n [Hz], ζ and dominant state."""
    lam, vec = np.linalg.eig(A)
    rows = []
    for i in np.argsort(np.abs(lam), kind="stable"):
        s = complex(lam[i])
        wn = abs(s)
        zeta = -s.real / wn if wn > 0 else 1.0
        comp = np.abs(vec[:, i]) / scales
        rows.append({
            "real": s.real, "imag": s.imag, "omega_n": wn, "f_n": wn / (2 * math.pi), "damping": zeta,
            "dominant_state": names[int(np.argmax(comp))],
        })
    return rows


@dataclasses.dataclass(frozen=True)
class _Plant:
    """What differentiating needs: the compiled functions, parameters, names and scales."""

    module: Any
    p: Any
    names: tuple[str, ...]
    units: tuple[str, ...]
    scales: np.ndarray
    out_names: tuple[str, ...]
    out_units: tuple[str, ...]
    u_max: float

    def rhs(self, y: np.ndarray, u: float, F: float) -> np.ndarray:
        return np.asarray(self.module.rhs(0.0, np.ascontiguousarray(y, float), float(u), float(F), self.p), float)

    def out(self, y: np.ndarray, F: float) -> np.ndarray:
        return np.asarray(self.module.output_array(np.ascontiguousarray(y, float), float(F), self.p), float)


def _plant(sc: Scenario) -> _Plant:
    from ehservo.sim.engine import prepare

    run = prepare(sc)
    model = sc.plant_model
    return _Plant(
        module=run.module, p=run.p, names=model.state_names(), units=tuple(s.unit for s in model.states),
        scales=np.asarray(model.state_scales(), float), out_names=tuple(s.name for s in model.outputs),
        out_units=tuple(s.unit for s in model.outputs), u_max=float(run.u_max),
    )


# --------------------------------------------------------------------------------------
# operating points
# --------------------------------------------------------------------------------------
def _index(pl: _Plant, name: str) -> int:
    if name not in pl.names:
        raise ConfigError("at", f"the plant model has no state {name!r} (states: {', '.join(pl.names)})")
    return pl.names.index(name)


def _sliding(pl: _Plant, v: float, x: float, F_ext: float) -> OperatingPoint:
    """Steady sliding: x and v given, every other state and u such that all derivatives but dx/dt vanish."""
    from scipy.optimize import root

    if not math.isfinite(v) or v == 0.0:
        raise ConfigError("at.v", f"steady sliding needs a non-zero velocity (v = 0 is the friction's "
                          f"non-smooth spot; give every state for an explicit point), got {v!r}")
    ix, iv = _index(pl, "x"), _index(pl, "v")
    free = [i for i in range(len(pl.names)) if i not in (ix, iv)]
    eqs = [i for i in range(len(pl.names)) if i != ix]
    if len(eqs) != len(free) + 1:  # pragma: no cover - a model always has x and v
        raise ConfigError("at", "cannot pose steady sliding for this model")

    def full(z: np.ndarray) -> tuple[np.ndarray, float]:
        y = np.zeros(len(pl.names))
        y[ix], y[iv] = x, v
        y[free] = z[:-1] * pl.scales[free]
        return y, float(z[-1]) * pl.u_max

    def residual(z: np.ndarray) -> np.ndarray:
        y, u = full(z)
        return pl.rhs(y, u, F_ext)[eqs] / pl.scales[eqs]

    z0 = np.zeros(len(free) + 1)
    z0[-1] = math.copysign(1e-3, v)
    sol = root(residual, z0, method="hybr", options={"xtol": 1e-14})
    y, u = full(sol.x)
    res = np.abs(residual(sol.x))
    if not (np.all(np.isfinite(res)) and float(np.max(res)) <= SLIDING_TOL * max(1.0, abs(v) / pl.scales[iv])):
        raise ConfigError("at", f"no steady sliding found at v = {v:g} m/s, x = {x:g} m, F_ext = {F_ext:g} N "
                          f"({sol.message.strip()}); give an explicit point or a time of a run")
    if abs(u) >= pl.u_max:
        raise ConfigError("at.v", f"steady sliding at v = {v:g} m/s needs u = {u:.4g} V, beyond the "
                          f"saturation ±{pl.u_max:g} V")
    return OperatingPoint(y, u, F_ext, f"steady sliding at v = {v:g} m/s, x = {x:g} m, F_ext = {F_ext:g} N",
                          pl.rhs(y, u, F_ext))


def _at_time(sc: Scenario, pl: _Plant, T: float) -> OperatingPoint:
    from ehservo.sim.engine import simulate
    from ehservo.sim.result import Status

    if not math.isfinite(T) or not 0.0 <= T <= sc.sim.t_end:
        raise ConfigError("at", f"the time must be within the run, 0 .. sim.t_end = {sc.sim.t_end:g} s, got {T!r}")
    r = simulate(sc)
    t = np.asarray(r["t"], float)
    k = int(np.argmin(np.abs(t - T)))
    dt = float(t[1] - t[0]) if t.size > 1 else sc.sim.t_end
    if abs(t[k] - T) > 1e-6 * dt:
        raise ConfigError("at", f"t = {T:g} s is not a logged time (rows every {dt:g} s; nearest {t[k]:.9g} s)")
    if r.status is not Status.COMPLETED and T >= t[-1]:
        raise ConfigError("at", f"the run did not reach t = {T:g} s: {r.meta.get('message', 'diverged')}")
    y = np.array([float(r[n][k]) for n in pl.names])
    u, F = float(r["u"][k]), float(r["F_ext"][k])
    return OperatingPoint(y, u, F, f"state of the run of {sc.name!r} at t = {T:g} s (u and F_ext held from then)",
                          pl.rhs(y, u, F))


def _resolve(sc: Scenario, pl: _Plant, at: Any) -> OperatingPoint:
    if at is None:
        return _sliding(pl, DEFAULT_VELOCITY, sc.sim.x0, 0.0)
    if isinstance(at, OperatingPoint):
        return at
    if isinstance(at, (int, float)) and not isinstance(at, bool):
        return _at_time(sc, pl, float(at))
    if not isinstance(at, Mapping):
        raise ConfigError("at", f"expected a time [s], a mapping by state name or None, got {type(at).__name__}")
    values: dict[str, float] = {}
    for key, val in at.items():
        if key not in (*pl.names, *INPUTS):
            from ehservo.config.fields import unknown_key_error

            raise unknown_key_error("at", str(key), (*pl.names, *INPUTS))
        try:
            values[key] = float(val)
        except (TypeError, ValueError):
            raise ConfigError(f"at.{key}", f"expected a number, got {val!r}") from None
        if not math.isfinite(values[key]):
            raise ConfigError(f"at.{key}", f"must be finite, got {val!r}")
    F = values.get("F_ext", 0.0)
    if all(n in values for n in pl.names):
        y = np.array([values[n] for n in pl.names])
        u = values.get("u", 0.0)
        return OperatingPoint(y, u, F, "explicit state and input", pl.rhs(y, u, F))
    if set(values) <= {"x", "v", "F_ext"}:
        return _sliding(pl, values.get("v", DEFAULT_VELOCITY), values.get("x", sc.sim.x0), F)
    missing = [n for n in pl.names if n not in values]
    raise ConfigError("at", f"give every state for an explicit point (missing: {', '.join(missing)}), or only "
                      f"x, v and F_ext for steady sliding")


# --------------------------------------------------------------------------------------
# Jacobians
# --------------------------------------------------------------------------------------
#: (weight of +step, weight of -step): central, forward and backward differences
_SIDES = {"central": (1.0, 1.0), "forward": (1.0, 0.0), "backward": (0.0, 1.0)}


def _fd(pl: _Plant, op: OperatingPoint, rel: float, how: str = "central") -> tuple[np.ndarray, ...]:
    """Finite-difference A, B, C, D; ``how``: central (the result), forward or backward (kink check)."""
    wp, wm = _SIDES[how]
    n, m = len(pl.names), len(pl.out_names)
    A, C = np.empty((n, n)), np.empty((m, n))
    B, D = np.empty((n, 2)), np.empty((m, 2))

    def diff(f: Any, x0: np.ndarray, j: int, d: float) -> np.ndarray:
        xp, xm = x0.copy(), x0.copy()
        xp[j] += wp * d
        xm[j] -= wm * d
        return np.asarray((f(xp) - f(xm)) / ((wp + wm) * d))

    for j in range(n):
        d = rel * pl.scales[j]
        A[:, j] = diff(lambda y: pl.rhs(y, op.u, op.F_ext), op.y, j, d)
        C[:, j] = diff(lambda y: pl.out(y, op.F_ext), op.y, j, d)
    inp = np.array([op.u, op.F_ext])
    B[:, 0] = diff(lambda w: pl.rhs(op.y, w[0], w[1]), inp, 0, rel * pl.u_max)
    D[:, 0] = 0.0  # the outputs are defined at a sample instant and do not depend on u (PlantModel.output)
    B[:, 1] = diff(lambda w: pl.rhs(op.y, w[0], w[1]), inp, 1, rel * FORCE_SCALE)
    D[:, 1] = diff(lambda w: pl.out(op.y, w[1]), inp, 1, rel * FORCE_SCALE)
    return A, B, C, D


def _scaled(pl: _Plant, mats: tuple[np.ndarray, ...]) -> np.ndarray:
    """All four matrices in scaled variables (states by their scale, u by u_max), flattened."""
    s = pl.scales
    si = np.array([pl.u_max, FORCE_SCALE])
    A, B, C, D = mats
    return np.concatenate([(A * s[None, :] / s[:, None]).ravel(), (B * si[None, :] / s[:, None]).ravel(),
                           (C * s[None, :]).ravel(), (D * si[None, :]).ravel()])


def _relative_change(pl: _Plant, ref_mats: tuple[np.ndarray, ...], other_mats: tuple[np.ndarray, ...]) -> float:
    """Largest change of an entry (scaled variables) relative to itself, entries below a floor counting as 0."""
    ref, other = _scaled(pl, ref_mats), _scaled(pl, other_mats)
    floor = SENSITIVITY_FLOOR * float(np.max(np.abs(ref))) if ref.size else 0.0
    return float(np.max(np.abs(other - ref) / np.maximum(np.abs(ref), max(floor, 1e-300))))


def _sensitivity(pl: _Plant, op: OperatingPoint, rel: float, base: tuple[np.ndarray, ...]) -> float:
    return max(_relative_change(pl, base, _fd(pl, op, rel * f)) for f in (SENSITIVITY_FACTOR, 1 / SENSITIVITY_FACTOR))


def _asymmetry(pl: _Plant, op: OperatingPoint, rel: float) -> float:
    """Forward vs backward differences: O(step) where smooth, O(1) on a kink (sgn, ``|v|``, a limit) at the point."""
    return _relative_change(pl, _fd(pl, op, rel, "forward"), _fd(pl, op, rel, "backward"))


def jacobians(scenario: Scenario, at: Any = None, rel_step: float = REL_STEP) -> Jacobians:
    """A, B, C, D of the scenario's plant at ``at`` (see the module docstring), as numpy arrays."""
    if not (0.0 < rel_step < 1e-2):
        raise ConfigError("rel_step", f"must be within (0, 1e-2), got {rel_step!r}")
    pl = _plant(scenario)
    op = _resolve(scenario, pl, at)
    if op.y.shape != (len(pl.names),):
        raise ConfigError("at", f"the operating point has {op.y.size} states, the model {len(pl.names)}")
    mats = _fd(pl, op, rel_step)
    A, B, C, D = mats
    if not all(np.all(np.isfinite(M)) for M in mats):
        raise ConfigError("at", f"the Jacobians are not finite at {op.as_dict(pl.names)}")
    J = Jacobians(A, B, C, D, states=pl.names, state_units=pl.units, outputs=pl.out_names, output_units=pl.out_units,
                  point=op, rel_step=rel_step, sensitivity=_sensitivity(pl, op, rel_step, mats),
                  asymmetry=_asymmetry(pl, op, rel_step), scales=pl.scales)
    return J


def linearize(scenario: Scenario, at: Any = None, rel_step: float = REL_STEP) -> Any:
    """The scenario's plant linearised at ``at``: a ``control.StateSpace`` with named signals.

    States are the plant model's (``symmetric``: x, v, p_L, z, x_v, v_v), inputs ``u`` [V]
    and ``F_ext`` [N], outputs the model's (x, v, a, p_L, F_f). ``at``: None (steady sliding
    at :data:`DEFAULT_VELOCITY`), a time of a run [s], a mapping by state name, or an
    :class:`OperatingPoint` (module docstring). Raises :class:`~ehservo.errors.EhservoError`
    if python-control is missing.
    """
    _control()
    return jacobians(scenario, at, rel_step).state_space(name=scenario.name or "plant")


__all__ = [
    "DEFAULT_VELOCITY",
    "FORCE_SCALE",
    "REL_STEP",
    "Jacobians",
    "OperatingPoint",
    "jacobians",
    "linearize",
    "pole_table",
]
