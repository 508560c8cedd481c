"""Image-in to Twist-out latency of the ROS 2 node over loopback.

::

    gisthoming-ros2-latency [--frames N] [--warmup W] [--route FILE] [--two-processes]
                            [--transport raw|compressed] [--reliable] [--fastdds-large-shm]
                            [--json]            (or: python -m gisthoming.ros2.latency ...)

A camera node publishes 640x480 frames (a rendered corridor drive, ``bgr8``, or JPEG with
``--transport compressed``) one at a time; for each, the time from just before ``publish`` to
the arrival of the gisthoming node's ``/cmd_vel`` Twist is measured on the same clock, then the
next frame goes (the node's image timeout is set to 60 s, so that no watchdog Twist is
counted). The gisthoming node runs in this process (its own executor thread) or, with
``--two-processes``, as ``gisthoming-ros2 repeat`` in a child process. Without ``--route`` a
route is taught from the rendered corridor first. Reported: median, p99, mean and max over
``N`` frames after ``W`` warm-up frames, and the node's own processing time (its status).

Traffic stays on this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is set, and a
random ``ROS_DOMAIN_ID`` in 1..100 unless ``--domain-id`` is given.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gisthoming.commandline import EXIT_USAGE, ArgumentParser
from gisthoming.imagemsg import encode_raw

WIDTH, HEIGHT = 640, 480

#: Fast DDS profile with a 16 MiB shared-memory segment (the default 512 KiB cannot carry a
#: best-effort 640x480 bgr8 frame between processes) and UDP on loopback only.
FASTDDS_LARGE_SHM = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_large</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <maxMessageSize>4194304</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="gisthoming_large_shm" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_large</transport_id>
          <transport_id>udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""
LOST_HINT = (
    "between processes Fast DDS's default 512 KiB shared-memory segment cannot carry a "
    "best-effort 640x480 frame; try --reliable or --fastdds-large-shm"
)


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0..100, linear interpolation)."""
    return float(np.percentile(np.asarray(values, dtype=np.float64), q))


def summary(latencies_ms: Sequence[float], processing_ms: Sequence[float]) -> dict[str, Any]:
    """Median, p99, mean and max of the end-to-end and the node's processing times (ms)."""
    out: dict[str, Any] = {"frames": len(latencies_ms)}
    for key, values in (("", latencies_ms), ("processing_", processing_ms)):
        if values:
            out[f"{key}median_ms"] = round(statistics.median(values), 3)
            out[f"{key}p99_ms"] = round(percentile(values, 99), 3)
            out[f"{key}mean_ms"] = round(statistics.fmean(values), 3)
            out[f"{key}max_ms"] = round(max(values), 3)
    return out


def _frames() -> tuple[list[np.ndarray], list[np.ndarray]]:
    from gisthoming.synthetic import CorridorWorld, repeat_run, teach_run

    corridor = CorridorWorld(length_m=4.0).build()
    teach = teach_run(corridor, width=WIDTH, height=HEIGHT).frames
    return teach, repeat_run(corridor, width=WIDTH, height=HEIGHT).frames


def _teach_route(frames: list[np.ndarray], path: Path) -> None:
    from gisthoming.routefile import save_route
    from gisthoming.teach import Teacher

    teacher = Teacher()
    for image in frames:
        teacher.add(image)
    save_route(teacher.finish({"source": "gisthoming.ros2.latency corridor"}), path)


def _messages(frames: list[np.ndarray], transport: str) -> list[Any]:
    from sensor_msgs.msg import CompressedImage, Image

    out: list[Any] = []
    for image in frames:
        if transport == "compressed":
            data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
            out.append(CompressedImage(format="jpeg", data=data))
        else:
            out.append(Image(**encode_raw(image)))
        out[-1].header.frame_id = "camera"
    return out


@contextmanager
def _spinning(context: Any, nodes: Sequence[Any]) -> Iterator[None]:
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=5)
        executor.shutdown()


def _wait(predicate: Callable[..., bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.0005)


def _ping_pong(args: argparse.Namespace, camera: Any, pub: Any, msgs: list[Any],
               twists: list[float], processing: list[float],
               child: bool) -> tuple[list[float], list[float]]:  # fmt: skip
    """Send the frames one at a time; (end-to-end ms, node processing ms) per measured frame."""
    latencies: list[float] = []
    node_ms: list[float] = []
    clock = camera.get_clock()
    for k in range(args.warmup + args.frames):
        msg = msgs[k % len(msgs)]
        before, done = len(twists), len(processing)
        for attempt in range(3):  # a best-effort frame lost in transport is re-sent
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(clock.now().nanoseconds, 10**9)
            t0 = time.perf_counter()
            pub.publish(msg)
            try:
                _wait(lambda b=before: len(twists) > b, 2.0, "the Twist")
                break
            except RuntimeError:
                if attempt == 2:
                    hint = f" ({LOST_HINT})" if child and not args.reliable else ""
                    raise RuntimeError(f"no Twist for frame {k} in 3 tries{hint}") from None
        # the status follows the Twist; the next frame waits for it
        _wait(lambda d=done: len(processing) > d, 2.0, f"the status of frame {k}")
        if k >= args.warmup:
            latencies.append((twists[before] - t0) * 1000.0)
            node_ms.append(processing[done])
    return latencies, node_ms


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """Run the measurement described by parsed ``args``; return the summary dict."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import get_rmw_implementation_identifier
    from std_msgs.msg import String

    from gisthoming.ros2.node import GisthomingNode, sensor_qos

    domain = args.domain_id if args.domain_id is not None else random.randint(1, 100)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    teach, repeat = _frames()
    tmp = tempfile.TemporaryDirectory(prefix="gisthoming-latency-")
    folder = Path(tmp.name)
    if args.fastdds_large_shm:
        (folder / "fastdds.xml").write_text(FASTDDS_LARGE_SHM, encoding="utf-8")
        os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(folder / "fastdds.xml")
    route = Path(args.route) if args.route else folder / "corridor.route"
    if not args.route:
        _teach_route(teach, route)
    msgs = _messages(repeat, args.transport)
    reliability = "reliable" if args.reliable else "best_effort"
    params = {"mode": "repeat", "route": str(route), "image_transport": args.transport,
              "image_reliability": reliability, "safety.frame_timeout_s": 60.0,
              "safety.min_confidence": 0.0}  # fmt: skip
    context = Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    child: subprocess.Popen[bytes] | None = None
    nodes: list[Any] = []
    try:
        if args.two_processes:
            ros = [a for k, v in params.items() if k not in ("mode", "route")
                   for a in ("-p", f"{k}:={v}")]  # fmt: skip
            cmd = [sys.executable, "-m", "gisthoming.ros2.cli", "repeat", str(route),
                   "--ros-args", *ros]  # fmt: skip
            with (folder / "node.log").open("w") as log:
                child = subprocess.Popen(cmd, env=dict(os.environ), stdout=log, stderr=log)
        else:
            overrides = [Parameter(k, value=v) for k, v in params.items()]
            nodes.append(GisthomingNode(context=context, parameter_overrides=overrides))
        camera = Node("latency_camera", context=context)
        nodes.append(camera)
        topic = "/camera/image_raw" + ("/compressed" if args.transport == "compressed" else "")
        pub = camera.create_publisher(type(msgs[0]), topic, sensor_qos(reliable=args.reliable))
        twists: list[float] = []
        processing: list[float] = []
        camera.create_subscription(Twist, "/cmd_vel", lambda m: twists.append(time.perf_counter()),
                                   100)  # fmt: skip
        camera.create_subscription(
            String, "/gisthoming/status",
            lambda m: processing.append(float(json.loads(m.data)["processing_ms"])), 100,
        )  # fmt: skip
        with _spinning(context, nodes):
            _wait(lambda: pub.get_subscription_count() > 0
                  and camera.count_publishers("/cmd_vel") > 0
                  and camera.count_publishers("/gisthoming/status") > 0, 60,
                  "the gisthoming node")  # fmt: skip
            time.sleep(0.3)  # let the endpoints finish matching
            latencies, node_ms = _ping_pong(args, camera, pub, msgs, twists, processing,
                                            child is not None)  # fmt: skip
        result = summary(latencies, node_ms)
        result["rmw"] = get_rmw_implementation_identifier()
    finally:
        for node in nodes:
            if isinstance(node, GisthomingNode):
                node.close()
            node.destroy_node()
        context.try_shutdown()
        if child is not None:
            child.terminate()
            child.wait(timeout=10)
            if args.verbose:
                print((folder / "node.log").read_text(), file=sys.stderr)
        tmp.cleanup()
    result.update(
        width=WIDTH, height=HEIGHT, transport=args.transport, warmup=args.warmup,
        node="two processes" if args.two_processes else "same process", domain_id=domain,
        reliability=reliability, fastdds_large_shm=bool(args.fastdds_large_shm),
    )  # fmt: skip
    return result


def build_parser() -> argparse.ArgumentParser:
    """Arguments of the latency command."""
    p = ArgumentParser(
        prog="gisthoming-ros2-latency",
        description="Measure the image-in to Twist-out latency of the gisthoming ROS 2 node "
        "over loopback: median, p99, mean and max over the measured frames, and the node's own "
        "processing time. Traffic stays on this machine.",
    )
    p.add_argument("--frames", type=int, default=300, help="frames measured (default 300)")
    p.add_argument("--warmup", type=int, default=20,
                   help="frames sent first and not measured (default 20)")
    p.add_argument("--route", help="route file (default: taught from a rendered corridor)")
    p.add_argument("--two-processes", action="store_true",
                   help="run the node as gisthoming-ros2 in a child process")
    p.add_argument("--transport", choices=("raw", "compressed"), default="raw",
                   help="bgr8 Image messages, or JPEG CompressedImage (default raw)")
    p.add_argument("--reliable", action="store_true",
                   help="reliable camera QoS (publisher and node) instead of best effort")
    p.add_argument("--fastdds-large-shm", action="store_true",
                   help="Fast DDS profile with a 16 MiB shared-memory segment (both processes)")
    p.add_argument("-v", "--verbose", action="store_true", help="show the child node's log")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: random in 1..100)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print the latency; return the exit status."""
    args = build_parser().parse_args(argv)
    if args.frames < 1 or args.warmup < 0:
        print("gisthoming-ros2-latency: error: need --frames >= 1 and --warmup >= 0",
              file=sys.stderr)
        return EXIT_USAGE
    try:
        result = measure(args)
    except ImportError as exc:
        print(f'gisthoming-ros2-latency: error: needs rclpy: pip install "gisthoming[ros]" '
              f"({exc})", file=sys.stderr)  # fmt: skip
        return EXIT_USAGE
    except RuntimeError as exc:
        print(f"gisthoming-ros2-latency: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result))
        return 0
    print(
        f"gisthoming ROS 2 latency: {WIDTH}x{HEIGHT} {args.transport} frames over loopback "
        f"({result['rmw']}, {result['reliability']}"
        f"{', large SHM' if result['fastdds_large_shm'] else ''}, domain {result['domain_id']}), "
        f"node in {result['node']}\n"
        f"  image in -> Twist out  median {result['median_ms']:.2f} ms  p99 "
        f"{result['p99_ms']:.2f} ms  (mean {result['mean_ms']:.2f}, max {result['max_ms']:.2f}; "
        f"{result['frames']} frames after {args.warmup} warm-up)\n"
        f"  node processing        median {result['processing_median_ms']:.2f} ms  p99 "
        f"{result['processing_p99_ms']:.2f} ms"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
