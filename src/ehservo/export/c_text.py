"""The text of a C export: header, algorithm, parameters, host example (the README is c_readme.py).

The algorithm (``<prefix>.c``) is assembled from the units' own C (:mod:`ehservo.export.c_units`):
the support blocks they call, the estimator's step, each law's step, and the generated
``<prefix>_step`` that chains them as the simulation's compiled ``ctrl_step`` does —
channels → estimator → Meas → laws → sum → saturation → the output path (DAC, delay) whose
result is the voltage the estimator sees at the next sample.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ehservo.errors import ConfigError
from ehservo.export.c_model import (
    C_TYPES,
    VALUE_STRUCTS,
    CMember,
    CStruct,
    array_values,
    as_mapping,
    c_double,
    comment,
    literal,
)
from ehservo.export.c_units import Unit, supports_for

if TYPE_CHECKING:
    from ehservo.export.c_export import CExport

#: fields of the structs the units' C reads: channels (ehservo.estimators.base.Channels), estimate, Meas
CHANNEL_FIELDS = ("k", "t", "x", "v", "a", "p_L", "p_A", "p_B")
ESTIMATE_FIELDS = ("x", "v", "a", "p_L", "d")
MEAS_FIELDS = ("k", "t", "x", "v", "a", "p_L", "e1", "e2", "e3", "x_d", "v_d", "a_d", "j_d", "u_prev", "d",
               "p_A", "p_B")
#: channels that are inputs of an export only when a unit reads them (the measured chamber pressures), so an
#: export without them keeps its inputs struct and its host example's input line
OPTIONAL_CHANNELS = ("p_A", "p_B")

CORE_STEP_CALLS = "ehs_min2(ehs_max2("  # the saturation of the generated step (pulls in support/core.h)


def unit_structs(u: Unit) -> tuple[CStruct, CStruct]:
    doc = f'{u.kind} "{u.name}" ({u.where})'
    return (CStruct(f"{u.ctype}_params", tuple(f.member() for f in u.params), f"Parameters of {doc}."),
            CStruct(f"{u.ctype}_state", tuple(f.member() for f in u.state), f"State of {doc}."))


def build_structs(units: list[Unit], inputs: tuple[tuple[str, str, str], ...],
                  outputs: tuple[tuple[str, str, str], ...]) -> tuple[CStruct, ...]:
    """Every struct of the header, in declaration order."""
    used = {f.ctype for u in units for f in (*u.params, *u.state)}
    out: list[CStruct] = [s for name, s in VALUE_STRUCTS.items() if name in used]
    top_p = [CMember("Ts", doc="sample time: call <prefix>_step every Ts", unit="s"),
             CMember("u_max", doc="input saturation of the command (design model)", unit="V"),
             CMember("dac_step", doc="output path: DAC step (0 = ideal), as the valve sees the command", unit="V"),
             CMember("dac_range", doc="output path: the DAC spans [-dac_range, dac_range]", unit="V"),
             CMember("delay", doc="output path: 1 = the command of sample k acts from k+1, 0 = at once")]
    top_s = [CMember("k", "long long", doc="samples since init"),
             CMember("u_prev", doc="u_cmd of the previous sample", unit="V"),
             CMember("u_applied", doc="voltage that acted over the last sample interval", unit="V"),
             CMember("u_held", doc="command waiting for the next sample (delay = 1)", unit="V")]
    for u in units:
        ps, ss = unit_structs(u)
        out += [ps, ss]
        top_p.append(CMember(u.member, ps.name, doc=f'{u.kind} "{u.name}"'))
        top_s.append(CMember(u.member, ss.name, doc=f'{u.kind} "{u.name}"'))
    out.append(CStruct("params", tuple(top_p), "All parameters (const: pass <prefix>_params_default())."))
    out.append(CStruct("state", tuple(top_s), "All state (owned by the caller; set by <prefix>_init)."))
    out.append(CStruct("inputs", tuple(CMember(n, doc=d, unit=un) for n, un, d in inputs),
                       "Measured channels and reference of one sample (SI units)."))
    out.append(CStruct("outputs", tuple(CMember(n, doc=d, unit=un) for n, un, d in outputs),
                       "Command and diagnostic signals of one sample (SI units)."))
    known = set(C_TYPES) | {st.name for st in out}
    for st in out:
        for m in st.members:
            if m.ctype not in known:
                raise ConfigError("export", f"member {st.name}.{m.name} has type {m.ctype!r}")
    return tuple(out)


class Text:
    """Writes the files of one export."""

    def __init__(self, ex: CExport, provenance: str) -> None:
        self.ex = ex
        self.P = ex.prefix
        self.provenance = provenance
        self.structs = {s.name: s for s in ex.structs}

    # -- helpers ---------------------------------------------------------------------
    def struct_text(self, st: CStruct) -> str:
        doc = comment(st.doc.replace("<prefix>", self.P))
        lines = [f"/* {doc} */", "typedef struct {"] if doc else ["typedef struct {"]
        for m in st.members:
            ctype = m.ctype if m.ctype in C_TYPES else f"{self.P}_{m.ctype}"
            decl = f"    {ctype} {m.name}" + (f"[{m.length}]" if m.length else "") + ";"
            note = comment((m.doc + (f" [{m.unit}]" if m.unit else "")).replace("<prefix>", self.P))
            lines.append(f"{decl:<44} /* {note} */" if note else decl)
        lines.append(f"}} {self.P}_{st.name};")
        return "\n".join(lines)

    def init_value(self, ctype: str, value: Any, length: int, indent: str) -> str:
        if ctype in C_TYPES:
            if length:
                items = [literal(ctype, v) for v in array_values(value)]
                rows = [", ".join(items[i:i + 6]) for i in range(0, len(items), 6)]
                return "{\n" + indent + "    " + (",\n" + indent + "    ").join(rows) + "\n" + indent + "}"
            return literal(ctype, value)
        return self.init_struct(self.structs[ctype], as_mapping(value), indent)

    def init_struct(self, st: CStruct, values: Mapping[str, Any], indent: str) -> str:
        missing = [m.name for m in st.members if m.name not in values]
        if missing:
            raise ConfigError("export", f"no value for {st.name} members {missing}")
        inner = indent + "    "
        parts = [f"{inner}.{m.name} = {self.init_value(m.ctype, values[m.name], m.length, inner)}" for m in st.members]
        return "{\n" + ",\n".join(parts) + "\n" + indent + "}"

    def unit_c(self, u: Unit) -> str:
        text = u.text.replace("UNIT_", f"{self.P}_{u.ctype}_").replace("PFX_", f"{self.P}_")
        return f"/* ---- {u.kind} {u.name!r}: {u.path.name} ({comment(u.where)}) ---- */\n{text.strip()}\n"

    def checks(self) -> list[tuple[str, str]]:
        out = [("p->Ts > 0.0", "Ts > 0"), ("p->u_max >= 0.0", "u_max >= 0"), ("p->dac_step >= 0.0", "dac_step >= 0"),
               ("p->delay == 0.0 || p->delay == 1.0", "delay is 0 or 1")]
        for u in self.ex.units:
            out += [(re.sub(r"\bp->", f"p->{u.member}.", c), m) for c, m in u.checks]
        return out

    # -- files -----------------------------------------------------------------------
    def header(self) -> str:
        P, U = self.P, self.P.upper()
        structs = "\n\n".join(self.struct_text(s) for s in self.ex.structs)
        return f"""\
/* {self.provenance}
   Portable C99: no allocation, no mutable static data, {self.ex.precision} precision. See README.md. */
#ifndef {U}_H
#define {U}_H

#ifdef __cplusplus
extern "C" {{
#endif

/* sample time [s]: call {P}_step once every {U}_TS seconds */
#define {U}_TS {c_double(self.ex.Ts)}

{structs}

/* Reset the state; returns 0, or the number (1, 2, ...) of the first parameter check that fails
   (README.md lists them). Call before the first sample. */
int {P}_init({P}_state *s, const {P}_params *p);

/* One controller sample: in = the measured channels and the reference at t_k = k*Ts; out = the command
   to write to the valve's DAC (out->u) and diagnostic signals. */
void {P}_step({P}_state *s, const {P}_params *p, const {P}_inputs *in, {P}_outputs *out);

/* The parameters of the scenario (read-only; copy the struct to change a value). */
const {P}_params *{P}_params_default(void);

#ifdef __cplusplus
}}
#endif

#endif /* {U}_H */
"""

    def step_body(self) -> str:
        P = self.P
        ex = self.ex
        est = ex.units[0]
        ne = len(est.signals)
        L = [f"    {P}_channels c;", f"    {P}_estimate e;", f"    {P}_meas m;", "    double u = 0.0;",
             "    double v_out;", f"    double sig_est[{max(ne, 1)}];"]
        L += ["    c.k = (double)s->k;", "    c.t = (double)s->k * p->Ts;"]
        inputs = {m.name for m in self.structs["inputs"].members}
        # a channel the export has no input for is NaN, as the chain delivers a channel it does not measure
        L += [f"    c.{f} = in->{f};" if f in inputs or f not in OPTIONAL_CHANNELS else f"    c.{f} = (double)NAN;"
              for f in CHANNEL_FIELDS[2:]]
        L.append(f"    {P}_{est.ctype}_step(&p->est, &s->est, &c, s->u_applied, sig_est, &e);")
        L += ["    m.k = c.k;", "    m.t = c.t;", "    m.x = e.x;", "    m.v = e.v;", "    m.a = e.a;",
              "    m.p_L = e.p_L;", "    m.e1 = e.x - in->x_d;", "    m.e2 = e.v - in->v_d;",
              "    m.e3 = e.a - in->a_d;", "    m.x_d = in->x_d;", "    m.v_d = in->v_d;", "    m.a_d = in->a_d;",
              "    m.j_d = in->j_d;", "    m.u_prev = s->u_prev;", "    m.d = e.d;", "    m.p_A = c.p_A;",
              "    m.p_B = c.p_B;"]
        L += ["    out->x_meas = c.x;", "    out->e1 = m.e1;", "    out->e2 = m.e2;", "    out->e3 = m.e3;"]
        L += [f"    out->{ex.out_names[est.member][j]} = sig_est[{j}];" for j in range(ne)]
        for u in ex.units[1:]:
            n = len(u.signals)
            L.append(f"    {{\n        double sig[{max(n, 1)}];")
            L.append(f"        u += {P}_{u.ctype}_step(&p->{u.member}, &s->{u.member}, &m, sig);")
            L += [f"        out->{ex.out_names[u.member][j]} = sig[{j}];" for j in range(n)]
            L.append("    }")
        L += ["    out->u_cmd = u;",
              "    out->u = ehs_min2(ehs_max2(u, -p->u_max), p->u_max);",
              "    /* the output path (ehservo.sensing.chain.actuate): the DAC's step and the computation delay,",
              "       so the estimator sees the voltage that really acted over the next interval */",
              "    v_out = out->u;",
              "    if (p->dac_step > 0.0) {",
              "        v_out = ehs_min2(ehs_max2(v_out, -p->dac_range), p->dac_range);",
              "        v_out = -p->dac_range + p->dac_step * floor((v_out + p->dac_range) / p->dac_step + 0.5);",
              "        v_out = ehs_min2(v_out, p->dac_range - p->dac_step);",
              "    }",
              "    if (p->delay != 0.0) {",
              "        const double held = s->u_held;",
              "        s->u_held = v_out;",
              "        v_out = held;",
              "    }",
              "    s->u_applied = v_out;",
              "    out->u_applied = v_out;",
              "    s->u_prev = u;",
              "    s->k += 1;"]
        return "\n".join(L)

    def init_lines(self) -> list[str]:
        lines = ["    s->k = 0;", "    s->u_prev = 0.0;", "    s->u_applied = 0.0;", "    s->u_held = 0.0;"]
        for u in self.ex.units:
            for f in u.state:
                vals = array_values(f.value)
                target = f"s->{u.member}.{f.name}"
                if np.all(vals == vals[0]) and not np.signbit(vals[0]):
                    lines.append(f"    for (int i = 0; i < {vals.size}; ++i) {{\n"
                                 f"        {target}[i] = {literal(f.ctype, vals[0])};\n    }}")
                else:
                    lines += [f"    {target}[{i}] = {literal(f.ctype, v)};" for i, v in enumerate(vals)]
        return lines

    def source(self) -> str:
        P = self.P
        ex = self.ex
        step = self.step_body()
        units_c = "\n".join(self.unit_c(u) for u in ex.units)
        supports = supports_for(ex.units, CORE_STEP_CALLS)
        support = "\n".join(s.text.replace("PFX_", f"{P}_").strip() + "\n" for s in supports)
        checks = "\n".join(f"    if (!({c})) {{\n        return {i}; /* requires {comment(m)} */\n    }}"
                           for i, (c, m) in enumerate(self.checks(), 1))
        inits = "\n".join(self.init_lines())

        def struct(name: str, fields: tuple[str, ...], doc: str) -> str:
            body = "\n".join(f"    double {f};" for f in fields)
            return f"/* {doc} */\ntypedef struct {{\n{body}\n}} {P}_{name};\n"

        return f"""\
/* {self.provenance}
   Assembled from each unit's own C (the .c beside its Python module): the same IEEE double operations
   in the same order as the compiled simulation (compile without -ffast-math; with clang or on targets
   with fused multiply-add also use -ffp-contract=off). */
#include <math.h>

#include "{P}.h"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

{struct("channels", CHANNEL_FIELDS, "what the transducers delivered at sample k (ehservo.estimators.base.Channels)")}
{struct("estimate", ESTIMATE_FIELDS, "the estimator's output (ehservo.estimators.base.Estimate)")}
{struct("meas", MEAS_FIELDS, "what every law sees (ehservo.control.base.Meas; errors = estimate - reference)")}
{support}
{units_c}
int {P}_init({P}_state *s, const {P}_params *p)
{{
{checks}
{inits}
    return 0;
}}

void {P}_step({P}_state *s, const {P}_params *p, const {P}_inputs *in, {P}_outputs *out)
{{
{step}
}}
"""

    def params_source(self) -> str:
        P = self.P
        ex = self.ex
        values: dict[str, Any] = {"Ts": ex.Ts, "u_max": ex.u_max, "dac_step": ex.output_path[0],
                                  "dac_range": ex.output_path[1], "delay": ex.output_path[2]}
        for u in ex.units:
            values[u.member] = {f.name: f.value for f in u.params}
        init = self.init_struct(self.structs["params"], values, "    ")
        return f"""\
/* {self.provenance}
   The scenario's compiled controller parameters (SI units). Regenerate with 'ehservo export c'
   rather than editing: derived numbers (design model, fuzzy tables, observer gains) depend on each other. */
#include <math.h>

#include "{P}.h"

const {P}_params *{P}_params_default(void)
{{
    static const {P}_params params = {init};
    return &params;
}}
"""

    def example(self, inputs: tuple[tuple[str, str, str], ...]) -> str:
        P = self.P
        fields = ", ".join(f"&in.{n}" for n, _, _ in inputs)
        fmt = " ".join("%lf" for _ in inputs) if self.ex.precision == "double" else " ".join("%f" for _ in inputs)
        return f"""\
/* Host example: reads one sample per line, '{" ".join(n for n, _, _ in inputs)}' (SI units),
   prints 'u u_cmd' per line. Build: cc -std=c99 -O2 example_main.c {P}.c {P}_params.c -lm */
#include <stdio.h>

#include "{P}.h"

int main(void)
{{
    {P}_state state;
    {P}_inputs in;
    {P}_outputs out;
    const {P}_params *params = {P}_params_default();
    int rc = {P}_init(&state, params);
    if (rc != 0) {{
        fprintf(stderr, "{P}_init: parameter check %d failed\\n", rc);
        return 1;
    }}
    while (scanf("{fmt}", {fields}) == {len(inputs)}) {{
        {P}_step(&state, params, &in, &out);
        printf("%.17g %.17g\\n", (double)out.u, (double)out.u_cmd);
    }}
    return 0;
}}
"""


def dedent_body(text: str) -> str:
    return textwrap.dedent(text).strip("\n")
