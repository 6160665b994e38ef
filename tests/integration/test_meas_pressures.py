"""A law reads the measured chamber pressures p_A, p_B end to end (issue 21).

A user's law in a file of its own (``pfb_user.py`` with its C ``pfb_user.c`` beside it, in
the test's tmp dir) adds a pressure-feedback term u = −k_p·(p_A − alpha·p_B) [V] from
``m.p_A``, ``m.p_B``; next to the package's PID on the single-rod plant under the ``rig``
sensing profile (two chamber transducers) it runs, and

- its logged signal is, sample for sample and bit for bit, the formula on the pressures the
  chain measured (``acquire`` on the logged plant outputs), and those readings are the
  true chamber pressures plus the profile's offsets within the converter's noise;
- under ``sensing.pressure.mode = "load"`` (one differential transducer) it is refused in
  one line naming the fix;
- exported as C (its own .c reading ``m->p_A``, ``m->p_B``) it equals the simulation.
"""

from __future__ import annotations

import shutil
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ehservo.errors import ConfigError
from ehservo.export import c as cexport
from ehservo.scenario import load_scenario
from ehservo.sensing.chain import N_CHAIN_STATE, acquire

#: the law's pressure gain [V/Pa]: 1 MPa of chamber-pressure difference gives 0.1 V
K_P = 1e-7
#: t_end of the runs [s]: the first move of the paper's reference
T_END = 0.6
#: the rig profile's offsets of the two transducers [Pa] (sensing/profiles/rig.toml)
RIG_OFFSET_A, RIG_OFFSET_B = 1.6e4, -1.6e4
#: bound on a reading's error about the true pressure plus offset [Pa]: 6 sigma of the 8 kPa noise, plus one
#: ADC count (244 Pa) and the 1 kHz transducer lag's error on the fastest pressure change of the run
READING_TOL = 6 * 8e3 + 244.0 + 2e5

PFB_PY = """\
    import dataclasses
    from typing import NamedTuple

    import numpy as np

    from ehservo.extend import CompileContext, Law, Meas, Signal, jit, param, validate


    @dataclasses.dataclass(frozen=True)
    class PFBConfig:
        k_p: float = param(1e-7, unit="V/Pa", lo=0.0, doc="pressure-feedback gain")
        alpha: float = param(1.0, unit="-", lo=0.0, lo_open=True, doc="area ratio A_B/A_A of the cylinder")

        def __post_init__(self) -> None:
            validate(self, "controller.pfb-user")


    class PFBParams(NamedTuple):
        k_p: float
        alpha: float


    @jit
    def pfb_step(p: PFBParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
        u = -p.k_p * (m.p_A - p.alpha * m.p_B)
        sig[0] = u
        return u


    class PressureFeedback(Law):
        \"\"\"Damping from the measured chamber pressures (its C is pfb_user.c beside this file).\"\"\"

        name = "pfb-user"
        Config = PFBConfig
        signals = (Signal("u_pfb", "V", "pressure feedback -k_p*(p_A - alpha*p_B)"),)
        n_state = 0
        needs = frozenset({"p_A", "p_B"})
        step = pfb_step

        @classmethod
        def compile(cls, config: PFBConfig, ctx: CompileContext) -> PFBParams:
            return PFBParams(config.k_p, config.alpha)
"""

PFB_C = """\
    /* C of the user's law "pfb-user" (pfb_user.py): a line-by-line port of pfb_step. */
    static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
    {
        const double u = -p->k_p * (m->p_A - p->alpha * m->p_B);
        (void)s;
        sig[0] = u;
        return u;
    }
"""


@pytest.fixture
def pfb(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """The user's law module pfb_user.py (and pfb_user.c beside it), importable; forgotten afterwards."""
    d = tmp_path / "userpkg"
    d.mkdir()
    (d / "pfb_user.py").write_text(textwrap.dedent(PFB_PY), encoding="utf-8")
    (d / "pfb_user.c").write_text(textwrap.dedent(PFB_C), encoding="utf-8")
    monkeypatch.syspath_prepend(str(d))
    sys.modules.pop("pfb_user", None)
    yield "pfb_user"
    sys.modules.pop("pfb_user", None)


def _sets(alpha: float, *extra: str) -> list[str]:
    return ["plant.model=single-rod", "sensing.profile=rig", f"sim.t_end={T_END}",
            'controller.laws=["pfb_user:PressureFeedback", "pid"]', f"controller.pfb-user.k_p={K_P}",
            f"controller.pfb-user.alpha={alpha!r}", *extra]


def _alpha() -> float:
    return load_scenario("paper-nominal", ["plant.model=single-rod"]).sensing_plant_figures()[2]


def _channels(sc: object, r: object) -> list[object]:
    """The chain's Channels of every sample: the logged plant outputs through the compiled chain (as the kernel)."""
    n = r["t"].size  # type: ignore[index]
    cc = sc.controller.compile(sc.design_model_numbers(), n, sc.sensing,  # type: ignore[attr-defined]
                               *sc.sensing_plant_figures())  # type: ignore[attr-defined]
    cs = np.zeros(N_CHAIN_STATE)
    outs = np.column_stack([r[o.name] for o in sc.plant_model.outputs])  # type: ignore[attr-defined,index]
    return [acquire(cc.sensor.chain, cs, k, tuple(float(v) for v in outs[k])) for k in range(n)]


def test_a_law_reads_the_measured_chamber_pressures(pfb: str) -> None:
    alpha = _alpha()
    assert 0.0 < alpha < 1.0  # a single-rod cylinder: the rod side is the smaller area
    sc = load_scenario("paper-nominal", _sets(alpha))
    assert {"p_A", "p_B"} <= sc.sensing.measured
    r = sc.run()
    assert r.ok
    ch = _channels(sc, r)
    p_A = np.array([c.p_A for c in ch])
    p_B = np.array([c.p_B for c in ch])
    assert np.array_equal(np.array([c.x for c in ch]), r["x_meas"])  # the same chain as the run's
    # the readings: the true chamber pressures plus the profile's offsets, within noise, count and lag
    assert np.max(np.abs(p_A - r["p_A"] - RIG_OFFSET_A)) < READING_TOL
    assert np.max(np.abs(p_B - r["p_B"] - RIG_OFFSET_B)) < READING_TOL
    # and p_L is their combination, as before p_A and p_B were kept
    assert np.array_equal(np.array([c.p_L for c in ch]), p_A - alpha * p_B)
    # the law's signal is the formula on them, bit for bit; it is a real term of the command (> 0.1 V)
    want = -K_P * (p_A - alpha * p_B)
    assert np.array_equal(r["u_pfb"], want)
    assert np.max(np.abs(want)) > 0.1


def test_a_profile_without_chamber_transducers_is_refused(pfb: str) -> None:
    for mode in ("load", "none"):
        with pytest.raises(ConfigError) as err:
            load_scenario("paper-nominal", _sets(_alpha(), f"sensing.pressure.mode={mode}"))
        msg = str(err.value)
        assert "\n" not in msg
        assert msg.startswith("sensing.pressure.mode:"), msg
        assert "law 'pfb-user' reads measured chamber pressure A (p_A), measured chamber pressure B (p_B)" in msg
        assert 'set sensing.pressure.mode = "chambers"' in msg


def test_meas_defaults_keep_positional_construction() -> None:
    from ehservo.control.base import Meas
    from ehservo.estimators.base import Channels

    m = Meas(0.0, 0.0, 1e-3, 0.0, 0.0, 2e5, 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert np.isnan(m.p_A) and np.isnan(m.p_B)
    assert Meas._fields[-2:] == ("p_A", "p_B")
    c = Channels(0.0, 0.0, 1e-3, np.nan, np.nan, 2e5)
    assert np.isnan(c.p_A) and np.isnan(c.p_B)


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs the system C compiler 'cc'")
def test_the_c_export_reads_them_bit_for_bit(pfb: str, tmp_path: Path) -> None:
    alpha = _alpha()
    sc = load_scenario("paper-nominal", _sets(alpha))
    ex = cexport.generate(sc)
    inputs = [m.name for s in ex.structs if s.name == "inputs" for m in s.members]
    assert inputs == [n for n, _, _ in (*cexport.INPUTS, *cexport.PRESSURE_INPUTS)]
    assert set(ex.needed) >= {"x", "p_A", "p_B"}
    assert "m->p_A" in ex.files[f"{ex.prefix}.c"] and "c.p_A = in->p_A;" in ex.files[f"{ex.prefix}.c"]
    cexport.write(ex, tmp_path / "src")
    ctrl = cexport.CController(cexport.compile_shared(tmp_path / "src", ex), ex, record=True)
    r = sc.run()
    ch = _channels(sc, r)
    n = r["t"].size
    ref = np.asarray(sc.reference.evaluate(np.arange(n) * sc.controller.Ts), float)
    for k, c in enumerate(ch):
        ctrl.step_inputs(c.x, c.v, c.a, c.p_L, ref[0, k], ref[1, k], ref[2, k], ref[3, k], c.p_A, c.p_B)
    got = ctrl.recorded()
    assert np.array_equal(got["u_pfb"], r["u_pfb"])
    assert np.array_equal(got["u_cmd"], r["u_cmd"])
    assert np.array_equal(got["u_applied"], r["u"])


def test_an_export_without_them_keeps_its_inputs() -> None:
    ex = cexport.generate(load_scenario("paper-nominal", ["sim.t_end=0.01"]))
    names = [m.name for s in ex.structs if s.name == "inputs" for m in s.members]
    assert names == [n for n, _, _ in cexport.INPUTS]
    assert "c.p_A = (double)NAN;" in ex.files[f"{ex.prefix}.c"]


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs the system C compiler 'cc'")
def test_the_native_closed_loop_fmu_fills_them(pfb: str, tmp_path: Path) -> None:
    """The native FMU's C chain (sensing/chain.c) hands p_A, p_B to the law's C: the run, bit for bit."""
    pytest.importorskip("fmpy", reason="the FMU is verified with FMPy (pip install 'ehservo[fmu]')")
    from test_fmu_native import simulate_isolated

    from ehservo.export import fmu_native_xml
    from ehservo.export.fmu_interface import write

    sc = load_scenario("paper-nominal", _sets(_alpha()))
    r = sc.run()
    ex = fmu_native_xml.generate(sc, closed_loop=True)
    write(ex, tmp_path / "out")
    fmu = tmp_path / "closed_loop.fmu"
    shutil.move(tmp_path / "out" / "closed_loop.fmu", fmu)
    res = simulate_isolated(fmu, r, sc.controller.Ts, {"F_ext": r["F_ext"]}, ["x", "u_cmd", "u_pfb"],
                            tmp_path / "cwd")
    assert np.array_equal(res["x"], r["x"])
    # the controller's outputs at a communication point are those of the sample just before it
    assert np.array_equal(res["u_pfb"][1:], r["u_pfb"][:-1])
    assert np.array_equal(res["u_cmd"][1:], r["u_cmd"][:-1])


def test_ehservo_laws_names_the_measured_pressures_a_law_reads(pfb: str) -> None:
    from ehservo.cli.laws import describe_law

    text = "\n".join(describe_law("pfb_user:PressureFeedback"))
    assert "reads as measured (sensing.pressure.mode = 'chambers'): p_A, p_B" in text
    assert "reads as measured" not in "\n".join(describe_law("smc"))


def test_the_extension_module_offers_the_estimator_check() -> None:
    from ehservo import extend
    from ehservo.estimators.direct import Direct

    assert extend.PASS_THROUGH == ("p_A", "p_B")
    assert extend.check_estimator(Direct).passed
