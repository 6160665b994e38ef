"""The page's Monte Carlo study: validated from the page, run in a thread of the server, summarised."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from ehservo.analysis.diagnostics import CODES, DIAGNOSTIC_COLUMNS
from ehservo.dashboard.controls import MAX_PAGE_INT
from ehservo.dashboard.security import DEFAULT_LIMITS
from ehservo.dashboard.settings import Settings, shell_quote
from ehservo.errors import ConfigError, EhservoError
from ehservo.scenario import Scenario
from ehservo.study.distributions import DISTRIBUTION_FORMS, parse_vary
from ehservo.study.montecarlo import MAX_SEED, MonteCarloConfig, input_units
from ehservo.study.progress import Progress
from ehservo.study.rows import MAX_ROWS
from ehservo.study.runner import run_batch
from ehservo.study.summary import failed_mask, pass_rates, status_counts, wilson_interval
from ehservo.study.table import BatchTable

__all__ = ["MAX_MC_RUNS", "MonteCarloJob", "mc_summary", "monte_carlo_config"]

#: Largest Monte Carlo the page starts by default: it runs in the server process on one core (``--max-mc-runs``).
MAX_MC_RUNS = DEFAULT_LIMITS.max_mc_runs


class _PageProgress(Progress):
    """Counts finished runs for the page (prints nothing)."""

    def __init__(self, total: int) -> None:
        super().__init__(total, "montecarlo", enabled=False)
        self.lock = threading.Lock()

    def update(self, n: int) -> None:
        with self.lock:
            self.done += n


class MonteCarloJob:
    """A Monte Carlo study running in a thread of the server, polled by the page.

    The table is :func:`ehservo.study.montecarlo.run_montecarlo`'s (the same draws
    ``MonteCarloConfig.draw`` and the same :func:`run_batch`; a unit test checks the two
    tables are equal); it runs in this process (one worker) so it needs no process pool.
    """

    def __init__(self, config: MonteCarloConfig, base: Scenario) -> None:
        self.config = config
        self.base = base
        self.progress = _PageProgress(config.n)
        self.table: BatchTable | None = None
        self.error: str | None = None
        self.t0 = time.perf_counter()
        self.wall: float | None = None
        self._thread = threading.Thread(target=self._run, name="ehservo-dashboard-mc", daemon=True)

    def start(self) -> MonteCarloJob:
        self._thread.start()
        return self

    def run_here(self) -> BatchTable:
        """Run in the calling thread (tests, notebooks); returns the table or raises."""
        self._run()
        if self.table is None:
            raise ConfigError("montecarlo", self.error or "the study did not finish")
        return self.table

    def _run(self) -> None:
        try:
            variants = []
            inputs: dict[str, list[Any]] = {}
            for i in range(self.config.n):
                row, ov = self.config.draw(i, self.base)
                for k, v in row.items():
                    inputs.setdefault(k, []).append(v)
                variants.append(ov)
            self.table = run_batch(
                self.base, variants, inputs=inputs, input_units=input_units(), options=self.config.options,
                workers=1, progress=self.progress, meta={"montecarlo": self.config.to_config()},
            )
        except EhservoError as exc:
            self.error = str(exc)
        except Exception as exc:  # a bug: the page says so in one line, the server log has the traceback
            import traceback

            traceback.print_exc()
            self.error = f"internal error ({type(exc).__name__}); the server log has the details"  # text: log only
        finally:
            self.wall = time.perf_counter() - self.t0

    @property
    def running(self) -> bool:
        return self.wall is None

    def command(self) -> str:
        """The ``ehservo montecarlo`` command that makes the same table."""
        c = self.config
        parts = ["ehservo", "montecarlo", shell_quote(c.scenario), "--out", "mc", "--n", str(c.n),
                 "--seed", str(c.seed)]
        if c.vary:
            for key, dist in c.vary:
                parts += ["--vary", shell_quote(f"{key}={dist.text()}")]
        else:
            parts += ["--uncertainty", repr(c.uncertainty)]
        for line in c.sets:
            parts += ["--set", shell_quote(line)]
        return " ".join(parts)


def mc_summary(table: BatchTable) -> dict[str, Any]:
    """Pass count and rate with its 95 % Wilson interval, the status counts, each claim's pass count and
    how many runs each diagnostic fired in (as ``ehservo montecarlo`` counts them)."""
    n = len(table)
    passed = int(n - np.sum(failed_mask(table)))
    fired = {}
    for name, _, _ in DIAGNOSTIC_COLUMNS:
        if name in table:
            code = next((c for c in CODES if name.startswith(c + "_")), name)
            fired[code] = int(np.sum(~np.isnan(table[name])))
    return {"n": n, "passed": passed, "pass_rate": passed / n if n else math.nan,
            "pass_rate_ci95": wilson_interval(passed, n), "status_counts": status_counts(table),
            "claims": {k: v for k, v in pass_rates(table).items() if k != "pass"}, "diagnostics": fired}


def _integer(value: Any, key: str, lo: int, hi: int) -> int:
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            raise ConfigError(key, f"must be an integer in [{lo}, {hi}], got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(key, f"must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def monte_carlo_config(settings: Settings, n: Any, seed: Any, uncertainty: Any, vary: Any,
                       max_runs: int = MAX_MC_RUNS) -> MonteCarloConfig:
    """The study the page asks for, validated (a bad N, seed, δ or vary line: ConfigError naming it)."""
    n_runs = _integer(n, "--n", 1, min(max_runs, MAX_ROWS))
    seed_value = _integer(seed, "--seed", 0, MAX_SEED)
    delta = uncertainty
    if isinstance(delta, str):
        try:
            delta = float(delta.strip())
        except ValueError:
            delta = None
    if isinstance(delta, bool) or not isinstance(delta, int | float) or (
            isinstance(delta, int) and abs(delta) > MAX_PAGE_INT):  # float() of a 400-digit integer overflows
        raise ConfigError("--uncertainty", f"must be a number in (0, 1), got {str(uncertainty)[:40]!r}")
    if vary is None:
        vary = ""
    if not isinstance(vary, str):
        raise ConfigError("--vary", f"must be lines of KEY=DIST ({DISTRIBUTION_FORMS})")
    lines = [v.strip() for v in vary.splitlines() if v.strip()]
    return MonteCarloConfig(
        scenario=settings.scenario, n=n_runs, seed=seed_value, sets=tuple(settings.set_lines()),
        vary=tuple(parse_vary(v) for v in lines), uncertainty=float(delta),
    )

