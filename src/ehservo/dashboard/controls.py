"""The parameter panel: a control per override key, made from the parameter metadata, and page values read back.

Every value from the page becomes a ``key=value`` override read like ``--set``
(:func:`parse_page_value`); which keys the page may set at all is :func:`controls_for`'s list.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

from ehservo.config.fields import FieldInfo, fields_of, parse_override
from ehservo.control.composite import SamplingConfig
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario
from ehservo.sim.engine import SimConfig

__all__ = [
    "LOG_SPAN",
    "MAX_PAGE_INT",
    "SECTION_CONTROLLER",
    "SECTION_DESIGN",
    "SECTION_GAINS",
    "SECTION_PLANT",
    "SECTION_SIM",
    "SLIDER_DIGITS",
    "SLIDER_STEPS",
    "Control",
    "Slider",
    "check_values",
    "controls_for",
    "parse_page_value",
    "value_text",
]

#: finer than a gain is usually turned by hand; the text box beside it takes any value.
SLIDER_STEPS = 200
#: A log slider spans value/LOG_SPAN ... value·LOG_SPAN around the scenario's value (two decades).
LOG_SPAN = 10.0
#: Significant digits a slider position is rounded to (a typed value is used as typed).
SLIDER_DIGITS = 4
#: Tolerance [steps] of "this end is on the step grid already" (float round-off of log10)
GRID_TOL = 1e-9
#: Most integer values an integer slider offers (wider integer ranges get the text box only).
MAX_INT_SLIDER = 1000
#: Largest integer the page may send for a number (JSON has no bound; a float field converts it).
MAX_PAGE_INT = 2**63

#: The sections of the parameter panel, in page order.
SECTION_GAINS = "gains"
SECTION_CONTROLLER = "controller"
SECTION_PLANT = "plant"
SECTION_DESIGN = "design"
SECTION_SIM = "sim"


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


def _declared_slider(info: FieldInfo, value: Any, span: tuple[float, ...] | None) -> Slider | None:
    """A slider over a span the law declares for a gain (``Law.tunable``: lo, hi, log; ``Law.spans``: lo, hi),
    for a gain whose range and value give none (a gain that is 0 by default: PID's Kd)."""
    if span is None or info.kind is not float or not isinstance(value, float):
        return None
    lo, hi = float(span[0]), float(span[1])
    log = len(span) > 2 and bool(span[2])
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo) or (log and lo <= 0.0):
        return None
    if log:  # the ends on the grid of whole steps, inward, as _slider's
        step = 2.0 * math.log10(LOG_SPAN) / SLIDER_STEPS
        ia = math.ceil(math.log10(lo) / step - GRID_TOL)
        ib = math.floor(math.log10(hi) / step + GRID_TOL)
        return Slider("log", round(ia * step, 12), round(ib * step, 12), step) if ib > ia else None
    return Slider("linear", lo, hi, (hi - lo) / SLIDER_STEPS)


def _control(key: str, section: str, group: str, info: FieldInfo, value: Any,
             span: tuple[float, ...] | None = None) -> Control:
    return Control(key, section, group, info, value, _slider(info, value) or _declared_slider(info, value, span))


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
        # where a gain's range and value give a slider no scale, the span the law declares for it
        spans: dict[str, tuple[float, ...]] = {**spec.law.tunable, **getattr(spec.law, "spans", {})}
        for info in fields_of(spec.law.Config):
            if _editable(info, files):
                out.append(_control(f"{prefix}.{info.key}", SECTION_GAINS, prefix, info,
                                    getattr(spec.config, info.name), spans.get(info.key)))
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
        menu = control.info.choices or ()
        if raw is None or raw == "":
            raise ConfigError(key, f"is empty; must be one of {', '.join(repr(c) for c in menu)}")
        # only what the menu offers (or the scenario's own value, which the server set): a field that
        # also takes an import path in a file or --set (sim.method) takes none from the page
        if raw != control.value and raw not in menu:
            raise ConfigError(key, f"must be one of the menu's {', '.join(repr(c) for c in menu)}")
        return raw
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



def check_values(values: Iterable[tuple[Any, Any]]) -> dict[str, Any]:
    """Page ids and values as {override key: value} (the page writes a key's dots as slashes)."""
    out: dict[str, Any] = {}
    for ident, value in values:
        key = ident.get("key") if isinstance(ident, Mapping) else None
        if not isinstance(key, str):
            raise ConfigError("page", "an input without a key; reload the page")
        out[key.replace("/", ".")] = value
    return out
