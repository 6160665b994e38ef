"""Scenarios: a whole experiment as data (TOML), and its strict loader.

A scenario file has the tables::

    [scenario]    name, description
    [sim]         numerics (engine.SimConfig): t_end, h, method, log_every, x0
    [plant]       parameter overrides by paper symbol (plant.k_v = 4e-5), and optionally
                  file = "my_rig.toml", a full parameter set to start from
    [design]      overrides of the model the controller is designed on (default: the plant)
    [controller]  type = "smc" | "smc+fuzzy" | "fuzzy-pi" | "pid" | "open-loop", and its gains
    [reference]   desired trajectory (trajectory.reference_from_config)
    [disturbance] external force (disturbance.disturbance_from_config)

Unknown tables or keys are errors naming the key and suggesting the closest valid one.
Built-in scenarios are the ``*.toml`` files next to this module; ``load_scenario``
accepts their name or a path.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from ehservo.config import closest, from_mapping, parse_override, set_dotted, to_mapping, unknown_key_error
from ehservo.controllers.composite import ControllerSpec
from ehservo.disturbance import disturbance_from_config
from ehservo.engine import SimConfig, simulate
from ehservo.errors import ConfigError
from ehservo.params import PlantParams
from ehservo.result import Result
from ehservo.trajectory import reference_from_config

TABLES = ("scenario", "sim", "plant", "design", "controller", "reference", "disturbance")


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated experiment: everything :func:`ehservo.engine.simulate` needs."""

    name: str
    description: str
    plant: PlantParams
    design: PlantParams
    controller: ControllerSpec
    reference: Any
    disturbance: Any
    sim: SimConfig
    source: str

    def resolved_config(self) -> dict[str, Any]:
        """The complete configuration, every default filled in (what ``run.json`` records)."""
        return {
            "scenario": {"name": self.name, "description": self.description, "source": self.source},
            "sim": to_mapping(self.sim),
            "plant": self.plant.to_flat(),
            "design": self.design.to_flat(),
            "controller": self.controller.to_config(),
            "reference": self.reference.to_config(),
            "disturbance": self.disturbance.to_config(),
        }

    def run(self) -> Result:
        return simulate(
            self.plant,
            self.controller,
            self.reference,
            self.disturbance,
            self.sim,
            design=self.design,
            config=self.resolved_config(),
        )


def builtin_names() -> list[str]:
    """Names of the built-in scenarios."""
    root = resources.files("ehservo.scenarios")
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def builtin_descriptions() -> dict[str, str]:
    out = {}
    for name in builtin_names():
        table = _read_builtin(name)
        out[name] = str(table.get("scenario", {}).get("description", ""))
    return out


def _read_builtin(name: str) -> dict[str, Any]:
    text = resources.files("ehservo.scenarios").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def read_scenario_table(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    """The raw TOML table of a built-in scenario name or a scenario file, and its origin."""
    text_name = str(name_or_path)
    if text_name in builtin_names():
        return _read_builtin(text_name), f"builtin:{text_name}"
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(str(path), f"cannot read scenario file: {exc.strerror}") from None
        try:
            return tomllib.loads(text), str(path)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(str(path), f"malformed TOML: {exc}") from None
    hint = closest(text_name, builtin_names(), cutoff=0.4)
    raise ConfigError(
        "scenario",
        f"unknown scenario {text_name!r} (not a built-in name and no such file)"
        + (f"; did you mean {hint!r}?" if hint else "")
        + " Built-in: " + ", ".join(builtin_names()),
    )


def apply_overrides(table: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """A copy of a scenario table with ``key=value`` overrides applied (``--set``)."""
    table = copy.deepcopy(table)
    for text in overrides:
        key, value = parse_override(text)
        if key.split(".")[0] not in TABLES:
            raise unknown_key_error("", key.split(".")[0], TABLES)
        set_dotted(table, key, value)
    return table


def scenario_from_table(table: Mapping[str, Any], source: str = "<table>") -> Scenario:
    """Validate a scenario table strictly and build the :class:`Scenario`."""
    for key in table:
        if key not in TABLES:
            raise unknown_key_error("", key, TABLES)
    meta = dict(table.get("scenario", {}))
    for key in meta:
        if key not in ("name", "description"):
            raise unknown_key_error("scenario", key, ("name", "description"))
    sim = from_mapping(SimConfig, table.get("sim", {}), "sim")
    # data files named in a scenario file are relative to that file
    base_dir = Path(source).parent if not source.startswith(("builtin:", "<")) else None

    plant_table = dict(table.get("plant", {}))
    base = PlantParams.default()
    if "file" in plant_table:
        pfile = Path(str(plant_table.pop("file")))
        if base_dir is not None and not pfile.is_absolute():
            pfile = base_dir / pfile
        base = PlantParams.from_toml(pfile)
    plant = base.with_overrides(plant_table)
    design = plant.with_overrides(dict(table.get("design", {})))

    ctrl_table = dict(table.get("controller", {"type": "smc+fuzzy"}))
    if base_dir is not None and isinstance(ctrl_table.get("file"), str) and ctrl_table["file"]:
        ctrl_table["file"] = str(base_dir / ctrl_table["file"])
    controller = ControllerSpec.from_config(ctrl_table)
    reference = reference_from_config(
        table.get("reference", {"type": "constant", "x0": sim.x0}), base_dir=base_dir
    )
    disturbance = disturbance_from_config(table.get("disturbance", {"type": "none"}), base_dir=base_dir)
    return Scenario(
        name=str(meta.get("name", Path(source).stem)),
        description=str(meta.get("description", "")),
        plant=plant,
        design=design,
        controller=controller,
        reference=reference,
        disturbance=disturbance,
        sim=sim,
        source=source,
    )


def load_scenario(name_or_path: str | Path, overrides: Iterable[str] = ()) -> Scenario:
    """Load a built-in scenario by name, or a scenario file, with ``key=value`` overrides."""
    table, source = read_scenario_table(name_or_path)
    return scenario_from_table(apply_overrides(table, overrides), source)


__all__ = [
    "Scenario",
    "apply_overrides",
    "builtin_descriptions",
    "builtin_names",
    "load_scenario",
    "read_scenario_table",
    "scenario_from_table",
]
