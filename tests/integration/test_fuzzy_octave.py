"""An independent oracle: GNU Octave's fuzzy-logic-toolkit ``evalfis`` on the same ``.fis`` files.

Octave (like MATLAB) defuzzifies on ``n`` samples of the output range (``evalfis(x, fis,
n)``, default 101): the centroid is ``trapz(y, y·μ) / trapz(y, μ)``. The aggregate of
piecewise-linear sets is piecewise linear with kinks between the samples, so the sampled
centroid converges to the exact one as O(dx²), dx = range/(n − 1); the mean of maximum
(the mean of the samples at the maximum) as O(dx). ehservo computes the limit, so:

* centroid, n = 1001: |Octave − ehservo| <= 1e-5·range (observed max 3.5e-6·range over
  the four files; at MATLAB's default n = 101 it is 2.7e-4·range);
* centroid, n = 10001 (first 3 points of each file): <= 1e-7·range (observed 3.1e-8): the
  tolerance is 100× tighter for dx 10× smaller, i.e. ehservo's value is the limit;
* mean of maximum, n = 1001: <= dx (one sample; observed 4.6e-4·range, dx = 1e-3·range).

Octave's ``bisector`` returns the sample *index* instead of the abscissa (toolkit 0.4.6),
so the bisector is not compared. Octave does not clip inputs to their range (ehservo
does), so the inputs are drawn inside the ranges. Where no rule fires Octave returns
NaN (0/0) and ehservo the range midpoint; every point below fires a rule (asserted).

NOT (a negative index in a rule) is ``1 − μ`` in both (``prod_weights_not.fis``, compared
like the other Mamdani files; ``probor_or_not.fis`` adds a Mamdani OR rule with NOT evaluated
with ``probor``). Sugeno systems (``sugeno_*.fis``: constant and linear
outputs, NOT and OR rules, ``wtaver`` and ``wtsum``) involve no sampling, so the two agree
to rounding: <= 1e-12 × output range (observed ~1e-15). The toolkit calls MATLAB's
``probor`` ``algebraic_sum`` (the same fold a + b − ab), so the script renames it.

Install (Debian/Ubuntu): ``apt-get install octave octave-fuzzy-logic-toolkit``.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ehservo.fuzzy import NamedSystem, paper_system, read_fis

pytestmark = pytest.mark.octave

DATA = Path(__file__).resolve().parents[1] / "data" / "fis"
FILES = ("paper.fis", "servo_3x3.fis", "smooth_inputs.fis", "one_input.fis", "prod_weights_not.fis",
         "probor_or_not.fis")
SUGENO_FILES = ("sugeno_linear.fis", "sugeno_constant.fis")
SUGENO_DEFUZZ = ("wtaver", "wtsum")
TOL_SUGENO = 1e-12  # × output range: no sampling on either side
N_COARSE = 1001
N_FINE = 10001
TOL_COARSE = 1e-5  # × output range, n = 1001
TOL_FINE = 1e-7  # × output range, n = 10001
POINTS = 16
FINE_POINTS = 3
OCTAVE_TIMEOUT = 600


def _octave() -> str:
    exe = shutil.which("octave") or shutil.which("octave-cli")
    if exe is None:
        pytest.skip("GNU Octave is not installed (apt-get install octave octave-fuzzy-logic-toolkit)")
    probe = subprocess.run([exe, "--no-gui", "--quiet", "--eval", "pkg load fuzzy-logic-toolkit; disp(1)"],
                           capture_output=True, text=True, timeout=120)
    if probe.returncode != 0 or probe.stdout.strip() != "1":
        pytest.skip("Octave's fuzzy-logic-toolkit is not installed (apt-get install octave-fuzzy-logic-toolkit)")
    return exe


def _points(named: NamedSystem, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.array([v.lo for v in named.system.input_list])
    hi = np.array([v.hi for v in named.system.input_list])
    return lo + (hi - lo) * rng.uniform(0.02, 0.98, (n, lo.size))


def _evalfis_script(cases: list[tuple[Path, str, Path, Path, int]]) -> str:
    lines = ["pkg load fuzzy-logic-toolkit"]
    for fis, defuzz, inp, out, n in cases:
        lines += [
            f"fis = readfis('{fis}');",
            f"fis.defuzzMethod = '{defuzz}';",
            "if strcmp(fis.orMethod, 'probor') fis.orMethod = 'algebraic_sum'; end",
            f"x = dlmread('{inp}', ',');",
            f"y = evalfis(x, fis, {n});",
            f"fid = fopen('{out}', 'w'); fprintf(fid, '%.17g\\n', y); fclose(fid);",
        ]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def octave_results(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str, int], tuple[np.ndarray, ...]]:
    exe = _octave()
    tmp = tmp_path_factory.mktemp("octave")
    cases = []
    plan = []
    for k, name in enumerate(FILES):
        named = read_fis(DATA / name, "fis")
        methods = ["centroid", "mom"] if named.system.defuzz != "mom" else ["mom"]
        for defuzz in methods:
            x = _points(named, POINTS, seed=k)
            for n, xs in ((N_COARSE, x), (N_FINE, x[:FINE_POINTS])):
                if n == N_FINE and defuzz != "centroid":
                    continue
                inp = tmp / f"{name}.{defuzz}.{n}.in.csv"
                out = tmp / f"{name}.{defuzz}.{n}.out"
                np.savetxt(inp, xs, delimiter=",", fmt="%.17g")
                cases.append((DATA / name, defuzz, inp, out, n))
                plan.append((name, defuzz, n, xs, out))
    for k, name in enumerate(SUGENO_FILES):
        named = read_fis(DATA / name, "fis")
        x = _points(named, POINTS, seed=100 + k)
        for defuzz in SUGENO_DEFUZZ:
            inp = tmp / f"{name}.{defuzz}.in.csv"
            out = tmp / f"{name}.{defuzz}.out"
            np.savetxt(inp, x, delimiter=",", fmt="%.17g")
            cases.append((DATA / name, defuzz, inp, out, N_COARSE))
            plan.append((name, defuzz, N_COARSE, x, out))
    script = tmp / "run_evalfis.m"
    script.write_text(_evalfis_script(cases))
    res = subprocess.run([exe, "--no-gui", "--quiet", str(script)], capture_output=True, text=True,
                         timeout=OCTAVE_TIMEOUT)
    assert res.returncode == 0, res.stderr[-2000:]
    return {(name, defuzz, n): (xs, np.loadtxt(out, ndmin=1)) for name, defuzz, n, xs, out in plan}


def _ours(name: str, defuzz: str, x: np.ndarray) -> tuple[np.ndarray, float]:
    named = read_fis(DATA / name, "fis")
    s = named.system.replace(defuzz=defuzz)
    return s.evaluate(*x.T), s.output.hi - s.output.lo


@pytest.mark.parametrize("name", FILES)
def test_centroid_agrees_with_octave(name: str, octave_results) -> None:  # type: ignore[no-untyped-def]
    if read_fis(DATA / name, "fis").system.defuzz == "mom":
        pytest.skip("a mean-of-maximum system (compared below)")
    for n, tol in ((N_COARSE, TOL_COARSE), (N_FINE, TOL_FINE)):
        x, octave = octave_results[(name, "centroid", n)]
        ours, width = _ours(name, "centroid", x)
        assert np.all(np.isfinite(octave)), "a point where no rule fires"
        err = np.max(np.abs(octave - ours)) / width
        assert err <= tol, (name, n, err)


@pytest.mark.parametrize("name", FILES)
def test_mean_of_maximum_agrees_with_octave(name: str, octave_results) -> None:  # type: ignore[no-untyped-def]
    x, octave = octave_results[(name, "mom", N_COARSE)]
    ours, width = _ours(name, "mom", x)
    dx = width / (N_COARSE - 1)
    assert np.max(np.abs(octave - ours)) <= dx


def test_the_paper_fixture_is_the_paper_system() -> None:
    assert read_fis(DATA / "paper.fis", "fis") == paper_system()


@pytest.mark.parametrize("name", SUGENO_FILES)
@pytest.mark.parametrize("defuzz", SUGENO_DEFUZZ)
def test_sugeno_agrees_with_octave(name: str, defuzz: str, octave_results) -> None:  # type: ignore[no-untyped-def]
    named = read_fis(DATA / name, "fis")
    assert named.is_sugeno
    x, octave = octave_results[(name, defuzz, N_COARSE)]
    ours, width = _ours(name, defuzz, x)
    assert np.all(np.isfinite(octave))
    assert np.max(np.abs(octave - ours)) <= TOL_SUGENO * width, (name, defuzz, np.max(np.abs(octave - ours)))


def test_the_not_file_uses_not() -> None:
    """The NOT file exercises what it is for: negated terms in AND rules and an OR rule."""
    rules = read_fis(DATA / "prod_weights_not.fis", "fis").system.rule_list
    assert sum(bool(r.negated) for r in rules) == 4
