"""The fuzzy PI law (section 5): increment, input saturation, anti-windup clamp, slower sample time."""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.control.fuzzy_pi import fuzzy_pi_update
from ehservo.fuzzy import paper_fuzzy_pi
from ehservo.inputs.reference import paper_reference
from ehservo.scenario import scenario
from ehservo.sim.engine import simulate


def test_fuzzy_pi_increment_and_clamp() -> None:
    sysf = paper_fuzzy_pi()
    fz = sysf.compile()
    e1, e2 = -2e-4, 1e-3
    E, CE = 1667 * e1, 50 * e2
    du = sysf(E, CE)
    assert fuzzy_pi_update(0.1, e1, e2, 1667.0, 50.0, 0.008, 10.0, fz) == pytest.approx(0.1 + 0.008 * du, rel=1e-14)
    # inputs saturate at ±1 after scaling
    assert fuzzy_pi_update(0.0, -1.0, -1.0, 1667.0, 50.0, 0.008, 10.0, fz) == pytest.approx(0.008 * sysf(-1, -1))
    # anti-windup clamp
    assert fuzzy_pi_update(9.999, -1.0, -1.0, 1667.0, 50.0, 0.008, 10.0, fz) == 10.0
    assert abs(fuzzy_pi_update(0.0, 0.0, 0.0, 1667.0, 50.0, 0.008, 10.0, fz)) < 1e-17  # du(0, 0) = 0 up to rounding


def test_fuzzy_runs_every_n_samples() -> None:
    sc = scenario(
        controller={"type": "fuzzy-pi", "fuzzy-pi": {"fuzzy_every": 4}},
        reference=paper_reference().to_config(),
        sim={"t_end": 0.1, "h": 1e-4},
    )
    r = simulate(sc)
    changes = np.nonzero(np.diff(r["u_fb"]))[0] + 1
    assert changes.size > 5 and np.all(changes % 4 == 0)
