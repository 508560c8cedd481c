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
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gisthoming.errors import GisthomingError

EXIT_USAGE = 2
INSTALL_HINT = (
    'the ROS 2 node needs rclpy and the ROS message packages: pip install "gisthoming[ros]"'
)


def _teach_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--route", required=True, help="route file to write (~/save and at shutdown)")
    _common_arguments(p)


def _repeat_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("route", help="route file written by a teach run")
    _common_arguments(p)
    p.add_argument("--min-confidence", type=float, help="stop below this confidence (0.2)")
    p.add_argument("--image-timeout", type=float,
                   help="stop after this many seconds without a fresh image (0.5)")
    p.add_argument("--gain", type=float, help="steering gain in 1/s (control.gain)")
    p.add_argument("--speed", type=float, help="forward speed in m/s (control.forward_speed)")


def _common_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--image-topic", help="camera topic (default /camera/image_raw)")
    p.add_argument("--transport", choices=("raw", "compressed"),
                   help="sensor_msgs/Image (raw, default) or CompressedImage on TOPIC/compressed")
    p.add_argument("--reliability", choices=("best_effort", "reliable"),
                   help="camera subscription QoS (best_effort, the sensor-data default)")
    p.add_argument("--config", help="JSON file with configuration sections (as gisthoming's)")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   metavar="...", help="the rest goes to ROS (-p name:=value, -r from:=to, ...)")


def add_subcommand(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ros2 teach|repeat`` to a parser's subparsers (``parser.add_subparsers()``).

    The subcommands set ``func`` to :func:`run`, which raises
    :class:`~gisthoming.errors.GisthomingError` on user errors.
    """
    p: argparse.ArgumentParser = subparsers.add_parser(
        "ros2", help="teach or repeat as a ROS 2 node",
        description="Teach or repeat a route as a ROS 2 node (camera topic in, /cmd_vel out).",
    )  # fmt: skip
    sub = p.add_subparsers(dest="ros2_command", required=True, parser_class=type(p))
    t = sub.add_parser("teach", help="teach from a camera topic, ~/save writes the route",
                       description="Teach a route from a camera topic.")
    _teach_arguments(t)
    t.set_defaults(func=run, ros2_mode="teach")
    r = sub.add_parser("repeat", help="follow a route: camera topic in, /cmd_vel out",
                       description="Repeat a route: camera topic in, /cmd_vel out.")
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
        ("min_confidence", "min_confidence"),
        ("image_timeout", "image_timeout"),
        ("control.gain", "gain"),
        ("control.forward_speed", "speed"),
    ):
        value = getattr(args, attr, None)
        if value is not None:
            values[name] = value
    return values


def _config_file(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise GisthomingError(f"cannot read configuration {path}: {exc.strerror}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GisthomingError(f"configuration {path} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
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


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog.split()[0]}: error: {message}\n")


def build_parser(prog: str = "gisthoming-ros2") -> argparse.ArgumentParser:
    """The stand-alone parser of ``gisthoming-ros2``."""
    p = _Parser(prog=prog, description="Teach or repeat a gisthoming route as a ROS 2 node.")
    sub = p.add_subparsers(dest="ros2_command", required=True, parser_class=_Parser)
    t = sub.add_parser("teach", help="teach from a camera topic, ~/save writes the route")
    _teach_arguments(t)
    t.set_defaults(ros2_mode="teach")
    r = sub.add_parser("repeat", help="follow a route: camera topic in, /cmd_vel out")
    _repeat_arguments(r)
    r.set_defaults(ros2_mode="repeat")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gisthoming-ros2``; user errors print one line and return 2."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        return run(args)
    except GisthomingError as exc:
        print(f"gisthoming-ros2: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
