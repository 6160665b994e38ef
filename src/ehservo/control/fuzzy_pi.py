"""The incremental fuzzy PI of paper section 5 (law ``"fuzzy-pi"``), in parallel with SMC in eq. (21).

    E  = clip(N_e1·e1, universe of input 1),   CE = clip(N_e2·e2, universe of input 2)
    u_fb(k) = clip(u_fb(k−1) + N_du·Δu(E, CE), ±u_fb_max)

Δu is a two-input Mamdani map (exact centre of gravity; :mod:`ehservo.fuzzy`): the
paper's (``system = "paper"``, inputs on [-1, 1], max-min) or one read from a ``.fis``
(MATLAB) or ``.toml`` (ehservo's form) file, ``system = "my.fis"`` relative to the
scenario file. The system's name and the SHA-256 of its canonical text are part of the
resolved configuration (``system_name``, ``system_sha256``), so ``run.json`` records
which system ran; given in a configuration, they are checked against the file.

``table_n = N`` (N >= 2) replaces the inference by the N × N bilinear lookup table of
the same map in physical units (:mod:`ehservo.fuzzy.lookup`): what a PLC or a Simulink
2-D Lookup Table would run, so a simulation shows the closed-loop cost of N.

The clamp is an anti-windup the paper does not have (docs/design-notes.md §3). The
fuzzy PI may run every ``fuzzy_every`` controller samples.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, param, validate
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.errors import ConfigError
from ehservo.fuzzy import CompiledMamdani, infer2
from ehservo.fuzzy.lookup import MAX_TABLE_N, Scalings, interp2, lookup_table
from ehservo.fuzzy.toml_form import PAPER, NamedSystem, load_system

PAPER_SRC = "paper section 6"
PREFIX = "controller.fuzzy-pi"
SYSTEM_KEY = f"{PREFIX}.system"


def _system_spec(value: str) -> str:
    """``"paper"`` (also after the scenario's directory was joined to it) or the file path, absolute."""
    if value == PAPER or (os.path.basename(value) == PAPER and os.path.dirname(value)):
        return PAPER
    return os.path.abspath(value) if value else value


@dataclasses.dataclass(frozen=True)
class FuzzyPIConfig:
    """Scalings and system of the fuzzy PI (keys ``controller.fuzzy-pi.<name>``), paper defaults."""

    N_e1: float = param(1667.0, unit="1/m", lo=0.0, lo_open=True, source=PAPER_SRC, doc="position-error scaling")
    N_e2: float = param(50.0, unit="s/m", lo=0.0, lo_open=True, source=PAPER_SRC, doc="velocity-error scaling")
    N_du: float = param(0.008, unit="V", lo=0.0, source=PAPER_SRC, doc="output-increment scaling")
    fuzzy_every: int = param(
        1, lo=1, hi=1_000_000, source="docs/design-notes.md §1", doc="fuzzy sample time as a multiple of controller.Ts"
    )
    u_fb_max: float = param(
        10.0, unit="V", lo=0.0, lo_open=True, source="docs/design-notes.md §3 (anti-windup)", doc="clamp of u_fb"
    )
    system: str = param(
        PAPER, path=True, source="docs/fuzzy.md",
        doc="fuzzy system: 'paper' or a .fis (MATLAB) / .toml file, relative to the scenario file",
    )
    system_name: str = param("", source="docs/fuzzy.md", doc="the system's name (recorded; checked if given)")
    system_sha256: str = param(
        "", source="docs/fuzzy.md", doc="SHA-256 of the system's canonical text (recorded; checked if given)"
    )
    table_n: int = param(
        0, lo=0, hi=MAX_TABLE_N, source="docs/fuzzy.md",
        doc="0: exact inference; N >= 2: an N x N bilinear lookup table of the map in the loop",
    )

    def __post_init__(self) -> None:
        validate(self, PREFIX)
        if self.table_n == 1:
            raise ConfigError(f"{PREFIX}.table_n", "must be 0 (exact inference) or an integer in "
                              f"[2, {MAX_TABLE_N}] (breakpoints per axis), got 1")
        spec = _system_spec(self.system)
        object.__setattr__(self, "system", spec)
        named = load_system(spec, SYSTEM_KEY)
        _check_two_inputs(named)
        _check_universes(named, spec)
        for key, recorded, actual in (("system_sha256", self.system_sha256, named.sha256),
                                      ("system_name", self.system_name, named.name)):
            if recorded and recorded != actual:
                raise ConfigError(
                    f"{PREFIX}.{key}",
                    f"the configuration records {recorded!r} but the system {spec} has {actual!r}: it changed since "
                    f"the configuration was written; remove {PREFIX}.{key} (or set it to \"\") to use it as it is",
                )
        object.__setattr__(self, "system_sha256", named.sha256)
        object.__setattr__(self, "system_name", named.name)

    @property
    def scalings(self) -> Scalings:
        """N_e1, N_e2, N_du (for lookup tables in physical units)."""
        return Scalings(self.N_e1, self.N_e2, self.N_du)

    def named_system(self) -> NamedSystem:
        """The fuzzy system, loaded again and checked against the recorded hash."""
        named = load_system(self.system, SYSTEM_KEY)
        if named.sha256 != self.system_sha256:
            raise ConfigError(SYSTEM_KEY, f"{self.system} changed since the scenario was loaded (SHA-256 "
                              f"{named.sha256[:12]}…, recorded {self.system_sha256[:12]}…); load the scenario again")
        return named


def _check_two_inputs(named: NamedSystem) -> None:
    s = named.system
    if s.n_inputs != 2:
        raise ConfigError(SYSTEM_KEY, f"the fuzzy PI needs a system with 2 inputs (E from e1, CE from e2); "
                          f"{named.name!r} has {s.n_inputs}: " + ", ".join(v.name for v in s.input_list))


#: the normalised inputs E = N_e1·e1 and CE = N_e2·e2 of the paper's fuzzy PI span [-1, 1]
#: (paper section 5): the scalings are chosen so that full scale is ±1
NORMALISED = (-1.0, 1.0)


def _check_universes(named: NamedSystem, spec: str) -> None:
    """Refuse input universes that lose one sign of the error; warn on ones narrower than [-1, 1].

    The law clips E and CE to the universes. One that does not reach both sides of 0 (a
    .fis written for [0, 10]) maps every error of one sign to the same input: the loop has
    no correction for it and drives the piston to an end stop, so it is refused. One that
    straddles 0 but does not cover [-1, 1] ([-0.5, 0.5]) clips the normalised inputs below
    full scale: a design may mean that (an earlier saturation of E or CE), so it is a warning.
    """
    import warnings

    from ehservo.errors import ConfigWarning

    lo_n, hi_n = NORMALISED
    for i, (var, scaled) in enumerate(zip(named.system.input_list, ("E = N_e1·e1", "CE = N_e2·e2"), strict=True)):
        lo, hi = var.universe
        what = (f"input {i + 1} {var.name!r} of {os.path.basename(spec)} has the universe [{lo:g}, {hi:g}], which "
                f"does not cover the fuzzy PI's normalised input {scaled} in [{lo_n:g}, {hi_n:g}]")
        if not lo < 0.0 < hi:
            edge = lo if lo >= 0.0 else hi
            raise ConfigError(SYSTEM_KEY, f"{what}: errors of one sign would all be clipped to {edge:g} "
                              f"(no correction for them); give both inputs universes that contain [{lo_n:g}, "
                              f"{hi_n:g}] (a .fis Range=[-1 1]) and scale with {PREFIX}.N_e1 / N_e2")
        if lo > lo_n or hi < hi_n:
            warnings.warn(ConfigWarning(SYSTEM_KEY, f"{what}: larger inputs are clipped to its edge (the map "
                                        f"saturates before full scale); widen it to [{lo_n:g}, {hi_n:g}] unless that "
                                        "is intended"),
                          stacklevel=2)


class FuzzyPIParams(NamedTuple):
    N_e1: float
    N_e2: float
    N_du: float
    fuzzy_every: float
    u_fb_max: float
    fz: Any  # CompiledMamdani
    E_lo: float
    E_hi: float
    CE_lo: float
    CE_hi: float
    table_n: float
    tab_e1: np.ndarray  # (table_n,) e1 breakpoints [m] (empty without a table)
    tab_e2: np.ndarray  # (table_n,) e2 breakpoints [m/s]
    tab_du: np.ndarray  # (table_n, table_n) N_du·Δu [V]


@jit
def fuzzy_pi_update(
    u_fb: float, e1: float, e2: float, N_e1: float, N_e2: float, N_du: float, u_fb_max: float, fz: CompiledMamdani,
    E_lo: float = -1.0, E_hi: float = 1.0, CE_lo: float = -1.0, CE_hi: float = 1.0,
) -> float:
    """The next u_fb [V] from the previous one and the errors e1 [m], e2 [m/s] (exact inference)."""
    E = min(max(N_e1 * e1, E_lo), E_hi)
    CE = min(max(N_e2 * e2, CE_lo), CE_hi)
    du = infer2(fz, E, CE)
    return min(max(u_fb + N_du * du, -u_fb_max), u_fb_max)


@jit
def fuzzy_pi_table_update(
    u_fb: float, e1: float, e2: float, tab_e1: np.ndarray, tab_e2: np.ndarray, tab_du: np.ndarray, u_fb_max: float
) -> float:
    """The next u_fb [V] with the lookup table: e1, e2 clipped to the breakpoints, bilinear N_du·Δu."""
    return min(max(u_fb + interp2(tab_e1, tab_e2, tab_du, e1, e2), -u_fb_max), u_fb_max)


#: the logged signals, declared once; step writes them by name through SIG
SIGNALS = (Signal("u_fb", "V", "fuzzy PI output"),)
SIG = signal_slots(SIGNALS)


@jit
def step(p: FuzzyPIParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    """u_fb [V] (updated every ``fuzzy_every`` samples, held in between)."""
    if int(m.k) % int(p.fuzzy_every) == 0:
        if p.table_n > 0.0:
            state[0] = fuzzy_pi_table_update(state[0], m.e1, m.e2, p.tab_e1, p.tab_e2, p.tab_du, p.u_fb_max)
        else:
            state[0] = fuzzy_pi_update(state[0], m.e1, m.e2, p.N_e1, p.N_e2, p.N_du, p.u_fb_max, p.fz,
                                       p.E_lo, p.E_hi, p.CE_lo, p.CE_hi)
    sig[SIG.u_fb] = state[0]
    return state[0]


@LAWS.register("fuzzy-pi")
class FuzzyPI(Law):
    """Incremental fuzzy PI (section 5)."""

    name = "fuzzy-pi"
    Config = FuzzyPIConfig
    signals = SIGNALS
    n_state = 1
    needs = frozenset({"x", "v"})  # E and CE: e1 and e2
    step = step
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "N_e1": (200.0, 10000.0, True), "N_e2": (5.0, 500.0, True), "N_du": (0.001, 0.05, True)
    }

    @classmethod
    def compile(cls, config: FuzzyPIConfig, ctx: CompileContext) -> FuzzyPIParams:
        named = config.named_system()
        sysm = named.system
        (E_lo, E_hi), (CE_lo, CE_hi) = (v.universe for v in sysm.input_list)
        if config.table_n >= 2:
            tab = lookup_table(named, config.table_n, config.scalings)
            tab_e1, tab_e2, tab_du = (np.array(a) for a in (tab.row_breakpoints, tab.column_breakpoints, tab.table))
        else:
            tab_e1, tab_e2, tab_du = np.zeros(0), np.zeros(0), np.zeros((0, 0))
        return FuzzyPIParams(
            N_e1=config.N_e1, N_e2=config.N_e2, N_du=config.N_du, fuzzy_every=float(config.fuzzy_every),
            u_fb_max=config.u_fb_max, fz=sysm.compile(), E_lo=E_lo, E_hi=E_hi, CE_lo=CE_lo, CE_hi=CE_hi,
            table_n=float(config.table_n), tab_e1=tab_e1, tab_e2=tab_e2, tab_du=tab_du,
        )
