"""``gisthoming simulate``: closed-loop teach-and-repeat trials in MuJoCo.

    gisthoming simulate SCENARIO [--ending corridor|wall|doorway|open] [--trials N]
                        [--method gisthoming|thesis|matsumoto|entropy|bearnav]
                        [--seed S] [--json] [--plot FILE.png] [--video FILE.mp4]
                        [--view FILE.rrd] [--output RESULTS.json] [--save-route FILE]
    gisthoming simulate --world WORLD.xml --route WAYPOINTS.csv [...]

Argument parsing only; the work is in :mod:`gisthoming.sim.experiment`, and what the commands
share is in :mod:`gisthoming.commandline`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from gisthoming.commandline import check_writable, config_from_args, progress_factory
from gisthoming.errors import GisthomingError

SCENARIO_NAMES = ("hallway", "turn", "tight", "outdoor")
#: The baseline methods (:data:`gisthoming.baselines.METHODS`, named here to keep start-up fast).
BASELINES = ("matsumoto", "entropy", "bearnav")
METHOD_NAMES = ("gisthoming", "thesis", *BASELINES)
#: The shortest route a trial is run on (m): a shorter one teaches a frame or two.
MIN_LENGTH_M = 1.0


def _offsets(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers (e.g. -75,0,75 or 0), got {text!r}"
        ) from None


def add_subcommand(sub: Any) -> None:
    """Add ``simulate`` to the ``gisthoming`` command line."""
    s = sub.add_parser(
        "simulate", help="closed-loop teach-and-repeat trials in MuJoCo",
        description="Teach a route in a simulated world under ground-truth control, then "
        "repeat it N times from perturbed starts on gisthoming's commands alone, and score "
        "every trial against the taught path: success (goal reached, never too far from the "
        "path), cross-track error (mean and max, m), goal error, segments reached and frames "
        "per second. Prints a table (or JSON); exit status 0 when every trial succeeded, 1 "
        "otherwise. Needs the 'sim' extra (pip install 'gisthoming[sim]').",
    )
    s.add_argument("scenario", nargs="?", choices=SCENARIO_NAMES,
                   help="built-in world (or give --world and --route)")
    s.add_argument("--world", metavar="FILE.xml", help="your own MJCF world (environment only)")
    s.add_argument("--route", metavar="FILE.csv", help="waypoints of your world: x, y rows (m)")
    s.add_argument("--ending", metavar="corridor|wall|doorway|open",
                   help="what the built-in route ends at: corridor (the corridor goes on; the "
                   "default), wall (a wall 0.7 m ahead), doorway (a door opening with a room "
                   "beyond) or open (the walls stop; an empty hall or plaza)")
    s.add_argument("--trials", type=int, default=5, help="repeat trials (default 5)")
    s.add_argument("--seed", type=int, default=0,
                   help="seed of the worlds, noise and start offsets (default 0)")
    s.add_argument("--length", type=float, metavar="M",
                   help="use only the first M metres of the route")
    s.add_argument("--teach-lighting", metavar="NAME",
                   help="lighting of the teach run (outdoor: afternoon; indoor: indoor)")
    s.add_argument("--repeat-lighting", metavar="NAME",
                   help="lighting of the repeats (outdoor: morning; also afternoon, "
                   "afternoon_shadowmap; indoor: indoor, indoor_dim)")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--output", metavar="FILE.json",
                   help="write the settings, per-trial results and trajectories as JSON")
    s.add_argument("--plot", metavar="FILE.png", help="top-down plot of taught and repeated paths")
    s.add_argument("--video", metavar="FILE.mp4",
                   help="dashboard of the first trial: FILE.mp4 (H.264 where imageio-ffmpeg is "
                   "installed), FILE.avi, or a folder for PNG frames")
    s.add_argument("--video-every", type=int, default=1, metavar="N",
                   help="keep one frame in N in the video (default 1: all)")
    s.add_argument("--view", metavar="FILE.rrd",
                   help="record the first trial for the Rerun viewer: open it with 'rerun "
                   "FILE.rrd' (needs the 'view' extra)")
    s.add_argument("--save-route", metavar="FILE.route", help="write the taught route")
    s.add_argument("--paths", type=_offsets, metavar="PX,PX,...",
                   help="window centre offsets in px (default -75,0,75; 0 = one path)")
    s.add_argument("--threshold", type=float, metavar="RAD",
                   help="segment threshold of the taught route in rad (default 0.25)")
    s.add_argument("--config", metavar="FILE.json",
                   help="gisthoming configuration sections, as for 'gisthoming teach --config'")
    s.add_argument("--method", choices=METHOD_NAMES, default="gisthoming",
                   help="what teaches and repeats: gisthoming (default), thesis (the thesis's "
                        "method, Config.thesis()), or a baseline: matsumoto (VSRR), entropy "
                        "(mutual-information homing), bearnav")
    s.add_argument("--thesis", action="store_true", help="the same as --method thesis")
    s.add_argument("--lateral", type=float, default=0.3, metavar="M",
                   help="largest sideways start offset in m (default 0.3)")
    s.add_argument("--yaw", type=float, default=10.0, metavar="DEG",
                   help="largest start yaw offset in degrees (default 10)")
    s.add_argument("--noise", type=float, default=0.05,
                   help="wheel speed noise, relative (default 0.05)")
    s.add_argument("--slip", type=float, default=0.03,
                   help="largest wheel slip, relative (default 0.03)")
    s.add_argument("--camera-only", action="store_true",
                   help="teach from the frames and their stamps alone (no speeds or turn rates, "
                   "as a camera without odometry): the repeat estimates its pace")
    s.add_argument("--kidnap", action="store_true",
                   help="move the robot mid-repeat to another place on the route (seeded, with a "
                   "lateral and heading offset as at the start): it must notice, stop, find "
                   "the route again and go on")
    s.add_argument("--kidnap-at", type=float, default=0.4, metavar="FRACTION",
                   help="--kidnap when the robot reaches this fraction of the route (default 0.4)")
    s.add_argument("--kidnap-by", type=float, metavar="M",
                   help="--kidnap this far along the route (default: a quarter of its length, "
                   "at least 3 m)")
    s.add_argument("--kidnap-direction", choices=("either", "forward", "back"), default="either",
                   help="--kidnap forward, back, or either (drawn per trial; default)")
    s.add_argument("--start", choices=("start", "anywhere"), default="start",
                   help="anywhere: start each trial at a random place along the route, the robot "
                   "not told where; it creeps on until found (relocalize.start_speed) "
                   "(default: at the route's start)")
    s.add_argument("--search-speed", type=float, metavar="M/S",
                   help="a lost robot creeps on at this speed where its views fit the route, "
                   "to see views that tell look-alike places apart "
                   "(relocalize.search_speed; default 0: it stands)")
    s.add_argument("--width", type=int, default=640, help="camera width in px (default 640)")
    s.add_argument("--height", type=int, default=480, help="camera height in px (default 480)")
    s.add_argument("--hfov", type=float, default=60.0, metavar="DEG",
                   help="horizontal field of view in degrees (default 60)")
    s.add_argument("--goal-tolerance", type=float, default=0.5, metavar="M",
                   help="a trial succeeds only if it ends within M metres of the goal "
                   "(default 0.5)")
    s.add_argument("--path-tolerance", type=float, default=1.0, metavar="M",
                   help="a trial succeeds only if it never strays more than M metres from the "
                   "taught path (default 1.0)")
    s.add_argument("--grid", metavar="GRID.json",
                   help='sweep configuration values: a JSON object of option lists, e.g. '
                   '{"control.integral_s": [0, 10]}; every combination is taught and repeated '
                   "with the same trials, one table row each")
    s.add_argument("--jobs", type=int, metavar="N",
                   help="repeat the trials, and render the teach run's frames, in N processes "
                   "(default: the machine's cores); the numbers are those of a serial run")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="repeat the trials on a Dask cluster (e.g. tcp://10.0.0.5:8786; needs "
                   "the 'cluster' extra, and gisthoming on the workers)")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=cmd_simulate)


def _lost_line(lost: dict[str, Any]) -> str:
    """The summary's line on kidnaps, starts anywhere and false alarms."""
    parts = []
    if lost.get("kidnap_detected_rate") is not None:
        parts.append(f"kidnaps detected {lost['kidnap_detected_rate']:.0%}, median "
                     f"{_number(lost['detect_frames_median'], '.0f')} frames")
    if lost.get("relocalize_frames_median") is not None or lost.get("relocalized_rate"):
        parts.append(f"relocalized {lost['relocalized_rate']:.0%}, median "
                     f"{_number(lost['relocalize_frames_median'], '.0f')} frames")
    parts.append(f"false lost {lost['false_lost_rate']:.0%} of trials")
    return "lost robot: " + "; ".join(parts)


def check_options(args: argparse.Namespace) -> None:
    """Refuse option values no trial can run with (before anything is loaded or rendered).

    Raises
    ------
    GisthomingError
        Naming the option and the value.
    """
    if args.trials < 1:
        raise GisthomingError(f"--trials must be >= 1, got {args.trials}")
    if args.video_every < 1:
        raise GisthomingError(f"--video-every must be >= 1, got {args.video_every}")
    if args.seed < 0:
        raise GisthomingError(f"--seed must be >= 0, got {args.seed}")
    if getattr(args, "jobs", None) is not None and args.jobs < 1:
        raise GisthomingError(f"--jobs must be >= 1, got {args.jobs}")
    if args.length is not None and not (math.isfinite(args.length)
                                        and args.length >= MIN_LENGTH_M):
        raise GisthomingError(
            f"--length must be a number of metres >= {MIN_LENGTH_M:g}, got {args.length:g}"
        )
    if not (math.isfinite(args.yaw) and 0 <= args.yaw <= 180):
        raise GisthomingError(f"--yaw must be in 0..180 degrees, got {args.yaw:g}")
    if not (math.isfinite(args.lateral) and args.lateral >= 0):
        raise GisthomingError(f"--lateral must be a number of metres >= 0, got {args.lateral:g}")
    if getattr(args, "kidnap", False) and getattr(args, "start", "start") == "anywhere":
        raise GisthomingError("--kidnap and --start anywhere do not go together")
    method = getattr(args, "method", "gisthoming")
    if getattr(args, "thesis", False) and method not in ("gisthoming", "thesis"):
        raise GisthomingError(f"--thesis and --method {method} do not go together")
    if method not in ("gisthoming", "thesis"):
        clash = [o for o, v in (("--kidnap", getattr(args, "kidnap", False)),
                                ("--start anywhere", getattr(args, "start", "") == "anywhere"),
                                ("--camera-only", getattr(args, "camera_only", False)),
                                ("--video", getattr(args, "video", None)),
                                ("--view", getattr(args, "view", None)),
                                ("--save-route", getattr(args, "save_route", None)),
                                ("--paths", getattr(args, "paths", None)),
                                ("--threshold", getattr(args, "threshold", None)),
                                ("--grid", getattr(args, "grid", None))) if v]
        if clash:
            raise GisthomingError(
                f"--method {method} is a baseline that is taught with odometry and keeps no "
                f"localization state; {', '.join(clash)} applies to gisthoming only")
    if getattr(args, "ending", None) is not None:
        from gisthoming.sim.worlds import check_ending

        check_ending(args.ending)


def trial_config(args: argparse.Namespace) -> Any:
    """The :class:`~gisthoming.sim.runs.TrialConfig` the options describe."""
    from gisthoming.sim.engine import CameraConfig
    from gisthoming.sim.robot import DriveConfig
    from gisthoming.sim.runs import Kidnap, TrialConfig
    from gisthoming.sim.scoring import SuccessCriteria

    try:
        kidnap = (Kidnap(args.kidnap_at, args.kidnap_by, args.kidnap_direction)
                  if getattr(args, "kidnap", False) else None)
        return TrialConfig(
            camera=CameraConfig(width=args.width, height=args.height, hfov_deg=args.hfov),
            drive=DriveConfig(actuation_noise=args.noise, wheel_slip=args.slip),
            lateral_offset_m=args.lateral, heading_offset_deg=args.yaw,
            criteria=SuccessCriteria(args.goal_tolerance, args.path_tolerance),
            record_motion=not getattr(args, "camera_only", False),
            kidnap=kidnap, start_anywhere=getattr(args, "start", "start") == "anywhere",
        )
    except ValueError as exc:
        raise GisthomingError(str(exc)) from None


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run the trials; print the table (or JSON); exit 0 when every trial succeeded, else 1."""
    from gisthoming.dashboard import DashboardRecorder
    from gisthoming.loop import Observer
    from gisthoming.sim.experiment import builtin_scenes, run_experiment, truncate

    if (args.world is None) != (args.route is None):
        raise GisthomingError("--world and --route go together (an MJCF file and a CSV file)")
    if args.scenario is None and args.world is None:
        raise GisthomingError(f"give a scenario ({', '.join(SCENARIO_NAMES)}) or --world/--route")
    if args.scenario is not None and args.world is not None:
        raise GisthomingError("give either a scenario or --world/--route, not both")
    check_options(args)
    outputs = [Path(p) for p in (args.output, args.plot, args.save_route) if p]
    if args.video and Path(args.video).suffix.lower() in (".mp4", ".avi"):
        outputs.append(Path(args.video))
    if args.view:
        from gisthoming.viewer import require_rerun

        require_rerun()  # fail now, not after the teach run
        outputs.append(Path(args.view))
    for path in outputs:
        check_writable(path)
    if args.plot:
        from gisthoming.plotting import require_matplotlib

        require_matplotlib()  # fail now, not after the trials
    if args.scheduler is not None:
        from gisthoming.sim.parallel import connect

        connect(args.scheduler).close()  # fail now, not after the teach run
    from gisthoming.sim.parallel import default_jobs

    teach_jobs = args.jobs or default_jobs()
    jobs = min(teach_jobs, args.trials)
    tc = trial_config(args)
    changes: dict[str, Any] = {}
    if args.paths is not None:
        changes["teach.path_offsets"] = args.paths
    if args.threshold is not None:
        changes["teach.threshold_rad"] = args.threshold
    if args.search_speed is not None:
        changes["relocalize.search_speed"] = args.search_speed
    base = config_from_args(argparse.Namespace(config=args.config))
    config = base.replace(**changes) if changes else base
    method = "thesis" if args.thesis else args.method
    if method == "thesis":
        config = config.thesis()
    baseline = None
    if method in BASELINES:
        from gisthoming.baselines import teacher

        # The thesis's entropy homing needed 5 key images per metre in the tight course.
        baseline = teacher(method, dense=args.scenario == "tight")
    if args.world is not None and (args.teach_lighting or args.repeat_lighting):
        raise GisthomingError("--teach-lighting and --repeat-lighting apply to built-in "
                              "scenarios; a --world file sets its own lights")
    if args.world is not None and args.ending is not None:
        raise GisthomingError("--ending applies to built-in scenarios; a --world file ends "
                              "where it ends")
    ending = None if args.world is not None else args.ending or "corridor"
    if args.grid is not None:
        clash = [o for o, v in (("--video", args.video), ("--view", args.view),
                                ("--plot", args.plot), ("--save-route", args.save_route)) if v]
        if clash:
            raise GisthomingError(f"--grid makes one table of many runs; {', '.join(clash)} "
                                  "records one run: leave it out")
    if args.world is not None:
        from gisthoming.sim.engine import user_scene

        scene = user_scene(args.world, args.route)
        scene = dataclasses.replace(scene, waypoints=truncate(scene.waypoints, args.length))
        teach_scene, repeat_scene = scene, scene
    else:
        teach_scene, repeat_scene = builtin_scenes(
            args.scenario, seed=args.seed, length_m=args.length,
            teach_lighting=args.teach_lighting, repeat_lighting=args.repeat_lighting,
            ending=ending or "corridor",
        )
    if args.grid is not None:
        return _sweep(args, config, tc, teach_scene, repeat_scene, ending, jobs, teach_jobs)
    recorders: list[DashboardRecorder] = []
    viewers: list[Observer] = []

    def watch(route: Any, trajectory: Any) -> list[Observer]:
        if args.video:
            recorders.append(DashboardRecorder(route.segments, args.video,
                                               fps=tc.camera.rate_hz, every=args.video_every,
                                               warn=warn))
        if args.view:
            from gisthoming.viewer import RerunViewer

            viewers.append(RerunViewer(route, args.view, taught_path=trajectory))
        return [*recorders, *viewers]

    try:
        report = run_experiment(teach_scene, repeat_scene, trials=args.trials, seed=args.seed,
                                config=config, trial=tc,
                                progress=progress_factory(args.quiet),
                                watch=watch if args.video or args.view else None,
                                ending=ending, jobs=jobs, scheduler=args.scheduler,
                                method=method, baseline=baseline, teach_jobs=teach_jobs)
    except BaseException:
        for r in recorders:
            r.discard()
        raise
    finally:
        for v in viewers:
            v.close()
    for r in recorders:
        r.close()
    if args.save_route:
        from gisthoming.routefile import save_route

        save_route(report.taught_route or report.teach.route, args.save_route)
    if args.plot:
        _plot(report, teach_scene, tc, Path(args.plot))
    if args.output:
        from gisthoming.jsonio import write_json_atomic

        data = report.to_dict()
        data["taught_path"] = report.teach.trajectory.round(4).tolist()
        data["repeat_paths"] = [t.trajectory.round(4).tolist() for t in report.trials]
        write_json_atomic(Path(args.output), data)
    if args.json:
        print(json.dumps(report.to_dict(per_trial=False)))
    else:
        print(table(report))
        for what, path in (("results", args.output), ("plot", args.plot),
                           ("video", args.video), ("live view", args.view),
                           ("route", args.save_route)):
            if path:
                print(f"wrote {what} {path}")
    return 0 if report.summary.successes == report.summary.trials else 1


def _sweep(args: argparse.Namespace, config: Any, tc: Any, teach_scene: Any, repeat_scene: Any,
           ending: str | None, jobs: int, teach_jobs: int) -> int:
    """``--grid``: one run per combination of values; print one table; exit 0 when all ran."""
    from gisthoming.sim.experiment import run_experiment
    from gisthoming.sim.sweep import (
        grid_configs,
        grid_points,
        load_grid,
        point_label,
        sweep_rows,
        sweep_table,
    )

    grid = load_grid(args.grid)
    points = grid_points(grid)
    configs = grid_configs(config, points)  # every value checked before anything runs
    reports = []
    for k, (point, cfg) in enumerate(zip(points, configs, strict=True)):
        if not args.quiet:
            print(f"grid {k + 1}/{len(points)}: {point_label(point)}", file=sys.stderr)
        reports.append(run_experiment(teach_scene, repeat_scene, trials=args.trials,
                                      seed=args.seed, config=cfg, trial=tc,
                                      progress=progress_factory(args.quiet), ending=ending,
                                      jobs=jobs, scheduler=args.scheduler,
                                      teach_jobs=teach_jobs))
    rows = sweep_rows(points, reports)
    if args.output:
        from gisthoming.jsonio import write_json_atomic

        full = [{"values": point, **report.to_dict()}
                for point, report in zip(points, reports, strict=True)]
        write_json_atomic(Path(args.output), {"scenario": reports[0].scenario, "grid": grid,
                                              "runs": full})
    if args.json:
        print(json.dumps({"scenario": reports[0].scenario, "grid": grid, "runs": rows}))
    else:
        first = reports[0]
        print(f"{first.scenario}: {len(points)} configurations x {args.trials} trials, seed "
              f"{args.seed}")
        print(sweep_table(rows))
        if args.output:
            print(f"wrote results {args.output}")
    return 0


def warn(text: str) -> None:
    """Print a one-line warning."""
    print(f"gisthoming: warning: {text}", file=sys.stderr)


def _plot(report: Any, scene: Any, tc: Any, path: Path) -> None:
    from gisthoming.sim.engine import Simulator
    from gisthoming.sim.plots import plot_top_down

    with Simulator(scene, tc.camera) as sim:
        footprints = sim.footprints()
    s = report.summary
    plot_top_down(
        path, footprints=footprints, taught=report.teach.trajectory, trials=report.trials,
        goal_tolerance_m=tc.criteria.goal_tolerance_m,
        title=f"{report.scenario}: {s.successes}/{s.trials} succeeded, cross-track mean "
        f"{s.cross_track_mean_m:.2f} m, max {s.cross_track_max_m:.2f} m",
    )


def _number(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def table(report: Any) -> str:
    """The printed result table of a :class:`~gisthoming.sim.experiment.Report`."""
    from gisthoming.sim.scoring import EARLY_FINISH_M

    s = report.summary
    d = report.to_dict(per_trial=False)
    ending = f" ({report.ending} ending)" if report.ending not in (None, "corridor") else ""
    kb_per_m = None if d["bytes_per_m"] is None else d["bytes_per_m"] / 1024
    lines = [
        f"{report.scenario}{ending}: taught {d['path_length_m']:.1f} m in {d['teach_frames']} "
        "frames "
        f"({d['settings']['teach_lighting']}), {d['segments']} segments per path "
        f"({_number(d['segments_per_m'], '.1f')}/m), route {report.route_bytes / 1024:.0f} KB = "
        f"{d['bytes_per_segment'] / 1024:.1f} KB per segment, "
        f"{_number(kb_per_m, '.0f')} KB/m; "
        "repeated "
        f"{s.trials}x ({d['settings']['repeat_lighting']})",
        f"{'trial':>5} {'ok':>3} {'xtrack mean':>11} {'xtrack max':>10} {'goal err':>8} "
        f"{'segments':>9} {'frames':>6} {'fps':>5}  result",
    ]
    for t in report.trials:
        sc = t.score
        lines.append(
            f"{t.index:>5} {'yes' if sc.success else 'NO':>3} {sc.cross_track_mean_m:>9.3f} m "
            f"{sc.cross_track_max_m:>8.3f} m {sc.goal_error_m:>6.2f} m "
            f"{sc.segments_reached:>4}/{sc.segments:<4} {sc.frames:>6} {t.timing.fps:>5.0f}  "
            f"{sc.reason}"
        )
    rt, tt = d["timing"]["repeat"], d["timing"]["teach"]
    lines.append(
        f"success {s.successes}/{s.trials} ({s.success_rate:.0%}); cross-track mean "
        f"{s.cross_track_mean_m:.3f} m, max {s.cross_track_max_m:.3f} m; median goal error "
        f"{s.goal_error_m:.2f} m; "
        + ("no trial declared itself finished" if s.finish_short_max_m is None else
           f"declared finished at most {s.finish_short_max_m:.2f} m short of the goal, "
           f"{s.early_finishes} more than {EARLY_FINISH_M:g} m short")
    )
    if (lost := d.get("lost")) is not None:
        lines.append(_lost_line(lost))
    lines.append(
        f"per frame: render {tt['render_ms']:.1f} ms (teach) / {rt['render_ms']:.1f} ms "
        f"(repeat), gisthoming {tt['gisthoming_ms']:.1f} / {rt['gisthoming_ms']:.1f} ms; "
        f"{tt['fps']:.0f} / {rt['fps']:.0f} frames/s; wall time teach {tt['seconds']:.1f} s, "
        f"repeats {_number(d['timing']['repeat_wall_seconds'], '.1f')} s"
        + (f" ({jobs} processes)" if (jobs := d["settings"].get("jobs", 1)) > 1 else "")
        + (f" (Dask cluster {d['settings']['scheduler']})"
           if d["settings"].get("scheduler") else "")
    )
    return "\n".join(lines)
