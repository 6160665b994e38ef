"""What a plant model is: parameter groups, states, equations, outputs, modes and limits.

A plant model is one class (see :class:`PlantModel`), registered by name in
:data:`PLANTS` and selected by a scenario's ``[plant] model = "..."``. It owns

- its **parameter groups** (frozen :func:`~ehservo.config.param` dataclasses) combined in a
  :class:`ParameterSet` subclass; the compiled parameter vector (a NamedTuple the
  equations read by symbol, ``p.k_v``) is *generated* from the groups by
  :func:`make_vector`, never kept in sync by hand;
- its **states** (name, unit, typical scale) and named **outputs**; the first four outputs
  are always the measurements every controller may use, :data:`MEASURED`;
- its compiled equations ``derivatives(y, u, F_ext, p) -> dy`` and
  ``output(y, F_ext, p) -> outputs`` on state *tuples* (tuples stay in registers inside the
  compiled loop);
- the **modes** the step check uses, its **divergence limits** and its hard
  :class:`~ehservo.plant.parameters.OperatingLimits`, and the reduced **design model** (5)
  a controller is designed on.

The engine and the kernel generator only read these declarations: they never name a state.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ehservo.config.fields import Signal
from ehservo.config.registry import Registry
from ehservo.errors import ConfigError
from ehservo.plant.design import DesignModel
from ehservo.plant.parameters import MEASURED, OperatingLimits, ParameterSet, PlantVector, StateInfo, make_vector

# the declarations live in ehservo.plant.parameters (and Signal in ehservo.config.fields); they are
# re-exported here because every plant module and test names them from this module
__all__ = ["MEASURED", "PLANTS", "OperatingLimits", "ParameterSet", "PlantModel", "PlantVector", "Signal",
           "StateInfo", "make_vector", "plant_model"]

#: Plant models by name (``[plant] model``); a plugin adds one with ``@PLANTS.register("name")``.
PLANTS: Registry[type[PlantModel]] = Registry(
    "plant model", builtin_modules=("ehservo.plant.symmetric", "ehservo.plant.single_rod")
)


class PlantModel:
    """A plant model: declarations plus compiled equations (all class-level; never instantiated).

    Subclass, set the class attributes, define the compiled functions as module-level
    ``@jit`` functions and assign them to ``derivatives`` and ``output``, and register
    with ``@PLANTS.register("name")``. See ``docs/architecture.md`` ("add a plant model").
    """

    name: ClassVar[str] = ""
    Params: ClassVar[type[ParameterSet]]
    states: ClassVar[tuple[StateInfo, ...]] = ()
    outputs: ClassVar[tuple[Signal, ...]] = ()
    #: compiled ``derivatives(y: tuple, u: float, F_ext: float, p) -> tuple`` (dy/dt)
    derivatives: ClassVar[Any]
    #: compiled ``output(y: tuple, F_ext: float, p) -> tuple`` in the order of :attr:`outputs`
    output: ClassVar[Any]
    #: optional compiled ``project(y: tuple, p) -> tuple`` applied after every integration step, for
    #: states with hard bounds an ODE cannot express (e.g. a velocity at its rate limit); None = none
    project: ClassVar[Any] = None

    @classmethod
    def n_states(cls) -> int:
        return len(cls.states)

    @classmethod
    def state_names(cls) -> tuple[str, ...]:
        return tuple(s.name for s in cls.states)

    @classmethod
    def state_scales(cls) -> np.ndarray:
        return np.array([s.scale for s in cls.states])

    @classmethod
    def initial_state(cls, params: ParameterSet, x0: float) -> np.ndarray:
        """At rest at position ``x0`` [m]: every state 0 except the position (state ``x``)."""
        y = np.zeros(cls.n_states())
        y[cls.state_names().index("x")] = x0
        return y

    @classmethod
    def modes(cls, p: PlantVector) -> dict[str, np.ndarray]:
        """Estimated eigenvalues [1/s] of the fastest dynamics, by name (for the step check)."""
        raise NotImplementedError

    @classmethod
    def divergence_limits(cls, p: PlantVector) -> np.ndarray:
        """Per-state bounds beyond which the run has blown up (far outside any physical motion)."""
        raise NotImplementedError

    @classmethod
    def operating_limits(cls, params: ParameterSet) -> OperatingLimits:
        """The hard limits a diagnosis checks against (stops, saturation, spool)."""
        raise NotImplementedError

    @classmethod
    def design_model(cls, params: ParameterSet, uncertainty: float = 0.5) -> DesignModel:
        """The reduced model (5) of this plant with ``params``, which controllers are designed on."""
        raise NotImplementedError

    #: plant symbols through which :meth:`realise_factors` scales the model-(5) coefficients
    FACTOR_SYMBOLS: ClassVar[tuple[str, ...]] = ("k", "beta_e", "C_tp", "k_v")

    @classmethod
    def realise_factors(cls, params: ParameterSet, f_a1: float, f_a2: float, f_a3: float,
                        f_b: float) -> dict[str, float]:
        """Plant values whose design-model (5) coefficients are the factors × those of ``params``.

        The paper's uncertainty is stated on the coefficients a1, a2, a3, b of model (5); a
        Monte Carlo draws factors on them and needs a *plant* that has exactly those
        coefficients. How depends on how the model's parameters enter (5), so it belongs to the
        plant model. This default holds for a valve-controlled cylinder with a load spring,
        whose model (5) has a1 = a3·k/m, a2 = k/m + ω_h² with ω_h² ∝ β_e, a3 ∝ β_e·C_tp and
        b ∝ β_e·k_v (plant/design.py; the symmetric plant, and the single-rod plant's design
        model at mid-stroke): the mass is kept, k, β_e, C_tp and k_v change
        (:data:`FACTOR_SYMBOLS`). A plant model with other parameters overrides it.

        Returns
        -------
        dict
            Symbol → value: ``k`` [N/m], ``beta_e`` [Pa], ``C_tp`` [m³/(s·Pa)], ``k_v`` [m/V].

        Raises
        ------
        ConfigError
            If the model has no such parameters, or the factors are not realisable (β_e
            would not be positive).
        """
        missing = [s for s in cls.FACTOR_SYMBOLS if s not in set(params.symbols())]
        if missing:
            raise ConfigError(
                "plant.model",
                f"the coefficient mode realises its factors through {', '.join(cls.FACTOR_SYMBOLS)}; plant model "
                f"{cls.name or cls.__name__!r} has no {', '.join(missing)} (use --vary instead)",
            )
        d = cls.design_model(params)
        omega_h2 = d.omega_h**2
        if not f_a3 > 0:
            raise ConfigError("plant.C_tp", f"factor f_a3 must be > 0 to realise a1 through k, got {f_a3}")
        f_k = f_a1 / f_a3  # a1 = (k/m)·a3: the spring's share moves with a3
        f_beta = (d.a2 * f_a2 - (d.k / d.m) * f_k) / omega_h2  # a2 = ω_h² + k/m, ω_h² ∝ β_e
        if not f_beta > 0:
            raise ConfigError(
                "plant.beta_e",
                f"factors f_a2 = {f_a2:g}, f_a1/f_a3 = {f_k:g} are not realisable: the spring alone "
                f"exceeds a2 (beta_e factor {f_beta:g} <= 0)",
            )
        return {
            "k": params["k"] * f_k,
            "beta_e": params["beta_e"] * f_beta,
            "C_tp": params["C_tp"] * f_a3 / f_beta,  # a3 ∝ β_e·C_tp
            "k_v": params["k_v"] * f_b / f_beta,  # b ∝ β_e·k_v
        }

    @classmethod
    def source_files(cls) -> tuple[str, ...]:
        """Files the compiled code of this plant model depends on (for the kernel cache key).

        Its transitive closure: the user's modules it reaches, whole, and the package
        functions it calls, per function (:func:`ehservo.cache.keys.dependency_files`).
        """
        from ehservo.cache.keys import dependency_files

        return dependency_files(cls)


def plant_model(name: str, key: str = "plant.model") -> type[PlantModel]:
    """The registered plant model ``name`` (or ``"module:Class"``)."""
    model = PLANTS.get(name, key)
    if not (isinstance(model, type) and issubclass(model, PlantModel)):
        raise ConfigError(key, f"{name!r} is not a PlantModel subclass")
    return model
