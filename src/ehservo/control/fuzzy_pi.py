"""The incremental fuzzy PI of paper section 5 (law ``"fuzzy-pi"``), in parallel with SMC in eq. (21).

    E  = clip(N_e1·e1, ±1),   CE = clip(N_e2·e2, ±1)
    u_fb(k) = clip(u_fb(k−1) + N_du·Δu(E, CE), ±u_fb_max)

Δu is the paper's Mamdani map (max-min, exact centre of gravity; :mod:`ehservo.fuzzy`);
the clamp is an anti-windup the paper does not have (docs/design-notes.md §3). The
fuzzy PI may run every ``fuzzy_every`` controller samples.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas
from ehservo.fuzzy import CompiledMamdani, infer2, paper_fuzzy_pi
from ehservo.plant.base import Signal

PAPER = "paper section 6"


@dataclasses.dataclass(frozen=True)
class FuzzyPIConfig:
    """Scalings of the fuzzy PI (keys ``controller.fuzzy-pi.<name>``), paper defaults."""

    N_e1: float = param(1667.0, unit="1/m", lo=0.0, lo_open=True, source=PAPER, doc="position-error scaling")
    N_e2: float = param(50.0, unit="s/m", lo=0.0, lo_open=True, source=PAPER, doc="velocity-error scaling")
    N_du: float = param(0.008, unit="V", lo=0.0, source=PAPER, doc="output-increment scaling")
    fuzzy_every: int = param(
        1, lo=1, hi=1_000_000, source="docs/design-notes.md §1", doc="fuzzy sample time as a multiple of controller.Ts"
    )
    u_fb_max: float = param(
        10.0, unit="V", lo=0.0, lo_open=True, source="docs/design-notes.md §3 (anti-windup)", doc="clamp of u_fb"
    )

    def __post_init__(self) -> None:
        validate(self, "controller.fuzzy-pi")


class FuzzyPIParams(NamedTuple):
    N_e1: float
    N_e2: float
    N_du: float
    fuzzy_every: float
    u_fb_max: float
    fz: Any  # CompiledMamdani


@jit
def fuzzy_pi_update(
    u_fb: float, e1: float, e2: float, N_e1: float, N_e2: float, N_du: float, u_fb_max: float, fz: CompiledMamdani
) -> float:
    """The next u_fb [V] from the previous one and the errors e1 [m], e2 [m/s]."""
    E = min(max(N_e1 * e1, -1.0), 1.0)
    CE = min(max(N_e2 * e2, -1.0), 1.0)
    du = infer2(fz, E, CE)
    return min(max(u_fb + N_du * du, -u_fb_max), u_fb_max)


@jit
def step(p: FuzzyPIParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_fb [V] (updated every ``fuzzy_every`` samples, held in between)."""
    if int(m.k) % int(p.fuzzy_every) == 0:
        state[0] = fuzzy_pi_update(state[0], m.e1, m.e2, p.N_e1, p.N_e2, p.N_du, p.u_fb_max, p.fz)
    sig[0] = state[0]
    return state[0]


@LAWS.register("fuzzy-pi")
class FuzzyPI(Law):
    """Incremental fuzzy PI (section 5)."""

    name = "fuzzy-pi"
    Config = FuzzyPIConfig
    signals = (Signal("u_fb", "V", "fuzzy PI output"),)
    n_state = 1
    step = step
    tunable = {"N_e1": (200.0, 10000.0, True), "N_e2": (5.0, 500.0, True), "N_du": (0.001, 0.05, True)}

    @classmethod
    def compile(cls, config: FuzzyPIConfig, ctx: CompileContext) -> FuzzyPIParams:
        return FuzzyPIParams(
            N_e1=config.N_e1, N_e2=config.N_e2, N_du=config.N_du, fuzzy_every=float(config.fuzzy_every),
            u_fb_max=config.u_fb_max, fz=paper_fuzzy_pi().compile(),
        )
