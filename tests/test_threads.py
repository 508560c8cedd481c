"""gisthoming.threads: a step runs on one BLAS and one OpenCV thread, and gives them back."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from gisthoming.threads import one_thread, single_threaded


def _blas_threads() -> set[int]:
    return {int(p["num_threads"]) for p in threadpool_info() if p["user_api"] == "blas"}


def test_a_step_runs_on_one_thread_and_restores_the_pools() -> None:
    np.ones((4, 4)) @ np.ones((4, 4))  # BLAS loaded
    cv_before = cv2.getNumThreads()
    with threadpool_limits(limits=3, user_api="blas"):
        cv2.setNumThreads(3)
        try:
            assert _blas_threads() == {3} and cv2.getNumThreads() == 3
            with one_thread():
                assert _blas_threads() == {1} and cv2.getNumThreads() == 1
                with one_thread():  # nested: still one, and the outer keeps its limit
                    assert _blas_threads() == {1}
                assert _blas_threads() == {1} and cv2.getNumThreads() == 1
            assert _blas_threads() == {3} and cv2.getNumThreads() == 3
        finally:
            cv2.setNumThreads(cv_before)


def test_the_decorator_limits_and_restores_even_on_an_error() -> None:
    seen: list[set[int]] = []

    @single_threaded
    def work(fail: bool) -> int:
        seen.append(_blas_threads())
        if fail:
            raise ValueError("boom")
        return 7

    with threadpool_limits(limits=2, user_api="blas"):
        assert work(False) == 7
        with pytest.raises(ValueError, match="boom"):
            work(True)
        assert _blas_threads() == {2}
    assert seen == [{1}, {1}]
