"""Signals in every phase of a command: SIGTERM as Ctrl-C, and no interrupt halfway through critical code.

Standard library only (here, not in :mod:`ehservo.study`, whose package imports take
seconds), so that :func:`ehservo.cli.main` installs the SIGTERM handler
before it imports anything heavy (building the parser imports every command, ~1.5 s, and
a ``kill`` in that time must end like one later on: exit 130 and one line).

An interrupt is an exception raised wherever the main thread happens to be. Two places
must not be left halfway: an import (an extension module half-initialised when the
interrupt arrived aborted the interpreter, "Fatal Python error", exit -6) and the start
of pool workers (a worker forked but not yet registered with its pool was never
terminated, and the interpreter then waited for it forever at exit). SIGTERM's handler
postpones itself out of those (:func:`_interrupt_when_safe`), and so does Ctrl-C inside
:func:`sigterm_as_interrupt` (the engine runs long kernels interruptibly under either
handler, :func:`raises_interrupt`); code that must not stop halfway also holds both with
:func:`interrupts_deferred` (imports of every command and registry, worker start, kernel
compilation, figure imports).
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["DEFER_S", "interrupts_deferred", "raises_interrupt", "sigterm_as_interrupt"]

#: Code that an exception must not stop halfway: an import (an extension module
#: half-initialised when the interrupt arrived can abort the interpreter, "Fatal Python
#: error", exit -6) and the start of pool workers (a worker forked but not yet
#: registered with its pool was never terminated, and the interpreter then waited for it
#: forever at exit).
_CRITICAL_FILES = frozenset({"<frozen importlib._bootstrap>", "<frozen importlib._bootstrap_external>"})
_CRITICAL_FUNCTIONS = frozenset({"_launch_processes", "_spawn_process", "_adjust_process_count", "_launch",
                                 "_start_executor_manager_thread"})
#: an interrupt that arrives in critical code is checked again after this long [s]
DEFER_S = 0.02


def _swallowing(code: Any, gc_callbacks: frozenset[Any]) -> bool:
    """Code where Python ignores an exception (prints "Exception ignored in" and goes on).

    A weakref callback or a finaliser run by the garbage collector, a ``__del__``, a
    callback in :data:`gc.callbacks` (hypothesis registers one), and llvmlite's ctypes
    callbacks during a compilation: a KeyboardInterrupt raised there is lost and its
    traceback printed, so it waits until that code is over. Likewise numba's unpickling of
    a compiled function's constants, which compiled code calls back into Python for on its
    first run: an exception raised there comes out of the compiled call as "SystemError:
    CPUDispatcher(...) returned a result with an exception set" (seen in a slow compare
    interrupt trial), not as the interrupt.
    """
    filename = code.co_filename
    return (code.co_name == "__del__" or code in gc_callbacks
            or filename.endswith(("weakref.py", "_weakrefset.py"))
            or f"llvmlite{os.sep}" in filename
            or filename.endswith(f"numba{os.sep}core{os.sep}serialize.py"))


def _in_critical_code(frame: Any) -> bool:
    gc_callbacks = frozenset(getattr(getattr(cb, "__func__", cb), "__code__", None) for cb in gc.callbacks)
    while frame is not None:
        code = frame.f_code
        if code.co_filename in _CRITICAL_FILES or _swallowing(code, gc_callbacks):
            return True
        if code.co_name in _CRITICAL_FUNCTIONS and ("multiprocessing" in code.co_filename
                                                   or "concurrent" in code.co_filename):
            return True
        frame = frame.f_back
    return False


def _interrupt_when_safe(signum: int, frame: Any) -> None:
    """SIGTERM's handler: KeyboardInterrupt, now or, in critical code, as soon as it is over."""
    if _in_critical_code(frame):
        # postponed, never dropped: SIGALRM runs this check again shortly
        signal.signal(signal.SIGALRM, _interrupt_when_safe)
        signal.setitimer(signal.ITIMER_REAL, DEFER_S)
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM (``kill``, a batch system's time limit) is Ctrl-C: KeyboardInterrupt.

    So a terminated study stops its workers and writes nothing half-done, and exits with
    the interrupt status. One that arrives during an import or while pool workers start
    is raised as soon as that is over (:func:`_interrupt_when_safe`). Ctrl-C gets the
    same handler where it has Python's own (not where it is ignored, as in pool workers):
    Python's handler raised KeyboardInterrupt inside llvmlite's ctypes callbacks while a
    kernel compiled, where it was swallowed ("Exception ignored on calling ctypes callback
    function") and the command went on. Only in the main thread (signal handlers cannot be
    set elsewhere).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _interrupt_when_safe)}
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, _interrupt_when_safe)
    hook = sys.unraisablehook
    sys.unraisablehook = _redeliver(hook)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        for s, handler in previous.items():
            signal.signal(s, handler)
        with contextlib.suppress(ValueError, OSError):
            signal.setitimer(signal.ITIMER_REAL, 0.0)


def _redeliver(hook: Any) -> Any:
    """``sys.unraisablehook`` that raises a swallowed interrupt again instead of printing it.

    The safety net behind :func:`_in_critical_code`, which can only name the swallowing code
    it knows: a weakref callback is any library's function (matplotlib's transform tree
    drops children from one; a SIGTERM landed there in a slow tune interrupt trial and was
    printed as "Exception ignored in: <function TransformNode.set_children...>" with its
    traceback, and lost). Python hands every exception it must ignore to this hook; a
    KeyboardInterrupt among them is the user's interrupt, so it is raised again, as the
    postponed one is, once the callback is over.
    """
    def redeliver(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            with contextlib.suppress(ValueError, OSError):
                signal.signal(signal.SIGALRM, _interrupt_when_safe)
                signal.setitimer(signal.ITIMER_REAL, DEFER_S)
                return
        hook(unraisable)

    return redeliver


def raises_interrupt(handler: Any) -> bool:
    """Whether ``handler`` turns Ctrl-C into KeyboardInterrupt (Python's own, or :func:`sigterm_as_interrupt`'s)."""
    return handler is signal.default_int_handler or handler is _interrupt_when_safe


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Within the block Ctrl-C and SIGTERM are held, and raised as KeyboardInterrupt when it ends.

    For code that must not stop halfway where Ctrl-C has Python's own handler (the engine
    runs long kernels interruptibly only under exactly that handler, so it cannot be
    replaced for good): imports, the start of pool workers, and compiling or loading a
    kernel (numba's C callbacks swallow a KeyboardInterrupt: "Exception ignored", and the
    command went on to exit 0). Only in the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        pending.append(signum)

    # a signal this process ignores (a pool worker's Ctrl-C) stays ignored
    previous = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)
                if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if pending:
            raise KeyboardInterrupt
