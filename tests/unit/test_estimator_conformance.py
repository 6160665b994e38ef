"""Estimators are conformance-checked on first use, as laws are (ehservo.estimators.conformance).

- every built-in estimator passes the protocol check, on random contexts and on the
  profiles' own (the package's are not checked on first use: this test is their check);
- the documented user estimator (docs/architecture.md, "Add an estimator") passes, and is
  checked once per process;
- a user's estimator that writes a signal slot beyond its declared signals, or returns NaN
  for a quantity it claims to provide, is refused in one line naming it and what it broke,
  when a scenario first compiles it — and again on the next compilation (it is not cached).
"""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest

from ehservo._jit import jit
from ehservo.config.fields import Signal, validate
from ehservo.estimators import conformance as ec
from ehservo.estimators.base import ESTIMATORS, Channels, Estimate, Estimator, EstimatorContext
from ehservo.scenario import load_scenario
from ehservo.sensing.chain import SensingConfig

ROOT = Path(__file__).resolve().parents[2]
#: seeds of the random contexts each built-in is checked on
SEEDS = (0, 1, 2)


@dataclasses.dataclass(frozen=True)
class NoConfig:
    def __post_init__(self) -> None:
        validate(self, "controller.estimator")


class NoParams(NamedTuple):
    unused: float


@jit
def _overrun_step(p: NoParams, state: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    sig[0] = c.x
    sig[1] = u  # slot 1 is not declared: in a run this lands in the first law's first signal
    return Estimate(c.x, np.nan, np.nan, c.p_L, 0.0)


class SignalOverrun(Estimator):
    """Declares one signal, writes two."""

    name = "signal-overrun"
    Config = NoConfig
    signals = (Signal("x_copy", "m", "the measured position"),)
    needs = frozenset({"x"})
    step = _overrun_step

    @classmethod
    def provides(cls, config: Any, measured: frozenset[str]) -> frozenset[str]:
        return frozenset({"x"} | (measured & {"p_L"}))

    @classmethod
    def compile(cls, config: Any, ctx: EstimatorContext) -> NoParams:
        return NoParams(0.0)


@jit
def _nan_step(p: NoParams, state: np.ndarray, c: Channels, u: float, sig: np.ndarray) -> Estimate:
    return Estimate(c.x, np.nan, np.nan, c.p_L, 0.0)  # claims v, returns NaN for it


class NaNVelocity(Estimator):
    """Claims a velocity estimate and returns NaN for it."""

    name = "nan-velocity"
    Config = NoConfig
    needs = frozenset({"x"})
    step = _nan_step

    @classmethod
    def provides(cls, config: Any, measured: frozenset[str]) -> frozenset[str]:
        return frozenset({"x", "v"} | (measured & {"p_L"}))

    @classmethod
    def compile(cls, config: Any, ctx: EstimatorContext) -> NoParams:
        return NoParams(0.0)


def _documented(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Any:
    """The estimator of docs/architecture.md's recipe, as a user's module (not registered: named by path)."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text[text.index("### Add an estimator"):], re.S).group(1)  # type: ignore[union-attr]
    code = code.replace('@ESTIMATORS.register("alpha-beta")', "")  # another test registers it by name
    (tmp_path / "myobs_conf.py").write_text(code, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("myobs_conf", None)
    import myobs_conf  # type: ignore[import-not-found]

    return myobs_conf.AlphaBeta


@pytest.mark.parametrize("name", ESTIMATORS.names())
def test_every_builtin_estimator_conforms(name: str) -> None:
    est = ESTIMATORS.get(name, "controller.estimator.type")
    for seed in SEEDS:
        ec.check_estimator_protocol(est, seed=seed).raise_on_failure()
    design = ec._default_design()
    for profile in ("ideal", "rig", "position-only"):
        sensing = SensingConfig.from_config({"profile": profile})
        if est.needs <= sensing.measured:
            ctx = EstimatorContext(design=design, Ts=ec.TS, sensing=sensing.summary())
            ec.check_estimator_protocol(est, ctx=ctx).raise_on_failure()


def test_the_documented_estimator_passes_and_is_checked_once(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    good = _documented(tmp_path, monkeypatch)
    report = ec.check_estimator_protocol(good)
    assert report.passed, report.failures()
    assert set(report.checks) == {"compile", "signal names", "provides", "finite", "deterministic", "signals",
                                  "state size"}
    calls: list[type] = []
    real = ec.check_estimator_protocol

    def counting(est: type, *args: Any, **kwargs: Any) -> Any:
        calls.append(est)
        return real(est, *args, **kwargs)

    monkeypatch.setattr(ec, "check_estimator_protocol", counting)
    sets = ["sensing.profile=rig", "controller.estimator.type=myobs_conf:AlphaBeta", "controller.type=pid",
            "sim.t_end=0.05"]
    r1 = load_scenario("paper-nominal", sets).run()
    r2 = load_scenario("paper-nominal", sets).run()
    assert r1.ok and r2.ok
    assert np.array_equal(r1["u_cmd"], r2["u_cmd"])
    assert calls == [good]  # checked on the first compilation only
    sys.modules.pop("myobs_conf", None)


@pytest.mark.parametrize(("cls", "what"), [
    (SignalOverrun, r"signals: declares 1 signal\(s\) \['x_copy'\]: step writes beyond them"),
    (NaNVelocity, r"provides: claims to provide p_L, v, x but returns non-finite v at samples \[0, 1, 2, 3, 4\]"),
])
def test_a_broken_user_estimator_is_refused_in_one_line(cls: type, what: str) -> None:
    sets = ["sensing.profile=ideal", f"controller.estimator.type={__name__}:{cls.__name__}", "controller.type=pid",
            "sim.t_end=0.05"]
    for _ in range(2):  # a failed check is not cached: the next compilation refuses it again
        with pytest.raises(ec.ConformanceError) as err:
            load_scenario("paper-nominal", sets).run()
        msg = str(err.value)
        assert "\n" not in msg
        assert msg.startswith(f"estimator {cls.name} does not conform: "), msg
        assert re.search(what, msg), msg
    assert cls not in ec._CHECKED


def test_the_report_names_each_broken_property() -> None:
    bad = ec.check_estimator_protocol(SignalOverrun)
    assert not bad.passed
    assert [f.split(":")[0] for f in bad.failures()] == ["signals"]
    nan = ec.check_estimator_protocol(NaNVelocity)
    assert [f.split(":")[0] for f in nan.failures()] == ["provides"]
    assert not ec.check_estimator_protocol(int).passed  # not an Estimator at all


def test_the_random_channels_are_finite_and_in_range() -> None:
    rng = np.random.default_rng(0)
    chans = ec.random_channels(rng, 50)
    arr = np.array([tuple(c) for c in chans])
    assert np.all(np.isfinite(arr))
    assert np.array_equal(arr[:, 0], np.arange(50.0)) and np.allclose(arr[:, 1], np.arange(50) * ec.TS)
    assert np.all(np.abs(arr[:, 2]) <= ec.X_RANGE) and np.all((arr[:, 6:] >= 0.0) & (arr[:, 6:] <= ec.P_RANGE))
    ctx = ec.random_context(rng)
    assert ctx.sensing.measured == frozenset(ec.CHANNELS)
    for c, s in ctx.sensing.std.items():
        assert ec.TYPICAL_STD[c] / 10.0 <= s <= ec.TYPICAL_STD[c] * 10.0
