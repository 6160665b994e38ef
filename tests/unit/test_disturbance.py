"""Tests of ehservo.inputs.disturbance: values, the switching-time rule, loaders."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ehservo.config import fields_of
from ehservo.errors import ConfigError
from ehservo.inputs.disturbance import (
    TIME_EPS,
    CsvForce,
    Disturbance,
    NoForce,
    RampForce,
    SineForce,
    StepForce,
    SumForce,
    disturbance_from_config,
    paper_disturbance,
)


def test_paper_disturbance() -> None:
    d = paper_disturbance()
    assert d == StepForce(t0=0.7, F=1000.0)
    assert isinstance(d, Disturbance)


def test_step_on_the_engine_grid_switches_at_tick_70000() -> None:
    h = 1e-5
    k = np.arange(100_001)
    f = paper_disturbance().force(k * h)  # times from integer ticks, as the engine does
    first = int(np.flatnonzero(f)[0])
    assert first == 70_000
    assert np.all(f[:first] == 0.0) and np.all(f[first:] == 1000.0)


def test_step_counts_a_grid_time_that_rounds_below_t0() -> None:
    # With h = 1e-6 many k·h round to just below their decimal value (5·h = 4.99…e-06).
    # Find such a tick near 0.35 s and put the step at its nominal time.
    h = 1e-6
    ticks = [k for k in range(350_000, 351_000) if k * h < float(f"{k * h:.9f}")]
    assert ticks, "expected a grid time below its nominal value"
    k0 = ticks[0]
    t0 = float(f"{k0 * h:.9f}")
    assert k0 * h < t0  # a plain `t >= t0` would switch one step late here
    f = StepForce(t0=t0, F=-250.0).force(np.arange(k0 - 3, k0 + 3) * h)
    np.testing.assert_array_equal(f, [0, 0, 0, -250, -250, -250])
    # the tolerance is tiny: a sample 10·ε before the step does not count
    assert StepForce(t0=t0, F=1.0).force([t0 - 10 * TIME_EPS])[0] == 0.0


def test_ramp_values() -> None:
    r = RampForce(t0=0.2, t1=0.6, F=400.0)
    np.testing.assert_allclose(
        r.force([0.0, 0.2, 0.3, 0.4, 0.6, 5.0]), [0, 0, 100, 200, 400, 400], rtol=1e-14
    )
    with pytest.raises(ConfigError) as exc:
        RampForce(t0=0.5, t1=0.5, F=1.0)
    assert exc.value.key == "disturbance.t1" and "> t0" in exc.value.message


def test_sine_values() -> None:
    s = SineForce(amplitude=50.0, frequency=2.0, t0=0.1, offset=10.0)
    quarter = 0.1 + 0.125  # quarter period after switch-on
    np.testing.assert_allclose(
        s.force([0.0, 0.0999, 0.1, quarter, 0.1 + 0.375]), [0, 0, 10, 60, -40], atol=1e-12
    )


def test_no_force_and_sum() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    assert np.array_equal(NoForce().force(t), np.zeros_like(t))
    parts = (StepForce(t0=0.7, F=1000.0), RampForce(t0=0.0, t1=1.0, F=-200.0), SineForce(amplitude=5.0))
    total = SumForce(parts=parts)
    np.testing.assert_array_equal(total.force(t), parts[0].force(t) + parts[1].force(t) + parts[2].force(t))
    with pytest.raises(ConfigError, match=r"disturbance\.parts"):
        SumForce(parts=())
    with pytest.raises(ConfigError, match=r"disturbance\.parts\[1\]"):
        SumForce(parts=(NoForce(), 3.0))  # type: ignore[arg-type]


def test_force_shapes() -> None:
    for d in (NoForce(), StepForce(), RampForce(), SineForce(), SumForce(parts=(NoForce(),))):
        assert d.force(0.8).shape == (1,)
        assert d.force(np.arange(5.0)).shape == (5,)


# CSV ---------------------------------------------------------------------------------


def test_csv_linear_interpolation_held_outside(tmp_path: Path) -> None:
    path = tmp_path / "f.csv"
    path.write_text("t,F\n0.5,0\n1.0,100\n2.0,-100\n")
    d = CsvForce(str(path))
    np.testing.assert_allclose(
        d.force([0.0, 0.5, 0.75, 1.0, 1.25, 2.0, 3.0]), [0, 0, 50, 100, 50, -100, -100]
    )
    assert disturbance_from_config(d.to_config()) == d


def test_csv_relative_to_base_dir(tmp_path: Path) -> None:
    (tmp_path / "f.csv").write_text("F,t\n1,0\n3,1\n")
    d = disturbance_from_config({"type": "csv", "path": "f.csv"}, base_dir=tmp_path)
    np.testing.assert_allclose(d.force([0.5]), [2.0])


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (None, "file not found"),
        ("t,x\n0,1\n1,2\n", "no column 'F'"),
        ("0,1\n1,2\n", "no header"),
        ("t,F\n0,1\n", "at least 2"),
        ("t,F\n0,1\n0,2\n", "strictly increasing"),
        ("t,F\n0,1\n1,nan\n", "finite"),
        ("t,F\n0,1\n1,inf\n", "finite"),
    ],
)
def test_csv_errors(tmp_path: Path, content: str | None, fragment: str) -> None:
    path = tmp_path / "bad.csv"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError) as exc:
        disturbance_from_config({"type": "csv", "path": str(path)})
    assert exc.value.key == "disturbance.path"
    assert fragment in exc.value.message


# configuration --------------------------------------------------------------------------


SUM_TOML = """
[disturbance]
type = "sum"
[[disturbance.parts]]
type = "step"
t0 = 0.7
F = 1000.0
[[disturbance.parts]]
type = "sine"
amplitude = 20
frequency = 5
"""


def test_toml_sum() -> None:
    d = disturbance_from_config(tomllib.loads(SUM_TOML)["disturbance"])
    assert d == SumForce(parts=(paper_disturbance(), SineForce(amplitude=20.0, frequency=5.0)))


ALL = [
    NoForce(),
    StepForce(t0=0.1, F=-3.0),
    RampForce(t0=0.1, t1=0.3, F=5.0),
    SineForce(amplitude=2.0, frequency=3.0, t0=0.5, offset=1.0),
    SumForce(parts=(StepForce(), SumForce(parts=(RampForce(),)))),
]


@pytest.mark.parametrize("d", ALL, ids=lambda d: type(d).__name__)
def test_round_trip(d: Any) -> None:
    back = disturbance_from_config(d.to_config())
    assert back == d
    t = np.linspace(0.0, 2.0, 101)
    np.testing.assert_array_equal(back.force(t), d.force(t))


@pytest.mark.parametrize(
    ("table", "key", "fragment"),
    [
        ({}, "disturbance.type", "missing"),
        ({"type": "stpe"}, "disturbance.type", "did you mean 'step'"),
        ({"type": "step", "t0": 0.7}, "disturbance.F", "missing required"),
        ({"type": "step", "t0": 0.7, "f": 1.0}, "disturbance.f", "did you mean 'disturbance.F'"),
        ({"type": "step", "t0": -0.1, "F": 1.0}, "disturbance.t0", "[0, inf) s"),
        ({"type": "ramp", "t0": 1.0, "t1": 0.5, "F": 1.0}, "disturbance.t1", "> t0"),
        ({"type": "sine", "amplitude": 1.0, "frequency": 0.0}, "disturbance.frequency", "(0, inf) Hz"),
        ({"type": "none", "F": 1.0}, "disturbance.F", "unknown key"),
        ({"type": "sum"}, "disturbance.parts", "non-empty"),
        ({"type": "sum", "parts": [], "x": 1}, "disturbance.x", "unknown key"),
        ({"type": "sum", "parts": [{"type": "step", "t0": 0.1}]}, "disturbance.parts[0].F", "missing"),
        (
            {"type": "sum", "parts": [{"type": "none"}, {"type": "ramp", "t0": 1, "t1": 0, "F": 1}]},
            "disturbance.parts[1].t1",
            "> t0",
        ),
        ({"type": "sum", "parts": [1.0]}, "disturbance.parts[0]", "must be a table"),
        ({"type": "csv"}, "disturbance.path", "missing"),
        (3.0, "disturbance", "must be a table"),
    ],
)
def test_bad_configs(table: Any, key: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as exc:
        disturbance_from_config(table)
    assert exc.value.key == key
    assert fragment in exc.value.message


SIMPLE = {"step": StepForce, "ramp": RampForce, "sine": SineForce}
VALID = {
    "step": {"t0": 0.7, "F": 1000.0},
    "ramp": {"t0": 0.0, "t1": 1.0, "F": 1.0},
    "sine": {"amplitude": 1.0, "frequency": 1.0},
}
WRONG = st.sampled_from([math.nan, math.inf, -math.inf, "1", None, False, [1.0], {"a": 1}])


@st.composite
def bad_field(draw: st.DrawFn) -> tuple[dict[str, Any], str]:
    kind = draw(st.sampled_from(sorted(SIMPLE)))
    info = draw(st.sampled_from(fields_of(SIMPLE[kind])))
    bad = WRONG
    if info.lo is not None:
        bad = bad | st.floats(
            max_value=info.lo, exclude_max=not info.lo_open, allow_nan=False, allow_infinity=False
        )
    return {"type": kind, **VALID[kind], info.key: draw(bad)}, info.key


@settings(max_examples=100, deadline=None)
@given(case=bad_field(), prefix=st.sampled_from(["disturbance", "scenario.load"]))
def test_any_bad_value_names_its_key(case: tuple[dict[str, Any], str], prefix: str) -> None:
    table, key = case
    with pytest.raises(ConfigError) as exc:
        disturbance_from_config(table, prefix=prefix)
    # a ramp with t1 below the default t0 fails on t1 > t0 instead: still names a key
    assert exc.value.key in (f"{prefix}.{key}", f"{prefix}.t1")
    assert "must be" in exc.value.message


@settings(max_examples=50, deadline=None)
@given(
    kind=st.sampled_from(sorted(SIMPLE)), key=st.text("abcdefghijklmnopqrstuvwxyzF_", min_size=1, max_size=12)
)
def test_unknown_keys(kind: str, key: str) -> None:
    assume(key not in {i.key for i in fields_of(SIMPLE[kind])} | {"type"})
    with pytest.raises(ConfigError) as exc:
        disturbance_from_config({"type": kind, **VALID[kind], key: 0.0})
    assert exc.value.key == f"disturbance.{key}" and "unknown key" in exc.value.message
