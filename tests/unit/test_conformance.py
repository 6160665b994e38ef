"""Conformance of every registered control law and plant model, and broken ones that must be caught.

The broken laws are defined here and deliberately *not* registered (every registered law
must conform: :func:`check_all` runs over the registry).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
import pytest

from ehservo import _jit
from ehservo._jit import jit
from ehservo.analysis.conformance import ConformanceError, check_all, check_law, check_plant
from ehservo.config.fields import param, validate
from ehservo.control import LAWS
from ehservo.control.base import CompileContext, Law, Meas
from ehservo.plant.base import PLANTS, Signal
from ehservo.plant.symmetric import Symmetric

LAW_CHECKS = {"compile", "signal names", "finite", "deterministic", "reset", "signals", "state size",
              "zero-order hold"}
PLANT_CHECKS = {"states", "outputs", "finite derivatives at rest", "finite derivatives", "finite outputs",
                "projection", "divergence limits", "modes", "design model", "operating limits"}


@pytest.mark.parametrize("name", LAWS.names())
def test_every_registered_law_conforms(name: str) -> None:
    report = check_law(LAWS.get(name, "law"))
    assert report.passed, report.failures()
    assert set(report.checks) >= LAW_CHECKS


@pytest.mark.parametrize("name", PLANTS.names())
def test_every_registered_plant_conforms(name: str) -> None:
    report = check_plant(PLANTS.get(name, "plant"))
    assert report.passed, report.failures()
    assert set(report.checks) >= PLANT_CHECKS


def test_check_all_covers_every_registered_part() -> None:
    reports = check_all(engine=False)
    assert set(reports) == {f"law {n}" for n in LAWS.names()} | {f"plant {n}" for n in PLANTS.names()}
    assert all(r.passed for r in reports.values()), {k: r.failures() for k, r in reports.items() if not r.passed}


def test_a_law_with_a_non_default_configuration_conforms() -> None:
    from ehservo.control.smc import SMC, SMCConfig

    report = check_law(SMC, SMCConfig(switching="sgn", b_hat="geometric-mean", K=8000.0))
    assert report.passed, report.failures()


# --------------------------------------------------------------------------------------
# broken laws
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class NoConfig:
    gain: float = param(1.0, unit="V/m", lo=0.0, doc="gain")

    def __post_init__(self) -> None:
        validate(self, "controller.broken")


class LeakyParams(NamedTuple):
    gain: float
    memory: np.ndarray  # state smuggled into the compiled parameters


@jit
def _leaky_step(p: LeakyParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    p.memory[0] += 1.0  # counts calls across runs: a fresh initial_state does not clear it
    return -p.gain * m.e1 + p.memory[0]


class Leaky(Law):
    """Keeps its state in its compiled parameters (hidden from reset)."""

    name = "leaky"
    Config = NoConfig
    step = _leaky_step

    @classmethod
    def compile(cls, config: NoConfig, ctx: CompileContext) -> LeakyParams:
        return LeakyParams(config.gain, np.zeros(1))


class GainParams(NamedTuple):
    gain: float


@jit
def _overwriting_step(p: GainParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    state[0] += m.e1
    state[1] = 1.0  # beyond the declared n_state = 1
    sig[0] = state[0]
    sig[1] = -1.0  # beyond the one declared signal: the next law's slot in the kernel
    return -p.gain * m.e1


class Overwriting(Law):
    """Declares one signal and one state but writes two of each."""

    name = "overwriting"
    Config = NoConfig
    signals = (Signal("integral", "m*s", "integrated error"),)
    n_state = 1
    step = _overwriting_step

    @classmethod
    def compile(cls, config: NoConfig, ctx: CompileContext) -> GainParams:
        return GainParams(config.gain)


@jit
def _silent_step(p: GainParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    sig[0] = m.e1  # "e2_seen" is declared but never written
    return -p.gain * m.e1


class Silent(Law):
    """Declares two signals but writes only the first."""

    name = "silent"
    Config = NoConfig
    signals = (Signal("e1_seen", "m"), Signal("e2_seen", "m/s"))
    step = _silent_step

    @classmethod
    def compile(cls, config: NoConfig, ctx: CompileContext) -> GainParams:
        return GainParams(config.gain)


@jit
def _blowing_up_step(p: GainParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    if m.p_L > 5e6:  # NaN (inf − inf) for finite inputs above 5 MPa
        return math.inf - math.inf
    return -p.gain * m.e1


class BlowingUp(Law):
    """Returns NaN for some finite inputs."""

    name = "blowing-up"
    Config = NoConfig
    step = _blowing_up_step

    @classmethod
    def compile(cls, config: NoConfig, ctx: CompileContext) -> GainParams:
        return GainParams(config.gain)


class Shadowing(Silent):
    """Declares a signal the sensor stage already logs."""

    name = "shadowing"
    signals = (Signal("e1", "m"), Signal("e2_seen", "m/s"))


def test_conformance_catches_state_hidden_in_the_parameters() -> None:
    report = check_law(Leaky, engine=False)
    assert not report.passed
    failed = {f.split(":")[0] for f in report.failures()}
    assert {"deterministic", "reset"} <= failed, report.failures()
    with pytest.raises(ConformanceError, match=r"law leaky does not conform: .*deterministic.*reset"):
        report.raise_on_failure()


def test_conformance_catches_writes_beyond_the_declared_signals_and_state() -> None:
    report = check_law(Overwriting, engine=False)
    failed = {f.split(":")[0] for f in report.failures()}
    if _jit._DISABLED:  # interpreted: numpy checks bounds, so the step raises instead
        assert "runs" in failed, report.failures()
    else:  # compiled code does not check bounds: the sentinels after the views are overwritten
        assert {"signals", "state size"} <= failed, report.failures()
        assert "step writes beyond them" in report.checks["signals"][1]


def test_conformance_catches_a_declared_signal_that_is_never_written() -> None:
    report = check_law(Silent, engine=False)
    assert not report.checks["signals"][0]
    assert "never writes ['e2_seen']" in report.checks["signals"][1]


def test_conformance_catches_non_finite_output() -> None:
    report = check_law(BlowingUp, engine=False)
    assert not report.checks["finite"][0] and "non-finite output at samples" in report.checks["finite"][1]


def test_conformance_catches_a_signal_shadowing_the_sensor() -> None:
    report = check_law(Shadowing, engine=False)
    assert not report.checks["signal names"][0] and "['e1']" in report.checks["signal names"][1]


def test_conformance_rejects_what_is_not_a_law() -> None:
    assert not check_law(dict).passed  # type: ignore[arg-type]
    assert not check_plant(dict).passed


def test_the_engine_check_runs_a_user_law_by_import_path() -> None:
    # Silent is not registered: the engine reaches it as "test_conformance:Silent"
    assert LAWS.name_of(Silent).endswith(":Silent")
    report = check_law(Silent)
    assert report.checks["zero-order hold"][0], report.checks["zero-order hold"]


# --------------------------------------------------------------------------------------
# a broken plant model
# --------------------------------------------------------------------------------------
class BadPlant(Symmetric):
    """The paper's plant with its outputs in the wrong order and too few divergence limits."""

    name = "bad"
    outputs = tuple(reversed(Symmetric.outputs))

    @classmethod
    def divergence_limits(cls, p):  # type: ignore[no-untyped-def]
        return np.ones(3)


def test_conformance_catches_a_broken_plant_model() -> None:
    report = check_plant(BadPlant)
    failed = {f.split(":")[0] for f in report.failures()}
    assert {"outputs", "divergence limits"} <= failed, report.failures()
    assert report.checks["finite derivatives"][0]  # the equations themselves are fine
