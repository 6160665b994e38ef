"""A plant model defined outside the package, in this one file: the design model (5) itself as a plant.

It shows that a plant model is one unit (parameters, states, equations, outputs, modes,
limits), that the engine is generic over the number of states (3 here, 6 in the paper's
plant) and that the paper's SMC+FB runs on it unchanged.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ehservo.extend import PLANTS, DesignModel, OperatingLimits, ParameterSet, PlantModel, Signal, StateInfo, jit_inline
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.plant.valve import signed_sqrt
from ehservo.scenario import load_scenario

DIVERGENCE = 100.0  # multiples of the stroke / typical velocity / acceleration


@jit_inline
def reduced_derivatives(y: tuple, u: float, F_ext: float, p: Any) -> tuple:
    """Eq. (5): jerk = -a1 x - a2 v - a3 a + b(x) u + d, with d from a constant F_ext.

    b(x) is the orifice gain at the load pressure the force balance implies and sgn(u), as in (5).
    """
    x, v, a = y
    c = 4.0 * p.beta_e / p.V_t
    a1 = c * p.C_tp * p.k / p.m
    a2 = p.k / p.m + c * p.A * p.A / p.m
    a3 = c * p.C_tp
    u_s = min(max(u, -p.u_max), p.u_max)
    P_L = (p.m * a + p.k * x + F_ext) / p.A
    s = 1.0 if u_s > 0.0 else (-1.0 if u_s < 0.0 else 0.0)
    b = 4.0 * p.beta_e * p.A / (p.V_t * p.m) * p.k_v * p.C_d * p.w * signed_sqrt(p.P_s - s * P_L, p.dp_lam)
    b = b / math.sqrt(p.rho)
    d = -(a3 / p.m) * F_ext  # dF/dt = 0 within a step (the force is held per step)
    return (v, a, -a1 * x - a2 * v - a3 * a + b * u_s + d)


@jit_inline
def reduced_output(y: tuple, F_ext: float, p: Any) -> tuple:
    """x, v, a and the load pressure that the force balance (4) implies, p_L = (m·a + k·x + F)/A."""
    x, v, a = y
    return (x, v, a, (p.m * a + p.k * x + F_ext) / p.A)


@PLANTS.register("test-reduced")
class ReducedPlant(PlantModel):
    """The third-order design model as a (frictionless, valve-less) plant."""

    name = "test-reduced"
    Params = SymmetricParams
    states = (StateInfo("x", "m", 0.1), StateInfo("v", "m/s", 1.0), StateInfo("a", "m/s^2", 10.0))
    outputs = (Signal("x", "m"), Signal("v", "m/s"), Signal("a", "m/s^2"), Signal("p_L", "Pa"))
    derivatives = reduced_derivatives
    output = reduced_output

    @classmethod
    def modes(cls, p: Any) -> dict[str, np.ndarray]:
        return {"hydraulic": Symmetric.design_model(SymmetricParams.default()).poles()}

    @classmethod
    def divergence_limits(cls, p: Any) -> np.ndarray:
        return np.array([2.0 * p.x_stop, DIVERGENCE, DIVERGENCE * 1e3])

    @classmethod
    def operating_limits(cls, params: ParameterSet) -> OperatingLimits:
        return Symmetric.operating_limits(params)

    @classmethod
    def design_model(cls, params: ParameterSet, uncertainty: float = 0.5) -> DesignModel:
        return Symmetric.design_model(params, uncertainty)


@pytest.fixture(scope="module")
def runs() -> dict[str, Any]:
    sets = ["plant.model=test-reduced", "design.model=symmetric"]
    return {ctype: load_scenario("paper-nominal", [*sets, f"controller.type={ctype}"]).run()
            for ctype in ("smc", "smc+fuzzy")}


def test_engine_runs_a_three_state_plant(runs: dict[str, Any]) -> None:
    r = runs["smc+fuzzy"]
    assert r.ok, r.message
    assert r.scenario.plant_model is ReducedPlant
    assert {"x", "v", "a", "p_L", "u_fb", "S"} <= set(r.signals)
    assert "z" not in r.signals  # no friction state: the engine logs the model's own states


def test_paper_controller_on_its_own_design_model(runs: dict[str, Any]) -> None:
    """On the model it was designed for (no friction, no valve), SMC stays deep inside its layer and
    tracks the quintic closely; the fuzzy PI then has almost nothing left to remove."""
    smc, fb = runs["smc"], runs["smc+fuzzy"]
    e_smc = np.abs(smc["x"] - smc["x_ref"])
    assert np.max(np.abs(smc["S"])) < 0.1 * 3.5
    assert np.max(e_smc) < 20e-6  # m
    assert np.max(np.abs(fb["x"] - fb["x_ref"])) < 20e-6


def test_plant_and_design_model_names_are_recorded(runs: dict[str, Any]) -> None:
    cfg = runs["smc"].meta["config"]
    assert cfg["plant"]["model"] == "test-reduced"
    assert cfg["design"]["model"] == "symmetric"


def test_on_its_design_model_smc_error_is_sampling_error() -> None:
    """Without friction or valve, the only error left is the zero-order hold's: it shrinks with Ts
    (measured 16.7 µm at 1 ms, 1.95 µm at 0.1 ms)."""
    errors = []
    for Ts, h in ((1e-3, 1e-4), (1e-4, 1e-5)):
        sc = load_scenario("paper-nominal", ["plant.model=test-reduced", "design.model=symmetric",
                                             "controller.type=smc", f"controller.Ts={Ts}", f"sim.h={h}"])
        r = sc.run()
        errors.append(float(np.max(np.abs(r["x"] - r["x_ref"]))))
    assert errors[0] / errors[1] > 5.0
