"""The estimator recipe of docs/architecture.md, taken from the doc itself, runs as a user's estimator.

The code block under "Add an estimator" is written to a module outside the package and
named by import path: it runs compiled with a position-only PID and with the fuzzy PI
(which needs v) under the rig profile, and a law that needs an acceleration is refused
with it in one line.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def _recipe() -> str:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text[text.index("### Add an estimator"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)  # type: ignore[union-attr]


def test_the_documented_estimator_runs_and_its_needs_are_checked(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "myobs.py").write_text(_recipe(), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    sets = ["sensing.profile=rig", "controller.estimator.type=myobs:AlphaBeta", "sim.t_end=1.0"]
    r = load_scenario("paper-nominal", [*sets, "controller.type=fuzzy-pi"]).run()
    assert r.ok
    # its velocity estimate is what the fuzzy PI read: e2 = v̂ − v_d, close to the true velocity error
    dv = r["e2"] + r["v_ref"] - r["v"]
    assert np.sqrt(np.mean(dv**2)) < 0.1 * np.max(np.abs(r["v_ref"]))
    with pytest.raises(ConfigError, match=r"law 'smc' needs acceleration \(a\), which estimator 'alpha-beta'"):
        load_scenario("paper-nominal", [*sets])
    sys.modules.pop("myobs", None)
