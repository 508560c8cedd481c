"""What the baseline methods share: the step interface, their stored routes, the steering.

A baseline is taught frame by frame (:class:`BaselineTeacher`: the camera image and the distance
the base's odometry measured since the last frame, with the velocities it was driven at) and
gives a :class:`BaselineRoute`: what the method stores, as bytes (:meth:`BaselineRoute.to_bytes`,
the size reported as its storage), read back as the robot would read it
(:func:`route_from_bytes`). Repeating (:class:`BaselineRepeater`), each frame gives a
:class:`BaselineStep`: the heading error, the place along the route (the index of the stored
view the method is at), the command and whether the route is finished, as the
:class:`~gisthoming.repeat.Repeater` gives them for gisthoming.

A route's bytes are a numpy ``.npz`` archive (no pickle): the method's name, its settings as
JSON, and its arrays; stored images are PNG-encoded inside it (lossless, as a method that
keeps images for correlation would store them).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.config import ControlConfig
from gisthoming.control import Command, steer
from gisthoming.errors import GisthomingError

ByteArray = NDArray[np.uint8]

#: Frames in a row with a lower score than the best one at the last stored view, after which
#: a view-sequence method (``matsumoto``, ``entropy``) declares the route finished: it has
#: passed the place where the last view was taken.
PAST_LAST_FRAMES = 3


@dataclass(frozen=True)
class BaselineStep:
    """One repeat frame of a baseline method.

    Attributes
    ----------
    heading_px : float
        Horizontal offset of the current view from the stored one, in camera pixels
        (positive: the stored view's content appears to the right: the robot must turn right).
    heading_rad : float
        The same as an angle (``heading_px`` over the image width times the field of view).
    place : int
        Index of the stored view the method is at (0 .. ``n_places - 1``).
    command : Command
        The velocity command.
    finished : bool
        The method declares the route finished (the command is zero).
    score : float
        The method's match score against the stored view at ``place`` (higher: better).
    """

    heading_px: float
    heading_rad: float
    place: int
    command: Command
    finished: bool
    score: float


class BaselineRepeater(Protocol):
    """Repeats a baseline route, one frame at a time."""

    @property
    def n_places(self) -> int:
        """Stored views (images or feature sets)."""

    def step(self, image: NDArray[np.uint8], travelled_m: float) -> BaselineStep:
        """One camera frame (shape (H, W, 3) or (H, W)) and the odometry since the last."""


class BaselineRoute(Protocol):
    """What a baseline method stores for a route."""

    method: str

    @property
    def n_places(self) -> int:
        """Stored views (images or feature sets)."""

    def to_bytes(self) -> bytes:
        """The route as stored (an ``.npz`` archive)."""

    def repeater(self, control: ControlConfig) -> BaselineRepeater:
        """A repeater of this route that steers with ``control``."""


class BaselineTeacher(Protocol):
    """Builds a baseline route during the teach drive."""

    def add(self, image: NDArray[np.uint8], travelled_m: float, forward_speed: float,
            turn_rate: float) -> None:
        """One camera frame, the odometry since the last frame, the velocities driven."""

    def finish(self) -> BaselineRoute:
        """The route (the last frame is always stored: the goal)."""


def grey(image: NDArray[np.generic]) -> NDArray[np.uint8]:
    """A uint8 grey image from (H, W) or (H, W, 3) (RGB channel mean)."""
    arr = np.asarray(image)
    if arr.ndim == 3:
        arr = arr.mean(axis=2)
    if arr.ndim != 2 or arr.size == 0:
        raise GisthomingError(f"a frame must have shape (H, W) or (H, W, 3), got {arr.shape}")
    out: NDArray[np.uint8] = np.clip(arr, 0, 255).astype(np.uint8)
    return out


def resized(image: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.uint8]:
    """``image`` at ``size`` (width, height), area-averaged."""
    if image.shape[1] == size[0] and image.shape[0] == size[1]:
        return image
    return np.asarray(cv2.resize(image, size, interpolation=cv2.INTER_AREA), dtype=np.uint8)


def png(image: NDArray[np.uint8]) -> ByteArray:
    """The PNG encoding of a grey image (the bytes a method that stores images keeps)."""
    ok, buf = cv2.imencode(".png", image)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise GisthomingError("could not encode an image as PNG")
    return np.asarray(buf, dtype=np.uint8).ravel()


def unpng(buf: ByteArray) -> NDArray[np.uint8]:
    """A grey image from its PNG bytes."""
    image = cv2.imdecode(np.asarray(buf, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise GisthomingError("a stored image of the baseline route is not a PNG image")
    return np.asarray(image, dtype=np.uint8)


def pack(method: str, settings: dict[str, Any], arrays: dict[str, NDArray[Any]],
         compressed: bool = False) -> bytes:
    """A route archive: the method, its settings and its arrays (no pickle).

    ``compressed``: deflate the arrays (``numpy.savez_compressed``), for arrays that are not
    compressed already (features); PNG images are.
    """
    out = io.BytesIO()
    named: dict[str, NDArray[Any]] = {"method": np.asarray(method),
                                      "settings": np.asarray(json.dumps(settings)), **arrays}
    save: Callable[..., None] = np.savez_compressed if compressed else np.savez
    save(out, **named)
    return out.getvalue()


def unpack(data: bytes) -> tuple[str, dict[str, Any], dict[str, NDArray[Any]]]:
    """The method, settings and arrays of a route archive (:func:`pack`)."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise GisthomingError(f"not a baseline route archive: {exc}") from None
    try:
        method = str(arrays.pop("method"))
        settings = json.loads(str(arrays.pop("settings")))
    except (KeyError, json.JSONDecodeError) as exc:
        raise GisthomingError(f"a baseline route archive lacks its method or settings: {exc}"
                              ) from None
    return method, settings, arrays


def packed_images(images: list[NDArray[np.uint8]]) -> dict[str, NDArray[Any]]:
    """Grey images as one array of their PNG bytes and the offsets between them."""
    bufs = [png(im) for im in images]
    ends = np.cumsum([b.size for b in bufs]).astype(np.int64)
    return {"png": np.concatenate(bufs) if bufs else np.zeros(0, np.uint8), "png_ends": ends}


def unpacked_images(arrays: dict[str, NDArray[Any]]) -> list[NDArray[np.uint8]]:
    """The images of :func:`packed_images`."""
    buf, ends = arrays["png"], arrays["png_ends"]
    starts = np.concatenate([[0], ends[:-1]])
    return [unpng(buf[a:b]) for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]


def parabola_peak(scores: NDArray[np.floating], k: int) -> float:
    """Sub-sample position of the peak at ``k`` of a 1-D curve (a parabola through 3 points)."""
    if 0 < k < scores.size - 1:
        y0, y1, y2 = float(scores[k - 1]), float(scores[k]), float(scores[k + 1])
        den = y0 - 2.0 * y1 + y2
        if den < 0:
            return k + float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
    return float(k)


def steer_baseline(heading_px: float, image_width: int, control: ControlConfig,
                   finished: bool, turn_rate: float = 0.0,
                   forward_speed: float | None = None) -> tuple[float, Command]:
    """The heading angle and the command of a baseline (gisthoming's P controller).

    ``turn_rate`` (rad/s) is added as feed-forward (Bearnav replays the taught turn rate);
    ``forward_speed`` replaces ``control.forward_speed`` (the taught speed).
    """
    heading_rad = heading_px / image_width * math.radians(control.hfov_deg)
    if finished:
        return heading_rad, Command(0.0, 0.0)
    cfg = control if forward_speed is None else _with_speed(control, forward_speed)
    command = steer(heading_rad, _plain(cfg))
    angular = max(-cfg.max_angular, min(cfg.max_angular, command.angular + turn_rate))
    return heading_rad, Command(command.linear, angular)


def _with_speed(control: ControlConfig, speed: float) -> ControlConfig:
    return dataclasses.replace(control, forward_speed=max(0.0, speed))


def _plain(control: ControlConfig) -> ControlConfig:
    """The controller without gisthoming's additions (no feed-forward, approach, integral)."""
    return dataclasses.replace(control, feedforward=False, approach_m=0.0, integral_s=0.0)


class PastLast:
    """The finish rule of the view-sequence methods (:data:`PAST_LAST_FRAMES`).

    At the last stored view the score rises while the robot approaches the place it was taken
    and falls once it has passed it.
    """

    def __init__(self) -> None:
        self.best = -math.inf
        self.lower = 0

    def update(self, score: float) -> bool:
        """The score at the last view this frame; True once the robot has passed it."""
        if score > self.best:
            self.best, self.lower = score, 0
        else:
            self.lower += 1
        return self.lower >= PAST_LAST_FRAMES
