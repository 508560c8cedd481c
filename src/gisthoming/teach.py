"""Teaching a route from a stream of frames (thesis 3.1, Algorithm 1, Fig. 4.4).

Each path (a gist window at its own horizontal offset) segments the stream on its own: a new
segment starts when the angle between the current descriptor and the segment's keyframe exceeds
``TeachConfig.threshold_rad``. When a segment closes, its descriptors are reduced to an
eigensegment (mean + top-k principal directions).

Departures from Algorithm 1 as printed, implementing what the text describes:

* the segment index advances when a keyframe is added, not on every frame;
* the comparison is ``angle(v_t, keyframe) > threshold`` (the algorithm writes the dot product,
  which would start a segment on every frame for any threshold below 1);
* the segment's frames are stored as descriptors (the algorithm appends the image ``I``);
* the frame that starts a new segment is its keyframe *and* its first member, so every frame
  belongs to exactly one segment and a segment always has at least one frame;
* the last segment is closed (its eigensegment computed) when teaching ends.

Blank (constant) frames carry no information and are skipped; their count is recorded.

Besides the keyframe, each new segment stores its heading template (improvement,
``TeachConfig.heading_columns``, default 20; 0 = none, the thesis): the descriptor of the
keyframe's window on a grid of that many columns, for the repeat-time heading search.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import Config
from gisthoming.eigensegment import fit_eigensegment
from gisthoming.errors import RouteError
from gisthoming.gist import GistExtractor
from gisthoming.gistmaps import GistMaps
from gisthoming.heading import Window, path_windows, search_headings
from gisthoming.preprocess import working_image
from gisthoming.route import PathModel, Route, TaughtMotion

FloatArray = NDArray[np.float32]


def descriptor_angle(a: FloatArray, b: FloatArray) -> float:
    """Angle (rad) between two L2-normalised descriptors; pi/2 if either is zero."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0.0 or nb == 0.0:
        return math.pi / 2
    return math.acos(max(-1.0, min(1.0, float(a @ b) / (na * nb))))


@dataclass
class _PathBuilder:
    window: Window
    threshold: float
    k: int
    heading_columns: int = 0
    keyframes: list[FloatArray] = field(default_factory=list)
    heading: list[FloatArray] = field(default_factory=list)
    means: list[FloatArray] = field(default_factory=list)
    components: list[FloatArray] = field(default_factory=list)
    eigenvalues: list[FloatArray] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)
    starts: list[int] = field(default_factory=list)
    contrast: list[float] = field(default_factory=list)
    current: list[FloatArray] = field(default_factory=list)

    def add(self, d: FloatArray, maps: GistMaps, frame: int) -> bool:
        """Add one descriptor; return True if it started a new segment."""
        if self.keyframes and descriptor_angle(d, self.keyframes[-1]) <= self.threshold:
            self.current.append(d)
            return False
        if self.keyframes:
            self._close()
        self.keyframes.append(d)
        if self.heading_columns:
            self.heading.append(
                maps.descriptor(self.window.left, self.window.width, self.heading_columns)
            )
        self.starts.append(frame)
        sim = maps.similarity_curve(d, self.window.search_lefts, self.window.width)
        self.contrast.append(float(sim.max() - sim.min()) if sim.size else 0.0)
        self.current = [d]
        return True

    def _close(self) -> None:
        seg = fit_eigensegment(np.stack(self.current), self.k)
        self.means.append(seg.mean)
        self.components.append(seg.components)
        self.eigenvalues.append(seg.eigenvalues)
        self.counts.append(len(self.current))

    def build(self, offset: int, dim: int) -> PathModel:
        if self.current:
            self._close()
            self.current = []
        return PathModel(
            offset_px=offset,
            keyframes=np.stack(self.keyframes).astype(np.float32),
            means=np.stack(self.means).astype(np.float32),
            components=np.stack(self.components).reshape(len(self.means), self.k, dim),
            eigenvalues=np.stack(self.eigenvalues).reshape(len(self.means), self.k),
            frame_counts=np.asarray(self.counts, dtype=np.int64),
            start_frames=np.asarray(self.starts, dtype=np.int64),
            contrast=np.asarray(self.contrast, dtype=np.float32),
            heading_keyframes=(
                np.stack(self.heading).astype(np.float32) if self.heading_columns else None
            ),
        )


@dataclass(frozen=True)
class TeachStep:
    """What one frame did: whether each path started a new segment, and whether it was blank."""

    index: int
    new_segment: tuple[bool, ...]
    blank: bool


class Teacher:
    """Builds a :class:`~gisthoming.route.Route` one frame at a time.

    Parameters
    ----------
    config : Config, optional
        Defaults to the thesis's parameters.

    Examples
    --------
    >>> teacher = Teacher()
    >>> for image in images:              # doctest: +SKIP
    ...     teacher.add(image)
    >>> route = teacher.finish()          # doctest: +SKIP
    """

    def __init__(self, config: Config | None = None) -> None:
        self.config = (config or Config()).validate()
        t = self.config.teach
        self.extractor = GistExtractor(self.config.image, self.config.gist, t.window[1])
        self.windows = path_windows(self.config.image.width, t.window[0], t.path_offsets, None)
        self._paths = [
            _PathBuilder(w, t.threshold_rad, t.n_components, t.heading_columns)
            for w in self.windows
        ]
        self._n = 0
        self._blank = 0
        self._input_size: tuple[int, int] | None = None
        self._sizes_differ = 0
        self._motion: list[tuple[float, float, float]] = []
        # Visual turn rate (teach.visual_rotation): the previous frame's centre-window
        # heading template and stamp, while no turn rate has been given.
        self._visual: tuple[NDArray[np.float32], float] | None = None
        self._rates_given = False
        centre = self.windows[len(self.windows) // 2]
        self._rotation_window = Window(
            centre.left, centre.width,
            np.arange(max(0, centre.left - VISUAL_ROTATION_PX),
                      min(self.config.image.width - centre.width,
                          centre.left + VISUAL_ROTATION_PX) + 1, dtype=np.int64))

    @property
    def n_frames(self) -> int:
        """Frames used so far (blank frames excluded)."""
        return self._n

    def add(
        self,
        image: NDArray[np.generic],
        *,
        timestamp: float | None = None,
        forward_speed: float | None = None,
        turn_rate: float | None = None,
    ) -> TeachStep:
        """Add one frame (shape (H, W) or (H, W, 3); colour is averaged to grey).

        Raises
        ------
        FrameError
            If the array is not an image.
        """
        working, _ = working_image(image, self.config.image)
        size = (int(image.shape[1]), int(image.shape[0]))
        if self._input_size is None:
            self._input_size = size
        elif size != self._input_size:
            self._sizes_differ += 1
        maps = self.extractor.maps(working)
        if maps.blank:
            self._blank += 1
            return TeachStep(self._n, (False,) * len(self._paths), True)
        width = self.config.teach.window[0]
        flags = tuple(
            p.add(maps.descriptor(p.window.left, width), maps, self._n) for p in self._paths
        )
        self._motion.append((_nan(timestamp), _nan(forward_speed), _nan(turn_rate)))
        self._rates_given |= turn_rate is not None
        if self.config.teach.visual_rotation and not self._rates_given:
            self._visual_turn_rate(maps, timestamp)
        self._n += 1
        return TeachStep(self._n - 1, flags, False)

    def _visual_turn_rate(self, maps: GistMaps, timestamp: float | None) -> None:
        """Estimate the previous frame's turn rate from how far its view moved sideways.

        The previous frame's centre-window heading template is searched within
        ``VISUAL_ROTATION_PX`` of its place in this frame (normalised similarity); content
        moving right means the camera turned left. The shift over the time between the stamps
        becomes the previous frame's turn rate (rad/s, left > 0), so that a route taught without
        odometry still knows how it turned (the rotation prior, see
        :func:`gisthoming.repeat.segment_yaw`). Parallax of near objects counts as rotation.
        """
        previous, self._visual = self._visual, None
        if timestamp is None or not np.isfinite(timestamp):
            return  # frames without stamps: no rate, and no template worth computing
        cols = self.config.teach.heading_columns or self.config.gist.grid[0]
        w = self._rotation_window
        self._visual = (maps.descriptor(w.left, w.width, cols), float(timestamp))
        if previous is None:
            return
        dt = float(timestamp) - previous[1]
        if dt <= 0:
            return
        search = search_headings(maps, [previous[0]], [w], similarity="normalized",
                                 columns=cols)[0]
        if search.weight <= 0 or search.at_edge:
            return
        px_per_rad = self.config.image.width / math.radians(self.config.control.hfov_deg)
        t, v, _ = self._motion[-2]
        self._motion[-2] = (t, v, search.offset / px_per_rad / dt)

    def finish(self, metadata: dict[str, Any] | None = None) -> Route:
        """Close the last segments and return the route.

        Raises
        ------
        RouteError
            If no usable (non-blank) frame was added.
        """
        if self._n == 0:
            extra = f" ({self._blank} blank frames skipped)" if self._blank else ""
            raise RouteError(f"no usable frames to teach from{extra}")
        dim = self.config.gist.size
        paths = tuple(
            p.build(off, dim)
            for p, off in zip(self._paths, self.config.teach.path_offsets, strict=True)
        )
        motion = np.asarray(self._motion, dtype=np.float64).reshape(-1, 3)
        meta = {
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "blank_frames_skipped": self._blank,
            "frames_of_other_size": self._sizes_differ,
        }
        meta.update(metadata or {})
        assert self._input_size is not None
        return Route(
            config=self.config,
            paths=paths,
            n_frames=self._n,
            input_size=self._input_size,
            motion=TaughtMotion(motion[:, 0].copy(), motion[:, 1].copy(), motion[:, 2].copy()),
            metadata=meta,
        )


#: How far (working px) a view may move sideways between consecutive frames for the visual turn
#: rate (60 px is 6 degrees at the default 600 px and 60 degrees).
VISUAL_ROTATION_PX = 60


def teach(frames: Iterable[NDArray[np.generic]], config: Config | None = None) -> Route:
    """Teach a route from an iterable of images (see :class:`Teacher`)."""
    teacher = Teacher(config)
    for image in frames:
        teacher.add(image)
    return teacher.finish()


def _nan(value: float | None) -> float:
    return float("nan") if value is None else float(value)
