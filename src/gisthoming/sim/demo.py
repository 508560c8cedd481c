"""``gisthoming demo``: teach a simulated route, repeat it from an offset start, show it.

The robot is driven along a built-in scenario's waypoints under ground-truth control while
gisthoming teaches the route from its camera; then it is put down beside the start, turned
away, and drives on gisthoming's commands alone, through a noisy base. The demo prints the
scores and writes, into the output folder: the route file, a top-down plot of the taught and the
repeated path, the dashboard of thesis Fig. 4.5 as an MP4 video (H.264 where imageio-ffmpeg is
installed; one frame in N for a long route, played faster) and as one PNG frame, and the
per-trial results as JSON; with ``view``, also a Rerun recording of the repeat
(:class:`~gisthoming.viewer.RerunViewer`).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import cv2

from gisthoming.config import Config
from gisthoming.dashboard import DashboardRecorder
from gisthoming.errors import GisthomingError
from gisthoming.route import Route
from gisthoming.routefile import save_route
from gisthoming.sim.experiment import builtin_scenes, run_experiment
from gisthoming.sim.parallel import default_jobs
from gisthoming.sim.runs import TrialConfig

DEFAULT_SCENARIO = "turn"
VIDEO_FRAMES = 900
"""A longer repeat keeps one dashboard frame in N, for at most about this many video frames."""
TEACH_S_PER_FRAME = 0.04
REPEAT_S_PER_FRAME = 0.10
"""Seconds per teach and per repeat frame of the outdoor demo on two cores (rendering,
gisthoming and the dashboard), for the note of the expected time before a long run."""
LONG_RUN_S = 120.0


def run_sim_demo(out: Path, *, scenario: str = DEFAULT_SCENARIO, quiet: bool = False,
                 thesis: bool = False, seed: int = 0, view: Path | None = None) -> int:
    """Run the demo into ``out``; return 0 if the repeat reached the goal, else 1.

    ``view``: also record the repeat for the Rerun viewer into this ``.rrd`` file.
    """
    from tqdm import tqdm

    from gisthoming.jsonio import write_json_atomic
    from gisthoming.plotting import require_matplotlib
    from gisthoming.sim.cli import table, warn
    from gisthoming.sim.engine import Simulator
    from gisthoming.sim.plots import plot_top_down
    from gisthoming.sim.scoring import Polyline

    require_matplotlib()
    if view is not None:
        from gisthoming.commandline import check_writable
        from gisthoming.viewer import RerunViewer, require_rerun

        require_rerun()  # fail now, not after the teach run
        check_writable(view)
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
    viewers: list[RerunViewer] = []
    length = Polyline(teach_scene.waypoints).length
    frames = int(length * tc.camera.rate_hz / tc.teach_speed)  # about as many to repeat
    every = max(1, math.ceil(frames / VIDEO_FRAMES))
    expected = frames * (TEACH_S_PER_FRAME + REPEAT_S_PER_FRAME)
    if expected > LONG_RUN_S:
        print(f"{scenario}: a {length:.0f} m route, about {frames} frames to teach and as many "
              f"to repeat: expect roughly {expected / 60:.0f} minutes on two cores (the video "
              f"keeps one frame in {every}, at {every}x speed)", file=sys.stderr)

    def watch(route: Route, trajectory: Any) -> list[Any]:
        rec = DashboardRecorder(route.segments, video, fps=tc.camera.rate_hz, every=every,
                                speed=every, warn=warn)
        rec.snapshot_at(int(0.6 * route.n_frames))
        recorders.append(rec)
        if view is not None:
            viewers.append(RerunViewer(route, view, taught_path=trajectory, image_every=every))
        return [rec, *viewers]

    def progress(total: int | None, desc: str) -> Any:
        return tqdm(total=total, desc=desc, unit="frame", disable=quiet or None,
                    file=sys.stderr, leave=False)

    try:
        report = run_experiment(teach_scene, repeat_scene, trials=1, seed=seed, config=config,
                                trial=tc, progress=progress, watch=watch,
                                teach_jobs=default_jobs())
    except BaseException:
        for r in recorders:
            r.discard()
        raise
    finally:
        for v in viewers:
            v.close()
    recorders[0].close()
    route_path = out / f"{scenario}.route"
    save_route(report.taught_route or report.teach.route, route_path)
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
    written = [route_path, plot, video, picture, out / "results.json", *([view] if view else [])]
    print(f"wrote {', '.join(str(p) for p in written)}")
    return 0 if trial.score.success else 1
