"""``ehservo export c``: the generated C controller compiles cleanly and reproduces the simulation.

For each case the export is compiled with the system ``cc`` (``-std=c99 -Wall -Wextra -Werror
-pedantic -O2 -fPIC -shared``), loaded with ctypes (structs mirrored from the same member lists
the header is written from, checked against the compiler's sizeof/offsetof), and

1. driven open loop with the measurements of a full compiled Python run (the plant outputs
   x, v, a, p_L and the reference x_d..j_d of every sample): u_cmd, u and every controller
   signal agree sample by sample (required ≤ 1e-12 V; measured: bit for bit);
2. closed loop: the C controller drives the simulated plant
   (``simulate_reference(sc, solver="fixed", controller=...)``): the states and every
   registered metric agree with the compiled Python run (required 1e-9 relative; measured:
   identical).

Also: every file compiles under a stricter warning set, the host example program gives the same
commands, a user law exports through a registered emitter, a law without one fails with a
message saying how to add one, the fuzzy engine's other operators match the Python engine, and
the command line writes all files or none.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest

from ehservo._jit import jit
from ehservo.analysis.metrics import scalar_metrics
from ehservo.cli import codes, main
from ehservo.config.fields import param, validate
from ehservo.control.base import CompileContext, Law, Meas
from ehservo.errors import ConfigError
from ehservo.export import c as cexport
from ehservo.fuzzy import (
    Gaussian,
    LeftShoulder,
    LinguisticVariable,
    MamdaniSystem,
    RightShoulder,
    Rule,
    Trapezoid,
    Triangle,
    fresh_workspace,
    infer2,
)
from ehservo.fuzzy.membership import Bell, Gaussian2, PiShape, Sigmoid, SShape, ZShape
from ehservo.plant.base import Signal
from ehservo.scenario import load_scenario
from ehservo.sim.engine import simulate_reference
from ehservo.sim.result import Result

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs the system C compiler 'cc'")

#: the requirement of the issue
U_TOL = 1e-12
#: closed loop: metrics and states relative to the compiled Python run
CLOSED_RTOL = 1e-9

CASES: dict[str, tuple[str, tuple[str, ...]]] = {
    "nominal-smc+fb": ("paper-nominal", ()),
    "disturbance-smc+fb": ("paper-disturbance", ()),
    "nominal-smc": ("paper-nominal", ("controller.type=smc",)),
    "disturbance-smc": ("paper-disturbance", ("controller.type=smc",)),
    "disturbance-pid": ("paper-disturbance", ("controller.type=pid",)),
    "chirp-open-loop": ("chirp-open-loop", ()),
    # the sensor stage's other sources, quantisation, the other switching functions and b_hat rule
    "pressure-sat-every3": ("paper-disturbance", ("controller.estimator.type=pressure",
                                                  "controller.smc.switching=sat", "controller.fuzzy-pi.fuzzy_every=3")),
    # the fuzzy PI with the lookup table the scenario configures (what a PLC would run)
    "fuzzy-table-21": ("paper-disturbance", ("controller.fuzzy-pi.table_n=21",)),
    "differentiator-quantised-sgn": ("paper-disturbance", ("controller.estimator.type=differentiator",
                                                           "sensing.position.resolution=1e-6",
                                                           "controller.smc.switching=sgn",
                                                           "controller.smc.b_hat=geometric-mean")),
}
#: cases also run closed loop (the open-loop chirp's loop is trivially the same; the others cover every law)
CLOSED = ("nominal-smc+fb", "disturbance-smc+fb", "nominal-smc", "disturbance-smc", "disturbance-pid",
          pytest.param("chirp-open-loop", marks=pytest.mark.slow), "fuzzy-table-21", "differentiator-quantised-sgn")


@dataclasses.dataclass
class Built:
    sc: Any
    export: cexport.CExport
    src: Path
    lib: Path
    run: Result


def _build(tmp: Path, scenario: str, sets: tuple[str, ...], prefix: str = cexport.DEFAULT_PREFIX) -> Built:
    sc = load_scenario(scenario, sets)
    ex = cexport.generate(sc, prefix=prefix)
    src = tmp / "src"
    cexport.write(ex, src)
    lib = cexport.compile_shared(src, ex, tmp / f"lib{prefix}.so")
    return Built(sc, ex, src, lib, sc.run())


@pytest.fixture(scope="module", params=sorted(CASES))
def built(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Built:
    scenario, sets = CASES[request.param]
    return _build(tmp_path_factory.mktemp(request.param), scenario, sets)


def _inputs(b: Built) -> np.ndarray:
    """Per sample: x, v, a, p_L of the run and x_d, v_d, a_d, j_d (rows of the engine's reference table)."""
    r = b.run
    n = r["t"].size
    ref = np.asarray(b.sc.reference.evaluate(np.arange(n) * b.sc.controller.Ts), float)
    assert np.array_equal(ref[0], r["x_ref"]) and np.array_equal(ref[1], r["v_ref"])
    return np.column_stack([r["x"], r["v"], r["a"], r["p_L"], *ref])


def _drive(b: Built) -> dict[str, np.ndarray]:
    ctrl = cexport.CController(b.lib, b.export, record=True)
    for row in _inputs(b):
        ctrl.step_inputs(*row)
    return ctrl.recorded()


def test_generated_files_and_api(built: Built) -> None:
    P = cexport.DEFAULT_PREFIX
    assert set(built.export.files) == {f"{P}.h", f"{P}.c", f"{P}_params.c", "example_main.c", "README.md",
                                       "scenario.json"}
    h = (built.src / f"{P}.h").read_text()
    assert f"int {P}_init({P}_state *s, const {P}_params *p);" in h
    assert f"void {P}_step({P}_state *s, const {P}_params *p, const {P}_inputs *in, {P}_outputs *out);" in h
    c = (built.src / f"{P}.c").read_text()
    for banned in ("malloc", "calloc", "free(", "#include <stdlib.h>", "#include <stdio.h>"):
        assert banned not in c
    # no file-scope objects: every 'static' in the algorithm is a function
    for line in c.splitlines():
        if line.startswith("static ") and "(" not in line:
            raise AssertionError(f"file-scope object: {line}")
    readme = (built.src / "README.md").read_text()
    for name, unit, _ in (*cexport.INPUTS, *built.export.outputs):
        assert f"| `{name}` | {unit} |" in readme
    assert f"Ts = {built.sc.controller.Ts:g} s" in readme


def test_layout_probe_checks_the_ctypes_mirror(built: Built) -> None:
    ctrl = cexport.CController(built.lib, built.export)
    assert hasattr(ctrl.lib, f"{built.export.prefix}_layout_probe")  # so the constructor compared every struct


def test_strict_warnings(built: Built) -> None:
    for name in (*built.export.library_sources, "example_main.c"):
        cmd = ["cc", *cexport.CFLAGS, *cexport.STRICT_WARNINGS, "-c", str(built.src / name), "-o", "/dev/null"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stderr


def test_u_matches_the_python_run_sample_by_sample(built: Built) -> None:
    got = _drive(built)
    r = built.run
    assert got["u_cmd"].size == r["t"].size
    du = float(np.max(np.abs(got["u_cmd"] - r["u_cmd"])))
    assert du <= U_TOL, f"max |du_cmd| = {du:.3g} V"
    assert np.max(np.abs(got["u"] - r["u"])) <= U_TOL
    # every controller signal the simulation logs, to the last bit on this host
    for name in got:
        if name in r.signals:
            scale = max(1.0, float(np.max(np.abs(r[name]))))
            assert np.max(np.abs(got[name] - r[name])) <= U_TOL * scale, name
    print(f"\nmax |du_cmd| = {du:.3g} V")  # reported with -s


@pytest.mark.parametrize("case", CLOSED)
def test_closed_loop_with_the_c_controller(case: str, tmp_path: Path) -> None:
    scenario, sets = CASES[case]
    b = _build(tmp_path, scenario, sets)
    ctrl = cexport.CController(b.lib, b.export, record=True)
    rc = simulate_reference(b.sc, solver="fixed", controller=ctrl)
    assert rc.ok, rc.message
    # simulate_reference logs a Python controller's u_cmd only: take its other signals from the C outputs
    signals = dict(rc.signals)
    for name, values in ctrl.recorded().items():
        if name in signals and name != "u":
            signals[name] = values
    rc = Result.create(signals, rc.units, b.sc, rc.status, rc.message)
    r = b.run
    for name in ("x", "v", "p_L", "x_v", "u", "u_cmd", "e1"):
        scale = max(float(np.max(np.abs(r[name]))), 1e-300)
        assert np.max(np.abs(rc[name] - r[name])) <= CLOSED_RTOL * scale, name
    ctx = b.sc.context()
    m_c, m_py = scalar_metrics(rc, ctx), scalar_metrics(r, ctx)
    assert m_c.keys() == m_py.keys()
    for key, v in m_py.items():
        if np.isfinite(v):
            assert abs(m_c[key] - v) <= CLOSED_RTOL * abs(v), (key, m_c[key], v)
        else:
            assert not np.isfinite(m_c[key]), key
    print(f"\n{case}: rms_e1 C {m_c['rms_e1']!r} vs Python {m_py['rms_e1']!r}")


def test_host_example_program(tmp_path: Path) -> None:
    b = _build(tmp_path, "paper-disturbance", ())
    exe = tmp_path / "example"
    P = b.export.prefix
    cmd = ["cc", *cexport.CFLAGS, str(b.src / "example_main.c"), str(b.src / f"{P}.c"), str(b.src / f"{P}_params.c"),
           "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True)
    rows = _inputs(b)
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in rows) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    u = np.loadtxt(out.splitlines())
    assert u.shape == (rows.shape[0], 2)
    assert np.max(np.abs(u[:, 1] - b.run["u_cmd"])) <= U_TOL


def test_prefix_names_every_symbol(tmp_path: Path) -> None:
    b = _build(tmp_path, "paper-nominal", ("controller.type=smc", "sim.t_end=0.1"), prefix="axis2")
    nm = subprocess.run(["nm", "-g", "--defined-only", str(b.lib)], capture_output=True, text=True)
    if nm.returncode == 0:
        syms = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
        assert {"axis2_init", "axis2_step", "axis2_params_default"} <= syms
        assert all(s.startswith("axis2_") for s in syms if not s.startswith("_")), syms
    ctrl = cexport.CController(b.lib, b.export)
    assert ctrl.params.smc.K == b.sc.controller.law("smc").K


def test_init_checks_parameters(tmp_path: Path) -> None:
    b = _build(tmp_path, "paper-nominal", ("sim.t_end=0.1",))
    ctrl = cexport.CController(b.lib, b.export)
    ctrl.params.fuzzy_pi.fuzzy_every = 0  # would divide by zero in the modulo
    with pytest.raises(ConfigError, match="parameter check"):
        ctrl.reset()


def test_bad_prefix_and_clashing_names() -> None:
    sc = load_scenario("paper-nominal")
    for bad in ("9lives", "int", "a-b", "ehs_x", "x" * 40):
        with pytest.raises(ConfigError, match="--prefix"):
            cexport.generate(sc, prefix=bad)


# --------------------------------------------------------------------------- a user's law and its emitter
@dataclasses.dataclass(frozen=True)
class PDConfig:
    Kp: float = param(400.0, unit="V/m", lo=0.0, doc="proportional gain")
    Kv: float = param(2.0, unit="V*s/m", lo=0.0, doc="velocity gain")

    def __post_init__(self) -> None:
        validate(self, "controller.pd-test")


class PDParams(NamedTuple):
    Kp: float
    Kv: float
    Kff: float


@jit
def pd_step(p: PDParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    u = -p.Kp * m.e1 - p.Kv * m.e2 + p.Kff * m.v_d
    state[0] += 1.0
    sig[0] = state[0]
    return u


class PDTest(Law):
    """A user's PD law with velocity feed-forward (defined in this file only)."""

    name = "pd-test"
    Config = PDConfig
    signals = (Signal("n_pd", "-", "samples counted by the law"),)
    n_state = 1
    step = pd_step

    @classmethod
    def compile(cls, config: PDConfig, ctx: CompileContext) -> PDParams:
        return PDParams(config.Kp, config.Kv, ctx.design.A / ctx.design.q_per_volt)


@cexport.register_emitter(PDTest)
def _emit_pd(config: PDConfig, p: PDParams, ctx: CompileContext) -> cexport.CLaw:
    return cexport.CLaw(
        params=(cexport.CField("Kp", p.Kp, unit="V/m"), cexport.CField("Kv", p.Kv, unit="V*s/m"),
                cexport.CField("Kff", p.Kff, unit="V*s/m")),
        state=(cexport.CField("n", 0.0),),
        body="""
            const double u = -p->Kp * m->e1 - p->Kv * m->e2 + p->Kff * m->v_d;
            s->n += 1.0;
            sig[0] = s->n;
            return u;
        """,
        uses=frozenset({"e1", "e2", "v_d"}),
    )


class NoEmitter(PDTest):
    """Same step, but no emitter registered (emitters are looked up by the exact class)."""

    name = "no-emitter"


def test_user_law_with_registered_emitter(tmp_path: Path) -> None:
    b = _build(tmp_path, "paper-nominal", ('controller.laws=["test_export_c:PDTest", "fuzzy-pi"]',))
    assert b.run.ok
    got = _drive(b)
    assert np.max(np.abs(got["u_cmd"] - b.run["u_cmd"])) <= U_TOL
    assert np.array_equal(got["n_pd"], b.run["n_pd"])
    assert set(b.export.needed) == {"x", "v", "x_d", "v_d"}


def test_law_without_emitter_says_how_to_add_one(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sc = load_scenario("paper-nominal", ('controller.laws=["test_export_c:NoEmitter"]',))
    with pytest.raises(ConfigError, match=r"law 'no-emitter' .* has no C emitter; register one with "
                                          r"ehservo\.export\.c\.register_emitter"):
        cexport.generate(sc)
    out = tmp_path / "o"
    code = main(["export", "c", "--scenario", "paper-nominal", "--set",
                 'controller.laws=["test_export_c:NoEmitter"]', "--out", str(out)])
    assert code == codes.USAGE
    assert "has no C emitter" in capsys.readouterr().err
    assert not out.exists()


# --------------------------------------------------------------------------- the fuzzy engine's other branches
def _probe_system(and_op: str, implication: str, aggregation: str, defuzz: str) -> MamdaniSystem:
    """Two inputs with every kind of input set; outputs with vertical edges; weights, don't-cares."""
    e = LinguisticVariable("E", (-1.0, 1.0), {
        "N": LeftShoulder(-0.6, 0.1), "Z": Gaussian(0.0, 0.3), "P": RightShoulder(-0.1, 0.5),
        "B": Bell(0.3, 2.5, 0.2), "S": Sigmoid(-9.0, 0.3), "ZS": ZShape(-0.7, 0.1),
    })
    ce = LinguisticVariable("CE", (-1.0, 1.0), {
        "N": Trapezoid(-1.0, -1.0, -0.4, 0.2), "P": Triangle(-0.3, 0.6, 1.0), "G2": Gaussian2(0.2, -0.2, 0.3, 0.1),
        "SS": SShape(-0.2, 0.7), "PI": PiShape(-0.9, -0.5, -0.1, 0.4),
    })
    du = LinguisticVariable("du", (-2.0, 2.0), {
        "NB": Trapezoid(-2.0, -2.0, -1.5, -0.5), "N": Triangle(-1.2, -0.6, 0.0), "Z": Triangle(-0.4, 0.0, 0.4),
        "P": Triangle(0.0, 0.0, 1.1), "PB": Trapezoid(0.6, 1.4, 2.0, 2.0),
    })
    rules = [
        Rule({"E": "N", "CE": "N"}, "PB"), Rule({"E": "N", "CE": "P"}, "P", 0.7),
        Rule({"E": "Z", "CE": "N"}, "Z"), Rule({"E": "Z", "CE": "P"}, "N", 0.5),
        Rule({"E": "P"}, "NB"), Rule({"CE": "P"}, "Z", 0.3), Rule({"E": "P", "CE": "N"}, "N"),
        Rule({"E": "B", "CE": "G2"}, "P", 0.8), Rule({"E": "S", "CE": "SS"}, "NB", 0.6),
        Rule({"E": "ZS", "CE": "PI"}, "PB"), Rule({"CE": "PI"}, "N", 0.4),
    ]
    return MamdaniSystem((e, ce), du, rules, and_op=and_op, implication=implication, aggregation=aggregation,
                         defuzz=defuzz)


@dataclasses.dataclass(frozen=True)
class ProbeConfig:
    and_op: str = param("min", choices=("min", "product"), doc="AND")
    implication: str = param("min", choices=("min", "product"), doc="implication")
    aggregation: str = param("max", choices=("max", "sum"), doc="aggregation")
    defuzz: str = param("centroid", choices=("centroid", "bisector", "mom"), doc="defuzzification")

    def __post_init__(self) -> None:
        validate(self, "controller.fz-probe")


class ProbeParams(NamedTuple):
    fz: Any


@jit
def probe_step(p: ProbeParams, state: np.ndarray, m: Meas, sig: np.ndarray) -> float:
    return infer2(p.fz, m.e1, m.e2)


class FuzzyProbe(Law):
    """Outputs the fuzzy system's value at (E, CE) = (e1, e2) (exercises the C inference engine)."""

    name = "fz-probe"
    Config = ProbeConfig
    step = probe_step

    @classmethod
    def compile(cls, config: ProbeConfig, ctx: CompileContext) -> ProbeParams:
        return ProbeParams(_probe_system(**dataclasses.asdict(config)).compile())


@cexport.register_emitter(FuzzyProbe)
def _emit_probe(config: ProbeConfig, p: ProbeParams, ctx: CompileContext) -> cexport.CLaw:
    fz_params, fz_state = cexport.fuzzy_fields("fz", p.fz)
    return cexport.CLaw(params=fz_params, state=fz_state, support=("mamdani",), uses=frozenset({"e1", "e2"}),
                        body="return ehs_fz_infer2(&p->fz, p->fz_ftab, p->fz_itab, s->fz_work, m->e1, m->e2);")


@pytest.mark.parametrize("defuzz", ["centroid", "bisector", "mom"])
@pytest.mark.parametrize("ops", [("min", "min", "max"), ("product", "product", "max"), ("min", "min", "sum"),
                                 ("product", "min", "sum"), ("min", "product", "sum")])
def test_fuzzy_engine_matches_python(ops: tuple[str, str, str], defuzz: str, tmp_path: Path) -> None:
    and_op, implication, aggregation = ops
    sets = ['controller.laws=["test_export_c:FuzzyProbe"]', f'controller.fz-probe.and_op="{and_op}"',
            f'controller.fz-probe.implication="{implication}"', f'controller.fz-probe.aggregation="{aggregation}"',
            f'controller.fz-probe.defuzz="{defuzz}"', "sim.t_end=0.01"]
    sc = load_scenario("paper-nominal", sets)
    ex = cexport.generate(sc)
    cexport.write(ex, tmp_path)
    ctrl = cexport.CController(cexport.compile_shared(tmp_path, ex), ex)
    rng = np.random.default_rng(7)
    breaks = np.array([-1.0, -0.6, -0.4, -0.3, -0.1, 0.0, 0.1, 0.2, 0.5, 0.6, 1.0])
    pts = [*rng.uniform(-1.3, 1.3, (400, 2)), *((a, c) for a in breaks for c in breaks), (np.nan, 0.2)]
    fz = fresh_workspace(_probe_system(and_op, implication, aggregation, defuzz).compile())
    for E, CE in pts:
        want = infer2(fz, float(E), float(CE))
        got = ctrl.step_inputs(E, CE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).u_cmd
        assert (np.isnan(want) and np.isnan(got)) or got == want, (E, CE, got, want)


#: a test system of our own in MATLAB's .fis form: smooth input sets, product inference, weights
FIS = """\
[System]
Name='export-test'
Type='mamdani'
Version=2.0
NumInputs=2
NumOutputs=1
NumRules=4
AndMethod='prod'
OrMethod='max'
ImpMethod='prod'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='E'
Range=[-2 2]
NumMFs=2
MF1='N':'gbellmf',[2 2 -2]
MF2='P':'sigmf',[3 0]

[Input2]
Name='CE'
Range=[-1 1]
NumMFs=2
MF1='N':'zmf',[-1 0.5]
MF2='P':'gaussmf',[0.4 0.5]

[Output1]
Name='du'
Range=[-1 1]
NumMFs=3
MF1='NB':'trapmf',[-1 -1 -0.6 -0.1]
MF2='Z':'trimf',[-0.4 0 0.4]
MF3='PB':'trimf',[0.1 1 1]

[Rules]
1 1, 3 (1) : 1
1 2, 2 (0.5) : 1
2 1, 2 (1) : 1
2 2, 1 (1) : 1
"""


def test_fuzzy_system_from_a_fis_file(tmp_path: Path) -> None:
    fis = tmp_path / "export-test.fis"
    fis.write_text(FIS)
    b = _build(tmp_path, "paper-disturbance", (f'controller.fuzzy-pi.system="{fis}"',))
    assert b.run.ok
    got = _drive(b)
    assert np.max(np.abs(got["u_cmd"] - b.run["u_cmd"])) <= U_TOL
    assert np.array_equal(got["u_fb"], b.run["u_fb"])
    assert "export-test" in (b.src / "README.md").read_text()
    assert ".E_lo = -2.0," in (b.src / f"{b.export.prefix}_params.c").read_text()


# --------------------------------------------------------------------------- command line
def test_cli_export_c(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    code = main(["export", "c", "--scenario", "paper-disturbance", "--set", "controller.smc.K=3000", "--out", str(out),
                 "--prefix", "servo"])
    stdout = capsys.readouterr().out
    assert code == codes.OK
    assert {p.name for p in out.iterdir()} == {"servo.h", "servo.c", "servo_params.c", "example_main.c", "README.md",
                                               "scenario.json"}
    assert ".K = 3000.0," in (out / "servo_params.c").read_text()
    assert "needs the measurements: x (position)" in stdout


def test_cli_bad_input_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    assert main(["export", "c", "--scenario", "paper-nominal", "--set", "controller.smc.K=-1", "--out",
                 str(out)]) == codes.USAGE
    assert "controller.smc.K" in capsys.readouterr().err
    assert main(["export", "c", "--scenario", "paper-nominal", "--prefix", "1x", "--out", str(out)]) == codes.USAGE
    assert not out.exists()
