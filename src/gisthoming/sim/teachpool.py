"""A teach run's frames rendered and reduced to gist maps in worker processes.

The teach drive follows the waypoints on ground truth, so its poses do not depend on what the
camera sees: they can be driven first and their frames rendered afterwards, out of order and
in parallel. :func:`teach_maps` sends the poses, in chunks, to ``jobs`` local processes
(``spawn``: MuJoCo's GL contexts do not survive a fork), each of which builds the world once,
renders every pose of its chunks and computes the frame's gist maps
(:meth:`~gisthoming.gist.GistExtractor.maps`); the maps come back in the order of the poses,
for :meth:`~gisthoming.teach.Teacher.add_maps`. Rendering is deterministic, so the route is
the one a serial teach run gives, array for array.
"""

from __future__ import annotations

import atexit
import concurrent.futures as cf
import multiprocessing
import time
from collections.abc import Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import GistConfig, ImageConfig
from gisthoming.gist import GistExtractor
from gisthoming.gistmaps import GistMaps
from gisthoming.preprocess import working_image
from gisthoming.sim.engine import CameraConfig, SceneSource, Simulator
from gisthoming.sim.errors import SimulationError
from gisthoming.sim.robot import Pose

#: Poses per task sent to a worker (large enough that a task outweighs its messages).
CHUNK = 48


@dataclass(frozen=True)
class MapsJob:
    """What a worker needs to render a teach run's frames and compute their gist maps."""

    scene: SceneSource
    camera: CameraConfig
    rows: tuple[int, int] | None
    image: ImageConfig
    gist: GistConfig
    window_height: int


@dataclass(frozen=True)
class FrameMaps:
    """One rendered frame, reduced: its gist maps and the frame's ``(width, height)``."""

    maps: GistMaps
    input_size: tuple[int, int]


# The worker's world and extractor, built once by the pool's initializer, or why it could not.
_worker: tuple[Simulator, GistExtractor, ImageConfig] | SimulationError | None = None


def _install(job: MapsJob) -> None:
    global _worker
    try:
        sim = Simulator(job.scene, job.camera, rows=job.rows)
    except SimulationError as exc:  # raised by the tasks: one message, in the caller
        _worker = exc
        return
    atexit.register(sim.close)
    _worker = (sim, GistExtractor(job.image, job.gist, job.window_height), job.image)


def _chunk_maps(poses: NDArray[np.float64]) -> tuple[list[FrameMaps], float, float]:
    """Render each ``(x, y, yaw)`` row and compute its maps; seconds rendering and computing."""
    assert _worker is not None, "the pool's initializer builds the world"
    if isinstance(_worker, SimulationError):
        raise _worker
    sim, extractor, image_cfg = _worker
    out, render_s, maps_s = [], 0.0, 0.0
    for x, y, yaw in poses:
        sim.set_pose(Pose(float(x), float(y), float(yaw)))
        t0 = time.perf_counter()
        frame = sim.render()
        t1 = time.perf_counter()
        working, _ = working_image(frame, image_cfg)
        out.append(FrameMaps(extractor.maps(working), (int(frame.shape[1]),
                                                       int(frame.shape[0]))))
        render_s += t1 - t0
        maps_s += time.perf_counter() - t1
    return out, render_s, maps_s


def teach_maps(job: MapsJob, poses: Sequence[Pose], jobs: int
               ) -> Iterator[tuple[FrameMaps, float, float]]:
    """The gist maps of the frames at ``poses``, in their order, computed by ``jobs`` processes.

    Yields each frame's :class:`FrameMaps` with the seconds its worker spent rendering and
    computing it (a chunk's times shared evenly among its frames).

    Raises
    ------
    ValueError
        If ``jobs`` < 1.
    SimulationError
        If a worker cannot build the world or its renderer, or the workers stop.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    rows = np.asarray([p.as_array() for p in poses], dtype=np.float64).reshape(-1, 3)
    chunks = [rows[k:k + CHUNK] for k in range(0, len(rows), CHUNK)]
    if not chunks:
        return
    with cf.ProcessPoolExecutor(max_workers=min(jobs, len(chunks)),
                                mp_context=multiprocessing.get_context("spawn"),
                                initializer=_install, initargs=(job,)) as pool:
        try:
            for frames, render_s, maps_s in pool.map(_chunk_maps, chunks):
                n = max(1, len(frames))
                for f in frames:
                    yield f, render_s / n, maps_s / n
        except BrokenProcessPool:
            raise SimulationError(
                f"the processes rendering the teach run of world {job.scene.name!r} stopped; "
                "--jobs 1 renders it in this process") from None
