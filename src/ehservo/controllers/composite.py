"""The control law of one sample, for every controller type, and the controller registry.

``controller_step`` is the single compiled function the engine calls at each sample. It
composes the laws the configuration switches on, which is how the paper's composite
SMC+FB, u = u_eq + u_sw + u_fb (eq. 21), is formed:

============  ====================================
type          law
============  ====================================
smc           u = u_eq + u_sw                (13)
smc+fuzzy     u = u_eq + u_sw + u_fb         (21)
fuzzy-pi      u = u_fb
pid           u = Kff·ẋ_d + Kp·e + I + D
open-loop     u = prescribed u(t_k)
============  ====================================

Timing of one sample k (t_k = k·Ts), as the paper's discrete controller does it:
measure the state, update u_fb (every ``fuzzy_every`` samples), compute u, hold u
until t_{k+1}. There is no computation delay.
"""

from __future__ import annotations

import builtins
import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from ehservo._jit import jit
from ehservo.config import closest, fields_of, from_mapping, param, to_mapping, unknown_key_error, validate
from ehservo.controllers.base import (
    CO_B_HAT,
    CO_E1,
    CO_E2,
    CO_E3,
    CO_S,
    CO_U_CMD,
    CO_U_D,
    CO_U_EQ,
    CO_U_FB,
    CO_U_I,
    CO_U_P,
    CO_U_SW,
    CO_X_MEAS,
    CS_PID_D,
    CS_PID_E,
    CS_PID_I,
    CS_STARTED,
    CS_U_FB,
    CS_U_PREV,
    CS_XF0,
    CS_XF1,
    CS_XF2,
    CtrlVector,
)
from ehservo.controllers.fuzzy_pi import FuzzyPIConfig, fuzzy_pi_update
from ehservo.controllers.measurement import (
    MeasurementConfig,
    acceleration_code,
    differentiator_update,
    quantise,
)
from ehservo.controllers.open_loop import OpenLoopConfig
from ehservo.controllers.pid import PIDConfig, pid_update, velocity_feedforward_gain
from ehservo.controllers.smc import SWITCHING, SMCConfig, smc_law
from ehservo.errors import ConfigError
from ehservo.fuzzy import CompiledMamdani
from ehservo.params import PlantParams, PlantVector

# above this the differentiator reacts to each held step of its input: its acceleration
# estimate is then dominated by the staircase (measured: 6x too large at omega_f*Ts = 1)
MAX_DIFFERENTIATOR_OMEGA_TS = 0.5

CONTROLLER_TYPES = ("smc", "smc+fuzzy", "fuzzy-pi", "pid", "open-loop")

# which law configurations each type takes
_LAWS: dict[str, tuple[type, ...]] = {
    "smc": (SMCConfig,),
    "smc+fuzzy": (SMCConfig, FuzzyPIConfig),
    "fuzzy-pi": (FuzzyPIConfig,),
    "pid": (PIDConfig,),
    "open-loop": (OpenLoopConfig,),
}

# which logged controller signals are meaningful for each law
_SIGNALS_OF: dict[type, tuple[str, ...]] = {
    SMCConfig: ("e3", "S", "u_eq", "u_sw", "b_hat"),
    FuzzyPIConfig: ("u_fb",),
    PIDConfig: ("u_p", "u_i", "u_d"),
    OpenLoopConfig: (),
}


@dataclasses.dataclass(frozen=True)
class SamplingConfig:
    """Controller sample time (key ``controller.Ts``)."""

    Ts: float = param(1e-3, unit="s", lo=0.0, lo_open=True, hi=1.0, source="paper-notes §1", doc="sample time (ZOH)")

    def __post_init__(self) -> None:
        validate(self, "controller")


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A configured controller: its type, the laws' configurations and the sensor options."""

    type: str
    sampling: SamplingConfig
    measurement: MeasurementConfig
    laws: tuple[Any, ...]

    @classmethod
    def from_config(cls, table: Mapping[str, Any], prefix: str = "controller") -> ControllerSpec:
        """Build from a ``[controller]`` table, strictly (unknown key = error naming it)."""
        if not isinstance(table, Mapping):
            raise ConfigError(prefix, "must be a table")
        ctype = table.get("type", "smc+fuzzy")
        if ctype not in CONTROLLER_TYPES:
            raise ConfigError(
                f"{prefix}.type",
                f"unknown controller {ctype!r}; must be one of " + ", ".join(repr(c) for c in CONTROLLER_TYPES)
                + (f" (did you mean {hint!r}?)" if (hint := closest(str(ctype), CONTROLLER_TYPES)) else ""),
            )
        # Keys of every law are accepted (and validated) whatever the type, so one scenario
        # can hold the gains of SMC and fuzzy PI and `--set controller.type=smc` still loads;
        # only the laws of the selected type are used.
        all_laws = tuple(dict.fromkeys(g for laws in _LAWS.values() for g in laws))
        groups = (SamplingConfig, MeasurementConfig, *all_laws)
        owner: dict[str, type] = {}
        for g in groups:
            for info in fields_of(g):
                owner.setdefault(info.key, g)
        parts: dict[type, dict[str, Any]] = {g: {} for g in groups}
        for key, value in table.items():
            if key == "type":
                continue
            if key not in owner:
                raise unknown_key_error(prefix, key, owner)
            parts[owner[key]][key] = value
        built: dict[type, Any] = {g: from_mapping(g, parts[g], prefix) for g in groups}
        meas, Ts = built[MeasurementConfig], built[SamplingConfig].Ts
        if meas.acceleration == "differentiator" and meas.omega_f * Ts > MAX_DIFFERENTIATOR_OMEGA_TS:
            raise ConfigError(
                f"{prefix}.omega_f",
                f"must be <= {MAX_DIFFERENTIATOR_OMEGA_TS / Ts:g} rad/s at Ts = {Ts:g} s "
                f"(omega_f*Ts <= {MAX_DIFFERENTIATOR_OMEGA_TS}), got {meas.omega_f:g}",
            )
        return cls(
            type=ctype,
            sampling=built[SamplingConfig],
            measurement=built[MeasurementConfig],
            laws=tuple(built[g] for g in _LAWS[ctype]),
        )

    def law(self, kind: builtins.type) -> Any:
        for law in self.laws:
            if isinstance(law, kind):
                return law
        return None

    def to_config(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.type}
        out.update(to_mapping(self.sampling))
        out.update(to_mapping(self.measurement))
        for law in self.laws:
            out.update(to_mapping(law))
        return out

    def signal_names(self) -> tuple[str, ...]:
        """Names of the controller signals this controller logs."""
        names = ["x_meas", "e1", "e2", "u_cmd"]
        for law in self.laws:
            names.extend(_SIGNALS_OF[type(law)])
        return tuple(names)

    def vector(self, design: PlantParams) -> CtrlVector:
        """Flatten for the compiled loop; ``design`` is the plant model the controller was designed on."""
        smc = self.law(SMCConfig) or SMCConfig()
        fz = self.law(FuzzyPIConfig) or FuzzyPIConfig()
        pid = self.law(PIDConfig) or PIDConfig()
        pdv = design.vector()
        return CtrlVector(
            Ts=self.sampling.Ts,
            use_smc=float(self.law(SMCConfig) is not None),
            use_fuzzy=float(self.law(FuzzyPIConfig) is not None),
            use_pid=float(self.law(PIDConfig) is not None),
            open_loop=float(self.law(OpenLoopConfig) is not None),
            K=smc.K,
            lam=smc.lam,
            phi=smc.phi,
            switching=float(SWITCHING.index(smc.switching)),
            b_hat_factor=smc.b_hat_factor(),
            N_e1=fz.N_e1,
            N_e2=fz.N_e2,
            N_du=fz.N_du,
            fuzzy_every=float(fz.fuzzy_every),
            u_fb_max=fz.u_fb_max,
            Kp=pid.Kp,
            Ki=pid.Ki,
            Kd=pid.Kd,
            Tf=pid.Tf,
            Kff=velocity_feedforward_gain(pdv) if pid.velocity_ff else 0.0,
            u_limit=pdv.u_max,
            quantisation=self.measurement.quantisation,
            acceleration=float(acceleration_code(self.measurement.acceleration)),
        )


@jit
def controller_step(
    k: int,
    cv: CtrlVector,
    cs: np.ndarray,
    y: np.ndarray,
    a_true: float,
    ref: np.ndarray,
    noise: float,
    u_open: float,
    fz: CompiledMamdani,
    pd: PlantVector,
    dmat: np.ndarray,
    co: np.ndarray,
) -> float:
    """Controller output u [V] at sample k; updates the state ``cs`` and writes signals into ``co``.

    ``y`` is the true plant state at t_k, ``a_true`` its acceleration [m/s²], ``ref`` =
    (x_d, ẋ_d, ẍ_d, x⃛_d) at t_k, ``noise`` the position noise of this sample [m],
    ``u_open`` the prescribed voltage (open loop), ``fz`` the compiled fuzzy system,
    ``pd`` the design parameters and ``dmat`` the differentiator matrices.
    """
    x_m = quantise(y[0] + noise, cv.quantisation)
    v_m = y[1]
    if cv.acceleration == 1.0:  # from load pressure, friction unknown
        a_m = (pd.A * y[2] - pd.k * x_m) / pd.m
    else:
        a_m = a_true
    if cv.acceleration == 2.0:  # filtered differentiator of measured position
        if cs[CS_STARTED] == 0.0:
            cs[CS_XF0] = x_m
            cs[CS_XF1] = 0.0
            cs[CS_XF2] = 0.0
        else:
            xf = cs[CS_XF0:CS_XF2 + 1]
            differentiator_update(xf, x_m, dmat)
        v_m = cs[CS_XF1]
        a_m = cs[CS_XF2]
    cs[CS_STARTED] = 1.0

    e1 = x_m - ref[0]
    e2 = v_m - ref[1]
    e3 = a_m - ref[2]
    co[CO_X_MEAS] = x_m
    co[CO_E1] = e1
    co[CO_E2] = e2
    co[CO_E3] = e3

    u = 0.0
    if cv.open_loop != 0.0:
        u = u_open
    if cv.use_smc != 0.0:
        u_prev = cs[CS_U_PREV]
        sgn = 1.0 if u_prev > 0.0 else (-1.0 if u_prev < 0.0 else 0.0)
        u_eq, u_sw, S, b_hat = smc_law(
            e1, e2, e3, x_m, v_m, a_m, ref[3], y[2], sgn, cv.K, cv.lam, cv.phi, int(cv.switching),
            cv.b_hat_factor, pd,
        )
        co[CO_U_EQ] = u_eq
        co[CO_U_SW] = u_sw
        co[CO_S] = S
        co[CO_B_HAT] = b_hat
        u += u_eq + u_sw
    if cv.use_fuzzy != 0.0:
        if k % int(cv.fuzzy_every) == 0:
            cs[CS_U_FB] = fuzzy_pi_update(cs[CS_U_FB], e1, e2, cv.N_e1, cv.N_e2, cv.N_du, cv.u_fb_max, fz)
        co[CO_U_FB] = cs[CS_U_FB]
        u += cs[CS_U_FB]
    if cv.use_pid != 0.0:
        e = -e1  # PID convention: error = reference − measurement
        u_pid, I, D, u_p = pid_update(
            e, ref[1], cs[CS_PID_I], cs[CS_PID_D], cs[CS_PID_E], cv.Kp, cv.Ki, cv.Kd, cv.Tf, cv.Kff, cv.Ts,
            cv.u_limit,
        )
        cs[CS_PID_I] = I
        cs[CS_PID_D] = D
        cs[CS_PID_E] = e
        co[CO_U_P] = u_p
        co[CO_U_I] = I
        co[CO_U_D] = D
        u += u_pid
    cs[CS_U_PREV] = u
    co[CO_U_CMD] = u
    return u
