"""Incremental fuzzy PI controller, paper section 5.

    E  = clip(N_e1·e1, ±1),  CE = clip(N_e2·e2, ±1)
    u_fb(k) = clip(u_fb(k−1) + N_Δu·Δu(E, CE), ±u_fb_max)

Δu is the Mamdani inference of :func:`ehservo.fuzzy.paper_fuzzy_pi` (exact centroid).
The clamp is an anti-windup not in the paper (paper-notes §3). The fuzzy block may run
slower than the SMC: every ``fuzzy_every`` controller samples.
"""

from __future__ import annotations

import dataclasses

from ehservo._jit import jit
from ehservo.config import param, validate
from ehservo.fuzzy import CompiledMamdani, infer2

PAPER = "paper section 6"


@dataclasses.dataclass(frozen=True)
class FuzzyPIConfig:
    """Scalings of the fuzzy PI (keys ``controller.<name>``), paper defaults."""

    N_e1: float = param(1667.0, unit="1/m", lo=0.0, lo_open=True, source=PAPER, doc="position-error scaling")
    N_e2: float = param(50.0, unit="s/m", lo=0.0, lo_open=True, source=PAPER, doc="velocity-error scaling")
    N_du: float = param(0.008, unit="V", lo=0.0, source=PAPER, doc="output-increment scaling")
    fuzzy_every: int = param(
        1, lo=1, source="paper-notes §1", doc="fuzzy sample time as a multiple of controller.Ts"
    )
    u_fb_max: float = param(
        10.0, unit="V", lo=0.0, lo_open=True, source="paper-notes §3 (anti-windup)", doc="clamp of u_fb"
    )

    def __post_init__(self) -> None:
        validate(self, "controller")


@jit
def fuzzy_pi_update(
    u_fb: float, e1: float, e2: float, N_e1: float, N_e2: float, N_du: float, u_fb_max: float, fz: CompiledMamdani
) -> float:
    """The next u_fb [V] from the previous one and the errors e1 [m], e2 [m/s]."""
    E = min(max(N_e1 * e1, -1.0), 1.0)
    CE = min(max(N_e2 * e2, -1.0), 1.0)
    du = infer2(fz, E, CE)
    return min(max(u_fb + N_du * du, -u_fb_max), u_fb_max)
