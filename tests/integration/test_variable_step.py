"""Variable-step solvers from the scenario and the CLI (issue 23 item 4): ``sim.method = radau | bdf | lsoda``.

The same plant under the same sampled controller (zero-order hold between samples), with
scipy's solver restarted at every sample instead of the fixed-step kernel: the two agree
to the accuracy of the fixed step, and where the variable-step path cannot go (a study,
whose rows run as lanes of the compiled loop) the refusal is one line naming sim.method.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario

#: the paper's first move, long enough for the acceleration and the first part of the deceleration
SHORT = ["sim.t_end=0.3"]
#: agreement of the position [m]: measured 4.4e-11 m for radau and lsoda at rtol 1e-9, the same as between the
#: fixed-step runs at h = 1e-5 s and 1e-6 s (the difference is the fixed step's own error), on a 34 mm move
X_TOL = 1e-9
#: agreement of the command [V]: measured 1.1e-8 V (radau) and 1.5e-8 V (lsoda)
U_TOL = 1e-6


@pytest.mark.parametrize("method", ["radau", "lsoda"])
def test_variable_step_run_equals_the_fixed_step_run_within_tolerance(method: str) -> None:
    fixed = load_scenario("paper-nominal", SHORT).run()
    var = load_scenario("paper-nominal", [*SHORT, f"sim.method={method}", "sim.rtol=1e-9"]).run()
    assert fixed.ok and var.ok, (fixed.message, var.message)
    assert var.meta["solver"] == {"radau": "Radau", "lsoda": "LSODA"}[method]
    # both log once per controller sample, at the sample instants (k*Ts against integer ticks times h)
    assert fixed.t.shape == var.t.shape and np.allclose(fixed.t, var.t, rtol=0.0, atol=1e-12)
    assert np.max(np.abs(fixed["x"] - var["x"])) < X_TOL
    assert np.max(np.abs(fixed["u"] - var["u"])) < U_TOL
    # and the tolerance is what makes them agree: a loose one is measurably further off
    loose = load_scenario("paper-nominal", [*SHORT, f"sim.method={method}", "sim.rtol=1e-3",
                                            "sim.atol_scale=1e-3"]).run()
    assert np.max(np.abs(fixed["x"] - loose["x"])) > np.max(np.abs(fixed["x"] - var["x"]))


def test_unknown_method_names_every_choice() -> None:
    with pytest.raises(ConfigError, match=r"sim.method: must be one of 'rk4', .*'radau', 'bdf', 'lsoda', "
                                          r"or an import path 'package.module:NAME', got 'rk45'"):
        load_scenario("paper-nominal", ["sim.method=rk45"])


def test_cli_run_and_the_refusal_in_a_study(tmp_path: Path) -> None:
    run = subprocess.run([sys.executable, "-m", "ehservo", "run", "paper-nominal", "--set", "sim.t_end=0.05",
                          "--set", "sim.method=bdf", "--out", str(tmp_path / "run")],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "run" / "signals.csv").is_file()
    mc = subprocess.run([sys.executable, "-m", "ehservo", "montecarlo", "paper-nominal", "--n", "2", "--workers", "1",
                         "--no-progress", "--set", "sim.t_end=0.05", "--set", "sim.method=radau",
                         "--out", str(tmp_path / "mc")], capture_output=True, text=True, timeout=600)
    assert mc.returncode == 2, mc.stderr
    line = mc.stderr.strip()
    assert line.count("\n") == 0 and line.startswith("ehservo: error: sim.method: 'radau' is a variable-step solver")
    assert not (tmp_path / "mc").exists()
