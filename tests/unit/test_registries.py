"""One registry mechanism for every pluggable part: laws, plants, integrators, references, disturbances."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from ehservo.config.fields import param, to_mapping, validate
from ehservo.control.base import LAWS
from ehservo.errors import ConfigError
from ehservo.inputs.disturbance import DISTURBANCES
from ehservo.inputs.reference import REFERENCES
from ehservo.plant.base import PLANTS
from ehservo.scenario import load_scenario
from ehservo.sim.integrators import INTEGRATORS


@dataclasses.dataclass(frozen=True)
class Hold:
    """A user's own reference: hold ``x`` [m] (defined here, named by import path)."""

    x: float = param(0.01, unit="m", lo=-0.1, hi=0.1, doc="position")

    def __post_init__(self) -> None:
        validate(self, "reference")

    def evaluate(self, t: Any) -> np.ndarray:
        t = np.asarray(t, float)
        return np.vstack([np.full_like(t, self.x), np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)])

    def to_config(self) -> dict[str, Any]:
        return {"type": "test_registries:Hold", **to_mapping(self)}


@pytest.mark.parametrize(
    ("registry", "names"),
    [
        (LAWS, {"smc", "fuzzy-pi", "pid", "open-loop"}),
        (PLANTS, {"symmetric", "single-rod"}),
        (INTEGRATORS, {"rk4", "heun", "euler", "ralston3"}),
        (REFERENCES, {"quintic", "sequence", "sine", "csv"}),
        (DISTURBANCES, {"none", "step", "sine", "csv"}),
    ],
)
def test_every_pluggable_part_is_in_a_registry(registry: Any, names: set[str]) -> None:
    assert names <= set(registry.names())


def test_unknown_names_suggest_the_closest() -> None:
    with pytest.raises(ConfigError, match=r"did you mean 'sequence'"):
        REFERENCES.get("sequense", "reference.type")
    with pytest.raises(ConfigError, match=r"did you mean 'rk4'"):
        INTEGRATORS.get("rk5", "sim.method")


def test_a_users_reference_by_import_path_runs_and_round_trips() -> None:
    sc = load_scenario("paper-nominal", ["sim.t_end=0.05"])
    sc = sc.with_overrides({"reference": {"type": "test_registries:Hold", "x": 0.01}})  # a whole table replaced
    assert isinstance(sc.reference, Hold)
    r = sc.run()
    assert r.ok and np.all(r["x_ref"] == 0.01)
    again = type(sc).from_table(sc.resolved_config(), "<test>")
    assert isinstance(again.reference, Hold) and again.reference.x == 0.01
