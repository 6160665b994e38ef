"""Sliding-mode control with fuzzy tuning of the switching gain and the layer (law ``"smc-fuzzy-tuning"``).

The paper's SMC (10)-(14), (20) whose switching gain K and boundary-layer thickness φ are
set every sample by fuzzy rules on how far the state is from the surface and whether it
is moving away from it (the approach of the paper's references [1], [13])::

    A   = clip(|S|/S_n, 0, 1)                         distance from the surface
    R   = clip(sgn(S)·Ṡ/R_n, −1, 1)                   > 0 moving away, < 0 approaching
    α   = Φ(A, R) ∈ [0, 1]                            Mamdani system (ehservo.fuzzy)
    K   = K_min + α·(K_max − K_min),   φ = φ_min + α·(φ_max − φ_min)
    u   = u_eq − b̂⁻¹·K·switch(S/φ)                    (12), (20)

with S = λ²·e1 + 2λ·e2 + e3 (e = x − x_d) and Ṡ the backward difference of S over one
sample (0 at the first). Φ has sets Z, M, B on A (shoulder, triangle, shoulder on
[0, 1]), N, Z, P on R, and Z, S, M, B, VB on α (triangles centred at 0, ¼, ½, ¾, 1 with
half-width ¼, on the universe [−¼, 1¼] so that none is truncated and α = 0 exactly when
only Z fires); product AND and implication, max aggregation, centroid. Rules::

    A \\ R   N (approaching)   Z    P (moving away)
    Z       Z                 Z    S
    M       S                 M    B
    B       M                 B    VB

Near the surface (A = Z, not receding) α = 0, so the law is the paper's SMC with
K_min, φ_min; far from it, and more so while S still grows, K rises to K_max for a fast
reaching phase against a disturbance larger than K_min, and φ widens with it so the
in-layer gain K/φ stays between K_min/φ_min and K_max/φ_max (the in-layer pole the
valve must follow, docs/design-notes.md §1.3). Every column of the table is
non-decreasing from top to bottom and every row from left to right; with product
inference the map is non-decreasing in A (so K and φ never decrease as ``|S|`` grows at a
fixed rate, tested on a grid) and nearly so in R (dips below 1e-3 where two rules with
the same consequent meet under max aggregation). K and φ stay within [K_min, K_max] and
[φ_min, φ_max] by construction (α is clipped to [0, 1]).

Under a constant load ``|d|`` > K_min the law holds the state where K(α)·tanh(S/φ(α)) = ``|d|``:
the offset shrinks with S_n but does not vanish (no integral action; compare
``smc-integral``). :meth:`FuzzyTuningSMC.boundary_layer` reports φ_min (the layer near
the surface); the layer in use is logged as ``phi``.

Defaults tuned by ehservo on ``paper-nominal`` and ``paper-disturbance``
(docs/controllers.md): K_min = 3500 m/s³ (the paper's K), K_max = 15000 m/s³,
φ_min = 7 m/s², φ_max = 30 m/s², so K/φ = 500 s⁻¹ at both ends and, K and φ being
interpolated with the same α, everywhere in between: the tuning moves only the
saturation level K of the switching term, never the in-layer pole. With λ = 250 s⁻¹,
λ·K/φ = 1.25e5 s⁻², below the ≈ 1.5e5 s⁻² where the in-layer loop starts a limit
cycle on the paper plant (measured; the same for the other layer laws). A larger ratio
at K_max (e.g. 20000/30) tracks a little better and chatters more.

References: the paper's [1] and [13] (fuzzy tuning of the switching gain and of the
boundary layer of a sliding-mode controller).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.control.smc import B_HAT_RULES, SWITCHING, SMCConfig, sign_of, smc_law, switch
from ehservo.errors import ConfigError
from ehservo.fuzzy import CompiledMamdani, LeftShoulder, MamdaniSystem, RightShoulder, RuleTable, Triangle, infer2
from ehservo.fuzzy.variables import LinguisticVariable
from ehservo.plant.design import DesignVector

DISTANCE_TERMS = ("Z", "M", "B")
RATE_TERMS = ("N", "Z", "P")
OUTPUT_TERMS = ("Z", "S", "M", "B", "VB")
OUTPUT_CENTRES = (0.0, 0.25, 0.5, 0.75, 1.0)
#: rows: distance A (Z, M, B); columns: rate R (N, Z, P)
RULE_TABLE = (("Z", "Z", "S"), ("S", "M", "B"), ("M", "B", "VB"))
LAYER_SWITCHING = ("tanh", "sat")
S_PREV, STARTED = range(2)
PAPER = "paper section 6"
TUNED = "ehservo tuning (docs/controllers.md)"


def tuning_system() -> MamdaniSystem:
    """The normalised tuning map α = Φ(A, R) on [0, 1] × [−1, 1] (see the module docstring)."""
    dist = LinguisticVariable(
        "A", (0.0, 1.0), {"Z": LeftShoulder(0.0, 0.5), "M": Triangle(0.0, 0.5, 1.0), "B": RightShoulder(0.5, 1.0)}
    )
    rate = LinguisticVariable(
        "R", (-1.0, 1.0), {"N": LeftShoulder(-1.0, 0.0), "Z": Triangle(-1.0, 0.0, 1.0), "P": RightShoulder(0.0, 1.0)}
    )
    half = OUTPUT_CENTRES[1] - OUTPUT_CENTRES[0]
    # the universe reaches half a set beyond [0, 1], so no set is truncated: α = 0 exactly
    # when only Z fires (near the surface) and 1 when only VB does
    alpha = LinguisticVariable(
        "alpha", (OUTPUT_CENTRES[0] - half, OUTPUT_CENTRES[-1] + half),
        {t: Triangle(c - half, c, c + half) for t, c in zip(OUTPUT_TERMS, OUTPUT_CENTRES)},
    )
    return MamdaniSystem(
        (dist, rate), alpha, RuleTable("A", "R", DISTANCE_TERMS, RATE_TERMS, RULE_TABLE),
        and_op="product", implication="product",
    )


@dataclasses.dataclass(frozen=True)
class FuzzyTuningConfig:
    """Bounds and scalings of the fuzzy-tuned SMC (keys ``controller.smc-fuzzy-tuning.<name>``)."""

    K_min: float = param(3500.0, unit="m/s^3", lo=0.0, lo_open=True, source=PAPER, doc="switching gain near S = 0")
    K_max: float = param(15000.0, unit="m/s^3", lo=0.0, lo_open=True, source=TUNED, doc="switching gain far from S = 0")
    phi_min: float = param(7.0, unit="m/s^2", lo=0.0, lo_open=True, source=TUNED, doc="layer near S = 0")
    phi_max: float = param(30.0, unit="m/s^2", lo=0.0, lo_open=True, source=TUNED, doc="layer far from S = 0")
    S_n: float = param(
        10.0, unit="m/s^2", lo=0.0, lo_open=True, source=TUNED, doc="|S| counted as 'far' (A = |S|/S_n saturates)"
    )
    R_n: float = param(
        5000.0, unit="m/s^3", lo=0.0, lo_open=True, source=TUNED,
        doc="rate of |S| counted as 'fast' (R = sgn(S)*dS/dt / R_n saturates)",
    )
    lam: float = param(
        250.0, unit="1/s", lo=0.0, lo_open=True, source=f"{TUNED}; paper: 90", doc="sliding-surface pole (10)",
        key="lambda",
    )
    switching: str = param("tanh", choices=LAYER_SWITCHING, source="paper eq. (20)", doc="switching function")
    b_hat: str = param(
        "nominal", choices=B_HAT_RULES, source="docs/design-notes.md §3.2", doc="estimate of the control gain b"
    )
    b_uncertainty: float = param(
        0.5, lo=0.0, hi=1.0, hi_open=True, source="paper section 4", doc="relative bound of b for geometric-mean b̂"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.smc-fuzzy-tuning")
        prefix = "controller.smc-fuzzy-tuning"
        if self.K_max < self.K_min:
            raise ConfigError(f"{prefix}.K_max", f"must be >= K_min = {self.K_min:g}, got {self.K_max:g}")
        if self.phi_max < self.phi_min:
            raise ConfigError(f"{prefix}.phi_max", f"must be >= phi_min = {self.phi_min:g}, got {self.phi_max:g}")


class FuzzyTuningParams(NamedTuple):
    K_min: float
    K_span: float
    phi_min: float
    phi_span: float
    S_n: float
    R_n: float
    lam: float
    switching: float
    b_hat_factor: float
    Ts: float
    design: DesignVector
    fz: Any  # CompiledMamdani


@jit
def tuning_factor(S: float, S_rate: float, S_n: float, R_n: float, fz: CompiledMamdani) -> float:
    """α ∈ [0, 1] from S [m/s²] and its rate Ṡ [m/s³]: Φ(``|S|``/S_n, sgn(S)·Ṡ/R_n), inputs clipped."""
    A = min(abs(S) / S_n, 1.0)
    s = 1.0 if S > 0.0 else (-1.0 if S < 0.0 else 0.0)
    R = min(max(s * S_rate / R_n, -1.0), 1.0)
    return min(max(infer2(fz, A, R), 0.0), 1.0)


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("S", "m/s^2", "sliding variable (10)"),
    Signal("alpha", "-", "fuzzy tuning factor in [0, 1]"),
    Signal("K", "m/s^3", "switching gain in use"),
    Signal("phi", "m/s^2", "boundary-layer thickness in use"),
    Signal("u_eq", "V", "equivalent control (12)"),
    Signal("u_sw", "V", "switching control"),
    Signal("b_hat", "m/(s^3*V)", "estimate of the control gain b"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: FuzzyTuningParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_eq + u_sw [V]; logs S, α, K, φ, u_eq, u_sw, b̂."""
    u_eq, _, S, b_hat = smc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, sign_of(m.u_prev), 0.0, p.lam, 1.0, 0, p.b_hat_factor,
        p.design,
    )
    S_rate = (S - state[S_PREV]) / p.Ts if state[STARTED] != 0.0 else 0.0
    state[S_PREV] = S
    state[STARTED] = 1.0
    alpha = tuning_factor(S, S_rate, p.S_n, p.R_n, p.fz)
    K = p.K_min + alpha * p.K_span
    phi = p.phi_min + alpha * p.phi_span
    u_sw = -K / b_hat * switch(S / phi, int(p.switching))
    sig[SIG.S] = S
    sig[SIG.alpha] = alpha
    sig[SIG.K] = K
    sig[SIG.phi] = phi
    sig[SIG.u_eq] = u_eq
    sig[SIG.u_sw] = u_sw
    sig[SIG.b_hat] = b_hat
    return u_eq + u_sw


@LAWS.register("smc-fuzzy-tuning")
class FuzzyTuningSMC(Law):
    """SMC whose K and φ are scaled between bounds by fuzzy rules on ``|S|`` and its rate (the paper's [1], [13])."""

    name = "smc-fuzzy-tuning"
    Config = FuzzyTuningConfig
    signals = SIGNALS
    n_state = 2
    step = step
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "K_min": (500.0, 10000.0, True), "K_max": (3000.0, 40000.0, True), "phi_min": (0.5, 20.0, True),
        "phi_max": (1.0, 60.0, True), "S_n": (1.0, 100.0, True), "lambda": (20.0, 300.0, True),
    }

    @classmethod
    def compile(cls, config: FuzzyTuningConfig, ctx: CompileContext) -> FuzzyTuningParams:
        return FuzzyTuningParams(
            K_min=config.K_min, K_span=config.K_max - config.K_min, phi_min=config.phi_min,
            phi_span=config.phi_max - config.phi_min, S_n=config.S_n, R_n=config.R_n, lam=config.lam,
            switching=float(SWITCHING.index(config.switching)),
            b_hat_factor=SMCConfig(b_hat=config.b_hat, b_uncertainty=config.b_uncertainty).b_hat_factor(),
            Ts=ctx.Ts, design=ctx.design.vector(), fz=tuning_system().compile(),
        )

    @classmethod
    def boundary_layer(cls, config: FuzzyTuningConfig) -> float | None:
        """φ_min [m/s²], the layer near the surface (the layer in use is logged as ``phi``)."""
        return config.phi_min
