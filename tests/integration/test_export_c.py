"""``ehservo export c``: the C assembled from each unit's own C compiles cleanly and reproduces the simulation.

For each case the export is compiled with the system ``cc`` (``-std=c99 -Wall -Wextra -Werror
-pedantic -O2 -fPIC -shared``), loaded with ctypes (structs mirrored from the same member lists
the header is written from, checked against the compiler's sizeof/offsetof), and

1. driven open loop with the *measured channels* of a full compiled Python run (the logged plant
   outputs passed through the rig's measurement chain, :func:`ehservo.sensing.chain.acquire`, which
   is deterministic given the seeded noise table) and the reference x_d..j_d of every sample:
   u_cmd, the applied voltage and every controller signal agree sample by sample (required
   ≤ 1e-12 V; measured: bit for bit);
2. closed loop: the C controller, behind the same measurement chain, drives the simulated plant
   (``simulate_reference(sc, solver="fixed", controller=...)``): the states and every registered
   metric agree with the compiled Python run (required 1e-9 relative; measured: identical).

The matrix of every law and every estimator under both sensing profiles is in
test_export_c_units.py. Here also: strict warnings, the host example program, a user law with its
own C (in a temporary directory), the one-line refusal of a unit without C, the fuzzy engine's
other operators against the Python engine, and the command line writing all files or none.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
import textwrap
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from export_c_helpers import PROBE_C, assert_probe_equals_python, compiled_controller

from ehservo.analysis.metrics import scalar_metrics
from ehservo.cli import codes, main
from ehservo.errors import ConfigError
from ehservo.estimators.direct import Direct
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
)
from ehservo.fuzzy.membership import Bell, Gaussian2, PiShape, Sigmoid, SShape, ZShape
from ehservo.scenario import load_scenario
from ehservo.sensing.chain import N_CHAIN_STATE, acquire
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
    # the pressure estimator, the other switching functions and b_hat rule, the fuzzy update period
    "pressure-sat-every3": ("paper-disturbance", ("controller.estimator.type=pressure",
                                                  "controller.smc.switching=sat", "controller.fuzzy-pi.fuzzy_every=3")),
    # the fuzzy PI with the lookup table the scenario configures (what a PLC would run)
    "fuzzy-table-21": ("paper-disturbance", ("controller.fuzzy-pi.table_n=21",)),
    "differentiator-quantised-sgn": ("paper-disturbance", ("controller.estimator.type=differentiator",
                                                           "sensing.position.resolution=1e-6",
                                                           "controller.smc.switching=sgn",
                                                           "controller.smc.b_hat=geometric-mean")),
    # the rig profile (noise, counts, 16-bit ADC and DAC, 1 kHz pressure transducers, one sample of
    # delay): the paper's SMC+FB with its disturbance observer on a Kalman filter
    "disturbance-smc+fb-rig-kalman-dob": ("paper-disturbance", ("sensing.profile=rig",
                                                                "controller.estimator.type=kalman",
                                                                "controller.smc.disturbance_observer=true")),
}
#: cases also run closed loop (the open-loop chirp's loop is trivially the same; the others cover every law)
CLOSED = ("nominal-smc+fb", "disturbance-smc+fb", "nominal-smc", "disturbance-smc", "disturbance-pid",
          pytest.param("chirp-open-loop", marks=pytest.mark.slow), "fuzzy-table-21", "differentiator-quantised-sgn",
          "disturbance-smc+fb-rig-kalman-dob")


@dataclasses.dataclass
class Built:
    sc: Any
    export: cexport.CExport
    src: Path
    lib: Path
    run: Result


def build(tmp: Path, scenario: str, sets: tuple[str, ...], prefix: str = cexport.DEFAULT_PREFIX,
          precision: str = "double", run: Result | None = None) -> Built:
    """Export, write, compile (a library of its own name: dlopen caches by path) and run the scenario."""
    sc = load_scenario(scenario, sets)
    ex = cexport.generate(sc, prefix=prefix, precision=precision)
    src = tmp / f"src-{precision}"
    cexport.write(ex, src)
    lib = cexport.compile_shared(src, ex, tmp / f"lib{prefix}-{uuid.uuid4().hex[:8]}.so")
    return Built(sc, ex, src, lib, run if run is not None else sc.run())




@pytest.fixture(scope="module", params=sorted(CASES))
def built(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Built:
    scenario, sets = CASES[request.param]
    return build(tmp_path_factory.mktemp(request.param), scenario, sets)


def compiled_chain(sc: Any) -> Any:
    """The scenario's compiled measurement chain (what the simulation's kernel acquires with)."""
    n_samples = round(sc.sim.t_end / sc.controller.Ts)
    return sc.controller.compile(sc.design_model_numbers(), n_samples + 1, sc.sensing,
                                 *sc.sensing_plant_figures()).sensor.chain


def inputs(b: Built) -> np.ndarray:
    """Per sample: the measured channels x, v, a, p_L and x_d, v_d, a_d, j_d.

    The channels are the logged plant outputs through the scenario's measurement chain
    (``acquire`` from Python: the same compiled function, the same seeded noise table), the
    reference the rows of the engine's reference table.
    """
    r = b.run
    n = r["t"].size
    ref = np.asarray(b.sc.reference.evaluate(np.arange(n) * b.sc.controller.Ts), float)
    assert np.array_equal(ref[0], r["x_ref"]) and np.array_equal(ref[1], r["v_ref"])
    chain = compiled_chain(b.sc)
    cs = np.zeros(N_CHAIN_STATE)
    outs = np.column_stack([r[o.name] for o in b.sc.plant_model.outputs])
    ch = np.empty((n, 4))
    for k in range(n):
        c = acquire(chain, cs, k, tuple(float(v) for v in outs[k]))
        ch[k] = (c.x, c.v, c.a, c.p_L)
    assert np.array_equal(ch[:, 0], r["x_meas"])
    return np.column_stack([ch, ref.T])




def drive(b: Built) -> dict[str, np.ndarray]:
    ctrl = cexport.CController(b.lib, b.export, record=True)
    for row in inputs(b):
        ctrl.step_inputs(*row)
    return ctrl.recorded()




def compare(b: Built, got: dict[str, np.ndarray], tol: float = U_TOL) -> float:
    """max |Δu_cmd| [V]; asserts u_cmd, the applied voltage and every shared signal within ``tol`` (scaled)."""
    r = b.run
    assert got["u_cmd"].size == r["t"].size
    du = float(np.max(np.abs(got["u_cmd"] - r["u_cmd"])))
    assert du <= tol, f"max |du_cmd| = {du:.3g} V"
    assert np.max(np.abs(got["u_applied"] - r["u"])) <= tol  # the logged u is what the valve got
    for name in got:
        if name in r.signals and name != "u":
            scale = max(1.0, float(np.nanmax(np.abs(r[name]))))
            diff = np.abs(got[name] - r[name])
            assert np.array_equal(np.isnan(got[name]), np.isnan(r[name])), name
            assert np.nanmax(diff, initial=0.0) <= tol * scale, name
    return du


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
    du = compare(built, drive(built))
    print(f"\nmax |du_cmd| = {du:.3g} V")  # reported with -s


def closed_loop(b: Built) -> tuple[Result, cexport.CController]:
    """The C controller behind the scenario's measurement chain driving the simulated plant."""
    ctrl = cexport.CController(b.lib, b.export, record=True, chain=compiled_chain(b.sc))
    rc = simulate_reference(b.sc, solver="fixed", controller=ctrl)
    assert rc.ok, rc.message
    # simulate_reference logs a Python controller's u_cmd only: take its other signals from the C outputs
    signals = dict(rc.signals)
    for name, values in ctrl.recorded().items():
        if name in signals and name != "u":
            signals[name] = values
    return Result.create(signals, rc.units, b.sc, rc.status, rc.message), ctrl


@pytest.mark.parametrize("case", CLOSED)
def test_closed_loop_with_the_c_controller(case: str, tmp_path: Path) -> None:
    scenario, sets = CASES[case]
    b = build(tmp_path, scenario, sets)
    rc, _ = closed_loop(b)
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
    b = build(tmp_path, "paper-disturbance", ())
    exe = tmp_path / "example"
    P = b.export.prefix
    cmd = ["cc", *cexport.CFLAGS, str(b.src / "example_main.c"), str(b.src / f"{P}.c"), str(b.src / f"{P}_params.c"),
           "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True)
    rows = inputs(b)
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in rows) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    u = np.loadtxt(out.splitlines())
    assert u.shape == (rows.shape[0], 2)
    assert np.max(np.abs(u[:, 1] - b.run["u_cmd"])) <= U_TOL


def test_prefix_names_every_symbol(tmp_path: Path) -> None:
    b = build(tmp_path, "paper-nominal", ("controller.type=smc", "sim.t_end=0.1"), prefix="axis2")
    nm = subprocess.run(["nm", "-g", "--defined-only", str(b.lib)], capture_output=True, text=True)
    if nm.returncode == 0:
        syms = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
        assert {"axis2_init", "axis2_step", "axis2_params_default"} <= syms
        assert all(s.startswith("axis2_") for s in syms if not s.startswith("_")), syms
    ctrl = cexport.CController(b.lib, b.export)
    assert ctrl.params.smc.K == b.sc.controller.law("smc").K


def test_init_checks_parameters(tmp_path: Path) -> None:
    b = build(tmp_path, "paper-nominal", ("sim.t_end=0.1",))
    ctrl = cexport.CController(b.lib, b.export)
    ctrl.params.fuzzy_pi.fuzzy_every = 0  # would divide by zero in the modulo
    with pytest.raises(ConfigError, match="parameter check"):
        ctrl.reset()


def test_bad_prefix_and_clashing_names() -> None:
    sc = load_scenario("paper-nominal")
    for bad in ("9lives", "int", "a-b", "ehs_x", "x" * 40):
        with pytest.raises(ConfigError, match="--prefix"):
            cexport.generate(sc, prefix=bad)


# --------------------------------------------------------------------------- a user's law with its own C
def user_module(tmp: Path, monkeypatch: pytest.MonkeyPatch, name: str, py: str, c: str | None) -> str:
    """Write ``name``.py (and ``name``.c beside it) into ``tmp``, importable: the layout of a user's package."""
    d = tmp / "userpkg"
    d.mkdir(exist_ok=True)
    (d / f"{name}.py").write_text(textwrap.dedent(py))
    if c is not None:
        (d / f"{name}.c").write_text(textwrap.dedent(c))
    monkeypatch.syspath_prepend(str(d))
    sys.modules.pop(name, None)
    return name


USER_PD_PY = """\
    import dataclasses
    from typing import NamedTuple

    import numpy as np

    from ehservo._jit import jit
    from ehservo.config.fields import param, validate
    from ehservo.control.base import CompileContext, Law, Meas
    from ehservo.plant.base import Signal


    @dataclasses.dataclass(frozen=True)
    class PDConfig:
        Kp: float = param(400.0, unit="V/m", lo=0.0, doc="proportional gain")
        Kv: float = param(2.0, unit="V*s/m", lo=0.0, doc="velocity gain")

        def __post_init__(self) -> None:
            validate(self, "controller.pd-user")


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


    class PDUser(Law):
        \"\"\"A user's PD law with velocity feed-forward (its C is pd_user.c beside this file).\"\"\"

        name = "pd-user"
        Config = PDConfig
        signals = (Signal("n_pd", "-", "samples counted by the law"),)
        n_state = 1
        needs = frozenset({"x", "v"})
        step = pd_step

        @classmethod
        def compile(cls, config: PDConfig, ctx: CompileContext) -> PDParams:
            return PDParams(config.Kp, config.Kv, ctx.design.A / ctx.design.q_per_volt)
"""

USER_PD_C = """\
    /* C of the user's law "pd-user" (pd_user.py): a line-by-line port of pd_step. */
    /* ehservo check: p->Kp >= 0.0 ; pd-user.Kp >= 0 */
    static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
    {
        const double u = -p->Kp * m->e1 - p->Kv * m->e2 + p->Kff * m->v_d;
        s->state[0] += 1.0;
        sig[0] = s->state[0];
        return u;
    }
"""


def test_user_law_with_its_own_c(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    mod = user_module(tmp_path, monkeypatch, "pd_user", USER_PD_PY, USER_PD_C)
    b = build(tmp_path, "paper-nominal", (f'controller.laws=["{mod}:PDUser", "fuzzy-pi"]',))
    assert b.run.ok
    got = drive(b)
    assert compare(b, got) == 0.0
    assert np.array_equal(got["n_pd"], b.run["n_pd"])
    assert set(b.export.needed) == {"x", "v", "x_d", "v_d"}
    assert b.export.laws[0].path == tmp_path / "userpkg" / "pd_user.c"
    assert "pd-user.Kp >= 0" in b.export.files["README.md"]


#: a plugin (imports only ehservo.extend) whose law's C lives in another directory, registered by name
PLUGIN_PD = """\
    import dataclasses
    from pathlib import Path
    from typing import NamedTuple

    from ehservo.extend import C_TEMPLATES, LAWS, CompileContext, Law, Signal, jit, param, validate


    @dataclasses.dataclass(frozen=True)
    class PDConfig:
        Kp: float = param(400.0, unit="V/m", lo=0.0, doc="proportional gain")
        Kv: float = param(2.0, unit="V*s/m", lo=0.0, doc="velocity gain")

        def __post_init__(self):
            validate(self, "controller.pd-elsewhere")


    class PDParams(NamedTuple):
        Kp: float
        Kv: float
        Kff: float


    @jit
    def pd_step(p, state, m, sig):
        u = -p.Kp * m.e1 - p.Kv * m.e2 + p.Kff * m.v_d
        state[0] += 1.0
        sig[0] = state[0]
        return u


    @LAWS.register("pd-elsewhere")
    class PDElsewhere(Law):
        name = "pd-elsewhere"
        Config = PDConfig
        signals = (Signal("n_pd", "-", "samples counted by the law"),)
        n_state = 1
        needs = frozenset({"x", "v"})
        step = pd_step

        @classmethod
        def compile(cls, config, ctx: CompileContext):
            return PDParams(config.Kp, config.Kv, ctx.design.A / ctx.design.q_per_volt)


    C_TEMPLATES.add("pd-elsewhere", Path(__file__).resolve().parents[1] / "csrc" / "pd_port.c")
"""


@pytest.fixture
def pd_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The plugin file (tmp/plug/pd_elsewhere.py) and its C (tmp/csrc/pd_port.c); forgotten afterwards."""
    from ehservo.config import registry
    from ehservo.control.base import LAWS
    from ehservo.extend import C_TEMPLATES

    (tmp_path / "plug").mkdir()
    (tmp_path / "csrc").mkdir()
    plugin = tmp_path / "plug" / "pd_elsewhere.py"
    plugin.write_text(textwrap.dedent(PLUGIN_PD))
    c_text = "/* pd_port.c: registered, not beside */\n" + textwrap.dedent(USER_PD_C)
    (tmp_path / "csrc" / "pd_port.c").write_text(c_text)
    monkeypatch.setattr(registry, "_PLUGINS", dict(registry._PLUGINS))  # this session's plugins, restored after
    monkeypatch.setattr(sys, "path", list(sys.path))
    yield plugin
    LAWS.discard("pd-elsewhere")
    C_TEMPLATES.discard("pd-elsewhere")
    sys.modules.pop("pd_elsewhere", None)


@pytest.mark.slow  # ~60 s: a new law's kernels compile
def test_a_plugin_registers_the_c_of_its_law_by_name(pd_plugin: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """C_TEMPLATES: the law's C in a directory of its own (no .c beside the module) exports and equals Python."""
    assert not pd_plugin.with_suffix(".c").exists()
    out = tmp_path / "cli"
    code = main(["--plugin", str(pd_plugin), "export", "c", "--scenario", "paper-nominal", "--set",
                 'controller.laws=["pd-elsewhere", "fuzzy-pi"]', "--out", str(out)])
    assert code == codes.OK, capsys.readouterr().err
    assert "pd_port.c: registered, not beside" in (out / f"{cexport.DEFAULT_PREFIX}.c").read_text()
    b = build(tmp_path, "paper-nominal", ('controller.laws=["pd-elsewhere", "fuzzy-pi"]',))
    assert b.run.ok
    assert b.export.laws[0].path == tmp_path / "csrc" / "pd_port.c"
    got = drive(b)
    assert compare(b, got) == 0.0
    assert np.array_equal(got["n_pd"], b.run["n_pd"]) and got["n_pd"][-1] == b.run["t"].size


def test_c_templates_refuses_a_bad_registration_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    from ehservo.config import registry
    from ehservo.extend import C_TEMPLATES

    c = tmp_path / "x.c"
    c.write_text("/* */\n")
    with pytest.raises(ConfigError, match=r"^C_TEMPLATES\['no-such-law'\]: 'no-such-law' is not a registered law "
                                          r"or estimator \(register the unit first; laws: smc, "):
        C_TEMPLATES.add("no-such-law", c)
    with pytest.raises(ConfigError, match=r"^C_TEMPLATES\['smc'\]: '.*missing\.c' is not an existing file"):
        C_TEMPLATES.add("smc", tmp_path / "missing.c")
    other = tmp_path / "y.c"
    other.write_text("/* */\n")
    try:
        assert C_TEMPLATES.add("smc", c) == c.resolve()
        C_TEMPLATES.register("smc")(c)  # the same file again (a module re-imported): allowed
        with pytest.raises(ConfigError, match=r"^C_TEMPLATES\['smc'\]: 'smc' already has its C in .*x\.c"):
            C_TEMPLATES.register("smc")(other)
    finally:
        C_TEMPLATES.discard("smc")
    assert "no-such-law" not in C_TEMPLATES and "smc" not in C_TEMPLATES
    # in a plugin: one line naming the plugin and the entry
    (tmp_path / "badc.py").write_text("from ehservo.extend import C_TEMPLATES\nC_TEMPLATES.add('nope', 'x.c')\n")
    monkeypatch.setattr(registry, "_PLUGINS", dict(registry._PLUGINS))
    monkeypatch.setattr(sys, "path", list(sys.path))
    try:
        assert main(["--plugin", str(tmp_path / "badc.py"), "scenarios"]) == codes.USAGE
    finally:
        sys.modules.pop("badc", None)
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "C_TEMPLATES['nope']: 'nope' is not a registered law" in err, err


class NoC(Direct):
    """An estimator of this file only: the test module has no C beside it."""

    name = "no-c"


def test_unit_without_c_is_refused_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    mod = user_module(tmp_path, monkeypatch, "pd_noc", USER_PD_PY, None)
    sc = load_scenario("paper-nominal", (f'controller.laws=["{mod}:PDUser"]',))
    with pytest.raises(ConfigError, match=r"^controller\.pd-user: law 'pd-user' \(pd_noc:PDUser\) has no C: add "
                                          r"pd_noc\.c beside pd_noc\.py, or register its file with "
                                          r"ehservo\.extend\.C_TEMPLATES\.add\('pd-user', path\) "
                                          r"\(docs/c-export\.md, 'add C to your law'\)$"):
        cexport.generate(sc)
    sc = load_scenario("paper-nominal", ('controller.estimator.type="test_export_c:NoC"',))
    with pytest.raises(ConfigError, match=r"estimator 'no-c' \(test_export_c:NoC\) has no C: add test_export_c\.c"):
        cexport.generate(sc)
    out = tmp_path / "o"
    code = main(["export", "c", "--scenario", "paper-nominal", "--set", f'controller.laws=["{mod}:PDUser"]',
                 "--out", str(out)])
    assert code == codes.USAGE
    err = capsys.readouterr().err
    assert "has no C: add pd_noc.c" in err and len(err.strip().splitlines()) == 1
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



PROBE_PY = """\
    import dataclasses
    from typing import Any, NamedTuple

    import numpy as np

    from ehservo._jit import jit
    from ehservo.config.fields import param, validate
    from ehservo.control.base import CompileContext, Law, Meas
    from ehservo.fuzzy import infer2
    from test_export_c import _probe_system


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
        \"\"\"Outputs the fuzzy system's value at (E, CE) = (e1, e2) (exercises the C inference engine).\"\"\"

        name = "fz-probe"
        Config = ProbeConfig
        needs = frozenset({"x", "v"})
        step = probe_step

        @classmethod
        def compile(cls, config: ProbeConfig, ctx: CompileContext) -> ProbeParams:
            return ProbeParams(_probe_system(**dataclasses.asdict(config)).compile())
"""

@pytest.mark.parametrize("defuzz", ["centroid", "bisector", "mom"])
@pytest.mark.parametrize("ops", [("min", "min", "max"), ("product", "product", "max"), ("min", "min", "sum"),
                                 ("product", "min", "sum"), ("min", "product", "sum")])
def test_fuzzy_engine_matches_python(ops: tuple[str, str, str], defuzz: str, tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    and_op, implication, aggregation = ops
    mod = user_module(tmp_path, monkeypatch, "fz_probe", PROBE_PY, PROBE_C)
    sets = [f'controller.laws=["{mod}:FuzzyProbe"]', f'controller.fz-probe.and_op="{and_op}"',
            f'controller.fz-probe.implication="{implication}"', f'controller.fz-probe.aggregation="{aggregation}"',
            f'controller.fz-probe.defuzz="{defuzz}"', "sim.t_end=0.01"]
    ctrl = compiled_controller(tmp_path, load_scenario("paper-nominal", sets))
    rng = np.random.default_rng(7)
    breaks = np.array([-1.0, -0.6, -0.4, -0.3, -0.1, 0.0, 0.1, 0.2, 0.5, 0.6, 1.0])
    pts = [*rng.uniform(-1.3, 1.3, (400, 2)), *((a, c) for a in breaks for c in breaks), (np.nan, 0.2)]
    fz = fresh_workspace(_probe_system(and_op, implication, aggregation, defuzz).compile())
    assert_probe_equals_python(ctrl, fz, pts, ops)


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
    b = build(tmp_path, "paper-disturbance", (f'controller.fuzzy-pi.system="{fis}"',))
    assert b.run.ok
    got = drive(b)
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
    assert "needs the measurements: x (" in stdout


def test_cli_bad_input_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    assert main(["export", "c", "--scenario", "paper-nominal", "--set", "controller.smc.K=-1", "--out",
                 str(out)]) == codes.USAGE
    assert "controller.smc.K" in capsys.readouterr().err
    assert main(["export", "c", "--scenario", "paper-nominal", "--prefix", "1x", "--out", str(out)]) == codes.USAGE
    assert not out.exists()
