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
  replay starts at the measured ones; these shifts enter through sensitivities computed
  once at the start values and are profiled out by linear least squares, as are optional
  constant sensor offsets (``offsets``).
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
  log-scale parameters), or when J is near-singular; pairs with |correlation| > 0.99 are
  reported.

A parameter combination the model refuses (a range or cross-field check, an integration
step the check rejects) or a diverged simulation counts as a failed evaluation: its
residuals are :data:`PENALTY` each, which the trust-region method steps back from.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.config.fields import closest
from ehservo.errors import ConfigError, EhservoError
from ehservo.plant.base import ParameterSet, PlantModel, plant_model

#: sensor noise levels (one standard deviation) the residuals are scaled by, unless stated
DEFAULT_NOISE: dict[str, float] = {"x": 1e-6, "p_A": 5e3, "p_B": 5e3, "p_L": 5e3}
#: the signals a fit can compare, with their units
SIGNAL_UNITS: dict[str, str] = {"x": "m", "p_A": "Pa", "p_B": "Pa", "p_L": "Pa"}
#: the columns an experiment needs
REQUIRED_COLUMNS = ("t", "u", "x")
#: bracketed header units understood per column (value in SI = value × factor); a unit
#: outside these is refused: data in ms read as seconds once replayed 1000x too long
_LENGTH = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6}
_PRESSURE = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5}
COLUMN_UNITS: dict[str, dict[str, float]] = {
    "t": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6},
    "u": {"V": 1.0, "mV": 1e-3},
    "x": _LENGTH,
    "p_A": _PRESSURE,
    "p_B": _PRESSURE,
    "p_L": _PRESSURE,
}
#: a sample time above this [s] is not a servo-valve recording (a time column in ms read
#: as seconds is the usual cause): the replay would hold each voltage that long
MAX_SAMPLE_TIME = 0.1
#: integration steps of one replay of all experiments: every optimiser evaluation replays
#: them (and the sensitivities more), so more than this is hours of work (data in ms read
#: as seconds ran 120 s without a word; with --h 1e-8 it asked for 745 GiB)
MAX_REPLAY_STEPS = 20_000_000
#: two-sided 95 % quantile of the normal distribution
Z95 = 1.959963984540054
#: |correlation| above which a pair of estimates is reported as not separable
CORRELATION_LIMIT = 0.99
#: a 95 % interval wider than this fraction of the estimate (a factor 1 + this on log scale) is "not identifiable"
RELATIVE_WIDTH_LIMIT = 1.0
#: condition number of the column-normalised Jacobian above which it is reported near-singular
CONDITION_LIMIT = 1e6
#: a column of J smaller than this fraction of the largest is "no effect"
ZERO_COLUMN = 1e-10
#: residual of each sample of a failed evaluation (in noise units)
PENALTY = 1e3
#: sampling must be uniform to this relative tolerance
SAMPLING_RTOL = 1e-6
#: default upper bound on the integration step of the replay [s]
DEFAULT_MAX_STEP = 1e-5
#: shifts of the initial position [m] and chamber pressures [Pa] for their (linearised) sensitivities
X0_STEP = 1e-5
P0_STEP = 1e4
#: default relative step of the finite differences (optimisation) and of the final central-difference Jacobian
DIFF_STEP = 1e-6
FINAL_DIFF_STEP = 1e-5


# --------------------------------------------------------------------------------------
# experiments
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Experiment:
    """One measured experiment, times shifted to start at 0.

    Attributes
    ----------
    name:
        Label (the file's stem, or its directory's name for ``.../signals.csv``).
    source:
        Where it was read from.
    t, u:
        Sample times [s] (uniform, from 0) and the valve voltage [V] held from each sample.
    measured:
        Measured signals by name (``x`` [m], and any of ``p_A``, ``p_B``, ``p_L`` [Pa]).
    Ts:
        Sample time [s].
    t0:
        The original time of the first row [s].
    """

    name: str
    source: str
    t: np.ndarray
    u: np.ndarray
    measured: Mapping[str, np.ndarray]
    Ts: float
    t0: float = 0.0

    @property
    def n(self) -> int:
        return int(self.t.size)


def column_name(header: str) -> str:
    """``"x [m]"`` → ``"x"``: a header without its bracketed unit (as ``ehservo run`` writes them)."""
    return _split_header(header)[0]


def _split_header(header: str) -> tuple[str, str]:
    """``"x [mm]"`` → ``("x", "mm")``; no bracketed unit → ``(name, "")``."""
    name = header.strip()
    if name.endswith("]") and "[" in name:
        i = name.rindex("[")
        return name[:i].rstrip(), name[i + 1 : -1].strip()
    return name, ""


def _experiment_name(path: Path) -> str:
    if path.stem == "signals" and path.parent.name:
        return path.parent.name
    return path.stem


def read_experiment(path: str | os.PathLike[str], columns: Mapping[str, str] | None = None,
                    key: str = "DATA") -> Experiment:
    """Read an experiment from a CSV file with a header line.

    Columns are found by name with any bracketed unit removed (``t [s]`` is ``t``), so the
    ``signals.csv`` of ``ehservo run`` is accepted as it is. ``columns`` maps a signal to
    the column holding it (``{"x": "x_meas"}`` fits the sensor stage's position). Needs
    ``t``, ``u`` and ``x``; ``p_A``, ``p_B``, ``p_L`` are used when present; other columns
    are ignored. The time must be strictly increasing and uniform.
    """
    from ehservo.config.files import read_csv_text

    p = Path(path)
    text = read_csv_text(p, key)
    rows = [r for r in csv.reader(io.StringIO(text, newline=""), skipinitialspace=True) if any(c.strip() for c in r)]
    where = f"{key} {p}"
    if not rows:
        raise ConfigError(where, "the file is empty; expected a header line naming t, u, x")
    header = [column_name(c) for c in rows[0]]
    units = [_split_header(c)[1] for c in rows[0]]
    if all(_is_number(c) for c in header):
        raise ConfigError(where, "no header line: the first line must name the columns (t, u, x, ...)")
    mapping = dict(columns or {})
    for sig in mapping:
        if sig not in (*REQUIRED_COLUMNS, *SIGNAL_UNITS):
            valid = ", ".join((*REQUIRED_COLUMNS, *(s for s in SIGNAL_UNITS if s != "x")))
            raise ConfigError("--column", f"unknown signal {sig!r}; one of {valid}")
    wanted = {s: mapping.get(s, s) for s in (*REQUIRED_COLUMNS, "p_A", "p_B", "p_L")}
    index: dict[str, int] = {}
    for sig, col in wanted.items():
        if col in header:
            index[sig] = header.index(col)
        elif sig in REQUIRED_COLUMNS or sig in mapping:
            hint = closest(col, header)
            raise ConfigError(where, f"has no column {col!r} (columns: {', '.join(header)})"
                              + (f"; did you mean {hint!r}?" if hint else ""))
    data = rows[1:]
    if len(data) < 3:
        raise ConfigError(where, f"has {len(data)} data rows; at least 3 are needed")
    scale: dict[str, float] = {}
    for sig, j in index.items():
        accepted = COLUMN_UNITS[sig]
        if units[j] and units[j] not in accepted:
            raise ConfigError(where, f"column {rows[0][j].strip()!r}: unit {units[j]!r} is not understood for {sig}; "
                              f"one of {', '.join(accepted)} (or no unit: SI)")
        scale[sig] = accepted.get(units[j], 1.0)
    values: dict[str, np.ndarray] = {}
    for sig, j in index.items():
        arr = np.empty(len(data))
        for i, row in enumerate(data):
            try:
                arr[i] = float(row[j])
            except (ValueError, IndexError):
                got = row[j] if j < len(row) else "(missing)"
                raise ConfigError(where, f"line {i + 2}: column {header[j]!r} is not a number: {got!r}") from None
            if not math.isfinite(arr[i]):
                raise ConfigError(where, f"line {i + 2}: column {header[j]!r} must be finite, got {row[j]!r}")
        values[sig] = arr * scale[sig] if scale[sig] != 1.0 else arr
    t = values.pop("t")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        line = int(np.flatnonzero(dt <= 0.0)[0]) + 3
        raise ConfigError(where, f"line {line}: the time must be strictly increasing")
    n = t.size - 1
    Ts = (t[-1] - t[0]) / n
    grid = t[0] + Ts * np.arange(t.size)
    worst = float(np.max(np.abs(t - grid)))
    if worst > SAMPLING_RTOL * Ts:
        raise ConfigError(where, f"the sampling is not uniform (a sample is {worst:.3g} s off the {Ts:.6g} s grid); "
                          "resample it to a fixed rate (the replay holds u from sample to sample)")
    if Ts > MAX_SAMPLE_TIME:
        raise ConfigError(where, f"the sample time is {Ts:.6g} s (at most {MAX_SAMPLE_TIME:g} s for a servo-valve "
                          "recording): is the time column in milliseconds? Name it 't [ms]' (or 't [us]')")
    u = values.pop("u")
    return Experiment(name=_experiment_name(p), source=str(p), t=Ts * np.arange(t.size), u=u, measured=values,
                      Ts=float(Ts), t0=float(t[0]))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def unique_names(experiments: Sequence[Experiment]) -> list[Experiment]:
    """The experiments with distinct names (``name``, ``name-2``, ...)."""
    seen: dict[str, int] = {}
    out = []
    for e in experiments:
        k = seen.get(e.name, 0) + 1
        seen[e.name] = k
        out.append(e if k == 1 else dataclasses.replace(e, name=f"{e.name}-{k}"))
    return out


def add_noise(experiments: Sequence[Experiment], levels: Mapping[str, float], seed: int = 0) -> list[Experiment]:
    """Copies with Gaussian noise of standard deviation ``levels[signal]`` added (for synthetic round trips)."""
    rng = np.random.default_rng(seed)
    out = []
    for e in experiments:
        noisy = {s: v + rng.normal(0.0, levels[s], v.size) if levels.get(s, 0.0) > 0.0 else v.copy()
                 for s, v in e.measured.items()}
        out.append(dataclasses.replace(e, measured=noisy))
    return out


def experiment_from_result(result: Any, name: str = "",
                           signals: Sequence[str] = ("x", "p_A", "p_B", "p_L")) -> Experiment:
    """An :class:`Experiment` from a simulation :class:`~ehservo.sim.result.Result` (its u and signals)."""
    t = np.asarray(result["t"], float)
    measured = {s: np.asarray(result[s], float).copy() for s in signals if s in result}
    Ts = float((t[-1] - t[0]) / (t.size - 1))
    return Experiment(name=name or result.scenario.name, source="<simulation>", t=t - t[0],
                      u=np.asarray(result["u"], float).copy(), measured=measured, Ts=Ts, t0=float(t[0]))


def write_experiment_csv(e: Experiment) -> str:
    """The experiment as CSV text with ``name [unit]`` headers (what :func:`read_experiment` reads back)."""
    names = ["t", "u", *e.measured]
    units = {"t": "s", "u": "V", **SIGNAL_UNITS}
    cols = [e.t + e.t0, e.u, *e.measured.values()]
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(cols), delimiter=",", header=",".join(f"{n} [{units[n]}]" for n in names),
               comments="", fmt="%.17g")
    return buf.getvalue()


# --------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------
#: (lower, upper) pairs a model requires in this order (lower <= upper), e.g. Coulomb below static friction
ORDERED_PAIRS = (("F_c", "F_s"), ("p_vap", "p_T"), ("p_T", "P_s"))


@dataclasses.dataclass(frozen=True)
class FitParameter:
    """One fitted parameter and its coordinate θ, 0 at the start value.

    θ = ln(value/start) (``log``), (value − start)/scale (linear, scale = |start|), or, for
    the upper member of an ordered pair whose lower member is fitted too (``above``, e.g.
    F_s above F_c), θ = ln(gap/gap_0) with gap = value − lower. Starting at θ = 0 makes the
    optimiser's first trust region one unit: a factor e, or 100 % of the start value.
    """

    symbol: str
    unit: str
    start: float
    log: bool
    scale: float
    lo: float
    hi: float
    above: str | None = None
    gap0: float = 0.0

    @property
    def kind(self) -> str:
        if self.above is not None:
            return f"log({self.symbol} - {self.above})"
        return "log" if self.log else "linear"

    def theta(self, value: float, lower: float = 0.0) -> float:
        if self.above is not None:
            return math.log((value - lower) / self.gap0)
        return math.log(value / self.start) if self.log else (value - self.start) / self.scale

    def value(self, theta: float, lower: float = 0.0) -> float:
        if self.above is not None:
            return lower + self.gap0 * math.exp(theta)
        return self.start * math.exp(theta) if self.log else self.start + theta * self.scale

    def theta_bounds(self) -> tuple[float, float]:
        if self.above is not None:
            return -np.inf, np.inf
        if self.log:
            lo = math.log(self.lo / self.start) if self.lo > 0.0 else -np.inf
            hi = math.log(self.hi / self.start) if math.isfinite(self.hi) else np.inf
            return lo, hi
        return (self.lo - self.start) / self.scale, (self.hi - self.start) / self.scale


def fit_parameter(params: ParameterSet, symbol: str, bounds: tuple[float, float] | None = None,
                  fitted: Sequence[str] = ()) -> FitParameter:
    """How ``symbol`` is fitted: scale, start, bounds (from its range, narrowed by ``bounds`` and ordered pairs)."""
    info = type(params).field_info(symbol)
    if info.kind is not float:
        raise ConfigError("--fit", f"plant.{symbol} is not a number ({info.range_text()}); only numbers can be fitted")
    unused = getattr(params, "unused", None)
    if unused is not None and symbol in unused():
        raise ConfigError("--fit", f"plant.{symbol} has no effect with this parameter set's choices "
                          f"(e.g. valve_data = {params['valve_data']!r}, friction_model = "
                          f"{params['friction_model']!r}); fit the parameters that are in use")
    start = float(params[symbol])
    lo = -np.inf if info.lo is None else float(info.lo)
    hi = np.inf if info.hi is None else float(info.hi)
    if bounds is not None:
        b_lo, b_hi = bounds
        if not (b_lo < b_hi) or b_lo < lo or b_hi > hi:
            raise ConfigError("--bounds", f"plant.{symbol}: {b_lo:g}:{b_hi:g} must be an interval within its range "
                              f"{info.range_text()}")
        lo, hi = b_lo, b_hi
    symbols = set(type(params).symbols())
    above = None
    for low, high in ORDERED_PAIRS:
        if not {low, high} <= symbols:
            continue
        if symbol == low and high not in fitted:
            hi = min(hi, float(params[high]))
        elif symbol == high and low not in fitted:
            lo = max(lo, float(params[low]))
        elif symbol == high:
            above = low
    if not (lo <= start <= hi):
        raise ConfigError("--bounds", f"plant.{symbol}: the start value {start:g} lies outside {lo:g}:{hi:g}")
    info_lo_ok = info.lo is not None and info.lo >= 0.0
    log = info_lo_ok and start > 0.0
    if above is not None:
        gap = start - float(params[above])
        if not gap > 0.0:
            raise ConfigError("--fit", f"plant.{symbol} is fitted as plant.{above} + a positive gap, but its start "
                              f"value {start:g} is not above plant.{above} = {params[above]:g}; set a larger start")
        return FitParameter(symbol=symbol, unit=info.unit, start=start, log=True, scale=1.0, lo=lo, hi=hi,
                            above=above, gap0=gap)
    if not log and start == 0.0:
        raise ConfigError("--fit", f"plant.{symbol} starts at 0 and is fitted on a linear scale in units of its start "
                          f"value: give a typical magnitude with --set plant.{symbol}=...")
    if log and start <= lo:
        raise ConfigError("--fit", f"plant.{symbol}: the start value {start:g} must lie above its lower bound {lo:g}")
    return FitParameter(symbol=symbol, unit=info.unit, start=start, log=log, scale=1.0 if log else abs(start),
                        lo=lo, hi=hi)


# --------------------------------------------------------------------------------------
# the problem
# --------------------------------------------------------------------------------------
@contextmanager
def _replay_files(experiments: Sequence[Experiment]) -> Iterator[list[str]]:
    """Temporary (t, u) CSV files the open-loop law replays, removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="ehservo-identify-") as tmp:
        paths = []
        for i, e in enumerate(experiments):
            path = Path(tmp) / f"u{i}.csv"
            buf = io.StringIO()
            np.savetxt(buf, np.column_stack([e.t, e.u]), delimiter=",", header="t,u", comments="", fmt="%.17g")
            path.write_text(buf.getvalue(), encoding="utf-8")
            paths.append(str(path))
        yield paths


def _step(Ts: float, h_max: float) -> float:
    """The largest h <= h_max that divides Ts into an integer number of steps."""
    return Ts / math.ceil(Ts / h_max * (1.0 - 1e-12))


@dataclasses.dataclass
class Trace:
    """Measured and simulated signals of one experiment at the estimate.

    ``simulated`` includes the nuisance corrections (estimated initial position and sensor
    offsets); ``nuisance`` holds their values: ``dx0`` [m] and ``offset_<signal>``.
    """

    name: str
    t: np.ndarray
    u: np.ndarray
    measured: dict[str, np.ndarray]
    simulated: dict[str, np.ndarray]
    nuisance: dict[str, float]
    noise: dict[str, float]

    def residual(self, signal: str) -> np.ndarray:
        """Simulated − measured, in the signal's unit."""
        return self.simulated[signal] - self.measured[signal]


class Problem:
    """The least-squares problem: experiments, the model, what is fitted and how residuals are scaled.

    Parameters
    ----------
    model:
        Plant model name (``"single-rod"``, ``"symmetric"``) or import path.
    experiments:
        The measured experiments.
    fit:
        Symbols to fit (``["k_v", "beta_e", ...]``).
    sets:
        Plant parameters to hold at given values (``{"alpha": 0.5}``), on top of ``param_file``.
    param_file:
        A parameter file to start from (default: the model's defaults).
    noise:
        Noise level per signal (default :data:`DEFAULT_NOISE`).
    signals:
        Signals to fit (default: ``x`` and the measured pressures the model has, chamber
        pressures preferred over ``p_L``).
    h, method:
        Integration step bound [s] and method of the replay.
    offsets:
        Signals whose constant sensor offset is estimated per experiment (default none).
    estimate_x0:
        Estimate each experiment's initial position (the first position sample is noisy, and
        the position matters through the spring, the volumes and the stops): the replay
        starts at the first sample and a shift δ of it enters linearly through the
        sensitivity ∂y/∂x0 computed once at the start values (profiled in closed form).
    bounds:
        Narrower bounds per symbol, ``{"k_v": (1e-5, 1e-4)}``.
    initial_pressure:
        ``"measured"``: start each replay at the first measured chamber pressures and
        estimate their shifts like the initial position (when both are measured and the
        model has ``p_A0``/``p_B0``); ``"model"``: the model's own rule (exact for data the
        model itself generated).

    A model without chamber pressures (``symmetric``) fits ``p_L = p_A − p_B`` when only
    ``p_A`` and ``p_B`` are measured, with noise √(σ_A² + σ_B²) unless ``noise`` names ``p_L``.
    """

    def __init__(self, model: str, experiments: Sequence[Experiment], fit: Sequence[str], *,
                 sets: Mapping[str, Any] | None = None, param_file: str | None = None,
                 noise: Mapping[str, float] | None = None, signals: Sequence[str] | None = None,
                 h: float | None = None, method: str = "rk4", offsets: Sequence[str] = (),
                 estimate_x0: bool = True,
                 bounds: Mapping[str, tuple[float, float]] | None = None, initial_pressure: str = "measured") -> None:
        if not experiments:
            raise ConfigError("DATA", "give at least one experiment (a CSV file with columns t, u, x)")
        if not fit:
            raise ConfigError("--fit", "name at least one parameter to fit, e.g. --fit k_v,beta_e")
        if len(set(fit)) != len(fit):
            raise ConfigError("--fit", f"a parameter is named twice: {', '.join(fit)}")
        if initial_pressure not in ("measured", "model"):
            raise ConfigError("--initial-pressure", f"must be 'measured' or 'model', got {initial_pressure!r}")
        self.model_name = model
        self.model: type[PlantModel] = plant_model(model, "--model")
        base = self.model.Params.from_toml(param_file) if param_file else self.model.Params.default()
        self.sets = dict(sets or {})  # a fitted symbol's --set value is its start value
        self.base = base.with_overrides(self.sets, prefix="plant")
        self.param_file = str(Path(param_file).absolute()) if param_file else None
        self.noise = {**DEFAULT_NOISE, **dict(noise or {})}
        for s, v in self.noise.items():
            if s not in SIGNAL_UNITS:
                raise ConfigError("--noise", f"unknown signal {s!r}; one of {', '.join(SIGNAL_UNITS)}")
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError("--noise", f"{s}: the noise level must be a positive number, got {v!r}")
        self.bounds = dict(bounds or {})
        for s in self.bounds:
            if s not in fit:
                raise ConfigError("--bounds", f"plant.{s} is not fitted (--fit {','.join(fit)})")
        self.parameters = [fit_parameter(self.base, s, self.bounds.get(s), fit) for s in fit]
        self.experiments = self._derived(unique_names(list(experiments)), noise or {})
        self.signals = self._signals(signals)
        self.offsets = tuple(offsets)
        self.estimate_x0 = estimate_x0
        self._sens: list[dict[str, dict[str, np.ndarray]]] = []
        for s in self.offsets:
            if s not in SIGNAL_UNITS:
                raise ConfigError("--offsets", f"unknown signal {s!r}; one of {', '.join(SIGNAL_UNITS)}")
        self.h_max = DEFAULT_MAX_STEP if h is None else float(h)
        steps = sum((e.n - 1) * round(e.Ts / _step(e.Ts, self.h_max)) for e in self.experiments)
        if steps > MAX_REPLAY_STEPS:
            span = sum(e.Ts * (e.n - 1) for e in self.experiments)
            raise ConfigError("--h" if h is not None else "DATA",
                              f"replaying {span:.6g} s of data at h <= {self.h_max:g} s takes {steps:.3g} integration "
                              f"steps per evaluation (at most {MAX_REPLAY_STEPS:,}; a fit needs hundreds of "
                              "evaluations): use a larger --h, or shorter records")
        self.method = method
        self.initial_pressure = initial_pressure
        self._replay: list[str] = []
        self._scenarios: list[Any] = []
        self.n_evaluations = 0
        self.n_failed = 0

    # -- set-up ---------------------------------------------------------------------
    def _derived(self, experiments: list[Experiment], stated: Mapping[str, float]) -> list[Experiment]:
        """p_L = p_A − p_B for a model with a load pressure but no chamber pressures."""
        outputs = {s.name for s in self.model.outputs}
        if "p_L" not in outputs or {"p_A", "p_B"} <= outputs:
            return experiments
        out = []
        for e in experiments:
            if "p_L" not in e.measured and {"p_A", "p_B"} <= set(e.measured):
                e = dataclasses.replace(e, measured={**e.measured, "p_L": e.measured["p_A"] - e.measured["p_B"]})
                if "p_L" not in stated:
                    self.noise["p_L"] = math.hypot(self.noise["p_A"], self.noise["p_B"])
            out.append(e)
        return out

    def _signals(self, requested: Sequence[str] | None) -> dict[str, tuple[str, ...]]:
        """Per experiment, the signals fitted."""
        outputs = {s.name for s in self.model.outputs}
        out: dict[str, tuple[str, ...]] = {}
        for e in self.experiments:
            have = [s for s in SIGNAL_UNITS if s in e.measured]
            if requested is None:
                chosen = ["x"]
                if {"p_A", "p_B"} <= set(have) and {"p_A", "p_B"} <= outputs:
                    chosen += ["p_A", "p_B"]
                elif "p_L" in have and "p_L" in outputs:
                    chosen.append("p_L")
                else:
                    chosen += [s for s in ("p_A", "p_B") if s in have and s in outputs]
            else:
                chosen = list(requested)
                for s in chosen:
                    if s not in SIGNAL_UNITS:
                        raise ConfigError("--signals", f"unknown signal {s!r}; one of {', '.join(SIGNAL_UNITS)}")
                    if s not in outputs:
                        raise ConfigError("--signals", f"plant model {self.model_name!r} has no output {s!r} "
                                          f"(outputs: {', '.join(sorted(outputs & set(SIGNAL_UNITS)))})")
                    if s not in have:
                        raise ConfigError("--signals", f"experiment {e.name!r} ({e.source}) has no column {s!r}")
            out[e.name] = tuple(chosen)
        return out

    def _table(self, e: Experiment, replay: str) -> dict[str, Any]:
        plant: dict[str, Any] = {"model": self.model_name, **self.sets}
        if self.param_file:
            plant["file"] = self.param_file
        if self.initial_pressure == "measured" and self._measured_initial_pressure(e):
            for s, col in (("p_A0", "p_A"), ("p_B0", "p_B")):
                plant[s] = max(float(e.measured[col][0]), 1.0)
        return {
            "scenario": {"name": f"identify-{e.name}", "description": f"replay of {e.source}"},
            "sim": {"t_end": e.Ts * (e.n - 1), "h": _step(e.Ts, self.h_max), "method": self.method,
                    "x0": float(e.measured["x"][0])},
            "plant": plant,
            "controller": {"type": "open-loop", "Ts": e.Ts, "open-loop": {"signal": "csv", "file": replay}},
        }

    @contextmanager
    def session(self) -> Iterator[Problem]:
        """Within it the replay files exist and the base scenarios are built (checked once)."""
        from ehservo.scenario import Scenario
        from ehservo.sim.engine import check_step

        with _replay_files(self.experiments) as paths:
            self._replay = paths
            try:
                self._scenarios = [Scenario.from_table(self._table(e, p), source="<identify>")
                                   for e, p in zip(self.experiments, paths)]
                for sc in self._scenarios:  # a step the integrator cannot take is the user's to fix, not a penalty
                    check_step(sc.plant_model, sc.plant.vector(), sc.sim.h, sc.sim.tableau)
                self._sens = self._sensitivities()
                yield self
            finally:
                self._scenarios = []
                self._replay = []
                self._sens = []

    # -- evaluation -----------------------------------------------------------------
    def values(self, theta: np.ndarray) -> dict[str, float]:
        """Parameter values at θ (an upper member of an ordered pair after its lower member)."""
        out = {p.symbol: p.value(float(t)) for p, t in zip(self.parameters, theta) if p.above is None}
        for p, t in zip(self.parameters, theta):
            if p.above is not None:
                out[p.symbol] = p.value(float(t), out[p.above])
        return {p.symbol: out[p.symbol] for p in self.parameters}

    def theta0(self) -> np.ndarray:
        starts = {p.symbol: p.start for p in self.parameters}
        return np.array([p.theta(p.start, starts.get(p.above or "", 0.0)) for p in self.parameters])

    def value_gradient(self, theta: np.ndarray) -> np.ndarray:
        """G[i, j] = ∂value_i/∂θ_j (diagonal, except that an upper pair member moves with its lower one)."""
        vals = self.values(theta)
        index = {p.symbol: i for i, p in enumerate(self.parameters)}
        G = np.zeros((theta.size, theta.size))
        for i, p in enumerate(self.parameters):
            if p.above is not None:
                G[i, i] = vals[p.symbol] - vals[p.above]
            else:
                G[i, i] = vals[p.symbol] if p.log else p.scale
        for i, p in enumerate(self.parameters):
            if p.above is not None:
                G[i] += G[index[p.above]]
        return G

    def simulate(self, values: Mapping[str, float]) -> list[Any]:
        """Results of every experiment with ``values`` (None for a refused or diverged run)."""
        from ehservo.sim.engine import simulate

        if not self._scenarios:
            raise RuntimeError("Problem.simulate needs an open session()")
        out: list[Any] = []
        overrides = {f"plant.{k}": v for k, v in values.items()}
        for sc in self._scenarios:
            try:
                r = simulate(sc.with_overrides(overrides))
            except EhservoError:
                out.append(None)
                continue
            out.append(r if r.ok else None)
        return out

    def _initial_state_nuisance(self, k: int) -> list[tuple[str, str, float]]:
        """(name, scenario key, step) of experiment k's estimated initial-state shifts."""
        out = []
        if self.estimate_x0:
            out.append(("dx0", "sim.x0", X0_STEP))
        if self.initial_pressure == "measured" and self._measured_initial_pressure(self.experiments[k]):
            out += [("dp_A0", "plant.p_A0", P0_STEP), ("dp_B0", "plant.p_B0", P0_STEP)]
        return out

    def _measured_initial_pressure(self, e: Experiment) -> bool:
        symbols = set(self.model.Params.symbols())
        fitted = {p.symbol for p in self.parameters}
        return ({"p_A0", "p_B0"} <= symbols and {"p_A", "p_B"} <= set(e.measured)
                and not ({"p_A0", "p_B0"} & (fitted | set(self.sets))))

    def _sensitivities(self) -> list[dict[str, dict[str, np.ndarray]]]:
        """Per experiment, ∂(fitted signal)/∂(initial-state shift) at the start values (forward differences)."""
        from ehservo.sim.engine import simulate

        overrides = {f"plant.{k}": v for k, v in self.values(self.theta0()).items()}
        out = []
        for k, (e, sc) in enumerate(zip(self.experiments, self._scenarios)):
            base = sc.with_overrides(overrides)
            sens: dict[str, dict[str, np.ndarray]] = {}
            r0 = simulate(base)
            for name, key, step in self._initial_state_nuisance(k):
                section, sym = key.split(".")
                now = base.sim.x0 if section == "sim" else float(base.plant[sym])
                r1 = simulate(base.with_overrides({key: now + step}))
                if not (r0.ok and r1.ok):
                    raise ConfigError("--fit", f"experiment {e.name!r}: the replay fails at the start values; check "
                                      "the model, the --set values and the data")
                sens[name] = {s: (np.asarray(r1[s], float) - np.asarray(r0[s], float)) / step
                              for s in self.signals[e.name]}
            out.append(sens)
        return out

    def _nuisance_columns(self, k: int) -> tuple[list[str], np.ndarray]:
        """Names and scaled design columns of experiment k's nuisance parameters (initial-state shifts, offsets)."""
        e = self.experiments[k]
        sig = self.signals[e.name]
        names: list[str] = []
        cols: list[np.ndarray] = []
        for name, sens in (self._sens[k].items() if self._sens else ()):
            names.append(name)
            cols.append(np.concatenate([sens[s] / self.noise[s] for s in sig]))
        for j, s in enumerate(sig):
            if s in self.offsets:
                names.append(f"offset_{s}")
                cols.append(np.concatenate([np.full(e.n, (1.0 if i == j else 0.0) / self.noise[s])
                                            for i in range(len(sig))]))
        return names, (np.column_stack(cols) if cols else np.zeros((e.n * len(sig), 0)))

    def _block(self, k: int, r: Any) -> tuple[np.ndarray, dict[str, float]]:
        """Scaled residuals of experiment k with its nuisance parameters profiled out (and their values)."""
        e = self.experiments[k]
        sig = self.signals[e.name]
        if r is None or any(np.asarray(r[s]).size != e.n for s in sig):
            return np.full(e.n * len(sig), PENALTY), {}
        d = np.concatenate([(np.asarray(r[s], float) - e.measured[s]) / self.noise[s] for s in sig])
        names, A = self._nuisance_columns(k)
        if not names:
            return d, {}
        c = np.linalg.lstsq(A, -d, rcond=None)[0]
        return d + A @ c, dict(zip(names, (float(v) for v in c)))

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, bool]:
        """Scaled residuals of all experiments at θ, and whether every replay succeeded."""
        self.n_evaluations += 1
        results = self.simulate(self.values(theta))
        ok = all(r is not None and r["x"].size == e.n for e, r in zip(self.experiments, results))
        if not ok:
            self.n_failed += 1
        return np.concatenate([self._block(k, r)[0] for k, r in enumerate(results)]), ok

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """Scaled residuals of all experiments at θ (:data:`PENALTY` for a failed replay)."""
        return self.evaluate(theta)[0]

    def n_nuisance(self) -> int:
        """Number of profiled nuisance parameters (initial positions, offsets)."""
        return sum(len(self._nuisance_columns(k)[0]) for k in range(len(self.experiments)))

    def traces(self, theta: np.ndarray) -> list[Trace]:
        """Measured and corrected simulated signals of every experiment at θ."""
        results = self.simulate(self.values(theta))
        out = []
        for k, (e, r) in enumerate(zip(self.experiments, results)):
            sig = self.signals[e.name]
            _, nuisance = self._block(k, r)
            sims = {}
            for s in sig:
                y = np.asarray(r[s], float).copy() if r is not None else np.full(e.n, np.nan)
                for name, sens in self._sens[k].items():
                    y += nuisance.get(name, 0.0) * sens[s]
                y += nuisance.get(f"offset_{s}", 0.0)
                sims[s] = y
            out.append(Trace(name=e.name, t=e.t, u=e.u, measured={s: e.measured[s] for s in sig}, simulated=sims,
                             nuisance=nuisance, noise={s: self.noise[s] for s in sig}))
        return out

    def jacobian(self, theta: np.ndarray, step: float = FINAL_DIFF_STEP) -> np.ndarray:
        """Central-difference Jacobian of the scaled residuals (one-sided at a bound or a failed side)."""
        lo, hi = (np.array(b) for b in zip(*(p.theta_bounds() for p in self.parameters)))
        r0 = self.residuals(theta)
        cols = []
        for i in range(theta.size):
            hstep = step * max(1.0, abs(float(theta[i])))
            up, down = theta.copy(), theta.copy()
            up[i] += hstep
            down[i] -= hstep
            r_up, ok_up = self.evaluate(up) if up[i] <= hi[i] else (r0, False)
            r_dn, ok_dn = self.evaluate(down) if down[i] >= lo[i] else (r0, False)
            if ok_up and ok_dn:
                cols.append((r_up - r_dn) / (2.0 * hstep))
            elif ok_up:
                cols.append((r_up - r0) / hstep)
            elif ok_dn:
                cols.append((r0 - r_dn) / hstep)
            else:
                cols.append(np.zeros_like(r0))
        return np.column_stack(cols)


# --------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------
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


def identify(problem: Problem, *, max_nfev: int | None = None, diff_step: float = DIFF_STEP,
             x_scale: Any = 1.0, progress: Callable[[int, float], None] | None = None) -> FitResult:
    """Fit ``problem`` with :func:`scipy.optimize.least_squares` (trust-region reflective, bounds)."""
    from scipy.optimize import least_squares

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
            raise ConfigError("--fit", "the replay fails (diverges or is refused) at the start values; check the "
                              "model, --set values and the data")
        sol = least_squares(fun, theta0, jac="2-point", bounds=(lo, hi), method="trf", x_scale=x_scale,
                            diff_step=diff_step, max_nfev=max_nfev, xtol=1e-10, ftol=1e-10, gtol=1e-10)
        theta = sol.x
        r = problem.residuals(theta)
        J = problem.jacobian(theta)
        estimates, corr, s2, dof, condition, warnings = analyse(problem, theta, J, r)
        traces = problem.traces(theta)
    if problem.n_failed:
        warnings.append(f"{problem.n_failed} of {problem.n_evaluations} evaluations failed (refused parameter "
                        "combination or diverged run) and were penalised")
    if s2 > 4.0:
        warnings.append(f"the residuals are {math.sqrt(s2):.3g} times the stated noise (reduced chi2 = {s2:.3g}): the "
                        "model does not explain the data to the sensor noise level, or the noise is understated; "
                        "the intervals include this factor")
    if not sol.success:
        warnings.append(f"the optimiser stopped without converging: {sol.message}")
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
    }
    return FitResult(model=problem.model.name or problem.model_name, estimates=estimates, correlation=corr, s2=s2,
                     n_residuals=int(r.size), dof=dof, cost=float(0.5 * r @ r), nfev=int(sol.nfev),
                     success=bool(sol.success), message=str(sol.message), condition=condition, warnings=warnings,
                     traces=traces, fitted=fitted, signal_rms=rms, settings=settings)
