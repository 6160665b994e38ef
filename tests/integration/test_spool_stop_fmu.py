"""The spool's travel stop in the C port: the native plant FMU equals the run bit for bit at the stop.

The FMU tests of ``test_fmu_native.py`` drive the plants with small signals whose spool never
reaches ±xv_max; here an open-loop +10 V -> -10 V step with k_v raised to 6 times the travel at
u_max takes the spool of each plant model onto its upper stop, off it at the reversal and onto
the lower stop, so the C of ``valve.spool_derivatives`` and ``valve.spool_project``
(``plant/valve.c``) is checked against the compiled Python, every state at every sample.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from ehservo.export import fmu_native_xml
from ehservo.export.fmu_interface import write
from ehservo.scenario import load_scenario

fmpy = pytest.importorskip("fmpy", reason="the FMU is verified with FMPy (pip install 'ehservo[fmu]')")

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="the native FMU is compiled with the system C compiler")

#: k_v·u_max = 3 mm, 6 times the 0.5 mm travel (tests/unit/test_spool_stop.py)
K_V_SATURATING = 3e-4  # m/V
#: +10 V until 30 ms (at the upper stop from 12 ms), -10 V after (at the lower stop from about 54 ms)
SETS = [f"plant.k_v={K_V_SATURATING}", "controller.open-loop.signal=step", "controller.open-loop.bias=10",
        "controller.open-loop.amp=-20", "controller.open-loop.t0=0.03", "sim.t_end=0.08"]


def zoh(t: np.ndarray, **signals: np.ndarray) -> np.ndarray:
    """FMPy input table holding each value from t_k to t_{k+1} (a repeated time is a step in FMPy)."""
    tt = np.repeat(t, 2)[1:-1]
    out = np.zeros(tt.size, dtype=[("time", float), *((name, float) for name in signals)])
    out["time"] = tt
    for name, v in signals.items():
        out[name] = np.repeat(np.asarray(v, float)[:-1], 2)
    return out


@pytest.mark.parametrize("scenario", ["chirp-open-loop", "ident-steps"])
def test_plant_fmu_equals_the_run_on_and_off_the_stop(scenario: str, tmp_path: Path) -> None:
    sc = load_scenario(scenario, SETS)
    r = sc.run()
    xv_max = sc.plant["xv_max"]
    x_v = np.asarray(r["x_v"])
    # the run does what the test is for: both stops reached (exactly) and left
    assert np.count_nonzero(x_v == xv_max) > 5 and np.count_nonzero(x_v == -xv_max) > 5
    write(fmu_native_xml.generate(sc), tmp_path / "out")
    fmu = tmp_path / "out" / "plant.fmu"
    Ts = sc.controller.Ts
    t = np.arange(r["t"].size) * Ts
    names = [*sc.plant_model.state_names(), "a", "F_f"]
    got = fmpy.simulate_fmu(str(fmu), start_time=0.0, stop_time=float(t[-1]), step_size=Ts, output_interval=Ts,
                            input=zoh(t, u=r["u"], F_ext=r["F_ext"]), output=names)
    for name in names:
        # bit for bit: a difference means valve.py changed and plant/valve.c was not changed with it
        assert np.array_equal(got[name], r[name]), (name, float(np.max(np.abs(got[name] - r[name]))))
