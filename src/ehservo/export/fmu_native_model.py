"""The generated model of a native FMU: state, variables and the step (``ehs_model.h``/``ehs_model.c``).

The FMI wrapper (``support/fmi2/ehs_fmu.c``) knows nothing of the plant: it calls the five
functions written here — defaults, get/set of a value reference, start (end of
initialisation: the parameter checks) and step (n integration steps). Their C follows
:mod:`ehservo.sim.stepper` line by line:

- plant FMU (``PlantStepper``): u saturated to ±u_max once per communication step, then n
  times ``rk_step``, ``project`` and the fused divergence test;
- closed-loop FMU (``ClosedLoopStepper``): at every tick k·n_sub not sampled yet, the plant's
  outputs with the current F_ext go through the ``ideal`` measurement chain (``acquire``:
  y + offset 0 + noise 0, no count, no converter) into the exported controller's ``step``
  (:mod:`ehservo.export.c`; its u_applied models the rig's DAC and delay as ``actuate``
  does), and that voltage, saturated again like the plant stepper does, is held to the next
  sample. The reference is the scenario's on the sample grid, tabulated over ``sim.t_end``
  (the last row held after it), plus the input ``x_ref_offset`` on the position.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ehservo.config.time import GRID_RTOL, TIME_TOL
from ehservo.errors import ConfigError
from ehservo.export.fmu import PLANT, FMUVariable
from ehservo.sensing.chain import ACC, FILTERED, HI, LO, LOAD, N_CHANNELS, OFFSET, PRESENT, RESOLUTION, VEL
from ehservo.sim.stepper import MAX_STEPS_PER_CALL

if TYPE_CHECKING:
    from ehservo.export.c import CExport
    from ehservo.scenario import Scenario

CTRL_PREFIX = "ehsctl"
#: controller outputs the FMU does not repeat: its ``u`` is the voltage the valve gets (the C's u_applied)
_CTRL_SKIPPED = ("u", "u_applied")
FIXED = ": is a fixed parameter: set it before initialisation ends"


def _lit(x: float) -> str:
    return repr(float(x))


def _c_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("%", "%%") + '"'


def ideal_chain_problem(sc: Scenario) -> str | None:
    """Why the scenario's measurement chain is not the ``ideal`` one (None if it is).

    The closed-loop FMU feeds the plant's outputs to the controller as they are (what
    ``acquire`` does under ``ideal``); transducer filters, offsets, noise, counts and converters
    are not in C. The output path (DAC, delay) is: the exported controller models it.
    """
    n_samples = round(sc.sim.t_end / sc.controller.Ts)
    cc = sc.controller.compile(sc.design_model_numbers(), n_samples + 1, sc.sensing, *sc.sensing_plant_figures())
    cp = cc.sensor.chain
    for c in range(N_CHANNELS):
        row = cp.chan[c]
        if row[FILTERED] != 0.0 or row[OFFSET] != 0.0 or row[RESOLUTION] != 0.0 or row[HI] > row[LO]:
            return "a transducer filter, offset, count or converter"
    if np.any(np.asarray(cp.noise) != 0.0):
        return "measurement noise"
    if cp.chan[VEL, PRESENT] == 0.0 or cp.chan[ACC, PRESENT] == 0.0 or cp.pressure_mode != LOAD:
        return "channels other than x, v, a and a load-pressure transducer"
    return None


def closed_loop_variables(sc: Scenario) -> tuple[tuple[FMUVariable, ...], CExport]:
    """The closed-loop FMU's interface and the controller export it runs."""
    from ehservo.export import c as cexport
    from ehservo.export.fmu import _plant_outputs

    laws = [s.law.name for s in sc.controller.laws]
    if "open-loop" in laws:
        raise ConfigError("controller.type", f"--closed-loop needs a feedback controller; scenario '{sc.name}' "
                          f"runs {' + '.join(laws)} (a prescribed voltage): export the plant alone and drive its "
                          "input u")
    why = ideal_chain_problem(sc)
    if why is not None:
        raise ConfigError("sensing.profile", f"the native closed-loop FMU has the 'ideal' measurement chain only; "
                          f"scenario '{sc.name}' has {why}: use --set sensing.profile=ideal, or --python (the "
                          "pythonfmu FMU runs the whole chain)")
    ex = cexport.generate(sc, prefix=CTRL_PREFIX)
    ref_doc = "reference {} at the last controller sample (the scenario's, plus x_ref_offset)"
    variables = [
        FMUVariable("F_ext", "input", "N", "external force on the piston, held over each communication step",
                    start=0.0),
        FMUVariable("x_ref_offset", "input", "m",
                    "added to the scenario's reference position at every controller sample", start=0.0),
        FMUVariable("x_ref", "output", "m", ref_doc.format("position")),
        FMUVariable("v_ref", "output", "m/s", ref_doc.format("velocity")),
        FMUVariable("a_ref", "output", "m/s^2", ref_doc.format("acceleration")),
        FMUVariable("j_ref", "output", "m/s^3", ref_doc.format("jerk")),
        *_plant_outputs(sc.plant_model),
        FMUVariable("u", "output", "V", "valve voltage applied since the last controller sample (the controller's "
                    "u_applied: u_cmd saturated, through the rig's DAC and delay)"),
    ]
    taken = {v.name for v in variables}
    for name, unit, doc in ex.outputs:
        if name in _CTRL_SKIPPED:
            continue
        fmu_name = name if name not in taken else f"ctrl.{name}"
        variables.append(FMUVariable(fmu_name, "output", unit, f"controller output {name}: {doc}"))
        taken.add(fmu_name)
    return tuple(variables), ex


def _header(sc: Scenario, kind: str, typedef: str, n: int, n_out: int, closed: bool) -> str:
    from ehservo.export.fmu import KINDS

    k = KINDS[kind]
    L = ["/* generated by ehservo.export.fmu_native: the model inside the FMU (do not edit) */",
         "#ifndef EHS_MODEL_H", "#define EHS_MODEL_H", "#include <stddef.h>"]
    if closed:
        L.append(f'#include "{CTRL_PREFIX}.h"')
    L += [f'#define EHS_MODEL_IDENTIFIER "{k.model_identifier}"', '#define EHS_GUID "@GUID@"',
          f"#define EHS_N_STATES {n}", f"#define EHS_N_OUTPUTS {n_out}",
          "/* ehservo.config.time: communication points within these of the FMU's time are the FMU's */",
          f"#define EHS_TIME_TOL {_lit(TIME_TOL)}", f"#define EHS_GRID_RTOL {_lit(GRID_RTOL)}",
          f"#define EHS_MAX_STEPS_PER_CALL {MAX_STEPS_PER_CALL}LL", "", typedef,
          "/* everything an instance holds: plain data (an FMU state is a copy of it) */",
          "typedef struct {", "    ehs_plant_params p;",
          "    double h;          /* integration step [s] */", "    double x0;         /* initial position [m] */",
          "    double u;          /* input: valve voltage [V] (plant FMU) / output: the voltage the valve gets */",
          "    double F_ext;      /* input: external force [N] */",
          "    double u_applied;  /* u saturated to +-u_max [V], as the last step applied it */",
          "    double y[EHS_N_STATES];    /* plant state (SI, the model's order) */",
          "    double lim[EHS_N_STATES];  /* divergence limits of the state */",
          "    long long ticks;   /* integration steps since the start: t = t_start + ticks h */"]
    if closed:
        L += ["    double x_ref_offset;  /* input [m] */",
              "    double ref_row[4];    /* x_d, v_d, a_d, j_d of the last sample */",
              "    long long k_last;     /* the last controller sample taken, -1 before the first */",
              f"    {CTRL_PREFIX}_state cs;", f"    {CTRL_PREFIX}_outputs co;"]
    L += ["} ehs_model;", "",
          "void ehs_model_defaults(ehs_model *m);",
          "int ehs_model_get_real(const ehs_model *m, unsigned int vr, double *value);",
          "int ehs_model_set_real(ehs_model *m, unsigned int vr, double value, int started, char *msg, size_t n);",
          "int ehs_model_start(ehs_model *m, char *msg, size_t n);",
          "int ehs_model_step(ehs_model *m, long long n_steps, char *msg, size_t n);",
          "#endif", ""]
    return "\n".join(L)


def _divergence_message(sc: Scenario, n: int) -> list[str]:
    """The C of ``PlantStepper.divergence_message`` (the first state out of range, and why)."""
    names = sc.plant_model.state_names()
    units = tuple(s.unit for s in sc.plant_model.states)
    L = ["static void ehs_divergence_message(const ehs_model *m, double t, char *msg, size_t n)", "{",
         f"    static const char *const names[{n}] = {{{', '.join(_c_str(s) for s in names)}}};",
         f"    static const char *const units[{n}] = {{{', '.join(_c_str(s) for s in units)}}};",
         "    int bad = 0;", f"    for (int q = 0; q < {n}; ++q) {{",
         "        if (!(fabs(m->y[q]) <= m->lim[q])) { bad = q; break; }", "    }",
         "    if (!isfinite(m->y[bad])) {",
         '        snprintf(msg, n, "diverged at t = %.6g s: state %s is not finite", t, names[bad]);',
         "    } else {",
         '        snprintf(msg, n, "diverged at t = %.6g s: state %s left its range +-%.3g %s (%.4g %s)", t,',
         "                 names[bad],",
         "                 m->lim[bad], units[bad], m->y[bad], units[bad]);", "    }", "}", ""]
    return L


def _access(variables: tuple[FMUVariable, ...], model_outputs: tuple[str, ...], states: tuple[str, ...],
            closed: bool, ex: CExport | None) -> list[str]:
    """ehs_model_get_real / ehs_model_set_real: one case per value reference (= index in ``variables``)."""
    get = ["int ehs_model_get_real(const ehs_model *m, unsigned int vr, double *value)", "{",
           "    double o[EHS_N_OUTPUTS];", "    switch (vr) {"]
    put = ["int ehs_model_set_real(ehs_model *m, unsigned int vr, double value, int started, char *msg, size_t n)",
           "{", "    switch (vr) {"]
    refs = {"x_ref": 0, "v_ref": 1, "a_ref": 2, "j_ref": 3}
    for vr, v in enumerate(variables):
        if v.causality == "input":
            member = {"u": "m->u", "F_ext": "m->F_ext", "x_ref_offset": "m->x_ref_offset"}[v.name]
            get.append(f"    case {vr}: *value = {member}; return 0;")
            put.append(f"    case {vr}: {member} = value; return 0;")
            continue
        if v.causality == "parameter":
            member = f"m->p.{v.name.removeprefix('plant.')}" if v.name.startswith("plant.") else \
                f"m->{v.name.removeprefix('sim.')}"
            get.append(f"    case {vr}: *value = {member}; return 0;")
            put += [f"    case {vr}:", "        if (started) {",
                    f"            snprintf(msg, n, {_c_str(v.name + FIXED)});",
                    "            return 1;", "        }",
                    f"        {member} = value;",
                    "        /* what the stepper rebuilt with this value would show before the first step */",
                    "        ehs_plant_derive(&m->p);", "        ehs_plant_initial_state(m->x0, &m->p, m->y);",
                    "        ehs_plant_divergence_limits(&m->p, m->lim);", "        return 0;"]
            continue
        if v.name in model_outputs:
            i = model_outputs.index(v.name)
            get.append(f"    case {vr}: ehs_plant_output(m->y, m->F_ext, &m->p, o); *value = o[{i}]; return 0;")
        elif v.name in states:
            get.append(f"    case {vr}: *value = m->y[{states.index(v.name)}]; return 0;")
        elif v.name == "u_applied":
            get.append(f"    case {vr}: *value = ehs_min2(ehs_max2(m->u, -m->p.u_max), m->p.u_max); return 0;")
        elif v.name == "u":
            get.append(f"    case {vr}: *value = m->u; return 0;")
        elif v.name in refs:
            get.append(f"    case {vr}: *value = m->ref_row[{refs[v.name]}]; return 0;")
        else:
            assert closed and ex is not None
            member = v.name.removeprefix("ctrl.")
            get.append(f"    case {vr}: *value = m->co.{member}; return 0;")
        put += [f"    case {vr}:",
                f"        snprintf(msg, n, {_c_str(v.name + ': is an output of the FMU; it cannot be set')});",
                "        return 1;"]
    get += ["    default: break;", "    }", "    (void)o;", "    return 1;", "}", ""]
    put += ["    default: break;", "    }", "    (void)value;", "    (void)started;",
            '    snprintf(msg, n, "unknown value reference %u", vr);', "    return 1;", "}", ""]
    return get + put


def _reference_table(sc: Scenario) -> tuple[str, int]:
    Ts = sc.controller.Ts
    n_samples = round(sc.sim.t_end / Ts)
    ref = np.ascontiguousarray(np.asarray(sc.reference.evaluate(np.arange(n_samples + 1) * Ts), float).T)
    if not np.all(np.isfinite(ref)):
        raise ConfigError("reference", "the reference evaluates to non-finite values")
    rows = ",\n".join("    {" + ", ".join(_lit(v) for v in row) + "}" for row in ref)
    return (f"/* the scenario's reference x_d [m], v_d [m/s], a_d [m/s^2], j_d [m/s^3] at t_k = k Ts, "
            f"k = 0..{n_samples}"
            f" (Ts = {Ts!r} s) */\nstatic const double EHS_REF[{ref.shape[0]}][4] = {{\n{rows}\n}};\n", ref.shape[0])


def model_text(sc: Scenario, kind: str, variables: tuple[FMUVariable, ...], ex: CExport | None, *, typedef: str,
               n: int, n_out: int, params: str, checks: list[str]) -> tuple[str, str]:
    """(ehs_model.h, the model part of ehs_model.c) for the FMU ``kind`` of ``sc``."""
    from ehservo.sim.engine import ticks_per_sample

    closed = kind != PLANT
    model = sc.plant_model
    if "u_max" not in sc.plant.vector()._fields:
        raise ConfigError("plant.model", f"plant model '{model.name}' has no parameter u_max (the input saturation)")
    header = _header(sc, kind, typedef, n, n_out, closed)
    project = ["        ehs_plant_project(t, &m->p);"] if model.project is not None else []
    B: list[str] = [f"static const ehs_plant_params EHS_PARAMS = {params};", ""]
    B += _divergence_message(sc, n)
    B += ["/* the kernel's inner loop (ehservo.sim.stepper._loop_projected): step, project, one fused range test",
          "   (NaN fails every comparison); on failure the state stays at the failed step */",
          "static int ehs_advance(ehs_model *m, double u, long long n_steps, char *msg, size_t n)", "{",
          "    for (long long i = 0; i < n_steps; ++i) {", f"        double t[{n}];",
          "        ehs_rk_step(m->y, u, m->F_ext, m->h, &m->p, t);", *project,
          "        memcpy(m->y, t, sizeof t);", f"        for (int q = 0; q < {n}; ++q) {{",
          "            if (!(fabs(m->y[q]) <= m->lim[q])) {", "                m->ticks += i + 1;",
          "                ehs_divergence_message(m, (double)m->ticks * m->h, msg, n);", "                return 1;",
          "            }", "        }", "    }", "    m->ticks += n_steps;", "    return 0;", "}", ""]
    B += ["void ehs_model_defaults(ehs_model *m)", "{", "    memset(m, 0, sizeof *m);", "    m->p = EHS_PARAMS;",
          f"    m->h = {_lit(sc.sim.h)};", f"    m->x0 = {_lit(sc.sim.x0)};", "    ehs_plant_derive(&m->p);",
          "    ehs_plant_initial_state(m->x0, &m->p, m->y);", "    ehs_plant_divergence_limits(&m->p, m->lim);"]
    if closed:
        B += ["    m->k_last = -1;", f"    (void){CTRL_PREFIX}_init(&m->cs, {CTRL_PREFIX}_params_default());"]
    B += ["}", ""]
    B += ["/* end of initialisation: the parameters checked as --set checks them, then the run's initial state */",
          "int ehs_model_start(ehs_model *m, char *msg, size_t n)", "{", *checks,
          "    if (ehs_plant_check(&m->p, msg, n) != 0) {", "        return 1;", "    }",
          "    ehs_plant_derive(&m->p);  /* the vector the equations use, from the parameters as given */",
          "    ehs_plant_divergence_limits(&m->p, m->lim);", "    ehs_plant_initial_state(m->x0, &m->p, m->y);",
          "    m->ticks = 0;", "    m->u_applied = 0.0;"]
    if closed:
        B += ["    m->u = 0.0;", "    m->k_last = -1;", "    memset(m->ref_row, 0, sizeof m->ref_row);",
              "    memset(&m->co, 0, sizeof m->co);",
              f"    if ({CTRL_PREFIX}_init(&m->cs, {CTRL_PREFIX}_params_default()) != 0) {{",
              '        snprintf(msg, n, "the controller\'s parameter check failed");', "        return 1;", "    }"]
    B += ["    return 0;", "}", ""]
    if not closed:
        B += ["/* PlantStepper.step: u saturated to +-u_max (the loop's saturation), held over the n steps */",
              "int ehs_model_step(ehs_model *m, long long n_steps, char *msg, size_t n)", "{",
              "    const double u_sat = ehs_min2(ehs_max2(m->u, -m->p.u_max), m->p.u_max);",
              "    m->u_applied = u_sat;", "    return ehs_advance(m, u_sat, n_steps, msg, n);", "}", ""]
    else:
        assert ex is not None
        n_sub = ticks_per_sample(sc.controller.Ts, sc.sim.h)
        table, n_ref = _reference_table(sc)
        P = CTRL_PREFIX
        B += [table, f"#define EHS_N_SUB {n_sub}LL  /* integration steps per controller sample: Ts / h */", "",
              "/* ClosedLoopStepper._sample: the controller at sample k = ticks / n_sub */",
              "static void ehs_sample(ehs_model *m)", "{", "    const long long k = m->ticks / EHS_N_SUB;",
              f"    const long long j = k < {n_ref} ? k : {n_ref - 1};", "    double o[EHS_N_OUTPUTS];",
              f"    {P}_inputs in;", "    for (int c = 0; c < 4; ++c) {", "        m->ref_row[c] = EHS_REF[j][c];",
              "    }", "    m->ref_row[0] += m->x_ref_offset;", "    ehs_plant_output(m->y, m->F_ext, &m->p, o);",
              "    /* the ideal chain's acquire: each channel y + offset (0) + noise (0), no count or converter */",
              "    in.x = o[0] + 0.0 + 0.0;", "    in.v = o[1] + 0.0 + 0.0;", "    in.a = o[2] + 0.0 + 0.0;",
              "    in.p_L = o[3] + 0.0 + 0.0;", "    in.x_d = m->ref_row[0];", "    in.v_d = m->ref_row[1];",
              "    in.a_d = m->ref_row[2];", "    in.j_d = m->ref_row[3];",
              f"    {P}_step(&m->cs, {P}_params_default(), &in, &m->co);",
              "    m->u = m->co.u_applied;  /* actuate: saturation, DAC, delay */", "    m->k_last = k;", "}", "",
              "/* ClosedLoopStepper.step: sample on the grid, hold the voltage (saturated again by the plant) */",
              "int ehs_model_step(ehs_model *m, long long n_steps, char *msg, size_t n)", "{",
              "    long long remaining = n_steps;", "    while (remaining > 0) {",
              "        const long long phase = m->ticks % EHS_N_SUB;",
              "        long long k;", "        double u_sat;",
              "        if (phase == 0 && m->k_last != m->ticks / EHS_N_SUB) {", "            ehs_sample(m);",
              "        }",
              "        k = EHS_N_SUB - phase < remaining ? EHS_N_SUB - phase : remaining;",
              "        u_sat = ehs_min2(ehs_max2(m->u, -m->p.u_max), m->p.u_max);", "        m->u_applied = u_sat;",
              "        if (ehs_advance(m, u_sat, k, msg, n) != 0) {", "            return 1;", "        }",
              "        remaining -= k;", "    }", "    return 0;", "}", ""]
    outs = tuple(s.name for s in model.outputs)
    B += _access(variables, outs, model.state_names(), closed, ex)
    return header, "\n".join(B)
