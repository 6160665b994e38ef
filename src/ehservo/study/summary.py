"""Summaries of a study table: status counts, failure rate with a Wilson interval, pass rates, quantiles.

A row *fails* unless it completed and its ``pass`` flag is 1. Quantiles are over
completed rows, by the inverted-CDF rule (each is an observed value, so an infinite
recovery time stays infinite instead of poisoning an interpolation).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ehservo.study.rows import FLAG_COLUMNS, STATUS_COMPLETED, STATUS_ERROR, STATUS_EXCEPTION, STATUSES, metric_columns
from ehservo.study.table import BatchTable

__all__ = [
    "CONFIDENCE",
    "QUANTILE_LEVELS",
    "failed_mask",
    "pass_rates",
    "quantiles",
    "status_counts",
    "summarise",
    "top_error_messages",
    "wilson_interval",
]

QUANTILE_LEVELS = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
#: confidence level of the Wilson intervals of pass and failure rates
CONFIDENCE = 0.95
#: how many distinct error messages a summary lists (most frequent first)
TOP_MESSAGES = 10


def status_counts(table: BatchTable) -> dict[str, int]:
    """Rows per status (every status listed, zeros included)."""
    status = table["status"]
    return {s: int(np.sum(status == s)) for s in STATUSES}


def wilson_interval(k: int, n: int, level: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % by default); (NaN, NaN) for n = 0.

    scipy's ``binomtest(k, n).proportion_ci(method="wilson")`` (no continuity correction):
    the interval keeps its coverage near 0 % and 100 % failure rates, where the normal
    approximation collapses to a point.
    """
    if n == 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest  # lazily: scipy.stats takes ~0.3 s to import

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return (float(ci.low), float(ci.high))


def failed_mask(table: BatchTable) -> np.ndarray:
    """True where a row failed: not completed, or its ``pass`` flag is not 1."""
    return np.asarray(~((table["status"] == STATUS_COMPLETED) & (table["pass"] == 1.0)))


def pass_rates(table: BatchTable) -> dict[str, dict[str, Any]]:
    """Per pass flag: rows where it applies, rows where it holds, and their ratio (None if it never applies)."""
    out: dict[str, dict[str, Any]] = {}
    for c in FLAG_COLUMNS:
        f = table[c.name]
        applicable = ~np.isnan(f)
        k = int(np.sum(f[applicable] == 1.0))
        m = int(np.sum(applicable))
        out[c.name] = {"applicable": m, "pass": k, "rate": k / m if m else None}
    return out


def quantiles(
    table: BatchTable, names: Sequence[str] | None = None, levels: Sequence[float] = QUANTILE_LEVELS
) -> tuple[dict[str, dict[str, float]], dict[str, int]]:
    """(quantiles, non-finite counts) of metric columns over completed rows with a value.

    ``names`` default to every registered metric in the table. Quantile keys are
    ``q0``, ``q0.05``, ..., ``q1``; columns without a value are left out.
    """
    names = [c.name for c in metric_columns() if c.name in table] if names is None else list(names)
    completed = table["status"] == STATUS_COMPLETED
    qs: dict[str, dict[str, float]] = {}
    non_finite: dict[str, int] = {}
    for name in names:
        v = table[name][completed]
        v = v[~np.isnan(v)]
        non_finite[name] = int(np.sum(~np.isfinite(v)))
        if v.size:
            values = np.quantile(v, levels, method="inverted_cdf")
            qs[name] = {f"q{q:g}": float(x) for q, x in zip(levels, values)}
    return qs, non_finite


def top_error_messages(table: BatchTable, limit: int = TOP_MESSAGES) -> dict[str, int]:
    """The most frequent messages of error and exception rows, with their counts."""
    messages: dict[str, int] = {}
    for status, msg in zip(table["status"], table["message"]):
        if status in (STATUS_ERROR, STATUS_EXCEPTION):
            messages[str(msg)] = messages.get(str(msg), 0) + 1
    return dict(sorted(messages.items(), key=lambda kv: -kv[1])[:limit])


def summarise(table: BatchTable) -> dict[str, Any]:
    """Failure rate (with 95 % Wilson interval), per-flag pass rates, metric quantiles, error messages."""
    n = len(table)
    fails = int(np.sum(failed_mask(table)))
    qs, non_finite = quantiles(table)
    return {
        "n": n,
        "status_counts": status_counts(table),
        "failure_rate": fails / n if n else math.nan,
        "failure_rate_ci95": wilson_interval(fails, n),
        "pass_rates": pass_rates(table),
        "quantile_levels": list(QUANTILE_LEVELS),
        "quantiles": qs,
        "non_finite": non_finite,
        "error_messages": top_error_messages(table),
    }
