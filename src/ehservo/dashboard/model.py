"""The dashboard's server state: the scenario bases, a cache of recent runs, the Monte Carlo jobs.

Nothing here imports dash or plotly, so all of it is tested without a browser. Every value
from the page becomes a ``key=value`` override read like ``--set``
(:func:`~ehservo.dashboard.controls.parse_page_value`) and goes through
:meth:`Scenario.with_overrides`, the one variant builder: ``plant.*`` is the simulated plant,
``design.*`` the model the controller is designed on, exactly as on the command line. A bad
value raises :class:`~ehservo.errors.ConfigError` naming the key and the allowed range; the
callbacks show that message on the page.

The page is untrusted (:mod:`ehservo.dashboard.security`): :meth:`Model.settings` accepts
only the keys of the controls the server built from the parameter metadata
(:func:`~ehservo.dashboard.controls.controls_for`), and :meth:`Model.from_page` rebuilds every
settings record the page sends back (pins, exports, Monte Carlo) through it, so a hand-crafted
request can name no other key, scenario, law, estimator, sensing profile, import path or file,
and no run over the server's :class:`~ehservo.dashboard.security.Limits`.

The page runs every scenario on a rig with the estimator ``auto`` picks
(:mod:`ehservo.dashboard.choices`), and records both as overrides: the ``--set`` command and
the exported TOML say what the plotted run assumed.
"""

from __future__ import annotations

import collections
import contextlib
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from ehservo.analysis.diagnostics import diagnose
from ehservo.analysis.metrics import scalar_metrics
from ehservo.dashboard.choices import (
    AUTO,
    CHOICE_KEYS,
    DEFAULT_PROFILE,
    ESTIMATOR_KEY,
    choices_of,
    controller_override,
    profile_value,
    sensing_override,
)
from ehservo.dashboard.controls import SECTION_SIM, Control, controls_for, parse_page_value
from ehservo.dashboard.montecarlo import MonteCarloJob, monte_carlo_config
from ehservo.dashboard.runs import RunView
from ehservo.dashboard.security import DEFAULT_LIMITS, Limits, Policy, RunWork
from ehservo.dashboard.settings import Settings, toml_value
from ehservo.errors import ConfigError
from ehservo.scenario import Scenario, builtin_names, load_scenario
from ehservo.sensing.chain import profile_names
from ehservo.sim.result import Result

__all__ = ["MAX_PINS", "Model"]

#: Scenario variants (scenario x controller x sensing x estimator) kept for the panel and the runs.
MAX_BASES = 256
#: Pinned runs drawn over the current one by default (each is a run kept in the cache; ``--max-pins``).
MAX_PINS = DEFAULT_LIMITS.max_pins
#: Runs kept in memory (~0.5 MB each for a paper scenario) for pins, exports and repeats.
RUN_CACHE = 32
#: ... and at most this many bytes of their signals: runs at the row limit are ~20 MB each.
RUN_CACHE_BYTES = 512 * 1024 * 1024
#: Finished Monte Carlo studies kept for the page to read (each holds its table).
MAX_JOBS = 8
#: Simulations running at once in the server (one per core of a small machine); more requests wait.
MAX_CONCURRENT_RUNS = 2
#: How long a request waits for a free simulation slot [s] before it is refused as "busy".
BUSY_TIMEOUT_S = 60.0
#: Longest key a message repeats back (longer ones are no key of the panel: the message says "page").
MAX_KEY_CHARS = 80


class Model:
    """The server's state: scenario bases, a cache of recent runs, and the Monte Carlo jobs.

    Parameters
    ----------
    scenario:
        The scenario shown first (built-in name or TOML file): it and the built-in ones are
        the scenarios the page may choose.
    sets:
        ``--set`` lines applied to that scenario (the page's overrides come on top).
    policy:
        What the page may choose beyond registered names and metadata keys, and the work
        limits (:class:`~ehservo.dashboard.security.Policy`; default: nothing more, default limits).

    Raises
    ------
    ConfigError
        For a bad scenario or ``--set``, or a scenario already over the limits (naming the flag).
    """

    def __init__(self, scenario: str = "paper-nominal", sets: Sequence[str] = (), *,
                 policy: Policy | None = None) -> None:
        self.initial = str(scenario)
        self.initial_sets = tuple(sets)
        self.policy = policy if policy is not None else Policy()
        self._runs: collections.OrderedDict[str, RunView] = collections.OrderedDict()
        self._lock = threading.Lock()
        self._slots = threading.BoundedSemaphore(MAX_CONCURRENT_RUNS)
        self._bases: dict[tuple[str, str, Any, Any], Scenario] = {}
        self._choices: dict[tuple[str, str, Any, Any], dict[str, Any]] = {}
        self.jobs: dict[str, MonteCarloJob] = {}
        self._job_count = 0
        names = builtin_names()
        self.scenarios = names if self.initial in names else [self.initial, *names]
        sc = self.base(self.initial)  # a bad scenario or --set: one line before anything is served
        self.policy.limits.check_run(RunWork.of(sc), f"the scenario {self.initial}")
        # a scenario (or --set line) that names its rig is shown on that rig; any other on the default one
        own = (sc.table.get("sensing") or {}).get("profile")
        self.default_profile = own if isinstance(own, str) and own in profile_names() else DEFAULT_PROFILE
        try:
            self.base(self.initial, "", self.default_profile)
        except ConfigError:
            # no estimator gives this controller what it needs on that rig: open on the scenario's own
            # sensing rather than not at all (the menu shows the refusal when the rig is chosen)
            self.default_profile = sc.sensing.profile if sc.sensing.profile in profile_names() else "ideal"

    @property
    def limits(self) -> Limits:
        return self.policy.limits

    def sets_for(self, scenario: str) -> tuple[str, ...]:
        return self.initial_sets if scenario == self.initial else ()

    def base(self, scenario: str, controller: str | None = "", profile: Any = None, estimator: Any = AUTO) -> Scenario:
        """The scenario with its start-up ``--set`` lines, the controller choice and (unless ``profile`` is
        None: the scenario's own sensing) the sensing and estimator choice (:func:`sensing_override`); cached."""
        if not isinstance(scenario, str) or not scenario or scenario not in self.scenarios:
            # the value sent is not echoed: it may be a path the page probes for
            raise ConfigError("scenario", "is not one this dashboard offers; one of " + ", ".join(self.scenarios))
        if controller is not None and not isinstance(controller, str):
            raise ConfigError("controller", "must be a composite or law name chosen in the controller menu")
        if profile is not None:
            # validated before the key is built: only names and checked files are cache keys
            profile = profile_value(profile, self.policy)
            if not isinstance(estimator, str):
                raise ConfigError(ESTIMATOR_KEY, f"must be {AUTO} or a registered estimator")
        key = (scenario, controller or "", profile, estimator if profile is not None else None)
        with self._lock:
            cached = self._bases.get(key)
        if cached is not None:
            return cached
        if profile is None:
            with _computable((), self.sets_for(scenario)):
                sc = load_scenario(scenario, self.sets_for(scenario)).with_overrides(
                    controller_override(controller, self.policy))
        else:
            own = self.base(scenario, controller)
            choice = sensing_override(own, profile, estimator, self.policy)
            with _computable(tuple(choice.items()), self.sets_for(scenario)):
                sc = own.with_overrides(choice)
            with self._lock:
                self._choices[key] = choice
        with self._lock:
            if len(self._bases) >= MAX_BASES:  # a page cycling through menus must not grow the server without bound
                old = next(iter(self._bases))
                self._bases.pop(old)
                self._choices.pop(old, None)
            self._bases[key] = sc
        return sc

    def sensing_choice(self, scenario: str, controller: str | None, profile: Any, estimator: Any) -> dict[str, Any]:
        """The ``sensing.profile`` and estimator overrides of a choice ("auto" resolved), validated."""
        if profile is None:
            return {}
        for _ in range(2):  # another thread may evict the entry between the two lookups: build it again
            self.base(scenario, controller, profile, estimator)
            key = (scenario, controller or "", profile_value(profile, self.policy), estimator)
            with self._lock:
                choice = self._choices.get(key)
            if choice is not None:
                return dict(choice)
        own = self.base(scenario, controller)
        return sensing_override(own, profile, estimator, self.policy)

    def controls(self, scenario: str, controller: str | None = "", profile: Any = DEFAULT_PROFILE,
                 estimator: Any = AUTO) -> list[Control]:
        """The panel's controls: those of the scenario under the controller, sensing and estimator choice."""
        profile = profile_value(profile, self.policy)  # the page names one (None would be the scenario's own)
        return controls_for(self.base(scenario, controller, profile, estimator),
                            files=self.policy.files_dir is not None)

    def settings(self, scenario: str, controller: str | None, values: Mapping[str, Any],
                 profile: Any = DEFAULT_PROFILE, estimator: Any = AUTO) -> Settings:
        """The page's values as settings: each read like ``--set``, kept where it differs from the scenario.

        Only the keys of :meth:`controls` are accepted, each within its declared range, and
        the run they make must be within the limits. Raises ConfigError (naming the key and
        its range, or the limit) otherwise. The controller, sensing profile and estimator
        choices are always recorded (the estimator resolved when "auto"), so the settings
        say what the run assumed.
        """
        profile = profile_value(profile, self.policy)  # the page always names one (None is no choice of its)
        base = self.base(scenario, controller, profile, estimator)
        by_key = {c.key: c for c in controls_for(base, files=self.policy.files_dir is not None)}
        overrides: dict[str, Any] = dict(controller_override(controller, self.policy))
        overrides.update(self.sensing_choice(scenario, controller, profile, estimator))
        for key, raw in values.items():
            control = by_key.get(key) if isinstance(key, str) else None
            if control is None:
                shown = key if isinstance(key, str) and key.isprintable() and len(key) <= MAX_KEY_CHARS else "page"
                raise ConfigError(shown, "is not a control of this scenario and controller (the page may set only "
                                  "the keys of its panel); reload the page")
            value = parse_page_value(control, raw)
            if _same(value, control.value):
                continue
            if control.info.path and value != control.info.default:  # a built-in name ("paper") is no file
                value = self.policy.file_value(key, value)
                if _same(value, control.value):
                    continue
            overrides[key] = value
        settings = Settings(scenario, self.sets_for(scenario), tuple(overrides.items()))
        self.check(self.scenario(settings))  # validate now: the message names the key
        return settings

    def from_page(self, data: Any) -> Settings:
        """Settings the page sends back (its store, a pin, an export or Monte Carlo request), rebuilt.

        The record is the page's, so untrusted: it is read back through :meth:`settings`
        (offered scenario, controller menu choice, offered sensing profile, registered
        estimator, control keys within range, limits) and the server's own ``--set`` lines
        replace whatever it says about them.
        """
        s = Settings.from_json(data)
        if len({k for k, _ in s.overrides}) != len(s.overrides):  # a key twice: not a record this server wrote
            raise ConfigError("settings", "the page sent settings the server cannot read; reload the page")
        controller, profile, estimator, values = choices_of(dict(s.overrides))
        return self.settings(s.scenario, controller, values, profile, estimator)

    def check(self, sc: Scenario, what: str = "a run") -> None:
        """Raise ConfigError if a run of ``sc`` is over the limits (before anything runs)."""
        self.limits.check_run(RunWork.of(sc), what)

    def scenario(self, settings: Settings) -> Scenario:
        root = self.base(settings.scenario, "")
        with _computable(settings.overrides, settings.sets):
            return root.with_overrides(dict(settings.overrides))

    def is_cached(self, settings: Settings) -> bool:
        with self._lock:
            return settings.cache_key() in self._runs

    def run(self, settings: Settings) -> RunView:
        """The run of these settings (from the cache when it was run before); within the limits."""
        key = settings.cache_key()
        with self._lock:
            hit = self._runs.get(key)
            if hit is not None:
                self._runs.move_to_end(key)
                return hit
        sc = self.scenario(settings)
        self.check(sc)
        if not self._slots.acquire(timeout=BUSY_TIMEOUT_S):
            raise ConfigError("server", f"busy: {MAX_CONCURRENT_RUNS} runs have been going for over "
                              f"{BUSY_TIMEOUT_S:g} s; try again")
        try:
            t0 = time.perf_counter()
            with _computable(settings.overrides, settings.sets):
                result = sc.run()
            run_time = time.perf_counter() - t0
        finally:
            self._slots.release()
        with _computable(settings.overrides, settings.sets):
            ctx = sc.context()
            view = RunView(settings, sc, result, ctx, scalar_metrics(result, ctx), diagnose(result, ctx), run_time)
        with self._lock:
            self._runs[key] = view
            while len(self._runs) > 1 and (len(self._runs) > RUN_CACHE or sum(
                    _nbytes(v.result) for v in self._runs.values()) > RUN_CACHE_BYTES):
                self._runs.popitem(last=False)
        return view

    def warm(self) -> float:
        """Run the first page's run once (compiles or loads its kernel); returns the seconds it took."""
        t0 = time.perf_counter()
        self.run(self.settings(self.initial, "", {}, self.default_profile))
        return time.perf_counter() - t0

    # -- Monte Carlo ----------------------------------------------------------------
    def start_monte_carlo(self, settings: Settings, n: Any, seed: Any, uncertainty: Any, vary: Any) -> str:
        """Start a study of the current settings in a thread; returns its id. One study at a time.

        ``settings`` must come from :meth:`settings` or :meth:`from_page`; the vary lines may
        name the numeric and choice controls of the plant, design and controller (not sim.*,
        which would change the work per run, and no file), and the study must be within the
        limits on runs and total integration steps.
        """
        with self._lock:
            if any(j.running for j in self.jobs.values()):
                raise ConfigError("montecarlo", "a Monte Carlo study is already running; wait for it to finish")
        config = monte_carlo_config(settings, n, seed, uncertainty, vary, max_runs=self.limits.max_mc_runs)
        controller, profile, estimator, _ = choices_of(dict(settings.overrides))
        varied = {c.key: c for c in self.controls(settings.scenario, controller, profile, estimator)
                  if c.section != SECTION_SIM and not c.info.path and c.kind in ("float", "int", "bool", "choice")}
        for key, _dist in config.vary:
            if key not in varied:
                raise ConfigError("--vary", "may vary the numeric and choice controls of the plant, design and "
                                  "controller shown in the panel; this key is not one of them")
        sc = self.scenario(settings)
        work = RunWork.of(sc)
        self.limits.check_run(work, "a run of the study")
        self.limits.check_study(config.n, work)
        base = config.base()  # checks the perturbation against the scenario: one line, before any run
        with self._lock:
            self._job_count += 1
            job_id = f"mc{self._job_count}"
            self.jobs[job_id] = MonteCarloJob(config, base).start()
            finished = [k for k, j in self.jobs.items() if not j.running]
            for k in finished[: max(0, len(self.jobs) - MAX_JOBS)]:
                del self.jobs[k]  # the oldest finished studies: their tables are what holds the memory
        return job_id

    def job(self, job_id: Any) -> MonteCarloJob:
        job = self.jobs.get(job_id) if isinstance(job_id, str) else None
        if job is None:
            raise ConfigError("montecarlo", "no such study on this server (was it restarted?); start it again")
        return job


#: What the model's numerics raise for values inside their declared ranges that still cannot be
#: computed (plant.A = 1e308 overflows a product, design.m = 5e-324 divides by zero, an eigenvalue
#: solver meets an inf): bad input from the page's point of view, not a bug of the page.
NUMERIC_FAILURES: tuple[type[Exception], ...] = (ArithmeticError, np.linalg.LinAlgError)


@contextlib.contextmanager
def _computable(overrides: Sequence[tuple[str, Any]], sets: Sequence[str] = ()) -> Iterator[None]:
    """Turn a numeric failure of building or running a variant into one ConfigError naming what was changed."""
    try:
        with np.errstate(all="ignore"):  # the run's own divergence check reports non-finite states
            yield
    except NUMERIC_FAILURES as exc:
        # the page's changes, or (for the server's own scenario) its --set lines
        # blame the values typed into the panel, else the server's --set lines, and only then the menu
        # choices (every record carries the sensing and estimator choice; they rarely break the numbers)
        typed = [(k, v) for k, v in overrides if k not in CHOICE_KEYS]
        blamed = typed or ([] if sets else list(overrides))
        keys = [k for k, _ in blamed] or [str(line).split("=", 1)[0].strip() for line in sets]
        key = keys[0] if len(keys) == 1 else "values"
        what = ", ".join(f"{k}={toml_value(v)}" for k, v in blamed) or ", ".join(map(str, sets)) or "the scenario"
        raise ConfigError(key, f"the model's numbers cannot be computed with {what} ({type(exc).__name__}: an "
                          "overflow, a division by zero or a non-finite matrix); choose values nearer the "
                          "scenario's") from None


def _nbytes(result: Result) -> int:
    return int(sum(np.asarray(v).nbytes for v in result.signals.values()))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return float(a) == float(b)
    return bool(a == b)
