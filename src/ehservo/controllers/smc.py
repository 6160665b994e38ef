"""Sliding-mode control with a fixed boundary layer, paper eqs. (10)-(14) and (20).

    S    = λ²·e1 + 2λ·e2 + e3                                   (10)
    u_eq = b̂⁻¹·(−λ²·e2 − 2λ·e3 − f̂(x) + x⃛_d)                    (12, with the third
                                                                   derivative: paper-notes §2)
    u_sw = −b̂⁻¹·K·switch(S/φ),  switch = tanh | sat | sgn        (14), (20)

with e = x − x_d and f̂ = −â1·x − â2·ẋ − â3·ẍ from the design model (5).

b̂ (paper-notes §3): by default the nominal b of (5) at the measured load pressure, with
sgn(x_v) taken from the previous control output (the law would otherwise depend on its
own result). The paper's rule b̂ = √(b_min·b_max) with ±50 % bounds is available as
``b_hat = "geometric-mean"``: it is 0.866·b_nominal, so the true gain exceeds the
estimate by 15 %, and then the error dynamics outside the boundary layer have a real
unstable root (+110 s⁻¹ at b/b̂ = 1.155): on the full plant the state leaves the layer
after about 0.14 s and swings between the end stops. ehservo offers it so users can
see that, not as a recommended setting.
"""

from __future__ import annotations

import dataclasses
import math

from ehservo._jit import jit
from ehservo.config import param, validate
from ehservo.params import PlantVector
from ehservo.plant.reduced import control_gain, f_hat

SWITCHING = ("tanh", "sat", "sgn")
B_HAT_RULES = ("nominal", "geometric-mean")
PAPER = "paper section 6"


@dataclasses.dataclass(frozen=True)
class SMCConfig:
    """Gains of the sliding-mode controller (keys ``controller.<name>``), paper defaults."""

    K: float = param(3500.0, unit="m/s^3", lo=0.0, source=PAPER, doc="switching gain")
    lam: float = param(90.0, unit="1/s", lo=0.0, lo_open=True, source=PAPER, doc="sliding-surface pole", key="lambda")
    phi: float = param(3.5, unit="m/s^2", lo=0.0, lo_open=True, source=PAPER, doc="boundary-layer thickness")
    switching: str = param("tanh", choices=SWITCHING, source="paper eqs. (14), (20)", doc="switching function")
    b_hat: str = param("nominal", choices=B_HAT_RULES, source="paper-notes §3", doc="estimate of the control gain b")
    b_uncertainty: float = param(
        0.5, lo=0.0, hi=1.0, hi_open=True, source="paper section 4", doc="relative bound of b for geometric-mean b̂"
    )

    def __post_init__(self) -> None:
        validate(self, "controller")

    def b_hat_factor(self) -> float:
        """b̂ / b_nominal: 1, or √((1−δ)(1+δ)) for the paper's geometric mean of the bounds (9)."""
        if self.b_hat == "nominal":
            return 1.0
        d = self.b_uncertainty
        return math.sqrt((1.0 - d) * (1.0 + d))


@jit
def switch(s: float, kind: int) -> float:
    """Switching function of S/φ: 0 = tanh (20), 1 = sat (linear inside the layer), 2 = sgn (14)."""
    if kind == 0:
        return math.tanh(s)
    if kind == 1:
        return min(max(s, -1.0), 1.0)
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


@jit
def smc_law(
    e1: float,
    e2: float,
    e3: float,
    x: float,
    v: float,
    a: float,
    jerk_d: float,
    P_L: float,
    sgn_xv: float,
    K: float,
    lam: float,
    phi: float,
    switching: int,
    b_hat_factor: float,
    pd: PlantVector,
) -> tuple[float, float, float, float]:
    """(u_eq [V], u_sw [V], S [m/s²], b̂ [m/(s³·V)]) of eqs. (10), (12), (20).

    ``x, v, a`` are the measured states, ``jerk_d`` = x⃛_d [m/s³], ``pd`` the design
    (nominal) parameters, which may differ from the simulated plant's.
    """
    S = lam * lam * e1 + 2.0 * lam * e2 + e3
    b_hat = b_hat_factor * control_gain(P_L, sgn_xv, pd)
    u_eq = (-lam * lam * e2 - 2.0 * lam * e3 - f_hat(x, v, a, pd) + jerk_d) / b_hat
    u_sw = -K / b_hat * switch(S / phi, switching)
    return u_eq, u_sw, S, b_hat
