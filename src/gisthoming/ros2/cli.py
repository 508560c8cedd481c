"""Command line of the ROS 2 node: ``gisthoming-ros2`` and ``gisthoming ros2``.

::

    gisthoming-ros2 teach --route FILE [--image-topic T] [--transport raw|compressed]
                          [--reliability best_effort|reliable] [--config FILE.json]
                          [--ros-args ...]
    gisthoming-ros2 repeat ROUTE [--image-topic T] [--transport raw|compressed]
                          [--reliability best_effort|reliable] [--min-confidence C]
                          [--image-timeout S] [--gain G] [--speed V] [--config FILE.json]
                          [--ros-args ...]

Everything after ``--ros-args`` goes to ROS (``-p name:=value``, ``-r from:=to``,
``--params-file``, ``--log-level``). The options above set the node's parameters and take
precedence over ``-p``. Nothing here imports ``rclpy`` until a command runs, so
:func:`add_subcommand` can sit in the main ``gisthoming`` parser of an install without ROS.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gisthoming.commandline import ArgumentParser, read_config_file, run_command
from gisthoming.errors import GisthomingError

INSTALL_HINT = (
    'the ROS 2 node needs rclpy and the ROS message packages: pip install "gisthoming[ros]"'
)
TEACH_DESCRIPTION = (
    "Teach a route from the images of a camera topic. The service ~/save writes the route "
    "file, and so does shutting the node down (Ctrl-C, SIGTERM)."
)
REPEAT_DESCRIPTION = (
    "Repeat a route: steer by the images of a camera topic, publish Twist commands on "
    "/cmd_vel and the state of each frame on /gisthoming/status; stop (zero Twist) when the "
    "confidence is low, no fresh image arrives, or the route is finished."
)


def _teach_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--route", required=True, help="route file to write (~/save and at shutdown)")
    _common_arguments(p)


def _repeat_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("route", help="route file written by a teach run")
    _common_arguments(p)
    p.add_argument("--min-confidence", type=float, metavar="C",
                   help="stop (zero Twist) below this confidence (default 0.2)")
    p.add_argument("--image-timeout", type=float, metavar="S",
                   help="stop after this many seconds without a fresh image (default 0.5)")
    p.add_argument("--gain", type=float,
                   help="steering gain in 1/s (control.gain, default 1.0)")
    p.add_argument("--speed", type=float,
                   help="forward speed in m/s (control.forward_speed, default 0.3)")
    p.add_argument("--start", choices=("start", "anywhere"),
                   help="anywhere: the robot may be anywhere along the route; it creeps on "
                   "where its views fit the route (relocalize.start_speed, 0.1 m/s; 0: it "
                   "stands) until the whole-route search finds its place (default: the route's "
                   "start)")
    p.add_argument("--start-segment", type=int, metavar="N",
                   help="start at segment N of the route (default 0)")


def _common_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--image-topic", metavar="TOPIC",
                   help="camera topic (default /camera/image_raw)")
    p.add_argument("--transport", choices=("raw", "compressed"),
                   help="sensor_msgs/Image on TOPIC (raw, the default) or CompressedImage on "
                   "TOPIC/compressed")
    p.add_argument("--reliability", choices=("best_effort", "reliable"),
                   help="QoS of the camera subscription (default best_effort, as for sensor "
                   "data)")
    p.add_argument("--config", metavar="FILE.json",
                   help="JSON file of configuration sections, as for 'gisthoming teach "
                   "--config'; these options and -p take precedence")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   metavar="...", help="the rest goes to ROS (-p name:=value, -r from:=to, ...)")


def add_subcommand(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ros2 teach|repeat`` to a parser's subparsers (``parser.add_subparsers()``).

    The subcommands set ``func`` to :func:`run`, which raises
    :class:`~gisthoming.errors.GisthomingError` on user errors.
    """
    p: argparse.ArgumentParser = subparsers.add_parser(
        "ros2", help="teach or repeat as a ROS 2 node",
        description="Teach or repeat a route as a ROS 2 node: camera images in; a route file "
        "(teach) or Twist commands on /cmd_vel and a status topic (repeat) out. Needs the 'ros' "
        "extra (pip install 'gisthoming[ros]').",
    )  # fmt: skip
    sub = p.add_subparsers(dest="ros2_command", required=True, parser_class=type(p))
    t = sub.add_parser("teach", help="teach from a camera topic, ~/save writes the route",
                       description=TEACH_DESCRIPTION)
    _teach_arguments(t)
    t.set_defaults(func=run, ros2_mode="teach")
    r = sub.add_parser("repeat", help="follow a route: camera topic in, /cmd_vel out",
                       description=REPEAT_DESCRIPTION)
    _repeat_arguments(r)
    r.set_defaults(func=run, ros2_mode="repeat")
    return p


def parameter_values(args: argparse.Namespace) -> dict[str, Any]:
    """The node parameters the parsed options set (``--config`` flattened to ``section.key``)."""
    values: dict[str, Any] = {"mode": args.ros2_mode, "route": str(args.route)}
    if getattr(args, "config", None):
        values.update(_config_file(Path(args.config)))
    for name, attr in (
        ("image_topic", "image_topic"),
        ("image_transport", "transport"),
        ("image_reliability", "reliability"),
        ("safety.min_confidence", "min_confidence"),
        ("safety.frame_timeout_s", "image_timeout"),
        ("control.gain", "gain"),
        ("control.forward_speed", "speed"),
        ("start", "start"),
        ("start_segment", "start_segment"),
    ):
        value = getattr(args, attr, None)
        if value is not None:
            values[name] = value
    return values


def _config_file(path: Path) -> dict[str, Any]:
    data = read_config_file(path)
    if not all(isinstance(v, dict) for v in data.values()):
        raise GisthomingError(
            f'configuration {path} must be a JSON object of sections, e.g. {{"control": '
            '{"gain": 0.8}}'
        )
    return {f"{section}.{key}": v for section, keys in data.items() for key, v in keys.items()}


def run(args: argparse.Namespace) -> int:
    """Start the node for parsed arguments and spin it until Ctrl-C / SIGTERM."""
    try:
        import rclpy
        from rclpy.context import Context
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        from gisthoming.ros2.node import GisthomingNode, spin
    except ImportError as exc:
        raise GisthomingError(f"{INSTALL_HINT} ({exc})") from exc

    overrides = [Parameter(name, value=v) for name, v in parameter_values(args).items()]
    context = Context()
    ros_args = ["--ros-args", *args.ros_args] if args.ros_args else []
    try:
        rclpy.init(args=["gisthoming", *ros_args], context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rclpy's RCLError family for malformed --ros-args
        why = str(exc).split(", at /")[0]  # drop rcl's source locations
        raise GisthomingError(f"invalid --ros-args {' '.join(args.ros_args)}: {why}") from exc
    try:
        node = GisthomingNode(context=context, parameter_overrides=overrides)
    except BaseException:
        rclpy.try_shutdown(context=context)
        raise
    spin(node)
    return 0


def build_parser(prog: str = "gisthoming-ros2") -> argparse.ArgumentParser:
    """The stand-alone parser of ``gisthoming-ros2``."""
    p = ArgumentParser(prog=prog,
                       description="Teach or repeat a gisthoming route as a ROS 2 node.")
    sub = p.add_subparsers(dest="ros2_command", required=True, parser_class=ArgumentParser)
    t = sub.add_parser("teach", help="teach from a camera topic, ~/save writes the route",
                       description=TEACH_DESCRIPTION)
    _teach_arguments(t)
    t.set_defaults(ros2_mode="teach")
    r = sub.add_parser("repeat", help="follow a route: camera topic in, /cmd_vel out",
                       description=REPEAT_DESCRIPTION)
    _repeat_arguments(r)
    r.set_defaults(ros2_mode="repeat")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gisthoming-ros2``; user errors print one line and return 2."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return run_command(run, args, "gisthoming-ros2")


if __name__ == "__main__":
    raise SystemExit(main())
