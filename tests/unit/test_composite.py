"""The composite controller: strict configuration, and the laws stepped from Python equal the compiled kernel."""

from __future__ import annotations

import numpy as np
import pytest

from ehservo.control import ControllerSpec
from ehservo.control.sensor import MEAS_SIGNALS, make_meas
from ehservo.errors import ConfigError
from ehservo.inputs.reference import paper_reference
from ehservo.scenario import Scenario, scenario
from ehservo.sensing.chain import N_CHAIN_STATE, acquire
from ehservo.sim.engine import prepare, simulate, simulate_reference


class PythonController:
    """The scenario's sensor stage and laws stepped one by one from Python (no generated kernel)."""

    def __init__(self, sc: Scenario) -> None:
        self.run = prepare(sc)
        self.laws = [s.law for s in sc.controller.laws]
        self.estimator = sc.controller.estimator.estimator
        self.u_max = self.run.u_max
        self.reset()

    def reset(self) -> None:
        self.ss = self.run.sensor_state.copy()
        self.states = [S.copy() for S in self.run.law_states]
        self.sig = np.zeros(self.run.n_signals)
        self.u_prev = 0.0

    def step(self, k: int, o: np.ndarray, ref: np.ndarray) -> float:
        n = len(MEAS_SIGNALS)
        ne = len(self.estimator.signals)
        sp = self.run.sensor
        c = acquire(sp.chain, self.ss[:N_CHAIN_STATE], k, tuple(float(v) for v in o))
        u_applied = min(max(self.u_prev, -self.u_max), self.u_max)  # ideal chain: saturation only, no delay
        e = self.estimator.step(sp.est, self.ss[N_CHAIN_STATE:], c, u_applied, self.sig[n : n + ne])
        m = make_meas(c, e, ref, self.u_prev, self.sig[:n])
        u, off = 0.0, n + ne
        for law, P, S in zip(self.laws, self.run.law_params, self.states):
            u += law.step(P, S, m, self.sig[off : off + len(law.signals)])
            off += len(law.signals)
        self.u_prev = u
        return u


def test_compiled_controller_matches_engine() -> None:
    sc = scenario(controller={"type": "smc+fuzzy"}, reference=paper_reference().to_config(),
                  sim={"t_end": 0.3, "h": 1e-4})
    a = simulate(sc)
    b = simulate_reference(sc, solver="fixed")
    np.testing.assert_array_equal(a["u"], b["u"])
    np.testing.assert_array_equal(a["x"], b["x"])
    c = simulate_reference(sc, solver="fixed", controller=PythonController(sc))
    np.testing.assert_array_equal(a["u"], c["u"])


@pytest.mark.parametrize(
    "table,match",
    [
        ({"type": "smx"}, r"controller\.type: unknown controller 'smx'.*did you mean 'smc'"),
        ({"type": "smc", "smc": {"lamda": 90}},
         r"controller\.smc\.lamda: unknown key; did you mean 'controller\.smc\.lambda'"),
        ({"type": "smc", "smc": {"K": -1.0}}, r"controller\.smc\.K: must be a finite number in \[0, inf\)"),
        ({"type": "smc", "smc": {"phi": 0.0}}, r"controller\.smc\.phi: must be a finite number in \(0, inf\)"),
        ({"type": "smc", "smc": {"switching": "sign"}},
         r"controller\.smc\.switching: must be one of 'tanh', 'sat', 'sgn'"),
        ({"type": "smc+fuzzy", "fuzzy-pi": {"fuzzy_every": 0}}, r"controller\.fuzzy-pi\.fuzzy_every"),
        ({"type": "pid", "pid": {"Kp": "high"}}, r"controller\.pid\.Kp"),
        ({"type": "open-loop", "open-loop": {"signal": "csv"}}, r"controller\.open-loop\.file"),
        # a law's key at the top level points to the law's own table
        ({"type": "smc", "K": 3000.0}, r"controller\.K: unknown key; each law has its own table: did you mean "
                                       r"'controller\.smc\.K'"),
        ({"type": "smc", "quantisation": 1e-6}, r"controller\.quantisation: .*'sensing\.position\.resolution'"),
    ],
)
def test_bad_controller_config(table: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ConfigError, match=match):
        ControllerSpec.from_config(table)
