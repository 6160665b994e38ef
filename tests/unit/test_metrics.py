"""Tests of ehservo.analysis.metrics: every metric on closed-form signals, the reported fixes, properties.

Results are built directly from numpy signals (no simulation), so each expected value is
known in closed form. The fixes reported by users each have a test that the previous
``ehservo.metrics`` failed; the comment on each says what the old code returned.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehservo.analysis import metrics as M
from ehservo.analysis.context import OperatingLimits, RunContext
from ehservo.analysis.diagnostics import DIAGNOSTIC_COLUMNS
from ehservo.analysis.report import summary
from ehservo.sim.result import Result, to_jsonable

CTX = RunContext(OperatingLimits(-0.1, 0.1, 10.0, 5e-4, 0.0417), 3.5, 0.0, 1e-3)
DT = 1e-3  # s: one logged row per controller sample
T_END = 2.5  # s: the paper's runs
STROKE = 0.05  # m: the paper's 50 mm move
#: x = x_ref + e1 and back rounds e1 by the float spacing of positions up to 0.1 m (1.4e-17 m): tolerance [m]
FLOAT_X = 1e-15
UNITS = {
    "t": "s", "x_ref": "m", "v_ref": "m/s", "a_ref": "m/s^2", "x": "m", "v": "m/s", "u": "V", "u_cmd": "V",
    "x_v": "m", "v_v": "m/s", "S": "m/s^2", "F_ext": "N", "e1": "m",
}


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def make_result(t: np.ndarray, **signals: np.ndarray) -> Result:
    """A completed Result of the given signals (each the length of ``t``)."""
    sig = {"t": np.asarray(t, float), **{k: np.asarray(v, float) for k, v in signals.items()}}
    assert all(v.shape == sig["t"].shape for v in sig.values())
    return Result(signals=sig, units={k: UNITS.get(k, "-") for k in sig}, meta={"status": "completed"})


def grid(t_end: float = T_END, dt: float = DT) -> np.ndarray:
    """Sample times k·dt [s], k = 0 … t_end/dt."""
    return np.arange(round(t_end / dt) + 1) * dt


def engine_grid(t_end: float = T_END, h: float = 1e-4, n_sub: int = 10) -> np.ndarray:
    """Times as the engine logs them: integer ticks i = k·n_sub times h (so t[700] = 0.7000000000000001)."""
    return np.arange(round(t_end / (h * n_sub)) + 1) * n_sub * h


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


def paper_reference(t: np.ndarray) -> dict[str, np.ndarray]:
    x, v, a = quintic(t, PAPER_MOVES)
    return {"x_ref": x, "v_ref": v, "a_ref": a}


def with_error(t: np.ndarray, e1: np.ndarray, **extra: np.ndarray) -> Result:
    """The paper's reference tracked with error e1 [m] (x = x_ref + e1)."""
    ref = paper_reference(t)
    return make_result(t, **ref, x=ref["x_ref"] + e1, **extra)


# --------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------
EXPECTED = (
    "rms_e1", "max_abs_e1", "ss_mean_abs_e1", "ss_max_abs_e1", "overshoot", "max_abs_S", "max_abs_S_pre",
    "time_outside_layer", "recovery_time", "peak_abs_e1_dist", "u_total_variation", "chattering", "u_rms", "iae",
    "itae", "sat_fraction",
)


def test_registry_holds_every_metric_with_unit_and_doc() -> None:
    assert set(EXPECTED) <= set(M.METRICS)
    # the batch columns come first, in the batch's order
    assert tuple(M.METRICS)[: len(EXPECTED)] == EXPECTED
    for name, m in M.METRICS.items():
        assert m.name == name and m.unit and m.doc
    assert M.metric_columns()[0] == ("rms_e1", "m", M.METRICS["rms_e1"].doc)
    # no clash with the diagnostic columns of the same tables
    assert not {c[0] for c in DIAGNOSTIC_COLUMNS} & set(M.METRICS)


@pytest.fixture
def scratch_metric() -> Iterator[str]:
    name = "test_peak_u"
    yield name
    M.METRICS.discard(name)


def test_adding_a_metric_is_one_decorated_function(scratch_metric: str) -> None:
    @M.metric(scratch_metric, "V", "max |u|", applies=lambda r, ctx: "u" in r)
    def _peak(r: Result, ctx: RunContext) -> float:
        return float(np.max(np.abs(r["u"])))

    t = grid(0.1)
    assert M.scalar_metrics(make_result(t, u=-3.0 * np.ones_like(t)), CTX)[scratch_metric] == 3.0
    assert math.isnan(M.scalar_metrics(make_result(t), CTX)[scratch_metric])  # does not apply without u
    with pytest.raises(ValueError, match="already registered"):
        M.metric(scratch_metric, "V", "again")(_peak)


def test_metrics_that_do_not_apply_are_nan() -> None:
    t = grid()
    r = with_error(t, np.zeros_like(t))  # no S, no u, no F_ext
    m = M.scalar_metrics(r, CTX)
    assert set(m) == set(M.METRICS)
    for name in ("max_abs_S", "max_abs_S_pre", "time_outside_layer", "recovery_time", "peak_abs_e1_dist",
                 "u_total_variation", "chattering", "u_rms", "sat_fraction"):
        assert math.isnan(m[name]), name
    for name in ("rms_e1", "max_abs_e1", "ss_max_abs_e1", "overshoot", "iae", "itae"):
        assert m[name] == 0.0, name
    # time_outside_layer needs a boundary layer
    r_s = make_result(t, S=np.zeros_like(t))
    assert math.isnan(M.scalar_metrics(r_s, dataclasses.replace(CTX, boundary_layer=None))["time_outside_layer"])
    assert M.scalar_metrics(r_s, CTX)["time_outside_layer"] == 0.0
    # an empty run: everything NaN, nothing raises
    empty = make_result(np.zeros(0), x=np.zeros(0), x_ref=np.zeros(0))
    assert all(math.isnan(v) for v in M.scalar_metrics(empty, CTX).values())


def test_overshoot_is_nan_without_a_move() -> None:
    t = grid(1.0)
    zero = np.zeros_like(t)
    r = make_result(t, x_ref=zero + 0.01, v_ref=zero, a_ref=zero, x=zero + 0.01)
    assert math.isnan(M.scalar_metrics(r, CTX)["overshoot"])
    assert M.scalar_metrics(r, CTX)["ss_max_abs_e1"] == 0.0


# --------------------------------------------------------------------------------------
# closed-form values
# --------------------------------------------------------------------------------------
def test_rms_and_max_of_a_sine() -> None:
    A, f = 20e-6, 50.0  # m, Hz: 125 whole periods in 2.5 s, the grid hits every peak
    t = grid()[:-1]  # whole periods, without the repeated end point
    r = with_error(t, A * np.sin(2 * np.pi * f * t))
    m = M.scalar_metrics(r, CTX)
    assert m["rms_e1"] == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert m["max_abs_e1"] == pytest.approx(A, rel=1e-12)


def test_iae_itae_of_a_constant_error() -> None:
    c, t = 3e-6, grid()
    r = with_error(t, np.full_like(t, -c))
    m = M.scalar_metrics(r, CTX)
    assert m["iae"] == pytest.approx(c * T_END, rel=1e-12)
    assert m["itae"] == pytest.approx(c * T_END**2 / 2, rel=1e-12)  # the trapezoid is exact for t·c


def test_steady_state_is_the_worst_last_half_of_a_rest_window() -> None:
    t = grid()
    e1 = np.zeros_like(t)
    # rest windows [0.5, 1.5] and [2.0, 2.5] s; their last halves start at 1.0 and 2.25 s
    e1[(t > 0.6) & (t < 0.9)] = 1e-3  # first half: settling, not steady state
    e1[(t >= 1.0) & (t <= 1.5)] = 2e-6
    e1[t >= 2.3] = -5e-6
    r = with_error(t, e1)
    ss = M.steady_state_errors(r)
    assert [(w["t0"], w["t1"]) for w in ss] == [(0.5, 1.5), (2.0, 2.5)]
    # x = x_ref + e1 rounds to the float spacing near 50 mm (~7e-18 m): compare to 1e-15 m
    assert [w["max_abs_e1"] for w in ss] == pytest.approx([2e-6, 5e-6], rel=0, abs=FLOAT_X)
    assert M.scalar_metrics(r, CTX)["ss_max_abs_e1"] == pytest.approx(5e-6, rel=0, abs=FLOAT_X)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_overshoot_of_a_known_bump(direction: float) -> None:
    t = grid(1.5)
    x_ref, v_ref, a_ref = quintic(t, [(0.0, 0.5, 0.0, direction * STROKE)])
    B = 7e-6  # m
    bump = B * np.exp(-(((t - 0.6) / 0.02) ** 2))  # peaks at the sample t = 0.6 s, in the rest after the move
    beyond = make_result(t, x_ref=x_ref, v_ref=v_ref, a_ref=a_ref, x=x_ref + direction * bump)
    short = make_result(t, x_ref=x_ref, v_ref=v_ref, a_ref=a_ref, x=x_ref - direction * bump)
    [o] = M.overshoots(beyond)
    assert o["overshoot"] == pytest.approx(B, rel=0, abs=1e-15)
    assert o["overshoot_pct"] == pytest.approx(100 * B / STROKE, rel=1e-9)
    assert M.scalar_metrics(short, CTX)["overshoot"] == 0.0  # stopping short is no overshoot


def test_sliding_variable_metrics() -> None:
    t = grid()
    S = 1.0 * np.sin(2 * np.pi * t)  # |S| <= 1 < φ
    S[(t >= 0.2) & (t < 0.25)] = 5.0  # 50 samples outside before the onset
    S[t >= 1.0] = -40.0  # outside after the onset: counts in time_outside_layer, not in max_abs_S_pre
    F = np.where(t >= 1.0, 1000.0, 0.0)
    r = with_error(t, np.zeros_like(t), S=S, F_ext=F)
    m = M.scalar_metrics(r, CTX)
    assert m["max_abs_S"] == 40.0
    assert m["max_abs_S_pre"] == 5.0
    n_out = 50 + np.count_nonzero(t >= 1.0)
    assert m["time_outside_layer"] == pytest.approx(n_out * DT, rel=1e-12)
    assert M.sliding_surface_stats(r, 3.5) == {"max_abs_S": 40.0, "time_outside_layer": m["time_outside_layer"]}


def test_control_metrics_of_a_square_wave() -> None:
    t = grid(1.0)[:-1]  # 1000 samples over 0.999 s
    a, half = 0.5, 10  # V, samples per half period
    u = a * np.where((np.arange(t.size) // half) % 2 == 0, 1.0, -1.0)
    r = make_result(t, u=u, u_cmd=u)
    switches = t.size // half - 1
    m = M.scalar_metrics(r, CTX)
    assert m["u_total_variation"] == pytest.approx(2 * a * switches, rel=1e-12)
    assert m["chattering"] == pytest.approx(2 * a * switches / (t[-1] - t[0]), rel=1e-12)
    assert m["u_rms"] == pytest.approx(a, rel=1e-12)
    assert m["sat_fraction"] == 0.0
    assert M.control_stats(r) == {"u_min": -a, "u_max": a, "u_total_variation": m["u_total_variation"]}


def test_sat_fraction_counts_the_command_before_saturation() -> None:
    t = grid(1.0)[:-1]
    u_cmd = np.where(t < 0.1, 12.0, 1.0)  # 100 of 1000 samples beyond u_max
    u_cmd[500:520] = -10.0  # exactly at the limit counts too (|u_cmd| >= u_max)
    r = make_result(t, u=np.clip(u_cmd, -10, 10), u_cmd=u_cmd)
    assert M.scalar_metrics(r, CTX)["sat_fraction"] == pytest.approx(0.12, rel=1e-12)
    # without u_cmd the applied u (exactly ±u_max when saturated) says the same
    r_u = make_result(t, u=np.clip(u_cmd, -10, 10))
    assert M.scalar_metrics(r_u, CTX)["sat_fraction"] == pytest.approx(0.12, rel=1e-12)


def test_recovery_of_an_exponential_disturbance_response() -> None:
    t = grid()
    E, tau, i_d = 1e-3, 0.05, 700  # m, s, onset index (0.7 s)
    e1 = np.zeros_like(t)  # settled at 0: the pre-step level is the floor, 1 µm
    e1[i_d:] = E * np.exp(-(t[i_d:] - t[i_d]) / tau)
    r = with_error(t, e1, F_ext=np.where(np.arange(t.size) >= i_d, 1000.0, 0.0))
    rec = M.recovery_time(r)
    assert rec is not None
    assert rec["pre_step_level"] == M.RECOVERY_FLOOR
    # E·exp(−t/τ) = 1 µm at t = τ·ln(E/1 µm); the recovery is the first sample at or below it
    assert rec["recovery_time"] == pytest.approx(tau * math.log(E / M.RECOVERY_FLOOR), abs=DT)
    assert rec["peak_abs_e1"] == pytest.approx(E, rel=0, abs=FLOAT_X)
    assert rec["onset"] == t[i_d] and rec["onset_index"] == i_d
    assert rec["reason"] == M.REASON_RECOVERED and rec["recovered"] is True
    m = M.scalar_metrics(r, CTX)
    assert m["recovery_time"] == rec["recovery_time"]
    assert m["peak_abs_e1_dist"] == rec["peak_abs_e1"]
    assert M.disturbance_onset(r) == t[i_d]
    assert M.recovery_time(with_error(t, e1)) is None  # no F_ext: no disturbance


# --------------------------------------------------------------------------------------
# the reported fixes (each failed on the old ehservo.metrics)
# --------------------------------------------------------------------------------------
def test_fix_overshoot_of_perfect_tracking_is_zero() -> None:
    """Old: target = x_ref at the last moving sample, ~4 nm short of the end → 4 nm "overshoot"."""
    t = grid()
    r = with_error(t, np.zeros_like(t))
    os = M.overshoots(r)
    assert [o["overshoot"] for o in os] == [0.0, 0.0]  # old: [4.0e-9, 4.0e-9]
    assert [o["target"] for o in os] == [STROKE, 0.0]  # x_ref at the first rest sample after each move
    assert M.scalar_metrics(r, CTX)["overshoot"] == 0.0


def test_fix_overshoot_is_measured_against_the_target() -> None:
    """Old: a 1 µm bump after the move read as 1.004 µm."""
    t = grid()
    bump = 1e-6 * np.exp(-(((t - 0.6) / 0.02) ** 2))
    r = with_error(t, bump)
    assert M.overshoots(r)[0]["overshoot"] == pytest.approx(1e-6, rel=0, abs=1e-15)  # old: 1.004e-6


@pytest.mark.parametrize(("t", "i_d"), [(engine_grid(), 700), (grid(), 101), (grid(), 141)])
def test_fix_pre_step_window_is_the_n_samples_before_the_onset(t: np.ndarray, i_d: int) -> None:
    """Old: ``t >= t_d − 0.1`` dropped the first sample of the window on these grids (99 samples, not 100)."""
    n = round(M.PRE_STEP_WINDOW / DT)
    e1 = np.full_like(t, 1e-7)
    e1[i_d - n] = 5e-6  # the first sample of the window: 0.1 s before the onset
    e1[i_d - n - 1] = 9e-6  # just outside: must not count
    e1[i_d:] = 1e-6
    F = np.where(np.arange(t.size) >= i_d, 1000.0, 0.0)
    rec = M.recovery_time(with_error(t, e1, F_ext=F))
    assert rec is not None
    assert rec["pre_step_samples"] == n
    # old: 1e-6 (the floor): the spike fell outside its window
    assert rec["pre_step_level"] == pytest.approx(5e-6, rel=0, abs=FLOAT_X)
    assert rec["recovery_time"] == 0.0


def test_fix_never_recovered_is_inf_with_a_reason() -> None:
    t = grid()
    i_d = 700
    e1 = np.full_like(t, 1e-6)
    e1[i_d:] = np.linspace(1e-6, 5e-3, t.size - i_d)  # settled, then drifts away for good
    r = with_error(t, e1, F_ext=np.where(np.arange(t.size) >= i_d, 1000.0, 0.0))
    rec = M.recovery_time(r)
    assert rec is not None
    assert rec["recovery_time"] == math.inf
    assert rec["reason"] == M.REASON_NEVER and "never" in rec["reason"]  # old: no reason
    assert rec["settled"] is True and rec["recovered"] is False
    assert M.scalar_metrics(r, CTX)["recovery_time"] == math.inf


def test_fix_not_settled_before_the_onset_is_nan_not_zero() -> None:
    """Old: the pre-step error (1 mm, decaying) exceeded everything after the onset → recovery_time 0 s."""
    t = grid()
    i_d = 700
    e1 = 1e-3 * np.exp(-(t - 0.5).clip(0) / 0.5)  # still 0.8 mm at the onset, 0.5 mm later: never recovers
    r = with_error(t, e1, F_ext=np.where(np.arange(t.size) >= i_d, 1000.0, 0.0))
    rec = M.recovery_time(r)
    assert rec is not None
    assert math.isnan(rec["recovery_time"])  # old: 0.0
    assert rec["reason"] == "not settled before the onset"
    assert rec["settled"] is False and rec["recovered"] is False
    assert rec["time_below_level"] == 0.0  # what the old code reported, kept apart
    # the settle limit is a parameter: with a looser one the same run "recovers" at once
    loose = M.recovery_time(r, settle_limit=2e-3)
    assert loose is not None and loose["recovery_time"] == 0.0 and loose["settled"] is True


def test_fix_zero_only_if_settled_and_never_exceeded() -> None:
    t = grid()
    i_d = 700
    e1 = np.full_like(t, 2e-6)
    e1[i_d:] = 1.5e-6
    rec = M.recovery_time(with_error(t, e1, F_ext=np.where(np.arange(t.size) >= i_d, 1.0, 0.0)))
    assert rec is not None
    assert rec["recovery_time"] == 0.0 and rec["settled"] is True and rec["reason"] == M.REASON_SETTLED_NO_EXCURSION


def test_settle_limit_is_the_claim_threshold() -> None:
    assert M.SS_LIMIT == 0.13e-3 / 4.0
    t = grid()
    i_d = 700
    for pre, settled in ((M.SS_LIMIT * 0.99, True), (M.SS_LIMIT * 1.01, False)):
        e1 = np.full_like(t, pre)
        rec = M.recovery_time(with_error(t, e1, F_ext=np.where(np.arange(t.size) >= i_d, 1.0, 0.0)))
        assert rec is not None and rec["settled"] is settled


def test_settle_limit_agrees_with_the_claims_module() -> None:
    claims = pytest.importorskip("ehservo.analysis.claims")
    assert claims.SS_LIMIT == M.SS_LIMIT  # one threshold: the claims and the recovery metric must not drift apart


def test_fix_flags_are_booleans() -> None:
    t = grid()
    i_d = 700
    e1 = np.full_like(t, 1e-6)
    r = with_error(t, e1, S=np.zeros_like(t), u=np.zeros_like(t),
                   F_ext=np.where(np.arange(t.size) >= i_d, 1.0, 0.0))
    s = summary(r, CTX)
    assert type(s["sliding"]["in_layer"]) is bool and s["sliding"]["in_layer"] is True
    for key in ("settled", "recovered"):
        assert type(s["disturbance"][key]) is bool


# --------------------------------------------------------------------------------------
# windows and time grids
# --------------------------------------------------------------------------------------
def test_rest_windows_and_moves_of_the_paper_reference() -> None:
    for t in (grid(), engine_grid()):
        r = with_error(t, np.zeros_like(t))
        assert [(round(w.t0, 9), round(w.t1, 9)) for w in M.rest_windows(r)] == [(0.5, 1.5), (2.0, 2.5)]
        assert [(round(w.t0, 9), round(w.t1, 9)) for w in M.moves(r)] == [(0.001, 0.499), (1.501, 1.999)]


def test_rest_window_of_exactly_the_minimum_duration_is_kept() -> None:
    t = engine_grid(0.2)
    zero = np.zeros_like(t)
    v = np.where((t > 0.0305) & (t < 0.1), 1e-3, 0.0)  # rests [0, 0.03] (31 samples) and [0.1, 0.2]
    r = make_result(t, x=zero, x_ref=zero, v_ref=v, a_ref=zero)
    assert [round(w.t1 - w.t0, 9) for w in M.rest_windows(r, min_duration=0.03)] == [0.03, 0.1]
    assert [round(w.t1 - w.t0, 9) for w in M.rest_windows(r, min_duration=0.031)] == [0.1]


def test_sample_step_is_robust_to_rounding() -> None:
    t = engine_grid()
    assert M.sample_step(t) == pytest.approx(1e-3, rel=1e-12)
    assert M.sample_step(np.array([0.0])) == 0.0
    assert M.sample_step(np.round(t, 10)) == pytest.approx(1e-3, rel=1e-12)  # as read back from a CSV


# --------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------
def paper_run(disturbed: bool) -> Result:
    """A paper-like run: the quintic moves tracked with a lagging, exponentially decaying error."""
    t = grid()
    ref = paper_reference(t)
    e1 = np.zeros_like(t)
    for k in range(1, t.size):  # first-order lag (τ = 20 ms) of −1 ms·v_ref
        e1[k] = e1[k - 1] + DT / 0.02 * (-1e-3 * ref["v_ref"][k] - e1[k - 1])
    F = np.zeros_like(t)
    if disturbed:
        i_d = 700
        F[i_d:] = 1000.0
        e1[i_d:] += 3e-4 * (np.exp(-(t[i_d:] - t[i_d]) / 0.04) - np.exp(-(t[i_d:] - t[i_d]) / 0.01))
    u = 4.46 * (ref["v_ref"] + np.gradient(e1, t)) + 800.0 * e1
    S = 90.0**2 * e1 + 2 * 90.0 * np.gradient(e1, t) + np.gradient(np.gradient(e1, t), t)
    x_v = 5e-5 * u
    return make_result(t, **ref, x=ref["x_ref"] + e1, u=u, u_cmd=u, x_v=x_v, v_v=np.gradient(x_v, t), S=S,
                       F_ext=F)


def test_the_report_names_each_number_once_with_its_unit() -> None:
    """Issue 22: run.json had metrics.rms_e1 and metrics.metrics.rms_e1, no units, times with float noise."""
    s = summary(paper_run(disturbed=True), CTX)
    assert s["loop"] == "closed"
    scalars = {k for k, v in M.scalar_metrics(paper_run(True), CTX).items() if not math.isnan(v)}
    assert set(s["metrics"]) == scalars and set(s["metric_units"]) == scalars
    assert s["metric_units"]["rms_e1"] == "m" and s["metric_units"]["recovery_time"] == "s"
    assert not scalars & (set(s) - {"metrics", "metric_units"})  # no scalar repeated at the top level
    assert {"onset", "pre_step_level", "peak_abs_e1", "recovery_time"} <= set(s["disturbance"])
    assert s["rest_windows"] == [[0.5, 1.5], [2.0, 2.5]]
    assert s["disturbance"]["onset"] == 0.7  # the instant k·h = 700·1e-3, not 0.7000000000000001
    assert s["u_range"][0] <= s["u_range"][1]
    assert {"phi", "in_layer"} <= set(s["sliding"])
    assert isinstance(s["diagnostics"], list)
    json.dumps(to_jsonable(s), allow_nan=False)


def test_steady_state_mean_and_worst_are_two_names() -> None:
    """Issue 22: 'steady state' meant a mean in the README and a max in compare and run."""
    r = paper_run(disturbed=False)
    m = M.scalar_metrics(r, CTX)
    windows = M.steady_state_errors(r)
    assert m["ss_mean_abs_e1"] == windows[-1]["mean_abs_e1"]  # the last rest window's settled half
    assert m["ss_max_abs_e1"] == max(w["max_abs_e1"] for w in windows)
    e = np.abs(r["x"] - r["x_ref"])
    i0, i1 = M.settled_span(M.rest_windows(r)[-1])
    assert m["ss_mean_abs_e1"] == pytest.approx(float(np.mean(e[i0:i1])), rel=1e-13)
    assert m["ss_mean_abs_e1"] <= m["ss_max_abs_e1"]


def test_the_overshoot_window_ends_at_the_load_step() -> None:
    """Issue 22: the overshoot of a disturbed run was the load excursion (its window ran through the whole rest)."""
    nominal, disturbed = paper_run(disturbed=False), paper_run(disturbed=True)
    assert M.scalar_metrics(disturbed, CTX)["overshoot"] == M.scalar_metrics(nominal, CTX)["overshoot"]
    assert M.scalar_metrics(disturbed, CTX)["peak_abs_e1_dist"] > 1e-4  # the excursion is the recovery's metric
    onset = M.disturbance_onset_index(disturbed)
    assert all(end <= onset for mv, *_, end in M.overshoot_segments(disturbed) if mv.i0 < onset)


def test_an_open_loop_run_has_no_tracking_metrics() -> None:
    """Issue 22: chirp-open-loop printed RMS e1 23 mm and a 'limit cycle at rest' that was its own input."""
    r = paper_run(disturbed=True)
    ctx = dataclasses.replace(CTX, closed_loop=False)
    m = M.scalar_metrics(r, ctx)
    tracking = [name for name, metric in M.METRICS.items() if metric.tracking]
    assert {"rms_e1", "max_abs_e1", "ss_mean_abs_e1", "ss_max_abs_e1", "overshoot", "recovery_time", "iae",
            "itae"} <= set(tracking)
    assert all(math.isnan(m[name]) for name in tracking)
    assert not math.isnan(m["u_rms"]) and not math.isnan(m["sat_fraction"])
    s = summary(r, ctx)
    assert s["loop"] == "open"
    assert not {"steady_state_per_rest", "overshoot_per_move", "disturbance", "rest_windows"} & set(s)
    assert not {"reference_start", "reference_stroke", "limit_cycle"} & {d["code"] for d in s["diagnostics"]}


def test_summary_of_a_paper_like_run() -> None:
    s = summary(paper_run(disturbed=True), CTX)
    assert 0.0 < s["disturbance"]["recovery_time"] < 0.5
    assert s["disturbance"]["settled"] is True
    assert s["metrics"]["ss_max_abs_e1"] < M.SS_LIMIT


# --------------------------------------------------------------------------------------
# properties
# --------------------------------------------------------------------------------------
INVARIANT = ("rms_e1", "max_abs_e1", "ss_max_abs_e1", "overshoot", "iae", "itae", "peak_abs_e1_dist")

errors = st.lists(st.floats(-1e-3, 1e-3, allow_nan=False), min_size=6, max_size=6)


def error_signal(t: np.ndarray, coef: list[float]) -> np.ndarray:
    """A smooth error from six coefficients (sines and decays), so properties see varied shapes."""
    return (coef[0] * np.sin(2 * np.pi * 3 * t) + coef[1] * np.cos(2 * np.pi * 37 * t)
            + coef[2] * np.exp(-t / 0.1) + coef[3] * np.exp(-((t - 1.2) / 0.05) ** 2) + coef[4] * t / T_END
            + coef[5] * np.sin(2 * np.pi * 105 * t))


@settings(max_examples=40, deadline=None)
@given(coef=errors, c=st.floats(-0.04, 0.04, allow_nan=False))
def test_metrics_are_invariant_to_a_common_offset_of_x_and_x_ref(coef: list[float], c: float) -> None:
    t = grid()
    e1 = error_signal(t, coef)
    F = np.where(np.arange(t.size) >= 700, 1000.0, 0.0)
    ref = paper_reference(t)
    base = make_result(t, **ref, x=ref["x_ref"] + e1, F_ext=F)
    shifted = make_result(t, **{**ref, "x_ref": ref["x_ref"] + c}, x=ref["x_ref"] + e1 + c, F_ext=F)
    m0 = M.scalar_metrics(base, CTX)
    m1 = M.scalar_metrics(shifted, dataclasses.replace(CTX, x0=CTX.x0 + c))
    for name in INVARIANT:
        # x + c rounds to the spacing of floats near 0.1 m, nothing more (iae, itae: times 2.5 s, 3.1 s²)
        assert m1[name] == pytest.approx(m0[name], rel=1e-9, abs=10 * FLOAT_X), name


@settings(max_examples=40, deadline=None)
@given(coef=errors, k=st.floats(-100.0, 100.0, allow_nan=False).filter(lambda k: abs(k) > 1e-3))
def test_scaling_the_error_scales_rms_max_and_iae(coef: list[float], k: float) -> None:
    t = grid()
    e1 = error_signal(t, coef)
    m1 = M.scalar_metrics(with_error(t, e1), CTX)
    mk = M.scalar_metrics(with_error(t, k * e1), CTX)
    for name in ("rms_e1", "max_abs_e1", "iae", "itae", "ss_max_abs_e1"):
        assert mk[name] == pytest.approx(abs(k) * m1[name], rel=1e-6, abs=(1 + abs(k)) * 10 * FLOAT_X), name


@settings(max_examples=40, deadline=None)
@given(u=st.lists(st.floats(-20.0, 20.0, allow_nan=False), min_size=2, max_size=200))
def test_control_metric_bounds(u: list[float]) -> None:
    t = np.arange(len(u)) * DT
    ua = np.asarray(u)
    m = M.scalar_metrics(make_result(t, u=np.clip(ua, -10, 10), u_cmd=ua), CTX)
    assert 0.0 <= m["sat_fraction"] <= 1.0
    assert m["u_total_variation"] >= 0.0
    assert m["chattering"] * (t[-1] - t[0]) == pytest.approx(m["u_total_variation"], rel=1e-12, abs=1e-12)
    assert m["u_rms"] <= max(abs(v) for v in np.clip(ua, -10, 10)) + 1e-12


@settings(max_examples=40, deadline=None)
@given(coef=errors)
def test_rms_never_exceeds_max(coef: list[float]) -> None:
    t = grid()
    m = M.scalar_metrics(with_error(t, error_signal(t, coef)), CTX)
    assert m["rms_e1"] <= m["max_abs_e1"] * (1 + 1e-12)
    assert m["ss_max_abs_e1"] <= m["max_abs_e1"]


# --------------------------------------------------------------------------------------
# one real run
# --------------------------------------------------------------------------------------
def _load_scenario():  # type: ignore[no-untyped-def]
    from ehservo.scenario import load_scenario

    return load_scenario


def test_real_paper_disturbance_run_does_not_crash() -> None:
    # REAL RUN: the only test that simulates; it checks that nothing crashes on real signals
    r = _load_scenario()("paper-disturbance").run()
    s = summary(r, CTX)
    json.dumps(to_jsonable(s), allow_nan=False)
    assert s["disturbance"]["settled"] is True and 0.1 < s["disturbance"]["recovery_time"] < 0.5
    assert all(isinstance(v, float) for v in M.scalar_metrics(r, CTX).values())
