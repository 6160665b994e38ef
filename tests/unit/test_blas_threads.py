"""A study's worker runs its chunks with one BLAS thread, and restores the counts after."""

from __future__ import annotations

import sys
import types

from threadpoolctl import threadpool_info

import ehservo.study.execution as ex


def _blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_one_blas_thread_inside_and_the_previous_counts_after() -> None:
    before = _blas_threads()
    assert before, "numpy's BLAS is loaded, so there is something to limit"
    with ex.single_threaded_blas():
        assert set(_blas_threads()) == {1}
    assert _blas_threads() == before
    with ex.single_threaded_blas():  # the kept controller limits the same libraries again
        assert set(_blas_threads()) == {1}
    assert _blas_threads() == before


def test_the_kept_controller_is_scanned_again_after_an_import() -> None:
    with ex.single_threaded_blas():
        pass
    kept = ex._BLAS_CONTROLLER
    with ex.single_threaded_blas():
        pass
    assert ex._BLAS_CONTROLLER is kept  # no new scan when nothing was imported
    sys.modules["_ehservo_probe_module"] = types.ModuleType("_ehservo_probe_module")
    try:
        with ex.single_threaded_blas():
            pass
        assert ex._BLAS_CONTROLLER is not kept
    finally:
        del sys.modules["_ehservo_probe_module"]
