"""A single-rod (differential) cylinder with two chamber pressures and a 4-way valve, per metering edge.

Registered as plant model ``"single-rod"``. The plant most industrial rigs have: a cylinder
whose rod-side (annulus) area A_B = α·A_A is smaller than its cap-side area A_A = ``A``,
two chambers with their own volumes (dead volume + stroke), a critically centred 4-way
valve whose four metering edges are orifices of their own (P→A and B→T open for x_v > 0,
P→B and A→T for x_v < 0; optional underlap and internal leakage), cross-port and external
leakage, and chamber pressures that stay physical: a cavitation limit keeps every absolute
pressure above ``p_vap`` and an optional check + relief valve in the supply line stops
flow from a chamber back into the pump. See ``docs/single-rod-and-identification.md``.

Equations (absolute pressures; Merritt 1967, Jelali & Kroll 2003 for the two-chamber
model, its orifice edges and the differential cylinder's natural frequency):

- spool: :func:`~ehservo.plant.valve.spool_derivatives` (eq. 1 of the paper);
- edge flow: Q = C_d·w·o·√(2·Δp/ρ) + C_vl·Δp with the edge opening o ≥ 0 and the
  regularised root :func:`~ehservo.plant.valve.signed_sqrt` (laminar below ``dp_lam``
  per edge);
- continuity: ṗ_A = β(p_A)/V_A(x)·(Q_A − A_A·v − C_i·(p_A − p_B) − C_eA·(p_A − p_atm)),
  ṗ_B = β(p_B)/V_B(x)·(Q_B + A_B·v + C_i·(p_A − p_B) − C_eB·(p_B − p_atm)),
  V_A = V_A0 + A_A·(x_stop + x), V_B = V_B0 + A_B·(x_stop − x) (x = 0 mid-stroke);
- force balance: :func:`~ehservo.plant.cylinder.acceleration` with the hydraulic force
  A_A·p_A − A_B·p_B − (A_A − A_B)·p_atm (the rod's outer end sees the ambient pressure),
  LuGre friction :func:`~ehservo.plant.friction.friction` and the end stops of
  :func:`~ehservo.plant.cylinder.end_stop_force` (called from ``acceleration``).

=====  ======  ======  ===========================================  =======
index  name    unit    meaning                                      scale
=====  ======  ======  ===========================================  =======
0      x       m       piston position (0 = mid-stroke, + extends)  0.1
1      v       m/s     piston velocity                              1
2      p_A     Pa      cap-side chamber pressure (absolute)         1e7
3      p_B     Pa      rod-side chamber pressure (absolute)         1e7
4      z       m       LuGre bristle deflection                     1e-4
5      x_v     m       spool position                               5e-4
6      v_v     m/s     spool velocity                               0.05
=====  ======  ======  ===========================================  =======

Outputs: x, v, a, p_L = p_A − α·p_B (the load pressure of an asymmetric cylinder: A_A·p_L
is the pressure force, up to the ambient term), then p_A, p_B and the friction force F_f.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ehservo._jit import jit, jit_inline
from ehservo.config.fields import param, validate
from ehservo.errors import ConfigError
from ehservo.plant.base import PLANTS, ParameterSet, PlantModel, PlantVector, Signal, StateInfo, make_vector
from ehservo.plant.cylinder import acceleration
from ehservo.plant.design import DesignModel
from ehservo.plant.friction import STATIC, FrictionParams, friction
from ehservo.plant.parameters import OperatingLimits
from ehservo.plant.valve import ValveParams, signed_sqrt, spool_derivatives, spool_opening, spool_project

MERRITT = "Merritt 1967, Hydraulic Control Systems"
JK = "Jelali & Kroll 2003, Hydraulic Servo-systems"
DOC = "docs/single-rod-and-identification.md"
EXAMPLE = "ehservo example rig (" + DOC + ")"

#: divergence: a state beyond this multiple of its physical range means the run blew up
DIVERGENCE_MULTIPLE = 100.0
#: through an end stop: more than this multiple of x_stop (the stops are stiff springs)
STOP_OVERTRAVEL = 2.0
#: the valve voltage for the no-load flow gain (flow per volt)
UNIT_VOLTAGE = 1.0  # V
#: a chamber volume never drops below this fraction of its dead volume (piston pressed into a stop)
MIN_VOLUME_FRACTION = 0.5
#: smooth cavitation: the bulk modulus at and below p_vap, as a fraction of beta_e (see bulk_modulus)
BETA_FLOOR_FRACTION = 1e-3
SQRT2 = math.sqrt(2.0)

RELIEF = ("none", "supply")
CAVITATION = ("smooth", "floor")
VALVE_DATA = ("datasheet", "geometry")
VOLUMES = ("stroke", "constant")
RELIEF_SUPPLY = RELIEF.index("supply")
CAV_SMOOTH = CAVITATION.index("smooth")
VOLUMES_CONSTANT = VOLUMES.index("constant")


@dataclasses.dataclass(frozen=True)
class SingleRodSupplyParams:
    """Supply, tank and ambient pressures (absolute), fluid, cavitation limit, supply relief valve."""

    P_s: float = param(1.01e7, unit="Pa", lo=0.0, lo_open=True, source=EXAMPLE + ": 100 bar gauge",
                       doc="supply pressure (absolute)")
    p_T: float = param(1.5e5, unit="Pa", lo=0.0, source=EXAMPLE + ": 0.5 bar return back-pressure",
                       doc="tank (return line) pressure (absolute)")
    p_atm: float = param(1.01325e5, unit="Pa", lo=0.0, source="standard atmosphere",
                         doc="ambient pressure on the rod's outer end and at the external leakage drains")
    rho: float = param(860.0, unit="kg/m^3", lo=0.0, lo_open=True, source="ISO VG 46 mineral oil at about 40 C",
                       doc="fluid mass density")
    p_vap: float = param(1e4, unit="Pa", lo=0.0,
                         source="ehservo: 0.1 bar abs (oil's vapour pressure is far lower, gas release starts higher)",
                         doc="cavitation pressure (absolute): no chamber pressure falls below it")
    cavitation: str = param("smooth", choices=CAVITATION, source=DOC,
                            doc="'smooth': the bulk modulus falls to 1e-3 beta_e over dp_cav above p_vap and the "
                                "pressure is held at p_vap; 'floor': only the hold (constant beta_e above p_vap)")
    dp_cav: float = param(1e6, unit="Pa", lo=0.0, lo_open=True, source=DOC + " (keeps RK4 stable at h = 1e-4 s)",
                          doc="width of the pressure band above p_vap in which the bulk modulus falls (smooth only)")
    relief: str = param("supply", choices=RELIEF, source=DOC,
                        doc="'supply': check valve and relief valve (at p_relief) in the pressure line, so a "
                            "chamber above P_s returns no flow to the pump below p_relief; 'none': ideal source")
    p_relief: float = param(1.15e7, unit="Pa", lo=0.0, lo_open=True, source=EXAMPLE + ": 15 % above P_s",
                            doc="supply relief valve setting (absolute; relief = 'supply' only)")

    def __post_init__(self) -> None:
        validate(self, "plant")
        if not self.p_T < self.P_s:
            raise ConfigError("plant.p_T", f"the tank pressure must be below P_s = {self.P_s:g} Pa, got {self.p_T:g}")
        if not self.p_vap <= self.p_T:
            raise ConfigError("plant.p_vap", f"the cavitation pressure must not exceed p_T = {self.p_T:g} Pa, "
                              f"got {self.p_vap:g}")
        if self.relief == "supply" and self.p_relief < self.P_s:
            raise ConfigError("plant.p_relief", f"the relief setting must be >= P_s = {self.P_s:g} Pa, got "
                              f"{self.p_relief:g} (or set plant.relief = 'none')")


@dataclasses.dataclass(frozen=True)
class ValveDataParams:
    """How the valve's flow and bandwidth are given (data sheet or geometry), underlap, internal leakage."""

    valve_data: str = param("datasheet", choices=VALVE_DATA, source=DOC,
                            doc="'datasheet': the flow from Q_N at dp_N per edge and omega_v = 2*pi*f_90 "
                                "(w and omega_v are then derived); 'geometry': from C_d, w and omega_v")
    Q_N: float = param(3.3333e-4, unit="m^3/s", lo=0.0, lo_open=True,
                       source=EXAMPLE + ": 20 l/min, a catalogue size of servo valves",
                       doc="rated flow per metering edge at full opening xv_max and dp_N (datasheet only)")
    dp_N: float = param(35e5, unit="Pa", lo=0.0, lo_open=True, source="usual rating: 35 bar per edge (70 bar valve)",
                        doc="pressure drop per edge at which Q_N is rated (datasheet only)")
    f_90: float = param(250.0, unit="Hz", lo=0.0, lo_open=True,
                        source=EXAMPLE + " (fast: the paper's SMC needs omega_v >~ 2*pi*232; design-notes.md §1.3)",
                        doc="frequency of -90 deg phase of the spool response; omega_v = 2*pi*f_90 for the "
                            "second-order spool (datasheet only)")
    x_ul: float = param(0.0, unit="m", lo=-1e-3, hi=1e-3, source=JK + " (critically centred: 0)",
                        doc="spool underlap per edge (> 0 underlap, < 0 overlap: dead band)")
    C_vl: float = param(3.3e-13, unit="m^3/(s*Pa)", lo=0.0,
                        source=EXAMPLE + ": 0.2 l/min internal leakage at P_s (C_vl = Q_leak/P_s)",
                        doc="laminar leakage of each metering edge (total null leakage = C_vl*(P_s - p_T))")

    def __post_init__(self) -> None:
        validate(self, "plant")


@dataclasses.dataclass(frozen=True)
class SingleRodCylinderParams:
    """Single-rod cylinder, chamber volumes, leakage, load and end stops."""

    A: float = param(8.0425e-4, unit="m^2", lo=0.0, lo_open=True, source=EXAMPLE + ": 32 mm bore",
                     doc="cap-side (piston) area A_A")
    alpha: float = param(0.609375, unit="-", lo=0.0, hi=1.0, lo_open=True,
                         source=EXAMPLE + ": 20 mm rod, 1 - (20/32)^2", doc="area ratio A_B/A_A")
    x_stop: float = param(0.1, unit="m", lo=0.0, lo_open=True, source=EXAMPLE + ": 200 mm stroke, x = 0 mid-stroke",
                          doc="end stops at x = +-x_stop")
    V_A0: float = param(5e-5, unit="m^3", lo=0.0, lo_open=True, source=EXAMPLE + " (valve manifold on the cylinder)",
                        doc="dead volume of chamber A (at x = -x_stop), lines included")
    V_B0: float = param(5e-5, unit="m^3", lo=0.0, lo_open=True, source=EXAMPLE,
                        doc="dead volume of chamber B (at x = +x_stop), lines included")
    volumes: str = param("stroke", choices=VOLUMES, source=DOC,
                         doc="'stroke': V_A, V_B change with x; 'constant': frozen at mid-stroke (the symmetric "
                             "plant's convention)")
    beta_e: float = param(1e9, unit="Pa", lo=0.0, lo_open=True, source=MERRITT + " (oil, hoses, air)",
                          doc="effective bulk modulus (above the cavitation band)")
    C_i: float = param(1e-13, unit="m^3/(s*Pa)", lo=0.0, source=EXAMPLE, doc="cross-port (piston seal) leakage")
    C_eA: float = param(0.0, unit="m^3/(s*Pa)", lo=0.0, source=EXAMPLE, doc="external leakage of chamber A to p_atm")
    C_eB: float = param(0.0, unit="m^3/(s*Pa)", lo=0.0, source=EXAMPLE,
                        doc="external leakage of chamber B (rod seal) to p_atm")
    m: float = param(24.0, unit="kg", lo=0.0, lo_open=True, source="paper Table 1", doc="moving mass")
    k: float = param(16010.0, unit="N/m", lo=0.0, source="paper Table 1", doc="load spring constant")
    k_stop: float = param(1e8, unit="N/m", lo=0.0, source="docs/design-notes.md §1 (stiff contact)",
                          doc="end-stop contact stiffness")
    c_stop: float = param(7e4, unit="N*s/m", lo=0.0, source="docs/design-notes.md §1",
                          doc="end-stop contact damping")
    x_design: float = param(0.0, unit="m", source=DOC,
                            doc="position at which the design model (5) is linearised (chamber volumes)")

    def __post_init__(self) -> None:
        validate(self, "plant")
        if abs(self.x_design) > self.x_stop:
            raise ConfigError("plant.x_design",
                              f"must lie within the stroke +-{self.x_stop:g} m, got {self.x_design:g}")


@dataclasses.dataclass(frozen=True)
class InitialPressureParams:
    """Chamber pressures at t = 0 (0 = from the force balance at rest, see ``SingleRod.initial_state``)."""

    p_A0: float = param(0.0, unit="Pa", lo=0.0, source=DOC, doc="initial p_A (absolute); 0 = automatic")
    p_B0: float = param(0.0, unit="Pa", lo=0.0, source=DOC,
                        doc="initial p_B (absolute); 0 = automatic (from the force balance if p_A0 is given)")

    def __post_init__(self) -> None:
        validate(self, "plant")


GROUPS = {
    "supply": SingleRodSupplyParams,
    "valve": ValveParams,
    "valve_data": ValveDataParams,
    "cylinder": SingleRodCylinderParams,
    "initial": InitialPressureParams,
    "friction": FrictionParams,
}
SingleRodVector = make_vector("SingleRodVector", GROUPS, __name__)
#: parameters a data-sheet valve derives (w, omega_v) or makes irrelevant (C_d, rho: the edge flow is then
#: Q_N·(o/xv_max)·√(Δp/dp_N)); they are ignored as given when valve_data = "datasheet"
DERIVED_FROM_DATASHEET = ("w", "omega_v", "C_d", "rho")
#: parameters only a data-sheet valve uses
DATASHEET_ONLY = ("Q_N", "dp_N", "f_90")


class SingleRodParams(ParameterSet):
    """Parameters of the single-rod plant (see the groups; defaults: ``data/single_rod_example.toml``)."""

    GROUPS = GROUPS
    Vector = SingleRodVector
    DEFAULT_FILE = "single_rod_example.toml"
    __slots__ = ()

    def effective_valve(self) -> tuple[float, float]:
        """(w [m], omega_v [rad/s]) the equations use: from the data sheet or as given.

        Data sheet: the edge flow Q = C_d·w·o·√(2Δp/ρ) equals Q_N at o = xv_max and Δp = dp_N,
        so w = Q_N/(C_d·xv_max·√(2·dp_N/ρ)); the second-order spool has its −90° phase at
        ω = ω_v whatever ξ_v, so ω_v = 2π·f_90.
        """
        if self["valve_data"] == "datasheet":
            w = self["Q_N"] / (self["C_d"] * self["xv_max"] * math.sqrt(2.0 * self["dp_N"] / self["rho"]))
            return w, 2.0 * math.pi * self["f_90"]
        return self["w"], self["omega_v"]

    def vector(self) -> Any:
        """The compiled parameters, with w and omega_v from the data sheet when valve_data = 'datasheet'."""
        v = super().vector()
        w, omega_v = self.effective_valve()
        return v._replace(w=w, omega_v=omega_v)

    def unused(self) -> tuple[str, ...]:
        """Symbols that have no effect with this set's choices (for identification: not fittable)."""
        out: list[str] = []
        out += DERIVED_FROM_DATASHEET if self["valve_data"] == "datasheet" else DATASHEET_ONLY
        if self["relief"] == "none":
            out.append("p_relief")
        if self["cavitation"] == "floor":
            out.append("dp_cav")
        if self["friction_model"] == "lugre":
            out.append("v_eps")
        else:
            out += ["sigma_0", "sigma_1"]
        return tuple(out)


# --------------------------------------------------------------------------------------
# equations (compiled; tuples in, tuples out)
#
# chamber_flows and chamber_rates are compiled functions of their own rather than inlined
# into every Runge-Kutta stage: inlined, the four edges made the generated kernel take 17 s
# to compile and 33 ms per 1 s replay at h = 1e-5 s; called, 6 s and 17 ms (measured).
# --------------------------------------------------------------------------------------
@jit_inline
def bulk_modulus(pc: float, p: PlantVector) -> float:
    """Effective bulk modulus [Pa] of a chamber at absolute pressure ``pc``.

    ``cavitation = "smooth"``: β = β_e·(r0 + (1 − r0)·ξ·(2 − ξ)) for ξ = (pc − p_vap)/dp_cav in
    [0, 1], β_e above, r0·β_e below (r0 = 1e-3). The fall is C¹ at ξ = 1; as the pressure
    approaches p_vap, a given outflow lowers it ever more slowly, and it takes the volume
    (V·dp_cav/(2β_e))·ln(2/r0) of inflow to bring a cavitated chamber back above the band
    (the "void" that must be refilled). The ramp is the numerical choice, not a gas-release
    law: a fluid with 1 % entrained air is far softer at 5 bar (about 0.2 GPa), so it
    errs on the stiff side. ``"floor"``: β_e everywhere (the hold at p_vap is in
    :func:`project`).
    """
    if p.cavitation == CAV_SMOOTH:
        xi = (pc - p.p_vap) / p.dp_cav
        if xi >= 1.0:
            return p.beta_e
        if xi <= 0.0:
            return p.beta_e * BETA_FLOOR_FRACTION
        return p.beta_e * (BETA_FLOOR_FRACTION + (1.0 - BETA_FLOOR_FRACTION) * xi * (2.0 - xi))
    return p.beta_e


@jit_inline
def supply_drop(pc: float, p: PlantVector) -> float:
    """Pressure drop [Pa] across a P→chamber edge for chamber pressure ``pc``.

    ``relief = "none"``: P_s − pc (an ideal source that also takes flow back). ``"supply"``:
    a check valve in the pressure line blocks flow back to the pump, and the relief valve
    holds the (volume-less) line at p_relief while the chamber pushes flow back: the drop
    is P_s − pc below P_s, 0 between P_s and p_relief, p_relief − pc above.
    """
    d = p.P_s - pc
    if p.relief == RELIEF_SUPPLY and d < 0.0:
        return min(p.p_relief - pc, 0.0)
    return d


@jit_inline
def edge_flow(opening: float, dp: float, p: PlantVector) -> float:
    """Flow [m³/s] through one metering edge: C_d·w·o·√(2Δp/ρ) (regularised root) + C_vl·Δp."""
    return p.C_d * p.w * opening * SQRT2 * signed_sqrt(dp, p.dp_lam) / math.sqrt(p.rho) + p.C_vl * dp


@jit  # not inlined, nor chamber_rates: see the note at the top of this section
def chamber_flows(x_v: float, p_A: float, p_B: float, p: PlantVector) -> tuple[float, float]:
    """Valve flows into chambers A and B [m³/s] (P→A − A→T, P→B − B→T).

    Edge openings from the travel-limited spool position (:func:`spool_opening`) and the
    underlap x_ul: P→A and B→T open by x_ul + x_v, P→B and A→T by x_ul − x_v, never below 0.
    """
    xo = spool_opening(x_v, p)
    o_pos = max(p.x_ul + xo, 0.0)  # P->A and B->T
    o_neg = max(p.x_ul - xo, 0.0)  # P->B and A->T
    q_a = edge_flow(o_pos, supply_drop(p_A, p), p) - edge_flow(o_neg, p_A - p.p_T, p)
    q_b = edge_flow(o_neg, supply_drop(p_B, p), p) - edge_flow(o_pos, p_B - p.p_T, p)
    return q_a, q_b


@jit_inline
def chamber_volumes(x: float, p: PlantVector) -> tuple[float, float]:
    """(V_A, V_B) [m³]: dead volume + swept volume at x (at mid-stroke for volumes = 'constant')."""
    xs = 0.0 if p.volumes == VOLUMES_CONSTANT else x
    v_a = p.V_A0 + p.A * (p.x_stop + xs)
    v_b = p.V_B0 + p.alpha * p.A * (p.x_stop - xs)
    return max(v_a, MIN_VOLUME_FRACTION * p.V_A0), max(v_b, MIN_VOLUME_FRACTION * p.V_B0)


@jit
def chamber_rates(x: float, v: float, p_A: float, p_B: float, q_a: float, q_b: float,
                  p: PlantVector) -> tuple[float, float]:
    """(ṗ_A, ṗ_B) [Pa/s] from continuity of each chamber (valve flows q_a, q_b into A and B)."""
    v_a, v_b = chamber_volumes(x, p)
    q_i = p.C_i * (p_A - p_B)
    dpa = bulk_modulus(p_A, p) / v_a * (q_a - p.A * v - q_i - p.C_eA * (p_A - p.p_atm))
    dpb = bulk_modulus(p_B, p) / v_b * (q_b + p.alpha * p.A * v + q_i - p.C_eB * (p_B - p.p_atm))
    return dpa, dpb


@jit_inline
def force_pressure(p_A: float, p_B: float, p: PlantVector) -> float:
    """Pressure [Pa] whose product with A_A is the hydraulic force: p_A − α·p_B − (1 − α)·p_atm."""
    return p_A - p.alpha * p_B - (1.0 - p.alpha) * p.p_atm


@jit_inline
def derivatives(y: tuple, u: float, F_ext: float, p: PlantVector) -> tuple:
    """dy/dt of the single-rod plant for the state 7-tuple (x, v, p_A, p_B, z, x_v, v_v)."""
    x, v, p_A, p_B, z, x_v, v_v = y
    F_f, dz = friction(v, z, p)
    dxv, dvv = spool_derivatives(x_v, v_v, u, p)
    q_a, q_b = chamber_flows(x_v, p_A, p_B, p)
    dpa, dpb = chamber_rates(x, v, p_A, p_B, q_a, q_b, p)
    return (v, acceleration(x, v, force_pressure(p_A, p_B, p), F_f, F_ext, p), dpa, dpb, dz, dxv, dvv)


@jit_inline
def output(y: tuple, F_ext: float, p: PlantVector) -> tuple:
    """(x, v, a, p_L = p_A − α·p_B, p_A, p_B, F_f) at state ``y``."""
    x, v, p_A, p_B, z, _x_v, _v_v = y
    F_f, _ = friction(v, z, p)
    a = acceleration(x, v, force_pressure(p_A, p_B, p), F_f, F_ext, p)
    return (x, v, a, p_A - p.alpha * p_B, p_A, p_B, F_f)


@jit_inline
def project(y: tuple, p: PlantVector) -> tuple:
    """Hard bounds after each step: chamber pressures >= p_vap, the spool within its rate limit and travel stop.

    The pressure hold is what makes a cavitating chamber physical at any step: the ODE
    (with the smooth bulk modulus) only approaches p_vap, but one explicit step may cross
    it. Volume that leaves a chamber held at p_vap is not tracked (the void it would form
    refills instantly when flow returns, except for the smooth band's own compliance).
    The spool: velocity clipped to the rate limit, position to the hard stop ±xv_max of
    eq. (1) with an outward velocity there removed, so no state winds up beyond the
    travel (``valve.spool_project``).
    """
    x, v, p_A, p_B, z, x_v, v_v = y
    xs, vs = spool_project(x_v, v_v, p)
    return (x, v, max(p_A, p.p_vap), max(p_B, p.p_vap), z, xs, vs)


# --------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------
@PLANTS.register("single-rod")
class SingleRod(PlantModel):
    """Single-rod (differential) cylinder, 4-way valve per edge, cavitation limit, LuGre friction, end stops."""

    name = "single-rod"
    Params = SingleRodParams
    states = (
        StateInfo("x", "m", 0.1, "piston position (0 = mid-stroke)"),
        StateInfo("v", "m/s", 1.0, "piston velocity"),
        StateInfo("p_A", "Pa", 1e7, "cap-side chamber pressure (absolute)"),
        StateInfo("p_B", "Pa", 1e7, "rod-side chamber pressure (absolute)"),
        StateInfo("z", "m", 1e-4, "LuGre bristle deflection"),
        StateInfo("x_v", "m", 5e-4, "spool position"),
        StateInfo("v_v", "m/s", 0.05, "spool velocity"),
    )
    outputs = (
        Signal("x", "m", "piston position"),
        Signal("v", "m/s", "piston velocity"),
        Signal("a", "m/s^2", "piston acceleration"),
        Signal("p_L", "Pa", "load pressure p_A - alpha*p_B"),
        Signal("p_A", "Pa", "cap-side chamber pressure (absolute)"),
        Signal("p_B", "Pa", "rod-side chamber pressure (absolute)"),
        Signal("F_f", "N", "friction force"),
    )
    derivatives = derivatives
    output = output
    project = project

    @classmethod
    def initial_state(cls, params: ParameterSet, x0: float) -> np.ndarray:
        """At rest at ``x0`` with chamber pressures from ``p_A0``/``p_B0`` or, when 0, automatic.

        Automatic: the force balance at rest without external force, A_A·(p_A − α·p_B −
        (1 − α)·p_atm) = k·x0, together with p_A + p_B = P_s + p_T (each chamber as far from
        its supply edge as the other from its tank edge, so with α = 1 both sit at
        (P_s + p_T)/2 and P_L = 0, as in the symmetric plant); clipped to [p_T, P_s]. With
        only p_A0 given, p_B follows from the force balance.
        """
        y = np.zeros(cls.n_states())
        p_a, p_b = rest_pressures(params, x0)
        y[0], y[2], y[3] = x0, p_a, p_b
        return y

    @classmethod
    def modes(cls, p: Any) -> dict[str, np.ndarray]:
        """Estimated eigenvalues [1/s] of the fastest dynamics, each at its worst case.

        Orifice pressure: the steepest edge (fully open, laminar region) on the smallest
        chamber; hydraulic: the design model (5) at the stroke position of the highest ω_h;
        cavitation (smooth only): the fall of the bulk modulus at p_vap in the smallest
        chamber emptied by the piston at its largest no-load speed, −2·β_e·Q_max/(V_min·dp_cav).
        """
        modes: dict[str, np.ndarray] = {
            "valve": np.roots([1.0, 2 * p.xi_v * p.omega_v, p.omega_v**2]),
            "end stop": np.roots([p.m, p.c_stop, p.k_stop]),
        }
        v_min = min(_volumes_at(p, x) for x in (-p.x_stop, p.x_stop, 0.0))
        o_max = p.xv_max + 2.0 * max(p.x_ul, 0.0)
        kf = p.C_d * p.w * SQRT2 / math.sqrt(p.rho)
        slope = kf * o_max / math.sqrt(p.dp_lam) + 2.0 * p.C_vl + 2.0 * p.C_i + max(p.C_eA, p.C_eB)
        modes["orifice pressure"] = np.array([-p.beta_e / v_min * slope])
        hydraulic = [_design_model(p, x, 0.5).poles() for x in (-p.x_stop, p.x_design, p.x_stop)]
        modes["hydraulic"] = max(hydraulic, key=lambda r: float(np.max(np.abs(r))))
        if p.cavitation == CAV_SMOOTH:
            # a chamber near p_vap draws (almost) nothing through its tank edge: what empties it is the
            # piston, at most at the larger no-load speed, A_A·v = K·o·√(max(E, R)/(1 + α³))
            q_max = kf * o_max * math.sqrt(max(steady_velocity_factors(p)) / (1.0 + p.alpha**3))
            modes["cavitation"] = np.array([-2.0 * p.beta_e * q_max / (v_min * p.dp_cav)])
        modes["bristles"] = np.roots([p.m, p.sigma_1 + p.sigma_2, p.sigma_0 + p.k])
        if p.friction_model == STATIC:
            modes["static friction"] = np.array([-(p.F_s / p.v_eps + p.sigma_2) / p.m])
        return modes

    @classmethod
    def divergence_limits(cls, p: Any) -> np.ndarray:
        M = DIVERGENCE_MULTIPLE
        p_max = M * max(p.P_s, p.p_relief)
        return np.array(
            [
                STOP_OVERTRAVEL * p.x_stop,
                M,  # m/s
                p_max,
                p_max,
                M * max(p.F_s, p.F_c) / p.sigma_0,
                M * p.xv_max,
                M * max(p.xv_rate_max, p.omega_v * p.xv_max),
            ]
        )

    @classmethod
    def operating_limits(cls, params: ParameterSet) -> OperatingLimits:
        return OperatingLimits(
            x_min=-params["x_stop"], x_max=params["x_stop"], u_max=params["u_max"], xv_max=params["xv_max"],
            xv_rate_max=params["xv_rate_max"],
        )

    @classmethod
    def design_model(cls, params: ParameterSet, uncertainty: float = 0.5) -> DesignModel:
        """The reduced model (5) at ``x_design`` with the conventions of ``docs/single-rod-and-identification.md``."""
        p = params.vector()
        return _design_model(p, p.x_design, uncertainty)


# --------------------------------------------------------------------------------------
# closed forms and the design model (Python, not compiled)
# --------------------------------------------------------------------------------------
def rest_pressures(params: ParameterSet, x0: float) -> tuple[float, float]:
    """Chamber pressures [Pa] at rest at ``x0`` (see :meth:`SingleRod.initial_state`)."""
    return _rest_pressures_vec(params.vector(), x0)


def _volumes_at(p: Any, x: float) -> float:
    xs = 0.0 if p.volumes == VOLUMES_CONSTANT else x
    return min(p.V_A0 + p.A * (p.x_stop + xs), p.V_B0 + p.alpha * p.A * (p.x_stop - xs))


def hydraulic_frequency(p: Any, x: float) -> float:
    """ω_h [rad/s] of the differential cylinder at position x: √(β_e·(A_A²/V_A + A_B²/V_B)/m).

    The closed form of Merritt's two-chamber stiffness for unequal areas (Jelali & Kroll);
    the load spring k is not included (as in the symmetric plant's ω_h).
    """
    xs = 0.0 if p.volumes == VOLUMES_CONSTANT else x
    v_a = p.V_A0 + p.A * (p.x_stop + xs)
    v_b = p.V_B0 + p.alpha * p.A * (p.x_stop - xs)
    a_b = p.alpha * p.A
    return math.sqrt(p.beta_e * (p.A**2 / v_a + a_b**2 / v_b) / p.m)


def _root_slope(dp: float, dp_lam: float) -> float:
    """d signed_sqrt(Δp)/dΔp [1/√Pa] (laminar region: 1/√dp_lam)."""
    a = abs(dp)
    return 0.5 / math.sqrt(a) if a >= dp_lam else 1.0 / math.sqrt(dp_lam)


def _null_conductance(p: Any, pc: float) -> float:
    """−∂Q/∂p_chamber [m³/(s·Pa)] of a chamber's valve edges at the spool null (leakage, underlap)."""
    kf = p.C_d * p.w * SQRT2 / math.sqrt(p.rho)
    o = max(p.x_ul, 0.0)
    return 2.0 * p.C_vl + kf * o * (_root_slope(p.P_s - pc, p.dp_lam) + _root_slope(pc - p.p_T, p.dp_lam))


def steady_velocity_factors(p: Any) -> tuple[float, float]:
    """(E, R) [Pa]: the no-load pressure terms of extension and retraction, E = P_s − α·p_T, R = α·P_s − p_T.

    With the steady-flow relation Q_B = −α·Q_A (incompressible, no leakage) the flow into A is
    Q_A = K·x_v·√((E − p_L)/(1 + α³)) extending and −K·``|x_v|``·√((R + p_L)/(1 + α³)) retracting,
    K = C_d·w·√(2/ρ), p_L = p_A − α·p_B.
    """
    return p.P_s - p.alpha * p.p_T, p.alpha * p.P_s - p.p_T


def _design_model(p: Any, x: float, uncertainty: float) -> DesignModel:
    """Model (5) of the single-rod plant linearised at position x (docs/single-rod-and-identification.md).

    c = β_e·(1/V_A + α²/V_B) replaces 4β_e/V_t (so ω_h² = c·A_A²/m is the differential
    cylinder's), the leakage coefficient C_tp is the compliance-weighted one of both chambers
    (valve null conductance included), and the gain is the extension's exactly,
    b = c·A_A/m·k_v·C_d·w·√2·√((E − s·p_L)/((1 + α³)·ρ)) with P_s = E = P_s − α·p_T: model (5)
    has one supply term for both directions, so retraction (true supply term R = α·P_s − p_T)
    is overestimated and b is never underestimated (the paper's SMC is close to its in-layer
    stability limit for b/b̂ > 1). q_per_volt is the no-load extension flow per volt.
    """
    xs = 0.0 if p.volumes == VOLUMES_CONSTANT else x
    v_a = p.V_A0 + p.A * (p.x_stop + xs)
    v_b = p.V_B0 + p.alpha * p.A * (p.x_stop - xs)
    s = 1.0 / v_a + p.alpha**2 / v_b
    c = p.beta_e * s
    p_a, p_b = _rest_pressures_vec(p, x)
    k_a = p.C_eA + _null_conductance(p, p_a)
    k_b = p.C_eB + _null_conductance(p, p_b)
    c_tp = (p.C_i * (1.0 / v_a + p.alpha / v_b) ** 2 + k_a / v_a**2 + p.alpha**2 * k_b / v_b**2) / s**2
    e, _r = steady_velocity_factors(p)
    root = math.sqrt(1.0 + p.alpha**3)
    opening = min(p.k_v * UNIT_VOLTAGE, p.xv_max)
    q_per_volt = p.C_d * p.w * SQRT2 / root * opening * signed_sqrt(e, (1.0 + p.alpha**3) * p.dp_lam) / math.sqrt(
        p.rho) / UNIT_VOLTAGE
    return DesignModel(
        a1=c * c_tp * p.k / p.m,
        a2=p.k / p.m + c * p.A * p.A / p.m,
        a3=c * c_tp,
        m=p.m,
        k=p.k,
        A=p.A,
        b_gain=c * p.A / p.m * p.k_v * p.C_d * p.w * SQRT2 / root,
        rho=p.rho,
        P_s=e,
        dp_lam=(1.0 + p.alpha**3) * p.dp_lam,
        u_max=p.u_max,
        omega_h=math.sqrt(c * p.A * p.A / p.m),
        q_per_volt=q_per_volt,
        uncertainty=uncertainty,
    )


def _rest_pressures_vec(p: Any, x0: float) -> tuple[float, float]:
    """:func:`rest_pressures` on a compiled vector."""
    c = p.k * x0 / p.A + (1.0 - p.alpha) * p.p_atm  # p_A - alpha*p_B at rest
    lo, hi = p.p_T, p.P_s
    if p.p_A0 > 0.0:
        if p.p_B0 > 0.0:
            return p.p_A0, p.p_B0
        return p.p_A0, min(max((p.p_A0 - c) / p.alpha, lo), hi)
    total = p.P_s + p.p_T
    p_b = (total - c) / (1.0 + p.alpha)
    return min(max(total - p_b, lo), hi), min(max(p_b, lo), hi)
