"""The repeat step inside the simulator's loop against the same step alone (``bench --loop``).

A repeat trial is run in a built-in world as ``gisthoming simulate`` runs it (rendering between
the steps), keeping its frames; then the same frames, with their stamps, go through a fresh
robot loop with nothing else running. The inputs are the same, so both runs take the same code
path, and the ratio of their times per frame is what the loop's surroundings (the renderer, its
threads, thread pools woken by one and spinning against the other) cost gisthoming. It runs
with the thread settings of the calling process: ``gisthoming bench --loop`` starts it with no
thread variables set, as a user's process is.

    python -m gisthoming.sim.loopbench [--json]
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import Config
from gisthoming.loop import LoopStep, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.sim.engine import Simulator
from gisthoming.sim.experiment import builtin_scenes
from gisthoming.sim.runs import (
    TrialConfig,
    render_rows,
    repeat_trial,
    saved_route,
    sim_config,
    teach_run,
)


class _Keep:
    """Observer keeping every frame the loop saw, with its stamp."""

    def __init__(self) -> None:
        self.frames: list[tuple[NDArray[np.uint8], float | None]] = []

    def on_step(self, step: LoopStep) -> None:
        if step.image is not None:
            self.frames.append((step.image, step.stamp))

    def close(self) -> None:
        pass


def measure_loop(scenario: str = "hallway", length_m: float = 4.0, seed: int = 0
                 ) -> dict[str, Any]:
    """Time gisthoming per repeat frame in the loop and replayed alone.

    Returns
    -------
    dict
        ``loop_ms`` and ``alone_ms`` (means per frame), their ``ratio``, the frames, the
        render time per frame, the world and the length.
    """
    teach_scene, repeat_scene = builtin_scenes(scenario, seed=seed, length_m=length_m)
    tc = TrialConfig()
    cfg = sim_config(Config(), tc)
    with Simulator(teach_scene, tc.camera, rows=render_rows(tc, cfg.image)) as sim:
        taught = teach_run(sim, cfg, tc, seed=seed)
    route, _ = saved_route(taught.route)
    taught = dataclasses.replace(taught, route=route)
    keep = _Keep()
    with Simulator(repeat_scene, tc.camera, rows=render_rows(tc, route.config.image)) as sim:
        trial = repeat_trial(sim, taught, tc, index=0, seed=seed, observers=[keep])
    alone = RobotLoop(Repeater(route))
    alone_ms = []
    for image, stamp in keep.frames:
        t0 = time.perf_counter()
        alone.step(image, stamp=stamp)
        alone_ms.append((time.perf_counter() - t0) * 1e3)
    alone.close()
    # Means: the trial's own figure (its observers' time left out) is a mean per frame.
    loop_ms = trial.timing.per_frame_ms()["gisthoming_ms"]
    alone_mean = statistics.fmean(alone_ms)
    return {
        "scenario": scenario, "length_m": length_m, "frames": len(alone_ms),
        "loop_ms": round(loop_ms, 3), "alone_ms": round(alone_mean, 3),
        "ratio": round(loop_ms / alone_mean, 3),
        "render_ms": round(trial.timing.per_frame_ms()["render_ms"], 3),
    }


def format_loop(r: dict[str, Any]) -> str:
    """One line of :func:`measure_loop`'s figures."""
    return (f"  in the simulator loop ({r['scenario']} {r['length_m']:g} m, {r['frames']} "
            f"repeat frames, no thread variables): gisthoming {r['loop_ms']:.2f} ms per frame "
            f"between renders ({r['render_ms']:.1f} ms each), {r['alone_ms']:.2f} ms for the "
            f"same frames alone = {r['ratio']:.2f}x")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the child process: ``python -m gisthoming.sim.loopbench [--json]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    report = measure_loop()
    print(json.dumps(report) if "--json" in args else format_loop(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
