"""Physical parameters of the electro-hydraulic servo system.

Frozen, validated dataclasses in SI units, one per physical component, combined in
:class:`PlantParams`. Every field records its unit, allowed range and source; the
paper's values ship as the data file ``data/mihajlov2002.toml`` (Table 1 of the paper,
with the values it omits taken from ``paper-notes.md`` §1).

Every parameter is addressable by its flat paper symbol (``plant.P_s``, ``plant.k_v``,
...), which is how scenarios and ``--set`` overrides name them.

For the compiled engine the parameters are flattened into :class:`PlantVector`, a
``NamedTuple`` of floats that numba passes by value; the equations read it by the same
symbols (``p.P_s``).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterator, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

from ehservo.config import FieldInfo, check_value, fields_of, param, unknown_key_error, validate
from ehservo.errors import ConfigError

TABLE1 = "paper Table 1"
NOTES = "paper-notes §1"

FRICTION_MODELS = ("lugre", "static")


@dataclasses.dataclass(frozen=True)
class SupplyParams:
    """Hydraulic supply and fluid."""

    P_s: float = param(1.034e7, unit="Pa", lo=0.0, lo_open=True, source=TABLE1, doc="supply pressure")
    rho: float = param(840.0, unit="kg/m^3", lo=0.0, lo_open=True, source=TABLE1, doc="fluid mass density")

    def __post_init__(self) -> None:
        validate(self, "plant")


@dataclasses.dataclass(frozen=True)
class ValveParams:
    """Servo-proportional valve: 2nd-order spool dynamics (1) and orifice flow (2)."""

    k_v: float = param(
        5e-5, unit="m/V", lo=0.0, lo_open=True, source=NOTES + " (D633-class valve)", doc="valve gain x_v/u"
    )
    omega_v: float = param(
        2.0 * math.pi * 250.0, unit="rad/s", lo=0.0, lo_open=True, source=NOTES + " (2*pi*250)",
        doc="valve natural frequency",
    )
    xi_v: float = param(0.7, unit="-", lo=0.0, lo_open=True, source=NOTES, doc="valve damping ratio")
    C_d: float = param(0.6, unit="-", lo=0.0, hi=1.0, lo_open=True, source=TABLE1, doc="discharge coefficient")
    w: float = param(0.022, unit="m", lo=0.0, lo_open=True, source=TABLE1, doc="spool area gradient")
    xv_rate_max: float = param(
        0.5e-3 / 12e-3,
        unit="m/s",
        lo=0.0,
        lo_open=True,
        source=NOTES + " (full travel in 12 ms)",
        doc="spool rate limit",
    )
    xv_max: float = param(
        5e-4, unit="m", lo=0.0, lo_open=True, source=NOTES + " (k_v * u_max)", doc="spool travel limit"
    )
    u_max: float = param(10.0, unit="V", lo=0.0, lo_open=True, source="paper section 6", doc="input saturation")
    dp_lam: float = param(
        1e6,
        unit="Pa",
        lo=0.0,
        lo_open=True,
        source="ehservo (numerical regularisation)",
        doc="orifice laminar-transition pressure drop: below it flow is linear in the pressure drop, "
        "which bounds the stiffness of the sqrt in (2) near P_L = +-P_s",
    )

    def __post_init__(self) -> None:
        validate(self, "plant")


@dataclasses.dataclass(frozen=True)
class CylinderParams:
    """Double-ended cylinder and load: continuity (3), force balance (4), end stops."""

    A: float = param(3.2673e-4, unit="m^2", lo=0.0, lo_open=True, source=TABLE1, doc="actuator ram area")
    V_t: float = param(6.535e-5, unit="m^3", lo=0.0, lo_open=True, source=TABLE1, doc="total actuator volume")
    beta_e: float = param(1e9, unit="Pa", lo=0.0, lo_open=True, source=TABLE1, doc="effective bulk modulus")
    C_tp: float = param(
        2e-12, unit="m^3/(s*Pa)", lo=0.0, source=TABLE1 + " (printed C_lp)", doc="total leakage coefficient"
    )
    m: float = param(24.0, unit="kg", lo=0.0, lo_open=True, source=TABLE1, doc="mass of actuator and load")
    k: float = param(16010.0, unit="N/m", lo=0.0, source=TABLE1, doc="load spring constant")
    x_stop: float = param(
        0.1, unit="m", lo=0.0, lo_open=True, source=NOTES + " (stroke V_t/A = 0.2 m, x=0 mid-stroke)",
        doc="end stops at x = +-x_stop",
    )
    k_stop: float = param(
        1e8, unit="N/m", lo=0.0, source=NOTES + " (stiff contact)", doc="end-stop contact stiffness"
    )
    c_stop: float = param(
        7e4, unit="N*s/m", lo=0.0, source="ehservo (about 0.7 of critical damping of m on k_stop)",
        doc="end-stop contact damping",
    )

    def __post_init__(self) -> None:
        validate(self, "plant")


@dataclasses.dataclass(frozen=True)
class FrictionParams:
    """Cylinder friction: LuGre (6)-(7), or a static Stribeck model."""

    friction_model: str = param(
        "lugre", choices=FRICTION_MODELS, source="paper section 3", doc="friction model"
    )
    F_s: float = param(260.0, unit="N", lo=0.0, source=TABLE1, doc="static (break-away) friction")
    F_c: float = param(200.0, unit="N", lo=0.0, source=TABLE1, doc="Coulomb friction")
    sigma_0: float = param(
        1.2e6, unit="N/m", lo=0.0, lo_open=True, source=TABLE1 + " (unit printed m/s)", doc="bristle stiffness"
    )
    sigma_1: float = param(
        300.0, unit="N*s/m", lo=0.0, source=TABLE1 + " (printed sigma_1e)", doc="bristle damping"
    )
    sigma_2: float = param(
        60.0, unit="N*s/m", lo=0.0, source=TABLE1 + " (printed F_visc; k_v in eq. 6)", doc="viscous friction"
    )
    v_s: float = param(0.1, unit="m/s", lo=0.0, lo_open=True, source=TABLE1, doc="Stribeck velocity")
    v_eps: float = param(
        1e-4, unit="m/s", lo=0.0, lo_open=True, source="ehservo",
        doc="static model only: width of the tanh that replaces sgn(v) (an ODE cannot integrate a jump)",
    )

    def __post_init__(self) -> None:
        validate(self, "plant")
        if self.F_s < self.F_c:
            raise ConfigError(
                "plant.F_s", f"static friction must be >= Coulomb friction F_c = {self.F_c:g} N, got {self.F_s:g}"
            )


class PlantVector(NamedTuple):
    """All plant parameters as floats, for the compiled equations (same symbols)."""

    P_s: float
    rho: float
    k_v: float
    omega_v: float
    xi_v: float
    C_d: float
    w: float
    xv_rate_max: float
    xv_max: float
    u_max: float
    dp_lam: float
    A: float
    V_t: float
    beta_e: float
    C_tp: float
    m: float
    k: float
    x_stop: float
    k_stop: float
    c_stop: float
    friction_model: float  # index into FRICTION_MODELS
    F_s: float
    F_c: float
    sigma_0: float
    sigma_1: float
    sigma_2: float
    v_s: float
    v_eps: float


_GROUPS = ("supply", "valve", "cylinder", "friction")


@dataclasses.dataclass(frozen=True)
class PlantParams:
    """The complete plant: supply, valve, cylinder/load and friction parameters."""

    supply: SupplyParams = dataclasses.field(default_factory=SupplyParams)
    valve: ValveParams = dataclasses.field(default_factory=ValveParams)
    cylinder: CylinderParams = dataclasses.field(default_factory=CylinderParams)
    friction: FrictionParams = dataclasses.field(default_factory=FrictionParams)

    # -- construction -------------------------------------------------------------
    @classmethod
    def default(cls) -> PlantParams:
        """The paper's parameter set (``data/mihajlov2002.toml``)."""
        text = resources.files("ehservo").joinpath("data/mihajlov2002.toml").read_text(encoding="utf-8")
        return cls.from_toml_text(text, origin="mihajlov2002.toml")

    @classmethod
    def from_toml(cls, path: str | Path) -> PlantParams:
        """Load a parameter set from a TOML file with tables [supply], [valve], [cylinder], [friction]."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(str(path), f"cannot read parameter file: {exc.strerror}") from None
        return cls.from_toml_text(text, origin=str(path))

    @classmethod
    def from_toml_text(cls, text: str, origin: str = "<string>") -> PlantParams:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError("", f"{origin}: malformed TOML: {exc}") from None
        data.pop("meta", None)
        flat: dict[str, Any] = {}
        for group, table in data.items():
            if group not in _GROUPS:
                raise unknown_key_error("", group, (*_GROUPS, "meta"))
            if not isinstance(table, Mapping):
                raise ConfigError(group, "must be a table")
            group_keys = {i.key for i in fields_of(_group_class(group))}
            for key, value in table.items():
                if key not in group_keys:
                    raise unknown_key_error(f"plant ({group})", key, group_keys)
                flat[key] = value
        return cls().with_overrides(flat)

    def with_overrides(self, overrides: Mapping[str, Any]) -> PlantParams:
        """A copy with parameters replaced by flat symbol, e.g. ``{"k_v": 4e-5}``.

        Unknown symbols raise :class:`ConfigError` with the closest valid symbol.
        """
        index = _symbol_index()
        per_group: dict[str, dict[str, Any]] = {g: {} for g in _GROUPS}
        for key, value in overrides.items():
            if key not in index:
                raise unknown_key_error("plant", key, index)
            group, info = index[key]
            per_group[group][info.name] = check_value(info, value, f"plant.{key}")
        changes = {g: dataclasses.replace(getattr(self, g), **kv) for g, kv in per_group.items() if kv}
        return dataclasses.replace(self, **changes)

    # -- access -------------------------------------------------------------------
    def __getitem__(self, symbol: str) -> Any:
        index = _symbol_index()
        if symbol not in index:
            raise unknown_key_error("plant", symbol, index)
        group, info = index[symbol]
        return getattr(getattr(self, group), info.name)

    @staticmethod
    def symbols() -> list[str]:
        """All flat parameter symbols, in table order."""
        return list(_symbol_index())

    @staticmethod
    def field_info(symbol: str) -> FieldInfo:
        index = _symbol_index()
        if symbol not in index:
            raise unknown_key_error("plant", symbol, index)
        return index[symbol][1]

    def items(self) -> Iterator[tuple[str, Any]]:
        for s in self.symbols():
            yield s, self[s]

    def to_mapping(self) -> dict[str, dict[str, Any]]:
        """Grouped tables, as in the TOML parameter file."""
        return {g: {i.key: getattr(getattr(self, g), i.name) for i in fields_of(getattr(self, g))} for g in _GROUPS}

    def to_flat(self) -> dict[str, Any]:
        return dict(self.items())

    def vector(self) -> PlantVector:
        """Flatten into the compiled engine's :class:`PlantVector`."""
        values: dict[str, float] = {}
        for s, v in self.items():
            values[s] = float(FRICTION_MODELS.index(v)) if s == "friction_model" else float(v)
        return PlantVector(**values)

    def describe(self) -> list[dict[str, str]]:
        """One row per parameter: symbol, value, unit, range, source, description."""
        rows = []
        for s in self.symbols():
            info = self.field_info(s)
            value = self[s]
            rows.append(
                {
                    "symbol": f"plant.{s}",
                    "value": value if isinstance(value, str) else f"{value:.6g}",
                    "unit": info.unit,
                    "range": info.range_text(),
                    "source": info.source,
                    "doc": info.doc,
                }
            )
        return rows


def _group_class(group: str) -> type:
    return {
        "supply": SupplyParams,
        "valve": ValveParams,
        "cylinder": CylinderParams,
        "friction": FrictionParams,
    }[group]


_INDEX: dict[str, tuple[str, FieldInfo]] = {}


def _symbol_index() -> dict[str, tuple[str, FieldInfo]]:
    if not _INDEX:
        for g in _GROUPS:
            for info in fields_of(_group_class(g)):
                _INDEX[info.key] = (g, info)
    return _INDEX


def _check_vector_layout() -> None:
    # PlantVector is written out by hand so numba sees a plain NamedTuple; it must list
    # exactly the dataclass symbols in the same order.
    if tuple(PlantVector._fields) != tuple(_symbol_index()):  # pragma: no cover - developer error
        raise RuntimeError("PlantVector fields are out of sync with the parameter dataclasses")


_check_vector_layout()
