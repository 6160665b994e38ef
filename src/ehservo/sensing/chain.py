"""The measurement chain of a rig: transducers, converters and computation delay, as data.

``[sensing]`` of a scenario describes what the controller's computer gets from the plant
and how its command reaches the valve; it is a property of the rig, not of the control
law (laws and estimators live in ``[controller]``). A named *profile* (``ideal``, ``rig``,
``position-only``, shipped in ``profiles/`` with the sources of their figures, or a TOML
file of your own) gives every value; keys of the scenario override it::

    [sensing]
    profile = "rig"                 # start from a shipped profile or a file
    seed = 7                        # of every channel's noise
    delay = 1                       # samples of computation delay on u (0 or 1)
    [sensing.position]              # always measured
    resolution = 1e-6               # m (encoder count)
    noise_std = 5e-7                # m
    [sensing.pressure]
    mode = "chambers"               # "none", "load" (one differential transducer) or "chambers" (p_A, p_B)
    [sensing.dac]
    bits = 16                       # over range = [-10, 10] V

Each channel (``position``, ``velocity``, ``acceleration``; ``pressure`` with one or two
transducers) at every controller sample k, in this order (one code path, compiled):

1. the transducer's dynamics: none, or a first-order lag / second-order Butterworth at
   cut-off ``f_c`` [Hz], discretised exactly at Ts with the true signal taken as linear
   between samples (first-order hold; the filter states are exact at the samples for
   such an input — the plant's true signal is smooth on the scale of Ts);
2. ``offset`` (bias) and seeded Gaussian noise ``noise_std`` (drawn before the run from
   ``seed``: a run is reproducible whatever executes it);
3. the transducer's own ``resolution`` (an encoder count; 0 = continuous);
4. the converter: the value clipped to the full-scale ``range`` and, with ``bits`` > 0,
   quantised to 2^bits codes over it.

The command: saturated to ±u_max (the plant's input limit, as before), quantised by the
DAC (``dac.bits`` over ``dac.range``), and applied at once (``delay = 0``) or one sample
later (``delay = 1``: the computation of sample k is ready for t_{k+1}).

The ``ideal`` profile is exactly what ehservo did before sensing existed (true x, v, a
and p_L, no converter, no delay): every result under it is unchanged, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg

from ehservo._jit import jit
from ehservo.config.fields import fields_of, from_mapping, param, to_mapping, unknown_key_error, validate
from ehservo.errors import ConfigError
from ehservo.estimators.base import CHANNELS, Channels, SensingSummary

PROFILES_DIR = Path(__file__).resolve().parent / "profiles"
DEFAULT_PROFILE = "ideal"
#: per-channel rows of the compiled parameter table (position, velocity, acceleration, p_A, p_B)
POS, VEL, ACC, P_A, P_B = range(5)
N_CHANNELS = 5
#: columns of a channel's row: present, filtered, offset, resolution, range lo, range hi (lo == hi: none),
#: ADC step (0: none), then the FOH filter map z+ = Φz + Γa·w_prev + Γb·w (Φ 2×2 row-major, Γa 2, Γb 2)
PRESENT, FILTERED, OFFSET, RESOLUTION, LO, HI, STEP, PHI = 0, 1, 2, 3, 4, 5, 6, 7
GA, GB = PHI + 4, PHI + 6
N_COLS = PHI + 8
#: chain state per channel: two filter states and the previous true input; then the held command
#: (computation delay) and a started flag
STATE_PER_CHANNEL = 3
HELD, STARTED = N_CHANNELS * STATE_PER_CHANNEL, N_CHANNELS * STATE_PER_CHANNEL + 1
N_CHAIN_STATE = STARTED + 1
PRESSURE_MODES = ("none", "load", "chambers")
NONE, LOAD, CHAMBERS = range(len(PRESSURE_MODES))
#: Butterworth damping of the second-order transducer model (maximally flat)
BUTTERWORTH_ZETA = 1.0 / math.sqrt(2.0)
#: the FOH discretisation needs the filter resolvable at the sample rate; above this
#: 2π·f_c·Ts the exact map is still exact but the first-order-hold input assumption is not
MAX_FILTER_OMEGA_TS = 50.0
SOURCE = "ehservo (docs/sensing.md)"


def _channel_fields(unit: str, with_present: bool, present: bool) -> list[tuple[str, type, Any]]:
    out: list[tuple[str, type, Any]] = []
    if with_present:
        out.append(("present", bool, param(present, source=SOURCE, doc="whether the rig has this transducer")))
    out += [
        ("resolution", float, param(0.0, unit=unit, lo=0.0, source=SOURCE,
                                    doc="the transducer's own resolution (one count); 0 = continuous")),
        ("noise_std", float, param(0.0, unit=unit, lo=0.0, source=SOURCE, doc="std of Gaussian noise per sample")),
        ("offset", float, param(0.0, unit=unit, source=SOURCE, doc="bias added to the reading")),
        ("f_c", float, param(0.0, unit="Hz", lo=0.0, source=SOURCE,
                             doc="cut-off of the transducer's dynamics; 0 = none")),
        ("order", int, param(1, lo=1, hi=2, source=SOURCE,
                             doc="1 = first-order lag, 2 = second-order Butterworth")),
        ("range_lo", float, param(0.0, unit=unit, source=SOURCE, doc="full-scale range, low end (= range_hi: none)")),
        ("range_hi", float, param(0.0, unit=unit, source=SOURCE, doc="full-scale range, high end")),
        ("bits", int, param(0, lo=0, hi=32, source=SOURCE, doc="ADC bits over the range; 0 = no converter")),
    ]
    return out


def _post_init(self: Any) -> None:
    validate(self, f"sensing.{type(self).table}")
    if self.range_hi < self.range_lo:
        raise ConfigError(f"sensing.{type(self).table}.range_hi",
                          f"must be >= range_lo = {self.range_lo:g}, got {self.range_hi:g}")
    if self.bits > 0 and not self.range_hi > self.range_lo:
        raise ConfigError(f"sensing.{type(self).table}.bits",
                          "an ADC needs a full-scale range: set range_lo < range_hi, or bits = 0")


def _channel_class(name: str, table: str, unit: str, *, with_present: bool, present: bool,
                   extra: list[tuple[str, type, Any]] = ()) -> type:  # type: ignore[assignment]
    cls = dataclasses.make_dataclass(
        name, [*extra, *_channel_fields(unit, with_present, present)], frozen=True,
        namespace={"__post_init__": _post_init, "table": table, "unit": unit,
                   "__doc__": f"One {table} channel (keys ``sensing.{table}.<name>``, values in {unit})."},
    )
    cls.__module__ = __name__
    return cls


PositionChannel = _channel_class("PositionChannel", "position", "m", with_present=False, present=True)
VelocityChannel = _channel_class("VelocityChannel", "velocity", "m/s", with_present=True, present=True)
AccelerationChannel = _channel_class("AccelerationChannel", "acceleration", "m/s^2", with_present=True,
                                     present=True)
PressureChannel = _channel_class(
    "PressureChannel", "pressure", "Pa", with_present=False, present=True,
    extra=[
        ("mode", str, param("load", choices=PRESSURE_MODES, source=SOURCE,
                            doc="'none', 'load' (p_L from one differential transducer) or 'chambers' "
                                "(p_A and p_B from two transducers, p_L = p_A - alpha*p_B)")),
        ("offset_B", float, param(0.0, unit="Pa", source=SOURCE,
                                  doc="bias of the p_B transducer (chambers mode; 'offset' is p_A's)")),
    ],
)


@dataclasses.dataclass(frozen=True)
class DACConfig:
    """The output converter (keys ``sensing.dac.<name>``)."""

    table = "dac"
    bits: int = param(0, lo=0, hi=32, source=SOURCE, doc="DAC bits over the range; 0 = ideal")
    range: float = param(10.0, unit="V", lo=0.0, lo_open=True, source="the paper's ±10 V input",
                         doc="the DAC spans [-range, range]")

    def __post_init__(self) -> None:
        validate(self, "sensing.dac")


CHANNEL_TABLES: dict[str, type] = {
    "position": PositionChannel, "velocity": VelocityChannel, "acceleration": AccelerationChannel,
    "pressure": PressureChannel, "dac": DACConfig,
}


@dataclasses.dataclass(frozen=True)
class SensingConfig:
    """A rig's measurement chain (``[sensing]``): profile, seed, delay and one table per channel."""

    profile: str = DEFAULT_PROFILE
    seed: int = 0
    delay: int = 0
    position: Any = dataclasses.field(default_factory=PositionChannel)
    velocity: Any = dataclasses.field(default_factory=VelocityChannel)
    acceleration: Any = dataclasses.field(default_factory=AccelerationChannel)
    pressure: Any = dataclasses.field(default_factory=PressureChannel)
    dac: DACConfig = dataclasses.field(default_factory=DACConfig)

    # -- loading --------------------------------------------------------------------
    @classmethod
    def from_config(cls, table: Mapping[str, Any] | None, base_dir: Path | None = None) -> SensingConfig:
        """Strictly from a ``[sensing]`` table: the profile's values, then the table's keys."""
        table = {} if table is None else table
        if not isinstance(table, Mapping):
            raise ConfigError("sensing", f"must be a table, got {table!r}")
        profile = table.get("profile", DEFAULT_PROFILE)
        merged = _merge(profile_table(profile, base_dir), {k: v for k, v in table.items() if k != "profile"})
        return cls._from_merged(merged, str(profile))

    @classmethod
    def _from_merged(cls, table: Mapping[str, Any], profile: str) -> SensingConfig:
        valid = ("profile", "seed", "delay", *CHANNEL_TABLES)
        kwargs: dict[str, Any] = {"profile": profile}
        for key, value in table.items():
            if key not in valid:
                raise unknown_key_error("sensing", str(key), valid)
            if key in CHANNEL_TABLES:
                if not isinstance(value, Mapping):
                    raise ConfigError(f"sensing.{key}", f"must be a table, got {value!r}")
                kwargs[key] = from_mapping(CHANNEL_TABLES[key], value, f"sensing.{key}")
            elif key == "seed":
                kwargs[key] = _int(value, "sensing.seed", 0, 2**63 - 1)
            elif key == "delay":
                kwargs[key] = _int(value, "sensing.delay", 0, 1)
        return cls(**kwargs)

    def to_config(self) -> dict[str, Any]:
        """The resolved table (every value; it rebuilds this configuration whatever the profile says)."""
        out: dict[str, Any] = {"profile": self.profile, "seed": self.seed, "delay": self.delay}
        for key in CHANNEL_TABLES:
            out[key] = to_mapping(getattr(self, key))
        return out

    # -- what it measures -------------------------------------------------------------
    @property
    def measured(self) -> frozenset[str]:
        """The channels this chain delivers (of :data:`~ehservo.estimators.base.CHANNELS`)."""
        out = {"x"}
        if self.velocity.present:
            out.add("v")
        if self.acceleration.present:
            out.add("a")
        if self.pressure.mode != "none":
            out.add("p_L")
        if self.pressure.mode == "chambers":
            out |= {"p_A", "p_B"}
        return frozenset(out)

    def error_std(self, channel: str, alpha: float = 1.0) -> float:
        """Standard deviation of a channel's measurement error [SI]: noise, count and ADC step combined."""
        # p_A and p_B are read by two transducers of the same kind (the pressure table's figures)
        cfg = {"x": self.position, "v": self.velocity, "a": self.acceleration, "p_L": self.pressure,
               "p_A": self.pressure, "p_B": self.pressure}[channel]
        var = cfg.noise_std**2 + cfg.resolution**2 / 12.0
        if cfg.bits > 0:
            var += ((cfg.range_hi - cfg.range_lo) / 2**cfg.bits) ** 2 / 12.0
        if channel == "p_L" and self.pressure.mode == "chambers":
            var *= 1.0 + alpha**2  # two independent transducers
        return math.sqrt(var)

    def summary(self, alpha: float = 1.0) -> SensingSummary:
        return SensingSummary(self.measured, {c: self.error_std(c, alpha) for c in CHANNELS}, self.delay)

    def check(self, Ts: float) -> None:
        for key in ("position", "velocity", "acceleration", "pressure"):
            f_c = getattr(self, key).f_c
            if 2.0 * math.pi * f_c * Ts > MAX_FILTER_OMEGA_TS:
                raise ConfigError(f"sensing.{key}.f_c", f"must be <= {MAX_FILTER_OMEGA_TS / (2 * math.pi * Ts):g} Hz "
                                  f"at controller.Ts = {Ts:g} s (or 0: a transducer that fast has no dynamics "
                                  f"worth modelling at this sample rate), got {f_c:g}")

    def describe(self) -> str:
        """One line for run summaries: what the controller measures."""
        parts = [f"x (count {self.position.resolution:g} m, noise {self.position.noise_std:g} m)"]
        if self.velocity.present:
            parts.append("v")
        if self.acceleration.present:
            parts.append("a")
        if self.pressure.mode != "none":
            parts.append("p_L, p_A, p_B (chambers)" if self.pressure.mode == "chambers" else "p_L (load)")
        dac = f"{self.dac.bits}-bit DAC" if self.dac.bits else "ideal DAC"
        return f"sensing '{self.profile}': " + ", ".join(parts) + f"; {dac}; delay {self.delay} sample(s)"


def _int(value: Any, key: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(key, f"must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def _merge(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in base.items()}
    for k, v in top.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out


def profile_names() -> list[str]:
    """Names of the shipped sensing profiles."""
    return sorted(p.stem for p in PROFILES_DIR.glob("*.toml"))


def profile_table(name: Any, base_dir: Path | None = None) -> dict[str, Any]:
    """The ``[sensing]`` table of a shipped profile or of a profile file (its ``[source]`` notes dropped)."""
    from ehservo.config.files import load_toml

    if not isinstance(name, str) or not name:
        raise ConfigError("sensing.profile", f"must be a profile name or file, got {name!r}")
    if name in profile_names():
        data = load_toml(PROFILES_DIR / f"{name}.toml", "sensing.profile")
    elif name.endswith(".toml"):
        path = Path(name)
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        data = load_toml(path, "sensing.profile")
    else:
        raise ConfigError("sensing.profile", f"unknown profile {name!r}; shipped: {', '.join(profile_names())}, "
                          f"or a .toml file with a [sensing] table")
    for key in data:
        if key not in ("sensing", "source"):
            raise unknown_key_error("sensing.profile", str(key), ("sensing", "source"))
    table = data.get("sensing", {})
    if "profile" in table:
        raise ConfigError("sensing.profile", f"a profile file cannot name another profile ({name!r})")
    return dict(table)


def profile_sources(name: str) -> dict[str, str]:
    """The ``[source]`` notes of a shipped profile: where each figure comes from."""
    from ehservo.config.files import load_toml

    return dict(load_toml(PROFILES_DIR / f"{name}.toml", "sensing.profile").get("source", {}))


# ----------------------------------------------------------------------------- compiled form
class ChainParams(NamedTuple):
    """The compiled chain: per-channel table, noise table, pressure mode, DAC and delay."""

    Ts: float
    chan: Any  # (N_CHANNELS, N_COLS)
    noise: Any  # (n_samples, N_CHANNELS), or (0, N_CHANNELS) without noise
    pressure_mode: float
    alpha: float
    P_split: float
    i_pA: float
    i_pB: float
    dac_step: float
    dac_range: float
    delay: float


def _foh_filter(f_c: float, order: int, Ts: float) -> np.ndarray:
    """(Φ 2×2 row-major, Γa 2, Γb 2) of a unit-DC-gain lag/Butterworth under a first-order-hold input."""
    w = 2.0 * math.pi * f_c
    if order == 1:
        A = np.array([[-w, 0.0], [0.0, -1.0]])  # second state unused (decays, never read)
        B = np.array([w, 0.0])
    else:
        A = np.array([[0.0, 1.0], [-(w**2), -2.0 * BUTTERWORTH_ZETA * w]])
        B = np.array([0.0, w**2])
    M = np.zeros((4, 4))
    M[:2, :2] = A * Ts
    M[:2, 2] = B * Ts
    M[2, 3] = 1.0  # w(t) = w_k + s·t with s = (w_{k+1} − w_k)/Ts: the Ts factors cancel below
    E = scipy.linalg.expm(M)
    Phi, G1, G2 = E[:2, :2], E[:2, 2], E[:2, 3]
    return np.concatenate([Phi.ravel(), G1 - G2, G2])


def _row(cfg: Any, present: bool, offset: float, Ts: float) -> np.ndarray:
    row = np.zeros(N_COLS)
    row[PRESENT] = 1.0 if present else 0.0
    row[OFFSET] = offset
    row[RESOLUTION] = cfg.resolution
    row[LO], row[HI] = cfg.range_lo, cfg.range_hi
    if cfg.bits > 0:
        row[STEP] = (cfg.range_hi - cfg.range_lo) / 2**cfg.bits
    if cfg.f_c > 0.0:
        row[FILTERED] = 1.0
        row[PHI:] = _foh_filter(cfg.f_c, cfg.order, Ts)
    return row


def compile_chain(cfg: SensingConfig, Ts: float, n_samples: int, output_names: tuple[str, ...],
                  P_s: float | None, alpha: float) -> ChainParams:
    """The chain's compiled parameters for a plant with outputs ``output_names``.

    Chamber transducers read the plant's ``p_A``/``p_B`` outputs where it has them; for a
    plant that has only p_L (the symmetric cylinder) the chambers are p_A,B = (P_s ± p_L)/2,
    the split of a symmetric cylinder behind a matched critically-lapped valve.
    """
    p = cfg.pressure
    chambers = p.mode == "chambers"
    i_pA = output_names.index("p_A") if "p_A" in output_names else -1
    i_pB = output_names.index("p_B") if "p_B" in output_names else -1
    if chambers and (i_pA < 0 or i_pB < 0) and P_s is None:
        raise ConfigError("sensing.pressure.mode", "'chambers' needs a plant with p_A/p_B outputs or a supply "
                          "pressure P_s; use 'load'")
    chan = np.stack([
        _row(cfg.position, True, cfg.position.offset, Ts),
        _row(cfg.velocity, cfg.velocity.present, cfg.velocity.offset, Ts),
        _row(cfg.acceleration, cfg.acceleration.present, cfg.acceleration.offset, Ts),
        _row(p, p.mode != "none", p.offset, Ts),
        _row(p, chambers, p.offset_B, Ts),
    ])
    stds = [cfg.position.noise_std, cfg.velocity.noise_std, cfg.acceleration.noise_std, p.noise_std,
            p.noise_std if chambers else 0.0]
    noise = np.zeros((0, N_CHANNELS))
    if any(s > 0.0 for s in stds):
        noise = np.zeros((n_samples, N_CHANNELS))
        for c, s in enumerate(stds):
            if s > 0.0 and chan[c, PRESENT]:
                # the position stream is the one the sensor stage of 0.2 drew from the seed
                gen = np.random.default_rng(cfg.seed if c == POS else [cfg.seed, c])
                noise[:, c] = gen.normal(0.0, s, n_samples)
    dac_step = 2.0 * cfg.dac.range / 2**cfg.dac.bits if cfg.dac.bits > 0 else 0.0
    return ChainParams(
        Ts=Ts, chan=np.ascontiguousarray(chan), noise=noise, pressure_mode=float(PRESSURE_MODES.index(p.mode)),
        alpha=alpha, P_split=0.0 if P_s is None else P_s, i_pA=float(i_pA), i_pB=float(i_pB), dac_step=dac_step,
        dac_range=cfg.dac.range, delay=float(cfg.delay),
    )


def initial_chain_state() -> np.ndarray:
    return np.zeros(N_CHAIN_STATE)


@jit
def count(x: float, q: float) -> float:
    """x as a device with resolution q reports it (nearest count; q = 0: exact)."""
    if q > 0.0:
        return q * math.floor(x / q + 0.5)
    return x


@jit
def transduce(w: float, c: int, cp: ChainParams, cs: np.ndarray, k: int) -> float:
    """Channel c's reading of the true value w at sample k (steps 1-4 of the module docstring)."""
    row = cp.chan[c]
    y = w
    if row[FILTERED] != 0.0:
        j = c * STATE_PER_CHANNEL
        if cs[STARTED] == 0.0:  # a transducer that has been on: at rest at the first value
            cs[j] = w
            cs[j + 1] = 0.0
        else:
            z0 = cs[j]
            z1 = cs[j + 1]
            wp = cs[j + 2]
            cs[j] = row[PHI] * z0 + row[PHI + 1] * z1 + row[GA] * wp + row[GB] * w
            cs[j + 1] = row[PHI + 2] * z0 + row[PHI + 3] * z1 + row[GA + 1] * wp + row[GB + 1] * w
        cs[j + 2] = w
        y = cs[j]
    noise = cp.noise[k, c] if k < cp.noise.shape[0] else 0.0
    y = count(y + row[OFFSET] + noise, row[RESOLUTION])
    if row[HI] > row[LO]:
        y = min(max(y, row[LO]), row[HI])
        if row[STEP] > 0.0:
            y = row[LO] + count(y - row[LO], row[STEP])
            y = min(y, row[HI] - row[STEP])  # the top code of a 2^bits converter
    return y


@jit
def acquire(cp: ChainParams, cs: np.ndarray, k: int, o: tuple) -> Channels:
    """What the chain delivers at sample k from the plant outputs ``o`` (x, v, a, p_L, ...).

    In chambers mode p_A, p_B [Pa] are the two transducers' readings and p_L their
    combination p_A − alpha·p_B; otherwise p_A, p_B are NaN (not measured).
    """
    x = transduce(o[0], POS, cp, cs, k)
    v = transduce(o[1], VEL, cp, cs, k) if cp.chan[VEL, PRESENT] != 0.0 else np.nan
    a = transduce(o[2], ACC, cp, cs, k) if cp.chan[ACC, PRESENT] != 0.0 else np.nan
    p_L = np.nan
    ra = np.nan
    rb = np.nan
    if cp.pressure_mode == LOAD:
        p_L = transduce(o[3], P_A, cp, cs, k)
    elif cp.pressure_mode == CHAMBERS:
        if cp.i_pA >= 0.0:
            pa = o[int(cp.i_pA)]
            pb = o[int(cp.i_pB)]
        else:
            pa = 0.5 * (cp.P_split + o[3])
            pb = 0.5 * (cp.P_split - o[3])
        ra = transduce(pa, P_A, cp, cs, k)
        rb = transduce(pb, P_B, cp, cs, k)
        p_L = ra - cp.alpha * rb  # the same operations, in the same order, as before p_A and p_B were kept
    cs[STARTED] = 1.0
    return Channels(float(k), k * cp.Ts, x, v, a, p_L, ra, rb)


@jit
def actuate(cp: ChainParams, cs: np.ndarray, u_cmd: float, u_max: float) -> float:
    """The voltage the valve gets from the command of this sample: saturation, DAC, delay."""
    u = min(max(u_cmd, -u_max), u_max)
    if cp.dac_step > 0.0:
        u = min(max(u, -cp.dac_range), cp.dac_range)
        u = -cp.dac_range + count(u + cp.dac_range, cp.dac_step)
        u = min(u, cp.dac_range - cp.dac_step)
    if cp.delay != 0.0:
        held = cs[HELD]
        cs[HELD] = u
        return held
    return u


def sensing_keys() -> list[tuple[str, Any]]:
    """(dotted key, FieldInfo) of every channel key, for listings (``ehservo params``)."""
    out = []
    for table, cls in CHANNEL_TABLES.items():
        for info in fields_of(cls):
            out.append((f"sensing.{table}.{info.key}", info))
    return out
