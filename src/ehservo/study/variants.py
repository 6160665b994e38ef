"""One row of a study: a variant of the base scenario run and judged, alone or as a lane with others.

:func:`run_variant` runs one set of overrides and returns its row (status, metrics, flags,
diagnostic columns; an error or a divergence is a row too, never an exception);
:func:`run_variants` groups variants that differ only in plant values into lanes of one
compiled call (:func:`ehservo.sim.engine.run_lanes`) and judges them in the kernel where it
can (:mod:`ehservo.analysis.online`); a row equals the same run alone bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ehservo.analysis import online
from ehservo.analysis.claims import PassCriteria
from ehservo.analysis.context import RunContext
from ehservo.analysis.diagnostics import diagnose, diagnostic_columns
from ehservo.analysis.metrics import recovery_time, scalar_metrics
from ehservo.errors import ConfigError, EhservoError
from ehservo.scenario import PLANT_META, Scenario
from ehservo.sim.engine import (
    GRID_RTOL,
    Lane,
    PreparedRun,
    RawRun,
    build_result,
    lane_of,
    lanes_supported,
    prepare,
    run_lanes,
    run_prepared,
    ticks_per_sample,
)
from ehservo.sim.result import Result, Status
from ehservo.sim.stability import max_stable_step, prime_unstable_modes, unstable_mode
from ehservo.study.rows import (
    DIAG_COLUMNS,
    FLAG_COLUMNS,
    MAX_STEP_REFINEMENT,
    STATUS_COMPLETED,
    STATUS_DIVERGED,
    STATUS_ERROR,
    STATUS_EXCEPTION,
    RunOptions,
    metric_columns,
    output_columns,
)

#: set to 1 to run every variant on its own prepared run (no lanes; for benchmarks and bisecting)
NO_LANES_ENV = "EHSERVO_NO_LANES"


#: set to 1 to judge every row after its run from the full log (no in-kernel judging; for benchmarks and tests)
POST_HOC_ENV = "EHSERVO_POST_HOC"


#: set to 1 to build every variant through Scenario.with_overrides (no plant_variant; for benchmarks and tests)
FULL_REBUILD_ENV = "EHSERVO_FULL_REBUILD"


def _adjusted(sc: Scenario, options: RunOptions) -> tuple[Scenario, list[str]]:
    """Apply ``snap_ts`` and ``auto_step`` to a variant (through with_overrides); notes say what changed."""
    notes: list[str] = []
    h = sc.sim.h
    if options.snap_ts:
        Ts = sc.controller.Ts
        n = max(1, round(Ts / h))
        if abs(n * h - Ts) > GRID_RTOL * Ts:
            snapped = n * h
            sc = sc.with_overrides({"controller.Ts": snapped})
            notes.append(f"controller.Ts snapped from {Ts:.6g} to {snapped:.6g} s (a multiple of sim.h = {h:g} s)")
    if options.auto_step:
        model, p, tab = sc.plant_model, sc.plant.vector(), sc.sim.tableau
        if unstable_mode(model, p, h, tab) is not None:
            h_max, mode = max_stable_step(model, p, tab)
            if h > h_max:
                Ts = sc.controller.Ts
                n = math.ceil(Ts / h_max)  # the largest Ts/n that is stable
                if n > MAX_STEP_REFINEMENT * ticks_per_sample(Ts, h):
                    raise ConfigError("sim.h", f"would need Ts/{n} for stability on the {mode} mode; refusing")
                sc = sc.with_overrides({"sim.h": Ts / n})
                notes.append(
                    f"sim.h reduced from {h:g} to {Ts / n:.6g} s (Ts/{n}) for integrator stability ({mode} mode)"
                )
    return sc, notes


#: the part of a Monte Carlo override key before the plant symbol
_PLANT_PREFIX = "plant."


def plant_variant(base: Scenario, overrides: Mapping[str, Any]) -> Scenario | None:
    """``base.with_overrides(overrides)`` for overrides of plant numbers only, without the full rebuild; or None.

    Why: a Monte Carlo row changes a few ``plant.<symbol>`` floats, and ``with_overrides`` rebuilt
    the design parameters from their file, re-checked them and redesigned model (5) for every row
    (~0.5 ms of the ~1 ms it took), though a design that does not follow the plant cannot change
    when only plant numbers do. Here the plant is ``base.plant`` with the new numbers (the full
    path applies the same checked values over the same file parameters, so the groups are equal
    field for field), the plant is checked as the full path checks it (finite model (5) and
    limits, x0 inside the stroke), and everything else, the design's model (5) included, is the
    base's own. Anything else (another key, a design that follows the plant, a value that is not
    a float, any error) gives None: the caller rebuilds through ``with_overrides``, whose error
    rows stay the only ones. Equal to the rebuilt scenario (``tests/unit/test_variants_fast.py``).
    """
    if not overrides or base.design_follows_plant:
        return None
    symbols: dict[str, float] = {}
    for key, value in overrides.items():
        if not isinstance(key, str) or not key.startswith(_PLANT_PREFIX) or type(value) is not float:
            return None
        name = key[len(_PLANT_PREFIX):]
        if not name or "." in name or name in PLANT_META:
            return None
        symbols[name] = value
    try:
        out = base.with_plant_numbers(symbols)
        lim = out.plant_model.operating_limits(out.plant)
    except Exception:  # the full rebuild reports it, as it always did
        return None
    if not lim.x_min < base.sim.x0 < lim.x_max:
        return None
    return out


def _variant_scenario(base: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """The scenario of a variant: :func:`plant_variant` where it applies, else ``base.with_overrides``."""
    fast = None if os.environ.get(FULL_REBUILD_ENV, "") not in ("", "0") else plant_variant(base, overrides)
    return fast if fast is not None else base.with_overrides(overrides)


def _flags(rec: Mapping[str, Any] | None, ctx: RunContext, metrics: Mapping[str, float],
           criteria: PassCriteria) -> dict[str, float]:
    """The claim-style pass flags of a completed run (NaN where a claim does not apply).

    ``rec`` is the run's recovery record at ``criteria.ss_limit`` (None: no disturbance onset).
    """
    nan = math.nan
    flags = {c.name: nan for c in FLAG_COLUMNS}
    phi = ctx.boundary_layer  # the controller's own answer (None: no law has a boundary layer)
    if phi is not None and not math.isnan(metrics["max_abs_S_pre"]):
        flags["pass_in_layer"] = float(metrics["max_abs_S_pre"] <= phi)
    if not math.isnan(metrics["ss_max_abs_e1"]):
        flags["pass_steady_state"] = float(metrics["ss_max_abs_e1"] <= criteria.ss_limit)
    # "back below its pre-step level" only means recovery if the run was settled before the step
    if rec is not None:
        flags["pass_recovery"] = float(rec["settled"] and rec["recovery_time"] <= criteria.recovery_limit)
    applicable = [flags[c.name] for c in FLAG_COLUMNS[:-1] if not math.isnan(flags[c.name])]
    flags["pass"] = float(all(f == 1.0 for f in applicable))
    return flags


def metric_row(result: Result, criteria: PassCriteria | None = None) -> dict[str, float]:
    """Metric, flag and diagnostic columns of one completed run (as the batch computes them).

    ``result.scenario`` supplies the context (limits, the controller's boundary layer).
    """
    ctx = result.scenario.context()
    metrics = scalar_metrics(result, ctx)
    missing = [c.name for c in metric_columns() if c.name not in metrics]
    if missing:  # pragma: no cover - the registry is the only source of both
        raise RuntimeError(f"metrics {missing} are registered but not computed")
    out: dict[str, float] = {c.name: metrics[c.name] for c in metric_columns()}
    criteria = criteria or PassCriteria()
    rec = recovery_time(result, settle_limit=criteria.ss_limit) if result.t.size else None
    out.update(_flags(rec, ctx, metrics, criteria))
    out.update(diagnostic_columns(diagnose(result, ctx)))
    return out


def _failed_row(status: str, message: str, sc: Scenario | None) -> dict[str, Any]:
    row: dict[str, Any] = {c.name: math.nan for c in output_columns()}
    row["status"] = status
    row["message"] = message
    if sc is not None:
        row["h"] = sc.sim.h
        row["Ts"] = sc.controller.Ts
    if status == STATUS_DIVERGED:
        # the claims fail for a run that blew up; for error rows they were never evaluated
        for c in FLAG_COLUMNS:
            row[c.name] = 0.0
    return row


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a Ctrl-C was being handled (then it is no result of the variant)."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def _guarded(sc: Scenario | None, work: Any) -> Any:
    """``work()``, with a bad variant turned into its failed row (a Ctrl-C stays a KeyboardInterrupt)."""
    try:
        return work()
    except EhservoError as exc:
        if _caused_by_interrupt(exc):
            raise KeyboardInterrupt from exc
        return _failed_row(STATUS_ERROR, str(exc), sc)
    except Exception as exc:  # a bug must not cost the other 9 999 runs; the row says what happened
        if _caused_by_interrupt(exc):
            raise KeyboardInterrupt from exc
        return _failed_row(STATUS_EXCEPTION, f"{type(exc).__name__}: {exc}", sc)


def _judged(raw: RawRun, run: PreparedRun, sc: Scenario, notes: list[str], options: RunOptions) -> dict[str, Any]:
    """The row of a finished kernel run: status and message, then (if it completed) metrics, flags, diagnostics."""
    message = "; ".join([raw.message, *notes])
    if raw.status is not Status.COMPLETED:
        return _failed_row(raw.status.value, message, sc)
    result = build_result(raw, run, sc, record_config=False)  # judged here, never saved
    row: dict[str, Any] = {"h": sc.sim.h, "Ts": sc.controller.Ts, "status": STATUS_COMPLETED, "message": message}
    row.update(metric_row(result, options.criteria))
    return row


def _judged_online(raw: RawRun, sc: Scenario, notes: list[str], options: RunOptions, plan: online.Plan,
                   ) -> dict[str, Any]:
    """:func:`_judged` of a lane the kernel judged while it ran (:mod:`ehservo.analysis.online`): the same row."""
    message = "; ".join([raw.message, *notes])
    if raw.status is not Status.COMPLETED:
        return _failed_row(raw.status.value, message, sc)
    assert raw.judged is not None
    ctx = sc.context()
    values, rec = online.row_from(*raw.judged, plan, ctx, options.criteria)
    row: dict[str, Any] = {"h": sc.sim.h, "Ts": sc.controller.Ts, "status": STATUS_COMPLETED, "message": message}
    row.update({c.name: values[c.name] for c in metric_columns()})
    row.update(_flags(rec, ctx, values, options.criteria))
    row.update({c.name: values[c.name] for c in DIAG_COLUMNS})
    return row


def run_variant(base: Scenario, overrides: Mapping[str, Any], options: RunOptions | None = None) -> dict[str, Any]:
    """Run one variant and return its output columns; never raises for a bad variant.

    Parameters
    ----------
    base:
        The base scenario.
    overrides:
        Dotted key → value (``base.with_overrides(overrides)`` is the variant).
    options:
        How to run it (default :class:`RunOptions`).

    Returns
    -------
    dict
        One value per :func:`output_columns` name: ``h``, ``Ts``, ``status``, ``message``,
        the metrics, the pass flags and the diagnostic columns.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C (also when another exception was raised because of it): an interrupted
        run is never a row.
    """
    return run_variants(base, [overrides], options)[0]


@dataclasses.dataclass
class _Variant:
    index: int
    sc: Scenario
    notes: list[str]


def _lane_key(overrides: Mapping[str, Any], sc: Scenario) -> tuple[Any, ...] | None:
    """What variants of one base must share to run as lanes of one prepared run (None: run alone).

    Variants of the same base differ only where their overrides do; two whose overrides
    outside ``plant.*`` are equal, whose step and sample time (after ``auto_step``) are
    equal and whose controller is designed on the same numbers (``design.follows_plant``
    makes the design move with the plant) differ only in the plant's values: its compiled
    vector, initial state and limits, which is what a lane holds.
    """
    if os.environ.get(NO_LANES_ENV, "") not in ("", "0"):
        return None
    other = tuple((k, repr(v)) for k, v in sorted(overrides.items()) if not k.startswith("plant."))
    try:
        key = (other, sc.plant_model, sc.sim, sc.controller.Ts, sc.design_model_numbers())
        hash(key)
    except (TypeError, EhservoError):
        return None
    return key


def run_variants(
    base: Scenario, overrides: Sequence[Mapping[str, Any]], options: RunOptions | None = None
) -> list[dict[str, Any]]:
    """The rows of many variants, each equal to what :func:`run_variant` returns for it alone.

    Variants that differ from each other only in plant values (a Monte Carlo over the plant,
    or the draws of one tuning candidate) are prepared once and run as lanes of one
    compiled call (:func:`ehservo.sim.engine.run_lanes`): each lane is the single-run loop on
    its own plant, so its row is bit-identical to running it alone (tested), while the
    per-run preparation (inputs on the time grids, the compiled controller) is done once.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C: no row of the call is returned.
    """
    options = options or RunOptions()
    rows: list[dict[str, Any] | None] = [None] * len(overrides)
    groups: dict[Any, list[_Variant]] = {}
    built = [_guarded(None, lambda ov=ov: _variant_scenario(base, ov)) for ov in overrides]
    _prime_step_checks([sc for sc in built if isinstance(sc, Scenario)])
    for i, ov in enumerate(overrides):
        sc = built[i]
        if isinstance(sc, Scenario):
            out = _guarded(None, lambda sc=sc, i=i: _Variant(i, *_adjusted(sc, options)))
        else:  # with_overrides' own error row
            out = sc
        if not isinstance(out, _Variant):
            rows[i] = out
            continue
        key = _lane_key(ov, out.sc)
        groups.setdefault(key if key is not None else ("alone", i), []).append(out)
    for members in groups.values():
        for i, row in _run_group(members, options).items():
            rows[i] = row
    assert all(r is not None for r in rows)
    return rows  # type: ignore[return-value]


def _prime_step_checks(scs: list[Scenario]) -> None:
    """The step checks of a chunk's variants in one vectorised pass (:func:`prime_unstable_modes`).

    Grouped by what the check depends on besides the plant's values (model, step, tableau);
    the later per-variant checks (auto step, :func:`lane_of`) are then lookups with the same answer.
    """
    groups: dict[tuple[Any, ...], tuple[Any, list[Any]]] = {}
    for sc in scs:
        try:
            tab = sc.sim.tableau  # by identity in the key: hashing a tableau hashes its Fractions
            group = groups.setdefault((sc.plant_model, sc.sim.h, id(tab)), (tab, []))
            group[1].append(sc.plant.vector())
        except (EhservoError, TypeError):  # a variant the ordinary path turns into its error row
            continue
    for (model, h, _), (tab, ps) in groups.items():
        try:
            prime_unstable_modes(model, ps, h, tab)
        except Exception:  # a bad variant's modes: its own check reports it (as an error row)
            continue


def _run_group(members: list[_Variant], options: RunOptions) -> dict[int, dict[str, Any]]:
    """Rows of variants that may share a prepared run (first member's), run as lanes."""
    first = members[0]
    run = _guarded(first.sc, lambda: prepare(first.sc))
    if not isinstance(run, PreparedRun):  # the first one's own error; the others may still be fine alone
        out = {first.index: run}
        for v in members[1:]:
            out.update(_run_group([v], options))
        return out
    if len(members) == 1 or not lanes_supported(run):
        return {v.index: _alone(v, run, first, options) for v in members}
    rows: dict[int, dict[str, Any]] = {}
    lanes: list[Lane] = []
    laned: list[_Variant] = []
    for v in members:
        lane = _guarded(v.sc, lambda v=v: lane_of(run, v.sc))
        if isinstance(lane, Lane):
            lanes.append(lane)
            laned.append(v)
        else:
            rows[v.index] = lane
    plan = online.plan_of(run) if os.environ.get(POST_HOC_ENV, "") in ("", "0") else None
    if plan is None:
        for v, raw in zip(laned, run_lanes(run, lanes)):
            rows[v.index] = _guarded(v.sc, lambda v=v, raw=raw: _judged(raw, run, v.sc, v.notes, options))
        return rows
    consts = np.array([plan.constants(v.sc.context()) for v in laned])
    for v, raw in zip(laned, run_lanes(run, lanes, plan, consts)):
        rows[v.index] = _guarded(v.sc, lambda v=v, raw=raw: _judged_online(raw, v.sc, v.notes, options, plan))
    return rows


def _alone(v: _Variant, run: PreparedRun, first: _Variant, options: RunOptions) -> dict[str, Any]:
    def work() -> dict[str, Any]:
        own = run if v is first else prepare(v.sc)
        return _judged(run_prepared(own), own, v.sc, v.notes, options)

    return _guarded(v.sc, work)


def replay_variant(base: Scenario, overrides: Mapping[str, Any], options: RunOptions | None = None) -> Result:
    """The full :class:`Result` (all signals, resolved configuration) of one variant.

    Runs through :meth:`Scenario.run`, the single-run path; ``metric_row(result, criteria)``
    equals the batch row's columns exactly (tested). Raises :class:`EhservoError` for a bad variant.
    """
    sc, notes = _adjusted(base.with_overrides(overrides), options or RunOptions())
    result = sc.run()
    if notes:
        meta = {**result.meta, "message": "; ".join([result.message, *notes])}
        result = dataclasses.replace(result, meta=meta)
    return result
