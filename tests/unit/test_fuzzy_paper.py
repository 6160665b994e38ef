"""The paper's fuzzy PI map (section 5, Fig. 3-4): closed-form values, symmetry, slopes,
monotonicity (and where the reconstruction is *not* monotone), table file, figures."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.fuzzy import (
    N_DU,
    N_E1,
    N_E2,
    fuzzy_table,
    paper_fuzzy_pi,
    plot_membership,
    plot_surface,
    write_fuzzy_table,
)
from ehservo.fuzzy import paper as paper_mod

SLOPE_H = 1e-4


@pytest.fixture(scope="module")
def system():
    return paper_fuzzy_pi()


def test_scaling_constants_from_section_6():
    assert (N_E1, N_E2, N_DU) == (1667.0, 50.0, 0.008)


def test_corner_values_are_the_exact_centroids(system):
    # At a corner one rule fires fully and the others not at all, so du is the centroid
    # of one consequent. PB = Triangle(1/3, 1, 5/3) truncated to [-1, 1] is the right
    # triangle rising from 1/3 to 1: centroid (1/3 + 1 + 1)/3 = 7/9, not 1. P is the
    # whole triangle (-1/3, 1/3, 1): centroid 1/3.
    assert system(-1.0, -1.0) == pytest.approx(7 / 9, abs=1e-15)
    assert system(-1.0, 1.0) == pytest.approx(1 / 3, abs=1e-15)
    assert system(1.0, -1.0) == pytest.approx(-1 / 3, abs=1e-15)
    assert system(1.0, 1.0) == pytest.approx(-7 / 9, abs=1e-15)


def test_origin_and_odd_symmetry(system):
    assert abs(system(0.0, 0.0)) < 1e-15
    rng = np.random.default_rng(0)
    e, ce = rng.uniform(-1, 1, (2, 2000))
    np.testing.assert_allclose(system.evaluate(-e, -ce), -system.evaluate(e, ce), atol=1e-15, rtol=0)


def test_slopes_near_the_origin(system):
    """docs/design-notes.md §3.4: ≈ -0.25 in E and ≈ -0.03 in CE. Exactly: -1/4 and -1/36."""
    h = SLOPE_H
    d_e = (system(h, 0.0) - system(-h, 0.0)) / (2 * h)
    d_ce = (system(0.0, h) - system(0.0, -h)) / (2 * h)
    # The map is piecewise smooth with a kink through the origin, so the central
    # difference is accurate to O(h) only.
    assert d_e == pytest.approx(-0.25, abs=2 * h)
    assert d_ce == pytest.approx(-1 / 36, abs=2 * h)
    print(f"slopes at the origin: d du/dE = {d_e:.7f}, d du/dCE = {d_ce:.7f}")


def test_strictly_decreasing_in_e(system):
    g = np.linspace(-1, 1, 201)
    z = system.evaluate(g[:, None], g[None, :])
    assert np.diff(z, axis=0).max() < 0.0


def test_decreasing_in_ce_except_where_the_reconstruction_bends_back(system):
    """Non-increasing in CE wherever E·CE >= 0 or |CE| <= |E|.

    Elsewhere (CE opposing a larger E) the min-AND map rises slightly with CE: with
    E = -0.6 and CE > 0.6 only the (N,N)->PB and (P,N)->N strengths change, both equal
    to μ_N(CE), and losing N mass outweighs losing PB mass. The largest rise is ~0.004
    (0.5 % of the output range). Of the operator choices only product AND with product
    implication gives a map monotone in both inputs. Reported, not hidden.
    """
    g = np.linspace(-1, 1, 201)
    z = system.evaluate(g[:, None], g[None, :])
    e = g[:, None] * np.ones((1, g.size - 1))
    c0, c1 = g[None, :-1], g[None, 1:]
    ok = (e * c0 >= 0) & (e * c1 >= 0) | (np.maximum(abs(c0), abs(c1)) <= abs(e))
    assert np.diff(z, axis=1)[ok].max() <= 0.0
    # The counterexample, exactly: du(-0.6, 1) > du(-0.6, 0.6).
    assert system(-0.6, 1.0) - system(-0.6, 0.6) == pytest.approx(0.0037037037, abs=1e-9)
    prod = paper_fuzzy_pi(and_op="product", implication="product")
    zp = prod.evaluate(g[:, None], g[None, :])
    assert np.diff(zp, axis=1).max() < 0.0 and np.diff(zp, axis=0).max() < 0.0


def test_table_grid_and_values(system):
    e, ce, du = fuzzy_table(5)
    assert e.shape == ce.shape == du.shape == (5, 5)
    np.testing.assert_allclose(e[:, 0], np.linspace(-1, 1, 5))
    np.testing.assert_allclose(ce[0, :], np.linspace(-1, 1, 5))
    assert du[0, 0] == pytest.approx(7 / 9, abs=1e-15)
    assert du[2, 3] == system(0.0, 0.5)
    for bad in (1, 0, 2.5, True):
        with pytest.raises(ConfigError) as exc:
            fuzzy_table(bad)
        assert exc.value.key == "n"
        assert ">= 2" in exc.value.message


def test_write_table_roundtrip_and_atomic_replace(tmp_path: Path):
    path = tmp_path / "sub" / "fuzzy.csv"
    write_fuzzy_table(path, 7)
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["E", "CE", "du"]
    data = np.array(rows[1:], dtype=float)
    e, ce, du = fuzzy_table(7)
    np.testing.assert_array_equal(data[:, 0], e.ravel())
    np.testing.assert_array_equal(data[:, 1], ce.ravel())
    np.testing.assert_array_equal(data[:, 2], du.ravel())  # 17 digits: exact round trip
    assert sorted(p.name for p in path.parent.iterdir()) == ["fuzzy.csv"]


def test_write_table_failure_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    path = tmp_path / "fuzzy.csv"
    path.write_text("old\n")

    def boom(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(paper_mod.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_fuzzy_table(path, 3)
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["fuzzy.csv"]  # temp file removed
    monkeypatch.setattr(paper_mod.os, "replace", os.replace)


def test_reconstruction_is_configurable():
    narrow = paper_fuzzy_pi(half_width=0.5)
    # PB = Triangle(0.5, 1, 1.5) truncated: centroid (0.5 + 1 + 1)/3.
    assert narrow(-1.0, -1.0) == pytest.approx(2.5 / 3, abs=1e-15)
    with pytest.raises(ConfigError) as exc:
        paper_fuzzy_pi(centres=(-1.0, 0.0, 1.0))
    assert exc.value.key == "fuzzy.centres"
    with pytest.raises(ConfigError) as exc:
        paper_fuzzy_pi(half_width=0.0)
    assert exc.value.key == "fuzzy.half_width"
    assert paper_fuzzy_pi(defuzz="bisector")(-1.0, -1.0) == pytest.approx(1 / 3 + (2 / 3) / np.sqrt(2))


def test_figures(system, tmp_path: Path):
    fig3 = plot_membership(system)
    axes = fig3.get_axes()
    assert [ax.get_xlabel() for ax in axes] == ["E", "CE", "du"]
    assert all(ax.get_title() for ax in axes)
    labels = {t.get_text() for ax in axes for t in ax.texts}
    assert {"N", "P", "NB", "PB"} <= labels
    fig4 = plot_surface(system, n=11)
    ax = fig4.get_axes()[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("E", "CE")
    fig4c = plot_surface(system, n=11, kind="contour")
    for i, fig in enumerate((fig3, fig4, fig4c)):
        out = tmp_path / f"f{i}.png"
        fig.savefig(out)
        assert out.stat().st_size > 10_000
    with pytest.raises(ConfigError):
        plot_surface(system, kind="bar")
