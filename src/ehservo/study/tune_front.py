"""The Pareto front of a tuning (nominal RMS e1 against training failure rate), validated and saved.

:func:`~ehservo.study.tune.pareto_indices` keeps the non-dominated candidates;
:func:`front_points` picks a few spread along the front, :func:`validate_front` runs them on
the same fresh draws, :func:`pareto_csv` / :func:`load_front` write and read them, and
:func:`check_fronts_comparable` refuses fronts that cannot be drawn together
(docs/compare-and-tune.md, "Pareto front").
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ehservo.errors import ConfigError
from ehservo.study.summary import wilson_interval
from ehservo.study.tune import TuneResult, _digest, rms_column
from ehservo.study.tune_results import Validation, validate

#: Front points validated on fresh draws (spread along the front), unless told otherwise.
DEFAULT_FRONT_POINTS = 4


#: Fresh draws per scenario for each validated front point, unless told otherwise.
DEFAULT_FRONT_DRAWS = 1000


PARETO = "pareto.csv"


#: Largest tune.json read back by :func:`load_front` (a front of a few hundred points is < 1 MiB).
MAX_SUMMARY_BYTES = 8 * 2**20


def front_picks(n: int, k: int) -> list[int]:
    """``k`` indices spread evenly over a front of ``n`` points, both ends included (all of them if k >= n)."""
    if k <= 0 or n <= 0:
        return []
    if k >= n:
        return list(range(n))
    if k == 1:
        return [n - 1]  # the most robust end
    return sorted({math.floor(j * (n - 1) / (k - 1) + 0.5) for j in range(k)})


def _validation_entry(v: Validation) -> dict[str, Any]:
    return {"seed": v.seed, "draws_per_scenario": v.draws, "runs": v.n_runs, "pass": v.n_pass,
            "pass_rate": v.pass_rate, "pass_rate_ci95": list(wilson_interval(v.n_pass, v.n_runs))}


def front_points(
    result: TuneResult, validations: Mapping[int, Validation] | None = None,
) -> list[dict[str, Any]]:
    """The front of ``result`` as JSON-ready rows (what ``tune.json["pareto"]`` and ``pareto.csv`` hold).

    Each row: ``law``, ``tuned`` (the candidate DE returned), ``rms_e1`` (mean nominal RMS
    e1 over the scenarios [m]) and ``rms_e1_by_scenario``, ``u_rms`` [V], the training
    ``train_runs``, ``train_pass``, ``train_pass_rate``, ``train_pass_ci95`` (95 % Wilson),
    ``validation`` (None, or the fresh-draw pass rate with its interval; ``validations``
    maps a front index to it) and ``gains``.
    """
    config = result.config
    keys = [g.key for g in config.gains]
    tuned_gains = tuple(result.gains[k] for k in keys)
    rows = []
    for i, e in enumerate(result.front):
        k = e.n_runs - e.n_fail
        v = (validations or {}).get(i)
        rows.append({
            "law": config.choice.name, "tuned": e.gains == tuned_gains, "rms_e1": e.rms_e1,
            "rms_e1_by_scenario": dict(zip(config.scenarios, e.rms_each)), "u_rms": e.u_rms,
            "train_runs": e.n_runs, "train_pass": k, "train_pass_rate": k / e.n_runs,
            "train_pass_ci95": list(wilson_interval(k, e.n_runs)),
            "validation": None if v is None else _validation_entry(v),
            "gains": dict(zip(keys, e.gains)),
        })
    return rows


def validate_front(
    result: TuneResult, *, points: int, draws: int, seed: int, tuned: Validation | None = None,
    out_dir: str | Path | None = None, workers: int | None = None, dask: Any = None,
    chunk_size: int | None = None, progress: bool = False,
) -> dict[int, Validation]:
    """Validate ``points`` front points (:func:`front_picks`) on ``draws`` fresh draws per scenario.

    All points see the same draws (seed ``seed``, the tuned gains' validation seed: common
    random numbers along the front). The tuned candidate, when on the front, is given its
    own validation ``tuned`` (more draws) instead of being run again. Chunks go to
    ``out_dir/front/<candidate hash>/<scenario>``, so an interrupted run resumes.
    """
    front = result.front
    keys = [g.key for g in result.config.gains]
    tuned_gains = tuple(result.gains[k] for k in keys)
    out: dict[int, Validation] = {}
    for i in front_picks(len(front), points):
        e = front[i]
        if e.gains == tuned_gains and tuned is not None:
            continue
        work = "front/" + _digest([repr(g) for g in e.gains])[:16]
        out[i] = validate(result.config, dict(zip(keys, e.gains)), draws=draws, seed=seed, out_dir=out_dir,
                          workers=workers, dask=dask, chunk_size=chunk_size, progress=progress, work=work)
    if tuned is not None:
        for i, e in enumerate(front):
            if e.gains == tuned_gains:
                out[i] = tuned
    return dict(sorted(out.items()))


def pareto_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The front rows (:func:`front_points`, possibly of several laws) as CSV, SI units, exact floats.

    Columns: ``law``, ``tuned`` (1/0), ``rms_e1`` [m], one ``rms_e1@<scenario>`` [m] per
    scenario, ``u_rms`` [V], ``train_runs``, ``train_pass``, ``train_pass_rate``,
    ``train_pass_lo``/``_hi``, ``val_runs``, ``val_pass``, ``val_pass_rate``,
    ``val_pass_lo``/``_hi`` (empty where not validated), then the gains (``controller.<law>.<key>``;
    empty for a law that does not have it).
    """
    scen = list(dict.fromkeys(s for r in rows for s in r["rms_e1_by_scenario"]))
    gain_keys = list(dict.fromkeys(k for r in rows for k in r["gains"]))
    head = ["law", "tuned", "rms_e1", *(rms_column(s) for s in scen), "u_rms", "train_runs", "train_pass",
            "train_pass_rate", "train_pass_lo", "train_pass_hi", "val_runs", "val_pass", "val_pass_rate",
            "val_pass_lo", "val_pass_hi", *gain_keys]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for r in rows:
        v = r["validation"]
        val = ["", "", "", "", ""] if v is None else [
            v["runs"], v["pass"], repr(float(v["pass_rate"])), *(repr(float(x)) for x in v["pass_rate_ci95"])]
        w.writerow([r["law"], int(bool(r["tuned"])), repr(float(r["rms_e1"])),
                    *(repr(float(r["rms_e1_by_scenario"][s])) if s in r["rms_e1_by_scenario"] else "" for s in scen),
                    repr(float(r["u_rms"])), r["train_runs"], r["train_pass"], repr(float(r["train_pass_rate"])),
                    *(repr(float(x)) for x in r["train_pass_ci95"]), *val,
                    *(repr(float(r["gains"][k])) if k in r["gains"] else "" for k in gain_keys)])
    return buf.getvalue()


def _num(x: Any) -> float:
    return math.nan if x is None else float(x)  # JSON null is how a NaN was saved


def _front_point(p: Mapping[str, Any]) -> dict[str, Any]:
    """One saved front row, type-checked (a KeyError/TypeError/ValueError if malformed)."""
    v = p["validation"]
    return {
        "law": str(p["law"]), "tuned": bool(p["tuned"]), "rms_e1": _num(p["rms_e1"]),
        "rms_e1_by_scenario": {str(s): _num(x) for s, x in dict(p["rms_e1_by_scenario"]).items()},
        "u_rms": _num(p["u_rms"]), "train_runs": int(p["train_runs"]), "train_pass": int(p["train_pass"]),
        "train_pass_rate": float(p["train_pass_rate"]),
        "train_pass_ci95": [float(x) for x in p["train_pass_ci95"]],
        "validation": None if v is None else {
            "seed": int(v["seed"]), "draws_per_scenario": int(v["draws_per_scenario"]), "runs": int(v["runs"]),
            "pass": int(v["pass"]), "pass_rate": float(v["pass_rate"]),
            "pass_rate_ci95": [float(x) for x in v["pass_rate_ci95"]]},
        "gains": {str(k): float(x) for k, x in dict(p["gains"]).items()},
    }


def load_front(directory: str | Path, key: str = "--front-of") -> dict[str, Any]:
    """The front saved by an earlier ``ehservo tune --out DIR`` (its ``tune.json``).

    Returns ``{"label", "law", "directory", "scenarios", "uncertainty", "sensing", "configuration",
    "validation_seed", "points"}`` (``sensing``: the profile it was tuned under; ``ideal`` for a
    tuning written before tune had one) (points as :func:`front_points` makes them); a directory
    without a front is one :class:`ConfigError` naming ``key``.
    """
    from ehservo.config.files import read_text

    path = Path(directory) / "tune.json"
    if not path.exists():
        raise ConfigError(key, f"{directory}: no tune.json; give the --out directory of an 'ehservo tune' run")
    try:
        record = json.loads(read_text(path, key, what="tune summary", max_bytes=MAX_SUMMARY_BYTES))
    except json.JSONDecodeError as exc:
        raise ConfigError(key, f"{path} is not valid JSON (line {exc.lineno})") from None
    pareto = record.get("pareto") if isinstance(record, dict) else None
    cfg = record.get("configuration") if isinstance(record, dict) else None
    if not isinstance(pareto, dict) or not isinstance(pareto.get("points"), list) or not isinstance(cfg, dict):
        raise ConfigError(key, f"{path} holds no Pareto front (written by an older ehservo tune); "
                          "run that tuning again")
    try:
        points = [_front_point(p) for p in pareto["points"]]
        law, scenarios = str(cfg["law"]), [str(s) for s in cfg["scenarios"]]
        uncertainty = float(cfg["uncertainty"])
        sensing = str(cfg.get("sensing", "ideal"))
    except (KeyError, TypeError, ValueError):
        raise ConfigError(key, f"{path}: its Pareto front is incomplete or malformed") from None
    return {"label": law, "law": law, "directory": str(directory), "scenarios": scenarios,
            "uncertainty": uncertainty, "sensing": sensing, "configuration": cfg,
            "validation_seed": pareto.get("validation_seed"), "points": points}


def check_fronts_comparable(fronts: Sequence[Mapping[str, Any]], key: str = "--front-of") -> None:
    """Refuse to put fronts of other scenarios, uncertainty or sensing on one figure (their pass rates differ).

    A front without ``sensing`` (a tuning before tune had one) counts as ``ideal``.
    """
    for f in fronts[1:]:
        for what in ("scenarios", "uncertainty", "sensing"):
            if f.get(what, "ideal") != fronts[0].get(what, "ideal"):
                raise ConfigError(key, f"{f['directory']} was tuned with {what} {f.get(what, 'ideal')!r}, "
                                  f"{fronts[0]['directory']} with {fronts[0].get(what, 'ideal')!r}: their pass rates "
                                  "are not comparable")
