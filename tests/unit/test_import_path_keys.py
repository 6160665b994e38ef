"""Where a name is accepted an import path is too: sim.method and controller.type (issue 21)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.scenario import load_scenario

SHORT = ["sim.t_end=0.02"]


def test_sim_method_by_import_path_is_the_named_tableau_bit_for_bit() -> None:
    by_name = load_scenario("paper-nominal", [*SHORT, "sim.method=rk4"]).run()
    by_path = load_scenario("paper-nominal", [*SHORT, "sim.method=ehservo.sim.integrators:RK4"])
    assert by_path.sim.tableau.name == "rk4"
    r = by_path.run()
    assert np.array_equal(r["x"], by_name["x"]) and np.array_equal(r["u"], by_name["u"])


@pytest.mark.parametrize(("value", "says"), [
    ("nosuchmodule:TAB", "nosuchmodule"),
    ("ehservo.sim.integrators:NO_SUCH", "NO_SUCH"),
    ("ehservo.sim.integrators:VARIABLE_STEP", "ButcherTableau"),
])
def test_a_wrong_sim_method_import_path_is_one_line(value: str, says: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario("paper-nominal", [f"sim.method={value}"])
    msg = str(err.value)
    assert msg.startswith("sim.method:") and "\n" not in msg and says in msg, msg


def test_an_unknown_sim_method_names_the_import_path_form() -> None:
    with pytest.raises(ConfigError, match=r"or an import path 'package.module:NAME'"):
        load_scenario("paper-nominal", ["sim.method=rk5"])


def test_controller_type_by_import_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = 'PAPER = ("smc", "fuzzy-pi")\nNOT_LAWS = 3\nNOT_NAMES = (1, 2)\n'
    (tmp_path / "mycomposites.py").write_text(text, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        sc = load_scenario("paper-nominal", ["controller.type=mycomposites:PAPER"])
        assert sc.controller.law_names == ("smc", "fuzzy-pi")
        assert sc.controller.type == "smc+fuzzy"  # the same laws as the registered composite
        for attr, says in (("NOT_LAWS", "not a controller composite"), ("NOT_NAMES", "tuple of law names")):
            with pytest.raises(ConfigError) as err:
                load_scenario("paper-nominal", [f"controller.type=mycomposites:{attr}"])
            msg = str(err.value)
            assert msg.startswith("controller.type:") and says in msg and "\n" not in msg, msg
    finally:
        sys.modules.pop("mycomposites", None)
