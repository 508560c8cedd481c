"""One thread per frame step: gisthoming's hot paths keep BLAS and OpenCV off their thread pools.

A teach or repeat step works on small arrays (a 600x200 image, descriptors of a few thousand
values, matrices of a few components), where a BLAS or OpenCV thread pool costs more in
wake-ups than it gains. Worse, the pools' threads spin while they wait: beside a renderer or
another process on a two-core robot computer they take the cores those need, and a 6 ms step
became 30 ms inside the simulator. So :func:`one_thread` runs a step with the pools limited to
one thread (:mod:`threadpoolctl` for BLAS, ``cv2.setNumThreads`` for OpenCV) and gives them
back their sizes afterwards: outside the steps the process keeps its own settings, and no
environment variable is needed. (The pools' sizes are process-wide: another thread's BLAS call
made while a step runs is single-threaded too.) scipy.fft is always called with ``workers=1``.

Nested calls limit once; the limit costs about 15 microseconds a step.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, ParamSpec, TypeVar

import cv2

P = ParamSpec("P")
R = TypeVar("R")

_state = threading.local()
_controller: Any = None
_controller_lock = threading.Lock()


def _blas() -> Any:
    """The process's :class:`threadpoolctl.ThreadpoolController` (made on first use)."""
    global _controller
    with _controller_lock:
        if _controller is None:
            from threadpoolctl import ThreadpoolController

            _controller = ThreadpoolController()
        return _controller


@contextmanager
def one_thread() -> Iterator[None]:
    """Run the body with BLAS and OpenCV limited to one thread (restored afterwards)."""
    if getattr(_state, "depth", 0):
        _state.depth += 1
        try:
            yield
        finally:
            _state.depth -= 1
        return
    _state.depth = 1
    cv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with _blas().limit(limits=1, user_api="blas"):
            yield
    finally:
        cv2.setNumThreads(cv_threads)
        _state.depth = 0


def single_threaded(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorator: run ``fn`` inside :func:`one_thread`."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with one_thread():
            return fn(*args, **kwargs)

    return wrapper
