"""Reproduction of Mihajlov, Nikolić, Antić (2002): the four runs, the figures and the paper's claims.

``ehservo paper --out DIR`` (or :func:`reproduce`) runs the built-in scenarios
``paper-nominal`` and ``paper-disturbance`` as they are (SMC+FB, ``controller.type =
"smc+fuzzy"``) and with ``controller.type = "smc"`` (four runs), and writes into DIR
(the figures when given ``figures=ehservo.figures.paper.PAPER_FIGURES``, as the command
does: the analysis returns data and the figures layer draws it)::

    fig02_friction.png ... fig12_sliding_disturbance.png   the paper's Figs. 2-12
    runs/<scenario>_<controller>/signals.csv, run.json     each run
    runs/<scenario>_<controller>/metrics.json              its metrics summary
    claims.json, claims.md                                 the claims, measured and judged

The output directory is checked (and created) before any simulation, after every
override has been validated; every group of files is written atomically (complete or
absent). The claims are judged by :func:`ehservo.analysis.claims.evaluate_claims`, which
is pure, so :func:`run_paper` with any overrides can be judged the same way.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TextIO

from ehservo import __version__
from ehservo.analysis.claims import (
    CONTROLLERS,
    SCENARIOS,
    SMC,
    SMC_FB,
    claims_markdown,
    evaluate_claims,
    run_key,
)
from ehservo.analysis.report import summary
from ehservo.errors import ConfigError
from ehservo.outputs import check_output_dir, write_files_atomically

if TYPE_CHECKING:
    from ehservo.scenario import Scenario
    from ehservo.sim.engine import PreparedRun
    from ehservo.sim.result import Result

__all__ = [
    "CLAIMS_JSON",
    "CLAIMS_MD",
    "DEFAULT_OUT",
    "RESERVED_KEYS",
    "RUNS_DIR",
    "load_paper_scenarios",
    "reproduce",
    "run_files",
    "run_paper",
]

CLAIMS_JSON = "claims.json"
CLAIMS_MD = "claims.md"
RUNS_DIR = "runs"
DEFAULT_OUT = "paper-output"
#: Keys the reproduction sets itself (it runs both controllers); an override of them is an error.
RESERVED_KEYS = ("controller.type", "controller.laws")


# --------------------------------------------------------------------------------------
# the four runs
# --------------------------------------------------------------------------------------
def _check_overrides(overrides: Sequence[str]) -> list[str]:
    out = []
    for text in overrides:
        key = str(text).split("=", 1)[0].strip()
        if key in RESERVED_KEYS:
            raise ConfigError(
                key, "is set by the paper reproduction (it runs both 'smc' and 'smc+fuzzy'); remove this override"
            )
        out.append(str(text))
    return out


def load_paper_scenarios(overrides: Sequence[str] = ()) -> dict[str, Scenario]:
    """The four scenarios of the reproduction, keyed by :func:`~ehservo.analysis.claims.run_key`.

    ``overrides`` (``key=value`` texts, as ``--set``) apply to both built-in scenarios;
    the SMC runs are the same scenarios with ``controller.type = "smc"``.
    """
    from ehservo.scenario import load_scenario

    sets = _check_overrides(overrides)
    out: dict[str, Scenario] = {}
    for name in SCENARIOS:
        fb = load_scenario(name, sets)
        if fb.controller.type != SMC_FB:  # the built-in files say so; guard against an edit of them
            raise ConfigError("controller.type", f"scenario {name} runs {fb.controller.type!r}, expected {SMC_FB!r}")
        variants = {SMC: fb.with_overrides({"controller.type": SMC}), SMC_FB: fb}
        for c in CONTROLLERS:
            out[run_key(name, c)] = variants[c]
    return out


def run_paper(overrides: Sequence[str] = ()) -> dict[str, Result]:
    """Run the four paper configurations (no files written), keyed by :func:`~ehservo.analysis.claims.run_key`."""
    return {key: sc.run() for key, sc in load_paper_scenarios(overrides).items()}


def run_files(r: Result, report: Mapping[str, Any]) -> dict[str, str | bytes]:
    """The files of one run: ``signals.csv``, ``run.json`` (:meth:`Result.files`), ``metrics.json`` (the report)."""
    from ehservo.sim.result import to_jsonable

    return {**r.files(report), "metrics.json": json.dumps(to_jsonable(report), indent=2) + "\n"}


def kernel_compiled(prep: PreparedRun) -> bool:
    """Whether the compiled loop of a prepared run is ready (compiled in this process, or in numba's disk cache).

    False means the run will first compile it (10-20 s, once: numba caches it on disk).
    """
    func = getattr(prep.module, "run", None)
    if not hasattr(func, "signatures"):  # not a numba dispatcher (EHSERVO_DISABLE_JIT=1): nothing to compile
        return True
    if func.signatures:  # type: ignore[union-attr]
        return True
    source = Path(getattr(prep.module, "__file__", None) or "")
    pattern = f"{source.stem}.run-*.nbi"
    # kernel indexes always live beside the kernels (ehservo.cache), whatever NUMBA_CACHE_DIR says
    return any((source.parent / "__pycache__").glob(pattern))


# --------------------------------------------------------------------------------------
# progress
# --------------------------------------------------------------------------------------
class _Progress:
    """One line per step on a stream: ``[ 3/16] running paper-disturbance smc ... 0.31 s``."""

    def __init__(self, total: int, stream: TextIO | None) -> None:
        self.total = total
        self.stream = stream
        self.k = 0
        self.timings: dict[str, float] = {}

    def note(self, text: str) -> None:
        if self.stream is not None:
            print(text, file=self.stream, flush=True)

    def step(self, what: str, func: Callable[[], Any], after: Callable[[float], str] | None = None) -> Any:
        """Run ``func`` as the next step; ``after(seconds)`` may add words to the line's end."""
        self.k += 1
        width = len(str(self.total))
        if self.stream is not None:
            print(f"[{self.k:>{width}}/{self.total}] {what} ...", end="", file=self.stream, flush=True)
        t0 = time.perf_counter()
        try:
            out = func()
        except BaseException:
            if self.stream is not None:
                print(" failed", file=self.stream, flush=True)  # end the line before the error is printed
            raise
        dt = time.perf_counter() - t0
        self.timings[what] = dt
        if self.stream is not None:
            print(f" {dt:.2f} s{after(dt) if after is not None else ''}", file=self.stream, flush=True)
        return out


# --------------------------------------------------------------------------------------
# the whole reproduction
# --------------------------------------------------------------------------------------
class PaperFigures(Protocol):
    """Figures :func:`reproduce` writes: their files and how to draw one from the four runs.

    ``ehservo.figures.paper.PAPER_FIGURES`` is the paper's Figs. 2-12.
    """

    @property
    def names(self) -> Sequence[tuple[str, str]]:
        """(file name, what it shows) of every figure, in order."""
        ...

    def png(self, results: Mapping[str, Result], name: str) -> bytes:
        """The PNG of figure ``name`` drawn from the runs keyed by :func:`~ehservo.analysis.claims.run_key`."""
        ...


def reproduce(
    out_dir: str | os.PathLike[str] = DEFAULT_OUT,
    overrides: Sequence[str] = (),
    *,
    progress: bool = True,
    stream: TextIO | None = None,
    figures: PaperFigures | None = None,
) -> dict[str, Any]:
    """Run the paper's four configurations and write figures, per-run files and the claims.

    Parameters
    ----------
    out_dir:
        Output directory (checked and created before any simulation). Files are listed
        in the module docstring.
    overrides:
        ``key=value`` overrides applied to both scenarios (not ``controller.type``),
        e.g. ``["plant.omega_v=376.99"]`` to judge the claims for another valve.
    progress:
        Print one line per step (what, and how long it took [s]) on ``stream``.
    stream:
        Where progress goes (default ``sys.stderr``).
    figures:
        The figures to draw and write (``ehservo.figures.paper.PAPER_FIGURES``: Figs. 2-12,
        what ``ehservo paper`` writes); None writes the runs and the claims only.

    Returns
    -------
    dict
        ``out_dir``, ``files`` (written, relative to out_dir), ``claims`` (as in
        claims.json), ``all_pass``, ``metrics`` and ``results`` (by run key),
        ``timings`` (step → s) and ``total_s``.

    Raises
    ------
    ConfigError
        For a bad override or output directory, before anything is written.
    """
    from ehservo.sim.engine import build_result, prepare, run_prepared

    t_start = time.perf_counter()
    overrides = list(overrides)
    scenarios = load_paper_scenarios(overrides)  # every override validated ...
    prepared = {key: prepare(sc) for key, sc in scenarios.items()}  # ... and every run's numerics
    out = check_output_dir(out_dir)  # ... before the directory is created
    drawn = list(figures.names) if figures is not None else []
    prog = _Progress(len(scenarios) + len(drawn) + 1, (stream or sys.stderr) if progress else None)
    prog.note(f"design model: {scenarios[run_key(SCENARIOS[0], SMC_FB)].design_rule()}")
    results: dict[str, Result] = {}
    metrics: dict[str, Any] = {}
    written: list[str] = []

    for key, sc in scenarios.items():
        prep = prepared[key]

        def run_one(key: str = key, sc: Scenario = sc, prep: PreparedRun = prep) -> None:
            r = build_result(run_prepared(prep), prep, sc)
            m = summary(r, sc.context())
            write_files_atomically(out / RUNS_DIR / key, run_files(r, m))
            results[key] = r
            metrics[key] = m

        what = f"running {sc.name} {sc.controller.type}"
        if kernel_compiled(prep):
            prog.step(what, run_one)
        else:
            prog.step(f"{what}: compiling (first run only)", run_one,
                      after=lambda _dt: " (compiled, cached for next time)")
        written += [f"{RUNS_DIR}/{key}/{name}" for name in ("signals.csv", "run.json", "metrics.json")]

    for name, what in drawn:

        def draw(name: str = name) -> None:
            assert figures is not None
            write_files_atomically(out, {name: figures.png(results, name)})

        prog.step(f"drawing {name} ({what})", draw)
        written.append(name)

    def judge() -> list[dict[str, Any]]:
        from ehservo.sim.result import to_jsonable

        claims = evaluate_claims(results)
        record = {
            "ehservo_version": __version__,
            "overrides": overrides,
            "all_pass": all(c["pass"] for c in claims),
            "runs": {k: r.message for k, r in results.items()},
            "claims": claims,
        }
        write_files_atomically(out, {
            CLAIMS_JSON: json.dumps(to_jsonable(record), indent=2) + "\n",
            CLAIMS_MD: claims_markdown(claims),
        })
        return claims

    claims: list[dict[str, Any]] = prog.step(f"judging the claims ({CLAIMS_JSON}, {CLAIMS_MD})", judge)
    written += [CLAIMS_JSON, CLAIMS_MD]
    return {
        "out_dir": out,
        "files": written,
        "claims": claims,
        "all_pass": all(c["pass"] for c in claims),
        "metrics": metrics,
        "results": results,
        "timings": prog.timings,
        "total_s": time.perf_counter() - t_start,
    }
