"""What the page has set (:class:`Settings`), and the ``--set`` text that repeats it on the command line."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

from ehservo.config.fields import parse_override
from ehservo.dashboard.choices import ESTIMATOR_KEY, PROFILE_KEY, SENSING_KEYS
from ehservo.errors import ConfigError

__all__ = ["Settings", "override_text", "shell_quote", "toml_value"]


@dataclasses.dataclass(frozen=True)
class Settings:
    """What the page has set: a scenario, its start-up ``--set`` lines, and the page's overrides (in order)."""

    scenario: str
    sets: tuple[str, ...] = ()
    overrides: tuple[tuple[str, Any], ...] = ()

    def set_lines(self) -> list[str]:
        """Every override as ``--set`` text: the same scenario as :meth:`Model.scenario` builds (tested)."""
        return [*self.sets, *(override_text(k, v) for k, v in self.overrides)]

    def changes(self) -> str:
        """A short label of what differs from the scenario (for pins and file headers), then the rig it ran on:
        ``plant.m=96 (rig, eso)``."""
        def short(key: str) -> str:
            return key.removeprefix("controller.") if key.count(".") > 1 else key

        choice = dict(self.overrides)
        table = choice.get("controller.estimator")
        estimator = choice.get(ESTIMATOR_KEY, table.get("type") if isinstance(table, Mapping) else None)
        rig = [str(v).replace("\\", "/").rsplit("/", 1)[-1] for v in (choice.get(PROFILE_KEY), estimator)
               if v is not None]
        text = ", ".join(f"{short(k)}={toml_value(v)}" for k, v in self.overrides
                         if k not in SENSING_KEYS) or "as in the scenario"
        return text + (f" ({', '.join(rig)})" if rig else "")

    def run_command(self, out: str = "out") -> str:
        parts = ["ehservo", "run", shell_quote(self.scenario), "--out", shell_quote(out)]
        for line in self.set_lines():
            parts += ["--set", shell_quote(line)]
        return " ".join(parts)

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "sets": list(self.sets), "overrides": [[k, v] for k, v in self.overrides]}

    @classmethod
    def from_json(cls, data: Any) -> Settings:
        """Inverse of :meth:`to_json` (from the page's store); anything malformed is a ConfigError."""
        try:
            return cls(str(data["scenario"]), tuple(str(s) for s in data["sets"]),
                       tuple((str(k), v) for k, v in data["overrides"]))
        except (TypeError, KeyError, ValueError):
            raise ConfigError("settings", "the page sent settings the server cannot read; reload the page") from None

    def cache_key(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True)



def shell_quote(text: str) -> str:
    import shlex

    return shlex.quote(text)


def override_text(key: str, value: Any) -> str:
    """``key=value`` as ``--set`` reads it back to the same value (floats by repr: exact; a word bare)."""
    if isinstance(value, str) and value and value.isprintable() and parse_override(f"{key}={value}")[1] == value:
        return f"{key}={value}"  # controller.type=pid, as a person types it
    return f"{key}={toml_value(value)}"


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if text in ("inf", "-inf", "nan"):
            return text
        return text if any(c in text for c in ".eE") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string with the usual escapes is a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):  # a whole table (controller.estimator={type = "eso"}): an inline table
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise ConfigError("override", f"cannot write a value of type {type(value).__name__}")
