"""The API reference (docs/api, Sphinx from the docstrings) builds with warnings as errors.

Issue 21: every public module is documented, each object once, where it is defined; a
docstring that is bad reStructuredText (``|e1|`` read as a substitution, an indented formula
that is not a literal block) or a cross-reference with two targets fails here, with the
warnings listed. The build runs on a copy of docs/api (autosummary writes its pages into the
source directory), against this checkout's ``src``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: the whole build, on a loaded 2-core machine [s] (measured ~45 s alone)
BUILD_TIMEOUT_S = 900


@pytest.mark.slow
def test_api_reference_builds_without_warnings(tmp_path: Path) -> None:
    pytest.importorskip("sphinx")
    source = tmp_path / "docs" / "api"
    shutil.copytree(ROOT / "docs" / "api", source, ignore=shutil.ignore_patterns("_build", "generated"))
    (tmp_path / "src").symlink_to(ROOT / "src", target_is_directory=True)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(source), str(tmp_path / "html")],
        capture_output=True, text=True, timeout=BUILD_TIMEOUT_S, env=env, cwd=tmp_path,
    )
    warnings = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 0 and not warnings, (
        f"sphinx exited {proc.returncode} with {len(warnings)} line(s) on stderr:\n" + "\n".join(warnings)
    )
    html = tmp_path / "html"
    for page in ("index", "root", "extend", "cli", "generated/ehservo.sim.engine", "generated/ehservo.control.base"):
        assert (html / f"{page}.html").is_file(), page
    extend = (html / "extend.html").read_text(encoding="utf-8")
    # the re-exports link to their definitions, not to a second description under ehservo.extend
    assert 'href="generated/ehservo.control.base.html#ehservo.control.base.Law"' in extend
    assert 'id="ehservo.extend.Law"' not in extend
