"""The measurement chain ([sensing]): profiles, counts, converters, seeded noise, transducer dynamics, delay.

The ideal profile must leave every result unchanged (bit for bit: the paper tests pin the
numbers); a rig profile must do exactly what its data say, checked here channel by channel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from ehservo.config.files import loads_toml
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario, load_scenario
from ehservo.sensing.chain import (
    ACC,
    POS,
    STARTED,
    SensingConfig,
    compile_chain,
    count,
    initial_chain_state,
    profile_names,
    profile_sources,
    transduce,
)

SHORT = ["sim.t_end=0.6"]


def test_shipped_profiles_and_their_sources() -> None:
    assert {"ideal", "rig", "position-only"} <= set(profile_names())
    rig = SensingConfig.from_config({"profile": "rig"})
    assert rig.measured == frozenset({"x", "p_L", "p_A", "p_B"}) and rig.delay == 1 and rig.dac.bits == 16
    assert SensingConfig.from_config({"profile": "position-only"}).measured == frozenset({"x"})
    assert SensingConfig.from_config({}).measured == frozenset({"x", "v", "a", "p_L"})
    for name in ("rig", "position-only"):
        src = profile_sources(name)
        assert "position" in src and "dac" in src and all(len(v) > 20 for v in src.values())


def test_profile_round_trips_through_resolved_config_and_set() -> None:
    sc = load_scenario("paper-nominal", ["sensing.profile=rig", "sensing.position.resolution=2e-6",
                                         "controller.estimator.type=levant", "sensing.seed=5"])
    assert sc.sensing.position.resolution == 2e-6 and sc.sensing.pressure.mode == "chambers"
    assert sc.sensing.seed == 5
    again = Scenario.from_table(sc.resolved_config())
    assert again.sensing == sc.sensing
    assert again.controller.estimator.to_config() == sc.controller.estimator.to_config()
    # as a scenario file's table
    text = """
[sensing]
profile = "position-only"
delay = 0
[sensing.position]
noise_std = 1e-6
"""
    s2 = SensingConfig.from_config(loads_toml(text, "<t>", "scenario")["sensing"])
    assert s2.delay == 0 and s2.position.noise_std == 1e-6 and s2.position.resolution == 1e-6


@pytest.mark.parametrize("sets,match", [
    (["sensing.position.resolutoin=1e-6"], r"sensing\.position\.resolutoin: unknown key.*resolution"),
    (["sensing.delay=2"], r"sensing\.delay: must be an integer in \[0, 1\]"),
    (["sensing.profile=lab"], r"sensing\.profile: unknown profile 'lab'; shipped: ideal, position-only, rig"),
    (["sensing.pressure.mode=both"], r"sensing\.pressure\.mode: must be one of 'none', 'load', 'chambers'"),
    (["sensing.position.bits=12"], r"sensing\.position\.bits: an ADC needs a full-scale range"),
    (["sensing.position.noise_std=-1"], r"sensing\.position\.noise_std: must be a finite number in \[0, inf\)"),
    (["sensing.pressure.f_c=1e5"], r"sensing\.pressure\.f_c: must be <= 7957\.75 Hz at controller\.Ts = 0\.001"),
    (["controller.sensor.acceleration=pressure"], r"controller\.sensor: this table was split.*controller\.estimator"),
    (["sensing.profile=rig"], r"controller\.estimator\.type: law 'smc' needs velocity \(v\), acceleration \(a\), "
                              r"which estimator 'direct' does not provide with sensing profile 'rig'.*kalman"),
    (["sensing.profile=position-only", "controller.estimator.type=pressure"],
     r"controller\.estimator\.type: estimator 'pressure' reads velocity \(v\), load pressure \(p_L\)"),
])
def test_bad_sensing_is_one_line_naming_the_key(sets: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        load_scenario("paper-nominal", sets)
    assert "\n" not in str(info.value)


def test_count_rounds_to_the_nearest_count() -> None:
    assert count(1.23e-6, 1e-6) == pytest.approx(1e-6)
    assert count(-1.6e-6, 1e-6) == pytest.approx(-2e-6)
    assert count(0.123456, 0.0) == 0.123456


def _chain(table: dict, n: int = 4000, Ts: float = 1e-3) -> tuple:  # type: ignore[type-arg]
    cfg = SensingConfig.from_config(table)
    return compile_chain(cfg, Ts, n, ("x", "v", "a", "p_L"), 1.034e7, 1.0), initial_chain_state()


def test_noise_is_seeded_per_channel_and_has_its_std() -> None:
    table = {"profile": "rig", "seed": 3, "pressure": {"noise_std": 8e3}}
    a, _ = _chain(table)
    b, _ = _chain(table)
    np.testing.assert_array_equal(a.noise, b.noise)
    c, _ = _chain({**table, "seed": 4})
    assert not np.array_equal(a.noise[:, POS], c.noise[:, POS])
    assert np.std(a.noise[:, POS]) == pytest.approx(5e-7, rel=0.05)
    assert np.std(a.noise[:, 3]) == pytest.approx(8e3, rel=0.05)
    # independent streams: p_A and p_B noise uncorrelated
    assert abs(np.corrcoef(a.noise[:, 3], a.noise[:, 4])[0, 1]) < 0.05
    # the position stream is 0.2's (a seed means the same noise as before)
    np.testing.assert_array_equal(a.noise[:, POS], np.random.default_rng(3).normal(0.0, 5e-7, 4000))


def test_rig_readings_are_on_the_converter_grids() -> None:
    sc = load_scenario("paper-disturbance", ["sensing.profile=rig", "controller.estimator.type=levant",
                                             "sim.t_end=1.0"])
    r = sc.run()
    xm = r["x_meas"]
    np.testing.assert_allclose(xm / 1e-6, np.round(xm / 1e-6), atol=1e-6)
    u = r["u"]
    step = 20.0 / 2**16
    np.testing.assert_allclose((u + 10.0) / step, np.round((u + 10.0) / step), atol=1e-6)


def test_one_sample_delay_applies_each_command_one_sample_later() -> None:
    base = ["sensing.profile=position-only", "controller.type=pid", "sensing.dac.bits=0",
            "sensing.position.noise_std=0", *SHORT]
    r0 = load_scenario("paper-nominal", [*base, "sensing.delay=0"]).run()
    r1 = load_scenario("paper-nominal", [*base, "sensing.delay=1"]).run()
    ucmd, u = r1["u_cmd"], r1["u"]  # logged once per sample
    np.testing.assert_array_equal(u[1:], np.clip(ucmd[:-1], -10, 10))
    assert u[0] == 0.0
    np.testing.assert_array_equal(r0["u"], np.clip(r0["u_cmd"], -10, 10))
    assert not np.array_equal(r0["x"], r1["x"])


def test_ideal_profile_is_the_default_bit_for_bit() -> None:
    a = load_scenario("paper-nominal", SHORT).run()
    b = load_scenario("paper-nominal", [*SHORT, "sensing.profile=ideal", "controller.estimator.type=direct"]).run()
    for name in ("x", "u", "p_L", "e1", "S"):
        np.testing.assert_array_equal(a[name], b[name])
    np.testing.assert_array_equal(a["x_meas"], a["x"])


@pytest.mark.parametrize("order", [1, 2])
def test_transducer_dynamics_match_the_continuous_filter(order: int) -> None:
    """The FOH-exact discrete filter equals the continuous lag/Butterworth on a smooth input."""
    Ts, f_c, n = 1e-3, 200.0, 400
    cp, cs = _chain({"acceleration": {"present": True, "f_c": f_c, "order": order}}, n=n, Ts=Ts)
    t = np.arange(n) * Ts
    w = np.sin(2 * math.pi * 7.0 * t) + 0.3 * t
    out = np.empty(n)
    for k in range(n):
        out[k] = transduce(float(w[k]), ACC, cp, cs, k)
        cs[STARTED] = 1.0  # what acquire() does after a sample
    wc = 2 * math.pi * f_c
    if order == 1:
        sys = scipy.signal.lti([wc], [1.0, wc])
    else:
        sys = scipy.signal.lti([wc**2], [1.0, 2 * wc / math.sqrt(2.0), wc**2])
    tf = np.linspace(0.0, t[-1], 40 * (n - 1) + 1)
    _, y, _ = scipy.signal.lsim(sys, np.interp(tf, t, w), tf, X0=None)
    # the discrete filter starts at rest at w[0] (a transducer that has been on): compare after it settled
    ref = y[::40]  # both start at rest at w[0] = 0
    lag = np.max(np.abs(ref - w))  # what the filter does to this input: the check below is far tighter
    assert lag > 1e-3
    np.testing.assert_allclose(out, ref, atol=1e-5)


def test_pressure_chambers_measure_p_L_with_two_transducers() -> None:
    cp, cs = _chain({"profile": "rig", "pressure": {"noise_std": 0.0, "f_c": 0.0}})
    from ehservo.sensing.chain import acquire

    c = acquire(cp, cs, 0, (0.01, 0.0, 0.0, 2.0e6, 0.0))
    # p_A = (P_s + p_L)/2 + 16 kPa, p_B = (P_s - p_L)/2 - 16 kPa, each on a 244 Pa grid: p_L + 32 kPa
    assert c.x == pytest.approx(0.01, abs=1e-6)
    assert c.p_L == pytest.approx(2.0e6 + 3.2e4, abs=2 * 1.6e7 / 2**16)
    assert math.isnan(c.v) and math.isnan(c.a)


def test_under_sensing_keeps_a_fitting_estimator_and_picks_one_otherwise() -> None:
    sc = load_scenario("paper-nominal", ["controller.estimator.type=differentiator"])
    assert sc.under_sensing("rig").controller.estimator.name == "differentiator"
    plain = load_scenario("paper-nominal")
    assert plain.under_sensing("ideal").controller.estimator.name == "direct"
    rig = plain.under_sensing("rig")
    assert rig.sensing.profile == "rig" and rig.controller.estimator.name == "eso"
    assert plain.with_overrides({"controller.type": "pid"}).under_sensing("position-only").controller.estimator.name \
        == "direct"
    # the choice is data: the resolved configuration rebuilds the same scenario
    assert Scenario.from_table(rig.resolved_config()).controller.estimator.name == "eso"
