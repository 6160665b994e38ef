"""Helpers the C-export tests share: a scenario's controller compiled and loaded, probed against Python.

``test_export_c.py`` (the fuzzy engine's operators) and ``test_export_c_fuzzy.py`` (NOT terms,
OR rules, Sugeno outputs) both export a probe law whose output is one fuzzy inference at
(e1, e2), compile it and compare the C with the compiled Python at many points.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.export import c as cexport
from ehservo.fuzzy import infer2

#: the C of a probe law: the fuzzy system ``fz`` of its parameters at (E, CE) = (e1, e2)
PROBE_C = """\
    static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
    {
        (void)sig;
        return ehs_fz_infer2(&p->fz, p->fz_ftab, p->fz_itab, s->fz_work, m->e1, m->e2);
    }
"""


def compiled_controller(tmp: Path, sc: Any) -> cexport.CController:
    """The C controller of scenario ``sc``: exported into ``tmp``/src, compiled, loaded."""
    ex = cexport.generate(sc)
    cexport.write(ex, tmp / "src")
    return cexport.CController(cexport.compile_shared(tmp / "src", ex), ex)


def assert_probe_equals_python(ctrl: cexport.CController, fz: Any, points: Iterable[tuple[float, float]],
                               label: object = "") -> None:
    """The C probe's u_cmd equals ``infer2(fz, x0, x1)`` exactly at every point (NaN where Python's is NaN)."""
    for x0, x1 in points:
        want = infer2(fz, float(x0), float(x1))
        got = ctrl.step_inputs(x0, x1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).u_cmd
        assert (np.isnan(want) and np.isnan(got)) or got == want, (label, x0, x1, got, want)
