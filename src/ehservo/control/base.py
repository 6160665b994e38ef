"""What a control law is, and what it sees.

A control law is one class (a :class:`Law` subclass) in one module, registered by name in
:data:`LAWS`, or named by import path (``"mypkg.laws:SuperTwisting"``) from outside the
package. It owns

- its configuration: a frozen :func:`~ehservo.config.param` dataclass ``Config``, read
  from its own table ``[controller.<name>]`` (keys of different laws never collide);
- ``compile(config, ctx) -> params``: its own NamedTuple of numbers (and arrays) for the
  compiled step, computed from the design model in ``ctx`` — a law never reads the
  simulated plant;
- its state size ``n_state`` (a float array it alone reads and writes, zero at reset
  unless ``initial_state`` says otherwise) and its logged ``signals`` (name, unit);
- a compiled ``step(params, state, m, sig) -> u`` [V]: ``m`` is the :class:`Meas` of this
  sample (what the sensor stage measured and the errors against the reference), ``sig``
  the array its signals are written into.

A controller is a *composite*: a tuple of laws whose outputs add (the paper's eq. 21,
u = u_eq + u_sw + u_fb, is ``("smc", "fuzzy-pi")``). No law knows another; anything a
law needs from the loop (e1, e2, the previous command) comes from :class:`Meas`.

Timing of one sample k (t_k = k·Ts): the sensor stage measures (the rig's chain,
``[sensing]``, then the estimator), each law steps in order, the sum is saturated,
converted by the DAC and held (zero-order hold) from t_k — or from t_{k+1} with the
sensing profile's one sample of computation delay.
"""

from __future__ import annotations

import collections
import dataclasses
import keyword
import math
from collections.abc import Sequence
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ehservo.config.fields import Signal
from ehservo.config.registry import Registry
from ehservo.plant.design import DesignModel

#: Control laws by name (``controller.laws``); a plugin adds one with ``@LAWS.register("name")``.
LAWS: Registry[type[Law]] = Registry(
    "control law",
    builtin_modules=(
        "ehservo.control.smc",
        "ehservo.control.fuzzy_pi",
        "ehservo.control.pid",
        "ehservo.control.open_loop",
        "ehservo.control.super_twisting",
        "ehservo.control.smc_variable_layer",
        "ehservo.control.smc_integral",
        "ehservo.control.smc_fuzzy_pd",
        "ehservo.control.smc_fuzzy_tuning",
        "ehservo.control.arc",
        "ehservo.control.adrc",
    ),
)


def signal_slots(signals: Sequence[Signal], name: str = "Slots") -> Any:
    """The index of each declared signal by name: ``SIG = signal_slots(SIGNALS)``, then ``sig[SIG.u_eq] = u``.

    A law declares its ``signals`` once (``signals = SIGNALS``) and its compiled ``step``
    writes through these indices, so declaration and write cannot drift: a renamed or
    reordered signal moves its index with it, and a name that is not declared is an
    AttributeError when numba compiles the step. The result is a NamedTuple of ints, which
    numba freezes as compile-time constants (the stores are exactly ``sig[0] = ...``).
    """
    names = [s.name for s in signals]
    for n in names:
        if not n.isidentifier() or keyword.iskeyword(n) or n.startswith("_"):
            raise ValueError(f"signal name {n!r} cannot be a slot: it must be an identifier that is not a Python "
                             f"keyword and does not start with '_'")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"signal names {dup} are declared twice")
    cls = collections.namedtuple(name, names)  # type: ignore[misc]
    return cls(*range(len(names)))


class Meas(NamedTuple):
    """What every law sees at sample k (SI units; errors are measurement − reference).

    ``x``, ``v``, ``a``, ``p_L`` are the controller's estimate of the position, velocity,
    acceleration and load pressure (from the configured estimator, on the measured channels
    of the sensing profile; :mod:`ehservo.estimators`), ``e1..e3`` the errors of the estimate
    against the reference, ``x_d..j_d`` the reference and its derivatives up to the third,
    ``u_prev`` the controller's total command of the previous sample (0 at k = 0), ``d`` the
    estimated lumped disturbance of model (5) [m/s³] (0 where the estimator has none),
    ``p_A``, ``p_B`` the chamber pressures [Pa] as the chain's two transducers measured them
    (no estimator in between; NaN unless ``sensing.pressure.mode = "chambers"``).
    A law reads only what it declares in ``Law.needs``. ``p_A``, ``p_B`` come last and
    default to NaN so that code building a Meas by position from Python keeps working
    (compiled code must pass every field: numba ignores NamedTuple defaults).
    """

    k: float
    t: float
    x: float
    v: float
    a: float
    p_L: float
    e1: float
    e2: float
    e3: float
    x_d: float
    v_d: float
    a_d: float
    j_d: float
    u_prev: float
    d: float
    p_A: float = math.nan
    p_B: float = math.nan


@dataclasses.dataclass(frozen=True)
class CompileContext:
    """What a law may use to compile its parameters.

    Attributes
    ----------
    design:
        The design model (5) the controller is designed on (never the simulated plant).
    Ts:
        Controller sample time [s].
    n_samples:
        Number of sample instants of the run (k = 0 .. n_samples − 1), for laws that
        tabulate something per sample (open-loop voltages).
    """

    design: DesignModel
    Ts: float
    n_samples: int

    @property
    def t_samples(self) -> np.ndarray:
        """Sample instants k·Ts [s] (from integer ticks)."""
        return np.arange(self.n_samples) * self.Ts


class Law:
    """Base class of control laws (class-level declarations only; never instantiated).

    Subclass, set ``name``, ``Config``, ``signals``, ``n_state``, define ``compile`` and a
    module-level compiled ``step`` assigned to the class, and register with
    ``@LAWS.register(name)`` (or name the class by import path in a scenario). See
    ``docs/architecture.md`` ("add a law").
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type]
    signals: ClassVar[tuple[Signal, ...]] = ()
    n_state: ClassVar[int] = 0
    #: compiled ``step(params, state, m: Meas, sig) -> float`` (the law's output [V])
    step: ClassVar[Any]
    #: what the law reads from Meas: estimated quantities (ehservo.estimators.base.QUANTITIES) and measured
    #: chamber pressures (PASS_THROUGH: "p_A", "p_B"); the controller refuses an estimator/sensing
    #: combination that does not provide them
    needs: ClassVar[frozenset[str]] = frozenset({"x", "v", "a", "p_L"})
    #: the estimator the law runs with when the scenario names none (None: the controller's default,
    #: "direct"); a law that needs an observer's output (ADRC: the disturbance) names its observer
    default_estimator: ClassVar[str | None] = None
    #: gains a tuner may vary by default: key -> (low, high, log scale?)
    tunable: ClassVar[dict[str, tuple[float, float, bool]]] = {}

    @classmethod
    def compile(cls, config: Any, ctx: CompileContext) -> tuple[Any, ...]:
        """The law's compiled parameters (a NamedTuple) for ``config`` on ``ctx``'s design."""
        raise NotImplementedError

    @classmethod
    def check(cls, config: Any, Ts: float, prefix: str) -> None:
        """Cross-checks that need the sample time (raise :class:`ConfigError` naming ``prefix.key``)."""

    @classmethod
    def needs_for(cls, config: Any) -> frozenset[str]:
        """What the law reads from Meas with this configuration (default: ``needs``)."""
        return cls.needs

    @classmethod
    def initial_state(cls, config: Any) -> np.ndarray:
        """The state at reset (default: zeros)."""
        return np.zeros(cls.n_state)

    @classmethod
    def boundary_layer(cls, config: Any) -> float | None:
        """Thickness φ [m/s²] of a boundary layer on S that this law keeps the state in, if any."""
        return None

    @classmethod
    def source_files(cls) -> tuple[str, ...]:
        """Files the compiled code of this law depends on (for the kernel cache key).

        Its transitive closure: the user's modules it reaches, whole, and the package
        functions it calls, per function (:func:`ehservo.cache.keys.dependency_files`).
        """
        from ehservo.cache.keys import dependency_files

        return dependency_files(cls)


def law_class(name: str, key: str) -> type[Law]:
    """The law registered as ``name``, or imported from ``"module:Class"``; ConfigError naming ``key``."""
    return LAWS.get_unit(name, key, Law, "law", "a control law (a subclass of ehservo.control.Law)")
