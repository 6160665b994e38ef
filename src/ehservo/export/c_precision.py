"""``export c --precision single``: the assembled C in float32 arithmetic throughout.

The double-precision text is the reference (each unit's C is written once, in double);
single precision is a mechanical rewrite of it — every ``double`` becomes ``float``, every
floating literal gets the ``f`` suffix (so no expression is promoted back to double) and
every ``<math.h>`` function its ``f`` variant (``tanhf``, ``sqrtf``, ...) — applied to code
only, never inside comments or strings. A PLC-class CPU with a single-precision FPU then
runs the controller without software doubles; what that costs the loop is measured in
docs/c-export.md ("float32").
"""

from __future__ import annotations

import re

PRECISIONS = ("double", "single")
#: <math.h> functions the units' C may call, with float variants
MATH = ("tanh", "sqrt", "fabs", "pow", "exp", "floor", "copysign", "log", "sin", "cos", "atan2", "fmin", "fmax")
_TOKEN = re.compile(r"/\*.*?\*/|//[^\n]*|\"(?:\\.|[^\"\\])*\"|'(?:\\.|[^'\\])*'|[^/\"']+|.", re.S)
_FLOAT = re.compile(r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(?![\w.])")
_MATH = re.compile(r"\b(" + "|".join(MATH) + r")\s*\(")


def _code(text: str) -> str:
    text = re.sub(r"\bdouble\b", "float", text)
    text = _FLOAT.sub(lambda m: m.group(1) + "f", text)
    text = _MATH.sub(lambda m: m.group(1) + "f(", text)
    return text.replace("(float)INFINITY", "INFINITY").replace("(float)NAN", "NAN")


def to_single(text: str) -> str:
    """The C text with float32 arithmetic (comments and string literals untouched)."""
    out = []
    for m in _TOKEN.finditer(text):
        tok = m.group(0)
        out.append(tok if tok.startswith(("/*", "//", '"', "'")) else _code(tok))
    return "".join(out)
