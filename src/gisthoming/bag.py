"""Frames from ROS bags: ROS 1 ``.bag`` files and ROS 2 bags (sqlite3 or MCAP), without ROS.

:func:`gisthoming.sources.open_source` opens bags through :func:`open_bag` (the ``bag`` entry
point of the ``gisthoming.sources`` group, loaded when a spec first uses the scheme):

* ``bag:PATH`` -- the first image topic of the bag (topic names in sorted order);
* ``bag:PATH#/camera/image_raw`` -- a chosen topic.

``PATH`` is a ROS 1 ``.bag`` file, a ROS 2 bag folder (the one holding ``metadata.yaml``), or a
ROS 2 storage file (``.db3`` or ``.mcap``). Reading needs the pure-Python ``rosbags`` package
(``pip install "gisthoming[ros]"``); it is imported only when a bag is opened.

Image topics carry ``sensor_msgs/msg/Image`` (the encodings of
:mod:`gisthoming.imagemsg`) or ``sensor_msgs/msg/CompressedImage`` (decoded with
``cv2.imdecode``). A frame's timestamp is the message's header stamp in seconds, or the bag's
receive time where the stamp is zero.

Motion: if the bag holds ``nav_msgs/msg/Odometry`` (preferred: it is measured), or a
``geometry_msgs/msg/Twist`` / ``TwistStamped`` on a topic whose name contains ``cmd_vel``,
every frame gets the most recent forward speed (``linear.x``) and turn rate (``angular.z``,
positive = left) recorded before it in bag time (``None`` before the first one).

A message that cannot be read (damaged, or an image whose size, ``step`` or encoding its data
do not fit, see :mod:`gisthoming.imagemsg`) is skipped: a warning is logged (``logging``,
logger ``gisthoming.bag``; the first :data:`WARNINGS` of them, those before the first frame
once it comes), the source counts it
(:attr:`BagSource.skipped`, and its description says how many), and the frames go on. A topic
none of whose messages can be read raises :class:`~gisthoming.errors.SourceError` naming the
first one.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gisthoming.errors import SourceError
from gisthoming.imagemsg import compressed_from_msg, image_from_msg
from gisthoming.sources import BaseSource, Frame

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
IMAGE_TYPES = (IMAGE, COMPRESSED)

INSTALL_HINT = 'reading ROS bags needs the rosbags package: pip install "gisthoming[ros]"'

WARNINGS = 10
"""Skipped messages logged one by one per pass through a bag; the rest are only counted."""

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: its name, message type and message count."""

    name: str
    msgtype: str
    count: int


def _anyreader() -> Any:
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:
        raise SourceError(INSTALL_HINT) from exc
    return AnyReader


def _default_typestore() -> Any:
    """Type definitions for bags that embed none (old ROS 2 sqlite3 bags)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.LATEST)


def _open_reader(path: Path) -> Any:
    """An opened ``AnyReader`` of ``path``, or a one-line :class:`SourceError`."""
    reader_cls = _anyreader()
    if not path.exists():
        raise SourceError(f"bag does not exist: {path}")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise SourceError(f"not a ROS bag: {path} (a ROS 2 bag folder holds metadata.yaml)")
    try:
        reader = reader_cls([path], default_typestore=_default_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises many kinds on foreign or damaged files
        why = " ".join(str(a) for a in exc.args) or type(exc).__name__
        raise SourceError(f"not a ROS bag (or damaged): {path} ({why})") from exc
    return reader


def _speed_and_turn(msg: Any, msgtype: str) -> tuple[float, float]:
    if msgtype == ODOMETRY:
        twist = msg.twist.twist
    elif msgtype == TWIST_STAMPED:
        twist = msg.twist
    else:
        twist = msg
    return float(twist.linear.x), float(twist.angular.z)


def _stamp(msg: Any) -> float | None:
    header = getattr(msg, "header", None)
    if header is None:
        return None
    stamp = header.stamp
    sec = int(getattr(stamp, "sec", 0))
    nsec = int(getattr(stamp, "nanosec", 0))
    return sec + nsec * 1e-9 if sec or nsec else None


class BagSource(BaseSource):
    """Frames of one image topic of a ROS 1 or ROS 2 bag (see the module docstring).

    Parameters
    ----------
    path : str or PathLike
        ``.bag`` file, ROS 2 bag folder, or ``.db3`` / ``.mcap`` file.
    topic : str, optional
        Image topic; default: the first (sorted by name) ``Image`` or ``CompressedImage`` topic.
    motion_topic : str, optional
        Odometry or Twist topic for the frames' speeds; default: an ``Odometry`` topic, else a
        Twist on a ``cmd_vel`` topic, else none. ``""`` turns motion off.

    Raises
    ------
    SourceError
        Missing path, not a bag, no image topic, unknown topic (the message lists the topics).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        topic: str | None = None,
        *,
        motion_topic: str | None = None,
    ) -> None:
        self.path = Path(path).expanduser()
        reader = _open_reader(self.path)
        try:
            self.topics: tuple[BagTopic, ...] = tuple(
                BagTopic(name, info.msgtype or "?", int(info.msgcount))
                for name, info in sorted(reader.topics.items())
            )
        finally:
            reader.close()
        images = [t for t in self.topics if t.msgtype in IMAGE_TYPES]
        self.image_topic = self._pick_image(images, topic)
        self.motion_topic = self._pick_motion(motion_topic)
        self.length = self.image_topic.count
        self.skipped = 0
        self.first_skipped: str | None = None
        self._pending: list[str] | None = None
        more = (
            f", first of {len(images)} image topics" if topic is None and len(images) > 1 else ""
        )
        kind = "compressed " if self.image_topic.msgtype == COMPRESSED else ""
        motion = f", motion from {self.motion_topic.name}" if self.motion_topic else ""
        self._described = (
            f"ROS bag {self.path} topic {self.image_topic.name} "
            f"({self.length} {kind}images{more}{motion}"
        )
        self.description = self._described + ")"

    def _pick_image(self, images: list[BagTopic], topic: str | None) -> BagTopic:
        if topic is None:
            if not images:
                found = ", ".join(f"{t.name} ({t.msgtype})" for t in self.topics) or "none"
                raise SourceError(
                    f"no image topic (sensor_msgs/msg/Image or CompressedImage) in bag "
                    f"{self.path}; topics: {found}"
                )
            return images[0]
        name = topic if topic.startswith("/") else "/" + topic
        for t in images:
            if t.name == name:
                return t
        listed = ", ".join(t.name for t in images) or "none"
        other = next((t for t in self.topics if t.name == name), None)
        what = f"is a {other.msgtype} topic, not images" if other else "is not in the bag"
        raise SourceError(f"topic {name} {what} ({self.path}); image topics: {listed}")

    def _pick_motion(self, motion_topic: str | None) -> BagTopic | None:
        if motion_topic == "":
            return None
        kinds = (ODOMETRY, TWIST, TWIST_STAMPED)
        if motion_topic is not None:
            name = motion_topic if motion_topic.startswith("/") else "/" + motion_topic
            found = next((t for t in self.topics if t.name == name), None)
            if found is None or found.msgtype not in kinds:
                listed = ", ".join(t.name for t in self.topics if t.msgtype in kinds) or "none"
                raise SourceError(
                    f"motion topic {name} is not an Odometry or Twist topic of bag {self.path}; "
                    f"candidates: {listed}"
                )
            return found
        odometry = [t for t in self.topics if t.msgtype == ODOMETRY]
        cmd_vel = [
            t for t in self.topics if t.msgtype in (TWIST, TWIST_STAMPED) and "cmd_vel" in t.name
        ]
        candidates = odometry or cmd_vel
        return candidates[0] if candidates else None

    def __iter__(self) -> Iterator[Frame]:
        """Yield the image topic's frames in bag order, with the latest recorded motion."""
        self._check_open()
        reader = _open_reader(self.path)
        try:
            wanted = {self.image_topic.name}
            if self.motion_topic is not None:
                wanted.add(self.motion_topic.name)
            connections = [c for c in reader.connections if c.topic in wanted]
            speed: float | None = None
            turn: float | None = None
            index = 0  # frames yielded
            counts = {name: 0 for name in wanted}  # messages read per topic
            self.skipped, self.first_skipped = 0, None
            self._pending = []  # warnings held until a frame comes
            for connection, bag_ns, raw in reader.messages(connections=connections):
                topic = connection.topic
                what = f"{topic} message {counts[topic]} of {self.path}"
                counts[topic] += 1
                try:
                    msg = reader.deserialize(raw, connection.msgtype)
                    if topic != self.image_topic.name:
                        speed, turn = _speed_and_turn(msg, connection.msgtype)
                        continue
                    if connection.msgtype == COMPRESSED:
                        image = compressed_from_msg(msg, what)
                    else:
                        image = image_from_msg(msg, what)
                    stamp = _stamp(msg)
                except Exception as exc:  # one bad message does not end the recording
                    self._skip(what, exc)
                    continue
                timestamp = stamp if stamp is not None else bag_ns * 1e-9
                if self._pending is not None:
                    for text in self._pending:  # frames follow: these were skips, not the end
                        _log.warning(text)
                    self._pending = None
                yield Frame(image, index, timestamp, forward_speed=speed, turn_rate=turn)
                index += 1
            if index == 0 and self.first_skipped is not None:
                raise SourceError(
                    f"no readable image on {self.image_topic.name} of {self.path}: "
                    f"{_count(self.skipped, 'message')} skipped, the first: {self.first_skipped}"
                )
        finally:
            reader.close()

    def _skip(self, what: str, exc: Exception) -> None:
        """Count, describe and (the first :data:`WARNINGS`) log a message that was skipped."""
        if isinstance(exc, SourceError):
            reason = str(exc)
        else:
            lines = str(exc).strip().splitlines()
            reason = f"cannot decode {what}: {lines[-1] if lines else type(exc).__name__}"
        self.skipped += 1
        if self.first_skipped is None:
            self.first_skipped = reason
        self.description = (f"{self._described}; "
                            f"{_count(self.skipped, 'unreadable message')} skipped)")
        if self.skipped <= WARNINGS:
            more = " (further ones are only counted)" if self.skipped == WARNINGS else ""
            text = f"skipped {reason}{more}"
            if self._pending is None:
                _log.warning(text)
            else:  # a topic that never gives a frame is one error, not a warning per message
                self._pending.append(text)


def _count(n: int, thing: str) -> str:
    return f"{n} {thing}" + ("" if n == 1 else "s")


def split_spec(rest: str) -> tuple[str, str | None]:
    """``"PATH#TOPIC"`` -> ``("PATH", "TOPIC")``; ``"PATH"`` -> ``("PATH", None)``.

    The last ``#`` separates the topic, unless the whole text names an existing path.
    """
    text = rest.strip()
    if "#" not in text or Path(text).expanduser().exists():
        return text, None
    path, _, topic = text.rpartition("#")
    return path, (topic.strip() or None)


def open_bag(rest: str) -> BagSource:
    """The opener of ``bag:PATH[#TOPIC]`` (entry point ``bag`` of ``gisthoming.sources``)."""
    path, topic = split_spec(rest)
    if not path:
        raise SourceError("bag: needs a path, e.g. bag:run.bag or bag:run/#/camera/image_raw")
    return BagSource(path, topic)
