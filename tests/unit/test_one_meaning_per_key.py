"""One meaning per key: ``plant.*`` is the simulated plant only, ``design.*`` the controller's design model only.

``design.follows_plant = true`` makes the design follow the plant. Errors name the key as
given (``design.foo``), and a law's key given at the controller's top level points to the
law's own table (``controller.K`` -> ``controller.smc.K``).
"""

from __future__ import annotations

import pytest

from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario

SHORT = ["sim.t_end=0.01", "controller.type=smc"]


def test_plant_key_changes_only_the_plant() -> None:
    sc = load_scenario("paper-nominal", ["plant.m=48"])
    assert sc.plant["m"] == 48.0
    assert sc.design["m"] == 24.0  # the design stays nominal
    assert sc.design_model_numbers().m == 24.0
    assert not sc.design_follows_plant
    assert "plant differs from design in: m" in sc.design_rule()
    assert all(sc.plant[s] == sc.design[s] for s in sc.plant.symbols() if s != "m")


def test_design_key_changes_only_the_design() -> None:
    sc = load_scenario("paper-nominal", ["design.m=48"])
    assert sc.plant["m"] == 24.0
    assert sc.design["m"] == 48.0
    assert sc.design_model_numbers().m == 48.0
    assert "plant differs from design in: m" in sc.design_rule()


def test_design_follows_plant() -> None:
    sc = load_scenario("paper-nominal", ["design.follows_plant=true", "plant.m=48"])
    assert sc.plant["m"] == 48.0 and sc.design["m"] == 48.0 and sc.design_model_numbers().m == 48.0
    assert sc.design_follows_plant and "design follows the plant" in sc.design_rule()
    # design.* still applies on top of the followed plant
    sc2 = load_scenario("paper-nominal", ["design.follows_plant=true", "plant.m=48", "design.m=30"])
    assert sc2.plant["m"] == 48.0 and sc2.design["m"] == 30.0
    # the order of the overrides does not matter
    sc3 = load_scenario("paper-nominal", ["plant.m=48", "design.follows_plant=true"])
    assert sc3.design["m"] == 48.0
    # and a nominal scenario whose design follows the plant designs on the nominal plant
    assert load_scenario("paper-nominal", ["design.follows_plant=true"]).design["m"] == 24.0


def test_variants_from_with_overrides_keep_one_meaning() -> None:
    base = load_scenario("paper-nominal")
    plant_only = base.with_overrides({"plant.m": 48.0})
    design_only = base.with_overrides({"design.m": 48.0})
    assert (plant_only.plant["m"], plant_only.design["m"]) == (48.0, 24.0)
    assert (design_only.plant["m"], design_only.design["m"]) == (24.0, 48.0)
    assert (base.plant["m"], base.design["m"]) == (24.0, 24.0)  # the original is untouched


def test_the_controller_is_compiled_on_the_design_and_the_plant_simulated_on_the_plant() -> None:
    # b̂ at the first sample (P_L = 0, u_prev = 0) is b of the design model, ∝ 1/m
    nominal = load_scenario("paper-nominal", SHORT).run()
    plant_heavy = load_scenario("paper-nominal", [*SHORT, "plant.m=48"]).run()
    design_heavy = load_scenario("paper-nominal", [*SHORT, "design.m=48"]).run()
    following = load_scenario("paper-nominal", [*SHORT, "plant.m=48", "design.follows_plant=true"]).run()
    b0 = nominal["b_hat"][0]
    assert plant_heavy["b_hat"][0] == b0
    assert design_heavy["b_hat"][0] == pytest.approx(b0 / 2, rel=1e-12)
    assert following["b_hat"][0] == pytest.approx(b0 / 2, rel=1e-12)
    # the heavier plant moves differently under the same (nominal) controller
    assert abs(plant_heavy["x"][-1] - nominal["x"][-1]) > 0
    # and run.json records both sets
    cfg = plant_heavy.meta["config"]
    assert cfg["plant"]["m"] == 48.0 and cfg["design"]["m"] == 24.0 and cfg["design"]["follows_plant"] is False


@pytest.mark.parametrize(
    "override,match",
    [
        ("design.foo=1", r"^design\.foo: unknown key"),
        ("plant.foo=1", r"^plant\.foo: unknown key"),
        ("design.kv=1e-5", r"^design\.kv: unknown key; did you mean 'design\.k_v'"),
        ("design.m=-1", r"^design\.m: must be a finite number in \(0, inf\) kg"),
        ("design.F_s=100", r"^design\.F_s: static friction must be >= Coulomb"),
        ("design.follows_plant=yes", r"^design\.follows_plant: must be true or false"),
        ("controller.K=3000", r"^controller\.K: unknown key; each law has its own table: did you mean "
                              r"'controller\.smc\.K'"),
        ("controller.lambda=80", r"^controller\.lambda: .*'controller\.smc\.lambda'"),
        ("controller.N_e1=1000", r"^controller\.N_e1: .*'controller\.fuzzy-pi\.N_e1'"),
        ("controller.quantisation=1e-6", r"^controller\.quantisation: .*'sensing\.position\.resolution'"),
    ],
)
def test_errors_name_the_key_as_given(override: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_scenario("paper-nominal", [override])
