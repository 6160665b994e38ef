"""The C export of fuzzy systems with NOT terms, OR rules and Sugeno outputs is bit-exact with Python.

``export/support/mamdani.h`` ports ``ehservo.fuzzy.inference`` line by line, so the C
output at every point equals the compiled Python one (``==``, not a tolerance): probed
directly at 400 random points, the breakpoints and NaN for each of the files with NOT
and Sugeno, and in the fuzzy-pi law's closed loop (``u_fb`` sample for sample).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from export_c_helpers import PROBE_C, assert_probe_equals_python, compiled_controller
from test_export_c import build, drive, user_module  # type: ignore[import-not-found]

from ehservo.fuzzy import fresh_workspace, read_fis
from ehservo.scenario import load_scenario

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs the system C compiler 'cc'")

DATA = Path(__file__).resolve().parents[1] / "data" / "fis"
#: every file with NOT, OR rules or a Sugeno output (all four features are covered)
FILES = ("prod_weights_not.fis", "probor_or_not.fis", "sugeno_linear.fis", "sugeno_constant.fis")
#: the two the fuzzy-pi law accepts (input universes around 0)
LOOP_FILES = ("prod_weights_not.fis", "sugeno_linear.fis")

PROBE_PY = """\
    import dataclasses
    from typing import Any, NamedTuple

    import numpy as np

    from ehservo._jit import jit
    from ehservo.config.fields import param, validate
    from ehservo.control.base import CompileContext, Law, Meas
    from ehservo.fuzzy import infer2, read_fis


    @dataclasses.dataclass(frozen=True)
    class ProbeConfig:
        fis: str = param("", doc="the .fis file")

        def __post_init__(self) -> None:
            validate(self, "controller.fz-probe")


    class ProbeParams(NamedTuple):
        fz: Any


    @jit
    def probe_step(p: ProbeParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
        return infer2(p.fz, m.e1, m.e2)


    class FuzzyProbe(Law):
        # Outputs the fuzzy system's value at (e1, e2).

        name = "fz-probe"
        Config = ProbeConfig
        needs = frozenset({"x", "v"})
        step = probe_step

        @classmethod
        def compile(cls, config: ProbeConfig, ctx: CompileContext) -> ProbeParams:
            return ProbeParams(read_fis(config.fis, "fis").system.compile())
"""

@pytest.mark.parametrize("name", FILES)
def test_c_inference_equals_python(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    mod = user_module(tmp_path, monkeypatch, "fz_probe_not_sugeno", PROBE_PY, PROBE_C)
    fis = DATA / name
    sc = load_scenario("paper-nominal", [f'controller.laws=["{mod}:FuzzyProbe"]',
                                         f'controller.fz-probe.fis="{fis}"', "sim.t_end=0.01"])
    ctrl = compiled_controller(tmp_path, sc)
    system = read_fis(fis, "fis").system
    (lo0, hi0), (lo1, hi1) = (v.universe for v in system.input_list)
    rng = np.random.default_rng(3)
    u = rng.uniform(-0.1, 1.1, (400, 2))  # a little outside the ranges too (clipped)
    pts = [(lo0 + (hi0 - lo0) * a, lo1 + (hi1 - lo1) * b) for a, b in u]
    pts += [(a, b) for a in np.linspace(lo0, hi0, 9) for b in np.linspace(lo1, hi1, 9)] + [(np.nan, 0.0)]
    assert_probe_equals_python(ctrl, fresh_workspace(system.compile()), pts, name)


@pytest.mark.parametrize("name", LOOP_FILES)
def test_fuzzy_pi_loop_with_not_and_sugeno(name: str, tmp_path: Path) -> None:
    b = build(tmp_path, "paper-disturbance", (f'controller.fuzzy-pi.system="{DATA / name}"', "sim.t_end=0.3"))
    assert b.run.ok
    got = drive(b)
    assert np.array_equal(got["u_fb"], b.run["u_fb"])
    assert np.any(got["u_fb"] != 0.0)
