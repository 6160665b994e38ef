"""What a tuning searches: the gains (key, bounds, log or linear) and the objective's weights.

Parsed from the command line (``--gain K=1000:20000:log``, ``--weights failure=1,rms=0.5``)
against the law being tuned; :mod:`ehservo.study.tune` runs the search.
"""

from __future__ import annotations

import dataclasses
import math

from ehservo.config.fields import fields_of
from ehservo.control.base import law_class
from ehservo.errors import ConfigError
from ehservo.study.compare import LawChoice

#: Normalisation of the nominal RMS e1 [m]: the paper's SMC+FB on paper-nominal (39.9 µm).
RMS_REFERENCE = 40e-6


#: Normalisation of u_rms [V]: u_max.
U_REFERENCE = 10.0


#: RMS term of a candidate whose nominal run did not complete (or is not finite).
NOMINAL_PENALTY = 1e3


@dataclasses.dataclass(frozen=True)
class Gain:
    """A tuned key (``controller.<law>.<key>``), its bounds, and whether it is searched in log scale."""

    key: str
    lo: float
    hi: float
    log: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise ConfigError(self.key, f"bounds must be finite with LO < HI, got {self.lo:g}:{self.hi:g}")
        if self.log and self.lo <= 0:
            raise ConfigError(self.key, f"a log-scaled gain needs LO > 0, got {self.lo:g}")

    def bounds(self) -> tuple[float, float]:
        return (math.log10(self.lo), math.log10(self.hi)) if self.log else (self.lo, self.hi)

    def value(self, u: float) -> float:
        """The gain for the optimiser's coordinate ``u`` (clipped into the bounds)."""
        v = 10.0 ** float(u) if self.log else float(u)
        return min(max(v, self.lo), self.hi)

    def text(self) -> str:
        return f"{self.key}={self.lo!r}:{self.hi!r}" + (":log" if self.log else "")


def _resolve_key(key: str, choice: LawChoice) -> str:
    """``K`` / ``smc.K`` / ``controller.smc.K`` → ``controller.smc.K`` (checked against the laws' configs)."""
    parts = key.split(".")
    if parts[0] == "controller":
        parts = parts[1:]
    tables = choice.tables()
    keys_of = {t: {i.key for i in fields_of(law_class(ref, "--gain").Config)} for t, ref in zip(tables, choice.laws)}
    if len(parts) == 1:
        owners = [t for t in tables if parts[0] in keys_of[t]]
        if len(owners) != 1:
            what = "no law" if not owners else f"several laws ({', '.join(owners)})"
            raise ConfigError("--gain", f"{key!r}: {what} of {choice.name!r} has this key; write LAW.KEY")
        return f"controller.{owners[0]}.{parts[0]}"
    if len(parts) == 2 and parts[0] in keys_of:
        if parts[1] not in keys_of[parts[0]]:
            raise ConfigError("--gain", f"{key!r}: law {parts[0]!r} has no key {parts[1]!r}; "
                              f"it has {', '.join(sorted(keys_of[parts[0]]))}")
        return f"controller.{parts[0]}.{parts[1]}"
    raise ConfigError("--gain", f"{key!r} is not a key of the laws of {choice.name!r} ({', '.join(tables)})")


def parse_gain(text: str, choice: LawChoice) -> Gain:
    """``KEY=LO:HI[:log]`` → :class:`Gain` (KEY as ``K``, ``smc.K`` or ``controller.smc.K``)."""
    key, sep, rest = str(text).partition("=")
    parts = rest.split(":")
    if not sep or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] not in ("log", "lin")):
        raise ConfigError("--gain", f"{text!r}: must look like KEY=LO:HI or KEY=LO:HI:log")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError("--gain", f"{text!r}: LO and HI must be numbers") from None
    return Gain(_resolve_key(key.strip(), choice), lo, hi, len(parts) == 3 and parts[2] == "log")


def default_gains(choice: LawChoice) -> tuple[Gain, ...]:
    """The gains each law declares tunable (``Law.tunable = {key: (lo, hi, log)}``)."""
    out = []
    for table, ref in zip(choice.tables(), choice.laws):
        for key, (lo, hi, log) in law_class(ref, "--gain").tunable.items():
            out.append(Gain(f"controller.{table}.{key}", float(lo), float(hi), bool(log)))
    if not out:
        raise ConfigError("--gain", f"the laws of {choice.name!r} declare no tunable gains; name them with --gain")
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class Weights:
    """Weights of the objective's terms (module docstring)."""

    failure: float = 1.0
    rms: float = 0.1
    effort: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError("--weights", f"{f.name} must be a finite number >= 0, got {v!r}")

    def objective(self, failure_rate: float, rms_e1: float, u_rms: float) -> float:
        rms_term = rms_e1 / RMS_REFERENCE if math.isfinite(rms_e1) else NOMINAL_PENALTY
        effort_term = u_rms / U_REFERENCE if math.isfinite(u_rms) else NOMINAL_PENALTY
        return self.failure * failure_rate + self.rms * rms_term + self.effort * effort_term


def parse_weights(text: str | None) -> Weights:
    """``failure=1,rms=0.1,effort=0`` (any subset; the rest keep their defaults)."""
    if not text:
        return Weights()
    names = {f.name for f in dataclasses.fields(Weights)}
    values: dict[str, float] = {}
    for item in text.split(","):
        k, sep, v = item.partition("=")
        k = k.strip()
        if not sep or k not in names:
            raise ConfigError("--weights", f"{item!r}: expected NAME=VALUE with NAME one of {', '.join(sorted(names))}")
        try:
            values[k] = float(v)
        except ValueError:
            raise ConfigError("--weights", f"{item!r}: {v!r} is not a number") from None
    return Weights(**values)
