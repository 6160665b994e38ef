"""Results of :mod:`ehservo.analysis.identify`: estimates, intervals, identifiability, the files written."""

from __future__ import annotations

import dataclasses
import io
import math
from typing import Any

import numpy as np

from ehservo.analysis.identify_data import SIGNAL_UNITS
from ehservo.analysis.identify_problem import Problem, Trace
from ehservo.plant.base import ParameterSet

#: two-sided 95 % quantile of the normal distribution
Z95 = 1.959963984540054
#: ``|correlation|`` above which a pair of estimates is reported as not separable
CORRELATION_LIMIT = 0.99
#: a 95 % interval wider than this fraction of the estimate (a factor 1 + this on log scale) is "not identifiable"
RELATIVE_WIDTH_LIMIT = 1.0
#: condition number of the column-normalised Jacobian above which it is reported near-singular
CONDITION_LIMIT = 1e6
#: a column of J smaller than this fraction of the largest is "no effect"
ZERO_COLUMN = 1e-10
#: p-value below which the χ² and whiteness tests report a misfit (a false alarm in 1 of 1000 correct fits)
P_MISFIT = 1e-3
#: lags of the Ljung–Box whiteness test of each residual series
WHITENESS_LAGS = 20

@dataclasses.dataclass(frozen=True)
class Estimate:
    """A fitted parameter with its 95 % confidence interval."""

    symbol: str
    unit: str
    start: float
    value: float
    scale: str  # the coordinate θ: "log", "linear" or "log(F_s - F_c)"
    std_theta: float  # standard deviation of θ (relative standard deviation for log-scale parameters)
    lo95: float
    hi95: float
    identifiable: bool
    notes: tuple[str, ...] = ()

    def contains(self, value: float) -> bool:
        return bool(self.lo95 <= value <= self.hi95)


@dataclasses.dataclass
class FitResult:
    """Everything a fit produced (see :func:`identify`)."""

    model: str
    estimates: list[Estimate]
    correlation: np.ndarray
    s2: float
    n_residuals: int
    dof: int
    cost: float
    nfev: int
    success: bool
    message: str
    condition: float
    warnings: list[str]
    traces: list[Trace]
    fitted: ParameterSet
    signal_rms: dict[str, dict[str, float]]
    settings: dict[str, Any]

    def estimate(self, symbol: str) -> Estimate:
        for e in self.estimates:
            if e.symbol == symbol:
                return e
        raise KeyError(symbol)

    def values(self) -> dict[str, float]:
        return {e.symbol: e.value for e in self.estimates}

    def set_lines(self) -> list[str]:
        """``plant.<symbol>=<value>`` for ``--set``."""
        return [f"plant.{e.symbol}={e.value!r}" for e in self.estimates]

    def fitted_toml(self) -> str:
        """The fitted parameters as a ``[plant]`` table (paste into a scenario file, or use each line with --set)."""
        lines = [
            "# ehservo identify: fitted plant parameters (95 % intervals in the comments).",
            "# Use in a scenario file, or each key as --set plant.<key>=<value>; the complete parameter",
            "# set is params.toml (plant.file).",
            "[plant]",
            f"model = {_toml_value(self.model)}",
        ]
        for e in self.estimates:
            mark = "" if e.identifiable else "  NOT IDENTIFIABLE"
            lines.append(f"{e.symbol} = {_toml_value(e.value)}  # {e.unit}, 95 % [{e.lo95:.6g}, {e.hi95:.6g}]{mark}")
        return "\n".join(lines) + "\n"

    def params_toml(self) -> str:
        """The complete fitted parameter set as a parameter file (one table per group; ``plant.file``)."""
        lines = ["# ehservo identify: the complete parameter set with the fitted values", "",
                 "[meta]", f"name = {_toml_value('identified ' + self.model)}",
                 f"citation = {_toml_value('ehservo identify of ' + ', '.join(t.name for t in self.traces))}"]
        fitted = {e.symbol for e in self.estimates}
        for group, table in self.fitted.to_mapping().items():
            lines += ["", f"[{group}]"]
            for key, value in table.items():
                lines.append(f"{key} = {_toml_value(value)}" + ("  # fitted" if key in fitted else ""))
        return "\n".join(lines) + "\n"

    def table(self) -> str:
        """A text table: symbol, start, estimate, 95 % interval, unit, identifiable."""
        head = ("parameter", "start", "estimate", "95 % interval", "unit", "")
        rows = [(e.symbol, f"{e.start:.6g}", f"{e.value:.6g}", f"[{e.lo95:.6g}, {e.hi95:.6g}]", e.unit,
                 "" if e.identifiable else "NOT IDENTIFIABLE") for e in self.estimates]
        width = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, width)).rstrip() for r in (head, *rows))

    def report(self) -> dict[str, Any]:
        """A JSON-ready record of the fit."""
        from ehservo.sim.result import to_jsonable

        return to_jsonable({
            "model": self.model,
            "success": self.success,
            "message": self.message,
            "parameters": [dataclasses.asdict(e) | {"notes": list(e.notes)} for e in self.estimates],
            "correlation": {"symbols": [e.symbol for e in self.estimates], "matrix": self.correlation},
            "reduced_chi2": self.s2,
            "n_residuals": self.n_residuals,
            "dof": self.dof,
            "cost": self.cost,
            "nfev": self.nfev,
            "jacobian_condition": self.condition,
            "misfit": self.settings.get("misfit"),
            "starts": self.settings.get("starts"),
            "signal_rms": self.signal_rms,
            "nuisance": {t.name: t.nuisance for t in self.traces},
            "warnings": self.warnings,
            "set": self.set_lines(),
            "settings": self.settings,
        })

    def traces_csv(self, trace: Trace) -> str:
        """Measured, simulated (offset applied) and residual of every fitted signal of one experiment."""
        cols: dict[str, np.ndarray] = {"t": trace.t, "u": trace.u}
        for s in trace.measured:
            cols[f"{s}_meas"] = trace.measured[s]
            cols[f"{s}_sim"] = trace.simulated[s]
            cols[f"{s}_res"] = trace.residual(s)
        units = {"t": "s", "u": "V"}
        header = ",".join(f"{k} [{units.get(k, SIGNAL_UNITS.get(k.rsplit('_', 1)[0], '-'))}]" for k in cols)
        buf = io.StringIO()
        np.savetxt(buf, np.column_stack(list(cols.values())), delimiter=",", header=header, comments="", fmt="%.17g")
        return buf.getvalue()


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, int):
        return str(v)
    f = float(v)
    text = repr(f)
    return text if ("." in text or "e" in text or "inf" in text or "nan" in text) else text + ".0"


def misfit_tests(problem: Problem, r: np.ndarray, dof: int) -> dict[str, Any]:
    """The χ² test of the residual level and a Ljung–Box whiteness test of each residual series.

    With the model right and the stated noise white Gaussian, Σr² of the scaled residuals
    is χ²(dof) (dof = N − fitted − nuisance), so ``chi2_p_high`` = P(χ²_dof >= Σr²) is
    uniform; a small value says the residuals exceed the noise (4.7 σ for reduced χ² 1.051
    on 13,000 residuals: p ≈ 1e-6). ``chi2_p_low`` = P(χ²_dof <= Σr²) small says the noise
    is overstated. Ljung & Box (1978), Biometrika 65(2): Q = n(n+2) Σ_{k=1..m} ρ_k²/(n−k)
    is χ²(m) for white residuals; a model that misses a dynamic leaves correlated ones.
    The whiteness p-values are Bonferroni-corrected over the series (``p_min_corrected``).
    """
    from scipy.stats import chi2

    q = float(r @ r)
    out: dict[str, Any] = {"chi2": q, "dof": dof, "reduced_chi2": q / dof,
                           "chi2_p_high": float(chi2.sf(q, dof)), "chi2_p_low": float(chi2.cdf(q, dof))}
    series: list[dict[str, Any]] = []
    pos = 0
    for e in problem.experiments:
        for sig in problem.signals[e.name]:
            x = r[pos:pos + e.n]
            pos += e.n
            m = min(WHITENESS_LAGS, e.n // 4)
            if m < 1:
                continue
            x = x - x.mean()
            c0 = float(x @ x)
            if not c0 > 0.0:
                continue
            rho = np.array([float(x[:-k] @ x[k:]) / c0 for k in range(1, m + 1)])
            n = e.n
            Q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, m + 1))))
            series.append({"experiment": e.name, "signal": sig, "Q": Q, "lags": m, "p": float(chi2.sf(Q, m)),
                           "rho1": float(rho[0])})
    out["whiteness"] = series
    out["p_min_corrected"] = min((min(1.0, s["p"] * len(series)) for s in series), default=1.0)
    return out


def misfit_warnings(tests: dict[str, Any], s2: float) -> list[str]:
    """One line per failed misfit test (see :func:`misfit_tests`)."""
    out = []
    if tests["chi2_p_high"] < P_MISFIT:
        out.append(f"the residuals exceed the stated noise: chi2 = {tests['chi2']:.6g} on {tests['dof']} degrees of "
                   f"freedom (reduced {s2:.4g}, p = {tests['chi2_p_high']:.2g} < {P_MISFIT:g}): the model does not "
                   "explain the data to the sensor noise level, the fit is in a local minimum (try --starts), or "
                   f"the noise is understated; the intervals are widened by sqrt(reduced chi2) = {math.sqrt(s2):.4g}")
    elif tests["chi2_p_low"] < P_MISFIT:
        out.append(f"the residuals are below the stated noise (reduced chi2 {s2:.4g}, p = {tests['chi2_p_low']:.2g}): "
                   "the noise is overstated (--noise); the intervals use the residual level")
    bad = [w for w in tests["whiteness"] if min(1.0, w["p"] * len(tests["whiteness"])) < P_MISFIT]
    if bad:
        worst = min(bad, key=lambda w: w["p"])
        out.append(f"the residuals are not white in {len(bad)} of {len(tests['whiteness'])} series (worst "
                   f"{worst['experiment']}/{worst['signal']}: Ljung-Box Q = {worst['Q']:.4g} over {worst['lags']} "
                   "lags, "
                   f"p = {worst['p']:.2g}, lag-1 correlation {worst['rho1']:+.3f}): the model misses a dynamic of the "
                   "data, and the intervals (which assume white residuals) are too narrow")
    return out


def analyse(problem: Problem, theta: np.ndarray, J: np.ndarray, r: np.ndarray) -> tuple[
        list[Estimate], np.ndarray, float, int, float, list[str]]:
    """Estimates, correlation, s², dof, condition number and identifiability warnings from J at θ.

    cov(θ) = s²·(JᵀJ)⁻¹ through the SVD of J with normalised columns (a direction with a
    vanishing singular value has infinite variance); the correlations are those of the
    linearised physical values, G·cov(θ)·Gᵀ with G = ∂value/∂θ.
    """
    n_p = theta.size
    dof = max(r.size - n_p - problem.n_nuisance(), 1)
    s2 = float(r @ r) / dof
    norms = np.linalg.norm(J, axis=0)
    warnings: list[str] = []
    zero = norms <= ZERO_COLUMN * max(float(np.max(norms)), np.finfo(float).tiny)
    safe = np.where(zero, 1.0, norms)
    _, S, Vt = np.linalg.svd(J / safe, full_matrices=False)
    live = S > np.finfo(float).eps * max(J.shape) * S[0] if S[0] > 0 else np.zeros(S.size, bool)
    kept = S[live & (S > 0)]
    condition = float(kept[0] / kept[-1]) if kept.size and np.count_nonzero(~zero) == kept.size else math.inf
    inv = np.where(live, 1.0 / np.where(live, S, 1.0) ** 2, 0.0)
    cov_theta = s2 * ((Vt.T * inv) @ Vt) / np.outer(safe, safe)
    infinite = zero | np.array([bool(np.any(~live & (np.abs(Vt[:, i]) > 1e-8))) for i in range(n_p)])
    G = problem.value_gradient(theta)
    cov = G @ cov_theta @ G.T
    var_theta = np.where(infinite, np.inf, np.diag(cov_theta))
    std_theta = np.sqrt(var_theta)
    std_value = np.sqrt(np.where(infinite, np.inf, np.diag(cov)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
    corr[infinite, :] = np.nan
    corr[:, infinite] = np.nan
    np.fill_diagonal(corr, 1.0)
    if condition > CONDITION_LIMIT:
        weak = Vt[-1]
        names = [problem.parameters[i].symbol for i in np.argsort(-np.abs(weak)) if abs(weak[i]) > 0.3]
        warnings.append(f"the Jacobian is near-singular (condition {condition:.3g} of the normalised columns): "
                        f"the data cannot separate {', '.join(names)}; fix some of them (--set) or add an "
                        "experiment that excites them differently")
    values = problem.values(theta)
    estimates = []
    lo_b, hi_b = zip(*(p.theta_bounds() for p in problem.parameters))
    for i, p in enumerate(problem.parameters):
        v = values[p.symbol]
        notes: list[str] = []
        if zero[i]:
            notes.append("no effect on the fitted signals")
        if p.log and p.above is None:
            with np.errstate(over="ignore"):
                lo95 = v * float(np.exp(-Z95 * std_theta[i]))
                hi95 = v * float(np.exp(Z95 * std_theta[i]))
                wide = not bool(np.expm1(Z95 * std_theta[i]) <= RELATIVE_WIDTH_LIMIT)
        else:  # linear, or an upper pair member: a linear interval on the value (delta method)
            half = Z95 * float(std_value[i])
            lo95, hi95 = v - half, v + half
            wide = not half <= RELATIVE_WIDTH_LIMIT * abs(v)
        if wide and not zero[i]:
            notes.append("95 % interval wider than +-100 %")
        span = max(1.0, abs(float(theta[i])))
        if theta[i] - lo_b[i] < 1e-6 * span or hi_b[i] - theta[i] < 1e-6 * span:
            notes.append("at its bound: the interval assumes an interior optimum and is not valid")
        identifiable = not (zero[i] or wide)
        estimates.append(Estimate(symbol=p.symbol, unit=p.unit, start=p.start, value=v, scale=p.kind,
                                  std_theta=float(std_theta[i]), lo95=float(lo95), hi95=float(hi95),
                                  identifiable=identifiable, notes=tuple(notes)))
        if notes:
            warnings.append(f"plant.{p.symbol}: " + "; ".join(notes)
                            + ("" if identifiable else " -- not identifiable from these data"))
    for i in range(n_p):
        for j in range(i + 1, n_p):
            if math.isfinite(corr[i, j]) and abs(corr[i, j]) > CORRELATION_LIMIT:
                warnings.append(f"plant.{problem.parameters[i].symbol} and plant.{problem.parameters[j].symbol} are "
                                f"correlated {corr[i, j]:+.4f}: the data determine a combination of them, not each")
    return estimates, corr, s2, dof, condition, warnings
