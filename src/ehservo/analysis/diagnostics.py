"""Diagnostics: a run says what happened to it.

:func:`diagnose` looks at one :class:`~ehservo.sim.result.Result` with its
:class:`~ehservo.analysis.context.RunContext` and returns a list of
:class:`Diagnostic` — end-stop contact, input saturation, the valve at its travel or
rate limit, the sliding state outside its boundary layer, a sustained oscillation at
rest (limit cycle), and references the plant cannot follow from its first sample or
within its stroke. Each carries a one-line message with times and sizes, so a user
reading a batch table or a report learns *why* a metric looks the way it does.

Every threshold is a named constant below with the reason for its value. A clean run
(a smooth move tracked with a small, decaying error) produces no diagnostic.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ehservo.analysis.context import RunContext
from ehservo.analysis.windows import (
    REST_TOL,
    disturbance_onset_index,
    rest_windows,
    sample_step,
    settled_span,
)
from ehservo.display import duration, length

if TYPE_CHECKING:  # annotations only: analysis reads signals by name and never builds a Result
    from ehservo.sim.result import Result

__all__ = [
    "CODES",
    "DIAGNOSTIC_COLUMNS",
    "INFO",
    "LC_E1_AMPLITUDE",
    "LC_MIN_CYCLES",
    "LC_MIN_SAMPLES",
    "LC_MIN_SHARE",
    "LC_SUSTAIN_RATIO",
    "LC_U_FRACTION",
    "REF_X_TOL",
    "SAT_REPORT_FRACTION",
    "SEVERITIES",
    "VALVE_RTOL",
    "WARNING",
    "Diagnostic",
    "diagnose",
    "diagnostic_columns",
    "worst_severity",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
NAN = math.nan

INFO = "info"
WARNING = "warning"
#: Severities from mildest to worst.
SEVERITIES = (INFO, WARNING)

# -- thresholds -------------------------------------------------------------------------
#: Input saturation is reported above this fraction of samples [-]: a few saturated
#: samples (a kick at a move's start, one noisy sample) are harmless, while 1 % of a run
#: is tangible time in which the loop runs open (the SMC's guarantees assume ``|u|`` < u_max).
SAT_REPORT_FRACTION = 0.01
#: Relative tolerance [-] of "the spool is at its travel / rate limit": with a saturated
#: command k_v·u_max equal to xv_max (the defaults) the spool approaches its stop
#: exponentially (it sits on it exactly only when the command is beyond it), and the rate
#: state creeps up to its clip, so within 1 % the limit governs the flow for all practical purposes.
VALVE_RTOL = 0.01
#: Limit cycle: an e1 oscillation [m] at rest matters from one fine encoder count
#: (1 µm, as metrics.RECOVERY_FLOOR): below that a real rig could not even see it.
LC_E1_AMPLITUDE = 1e-6
#: Limit cycle: a u oscillation matters from this fraction of u_max [-] (0.01 V of 10 V),
#: about a servo valve's threshold (resolution, quoted at ≤ 0.1-0.5 % of rated input):
#: a smaller oscillation of u would not move a real spool.
LC_U_FRACTION = 1e-3
#: Limit cycle: at least this many periods in the analysed segment [-], so a slow drift
#: or decay (less than a period of "oscillation") is never mistaken for one.
LC_MIN_CYCLES = 3
#: Limit cycle: one sinusoid must carry at least this share of the de-trended segment's
#: variance [-] ("a dominant frequency"): noise spreads its variance over all
#: frequencies (one bin of an N-point spectrum holds ~2/N of it), a smooth decay puts it
#: below LC_MIN_CYCLES.
LC_MIN_SHARE = 0.5
#: Limit cycle: "sustained" means the amplitude in the second half of the segment is at
#: least this fraction of that in the first half [-]; a ringing that halves within a
#: quarter of a rest window is a decaying transient, not a limit cycle.
LC_SUSTAIN_RATIO = 0.5
#: Limit cycle: fewest samples [-] of a segment worth a spectrum (two halves of 8).
LC_MIN_SAMPLES = 16
#: Relative singular-value cutoff of the sinusoid fit [-]: near the Nyquist frequency
#: sin(2πf·t) vanishes on the samples, and its coefficient would fit rounding noise.
LSTSQ_RCOND = 1e-6
#: A reference starts at the initial state if ``|x_ref(0) − x0|`` <= this [m]: 1 nm is the
#: claims' overshoot tolerance, far above float rounding of positions (~1e-17 m) and CSV
#: round trips (10 significant digits), far below anything a controller would notice.
#: v_ref(0) and a_ref(0) must be zero within metrics.REST_TOL, the same "at rest" the
#: rest windows use.
REF_X_TOL = 1e-9

#: Every code :func:`diagnose` can emit.
CODES = (
    "reference_start",
    "reference_stroke",
    "end_stop",
    "saturation",
    "valve_travel",
    "valve_rate",
    "outside_layer",
    "limit_cycle",
)


# --------------------------------------------------------------------------------------
# the record
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Diagnostic:
    """One thing that happened to a run.

    Attributes
    ----------
    code:
        Short id, one of :data:`CODES` (``"end_stop"``, ``"saturation"``, ...).
    severity:
        ``"warning"`` (the run left the conditions its controller was designed for, or
        cannot show what it was meant to) or ``"info"`` (worth knowing, expected).
    message:
        One human line with times and sizes in display units (mm, µm, ms, %).
    t_first:
        First time [s] it happened, NaN if that does not apply.
    value:
        The main size, in SI (see ``unit``).
    unit:
        Unit of ``value`` (``"s"``, ``"-"``, ``"m"``, ``"V"``).
    details:
        Further sizes as (name, SI value) pairs, e.g. ``("freq", 105.0)`` [Hz] of a limit
        cycle (a tuple, so the record stays hashable).
    """

    code: str
    severity: str
    message: str
    t_first: float = NAN
    value: float = NAN
    unit: str = ""
    details: tuple[tuple[str, float], ...] = ()

    def detail(self, name: str, default: float = NAN) -> float:
        """The value of one entry of ``details`` (``default`` if absent)."""
        return dict(self.details).get(name, default)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (``details`` as a dict; NaN stays a float, ``to_jsonable`` maps it to null)."""
        return {
            "code": self.code,
            "severity": self.severity,
            "message": self.message,
            "t_first": float(self.t_first),
            "value": float(self.value),
            "unit": self.unit,
            "details": {k: float(v) for k, v in self.details},
        }


def worst_severity(diags: Iterable[Diagnostic]) -> str | None:
    """The worst severity among ``diags`` (``"warning"`` > ``"info"``), None if there are none."""
    ranks = [SEVERITIES.index(d.severity) for d in diags]
    return SEVERITIES[max(ranks)] if ranks else None


# -- one numeric column per code, for batch tables ---------------------------------------
# code -> (column name, unit, doc, detail name or None for Diagnostic.value)
_COLUMNS: dict[str, tuple[str, str, str, str | None]] = {
    "reference_start": ("reference_start_offset", "m", "x_ref(0) − x0 when the reference does not start at the "
                        "initial state (0 if only v_ref(0) or a_ref(0) is off)", None),
    "reference_stroke": ("reference_stroke_excess", "m", "largest distance of x_ref beyond an end stop", None),
    "end_stop": ("end_stop_time", "s", "time with the piston beyond an end stop", None),
    "saturation": ("saturation_fraction", "-", "fraction of samples with |u_cmd| >= u_max (when above "
                   f"{SAT_REPORT_FRACTION:g})", None),
    "valve_travel": ("valve_travel_time", "s", "time with the spool at its travel limit", None),
    "valve_rate": ("valve_rate_time", "s", "time with the spool at its rate limit", None),
    "outside_layer": ("outside_layer_time", "s", "time with |S| > phi", None),
    "limit_cycle": ("limit_cycle_freq", "Hz", "frequency of a sustained oscillation at rest", "freq"),
}
#: (name, unit, doc) of the columns of :func:`diagnostic_columns`; NaN where the diagnostic did not fire.
DIAGNOSTIC_COLUMNS: tuple[tuple[str, str, str], ...] = tuple((c[0], c[1], c[2]) for c in _COLUMNS.values())


def diagnostic_columns(diags: Iterable[Diagnostic]) -> dict[str, float]:
    """One numeric column per diagnostic code (:data:`DIAGNOSTIC_COLUMNS`), NaN where it did not fire.

    Column names are ``<code>_<quantity>`` so they never collide with the metric columns
    (the metric ``sat_fraction`` is exact; ``saturation_fraction`` is set only when the
    diagnostic fired).
    """
    out = {name: NAN for name, _, _ in DIAGNOSTIC_COLUMNS}
    for d in diags:
        spec = _COLUMNS.get(d.code)
        if spec is None:
            continue
        v = d.value if spec[3] is None else d.detail(spec[3])
        name = spec[0]
        out[name] = v if math.isnan(out[name]) else max(out[name], v)
    return out


# --------------------------------------------------------------------------------------
# display units
# --------------------------------------------------------------------------------------
def _instant(t: float) -> str:
    return f"t = {t:.4g} s"


def _pct(f: float) -> str:
    return f"{100.0 * f:.3g} %"


def _first(mask: BoolArray, t: FloatArray) -> float:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else NAN


# --------------------------------------------------------------------------------------
# the checks
# --------------------------------------------------------------------------------------
def _reference_start(r: Result, ctx: RunContext) -> list[Diagnostic]:
    if not ctx.closed_loop:  # an open-loop run's x_ref is no target
        return []
    parts = []
    dx = float(r["x_ref"][0] - ctx.x0) if "x_ref" in r else 0.0
    if abs(dx) > REF_X_TOL:
        parts.append(f"x_ref(0) − x0 = {length(dx)}")
    for name, unit in (("v_ref", "m/s"), ("a_ref", "m/s²")):
        if name in r and abs(float(r[name][0])) > REST_TOL:
            parts.append(f"{name}(0) = {float(r[name][0]):.3g} {unit}")
    if not parts:
        return []
    msg = (f"reference does not start at the initial state ({', '.join(parts)}): the plant starts at rest at "
           f"x0 = {length(ctx.x0)}, so the run opens with an error the controller did not cause")
    return [Diagnostic("reference_start", WARNING, msg, float(r.t[0]), dx, "m")]


def _reference_stroke(r: Result, ctx: RunContext) -> list[Diagnostic]:
    if "x_ref" not in r or not ctx.closed_loop:
        return []
    xr = r["x_ref"]
    lim = ctx.limits
    hi, lo = float(np.nanmax(xr) - lim.x_max), float(lim.x_min - np.nanmin(xr))
    if hi <= 0 and lo <= 0:
        return []
    parts = []
    if hi > 0:
        parts.append(f"max x_ref = {length(float(np.nanmax(xr)))} > end stop {length(lim.x_max)}")
    if lo > 0:
        parts.append(f"min x_ref = {length(float(np.nanmin(xr)))} < end stop {length(lim.x_min)}")
    outside = (xr > lim.x_max) | (xr < lim.x_min)
    t0 = _first(outside, r.t)
    msg = f"reference outside the stroke from {_instant(t0)}: {'; '.join(parts)}"
    return [Diagnostic("reference_stroke", WARNING, msg, t0, max(hi, lo), "m")]


def _end_stop(r: Result, ctx: RunContext) -> list[Diagnostic]:
    if "x" not in r:
        return []
    x, t, lim = r["x"], r.t, ctx.limits
    dt = sample_step(t)
    above, below = x > lim.x_max, x < lim.x_min
    parts = []
    for mask, side, stop, depth in (
        (above, "upper", lim.x_max, float(np.nanmax(x) - lim.x_max)),  # nan*: a diverged run may end in NaN
        (below, "lower", lim.x_min, float(lim.x_min - np.nanmin(x))),
    ):
        if mask.any():
            parts.append(
                f"beyond the {side} end stop ({length(stop)}) from {_instant(_first(mask, t))}, "
                f"{duration(np.count_nonzero(mask) * dt)} in total, up to {length(depth)} into it"
            )
    if not parts:
        return []
    contact = above | below
    total = float(np.count_nonzero(contact) * dt)
    return [Diagnostic("end_stop", WARNING, "piston " + "; ".join(parts), _first(contact, t), total, "s")]


def _saturation(r: Result, ctx: RunContext) -> list[Diagnostic]:
    name = "u_cmd" if "u_cmd" in r else "u"
    if name not in r:
        return []
    u_max = ctx.limits.u_max
    sat = np.abs(r[name]) >= u_max
    frac = float(np.mean(sat))
    if frac <= SAT_REPORT_FRACTION:
        return []
    t0 = _first(sat, r.t)
    msg = (f"input saturated (|{name}| >= {u_max:g} V) in {_pct(frac)} of the samples "
           f"({duration(np.count_nonzero(sat) * sample_step(r.t))}), first at {_instant(t0)}")
    return [Diagnostic("saturation", WARNING, msg, t0, frac, "-")]


def _speed(v: float) -> str:
    """A speed [m/s] in mm/s."""
    return f"{v * 1e3:.3g} mm/s"


def _valve(r: Result, signal: str, limit: float, code: str, what: str, severity: str) -> list[Diagnostic]:
    """The spool at ``limit`` (travel [m] or rate [m/s]) within VALVE_RTOL: first time, total time, peak."""
    if signal not in r:
        return []
    at = np.abs(r[signal]) >= limit * (1.0 - VALVE_RTOL)
    if not at.any():
        return []
    show = length if what == "travel" else _speed
    t0 = _first(at, r.t)
    total = float(np.count_nonzero(at) * sample_step(r.t))
    peak = float(np.nanmax(np.abs(r[signal])))
    msg = (f"spool at its {what} limit (|{signal}| >= {100 * (1 - VALVE_RTOL):g} % of {show(limit)}) "
           f"for {duration(total)}, first at {_instant(t0)}; peak |{signal}| = {show(peak)}")
    return [Diagnostic(code, severity, msg, t0, total, "s", (("peak", peak),))]


def _valve_travel(r: Result, ctx: RunContext) -> list[Diagnostic]:
    # warning: the port cannot open further, the flow (and the piston speed) saturate as with u
    return _valve(r, "x_v", ctx.limits.xv_max, "valve_travel", "travel", WARNING)


def _valve_rate(r: Result, ctx: RunContext) -> list[Diagnostic]:
    # info: expected in fast moves; a lag the design model ignores, worth knowing when tracking degrades
    return _valve(r, "v_v", ctx.limits.xv_rate_max, "valve_rate", "rate", INFO)


def _outside_layer(r: Result, ctx: RunContext) -> list[Diagnostic]:
    phi = ctx.boundary_layer
    if phi is None or "S" not in r:
        return []
    S = np.abs(r["S"])
    out = S > phi
    if not out.any():
        return []
    t0 = _first(out, r.t)
    total = float(np.count_nonzero(out) * sample_step(r.t))
    ratio = float(np.nanmax(S) / phi)
    i_d = disturbance_onset_index(r)
    i_first = int(np.flatnonzero(out)[0])
    if i_d is not None and i_first >= i_d:
        severity = INFO  # a disturbance beyond the switching gain is expected to push the state out
        when = f" (after the disturbance onset at {_instant(float(r.t[i_d]))})"
    else:
        severity = WARNING  # the boundary-layer design no longer holds: the error dynamics are not the designed ones
        when = ""
    msg = (f"state outside the boundary layer |S| <= φ = {phi:g} m/s² from {_instant(t0)}{when}, "
           f"{duration(total)} in total, max |S| = {ratio:.3g} φ")
    return [Diagnostic("outside_layer", severity, msg, t0, total, "s", (("max_abs_S_over_phi", ratio),))]


_Osc = tuple[float, float, float, float]  # (frequency [Hz], amplitude, variance share [-], sustain ratio [-])


def _oscillation(y: FloatArray, dt: float) -> _Osc | None:
    """Dominant sinusoid of a segment: (frequency [Hz], amplitude, variance share [-], sustain ratio [-]), or None.

    The segment is de-trended (a linear fit removes an offset and a slow drift), the
    frequency is the Hann-windowed spectrum's peak at ≥ LC_MIN_CYCLES periods per
    segment, refined by a parabola through the log power of the peak and its neighbours
    (accurate to a small fraction of a bin; the last bin is taken as the Nyquist
    frequency, where a sign change every sample lies); the amplitude is a least-squares sinusoid
    at that frequency, which is exact for a sine and ignores what is left of a slow
    transient. The share is the variance of the fitted sinusoid over that of the
    de-trended segment; the sustain ratio is the amplitude in the second half of the
    segment over that in the first.
    """
    n = y.size
    if n < LC_MIN_SAMPLES or dt <= 0 or not np.all(np.isfinite(y)):  # a diverged run's last rows may be inf/NaN
        return None
    tau = np.arange(n, dtype=float) * dt
    d = _detrended(tau, y)
    var = float(np.mean(d**2))
    if not var > 0:
        return None
    power = np.abs(np.fft.rfft(d * _hann(n))) ** 2
    if power.size <= LC_MIN_CYCLES:
        return None
    k = LC_MIN_CYCLES + int(np.argmax(power[LC_MIN_CYCLES:]))
    shift = 0.0
    if k + 1 < power.size and power[k] >= max(power[k - 1], power[k + 1]) and np.all(power[k - 1 : k + 2] > 0):
        a, b, c = np.log(power[k - 1 : k + 2])
        den = a - 2.0 * b + c
        shift = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den < 0 else 0.0
    # the last bin holds a period-2 oscillation (sign change every sample, discrete chattering); for an
    # odd n it lies half a bin below the Nyquist frequency 1/(2·dt), where that oscillation really is
    freq = 0.5 / dt if k == power.size - 1 else (k + shift) / (n * dt)
    phase = 2 * np.pi * freq * tau
    sin, cos = np.sin(phase), np.cos(phase)

    def amplitude(lo: int, hi: int) -> tuple[float, FloatArray]:
        a, b = _sine_fit(sin[lo:hi], cos[lo:hi], d[lo:hi])
        return float(np.hypot(a, b)), a * sin[lo:hi] + b * cos[lo:hi]

    amp, fitted = amplitude(0, n)
    share = float(np.mean(fitted**2)) / var
    first, _ = amplitude(0, n // 2)
    second, _ = amplitude(n // 2, n)
    sustain = second / first if first > 0 else 0.0
    return freq, amp, share, sustain


def _detrended(tau: FloatArray, y: FloatArray) -> FloatArray:
    """``y`` minus its least-squares line in ``tau`` (closed form: a Monte Carlo calls this per rest window)."""
    tc = tau - tau.mean()
    slope = float(np.dot(tc, y - y.mean()) / np.dot(tc, tc))
    return (y - y.mean()) - slope * tc


@functools.lru_cache(maxsize=16)
def _hann(n: int) -> FloatArray:
    return np.hanning(n)


def _sine_fit(s: FloatArray, c: FloatArray, d: FloatArray) -> tuple[float, float]:
    """Least-squares (a, b) of d ≈ a·s + b·c, in closed form on the 2×2 normal equations.

    A column with less than :data:`LSTSQ_RCOND` of the other's norm is dropped instead of
    fitted to rounding noise (at the Nyquist frequency the sine column vanishes), as a
    truncated SVD with that rcond would; sine and cosine of one frequency over several
    periods are nearly orthogonal, so the normal equations lose no accuracy here.
    """
    ss, cc, sc = float(np.dot(s, s)), float(np.dot(c, c)), float(np.dot(s, c))
    sd, cd = float(np.dot(s, d)), float(np.dot(c, d))
    big = max(ss, cc)
    if big == 0.0:
        return 0.0, 0.0
    if ss < (LSTSQ_RCOND**2) * big:
        return 0.0, cd / cc
    if cc < (LSTSQ_RCOND**2) * big:
        return sd / ss, 0.0
    det = ss * cc - sc * sc
    return (sd * cc - cd * sc) / det, (cd * ss - sd * sc) / det


@dataclasses.dataclass(frozen=True)
class _Hit:
    """A rest window whose settled part oscillates: the signal that does and both signals' oscillations."""

    signal: str
    t0: float
    t1: float
    osc: dict[str, _Osc | None]

    @property
    def amp(self) -> float:
        found = self.osc[self.signal]
        return found[1] if found is not None else NAN


def _limit_cycle(r: Result, ctx: RunContext) -> list[Diagnostic]:
    # open loop: an oscillation is the input's own (a chirp), not a limit cycle of a loop
    if not ctx.closed_loop or not all(n in r for n in ("x", "x_ref", "v_ref", "a_ref")):
        return []
    dt = sample_step(r.t)
    signals = {"e1": np.asarray(r["x"] - r["x_ref"], dtype=float)}
    if "u" in r:
        signals["u"] = np.asarray(r["u"], dtype=float)
    thresholds = {"e1": LC_E1_AMPLITUDE, "u": LC_U_FRACTION * ctx.limits.u_max}
    hits: list[_Hit] = []
    windows = rest_windows(r)
    for w in windows:
        i0, i1 = settled_span(w)
        # cheap screen first: a fitted sinusoid's amplitude is at most √2 × the segment's standard deviation
        # (de-trending and projecting only remove variance), so a window where no signal's spread can reach
        # its threshold needs no spectrum (the common case: it saves ~5 ms per run in a Monte Carlo)
        if not any(np.sqrt(2.0) * float(np.std(y[i0:i1])) >= thresholds[name] for name, y in signals.items()
                   if i1 - i0 >= LC_MIN_SAMPLES and np.all(np.isfinite(y[i0:i1]))):
            continue
        osc = {name: _oscillation(y[i0:i1], dt) for name, y in signals.items()}
        for name, o in osc.items():
            if o is not None and o[1] >= thresholds[name] and o[2] >= LC_MIN_SHARE and o[3] >= LC_SUSTAIN_RATIO:
                hits.append(_Hit(name, float(r.t[i0]), float(r.t[i1 - 1]), osc))
    if not hits:
        return []
    primary = "e1" if any(h.signal == "e1" for h in hits) else "u"
    mine = [h for h in hits if h.signal == primary]
    hit = max(mine, key=lambda h: h.amp)
    found = hit.osc[primary]
    assert found is not None
    freq, amp = found[0], found[1]

    def size(name: str, a: float) -> str:
        return length(a) if name == "e1" else f"{a:.3g} V"

    details: list[tuple[str, float]] = [("freq", freq), (f"{primary}_amplitude", amp)]
    also = ""
    other = "u" if primary == "e1" else "e1"
    o_other = hit.osc.get(other)
    if o_other is not None:
        details.append((f"{other}_amplitude", o_other[1]))
        also = f" ({other} {size(other, o_other[1])} at {o_other[0]:.3g} Hz)"
    n_hit = len({h.t0 for h in hits})
    msg = (f"sustained oscillation at rest (limit cycle) in [{hit.t0:.4g}, {hit.t1:.4g}] s: {primary} amplitude "
           f"{size(primary, amp)} at {freq:.3g} Hz{also}; {n_hit} of {len(windows)} rest window(s) oscillate")
    return [Diagnostic("limit_cycle", WARNING, msg, hit.t0, amp, "m" if primary == "e1" else "V", tuple(details))]


_CHECKS = (
    _reference_start,
    _reference_stroke,
    _end_stop,
    _saturation,
    _valve_travel,
    _valve_rate,
    _outside_layer,
    _limit_cycle,
)


def diagnose(r: Result, ctx: RunContext) -> list[Diagnostic]:
    """What happened to a run, in the order of :data:`CODES` (empty for a clean run).

    Parameters
    ----------
    r:
        The run's signals (checks whose signals are missing are skipped, so results of
        other plants or controllers are diagnosed as far as they go).
    ctx:
        Limits [SI], boundary layer φ [m/s²], initial position x0 [m] of the run.

    Returns
    -------
    list of Diagnostic
        At most one per code: ``reference_start``, ``reference_stroke``, ``end_stop``,
        ``saturation``, ``valve_travel``, ``valve_rate``, ``outside_layer``, ``limit_cycle``.
    """
    if r.t.size == 0:
        return []
    out: list[Diagnostic] = []
    for check in _CHECKS:
        out.extend(check(r, ctx))
    return out
