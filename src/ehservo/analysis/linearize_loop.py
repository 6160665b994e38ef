"""The sampled closed loop linearised at a rest point: discrete model, margins, S and T.

``linearize_loop(scenario)`` builds the discrete-time linear model of what the engine runs
at every controller sample k (:mod:`ehservo.sim.engine`):

    o_k = C_p·y_k                       plant outputs at the sample (x, v, a, p_L, ...)
    u_k = C_c·c_k + D_o·o_k + D_r·r_k   the controller: sensor stage, estimator, laws, saturation
    c_{k+1} = A_c·c_k + B_o·o_k + B_r·r_k
    y_{k+1} = Φ·y_k + Γ·u_k             the plant over one sample with u held (zero-order hold)

Φ = e^{A·Ts}, Γ = ∫_0^Ts e^{A·s} ds·B from the plant's Jacobians at the point
(:func:`ehservo.analysis.linearize.jacobians`) by ``scipy.signal.cont2discrete`` (ZOH);
the controller's matrices are central finite differences of the *compiled* controller
step (``ctrl_step_array`` and ``actuate`` of the generated kernel: every law, the
estimator, the sensor stage and the computation delay, whatever they are) with respect to
its state c (sensor/estimator state, law states, the last command and applied voltage),
the plant outputs and the reference (r, ṙ, r̈, r⃛). Sensor noise is a table indexed by k,
so it cancels in the differences; a quantiser (encoder count, ADC/DAC bits) is not
differentiable and is taken out of the linear model (its describing gain is 1), which is
reported.

The point: the loop **at rest** at ``x_op`` with the reference held there (every state
settled: the nonlinear loop is run for ``settle`` seconds from the plant's rest state
and the controller's initial state). With no load, the valve at a closed spool and
LuGre friction at v = 0 are smooth to first order (their kinks multiply p_L and z,
which are 0 there); a sliding-mode law is inside its boundary layer (sat(s/φ) linear).

The loop is broken at the plant input (the valve voltage): L(z) = −K(z)·P(z) with
P = C_p (zI − Φ)⁻¹ Γ and K the controller from o to u, negative feedback. From L:
gain margin (GM, the factor on the loop gain that makes the loop unstable), phase
margin (PM), delay margin PM/ω_c [s] (and in samples), the sensitivity S = 1/(1 + L)
with its peak ‖S‖∞ and the complementary sensitivity T = L/(1 + L) (Skogestad &
Postlethwaite, *Multivariable Feedback Control*, 2nd ed., 2005, §2.4; discrete
frequency response at z = e^{jωTs} up to the Nyquist frequency π/Ts).

:func:`verify_step` checks the model against the nonlinear sampled loop: a small step of
the reference from the rest point, simulated sample by sample with the compiled plant
step (``rk_step``, the scenario's integrator at ``sim.h``) and controller, against the
linear model's step response. :func:`gain_sweep_growth` runs the nonlinear loop with the
loop gain multiplied by a factor (a gain inserted at the valve input) and measures the
growth rate of a small disturbance: the factor where it turns positive is the gain margin.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.analysis.linearize import REL_STEP, Jacobians, jacobians
from ehservo.errors import ConfigError

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

#: settling time of the nonlinear loop at the rest point before its state is taken [s]
SETTLE = 0.2
#: relative finite-difference step of the controller (of each variable's scale)
CTRL_REL_STEP = 1e-6
#: a controller state whose value is below this is differenced with this step [its unit]
CTRL_MIN_SCALE = 1e-6
#: the controller's step sensitivity compares steps × and / this factor, and warns above CTRL_SENSITIVITY_WARN
CTRL_SENSITIVITY_FACTOR = 10.0
CTRL_SENSITIVITY_WARN = 1e-3
#: the loop's states must be constant at the rest point to this (relative to their scale) per sample
REST_TOL = 1e-9
#: frequency points of S, T and L (log-spaced up to the Nyquist frequency)
N_FREQ = 2000
#: keys of the quantisers taken out of the linear model
QUANTISER_KEYS = ("resolution", "bits")


@dataclasses.dataclass(frozen=True)
class LoopModel:
    """The linearised sampled loop (see the module docstring). All matrices are numpy arrays.

    Attributes
    ----------
    Ts:
        Controller sample time [s].
    Phi, Gamma, Cp:
        The plant over one sample (ZOH) and its outputs; states ``states``, outputs ``outputs``.
    Ac, Bo, Br, Cc, Do, Dr:
        The controller, ``n_c`` states; inputs the plant outputs and the reference (r, ṙ, r̈, r⃛).
    x_op:
        The rest position [m].
    notes:
        What the model leaves out or where it is doubtful.
    """

    Ts: float
    Phi: np.ndarray
    Gamma: np.ndarray
    Cp: np.ndarray
    Ac: np.ndarray
    Bo: np.ndarray
    Br: np.ndarray
    Cc: np.ndarray
    Do: np.ndarray
    Dr: np.ndarray
    states: tuple[str, ...]
    outputs: tuple[str, ...]
    x_op: float
    plant: Jacobians
    notes: tuple[str, ...]

    # -- interconnections ----------------------------------------------------------
    def closed_loop(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_cl, B_cl, C_cl) of [y; c] with input δr (position only) and output δx."""
        n, nc = self.Phi.shape[0], self.Ac.shape[0]
        A = np.zeros((n + nc, n + nc))
        A[:n, :n] = self.Phi + self.Gamma @ self.Do @ self.Cp
        A[:n, n:] = self.Gamma @ self.Cc
        A[n:, :n] = self.Bo @ self.Cp
        A[n:, n:] = self.Ac
        B = np.concatenate([self.Gamma @ self.Dr[:, :1], self.Br[:, :1]])
        C = np.zeros((1, n + nc))
        C[0, :n] = self.Cp[self.outputs.index("x")]
        return A, B, C

    def state_space(self, which: str = "closed") -> Any:
        """A discrete ``control.StateSpace`` (dt = Ts; needs python-control): ``"closed"`` (δr → δx) or
        ``"loop"`` (L, plant input → −u)."""
        from ehservo.analysis.linearize import _control

        ct = _control()
        if which == "closed":
            A, B, C = self.closed_loop()
            return ct.ss(A, B, C, np.zeros((1, 1)), dt=self.Ts, inputs=["r"], outputs=["x"], name="closed loop")
        if which == "loop":
            return ct.ss(*self.loop(), dt=self.Ts, inputs=["u_in"], outputs=["minus_u"], name="L")
        raise ConfigError("which", f"must be 'closed' or 'loop', got {which!r}")

    def poles(self) -> np.ndarray:
        """Eigenvalues z of the closed loop (stable: ``|z|`` < 1)."""
        return np.linalg.eigvals(self.closed_loop()[0])

    def loop(self, gain: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of L(z) = −K(z)·P(z) with the plant input multiplied by ``gain``: input w, output −u."""
        n, nc = self.Phi.shape[0], self.Ac.shape[0]
        A = np.zeros((n + nc, n + nc))
        A[:n, :n] = self.Phi
        A[n:, :n] = self.Bo @ self.Cp
        A[n:, n:] = self.Ac
        B = np.concatenate([gain * self.Gamma, np.zeros((nc, 1))])
        C = -np.concatenate([self.Do @ self.Cp, self.Cc], axis=1)
        return A, B, C, np.zeros((1, 1))

    def loop_response(self, f: np.ndarray) -> np.ndarray:
        """L(e^{j2πf·Ts}) at frequencies f [Hz]."""
        A, B, C, D = self.loop()
        eye = np.eye(A.shape[0])
        z = np.exp(2j * math.pi * np.asarray(f, float) * self.Ts)
        return np.array([complex((C @ np.linalg.solve(zi * eye - A, B) + D)[0, 0]) for zi in z])

    def frequencies(self) -> np.ndarray:
        """Log-spaced frequencies [Hz] from 0.1 Hz to just below the Nyquist frequency."""
        f_nyq = 0.5 / self.Ts
        return np.logspace(-1, math.log10(0.999 * f_nyq), N_FREQ)

    def margins(self) -> dict[str, Any]:
        """Gain, phase and delay margins of L and the peaks of S and T (module docstring).

        GM is found as the factor k on the plant input at which a closed-loop pole reaches
        ``|z|`` = 1 (bisection on the spectral radius, exact for the linear model); the
        crossover and PM from ``|L|`` = 1 on the frequency grid, refined by bisection.
        """
        f = self.frequencies()
        L = self.loop_response(f)
        S = 1.0 / (1.0 + L)
        T = L / (1.0 + L)
        mag = np.abs(L)
        out: dict[str, Any] = {"stable": bool(self._radius(1.0) < 1.0), "spectral_radius": self._radius(1.0),
                               "hidden_modes": [[float(h.real), float(h.imag)] for h in self._hidden()]}
        # phase margin at each |L| = 1 crossing: the angle from L to −1, in (−180, 180] (the smallest in
        # magnitude counts); delay margin: the lag ωτ that first turns a crossing onto −1 (any crossing)
        pms = []
        for i in np.flatnonzero(np.diff(np.sign(mag - 1.0)) != 0):
            fc = self._bisect_f(f[i], f[i + 1], lambda ff: abs(self.loop_response(np.array([ff]))[0]) - 1.0)
            Lc = self.loop_response(np.array([fc]))[0]
            pm = math.degrees(math.pi + math.atan2(Lc.imag, Lc.real))
            pm = (pm + 180.0) % 360.0 - 180.0
            pms.append((pm, fc, math.radians(pm % 360.0) / (2 * math.pi * fc)))
        if pms:
            pm, fc, _ = min(pms, key=lambda t: abs(t[0]))
            out |= {"phase_margin_deg": pm, "crossover_hz": fc, "crossovers_hz": [t[1] for t in pms],
                    "delay_margin_s": min(t[2] for t in pms)}
            out["delay_margin_samples"] = out["delay_margin_s"] / self.Ts
        else:
            out |= {"phase_margin_deg": math.inf, "crossover_hz": None, "delay_margin_s": math.inf,
                    "delay_margin_samples": math.inf}
        out["gain_margin"] = self._gain_margin()
        out["gain_margin_db"] = 20 * math.log10(out["gain_margin"]) if 0 < out["gain_margin"] < math.inf else None
        k = int(np.argmax(np.abs(S)))
        out |= {"peak_S": float(np.abs(S[k])), "peak_S_hz": float(f[k]), "peak_T": float(np.max(np.abs(T))),
                "peak_T_hz": float(f[int(np.argmax(np.abs(T)))]),
                "bandwidth_T_hz": _first_below(f, np.abs(T), 1 / math.sqrt(2))}
        return out

    def _radius(self, gain: float) -> float:
        """Largest ``|z|`` of the closed loop with the plant input × ``gain``, hidden modes left out.

        A mode no input reaches or no output sees (PBH test, :func:`hidden_modes`) is not
        moved by the feedback and cannot make the loop unstable: on the paper's plant at
        rest the LuGre bristles and the spring hold a continuum of rest positions, a mode
        at z = 1 that no input excites.
        """
        A, B, C, _ = self.loop(gain)
        lam = list(np.linalg.eigvals(A - B @ C))
        for h in self._hidden():
            if lam:
                lam.pop(int(np.argmin([abs(v - h) for v in lam])))
        return float(max(abs(v) for v in lam)) if lam else 0.0

    def _hidden(self) -> list[complex]:
        if "_hidden_cache" not in self.__dict__:
            A, B, C, _ = self.loop(1.0)
            object.__setattr__(self, "_hidden_cache", hidden_modes(A, B, C))
        return list(self.__dict__["_hidden_cache"])

    def _gain_margin(self) -> float:
        """The smallest factor k > 1 at which the loop with k·(plant input) is unstable (inf if none to 1e4)."""
        if self._radius(1.0) >= 1.0:
            return 0.0
        ks = np.geomspace(1.0, 1e4, 400)
        rad = np.array([self._radius(k) for k in ks])
        bad = np.flatnonzero(rad >= 1.0)
        if bad.size == 0:
            return math.inf
        lo, hi = ks[bad[0] - 1], ks[bad[0]]
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if self._radius(mid) < 1.0 else (lo, mid)
        return float(hi)

    def _bisect_f(self, a: float, b: float, g: Any) -> float:
        ga = g(a)
        for _ in range(60):
            m = 0.5 * (a + b)
            gm = g(m)
            if (gm > 0) == (ga > 0):
                a, ga = m, gm
            else:
                b = m
        return 0.5 * (a + b)

    def sensitivities(self, f: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """f [Hz], L, S and T (complex) on the frequency grid."""
        f = self.frequencies() if f is None else f
        L = self.loop_response(f)
        return {"f": f, "L": L, "S": 1.0 / (1.0 + L), "T": L / (1.0 + L)}

    def step_response(self, n: int, amplitude: float) -> np.ndarray:
        """δx_k, k = 0..n−1, of the linear loop for a reference step of ``amplitude`` [m] at k = 0."""
        A, B, C = self.closed_loop()
        s = np.zeros(A.shape[0])
        out = np.empty(n)
        for k in range(n):
            out[k] = float((C @ s)[0])
            s = A @ s + B[:, 0] * amplitude
        return out

    def to_jsonable(self) -> dict[str, Any]:
        z = self.poles()
        return {
            "Ts": self.Ts, "x_op": self.x_op, "states": list(self.states), "outputs": list(self.outputs),
            "n_controller_states": int(self.Ac.shape[0]),
            "margins": self.margins(),
            "closed_loop_poles": [{"real": float(p.real), "imag": float(p.imag), "abs": float(abs(p)),
                                   "s_equivalent": _s_of(complex(p), self.Ts)} for p in sorted(z, key=abs)],
            "notes": list(self.notes),
            "matrices": {k: getattr(self, k).tolist() for k in ("Phi", "Gamma", "Cp", "Ac", "Bo", "Br", "Cc", "Do",
                                                                 "Dr")},
        }


def hidden_modes(A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float = 1e-8) -> list[complex]:
    """Eigenvalues of A that are uncontrollable from B or unobservable from C (PBH test, balanced).

    The states span ten orders of magnitude (p_L ~ 1e7 Pa, x_v ~ 1e-5 m), so the test runs
    on the balanced matrix (``scipy.linalg.matrix_balance``): a mode is hidden when the
    smallest singular value of [λI − A, B] (or of [λI − A; C]) is below ``tol`` × the norm.
    """
    from scipy.linalg import matrix_balance

    Ab, T = matrix_balance(A, permute=False)
    d = np.diag(T)
    Bb = B / d[:, None]
    Cb = C * d[None, :]
    out = []
    n = A.shape[0]
    for lam in np.linalg.eigvals(Ab):
        M = lam * np.eye(n) - Ab
        ctrb = np.linalg.svd(np.hstack([M, Bb]), compute_uv=False)
        obsv = np.linalg.svd(np.vstack([M, Cb]), compute_uv=False)
        if ctrb[-1] < tol * ctrb[0] or obsv[-1] < tol * obsv[0]:
            out.append(complex(lam))
    return out


def _s_of(z: complex, Ts: float) -> list[float] | None:
    if z == 0:
        return None
    s = np.log(z) / Ts
    return [float(s.real), float(s.imag)]


def _first_below(f: np.ndarray, mag: np.ndarray, level: float) -> float | None:
    i = np.flatnonzero(mag < level)
    return float(f[i[0]]) if i.size else None


# --------------------------------------------------------------------------------------
# the nonlinear sampled loop, sample by sample (the kernel's own functions)
# --------------------------------------------------------------------------------------
class _Loop:
    """The compiled plant step and controller of a scenario, driven from Python one sample at a time."""

    def __init__(self, sc: Scenario, n_samples: int) -> None:
        from ehservo.sim.engine import prepare

        self.sc = sc
        self.run = prepare(sc)
        if self.run.n_samples < n_samples:
            raise ConfigError("sim.t_end", f"prepared {self.run.n_samples} samples, {n_samples} needed")
        self.mod = self.run.module
        self.p = self.run.p
        self.law_args = self.run.law_args()
        self.ss = self.run.sensor_state.copy()
        self.sig = np.zeros(self.run.n_signals)
        self.u_prev = 0.0
        self.u = 0.0
        self.project = sc.plant_model.project

    # controller state c = [ss, S0, S1, ..., u_prev, u]
    def get_c(self) -> np.ndarray:
        parts = [self.ss, *(self.law_args[1::2]), np.array([self.u_prev, self.u])]
        return np.concatenate([np.asarray(a, float).ravel() for a in parts])

    def set_c(self, c: np.ndarray) -> None:
        pos = 0
        self.ss[:] = c[pos:pos + self.ss.size]
        pos += self.ss.size
        for S in self.law_args[1::2]:
            S[:] = c[pos:pos + S.size]
            pos += S.size
        self.u_prev, self.u = float(c[pos]), float(c[pos + 1])

    def control(self, k: int, o: np.ndarray, ref: np.ndarray) -> float:
        """One controller sample: updates the controller state, returns the voltage applied from now on."""
        u_cmd = float(self.mod.ctrl_step_array(k, o, ref, self.u_prev, self.u, self.run.sensor, self.ss, self.sig,
                                               *self.law_args))
        self.u_prev = u_cmd
        self.u = float(self.mod.actuate(self.run.sensor, self.ss, u_cmd, self.run.u_max))
        return self.u

    def plant(self, y: np.ndarray, u: float) -> np.ndarray:
        yy = tuple(y)
        for _ in range(self.run.n_sub):
            yy = self.mod.rk_step(yy, u, 0.0, self.run.h, self.p)
            yy = self.project(yy, self.p) if self.project is not None else yy
        return np.array(yy, float)

    def outputs(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(self.mod.output_array(np.ascontiguousarray(y, float), 0.0, self.p), float)

    def simulate(self, y: np.ndarray, k0: int, refs: np.ndarray, gain: float = 1.0) -> np.ndarray:
        """States y_k of samples k0 .. k0 + len(refs) (plant input = gain × the applied voltage)."""
        ys = [y.copy()]
        for j, r in enumerate(refs):
            u = self.control(k0 + j, self.outputs(y), r)
            y = self.plant(y, gain * u)
            ys.append(y)
        return np.array(ys)


def _without_quantisers(sc: Scenario) -> tuple[Scenario, list[str]]:
    """The scenario with every encoder count and converter resolution set to 0 (continuous), and what was."""
    mapping = sc.sensing.to_mapping() if hasattr(sc.sensing, "to_mapping") else {}
    sets: dict[str, Any] = {}
    for ch, table in mapping.items():
        if isinstance(table, dict):
            for key in QUANTISER_KEYS:
                if table.get(key):
                    sets[f"sensing.{ch}.{key}"] = 0
    if not sets:
        return sc, []
    note = ("the quantisers (" + ", ".join(f"{k} = {mapping[k.split('.')[1]][k.split('.')[2]]}" for k in sets)
            + ") are left out of the linear model (describing gain 1); the verification runs without them too")
    return sc.with_overrides(sets), [note]


def _rest(lp: _Loop, x_op: float, n_settle: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plant state, controller state and reference row of the loop settled at rest at x_op."""
    model = lp.sc.plant_model
    y = np.asarray(model.initial_state(lp.sc.plant, x_op), float)
    ref = np.zeros(lp.run.ref.shape[1])
    ref[0] = x_op
    ys = lp.simulate(y, 0, np.tile(ref, (n_settle, 1)))
    y = ys[-1]
    scales = np.asarray(model.state_scales(), float)
    drift = float(np.max(np.abs(ys[-1] - ys[-2]) / scales))
    if drift > REST_TOL:
        raise ConfigError("x_op", f"the loop does not come to rest at x = {x_op:g} m within {n_settle} samples "
                          f"(the states still change by {drift:.2g} of their scale per sample): it is not an "
                          "equilibrium of this controller (a limit cycle, or an unstable loop)")
    return y, lp.get_c(), ref


def _output_scales(J: Jacobians) -> np.ndarray:
    return np.maximum(np.abs(J.C) @ J.scales, 1e-12)


def _controller_jacobians(lp: _Loop, k: int, o0: np.ndarray, c0: np.ndarray, r0: np.ndarray,
                          o_scale: np.ndarray, r_scale: np.ndarray, rel: float = CTRL_REL_STEP,
                          keep: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """Central differences of (c, o, r) -> (c⁺, u) of the compiled controller at sample k.

    ``keep``: the controller states to keep (default: those that reach u, :func:`_influential`).
    """

    def f(c: np.ndarray, o: np.ndarray, r: np.ndarray) -> np.ndarray:
        lp.set_c(c)
        u = lp.control(k, o, r)
        return np.concatenate([lp.get_c(), [u]])

    def diff(which: int, x0: np.ndarray, scale: np.ndarray) -> np.ndarray:
        cols = []
        for j in range(x0.size):
            d = rel * max(abs(float(x0[j])), float(scale[j]))
            args_p = [c0.copy(), o0.copy(), r0.copy()]
            args_m = [c0.copy(), o0.copy(), r0.copy()]
            args_p[which][j] += d
            args_m[which][j] -= d
            cols.append((f(*args_p) - f(*args_m)) / (2 * d))
        return np.array(cols).T if cols else np.zeros((c0.size + 1, 0))

    Mc = diff(0, c0, np.full(c0.size, CTRL_MIN_SCALE))
    Mo = diff(1, o0, o_scale)
    Mr = diff(2, r0, r_scale)
    lp.set_c(c0)
    nc = c0.size
    Ac, Bo, Br, Cc, Do, Dr = Mc[:nc], Mo[:nc], Mr[:nc], Mc[nc:], Mo[nc:], Mr[nc:]
    keep = _influential(Ac, Cc) if keep is None else keep
    return Ac[np.ix_(keep, keep)], Bo[keep], Br[keep], Cc[:, keep], Do, Dr


def _influential(Ac: np.ndarray, Cc: np.ndarray) -> np.ndarray:
    """Indices of the controller states that reach u (directly or through other states).

    The rest (a started flag, unused slots, a state only logged) cannot change the loop,
    and each would add an eigenvalue at z = 1 (or wherever its self-map puts it) that no
    input excites and no output sees.
    """
    reach = np.abs(Cc[0]) > 0.0
    while True:
        nxt = reach | np.any(np.abs(Ac[reach]) > 0.0, axis=0)
        if np.array_equal(nxt, reach):
            return np.flatnonzero(reach)
        reach = nxt


def linearize_loop(scenario: Scenario, x_op: float | None = None, *, settle: float = SETTLE,
                   rel_step: float = REL_STEP) -> LoopModel:
    """The sampled closed loop of ``scenario`` linearised at rest at ``x_op`` [m] (default ``sim.x0``).

    See the module docstring. Raises :class:`~ehservo.errors.ConfigError` (one line) if the
    loop does not settle at the point, or the point is outside the stroke.
    """
    from scipy.signal import cont2discrete

    sc, notes = _without_quantisers(scenario)
    x_op = sc.sim.x0 if x_op is None else float(x_op)
    Ts = sc.controller.Ts
    if not (math.isfinite(settle) and 10 * Ts <= settle <= 100.0):
        raise ConfigError("settle", f"must be within [{10 * Ts:g}, 100] s (10 samples at least), got {settle!r}")
    n_settle = round(settle / Ts)
    sc = sc.with_overrides({"sim.t_end": (n_settle + 2) * Ts, "sim.x0": x_op})
    lp = _Loop(sc, n_settle + 1)
    y0, c0, r0 = _rest(lp, x_op, n_settle)
    J = jacobians(sc, {**dict(zip(sc.plant_model.state_names(), y0)), "u": lp.u, "F_ext": 0.0}, rel_step)
    notes += J.warnings()
    Phi, Gamma, _, _, _ = cont2discrete((J.A, J.B[:, :1], J.C, J.D[:, :1]), Ts, method="zoh")
    o0 = lp.outputs(y0)
    r_scale = np.array([J.scales[J.states.index("x")] * 10.0 ** (-i) for i in range(r0.size)])
    r_scale = np.maximum(r_scale, CTRL_MIN_SCALE)
    mats = _controller_jacobians(lp, n_settle, o0, c0, r0, _output_scales(J), r_scale)
    Ac, Bo, Br, Cc, Do, Dr = mats
    if not all(np.all(np.isfinite(M)) for M in mats):
        raise ConfigError("controller", "the controller's finite differences are not finite at the rest point")
    # the controller's step sensitivity, as the plant's: a non-smooth spot (a sign, a clamp) at the point
    # makes the matrices depend on the step, and the linear model means little there
    keep = _influential(*_controller_jacobians(lp, n_settle, o0, c0, r0, _output_scales(J), r_scale,
                                               keep=np.arange(c0.size))[0::3])
    sens = 0.0
    for f in (CTRL_SENSITIVITY_FACTOR, 1.0 / CTRL_SENSITIVITY_FACTOR):
        other = _controller_jacobians(lp, n_settle, o0, c0, r0, _output_scales(J), r_scale,
                                      rel=CTRL_REL_STEP * f, keep=keep)
        for a, b in zip(mats, other):
            if a.size:
                sens = max(sens, float(np.max(np.abs(a - b))) / max(float(np.max(np.abs(a))), 1e-300))
    if sens > CTRL_SENSITIVITY_WARN:
        notes.append(f"the controller's matrices change by {sens:.3g} (relative) with the difference step: a "
                     "non-smooth spot of the controller (estimator) is at the point, and the linear model is doubtful")
    return LoopModel(Ts=Ts, Phi=np.asarray(Phi), Gamma=np.asarray(Gamma), Cp=J.C, Ac=Ac, Bo=Bo, Br=Br, Cc=Cc,
                     Do=Do, Dr=Dr, states=J.states, outputs=J.outputs, x_op=x_op, plant=J, notes=tuple(notes))


def _verification_loop(scenario: Scenario, model: LoopModel, n: int, settle: float) -> tuple[_Loop, np.ndarray,
                                                                                               np.ndarray, int]:
    sc, _ = _without_quantisers(scenario)
    Ts = sc.controller.Ts
    n_settle = round(settle / Ts)
    sc = sc.with_overrides({"sim.t_end": (n_settle + n + 2) * Ts, "sim.x0": model.x_op})
    lp = _Loop(sc, n_settle + n + 1)
    y0, _, r0 = _rest(lp, model.x_op, n_settle)
    return lp, y0, r0, n_settle


def verify_step(scenario: Scenario, model: LoopModel, amplitude: float, duration: float,
                settle: float = SETTLE) -> dict[str, Any]:
    """A reference step of ``amplitude`` [m] from the rest point: the nonlinear loop against the linear model.

    Returns the sample times [s], δx of both [m], and the largest difference relative to the
    largest ``|δx|`` of the linear response.
    """
    n = round(duration / model.Ts)
    lp, y0, r0, k0 = _verification_loop(scenario, model, n, settle)
    c_rest = lp.get_c()
    base = lp.simulate(y0, k0, np.tile(r0, (n, 1)))
    lp.set_c(c_rest)
    step = r0.copy()
    step[0] += amplitude
    moved = lp.simulate(y0, k0, np.tile(step, (n, 1)))
    ix = model.states.index("x")
    dx = (moved - base)[:n, ix]
    lin = model.step_response(n, amplitude)
    err = float(np.max(np.abs(dx - lin)) / max(float(np.max(np.abs(lin))), 1e-300))
    return {"t": np.arange(n) * model.Ts, "nonlinear": dx, "linear": lin, "relative_error": err,
            "amplitude": amplitude}


def gain_sweep_growth(scenario: Scenario, model: LoopModel, gains: np.ndarray, duration: float,
                      kick: float = 1e-7, settle: float = SETTLE) -> np.ndarray:
    """Growth rate [1/s] of a small reference kick in the nonlinear loop with the plant input × each gain.

    From the log of the envelope of ``|δx|`` over the second half of the run against the
    first half: negative for a stable loop, positive past the gain margin.
    """
    n = round(duration / model.Ts)
    lp, y0, r0, k0 = _verification_loop(scenario, model, n, settle)
    c_rest = lp.get_c()
    ix = model.states.index("x")
    out = []
    kicked = np.tile(r0, (n, 1))
    kicked[:3, 0] += kick  # a 3-sample pulse excites every mode
    for g in gains:
        lp.set_c(c_rest)
        ys = lp.simulate(y0, k0, kicked, gain=float(g))
        dx = np.abs(ys[:n, ix] - y0[ix])
        h = n // 2
        a, b = float(np.max(dx[h // 2:h])), float(np.max(dx[h + h // 2:]))
        out.append(math.log(max(b, 1e-300) / max(a, 1e-300)) / (h * model.Ts))
    return np.array(out)


__all__ = ["LoopModel", "gain_sweep_growth", "linearize_loop", "verify_step"]
