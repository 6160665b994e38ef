"""``ehservo export fmu`` (native, the default): FMUs of C, run by FMPy where ehservo cannot be imported.

The plant FMU of ``chirp-open-loop`` (the first 0.5 s) is simulated by FMPy in a **separate Python process
started isolated** (``python -I -S``: no site processing, so no ``.pth`` file and no editable install;
sys.path = the standard library and the directory FMPy is installed in, where ``import ehservo`` is checked to
fail), from a working directory of its own, after every other file of the export has been deleted. It is
driven with the voltage ``ehservo run`` logged, held at Ts, and must give the run's states: required |x_fmu −
x_run| ≤ 1e-9 m at every sample; measured 0, every state bit for bit (the C is a line-by-line port of the
compiled Python, the integration step written from the same Butcher tableau); the single-rod plant
(``ident-chirp``) likewise. The closed-loop FMU of ``paper-disturbance`` (plant + the exported SMC + fuzzy PI
controller, ideal and rig measurement chains) is checked the same way against the run, with the run's force as
its input. Also: FMPy's ``validate_fmu`` finds nothing, parameters set through FMI act like ``--set``, a bad
parameter, a communication step off the grid and a diverging plant fail with their messages, FMU states
round-trip, a C host (dlopen, no Python, empty environment) reproduces the run, and the command line refuses
what the native FMU cannot do in one line, writing nothing.
"""

from __future__ import annotations

import importlib
import json
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ehservo.cli import codes, main
from ehservo.export import fmu_native_xml
from ehservo.export.fmu_interface import write
from ehservo.scenario import load_scenario
from ehservo.sim.result import Result

fmpy = pytest.importorskip("fmpy", reason="the FMU is verified with FMPy (pip install 'ehservo[fmu]')")
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="the native FMU is compiled with the system C compiler")

#: the issue's requirement on the position [m]
X_TOL = 1e-9
SHORT = "sim.t_end=0.5"
STATES = ("x", "v", "p_L", "z", "x_v", "v_v")

#: run in the isolated process: FMPy only; prove ehservo is not importable, simulate, save the result
_RUNNER = textwrap.dedent('''
    import json, sys
    args = json.loads(sys.argv[1])
    sys.path.append(args["site"])
    try:
        import ehservo  # noqa: F401
    except ImportError:
        pass
    else:
        raise SystemExit("ehservo is importable in the isolated process: " + ehservo.__file__)
    import numpy as np
    import fmpy
    sig = np.load(args["input"])
    res = fmpy.simulate_fmu(args["fmu"], start_time=0.0, stop_time=args["stop"], step_size=args["step"],
                            output_interval=args["step"], input=sig, output=args["outputs"],
                            start_values=args["start_values"])
    np.savez(args["out"], **{n: res[n] for n in args["outputs"]})
    print("isolated ok", sys.path)
''')


def zoh(t: np.ndarray, **signals: np.ndarray) -> np.ndarray:
    """FMPy input table holding each value from t_k to t_{k+1} (a repeated time is a step in FMPy)."""
    tt = np.repeat(t, 2)[1:-1]
    out = np.zeros(tt.size, dtype=[("time", float), *((name, float) for name in signals)])
    out["time"] = tt
    for name, v in signals.items():
        out[name] = np.repeat(np.asarray(v, float)[:-1], 2)
    return out


def _site_without_ehservo(farm: Path) -> Path:
    """FMPy's site-packages as symlinks, without ehservo (in a non-editable install they share one directory).

    Every entry but ``ehservo*`` (the package, its dist-info, an editable finder) and the ``.pth``
    files (which could put the source tree back on the path) is linked, so FMPy and its
    dependencies import as installed and ehservo cannot.
    """
    real = Path(fmpy.__file__).resolve().parent.parent
    farm.mkdir(parents=True, exist_ok=True)
    for entry in real.iterdir():
        name = entry.name.lower()
        if name.startswith(("ehservo", "__editable__", "_ehservo")) or name.endswith(".pth"):
            continue
        link = farm / entry.name
        if not link.exists():
            link.symlink_to(entry)
    return farm


def simulate_isolated(fmu: Path, r: Result, Ts: float, inputs: dict[str, np.ndarray], outputs: list[str],
                      work: Path, start_values: dict[str, float] | None = None) -> dict[str, np.ndarray]:
    """FMPy in ``python -I -S`` with only FMPy's directory on sys.path, cwd ``work``; one row per sample."""
    work.mkdir(parents=True, exist_ok=True)
    site = str(_site_without_ehservo(work / "site"))
    t = np.arange(r["t"].size) * Ts
    np.save(work / "input.npy", zoh(t, **inputs))
    args = {"site": site, "fmu": str(fmu), "input": str(work / "input.npy"), "stop": float(t[-1]), "step": Ts,
            "outputs": outputs, "out": str(work / "res.npz"), "start_values": start_values or {}}
    proc = subprocess.run([sys.executable, "-I", "-S", "-c", _RUNNER, json.dumps(args)], cwd=work,
                          capture_output=True, text=True, check=False, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "isolated ok" in proc.stdout
    # no entry of the isolated sys.path holds an ehservo package (the import above failed too)
    assert not any((Path(p) / "ehservo").exists() for p in proc.stdout.split("isolated ok", 1)[1].split("'")
                   if p.startswith("/")), proc.stdout
    with np.load(work / "res.npz") as z:
        return {n: z[n] for n in outputs}


@pytest.fixture(scope="module")
def chirp() -> tuple[Any, Result]:
    sc = load_scenario("chirp-open-loop", [SHORT])
    return sc, sc.run()


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """plant.fmu built by the command line (the default: native), alone in a directory of its own."""
    base = tmp_path_factory.mktemp("native")
    out = base / "out"
    assert main(["export", "fmu", "--scenario", "chirp-open-loop", "--set", SHORT, "--out", str(out)]) == codes.OK
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "plant.fmu", "scenario.json"]
    kept = base / "elsewhere" / "plant.fmu"
    kept.parent.mkdir()
    shutil.copy(out / "plant.fmu", kept)
    shutil.rmtree(out)  # nothing of the export but the FMU itself exists when it runs
    return kept


def test_the_fmu_holds_sources_and_a_binary_and_nothing_python(plant_fmu: Path) -> None:
    with zipfile.ZipFile(plant_fmu) as z:
        names = set(z.namelist())
    assert {"modelDescription.xml", "binaries/linux64/EhservoPlant.so", "sources/ehs_fmu.c", "sources/ehs_model.c",
            "sources/ehs_model.h", "sources/fmi2Functions.h", "sources/LICENSE.txt"} <= names
    assert not any(n.startswith("resources/") or n.endswith(".py") for n in names), names
    with zipfile.ZipFile(plant_fmu) as z:
        model_c = z.read("sources/ehs_model.c").decode()
    assert "ehs_plant_derivatives" in model_c and "static void ehs_rk_step" in model_c
    assert "(h / 6.0) * (k0[0] + 2.0 * k1[0] + 2.0 * k2[0] + k3[0])" in model_c  # the kernel's RK4 update


def test_validate_fmu_is_clean(plant_fmu: Path) -> None:
    assert validate_fmu(str(plant_fmu)) == []


def test_plant_fmu_equals_ehservo_run_in_a_process_without_ehservo(plant_fmu: Path, chirp: tuple[Any, Result],
                                                                   tmp_path: Path) -> None:
    sc, r = chirp
    outputs = [*STATES, "a", "F_f", "u_applied"]
    res = simulate_isolated(plant_fmu, r, sc.controller.Ts, {"u": r["u"], "F_ext": r["F_ext"]}, outputs,
                            tmp_path / "cwd")
    assert res["x"].size == r["t"].size
    dx = float(np.max(np.abs(res["x"] - r["x"])))
    print(f"\nnative plant FMU vs ehservo run, chirp 0.5 s: max |dx| = {dx:.3g} m")
    assert dx <= X_TOL
    for name in (*STATES, "a", "F_f"):
        # bit for bit: the same IEEE operations in the same order (a failure here, within X_TOL, means the
        # plant's Python changed and ehservo/plant/symmetric.c was not changed with it)
        assert np.array_equal(res[name], r[name]), (name, float(np.max(np.abs(res[name] - r[name]))))
    assert np.array_equal(res["u_applied"][1:], r["u"][:-1])  # no plant arithmetic


@pytest.mark.slow  # ~32 s cold (the single-rod plant's kernel and its FMU compile); CI runs the slow set
def test_single_rod_plant_fmu_equals_ehservo_run(tmp_path: Path) -> None:
    """The single-rod model's C (two chambers, four edges, cavitation and relief, data-sheet valve) the same way."""
    sc = load_scenario("ident-chirp", [SHORT])
    assert sc.plant_model.name == "single-rod"
    r = sc.run()
    write(fmu_native_xml.generate(sc), tmp_path / "out")
    fmu = tmp_path / "plant.fmu"
    shutil.move(tmp_path / "out" / "plant.fmu", fmu)
    shutil.rmtree(tmp_path / "out")
    assert validate_fmu(str(fmu)) == []
    names = [*sc.plant_model.state_names(), "a", "p_L", "F_f"]
    res = simulate_isolated(fmu, r, sc.controller.Ts, {"u": r["u"], "F_ext": r["F_ext"]}, names, tmp_path / "cwd")
    dx = float(np.max(np.abs(res["x"] - r["x"])))
    print(f"\nnative single-rod plant FMU vs ehservo run, ident-chirp 0.5 s: max |dx| = {dx:.3g} m")
    assert dx <= X_TOL
    for name in names:
        assert np.array_equal(res[name], r[name]), (name, float(np.max(np.abs(res[name] - r[name]))))
    # a data-sheet parameter set through FMI derives w and omega_v as the parameter set does
    changed = load_scenario("ident-chirp", [SHORT, "plant.Q_N=2.5e-4", "plant.f_90=180"]).run()
    t = np.arange(changed["t"].size) * sc.controller.Ts
    got = fmpy.simulate_fmu(str(fmu), start_time=0.0, stop_time=float(t[-1]), step_size=sc.controller.Ts,
                            output_interval=sc.controller.Ts, input=zoh(t, u=changed["u"], F_ext=changed["F_ext"]),
                            output=["x", "p_A"], start_values={"plant.Q_N": 2.5e-4, "plant.f_90": 180.0})
    assert np.array_equal(got["x"], changed["x"]) and np.array_equal(got["p_A"], changed["p_A"])


def test_static_friction_plant_fmu_equals_ehservo_run(tmp_path: Path) -> None:
    """The static friction model's branch (vecmath's tanh, not reached by the LuGre scenarios) bit for bit."""
    sc = load_scenario("chirp-open-loop", [SHORT, "plant.friction_model=static"])
    r = sc.run()
    write(fmu_native_xml.generate(sc), tmp_path / "out")
    t = np.arange(r["t"].size) * sc.controller.Ts
    res = fmpy.simulate_fmu(str(tmp_path / "out" / "plant.fmu"), start_time=0.0, stop_time=float(t[-1]),
                            step_size=sc.controller.Ts, output_interval=sc.controller.Ts,
                            input=zoh(t, u=r["u"], F_ext=r["F_ext"]), output=[*STATES, "F_f"])
    assert np.max(np.abs(r["v"])) > 1e-3  # the piston moves: tanh(v/v_eps) over its whole range
    for name in (*STATES, "F_f"):
        assert np.array_equal(res[name], r[name]), (name, float(np.max(np.abs(res[name] - r[name]))))


#: a host that is not Python: dlopen the FMU's binary, instantiate, feed u per sample from a file, print x
_C_HOST = r"""
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...)
{
    (void)e; (void)n; (void)s; (void)c;
    fprintf(stderr, "%s\n", m);
}

int main(int argc, char **argv)
{
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *inst;
    fmi2DoStepTYPE *step;
    fmi2SetRealTYPE *set;
    fmi2GetRealTYPE *get;
    fmi2Component c;
    FILE *in = fopen(argv[3], "r");
    unsigned int vu = (unsigned int)atoi(argv[4]), vx = (unsigned int)atoi(argv[5]);
    double Ts = atof(argv[6]), u, x;
    long k = 0;
    if (lib == NULL || in == NULL) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    *(void **)&inst = dlsym(lib, "fmi2Instantiate");
    *(void **)&step = dlsym(lib, "fmi2DoStep");
    *(void **)&set = dlsym(lib, "fmi2SetReal");
    *(void **)&get = dlsym(lib, "fmi2GetReal");
    c = inst("host", fmi2CoSimulation, argv[2], "file:///nonexistent", &cb, fmi2False, fmi2False);
    if (c == NULL) { return 2; }
    ((fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment"))(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    ((fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode"))(c);
    if (((fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode"))(c) != fmi2OK) { return 3; }
    while (fscanf(in, "%lf", &u) == 1) {
        get(c, &vx, 1, &x);
        printf("%.17g\n", x);
        set(c, &vu, 1, &u);
        if (step(c, (double)k * Ts, Ts, fmi2True) != fmi2OK) { return 4; }
        ++k;
    }
    ((fmi2FreeInstanceTYPE *)dlsym(lib, "fmi2FreeInstance"))(c);
    return 0;
}
"""


def test_a_host_that_is_not_python_runs_the_fmu(plant_fmu: Path, chirp: tuple[Any, Result], tmp_path: Path) -> None:
    """A C program loads the FMU's binary with dlopen (no Python, no environment) and reproduces the run."""
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None
    sc, r = chirp
    with zipfile.ZipFile(plant_fmu) as z:
        z.extractall(tmp_path / "fmu")
    md = fmpy.read_model_description(str(plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    (tmp_path / "host.c").write_text(_C_HOST)
    exe = tmp_path / "host"
    subprocess.run([cc, "-std=c99", "-O2", "-I", str(tmp_path / "fmu" / "sources"), str(tmp_path / "host.c"), "-o",
                    str(exe), "-ldl"], check=True, capture_output=True, text=True)
    (tmp_path / "u.txt").write_text("\n".join(repr(float(v)) for v in r["u"][:-1]) + "\n")
    so = tmp_path / "fmu" / "binaries" / "linux64" / "EhservoPlant.so"
    proc = subprocess.run([str(exe), str(so), md.guid, str(tmp_path / "u.txt"), str(vr["u"]), str(vr["x"]),
                           repr(sc.controller.Ts)], capture_output=True, text=True, env={}, cwd=tmp_path,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    x = np.array([float(v) for v in proc.stdout.split()])
    assert np.array_equal(x, r["x"][:-1])


def test_parameters_set_through_fmi_act_like_set(plant_fmu: Path, chirp: tuple[Any, Result], tmp_path: Path) -> None:
    sc, r = chirp
    changed = load_scenario("chirp-open-loop", [SHORT, "plant.m=30", "plant.k_v=4e-5", "sim.x0=0.01"]).run()
    res = fmpy.simulate_fmu(str(plant_fmu), start_time=0.0, stop_time=float(r["t"][-1]), step_size=sc.controller.Ts,
                            output_interval=sc.controller.Ts,
                            input=zoh(np.arange(r["t"].size) * sc.controller.Ts, u=r["u"], F_ext=r["F_ext"]),
                            output=["x"], start_values={"plant.m": 30.0, "plant.k_v": 4e-5, "sim.x0": 0.01})
    # the same voltage into a heavier plant with a weaker valve, from 10 mm: the run of the same --set, driven
    # by its own logged u, differs; drive the FMU with the changed run's u to compare like with like
    res2 = fmpy.simulate_fmu(str(plant_fmu), start_time=0.0, stop_time=float(changed["t"][-1]),
                             step_size=sc.controller.Ts, output_interval=sc.controller.Ts,
                             input=zoh(np.arange(changed["t"].size) * sc.controller.Ts, u=changed["u"],
                                       F_ext=changed["F_ext"]),
                             output=["x"], start_values={"plant.m": 30.0, "plant.k_v": 4e-5, "sim.x0": 0.01})
    assert res["x"][0] == 0.01
    assert np.array_equal(res2["x"], changed["x"])


def _instance(fmu: Path, unzip: Path) -> tuple[Any, dict[str, int], list[str]]:
    """An instantiated FMU2Slave with a logger that keeps the messages, and the value references by name."""
    md = fmpy.read_model_description(str(fmu))
    messages: list[str] = []

    def log(env: Any, name: Any, status: Any, category: Any, message: bytes) -> None:
        messages.append(message.decode())

    s = fmpy.instantiate_fmu(fmpy.extract(str(fmu), unzipdir=str(unzip)), md, "CoSimulation", logger=log)
    return s, {v.name: v.valueReference for v in md.modelVariables}, messages


def test_a_bad_parameter_step_or_divergence_fails_with_a_message(plant_fmu: Path, tmp_path: Path) -> None:
    from fmpy.fmi1 import FMICallException

    s, vr, log = _instance(plant_fmu, tmp_path / "a")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["plant.m"]], [-1.0])
    with pytest.raises(FMICallException):
        s.exitInitializationMode()
    assert any("plant.m: must be a finite number in (0, inf) kg, got -1" in m for m in log), log
    s.freeInstance()

    s, vr, log = _instance(plant_fmu, tmp_path / "b")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    h = s.getReal([vr["sim.h"]])[0]
    with pytest.raises(FMICallException):
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5 * h)
    assert any("integer multiple of the integration step" in m for m in log), log
    s.freeInstance()

    s, vr, log = _instance(plant_fmu, tmp_path / "c")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr["F_ext"]], [1e9])  # 1 GN on the piston: through the end stop
    with pytest.raises(FMICallException):
        for k in range(100):
            s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    assert any("diverged at t = " in m for m in log), log
    with pytest.raises(FMICallException):
        s.setReal([vr["plant.m"]], [30.0])  # fixed after initialisation
    s.freeInstance()


def test_fmu_state_round_trips(plant_fmu: Path, tmp_path: Path) -> None:
    s, vr, _ = _instance(plant_fmu, tmp_path / "u")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr["u"]], [2.0])
    for k in range(5):
        s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    state = s.getFMUState()
    blob = s.serializeFMUState(state)
    for k in range(5, 10):
        s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    x_first = s.getReal([vr["x"], vr["p_L"]])
    s.setFMUState(s.deserializeFMUState(blob))
    for k in range(5, 10):
        s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    assert s.getReal([vr["x"], vr["p_L"]]) == x_first
    s.reset()  # back to the instantiated state: the same run again
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr["u"]], [2.0])
    for k in range(10):
        s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    assert s.getReal([vr["x"], vr["p_L"]]) == x_first
    s.freeFMUState(state)
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize(("sets", "label"), [
    (("sim.t_end=1.0",), "ideal chain"),
    # the rig's measurement chain in C: position counts with seeded noise, two filtered 16-bit chamber-pressure
    # transducers with offsets, a 16-bit DAC and one sample of delay; SMC+FB on a Kalman filter
    (("sim.t_end=1.0", "sensing.profile=rig", "controller.estimator.type=kalman"), "rig chain, kalman"),
])
def test_closed_loop_fmu_equals_ehservo_run_in_a_process_without_ehservo(sets: tuple[str, ...], label: str,
                                                                         tmp_path: Path) -> None:
    sc = load_scenario("paper-disturbance", list(sets))  # the 1 kN step at 0.7 s included
    r = sc.run()
    ex = fmu_native_xml.generate(sc, closed_loop=True)
    write(ex, tmp_path / "out")
    fmu = tmp_path / "closed_loop.fmu"
    shutil.move(tmp_path / "out" / "closed_loop.fmu", fmu)
    shutil.rmtree(tmp_path / "out")
    assert validate_fmu(str(fmu)) == []
    outs = ["x", "v", "p_L", "u", "u_cmd", "x_ref", "x_meas", "e1", "e2", "u_fb", "S"]
    res = simulate_isolated(fmu, r, sc.controller.Ts, {"F_ext": r["F_ext"]}, outs, tmp_path / "cwd")
    dx = float(np.max(np.abs(res["x"] - r["x"])))
    print(f"\nnative closed-loop FMU vs ehservo run, paper-disturbance 1 s, {label}: max |dx| = {dx:.3g} m")
    assert dx <= X_TOL
    for name in ("x", "v", "p_L"):
        assert np.array_equal(res[name], r[name]), name
    # the controller's outputs at a communication point are those of the sample just before it
    for name in ("u", "u_cmd", "x_ref", "x_meas", "e1", "e2", "u_fb", "S"):
        assert np.array_equal(res[name][1:], r[name][:-1]), name
    assert np.max(np.abs(r["F_ext"])) == 1000.0


def test_a_plant_model_without_c_is_refused_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ehservo.errors import ConfigError
    from ehservo.export.fmu_native import plant_template

    (tmp_path / "my_plant.py").write_text(
        "from ehservo.plant.symmetric import Symmetric\n\n\nclass MyPlant(Symmetric):\n    name = 'my-plant'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    model = importlib.import_module("my_plant").MyPlant
    with pytest.raises(ConfigError) as err:
        plant_template(model)
    assert "has no C: add my_plant.c beside my_plant.py" in str(err.value) and "--python" in str(err.value)
    assert "\n" not in str(err.value)


def test_command_line_refuses_what_the_native_fmu_cannot_do(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    cases = [
        (["--scenario", "chirp-open-loop", "--closed-loop"], "--closed-loop needs a feedback controller"),
        (["--scenario", "paper-nominal", "--set", "sim.h=1e-2"], "sim.h"),
    ]
    for i, (args, expected) in enumerate(cases):
        out = tmp_path / f"out{i}"
        assert main(["export", "fmu", *args, "--out", str(out)]) == codes.USAGE
        err = capsys.readouterr().err.strip()
        assert expected in err and len(err.splitlines()) == 1, err
        assert not out.exists()
