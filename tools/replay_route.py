"""How far the views alone mislead the progress belief: a repeat along the taught poses.

Teaches a built-in scenario as ``gisthoming simulate`` does, then renders the repeat world
(its lighting, or the teach run's with ``--light teach``) at every taught pose, optionally
moved sideways, and steps a Repeater on those frames with the exact distance between them.
Nothing steers and nothing slips, so what remains is the views' own error: per stretch of
the route it prints the mean error of the belief's place and of the frame the views alone
fit best (metres along the taught path, + ahead).

    .venv/bin/python tools/replay_route.py outdoor [--ending open] [--seed 7]
        [--light repeat|teach] [--lateral 0.0] [--every 5]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from tqdm import tqdm

from gisthoming.config import Config
from gisthoming.localize import BeliefLocalizer
from gisthoming.repeat import Repeater
from gisthoming.sim.engine import Simulator
from gisthoming.sim.experiment import builtin_scenes
from gisthoming.sim.parallel import default_jobs
from gisthoming.sim.robot import Pose, offset_pose
from gisthoming.sim.runs import TrialConfig, render_rows, saved_route, teach_run
from gisthoming.sim.scoring import Polyline
from gisthoming.sim.worlds import ENDINGS, SCENARIOS


def main() -> None:
    """Replay the route and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", choices=SCENARIOS)
    parser.add_argument("--ending", choices=ENDINGS, default="corridor")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--light", choices=("repeat", "teach"), default="repeat")
    parser.add_argument("--lateral", type=float, default=0.0, help="sideways offset, m")
    parser.add_argument("--every", type=float, default=5.0, help="metres per table row")
    args = parser.parse_args()
    if args.seed < 0 or not args.every > 0 or not abs(args.lateral) < 2:
        parser.error("--seed must be >= 0, --every > 0 and --lateral within 2 m")

    teach_scene, repeat_scene = builtin_scenes(args.scenario, seed=args.seed,
                                               ending=args.ending)
    trial, cfg = TrialConfig(), Config()
    with (Simulator(teach_scene, trial.camera, rows=render_rows(trial, cfg.image)) as sim,
          tqdm(desc="teach", unit="frame", leave=False) as bar):
        taught = teach_run(sim, cfg, trial, seed=args.seed, progress=bar, jobs=default_jobs())
    route, _ = saved_route(taught.route)  # as a robot gets it
    poses = taught.trajectory
    along = Polyline(poses).project(poses[:, :2])[1]
    repeater = Repeater(route)
    loc = repeater.localizer
    assert isinstance(loc, BeliefLocalizer) and not loc.estimates_pace
    distance = loc.filter.distance
    scene = repeat_scene if args.light == "repeat" else teach_scene
    belief, views = [], []
    with Simulator(scene, trial.camera, rows=render_rows(trial, route.config.image)) as sim:
        for k in tqdm(range(len(poses)), desc="replay", unit="frame", leave=False):
            sim.set_pose(offset_pose(Pose(*poses[k]), args.lateral, 0.0))
            step = 0.0 if k == 0 else float(distance[k] - distance[k - 1])
            result = repeater.step(sim.render(), travelled=step)
            assert result.place is not None
            belief.append(along[result.place] - along[k])
            views.append(along[loc.views_best] - along[k])
    b, v = np.asarray(belief), np.asarray(views)
    print(f"{args.scenario}, ending {args.ending}, seed {args.seed}, {args.light} light, "
          f"{args.lateral:+.2f} m sideways: {len(poses)} frames")
    print(f"{'from m':>7} {'belief mean':>12} {'views median':>13} {'views |mean|':>13}")
    for lo in np.arange(0.0, float(along[-1]), args.every):
        m = (along >= lo) & (along < lo + args.every)
        if m.any():
            print(f"{lo:7.1f} {b[m].mean():12.3f} {np.median(v[m]):13.3f} "
                  f"{np.abs(v[m]).mean():13.3f}")
    print(f"all     {np.abs(b).mean():12.3f} {'':>13} {np.abs(v).mean():13.3f}   (mean |error|)")


if __name__ == "__main__":
    main()
