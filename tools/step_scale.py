"""The repeat step's time against the route's length, on long synthetic routes.

Teaches procedural corridors (``gisthoming.synthetic``) of each given number of frames, 3 cm
apart, with and without recorded motion (the progress belief by distance, and the pace
belief), then repeats 60 frames from the middle of each three times (a repeat drive offset, swaying,
darker and noisy) and prints the median step and the part of it the progress belief takes.

    .venv/bin/python tools/step_scale.py [--frames 200 4000] [--size 320x240]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gisthoming.config import Config
from gisthoming.progress import ProgressFilter
from gisthoming.repeat import Repeater
from gisthoming.synthetic import CorridorWorld, repeat_run, teach_run
from gisthoming.teach import Teacher

STEP_M = 0.03
REPEAT_FRAMES = 60
PASSES = 3  # repeats of those frames, each from the start (the machine's speed varies)
BELIEF_METHODS = ("predict", "update", "support", "window_median")


def timed_belief() -> dict[str, float]:
    """Wrap the progress belief's per-frame methods to add their time (s) to the dict."""
    spent = {"belief": 0.0}

    def wrap(fn: Callable[..., Any]) -> Callable[..., Any]:
        def inner(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent["belief"] += time.perf_counter() - t0
        return inner

    for name in BELIEF_METHODS:
        setattr(ProgressFilter, name, wrap(getattr(ProgressFilter, name)))
    return spent


def measure(n: int, size: tuple[int, int], motion: bool, spent: dict[str, float]) -> str:
    """Teach ``n`` frames, repeat from the middle; one line of figures."""
    length = n * STEP_M
    corridor = CorridorWorld(length_m=length + 1.0, seed=3).build()
    w, h = size
    taught = teach_run(corridor, step_m=STEP_M, start_m=0.5, end_m=0.5 + length, width=w,
                       height=h)
    start = 0.5 + length / 2
    again = repeat_run(corridor, step_m=STEP_M, start_m=start,
                       end_m=start + (REPEAT_FRAMES - 1) * STEP_M + 1e-6, width=w, height=h)
    teacher = Teacher(Config())
    for k, frame in enumerate(taught.frames):
        if motion:
            teacher.add(frame, timestamp=0.1 * k, forward_speed=STEP_M / 0.1)
        else:
            teacher.add(frame)
    route = teacher.finish()
    centre = route.paths[route.n_paths // 2]
    mid = int(np.searchsorted(centre.start_frames, route.n_frames // 2, side="right") - 1)
    times = []
    spent["belief"] = 0.0
    for _ in range(PASSES):
        repeater = Repeater(route, start_segment=mid)
        for k, frame in enumerate(again.frames):
            travelled = (None if k == 0 else STEP_M) if motion else None
            t0 = time.perf_counter()
            repeater.step(frame, travelled=travelled)
            times.append(time.perf_counter() - t0)
    belief_ms = spent["belief"] / len(times) * 1e3
    kind = "distance" if motion else "pace    "
    return (f"{route.n_frames:7d} frames {centre.n_segments:6d} segments  {kind}  step "
            f"{statistics.median(times) * 1e3:6.2f} ms (median)  belief {belief_ms:5.2f} ms")


def main() -> int:
    """Measure every length, both beliefs."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[200, 4000])
    ap.add_argument("--size", default="320x240", help="WIDTHxHEIGHT of the frames")
    args = ap.parse_args()
    size = (int(args.size.split("x")[0]), int(args.size.split("x")[1]))
    spent = timed_belief()
    for n in args.frames:
        for motion in (True, False):
            print(measure(n, size, motion, spent), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
