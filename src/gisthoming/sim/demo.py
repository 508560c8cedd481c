"""``gisthoming demo``: teach a simulated route, repeat it from an offset start, show it.

The robot is driven along a built-in scenario's waypoints under ground-truth control while
gisthoming teaches the route from its camera; then it is put down beside the start, turned
away, and drives on gisthoming's commands alone, through a noisy base. The demo prints the
scores and writes, into the output folder: the route file, a top-down plot of the taught and the
repeated path, the dashboard of thesis Fig. 4.5 as an MP4 video and as one PNG frame, and the
per-trial results as JSON.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import cv2

from gisthoming.config import Config
from gisthoming.errors import GisthomingError
from gisthoming.route import Route
from gisthoming.routefile import save_route
from gisthoming.sim.experiment import builtin_scenes, run_experiment
from gisthoming.sim.recording import DashboardRecorder
from gisthoming.sim.runs import TrialConfig

DEFAULT_SCENARIO = "turn"


def run_sim_demo(out: Path, *, scenario: str = DEFAULT_SCENARIO, quiet: bool = False,
                 thesis: bool = False, seed: int = 0) -> int:
    """Run the demo into ``out``; return 0 if the repeat reached the goal, else 1."""
    from tqdm import tqdm

    from gisthoming.jsonio import write_json_atomic
    from gisthoming.plotting import require_matplotlib
    from gisthoming.sim.cli import table
    from gisthoming.sim.engine import Simulator
    from gisthoming.sim.plots import plot_top_down

    require_matplotlib()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GisthomingError(f"cannot create output folder {out}: {exc.strerror}") from exc
    teach_scene, repeat_scene = builtin_scenes(scenario, seed=seed)
    tc = TrialConfig()
    config = Config()
    if thesis:
        config = config.thesis()
    video = out / "dashboard.mp4"
    recorders: list[DashboardRecorder] = []

    def watch(route: Route) -> DashboardRecorder:
        rec = DashboardRecorder(route.segments, video, fps=tc.camera.rate_hz)
        rec.snapshot_at(int(0.6 * route.n_frames))
        recorders.append(rec)
        return rec

    def progress(total: int | None, desc: str) -> Any:
        return tqdm(total=total, desc=desc, unit="frame", disable=quiet or None,
                    file=sys.stderr, leave=False)

    try:
        report = run_experiment(teach_scene, repeat_scene, trials=1, seed=seed, config=config,
                                trial=tc, progress=progress, watch=watch)
    except BaseException:
        for r in recorders:
            r.discard()
        raise
    recorders[0].close()
    route_path = out / f"{scenario}.route"
    save_route(report.teach.route, route_path)
    with Simulator(teach_scene, tc.camera) as sim:
        footprints = sim.footprints()
    trial = report.trials[0]
    plot = plot_top_down(
        out / "top_down.png", footprints=footprints, taught=report.teach.trajectory,
        trials=report.trials, goal_tolerance_m=tc.criteria.goal_tolerance_m,
        title=f"{scenario}: taught (black), repeated from ({trial.start.x:.2f}, "
        f"{trial.start.y:.2f}) m, yaw {math.degrees(trial.start.yaw):+.1f} deg: "
        f"{trial.score.reason}",
    )
    picture = out / "dashboard.png"
    snapshot = recorders[0].snapshot
    if snapshot is not None:
        cv2.imwrite(str(picture), snapshot)
    data = report.to_dict()
    data["taught_path"] = report.teach.trajectory.round(4).tolist()
    data["repeat_paths"] = [t.trajectory.round(4).tolist() for t in report.trials]
    write_json_atomic(out / "results.json", data)
    print(table(report))
    print(f"wrote {route_path}, {plot}, {video}, {picture}, {out / 'results.json'}")
    return 0 if trial.score.success else 1
