"""Parameter sets: the paper's Table 1, strict validation, derived quantities."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ehservo.errors import ConfigError
from ehservo.plant.symmetric import Symmetric, SymmetricParams

TABLE1 = {
    "P_s": 1.034e7, "V_t": 6.535e-5, "beta_e": 1e9, "A": 3.2673e-4, "C_tp": 2e-12, "C_d": 0.6, "w": 0.022,
    "rho": 840.0, "m": 24.0, "k": 16010.0, "F_s": 260.0, "F_c": 200.0, "sigma_2": 60.0, "sigma_0": 1.2e6,
    "sigma_1": 300.0, "v_s": 0.1,
}
REQUIRED = [*TABLE1, "k_v", "omega_v", "xi_v"]


def test_default_is_table1(plant: SymmetricParams) -> None:
    for sym, value in TABLE1.items():
        assert plant[sym] == value, sym
    assert plant["k_v"] == 5e-5
    assert plant["omega_v"] == pytest.approx(2 * math.pi * 250)
    assert plant["xi_v"] == 0.7
    assert plant["u_max"] == 10.0


def test_every_symbol_addressable_and_documented(plant: SymmetricParams) -> None:
    syms = plant.symbols()
    for s in REQUIRED:
        assert s in syms
    for row in plant.describe():
        assert row["unit"] and row["range"] and row["source"], row


def test_derived_quantities_match_design_notes(plant: SymmetricParams) -> None:
    dm = Symmetric.design_model(plant)
    assert plant["V_t"] / plant["A"] == pytest.approx(0.2, rel=1e-3)  # stroke
    assert plant["P_s"] * plant["A"] == pytest.approx(3378, rel=1e-3)  # stall force
    assert dm.omega_h == pytest.approx(521.8, rel=1e-4)
    assert dm.a1 == pytest.approx(8.166e4, rel=1e-3)
    assert dm.a2 == pytest.approx(2.729e5, rel=1e-3)
    assert dm.a3 == pytest.approx(122.4, rel=1e-3)  # corrected: no /m
    assert float(dm.b(0.0)) / plant["k_v"] == pytest.approx(1.2204e9, rel=1e-4)
    poles = sorted(dm.poles(), key=lambda z: z.real)
    assert poles[0].real == pytest.approx(-61.06, rel=1e-3)
    assert abs(poles[0].imag) == pytest.approx(518.8, rel=1e-3)
    assert poles[2].real == pytest.approx(-0.2993, rel=1e-3)


def test_corrected_disturbance_break_even(plant: SymmetricParams) -> None:
    # docs/design-notes.md §2: a constant force F gives |d| = a3/m·F; it equals K = 3500 at ≈ 686 N
    dm = Symmetric.design_model(plant)
    assert 3500.0 / (dm.a3 / dm.m) == pytest.approx(686, rel=2e-3)
    assert abs(float(dm.disturbance(1000.0, 0.0))) == pytest.approx(5.10e3, rel=1e-2)


def test_overrides_and_unknown_symbol(plant: SymmetricParams) -> None:
    p2 = plant.with_overrides({"k_v": 4e-5, "m": 30})
    assert p2["k_v"] == 4e-5 and p2["m"] == 30.0 and isinstance(p2["m"], float)
    assert plant["k_v"] == 5e-5  # frozen original untouched
    with pytest.raises(ConfigError, match=r"plant\.kv: unknown key; did you mean 'plant\.k_v'"):
        plant.with_overrides({"kv": 1.0})


@pytest.mark.parametrize(
    "sym,value,match",
    [
        ("m", -1.0, r"plant\.m: must be a finite number in \(0, inf\) kg"),
        ("m", float("nan"), r"plant\.m: must be a finite number"),
        ("P_s", float("inf"), r"plant\.P_s"),
        ("C_d", 1.5, r"plant\.C_d: must be a finite number in \(0, 1\]"),
        ("k", "stiff", r"plant\.k: must be a finite number .* got 'stiff'"),
        ("friction_model", "coulomb", r"plant\.friction_model: must be one of 'lugre', 'static'"),
        ("F_s", 100.0, r"plant\.F_s: static friction must be >= Coulomb"),
        ("m", True, r"plant\.m"),
    ],
)
def test_bad_values_name_the_field(plant: SymmetricParams, sym: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        plant.with_overrides({sym: value})


@given(st.sampled_from(sorted(TABLE1)), st.one_of(st.just(float("nan")), st.floats(max_value=-1e-9)))
def test_negative_or_nan_physical_parameters_rejected(sym: str, value: float) -> None:
    plant = SymmetricParams.default()
    with pytest.raises(ConfigError, match=rf"plant\.{sym}"):
        plant.with_overrides({sym: value})


def test_toml_file_roundtrip_and_errors(tmp_path, plant: SymmetricParams) -> None:  # type: ignore[no-untyped-def]
    lines = []
    for group, table in plant.to_mapping().items():
        lines.append(f"[{group}]")
        lines += [f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"' for k, v in table.items()]
    f = tmp_path / "p.toml"
    f.write_text("\n".join(lines))
    assert SymmetricParams.from_toml(f) == plant
    f.write_text("[valve\nk_v = 1")
    with pytest.raises(ConfigError, match="malformed TOML"):
        SymmetricParams.from_toml(f)
    f.write_text("[valve]\nkv = 1e-5")
    with pytest.raises(ConfigError, match="did you mean"):
        SymmetricParams.from_toml(f)
    with pytest.raises(ConfigError, match="cannot read"):
        SymmetricParams.from_toml(tmp_path / "missing.toml")


def test_vector_uses_same_symbols(plant: SymmetricParams) -> None:
    v = plant.vector()
    for sym in TABLE1:
        assert getattr(v, sym) == plant[sym]
    assert v.friction_model == 0.0
