"""Editing a file no kernel is compiled from recompiles nothing; editing one it is compiled from does.

Measured on a copy of the package (the test edits it): a user law on a small user plant runs
once (compiled), then again after an edit of ``analysis/metrics.py`` and of a help text in
``cli/run.py``: the compiled loop comes from the cache and not one cache file is added or
rewritten. After an edit of ``plant/symmetric.py`` (the plant's parameter classes are
defined there) the next process compiles a new kernel. Before issue 18 every edit anywhere
in the package recompiled everything (48.7 s instead of 4.9 s for the next ``ehservo run``).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from test_cache_bugs import SRC, _env, _run, _user_dir


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


def test_editing_a_metric_or_a_help_text_recompiles_no_kernel(tmp_path: Path) -> None:
    pkg = tmp_path / "src" / "ehservo"
    shutil.copytree(SRC / "ehservo", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    d = _user_dir(tmp_path)
    env = _env(tmp_path, d, pkg.parent)  # the copy comes before the installed package
    cache = tmp_path / "cache"

    t0 = time.perf_counter()
    assert _run(env, d) == (0.5, 0, 1)  # compiled
    cold = time.perf_counter() - t0
    before = _snapshot(cache)

    with (pkg / "analysis" / "metrics.py").open("a", encoding="utf-8") as fh:
        fh.write("\n\ndef an_edited_metric() -> float:\n    return 1.0\n")
    run_cli = pkg / "cli" / "run.py"
    text = run_cli.read_text(encoding="utf-8")
    assert 'help="' in text
    run_cli.write_text(text.replace('help="', 'help="(edited) ', 1), encoding="utf-8")
    t0 = time.perf_counter()
    assert _run(env, d) == (0.5, 1, 0)  # the compiled loop from the cache
    warm = time.perf_counter() - t0
    assert _snapshot(cache) == before  # and not a file added or rewritten
    print(f"cold {cold:.1f} s, after editing a metric and a help text {warm:.1f} s")

    with (pkg / "plant" / "symmetric.py").open("a", encoding="utf-8") as fh:
        fh.write("\n# an edit of a file the kernel depends on\n")
    assert _run(env, d) == (0.5, 0, 1)  # compiled again
    # a new kernel and a new step module of the plant (sim.kernel.step_module_for), beside the old two
    files = sorted(f.name for f in (cache / "kernels").glob("ehservo_kernel_*.py"))
    assert len(files) == 4 and sum(f.startswith("ehservo_kernel_step_") for f in files) == 2, files
