"""The page's menus: the controller, the sensing profile (the rig) and the estimator, as overrides.

The page runs every scenario on a rig (:data:`DEFAULT_PROFILE`, ``rig``; ``ideal`` one choice
away) with the estimator ``auto`` picks (:func:`sensing_override`, the choice
:meth:`Scenario.under_sensing` makes), and records both as ``sensing.profile`` and
``controller.estimator.type`` overrides: the ``--set`` command and the exported TOML say what
the plotted run assumed. Only registered names and shipped profiles are accepted (an import
path or a profile file only where the :class:`~ehservo.dashboard.security.Policy` allows it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ehservo.control.base import LAWS, law_class
from ehservo.control.composite import COMPOSITES
from ehservo.dashboard.security import Policy
from ehservo.errors import ConfigError
from ehservo.estimators import ESTIMATORS
from ehservo.scenario import Scenario
from ehservo.sensing.chain import SensingConfig, profile_names

__all__ = [
    "AUTO",
    "CHOICE_KEYS",
    "DEFAULT_PROFILE",
    "ESTIMATOR_KEY",
    "PROFILE_KEY",
    "SENSING_KEYS",
    "choices_of",
    "controller_choices",
    "controller_of",
    "controller_override",
    "estimator_choices",
    "profile_choices",
    "profile_value",
    "sensing_of",
    "sensing_override",
]

#: The sensing profile the page starts with: what a rig measures (issue 17), not the ideal sensors.
DEFAULT_PROFILE = "rig"
#: The estimator choice "what fits": the controller's own if the laws get what they need under
#: the profile, else the laws' default or the first fallback observer (ControllerSpec.estimator_for).
AUTO = "auto"
#: The overrides a settings record carries the sensing and estimator choices in.
PROFILE_KEY = "sensing.profile"
ESTIMATOR_KEY = "controller.estimator.type"
SENSING_KEYS = (PROFILE_KEY, ESTIMATOR_KEY, "controller.estimator")
#: Overrides that are menu choices, not values typed into the panel (a numeric failure is not theirs).
CHOICE_KEYS = ("controller.type", "controller.laws", *SENSING_KEYS)


def controller_choices(sc: Scenario) -> list[tuple[str, str]]:
    """(value, label) of the controller menu: the scenario's own controller, the composites, each law alone."""
    own = sc.controller.type
    out = [("", f"as in the scenario ({own})")]
    out += [(name, f"{name} ({' + '.join(laws)})") for name, laws in COMPOSITES.items()]
    out += [(name, f"{name} (law alone)") for name in LAWS.names() if name not in COMPOSITES]
    return out


def controller_override(choice: str | None, policy: Policy | None = None) -> dict[str, Any]:
    """The override that selects a controller choice ("" = the scenario's own: none).

    Only a registered composite or law is accepted; an import path ``"module:Class"`` only
    where ``policy.allow_imports`` (the check comes before anything is imported).
    """
    if not choice:
        return {}
    if not isinstance(choice, str):
        raise ConfigError("controller", "must be a composite or law name")
    if choice in COMPOSITES:
        return {"controller.type": choice}
    if choice not in LAWS:
        if ":" not in choice:
            law_class(choice, "controller.laws")  # an unknown name: one line naming the valid ones
        (policy or Policy()).check_import(choice, "controller.laws")
    law_class(choice, "controller.laws")
    return {"controller.laws": [choice]}


def controller_of(overrides: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """The controller choice recorded in settings' overrides (as :func:`controller_override` wrote it), and the rest."""
    rest = dict(overrides)
    ctype = rest.pop("controller.type", None)
    laws = rest.pop("controller.laws", None)
    if ctype is not None and laws is not None:
        raise ConfigError("settings", "the page sent settings the server cannot read; reload the page")
    if laws is not None:
        if not (isinstance(laws, list) and len(laws) == 1 and isinstance(laws[0], str) and laws[0]):
            raise ConfigError("controller.laws", "must be one law chosen in the controller menu")
        return laws[0], rest
    if ctype is not None:
        if not isinstance(ctype, str) or ctype not in COMPOSITES:
            raise ConfigError("controller.type", "must be a composite chosen in the controller menu")
        return ctype, rest
    return "", rest


def profile_choices() -> list[tuple[str, str]]:
    """(value, label) of the sensing menu: the shipped profiles, each labelled with the channels it measures."""
    out = []
    for name in profile_names():
        measured = SensingConfig.from_config({"profile": name}).measured
        out.append((name, f"{name} (measures {', '.join(c for c in ('x', 'v', 'a', 'p_L') if c in measured)})"))
    return out


def estimator_choices() -> list[tuple[str, str]]:
    """(value, label) of the estimator menu: "auto" (what fits the laws under the profile), then each registered one."""
    return [(AUTO, "auto (the controller's own if it fits the profile, else one that does)"),
            *((name, name) for name in sorted(ESTIMATORS.names()))]


def profile_value(profile: Any, policy: Policy) -> str:
    """A shipped profile name, or (``--allow-files`` only) a profile file inside the allowed directory, resolved."""
    if isinstance(profile, str) and profile in profile_names():
        return profile
    if isinstance(profile, str) and profile.strip().endswith(".toml") and policy.files_dir is not None:
        return policy.file_value(PROFILE_KEY, profile)  # the one check of every file the page names
    # the value sent is not echoed: it may be a path the page probes for
    allowed = ", ".join(profile_names())
    if policy.files_dir is not None:
        allowed += ", or a .toml profile file inside the directory the server allows"
    raise ConfigError(PROFILE_KEY, f"must be a sensing profile this dashboard offers: {allowed}")


def sensing_override(sc: Scenario, profile: Any, estimator: Any, policy: Policy | None = None) -> dict[str, Any]:
    """The overrides that put ``sc`` (a scenario with its controller choice) on a rig of ``profile`` with ``estimator``.

    ``profile``: a shipped profile (a file only where ``policy.files_dir`` allows it, inside
    that directory); ``estimator``: :data:`AUTO` or a registered estimator name — nothing is
    imported. "auto" resolves here, as :meth:`Scenario.under_sensing` chooses, and the
    record keeps the resolved name: the ``--set`` lines then repeat the run without the
    dashboard. The scenario's own ``[sensing]`` keys stay on top of the profile, as with
    ``--set sensing.profile=...``. A combination the estimator cannot serve under the
    profile is the engine's one-line ConfigError (when the variant is built).
    """
    policy = policy or Policy()
    profile = profile_value(profile, policy)
    if not isinstance(estimator, str) or (estimator != AUTO and estimator not in ESTIMATORS.names()):
        names = ", ".join(sorted(ESTIMATORS.names()))
        raise ConfigError(ESTIMATOR_KEY, f"must be {AUTO} or a registered estimator: {names}")
    if estimator == AUTO:
        own = {k: v for k, v in dict(sc.table.get("sensing", {}) or {}).items() if k != "profile"}
        estimator = sc.controller.estimator_for(SensingConfig.from_config({**own, "profile": profile}))
    out: dict[str, Any] = {PROFILE_KEY: profile}
    table = sc.table.get("controller", {}).get("estimator", {})
    own_keys = set(table) - {"type"} if isinstance(table, Mapping) else set()
    if own_keys and estimator != sc.controller.estimator.ref:
        # the scenario configures another estimator's keys: they would be unknown to this one
        out["controller.estimator"] = {"type": estimator}
    else:
        out[ESTIMATOR_KEY] = estimator
    return out


def sensing_of(overrides: Mapping[str, Any]) -> tuple[str, str, dict[str, Any]]:
    """The sensing profile and estimator recorded in settings' overrides (as :func:`sensing_override` wrote
    them), and the rest; a record without them means the page's defaults (:data:`DEFAULT_PROFILE`, :data:`AUTO`)."""
    rest = dict(overrides)
    profile = rest.pop(PROFILE_KEY, DEFAULT_PROFILE)
    estimator = rest.pop(ESTIMATOR_KEY, AUTO)  # an explicit null stays null: refused where it is used
    if "controller.estimator" in rest:
        table = rest.pop("controller.estimator")
        if ESTIMATOR_KEY in overrides or not (isinstance(table, Mapping) and set(table) == {"type"}):
            raise ConfigError("settings", "the page sent settings the server cannot read; reload the page")
        estimator = table["type"]
    # both are checked where they are used (sensing_override): registered names and offered profiles only
    return profile, estimator, rest


def choices_of(overrides: Mapping[str, Any]) -> tuple[str, Any, Any, dict[str, Any]]:
    """The controller, sensing profile and estimator choices of settings' overrides, and the page's values."""
    controller, rest = controller_of(overrides)
    profile, estimator, values = sensing_of(rest)
    return controller, profile, estimator, values

