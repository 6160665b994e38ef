"""Everything a user's component needs, from one public module: ``from ehservo.extend import ...``.

A control law, estimator, plant model, metric, reference, disturbance, integrator or
command lives in one user file outside the package and imports only from here (never a
private name such as ``ehservo._jit``). Recipes: ``docs/architecture.md``.

Make it known by name with the registry of its kind (``@LAWS.register("pd-ff")``) and load
the module as a plugin: ``ehservo --plugin mymod run ...``, the environment variable
``EHSERVO_PLUGINS=mymod`` (``os.pathsep``-separated), or an entry point in the group
``ehservo.plugins`` of an installed package. The CLI imports plugins before it resolves
any name, and so does every study worker (process pool and Dask). Without registering, the
import path ``"mymod:PD"`` works anywhere a name does.

What is here, by component kind (SI units throughout):

- every kind: :func:`param` / :func:`validate` (documented, range-checked config fields),
  :class:`Signal` (a logged quantity and its unit), :func:`jit` / :func:`jit_inline`
  (numba, cached under ehservo's cache root), :class:`Registry`, :func:`load_plugins`;
- control law: :class:`Law`, :data:`LAWS`, :data:`COMPOSITES` (named sums of laws,
  ``controller.type``), :class:`Meas` (what a law sees each sample),
  :class:`CompileContext`, :func:`signal_slots` (write signals by name: ``sig[SIG.u] = u``),
  :data:`C_TEMPLATES` (the file of a law's or estimator's C for ``ehservo export c``, by name),
  the design model (5): :class:`DesignModel`, :class:`DesignVector`, :func:`control_gain`,
  :func:`f_hat`; :func:`check_law` (the conformance check a new law gets on first use);
- estimator: :class:`Estimator`, :data:`ESTIMATORS`, :class:`Channels`, :class:`Estimate`,
  :class:`EstimatorContext`, :data:`PASS_THROUGH` (the measured chamber pressures a law may
  read unestimated); :func:`check_estimator` (the conformance check a new estimator gets on
  first use);
- plant model: :class:`PlantModel`, :data:`PLANTS`, :class:`ParameterSet`,
  :func:`make_vector`, :class:`StateInfo`, :data:`PlantVector`, :class:`OperatingLimits`,
  :data:`MEASURED`; :func:`check_plant`;
- reference / disturbance: the protocols :class:`Reference` and :class:`Disturbance`,
  :data:`REFERENCES`, :data:`DISTURBANCES` (a frozen dataclass of :func:`param` fields with
  ``evaluate(t)`` / ``force(t)`` and ``to_config()``);
- integrator: :class:`ButcherTableau`, :data:`INTEGRATORS` (``sim.method = "<name>"``);
- metric: :func:`metric` (``@metric("u_peak", "V", "largest |u|")``), :class:`RunContext`,
  :class:`Result`;
- command: :data:`COMMANDS` (an object with ``register(subparsers)`` whose parser sets
  ``func=run``, ``run(args) -> int``) and the exit codes :data:`codes`.
"""

from __future__ import annotations

from ehservo._jit import jit, jit_inline
from ehservo.analysis.conformance import ConformanceError, check_law, check_plant
from ehservo.analysis.context import RunContext
from ehservo.analysis.metrics import Metric, metric
from ehservo.cli import codes
from ehservo.config.fields import Signal, param, validate
from ehservo.config.registry import COMMANDS, PLUGIN_ENV, PLUGIN_GROUP, Registry, load_plugins
from ehservo.control.base import LAWS, CompileContext, Law, Meas, signal_slots
from ehservo.control.composite import COMPOSITES
from ehservo.errors import ConfigError
from ehservo.estimators.base import ESTIMATORS, PASS_THROUGH, Channels, Estimate, Estimator, EstimatorContext
from ehservo.estimators.conformance import check_estimator_protocol as check_estimator
from ehservo.export.c_units import C_TEMPLATES
from ehservo.inputs.disturbance import DISTURBANCES, Disturbance
from ehservo.inputs.reference import REFERENCES, Reference
from ehservo.plant.base import PLANTS, PlantModel
from ehservo.plant.design import DesignModel, DesignVector, control_gain, f_hat
from ehservo.plant.parameters import MEASURED, OperatingLimits, ParameterSet, PlantVector, StateInfo, make_vector
from ehservo.sim.integrators import INTEGRATORS, ButcherTableau
from ehservo.sim.result import Result

__all__ = [
    "COMMANDS",
    "COMPOSITES",
    "C_TEMPLATES",
    "DISTURBANCES",
    "ESTIMATORS",
    "INTEGRATORS",
    "LAWS",
    "MEASURED",
    "PASS_THROUGH",
    "PLANTS",
    "PLUGIN_ENV",
    "PLUGIN_GROUP",
    "REFERENCES",
    "ButcherTableau",
    "Channels",
    "CompileContext",
    "ConfigError",
    "ConformanceError",
    "DesignModel",
    "DesignVector",
    "Disturbance",
    "Estimate",
    "Estimator",
    "EstimatorContext",
    "Law",
    "Meas",
    "Metric",
    "OperatingLimits",
    "ParameterSet",
    "PlantModel",
    "PlantVector",
    "Reference",
    "Registry",
    "Result",
    "RunContext",
    "Signal",
    "StateInfo",
    "check_estimator",
    "check_law",
    "check_plant",
    "codes",
    "control_gain",
    "f_hat",
    "jit",
    "jit_inline",
    "load_plugins",
    "make_vector",
    "metric",
    "param",
    "signal_slots",
    "validate",
]
