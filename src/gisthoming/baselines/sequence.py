"""A route as a sequence of stored views: the frame of Matsumoto's VSRR and entropy homing.

Teaching stores a grey view every ``spacing_m`` metres of odometry (the first frame, and the
last frame as the goal). Repeating, the robot is at one stored view ``i``; every frame the
current view is matched against views ``i`` and ``i + 1`` (a method's :data:`Match`: the
horizontal offset and a score), the robot moves on to ``i + 1`` when that view matches better,
and it steers by the offset from the view it is at. At the last view it stops once the score
has fallen for :data:`~gisthoming.baselines.common.PAST_LAST_FRAMES` frames after its best
(it has passed the place the view was taken).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.baselines.common import (
    BaselineStep,
    PastLast,
    grey,
    pack,
    packed_images,
    steer_baseline,
    unpacked_images,
)
from gisthoming.config import ControlConfig
from gisthoming.errors import GisthomingError

GreyImage = NDArray[np.uint8]

#: ``match(stored, current)``: (offset of the current view from the stored one in the stored
#: view's pixels, score; higher is better), both prepared by the method.
Match = Callable[[GreyImage, GreyImage], tuple[float, float]]


@dataclass
class ViewSequenceRoute:
    """Stored grey views and the odometry distance at which each was taken.

    Attributes
    ----------
    method : str
    views : list of ndarray of uint8, shape (h, w)
    distance_m : ndarray of float64, shape (n,)
    camera_width : int
        Width of the camera frames, for the heading in camera pixels.
    settings : dict
        The method's settings, stored with the route.
    """

    method: str
    views: list[GreyImage]
    distance_m: NDArray[np.float64]
    camera_width: int
    settings: dict[str, Any] = field(default_factory=dict)
    prepare: Callable[[GreyImage], GreyImage] | None = None
    match: Match | None = None

    @property
    def n_places(self) -> int:
        """Stored views."""
        return len(self.views)

    def to_bytes(self) -> bytes:
        """The stored views (PNG), their distances and the settings, as an ``.npz`` archive."""
        arrays = packed_images(self.views)
        arrays["distance_m"] = np.asarray(self.distance_m, dtype=np.float32)
        arrays["camera_width"] = np.asarray(self.camera_width, dtype=np.int64)
        return pack(self.method, self.settings, arrays)

    @classmethod
    def from_arrays(cls, method: str, settings: dict[str, Any],
                    arrays: dict[str, NDArray[Any]]) -> ViewSequenceRoute:
        """The route of :meth:`to_bytes`'s archive (:func:`~.common.unpack`)."""
        try:
            views = unpacked_images(arrays)
            distance = np.asarray(arrays["distance_m"], dtype=np.float64)
            width = int(arrays["camera_width"])
        except KeyError as exc:
            raise GisthomingError(f"a {method} route archive lacks {exc}") from None
        if not views or len(views) != distance.size:
            raise GisthomingError(f"a {method} route archive has {len(views)} views and "
                                  f"{distance.size} distances")
        return cls(method, views, distance, width, settings)

    def repeater(self, control: ControlConfig) -> ViewSequenceRepeater:
        """Repeat with ``control``; ``prepare`` and ``match`` must be set by the method."""
        if self.prepare is None or self.match is None:
            raise GisthomingError(f"the {self.method} route has no matching attached")
        return ViewSequenceRepeater(self, self.prepare, self.match, control)


class ViewSequenceTeacher:
    """Stores a prepared view every ``spacing_m`` of odometry, and the last frame.

    Parameters
    ----------
    method : str
    spacing_m : float
    prepare : callable
        Grey camera frame -> the stored view (e.g. resized).
    match : Match
        The method's matching, attached to the route it teaches.
    settings : dict
    """

    def __init__(self, method: str, spacing_m: float, prepare: Callable[[GreyImage], GreyImage],
                 match: Match, settings: dict[str, Any]) -> None:
        if not spacing_m > 0:
            raise GisthomingError(f"{method}: the spacing of stored views must be > 0 m")
        self.method, self.spacing_m, self.prepare = method, float(spacing_m), prepare
        self.match = match
        self.settings = settings
        self.views: list[GreyImage] = []
        self.distance: list[float] = []
        self._odometry = 0.0
        self._last: tuple[GreyImage, float] | None = None
        self._width = 0

    def add(self, image: NDArray[np.uint8], travelled_m: float, forward_speed: float = 0.0,
            turn_rate: float = 0.0) -> None:
        """One frame of the teach drive and the odometry since the last."""
        g = grey(image)
        self._width = g.shape[1]
        self._odometry += max(0.0, float(travelled_m))
        view = self.prepare(g)
        if not self.views or self._odometry - self.distance[-1] >= self.spacing_m:
            self.views.append(view)
            self.distance.append(self._odometry)
            self._last = None
        else:
            self._last = (view, self._odometry)

    def finish(self) -> ViewSequenceRoute:
        """The route; the last frame is stored as the goal view."""
        if not self.views:
            raise GisthomingError(f"{self.method}: no frames were taught")
        views, distance = list(self.views), list(self.distance)
        if self._last is not None:
            views.append(self._last[0])
            distance.append(self._last[1])
        return ViewSequenceRoute(self.method, views, np.asarray(distance), self._width,
                                 self.settings, self.prepare, self.match)


class ViewSequenceRepeater:
    """Follows a :class:`ViewSequenceRoute` (the module docstring's rule)."""

    def __init__(self, route: ViewSequenceRoute, prepare: Callable[[GreyImage], GreyImage],
                 match: Match, control: ControlConfig) -> None:
        self.route, self.prepare, self.match, self.control = route, prepare, match, control
        self.place = 0
        self.finished = False
        self._end = PastLast()
        self._scale = route.camera_width / route.views[0].shape[1]

    @property
    def n_places(self) -> int:
        """Stored views."""
        return self.route.n_places

    def step(self, image: NDArray[np.uint8], travelled_m: float = 0.0) -> BaselineStep:
        """One frame: match views ``place`` and ``place + 1``, move on, steer (odometry unused)."""
        view = self.prepare(grey(image))
        views = self.route.views
        offset, score = self.match(views[self.place], view)
        if not self.finished and self.place + 1 < len(views):
            ahead_offset, ahead = self.match(views[self.place + 1], view)
            if ahead > score:
                self.place += 1
                offset, score = ahead_offset, ahead
        if self.place == len(views) - 1 and not self.finished:
            self.finished = self._end.update(score)
        heading_px = offset * self._scale
        heading_rad, command = steer_baseline(heading_px, self.route.camera_width, self.control,
                                              self.finished)
        return BaselineStep(heading_px, heading_rad, self.place, command, self.finished, score)
