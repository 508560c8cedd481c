"""Speed benchmark: per-frame teach and repeat steps at 640x480, against a reference.

The reference is the straightforward implementation of the same step
(``GistConfig(mode="exact")``: one full-size complex inverse FFT per filter, every pixel
averaged) with everything else unchanged. Frames are rendered by :mod:`gisthoming.synthetic`
so the benchmark needs no data. Run on one thread: ``gisthoming bench`` starts this module in a
child process with the BLAS/OpenMP thread counts set to 1 (scipy.fft is always called with
``workers=1``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import Config, GistConfig
from gisthoming.gistmaps import GistMaps
from gisthoming.repeat import Repeater
from gisthoming.routefile import route_size_report, save_route
from gisthoming.synthetic import CorridorWorld, repeat_run, teach_run
from gisthoming.teach import Teacher

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _time(fn: Callable[[], object], repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def _frames(n: int) -> tuple[list[NDArray[np.uint8]], list[NDArray[np.uint8]]]:
    corridor = CorridorWorld(length_m=6.0, seed=3).build()
    step = 5.0 / max(1, n - 1)
    taught = teach_run(corridor, step_m=step, start_m=0.5, end_m=5.5, width=640, height=480)
    again = repeat_run(corridor, step_m=step, start_m=0.5, end_m=5.5, width=640, height=480)
    return list(taught.frames), list(again.frames)


def _teach_and_repeat(
    config: Config, taught: Sequence[NDArray[np.uint8]], again: Sequence[NDArray[np.uint8]],
    repeat_frames: int, *, motion_step_m: float | None = None,
) -> dict[str, Any]:
    """Teach and repeat the frames, timing every step.

    ``motion_step_m``: record the motion (that many metres per frame at 10 Hz) and tell the
    Repeater the same distance per frame (its progress belief).
    """
    teacher = Teacher(config)
    teach_ms = [0.0] * len(taught)
    for k, frame in enumerate(taught):
        t0 = time.perf_counter()
        if motion_step_m is None:
            teacher.add(frame)
        else:
            teacher.add(frame, timestamp=0.1 * k, forward_speed=motion_step_m / 0.1)
        teach_ms[k] = (time.perf_counter() - t0) * 1e3
    route = teacher.finish()
    repeater = Repeater(route)
    frames = list(again)[:repeat_frames]
    repeater.step(frames[0])  # warm-up
    repeater.reset()
    repeat_ms = []
    for k, frame in enumerate(frames):
        t0 = time.perf_counter()
        repeater.step(frame, travelled=None if motion_step_m is None or k == 0 else motion_step_m)
        repeat_ms.append((time.perf_counter() - t0) * 1e3)
    return {"route": route, "teach_ms": teach_ms[1:], "repeat_ms": repeat_ms,
            "uses_motion": repeater.uses_motion}


def run_benchmark(frames: int = 60, reference_frames: int = 12) -> dict[str, Any]:
    """Measure and return the figures (see module docstring for what is timed).

    Parameters
    ----------
    frames : int
        Frames taught and repeated by gisthoming's default configuration.
    reference_frames : int
        Frames repeated by the reference implementation (it is slow).
    """
    taught, again = _frames(frames)
    cfg = Config()
    fast = _teach_and_repeat(cfg, taught, again, len(again))
    # The same with recorded motion: the progress belief (repeat.progress_belief) on.
    moving = _teach_and_repeat(cfg, taught, again, len(again),
                               motion_step_m=5.0 / max(1, len(taught) - 1))
    if not moving["uses_motion"]:
        raise RuntimeError("the benchmark route with recorded motion did not use it")
    # Without any progress belief: the thesis's local window.
    window = _teach_and_repeat(cfg.replace(**{"repeat.progress_belief": False}), taught, again,
                               len(again))
    ref_cfg = dataclasses.replace(cfg, gist=GistConfig(mode="exact"))
    ref = _teach_and_repeat(ref_cfg, taught[:: max(1, len(taught) // reference_frames)],
                            again, reference_frames)
    # Stage breakdown of the fast repeat step on one frame.
    rep = Repeater(fast["route"])
    from gisthoming.preprocess import working_image

    frame = again[len(again) // 2]
    working, crop = working_image(frame, cfg.image)
    maps = rep.extractor.maps(working)
    stages = {
        "working_image_ms": statistics.median(_time(lambda: working_image(frame, cfg.image), 30)),
        "gist_maps_ms": statistics.median(_time(lambda: rep.extractor.maps(working), 30)),
        # A fresh GistMaps of the same integral every time: the cells' means, cached per maps
        # object, are computed once a frame in a real step.
        "search_localize_control_ms": statistics.median(
            _time(lambda: rep.step_maps(GistMaps(maps.integral, maps.grid, maps.blank), crop,
                                        frame.shape[1]), 30)
        ),
    }
    repeat_med = statistics.median(fast["repeat_ms"])
    ref_med = statistics.median(ref["repeat_ms"])
    teach_med = statistics.median(fast["teach_ms"])
    route = fast["route"]
    size = {}
    for storage in ("float32", "float16", "q8", "q4"):
        import tempfile

        r = dataclasses.replace(
            route,
            config=dataclasses.replace(
                route.config, teach=dataclasses.replace(route.config.teach, storage=storage)
            ),
        )
        with tempfile.TemporaryDirectory() as tmp:
            n = save_route(r, Path(tmp) / "bench.route")
        size[storage] = route_size_report(r, n)["bytes_per_segment"]
    return {
        "frame_size": [640, 480],
        "frames": len(fast["repeat_ms"]),
        "reference_frames": len(ref["repeat_ms"]),
        "repeat_ms_median": round(repeat_med, 3),
        "repeat_ms_p90": round(float(np.percentile(fast["repeat_ms"], 90)), 3),
        "repeat_motion_ms_median": round(statistics.median(moving["repeat_ms"]), 3),
        "repeat_window_ms_median": round(statistics.median(window["repeat_ms"]), 3),
        "reference_repeat_ms_median": round(ref_med, 3),
        "speedup": round(ref_med / repeat_med, 2),
        "teach_ms_median": round(teach_med, 3),
        "teach_fps": round(1000.0 / teach_med, 1),
        "reference_teach_fps": round(1000.0 / statistics.median(ref["teach_ms"]), 2),
        "stages": {k: round(v, 3) for k, v in stages.items()},
        "segments": list(route.segments),
        "relocalize": relocalize_cost(),
        "bytes_per_segment": {k: round(v, 1) for k, v in size.items()},
        "threads": {v: os.environ.get(v, "") for v in THREAD_VARIABLES}
        | {"opencv": _cv2_threads()},
        "machine": f"{platform.machine()} {platform.processor() or platform.system()}, "
        f"Python {platform.python_version()}, numpy {np.__version__}",
    }


#: Segments of the long route the whole-route search is timed on (about 10 km at 3 per metre).
RELOCALIZE_SEGMENTS = 30_000


def relocalize_cost(segments: int = RELOCALIZE_SEGMENTS, repeats: int = 30) -> dict[str, Any]:
    """Time the whole-route search of a lost robot over a long route (one frame).

    The route's 3 paths' means and keyframes are random descriptors of the default size (the
    search's cost depends on the sizes only); the views are taken from one real frame's gist
    maps, at the shifts :class:`~gisthoming.lost.Relocalizer` scores.
    """
    from gisthoming.gist import GistExtractor
    from gisthoming.heading import path_windows
    from gisthoming.lost import shifted_lefts
    from gisthoming.preprocess import working_image
    from gisthoming.relocalize import RouteIndex, SequenceSearch

    cfg = Config()
    rng = np.random.default_rng(0)
    size = cfg.gist.size
    means = [rng.random((segments, size), dtype=np.float32) for _ in cfg.teach.path_offsets]
    t0 = time.perf_counter()
    index = RouteIndex(np.arange(segments) * 10, means, means, cfg.relocalize.index_dims)
    build_s = time.perf_counter() - t0
    search = SequenceSearch(np.full(segments, 1.0), cfg.relocalize.memory_frames)
    frame = _frames(2)[1][0]
    working, _ = working_image(frame, cfg.image)
    maps = GistExtractor(cfg.image, cfg.gist, cfg.teach.window[1]).maps(working)
    windows = path_windows(cfg.image.width, cfg.teach.window[0], cfg.teach.path_offsets, None)
    lefts = [shifted_lefts(w) for w in windows]

    def one_frame() -> None:
        views = [maps.descriptors(le, w.width) for le, w in zip(lefts, windows, strict=True)]
        search.update(index.fit(views), 0.1)

    one_frame()
    return {"segments": segments, "ms_median": round(statistics.median(_time(one_frame, repeats)),
                                                     3),
            "index_mb": round(index.nbytes / 2**20, 1), "build_s": round(build_s, 2)}


def _cv2_threads() -> int:
    import cv2

    return int(cv2.getNumThreads())


def format_report(r: dict[str, Any]) -> str:
    """Human-readable table of :func:`run_benchmark`'s figures."""
    s = r["stages"]
    lines = [
        f"gisthoming bench: {r['frame_size'][0]}x{r['frame_size'][1]} frames, one thread",
        "  repeat step (gist maps, 3-path search, localization, control)",
        f"    gisthoming   median {r['repeat_ms_median']:8.2f} ms  "
        f"(p90 {r['repeat_ms_p90']:.2f} ms, {r['frames']} frames)",
        f"    reference    median {r['reference_repeat_ms_median']:8.2f} ms  "
        f"(one full-size inverse FFT per filter, {r['reference_frames']} frames)",
        f"    speedup      {r['speedup']:.1f}x",
        "      (a route without recorded motion: the pace belief, repeat.progress_belief)",
        f"    with motion  median {r['repeat_motion_ms_median']:8.2f} ms  "
        "(route with recorded motion: the progress belief)",
        f"    window only  median {r['repeat_window_ms_median']:8.2f} ms  "
        "(progress_belief off: the local window of Algorithm 2)",
        f"    stages       working image {s['working_image_ms']:.2f} ms, gist maps "
        f"{s['gist_maps_ms']:.2f} ms, search+localize+control "
        f"{s['search_localize_control_ms']:.2f} ms",
        f"  teach step     median {r['teach_ms_median']:.2f} ms = {r['teach_fps']:.0f} frames/s "
        f"(reference {r['reference_teach_fps']:.1f} frames/s)",
        f"  relocalize     {r['relocalize']['ms_median']:.2f} ms per frame: the whole-route "
        f"search over {r['relocalize']['segments']:,} segments (index "
        f"{r['relocalize']['index_mb']:.1f} MB, built in {r['relocalize']['build_s']:.1f} s)",
        "  route size     "
        + ", ".join(f"{k} {v / 1024:.2f} KB" for k, v in r["bytes_per_segment"].items())
        + " per segment (3 paths)",
        f"  machine        {r['machine']}",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the child process: ``python -m gisthoming.bench [--json]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    import cv2

    cv2.setNumThreads(1)
    report = run_benchmark()
    print(json.dumps(report, indent=2) if "--json" in args else format_report(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
