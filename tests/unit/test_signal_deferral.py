"""SIGTERM as KeyboardInterrupt waits until code that would swallow it is over (issue 20, signals in every phase)."""

from __future__ import annotations

import gc
import os
import signal
import sys
import time

import pytest

from ehservo._signals import raises_interrupt, sigterm_as_interrupt


class _Finalised:
    """An object whose finaliser receives the SIGTERM (as a weakref callback or a gc finaliser would)."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(3):
            time.sleep(0.001)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_a_sigterm_inside_a_finaliser_is_raised_after_it(capsys: pytest.CaptureFixture[str]) -> None:
    raised = False
    with sigterm_as_interrupt():
        try:
            obj = _Finalised()
            del obj
            gc.collect()
            for _ in range(500):  # the postponed check runs again after DEFER_S
                time.sleep(0.001)
        except KeyboardInterrupt:
            raised = True
    assert raised
    assert "Exception ignored" not in capsys.readouterr().err


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_a_sigterm_inside_a_gc_callback_is_raised_after_it(capsys: pytest.CaptureFixture[str]) -> None:
    """hypothesis registers a gc callback; the postponed interrupt once landed in it and was lost (CI)."""
    def callback(phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(3):
                time.sleep(0.001)

    raised = False
    gc.callbacks.append(callback)
    try:
        with sigterm_as_interrupt():
            try:
                gc.collect()
                gc.callbacks.remove(callback)
                for _ in range(500):
                    time.sleep(0.001)
            except KeyboardInterrupt:
                raised = True
    finally:
        if callback in gc.callbacks:
            gc.callbacks.remove(callback)
    assert raised
    assert "Exception ignored" not in capsys.readouterr().err


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_a_ctrl_c_inside_a_finaliser_is_raised_after_it(capsys: pytest.CaptureFixture[str]) -> None:
    """The slow tune trial: Python's own Ctrl-C handler raised inside llvmlite's ctypes callback (swallowed)."""
    class _Interrupted:
        def __del__(self) -> None:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(3):
                time.sleep(0.001)

    raised = False
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with sigterm_as_interrupt():
            assert raises_interrupt(signal.getsignal(signal.SIGINT))  # the engine still runs kernels interruptibly
            try:
                obj = _Interrupted()
                del obj
                gc.collect()
                for _ in range(500):
                    time.sleep(0.001)
            except KeyboardInterrupt:
                raised = True
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, previous)
    assert raised
    assert "Exception ignored" not in capsys.readouterr().err


def test_an_ignored_ctrl_c_stays_ignored() -> None:
    """A pool worker ignores Ctrl-C (its parent stops it): the block must not turn it back on."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with sigterm_as_interrupt():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_numbas_unpickling_of_constants_is_code_an_interrupt_waits_for() -> None:
    """The slow compare trial: a Ctrl-C raised in numba's _numba_unpickle, which compiled code calls on its
    first run, came out of the compiled call as a SystemError, not as the interrupt."""
    import gc

    import numba.core.serialize as numba_serialize

    from ehservo import _signals

    code = numba_serialize._numba_unpickle.__code__
    assert _signals._swallowing(code, frozenset(gc.callbacks))
    assert not _signals._swallowing(test_numbas_unpickling_of_constants_is_code_an_interrupt_waits_for.__code__,
                                    frozenset())


class _Referent:
    """An object whose weakref callback (any library's function, unknown to ehservo) receives the signal."""


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupt_in_an_unknown_weakref_callback_is_raised_after_it(
        signum: int, capsys: pytest.CaptureFixture[str]) -> None:
    """matplotlib's transform tree drops children in a weakref callback; a SIGTERM that landed there in a slow
    tune interrupt trial was printed as "Exception ignored in: <function ...>" with a traceback, and lost."""
    import weakref

    def callback(_ref: object) -> None:
        # the handler runs inside the callback (Python checks for signals between bytecodes here)
        os.kill(os.getpid(), signum)
        for _ in range(3):
            time.sleep(0.001)

    raised = False
    hook = sys.unraisablehook
    with sigterm_as_interrupt():
        try:
            obj = _Referent()
            ref = weakref.ref(obj, callback)
            del obj  # the callback runs now, from the deallocation, where an exception cannot propagate
            for _ in range(500):
                time.sleep(0.001)
        except KeyboardInterrupt:
            raised = True
    assert raised and ref() is None
    err = capsys.readouterr().err
    assert "Exception ignored" not in err and "Traceback" not in err, err
    assert sys.unraisablehook is hook  # restored when the block ends
