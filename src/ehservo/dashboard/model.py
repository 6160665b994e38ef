"""The dashboard's model: controls from the parameter metadata, page values to overrides, runs, exports.

Nothing here imports dash or plotly, so all of it is tested without a browser. Every value
from the page becomes a ``key=value`` override read like ``--set`` (:func:`parse_page_value`)
and goes through :meth:`Scenario.with_overrides`, the one variant builder: ``plant.*`` is the
simulated plant, ``design.*`` the model the controller is designed on, exactly as on the
command line. A bad value raises :class:`~ehservo.errors.ConfigError` naming the key and the
allowed range; the callbacks show that message on the page.

The page is untrusted (:mod:`ehservo.dashboard.security`): :meth:`Model.settings` accepts
only the keys of the controls the server built from the parameter metadata, and
:meth:`Model.from_page` rebuilds every settings record the page sends back (pins, exports,
Monte Carlo) through it, so a hand-crafted request can name no other key, scenario, law,
estimator, sensing profile, import path or file, and no run over the server's
:class:`~ehservo.dashboard.security.Limits`.

The page runs every scenario on a rig (:data:`DEFAULT_PROFILE`, ``rig``; ``ideal`` one choice
away) with the estimator ``auto`` picks (:func:`sensing_override`, the choice
:meth:`Scenario.under_sensing` makes), and records both as ``sensing.profile`` and
``controller.estimator.type`` overrides: the ``--set`` command and the exported TOML say what
the plotted run assumed.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import math
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from ehservo import __version__
from ehservo.analysis.context import RunContext
from ehservo.analysis.diagnostics import CODES, DIAGNOSTIC_COLUMNS, Diagnostic, diagnose
from ehservo.analysis.metrics import scalar_metrics
from ehservo.config.fields import FieldInfo, fields_of, parse_override
from ehservo.control.base import LAWS, law_class
from ehservo.control.composite import COMPOSITES, SamplingConfig
from ehservo.dashboard.security import DEFAULT_LIMITS, Limits, Policy, RunWork
from ehservo.errors import ConfigError, EhservoError
from ehservo.estimators import ESTIMATORS
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.scenario import Scenario, builtin_names, load_scenario
from ehservo.sensing.chain import SensingConfig, profile_names
from ehservo.sim.engine import SimConfig
from ehservo.sim.result import Result
from ehservo.study.execution import Progress
from ehservo.study.montecarlo import DISTRIBUTION_FORMS, MAX_SEED, MonteCarloConfig, input_units, parse_vary
from ehservo.study.runner import MAX_ROWS, run_batch
from ehservo.study.summary import failed_mask, pass_rates, status_counts, wilson_interval
from ehservo.study.table import BatchTable

__all__ = [
    "AUTO",
    "DEFAULT_PROFILE",
    "LOG_SPAN",
    "MAX_MC_RUNS",
    "MAX_PINS",
    "SHOWN_SIGNALS",
    "SLIDER_DIGITS",
    "SLIDER_STEPS",
    "Control",
    "Model",
    "MonteCarloJob",
    "RunView",
    "Settings",
    "Slider",
    "controller_choices",
    "controls_for",
    "estimator_choices",
    "fuzzy_systems",
    "mc_summary",
    "override_text",
    "parse_page_value",
    "profile_choices",
    "scenario_toml",
    "sensing_of",
    "sensing_override",
    "shown_signals_csv",
]

#: Positions along a slider: 200 steps over the two decades of a log slider are 2.3 % apart,
#: finer than a gain is usually turned by hand; the text box beside it takes any value.
SLIDER_STEPS = 200
#: A log slider spans value/LOG_SPAN ... value·LOG_SPAN around the scenario's value (two decades).
LOG_SPAN = 10.0
#: Significant digits a slider position is rounded to (a typed value is used as typed).
SLIDER_DIGITS = 4
#: Tolerance [steps] of "this end is on the step grid already" (float round-off of log10)
GRID_TOL = 1e-9
#: Scenario variants (scenario x controller x sensing x estimator) kept for the panel and the runs.
MAX_BASES = 256
#: Most integer values an integer slider offers (wider integer ranges get the text box only).
MAX_INT_SLIDER = 1000
#: Pinned runs drawn over the current one by default (each is a run kept in the cache; ``--max-pins``).
MAX_PINS = DEFAULT_LIMITS.max_pins
#: Runs kept in memory (~0.5 MB each for a paper scenario) for pins, exports and repeats.
RUN_CACHE = 32
#: ... and at most this many bytes of their signals: runs at the row limit are ~20 MB each.
RUN_CACHE_BYTES = 512 * 1024 * 1024
#: Largest Monte Carlo the page starts by default: it runs in the server process on one core (``--max-mc-runs``).
MAX_MC_RUNS = DEFAULT_LIMITS.max_mc_runs
#: Finished Monte Carlo studies kept for the page to read (each holds its table).
MAX_JOBS = 8
#: Simulations running at once in the server (one per core of a small machine); more requests wait.
MAX_CONCURRENT_RUNS = 2
#: How long a request waits for a free simulation slot [s] before it is refused as "busy".
BUSY_TIMEOUT_S = 60.0
#: Longest key a message repeats back (longer ones are no key of the panel: the message says "page").
MAX_KEY_CHARS = 80
#: Largest integer the page may send for a number (JSON has no bound; a float field converts it).
MAX_PAGE_INT = 2**63
#: Signals the page plots and exports as CSV (those the run has, in this order).
SHOWN_SIGNALS = ("t", "x_ref", "x", "e1", "u", "u_cmd", "S", "x_v", "p_L")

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

#: The sections of the parameter panel, in page order.
SECTION_GAINS = "gains"
SECTION_CONTROLLER = "controller"
SECTION_PLANT = "plant"
SECTION_DESIGN = "design"
SECTION_SIM = "sim"


# ----------------------------------------------------------------------------- controls
@dataclasses.dataclass(frozen=True)
class Slider:
    """Where a slider sits for a numeric control: ``scale`` log (positions are log10 of the value) or linear.

    The page turns a position into a value (``callbacks.SYNC_JS``): 10**position on a log
    slider, rounded to :data:`SLIDER_DIGITS` significant digits (an integer slider: to an
    integer); the text box then holds that value, and it is the value that runs.
    """

    scale: str
    lo: float
    hi: float
    step: float
    integer: bool = False

    def to_position(self, value: float) -> float | None:
        """The slider position of a value, or None if it is outside the slider (the text box still holds it)."""
        if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
            return None
        if self.scale == "log":
            if value <= 0:
                return None
            pos = math.log10(value)
        else:
            pos = float(value)
        tol = 1e-9 * max(1.0, abs(self.hi - self.lo))
        return pos if self.lo - tol <= pos <= self.hi + tol else None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Control:
    """One input of the page: an override key with its metadata and the scenario's value."""

    key: str
    section: str
    group: str
    info: FieldInfo
    value: Any
    slider: Slider | None

    @property
    def kind(self) -> str:
        """``float``, ``int``, ``bool``, ``choice`` or ``str``."""
        if self.info.choices is not None:
            return "choice"
        return self.info.kind.__name__

    @property
    def label(self) -> str:
        unit = "" if self.info.unit in ("-", "") else f" [{self.info.unit}]"
        return f"{self.info.key}{unit}"

    def text(self) -> str:
        """The scenario's value as the text box shows it (repr: it parses back to the same number)."""
        return value_text(self.value)


def value_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _slider(info: FieldInfo, value: Any) -> Slider | None:
    """A slider range from the field's range and the scenario's value; None where no sensible one exists."""
    if info.kind is int and not isinstance(value, bool):
        lo, hi = info.lo, info.hi
        if lo is None or hi is None or hi - lo > MAX_INT_SLIDER:
            return None
        return Slider("linear", float(lo + info.lo_open), float(hi - info.hi_open), 1.0, integer=True)
    if info.kind is not float or not isinstance(value, float) or not math.isfinite(value):
        return None
    lo = -math.inf if info.lo is None else info.lo
    hi = math.inf if info.hi is None else info.hi
    if math.isfinite(lo) and math.isfinite(hi) and (lo <= 0.0 or hi / lo <= LOG_SPAN**2):
        step = (hi - lo) / SLIDER_STEPS
        return Slider("linear", lo + step * info.lo_open, hi - step * info.hi_open, step)
    if value <= 0.0:
        return None  # a zero (ideal sensor, no leakage) has no scale to span: the text box only
    a, b = max(value / LOG_SPAN, lo), min(value * LOG_SPAN, hi)
    if not (a > 0.0 and b > a and math.isfinite(b)):
        return None  # e.g. plant.k_v=1e308: ten times it is no float; such a value gets the text box only
    step = 2.0 * math.log10(LOG_SPAN) / SLIDER_STEPS
    # the ends on the grid of whole steps (sliders snap to it, counted from 0 or from min, by version),
    # inward where an end is a bound of the field (an open bound one step further in)
    ka = math.log10(a) / step
    kb = math.log10(b) / step
    ia = math.ceil(ka - GRID_TOL) + (info.lo_open and a == lo) if a == lo else math.floor(ka + GRID_TOL)
    ib = math.floor(kb + GRID_TOL) - (info.hi_open and b == hi) if b == hi else math.ceil(kb - GRID_TOL)
    if ib <= ia:
        return None
    return Slider("log", round(ia * step, 12), round(ib * step, 12), step)


def _control(key: str, section: str, group: str, info: FieldInfo, value: Any) -> Control:
    return Control(key, section, group, info, value, _slider(info, value))


def _editable(info: FieldInfo, files: bool = False) -> bool:
    """Numbers, switches and choices; file paths only where the server allows files (``--allow-files``);
    other free text (recorded hashes and names) stays in the scenario file."""
    if info.path:
        return files
    return info.choices is not None or info.kind in (float, int, bool)


def controls_for(sc: Scenario, files: bool = False) -> list[Control]:
    """Every control of the panel for a scenario: the laws' gains, the controller's own keys, plant, design, sim.

    These are all the keys the page may set (:meth:`Model.settings` refuses any other);
    ``files``: the fields that name a file too (the server allows files from the page).
    """
    out: list[Control] = []
    for spec in sc.controller.laws:
        prefix = f"controller.{spec.law.name}"
        for info in fields_of(spec.law.Config):
            if _editable(info, files):
                out.append(_control(f"{prefix}.{info.key}", SECTION_GAINS, prefix, info,
                                    getattr(spec.config, info.name)))
    for info in fields_of(SamplingConfig):
        out.append(_control(f"controller.{info.key}", SECTION_CONTROLLER, "controller", info,
                            getattr(sc.controller.sampling, info.name)))
    est = sc.controller.estimator
    for info in fields_of(est.config):
        if _editable(info):
            out.append(_control(f"controller.estimator.{info.key}", SECTION_CONTROLLER,
                                "controller.estimator", info, getattr(est.config, info.name)))
    for table in ("position", "pressure"):
        channel = getattr(sc.sensing, table)
        for info in fields_of(channel):
            if _editable(info):
                out.append(_control(f"sensing.{table}.{info.key}", SECTION_CONTROLLER, f"sensing.{table}", info,
                                    getattr(channel, info.name)))
    for section, params in ((SECTION_PLANT, sc.plant), (SECTION_DESIGN, sc.design)):
        for group, cls in type(params).GROUPS.items():
            for info in fields_of(cls):
                if _editable(info):
                    out.append(_control(f"{section}.{info.key}", section, group, info, params[info.key]))
    for info in fields_of(SimConfig):
        if _editable(info):
            out.append(_control(f"sim.{info.key}", SECTION_SIM, "sim", info, getattr(sc.sim, info.name)))
    return out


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


def _profile_value(profile: Any, policy: Policy) -> str:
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
    profile = _profile_value(profile, policy)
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


def parse_page_value(control: Control, raw: Any) -> Any:
    """The value of one page input, read like ``--set`` (TOML: ``3e3``, ``true``; a bare word is text)."""
    key = control.key
    kind = control.kind
    if kind == "bool":
        if isinstance(raw, list):  # a checklist: ["on"] or []
            return "on" in raw
        if isinstance(raw, bool):
            return raw
        raise ConfigError(key, f"must be {control.info.range_text()}, got {raw!r}")
    if kind == "choice":
        if raw is None or raw == "":
            raise ConfigError(key, f"is empty; must be {control.info.range_text()}")
        return raw if isinstance(raw, str) else parse_override(f"{key}={raw}")[1]
    if isinstance(raw, bool) or raw is None or (isinstance(raw, str) and not raw.strip()):
        raise ConfigError(key, f"is empty; must be {control.info.range_text()}")
    if kind == "str":  # a file path (only offered with --allow-files; Model.settings checks where it points)
        if not isinstance(raw, str):
            raise ConfigError(key, "must be a file name")
        return raw.strip()
    if isinstance(raw, int) and abs(raw) > MAX_PAGE_INT:  # JSON integers are unbounded; float() would overflow
        raise ConfigError(key, f"must be {control.info.range_text()}, got a {len(str(abs(raw)))}-digit integer")
    if isinstance(raw, int | float):
        return raw
    if not isinstance(raw, str):
        raise ConfigError(key, f"must be {control.info.range_text()}, got {type(raw).__name__}")
    return parse_override(f"{key}={raw}")[1]


def override_text(key: str, value: Any) -> str:
    """``key=value`` as ``--set`` reads it back to the same value (floats by repr: exact; a word bare)."""
    if isinstance(value, str) and value and value.isprintable() and parse_override(f"{key}={value}")[1] == value:
        return f"{key}={value}"  # controller.type=pid, as a person types it
    return f"{key}={_toml_value(value)}"


def _toml_value(value: Any) -> str:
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
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):  # a whole table (controller.estimator={type = "eso"}): an inline table
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ConfigError("override", f"cannot write a value of type {type(value).__name__}")


# ----------------------------------------------------------------------------- settings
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
        text = ", ".join(f"{short(k)}={_toml_value(v)}" for k, v in self.overrides
                         if k not in SENSING_KEYS) or "as in the scenario"
        return text + (f" ({', '.join(rig)})" if rig else "")

    def run_command(self, out: str = "out") -> str:
        parts = ["ehservo", "run", _shell(self.scenario), "--out", _shell(out)]
        for line in self.set_lines():
            parts += ["--set", _shell(line)]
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


def _shell(text: str) -> str:
    import shlex

    return shlex.quote(text)


@dataclasses.dataclass(frozen=True)
class RunView:
    """One run as the page shows it: the result, its context, metrics, diagnostics, and what it cost."""

    settings: Settings
    scenario: Scenario
    result: Result
    context: RunContext
    metrics: dict[str, float]
    diagnostics: list[Diagnostic]
    run_time: float

    @property
    def worst(self) -> str:
        """``diverged``, ``warning``, ``info`` or ``clean``: how prominently the page flags this run."""
        if not self.result.ok:
            return "diverged"
        severities = {d.severity for d in self.diagnostics}
        return "warning" if "warning" in severities else "info" if severities else "clean"


def shown_signals_csv(result: Result) -> str:
    """The plotted signals (plus each law's parts of u) as CSV, in the format of ``ehservo run``'s signals.csv."""
    names = [n for n in _shown_names(result)]
    sub = Result({n: result[n] for n in names}, {n: result.units[n] for n in names}, {})
    return sub.csv_text()


def _shown_names(result: Result) -> list[str]:
    parts = control_parts(result)
    base = [n for n in SHOWN_SIGNALS if n in result]
    i = base.index("u") + 1 if "u" in base else len(base)
    return base[:i] + [p for p in parts if p not in base] + base[i:]


def control_parts(result: Result) -> list[str]:
    """The laws' contributions to u in the run (u_eq, u_sw, u_fb, ...): controller signals in volts."""
    sc = result.scenario
    if sc is None:
        return []
    names = []
    for spec in sc.controller.laws:
        names += [s.name for s in spec.law.signals if s.unit == "V" and s.name in result]
    return names


def scenario_toml(sc: Scenario, settings: Settings) -> str:
    """The complete scenario as TOML (its resolved configuration): ``ehservo run FILE`` repeats the run exactly."""
    import tomli_w

    head = [
        f"# exported by the ehservo {__version__} dashboard from scenario {settings.scenario!r}",
        f"# changes: {settings.changes()}",
        f"# same run: {settings.run_command()}",
        "",
    ]
    return "\n".join(line.replace("\n", " ") if line else line for line in head) + tomli_w.dumps(
        sc.resolved_config())


# ----------------------------------------------------------------------------- fuzzy maps
def fuzzy_systems(sc: Scenario) -> list[tuple[str, MamdaniSystem]]:
    """The fuzzy systems the scenario's controller runs, as (law name, normalised system)."""
    out: list[tuple[str, MamdaniSystem]] = []
    for spec in sc.controller.laws:
        cfg = spec.config
        if hasattr(cfg, "named_system"):  # the fuzzy PI: the paper's system or one from a file
            out.append((spec.law.name, cfg.named_system().system))
        elif spec.law.name == "smc-fuzzy-pd":
            from ehservo.control.smc_fuzzy_pd import fuzzy_pd_system

            out.append((spec.law.name, fuzzy_pd_system(cfg.inference)))
        elif spec.law.name == "smc-fuzzy-tuning":
            from ehservo.control.smc_fuzzy_tuning import tuning_system

            out.append((spec.law.name, tuning_system()))
    return out


# ----------------------------------------------------------------------------- Monte Carlo
class _PageProgress(Progress):
    """Counts finished runs for the page (prints nothing)."""

    def __init__(self, total: int) -> None:
        super().__init__(total, "montecarlo", enabled=False)
        self.lock = threading.Lock()

    def update(self, n: int) -> None:
        with self.lock:
            self.done += n


class MonteCarloJob:
    """A Monte Carlo study running in a thread of the server, polled by the page.

    The table is :func:`ehservo.study.montecarlo.run_montecarlo`'s (the same draws
    ``MonteCarloConfig.draw`` and the same :func:`run_batch`; a unit test checks the two
    tables are equal); it runs in this process (one worker) so it needs no process pool.
    """

    def __init__(self, config: MonteCarloConfig, base: Scenario) -> None:
        self.config = config
        self.base = base
        self.progress = _PageProgress(config.n)
        self.table: BatchTable | None = None
        self.error: str | None = None
        self.t0 = time.perf_counter()
        self.wall: float | None = None
        self._thread = threading.Thread(target=self._run, name="ehservo-dashboard-mc", daemon=True)

    def start(self) -> MonteCarloJob:
        self._thread.start()
        return self

    def run_here(self) -> BatchTable:
        """Run in the calling thread (tests, notebooks); returns the table or raises."""
        self._run()
        if self.table is None:
            raise ConfigError("montecarlo", self.error or "the study did not finish")
        return self.table

    def _run(self) -> None:
        try:
            variants = []
            inputs: dict[str, list[Any]] = {}
            for i in range(self.config.n):
                row, ov = self.config.draw(i, self.base)
                for k, v in row.items():
                    inputs.setdefault(k, []).append(v)
                variants.append(ov)
            self.table = run_batch(
                self.base, variants, inputs=inputs, input_units=input_units(), options=self.config.options,
                workers=1, progress=self.progress, meta={"montecarlo": self.config.to_config()},
            )
        except EhservoError as exc:
            self.error = str(exc)
        except Exception as exc:  # a bug: the page says so in one line, the server log has the traceback
            import traceback

            traceback.print_exc()
            self.error = f"internal error ({type(exc).__name__}); the server log has the details"  # text: log only
        finally:
            self.wall = time.perf_counter() - self.t0

    @property
    def running(self) -> bool:
        return self.wall is None

    def command(self) -> str:
        """The ``ehservo montecarlo`` command that makes the same table."""
        c = self.config
        parts = ["ehservo", "montecarlo", _shell(c.scenario), "--out", "mc", "--n", str(c.n), "--seed", str(c.seed)]
        if c.vary:
            for key, dist in c.vary:
                parts += ["--vary", _shell(f"{key}={dist.text()}")]
        else:
            parts += ["--uncertainty", repr(c.uncertainty)]
        for line in c.sets:
            parts += ["--set", _shell(line)]
        return " ".join(parts)


def mc_summary(table: BatchTable) -> dict[str, Any]:
    """Pass count and rate with its 95 % Wilson interval, the status counts, each claim's pass count and
    how many runs each diagnostic fired in (as ``ehservo montecarlo`` counts them)."""
    n = len(table)
    passed = int(n - np.sum(failed_mask(table)))
    fired = {}
    for name, _, _ in DIAGNOSTIC_COLUMNS:
        if name in table:
            code = next((c for c in CODES if name.startswith(c + "_")), name)
            fired[code] = int(np.sum(~np.isnan(table[name])))
    return {"n": n, "passed": passed, "pass_rate": passed / n if n else math.nan,
            "pass_rate_ci95": wilson_interval(passed, n), "status_counts": status_counts(table),
            "claims": {k: v for k, v in pass_rates(table).items() if k != "pass"}, "diagnostics": fired}


def _integer(value: Any, key: str, lo: int, hi: int) -> int:
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            raise ConfigError(key, f"must be an integer in [{lo}, {hi}], got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(key, f"must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def monte_carlo_config(settings: Settings, n: Any, seed: Any, uncertainty: Any, vary: Any,
                       max_runs: int = MAX_MC_RUNS) -> MonteCarloConfig:
    """The study the page asks for, validated (a bad N, seed, δ or vary line: ConfigError naming it)."""
    n_runs = _integer(n, "--n", 1, min(max_runs, MAX_ROWS))
    seed_value = _integer(seed, "--seed", 0, MAX_SEED)
    delta = uncertainty
    if isinstance(delta, str):
        try:
            delta = float(delta.strip())
        except ValueError:
            delta = None
    if isinstance(delta, bool) or not isinstance(delta, int | float) or (
            isinstance(delta, int) and abs(delta) > MAX_PAGE_INT):  # float() of a 400-digit integer overflows
        raise ConfigError("--uncertainty", f"must be a number in (0, 1), got {str(uncertainty)[:40]!r}")
    if vary is None:
        vary = ""
    if not isinstance(vary, str):
        raise ConfigError("--vary", f"must be lines of KEY=DIST ({DISTRIBUTION_FORMS})")
    lines = [v.strip() for v in vary.splitlines() if v.strip()]
    return MonteCarloConfig(
        scenario=settings.scenario, n=n_runs, seed=seed_value, sets=tuple(settings.set_lines()),
        vary=tuple(parse_vary(v) for v in lines), uncertainty=float(delta),
    )


# ----------------------------------------------------------------------------- the model
class Model:
    """The server's state: scenario bases, a cache of recent runs, and the Monte Carlo jobs.

    Parameters
    ----------
    scenario:
        The scenario shown first (built-in name or TOML file): it and the built-in ones are
        the scenarios the page may choose.
    sets:
        ``--set`` lines applied to that scenario (the page's overrides come on top).
    policy:
        What the page may choose beyond registered names and metadata keys, and the work
        limits (:class:`~ehservo.dashboard.security.Policy`; default: nothing more, default limits).

    Raises
    ------
    ConfigError
        For a bad scenario or ``--set``, or a scenario already over the limits (naming the flag).
    """

    def __init__(self, scenario: str = "paper-nominal", sets: Sequence[str] = (), *,
                 policy: Policy | None = None) -> None:
        self.initial = str(scenario)
        self.initial_sets = tuple(sets)
        self.policy = policy if policy is not None else Policy()
        self._runs: collections.OrderedDict[str, RunView] = collections.OrderedDict()
        self._lock = threading.Lock()
        self._slots = threading.BoundedSemaphore(MAX_CONCURRENT_RUNS)
        self._bases: dict[tuple[str, str, Any, Any], Scenario] = {}
        self._choices: dict[tuple[str, str, Any, Any], dict[str, Any]] = {}
        self.jobs: dict[str, MonteCarloJob] = {}
        self._job_count = 0
        names = builtin_names()
        self.scenarios = names if self.initial in names else [self.initial, *names]
        sc = self.base(self.initial)  # a bad scenario or --set: one line before anything is served
        self.policy.limits.check_run(RunWork.of(sc), f"the scenario {self.initial}")
        # a scenario (or --set line) that names its rig is shown on that rig; any other on the default one
        own = (sc.table.get("sensing") or {}).get("profile")
        self.default_profile = own if isinstance(own, str) and own in profile_names() else DEFAULT_PROFILE
        try:
            self.base(self.initial, "", self.default_profile)
        except ConfigError:
            # no estimator gives this controller what it needs on that rig: open on the scenario's own
            # sensing rather than not at all (the menu shows the refusal when the rig is chosen)
            self.default_profile = sc.sensing.profile if sc.sensing.profile in profile_names() else "ideal"

    @property
    def limits(self) -> Limits:
        return self.policy.limits

    def sets_for(self, scenario: str) -> tuple[str, ...]:
        return self.initial_sets if scenario == self.initial else ()

    def base(self, scenario: str, controller: str | None = "", profile: Any = None, estimator: Any = AUTO) -> Scenario:
        """The scenario with its start-up ``--set`` lines, the controller choice and (unless ``profile`` is
        None: the scenario's own sensing) the sensing and estimator choice (:func:`sensing_override`); cached."""
        if not isinstance(scenario, str) or not scenario or scenario not in self.scenarios:
            # the value sent is not echoed: it may be a path the page probes for
            raise ConfigError("scenario", "is not one this dashboard offers; one of " + ", ".join(self.scenarios))
        if controller is not None and not isinstance(controller, str):
            raise ConfigError("controller", "must be a composite or law name chosen in the controller menu")
        if profile is not None:
            # validated before the key is built: only names and checked files are cache keys
            profile = _profile_value(profile, self.policy)
            if not isinstance(estimator, str):
                raise ConfigError(ESTIMATOR_KEY, f"must be {AUTO} or a registered estimator")
        key = (scenario, controller or "", profile, estimator if profile is not None else None)
        with self._lock:
            cached = self._bases.get(key)
        if cached is not None:
            return cached
        if profile is None:
            with _computable((), self.sets_for(scenario)):
                sc = load_scenario(scenario, self.sets_for(scenario)).with_overrides(
                    controller_override(controller, self.policy))
        else:
            own = self.base(scenario, controller)
            choice = sensing_override(own, profile, estimator, self.policy)
            with _computable(tuple(choice.items()), self.sets_for(scenario)):
                sc = own.with_overrides(choice)
            with self._lock:
                self._choices[key] = choice
        with self._lock:
            if len(self._bases) >= MAX_BASES:  # a page cycling through menus must not grow the server without bound
                old = next(iter(self._bases))
                self._bases.pop(old)
                self._choices.pop(old, None)
            self._bases[key] = sc
        return sc

    def sensing_choice(self, scenario: str, controller: str | None, profile: Any, estimator: Any) -> dict[str, Any]:
        """The ``sensing.profile`` and estimator overrides of a choice ("auto" resolved), validated."""
        if profile is None:
            return {}
        for _ in range(2):  # another thread may evict the entry between the two lookups: build it again
            self.base(scenario, controller, profile, estimator)
            key = (scenario, controller or "", _profile_value(profile, self.policy), estimator)
            with self._lock:
                choice = self._choices.get(key)
            if choice is not None:
                return dict(choice)
        own = self.base(scenario, controller)
        return sensing_override(own, profile, estimator, self.policy)

    def controls(self, scenario: str, controller: str | None = "", profile: Any = DEFAULT_PROFILE,
                 estimator: Any = AUTO) -> list[Control]:
        """The panel's controls: those of the scenario under the controller, sensing and estimator choice."""
        profile = _profile_value(profile, self.policy)  # the page names one (None would be the scenario's own)
        return controls_for(self.base(scenario, controller, profile, estimator),
                            files=self.policy.files_dir is not None)

    def settings(self, scenario: str, controller: str | None, values: Mapping[str, Any],
                 profile: Any = DEFAULT_PROFILE, estimator: Any = AUTO) -> Settings:
        """The page's values as settings: each read like ``--set``, kept where it differs from the scenario.

        Only the keys of :meth:`controls` are accepted, each within its declared range, and
        the run they make must be within the limits. Raises ConfigError (naming the key and
        its range, or the limit) otherwise. The controller, sensing profile and estimator
        choices are always recorded (the estimator resolved when "auto"), so the settings
        say what the run assumed.
        """
        profile = _profile_value(profile, self.policy)  # the page always names one (None is no choice of its)
        base = self.base(scenario, controller, profile, estimator)
        by_key = {c.key: c for c in controls_for(base, files=self.policy.files_dir is not None)}
        overrides: dict[str, Any] = dict(controller_override(controller, self.policy))
        overrides.update(self.sensing_choice(scenario, controller, profile, estimator))
        for key, raw in values.items():
            control = by_key.get(key) if isinstance(key, str) else None
            if control is None:
                shown = key if isinstance(key, str) and key.isprintable() and len(key) <= MAX_KEY_CHARS else "page"
                raise ConfigError(shown, "is not a control of this scenario and controller (the page may set only "
                                  "the keys of its panel); reload the page")
            value = parse_page_value(control, raw)
            if _same(value, control.value):
                continue
            if control.info.path and value != control.info.default:  # a built-in name ("paper") is no file
                value = self.policy.file_value(key, value)
                if _same(value, control.value):
                    continue
            overrides[key] = value
        settings = Settings(scenario, self.sets_for(scenario), tuple(overrides.items()))
        self.check(self.scenario(settings))  # validate now: the message names the key
        return settings

    def from_page(self, data: Any) -> Settings:
        """Settings the page sends back (its store, a pin, an export or Monte Carlo request), rebuilt.

        The record is the page's, so untrusted: it is read back through :meth:`settings`
        (offered scenario, controller menu choice, offered sensing profile, registered
        estimator, control keys within range, limits) and the server's own ``--set`` lines
        replace whatever it says about them.
        """
        s = Settings.from_json(data)
        if len({k for k, _ in s.overrides}) != len(s.overrides):  # a key twice: not a record this server wrote
            raise ConfigError("settings", "the page sent settings the server cannot read; reload the page")
        controller, profile, estimator, values = choices_of(dict(s.overrides))
        return self.settings(s.scenario, controller, values, profile, estimator)

    def check(self, sc: Scenario, what: str = "a run") -> None:
        """Raise ConfigError if a run of ``sc`` is over the limits (before anything runs)."""
        self.limits.check_run(RunWork.of(sc), what)

    def scenario(self, settings: Settings) -> Scenario:
        root = self.base(settings.scenario, "")
        with _computable(settings.overrides, settings.sets):
            return root.with_overrides(dict(settings.overrides))

    def is_cached(self, settings: Settings) -> bool:
        with self._lock:
            return settings.cache_key() in self._runs

    def run(self, settings: Settings) -> RunView:
        """The run of these settings (from the cache when it was run before); within the limits."""
        key = settings.cache_key()
        with self._lock:
            hit = self._runs.get(key)
            if hit is not None:
                self._runs.move_to_end(key)
                return hit
        sc = self.scenario(settings)
        self.check(sc)
        if not self._slots.acquire(timeout=BUSY_TIMEOUT_S):
            raise ConfigError("server", f"busy: {MAX_CONCURRENT_RUNS} runs have been going for over "
                              f"{BUSY_TIMEOUT_S:g} s; try again")
        try:
            t0 = time.perf_counter()
            with _computable(settings.overrides, settings.sets):
                result = sc.run()
            run_time = time.perf_counter() - t0
        finally:
            self._slots.release()
        with _computable(settings.overrides, settings.sets):
            ctx = sc.context()
            view = RunView(settings, sc, result, ctx, scalar_metrics(result, ctx), diagnose(result, ctx), run_time)
        with self._lock:
            self._runs[key] = view
            while len(self._runs) > 1 and (len(self._runs) > RUN_CACHE or sum(
                    _nbytes(v.result) for v in self._runs.values()) > RUN_CACHE_BYTES):
                self._runs.popitem(last=False)
        return view

    def warm(self) -> float:
        """Run the first page's run once (compiles or loads its kernel); returns the seconds it took."""
        t0 = time.perf_counter()
        self.run(self.settings(self.initial, "", {}, self.default_profile))
        return time.perf_counter() - t0

    # -- Monte Carlo ----------------------------------------------------------------
    def start_monte_carlo(self, settings: Settings, n: Any, seed: Any, uncertainty: Any, vary: Any) -> str:
        """Start a study of the current settings in a thread; returns its id. One study at a time.

        ``settings`` must come from :meth:`settings` or :meth:`from_page`; the vary lines may
        name the numeric and choice controls of the plant, design and controller (not sim.*,
        which would change the work per run, and no file), and the study must be within the
        limits on runs and total integration steps.
        """
        with self._lock:
            if any(j.running for j in self.jobs.values()):
                raise ConfigError("montecarlo", "a Monte Carlo study is already running; wait for it to finish")
        config = monte_carlo_config(settings, n, seed, uncertainty, vary, max_runs=self.limits.max_mc_runs)
        controller, profile, estimator, _ = choices_of(dict(settings.overrides))
        varied = {c.key: c for c in self.controls(settings.scenario, controller, profile, estimator)
                  if c.section != SECTION_SIM and not c.info.path and c.kind in ("float", "int", "bool", "choice")}
        for key, _dist in config.vary:
            if key not in varied:
                raise ConfigError("--vary", "may vary the numeric and choice controls of the plant, design and "
                                  "controller shown in the panel; this key is not one of them")
        sc = self.scenario(settings)
        work = RunWork.of(sc)
        self.limits.check_run(work, "a run of the study")
        self.limits.check_study(config.n, work)
        base = config.base()  # checks the perturbation against the scenario: one line, before any run
        with self._lock:
            self._job_count += 1
            job_id = f"mc{self._job_count}"
            self.jobs[job_id] = MonteCarloJob(config, base).start()
            finished = [k for k, j in self.jobs.items() if not j.running]
            for k in finished[: max(0, len(self.jobs) - MAX_JOBS)]:
                del self.jobs[k]  # the oldest finished studies: their tables are what holds the memory
        return job_id

    def job(self, job_id: Any) -> MonteCarloJob:
        job = self.jobs.get(job_id) if isinstance(job_id, str) else None
        if job is None:
            raise ConfigError("montecarlo", "no such study on this server (was it restarted?); start it again")
        return job


#: What the model's numerics raise for values inside their declared ranges that still cannot be
#: computed (plant.A = 1e308 overflows a product, design.m = 5e-324 divides by zero, an eigenvalue
#: solver meets an inf): bad input from the page's point of view, not a bug of the page.
NUMERIC_FAILURES: tuple[type[Exception], ...] = (ArithmeticError, np.linalg.LinAlgError)


@contextlib.contextmanager
def _computable(overrides: Sequence[tuple[str, Any]], sets: Sequence[str] = ()) -> Iterator[None]:
    """Turn a numeric failure of building or running a variant into one ConfigError naming what was changed."""
    try:
        with np.errstate(all="ignore"):  # the run's own divergence check reports non-finite states
            yield
    except NUMERIC_FAILURES as exc:
        # the page's changes, or (for the server's own scenario) its --set lines
        # blame the values typed into the panel, else the server's --set lines, and only then the menu
        # choices (every record carries the sensing and estimator choice; they rarely break the numbers)
        typed = [(k, v) for k, v in overrides if k not in CHOICE_KEYS]
        blamed = typed or ([] if sets else list(overrides))
        keys = [k for k, _ in blamed] or [str(line).split("=", 1)[0].strip() for line in sets]
        key = keys[0] if len(keys) == 1 else "values"
        what = ", ".join(f"{k}={_toml_value(v)}" for k, v in blamed) or ", ".join(map(str, sets)) or "the scenario"
        raise ConfigError(key, f"the model's numbers cannot be computed with {what} ({type(exc).__name__}: an "
                          "overflow, a division by zero or a non-finite matrix); choose values nearer the "
                          "scenario's") from None


def _nbytes(result: Result) -> int:
    return int(sum(np.asarray(v).nbytes for v in result.signals.values()))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return float(a) == float(b)
    return bool(a == b)


def check_values(values: Iterable[tuple[Any, Any]]) -> dict[str, Any]:
    """Page ids and values as {override key: value} (the page writes a key's dots as slashes)."""
    out: dict[str, Any] = {}
    for ident, value in values:
        key = ident.get("key") if isinstance(ident, Mapping) else None
        if not isinstance(key, str):
            raise ConfigError("page", "an input without a key; reload the page")
        out[key.replace("/", ".")] = value
    return out
