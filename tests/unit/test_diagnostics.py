"""Tests of ehservo.analysis.diagnostics: each diagnostic fires on a signal made to show it, none on a clean run.

Results are built directly from numpy signals. The clean run is paper-like: the quintic
move 0 → 50 mm and back, tracked with a small lagging error that decays exponentially
at rest, well inside every limit.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehservo.analysis import diagnostics as D
from ehservo.analysis.context import OperatingLimits, RunContext
from ehservo.analysis.diagnostics import Diagnostic, diagnose, diagnostic_columns, worst_severity
from ehservo.sim.result import Result, to_jsonable

CTX = RunContext(OperatingLimits(-0.1, 0.1, 10.0, 5e-4, 0.0417), 3.5, 0.0, 1e-3)
DT = 1e-3  # s
T_END = 2.5  # s
STROKE = 0.05  # m
LC_FREQ_RTOL = 0.05  # the limit-cycle frequency must be within 5 %


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def make_result(t: np.ndarray, **signals: np.ndarray) -> Result:
    """A completed Result of the given signals (each the length of ``t``)."""
    sig = {"t": np.asarray(t, float), **{k: np.asarray(v, float) for k, v in signals.items()}}
    assert all(v.shape == sig["t"].shape for v in sig.values())
    return Result(signals=sig, units={k: "-" for k in sig}, meta={"status": "completed"})


def grid(t_end: float = T_END) -> np.ndarray:
    return np.arange(round(t_end / DT) + 1) * DT


def quintic(t: np.ndarray, moves: list[tuple[float, float, float, float]]) -> tuple[np.ndarray, ...]:
    """Rest-to-rest quintic moves (start [s], duration [s], from [m], to [m]): x_ref, v_ref, a_ref."""
    x = np.full_like(t, moves[0][2])
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for t0, T, x0, x1 in moves:
        s = np.clip((t - t0) / T, 0.0, 1.0)
        d = x1 - x0
        after = t >= t0
        x[after] = (x0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5))[after]
        v += d / T * (30 * s**2 - 60 * s**3 + 30 * s**4)
        a += d / T**2 * (60 * s - 180 * s**2 + 120 * s**3)
    return x, v, a


PAPER_MOVES = [(0.0, 0.5, 0.0, STROKE), (1.5, 0.5, STROKE, 0.0)]


def clean_signals(t: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Signals of a clean paper-like run: lagging error (τ = 20 ms), u from a velocity gain, valve = k_v·u."""
    t = grid() if t is None else t
    x_ref, v_ref, a_ref = quintic(t, PAPER_MOVES)
    e1 = np.zeros_like(t)
    for k in range(1, t.size):  # first-order lag of −1 ms·v_ref: ≤ 0.1 mm in moves, decays at rest
        e1[k] = e1[k - 1] + DT / 0.02 * (-1e-3 * v_ref[k] - e1[k - 1])
    de1 = np.gradient(e1, t)
    u = 4.46 * (v_ref + de1) + 800.0 * e1  # V: the no-load velocity gain, well below u_max
    x_v = 5e-5 * u
    S = 90.0**2 * e1 + 2 * 90.0 * de1 + np.gradient(de1, t)
    return {"t": t, "x_ref": x_ref, "v_ref": v_ref, "a_ref": a_ref, "x": x_ref + e1, "u": u, "u_cmd": u,
            "x_v": x_v, "v_v": np.gradient(x_v, t), "S": S, "F_ext": np.zeros_like(t)}


def run(**changes: np.ndarray) -> Result:
    """The clean run with some signals replaced."""
    sig = {**clean_signals(), **changes}
    t = sig.pop("t")
    return make_result(t, **sig)


def codes(diags: list[Diagnostic]) -> list[str]:
    return [d.code for d in diags]


def only(diags: list[Diagnostic], code: str) -> Diagnostic:
    [d] = [d for d in diags if d.code == code]
    return d


# --------------------------------------------------------------------------------------
# a clean run says nothing
# --------------------------------------------------------------------------------------
def test_clean_paper_like_run_has_no_diagnostic() -> None:
    sig = clean_signals()
    # the clean run is what it claims to be: inside every limit, inside the layer
    assert np.max(np.abs(sig["u"])) < 1.0 and np.max(np.abs(sig["S"])) < 3.5
    assert np.max(np.abs(sig["x_v"])) < 0.1 * CTX.limits.xv_max
    assert np.max(np.abs(sig["v_v"])) < 0.5 * CTX.limits.xv_rate_max
    r = run()
    assert diagnose(r, CTX) == []
    assert worst_severity(diagnose(r, CTX)) is None
    assert all(math.isnan(v) for v in diagnostic_columns(diagnose(r, CTX)).values())


def test_clean_run_with_a_constant_or_decaying_error_at_rest_has_no_limit_cycle() -> None:
    sig = clean_signals()
    t = sig["t"]
    constant = sig["x_ref"] + 50e-6  # 50 µm offset everywhere: a steady-state error, not a cycle
    decaying = sig["x_ref"] + 2e-3 * np.exp(-t / 0.3)  # 2 mm decaying smoothly
    for x in (constant, decaying):
        assert "limit_cycle" not in codes(diagnose(run(x=x), CTX))


# --------------------------------------------------------------------------------------
# each diagnostic fires on a signal made to show it
# --------------------------------------------------------------------------------------
def test_end_stop_contact() -> None:
    sig = clean_signals()
    t = sig["t"]
    x = sig["x"].copy()
    x[(t >= 0.8) & (t < 0.85)] = 0.1003  # 50 samples 0.3 mm into the upper stop
    x[(t >= 2.2) & (t < 2.21)] = -0.1001  # 10 samples into the lower one
    d = only(diagnose(run(x=x), CTX), "end_stop")
    assert d.severity == D.WARNING
    assert d.t_first == pytest.approx(0.8)
    assert d.value == pytest.approx(60 * DT) and d.unit == "s"
    assert "upper" in d.message and "lower" in d.message and "0.3 mm" in d.message
    assert diagnostic_columns([d])["end_stop_time"] == d.value
    # exactly at the stop is not beyond it
    x_at = sig["x"].copy()
    x_at[t > 1.0] = 0.1
    assert "end_stop" not in codes(diagnose(run(x=x_at), CTX))


def test_input_saturation_above_the_reported_fraction() -> None:
    sig = clean_signals()
    t = sig["t"]
    u_cmd = sig["u_cmd"].copy()
    u_cmd[(t >= 0.1) & (t < 0.35)] = 14.0  # 250 of 2501 samples
    d = only(diagnose(run(u_cmd=u_cmd, u=np.clip(u_cmd, -10, 10)), CTX), "saturation")
    assert d.value == pytest.approx(250 / t.size) and d.unit == "-"
    assert d.t_first == pytest.approx(0.1) and d.severity == D.WARNING
    assert "10 %" in d.message  # 250/2501 = 9.996 % → "10 %"
    # a few saturated samples (below SAT_REPORT_FRACTION) are not reported
    few = sig["u_cmd"].copy()
    few[100:110] = 12.0
    assert 10 / t.size < D.SAT_REPORT_FRACTION
    assert "saturation" not in codes(diagnose(run(u_cmd=few, u=np.clip(few, -10, 10)), CTX))
    # without u_cmd, u at ±u_max says the same
    sig_no_cmd = {k: v for k, v in clean_signals().items() if k != "u_cmd"}
    tt = sig_no_cmd.pop("t")
    sig_no_cmd["u"] = np.clip(u_cmd, -10, 10)
    assert "saturation" in codes(diagnose(make_result(tt, **sig_no_cmd), CTX))


def test_spool_travel_limit_within_its_tolerance() -> None:
    sig = clean_signals()
    t = sig["t"]
    lim = CTX.limits.xv_max
    for level, fires in ((1.0, True), (1 - D.VALVE_RTOL / 2, True), (1 - 2 * D.VALVE_RTOL, False)):
        x_v = sig["x_v"].copy()
        x_v[(t >= 0.2) & (t < 0.23)] = -level * lim
        diags = diagnose(run(x_v=x_v), CTX)
        assert ("valve_travel" in codes(diags)) is fires, level
        if fires:
            d = only(diags, "valve_travel")
            assert d.value == pytest.approx(30 * DT) and d.t_first == pytest.approx(0.2)
            assert d.severity == D.WARNING and "0.5 mm" in d.message


def test_spool_rate_limit() -> None:
    sig = clean_signals()
    t = sig["t"]
    v_v = sig["v_v"].copy()
    v_v[(t >= 1.5) & (t < 1.51)] = CTX.limits.xv_rate_max
    d = only(diagnose(run(v_v=v_v), CTX), "valve_rate")
    assert d.severity == D.INFO and d.value == pytest.approx(10 * DT) and d.t_first == pytest.approx(1.5)
    assert diagnostic_columns([d])["valve_rate_time"] == d.value


def test_outside_the_boundary_layer() -> None:
    sig = clean_signals()
    t = sig["t"]
    S = sig["S"].copy()
    S[(t >= 0.3) & (t < 0.32)] = 2.0 * 3.5  # 20 samples at 2 φ
    d = only(diagnose(run(S=S), CTX), "outside_layer")
    assert d.severity == D.WARNING  # no disturbance: the layer should have held
    assert d.t_first == pytest.approx(0.3) and d.value == pytest.approx(20 * DT)
    assert d.detail("max_abs_S_over_phi") == pytest.approx(2.0)
    assert "2 φ" in d.message
    # no boundary layer (not an SMC law): nothing to say
    assert "outside_layer" not in codes(diagnose(run(S=S), dataclasses.replace(CTX, boundary_layer=None)))


def test_outside_the_layer_after_a_disturbance_is_info() -> None:
    sig = clean_signals()
    t = sig["t"]
    F = np.where(t >= 0.7 - DT / 2, 1000.0, 0.0)
    S = sig["S"].copy()
    S[(t >= 0.7 - DT / 2) & (t < 0.8)] = 40.0
    d = only(diagnose(run(S=S, F_ext=F), CTX), "outside_layer")
    assert d.severity == D.INFO and "disturbance" in d.message


def test_limit_cycle_frequency_and_amplitude() -> None:
    """A 105 Hz, 20 µm sine in the rest window [0.5, 1.5] s (a 60 Hz valve's limit cycle, design notes §5.3)."""
    sig = clean_signals()
    t = sig["t"]
    f, A = 105.0, 20e-6
    rest = (t >= 0.5) & (t <= 1.5)
    x = sig["x"] + np.where(rest, A * np.sin(2 * np.pi * f * (t - 0.5)), 0.0)
    d = only(diagnose(run(x=x), CTX), "limit_cycle")
    assert d.detail("freq") == pytest.approx(f, rel=LC_FREQ_RTOL)
    assert d.value == pytest.approx(A, rel=0.05) and d.unit == "m"
    assert d.severity == D.WARNING
    assert d.t_first == pytest.approx(1.0)  # the last half of the rest window
    assert "105 Hz" in d.message and "20 µm" in d.message
    assert diagnostic_columns([d])["limit_cycle_freq"] == pytest.approx(f, rel=LC_FREQ_RTOL)


def test_limit_cycle_in_u_alone() -> None:
    """Discrete chattering: u alternates sign every sample (500 Hz at T_s = 1 ms), e1 stays clean."""
    sig = clean_signals()
    t = sig["t"]
    rest2 = t >= 2.0
    u = sig["u"] + np.where(rest2, 0.05 * (-1.0) ** np.arange(t.size), 0.0)
    d = only(diagnose(run(u=u, u_cmd=u), CTX), "limit_cycle")
    assert d.unit == "V" and d.value == pytest.approx(0.05, rel=0.05)
    assert d.detail("freq") == pytest.approx(500.0, rel=LC_FREQ_RTOL)


def test_limit_cycle_below_the_thresholds_or_decaying_is_not_reported() -> None:
    sig = clean_signals()
    t = sig["t"]
    rest = (t >= 0.5) & (t <= 1.5)
    tiny = sig["x"] + np.where(rest, 0.5 * D.LC_E1_AMPLITUDE * np.sin(2 * np.pi * 105 * t), 0.0)
    ringing = sig["x"] + np.where(rest, 50e-6 * np.exp(-(t - 0.5) / 0.1) * np.sin(2 * np.pi * 105 * t), 0.0)
    for x in (tiny, ringing):
        assert "limit_cycle" not in codes(diagnose(run(x=x), CTX))


def test_limit_cycle_ignores_noise() -> None:
    sig = clean_signals()
    t = sig["t"]
    rng = np.random.default_rng(1)
    x = sig["x"] + 20e-6 * rng.standard_normal(t.size)  # white noise well above the amplitude threshold
    assert "limit_cycle" not in codes(diagnose(run(x=x), CTX))


def test_reference_not_starting_at_the_initial_state() -> None:
    sig = clean_signals()
    d = only(diagnose(run(x_ref=sig["x_ref"] + 1e-3, x=sig["x"] + 1e-3), CTX), "reference_start")
    assert d.value == pytest.approx(1e-3) and d.unit == "m" and d.t_first == 0.0 and "1 mm" in d.message
    v_ref = sig["v_ref"].copy()
    v_ref[0] = 0.01
    d = only(diagnose(run(v_ref=v_ref), CTX), "reference_start")
    assert "v_ref(0)" in d.message and d.value == 0.0
    a_ref = sig["a_ref"].copy()
    a_ref[0] = -2.0
    assert "a_ref(0)" in only(diagnose(run(a_ref=a_ref), CTX), "reference_start").message
    # the same reference with the plant starting there is fine
    moved = dataclasses.replace(CTX, x0=1e-3)
    assert "reference_start" not in codes(diagnose(run(x_ref=sig["x_ref"] + 1e-3, x=sig["x"] + 1e-3), moved))


def test_reference_outside_the_stroke() -> None:
    sig = clean_signals()
    t = sig["t"]
    x_ref, v_ref, a_ref = quintic(t, [(0.0, 0.5, 0.0, 0.12)])
    diags = diagnose(run(x_ref=x_ref, v_ref=v_ref, a_ref=a_ref, x=x_ref), CTX)
    d = only(diags, "reference_stroke")
    assert d.value == pytest.approx(0.02) and d.severity == D.WARNING
    assert 0.0 < d.t_first < 0.5
    assert "end_stop" in codes(diags)  # x follows it into the stop


def test_a_diverged_run_with_non_finite_signals_does_not_raise() -> None:
    sig = clean_signals()
    bad = {k: v.copy() for k, v in sig.items() if k != "t"}
    for k in ("x", "u", "u_cmd", "S", "x_v", "v_v"):
        bad[k][-3:] = [np.inf, -np.inf, np.nan]
    r = Result(signals={"t": sig["t"], **bad}, units={}, meta={"status": "diverged"})
    assert "end_stop" in codes(diagnose(r, CTX))  # x = ±inf is beyond the stops
    from ehservo.analysis.metrics import scalar_metrics
    from ehservo.analysis.report import summary

    scalar_metrics(r, CTX)
    json.dumps(to_jsonable(summary(r, CTX)))


# --------------------------------------------------------------------------------------
# the record, severities, columns
# --------------------------------------------------------------------------------------
def test_worst_severity() -> None:
    info = Diagnostic("valve_rate", D.INFO, "m")
    warn = Diagnostic("end_stop", D.WARNING, "m")
    assert worst_severity([]) is None
    assert worst_severity([info]) == "info"
    assert worst_severity([info, warn, info]) == "warning"


def test_to_dict_is_json_ready() -> None:
    d = Diagnostic("limit_cycle", D.WARNING, "msg", 1.0, 2e-5, "m", (("freq", 105.0),))
    out = d.to_dict()
    assert out == {"code": "limit_cycle", "severity": "warning", "message": "msg", "t_first": 1.0, "value": 2e-5,
                   "unit": "m", "details": {"freq": 105.0}}
    json.dumps(to_jsonable(Diagnostic("x", D.INFO, "m").to_dict()), allow_nan=False)  # NaN → null
    hash(d)  # frozen and hashable


def test_columns_one_per_code() -> None:
    names = [c[0] for c in D.DIAGNOSTIC_COLUMNS]
    assert len(names) == len(set(names)) == len(D.CODES)
    for name, unit, doc in D.DIAGNOSTIC_COLUMNS:
        assert name and unit and doc
    assert set(diagnostic_columns([])) == set(names)


def test_every_code_can_fire_and_has_a_column() -> None:
    sig = clean_signals()
    t = sig["t"]
    x_ref, v_ref, a_ref = quintic(t, [(0.0, 0.5, 1e-3, 0.12)])
    # one rest window [0.5, 2.5] s: the chattering must fill its last half to be sustained
    u = np.where(t < 0.3, 14.0, 0.0) + np.where(t >= 1.0, 0.05 * (-1.0) ** np.arange(t.size), 0.0)
    S = np.where(t < 0.1, 10.0, 0.0)
    x_v = np.where(t < 0.3, 6e-4, 0.0)
    v_v = np.where(t < 0.3, 0.05, 0.0)
    diags = diagnose(run(x_ref=x_ref, v_ref=v_ref, a_ref=a_ref, x=x_ref, u=np.clip(u, -10, 10), u_cmd=u, S=S,
                         x_v=x_v, v_v=v_v), CTX)
    assert codes(diags) == list(D.CODES)
    cols = diagnostic_columns(diags)
    assert all(not math.isnan(v) for v in cols.values())


# --------------------------------------------------------------------------------------
# properties
# --------------------------------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(amp=st.floats(1e-6, 1e-2), tau=st.floats(1e-3, 10.0), sign=st.sampled_from([-1.0, 1.0]))
def test_a_smoothly_decaying_error_is_never_a_limit_cycle(amp: float, tau: float, sign: float) -> None:
    sig = clean_signals()
    t = sig["t"]
    x = sig["x_ref"] + sign * amp * np.exp(-t / tau)
    assert "limit_cycle" not in codes(diagnose(run(x=x), CTX))


@settings(max_examples=50, deadline=None)
@given(f=st.floats(20.0, 450.0), amp=st.floats(2e-6, 1e-3), phase=st.floats(0.0, 2 * np.pi))
def test_a_sustained_sine_at_rest_is_found_at_its_frequency(f: float, amp: float, phase: float) -> None:
    sig = clean_signals()
    t = sig["t"]
    rest = (t >= 0.5) & (t <= 1.5)
    x = sig["x"] + np.where(rest, amp * np.sin(2 * np.pi * f * t + phase), 0.0)
    d = only(diagnose(run(x=x), CTX), "limit_cycle")
    assert d.detail("freq") == pytest.approx(f, rel=LC_FREQ_RTOL)
    assert d.value == pytest.approx(amp, rel=0.1)


# --------------------------------------------------------------------------------------
# one real run
# --------------------------------------------------------------------------------------
def _load_scenario():  # type: ignore[no-untyped-def]
    from ehservo.scenario import load_scenario

    return load_scenario


def test_real_paper_disturbance_run() -> None:
    # REAL RUN: the disturbance pushes the state out of the layer after the onset, nothing else happens
    r = _load_scenario()("paper-disturbance").run()
    diags = diagnose(r, CTX)
    assert codes(diags) == ["outside_layer"]
    assert diags[0].severity == D.INFO
    json.dumps(to_jsonable([d.to_dict() for d in diags]), allow_nan=False)
