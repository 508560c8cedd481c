"""Teaching a route from a stream of frames (thesis 3.1, Algorithm 1, Fig. 4.4).

A new segment starts when the angle between the current descriptor and the segment's keyframe
exceeds ``TeachConfig.threshold_rad``. When a segment closes, its descriptors are reduced to an
eigensegment (mean + top-k principal directions).

The thesis (``Config.thesis()``) lets each path (a gist window at its own horizontal offset)
segment the stream on its own at 0.1 rad. gisthoming's defaults (``docs/method.md``):

* the paths segment together (``teach.shared_segments``), on the mean of their angles, so that
  a segment is one stretch of the route for every path and the route stores one heading template
  per segment for the union of the paths' windows (:mod:`gisthoming.routefile`);
* at 0.25 rad, within a shortest and longest length (``teach.segment_m``, 0.15-2 m of taught
  distance where the frames carry stamps and speeds; ``teach.segment_frames``, at most 60
  frames otherwise): where the view changes fast (a turn, objects close by) segments stay
  short, down to the shortest bound; along a uniform stretch they grow to the longest. Without
  a distance there is no shortest bound in frames: how far apart frames are (a video, a folder
  of photos taken every few metres) is not known.

Departures from Algorithm 1 as printed, implementing what the text describes:

* the segment index advances when a keyframe is added, not on every frame;
* the comparison is ``angle(v_t, keyframe) > threshold`` (the algorithm writes the dot product,
  which would start a segment on every frame for any threshold below 1);
* the segment's frames are stored as descriptors (the algorithm appends the image ``I``);
* the frame that starts a new segment is its keyframe *and* its first member, so every frame
  belongs to exactly one segment and a segment always has at least one frame;
* the last segment is closed (its eigensegment computed) when teaching ends.

When teaching ends, the route's last frame starts a segment of its own
(``teach.closing_keyframe``; improvement, off in the thesis): a route's last segment may have
begun metres before the goal (a wall ahead changes the view's gist less than the threshold
as it grows), and the heading between keyframes (:mod:`gisthoming.repeat`) then homes onto
the view where the teach run stopped over the last segment.

Blank (constant) frames carry no information and are skipped; their count is recorded.

Besides the keyframe, each new segment stores its heading template (improvement,
``TeachConfig.heading_columns``, default 12; 0 = none, the thesis): the descriptor of the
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
from gisthoming.eigensegment import fit_eigensegment, project
from gisthoming.errors import RouteError
from gisthoming.gist import GistExtractor
from gisthoming.gistmaps import GistMaps, normalize_descriptors
from gisthoming.heading import Window, combine_searches, path_windows, search_headings
from gisthoming.preprocess import working_image
from gisthoming.route import PathModel, Route, TaughtMotion
from gisthoming.threads import single_threaded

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
    k: int
    heading_columns: int = 0
    keyframes: list[FloatArray] = field(default_factory=list)
    heading: list[FloatArray] = field(default_factory=list)
    means: list[FloatArray] = field(default_factory=list)
    components: list[FloatArray] = field(default_factory=list)
    eigenvalues: list[FloatArray] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)
    coefficients: list[FloatArray] = field(default_factory=list)
    frame_contrast: list[float] = field(default_factory=list)
    starts: list[int] = field(default_factory=list)
    contrast: list[float] = field(default_factory=list)
    current: list[FloatArray] = field(default_factory=list)

    def angle(self, d: FloatArray) -> float:
        """Angle (rad) of ``d`` from the current segment's keyframe (pi/2 before the first)."""
        return descriptor_angle(d, self.keyframes[-1]) if self.keyframes else math.pi / 2

    def add(self, d: FloatArray, maps: GistMaps, frame: int, new: bool,
            contrast: float = 0.0) -> None:
        """Add one descriptor, starting a new segment with it if ``new`` (or if none yet).

        ``contrast``: the current keyframe's search weight on this frame (kept for a frame
        that does not start a segment).
        """
        if self.keyframes and not new:
            self.current.append(d)
            self.frame_contrast.append(contrast)
            return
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
        self.frame_contrast.append(self.contrast[-1])
        self.current = [d]

    def _close(self) -> None:
        frames = np.stack(self.current)
        seg = fit_eigensegment(frames, self.k)
        self.coefficients.append(project(frames, seg))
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
            frame_coefficients=np.concatenate(self.coefficients).reshape(-1, self.k),
            frame_contrast=np.asarray(self.frame_contrast, dtype=np.float32),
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
            _PathBuilder(w, t.n_components, t.heading_columns)
            for w in self.windows
        ]
        self._n = 0
        # Taught distance so far (the speed of frame k - 1 acts until frame k), while every
        # frame has had a stamp and a speed; None once one has not.
        self._distance: float | None = 0.0
        self._seg_start_m = [0.0] * len(self._paths)
        self._blank = 0
        self._input_size: tuple[int, int] | None = None
        self._sizes_differ = 0
        self._motion: list[tuple[float, float, float]] = []
        # The views' measure of the rotation (teach.shared_segments): each frame's yaw and the
        # current keyframe's yaw (working px) and its paths' normalised heading templates.
        self._view_yaw: list[float] | None = [] if t.shared_segments else None
        self._key: tuple[float, FloatArray] | None = None
        self._px_per_rad = self.config.image.width / math.radians(self.config.control.hfov_deg)
        #: Keyframes whose measured rotation was not taken (``teach.yaw_step_rad``).
        self.yaw_held = 0
        # The last frame's gist maps and its paths' descriptors (``teach.closing_keyframe``).
        self._last: tuple[GistMaps, list[FloatArray]] | None = None

    @property
    def n_frames(self) -> int:
        """Frames used so far (blank frames excluded)."""
        return self._n

    @single_threaded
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
        return self.add_maps(self.extractor.maps(working), size, timestamp=timestamp,
                             forward_speed=forward_speed, turn_rate=turn_rate)

    @single_threaded
    def add_maps(
        self,
        maps: GistMaps,
        input_size: tuple[int, int],
        *,
        timestamp: float | None = None,
        forward_speed: float | None = None,
        turn_rate: float | None = None,
    ) -> TeachStep:
        """Add one frame by its gist maps, computed elsewhere (e.g. in another process).

        ``maps`` must come from a :class:`~gisthoming.gist.GistExtractor` of this teacher's
        configuration (:attr:`extractor`) applied to the frame's working image
        (:func:`~gisthoming.preprocess.working_image`); ``input_size`` is the frame's
        ``(width, height)``. :meth:`add` is ``add_maps`` of the frame's own maps.

        Raises
        ------
        ValueError
            If the maps are not of this configuration's shape.
        """
        want = (self.config.gist.n_filters, self.config.gist.grid[1], self.extractor.width + 1)
        if maps.integral.shape != want or tuple(maps.grid) != tuple(self.config.gist.grid):
            raise ValueError(f"gist maps of shape {maps.integral.shape} (grid {maps.grid}) do "
                             f"not come from this configuration (shape {want}, grid "
                             f"{self.config.gist.grid})")
        size = (int(input_size[0]), int(input_size[1]))
        if self._input_size is None:
            self._input_size = size
        elif size != self._input_size:
            self._sizes_differ += 1
        if maps.blank:
            self._blank += 1
            return TeachStep(self._n, (False,) * len(self._paths), True)
        width = self.config.teach.window[0]
        descriptors = [maps.descriptor(p.window.left, width) for p in self._paths]
        self._advance_distance(timestamp, forward_speed)
        flags = self._new_segments(descriptors)
        if self._view_yaw is not None:
            self._measure_yaw(maps, any(flags), timestamp)
        # Each path's keyframe search on this frame (max - min similarity), in one batch.
        contrast = [0.0] * len(self._paths)
        if self._paths[0].keyframes:
            searches = search_headings(maps, [p.keyframes[-1] for p in self._paths],
                                       [p.window for p in self._paths])
            contrast = [s.weight for s in searches]
        for p, d, new, c in zip(self._paths, descriptors, flags, contrast, strict=True):
            p.add(d, maps, self._n, new, c)
        self._motion.append((_nan(timestamp), _nan(forward_speed), _nan(turn_rate)))
        self._last = (maps, descriptors)
        self._n += 1
        return TeachStep(self._n - 1, flags, False)

    def _advance_distance(self, timestamp: float | None, speed: float | None) -> None:
        """Move the taught distance on to this frame (None once a stamp or speed is missing)."""
        if self._distance is None:
            return
        if timestamp is None or speed is None or not (math.isfinite(timestamp)
                                                       and math.isfinite(speed)):
            self._distance = None
            return
        if self._motion:
            t, v, _ = self._motion[-1]
            if not (math.isfinite(t) and math.isfinite(v)) or timestamp < t:
                self._distance = None
                return
            self._distance += abs(v) * (timestamp - t)

    def _new_segments(self, descriptors: list[FloatArray]) -> tuple[bool, ...]:
        """Whether each path starts a new segment at this frame.

        A path starts one when its view is more than ``teach.threshold_rad`` from its
        keyframe (with ``teach.shared_segments``: when the paths' mean angle is, and then all
        together), once the segment is as long as the shortest bound, and always once it
        reaches the longest. The bounds are ``teach.segment_m`` (taught metres) while every
        frame so far has had a stamp and a speed, ``teach.segment_frames`` otherwise.
        """
        t = self.config.teach
        angles = [p.angle(d) for p, d in zip(self._paths, descriptors, strict=True)]
        if t.shared_segments:
            angles = [float(np.mean(angles))] * len(angles)
        flags = []
        for k, (p, a) in enumerate(zip(self._paths, angles, strict=True)):
            if not p.keyframes:
                flags.append(True)
                continue
            if self._distance is not None:
                length: float = self._distance - self._seg_start_m[k]
                shortest, longest = t.segment_m
            else:
                length = self._n - p.starts[-1]
                shortest, longest = t.segment_frames
            flags.append((a > t.threshold_rad and length >= shortest)
                         or (longest > 0 and length >= longest))
        for k, new in enumerate(flags):
            if new and self._distance is not None:
                self._seg_start_m[k] = self._distance
        return tuple(flags)

    def _measure_yaw(self, maps: GistMaps, new_segment: bool, timestamp: float | None) -> None:
        """How far this frame has turned from the first, as the views measure it (working px).

        The paths' heading search of the current segment's keyframe in this frame (normalised
        similarity over the heading templates' columns, the paths' curves combined, as the
        repeat searches), added to the keyframe's own yaw; a frame that starts a segment is
        measured against the previous keyframe and becomes the next one. Anchored to the
        keyframes, the measure does not drift from frame to frame, and it is what the repeat's
        search sees at the taught places, where a recorded turn rate is what the robot was
        told to do (see :func:`gisthoming.route.rotation_px`).

        A keyframe's measure spans its whole segment's change of view, and every frame of
        the next segment is anchored to it; across a bland view (an empty hall filling the
        window in a turn) the search can match the wrong part and measure a turn no robot
        makes between two frames. A keyframe's measure further than ``teach.yaw_step_rad``
        from the predicted one (the last frame's yaw, turned on by the recorded turn rate
        where the route records one) is not taken; the keyframe keeps the prediction
        (:attr:`yaw_held`). The other frames' measures are kept however they jump: each is
        the search the repeat makes against the same keyframe at that place, so a wrong match
        there (a blank wall close up) is made again in the repeat and cancels.
        """
        assert self._view_yaw is not None
        gist = self.config.gist
        cols = self.config.teach.heading_columns or gist.grid[0]
        if self._key is None:
            yaw = 0.0
        else:
            searches = search_headings(maps, list(self._key[1]), list(self.windows),
                                       similarity="normalized", columns=cols, transformed=True)
            found = combine_searches(searches)
            predicted = self._view_yaw[-1] + self._predicted_turn(timestamp)
            yaw = self._key[0] + found.offset if found.weight > 0 else predicted
            gate = self.config.teach.yaw_step_rad * self._px_per_rad
            if new_segment and gate > 0 and abs(yaw - predicted) > gate:
                yaw = predicted
                self.yaw_held += 1
        self._view_yaw.append(yaw)
        if self._key is None or new_segment:
            views = np.stack([maps.descriptor(w.left, w.width, cols) for w in self.windows])
            self._key = (yaw, normalize_descriptors(views, gist.n_filters, cols, gist.grid[1]))

    def _close_at_last_frame(self) -> None:
        """Start a segment at the last frame added, in every path whose segment has others.

        The frame's keyframe search of its own (its contrast) replaces the one against the
        previous keyframe; its rotation was measured against that keyframe and anchors the
        new one (:meth:`_measure_yaw`).
        """
        if self._last is None:
            return
        maps, descriptors = self._last
        for p, d in zip(self._paths, descriptors, strict=True):
            if len(p.current) >= 2:
                p.current.pop()
                p.frame_contrast.pop()
                p.add(d, maps, self._n - 1, True)
        self._last = None

    def _predicted_turn(self, timestamp: float | None) -> float:
        """The turn (working px) expected since the last frame.

        The recorded turn rate over the time between the stamps where both frames have them,
        else none.
        """
        if self._motion and timestamp is not None:
            t, _, w = self._motion[-1]
            if math.isfinite(t) and math.isfinite(w) and math.isfinite(timestamp) and (
                    timestamp >= t):
                return w * (timestamp - t) * self._px_per_rad
        return 0.0

    @single_threaded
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
        if self.config.teach.closing_keyframe:
            self._close_at_last_frame()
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
        if self._view_yaw is not None:
            meta["rotation_measures_held"] = self.yaw_held
        meta.update(metadata or {})
        assert self._input_size is not None
        return Route(
            config=self.config,
            paths=paths,
            n_frames=self._n,
            input_size=self._input_size,
            motion=TaughtMotion(motion[:, 0].copy(), motion[:, 1].copy(), motion[:, 2].copy()),
            metadata=meta,
            view_yaw_px=(None if self._view_yaw is None
                         else np.asarray(self._view_yaw, dtype=np.float32)),
        )


def teach(frames: Iterable[NDArray[np.generic]], config: Config | None = None) -> Route:
    """Teach a route from an iterable of images (see :class:`Teacher`)."""
    teacher = Teacher(config)
    for image in frames:
        teacher.add(image)
    return teacher.finish()


def _nan(value: float | None) -> float:
    return float("nan") if value is None else float(value)
