"""Can the plant follow a reference? The voltage it needs, estimated with the reduced design model.

:func:`check_feasibility` is how the paper chose its velocity and acceleration limits ("taking
into account u_max = 10 V", paper §6). The plant model supplies what is its own: its design
model (5), its operating limits and its steady-state friction (:func:`steady_friction`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ehservo.errors import ConfigError
from ehservo.inputs.base import FloatArray, Reference
from ehservo.inputs.waveforms import Sine

__all__ = ["START_TOL", "Feasibility", "check_feasibility", "steady_friction"]

#: Velocity step [m/s] of the central difference for the friction slope dF_f/dv: well
#: below the Stribeck velocity (0.1 m/s; truncation error ∝ (δv/v_s)²) and well above
#: rounding (∝ ε·F_s/δv ≈ 3e-8 N·s/m).
_FRICTION_DV = 1e-6

#: Window [s] used for a reference that never moves (Constant): its demand is constant.
_REST_WINDOW = 1.0


@dataclasses.dataclass(frozen=True)
class Feasibility:
    """Control voltage a reference needs, estimated with the reduced design model.

    Attributes
    ----------
    u_peak:
        Peak ``|u|`` over the window [V] (``inf`` if the load pressure would reach the supply
        pressure, i.e. the force exceeds the stall force).
    t_peak:
        Time of the peak [s].
    u_max:
        Saturation limit of the valve input [V].
    fits:
        ``u_peak <= u_max``.
    margin:
        ``u_max / u_peak`` (> 1 means headroom; ``inf`` for a reference at rest at 0).
    v_peak, a_peak, j_peak:
        Peak ``|ẋ_d|`` [m/s], ``|ẍ_d|`` [m/s²], ``|x⃛_d|`` [m/s³].
    reasons:
        Why the reference is infeasible besides the voltage (it leaves the stroke, or it
        does not start where the plant is at rest); empty when it fits.
    t, u:
        The evaluation grid [s] and the voltage along it [V] (for plotting).
    """

    u_peak: float
    t_peak: float
    u_max: float
    fits: bool
    margin: float
    v_peak: float
    a_peak: float
    j_peak: float
    reasons: tuple[str, ...] = ()
    t: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(0), repr=False, compare=False)
    u: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(0), repr=False, compare=False)


#: a reference "starts at the plant's rest state" within these tolerances (position [m],
#: velocity [m/s], acceleration [m/s²]): far below a fine encoder count and anything a
#: trajectory generator produces on purpose
START_TOL = (1e-9, 1e-9, 1e-9)


def steady_friction(model: Any, params: Any) -> Callable[[FloatArray], Any]:
    """The steady-state friction force F_f(v) [N] of ``model`` with ``params``, as a function of velocity.

    The plant model's own ``steady_friction(params, v)`` if it defines one (the hook a plant
    model provides when its friction is not the shared LuGre model); otherwise the steady state
    (Stribeck + viscous) of its ``friction`` parameter group,
    :func:`ehservo.plant.friction.steady_state_friction`, as both built-in plants have.
    """
    own = getattr(model, "steady_friction", None)
    if callable(own):
        return lambda v: own(params, v)
    from ehservo.plant.friction import steady_state_friction

    group = params.friction
    return lambda v: steady_state_friction(v, group)


def _friction_slope(v: FloatArray, force: Callable[[FloatArray], Any]) -> FloatArray:
    """dF_f/dv of the steady-state friction ``force(v)`` [N·s/m], away from the jump at v = 0.

    The Stribeck curve is odd in v, so its slope is even: it is evaluated on the positive
    side at max(``|v|``, 2δv), which gives the one-sided limit at v = 0 instead of the
    infinite slope of the sign jump (see :func:`check_feasibility`).
    """
    w = np.maximum(np.abs(v), 2.0 * _FRICTION_DV)
    hi = np.asarray(force(w + _FRICTION_DV), dtype=np.float64)
    lo = np.asarray(force(w - _FRICTION_DV), dtype=np.float64)
    return (hi - lo) / (2.0 * _FRICTION_DV)


def check_feasibility(
    reference: Reference,
    params: Any = None,
    t_end: float | None = None,
    n: int = 2001,
    *,
    disturbance: Any = None,
    x0: float | None = None,
    model: Any = None,
) -> Feasibility:
    """Estimate the control voltage ``reference`` needs and whether the plant can follow it.

    With the reduced design model (paper eq. 5, corrected: docs/design-notes.md §2),
    x⃛ = −a1·x − a2·ẋ − a3·ẍ + b·u + d, the voltage that makes the plant follow the
    reference exactly is

        u = (x⃛_d + a1·x_d + a2·ẋ_d + a3·ẍ_d − d) / b(P_L, sgn x_v),

    with the load pressure from the force balance P_L = (m·ẍ_d + k·x_d + F_f(ẋ_d) + F_ext)/A,
    the steady-state (Stribeck + viscous) friction F_f, the external force F_ext of
    ``disturbance`` (if given) and d = −(a3/m)·(F_f + F_ext) − (dF_f/dt + dF_ext/dt)/m.
    Since x_v = k_v·u and b > 0, sgn x_v = sgn(numerator). dF_f/dt = (dF_f/dv)·ẍ_d by the
    chain rule; the impulses of jumps (friction at a velocity reversal, a step force) are
    ignored — the plant absorbs them as finite transients — so such a jump shows as a jump
    of u between its one-sided values.

    Besides the voltage, a reference is infeasible if it leaves the stroke (the end stops
    of the plant model's operating limits) or if it does not start at the plant's initial
    state: the plant starts at rest at ``x0``, so x_d(0) = x0, ẋ_d(0) = ẍ_d(0) = 0 are
    required (a sine with phase 0 demands 0.126 m/s at t = 0 from a piston at rest).

    Parameters
    ----------
    reference:
        The reference to check.
    params:
        Plant parameters (a ParameterSet of ``model``); default the paper's set.
    t_end:
        End of the window [0, t_end] [s]; default the reference's ``end_time`` (one
        period for a :class:`Sine`; 1 s for a reference that never moves).
    n:
        Number of evaluation points (≥ 2).
    disturbance:
        External force profile (``force(t) -> N``) to include; default none.
    x0:
        Initial piston position [m]; default x_d(0) (no start check on position).
    model:
        Plant model class (default the registered ``"symmetric"``, the paper's plant); it
        provides its design model, its operating limits and its friction (:func:`steady_friction`).

    Returns
    -------
    Feasibility
    """
    # Imported here, not at module level: the plant modules are heavier (numba) and the
    # references must stay usable (and importable by them) without the plant stack.
    from ehservo.plant.base import plant_model

    model = model or plant_model("symmetric")
    p = model.Params.default() if params is None else params
    if t_end is None:
        end = float(getattr(reference, "end_time", math.nan))
        if math.isinf(end) and isinstance(reference, Sine):
            end = reference.period
        if not math.isfinite(end):
            raise ConfigError("t_end", "this reference has no end time; pass t_end [s] > 0")
        t_end = end if end > 0.0 else _REST_WINDOW
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0.0):
        raise ConfigError("t_end", f"must be a finite number in (0, inf) s, got {t_end!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ConfigError("n", f"must be an integer in [2, inf), got {n!r}")

    dm = model.design_model(p)
    limits = model.operating_limits(p)
    t = np.linspace(0.0, float(t_end), n)
    x, v, a, j = reference.evaluate(t)
    friction_force = steady_friction(model, p)
    friction = np.asarray(friction_force(v), dtype=np.float64)
    dfriction_dt = _friction_slope(v, friction_force) * a
    if disturbance is not None:
        f_ext = np.asarray(disturbance.force(t), dtype=np.float64)
        df_ext = np.gradient(f_ext, t)
        df_ext[np.abs(np.diff(f_ext, prepend=f_ext[0])) > 0] = 0.0  # a jump's impulse is ignored (see above)
        df_ext[np.abs(np.diff(f_ext, append=f_ext[-1])) > 0] = 0.0
    else:
        f_ext = np.zeros_like(t)
        df_ext = np.zeros_like(t)
    load = friction + f_ext
    p_load = (dm.m * a + dm.k * x + load) / dm.A
    d = np.asarray(dm.disturbance(load, dfriction_dt + df_ext), dtype=np.float64)
    numerator = j + dm.a1 * x + dm.a2 * v + dm.a3 * a - d
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.asarray(dm.b(p_load, np.sign(numerator)), dtype=np.float64)
        valid = np.isfinite(b) & (b > 0.0) & (np.abs(p_load) < dm.P_s)
        # |P_L| >= P_s: no valve opening can produce the flow, the reference is infeasible.
        u = np.where(valid, numerator / np.where(valid, b, 1.0), np.inf)
    k_peak = int(np.argmax(np.abs(u)))
    u_peak = float(abs(u[k_peak]))
    u_max = float(limits.u_max)
    reasons = []
    if float(np.max(x)) > limits.x_max or float(np.min(x)) < limits.x_min:
        reasons.append(
            f"the reference leaves the stroke [{limits.x_min * 1e3:g}, {limits.x_max * 1e3:g}] mm "
            f"(it spans [{float(np.min(x)) * 1e3:.4g}, {float(np.max(x)) * 1e3:.4g}] mm)"
        )
    # a step inside the window, or at t = 0 (x_d(0) is already the level after it)
    if getattr(reference, "discontinuous", False) and (np.ptp(x) > 0.0 or getattr(reference, "x0", x[0]) != x[0]):
        reasons.append("the reference jumps (a step): no plant follows a jump, and its zero derivatives say "
                       "nothing of the voltage it takes; use a quintic, septic or scurve move")
    start = float(x[0]) if x0 is None else float(x0)
    for name, value, target, tol, unit in (
        ("x_d(0)", float(x[0]), start, START_TOL[0], "m"),
        ("v_d(0)", float(v[0]), 0.0, START_TOL[1], "m/s"),
        ("a_d(0)", float(a[0]), 0.0, START_TOL[2], "m/s^2"),
    ):
        if abs(value - target) > tol:
            reasons.append(f"the plant starts at rest at x0 = {start:g} m but {name} = {value:.4g} {unit}")
    return Feasibility(
        u_peak=u_peak,
        t_peak=float(t[k_peak]),
        u_max=u_max,
        fits=bool(u_peak <= u_max) and not reasons,
        margin=u_max / u_peak if u_peak > 0.0 else math.inf,
        v_peak=float(np.max(np.abs(v))),
        a_peak=float(np.max(np.abs(a))),
        j_peak=float(np.max(np.abs(j))),
        reasons=tuple(reasons),
        t=t,
        u=u,
    )
