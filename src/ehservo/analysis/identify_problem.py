"""The least-squares problem of :mod:`ehservo.analysis.identify`: fitted parameters, replays, residuals."""

from __future__ import annotations

import dataclasses
import io
import math
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.analysis.identify_data import DEFAULT_NOISE, SIGNAL_UNITS, Experiment, unique_names
from ehservo.analysis.identify_params import ORDERED_PAIRS, FitParameter, fit_parameter  # noqa: F401 - re-exported
from ehservo.config.fields import closest
from ehservo.errors import ConfigError, EhservoError
from ehservo.plant.base import PLANTS, PlantModel, plant_model

#: integration steps of one replay of all experiments: every optimiser evaluation replays
#: them (and the sensitivities more), so more than this is hours of work (data in ms read
#: as seconds ran 120 s without a word; with --h 1e-8 it asked for 745 GiB)
MAX_REPLAY_STEPS = 20_000_000
#: residual of each sample of a failed evaluation (in noise units)
PENALTY = 1e3
#: the smallest step a replay is reduced to for parameters that need it [s] (below: refused, penalised)
MIN_REPLAY_STEP = 1e-7
#: default upper bound on the integration step of the replay [s]
DEFAULT_MAX_STEP = 1e-5
#: shifts of the initial position [m] and chamber pressures [Pa] for their (linearised) sensitivities
X0_STEP = 1e-5
P0_STEP = 1e4
#: default relative step of the finite differences (optimisation) and of the final central-difference Jacobian
DIFF_STEP = 1e-6
FINAL_DIFF_STEP = 1e-5




def _has_symbol(model: str, symbol: str) -> bool:
    try:
        return symbol in plant_model(model, "--model").Params.symbols()
    except EhservoError:  # a registered model that does not load: not a suggestion
        return False


def replay(sc: Any, Ts: float) -> Any:
    """:func:`ehservo.sim.engine.simulate`, with the step reduced where the parameters need it.

    Parameters the fit tries on its way (β_e ×15, k_v ×3) can make the replay's step
    unstable for the integrator (the orifice pressure mode). Refusing them left a plateau
    of penalty residuals the optimiser stopped on (zero gradient); the model is the same
    at a smaller step, so such a replay runs at 0.9 × the largest stable step (a divisor of
    the sample time) instead.
    """
    from ehservo.sim.engine import simulate
    from ehservo.sim.stability import max_stable_step

    try:
        return simulate(sc)
    except ConfigError as exc:
        if exc.key != "sim.h":
            raise
        h_ok, _ = max_stable_step(sc.plant_model, sc.plant.vector(), sc.sim.tableau)
        if not MIN_REPLAY_STEP <= 0.9 * h_ok < sc.sim.h:
            raise
        return simulate(sc.with_overrides({"sim.h": _step(Ts, 0.9 * h_ok)}))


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
        sensitivity ∂y/∂x0 (profiled in closed form). The sensitivity is taken at the
        current linearisation point, which :meth:`relinearise` moves to the estimate (the
        estimated shift absorbed into the initial state), so at the solution it is exact.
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
        self.parameters = [self._fit_parameter(s, fit) for s in fit]
        self.experiments = self._derived(unique_names(list(experiments)), noise or {})
        self.signals = self._signals(signals)
        self.offsets = tuple(offsets)
        self.estimate_x0 = estimate_x0
        self._sens: list[dict[str, dict[str, np.ndarray]]] = []
        # per experiment, the initial-state shifts absorbed so far (scenario key -> value) and their base values
        self._shift: list[dict[str, float]] = []
        self._initial: list[dict[str, float]] = []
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
        from ehservo.sim.stability import check_step, max_stable_step

        with _replay_files(self.experiments) as paths:
            self._replay = paths
            try:
                try:  # a step the integrator cannot take is the user's to fix (--h), not a penalty
                    self._scenarios = [Scenario.from_table(self._table(e, p), source="<identify>")
                                       for e, p in zip(self.experiments, paths)]
                    for sc in self._scenarios:  # at the start values; a replay reduces its step if it can
                        h_ok, _ = max_stable_step(sc.plant_model, sc.plant.vector(), sc.sim.tableau)
                        if 0.9 * h_ok < MIN_REPLAY_STEP:
                            check_step(sc.plant_model, sc.plant.vector(), sc.sim.h, sc.sim.tableau)
                except ConfigError as exc:
                    if exc.key != "sim.h":
                        raise
                    raise ConfigError("--h", f"at the start values of plant model {self.model_name!r}: "
                                      + exc.message.replace("sim.h <=", "--h <=")) from None
                self._initial = [{key: (sc.sim.x0 if key == "sim.x0" else float(sc.plant[key.split(".")[1]]))
                                  for _, key, _ in self._initial_state_nuisance(k)}
                                 for k, sc in enumerate(self._scenarios)]
                self.reset(self.theta0())
                yield self
            finally:
                self._scenarios = []
                self._replay = []
                self._sens = []
                self._shift = []

    def _fit_parameter(self, symbol: str, fit: Sequence[str]) -> FitParameter:
        """:func:`fit_parameter`, with an unknown symbol named against the model in use and ``--model``."""
        if symbol not in self.model.Params.symbols():
            others = [n for n in PLANTS.names() if n != self.model_name and _has_symbol(n, symbol)]
            hint = closest(symbol, self.model.Params.symbols())
            msg = f"plant model {self.model_name!r} (--model {self.model_name}) has no parameter {symbol!r}"
            if others:
                msg += f"; plant model {others[0]!r} has it: --model {others[0]}"
            if hint and not others:
                msg += f"; did you mean {hint!r}?"
            elif not others:
                msg += f"; its parameters: {', '.join(self.model.Params.symbols())}"
            raise ConfigError("--fit", msg)
        return fit_parameter(self.base, symbol, self.bounds.get(symbol), fit)

    # -- linearisation point of the initial-state shifts ------------------------------
    def reset(self, theta: np.ndarray) -> None:
        """No absorbed shifts; initial-state sensitivities at θ (the start of a fit)."""
        self._shift = [dict.fromkeys(init, 0.0) for init in self._initial]
        self._sens = self._sensitivities(theta)

    def restore(self, theta: np.ndarray, shift: Sequence[Mapping[str, float]]) -> None:
        """The linearisation point of an earlier fit: its absorbed shifts, sensitivities at θ."""
        self._shift = [dict(d) for d in shift]
        self._sens = self._sensitivities(theta)

    def relinearise(self, theta: np.ndarray) -> float:
        """Absorb the initial-state shifts estimated at θ into the initial states; sensitivities at θ.

        Returns the largest shift absorbed in units of its difference step (X0_STEP,
        P0_STEP): near 0 when the linearisation point already was the estimate.
        """
        results = self.simulate(self.values(theta))
        if any(r is None for r in results):
            return 0.0  # a failed replay at θ (a penalised point): nothing to linearise about; keep the point
        before = [dict(d) for d in self._shift]
        moved = 0.0
        for k, r in enumerate(results):
            _, nuisance = self._block(k, r)
            for name, key, step in self._initial_state_nuisance(k):
                shift = nuisance.get(name, 0.0)
                self._shift[k][key] += shift
                moved = max(moved, abs(shift) / step)
        try:
            self._sens = self._sensitivities(theta)
        except ConfigError:  # the shifted replay fails: keep the previous linearisation point
            self._shift = before
            return 0.0
        return moved

    def _state_overrides(self, k: int) -> dict[str, float]:
        return {key: self._initial[k][key] + v for key, v in self._shift[k].items() if v != 0.0} if self._shift else {}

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

        if not self._scenarios:
            raise RuntimeError("Problem.simulate needs an open session()")
        out: list[Any] = []
        overrides = {f"plant.{k}": v for k, v in values.items()}
        for k, sc in enumerate(self._scenarios):
            try:
                r = replay(sc.with_overrides({**overrides, **self._state_overrides(k)}), self.experiments[k].Ts)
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

    def _sensitivities(self, theta: np.ndarray) -> list[dict[str, dict[str, np.ndarray]]]:
        """Per experiment, ∂(fitted signal)/∂(initial-state shift) at θ and the absorbed shifts (forward
        differences)."""

        overrides = {f"plant.{k}": v for k, v in self.values(theta).items()}
        out = []
        for k, (e, sc) in enumerate(zip(self.experiments, self._scenarios)):
            base = sc.with_overrides({**overrides, **self._state_overrides(k)})
            sens: dict[str, dict[str, np.ndarray]] = {}
            r0 = replay(base, e.Ts)
            for name, key, step in self._initial_state_nuisance(k):
                section, sym = key.split(".")
                now = base.sim.x0 if section == "sim" else float(base.plant[sym])
                r1 = replay(base.with_overrides({key: now + step}), e.Ts)
                if r0.ok and not r1.ok:  # e.g. x0 + step beyond a stop: the backward difference
                    step = -step
                    r1 = replay(base.with_overrides({key: now + step}), e.Ts)
                if not (r0.ok and r1.ok):
                    raise ConfigError("--fit", f"experiment {e.name!r}: the replay of plant model {self.model_name!r} "
                                      "fails at the start values; check --model, the --set values and the data")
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
            absorbed = {name: self._shift[k].get(key, 0.0) for name, key, _ in self._initial_state_nuisance(k)}
            for s in sig:
                y = np.asarray(r[s], float).copy() if r is not None else np.full(e.n, np.nan)
                for name, sens in self._sens[k].items():
                    y += nuisance.get(name, 0.0) * sens[s]
                y += nuisance.get(f"offset_{s}", 0.0)
                sims[s] = y
            # the shift from the first sample: absorbed into the initial state plus what is left at θ
            total = {**nuisance, **{n: v + nuisance.get(n, 0.0) for n, v in absorbed.items()}}
            out.append(Trace(name=e.name, t=e.t, u=e.u, measured={s: e.measured[s] for s in sig}, simulated=sims,
                             nuisance=total, noise={s: self.noise[s] for s in sig}))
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
