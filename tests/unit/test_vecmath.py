"""The plant's vectorisable exp and tanh (ehservo.plant.vecmath) against numpy's, over their whole range."""

from __future__ import annotations

import numba
import numpy as np

from ehservo.plant import vecmath


@numba.njit
def _each(f, xs):  # type: ignore[no-untyped-def]
    out = np.empty_like(xs)
    for i in range(xs.size):
        out[i] = f(xs[i])
    return out


def _ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b) / np.spacing(np.maximum(np.abs(b), 5e-324))


def test_exp_within_one_ulp_down_to_subnormals() -> None:
    rng = np.random.default_rng(18)
    xs = np.concatenate([-rng.uniform(0, 1, 200_000) ** 3 * 750, -(10.0 ** rng.uniform(-320, 3, 200_000)),
                         [0.0, -0.0, -708.4, -745.0, -745.2, -746.0, -1e300, -np.inf]])
    assert np.max(_ulps(_each(vecmath.exp_nonpos, xs), np.exp(xs))) <= 1.0
    assert np.max(_ulps(_each(vecmath.expm1_nonpos, xs), np.expm1(xs))) <= 1.0


def test_tanh_within_three_ulp_and_odd() -> None:
    rng = np.random.default_rng(19)
    ys = np.concatenate([rng.normal(0, 3, 200_000), (10.0 ** rng.uniform(-320, 3, 200_000)),
                         [0.0, 1e-300, 0.3, 0.35, 20.0, 1e300, np.inf]])
    t = _each(vecmath.tanh, ys)
    assert np.max(_ulps(t, np.tanh(ys))) <= 3.0
    assert np.array_equal(_each(vecmath.tanh, -ys), -t)
    assert np.all(np.abs(t) <= 1.0)


def test_nan_propagates() -> None:
    nan = np.array([np.nan])
    for f in (vecmath.exp_nonpos, vecmath.expm1_nonpos, vecmath.tanh):
        assert np.isnan(_each(f, nan)[0])
