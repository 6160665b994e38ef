"""Tests of ehservo.inputs.reference: derivatives against mathematics, limits, loaders."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ehservo.config import fields_of
from ehservo.errors import ConfigError
from ehservo.inputs.feasibility import check_feasibility
from ehservo.inputs.reference import (
    Constant,
    CsvReference,
    Move,
    Quintic,
    SCurve,
    SCurveMove,
    Septic,
    Sequence,
    Sine,
    paper_reference,
    reference_from_config,
)

# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def five_point_derivative(ref: Any, t: np.ndarray, row: int, delta: float) -> np.ndarray:
    """d/dt of row ``row`` of ``ref.evaluate`` by the O(δ⁴) central 5-point stencil."""

    def f(s: np.ndarray) -> np.ndarray:
        return ref.evaluate(s)[row]

    return (-f(t + 2 * delta) + 8 * f(t + delta) - 8 * f(t - delta) + f(t - 2 * delta)) / (12 * delta)


def smooth_points(ref: Any, t: np.ndarray, delta: float) -> np.ndarray:
    """Times whose 5-point stencil does not straddle a jump of the jerk.

    Between neighbouring stencil points a smooth jerk changes by O(δ); a jump (start or
    end of a quintic, S-curve segment switch) by a sizeable fraction of the peak jerk.
    """
    jerk = np.stack([ref.evaluate(t + k * delta)[3] for k in (-2, -1, 0, 1, 2)])
    scale = np.max(np.abs(ref.evaluate(t)[3]))
    smooth = np.all(np.abs(np.diff(jerk, axis=0)) <= JUMP_FRACTION * scale, axis=0)
    return t[smooth]


#: A change of the jerk between stencil points larger than this fraction of its peak is a jump.
JUMP_FRACTION = 0.05


def check_derivatives(
    ref: Any, t: np.ndarray, delta: float, rtol: float, exclude: tuple[float, ...] = ()
) -> None:
    """Rows 1..3 equal finite differences of rows 0..2, relative to each row's peak.

    Stencils straddling a jump of the jerk are skipped, and so are those within 2δ of the
    times in ``exclude`` (kinks of a higher derivative, e.g. the septic's snap at its ends).
    """
    scales = np.max(np.abs(ref.evaluate(t)), axis=1)
    for te in exclude:
        t = t[np.abs(t - te) > 2.5 * delta]
    t = smooth_points(ref, t, delta)
    assert t.size > 10
    full = ref.evaluate(t)
    for row in (1, 2, 3):
        fd = five_point_derivative(ref, t, row - 1, delta)
        np.testing.assert_allclose(full[row], fd, rtol=0, atol=rtol * scales[row], err_msg=f"row {row}")


def jerk_jumps(ref: Any, t: np.ndarray) -> list[float]:
    """Times of the jumps of the jerk inside ``t``, located by bisection to ~1e-15 s."""
    j = ref.evaluate(t)[3]
    scale = np.max(np.abs(j))
    jumps = []
    for i in np.flatnonzero(np.abs(np.diff(j)) > JUMP_FRACTION * scale):
        lo, hi = float(t[i]), float(t[i + 1])
        j_lo, j_hi = j[i], j[i + 1]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            j_mid = ref.evaluate([mid])[3, 0]
            if abs(j_mid - j_lo) < abs(j_mid - j_hi):
                lo = mid
            else:
                hi = mid
        jumps.append(hi)
    return jumps


#: 5-point Gauss-Legendre rule on [0, 1]: exact for polynomials up to degree 9, so exact
#: (to rounding) on every polynomial piece here; its nodes are interior, never on a jump.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_X, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W


def check_integrates_back(ref: Any, t0: float, t1: float, n: int, rtol: float, breaks: Any = None) -> None:
    """Integrals of rows 1..3 reproduce rows 0..2 (jerk jumps made nodes of the quadrature).

    ``breaks`` are the known jump times; by default they are located numerically.
    """
    grid = np.linspace(t0, t1, n)
    if breaks is None:
        breaks = jerk_jumps(ref, grid)
    breaks = [b for b in breaks if t0 < b < t1]
    nodes = np.unique(np.concatenate([grid, breaks]))
    a, width = nodes[:-1], np.diff(nodes)
    points = (a[:, None] + width[:, None] * _GL_X[None, :]).ravel()
    y_pts = ref.evaluate(points).reshape(4, a.size, _GL_X.size)
    y = ref.evaluate(nodes)
    # A break time computed here and the reference's own switch time can differ by a few
    # ulps of t; a node may then fall on the other side of the switch, which moves row r
    # by (row r+1)·(that time difference). Allow for it.
    time_rounding = 16 * np.finfo(float).eps * max(abs(t0), abs(t1))
    for row in (0, 1, 2):
        pieces = width * (y_pts[row + 1] @ _GL_W)
        integral = y[row, 0] + np.concatenate([[0.0], np.cumsum(pieces)])
        atol = rtol * np.max(np.abs(y[row])) + time_rounding * np.max(np.abs(y[row + 1]))
        np.testing.assert_allclose(integral, y[row], rtol=0, atol=atol, err_msg=f"row {row}")


# --------------------------------------------------------------------------------------
# polynomial moves
# --------------------------------------------------------------------------------------

POLY = [Quintic, Septic]


@pytest.mark.parametrize("cls", POLY)
def test_polynomial_derivatives_match_finite_differences(cls: type) -> None:
    ref = cls(x0=0.01, x1=-0.04, t0=0.2, duration=0.7)
    t = np.linspace(0.0, 1.2, 601)
    check_derivatives(ref, t, delta=1e-4, rtol=1e-7, exclude=(0.2, 0.9))
    check_integrates_back(ref, 0.0, 1.2, 12001, rtol=1e-6)


@pytest.mark.parametrize("cls", POLY)
def test_polynomial_rest_to_rest_boundary_conditions(cls: type) -> None:
    x0, x1, t0, T = 0.02, 0.07, 0.3, 0.4
    ref = cls(x0=x0, x1=x1, t0=t0, duration=T)
    tiny = 1e-9
    start, end, before, after = ref.evaluate([t0, t0 + T, t0 - tiny, t0 + T - tiny]).T
    assert start[0] == x0 and end[0] == x1 and before[0] == x0
    np.testing.assert_allclose(after[0], x1, atol=1e-15)
    for state in (start, end, before):
        assert state[1] == 0.0 and state[2] == 0.0
    # 1 ns before the end: v ∝ (1−τ)² (quintic) or (1−τ)³, a ∝ (1−τ): tiny but not 0
    np.testing.assert_allclose(after[1:3], 0.0, atol=1e-6)
    jerk0 = 60.0 * (x1 - x0) / T**3  # s'''(0) = s'''(1) = 60 for the quintic
    if cls is Septic:
        assert start[3] == 0.0
        np.testing.assert_allclose(after[3], 0.0, atol=1e-5)  # j ∝ (1−τ) for the septic
    else:
        # right-continuous: the jerk jumps to 60·Δx/T³ at t0, and back from it at t0 + T
        np.testing.assert_allclose(start[3], jerk0, rtol=1e-12)
        np.testing.assert_allclose(after[3], jerk0, rtol=1e-6)
    assert end[3] == 0.0 and before[3] == 0.0
    # held outside the move
    held = ref.evaluate([0.0, 10.0])
    np.testing.assert_array_equal(held, [[x0, x1], [0, 0], [0, 0], [0, 0]])


def test_quintic_peaks() -> None:
    dx, T = 0.05, 0.5
    ref = Quintic(x0=0.0, x1=dx, t0=0.0, duration=T)
    t = np.linspace(0.0, T, 200001)
    y = ref.evaluate(t)
    np.testing.assert_allclose(np.max(y[1]), 1.875 * dx / T, rtol=1e-9)
    np.testing.assert_allclose(np.max(y[2]), 5.7735 * dx / T**2, rtol=1e-5)
    # exactly: 10/√3 at τ = 1/2 − √3/6
    tau_a = 0.5 - math.sqrt(3.0) / 6.0
    np.testing.assert_allclose(ref.evaluate([tau_a * T])[2, 0], 10 / math.sqrt(3) * dx / T**2, rtol=1e-13)
    np.testing.assert_allclose(ref.evaluate([T / 2])[1, 0], 1.875 * dx / T, rtol=1e-14)


def test_septic_peak_velocity() -> None:
    ref = Septic(x0=0.0, x1=0.05, t0=0.0, duration=0.5)
    np.testing.assert_allclose(ref.evaluate([0.25])[1, 0], 35 / 16 * 0.05 / 0.5, rtol=1e-14)


# --------------------------------------------------------------------------------------
# S-curve
# --------------------------------------------------------------------------------------


def test_scurve_all_limits_reached_has_the_textbook_duration() -> None:
    D, v, a, j = 0.1, 0.2, 1.0, 20.0
    ref = SCurve(x0=0.0, x1=D, t0=0.1, v_max=v, a_max=a, j_max=j)
    assert ref.v_peak == v and math.isclose(ref.a_peak, a)
    np.testing.assert_allclose(ref.duration, D / v + v / a + a / j, rtol=1e-14)
    check_derivatives(ref, np.linspace(0.0, ref.end_time + 0.1, 701), delta=1e-5, rtol=1e-7)
    check_integrates_back(ref, 0.0, ref.end_time + 0.1, 20001, rtol=1e-6)


def test_scurve_velocity_not_reached() -> None:
    D, v, a, j = 0.02, 0.5, 1.0, 20.0
    ref = SCurve(x0=0.05, x1=0.05 - D, t0=0.0, v_max=v, a_max=a, j_max=j)
    assert ref.v_peak < v and math.isclose(ref.a_peak, a)
    # v²/a + v·a/j = D
    np.testing.assert_allclose(ref.v_peak**2 / a + ref.v_peak * a / j, D, rtol=1e-13)
    check_integrates_back(ref, 0.0, ref.end_time, 20001, rtol=1e-6)


def test_scurve_neither_velocity_nor_acceleration_reached() -> None:
    D, v, a, j = 0.001, 0.5, 10.0, 20.0
    ref = SCurve(x0=0.0, x1=D, t0=0.0, v_max=v, a_max=a, j_max=j)
    assert ref.v_peak < v and ref.a_peak < a
    # triangular acceleration: T = 4·(D/(2j))^(1/3)
    np.testing.assert_allclose(ref.duration, 4.0 * (D / (2 * j)) ** (1 / 3), rtol=1e-13)
    check_derivatives(ref, np.linspace(0.0, ref.end_time, 501), delta=1e-5, rtol=1e-6)


def test_scurve_zero_distance_is_constant() -> None:
    ref = SCurve(x0=0.03, x1=0.03, t0=0.5, v_max=1, a_max=1, j_max=1)
    assert ref.duration == 0.0
    np.testing.assert_array_equal(ref.evaluate([0.0, 0.5, 1.0])[0], 0.03)


@settings(max_examples=60, deadline=None)
@given(
    dist=st.floats(1e-5, 0.2) | st.floats(-0.2, -1e-5),
    v_max=st.floats(1e-3, 3.0),
    a_max=st.floats(1e-2, 100.0),
    j_max=st.floats(0.1, 1e4),
    x0=st.floats(-0.1, 0.1),
)
def test_scurve_respects_limits_and_reaches_target(
    dist: float, v_max: float, a_max: float, j_max: float, x0: float
) -> None:
    x1 = x0 + dist
    assume(x1 != x0)
    ref = SCurve(x0=x0, x1=x1, t0=0.25, v_max=v_max, a_max=a_max, j_max=j_max)
    T = ref.duration
    assume(T < 1e4)
    t = 0.25 + np.linspace(0.0, T, 4001)
    y = ref.evaluate(t)
    slack = 1.0 + 1e-9
    assert np.max(np.abs(y[1])) <= v_max * slack
    assert np.max(np.abs(y[2])) <= a_max * slack
    assert np.max(np.abs(y[3])) <= j_max * slack
    # time-optimal: some limit is active (v_max reached, or a_max, or jerk-only profile)
    assert ref.v_peak <= v_max * slack and ref.a_peak <= a_max * slack
    # monotone towards the target, never beyond it
    s = np.sign(x1 - x0) * (y[0] - x0)
    assert np.all(np.diff(s) >= -1e-15 * abs(dist)) and np.all(s <= abs(dist) * slack)
    # reaches the target exactly at its derived end time, at rest, and holds it
    end = ref.evaluate([ref.end_time, ref.end_time + 1.0])
    np.testing.assert_array_equal(end, [[x1, x1], [0, 0], [0, 0], [0, 0]])
    # ... continuously: the left limit is the target too
    left = ref.evaluate([ref.end_time - 1e-9 * T])[:, 0]
    np.testing.assert_allclose(left[0], x1, rtol=0, atol=1e-9 * abs(dist) + 1e-15)
    # x = ∫v, v = ∫a, a = ∫j exactly, segment by segment (the profile is consistent)
    check_integrates_back(ref, 0.25, ref.end_time, 501, rtol=1e-9, breaks=ref.switch_times)


# --------------------------------------------------------------------------------------
# sequence, sine, constant
# --------------------------------------------------------------------------------------


def test_paper_reference_is_the_notes_reference() -> None:
    ref = paper_reference()
    t = np.linspace(0.0, 2.5, 2501)
    y = ref.evaluate(t)
    up = Quintic(x0=0.0, x1=0.05, t0=0.0, duration=0.5).evaluate(t)
    down = Quintic(x0=0.05, x1=0.0, t0=1.5, duration=0.5).evaluate(t)
    first = t < 1.5
    np.testing.assert_array_equal(y[:, first], up[:, first])
    np.testing.assert_array_equal(y[:, ~first], down[:, ~first])
    assert y[0, 0] == 0.0 and y[0, 1000] == 0.05 and y[0, -1] == 0.0
    assert ref.end_time == 2.0


def test_sequence_equals_its_pieces_for_mixed_shapes() -> None:
    ref = Sequence(
        x0=0.01,
        moves=(
            Move(to=0.05, start=0.1, duration=0.3, shape="septic"),
            SCurveMove(to=-0.02, start=0.4, v_max=0.3, a_max=2.0, j_max=50.0),  # touches move 0
            Move(to=0.0, start=2.0, duration=0.2),
        ),
    )
    p0, p1, p2 = ref.pieces
    assert isinstance(p0, Septic) and isinstance(p1, SCurve) and type(p2) is Quintic
    assert (p1.x0, p2.x0) == (0.05, -0.02)
    t = np.linspace(0.0, 3.0, 3001)
    y = ref.evaluate(t)
    for i, piece in enumerate(ref.pieces):
        nxt = ref.pieces[i + 1].t0 if i + 1 < 3 else np.inf
        m = (t >= piece.t0) & (t < nxt)
        np.testing.assert_array_equal(y[:, m], piece.evaluate(t[m]))
    np.testing.assert_array_equal(y[:, t < 0.1], [[0.01], [0], [0], [0]] * np.ones((1, 100)))
    check_integrates_back(ref, 0.0, 3.0, 30001, rtol=1e-5)


def test_sequence_touching_moves_allowed_despite_rounding() -> None:
    # 0.1 + 0.2 = 0.30000000000000004 > 0.3: a rounding "overlap" of 6e-17 s is not an overlap
    Sequence(moves=(Move(to=1.0, start=0.1, duration=0.2), Move(to=0.0, start=0.3, duration=0.1)))


def test_sequence_overlap_names_the_move() -> None:
    with pytest.raises(ConfigError) as exc:
        Sequence(moves=(Move(to=1.0, start=0.0, duration=1.0), Move(to=0.0, start=0.5, duration=0.1)))
    assert exc.value.key == "reference.moves[1].start"
    assert "move 1" in exc.value.message and "move 0" in exc.value.message


def test_sine_and_constant() -> None:
    ref = Sine(amplitude=0.01, frequency=2.0, offset=0.02, phase=0.3)
    check_derivatives(ref, np.linspace(0.0, 1.0, 301), delta=1e-4, rtol=1e-7)
    w = 4 * math.pi
    np.testing.assert_allclose(
        ref.evaluate([0.0])[:, 0],
        [
            0.02 + 0.01 * math.sin(0.3),
            0.01 * w * math.cos(0.3),
            -0.01 * w**2 * math.sin(0.3),
            -0.01 * w**3 * math.cos(0.3),
        ],
        rtol=1e-14,
    )
    np.testing.assert_array_equal(
        Constant(0.03).evaluate(np.arange(3.0)), [[0.03] * 3, [0] * 3, [0] * 3, [0] * 3]
    )
    assert Constant(0.03).evaluate(0.5).shape == (4, 1)


# --------------------------------------------------------------------------------------
# CSV reference
# --------------------------------------------------------------------------------------


def write_csv(path: Path, t: np.ndarray, x: np.ndarray, header: str = "t,x") -> Path:
    lines = [header] + [f"{float(a)!r},{float(b)!r}" for a, b in zip(t, x)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("rows", [51, 501])
def test_csv_reproduces_a_sampled_quintic(tmp_path: Path, rows: int) -> None:
    q = Quintic(x0=0.0, x1=0.05, t0=0.0, duration=0.5)
    t = np.linspace(0.0, 0.5, rows)
    ref = CsvReference(str(write_csv(tmp_path / "q.csv", t, q.evaluate(t)[0])))
    tt = np.linspace(0.0, 0.5 - 1e-9, 2001)
    err = np.abs(ref.evaluate(tt) - q.evaluate(tt)).max(axis=1)
    scale = np.abs(q.evaluate(tt)).max(axis=1)
    # a quintic spline reproduces a quintic polynomial: only rounding, amplified by
    # differentiation (measured: 2e-15, 5e-13, 2e-10, 6e-8 for 501 rows)
    assert np.all(err <= np.array([1e-13, 1e-11, 1e-8, 1e-6]) * scale), err / scale
    # held outside the table, right-continuous at its end
    np.testing.assert_array_equal(
        ref.evaluate([-1.0, 0.5, 9.0]), [[0, 0.05, 0.05], [0] * 3, [0] * 3, [0] * 3]
    )
    assert ref.end_time == 0.5


def test_csv_with_holds_tolerance(tmp_path: Path) -> None:
    # a table spanning move and holds has kinks (jerk jumps): the spline rings near them.
    # Measured relative errors at 1 ms spacing: x 1e-9, v 9e-7, a 1.6e-3.
    q = Quintic(x0=0.0, x1=0.05, t0=0.0, duration=0.5)
    t = np.linspace(-0.2, 0.7, 901)
    ref = CsvReference(write_csv(tmp_path / "q.csv", t, q.evaluate(t)[0]))  # type: ignore[arg-type]
    tt = np.linspace(-0.2, 0.7, 3001)
    err = np.abs(ref.evaluate(tt) - q.evaluate(tt)).max(axis=1) / np.abs(q.evaluate(tt)).max(axis=1)
    assert np.all(err[:3] <= [1e-8, 1e-5, 5e-3]), err


def test_csv_path_relative_to_base_dir_and_extra_columns(tmp_path: Path) -> None:
    t = np.linspace(0.0, 1.0, 11)
    (tmp_path / "r.csv").write_text("x, t, note\n" + "".join(f"{v}, {s}, a\n" for s, v in zip(t, t**2)))
    ref = reference_from_config({"type": "csv", "path": "r.csv"}, base_dir=tmp_path)
    assert isinstance(ref, CsvReference) and Path(ref.path) == tmp_path / "r.csv"
    np.testing.assert_allclose(ref.evaluate([0.55])[:3, 0], [0.3025, 1.1, 2.0], rtol=1e-10)
    assert reference_from_config(ref.to_config()) == ref


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (None, "file not found"),
        ("", "empty"),
        ("0,0\n1,1\n2,2\n3,3\n4,4\n5,5\n6,6\n", "no header"),
        ("time,x\n" + "".join(f"{i},{i}\n" for i in range(8)), "no column 't'"),
        ("t,y\n" + "".join(f"{i},{i}\n" for i in range(8)), "no column 'x'"),
        ("t,x\n" + "".join(f"{i},{i}\n" for i in range(3)), "at least 6"),
        ("t,x\n" + "".join(f"{i},{i}\n" for i in (0, 1, 2, 2, 3, 4, 5)), "strictly increasing"),
        ("t,x\n" + "".join(f"{i},{i}\n" for i in (0, 1, 3, 2, 4, 5, 6)), "line 5"),
        ("t,x\n" + "".join(f"{i},{'nan' if i == 3 else i}\n" for i in range(8)), "finite"),
        ("t,x\n" + "".join(f"{i},{'abc' if i == 3 else i}\n" for i in range(8)), "not a number"),
        ("t,x\n0,0\n1\n2,2\n3,3\n4,4\n5,5\n", "missing value"),
    ],
)
def test_csv_errors(tmp_path: Path, content: str | None, fragment: str) -> None:
    path = tmp_path / "bad.csv"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError) as exc:
        reference_from_config({"type": "csv", "path": str(path)}, prefix="scenario.reference")
    assert exc.value.key == "scenario.reference.path"
    assert fragment in exc.value.message


def test_csv_suggests_column(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("t,xd\n" + "".join(f"{i},{i}\n" for i in range(8)))
    with pytest.raises(ConfigError, match="did you mean 'xd'"):
        CsvReference(str(path))


# --------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------

EXAMPLE_TOML = """
[reference]
type = "sequence"
x0 = 0.0
[[reference.moves]]
to = 0.05
start = 0.0
duration = 0.5
shape = "quintic"
[[reference.moves]]
to = 0.0
start = 1.5
duration = 0.5
"""


def test_toml_example_is_the_paper_reference() -> None:
    table = tomllib.loads(EXAMPLE_TOML)["reference"]
    assert reference_from_config(table) == paper_reference()


ALL_REFERENCES = [
    paper_reference(),
    Quintic(x0=0.01, x1=0.02, t0=0.1, duration=0.2),
    Septic(x0=0.0, x1=-0.02, t0=0.0, duration=1.0),
    SCurve(x0=0.0, x1=0.05, t0=0.2, v_max=0.1, a_max=1.0, j_max=10.0),
    Sequence(x0=0.0, moves=(SCurveMove(to=0.01, start=0.0, v_max=1, a_max=1, j_max=1),)),
    Sine(amplitude=0.01, frequency=0.5, offset=0.0, phase=1.0),
    Constant(x0=0.02),
]


@pytest.mark.parametrize("ref", ALL_REFERENCES, ids=lambda r: type(r).__name__)
def test_to_config_round_trip(ref: Any) -> None:
    cfg = ref.to_config()
    back = reference_from_config(cfg)
    assert back == ref and type(back) is type(ref)
    np.testing.assert_array_equal(back.evaluate(np.linspace(0, 3, 31)), ref.evaluate(np.linspace(0, 3, 31)))


def test_integers_accepted_for_floats() -> None:
    ref = reference_from_config({"type": "quintic", "x1": 1, "duration": 2})
    assert ref == Quintic(x0=0.0, x1=1.0, t0=0.0, duration=2.0)


@pytest.mark.parametrize(
    ("table", "key", "fragment"),
    [
        ({}, "reference.type", "missing"),
        ({"type": "quintc"}, "reference.type", "did you mean 'quintic'"),
        ({"type": 3}, "reference.type", "must be one of"),
        ({"type": "quintic", "x1": 1.0}, "reference.duration", "missing required"),
        (
            {"type": "quintic", "x1": 1.0, "duraton": 1.0},
            "reference.duraton",
            "did you mean 'reference.duration'",
        ),
        ({"type": "quintic", "x1": 1.0, "duration": 0.0}, "reference.duration", "(0, inf) s"),
        ({"type": "quintic", "x1": 1.0, "duration": -1.0}, "reference.duration", "(0, inf) s"),
        ({"type": "quintic", "x1": 1.0, "duration": 1.0, "t0": -1.0}, "reference.t0", "[0, inf) s"),
        ({"type": "scurve", "x1": 1.0, "v_max": 1.0, "a_max": 1.0}, "reference.j_max", "missing"),
        ({"type": "sequence"}, "reference.moves", "missing"),
        ({"type": "sequence", "moves": []}, "reference.moves", "non-empty"),
        ({"type": "sequence", "moves": {"to": 1}}, "reference.moves", "non-empty array"),
        ({"type": "sequence", "moves": [3]}, "reference.moves[0]", "must be a table"),
        ({"type": "sequence", "movs": []}, "reference.movs", "did you mean 'reference.moves'"),
        ({"type": "sequence", "moves": [{"to": 1, "start": 0}]}, "reference.moves[0].duration", "missing"),
        (
            {"type": "sequence", "moves": [{"to": 1, "start": 0, "duration": 1, "shape": "quntic"}]},
            "reference.moves[0].shape",
            "did you mean 'quintic'",
        ),
        (
            {"type": "sequence", "moves": [{"to": 1, "start": 0, "duration": 1, "shape": "scurve"}]},
            "reference.moves[0].duration",
            "not used by shape 'scurve'",
        ),
        (
            {"type": "sequence", "moves": [{"to": 1, "start": 0, "duration": 1, "v_max": 1.0}]},
            "reference.moves[0].v_max",
            "only used by shape 'scurve'",
        ),
        (
            {
                "type": "sequence",
                "moves": [{"to": 1, "start": 0, "duration": 1}, {"to": 0, "start": 0.5, "duration": 1}],
            },
            "reference.moves[1].start",
            "must not overlap",
        ),
        ({"type": "csv"}, "reference.path", "missing"),
        ({"type": "csv", "path": ""}, "reference.path", "must name a CSV file"),
        ({"type": "csv", "path": 3}, "reference.path", "a string"),
        ("quintic", "reference", "must be a table"),
    ],
)
def test_bad_configs(table: Any, key: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as exc:
        reference_from_config(table)
    assert exc.value.key == key
    assert fragment in exc.value.message


def test_custom_prefix_is_used_for_cross_field_errors() -> None:
    table = {
        "type": "sequence",
        "moves": [{"to": 1, "start": 0, "duration": 1}, {"to": 0, "start": 0.5, "duration": 1}],
    }
    with pytest.raises(ConfigError) as exc:
        reference_from_config(table, prefix="case.ref")
    assert exc.value.key == "case.ref.moves[1].start"


# hypothesis over bad values ------------------------------------------------------------

SIMPLE = {"quintic": Quintic, "septic": Septic, "scurve": SCurve, "sine": Sine, "constant": Constant}
VALID = {
    "quintic": {"x1": 0.05, "duration": 0.5},
    "septic": {"x1": 0.05, "duration": 0.5},
    "scurve": {"x1": 0.05, "v_max": 0.1, "a_max": 1.0, "j_max": 10.0},
    "sine": {"amplitude": 0.01, "frequency": 1.0},
    "constant": {"x0": 0.0},
}
MOVE_VALID = {"to": 0.05, "start": 0.0, "duration": 0.5}
WRONG_TYPES = st.sampled_from(
    [math.nan, math.inf, -math.inf, "0.5", None, True, [0.5], {"v": 1}, complex(1, 0)]
)


def out_of_range(info: Any) -> st.SearchStrategy[float]:
    """Finite numbers outside a field's range (nothing if it is unbounded)."""
    options: list[st.SearchStrategy[float]] = []
    if info.lo is not None:
        below = st.floats(
            max_value=info.lo, exclude_max=not info.lo_open, allow_nan=False, allow_infinity=False
        )
        options.append(below)
    if info.hi is not None:
        above = st.floats(
            min_value=info.hi, exclude_min=not info.hi_open, allow_nan=False, allow_infinity=False
        )
        options.append(above)
    return st.one_of(options) if options else st.nothing()


@st.composite
def bad_field(draw: st.DrawFn) -> tuple[dict[str, Any], str]:
    kind = draw(st.sampled_from(sorted(SIMPLE)))
    infos = [i for i in fields_of(SIMPLE[kind])]
    info = draw(st.sampled_from(infos))
    value = draw(WRONG_TYPES | out_of_range(info))
    table = {"type": kind, **VALID[kind], info.key: value}
    return table, f"reference.{info.key}"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(bad_field())
def test_any_bad_value_names_its_key(case: tuple[dict[str, Any], str]) -> None:
    table, key = case
    with pytest.raises(ConfigError) as exc:
        reference_from_config(table)
    assert exc.value.key == key
    assert "must be" in exc.value.message  # and the message states the allowed range


@settings(max_examples=60, deadline=None)
@given(
    key=st.sampled_from(["to", "start", "duration"]),
    value=WRONG_TYPES | st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
    index=st.integers(0, 1),
)
def test_bad_move_value_names_move_and_key(key: str, value: Any, index: int) -> None:
    assume(key != "to" or not isinstance(value, float) or not math.isfinite(value))
    assume(key != "start" or not (isinstance(value, float) and value == 0.0))
    moves = [dict(MOVE_VALID), {"to": 0.0, "start": 2.0, "duration": 0.5}]
    moves[index][key] = value
    with pytest.raises(ConfigError) as exc:
        reference_from_config({"type": "sequence", "moves": moves})
    assert exc.value.key == f"reference.moves[{index}].{key}"


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(sorted(SIMPLE)), key=st.text("abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1))
def test_unknown_keys_rejected(kind: str, key: str) -> None:
    assume(key not in {i.key for i in fields_of(SIMPLE[kind])} | {"type"})
    with pytest.raises(ConfigError) as exc:
        reference_from_config({"type": kind, **VALID[kind], key: 1.0})
    assert exc.value.key == f"reference.{key}"
    assert "unknown key" in exc.value.message


def test_direct_construction_validates() -> None:
    with pytest.raises(ConfigError, match=r"reference\.duration"):
        Quintic(x1=1.0, duration=math.nan)
    with pytest.raises(ConfigError, match=r"move\.shape.*did you mean 'septic'"):
        Move(to=1.0, start=0.0, duration=1.0, shape="septc")
    with pytest.raises(ConfigError, match=r"reference\.moves"):
        Sequence(moves=())


# --------------------------------------------------------------------------------------
# feasibility against u_max
# --------------------------------------------------------------------------------------


def test_paper_reference_feasibility_numbers() -> None:
    """The paper's reference needs ≈ 0.99 V of the 10 V available, at peak velocity.

    Checked against a hand evaluation of eq. (5) with docs/design-notes.md §1-§2 numbers at the
    midpoint of the first move (τ = 1/2: x = 0.025 m, ẋ = 0.1875 m/s, ẍ = 0, x⃛ = −12 m/s³).
    """
    from ehservo.plant.symmetric import SymmetricParams

    feas = check_feasibility(paper_reference(), n=2001)
    assert feas.fits and feas.u_max == 10.0
    assert feas.v_peak == pytest.approx(0.1875, rel=1e-12)
    assert feas.a_peak == pytest.approx(10 / math.sqrt(3) * 0.05 / 0.25, rel=1e-4)
    assert feas.j_peak == pytest.approx(24.0, rel=1e-12)
    assert 0.24 < feas.t_peak < 0.28  # at (about) peak velocity: the a2·ẋ flow term dominates

    p = SymmetricParams.default()
    beta, Vt, A, Ctp, m, k = 1e9, 6.535e-5, 3.2673e-4, 2e-12, 24.0, 16010.0
    a1 = 4 * beta * Ctp * k / (Vt * m)
    a2 = k / m + 4 * beta * A**2 / (Vt * m)
    a3 = 4 * beta * Ctp / Vt
    np.testing.assert_allclose([a1, a2, a3], [8.166e4, 2.729e5, 122.4], rtol=1e-3)  # docs/design-notes.md §2
    x, v, j = 0.025, 0.1875, -12.0
    Ff = 200 + 60 * math.exp(-((v / 0.1) ** 2)) + 60 * v  # Stribeck + viscous, v > 0
    dFf_dt = 0.0  # ẍ = 0 at the midpoint
    d = -(a3 / m) * Ff - dFf_dt / m
    P_L = (k * x + Ff) / A
    kv, Cd, w, Ps, rho = p.valve.k_v, 0.6, 0.022, 1.034e7, 840.0
    b = 4 * beta * A / (Vt * m) * kv * Cd * w * math.sqrt((Ps - P_L) / rho)
    u_mid = (j + a1 * x + a2 * v - d) / b
    t_mid = np.array([0.25])
    u_code = check_feasibility(Quintic(x0=0, x1=0.05, t0=0, duration=0.5), t_end=0.5, n=3).u[1]
    assert check_feasibility(Quintic(x0=0, x1=0.05, t0=0, duration=0.5), t_end=0.5, n=3).t[1] == t_mid[0]
    np.testing.assert_allclose(u_code, u_mid, rtol=1e-6)
    np.testing.assert_allclose(feas.u_peak, 0.988, atol=1e-3)
    np.testing.assert_allclose(feas.margin, 10.0 / feas.u_peak, rtol=1e-15)


def test_feasibility_fails_for_a_fast_move_and_scales() -> None:
    slow = check_feasibility(Quintic(x0=0, x1=0.05, t0=0, duration=0.5))
    fast = check_feasibility(Quintic(x0=0, x1=0.05, t0=0, duration=0.05))
    assert slow.fits and not fast.fits and fast.margin < 1.0
    # the velocity term dominates: ten times faster needs roughly ten times the voltage
    assert 8.0 < fast.u_peak / slow.u_peak < 20.0


def test_feasibility_at_rest_and_for_a_sine() -> None:
    rest = check_feasibility(Constant(0.0))
    assert rest.u_peak == 0.0 and rest.margin == math.inf and rest.fits
    hold = check_feasibility(Constant(0.05))
    assert 0 < hold.u_peak < 0.1  # a1·x/b: only the leakage flow
    sine = check_feasibility(Sine(amplitude=0.01, frequency=5.0))  # window: one period
    assert np.all(np.isfinite(sine.u)) and sine.t[-1] == pytest.approx(0.2)
    with pytest.raises(ConfigError, match="t_end"):
        check_feasibility(Quintic(), t_end=-1.0)
    with pytest.raises(ConfigError, match="n"):
        check_feasibility(Quintic(), n=1)


def test_friction_slope_matches_a_finite_difference_of_the_curve() -> None:
    from ehservo.inputs.feasibility import _friction_slope, steady_friction
    from ehservo.plant.friction import steady_state_friction
    from ehservo.plant.symmetric import Symmetric, SymmetricParams

    fp = SymmetricParams.default().friction
    force = steady_friction(Symmetric, SymmetricParams.default())
    v = np.array([-0.3, -0.05, 0.02, 0.1, 0.25])
    h = 1e-4
    fd = (steady_state_friction(v + h, fp) - steady_state_friction(v - h, fp)) / (2 * h)
    np.testing.assert_allclose(_friction_slope(v, force), fd, rtol=1e-5)
    # at rest: the one-sided limit σ2 (the Stribeck term is flat at v = 0), not the jump
    np.testing.assert_allclose(_friction_slope(np.array([0.0]), force), fp.sigma_2, rtol=1e-3)
