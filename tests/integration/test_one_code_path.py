"""The compiled engine and the interpreted equations are the same code: same numbers."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

SCRIPT = """
import json, numpy as np
from ehservo.scenario import load_scenario
r = load_scenario("paper-disturbance", ["sim.t_end=0.8", "controller.type={ctype}"]).run()
assert r.ok, r.message
print(json.dumps({{k: r[k].tolist() for k in ("x", "p_L", "u", "z")}}))
"""


def _run(ctype: str, disable_jit: bool) -> dict[str, np.ndarray]:
    env = dict(os.environ)
    env.pop("EHSERVO_DISABLE_JIT", None)
    if disable_jit:
        env["EHSERVO_DISABLE_JIT"] = "1"
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(ctype=ctype)], env=env, capture_output=True, text=True, check=True,
        timeout=600,
    )
    return {k: np.array(v) for k, v in json.loads(out.stdout).items()}


def test_interpreted_equations_reproduce_the_compiled_run() -> None:
    # 0.8 s of the closed loop with the 1 kN step: plant, LuGre, SMC, fuzzy PI and the generated
    # kernel, all interpreted in one process and compiled in the other
    fast = _run("smc+fuzzy", disable_jit=False)
    slow = _run("smc+fuzzy", disable_jit=True)
    for k, scale in (("x", 0.1), ("p_L", 1e7), ("u", 10.0), ("z", 1e-4)):
        np.testing.assert_allclose(slow[k], fast[k], rtol=0, atol=1e-9 * scale, err_msg=k)
