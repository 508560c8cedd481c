"""The gisthoming ROS 2 node: teach a route from a camera topic, or repeat it on ``/cmd_vel``.

Modes (parameter ``mode``):

* ``teach`` -- subscribes to the camera, feeds every frame to a :class:`~gisthoming.Teacher`;
  the ``std_srvs/srv/Trigger`` service ``~/save`` (and the node's shutdown) writes the route
  atomically to the ``route`` parameter's path and answers with the segment counts and bytes.
  Teaching goes on after a save; a later save writes the longer route. It also subscribes to
  the ``geometry_msgs/msg/Twist`` on ``motion_topic`` (``/cmd_vel``: what the teleop drives the
  robot with) and records with each frame the last command received within
  ``safety.frame_timeout_s``
  (zero once commands stop coming), so the route knows how it was driven: its repeat then
  moves its belief by the distance driven and steers turns with the taught curvature. Without
  any command the route is camera-only (frames and stamps) and repeats with the pace belief.
* ``repeat`` -- loads ``route`` and, for every camera frame, publishes a
  ``geometry_msgs/msg/Twist`` on ``/cmd_vel`` (``linear.x`` = forward speed, ``angular.z`` =
  steering, positive = left, REP 103) and a status on ``/gisthoming/status``. Parameter
  ``start`` ``anywhere`` starts with no idea where on the route the robot is (it stands until
  the whole-route search has found the place); ``start_segment`` starts at a given segment.
  The ``std_srvs/srv/Trigger`` service ``~/relocalize`` forces a whole-route search (the robot
  stands until the place is found and confirmed, then goes on by itself).

Safety in repeat mode is the robot loop's (:class:`gisthoming.loop.RobotLoop`, the same as the
command line's and the simulator's): the Twist is zero when the route is finished, when the frame
is unusable (far below the taught size, or too little structure to search), when it is blank,
when its confidence is below ``safety.min_confidence`` ("lost"), when its header stamp is older
than ``safety.frame_timeout_s`` by the node's clock or further in the future than that (the
frame is dropped; a zero stamp is taken as fresh), and, from a steady-clock timer, whenever no
fresh image was accepted for ``safety.frame_timeout_s`` seconds (also before the first image).
No message stops the node: one that cannot be used (a stamp that is no time, a size, ``step``
or encoding its data do not fit, an image over
:data:`~gisthoming.imagemsg.MAX_MESSAGE_PIXELS`, an error while it is processed) is logged
(at most every 5 s), counted and skipped; it is not an accepted image, so the timer stops the
robot when only such messages come. The subscription keeps only
the newest frame (sensor-data QoS, depth 1; best effort unless ``image_reliability`` is
``reliable``), so frames that queue while one is processed are skipped, never driven on late.
The node publishes a zero Twist when it shuts down.

Progress along the route (``repeat.progress_belief``, routes that recorded their motion): the
Repeater gets each frame's header stamp and the forward speed the node actually sent (zero
while it holds the robot still), so its belief moves by that speed times the time between
stamps. For a route without recorded motion the belief moves about one
taught frame per frame while the node drives (scaled by the time between stamps over the
taught frame period where the route kept timestamps) at a pace it estimates; the start-up log
line says which.

Status (``std_msgs/msg/String``, one JSON object per processed frame). Repeat mode::

    {"mode": "repeat", "frame": 12, "stamp": 1712.5, "action": "drive", "segment": 3,
     "segments": [3, 3, 4], "progress": 0.25, "heading_px": 4.2, "heading_rad": 0.0131,
     "confidence": 0.83, "spread_m": 0.12, "finished": false, "lost": false,
     "state": "tracking", "state_reason": null, "blank": false,
     "reason": null, "linear": 0.3, "angular": -0.0131, "processing_ms": 4.1, "dropped": 0,
     "skipped": 0, "skip_reason": null}

``frame`` counts the frames the route follower processed, ``action`` is the robot loop's
(drive, finished, unusable, blank, lost, relocalizing), ``state`` the localization state
(:mod:`gisthoming.lost`: tracking, uncertain, lost, relocalizing) with ``state_reason`` its
evidence, ``reason`` says why a frame is unusable or why the robot is held, ``stamp``
is the image's header stamp (s), ``segment`` the median of the paths' ``segments``,
``spread_m`` the standard deviation of the progress belief in metres (null for a route without
recorded motion), ``linear``/``angular`` the Twist actually published (zero unless the action
is drive), ``dropped`` the stale frames dropped so far, ``skipped`` the messages skipped so far
and ``skip_reason`` why the last one was. A stale frame publishes ``{"mode": "repeat",
"action": "stale", "stamp", "reason", "linear": 0.0, "angular": 0.0, "dropped", "skipped",
"skip_reason"}``, a skipped message ``{"mode", "action": "skipped", "reason", "dropped",
"skipped", "skip_reason"}`` (no Twist is published for it).
Teach mode: ``{"mode": "teach", "frame", "stamp", "segments", "new_segment", "blank",
"processing_ms", "dropped", "skipped", "skip_reason"}``.

Parameters: those of :data:`gisthoming.ros2.params.NODE_PARAMETERS` plus every
:class:`~gisthoming.Config` value as ``section.key`` (:mod:`gisthoming.ros2.params`). In repeat
mode the route fixes ``image.*``, ``gist.*`` and ``teach.*`` (their defaults are the route's;
other values are ignored with a warning), and ``repeat.*``, ``control.*`` and ``safety.*`` may
also be changed while the node runs (``ros2 param set``).
"""

from __future__ import annotations

import copy
import json
import math
import statistics
import time
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import Twist
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.validate_topic_name import validate_topic_name
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from std_srvs.srv import Trigger

from gisthoming.config import Config
from gisthoming.errors import ConfigError, GisthomingError, SourceError
from gisthoming.imagemsg import compressed_from_msg, image_from_msg
from gisthoming.loop import Action, LoopStep, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.ros2.params import (
    NODE_PARAMETERS,
    REPEAT_SECTIONS,
    changed_route_parameters,
    config_from_parameters,
    config_parameters,
)
from gisthoming.route import Route
from gisthoming.routefile import load_route, save_route
from gisthoming.sources import ImageArray
from gisthoming.teach import Teacher

STATUS_TOPIC = "/gisthoming/status"
CMD_VEL_TOPIC = "/cmd_vel"
_FIXED_AT_START = ("mode", "route", "image_topic", "image_transport", "image_reliability",
                   "motion_topic", "start")


def sensor_qos(*, reliable: bool = False) -> QoSProfile:
    """Sensor-data QoS (best effort, volatile) keeping only the newest frame.

    ``reliable=True`` asks for a reliable connection instead (it then connects to reliable
    publishers only; see the README on large frames between processes).
    """
    qos = copy.copy(qos_profile_sensor_data)
    qos.history = QoSHistoryPolicy.KEEP_LAST
    qos.depth = 1
    if reliable:
        qos.reliability = QoSReliabilityPolicy.RELIABLE
    return qos


class GisthomingNode(Node):
    """Teach or repeat a gisthoming route over ROS 2 topics (see the module docstring).

    Parameters
    ----------
    node_name : str
        Default ``gisthoming``.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``,
        ``cli_args``, ``namespace``, ...).

    Raises
    ------
    GisthomingError
        A bad parameter value, or a route file that cannot be read (the message is also logged).
    """

    def __init__(self, node_name: str = "gisthoming", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        try:
            self._setup()
        except GisthomingError as exc:
            self.get_logger().fatal(str(exc))
            self.destroy_node()
            raise

    # --- set-up -----------------------------------------------------------------------------

    def _setup(self) -> None:
        self._declare_node_parameters()
        route: Route | None = None
        if self.mode == "repeat":
            route = load_route(self.route_path)
            base = route.config
        else:
            if not self.route_path.parent.is_dir():
                folder = self.route_path.parent
                raise ConfigError(f"parameter route: folder {folder} does not exist")
            base = Config()
        self.config = self._declare_config(base, route)
        self.teacher: Teacher | None = None
        self.repeater: Repeater | None = None
        self.frames = 0
        self.dropped = 0
        self.skipped = 0
        self.skip_reason: str | None = None
        self._skipped_silent = 0  # skipped since the last frame the robot loop took
        self.processing_ms: list[float] = []
        self._segments: list[int] = []
        self._timed_out = False
        self._last_accepted = time.monotonic()
        self.status_pub = self.create_publisher(String, STATUS_TOPIC, 10)
        if route is not None:
            self._start_repeat(route)
        else:
            self.teacher = Teacher(self.config)
            self._segments = [0] * self.config.teach.n_paths
            self._taught_twist: tuple[float, float, float] | None = None  # linear, angular, t
            self._motion_topic = str(self._param("motion_topic"))
            if self._motion_topic:
                try:
                    validate_topic_name(self._motion_topic)
                except InvalidTopicNameException:
                    raise ConfigError(
                        f"parameter motion_topic: {self._motion_topic!r} is not a valid topic "
                        "name ('' for none)") from None
                self.motion_sub = self.create_subscription(
                    Twist, self._motion_topic, self._on_twist, 10)
            self.save_srv = self.create_service(Trigger, "~/save", self._on_save)
        self._subscribe()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        what = f"route {self.route_path}" + (
            f" ({route.n_frames} frames, segments {', '.join(map(str, route.segments))})"
            if route else ""
        )
        if self.repeater is not None:
            what += f"; localization: {self.repeater.localization}"
        self.get_logger().info(
            f"{self.mode} mode, {what}, camera {self.image_sub.topic_name} "
            f"({self.transport}, {self._param('image_reliability')}), "
            f"timeout {self.image_timeout} s"
        )

    def _declare_node_parameters(self) -> None:
        for name, (default, text) in NODE_PARAMETERS.items():
            descriptor = ParameterDescriptor(description=text, dynamic_typing=True)
            self.declare_parameter(name, default, descriptor)  # typed by the checks below
        for name in _FIXED_AT_START:
            if not isinstance(self._param(name), str):
                raise ConfigError(f"parameter {name} must be a string, got {self._param(name)!r}")
        self.mode = str(self._param("mode"))
        if self.mode not in ("teach", "repeat"):
            raise ConfigError(f"parameter mode must be teach or repeat, got {self.mode!r}")
        if not self._param("route"):
            raise ConfigError("parameter route must name the route file")
        self.route_path = Path(str(self._param("route"))).expanduser()

    def _start_repeat(self, route: Route) -> None:
        start, segment = str(self._param("start")), self._param("start_segment")
        if start not in ("start", "anywhere"):
            raise ConfigError(f"parameter start must be start or anywhere, got {start!r}")
        fewest = min(route.segments)
        if isinstance(segment, bool) or not isinstance(segment, int) or not (
                0 <= segment < fewest):
            raise ConfigError(f"parameter start_segment must be a segment of the route, 0 to "
                              f"{fewest - 1}, got {segment!r}")
        self.repeater = Repeater(route, repeat=self.config.repeat, control=self.config.control,
                                 relocalize=self.config.relocalize, start_segment=segment)
        if start == "anywhere":
            if self.repeater.belief is None:
                raise ConfigError("parameter start anywhere needs the progress belief "
                                  "(repeat.progress_belief)")
            self.repeater.reset(anywhere=True)
        self.relocalize_srv = self.create_service(Trigger, "~/relocalize", self._on_relocalize)
        self.loop = RobotLoop(self.repeater, self.config.safety,
                              warn=self._warn)
        self.cmd_pub = self.create_publisher(Twist, CMD_VEL_TOPIC, 10)
        period = max(0.01, min(0.1, self.image_timeout / 2))
        self._watchdog = self.create_timer(
            period, self._on_watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _declare_config(self, base: Config, route: Route | None) -> Config:
        dynamic = ParameterDescriptor(dynamic_typing=True)
        values: dict[str, Any] = {}
        for name, default in config_parameters(base).items():
            values[name] = _plain(self.declare_parameter(name, default, dynamic).value)
        if route is not None:
            ignored = changed_route_parameters(values, route.config)
            if ignored:
                self.get_logger().warning(
                    "ignored (fixed by the route, teach again to change them): "
                    + ", ".join(f"{n}={values[n]!r}" for n in ignored)
                )
            values = {n: v for n, v in values.items() if n.partition(".")[0] in REPEAT_SECTIONS}
        return config_from_parameters(values, base)

    def _subscribe(self) -> None:
        topic = str(self._param("image_topic"))
        self.transport = str(self._param("image_transport"))
        if self.transport == "raw":
            msg_type: Any = Image
        elif self.transport == "compressed":
            msg_type = CompressedImage
            topic = topic if topic.rstrip("/").endswith("/compressed") else f"{topic}/compressed"
        else:
            raise ConfigError(
                f"parameter image_transport must be raw or compressed, got {self.transport!r}"
            )
        reliability = str(self._param("image_reliability"))
        if reliability not in ("best_effort", "reliable"):
            raise ConfigError(
                f"parameter image_reliability must be best_effort or reliable, got {reliability!r}"
            )
        qos = sensor_qos(reliable=reliability == "reliable")
        self.image_sub = self.create_subscription(msg_type, topic, self._on_image, qos)

    def _warn(self, text: str) -> None:
        self.get_logger().warning(text)

    @property
    def min_confidence(self) -> float:
        """``safety.min_confidence``: below it the robot is lost and stops."""
        return self.config.safety.min_confidence

    @property
    def image_timeout(self) -> float:
        """``safety.frame_timeout_s``: older frames are dropped, silence stops the robot."""
        return self.config.safety.frame_timeout_s

    # --- parameters at run time -------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter[Any]]) -> SetParametersResult:
        changes = {p.name: _plain(p.value) for p in params}
        try:
            fixed = [n for n in changes if n in _FIXED_AT_START]
            config_changes = {n: v for n, v in changes.items() if "." in n}
            route_fixed = [
                n for n in config_changes
                if self.repeater is None or n.partition(".")[0] not in REPEAT_SECTIONS
            ]  # fmt: skip
            if fixed or route_fixed:
                raise ConfigError(
                    f"{', '.join(fixed + route_fixed)} cannot change while the node runs"
                    + (" (the route fixes it)" if route_fixed and self.repeater else "")
                )
            config = config_from_parameters(config_changes, self.config)
        except GisthomingError as exc:
            self.get_logger().error(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if config_changes and self.repeater is not None:
            if all(n.startswith("safety.") for n in config_changes):
                self.config, self.loop.safety = config, config.safety
            else:
                self._replace_repeater(config)
        return SetParametersResult(successful=True)

    def _replace_repeater(self, config: Config) -> None:
        old = self.repeater
        assert old is not None
        new = Repeater(old.route, repeat=config.repeat, control=config.control,
                       relocalize=config.relocalize)
        new.take_state(old)
        self.repeater, self.config = new, config
        self.loop.repeater, self.loop.safety = new, config.safety

    # --- frames -----------------------------------------------------------------------------

    def _stamp(self, msg: Any) -> tuple[float | None, float]:
        """(header stamp in s or None when zero, age in s by the node clock; 0 when unknown).

        Raises
        ------
        SourceError
            A stamp that is no time (negative seconds, nanoseconds of 1 s or more).
        """
        stamp = msg.header.stamp
        sec, nanosec = int(stamp.sec), int(stamp.nanosec)
        if sec == 0 and nanosec == 0:
            return None, 0.0
        if sec < 0 or not 0 <= nanosec < 10**9:
            raise SourceError(f"header stamp sec={sec} nanosec={nanosec} is not a valid time")
        now = self.get_clock().now().nanoseconds
        return sec + nanosec * 1e-9, (now - (sec * 10**9 + nanosec)) * 1e-9

    def _decode(self, msg: Any) -> ImageArray:
        what = f"frame on {self.image_sub.topic_name}"
        if isinstance(msg, CompressedImage):
            return compressed_from_msg(msg, what)
        return image_from_msg(msg, what)

    def _on_image(self, msg: Any) -> None:
        """Every camera message: a frame for the robot loop or the Teacher, or skipped.

        Nothing in a message stops the node: whatever fails in it (a stamp that is no time,
        a size or encoding the data do not fit, an image too large, an error while it is
        processed) is logged, counted and skipped, and the node goes on with the next one.
        """
        t0 = time.perf_counter()
        try:
            stamp, age = self._stamp(msg)
            if self.repeater is not None and (dropped := self.loop.stale(age)) is not None:
                self._repeat_stale(dropped, stamp)
                return
            image = self._decode(msg)
            if self.repeater is not None:
                self._repeat_frame(image, stamp, t0)
            else:
                self._teach_frame(image, stamp, t0)
        except Exception as exc:  # a bad message or frame: skip it, never stop the node
            self._skip(exc)

    def _skip(self, exc: Exception) -> None:
        """Log (throttled), count and report a message that could not be used."""
        reason = _reason(exc)
        self.skipped += 1
        self._skipped_silent += 1
        self.skip_reason = reason
        self.get_logger().error(
            f"skipped a message on {self.image_sub.topic_name}: {reason} "
            f"({self.skipped} skipped so far)",
            throttle_duration_sec=5.0,
        )
        self._publish_status({"mode": self.mode, "action": "skipped", "reason": reason})

    def _publish_status(self, status: dict[str, Any]) -> None:
        status.update(dropped=self.dropped, skipped=self.skipped, skip_reason=self.skip_reason)
        try:
            self.status_pub.publish(String(data=json.dumps(status)))
        except Exception as exc:  # e.g. the context is shutting down
            self.get_logger().error(f"status not published: {_reason(exc)}",
                                    throttle_duration_sec=5.0)

    def _repeat_stale(self, step: LoopStep, stamp: float | None) -> None:
        self.dropped += 1
        self.cmd_pub.publish(_twist(step))
        self.get_logger().warning(
            f"dropped a stale frame: {step.reason}; check the camera and node clocks: stopping",
            throttle_duration_sec=5.0,
        )
        self._publish_status({"mode": "repeat", "action": step.action.value, "stamp": stamp,
                              "reason": step.reason, "linear": 0.0, "angular": 0.0})

    def _repeat_frame(self, image: ImageArray, stamp: float | None, t0: float) -> None:
        step = self.loop.step(image, stamp=stamp)
        assert step.result is not None
        twist = _twist(step)
        self.cmd_pub.publish(twist)
        self._last_accepted = time.monotonic()
        self._timed_out = False
        self._skipped_silent = 0
        ms = (time.perf_counter() - t0) * 1000.0
        self._note(ms)
        if step.changed:
            self._log_action(step)
        status = repeat_status(step)
        status.update(stamp=stamp, processing_ms=round(ms, 3))
        self._publish_status(status)

    def _on_twist(self, msg: Any) -> None:
        linear, angular = float(msg.linear.x), float(msg.angular.z)
        if math.isfinite(linear) and math.isfinite(angular):
            self._taught_twist = (linear, angular, time.monotonic())

    def _teach_frame(self, image: ImageArray, stamp: float | None, t0: float) -> None:
        assert self.teacher is not None
        # The last fresh command, or 0 while none comes but something publishes them (the
        # teleop is up, the robot stands); nothing known without any publisher.
        speed = turn = None
        if self._taught_twist is not None:
            linear, angular, at = self._taught_twist
            fresh = time.monotonic() - at <= self.config.safety.frame_timeout_s
            speed, turn = (linear, angular) if fresh else (0.0, 0.0)
        elif self._motion_topic and self.count_publishers(self._motion_topic) > 0:
            speed, turn = 0.0, 0.0
        step = self.teacher.add(image, timestamp=stamp, forward_speed=speed, turn_rate=turn)
        self._segments = [s + int(f) for s, f in zip(self._segments, step.new_segment, strict=True)]
        ms = (time.perf_counter() - t0) * 1000.0
        self._note(ms)
        status = {
            "mode": "teach", "frame": self.frames - 1, "stamp": stamp,
            "segments": self._segments, "new_segment": any(step.new_segment),
            "blank": step.blank, "processing_ms": round(ms, 3),
        }  # fmt: skip
        self._publish_status(status)

    def _note(self, ms: float) -> None:
        self.frames += 1
        self.processing_ms.append(ms)
        del self.processing_ms[:-1000]

    def _log_action(self, step: LoopStep) -> None:
        """Log what the robot loop now does, when it changes."""
        log, result = self.get_logger(), step.result
        assert result is not None
        if step.action is Action.FINISHED:
            log.info(f"route finished at frame {result.frame}: stopping")
        elif step.action is Action.LOST and result.state == "lost":
            doing = (f"creeping on at {step.command.linear:g} m/s" if step.command.linear > 0
                     else "stopping")
            log.warning(f"{step.reason or 'lost'}: {doing}")
        elif step.action is Action.LOST:
            log.warning(
                f"lost (confidence {result.confidence:.2f} < {self.min_confidence}): stopping"
            )
        elif step.action is Action.BLANK:
            log.warning(f"blank frame {result.frame} (no information): stopping")
        elif step.action is Action.UNUSABLE:
            log.warning(f"unusable frame: {step.reason}: stopping")
        elif step.index > 0:
            log.info(f"driving again (confidence {result.confidence:.2f})")

    def _on_watchdog(self) -> None:
        silent = time.monotonic() - self._last_accepted
        if self.repeater is None:
            return
        step = self.loop.idle(silent)
        if step is None:
            return
        if not self._timed_out:
            skipped = (f" ({self._skipped_silent} messages skipped, the last: {self.skip_reason})"
                       if self._skipped_silent else "")
            self.get_logger().warning(
                f"no fresh image on {self.image_sub.topic_name} for {silent:.2f} s{skipped}: "
                "stopping"
            )
            self._timed_out = True
        self.cmd_pub.publish(_twist(step))

    # --- saving and shutdown ----------------------------------------------------------------

    def save(self) -> tuple[Route, int]:
        """Write the route taught so far to the ``route`` path (atomic); teaching goes on.

        Returns
        -------
        (Route, int)
            The route written and its size in bytes.

        Raises
        ------
        GisthomingError
            Not in teach mode, no usable frame yet, or the file cannot be written.
        """
        if self.teacher is None:
            raise GisthomingError("save is only available in teach mode")
        shared = {id(self.teacher.extractor): self.teacher.extractor}
        snapshot = copy.deepcopy(self.teacher, shared)
        topic = self.image_sub.topic_name
        route = snapshot.finish({"source": f"ROS 2 topic {topic} ({self.transport})"})
        return route, save_route(route, self.route_path)

    def _on_save(self, request: Any, response: Any) -> Any:
        try:
            route, n_bytes = self.save()
        except GisthomingError as exc:
            self.get_logger().error(f"save failed: {exc}")
            response.success, response.message = False, str(exc)
            return response
        response.success = True
        response.message = (
            f"wrote {self.route_path}: {route.n_frames} frames, segments per path "
            f"{', '.join(map(str, route.segments))}, {n_bytes} bytes"
        )
        self.get_logger().info(response.message)
        return response

    def _on_relocalize(self, request: Any, response: Any) -> Any:
        """``~/relocalize``: search the whole route for the robot's place now."""
        assert self.repeater is not None
        if not self.repeater.relocalize():
            response.success = False
            response.message = ("no whole-route search: relocalize.enabled is false or the "
                                "route is repeated without the progress belief")
        else:
            response.success = True
            reloc = self.repeater.relocalizer
            creeps = reloc is not None and reloc.lost_speed > 0
            doing = "creeps on where its views fit the route" if creeps else "stands"
            response.message = (f"lost: searching the whole route; the robot {doing} until "
                                "the place is found and confirmed")
        self.get_logger().info(f"relocalize: {response.message}")
        return response

    def close(self) -> None:
        """Shutdown duties: a zero Twist (repeat mode) or the final save (teach mode)."""
        if self.repeater is not None:
            if self.context.ok():
                self.cmd_pub.publish(Twist())
                self.cmd_pub.wait_for_all_acked(Duration(seconds=0.5))
            median = statistics.median(self.processing_ms) if self.processing_ms else 0.0
            self.get_logger().info(
                f"stopped after {self.frames} frames (median {median:.2f} ms per frame, "
                f"{self.dropped} stale frames dropped, {self.skipped} messages skipped)"
            )
            return
        if self.teacher is None:
            return
        if self.teacher.n_frames == 0:
            self.get_logger().warning(f"no usable frames taught: {self.route_path} not written")
            return
        try:
            route, n_bytes = self.save()
        except GisthomingError as exc:
            self.get_logger().error(f"final save failed: {exc}")
            return
        self.get_logger().info(
            f"wrote {self.route_path}: {route.n_frames} frames, segments per path "
            f"{', '.join(map(str, route.segments))}, {n_bytes} bytes"
        )


def repeat_status(step: LoopStep) -> dict[str, Any]:
    """The JSON fields of a repeat-mode status message (see the module docstring)."""
    result = step.result
    assert result is not None
    return {
        "mode": "repeat",
        "frame": result.frame,
        "action": step.action.value,
        "segment": result.segment,
        "segments": [p.segment for p in result.paths],
        "progress": round(result.progress, 6),
        "heading_px": round(result.heading_px, 3),
        "heading_rad": round(result.heading_rad, 6),
        "confidence": round(result.confidence, 6),
        "spread_m": None if result.spread_m is None else round(result.spread_m, 4),
        "finished": result.finished,
        "lost": step.action is Action.LOST,
        "state": result.state,
        "state_reason": result.state_reason or None,
        "blank": result.blank,
        "reason": step.reason or None,
        "linear": round(step.command.linear, 6),
        "angular": round(step.command.angular, 6),
    }


def _reason(exc: BaseException) -> str:
    """One line saying what went wrong, for logs and the status."""
    if isinstance(exc, GisthomingError):
        text = str(exc)
    else:
        lines = str(exc).strip().splitlines()  # OpenCV's messages end with the reason
        text = f"{type(exc).__name__}: {lines[-1] if lines else ''}".rstrip(": ")
    return text if len(text) <= 300 else text[:297] + "..."


def _twist(step: LoopStep) -> Any:
    """The Twist of what the robot loop sends."""
    twist = Twist()
    twist.linear.x = float(step.command.linear)
    twist.angular.z = float(step.command.angular)
    return twist


def _plain(value: Any) -> Any:
    """Parameter values as plain Python (arrays as lists)."""
    if isinstance(value, str | bytes) or value is None:
        return value
    try:
        return [_plain(v) for v in value]
    except TypeError:
        return value


def spin(node: GisthomingNode) -> None:
    """Spin ``node`` until its context shuts down or SIGINT / SIGTERM, then :meth:`close` it."""
    import signal

    from rclpy.executors import SingleThreadedExecutor

    def terminate(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    # SIGINT too: a process started in the background by a shell inherits SIGINT ignored, and
    # Python then installs no handler of its own, so Ctrl-C from a launcher would be lost.
    previous = {sig: signal.signal(sig, terminate) for sig in (signal.SIGINT, signal.SIGTERM)}
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        node.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=node.context)

