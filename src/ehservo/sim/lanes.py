"""The generated ``run_lanes``: many runs as a structure of arrays, the plant stepped over all lanes.

:func:`rk_lanes_source` and :func:`run_lanes_source` write the parts of the generated
modules (:mod:`ehservo.sim.kernel`) that run many variants of one prepared run (they
differ only in the plant's values, so in their initial state and limits) in one compiled
call:

- every integration sub-step calls ``rk_lanes`` once per block of :data:`BLOCK` lanes: one
  loop over the lanes of the block around the tableau's stages (the text of ``rk_step``,
  the plant model's own ``derivatives``/``project``: no copy of the physics), followed by
  the divergence test and the freeze of a lane that failed, all written as selects so the
  loop body has no branch of its own. It lives in the plant's step module
  (:func:`ehservo.sim.kernel.step_source`), shared by every composite of laws;
- at each sample boundary the controller (measurement chain, estimator, laws, actuation)
  and the log run per lane, scalar, on the lane's own state arrays, exactly as ``run``
  runs them;
- judging a study row (``ACC`` with columns): each row ``log_row`` writes goes to one scratch
  row per lane and to :func:`ehservo.sim.judge.accumulate` instead of a full log.

What vectorises (checked on the AVX-512 machine of issue 18 with ``inspect_asm``): the whole
``rk_lanes`` loop body, the plant's friction included since its exp/tanh are
:mod:`ehservo.plant.vecmath` (with numpy's exp/tanh LLVM split every vector into 8 libm
calls); not the controller, which runs per lane and sample (scalar branches, the fuzzy
inference, libm tanh of the SMC).

Why a flat block (``W``) and not one array per state: numba does not mark array arguments
as non-aliasing, so a loop that loads from 40 arrays and stores to 8 would need hundreds
of run-time overlap checks before LLVM's loop vectoriser accepts it. In one float64
buffer per block, with a compile-time lane count, every access is ``W[offset + l]`` with a
constant offset: the distances between loads and stores are constants LLVM can prove
safe. Layout of a block (each row ``BLOCK`` wide): the states, the initial states (the
values a dead lane computes on, so it never meets a division by zero the live run did not
meet), the divergence limits, the plant vector's fields, the applied voltage, alive
(1.0/0.0) and the failing step (a float: exact below 2^53).

**Bit for bit.** Each lane's arithmetic is that of ``run``: the same operations in the
same order, with neither fast-math nor floating-point contraction (so no FMA forms that
a scalar loop would not form), and IEEE add/mul/div/sqrt are correctly rounded in a
vector lane exactly as in a scalar register. ``rk_lanes`` is compiled with numba's
``error_model="numpy"`` (no division-by-zero branch to an exception): it changes nothing
where ``run`` does not raise, and a live lane computes only what ``run`` computes.
Tested: every lane equals its single run, for any grouping and worker count
(``tests/unit/test_lanes.py``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

#: lanes per block: one AVX-512 register of float64 (two AVX2 registers)
BLOCK = 8


def jit_lanes(func: F) -> F:
    """Compile a lane loop: nopython, ``error_model="numpy"``, cached like every kernel function.

    The error model is the one difference from :func:`ehservo._jit.jit` (see the module docstring).
    """
    from ehservo import _jit

    if os.environ.get("EHSERVO_DISABLE_JIT", "") not in ("", "0"):
        func.py_func = func  # type: ignore[attr-defined]
        return func
    import numba

    dispatcher = numba.njit(nogil=True, error_model="numpy")(func)
    return _jit._attach_cache(dispatcher)


def block_layout(n: int, n_par: int) -> dict[str, int]:
    """Offsets (in floats) of the rows of a lane block, and its size (``"size"``)."""
    B = BLOCK
    out = {"y": 0, "y_init": n * B, "lim": 2 * n * B, "p": 3 * n * B}
    out["u"] = out["p"] + n_par * B
    out["alive"] = out["u"] + B
    out["fail"] = out["alive"] + B
    out["size"] = out["fail"] + B
    return out


def rk_lanes_source(n: int, n_par: int, has_project: bool, stages: list[str]) -> list[str]:
    """Lines of ``rk_lanes``, for the plant's step module (names from it: ``_Vec``, ``_f``, ``_project``).

    ``stages`` are the tableau's stage lines of ``rk_step`` for a loop body (inputs ``y, u, F, h, p``,
    8-space indent, the last one ``y = (...)``, from :func:`ehservo.sim.kernel.step_source`). Why not
    a call to the inlined ``rk_step``: numba's inliner deep-copies the callee's IR block by block, each with
    the whole variable scope, and the stages' IR already holds the plant inlined once per stage
    (~4 s of a cold ``rk_lanes``).
    """
    B = BLOCK
    o = block_layout(n, n_par)
    oy, oi, ol, op, ou, oa, of = (o[k] for k in ("y", "y_init", "lim", "p", "u", "alive", "fail"))
    vec_l = ", ".join(f"w[{op + j * B} + l]" for j in range(n_par))
    y_l = ", ".join(f"w[{oy + q * B} + l]" for q in range(n))
    L: list[str] = [
        "", f"BLOCK = {B}", f"BLOCK_SIZE = {o['size']}", "",
        "", "@jit_lanes",
        "def rk_lanes(w, F, h, i1):",
        "    # one integration step of every lane of a block; the loop body is branch-free (selects)",
        f"    for l in range({B}):",
        f"        p = _Vec({vec_l})",
        f"        a = w[{oa} + l] != 0.0",
        f"        ya = ({y_l},)",
        f"        yi = ({', '.join(f'w[{oi + q * B} + l]' for q in range(n))},)",
        f"        y = ({', '.join(f'ya[{q}] if a else yi[{q}]' for q in range(n))},)",
        f"        u = w[{ou} + l]",
        *stages,
    ]
    if has_project:
        L.append("        y = _project(y, p)")
    ok = " & ".join(f"(abs(y[{q}]) <= w[{ol + q * B} + l])" for q in range(n))
    L += [f"        ok = {ok}  # NaN fails every comparison"]
    L += [f"        w[{oy + q * B} + l] = y[{q}] if a else ya[{q}]" for q in range(n)]
    L += [
        f"        f0 = w[{of} + l]",
        f"        w[{of} + l] = i1 if (a and not ok) else f0",
        f"        w[{oa} + l] = 1.0 if (a and ok) else 0.0",
        "",
    ]
    return L


def run_lanes_source(n: int, n_par: int, n_laws: int, aborted: int, diverged: int, completed: int) -> list[str]:
    """Lines of ``run_lanes``, for the kernel module (``rk_lanes`` imported from the plant's step module)."""
    B = BLOCK
    o = block_layout(n, n_par)
    oy, oi, ol, op, ou, oa, of = (o[k] for k in ("y", "y_init", "lim", "p", "u", "alive", "fail"))
    vec_l = ", ".join(f"w[{op + j * B} + l]" for j in range(n_par))
    y_l = ", ".join(f"w[{oy + q * B} + l]" for q in range(n))
    law_args = "".join(f", P{i}, S{i}" for i in range(n_laws))
    law_lane = "".join(f", P{i}, S{i}[lane]" for i in range(n_laws))
    views = "".join(f", vs[{i + 2}]" for i in range(n_laws))
    L = [
        "", "",
        "@jit",
        f"def run_lanes(Y0, PV, UMAX, sp, SS{law_args}, ref, f_ext, h, n_sub, n_samples, log_every, LIM, LOG,",
        "              SIG, abort, NLOG, FAIL, STATUS, YF, ACC, JCOLS, JK, JPLAN, JMV, LC):",
        "    # lane l: the run() of row l of every per-lane array (see ehservo.sim.lanes); with ACC (judge)",
        "    # each logged row goes to the lane's one scratch row and ehservo.sim.judge.accumulate",
        "    n_lanes = Y0.shape[0]",
        "    judge = ACC.shape[1] > 0",
        f"    n_blocks = (n_lanes + {B - 1}) // {B}",
        f"    W = np.zeros((n_blocks, {o['size']}))",
        f"    for lane in range(n_blocks * {B}):",
        "        src = lane if lane < n_lanes else 0  # padding lanes: a copy of lane 0, dead from the start",
        f"        w = W[lane // {B}]",
        f"        l = lane % {B}",
        f"        for q in range({n}):",
        f"            w[{oy} + q * {B} + l] = Y0[src, q]",
        f"            w[{oi} + q * {B} + l] = Y0[src, q]",
        f"            w[{ol} + q * {B} + l] = LIM[src, q]",
        f"        for j in range({n_par}):",
        f"            w[{op} + j * {B} + l] = PV[src, j]",
        f"        w[{oa} + l] = 1.0 if lane < n_lanes else 0.0",
        f"        w[{of} + l] = -1.0",
        "    UPREV = np.zeros(n_lanes)",
        "    n_rows = JPLAN.shape[0] if judge else LOG.shape[1]",
        "    to_log = 0",
        "    for k in range(n_samples + 1):",
        "        if abort[0] != 0:",
        "            for lane in range(n_lanes):",
        f"                STATUS[lane] = {aborted}",
        "            return",
        "        i0 = k * n_sub",
        "        live = 0",
        "        for lane in range(n_lanes):",
        f"            w = W[lane // {B}]",
        f"            l = lane % {B}",
        f"            if w[{oa} + l] == 0.0:",
        "                continue",
        "            live += 1",
        f"            y = ({y_l},)",
        f"            p = _Vec({vec_l})",
        "            o = _out(y, f_ext[i0], p)",
        "            sig = SIG[lane]",
        "            vs = sig_views(sig)",
        "            sv = ss_views(SS[lane])",
        f"            u_cmd = ctrl_step_views(k, o, ref[k], UPREV[lane], w[{ou} + l], sp, sv[0], sv[1], sig, vs[0],"
        f" vs[1]{views}{law_lane})",
        "            UPREV[lane] = u_cmd",
        "            u = _actuate(sp.chain, sv[0], u_cmd, UMAX[lane])",
        f"            w[{ou} + l] = u",
        "            if to_log == 0 and NLOG[lane] < n_rows:",
        "                row = LOG[lane, 0 if judge else NLOG[lane]]",
        "                log_row(row, i0 * h, ref[k], y, o, u, f_ext[i0], sig)",
        "                if judge:",
        "                    _judge(ACC[lane], NLOG[lane], row, JCOLS, JK[lane], JPLAN, JMV, LC[lane])",
        "                NLOG[lane] += 1",
        "        if k == n_samples or live == 0:",
        "            break",
        "        for j in range(n_sub):",
        "            i = i0 + j",
        "            if to_log == 0:",
        "                if j > 0:",
        "                    for lane in range(n_lanes):",
        f"                        w = W[lane // {B}]",
        f"                        l = lane % {B}",
        f"                        if w[{oa} + l] != 0.0 and NLOG[lane] < n_rows:",
        f"                            y = ({y_l},)",
        f"                            p = _Vec({vec_l})",
        "                            o = _out(y, f_ext[i], p)",
        "                            row = LOG[lane, 0 if judge else NLOG[lane]]",
        f"                            log_row(row, i * h, ref[k], y, o, w[{ou} + l], f_ext[i], SIG[lane])",
        "                            if judge:",
        "                                _judge(ACC[lane], NLOG[lane], row, JCOLS, JK[lane], JPLAN, JMV, LC[lane])",
        "                            NLOG[lane] += 1",
        "                to_log = log_every",
        "            to_log -= 1",
        "            for b in range(n_blocks):",
        "                rk_lanes(W[b], f_ext[i], h, float(i + 1))",
        "    for lane in range(n_lanes):",
        f"        w = W[lane // {B}]",
        f"        l = lane % {B}",
        f"        dead = w[{oa} + l] == 0.0",
        f"        FAIL[lane] = int(w[{of} + l]) if dead else -1",
        f"        STATUS[lane] = {diverged} if dead else {completed}",
        f"        for q in range({n}):",
        f"            YF[lane, q] = w[{oy} + q * {B} + l]",
        "",
    ]
    return L
