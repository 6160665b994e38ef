"""Every law and every estimator exported as C, against the simulation, on both paper scenarios and profiles.

Each case: the scenario's controller is exported from the units' own C, compiled with
``-std=c99 -Wall -Wextra -Werror -pedantic``, and fed the measured channels of the compiled
Python run (the logged plant outputs through the rig's measurement chain) sample by sample;
u_cmd, the applied voltage and every logged controller signal must agree (≤ 1e-12 V; measured:
bit for bit, the same IEEE operations in the same order and the same libm).

The default run holds a representative set (ADRC on its ESO under the rig profile; the rest of
the rig's units are in test_export_c.py's cases); the full matrix — 11 laws × 2 scenarios ×
{ideal, rig}, every estimator with the paper's SMC+FB under both profiles, the SMC's
disturbance observer — is marked slow (one kernel compilation per law/estimator pair).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from test_export_c import build, compare, drive

from ehservo.export import c as cexport

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs the system C compiler 'cc'")

SCENARIOS = ("paper-nominal", "paper-disturbance")
#: the estimator each law runs with under the rig profile (which measures x and p_L only): one that
#: provides what the law needs, spread so every estimator is exercised under a law
RIG_ESTIMATOR = {
    "smc": "levant", "fuzzy-pi": "differentiator", "pid": "direct", "open-loop": "direct", "stsmc": "eso",
    "smc-variable-layer": "kalman", "smc-integral": "eso", "smc-fuzzy-pd": "levant", "smc-fuzzy-tuning": "kalman",
    "arc": "kalman", "adrc": "eso",
}
#: the profiles each estimator is valid under with SMC+FB ('pressure' reads a measured velocity, 'direct' passes
#: the channels through: the rig has neither v nor a)
ESTIMATOR_PROFILES = {"direct": ("ideal",), "pressure": ("ideal",), "differentiator": ("ideal", "rig"),
                      "levant": ("ideal", "rig"), "kalman": ("ideal", "rig"), "eso": ("ideal", "rig")}


def law_sets(law: str, profile: str) -> tuple[str, ...]:
    est = RIG_ESTIMATOR[law] if profile == "rig" else ("eso" if law == "adrc" else "direct")
    return (f'controller.laws=["{law}"]', f"sensing.profile={profile}", f"controller.estimator.type={est}")


def check(tmp: Path, scenario: str, sets: tuple[str, ...]) -> float:
    b = build(tmp, scenario, sets)
    assert b.run.ok, b.run.message
    du = compare(b, drive(b))
    print(f"\n{scenario} {' '.join(sets)}: max |du_cmd| = {du:.3g} V")
    return du


def test_every_builtin_unit_has_c() -> None:
    from ehservo.control.base import LAWS, law_class
    from ehservo.estimators.base import ESTIMATORS, estimator_class

    # the package's own units (other test modules of the same session register laws and estimators of their own)
    laws = [n for n in LAWS.names() if law_class(n, "t").__module__.startswith("ehservo.")]
    estimators = [n for n in ESTIMATORS.names() if estimator_class(n, "t").__module__.startswith("ehservo.")]
    for name in laws:
        assert cexport.template_path(law_class(name, "t"), name).is_file(), name
    for name in estimators:
        assert cexport.template_path(estimator_class(name, "t"), name).is_file(), name
    assert set(RIG_ESTIMATOR) == set(laws)
    assert set(ESTIMATOR_PROFILES) == set(estimators)


def test_adrc_on_its_eso_under_the_rig_profile(tmp_path: Path) -> None:
    assert check(tmp_path, "paper-nominal", law_sets("adrc", "rig")) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["ideal", "rig"])
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("law", sorted(RIG_ESTIMATOR))
def test_every_law(law: str, scenario: str, profile: str, tmp_path: Path) -> None:
    assert check(tmp_path, scenario, law_sets(law, profile)) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize(("estimator", "profile"),
                         [(e, p) for e, ps in sorted(ESTIMATOR_PROFILES.items()) for p in ps])
def test_every_estimator_with_smc_fb(estimator: str, profile: str, scenario: str, tmp_path: Path) -> None:
    sets = (f"sensing.profile={profile}", f"controller.estimator.type={estimator}")
    assert check(tmp_path, scenario, sets) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["ideal", "rig"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_smc_disturbance_observer(scenario: str, profile: str, tmp_path: Path) -> None:
    sets = (f"sensing.profile={profile}", "controller.estimator.type=eso", "controller.smc.disturbance_observer=true")
    b = build(tmp_path, scenario, sets)
    assert b.export.laws[0].params[-1].name == "dob" and b.export.laws[0].params[-1].value == 1.0
    assert "m->d" in b.export.files[f"{b.export.prefix}.c"]
    assert compare(b, drive(b)) == 0.0
    assert np.any(b.run["d_hat"] != 0.0)
