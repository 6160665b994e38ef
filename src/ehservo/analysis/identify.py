"""Identify plant parameters from measured data: output-error least squares on the simulated plant.

Each experiment is a table of the valve voltage ``u`` the rig received and the signals it
measured (position ``x``, optionally the chamber pressures ``p_A``/``p_B`` or the load
pressure ``p_L``), sampled at a fixed rate. The plant model is simulated on the recorded
voltage (a scenario with the ``open-loop`` law replaying it, ``signal = "csv"``, through
:func:`ehservo.sim.engine.simulate`), and the chosen parameters are adjusted by
:func:`scipy.optimize.least_squares` until the simulated signals match the measured ones.

- **Residuals** are (simulated − measured)/σ per signal, σ the stated sensor noise level
  (:data:`DEFAULT_NOISE`: 1 µm, 0.05 bar), so signals of different units weigh by how well
  they are measured; all experiments are fitted at once. Per experiment the initial
  position is estimated (the first sample is noisy, and the spring, the volumes and the
  stops see the absolute position), and so are the initial chamber pressures when the
  replay starts at the measured ones; these shifts enter through sensitivities at a
  linearisation point, profiled out by linear least squares (as are optional constant
  sensor offsets, ``offsets``); the point is moved to each solution and the fit repeated
  until it stays put (:func:`_fit_from`), so the result does not depend on the start.
- **Starts**: ``starts`` > 1 (``--starts``) fits from spread start points too and keeps the
  lowest χ²; a single fit failing the χ² test does so on its own (:func:`identify`).
- **Misfit**: a χ² p-value and a Ljung–Box whiteness test of the residuals
  (:func:`~ehservo.analysis.identify_result.misfit_tests`) warn when the model does not
  explain the data to the noise level.
- **Parameters** move on a log scale when they are positive by nature (their range has a
  lower bound >= 0 and they start > 0), else linearly in units of their start value, with
  coordinates 0 at the start; bounds come from the parameter ranges (``Params.field_info``),
  narrowed by ``bounds`` and by the ordered pairs a model checks (:data:`ORDERED_PAIRS`:
  F_c <= F_s; when both are fitted, F_s is F_c plus a positive gap on a log scale).
- **Confidence intervals** come from the Jacobian J of the scaled residuals at the
  estimate: cov = s²·(JᵀJ)⁻¹ with s² = Σr²/(N − n_p − n_nuisance) (the reduced χ²: about 1
  when the residuals are at the stated noise level), 95 % intervals (normal quantile;
  for a log-scale parameter value·exp(±1.96·σ_θ), asymmetric in the value).
  A parameter is flagged **not identifiable** when its column of J is zero (no effect on
  the measured signals), when its 95 % interval spans more than ±100 % (a factor 2 for
  log-scale parameters), or when J is near-singular; pairs with ``|correlation|`` > 0.99 are
  reported.

A parameter combination the model refuses (a range or cross-field check, an integration
step the check rejects) or a diverged simulation counts as a failed evaluation: its
residuals are :data:`PENALTY` each, which the trust-region method steps back from.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ehservo.analysis.identify_data import (  # noqa: F401 - the public names of identification, in one place
    COLUMN_UNITS,
    DEFAULT_NOISE,
    REQUIRED_COLUMNS,
    SIGNAL_UNITS,
    Experiment,
    add_noise,
    column_name,
    experiment_from_result,
    read_experiment,
    unique_names,
    write_experiment_csv,
)
from ehservo.analysis.identify_problem import (  # noqa: F401
    DIFF_STEP,
    ORDERED_PAIRS,
    FitParameter,
    Problem,
    Trace,
    _step,
    fit_parameter,
)
from ehservo.analysis.identify_result import (  # noqa: F401
    P_MISFIT,
    Estimate,
    FitResult,
    analyse,
    misfit_tests,
    misfit_warnings,
)
from ehservo.errors import ConfigError

#: re-linearisations of the initial-state shifts at most (each followed by a re-fit from the last estimate)
MAX_RELINEARISE = 6
#: a re-linearisation that absorbs less than this (in units of the difference step) ends them
RELINEARISE_TOL = 1e-3
#: starts tried besides the given one when a single fit fails the misfit test
AUTO_STARTS = 4
#: multi-start points are drawn within this factor of the start value (log-scale parameters), clipped to the bounds
START_SPREAD = 10.0
#: estimates from starts whose χ² is within this of the best are "the same minimum"
SAME_CHI2 = 1.0


def _fit_from(problem: Problem, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray, fun: Callable[..., np.ndarray],
              *, max_nfev: int | None, diff_step: float, x_scale: Any) -> tuple[np.ndarray, Any, int, int]:
    """Least squares from θ, re-linearising the initial-state shifts at each solution until they stay put.

    The shifts of the initial position and pressures enter through sensitivities taken at
    a linearisation point; starting far from the truth, the first solution is biased by
    sensitivities of the wrong parameters (0 of 6 intervals held the truth from a start
    ×2–10 off). Moving the point to the solution and solving again converges in 2–3 rounds
    to the point where the linearisation is exact (a Gauss–Seidel iteration between the
    parameters and the initial state).
    """
    from scipy.optimize import least_squares

    problem.reset(theta)
    rounds = nfev = 0
    sol: Any = None
    while rounds < MAX_RELINEARISE:
        rounds += 1
        sol = least_squares(fun, theta, jac="2-point", bounds=(lo, hi), method="trf", x_scale=x_scale,
                            diff_step=diff_step, max_nfev=max_nfev, xtol=1e-10, ftol=1e-10, gtol=1e-10)
        nfev += int(sol.nfev)
        theta = sol.x
        if problem.relinearise(theta) < RELINEARISE_TOL:
            break
    return theta, sol, rounds, nfev


def start_points(problem: Problem, n: int, seed: int = 0) -> list[np.ndarray]:
    """θ of ``n`` starts spread over the parameter ranges (a Latin hypercube; the given start not included).

    A log-scale parameter is drawn log-uniformly within a factor :data:`START_SPREAD` of
    its start value, a linear one within ±100 % of it, both clipped to the bounds.
    """
    from scipy.stats import qmc

    if n <= 0:
        return []
    u = qmc.LatinHypercube(d=len(problem.parameters), seed=seed).random(n)
    spans = []
    for p in problem.parameters:
        lo, hi = p.theta_bounds()
        w = math.log(START_SPREAD) if p.log or p.above is not None else 1.0
        spans.append((max(lo, -w), min(hi, w)))
    a, b = (np.array(v) for v in zip(*spans))
    return [a + (b - a) * row for row in u]


def identify(problem: Problem, *, max_nfev: int | None = None, diff_step: float = DIFF_STEP,
             x_scale: Any = 1.0, progress: Callable[[int, float], None] | None = None,
             starts: int = 1, seed: int = 0, auto_starts: int = AUTO_STARTS) -> FitResult:
    """Fit ``problem`` with :func:`scipy.optimize.least_squares` (trust-region reflective, bounds).

    Parameters
    ----------
    starts:
        Fits from this many start points: the problem's own plus ``starts - 1`` spread
        over the ranges (:func:`start_points`); the lowest χ² wins. With 1, and a fit that
        fails the χ² test (:func:`~ehservo.analysis.identify_result.misfit_tests`),
        :data:`AUTO_STARTS` (``auto_starts``) more are tried: a local minimum is the usual cause. Either is
        reported (``FitResult.starts``, a warning).
    seed:
        Seed of the spread start points.
    auto_starts:
        How many starts a single fit that fails the χ² test adds (0: none).
    """
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise ConfigError("--starts", f"must be an integer >= 1, got {starts!r}")
    with problem.session():
        theta0 = problem.theta0()
        lo, hi = (np.array(b, float) for b in zip(*(p.theta_bounds() for p in problem.parameters)))

        def fun(theta: np.ndarray) -> np.ndarray:
            r = problem.residuals(theta)
            if progress is not None:
                progress(problem.n_evaluations, 0.5 * float(r @ r))
            return r

        _, ok0 = problem.evaluate(theta0)
        if not ok0:
            raise ConfigError("--fit", f"the replay of plant model {problem.model_name!r} (--model) fails (diverges or "
                              "is refused) at the start values; check --model, the --set values and the data")
        kw = {"max_nfev": max_nfev, "diff_step": diff_step, "x_scale": x_scale}
        runs: list[dict[str, Any]] = []

        def run(theta_start: np.ndarray, label: str) -> None:
            failed0 = problem.n_failed
            _, ok = problem.evaluate(theta_start)
            try:
                if not ok:
                    raise ConfigError("--starts", "the replay fails at this start")
                theta, sol, rounds, nfev = _fit_from(problem, theta_start, lo, hi, fun, **kw)
            except ConfigError as exc:
                if label == "given":
                    raise
                runs.append({"start": label, "skipped": exc.message})  # a diverging start: said in the report
                return
            r, ok = problem.evaluate(theta)
            if not ok:  # ended where the replay fails (a penalised point): no estimate
                runs.append({"start": label, "skipped": "the fit ended where the replay fails"})
                return
            runs.append({"start": label, "theta": theta, "sol": sol, "rounds": rounds, "nfev": nfev,
                         "failed": problem.n_failed - failed0,
                         "chi2": float(r @ r),
                         "shift": [dict(d) for d in problem._shift]})

        run(theta0, "given")
        extra = start_points(problem, starts - 1, seed)
        auto = False
        if starts == 1 and auto_starts > 0:
            r = problem.residuals(runs[0]["theta"])
            dof = max(r.size - theta0.size - problem.n_nuisance(), 1)
            if misfit_tests(problem, r, dof)["chi2_p_high"] < P_MISFIT:
                extra, auto = start_points(problem, auto_starts, seed), True
        for i, th in enumerate(extra, 1):
            run(th, f"spread {i}")
        done = [u for u in runs if "theta" in u]
        if not done:
            raise ConfigError("--fit", f"no fit of plant model {problem.model_name!r} (--model) ended where its replay "
                              "works: " + "; ".join(f"{u['start']}: {u['skipped']}" for u in runs))
        best = min(done, key=lambda u: u["chi2"])
        theta, sol = best["theta"], best["sol"]
        problem.restore(theta, best["shift"])  # the best run's linearisation point
        r = problem.residuals(theta)
        J = problem.jacobian(theta)
        estimates, corr, s2, dof, condition, warnings = analyse(problem, theta, J, r)
        traces = problem.traces(theta)
        tests = misfit_tests(problem, r, dof)
    warnings += misfit_warnings(tests, s2)
    starts_info = _starts_report(problem, runs, best, auto)
    if auto:
        warnings.append(starts_info["summary"])
    if best["failed"]:  # of the fit that is reported (other starts may fail more: they are in the report)
        warnings.append(f"{best['failed']} of {best['nfev']} evaluations of the fit failed (refused parameter "
                        "combination or diverged run) and were penalised")
    if not sol.success:
        warnings.append(f"the optimiser stopped without converging: {sol.message}")
    if best["rounds"] == MAX_RELINEARISE:
        warnings.append(f"the initial-state shifts still moved after {MAX_RELINEARISE} re-linearisations: the "
                        "intervals may be off; check the initial samples of the data")
    n_fev = sum(int(u.get("nfev", 0)) for u in runs)
    rms: dict[str, dict[str, float]] = {}
    for t in traces:
        rms[t.name] = {s: float(np.sqrt(np.mean(t.residual(s) ** 2))) for s in t.measured}
    fitted = problem.base.with_overrides({e.symbol: e.value for e in estimates}, prefix="plant")
    settings = {
        "experiments": [{"name": e.name, "source": e.source, "samples": e.n, "Ts": e.Ts, "t0": e.t0,
                         "signals": list(problem.signals[e.name])} for e in problem.experiments],
        "noise": {s: problem.noise[s] for s in SIGNAL_UNITS},
        "offsets": list(problem.offsets),
        "estimate_x0": problem.estimate_x0,
        "h": {e.name: _step(e.Ts, problem.h_max) for e in problem.experiments},
        "method": problem.method,
        "set": {f"plant.{k}": v for k, v in problem.sets.items()},
        "param_file": problem.param_file,
        "initial_pressure": problem.initial_pressure,
        "bounds": {p.symbol: [p.lo, p.hi] for p in problem.parameters},
        "scales": {p.symbol: "log" if p.log else "linear" for p in problem.parameters},
        "evaluations": problem.n_evaluations,
        "relinearisations": best["rounds"],
        "starts": starts_info,
        "misfit": tests,
    }
    return FitResult(model=problem.model.name or problem.model_name, estimates=estimates, correlation=corr, s2=s2,
                     n_residuals=int(r.size), dof=dof, cost=float(0.5 * r @ r), nfev=n_fev,
                     success=bool(sol.success), message=str(sol.message), condition=condition, warnings=warnings,
                     traces=traces, fitted=fitted, signal_rms=rms, settings=settings)


def _starts_report(problem: Problem, runs: list[dict[str, Any]], best: dict[str, Any], auto: bool) -> dict[str, Any]:
    """Which starts reached the best χ², and how far apart their estimates are."""
    best_vals = problem.values(best["theta"])
    rows = []
    spread = 0.0
    same = 0
    for u in runs:
        if "theta" not in u:
            rows.append({"start": u["start"], "skipped": u["skipped"]})
            continue
        vals = problem.values(u["theta"])
        dev = max(abs(vals[k] / best_vals[k] - 1.0) if best_vals[k] else abs(vals[k]) for k in vals)
        at_best = u["chi2"] - best["chi2"] <= SAME_CHI2
        same += at_best
        if at_best:
            spread = max(spread, dev)
        rows.append({"start": u["start"], "chi2": u["chi2"], "at_best": at_best, "max_rel_deviation": dev,
                     "relinearisations": u["rounds"]})
    n = len([u for u in runs if "theta" in u])
    why = " (the single fit failed the chi2 test)" if auto else ""
    summary = (f"multi-start{why}: {len(runs)} starts, {same} of {n} fitted reach the lowest chi2 "
               f"({best['chi2']:.6g}, from start {best['start']!r}), their estimates within {100 * spread:.3g} %")
    return {"runs": rows, "best": best["start"], "n_at_best": same, "spread": spread, "summary": summary,
            "auto": auto, "disagree": same < n}
