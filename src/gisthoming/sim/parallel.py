"""Repeat trials in parallel: local worker processes, or a Dask cluster.

A trial depends only on the taught route, the repeat world, the trial settings, the seed and
its index (its random stream is ``default_rng((seed, index + 1))``, see
:func:`~gisthoming.sim.runs.repeat_trial`), so trials run anywhere give the numbers a serial run
gives. :class:`TrialJob` is what a worker needs; each worker process (each worker thread, under
Dask) builds the repeat world once and keeps it for the job's further trials.

- :func:`local_trials`: ``jobs`` processes of this machine (``concurrent.futures`` with the
  ``spawn`` start method: MuJoCo's GL contexts do not survive a fork).
- :func:`dask_trials`: the workers of a Dask distributed cluster (``distributed.Client``); the
  job is sent to every worker once. Needs the ``cluster`` extra and gisthoming installed on the
  workers; a ``--world`` file must lie at the same path on them.
"""

from __future__ import annotations

import atexit
import concurrent.futures as cf
import multiprocessing
import os
import re
import threading
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from gisthoming.config import RepeatConfig
from gisthoming.errors import GisthomingError
from gisthoming.sim.engine import SceneSource, Simulator
from gisthoming.sim.runs import TeachRun, Trial, TrialConfig, repeat_trial


@dataclass(frozen=True)
class TrialJob:
    """Everything a worker needs to repeat trials of one taught route.

    Attributes
    ----------
    scene : SceneSource
        The repeat world.
    taught : TeachRun
        The route as saved and loaded, with its ground-truth path.
    trial : TrialConfig
    seed : int
    repeat : RepeatConfig or None
        Overrides the route's repeat settings.
    rows : (int, int) or None
        The camera rows to render (``Simulator(rows=...)``; None: all).
    key : str
        Names the job in the workers' caches of built worlds.
    """

    scene: SceneSource
    taught: TeachRun
    trial: TrialConfig
    seed: int
    repeat: RepeatConfig | None = None
    rows: tuple[int, int] | None = None
    key: str = field(default_factory=lambda: uuid.uuid4().hex)


def default_jobs() -> int:
    """The CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


# Built worlds of this process, per thread (a GL context belongs to the thread that made it).
_worlds = threading.local()
_all_sims: list[Simulator] = []


def _close_all() -> None:
    for sim in _all_sims:
        sim.close()


atexit.register(_close_all)


def _simulator(job: TrialJob) -> Simulator:
    if not hasattr(_worlds, "sims"):
        _worlds.sims = {}
    cache: dict[str, Simulator] = _worlds.sims
    sim = cache.get(job.key)
    if sim is None:
        for old in cache.values():  # one job at a time per thread: free the last world
            old.close()
            _all_sims.remove(old)  # a long-lived worker (a sweep) keeps no closed worlds
        cache.clear()
        sim = Simulator(job.scene, job.trial.camera, rows=job.rows)
        cache[job.key] = sim
        _all_sims.append(sim)
    return sim


def run_trial(job: TrialJob, index: int) -> Trial:
    """Repeat trial ``index`` of ``job`` in this process (the worker's task)."""
    return repeat_trial(_simulator(job), job.taught, job.trial, index=index, seed=job.seed,
                        repeat=job.repeat)


# The job of a local worker process, sent once by the pool's initializer.
_installed: TrialJob | None = None


def _install(job: TrialJob) -> None:
    global _installed
    _installed = job


def _run_installed(index: int) -> Trial:
    assert _installed is not None
    return run_trial(_installed, index)


def require_distributed() -> Any:
    """The ``distributed`` module, or a :class:`GisthomingError` saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise GisthomingError(
            "--scheduler needs Dask distributed: pip install 'gisthoming[cluster]'"
        ) from None
    return distributed


#: ``[scheme://]host:port``, the host a name, an IPv4 address or a bracketed IPv6 address.
_ADDRESS = re.compile(r"^(?:[a-z][a-z0-9+]*://)?(?:\[[0-9A-Fa-f:.]+\]|[^:/\s\[\]]+):\d{1,5}$")


def connect(scheduler: str, timeout_s: float = 10.0) -> Any:
    """A ``distributed.Client`` of the scheduler at ``scheduler`` (close it when done).

    Raises
    ------
    GisthomingError
        If ``distributed`` is missing or the scheduler does not answer within ``timeout_s``.
    """
    distributed = require_distributed()
    if not _ADDRESS.match(scheduler):
        raise GisthomingError(f"a Dask scheduler address is [tcp://]HOST:PORT (e.g. "
                              f"tcp://10.0.0.5:8786), got {scheduler!r}")
    try:
        return distributed.Client(scheduler, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise GisthomingError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None


class ParallelTrials:
    """Trials started elsewhere: in ``jobs`` local processes, or on a Dask cluster.

    The trials are submitted when the object is made, so this process can run a trial of its
    own meanwhile; iterating yields each trial as it ends. Use it as a context manager: leaving
    it cancels what has not run and stops the workers.

    Parameters
    ----------
    job : TrialJob
    indices : iterable of int
        The trials to run.
    jobs : int
        Local worker processes (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``).

    Raises
    ------
    GisthomingError
        If ``distributed`` is missing or the scheduler does not answer.
    ValueError
        If ``jobs`` < 1.
    """

    def __init__(self, job: TrialJob, indices: Iterable[int], *, jobs: int = 1,
                 scheduler: str | None = None, connect_timeout_s: float = 10.0) -> None:
        todo = list(indices)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._client: Any = None
        self._futures: list[Any] = []
        self._as_completed: Callable[[list[Any]], Iterable[Any]] = cf.as_completed
        if scheduler is not None:
            distributed = require_distributed()
            self._client = client = connect(scheduler, connect_timeout_s)
            self._as_completed = lambda fs: distributed.as_completed(fs, loop=client.loop)
            if todo:
                shared = self._client.scatter(job, broadcast=True)
                self._futures = [self._client.submit(run_trial, shared, k, pure=False)
                                 for k in todo]
            return
        if jobs < 1:
            raise ValueError(f"jobs must be >= 1, got {jobs}")
        if todo:
            self._pool = cf.ProcessPoolExecutor(
                max_workers=min(jobs, len(todo)), mp_context=multiprocessing.get_context("spawn"),
                initializer=_install, initargs=(job,))
            self._futures = [self._pool.submit(_run_installed, k) for k in todo]

    def __iter__(self) -> Iterator[Trial]:
        for f in self._as_completed(self._futures):
            yield f.result()

    def close(self) -> None:
        """Cancel the trials that have not run; stop the workers (or the client)."""
        for f in self._futures:
            f.cancel()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> ParallelTrials:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
