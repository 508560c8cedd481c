"""The ROS 2 node with real rclpy: steering sign, status, safety stops, teach + save service, CLI.

All traffic stays on this machine: every test's context uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST`` and a random ``ROS_DOMAIN_ID`` (set before ``rclpy.init``, see ``ros_env``). An
executor spins the node under test and a test node in a background thread; frames go one at a
time (the next after the node's status for the previous one), so none is dropped by the
node's keep-newest-only subscription. Skips when rclpy is not installed.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs.msg")

import rclpy
from geometry_msgs.msg import Twist
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from std_srvs.srv import Trigger

from gisthoming.errors import ConfigError, RouteFileError
from gisthoming.imagemsg import encode_raw
from gisthoming.repeat import Repeater
from gisthoming.ros2 import cli as ros2_cli
from gisthoming.ros2.node import GisthomingNode, sensor_qos
from gisthoming.routefile import load_route, save_route
from gisthoming.synthetic import Corridor, CorridorWorld, SyntheticRun, render
from gisthoming.teach import Teacher

STATUS_KEYS = {
    "segment", "progress", "heading_px", "heading_rad", "confidence", "finished", "lost", "frame",
}  # fmt: skip
WAIT = 10.0  # generous per-step timeout (s); steps take milliseconds


@pytest.fixture(scope="module")
def ros_env() -> Iterator[int]:
    """Loopback-only discovery and a random domain for this module's ROS traffic."""
    domain = random.randint(1, 100)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        mp.setenv("ROS_DOMAIN_ID", str(domain))
        mp.delenv("ROS_STATIC_PEERS", raising=False)
        yield domain


@pytest.fixture(scope="module")
def corridor() -> Corridor:
    return CorridorWorld(length_m=4.0).build()


@pytest.fixture(scope="module")
def route_file(synthetic_runs: tuple[SyntheticRun, SyntheticRun],
               tmp_path_factory: pytest.TempPathFactory) -> Path:  # fmt: skip
    teacher = Teacher()
    for image in synthetic_runs[0].frames:
        teacher.add(image)
    path = tmp_path_factory.mktemp("ros2") / "corridor.route"
    save_route(teacher.finish(), path)
    return path


def wait_for(predicate: Callable[[], Any], timeout: float = WAIT, what: str = "") -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.002)
    raise AssertionError(f"timed out after {timeout} s waiting for {what or predicate}")


class Harness:
    """A gisthoming node and a test node (camera publisher, Twist and status subscribers)."""

    def __init__(self, domain: int, params: dict[str, Any], transport: str = "raw") -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)  # fmt: skip
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        try:
            self.node = GisthomingNode(context=self.context, parameter_overrides=overrides)
        except BaseException:
            self.context.try_shutdown()
            raise
        self.peer = Node("camera", context=self.context)
        self.twists: list[tuple[float, float, float]] = []  # (time, linear.x, angular.z)
        self.status: list[dict[str, Any]] = []
        self.peer.create_subscription(Twist, "/cmd_vel", self._on_twist, 100)
        self.peer.create_subscription(String, "/gisthoming/status", self._on_status, 100)
        if transport == "compressed":
            self.pub = self.peer.create_publisher(
                CompressedImage, "/camera/image_raw/compressed", sensor_qos())
        else:
            self.pub = self.peer.create_publisher(Image, "/camera/image_raw", sensor_qos())
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        wait_for(lambda: self.pub.get_subscription_count() >= 1, what="camera subscriber")
        wait_for(lambda: self.node.status_pub.get_subscription_count() >= 1, what="status sub")
        if self.node.repeater is not None:
            wait_for(lambda: self.node.cmd_pub.get_subscription_count() >= 1, what="cmd_vel sub")

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # the context went down under the executor at teardown
            if self.context.ok():
                raise

    def _on_twist(self, msg: Twist) -> None:
        self.twists.append((time.monotonic(), msg.linear.x, msg.angular.z))

    def _on_status(self, msg: String) -> None:
        self.status.append(json.loads(msg.data))

    def image_msg(self, image: np.ndarray, age: float = 0.0) -> Any:
        if isinstance(self.pub.msg_type(), CompressedImage):
            msg = CompressedImage(format="png", data=cv2.imencode(".png", image)[1].tobytes())
        else:
            msg = Image(**encode_raw(image))
        now = self.peer.get_clock().now().nanoseconds - int(age * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 10**9)
        msg.header.frame_id = "camera"
        return msg

    def send(self, image: np.ndarray) -> dict[str, Any]:
        """Publish one frame; return the node's status for it (re-sent if lost in transport)."""
        count = len(self.status)
        for _ in range(3):
            self.pub.publish(self.image_msg(image))
            try:
                wait_for(lambda: len(self.status) > count, timeout=WAIT / 3, what="status")
            except AssertionError:
                continue
            return self.status[-1]
        raise AssertionError("the node never answered a frame")

    def twist_after(self, t: float) -> tuple[float, float, float]:
        """The first Twist received after monotonic time ``t``."""
        return wait_for(lambda: next((x for x in self.twists if x[0] > t), None), what="Twist")

    def close(self) -> None:
        if not self.context.ok():
            return
        self.node.close()
        self.context.try_shutdown()
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


@pytest.fixture
def harness(ros_env: int) -> Iterator[Callable[..., Harness]]:
    made: list[Harness] = []

    def make(params: dict[str, Any], transport: str = "raw") -> Harness:
        made.append(Harness(ros_env, params, transport))
        return made[-1]

    yield make
    for h in made:
        h.close()


def repeat_params(route: Path, **extra: Any) -> dict[str, Any]:
    return {"mode": "repeat", "route": str(route), "safety.frame_timeout_s": 1.0, **extra}


# --- repeat mode -----------------------------------------------------------------------------


def test_heading_offset_turns_the_right_way(harness: Callable[..., Harness], route_file: Path,
                                            corridor: Corridor) -> None:  # fmt: skip
    h = harness(repeat_params(route_file))
    view = {yaw: render(corridor, 0.6, 0.0, math.radians(yaw), width=320, height=240)
            for yaw in (5.0, -5.0, 0.0)}  # fmt: skip
    # yaw +5 deg (turned left): the scene moves right, the route lies to the right: turn right
    t = time.monotonic()
    left = h.send(view[5.0])
    assert set(left) >= STATUS_KEYS and left["mode"] == "repeat"
    assert left["heading_px"] > 5 and left["heading_rad"] > 0 and not left["lost"]
    _, linear, angular = h.twist_after(t)
    assert linear == pytest.approx(0.3) and angular < -0.03
    assert angular == pytest.approx(left["angular"], abs=1e-5)
    assert left["linear"] == pytest.approx(0.3)
    t = time.monotonic()
    right = h.send(view[-5.0])
    assert right["heading_px"] < -5
    _, linear, angular = h.twist_after(t)
    assert linear == pytest.approx(0.3) and angular > 0.03
    straight = h.send(view[0.0])
    assert abs(straight["heading_px"]) < abs(right["heading_px"]) / 3
    assert [s["frame"] for s in h.status] == [0, 1, 2]
    assert straight["processing_ms"] > 0 and straight["dropped"] == 0


def test_following_the_taught_frames_finishes_and_stops(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    h = harness(repeat_params(route_file))
    statuses = [h.send(image) for image in synthetic_runs[0].frames]
    assert not statuses[0]["finished"] and statuses[-1]["finished"]
    # It finishes near the end of the taught frames, not before (once stopped, it no longer
    # moves its belief along the route, whatever the replayed frames do).
    first = next(i for i, s in enumerate(statuses) if s["finished"])
    assert first >= 0.85 * len(statuses)
    assert statuses[first]["progress"] > 0.85
    assert all(s["linear"] == 0.0 and s["angular"] == 0.0 for s in statuses[first:])
    assert all(s["linear"] > 0 for s in statuses[:first] if not s["lost"])
    t = time.monotonic()
    h.send(synthetic_runs[0].frames[-1])
    assert h.twist_after(t)[1:] == (0.0, 0.0)


def test_lost_when_confidence_is_low(harness: Callable[..., Harness], route_file: Path,
                                     synthetic_runs: tuple[SyntheticRun, SyntheticRun],
                                     ) -> None:  # fmt: skip
    h = harness(repeat_params(route_file, **{"safety.min_confidence": 0.3}))
    first = h.send(synthetic_runs[0].frames[0])
    assert not first["lost"] and first["action"] == "drive"
    t = time.monotonic()
    black = h.send(np.zeros((240, 320, 3), np.uint8))
    assert black["action"] == "blank" and black["confidence"] == 0.0 and black["blank"]
    assert not black["lost"]  # a blank frame carries no information; it is not "lost"
    assert (black["linear"], black["angular"]) == (0.0, 0.0)
    assert h.twist_after(t)[1:] == (0.0, 0.0)
    # A view that is no taught one (noise) has a low confidence: lost, zero Twist.
    noise = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    t = time.monotonic()
    lost = h.send(noise)
    assert lost["lost"] and lost["action"] == "lost" and lost["confidence"] < 0.3
    assert h.twist_after(t)[1:] == (0.0, 0.0)
    assert not h.send(synthetic_runs[0].frames[1])["lost"]


def call_trigger(h: Harness, name: str) -> Any:
    client = h.peer.create_client(Trigger, name)
    assert client.wait_for_service(timeout_sec=WAIT)
    future = client.call_async(Trigger.Request())
    wait_for(future.done, what=f"the {name} service")
    return future.result()


def test_relocalize_service_holds_the_robot_until_the_place_is_found(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    h = harness(repeat_params(route_file))
    frames = synthetic_runs[1].frames
    first = h.send(frames[0])
    assert first["state"] == "tracking" and first["action"] == "drive" and first["linear"] > 0
    answer = call_trigger(h, "/gisthoming/relocalize")
    assert answer.success and "searching" in answer.message
    statuses = []
    for image in frames[1:15]:
        t = time.monotonic()
        st = h.send(image)
        statuses.append(st)
        if st["state"] in ("lost", "relocalizing"):
            assert st["action"] in ("lost", "relocalizing") and st["state_reason"]
            assert (st["linear"], st["angular"]) == (0.0, 0.0)
            assert h.twist_after(t)[1:] == (0.0, 0.0)
    assert statuses[0]["state"] in ("lost", "relocalizing")
    # Found and confirmed, it goes on by itself.
    assert statuses[-1]["state"] == "tracking" and statuses[-1]["linear"] > 0


def test_start_anywhere_from_a_parameter(harness: Callable[..., Harness],
                                         route_file: Path,
                                         synthetic_runs: tuple[SyntheticRun, SyntheticRun],
                                         ) -> None:  # fmt: skip
    h = harness(repeat_params(route_file, start="anywhere"))
    st = h.send(synthetic_runs[1].frames[30])
    assert st["state"] in ("lost", "relocalizing") and st["linear"] == 0.0


def test_zero_twist_before_the_first_image_and_after_the_timeout(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    timeout = 0.3
    h = harness(repeat_params(route_file, **{"safety.frame_timeout_s": timeout}))
    wait_for(lambda: h.twists, what="a watchdog Twist before any image")
    assert all(x[1:] == (0.0, 0.0) for x in h.twists)
    t_frame = time.monotonic()
    h.send(synthetic_runs[0].frames[0])
    moving = h.twist_after(t_frame)
    assert moving[1] > 0
    stop = wait_for(lambda: next((x for x in h.twists if x[0] > moving[0] and x[1:] == (0, 0)),
                                 None), what="zero Twist after the timeout")  # fmt: skip
    assert stop[0] - t_frame >= timeout * 0.9
    assert stop[0] - t_frame < timeout + 1.0


def test_stale_frames_are_dropped(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    h = harness(repeat_params(route_file, **{"safety.frame_timeout_s": 0.5}))
    image = synthetic_runs[0].frames[0]
    h.pub.publish(h.image_msg(image, age=2.0))
    wait_for(lambda: h.node.dropped == 1, what="the stale frame to be dropped")
    stale = wait_for(lambda: h.status and h.status[-1], what="the stale frame's status")
    assert stale["action"] == "stale" and "s old" in stale["reason"]
    assert (stale["linear"], stale["angular"], stale["dropped"]) == (0.0, 0.0, 1)
    assert h.node.loop.summary.actions["stale"] == 1 and h.node.loop.summary.frames == 0
    fresh = h.send(image)
    assert fresh["dropped"] == 1 and fresh["frame"] == 0


def publish_and_wait(h: Harness, msg: Any, action: str) -> dict[str, Any]:
    """Publish ``msg`` (again if lost in transport); the node's status of that action."""
    for _ in range(3):
        count = len(h.status)
        h.pub.publish(msg)
        try:
            return wait_for(lambda n=count: next(
                (x for x in h.status[n:] if x.get("action") == action), None),
                timeout=WAIT / 3, what=f"a {action} status")
        except AssertionError:
            continue
    raise AssertionError(f"the node never answered with {action}")


def raw_msg(h: Harness, **fields: Any) -> Image:
    """An Image with these fields, stamped now."""
    msg = Image(**fields)
    msg.header.stamp = h.peer.get_clock().now().to_msg()
    return msg


def test_bad_messages_are_skipped_and_the_node_goes_on(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    """A stamp that is no time, yuv422 of odd width, a step of 2^31 with one row, a stamp far
    in the future: each is logged, counted and skipped (or dropped), and good frames after
    them drive as before."""
    h = harness(repeat_params(route_file, **{"safety.frame_timeout_s": 1.0}))
    frames = synthetic_runs[0].frames
    assert h.send(frames[0])["action"] == "drive"
    negative = h.image_msg(frames[1])
    negative.header.stamp.sec = -5
    bad = [
        (negative, "header stamp sec=-5"),
        (raw_msg(h, height=2, width=3, encoding="yuv422", step=6, data=bytes(12)),
         "needs an even width"),
        (raw_msg(h, height=1, width=4, encoding="mono8", step=2**31, data=bytes(4)),
         "step 2147483648"),
        (raw_msg(h, height=2**20, width=2**20, encoding="bgr8", step=3 * 2**20, data=bytes(9)),
         "larger than"),
        (raw_msg(h, height=4, width=4, encoding="32FC1", step=16, data=bytes(64)),
         "unsupported image encoding"),
    ]
    for n, (msg, why) in enumerate(bad, 1):
        t0 = time.monotonic()
        status = publish_and_wait(h, msg, "skipped")
        assert time.monotonic() - t0 < 2.0
        assert why in status["reason"] and why in status["skip_reason"]
        assert status["skipped"] == n and h.node.skipped == n
    future = publish_and_wait(h, h.image_msg(frames[1], age=-10.0), "stale")
    assert "in the future" in future["reason"] and future["dropped"] == 1
    after = h.send(frames[1])
    assert after["action"] == "drive" and after["frame"] == 1  # none of them reached the loop
    assert after["skipped"] == len(bad) and "unsupported" in after["skip_reason"]
    assert after["dropped"] == 1 and after["linear"] > 0


def test_unusable_frames_stop_the_robot(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    h = harness(repeat_params(route_file))
    frames = synthetic_runs[0].frames
    assert h.send(frames[0])["action"] == "drive"
    noise = np.random.default_rng(3).integers(0, 256, (6, 6, 3), dtype=np.uint8)
    t = time.monotonic()
    tiny = h.send(noise)
    assert tiny["action"] == "unusable" and "far below the taught" in tiny["reason"]
    assert (tiny["linear"], tiny["angular"], tiny["confidence"]) == (0.0, 0.0, 0.0)
    assert tiny["frame"] == 1 and not tiny["lost"] and not tiny["blank"]
    assert h.twist_after(t)[1:] == (0.0, 0.0)
    again = h.send(frames[1])
    assert again["action"] == "drive" and again["frame"] == 1  # the Repeater did not see it


def test_a_huge_compressed_image_is_skipped(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    """400 KB of PNG that declares 20000x20000 pixels is refused by its header."""
    h = harness(repeat_params(route_file, image_transport="compressed"), transport="compressed")
    frames = synthetic_runs[0].frames
    assert h.send(frames[0])["action"] == "drive"
    huge = cv2.imencode(".png", np.zeros((20000, 20000), np.uint8))[1].tobytes()
    msg = CompressedImage(format="png", data=huge)
    msg.header.stamp = h.peer.get_clock().now().to_msg()
    t0 = time.monotonic()
    status = publish_and_wait(h, msg, "skipped")
    assert time.monotonic() - t0 < 2.0
    assert "20000x20000" in status["reason"] and status["skipped"] == 1
    garbage = CompressedImage(format="jpeg", data=b"\xff\xd8\xff\xc0 not a jpeg")
    garbage.header.stamp = h.peer.get_clock().now().to_msg()
    assert publish_and_wait(h, garbage, "skipped")["skipped"] == 2
    after = h.send(frames[1])
    assert after["action"] == "drive" and after["skipped"] == 2


def test_only_bad_messages_stop_the_robot(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    """Skipped messages are no fresh image: the watchdog stops the robot after the timeout."""
    timeout = 0.3
    h = harness(repeat_params(route_file, **{"safety.frame_timeout_s": timeout}))
    t_frame = time.monotonic()
    h.send(synthetic_runs[0].frames[0])
    moving = h.twist_after(t_frame)
    assert moving[1] > 0
    bad = raw_msg(h, height=2, width=3, encoding="yuv422", step=6, data=bytes(12))
    end = time.monotonic() + 3 * timeout
    while time.monotonic() < end:
        h.pub.publish(bad)
        time.sleep(0.03)
    assert h.node.skipped > 5
    stop = next((x for x in h.twists if x[0] > moving[0] and x[1:] == (0, 0)), None)
    assert stop is not None and timeout * 0.9 <= stop[0] - t_frame < timeout + 1.0


def test_only_the_newest_queued_frame_is_processed(
    harness: Callable[..., Harness], route_file: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    h = harness(repeat_params(route_file))
    repeater = h.node.repeater
    assert repeater is not None
    step = repeater.step_maps

    def slow_step(*args: Any, **kwargs: Any) -> Any:
        time.sleep(0.1)  # a slow computer: frames queue while one is processed
        return step(*args, **kwargs)

    monkeypatch.setattr(repeater, "step_maps", slow_step)
    msgs = [h.image_msg(image) for image in synthetic_runs[0].frames[:10]]
    for msg in msgs:
        h.pub.publish(msg)
    last = msgs[-1].header.stamp
    wait_for(lambda: h.status and h.status[-1]["stamp"] == pytest.approx(
        last.sec + last.nanosec * 1e-9, abs=1e-6), what="the newest frame's status")  # fmt: skip
    time.sleep(0.3)
    assert len(h.status) <= 3  # at most the first, one that came during it, and the newest


def test_parameters_at_start_and_at_run_time(harness: Callable[..., Harness],
                                             route_file: Path) -> None:  # fmt: skip
    h = harness(repeat_params(route_file, **{"safety.frame_timeout_s": 1},
                              **{"control.gain": 2, "teach.threshold_rad": 0.3}))
    node = h.node
    assert node.config.control.gain == 2.0  # an integer is fine for a float parameter
    assert node.config.teach.threshold_rad == 0.25  # the route's own (0.3 warned and ignored)
    ok = node.set_parameters([Parameter("control.max_angular", value=0.4)])[0]
    assert ok.successful and node.repeater is not None
    assert node.repeater.config.control.max_angular == 0.4
    bad = node.set_parameters([Parameter("control.gain", value=-1.0)])[0]
    assert not bad.successful and "control.gain" in bad.reason
    fixed = node.set_parameters([Parameter("image.width", value=320)])[0]
    assert not fixed.successful and "image.width" in fixed.reason
    repeater = node.repeater
    assert node.set_parameters([Parameter("safety.min_confidence", value=0.5)])[0].successful
    assert node.min_confidence == 0.5 and node.loop.safety.min_confidence == 0.5
    assert node.repeater is repeater  # a safety change keeps the Repeater and its state
    bad = node.set_parameters([Parameter("safety.min_confidence", value=2.0)])[0]
    assert not bad.successful and "safety.min_confidence" in bad.reason


@pytest.mark.parametrize(("params", "error", "match"), [
    ({"mode": "drive"}, ConfigError, "mode must be teach or repeat"),
    ({"mode": "repeat", "route": ""}, ConfigError, "route must name"),
    ({"mode": "repeat", "route": "/nonexistent/x.route"}, RouteFileError, "x.route"),
    ({"mode": "teach", "route": "/nonexistent/x.route"}, ConfigError, "does not exist"),
    ({"mode": "teach", "teach.threshold_rad": 5.0}, ConfigError, "teach.threshold_rad"),
    ({"mode": "teach", "gist.grid": [6]}, ConfigError, "gist.grid"),
    ({"mode": "teach", "image_transport": "theora"}, ConfigError, "image_transport"),
    ({"mode": "teach", "safety.frame_timeout_s": 0}, ConfigError, "frame_timeout_s must be > 0"),
    ({"mode": "teach", "safety.min_confidence": "high"}, ConfigError,
     "safety.min_confidence must be a number"),
    ({"mode": "teach", "image_topic": 7}, ConfigError, "image_topic must be a string"),
    ({"mode": "teach", "motion_topic": "5cmd"}, ConfigError, "motion_topic: '5cmd' is not"),
])  # fmt: skip
def test_bad_parameters_are_refused(ros_env: int, tmp_path: Path, params: dict[str, Any],
                                    error: type[Exception], match: str) -> None:  # fmt: skip
    assert_node_refuses(ros_env, {"route": str(tmp_path / "r.route"), **params}, error, match)


def assert_node_refuses(ros_env: int, params: dict[str, Any], error: type[Exception],
                        match: str) -> None:
    """Starting the node with ``params`` raises ``error`` matching ``match``."""
    context = Context()
    rclpy.init(context=context, domain_id=ros_env, signal_handler_options=SignalHandlerOptions.NO)
    try:
        with pytest.raises(error, match=match):
            GisthomingNode(context=context,
                           parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    finally:
        context.try_shutdown()


@pytest.mark.parametrize(("params", "match"), [
    ({"start": "middle"}, "start must be start or anywhere"),
    ({"start_segment": 10_000}, "start_segment must be a segment of the route"),
    ({"start_segment": -1}, "start_segment must be a segment of the route"),
])  # fmt: skip
def test_bad_start_parameters_are_refused(ros_env: int, route_file: Path,
                                          params: dict[str, Any], match: str) -> None:
    assert_node_refuses(ros_env, repeat_params(route_file, **params), ConfigError, match)


# --- teach mode ------------------------------------------------------------------------------


def call_save(h: Harness) -> Any:
    client = h.peer.create_client(Trigger, "/gisthoming/save")
    assert client.wait_for_service(timeout_sec=WAIT)
    future = client.call_async(Trigger.Request())
    wait_for(future.done, what="the save service")
    return future.result()


def test_teach_and_save_service_write_a_loadable_route(
    harness: Callable[..., Harness], tmp_path: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    out = tmp_path / "taught.route"
    h = harness({"mode": "teach", "route": str(out)})
    early = call_save(h)
    assert not early.success and "no usable frames" in early.message and not out.exists()
    frames = synthetic_runs[0].frames
    statuses = [h.send(image) for image in frames]
    assert statuses[-1]["mode"] == "teach" and statuses[0]["new_segment"]
    answer = call_save(h)
    assert answer.success, answer.message
    route = load_route(out)
    direct = Teacher()
    for image in frames:
        direct.add(image)
    expected = direct.finish()
    assert route.n_frames == len(frames) and route.segments == expected.segments
    assert f"{out.stat().st_size} bytes" in answer.message
    assert ", ".join(map(str, route.segments)) in answer.message
    # The saved route closes on the last frame's own keyframe (teach.closing_keyframe); the
    # status counts the segments taught so far.
    closing = 0 if statuses[-1]["new_segment"] else 1
    assert [n + closing for n in statuses[-1]["segments"]] == list(route.segments)
    assert np.isfinite(route.motion.timestamps).all()  # header stamps kept
    # Nobody drove it by /cmd_vel: a camera-only route, repeated with the pace belief.
    assert np.isnan(route.motion.forward_speed).all() and Repeater(route).estimates_pace
    # teaching goes on after a save; shutdown writes the longer route
    h.send(frames[-1])
    h.close()
    assert load_route(out).n_frames == len(frames) + 1


def test_teach_records_the_teleop_commands_as_the_taught_motion(
    harness: Callable[..., Harness], tmp_path: Path,
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:  # fmt: skip
    """Driven by Twists on /cmd_vel while teaching: the route knows its motion, and repeats
    with the distance driven; without them (the test above) it is camera-only."""
    out = tmp_path / "driven.route"
    h = harness({"mode": "teach", "route": str(out)})
    teleop = h.peer.create_publisher(Twist, "/cmd_vel", 10)
    wait_for(lambda: teleop.get_subscription_count() >= 1, what="motion subscriber")
    frames = synthetic_runs[0].frames[:30]
    for k, image in enumerate(frames):
        if k >= 5:  # the robot stands for the first frames, then drives
            msg = Twist()
            msg.linear.x, msg.angular.z = 0.25, 0.1
            teleop.publish(msg)
            wait_for(lambda: h.node._taught_twist is not None, what="Twist received")
        h.send(image)
    assert call_save(h).success
    route = load_route(out)
    speed, turn = route.motion.forward_speed, route.motion.turn_rate
    assert np.isfinite(speed).all()
    np.testing.assert_allclose(speed[:5], 0.0)
    np.testing.assert_allclose(speed[5:], 0.25)
    np.testing.assert_allclose(turn[5:], 0.1)
    rep = Repeater(route)
    assert rep.uses_motion and not rep.estimates_pace


def test_teach_from_compressed_transport(harness: Callable[..., Harness], tmp_path: Path,
                                         synthetic_runs: tuple[SyntheticRun, SyntheticRun],
                                         ) -> None:  # fmt: skip
    out = tmp_path / "c.route"
    h = harness({"mode": "teach", "route": str(out), "image_transport": "compressed"},
                transport="compressed")
    assert h.node.image_sub.topic_name == "/camera/image_raw/compressed"
    for image in synthetic_runs[0].frames[:10]:
        h.send(image)
    assert call_save(h).success
    assert load_route(out).n_frames == 10


# --- command line ----------------------------------------------------------------------------


def test_subcommand_parses_ros_args() -> None:
    import argparse

    parser = argparse.ArgumentParser(prog="gisthoming")
    ros2_cli.add_subcommand(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["ros2", "teach", "--route", "r.route", "--transport", "compressed",
                              "--ros-args", "-p", "teach.threshold_rad:=0.2", "-r",
                              "/camera/image_raw:=/cam"])  # fmt: skip
    assert args.func is ros2_cli.run and args.ros2_mode == "teach"
    assert args.ros_args == ["-p", "teach.threshold_rad:=0.2", "-r", "/camera/image_raw:=/cam"]
    assert ros2_cli.parameter_values(args) == {
        "mode": "teach", "route": "r.route", "image_transport": "compressed"}
    args = parser.parse_args(["ros2", "repeat", "r.route", "--gain", "0.5"])
    assert ros2_cli.parameter_values(args)["control.gain"] == 0.5
    args = parser.parse_args(["ros2", "repeat", "r.route", "--start", "anywhere"])
    assert ros2_cli.parameter_values(args)["start"] == "anywhere"
    args = parser.parse_args(["ros2", "repeat", "r.route", "--start-segment", "3"])
    assert ros2_cli.parameter_values(args)["start_segment"] == 3


def test_cli_user_errors_are_one_line(ros_env: int, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    assert ros2_cli.main(["repeat", str(tmp_path / "missing.route")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gisthoming-ros2: error: ") and "missing" in err[0]
    bad = tmp_path / "bad.json"
    bad.write_text('{"teach": {"threshold_rad": 9}}')
    assert ros2_cli.main(["teach", "--route", str(tmp_path / "r.route"), "--config", str(bad)]) == 2
    assert "teach.threshold_rad" in capsys.readouterr().err


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.slow
@pytest.mark.parametrize("inherited", ["default", "ignored"])
def test_gisthoming_ros2_process_teaches_and_saves_on_sigint(
    ros_env: int, tmp_path: Path, synthetic_runs: tuple[SyntheticRun, SyntheticRun],
    inherited: str,
) -> None:
    """``ignored``: started as a shell starts a background job, with SIGINT ignored."""
    out = tmp_path / "proc.route"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gisthoming.ros2.cli", "teach", "--route", str(out),
         "--ros-args", "-r", "/camera/image_raw:=/cam", "-p", "teach.threshold_rad:=0.15"],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=_ignore_sigint if inherited == "ignored" else None,
    )  # fmt: skip
    context = Context()
    rclpy.init(context=context, domain_id=ros_env, signal_handler_options=SignalHandlerOptions.NO)
    try:
        peer = Node("camera", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(peer)
        pub = peer.create_publisher(Image, "/cam", sensor_qos())
        got: list[str] = []
        peer.create_subscription(String, "/gisthoming/status", lambda m: got.append(m.data), 10)
        end = time.monotonic() + 30
        while pub.get_subscription_count() < 1 or peer.count_publishers("/gisthoming/status") < 1:
            assert time.monotonic() < end and proc.poll() is None, "the node did not start"
            executor.spin_once(timeout_sec=0.05)
        frames = synthetic_runs[0].frames[:8]
        for k, image in enumerate(frames):
            for _ in range(3):  # re-send a frame lost in transport
                pub.publish(Image(**encode_raw(image)))
                answer = time.monotonic() + WAIT / 3
                while len(got) <= k and time.monotonic() < answer:
                    executor.spin_once(timeout_sec=0.01)
                if len(got) > k:
                    break
        assert len(got) == len(frames)
        executor.shutdown()
        peer.destroy_node()
    finally:
        context.try_shutdown()
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, output
    assert "wrote" in output and str(out) in output
    route = load_route(out)
    assert route.n_frames == 8 and route.config.teach.threshold_rad == 0.15


def test_wiring_into_the_main_gisthoming_parser(
    ros_env: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gisthoming import cli
    from gisthoming.errors import GisthomingError

    parser = cli.build_parser()  # 'gisthoming ros2 ...' is part of the main command line
    args = parser.parse_args(["ros2", "repeat", str(tmp_path / "missing.route")])
    with pytest.raises(GisthomingError, match=r"missing\.route"):
        args.func(args)
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["ros2", "teach"])  # --route is required
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("gisthoming: error: ")


@pytest.mark.slow
def test_latency_command_json(ros_env: int, capsys: pytest.CaptureFixture[str]) -> None:
    from gisthoming.ros2 import latency

    assert latency.main(["--frames", "5", "--warmup", "1", "--json",
                         "--domain-id", str(ros_env)]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == 5 and (result["width"], result["height"]) == (640, 480)
    assert 0 < result["processing_median_ms"] < result["median_ms"] <= result["max_ms"]
    assert result["p99_ms"] >= result["median_ms"]


# --- closed loop with the simulator ----------------------------------------------------------


@pytest.mark.slow
def test_node_drives_the_simulated_robot_home(harness: Callable[..., Harness],
                                              tmp_path: Path) -> None:
    """The node's /cmd_vel is the only thing that moves the robot: camera -> node -> wheels."""
    pytest.importorskip("mujoco")
    pytest.importorskip("skimage")
    from gisthoming.control import Command
    from gisthoming.sim.engine import CameraConfig, Simulator
    from gisthoming.sim.experiment import builtin_scenes
    from gisthoming.sim.robot import DiffDrive, Pose, offset_pose
    from gisthoming.sim.runs import TrialConfig, teach_run
    from gisthoming.sim.scoring import score_trial

    tc = TrialConfig(camera=CameraConfig(width=320, height=240))
    scene, _ = builtin_scenes("hallway", length_m=3.0)
    with Simulator(scene, tc.camera) as sim:
        taught = teach_run(sim, trial=tc)
        route = tmp_path / "hallway.route"
        save_route(taught.route, route)
        h = harness(repeat_params(route))
        start = offset_pose(Pose(*taught.trajectory[0]), 0.2, math.radians(-6))
        base = DiffDrive(start, tc.drive, np.random.default_rng(7))
        dt = 1.0 / tc.camera.rate_hz
        poses, finished = [], False
        # Real time: frames are stamped by the clock, and the node's progress belief moves by
        # the commanded speed times the time between stamps, so the world must move by dt
        # between frames that are dt apart.
        due = time.monotonic()
        for _ in range(3 * len(taught.trajectory)):
            sim.set_pose(base.pose)
            poses.append(base.pose.as_array())
            time.sleep(max(0.0, due - time.monotonic()))
            due = max(due, time.monotonic()) + dt
            t = time.monotonic()
            status = h.send(sim.render())
            _, linear, angular = h.twist_after(t)
            if status["finished"]:
                finished = True
                assert (linear, angular) == (0.0, 0.0)
                break
            base.step(Command(linear, angular), dt)
    assert finished
    assert status["spread_m"] is not None  # the route recorded its motion: the belief is on
    score = score_trial(taught.trajectory, np.asarray(poses))
    assert score.success, score.reason
    assert score.cross_track_max_m < 0.5
