"""The ``gisthoming`` command line (teach, repeat, info, gist, bench, demo, ros2, evaluate, ...).

Argument parsing stays here; the work is done by the library, and what the commands share is in
:mod:`gisthoming.commandline`. User errors (a missing file, a corrupt route, a bad option) print
one line ``gisthoming: error: ...`` and exit with status 2. Building the parser imports no
numerical code: each command imports what it needs when it runs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING

from gisthoming._version import __version__
from gisthoming.commandline import (
    ArgumentParser,
    check_writable,
    config_from_args,
    interrupted,
    printable,
    progress_bar,
    run_command,
)
from gisthoming.errors import GisthomingError

if TYPE_CHECKING:
    from gisthoming.config import Config, TeachConfig
    from gisthoming.route import Route, TaughtMotion
    from gisthoming.sources import Frame

def _offsets(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers (e.g. -75,0,75), got {text!r}"
        ) from None


# --- teach -----------------------------------------------------------------------------------


def cmd_teach(args: argparse.Namespace) -> int:
    """Build a route from a frame source and write it."""
    from gisthoming.routefile import route_size_report, save_route
    from gisthoming.sources import open_source
    from gisthoming.teach import Teacher

    cfg = config_from_args(args)
    out = Path(args.output)
    if out.is_dir():
        raise GisthomingError(f"output {out} is a folder; give a file name such as route.route")
    check_writable(out)  # fail now, not after the teach run
    teacher = Teacher(cfg)
    with (
        open_source(args.source) as source,
        progress_bar(source.length, "teach", args.quiet) as bar,
    ):
        for frame in source:
            teacher.add(
                frame.image,
                timestamp=frame.timestamp,
                forward_speed=frame.forward_speed,
                turn_rate=frame.turn_rate,
            )
            bar.update(1)
        description = source.description
    route = teacher.finish({"source": description})
    n_bytes = save_route(route, out)
    report = route_size_report(route, n_bytes)
    skipped = route.metadata.get("blank_frames_skipped", 0)
    print(
        f"taught {route.n_frames} frames from {printable(description)}"
        + (f" ({skipped} blank frames skipped)" if skipped else "")
        + f"\nsegments per path: {', '.join(map(str, route.segments))}"
        f"\nwrote {printable(str(out))}: {n_bytes} bytes, "
        f"{report['bytes_per_segment'] / 1024:.2f} KB per segment"
        f" ({route.n_paths} paths, {report['storage']})"
    )
    return 0


# --- repeat ----------------------------------------------------------------------------------


@contextmanager
def _jsonl(target: str | None) -> Iterator[IO[str] | None]:
    """The per-frame log: stdout for '-', else a file that appears only when the run succeeds.

    The file is written as every output file is (:mod:`gisthoming.jsonio`): into a temporary
    file of its own beside the target, created exclusively, renamed into place at the end.
    """
    if target is None:
        yield None
        return
    if target == "-":
        yield sys.stdout
        return
    from gisthoming.jsonio import atomic_text

    with atomic_text(target) as handle:
        yield handle


def repeat_config(route_config: Config, args: argparse.Namespace) -> Config:
    """The configuration ``repeat`` runs with: the route's, changed by the options.

    ``--thesis`` takes the thesis's repeat and control settings; ``--config FILE.json`` may set
    the ``repeat``, ``control``, ``safety`` and ``relocalize`` sections (the others are fixed
    by the route);
    ``--gain``, ``--speed``, ``--max-angular``, ``--min-confidence`` and ``--search-speed``
    come last.
    """
    from gisthoming.commandline import read_config_file
    from gisthoming.config import REPEAT_SECTIONS, THESIS_SETTINGS, Config

    cfg = route_config
    if args.thesis:
        cfg = cfg.replace(**{k: v for k, v in THESIS_SETTINGS.items()
                             if k.partition(".")[0] in REPEAT_SECTIONS})
    if args.config:
        data = read_config_file(Path(args.config))
        fixed = sorted(set(data) - set(REPEAT_SECTIONS))
        if fixed:
            raise GisthomingError(
                f"configuration {args.config}: repeat may change only the "
                f"{', '.join(REPEAT_SECTIONS)} sections; {', '.join(fixed)} are fixed by the "
                "route (teach again to change them)")
        merged = cfg.to_dict()
        for section, values in data.items():
            if not isinstance(values, dict):
                raise GisthomingError(f"configuration section {section!r} must be a mapping")
            merged[section].update(values)
        cfg = Config.from_dict(merged)
    overrides = {
        "control.gain": args.gain,
        "control.forward_speed": args.speed,
        "control.max_angular": args.max_angular,
        "safety.min_confidence": args.min_confidence,
        "relocalize.search_speed": getattr(args, "search_speed", None),
    }
    changes = {k: v for k, v in overrides.items() if v is not None}
    return cfg.replace(**changes) if changes else cfg


def cmd_repeat(args: argparse.Namespace) -> int:
    """Follow a route on a frame source, printing per-frame results."""
    import dataclasses

    from gisthoming.loop import JsonLinesLog, LoopStep, Observer, RobotLoop
    from gisthoming.repeat import Repeater
    from gisthoming.routefile import load_route
    from gisthoming.sources import open_source

    route = load_route(args.route)
    cfg = repeat_config(route.config, args)
    fewest = min(route.segments)
    if not 0 <= args.start_segment < fewest:
        raise GisthomingError(f"--start-segment must be in 0..{fewest - 1} (the route has "
                              f"{fewest} segments), got {args.start_segment}")
    if args.start == "anywhere" and args.start_segment:
        raise GisthomingError("--start anywhere and --start-segment do not go together")
    if args.view:
        check_writable(Path(args.view))
    if args.video and Path(args.video).suffix.lower() in (".mp4", ".avi"):
        check_writable(Path(args.video))
    warnings: list[str] = []
    with (
        open_source(args.source) as source,
        _jsonl(args.jsonl) as sink,
        progress_bar(source.length, "repeat", args.quiet or args.jsonl == "-") as bar,
    ):
        frames = iter(source)
        first = next(frames, None)
        if first is None:
            raise GisthomingError(f"{source.description} gave no frames")
        # Recorded frames moved as the recording drove, not as the loop commands: the belief
        # by distance needs the recorded speeds (off without them); the pace belief is told
        # the recording drove on at full speed (RobotLoop replay).
        repeater = Repeater(route, repeat=cfg.repeat, control=cfg.control,
                            relocalize=cfg.relocalize, start_segment=args.start_segment)
        if repeater.uses_motion and (first.forward_speed is None or first.timestamp is None):
            repeater = Repeater(route, control=cfg.control, relocalize=cfg.relocalize,
                                repeat=dataclasses.replace(cfg.repeat, progress_belief=False),
                                start_segment=args.start_segment)
        if args.start == "anywhere":
            if repeater.belief is None:
                raise GisthomingError(
                    "--start anywhere needs the progress belief (repeat.progress_belief; the "
                    "thesis's method and recordings without speeds of a route taught with "
                    "them have none)")
            repeater.reset(anywhere=True)

        class _Bar:
            def on_step(self, step: LoopStep) -> None:
                bar.update(1)
                if step.result is not None:
                    bar.set_postfix(segment=step.result.segment,
                                    progress=f"{step.result.progress:.2f}")

            def close(self) -> None:
                pass

        observers: list[Observer] = [_Bar()]
        if sink is not None:
            observers.append(JsonLinesLog(sink, curves=args.curves))
        if args.view:
            from gisthoming.viewer import RerunViewer

            observers.append(RerunViewer(route, args.view))
        recorder = None
        if args.video:
            from gisthoming.dashboard import DashboardRecorder

            recorder = DashboardRecorder(route.segments, args.video, fps=10.0,
                                         warn=warnings.append)
            observers.append(recorder)
        loop = RobotLoop(repeater, cfg.safety, observers=observers, replay=True,
                         warn=warnings.append)
        try:
            summary = loop.run(_chain(first, frames))
        except BaseException:
            if recorder is not None:
                recorder.discard()
            raise
        description = source.description
    last = summary.last
    assert last is not None
    for text in warnings:
        print(f"gisthoming: warning: {text}", file=sys.stderr)
    out = sys.stderr if args.jsonl == "-" else sys.stdout
    localization = repeater.localization
    if repeater.uses_motion:
        localization += " (the distance the recording drove: speed x time)"
    elif cfg.repeat.progress_belief and not repeater.estimates_pace:
        localization += " (the source records no speed for the progress belief)"
    actions = {k: v for k, v in summary.actions.items() if v}
    if args.json_summary:
        print(json.dumps({
            "frames": summary.frames,
            "final_segments": [p.segment for p in last.paths],
            "segments": list(route.segments),
            "progress": round(last.progress, 4),
            "finished": last.finished,
            "finished_at_frame": summary.finished_at,
            "actions": actions,
            "localization": localization,
            "pace": None if repeater.pace is None else round(repeater.pace, 4),
        }), file=out)
    else:
        state = (f"finished at frame {summary.finished_at}" if last.finished
                 else "not finished")
        where = ", ".join(
            f"{p.segment + 1}/{n}" for p, n in zip(last.paths, route.segments, strict=True)
        )
        stops = ", ".join(f"{v} {k}" for k, v in actions.items())
        print(
            f"repeated {summary.frames} frames of {description}: progress {last.progress:.1%}, "
            f"segments {where}, {state}\nactions: {stops}\nlocalization: {localization}",
            file=out,
        )
    return 0


def _chain(first: Frame, rest: Iterator[Frame]) -> Iterator[Frame]:
    yield first
    yield from rest


# --- info ------------------------------------------------------------------------------------


def _segmentation(t: TeachConfig) -> str:
    """How a route's segments were cut, in words (``gisthoming info``)."""

    def bounds(lo: float, hi: float, unit: str) -> str:
        if lo and hi:
            return f"{lo:g}-{hi:g} {unit}"
        return f"at most {hi:g} {unit}" if hi else f"at least {lo:g} {unit}" if lo else ""

    text = (f"threshold {t.threshold_rad:g} rad, "
            + ("paths together" if t.shared_segments else "each path on its own"))
    metres, frames = bounds(*t.segment_m, "m"), bounds(*t.segment_frames, "frames")
    if metres:
        text += f", segments {metres}"
    if frames:
        text += f" ({frames} without speeds)" if metres else f", segments {frames}"
    return text


def cmd_info(args: argparse.Namespace) -> int:
    """Describe a route file."""
    import numpy as np

    from gisthoming.routefile import load_route, read_header, route_size_report

    route = load_route(args.route)
    layout = read_header(args.route)["layout"]
    n_bytes = Path(args.route).stat().st_size
    report = route_size_report(route, n_bytes)
    cfg = route.config
    per_metre = _per_metre(route, n_bytes)
    info = {
        **report,
        **per_metre,
        "file": str(args.route),
        "n_frames": route.n_frames,
        "input_size": list(route.input_size),
        "path_offsets_px": list(cfg.teach.path_offsets),
        "frames_per_segment": [
            round(route.n_frames / n, 2) for n in route.segments
        ],
        "mean_frames_per_segment": round(
            route.n_frames / (sum(route.segments) / len(route.segments)), 2
        ),
        "motion_known": route.motion.known,
        "motion": motion_summary(route.motion),
        "rotation": ("measured by the views" if route.view_yaw_px is not None
                     else "from the recorded turn rates"
                     if np.isfinite(route.motion.turn_rate).any() else "not known"),
        "layout": layout,
        "config": cfg.to_dict(),
        "metadata": route.metadata,
    }
    if args.json:
        print(json.dumps(info, indent=2, default=list))
        return 0
    g, t = cfg.gist, cfg.teach
    offsets = ", ".join(map(str, t.path_offsets))
    kb = report["bytes_per_segment"] / 1024
    length = per_metre["length_m"]
    per_m = (
        "taught distance unknown"
        if length is None
        else f"{sum(route.segments) / len(route.segments) / length:.2f} segments, "
        f"{n_bytes / length / 1024:.2f} KB (taught distance {length:.2f} m)"
    )
    source = printable(str(route.metadata.get("source", "?")))
    print(
        f"route {printable(str(args.route))}\n"
        f"  taught from     {source} ({route.n_frames} frames, "
        f"{route.input_size[0]}x{route.input_size[1]})\n"
        f"  paths           {route.n_paths} (window centres at {offsets} px)\n"
        f"  segments        {', '.join(map(str, route.segments))} "
        f"(frames per segment {', '.join(map(str, info['frames_per_segment']))}; "
        f"mean {info['mean_frames_per_segment']})\n"
        f"  size            {n_bytes} bytes, {kb:.2f} KB per segment "
        f"({report['storage']})\n"
        f"  per metre       {per_m}\n"
        f"  working image   {cfg.image.width}x{cfg.image.height}, "
        f"window {t.window[0]}x{t.window[1]}\n"
        f"  gist            {g.n_filters} filters {tuple(g.orientations)}, grid "
        f"{g.grid[0]}x{g.grid[1]}, {g.size} floats, mode {g.mode}\n"
        f"  heading         "
        + (
            f"templates of {t.heading_columns} columns, {t.heading_size(g)} floats"
            + (", one per segment for all paths" if layout["heading"] == "union" else "")
            + ("; keyframes pooled from them" if layout["keyframes"] == "union" else "")
            if t.heading_columns
            else "keyframes (no heading templates)"
        )
        + "\n"
        f"  segmentation    {_segmentation(t)}, k = {t.n_components} components\n"
        f"  motion          {info['motion']}\n"
        f"  rotation        {info['rotation']}"
    )
    return 0


def _per_metre(route: Route, n_bytes: int) -> dict[str, float | None]:
    """The route's taught distance and its segments and bytes per metre (None where unknown).

    The distance is :func:`gisthoming.progress.taught_distance` of the recorded timestamps and
    speeds; ``segments_per_m`` counts the mean segments per path, as ``bytes_per_segment``
    does, so ``bytes_per_segment * segments_per_m == bytes_per_m``.
    """
    from gisthoming.progress import taught_distance

    distance = taught_distance(route.motion.timestamps, route.motion.forward_speed)
    if distance is None:
        return {"length_m": None, "segments_per_m": None, "bytes_per_m": None}
    length = float(distance[-1])
    segments = sum(route.segments) / len(route.segments)
    return {"length_m": length, "segments_per_m": segments / length,
            "bytes_per_m": n_bytes / length}


def motion_summary(motion: TaughtMotion) -> str:
    """What a route knows of its taught motion, in words (the ``motion`` line of ``info``).

    Parameters
    ----------
    motion : TaughtMotion
        The route's per-frame timestamps, speeds and turn rates (NaN where unknown).
    """
    import numpy as np

    stamps = bool(np.isfinite(motion.timestamps).any())
    speeds = bool(np.isfinite(motion.forward_speed).any())
    turns = bool(np.isfinite(motion.turn_rate).any())
    if speeds and turns:
        return "speeds and turn rates recorded"
    if speeds:
        return "speeds recorded (no turn rates)"
    if turns:
        return "turn rates recorded (no speeds)"
    if stamps:
        return "timestamps only (no speeds or turn rates)"
    return "not recorded"


# --- gist ------------------------------------------------------------------------------------


def cmd_gist(args: argparse.Namespace) -> int:
    """Print descriptors of images."""
    from gisthoming.config import Config
    from gisthoming.gist import GistExtractor
    from gisthoming.lmgist import lmgist
    from gisthoming.preprocess import working_image
    from gisthoming.sources import ImageFolder

    cfg = Config()
    extractor = GistExtractor(cfg.image, cfg.gist, cfg.image.height)
    results = []
    files: list[Path] = []
    for name in args.images:
        p = Path(name)
        files.extend(ImageFolder(p).files if p.is_dir() else [p])
    source = ImageFolder.from_files(files)
    for frame, path in zip(source, files, strict=True):
        name = str(path)
        if args.lmgist:
            d = lmgist(frame.image)
        else:
            working, _ = working_image(frame.image, cfg.image)
            d = extractor.maps(working).descriptor(0, cfg.image.width)
        results.append({"image": name, "descriptor": [float(f"{v:.7g}") for v in d]})
    if args.json:
        print(json.dumps(results))
    else:
        for r in results:
            print(r["image"], " ".join(f"{v:.7g}" for v in r["descriptor"]))
    return 0


# --- bench / demo ----------------------------------------------------------------------------


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the benchmark in a child process limited to one thread."""
    from gisthoming.bench import THREAD_VARIABLES

    env = dict(os.environ, **{v: "1" for v in THREAD_VARIABLES})
    json_flag = ["--json"] if args.json else []
    if args.loop:
        try:
            import mujoco  # noqa: F401
        except ImportError:
            raise GisthomingError("--loop needs the simulator: pip install 'gisthoming[sim]'"
                                  ) from None
    if not args.json:
        print("benchmarking (a few seconds)...", file=sys.stderr)
    if not args.loop:
        return subprocess.call([sys.executable, "-m", "gisthoming.bench", *json_flag], env=env)
    step = subprocess.run([sys.executable, "-m", "gisthoming.bench", *json_flag], env=env,
                          stdout=subprocess.PIPE, text=True)
    # The loop as a user's process runs it: no thread variables.
    plain = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    loop = subprocess.run([sys.executable, "-m", "gisthoming.sim.loopbench", *json_flag],
                          env=plain, stdout=subprocess.PIPE, text=True)
    if step.returncode or loop.returncode:
        return step.returncode or loop.returncode
    if args.json:
        print(json.dumps(json.loads(step.stdout) | {"loop": json.loads(loop.stdout)}))
    else:
        print(step.stdout.rstrip("\n"))
        print(loop.stdout.rstrip("\n"))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Teach a simulated route, repeat it from an offset start; write route, plots, video.

    With ``--synthetic``, the older open-loop demo on a procedurally rendered corridor instead
    (no MuJoCo needed).
    """
    if args.synthetic:
        if args.view:
            raise GisthomingError("--view records the simulated robot; it does not go with "
                                  "--synthetic")
        from gisthoming.demo import run_demo

        return run_demo(Path(args.out), quiet=args.quiet, thesis=args.thesis)
    from gisthoming.sim.demo import run_sim_demo

    return run_sim_demo(Path(args.out), scenario=args.scenario, quiet=args.quiet,
                        thesis=args.thesis, view=Path(args.view) if args.view else None)


# --- parser ----------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    p = ArgumentParser(
        prog="gisthoming",
        description="Mapless monocular visual teach-and-repeat with Gabor-gist eigensegments.",
        epilog="'gisthoming COMMAND --help' describes a command and its options.",
    )
    p.add_argument("--version", action="version", version=f"gisthoming {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           parser_class=ArgumentParser)

    sources = ("a folder of images (sorted by name), a video file, camera:N, bag:PATH[#TOPIC] "
               "or sim:SCENARIO[@LIGHTING]")
    t = sub.add_parser(
        "teach", help="build a route from frames",
        description="Teach a route: read the frames of SOURCE, split each path's view into "
        "eigensegments and write the route file. Prints the number of frames taught, the "
        "segments per path and the size of the file.",
    )  # fmt: skip
    t.add_argument("source", help=sources)
    t.add_argument("-o", "--output", required=True, help="route file to write (e.g. hall.route)")
    t.add_argument("--threshold", type=float, metavar="RAD",
                   help="a new segment starts when the view is this far from the segment's "
                   "first frame, in rad (default 0.25)")
    t.add_argument("--components", type=int, metavar="K",
                   help="principal components kept per segment (default 2)")
    t.add_argument("--paths", type=_offsets, metavar="PX,PX,...",
                   help="window centre offsets in px, one path each (default -75,0,75; "
                   "0 = one path)")
    t.add_argument("--storage", choices=("float32", "float16", "q8", "q4"),
                   help="how the route file stores descriptors (default q4)")
    t.add_argument("--config", metavar="FILE.json",
                   help='JSON file of configuration sections, e.g. {"teach": {"threshold_rad": '
                   "0.2}}; the options above take precedence")
    t.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=cmd_teach)

    r = sub.add_parser(
        "repeat", help="follow a route on frames",
        description="Follow a taught route on recorded or live frames through the robot loop "
        "(the same safety policy as the simulator and the ROS 2 node) and print where along the "
        "route each frame is, the heading, and what the robot would be sent.")
    r.add_argument("route", help="route file written by 'gisthoming teach'")
    r.add_argument("source", help=sources)
    r.add_argument("--jsonl", metavar="FILE",
                   help="write one JSON object per frame to FILE ('-' = stdout)")
    r.add_argument("--curves", action="store_true", help="include similarity curves in --jsonl")
    r.add_argument("--json-summary", action="store_true", help="print the summary as JSON")
    r.add_argument("--config", metavar="FILE.json",
                   help="repeat, control and safety settings (JSON sections; default: the "
                   "route's)")
    r.add_argument("--thesis", action="store_true",
                   help="repeat with the thesis's method (Algorithm 2, cosine heading of the "
                   "keyframes, weighted mean, P control)")
    r.add_argument("--gain", type=float, help="steering gain in 1/s (default: the route's, 1.0)")
    r.add_argument("--speed", type=float, help="forward speed in m/s (default 0.3)")
    r.add_argument("--max-angular", type=float,
                   help="angular velocity limit in rad/s (default 0.6)")
    r.add_argument("--min-confidence", type=float,
                   help="below this confidence the robot is lost and stops (default 0.2)")
    r.add_argument("--start", choices=("start", "anywhere"), default="start",
                   help="anywhere: the frames may begin anywhere along the route; the robot "
                   "creeps on where its views fit the route (relocalize.start_speed, 0.1 m/s; "
                   "0: it stands) until the whole-route search finds the place (default: at "
                   "the route's start, or --start-segment)")
    r.add_argument("--search-speed", type=float, metavar="M/S",
                   help="a lost robot creeps on at this speed where its views fit the route, "
                   "to see views that tell look-alike places apart "
                   "(relocalize.search_speed; default 0: it stands)")
    r.add_argument("--start-segment", type=int, default=0, metavar="N",
                   help="the frames begin at segment N of the route (default 0)")
    r.add_argument("--video", metavar="FILE.mp4",
                   help="dashboard of every frame: FILE.mp4 (H.264 where imageio-ffmpeg is "
                   "installed), FILE.avi, or a folder for PNG frames")
    r.add_argument("--view", metavar="FILE.rrd",
                   help="record a live-view file to open with 'rerun FILE.rrd' (needs the "
                   "'view' extra)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_repeat)

    i = sub.add_parser(
        "info", help="describe a route file",
        description="Describe a route file: what it was taught from, its paths and segments, "
        "its size per segment, the image and gist settings it was taught with, its heading "
        "templates, the segmentation, and what it knows of the taught motion (speeds and turn "
        "rates recorded, turn rates estimated from the views, timestamps only, or nothing).",
    )  # fmt: skip
    i.add_argument("route", help="route file written by 'gisthoming teach'")
    i.add_argument("--json", action="store_true",
                   help="print the figures, the full configuration and the metadata as JSON")
    i.set_defaults(func=cmd_info)

    g = sub.add_parser(
        "gist", help="descriptors of images",
        description="Print the gist descriptor of every image: one line per image, its name "
        "and the descriptor's floats. By default gisthoming's descriptor of the whole working "
        "image (default configuration); with --lmgist the original LMgist descriptor.",
    )  # fmt: skip
    g.add_argument("images", nargs="+", metavar="IMAGE", help="image files or folders of images")
    g.add_argument("--lmgist", action="store_true",
                   help="the original LMgist descriptor (256x256, 512 floats)")
    g.add_argument("--json", action="store_true",
                   help='print [{"image": ..., "descriptor": [...]}, ...] as JSON')
    g.set_defaults(func=cmd_gist)

    b = sub.add_parser(
        "bench", help="measure the per-frame time of teach and repeat",
        description="Measure how long gisthoming's per-frame teach and repeat steps take on "
        "rendered 640x480 frames, on one thread (median and 90th percentile in ms, frames per "
        "second), against a straightforward reference implementation of the same step; also "
        "the time of each stage of a repeat step and the route size per segment of each "
        "storage. Needs no data; takes a few seconds.",
    )  # fmt: skip
    b.add_argument("--json", action="store_true", help="print the figures as JSON")
    b.add_argument("--loop", action="store_true",
                   help="also time the repeat step inside the simulator's loop against the same "
                   "frames alone, with no thread variables set (needs the 'sim' extra; about "
                   "20 s more)")
    b.set_defaults(func=cmd_bench)

    d = sub.add_parser(
        "demo", help="teach and repeat a simulated robot (MuJoCo)",
        description="Teach a route in a simulated world (MuJoCo, the 'sim' extra) under "
        "ground-truth control, then repeat it from a start beside the route, turned away, on "
        "gisthoming's commands alone. Prints the scores and writes into the output folder the "
        "route, a top-down plot of the taught and repeated paths, the dashboard as a video and "
        "one picture, and the results as JSON. Exit status 0 when the repeat reached the goal. "
        "With --synthetic, an open-loop demo on a rendered corridor instead (no MuJoCo).",
    )  # fmt: skip
    d.add_argument("--out", default="gisthoming-demo", metavar="FOLDER",
                   help="output folder (default gisthoming-demo)")
    d.add_argument("--scenario", default="turn", choices=("hallway", "turn", "tight", "outdoor"),
                   help="simulated world (default turn)")
    d.add_argument("--synthetic", action="store_true",
                   help="open-loop demo on a rendered corridor, without MuJoCo")
    d.add_argument("--thesis", action="store_true",
                   help="repeat with the thesis's Algorithm 2 (localize at each path's own "
                   "offset, heading from the previous segment) and the thesis's heading "
                   "(keyframes, cosine, weighted mean)")
    d.add_argument("--view", metavar="FILE.rrd",
                   help="also record the repeat for the Rerun viewer: open it with 'rerun "
                   "FILE.rrd' (needs the 'view' extra)")
    d.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=cmd_demo)

    from gisthoming.ros2.cli import add_subcommand as add_ros2_subcommand

    add_ros2_subcommand(sub)

    from gisthoming.evaluation.cli import add_subcommand as add_evaluate_subcommand

    add_evaluate_subcommand(sub)

    from gisthoming.sim.cli import add_subcommand as add_simulate_subcommand

    add_simulate_subcommand(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (2 after a user error, 130 after Ctrl-C).

    Ctrl-C at any time, while the parser is built (it imports the commands' modules) as while a
    command runs, prints ``gisthoming: interrupted`` and no traceback.
    """
    try:
        parser = build_parser()
        raw = list(sys.argv[1:] if argv is None else argv)
        # "--paths -75,0,75": a value starting with '-' would be taken for an option.
        for k in range(len(raw) - 1):
            if raw[k] == "--paths" and raw[k + 1].startswith("-"):
                raw[k : k + 2] = [f"--paths={raw[k + 1]}", ""]
        args = parser.parse_args([a for a in raw if a != ""])
        return run_command(args.func, args, "gisthoming")
    except KeyboardInterrupt:
        return interrupted("gisthoming")


if __name__ == "__main__":
    raise SystemExit(main())
