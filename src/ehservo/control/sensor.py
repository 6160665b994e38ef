"""The sensor stage of a controller: the rig's measurement chain, then the configured estimator.

Runs once per sample before the laws: :func:`ehservo.sensing.chain.acquire` turns the
plant's outputs into what the rig's transducers deliver (``[sensing]``), the estimator
(``[controller.estimator]``, :mod:`ehservo.estimators`) turns that into the states the
laws use, and :func:`ehservo.estimators.base.make_meas` builds the
:class:`~ehservo.control.base.Meas` every law reads. The estimator is a unit chosen by
configuration, so the compiled call of its ``step`` is written by the kernel generator
(:mod:`ehservo.sim.kernel`); this module holds the stage's configuration and compiled
parameters.

Version 0.2 had one ``[controller.sensor]`` table mixing the rig (encoder count, noise)
and the estimation (acceleration from state, pressure or a differentiator); its keys now
live in ``[sensing]`` and ``[controller.estimator]`` (:data:`MOVED` names where).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from ehservo._jit import jit
from ehservo.config.fields import Signal, from_mapping, to_mapping
from ehservo.control.base import Meas, signal_slots
from ehservo.errors import ConfigError
from ehservo.estimators.base import (
    PASS_THROUGH,
    Channels,
    Estimate,
    Estimator,
    EstimatorContext,
    estimator_class,
    missing_text,
)
from ehservo.estimators.conformance import check_on_first_use
from ehservo.plant.design import DesignModel
from ehservo.sensing.chain import N_CHAIN_STATE, ChainParams, SensingConfig, compile_chain, initial_chain_state

TABLE = "estimator"
DEFAULT_ESTIMATOR = "direct"
#: the 0.2 keys of [controller.sensor] and where they went
MOVED = {
    "quantisation": "sensing.position.resolution",
    "noise_std": "sensing.position.noise_std",
    "seed": "sensing.seed",
    "acceleration": "controller.estimator.type ('state' is now 'direct', 'pressure' and 'differentiator' kept)",
    "omega_f": "controller.estimator.omega_f (with controller.estimator.type = 'differentiator')",
}


def moved_error(prefix: str, table: Any) -> ConfigError:
    """The one-line error for a 0.2 ``[controller.sensor]`` table."""
    keys = list(table) if isinstance(table, Mapping) else []
    where = "; ".join(f"{k} -> {MOVED[k]}" for k in keys if k in MOVED) or (
        "rig figures -> [sensing], acceleration source -> controller.estimator.type")
    return ConfigError(f"{prefix}.sensor", f"this table was split in ehservo 0.3 (docs/sensing.md): {where}")


@dataclasses.dataclass(frozen=True)
class EstimatorSpec:
    """The configured estimator: its class, the name it was given by, its configuration."""

    estimator: type[Estimator]
    ref: str
    config: Any

    @classmethod
    def from_config(cls, table: Any, prefix: str) -> EstimatorSpec:
        if not isinstance(table, Mapping):
            raise ConfigError(prefix, f"must be a table, got {table!r}")
        ref = table.get("type", DEFAULT_ESTIMATOR)
        if not isinstance(ref, str) or not ref:
            raise ConfigError(f"{prefix}.type", f"must be an estimator name or import path, got {ref!r}")
        est = estimator_class(ref, f"{prefix}.type")
        config: Any = from_mapping(est.Config, {k: v for k, v in table.items() if k != "type"}, prefix)
        return cls(est, ref, config)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.ref, **to_mapping(self.config)}

    @property
    def name(self) -> str:
        return self.estimator.name

    def signals(self) -> tuple[Signal, ...]:
        return (*MEAS_SIGNALS, *self.estimator.signals)

    def check(self, Ts: float, prefix: str) -> None:
        self.estimator.check(self.config, Ts, prefix)


#: signals every estimator logs (written by make_meas), before the estimator's own
MEAS_SIGNALS = (
    Signal("x_meas", "m", "measured position"),
    Signal("e1", "m", "position error x_hat - x_d"),
    Signal("e2", "m/s", "velocity error"),
    Signal("e3", "m/s^2", "acceleration error"),
)
MEAS_SIG = signal_slots(MEAS_SIGNALS)


@jit
def make_meas(c: Channels, e: Estimate, ref: np.ndarray, u_prev: float, sig: np.ndarray) -> Meas:
    """The :class:`~ehservo.control.base.Meas` of a sample: the estimate, its errors against ``ref``.

    Logs ``x_meas`` (the measured position), ``e1``, ``e2``, ``e3`` (estimate − reference).
    The measured chamber pressures ``c.p_A``, ``c.p_B`` [Pa] pass through unestimated.
    """
    e1 = e.x - ref[0]
    e2 = e.v - ref[1]
    e3 = e.a - ref[2]
    sig[MEAS_SIG.x_meas] = c.x
    sig[MEAS_SIG.e1] = e1
    sig[MEAS_SIG.e2] = e2
    sig[MEAS_SIG.e3] = e3
    return Meas(c.k, c.t, e.x, e.v, e.a, e.p_L, e1, e2, e3, ref[0], ref[1], ref[2], ref[3], u_prev, e.d,
                c.p_A, c.p_B)




class SensorParams(NamedTuple):
    """Compiled sensor stage: the chain and the estimator's own parameters."""

    chain: ChainParams
    est: Any


def check_needs(laws: Any, est: EstimatorSpec, sensing: SensingConfig, prefix: str = "controller") -> None:
    """Refuse laws that need a quantity the estimator does not provide with this sensing, naming the fix."""
    measured = sensing.measured
    lacking = est.estimator.needs - measured
    if lacking:
        raise ConfigError(
            f"{prefix}.{TABLE}.type",
            f"estimator {est.name!r} reads {missing_text(lacking)}, which sensing profile {sensing.profile!r} "
            f"does not measure; add the transducer in [sensing] or choose another estimator",
        )
    provided = est.estimator.provides(est.config, measured)
    for spec in laws:
        need = spec.law.needs_for(spec.config)
        unmeasured = (need & set(PASS_THROUGH)) - measured
        if unmeasured:  # read from the chain unestimated: only two chamber transducers give them
            raise ConfigError(
                "sensing.pressure.mode",
                f"law {spec.law.name!r} reads {missing_text(unmeasured)}, which sensing profile "
                f"{sensing.profile!r} (pressure mode {sensing.pressure.mode!r}) does not measure; "
                f'set sensing.pressure.mode = "chambers"',
            )
        missing = need - provided - set(PASS_THROUGH)
        if missing:
            raise ConfigError(
                f"{prefix}.{TABLE}.type",
                f"law {spec.law.name!r} needs {missing_text(missing)}, which estimator {est.name!r} does not "
                f"provide with sensing profile {sensing.profile!r} (measured: {', '.join(sorted(measured))}); "
                + fix_hint(missing, measured),
            )


def fix_hint(missing: frozenset[str], measured: frozenset[str]) -> str:
    if missing <= {"x", "v", "a"}:
        return "estimate them: controller.estimator.type = 'kalman', 'eso', 'levant' or 'differentiator'"
    if "d" in missing:
        return "use an observer that estimates the disturbance: controller.estimator.type = 'eso' or 'kalman'"
    return ("measure the load pressure (sensing.pressure.mode = 'load' or 'chambers') or estimate it: "
            "controller.estimator.type = 'kalman' or 'eso'")


def compile_stage(est: EstimatorSpec, sensing: SensingConfig, design: DesignModel, Ts: float, n_samples: int,
                  output_names: tuple[str, ...], P_s: float | None, alpha: float) -> tuple[SensorParams, np.ndarray]:
    """(compiled parameters, initial state) of the whole stage: chain state, then the estimator's."""
    chain = compile_chain(sensing, Ts, n_samples, output_names, P_s, alpha)
    ctx = EstimatorContext(design=design, Ts=Ts, sensing=sensing.summary(alpha))
    # a user's estimator is checked before its first run, as a user's law is (ControllerSpec.compile): a write
    # beyond its signals is silent in compiled code, and would land in the first law's
    check_on_first_use(est.estimator, est.config, ctx)
    params = SensorParams(chain=chain, est=est.estimator.compile(est.config, ctx))
    state = np.concatenate([initial_chain_state(), np.asarray(est.estimator.initial_state(est.config), float)])
    return params, state


__all__ = [
    "MEAS_SIGNALS",
    "N_CHAIN_STATE",
    "EstimatorSpec",
    "SensorParams",
    "check_needs",
    "compile_stage",
    "make_meas",
    "moved_error",
]
