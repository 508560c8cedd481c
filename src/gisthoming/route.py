"""The route model: paths of segments, each a keyframe plus an eigensegment (thesis 3.1).

A :class:`Route` holds one :class:`PathModel` per gist window (thesis Fig. 4.4). Each path's
segments are stored as stacked arrays so that localization can score several segments with one
vectorised call. Descriptors (keyframes, means) are L2-normalised; eigenvectors are orthonormal
rows (zero rows where a segment had too few frames to give k components, with eigenvalue 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import Config
from gisthoming.errors import RouteError

FloatArray = NDArray[np.float32]


@dataclass(frozen=True)
class Segment:
    """One segment of one path: its keyframe and its eigensegment.

    Attributes
    ----------
    keyframe : ndarray, shape (D,)
        Gist descriptor of the segment's first frame (the view steered towards).
    mean : ndarray, shape (D,)
        Mean descriptor of the segment's frames.
    components : ndarray, shape (k, D)
        Top-k principal directions (orthonormal rows, zero rows when unavailable).
    eigenvalues : ndarray, shape (k,)
        Variance along each component (0 for zero rows).
    frame_count : int
        Number of taught frames in the segment.
    start_frame : int
        Index of the segment's keyframe in the taught frame stream.
    """

    keyframe: FloatArray
    mean: FloatArray
    components: FloatArray
    eigenvalues: FloatArray
    frame_count: int
    start_frame: int


@dataclass(frozen=True)
class PathModel:
    """The segments of one path (one gist window), as stacked arrays.

    Attributes
    ----------
    offset_px : int
        Horizontal offset of the window centre from the working-image centre (px).
    keyframes, means : ndarray, shape (S, D)
    components : ndarray, shape (S, k, D)
    eigenvalues : ndarray, shape (S, k)
    frame_counts, start_frames : ndarray of int64, shape (S,)
    contrast : ndarray, shape (S,)
        Max - min similarity of the keyframe's heading search on its own taught frame: how
        peaked a perfect match looks, used to scale confidence at repeat time.
    frame_coefficients : ndarray, shape (N, k), or None
        Each taught frame's coefficients along its segment's principal directions
        (:func:`~gisthoming.eigensegment.project`), N the path's frames; None for a route
        written before they were kept.
    frame_contrast : ndarray, shape (N,), or None
        Max - min similarity of the heading search of each taught frame's segment keyframe on
        that frame (the keyframe's own frame: ``contrast``): how decisive the search was at
        that place when taught, for the confidence within long segments; None for a route
        written before it was kept.
    heading_keyframes : ndarray, shape (S, Dh), or None
        The heading template of each segment: the descriptor of the keyframe's window on a grid
        of ``TeachConfig.heading_columns`` columns (L2-normalised, same layout as a
        descriptor); None when the route was taught without (``heading_columns = 0``).
    """

    offset_px: int
    keyframes: FloatArray
    means: FloatArray
    components: FloatArray
    eigenvalues: FloatArray
    frame_counts: NDArray[np.int64]
    start_frames: NDArray[np.int64]
    contrast: FloatArray
    heading_keyframes: FloatArray | None = None
    frame_coefficients: FloatArray | None = None
    frame_contrast: FloatArray | None = None

    def __post_init__(self) -> None:
        if self.keyframes.ndim != 2 or self.components.ndim != 3:
            raise RouteError(
                f"path arrays have the wrong dimensions: keyframes {self.keyframes.shape}, "
                f"components {self.components.shape}"
            )
        s, d = self.keyframes.shape
        k = self.components.shape[1]
        expected: dict[str, tuple[int, ...]] = {
            "means": (s, d),
            "components": (s, k, d),
            "eigenvalues": (s, k),
            "frame_counts": (s,),
            "start_frames": (s,),
            "contrast": (s,),
        }
        if s < 1:
            raise RouteError("a path needs at least one segment")
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise RouteError(
                    f"path array {name} has shape {getattr(self, name).shape}, expected {shape}"
                )
        h = self.heading_keyframes
        if h is not None and (h.ndim != 2 or h.shape[0] != s or h.shape[1] < 1):
            raise RouteError(
                f"path array heading_keyframes has shape {h.shape}, expected ({s}, Dh)"
            )
        if (self.frame_counts < 1).any() or (np.diff(self.start_frames) < 1).any():
            raise RouteError("segment frame counts must be >= 1 and start frames increasing")
        c = self.frame_coefficients
        n = int(self.start_frames[-1] + self.frame_counts[-1])
        if c is not None and c.shape != (n, k):
            raise RouteError(
                f"path array frame_coefficients has shape {c.shape}, expected ({n}, {k})"
            )
        fc = self.frame_contrast
        if fc is not None and fc.shape != (n,):
            raise RouteError(f"path array frame_contrast has shape {fc.shape}, expected ({n},)")

    @property
    def n_segments(self) -> int:
        """Number of segments S."""
        return int(self.keyframes.shape[0])

    def segment(self, i: int) -> Segment:
        """Segment ``i`` as a :class:`Segment`."""
        return Segment(
            keyframe=self.keyframes[i],
            mean=self.means[i],
            components=self.components[i],
            eigenvalues=self.eigenvalues[i],
            frame_count=int(self.frame_counts[i]),
            start_frame=int(self.start_frames[i]),
        )

    def progress(self, i: int) -> float:
        """Fraction of the route done when in segment ``i``: 0 at the first, 1 at the last."""
        last = int(self.start_frames[-1])
        return 1.0 if last == 0 else float(self.start_frames[i]) / last


@dataclass(frozen=True)
class TaughtMotion:
    """What the frame source knew of the taught motion, one entry per taught frame.

    Attributes
    ----------
    timestamps : ndarray, shape (N,)
        Seconds (NaN where unknown).
    forward_speed : ndarray, shape (N,)
        m/s (NaN where unknown).
    turn_rate : ndarray, shape (N,)
        rad/s, positive = left (NaN where unknown).
    """

    timestamps: NDArray[np.float64]
    forward_speed: NDArray[np.float64]
    turn_rate: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = self.timestamps.shape
        if self.forward_speed.shape != n or self.turn_rate.shape != n or len(n) != 1:
            raise RouteError("taught motion arrays must be 1-D and of equal length")

    @property
    def known(self) -> bool:
        """Whether any timestamp, speed or turn rate is known."""
        return bool(
            np.isfinite(self.timestamps).any()
            or np.isfinite(self.forward_speed).any()
            or np.isfinite(self.turn_rate).any()
        )


@dataclass(frozen=True)
class Route:
    """A taught route: the configuration it was taught with and one model per path.

    Attributes
    ----------
    config : Config
        The full configuration (image, gist, teach used to build the route; repeat and
        control are defaults that a repeat may override).
    paths : tuple of PathModel
        One per gist window, in the order of ``config.teach.path_offsets``.
    n_frames : int
        Number of frames the route was taught from (blank frames excluded).
    input_size : tuple of int
        (width, height) of the taught input frames.
    motion : TaughtMotion
        What the source knew of the taught motion (all NaN when nothing).
    metadata : dict
        Free-form JSON-ready information (source, creation time, skipped frames).
    view_yaw_px : ndarray, shape (n_frames,), or None
        How far each taught frame had turned from the first (working px, positive = left), as
        the views measure it: each frame's heading search against its segment's keyframe,
        added to the keyframe's own (:class:`~gisthoming.teach.Teacher`, shared segments).
        None for routes taught without it (see :func:`rotation_px`).
    """

    config: Config
    paths: tuple[PathModel, ...]
    n_frames: int
    input_size: tuple[int, int]
    motion: TaughtMotion
    metadata: dict[str, Any] = field(default_factory=dict)
    view_yaw_px: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        v = self.view_yaw_px
        if v is not None and (v.shape != (self.n_frames,) or not np.isfinite(v).all()):
            raise RouteError(f"view_yaw_px must be {self.n_frames} finite values, one per "
                             f"taught frame, got shape {v.shape}")
        if len(self.paths) != self.config.teach.n_paths:
            raise RouteError(
                f"route has {len(self.paths)} paths but its configuration names "
                f"{self.config.teach.n_paths}"
            )
        d = self.config.gist.size
        dh = self.config.teach.heading_size(self.config.gist)
        for p in self.paths:
            if p.keyframes.shape[1] != d:
                raise RouteError(
                    f"descriptor length {p.keyframes.shape[1]} does not match the "
                    f"configuration's {d}"
                )
            h = p.heading_keyframes
            if (h is None) != (dh == 0) or (h is not None and h.shape[1] != dh):
                have = "none" if h is None else f"length {h.shape[1]}"
                raise RouteError(
                    f"heading templates ({have}) do not match the configuration's "
                    f"teach.heading_columns = {self.config.teach.heading_columns} "
                    f"(length {dh})"
                )

    @property
    def n_paths(self) -> int:
        """Number of paths."""
        return len(self.paths)

    @property
    def segments(self) -> tuple[int, ...]:
        """Number of segments of each path."""
        return tuple(p.n_segments for p in self.paths)


# --- the taught motion, per segment ----------------------------------------------------------

MIN_TAUGHT_SPEED = 0.02
"""m/s: taught frames slower than this give no curvature (turning on the spot)."""


def frame_curvature(
    route: Route, assumed_speed: float | None = None, smooth: int = 2,
    px_per_rad: float | None = None,
) -> NDArray[np.float64]:
    """Taught curvature (1/m, positive = left) at each taught frame.

    ``turn_rate / forward_speed``, averaged over the usable frames within ``smooth`` frames
    either side (frames slower than :data:`MIN_TAUGHT_SPEED` or without a turn rate or speed
    are left out; 0 where none is usable, so a route without motion steers on the heading
    alone). The turn rate is the views' (:func:`view_turn_rate`, with ``px_per_rad``) where
    the route has them, else the recorded one. ``assumed_speed`` (m/s) stands in for a speed
    the route did not record (a camera-only route).

    Returns
    -------
    ndarray, shape (n_frames,)
    """
    per_frame, ok = _curvature(route, assumed_speed, px_per_rad)
    kernel = np.ones(2 * max(0, int(smooth)) + 1)
    total = np.convolve(np.where(ok, per_frame, 0.0), kernel, mode="same")
    count = np.convolve(ok.astype(np.float64), kernel, mode="same")
    return np.where(count > 0, total / np.maximum(count, 1.0), 0.0)


def view_turn_rate(route: Route, px_per_rad: float) -> NDArray[np.float64] | None:
    """Turn rate (rad/s, positive = left) at each taught frame, as the views measured it.

    The central difference of :attr:`Route.view_yaw_px` over the frames either side, in time;
    NaN where a stamp is unknown or does not advance. None for a route without view yaw.
    A commanded or odometry turn rate is what the robot was told or believed it did; this is
    the turn the camera saw (near objects passing by count towards it).

    Returns
    -------
    ndarray, shape (n_frames,), or None
    """
    if route.view_yaw_px is None or route.n_frames < 2:
        return None
    yaw = np.asarray(route.view_yaw_px, dtype=np.float64) / px_per_rad
    t = np.asarray(route.motion.timestamps, dtype=np.float64)
    lo = np.maximum(np.arange(route.n_frames) - 1, 0)
    hi = np.minimum(np.arange(route.n_frames) + 1, route.n_frames - 1)
    dt = t[hi] - t[lo]
    good = np.isfinite(dt) & (dt > 0)
    return np.where(good, (yaw[hi] - yaw[lo]) / np.where(good, dt, 1.0), np.nan)


def _curvature(route: Route, assumed_speed: float | None, px_per_rad: float | None = None
               ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Per-frame ``turn_rate / speed`` and whether it is usable, shape (n_frames,) each."""
    motion = route.motion
    speed = np.asarray(motion.forward_speed, dtype=np.float64)
    if assumed_speed is not None:
        speed = np.where(np.isfinite(speed), speed, float(assumed_speed))
    seen = None if px_per_rad is None else view_turn_rate(route, px_per_rad)
    rate = np.asarray(motion.turn_rate, dtype=np.float64) if seen is None else seen
    ok = np.isfinite(speed) & np.isfinite(rate) & (np.abs(speed) >= MIN_TAUGHT_SPEED)
    per_frame = np.where(ok, rate / np.where(ok, speed, 1.0), 0.0)
    return per_frame, ok


def segment_curvature(
    route: Route, p: int, assumed_speed: float | None = None, px_per_rad: float | None = None
) -> NDArray[np.float64]:
    """Mean taught curvature (1/m, positive = left) of each segment of path ``p``.

    The mean of :func:`frame_curvature`'s unsmoothed values over the segment's usable frames;
    0 for a segment with none.

    Returns
    -------
    ndarray, shape (n_segments,)
    """
    per_frame, ok = _curvature(route, assumed_speed, px_per_rad)
    path = route.paths[p]
    bounds = np.append(path.start_frames, route.n_frames)
    out = np.zeros(path.n_segments)
    for i in range(path.n_segments):
        a, b = int(bounds[i]), int(bounds[i + 1])
        if ok[a:b].any():
            out[i] = float(per_frame[a:b][ok[a:b]].mean())
    return out


def taught_yaw(route: Route) -> NDArray[np.float64]:
    """Taught heading (rad, positive = left, 0 at the first frame) at each taught frame.

    Integrated from the route's recorded turn rates and timestamps; zeros where either is
    unknown (so a route without recorded motion gets no rotation prior).

    Returns
    -------
    ndarray, shape (n_frames,)
    """
    motion = route.motion
    dt = np.diff(np.asarray(motion.timestamps, dtype=np.float64), prepend=np.nan)
    rate = np.asarray(motion.turn_rate, dtype=np.float64)
    # The turn rate of frame k-1 acts until frame k.
    step = np.where(np.isfinite(dt) & (dt > 0) & np.isfinite(np.roll(rate, 1)),
                    dt * np.roll(rate, 1), 0.0)
    if len(step):
        step[0] = 0.0
    return np.asarray(np.cumsum(step), dtype=np.float64)


def frame_period(route: Route) -> float:
    """The taught frame period in seconds (median time between stamps); 0 where unknown."""
    stamps = np.asarray(route.motion.timestamps, dtype=np.float64)
    if stamps.size < 2 or not np.isfinite(stamps).all():
        return 0.0
    period = float(np.median(np.diff(stamps)))
    return period if period > 0 else 0.0


def rotation_px(route: Route, px_per_rad: float) -> NDArray[np.float64]:
    """How far the route had turned at each taught frame, in working px (positive = left).

    The views' own measure (:attr:`Route.view_yaw_px`) where the route has it: it agrees with
    what the repeat's heading search sees at the taught places. Otherwise the recorded turn
    rates integrated (:func:`taught_yaw`) times ``px_per_rad``, which drift from the views
    wherever the commanded turn differs from the turn made (wheel slip, a driver's
    corrections); zeros for a route without either.

    Returns
    -------
    ndarray, shape (n_frames,)
    """
    if route.view_yaw_px is not None:
        return np.asarray(route.view_yaw_px, dtype=np.float64)
    return taught_yaw(route) * px_per_rad


def segment_yaw(route: Route, p: int) -> NDArray[np.float64]:
    """:func:`taught_yaw` at the start of each segment of path ``p``, shape (n_segments,)."""
    return taught_yaw(route)[route.paths[p].start_frames]
