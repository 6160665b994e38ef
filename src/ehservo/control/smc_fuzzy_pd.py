"""Sliding-mode control with a fuzzy PD in the feed-forward branch (law ``"smc-fuzzy-pd"``).

The structure of the paper's reference [16]: the SMC of eqs. (10)-(14), (20) plus a static
fuzzy PD on the position and velocity errors, added in parallel to the SMC output,

    u     = u_eq + u_sw + u_fpd                                 (cf. eq. 21 with a PD for the PI)
    u_fpd = −N_u·Φ(E, CE),   E = clip(N_e1·e1, ±1),  CE = clip(N_e2·e2, ±1),  e = x − x_d

Φ is a two-input Mamdani system built with :mod:`ehservo.fuzzy` (exact centroid):
five sets NB, NS, Z, PS, PB on each normalised input (triangles centred at −1, −½, 0, ½, 1,
shoulders at the ends: a partition of unity) and on the output (triangles of half-width
½ centred at the same points, NB and PB truncated by the universe), and the diagonal rule
table of a fuzzy PD (MacVicar-Whelan 1976), Φ = "E + CE" saturated::

    E \\ CE  NB  NS  Z   PS  PB
    NB      NB  NB  NB  NS  Z
    NS      NB  NB  NS  Z   PS
    Z       NB  NS  Z   PS  PB
    PS      NS  Z   PS  PB  PB
    PB      Z   PS  PB  PB  PB

The sets and rules are symmetric, so the map is **odd**: Φ(−E, −CE) = −Φ(E, CE), Φ(0, 0) = 0
(tested). With the default product AND and product implication it is monotone in both
inputs; its slope is 2/3 at the origin and 1 from about ``|E|`` = ¼, and it saturates at
±5/6 (the centroid of the truncated end sets). With ``inference = "min"`` (the paper's
min/min) the slope is 3/2 at the origin, and the map has small plateaus and dips
(docs/design-notes.md §6.1 describes the same effect for the paper's fuzzy PI).

Small-signal gains (product inference): a proportional gain (2/3)·N_u·N_e1 [V/m] and a
derivative gain (2/3)·N_u·N_e2 [V·s/m]; the PD's authority is ±(5/6)·N_u. The SMC sees
u_fpd as part of its disturbance; inside the boundary layer the PD stiffens the loop
(the steady-state error at rest falls from ``|d|``·φ/(K·λ²) to about
``|d|``/(K·λ²/φ + b·(2/3)·N_u·N_e1)), and outside it the PD supplies up to (5/6)·N_u of
holding force the switching term's K/b̂ lacks. It has no integral action: a constant
load leaves an offset.

Defaults tuned by ehservo on ``paper-nominal`` and ``paper-disturbance``
(docs/controllers.md), with the paper's SMC gains: N_e1 = 5000 m⁻¹ (E saturates at
``|e1|`` = 0.2 mm), N_u = 0.25 V, so the proportional gain is 830–1250 V/m; the loop starts
to oscillate (the hydraulic resonance at 522 rad/s) from about N_u·N_e1 = 2000 V/m
(measured), as the PID does from K_p ≈ 800 V/m (docs/design-notes.md §3.5). The
velocity scaling N_e2 = 10 s/m adds little damping; much more (40 s/m) rings.

References: the paper's [16]; N. J. MacVicar-Whelan, "Fuzzy sets for man-machine
interaction", Int. J. Man-Machine Studies 8, 1976 (the diagonal rule table).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.control.smc import B_HAT_RULES, SWITCHING, SMCConfig, sign_of, smc_law
from ehservo.fuzzy import CompiledMamdani, LeftShoulder, MamdaniSystem, RightShoulder, RuleTable, Triangle, infer2
from ehservo.fuzzy.variables import LinguisticVariable
from ehservo.plant.design import DesignVector

#: Term names of the inputs and the output, most negative first.
TERMS = ("NB", "NS", "Z", "PS", "PB")
#: Set centres on the normalised universe [-1, 1].
CENTRES = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Rows E, columns CE: the consequent index is clip(i + j, -2, 2) (MacVicar-Whelan).
RULE_TABLE = tuple(tuple(TERMS[min(max(i + j - 2, 0), 4)] for j in range(5)) for i in range(5))
INFERENCE = ("product", "min")
PAPER = "paper section 6"


def fuzzy_pd_system(inference: str = "product") -> MamdaniSystem:
    """The normalised fuzzy PD Φ(E, CE) on [-1, 1]² (see the module docstring).

    ``inference``: ``"product"`` (product AND and implication: monotone) or ``"min"``
    (min/min, as the paper's fuzzy PI); aggregation max, centroid.
    """
    half = CENTRES[1] - CENTRES[0]

    def inputs(name: str) -> LinguisticVariable:
        sets: dict[str, Any] = {"NB": LeftShoulder(CENTRES[0], CENTRES[1])}
        for t in range(1, 4):
            sets[TERMS[t]] = Triangle(CENTRES[t - 1], CENTRES[t], CENTRES[t + 1])
        sets["PB"] = RightShoulder(CENTRES[3], CENTRES[4])
        return LinguisticVariable(name, (-1.0, 1.0), sets)

    out = LinguisticVariable("P", (-1.0, 1.0), {t: Triangle(c - half, c, c + half) for t, c in zip(TERMS, CENTRES)})
    return MamdaniSystem(
        (inputs("E"), inputs("CE")), out, RuleTable("E", "CE", TERMS, TERMS, RULE_TABLE),
        and_op=inference, implication=inference,
    )


@dataclasses.dataclass(frozen=True)
class FuzzyPDSMCConfig:
    """Gains of the SMC and the fuzzy PD (keys ``controller.smc-fuzzy-pd.<name>``)."""

    K: float = param(3500.0, unit="m/s^3", lo=0.0, source=PAPER, doc="switching gain")
    lam: float = param(
        90.0, unit="1/s", lo=0.0, lo_open=True, source=PAPER, doc="sliding-surface pole (10)", key="lambda"
    )
    phi: float = param(3.5, unit="m/s^2", lo=0.0, lo_open=True, source=PAPER, doc="boundary-layer thickness")
    switching: str = param("tanh", choices=SWITCHING, source="paper eqs. (14), (20)", doc="switching function")
    N_e1: float = param(
        5000.0, unit="1/m", lo=0.0, lo_open=True, source="ehservo tuning (docs/controllers.md)",
        doc="position-error scaling E = N_e1*e1 (E saturates at |e1| = 1/N_e1)",
    )
    N_e2: float = param(
        10.0, unit="s/m", lo=0.0, source="ehservo tuning (docs/controllers.md)",
        doc="velocity-error scaling CE = N_e2*e2",
    )
    N_u: float = param(
        0.25, unit="V", lo=0.0, source="ehservo tuning (docs/controllers.md)",
        doc="output scaling: u_fpd = -N_u*Phi(E, CE), |u_fpd| <= (5/6)*N_u",
    )
    inference: str = param(
        "product", choices=INFERENCE, source="ehservo (monotone map)", doc="AND and implication operators"
    )
    b_hat: str = param(
        "nominal", choices=B_HAT_RULES, source="docs/design-notes.md §3.2", doc="estimate of the control gain b"
    )
    b_uncertainty: float = param(
        0.5, lo=0.0, hi=1.0, hi_open=True, source="paper section 4", doc="relative bound of b for geometric-mean b̂"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.smc-fuzzy-pd")


class FuzzyPDSMCParams(NamedTuple):
    K: float
    lam: float
    phi: float
    switching: float
    N_e1: float
    N_e2: float
    N_u: float
    b_hat_factor: float
    design: DesignVector
    fz: Any  # CompiledMamdani


@jit
def fuzzy_pd(e1: float, e2: float, N_e1: float, N_e2: float, N_u: float, fz: CompiledMamdani) -> float:
    """u_fpd [V] = −N_u·Φ(clip(N_e1·e1), clip(N_e2·e2)) for errors e1 [m], e2 [m/s] (e = x − x_d)."""
    E = min(max(N_e1 * e1, -1.0), 1.0)
    CE = min(max(N_e2 * e2, -1.0), 1.0)
    return -N_u * infer2(fz, E, CE)


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (
    Signal("S", "m/s^2", "sliding variable (10)"),
    Signal("u_eq", "V", "equivalent control (12)"),
    Signal("u_sw", "V", "switching control (20)"),
    Signal("u_fpd", "V", "fuzzy PD output"),
    Signal("b_hat", "m/(s^3*V)", "estimate of the control gain b"),
)
SIG = signal_slots(SIGNALS)


@jit
def step(p: FuzzyPDSMCParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_eq + u_sw + u_fpd [V]; logs S, u_eq, u_sw, u_fpd, b̂."""
    u_eq, u_sw, S, b_hat = smc_law(
        m.e1, m.e2, m.e3, m.x, m.v, m.a, m.j_d, m.p_L, sign_of(m.u_prev), p.K, p.lam, p.phi, int(p.switching),
        p.b_hat_factor, p.design,
    )
    u_fpd = fuzzy_pd(m.e1, m.e2, p.N_e1, p.N_e2, p.N_u, p.fz)
    sig[SIG.S] = S
    sig[SIG.u_eq] = u_eq
    sig[SIG.u_sw] = u_sw
    sig[SIG.u_fpd] = u_fpd
    sig[SIG.b_hat] = b_hat
    return u_eq + u_sw + u_fpd


@LAWS.register("smc-fuzzy-pd")
class FuzzyPDSMC(Law):
    """SMC plus a fuzzy PD on (e1, e2) in the feed-forward branch (the paper's [16])."""

    name = "smc-fuzzy-pd"
    Config = FuzzyPDSMCConfig
    signals = SIGNALS
    step = step
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "K": (500.0, 20000.0, True), "lambda": (20.0, 300.0, True), "phi": (0.5, 50.0, True),
        "N_e1": (100.0, 20000.0, True), "N_e2": (0.1, 100.0, True), "N_u": (0.01, 2.0, True),
    }

    @classmethod
    def compile(cls, config: FuzzyPDSMCConfig, ctx: CompileContext) -> FuzzyPDSMCParams:
        return FuzzyPDSMCParams(
            K=config.K, lam=config.lam, phi=config.phi, switching=float(SWITCHING.index(config.switching)),
            N_e1=config.N_e1, N_e2=config.N_e2, N_u=config.N_u,
            b_hat_factor=SMCConfig(b_hat=config.b_hat, b_uncertainty=config.b_uncertainty).b_hat_factor(),
            design=ctx.design.vector(), fz=fuzzy_pd_system(config.inference).compile(),
        )

    @classmethod
    def boundary_layer(cls, config: FuzzyPDSMCConfig) -> float | None:
        return config.phi
