"""The paper's claims as data: every threshold written once.

Read by the paper reproduction (``ehservo paper``: judged from the four runs) and by the
pass flags of batch tables, Monte Carlo and sweeps (judged per run). The statements
and their justification are in docs/design-notes.md §5.
"""

from __future__ import annotations

import dataclasses

#: Claim 1: "steady state error was reduced by factor bigger than 4" (paper §6).
FACTOR_MIN = 4.0
#: Steady-state |e1| of SMC alone on the paper plant: φ·atanh(5.10·F_f/K)/λ² ≈ 0.13 mm at the
#: Coulomb level (docs/design-notes.md §5; ehservo measures 0.153 mm). A single run "keeps
#: claim 1" when its steady-state error is below this divided by FACTOR_MIN.
SMC_STEADY_STATE = 0.13e-3  # m
#: Claim 1 for one run [m].
SS_LIMIT = SMC_STEADY_STATE / FACTOR_MIN
#: Claim 2: an overshoot below 1 nm counts as none: above the step-size sensitivity of x in
#: the nominal runs (max |Δx| < 1e-10 m between h = 1e-4 s and 5e-5 s) and three decades
#: below a fine encoder count (1 µm); the SMC+FB overshoots are 0.3-1.1 µm.
OVERSHOOT_TOL = 1e-9  # m
#: Claim 4a: "SMC cannot fulfill the given task": the error must reach at least 10 mm (20 %
#: of the 50 mm move) after the onset; the paper speaks of tens of mm.
SMC_FAIL_ERROR = 10e-3  # m
#: Claim 4b: the paper reads "approximately 0.3 s" off its Fig. 10 ...
PAPER_RECOVERY = 0.3  # s
#: ... the valve and the recovery criterion are ours (docs/design-notes.md §1, §5), so
#: anything up to 0.5 s counts as reproducing it, in ``ehservo paper`` and in every batch.
RECOVERY_MAX = 0.5  # s


@dataclasses.dataclass(frozen=True)
class PassCriteria:
    """Thresholds of the per-run pass flags (defaults: the paper's claims above).

    Attributes
    ----------
    ss_limit:
        Claim 1 [m]: the worst steady-state |e1| must be below this.
    recovery_limit:
        Claim 4 [s]: the disturbance is removed (|e1| back below its pre-step level for
        good, the run settled before the step) within this time.
    """

    ss_limit: float = SS_LIMIT
    recovery_limit: float = RECOVERY_MAX
