"""``precision="single"``: the float32 build compiles cleanly and what it does to the loop is measured.

The single build is the double build rewritten mechanically (``ehservo.export.c_precision``):
it must compile under the same strict flags, contain no double arithmetic, and stay close to the
double build: sample by sample on the same measured channels (default run), and closed loop on
both paper scenarios under the rig profile (slow; measured numbers in docs/c-export.md, "float32").
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_export_c import build, closed_loop, drive

from ehservo.export import c as cexport

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs the system C compiler 'cc'")

#: float32 against double on the same input stream, per sample [V] (measured: see the print)
SAMPLE_TOL = 0.05
#: closed loop: RMS position difference float32 - double [m] (measured 0.3 µm; docs/c-export.md)
CLOSED_RMS_TOL = 1e-6


def _code(text: str) -> str:
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


def test_single_build_is_float_throughout_and_close_to_double(tmp_path: Path) -> None:
    b = build(tmp_path, "paper-nominal", ())
    s = build(tmp_path, "paper-nominal", (), precision="single", run=b.run)
    P = s.export.prefix
    for name in s.export.library_sources:
        code = _code((s.src / name).read_text())
        assert not re.search(r"\bdouble\b", code), name
        assert not re.search(r"(?<![\w.])\d+\.\d*(?:[eE][-+]?\d+)?(?![\w.f])", code), name  # every literal is float
        cmd = ["cc", *cexport.CFLAGS, "-c", str(s.src / name), "-o", "/dev/null"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stderr
    assert "tanhf(" in (s.src / f"{P}.c").read_text()
    got_d, got_s = drive(b), drive(s)
    du = float(np.max(np.abs(got_s["u_cmd"] - got_d["u_cmd"])))
    assert 0.0 < du <= SAMPLE_TOL
    print(f"\nfloat32 vs double, paper-nominal SMC+FB, same inputs: max |du_cmd| = {du:.3g} V")


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-nominal", "paper-disturbance"])
def test_closed_loop_float32_against_double(scenario: str, tmp_path: Path) -> None:
    sets = ("sensing.profile=rig", "controller.estimator.type=kalman")
    b = build(tmp_path, scenario, sets)
    s = build(tmp_path, scenario, sets, precision="single", run=b.run)
    rd, _ = closed_loop(b)
    rs, _ = closed_loop(s)
    assert np.array_equal(rd["x"], b.run["x"])  # the double C in the loop is the simulation
    rms = float(np.sqrt(np.mean((rs["x"] - rd["x"]) ** 2)))
    assert rms <= CLOSED_RMS_TOL
    print(f"\n{scenario}, rig, SMC+FB on kalman: float32 - double RMS dx = {rms * 1e6:.3f} um")
