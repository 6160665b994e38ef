"""Two-input lookup tables of a fuzzy system: breakpoints + matrix, physical units, bilinear.

A PLC or Simulink's *2-D Lookup Table* block does not run Mamdani inference; it
interpolates a table. :func:`lookup_table` tabulates a two-input system on an ``N × N``
grid of its input universes, optionally in the physical units of the fuzzy PI law:
with ``E = N_e1·e1`` and ``CE = N_e2·e2`` the row breakpoints are ``e1 = E/N_e1`` [m],
the column breakpoints ``e2 = CE/N_e2`` [m/s], and the entries ``N_du·Δu(E, CE)`` [V]
(the increment the fuzzy PI adds to ``u_fb`` every fuzzy sample). :func:`interp2` is the
compiled bilinear interpolation with the inputs clipped to the breakpoint range
(Simulink: *Interpolation method: Linear point-slope*, *Extrapolation method: Clip*),
which is what ``[controller.fuzzy-pi] table_n = N`` runs in the loop, so a simulation
with the table shows the closed-loop cost of deploying it.

Layouts written by :meth:`LookupTable.csv_text` and :meth:`LookupTable.json_text`:

* CSV: ``N + 1`` rows of ``N + 1`` comma-separated numbers. Row 1 is an empty corner
  cell then the column breakpoints (e2); every further row is one row breakpoint (e1)
  then the table row. So in MATLAB, ``M = readmatrix(file)`` gives
  ``Breakpoints 1 = M(2:end, 1)``, ``Breakpoints 2 = M(1, 2:end)``,
  ``Table data = M(2:end, 2:end)`` of a 2-D Lookup Table whose first input (u1) is e1.
* JSON: ``{"row_breakpoints": [...], "column_breakpoints": [...], "table": [[row], ...],
  "units": {...}, "scalings": {...}, ...}`` with ``table[i][j]`` the output at
  ``(row_breakpoints[i], column_breakpoints[j])``.

Numbers are written with 17 significant digits (round-trip exact).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from ehservo._jit import jit
from ehservo.errors import ConfigError
from ehservo.fuzzy.sugeno import SugenoSystem
from ehservo.fuzzy.system import MamdaniSystem
from ehservo.fuzzy.toml_form import NamedSystem

FloatArray = npt.NDArray[np.float64]

#: Fewest breakpoints per axis (the two ends of the universe).
MIN_TABLE_N = 2
#: Most breakpoints per axis: 1025² doubles are 8 MiB; a finer table is not a lookup table.
MAX_TABLE_N = 1025
#: Dense grid (points per axis) on which :func:`interpolation_error` compares table and map
#: (1024 intervals: every breakpoint of a 2^k + 1 table, k <= 10, and every cell midpoint lies on it).
ERROR_GRID_N = 1025
FORMAT = "ehservo 2-D lookup table"
INTERPOLATION = "bilinear; inputs clipped to the breakpoint range (Simulink: linear point-slope, clip)"


@jit
def locate(bp: FloatArray, x: float) -> tuple[int, float]:
    """Interval ``i`` of the sorted breakpoints ``bp`` holding ``x`` (clipped) and the fraction in it."""
    n = bp.shape[0]
    if x <= bp[0]:
        return 0, 0.0
    if x >= bp[n - 1]:
        return n - 2, 1.0
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if bp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo, np.divide(x - bp[lo], bp[lo + 1] - bp[lo])


@jit
def interp2(rows: FloatArray, cols: FloatArray, table: FloatArray, x: float, y: float) -> float:
    """Bilinear interpolation of ``table[i, j]`` at (``x`` on ``rows``, ``y`` on ``cols``).

    The inputs are clipped to the breakpoint ranges; a NaN input gives NaN. At a
    breakpoint pair the table entry is returned exactly. No allocation, no exception path
    (callable from the compiled loop).
    """
    if x != x or y != y:
        return math.nan
    i, tx = locate(rows, x)
    j, ty = locate(cols, y)
    v00 = table[i, j]
    v01 = table[i, j + 1]
    v10 = table[i + 1, j]
    v11 = table[i + 1, j + 1]
    # convex weights: a breakpoint (fraction 0 or 1, also at a clipped end) gives its entry exactly
    a = (1.0 - ty) * v00 + ty * v01
    b = (1.0 - ty) * v10 + ty * v11
    return (1.0 - tx) * a + tx * b


@jit
def interp2_many(rows: FloatArray, cols: FloatArray, table: FloatArray, x: FloatArray, y: FloatArray,
                 out: FloatArray) -> None:
    """``out[k] = interp2(rows, cols, table, x[k], y[k])``."""
    for k in range(x.shape[0]):
        out[k] = interp2(rows, cols, table, x[k], y[k])


@dataclasses.dataclass(frozen=True)
class Scalings:
    """The fuzzy PI's scalings: ``E = N_e1·e1``, ``CE = N_e2·e2``, increment ``N_du·Δu`` [V]."""

    N_e1: float
    N_e2: float
    N_du: float

    def __post_init__(self) -> None:
        for name in ("N_e1", "N_e2", "N_du"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0.0:
                raise ConfigError(name, f"must be a finite number in (0, inf), got {v!r}")
            object.__setattr__(self, name, float(v))

    def to_dict(self) -> dict[str, float]:
        return {"N_e1": self.N_e1, "N_e2": self.N_e2, "N_du": self.N_du}


@dataclasses.dataclass(frozen=True, eq=False)
class LookupTable:
    """A 2-D table: ``table[i, j]`` is the output at ``(row_breakpoints[i], column_breakpoints[j])``."""

    row_input: str
    column_input: str
    output: str
    row_breakpoints: FloatArray
    column_breakpoints: FloatArray
    table: FloatArray
    units: Mapping[str, str]
    scalings: Mapping[str, float]
    system_name: str = ""
    system_sha256: str = ""
    system_variables: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        r = np.ascontiguousarray(self.row_breakpoints, dtype=np.float64)
        c = np.ascontiguousarray(self.column_breakpoints, dtype=np.float64)
        t = np.ascontiguousarray(self.table, dtype=np.float64)
        for name, bp in (("row_breakpoints", r), ("column_breakpoints", c)):
            if bp.ndim != 1 or bp.size < MIN_TABLE_N or not np.all(np.isfinite(bp)) or np.any(np.diff(bp) <= 0):
                raise ConfigError(name, f"must be at least {MIN_TABLE_N} finite, strictly increasing numbers")
        if t.shape != (r.size, c.size) or not np.all(np.isfinite(t)):
            raise ConfigError("table", f"must be a finite {r.size} x {c.size} matrix (rows x columns), got shape "
                              f"{t.shape}")
        for a in (r, c, t):
            a.flags.writeable = False
        object.__setattr__(self, "row_breakpoints", r)
        object.__setattr__(self, "column_breakpoints", c)
        object.__setattr__(self, "table", t)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.table.shape[0]), int(self.table.shape[1]))

    def __call__(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Bilinear interpolation (:func:`interp2`) at broadcast arrays ``x`` (rows), ``y`` (columns)."""
        bx, by = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        out = np.empty(bx.size)
        interp2_many(self.row_breakpoints, self.column_breakpoints, self.table,
                     np.ascontiguousarray(bx.reshape(-1)), np.ascontiguousarray(by.reshape(-1)), out)
        return out.reshape(bx.shape)

    # -- layouts ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON layout as a dict (see the module docstring)."""
        return {
            "format": FORMAT,
            "version": 1,
            "row_input": self.row_input,
            "column_input": self.column_input,
            "output": self.output,
            "row_breakpoints": self.row_breakpoints.tolist(),
            "column_breakpoints": self.column_breakpoints.tolist(),
            "table": self.table.tolist(),
            "units": dict(self.units),
            "scalings": dict(self.scalings),
            "interpolation": INTERPOLATION,
            "system": {"name": self.system_name, "sha256": self.system_sha256,
                       "variables": list(self.system_variables)},
        }

    def json_text(self) -> str:
        """The JSON layout (``table[i][j]`` at ``row_breakpoints[i]``, ``column_breakpoints[j]``)."""
        d = self.to_dict()
        lines = []
        for k, v in d.items():
            if k == "table":
                rows = ",\n".join("  " + json.dumps(r) for r in v)
                lines.append(f' "table": [\n{rows}\n ]')
            else:
                lines.append(f" {json.dumps(k)}: {json.dumps(v)}")
        return "{\n" + ",\n".join(lines) + "\n}\n"

    def csv_text(self) -> str:
        """The CSV layout: corner cell empty, first row e2 breakpoints, first column e1 breakpoints."""
        buf = io.StringIO()
        buf.write("," + ",".join(_num(v) for v in self.column_breakpoints) + "\n")
        for bp, row in zip(self.row_breakpoints, self.table):
            buf.write(_num(bp) + "," + ",".join(_num(v) for v in row) + "\n")
        return buf.getvalue()

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LookupTable:
        """Inverse of :meth:`to_dict`."""
        sysd = d.get("system", {})
        return cls(
            row_input=str(d["row_input"]), column_input=str(d["column_input"]), output=str(d["output"]),
            row_breakpoints=np.asarray(d["row_breakpoints"], dtype=float),
            column_breakpoints=np.asarray(d["column_breakpoints"], dtype=float),
            table=np.asarray(d["table"], dtype=float), units=dict(d["units"]), scalings=dict(d["scalings"]),
            system_name=str(sysd.get("name", "")), system_sha256=str(sysd.get("sha256", "")),
            system_variables=tuple(sysd.get("variables", ())),
        )


def _num(x: float) -> str:
    return repr(float(x))


def parse_csv(text: str) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Row breakpoints, column breakpoints and table of the CSV layout (for checking a file)."""
    rows = [line.split(",") for line in text.splitlines() if line.strip()]
    if len(rows) < 1 + MIN_TABLE_N or rows[0][0].strip() != "":
        raise ConfigError("csv", "not the lookup-table layout (empty corner, e2 breakpoints, then e1 + table rows)")
    cols = np.array([float(v) for v in rows[0][1:]])
    body = np.array([[float(v) for v in r] for r in rows[1:]])
    return body[:, 0].copy(), cols, body[:, 1:].copy()


def _check_n(n: Any, key: str) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not MIN_TABLE_N <= n <= MAX_TABLE_N:
        raise ConfigError(key, f"must be an integer in [{MIN_TABLE_N}, {MAX_TABLE_N}] (breakpoints per axis), "
                          f"got {n!r}")
    return int(n)


def _two_inputs(system: MamdaniSystem | SugenoSystem, key: str) -> None:
    if system.n_inputs != 2:
        raise ConfigError(key, f"a 2-D lookup table needs a system with 2 inputs, this one has {system.n_inputs}")


def grid(system: MamdaniSystem | SugenoSystem, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Breakpoints over each input universe and the exact map on them (normalised units)."""
    _two_inputs(system, "fuzzy.inputs")
    n = _check_n(n, "n")
    v0, v1 = system.input_list
    g0 = np.linspace(v0.lo, v0.hi, n)
    g1 = np.linspace(v1.lo, v1.hi, n)
    a, b = np.meshgrid(g0, g1, indexing="ij")
    return g0, g1, system.evaluate(a, b)


def lookup_table(named: NamedSystem | MamdaniSystem | SugenoSystem, n: int,
                 scalings: Scalings | None = None) -> LookupTable:
    """The ``n × n`` table of a two-input system.

    Parameters
    ----------
    named:
        The system (a :class:`NamedSystem` records its name and hash in the table).
    n:
        Breakpoints per axis, equally spaced over each input universe (ends included).
    scalings:
        The fuzzy PI's scalings: the table is then in physical units (rows e1 [m] =
        E/N_e1, columns e2 [m/s] = CE/N_e2, entries N_du·Δu [V]). ``None``: the system's
        own (normalised) units, rows and columns named after its inputs.
    """
    ns = named if isinstance(named, NamedSystem) else NamedSystem("system", named)
    sysm = ns.system
    g0, g1, z = grid(sysm, n)
    v0, v1 = sysm.input_list
    variables = (v0.name, v1.name, sysm.output.name)
    if scalings is None:
        return LookupTable(v0.name, v1.name, sysm.output.name, g0, g1, z,
                           {"row_breakpoints": "-", "column_breakpoints": "-", "table": "-"}, {},
                           ns.name, ns.sha256, variables)
    return LookupTable(
        "e1", "e2", "du", g0 / scalings.N_e1, g1 / scalings.N_e2, scalings.N_du * z,
        {"row_breakpoints": "m", "column_breakpoints": "m/s", "table": "V"}, scalings.to_dict(),
        ns.name, ns.sha256, variables,
    )


def interpolation_error(system: MamdaniSystem | SugenoSystem, n: int, dense: int = ERROR_GRID_N) -> tuple[float, float]:
    """Max and RMS of ``|table − exact map|`` over a ``dense × dense`` grid of the input universes.

    In the output's own (normalised) unit; multiply by ``N_du`` for volts. With
    ``dense - 1`` a multiple of ``n - 1`` every breakpoint lies on the dense grid.
    """
    g0, g1, z = grid(system, n)
    v0, v1 = system.input_list
    d0 = np.linspace(v0.lo, v0.hi, int(dense))
    d1 = np.linspace(v1.lo, v1.hi, int(dense))
    a, b = np.meshgrid(d0, d1, indexing="ij")
    exact = system.evaluate(a, b)
    tab = LookupTable(v0.name, v1.name, system.output.name, g0, g1, z, {}, {})
    err = np.abs(tab(a, b) - exact)
    return float(err.max()), float(np.sqrt(np.mean(err**2)))
