"""Experiments for :mod:`ehservo.analysis.identify`: reading recorded CSV data (with header units), noise, round trips.

A CSV header names each column, optionally with its unit in brackets (``x [mm]``,
``p_A [bar]``, ``t [ms]``): the values are converted to SI, and a unit not understood for
that signal is refused in one line. Without a unit a column is SI, and values of a
magnitude no servo recording has in SI (a position beyond ±10 m, pressures all below
1 kPa, a sample time above 0.1 s) are refused with the likely unit named.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.config.fields import closest
from ehservo.config.files import is_number
from ehservo.errors import ConfigError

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
#: magnitudes an unlabelled column (read as SI) cannot have in a servo recording: a position beyond
#: 10 m, pressures below 1 kPa throughout (bar read as Pa) or above 10 GPa, a valve voltage above 1 kV
MAX_POSITION = 10.0
MIN_PRESSURE_PEAK = 1e3
MAX_PRESSURE = 1e10
MAX_VOLTAGE = 1e3
#: sampling must be uniform to this relative tolerance
SAMPLING_RTOL = 1e-6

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
    """``"x [mm]"`` or ``"x (mm)"`` → ``("x", "mm")``; no bracketed unit → ``(name, "")``."""
    name = header.strip()
    for open_, close in (("[", "]"), ("(", ")")):
        if name.endswith(close) and open_ in name:
            i = name.rindex(open_)
            return name[:i].rstrip(), name[i + 1 : -1].strip()
    return name, ""


def _implausible(sig: str, v: np.ndarray) -> str:
    """Why the SI values of an unlabelled column look like another unit ("" if they do not)."""
    peak = float(np.max(np.abs(v)))
    if sig == "x" and peak > MAX_POSITION:
        return f"positions up to {peak:.4g} m (more than {MAX_POSITION:g} m): in mm? name the column 'x [mm]'"
    if sig in ("p_A", "p_B", "p_L") and 0.0 < peak < MIN_PRESSURE_PEAK:
        return (f"pressures of at most {peak:.4g} Pa (below {MIN_PRESSURE_PEAK:g} Pa all along): in bar or MPa? "
                f"name the column '{sig} [bar]'")
    if sig in ("p_A", "p_B", "p_L") and peak > MAX_PRESSURE:
        return f"pressures up to {peak:.4g} Pa (above {MAX_PRESSURE:g} Pa): name the column with its unit"
    if sig == "u" and peak > MAX_VOLTAGE:
        return f"voltages up to {peak:.4g} V: in mV? name the column 'u [mV]'"
    return ""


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
    if all(is_number(c) for c in header):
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
        if not units[j] and sig != "t":
            why = _implausible(sig, values[sig])
            if why:
                raise ConfigError(where, f"column {rows[0][j].strip()!r} has no unit, so it is read in SI, "
                                  f"giving {why}")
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
