"""ROS bag input (``bag:PATH[#TOPIC]``): round trips through bags written with rosbags' writers.

Every test writes its bags itself (ROS 1 ``.bag``, ROS 2 sqlite3 and MCAP) from rendered
corridor frames, reads them back through :func:`gisthoming.open_source` and compares pixels,
timestamps and speeds. The whole module skips when ``rosbags`` is not installed.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from gisthoming import cli
from gisthoming.bag import BagSource, split_spec  # registers bag:
from gisthoming.config import Config
from gisthoming.errors import SourceError
from gisthoming.imagemsg import decode_compressed, decode_raw, encode_raw
from gisthoming.routefile import load_route
from gisthoming.sources import Frame, open_source
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import Teacher

KINDS = ("ros1", "sqlite3", "mcap")
T0 = 1_700_000_000 * 10**9  # bag time of the first frame, ns
DT = 100_000_000  # 10 frames/s


# --- writing bags ----------------------------------------------------------------------------


@dataclass
class Msg:
    """One message to write: topic, ROS 2 type name, bag time (ns), fields (built per store)."""

    topic: str
    msgtype: str
    t_ns: int
    fields: dict[str, Any]


def _build(store: Any, msgtype: str, fields: dict[str, Any], ros1: bool) -> Any:
    """Instantiate a message of ``store`` from nested plain fields (header / twist helpers)."""
    types = store.types
    f = dict(fields)
    if "stamp_ns" in f:
        ns = f.pop("stamp_ns")
        stamp = types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        extra = {"seq": 0} if ros1 else {}
        f["header"] = types["std_msgs/msg/Header"](stamp=stamp, frame_id="camera", **extra)
    vec = types["geometry_msgs/msg/Vector3"]
    if msgtype == "geometry_msgs/msg/Twist":
        linear, angular = vec(x=f["v"], y=0.0, z=0.0), vec(x=0.0, y=0.0, z=f["w"])
        return types[msgtype](linear=linear, angular=angular)
    if msgtype in ("geometry_msgs/msg/TwistStamped", "nav_msgs/msg/Odometry"):
        twist = types["geometry_msgs/msg/Twist"](
            linear=vec(x=f.pop("v"), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=f.pop("w"))
        )
        if msgtype == "geometry_msgs/msg/TwistStamped":
            return types[msgtype](header=f["header"], twist=twist)
        pose = types["geometry_msgs/msg/PoseWithCovariance"](
            pose=types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=np.zeros(36),
        )
        twc = types["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36))
        return types[msgtype](header=f["header"], child_frame_id="base", pose=pose, twist=twc)
    if msgtype == "sensor_msgs/msg/CompressedImage":
        data = np.frombuffer(f["data"], np.uint8)
        return types[msgtype](header=f["header"], format=f["format"], data=data)
    f["data"] = np.frombuffer(f["data"], np.uint8)
    return types[msgtype](**f)


def write_bag(path: Path, kind: str, messages: Sequence[Msg]) -> Path:
    """Write ``messages`` as a ROS 1 bag (``kind="ros1"``) or ROS 2 bag (sqlite3 / mcap)."""
    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_KILTED)
    writer: Any = (
        Writer1(path) if ros1 else Writer2(
            path, version=9,
            storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3,
        )
    )  # fmt: skip
    with writer:
        conns: dict[str, Any] = {}
        for m in messages:
            if m.topic not in conns:
                conns[m.topic] = writer.add_connection(m.topic, m.msgtype, typestore=store)
            obj = _build(store, m.msgtype, m.fields, ros1)
            data = store.serialize_ros1(obj, m.msgtype) if ros1 else store.serialize_cdr(
                obj, m.msgtype
            )
            writer.write(conns[m.topic], m.t_ns, data)
    return path


def bag_path(tmp_path: Path, kind: str, name: str = "run") -> Path:
    return tmp_path / (f"{name}.bag" if kind == "ros1" else name)


def image_msgs(frames: Sequence[np.ndarray], encoding: str = "bgr8", *,
               topic: str = "/camera/image_raw", stamp: bool = True) -> list[Msg]:  # fmt: skip
    out = []
    for i, bgr in enumerate(frames):
        t = T0 + i * DT
        img = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if encoding == "mono8" else bgr
        fields = encode_raw(img, encoding)
        fields["stamp_ns"] = t - 5_000_000 if stamp else 0  # header 5 ms before bag time
        out.append(Msg(topic, "sensor_msgs/msg/Image", t, fields))
    return out


def compressed_msgs(frames: Sequence[np.ndarray], ext: str, topic: str) -> list[Msg]:
    out = []
    for i, bgr in enumerate(frames):
        ok, buf = cv2.imencode(ext, bgr)
        assert ok
        fields = {"stamp_ns": T0 + i * DT, "format": ext.lstrip(".").replace("jpg", "jpeg"),
                  "data": buf.tobytes()}  # fmt: skip
        out.append(Msg(topic, "sensor_msgs/msg/CompressedImage", T0 + i * DT, fields))
    return out


def twist_msgs(n: int, *, topic: str = "/cmd_vel", msgtype: str = "geometry_msgs/msg/Twist",
               offset_ns: int = -DT // 2) -> list[Msg]:  # fmt: skip
    """One motion message between consecutive frames: speed 0.1 * (i + 1), turn -0.01 * i."""
    out = []
    for i in range(n):
        t = T0 + i * DT + offset_ns
        fields: dict[str, Any] = {"v": 0.1 * (i + 1), "w": -0.01 * i}
        if msgtype != "geometry_msgs/msg/Twist":
            fields["stamp_ns"] = t
        out.append(Msg(topic, msgtype, t, fields))
    return out


def read_all(spec: str) -> list[Frame]:
    with open_source(spec) as source:
        return list(source)


@pytest.fixture(scope="module")
def frames(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> list[np.ndarray]:
    return synthetic_runs[0].frames[:6]


# --- round trips -----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("encoding", ["bgr8", "rgb8", "mono8"])
def test_raw_image_round_trip(kind: str, encoding: str, frames: list[np.ndarray],
                              tmp_path: Path) -> None:  # fmt: skip
    path = write_bag(bag_path(tmp_path, kind), kind, image_msgs(frames, encoding))
    got = read_all(f"bag:{path}")
    assert len(got) == len(frames)
    for i, (frame, bgr) in enumerate(zip(got, frames, strict=True)):
        want = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if encoding == "mono8" else bgr
        assert frame.index == i
        assert frame.image.dtype == np.uint8 and frame.image.shape == want.shape
        assert np.array_equal(frame.image, want)
        assert frame.timestamp == pytest.approx((T0 + i * DT - 5_000_000) * 1e-9, abs=1e-6)
        assert frame.forward_speed is None and frame.turn_rate is None
    with open_source(f"bag:{path}") as source:
        assert source.length == len(frames)
        assert "/camera/image_raw" in source.description


@pytest.mark.parametrize("kind", KINDS)
def test_compressed_png_exact_and_jpeg_close(kind: str, frames: list[np.ndarray],
                                             tmp_path: Path) -> None:  # fmt: skip
    msgs = compressed_msgs(frames, ".png", "/cam/png/compressed") + compressed_msgs(
        frames, ".jpg", "/cam/jpeg/compressed"
    )
    path = write_bag(bag_path(tmp_path, kind), kind, sorted(msgs, key=lambda m: m.t_ns))
    png = read_all(f"bag:{path}#/cam/png/compressed")
    jpeg = read_all(f"bag:{path}#cam/jpeg/compressed")  # leading slash optional
    assert len(png) == len(jpeg) == len(frames)
    for a, b, want in zip(png, jpeg, frames, strict=True):
        assert np.array_equal(a.image, want)
        assert np.abs(b.image.astype(int) - want).mean() < 4
        assert a.timestamp == pytest.approx(T0 * 1e-9 + a.index * 0.1, abs=1e-6)


@pytest.mark.parametrize("kind", KINDS)
def test_twist_speeds_attach_the_most_recent(kind: str, frames: list[np.ndarray],
                                             tmp_path: Path) -> None:  # fmt: skip
    # twist i is recorded half a frame before frame i, except that the first is missing
    twists = twist_msgs(len(frames))[1:]
    msgs = sorted(image_msgs(frames) + twists, key=lambda m: m.t_ns)
    path = write_bag(bag_path(tmp_path, kind), kind, msgs)
    got = read_all(f"bag:{path}")
    assert got[0].forward_speed is None and got[0].turn_rate is None
    for frame in got[1:]:
        assert frame.forward_speed == pytest.approx(0.1 * (frame.index + 1))
        assert frame.turn_rate == pytest.approx(-0.01 * frame.index)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_odometry_is_preferred_to_cmd_vel_and_twist_stamped_works(
    kind: str, frames: list[np.ndarray], tmp_path: Path
) -> None:
    odom = [Msg(m.topic, m.msgtype, m.t_ns, {**m.fields, "v": m.fields["v"] * 10})
            for m in twist_msgs(len(frames), topic="/odom", msgtype="nav_msgs/msg/Odometry")]
    stamped = twist_msgs(len(frames), topic="/robot/cmd_vel",
                         msgtype="geometry_msgs/msg/TwistStamped")  # fmt: skip
    both = write_bag(bag_path(tmp_path, kind, "both"), kind,
                     sorted(image_msgs(frames) + odom + stamped, key=lambda m: m.t_ns))
    only = write_bag(bag_path(tmp_path, kind, "only"), kind,
                     sorted(image_msgs(frames) + stamped, key=lambda m: m.t_ns))
    got = read_all(f"bag:{both}")
    assert [f.forward_speed for f in got] == pytest.approx([1.0 * (i + 1) for i in range(6)])
    assert "motion from /odom" in BagSource(both).description
    got = read_all(f"bag:{only}")
    assert [f.forward_speed for f in got] == pytest.approx([0.1 * (i + 1) for i in range(6)])
    assert [f.turn_rate for f in got] == pytest.approx([-0.01 * i for i in range(6)])
    assert BagSource(both, motion_topic="").motion_topic is None


def test_twist_on_other_topic_is_not_motion(frames: list[np.ndarray], tmp_path: Path) -> None:
    msgs = image_msgs(frames) + twist_msgs(len(frames), topic="/joy_teleop/twist")
    path = write_bag(tmp_path / "a.bag", "ros1", sorted(msgs, key=lambda m: m.t_ns))
    assert all(f.forward_speed is None for f in read_all(f"bag:{path}"))


@pytest.mark.parametrize("kind", KINDS)
def test_zero_header_stamp_falls_back_to_bag_time(kind: str, frames: list[np.ndarray],
                                                  tmp_path: Path) -> None:  # fmt: skip
    path = write_bag(bag_path(tmp_path, kind), kind, image_msgs(frames, stamp=False))
    stamps = [f.timestamp for f in read_all(f"bag:{path}")]
    assert stamps == pytest.approx([(T0 + i * DT) * 1e-9 for i in range(len(frames))], abs=1e-6)


@pytest.mark.parametrize("kind", ["sqlite3", "mcap"])
def test_ros2_storage_file_opens_directly(kind: str, frames: list[np.ndarray],
                                          tmp_path: Path) -> None:  # fmt: skip
    path = write_bag(tmp_path / "run", kind, image_msgs(frames))
    (storage,) = [p for p in path.iterdir() if p.suffix in (".db3", ".mcap")]
    assert len(read_all(f"bag:{storage}")) == len(frames)


def test_first_image_topic_by_name_and_chosen_topic(frames: list[np.ndarray],
                                                    tmp_path: Path) -> None:  # fmt: skip
    msgs = (image_msgs(frames[:3], topic="/b/image_raw")
            + image_msgs(frames[3:], "mono8", topic="/a/image_raw"))  # fmt: skip
    path = write_bag(tmp_path / "two", "mcap", sorted(msgs, key=lambda m: m.t_ns))
    with open_source(f"bag:{path}") as source:
        assert source.length == 3 and "/a/image_raw" in source.description
        assert "first of 2 image topics" in source.description
        assert all(f.image.ndim == 2 for f in source)
    chosen = read_all(f"bag:{path}#/b/image_raw")
    assert len(chosen) == 3 and np.array_equal(chosen[2].image, frames[2])


def test_source_iterates_twice_and_refuses_when_closed(frames: list[np.ndarray],
                                                       tmp_path: Path) -> None:  # fmt: skip
    path = write_bag(tmp_path / "a.bag", "ros1", image_msgs(frames))
    source = open_source(f"bag:{path}")
    assert len(list(source)) == len(list(source)) == len(frames)
    source.close()
    with pytest.raises(SourceError, match="closed"):
        list(source)


def test_split_spec(tmp_path: Path) -> None:
    assert split_spec("run.bag") == ("run.bag", None)
    assert split_spec("run.bag#/cam/image") == ("run.bag", "/cam/image")
    assert split_spec("run/#") == ("run/", None)
    odd = tmp_path / "a#b.bag"
    odd.write_bytes(b"")
    assert split_spec(str(odd)) == (str(odd), None)


# --- teaching from a bag ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def teach_bag(synthetic_runs: tuple[SyntheticRun, SyntheticRun],
              tmp_path_factory: pytest.TempPathFactory) -> Path:  # fmt: skip
    run = synthetic_runs[0]
    msgs = image_msgs(run.frames) + twist_msgs(len(run.frames))
    path = tmp_path_factory.mktemp("bags") / "teach.bag"
    return write_bag(path, "ros1", sorted(msgs, key=lambda m: m.t_ns))


def test_teacher_fed_by_a_bag_equals_teaching_from_frames(
    teach_bag: Path, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    # The angle rule alone: the length bounds are metres with the bag's speeds, frames without.
    angle_only = Config().replace(**{"teach.segment_m": (0.0, 0.0),
                                     "teach.segment_frames": (0, 0)})
    direct = Teacher(angle_only)
    for image in synthetic_runs[0].frames:
        direct.add(image)
    teacher = Teacher(angle_only)
    with open_source(f"bag:{teach_bag}") as source:
        for f in source:
            teacher.add(f.image, timestamp=f.timestamp, forward_speed=f.forward_speed,
                        turn_rate=f.turn_rate)  # fmt: skip
    a, b = direct.finish(), teacher.finish()
    assert a.segments == b.segments and a.n_frames == b.n_frames == len(synthetic_runs[0])
    for pa, pb in zip(a.paths, b.paths, strict=True):
        assert np.array_equal(pa.keyframes, pb.keyframes)
    assert b.motion.known
    assert b.motion.forward_speed[3] == pytest.approx(0.4)


def test_cli_teach_from_a_bag(teach_bag: Path, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    out = tmp_path / "bag.route"
    assert cli.main(["teach", f"bag:{teach_bag}#/camera/image_raw", "-o", str(out), "-q"]) == 0
    printed = capsys.readouterr().out
    assert "ROS bag" in printed and "71 frames" in printed
    route = load_route(out)
    assert route.n_frames == 71 and route.motion.known
    assert route.motion.timestamps[0] == pytest.approx((T0 - 5_000_000) * 1e-9)


@pytest.mark.slow
def test_cli_repeat_moves_the_belief_by_the_recorded_speed(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Replaying a recording, the progress belief moves as the recording drove (its speeds and
    stamps); a folder of images records no speed, so the belief is off there."""
    run = synthetic_runs[0]
    # The synthetic frames are 0.05 m apart, straight: 0.5 m/s at 10 Hz.
    twists = [Msg("/cmd_vel", "geometry_msgs/msg/Twist", T0 + i * DT - DT // 2,
                  {"v": 0.05 / (DT * 1e-9), "w": 0.0}) for i in range(len(run.frames))]
    bag = write_bag(tmp_path / "drive.bag", "ros1",
                    sorted(image_msgs(run.frames) + twists, key=lambda m: m.t_ns))
    route = tmp_path / "bag.route"
    assert cli.main(["teach", f"bag:{bag}", "-o", str(route), "-q"]) == 0
    capsys.readouterr()
    assert cli.main(["repeat", str(route), f"bag:{bag}", "--json-summary", "-q"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert "(the distance the recording drove" in summary["localization"]
    assert summary["finished"]
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, image in enumerate(synthetic_runs[0].frames):
        cv2.imwrite(str(folder / f"{i:03d}.png"), image)
    assert cli.main(["repeat", str(route), str(folder), "--json-summary", "-q"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["localization"].startswith("local window")
    assert "records no speed" in summary["localization"]
    assert summary["finished"]


# --- errors ----------------------------------------------------------------------------------


def _error(spec: str, capsys: pytest.CaptureFixture[str]) -> str:
    assert cli.main(["teach", spec, "-o", "x.route", "-q"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gisthoming: error: ")
    return lines[0]


def test_errors_are_one_line(frames: list[np.ndarray], tmp_path: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    assert "bag does not exist" in _error(f"bag:{tmp_path / 'missing.bag'}", capsys)
    (tmp_path / "text.bag").write_text("hello")
    assert "not a ROS bag" in _error(f"bag:{tmp_path / 'text.bag'}", capsys)
    (tmp_path / "x.mcap").write_bytes(b"\x00" * 64)
    assert "not a ROS bag" in _error(f"bag:{tmp_path / 'x.mcap'}", capsys)
    (tmp_path / "folder").mkdir()
    assert "metadata.yaml" in _error(f"bag:{tmp_path / 'folder'}", capsys)
    assert "needs a path" in _error("bag:", capsys)

    only_twist = write_bag(tmp_path / "twist.bag", "ros1", twist_msgs(3))
    msg = _error(f"bag:{only_twist}", capsys)
    assert "no image topic" in msg and "/cmd_vel (geometry_msgs/msg/Twist)" in msg

    path = write_bag(tmp_path / "img", "sqlite3",
                     sorted(image_msgs(frames[:2]) + twist_msgs(2), key=lambda m: m.t_ns))
    msg = _error(f"bag:{path}#/nope", capsys)
    assert "/nope is not in the bag" in msg and "image topics: /camera/image_raw" in msg
    assert "not images" in _error(f"bag:{path}#/cmd_vel", capsys)


def test_unsupported_encoding_names_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fields = {"height": 2, "width": 2, "encoding": "32FC1", "is_bigendian": 0, "step": 8,
              "data": bytes(16), "stamp_ns": T0}  # fmt: skip
    depth = Msg("/depth", "sensor_msgs/msg/Image", T0, fields)
    path = write_bag(tmp_path / "f.bag", "ros1", [depth])
    msg = _error(f"bag:{path}", capsys)
    assert "unsupported image encoding '32FC1'" in msg and "/depth message 0" in msg


def test_missing_rosbags_gives_the_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(SourceError, match=r"gisthoming\[ros\]"):
        open_source("bag:whatever.bag")


# --- encodings -------------------------------------------------------------------------------


def test_sixteen_bit_padding_byte_order_and_alpha() -> None:
    values = np.array([[0, 257, 65535], [514, 1028, 2570]], np.uint16)
    for big in (False, True):
        raw = values.astype(">u2" if big else "<u2").tobytes()
        padded = b"".join(raw[r * 6:(r + 1) * 6] + b"\xff\xff" for r in range(2))
        for enc in ("mono16", "16UC1"):
            out = decode_raw(2, 3, enc, 8, padded, is_bigendian=big)
            assert out.tolist() == [[0, 1, 255], [2, 4, 10]]
    bgra = np.dstack([np.full((2, 2), v, np.uint8) for v in (10, 20, 30, 40)])
    assert decode_raw(2, 2, "bgra8", 8, bgra.tobytes())[0, 0].tolist() == [10, 20, 30]
    assert decode_raw(2, 2, "rgba8", 8, bgra.tobytes())[0, 0].tolist() == [30, 20, 10]
    assert decode_raw(2, 2, "rgb8", 6, bgra[..., :3].tobytes())[0, 0].tolist() == [30, 20, 10]
    with pytest.raises(SourceError, match="needs 12"):
        decode_raw(2, 2, "rgb8", 6, bytes(5))
    with pytest.raises(SourceError, match="step 2 is less than 6"):
        decode_raw(2, 2, "rgb8", 2, bytes(12))


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_patterns_demosaic_to_the_right_colour(pattern: str) -> None:
    # a uniform colour (B, G, R) = (40, 120, 220) sampled through the colour filter array
    colour = {"b": 40, "g": 120, "r": 220}
    tile = np.array([[colour[pattern[0]], colour[pattern[1]]],
                     [colour[pattern[2]], colour[pattern[3]]]], np.uint8)  # fmt: skip
    mosaic = np.tile(tile, (8, 8))
    out = decode_raw(16, 16, f"bayer_{pattern}8", 16, mosaic.tobytes())
    assert out.shape == (16, 16, 3)
    assert np.abs(out[4:12, 4:12].astype(int) - [40, 120, 220]).max() <= 2


def test_yuv422_and_compressed_errors() -> None:
    # Y = 100 with neutral chroma: grey 98 (OpenCV's video range, 1.164 * (Y - 16))
    uyvy = np.array([[128, 100, 128, 100]], np.uint8)  # U Y V Y
    assert np.abs(decode_raw(1, 2, "yuv422", 4, uyvy.tobytes()).astype(int) - 98).max() <= 1
    yuyv = np.array([[100, 128, 100, 128]], np.uint8)  # Y U Y V
    assert np.abs(decode_raw(1, 2, "yuv422_yuy2", 4, yuyv.tobytes()).astype(int) - 98).max() <= 1
    with pytest.raises(SourceError, match="cannot decode 'jpeg'"):
        decode_compressed("jpeg", b"not a jpeg")


# --- malformed messages ----------------------------------------------------------------------


def _bad_image(t_ns: int, **fields: Any) -> Msg:
    base = {"height": 2, "width": 2, "encoding": "mono8", "is_bigendian": 0, "step": 2,
            "data": bytes(4), "stamp_ns": t_ns}  # fmt: skip
    return Msg("/camera/image_raw", "sensor_msgs/msg/Image", t_ns, {**base, **fields})


BAD_IMAGES = {  # what a tester sent -> what the skip says
    "yuv422 of odd width": ({"width": 3, "encoding": "yuv422", "step": 6, "data": bytes(12)},
                            "needs an even width"),
    "a step of 2^31 with one row": ({"height": 1, "width": 4, "step": 2**31, "data": bytes(4)},
                                    "step 2147483648"),
    "data shorter than the rows": ({"height": 100, "width": 100, "step": 100},
                                   "4 bytes of data"),
    "float depth": ({"encoding": "32FC1", "step": 8, "data": bytes(16)},
                    "unsupported image encoding"),
}


def test_malformed_messages_are_skipped_and_teach_and_repeat_go_on(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], tmp_path: Path,
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture,
) -> None:
    frames = synthetic_runs[0].frames
    good = image_msgs(frames)
    bad = [_bad_image(good[0].t_ns - DT // 2 + 5 * k * DT, **fields)
           for k, (fields, _) in enumerate(BAD_IMAGES.values())]  # the first before any frame
    bag = write_bag(tmp_path / "bad.bag", "ros1", sorted(good + bad, key=lambda m: m.t_ns))
    with open_source(f"bag:{bag}") as source:
        read = list(source)
        assert isinstance(source, BagSource) and source.skipped == len(bad)
        assert source.first_skipped is not None and "message 0 of" in source.first_skipped
    assert len(read) == len(frames) and [f.index for f in read] == list(range(len(frames)))
    assert all(np.array_equal(f.image, image) for f, image in zip(read, frames, strict=True))
    warned = [r.getMessage() for r in caplog.records if r.name == "gisthoming.bag"]
    assert len(warned) == len(bad)
    for text, (_, why) in zip(warned, BAD_IMAGES.values(), strict=True):
        assert text.startswith("skipped ") and why in text and "/camera/image_raw message" in text
    route = tmp_path / "bad.route"
    assert cli.main(["teach", f"bag:{bag}", "-o", str(route), "-q"]) == 0
    out = capsys.readouterr().out
    assert f"taught {len(frames)} frames" in out and "4 unreadable messages skipped" in out
    assert load_route(route).n_frames == len(frames)
    assert cli.main(["repeat", str(route), f"bag:{bag}", "-q"]) == 0
    out = capsys.readouterr().out
    assert f"repeated {len(frames)} frames" in out and "4 unreadable messages skipped" in out


@pytest.mark.parametrize("case", list(BAD_IMAGES))
def test_a_topic_of_unreadable_messages_is_a_one_line_error(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    fields, why = BAD_IMAGES[case]
    bag = write_bag(tmp_path / "bad.bag", "ros1",
                    [_bad_image(T0 + k * DT, **fields) for k in range(3)])
    line = _error(f"bag:{bag}", capsys)
    assert not [r for r in caplog.records if r.name == "gisthoming.bag"]  # the error says it
    assert "no readable image on /camera/image_raw" in line and "3 messages skipped" in line
    assert why in line and "/camera/image_raw message 0 of" in line
