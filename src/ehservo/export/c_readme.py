"""The README of a C export: how to call it, every input, output and parameter, the init checks."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from ehservo.export.c_model import C_TYPES, CStruct, as_mapping, c_double

if TYPE_CHECKING:
    from ehservo.export.c_export import CExport
    from ehservo.export.c_text import Text
    from ehservo.scenario import Scenario

#: nested parameter structs up to this many members are listed member by member
MAX_README_STRUCT = 16


def _param_rows(t: Text, path: str, st: CStruct, values: Mapping[str, Any]) -> list[str]:
    rows = []
    for mm in st.members:
        v = values[mm.name]
        name = f"{path}.{mm.name}"
        doc = mm.doc.replace("<prefix>", t.P)
        if mm.ctype not in C_TYPES:
            sub = t.structs[mm.ctype]
            if len(sub.members) <= MAX_README_STRUCT:
                rows += _param_rows(t, name, sub, as_mapping(v))
            else:
                rows.append(f"| `{name}` | (struct) | - | {doc} |")
            continue
        shown = f"({mm.length} values)" if mm.length else (c_double(v) if mm.ctype == "double" else str(int(v)))
        rows.append(f"| `{name}` | {shown} | {mm.unit or '-'} | {doc} |")
    return rows


def readme(ex: CExport, sc: Scenario, t: Text, inputs: tuple[tuple[str, str, str], ...]) -> str:
    P = ex.prefix
    laws = " + ".join(f"`{u.name}`" for u in ex.laws)
    in_rows = "\n".join(
        f"| `{n}` | {u} | {d} | {'**yes**: ' + ex.needed[n] if n in ex.needed else 'no (any value)'} |"
        for n, u, d in inputs
    )
    out_rows = "\n".join(f"| `{n}` | {u} | {d} |" for n, u, d in ex.outputs)
    top = t.structs["params"]
    values: dict[str, Any] = {"Ts": ex.Ts, "u_max": ex.u_max, "dac_step": ex.output_path[0],
                              "dac_range": ex.output_path[1], "delay": ex.output_path[2]}
    p_rows = []
    for m in top.members:
        if m.ctype in C_TYPES:
            p_rows.append(f"| `{m.name}` | {c_double(values[m.name])} | {m.unit or '-'} | {m.doc} |")
            continue
        u = next(x for x in ex.units if x.member == m.name)
        p_rows += _param_rows(t, m.name, t.structs[m.ctype], {f.name: f.value for f in u.params})
    notes = "".join(f"- {n}\n" for u in ex.units for n in u.notes)
    check_rows = "\n".join(f"{i}. {c}" for i, (_, c) in enumerate(t.checks(), 1))
    sources = "\n".join(f"| {u.kind} `{u.name}` | `{u.where}` | `{u.path.name}` |" for u in ex.units)
    dac, rng, delay = ex.output_path
    prec = ("double precision: bit for bit the simulation's command on an IEEE double target with the same libm"
            if ex.precision == "double" else
            "single precision (float32 throughout): the loop's difference against double is measured in ehservo's "
            "docs/c-export.md")
    return f"""\
# Controller `{P}`: estimator `{ex.estimator.name}`, {laws} of scenario `{sc.name}`

{t.provenance}

Portable C99 (no allocation, no mutable static data, {ex.precision} precision, only `<math.h>`),
assembled from each unit's own C: {prec}.

| unit | Python | C template |
|---|---|---|
{sources}

| file | content |
|---|---|
| `{P}.h` | types and API |
| `{P}.c` | the algorithm |
| `{P}_params.c` | the scenario's parameters (`{P}_params_default()`) |
| `example_main.c` | host example: inputs per line on stdin, `u u_cmd` per line out |
| `scenario.json` | the resolved scenario it was generated from |

## Build

```sh
cc -std=c99 -Wall -Wextra -Werror -pedantic -O2 -c {P}.c {P}_params.c
cc -std=c99 -O2 example_main.c {P}.c {P}_params.c -lm -o example   # host check
```

Compile without `-ffast-math`; with clang, or on a target with fused multiply-add, add
`-ffp-contract=off` for results identical to the simulation. Link with `-lm`.

## Call it every Ts = {ex.Ts:g} s

```c
#include "{P}.h"

static {P}_state state; /* one per controller instance */
const {P}_params *params = {P}_params_default();

/* once, before the first sample */
if ({P}_init(&state, params) != 0) {{ /* a parameter check failed */ }}

/* every Ts (timer interrupt / RT task), right after sampling the transducers */
{P}_inputs in = {{ x, v, a, p_L, x_d, v_d, a_d, j_d }};
{P}_outputs out;
{P}_step(&state, params, &in, &out);
write_dac(out.u); /* now (delay = 0) or at the next tick (delay = 1), as configured */
```

The inputs are what the rig's transducers and converters deliver (the simulation's
measurement chain models them: `[sensing]`, profile `{sc.sensing.profile}`), not the true states.
The output path of this export: DAC step {dac:g} V over ±{rng:g} V, delay {int(delay)} sample(s):
the controller models it only to know the voltage that acted (its estimator predicts with it);
your DAC and task timing do the real thing, so set `dac_step` and `delay` to match them.

## Inputs (`{P}_inputs`, SI units)

| input | unit | meaning | needed |
|---|---|---|---|
{in_rows}

## Outputs (`{P}_outputs`, SI units)

| output | unit | meaning |
|---|---|---|
{out_rows}

## Parameters (`{P}_params_default()`)

| parameter | value | unit | meaning |
|---|---|---|---|
{chr(10).join(p_rows)}

`{P}_init` returns the number of the first of these requirements that fails (0 = all hold):

{check_rows}

## Notes

{notes}- The saturation uses the design model's valve range u_max = {ex.u_max:g} V.
- Sensor noise, filters and converters are not part of the deployed controller: in the
  simulation they model the rig's transducers; on the rig the transducers bring their own.
"""
