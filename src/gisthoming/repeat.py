"""Repeating a taught route, one frame at a time (thesis 3.2, Algorithm 2).

For each frame and each path: the window search against the current segment's keyframe gives
the path's heading offset and weight (max - min similarity); the descriptor of the best window
is then compared with the eigensegments of segments ``[i-1, i+4]``, and the best one becomes the
path's current segment. The paths' headings are fused (thesis: weighted mean) and turned into a
velocity command by the P controller.

Departures from Algorithm 2 as printed: the heading search takes the *arg max of similarity*
(the algorithm writes ``arg max (1 - v . k)``, a distance); the segment index starts at 0; the
route is finished when the paths are within ``finish_segments`` of their last segment (the
text's rule, thesis 4.3.1), not when the index passes the end.

Improvement (``RepeatConfig.refine_heading``, on by default): the heading comes from the
segment each path is in after this frame's localization, so it never lags a segment behind.
``refine_heading=False`` is Algorithm 2's order (the segment before localization).

Improvements to the heading itself (``RepeatConfig.heading_template``, ``heading_similarity``,
``fusion``; defaults ``"fine"``, ``"normalized"``, ``"combined"``): each path's search compares
the segment's finer heading template by the correlation of the normalised horizontal structure,
and the paths' curves are combined on a common axis of offsets
(:func:`~gisthoming.heading.combine_searches`). The thesis's settings are ``"keyframe"``,
``"cosine"``, ``"weighted_mean"``. Localization compares keyframe descriptors, so its windows
are always placed by the keyframes' own (cosine) searches, fused by ``fusion``; the heading
settings change the heading and nothing else. The frame's order is: keyframe searches,
localization at their fused offset, then the heading search against the segment each path is
now in (``refine_heading``) or was in, and the fused heading.

Improvement (``RepeatConfig.motion_prior``, on by default): for a route that recorded its
motion, localization goes through one belief over the taught frames shared by the paths
(:class:`~gisthoming.progress.ProgressFilter`), moved each frame by the distance driven (the
speed last commanded times the time since the previous stamp, or a distance the caller
measured) and weighed by how well the candidate segments reconstruct each path's view;
every path answers with the segment that holds the belief's median (within the local window
that holds most of it, ``RepeatConfig.progress_estimate``). For a route that recorded
no motion, ``RepeatConfig.pace_prior`` (on by default) keeps the same belief over the taught
frames one unit apart and estimates the pace with it (about one taught frame per frame, see
:func:`~gisthoming.progress.pace_filter`). With both off (the thesis) localization uses the
local window as above (Algorithm 2, with recovery).

Confidence: for each path, the weight (max - min similarity) of the thesis's search, the cosine
similarity of the current keyframe over the path's window positions, divided by the weight the
same keyframe gave on its own taught frame (``PathModel.contrast``), clipped to [0, 1]; fused as
the mean over paths. 1 means "the match is as decisive as when taught", 0 "no information"
(e.g. a black frame). It is the same whatever the heading settings (with the thesis's heading
settings that search is the heading search itself; otherwise it is run beside it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import Config, ControlConfig, RepeatConfig
from gisthoming.control import Command, heading_angle, steer
from gisthoming.eigensegment import reconstruction_similarity
from gisthoming.errors import FrameError
from gisthoming.gist import GistExtractor, GistMaps, normalize_descriptors
from gisthoming.heading import (
    HeadingSearch,
    Window,
    combine_searches,
    path_windows,
    search_headings,
)
from gisthoming.localize import Localization, local_window, localize
from gisthoming.preprocess import Crop, working_image
from gisthoming.progress import ProgressFilter, pace_filter, taught_distance
from gisthoming.route import Route

FloatArray = NDArray[np.float32]


@dataclass(frozen=True)
class PathResult:
    """One path's answer for one frame.

    Attributes
    ----------
    segment : int
        The path's segment after this frame's localization.
    heading_segment : int
        The segment whose keyframe (or heading template) gave the heading: the newly localized
        one when ``RepeatConfig.refine_heading`` is on, else the one before localization
        (Algorithm 2).
    offset_px : float
        The path's own best horizontal offset in *input-image* pixels (positive: taught view is
        to the right).
    search : HeadingSearch
        The path's heading search as configured (template and similarity): curve over offsets
        (working-image pixels), weight, peak.
    localization : Localization
        Reconstruction similarity of the compared segments.
    confidence : float
        In [0, 1].
    progress : float
        0 at the first segment, 1 at the last.
    """

    segment: int
    heading_segment: int
    offset_px: float
    search: HeadingSearch
    localization: Localization
    confidence: float
    progress: float

    @property
    def weight(self) -> float:
        """The fusion weight of ``weighted_mean``: max - min similarity of the search."""
        return self.search.weight


@dataclass(frozen=True)
class RepeatResult:
    """The answer for one frame.

    Attributes
    ----------
    frame : int
        0-based count of frames given to :meth:`Repeater.step`.
    paths : tuple of PathResult
    heading_px : float
        Fused heading offset in input-image pixels (positive: turn right).
    heading_rad : float
        The same as an angle (see :func:`~gisthoming.control.heading_angle`).
    progress : float
        Mean of the paths' progress, 0..1.
    segment : int
        The median of the paths' segments (rounded down).
    confidence : float
        In [0, 1].
    finished : bool
        The paths are within ``finish_segments`` of their last segment (latched).
    blank : bool
        The frame was constant (e.g. black); the state did not change.
    command : Command
        Velocity command (zero when finished or on a blank frame).
    spread_m : float or None
        Standard deviation of the progress belief in metres of taught distance (how sure the
        Repeater is of its place along the route); None without the belief
        (:attr:`Repeater.uses_motion`).
    """

    frame: int
    paths: tuple[PathResult, ...]
    heading_px: float
    heading_rad: float
    progress: float
    segment: int
    confidence: float
    finished: bool
    blank: bool
    command: Command
    spread_m: float | None = None

    def to_dict(self, *, curves: bool = False) -> dict[str, Any]:
        """JSON-ready summary (``curves=True`` adds each path's similarity curve)."""
        out: dict[str, Any] = {
            "frame": self.frame,
            "segment": self.segment,
            "progress": round(self.progress, 6),
            "heading_px": round(self.heading_px, 3),
            "heading_rad": round(self.heading_rad, 6),
            "linear_velocity": round(self.command.linear, 6),
            "angular_velocity": round(self.command.angular, 6),
            "confidence": round(self.confidence, 6),
            "spread_m": None if self.spread_m is None else round(self.spread_m, 4),
            "finished": self.finished,
            "blank": self.blank,
            "paths": [],
        }
        for p in self.paths:
            item: dict[str, Any] = {
                "segment": p.segment,
                "offset_px": round(p.offset_px, 3),
                "weight": round(p.weight, 6),
                "peak": round(p.search.peak, 6),
                "at_edge": p.search.at_edge,
                "confidence": round(p.confidence, 6),
                "progress": round(p.progress, 6),
            }
            if curves:
                item["offsets_px"] = p.search.offsets.tolist()
                item["similarity"] = [round(float(s), 6) for s in p.search.similarity]
            out["paths"].append(item)
        return out


def fuse_headings(
    offsets: NDArray[np.float64],
    weights: NDArray[np.float64],
    at_edge: NDArray[np.bool_],
    rule: str,
) -> float:
    """Combine the paths' heading offsets.

    Parameters
    ----------
    offsets, weights : ndarray, shape (P,)
    at_edge : ndarray of bool, shape (P,)
        Paths whose best window lies at the end of their search range.
    rule : {"weighted_mean", "weighted_median", "centre"}
        ``weighted_mean`` is the thesis's rule. ``weighted_median`` ignores paths whose peak is at
        the edge of their search range (unless all are) and takes the weighted median, so one
        path that cannot reach the true offset does not drag the others. ``centre`` uses the
        middle path alone. (``combined`` needs the curves:
        :func:`~gisthoming.heading.combine_searches`.)

    Raises
    ------
    ValueError
        For an unknown rule or ``combined``.
    """
    if rule not in ("weighted_mean", "weighted_median", "centre"):
        raise ValueError(f"fuse_headings: rule {rule!r} is not one of the offset rules")
    if rule == "centre":
        return float(offsets[len(offsets) // 2])
    w = np.maximum(weights, 0.0)
    if rule == "weighted_median":
        keep = ~at_edge if (~at_edge).any() else np.ones_like(at_edge)
        o, w = offsets[keep], w[keep]
        if w.sum() <= 0:
            return float(np.median(o))
        order = np.argsort(o)
        cum = np.cumsum(w[order])
        return float(o[order][np.searchsorted(cum, 0.5 * cum[-1])])
    if w.sum() <= 0:
        return 0.0
    return float(np.sum(w * offsets) / np.sum(w))


MIN_TAUGHT_SPEED = 0.02  # m/s: slower taught frames give no curvature (turning on the spot)


def segment_curvature(route: Route, p: int, assumed_speed: float | None = None
                      ) -> NDArray[np.float64]:
    """Mean taught curvature (1/m, positive = left) of each segment of path ``p``.

    From the route's recorded motion: ``turn_rate / forward_speed`` over the segment's frames
    (frames slower than ``MIN_TAUGHT_SPEED`` or without recorded motion are left out); 0 for a
    segment with no usable frame, so a route without motion steers on the heading alone.
    ``assumed_speed`` (m/s) stands in for a speed the route did not record where it knows the
    turn rate (a camera-only route with visual turn rates, ``teach.visual_rotation``).

    Returns
    -------
    ndarray, shape (n_segments,)
    """
    motion, path = route.motion, route.paths[p]
    speed = np.asarray(motion.forward_speed, dtype=np.float64)
    if assumed_speed is not None:
        speed = np.where(np.isfinite(speed), speed, float(assumed_speed))
    ok = np.isfinite(speed) & np.isfinite(motion.turn_rate) & (np.abs(speed) >= MIN_TAUGHT_SPEED)
    per_frame = np.where(ok, np.asarray(motion.turn_rate) / np.where(ok, speed, 1.0), 0.0)
    bounds = np.append(path.start_frames, route.n_frames)
    out = np.zeros(path.n_segments)
    for i in range(path.n_segments):
        a, b = int(bounds[i]), int(bounds[i + 1])
        if ok[a:b].any():
            out[i] = float(per_frame[a:b][ok[a:b]].mean())
    return out


def segment_yaw(route: Route, p: int) -> NDArray[np.float64]:
    """Taught heading (rad, positive = left, 0 at the first frame) at each segment's start.

    Integrated from the route's recorded turn rates and timestamps; zeros where either is
    unknown (so a route without recorded motion gets no rotation prior).

    Returns
    -------
    ndarray, shape (n_segments,)
    """
    motion = route.motion
    dt = np.diff(np.asarray(motion.timestamps, dtype=np.float64), prepend=np.nan)
    rate = np.asarray(motion.turn_rate, dtype=np.float64)
    # The turn rate of frame k-1 acts until frame k.
    step = np.where(np.isfinite(dt) & (dt > 0) & np.isfinite(np.roll(rate, 1)),
                    dt * np.roll(rate, 1), 0.0)
    if len(step):
        step[0] = 0.0
    return np.cumsum(step)[route.paths[p].start_frames]


class Repeater:
    """Follows a taught route: call :meth:`step` with each new frame.

    Parameters
    ----------
    route : Route
    repeat, control : optional
        Override the route's stored repeat / control settings.
    start_segment : int
        Segment every path starts in (default 0, the start of the route).
    """

    def __init__(
        self,
        route: Route,
        *,
        repeat: RepeatConfig | None = None,
        control: ControlConfig | None = None,
        start_segment: int = 0,
    ) -> None:
        cfg = route.config
        self.config: Config = Config(
            image=cfg.image,
            gist=cfg.gist,
            teach=cfg.teach,
            repeat=repeat or cfg.repeat,
            control=control or cfg.control,
        ).validate()
        self.route = route
        t = cfg.teach
        self.extractor = GistExtractor(cfg.image, cfg.gist, t.window[1])
        rcfg = self.config.repeat
        self.windows: tuple[Window, ...] = path_windows(
            cfg.image.width, t.window[0], t.path_offsets, rcfg.max_shift_px
        )
        # What the heading search compares: each path's heading templates (finer grid) or its
        # keyframes, transformed once here for the normalised similarity.
        fine = rcfg.heading_template == "fine" and all(
            p.heading_keyframes is not None for p in route.paths
        )
        self._heading_columns = t.heading_columns if fine else cfg.gist.grid[0]
        templates = [
            p.heading_keyframes if fine and p.heading_keyframes is not None else p.keyframes
            for p in route.paths
        ]
        if rcfg.heading_similarity == "normalized":
            f, rows = cfg.gist.n_filters, cfg.gist.grid[1]
            templates = [
                normalize_descriptors(k, f, self._heading_columns, rows) for k in templates
            ]
        self._templates = templates
        # With the thesis's heading settings, the heading search is also the confidence search.
        self._thesis_heading = not fine and rcfg.heading_similarity == "cosine"
        # Paths agree if their taught-frame positions are within the span of a local window.
        span = self.config.repeat.window_behind + self.config.repeat.window_ahead + 1
        per_segment = float(np.median([route.n_frames / p.n_segments for p in route.paths]))
        self._recover_tolerance = max(1.0, span * per_segment)
        # A route that knows its turns but not its speeds (visual turn rates) is assumed to be
        # repeated at the speed it was taught, as the pace belief assumes.
        assumed = (self.config.control.forward_speed
                   if np.isnan(route.motion.forward_speed).all() else None)
        self._curvature = [segment_curvature(route, p, assumed) for p in range(route.n_paths)]
        px_per_rad = cfg.image.width / math.radians(self.config.control.hfov_deg)
        self._yaw_px = [segment_yaw(route, p) * px_per_rad for p in range(route.n_paths)]
        # The shared belief over the taught frames (repeat.motion_prior), for routes that
        # recorded how far they went.
        # Or, for a route that recorded no motion (repeat.pace_prior), over the taught frames
        # one unit apart, with the pace estimated too.
        self._progress: ProgressFilter | None = None
        self._pace = False
        self._frame_period = 0.0
        distance = taught_distance(route.motion.timestamps, route.motion.forward_speed)
        stamps = np.asarray(route.motion.timestamps, dtype=np.float64)
        if rcfg.motion_prior and distance is not None and distance.size == route.n_frames:
            self._progress = ProgressFilter(distance, rcfg.motion_noise)
            self._frame_period = float(np.median(np.diff(route.motion.timestamps)))
        elif rcfg.pace_prior and distance is None and route.n_frames > 1:
            self._progress = pace_filter(route.n_frames, rcfg.motion_noise, rcfg.pace_range,
                                         rcfg.pace_change)
            self._pace = True
            # The taught frame period, where the route kept timestamps (0: unknown).
            if stamps.size == route.n_frames and np.isfinite(stamps).all():
                period = float(np.median(np.diff(stamps)))
                self._frame_period = period if period > 0 else 0.0
        self.reset(start_segment)

    def reset(self, segment: int = 0, *, anywhere: bool = False) -> None:
        """Start again from ``segment`` on every path.

        ``anywhere`` (with a progress belief only, see :attr:`uses_motion` and
        :attr:`estimates_pace`): the robot may be
        anywhere along the route; the belief starts even over the whole route, and the first
        frames find the place among all segments.
        """
        self.segments = [min(max(0, segment), p.n_segments - 1) for p in self.route.paths]
        self.finished = False
        self.frame = 0
        self._last_speed = 0.0
        self._last_stamp: float | None = None
        if self._progress is not None:
            # Evenly over the centre path's local window around the start segment.
            path = self.route.paths[len(self.route.paths) // 2]
            rcfg = self.config.repeat
            lo, hi = local_window(path, self.segments[len(self.segments) // 2],
                                  rcfg.window_behind, rcfg.window_ahead)
            ends = np.append(path.start_frames, self.route.n_frames)
            self._progress.reset((0, self.route.n_frames) if anywhere
                                 else (int(ends[lo]), int(ends[hi])))

    def sent(self, linear: float) -> None:
        """Tell the Repeater the forward speed (m/s) actually sent after the last step.

        Call it when the caller sent something else than ``result.command`` (stopped a robot
        it judged lost, a watchdog stopped it): the progress belief then moves by what the
        robot was told to do.
        """
        self._last_speed = float(linear)

    def take_state(self, other: Repeater) -> None:
        """Continue where ``other``, a Repeater of the same route, is.

        Copies the segments, finished flag, frame count, last speed and stamp, and the
        progress belief where both keep one (e.g. when the settings change mid-run).
        """
        if other.route is not self.route:
            raise ValueError("take_state needs a Repeater of the same route")
        self.segments, self.finished, self.frame = list(other.segments), other.finished, other.frame
        self._last_speed, self._last_stamp = other._last_speed, other._last_stamp
        if self._progress is not None and other._progress is not None:
            self._progress.set_state(other._progress)

    @property
    def uses_motion(self) -> bool:
        """Whether localization uses the distance driven.

        True with ``repeat.motion_prior`` and a route that recorded its motion.
        """
        return self._progress is not None and not self._pace

    @property
    def estimates_pace(self) -> bool:
        """Whether localization uses a belief that estimates the pace (``repeat.pace_prior``).

        True with ``repeat.pace_prior`` and a route that recorded no motion.
        """
        return self._pace

    @property
    def localization(self) -> str:
        """How this Repeater localizes, in words (for logs and summaries)."""
        if self.uses_motion:
            return "progress belief moved by the distance driven (repeat.motion_prior)"
        if self._pace:
            r = self.config.repeat.pace_range
            return (f"progress belief at about one taught frame per frame, pace {1 / r:.2g}x "
                    f"to {r:.3g}x estimated from the views (repeat.pace_prior)")
        rcfg = self.config.repeat
        return f"local window of segments [i-{rcfg.window_behind}, i+{rcfg.window_ahead}]"

    @property
    def pace(self) -> float | None:
        """The believed pace, taught frames per nominal step (None without the pace belief)."""
        return self._progress.rate if self._pace and self._progress is not None else None

    @property
    def pace_at_limit(self) -> bool:
        """The pace belief holds most of its mass at the slowest or fastest pace it allows.

        The repeat then probably runs at another pace than ``repeat.pace_range`` covers (the
        robot drives much slower or faster than the route was taught, or the camera runs at
        another frame rate without stamps); widen the range.
        """
        if not self._pace or self._progress is None:
            return False
        r = self._progress.rate_belief
        return bool(r.size > 1 and max(r[0], r[-1]) > 0.5)

    def step(
        self,
        image: NDArray[np.generic],
        *,
        stamp: float | None = None,
        travelled: float | None = None,
    ) -> RepeatResult:
        """Process one frame (shape (H, W) or (H, W, 3)).

        Parameters
        ----------
        image : ndarray
        stamp : float, optional
            Capture time in seconds. With ``repeat.motion_prior`` the distance driven since
            the last frame is the last commanded speed times the time between the stamps
            (without stamps: the taught frame period).
        travelled : float, optional
            Distance in metres driven since the last frame, measured by the caller (e.g.
            wheel odometry); replaces the estimate from the commanded speed. With the pace
            belief (:attr:`estimates_pace`, a route without recorded motion) it is the nominal
            number of taught frames moved instead, which the believed pace scales.

        Raises
        ------
        FrameError
            If the array is not an image.
        """
        working, crop = working_image(image, self.config.image)
        maps = self.extractor.maps(working)
        return self.step_maps(maps, crop, image_width=int(image.shape[1]), stamp=stamp,
                              travelled=travelled)

    def step_maps(
        self,
        maps: GistMaps,
        crop: Crop,
        image_width: int,
        *,
        stamp: float | None = None,
        travelled: float | None = None,
    ) -> RepeatResult:
        """Like :meth:`step`, from precomputed gist maps of the frame."""
        for name, value in (("stamp (s)", stamp), ("travelled (m)", travelled)):
            if value is not None and not math.isfinite(value):
                raise FrameError(f"{name} must be a finite number, got {value}")
        rcfg = self.config.repeat
        paths, windows = self.route.paths, self.windows
        before = list(self.segments)
        self._predict(stamp, travelled)
        # 1. The thesis's search of every path's current keyframe. Localization compares
        #    keyframe descriptors, so its windows are placed by these searches, fused.
        everyone = list(range(len(paths)))
        keyframe_searches = self._keyframe_search(maps, everyone, before)
        aligned_at = self._fuse(keyframe_searches)
        # 2. Localization of every path with its window there (or, as in Algorithm 2, at the
        #    path's own best offset).
        locs: list[Localization] = []
        if maps.blank:
            locs = [Localization(i, i, np.zeros(1)) for i in before]
        else:
            lefts = []
            for p, w in enumerate(windows):
                shift = aligned_at if rcfg.localize_at != "path" else keyframe_searches[p].offset
                lefts.append(
                    int(np.clip(w.left + round(shift), w.search_lefts[0], w.search_lefts[-1]))
                )
                if self._progress is None:
                    locs.append(self._localize(maps, p, before[p], lefts[p]))
            if self._progress is not None:
                locs = self._localize_filtered(maps, before, lefts)
            elif rcfg.recover:
                locs = self._recover(locs, maps, lefts)
            self.segments = [loc.segment for loc in locs]
        # 3. The heading, against the segment each path is now in (refine_heading) or was in.
        heading_segments = list(self.segments) if rcfg.refine_heading else before
        moved = [p for p in everyone if heading_segments[p] != before[p]]
        if moved:
            again = self._keyframe_search(maps, moved, [heading_segments[p] for p in moved])
            for p, k in zip(moved, again, strict=True):
                keyframe_searches[p] = k
        if self._thesis_heading:
            searches = list(keyframe_searches)
        else:
            searches = self._search(maps, everyone, heading_segments)
        fused = self._fuse(searches)
        heading_px = 0.0 if maps.blank else fused / crop.scale
        heading_rad = heading_angle(heading_px, image_width, self.config.control)
        results = []
        for path, search, key_search, loc, hs in zip(
            paths, searches, keyframe_searches, locs, heading_segments, strict=True
        ):
            taught = float(path.contrast[hs])
            conf = 0.0 if taught <= 0 else min(1.0, max(0.0, key_search.weight / taught))
            results.append(
                PathResult(
                    segment=loc.segment,
                    heading_segment=hs,
                    offset_px=search.offset / crop.scale,
                    search=search,
                    localization=loc,
                    confidence=conf,
                    progress=path.progress(loc.segment),
                )
            )
        if not self.finished:
            near_end = [
                r.segment >= path.n_segments - 1 - rcfg.finish_segments
                for r, path in zip(results, paths, strict=True)
            ]
            need = {"all": len(near_end), "majority": len(near_end) // 2 + 1, "any": 1}
            self.finished = sum(near_end) >= need[rcfg.finish_rule]
        # A blank frame (black, covered lens) carries no information: stop rather than drive on.
        curvature = float(np.mean([c[r.segment] for c, r in zip(self._curvature, results,
                                                                 strict=True)]))
        command = steer(heading_rad, self.config.control, stop=self.finished or maps.blank,
                        curvature=curvature)
        self._last_speed = float(command.linear)
        segs = sorted(r.segment for r in results)
        result = RepeatResult(
            frame=self.frame,
            paths=tuple(results),
            heading_px=heading_px,
            heading_rad=heading_rad,
            progress=float(np.mean([r.progress for r in results])),
            segment=segs[(len(segs) - 1) // 2],
            confidence=0.0 if maps.blank else float(np.mean([r.confidence for r in results])),
            finished=self.finished,
            blank=maps.blank,
            command=command,
            spread_m=None if self._progress is None or self._pace else self._progress.spread_m,
        )
        self.frame += 1
        return result

    def _predict(self, stamp: float | None, travelled: float | None) -> None:
        """Move the progress belief by the distance driven since the last frame."""
        if self._progress is None:
            return
        if self._pace and travelled is None:
            # About one taught frame per frame while the robot was told to drive at full speed,
            # by the time between frames where it and the taught frame period are known.
            frames = 1.0
            if stamp is not None and self._last_stamp is not None and self._frame_period > 0:
                frames = max(0.0, float(stamp) - self._last_stamp) / self._frame_period
            full = max(self.config.control.forward_speed, 1e-9)
            travelled = frames * min(1.0, max(0.0, self._last_speed) / full)
        elif travelled is None:
            dt = self._frame_period
            if stamp is not None and self._last_stamp is not None:
                dt = max(0.0, float(stamp) - self._last_stamp)
            travelled = self._last_speed * dt
        if stamp is not None:
            self._last_stamp = float(stamp)
        if self.frame > 0 or travelled != 0.0:
            self._progress.predict(float(travelled))

    def _localize_filtered(
        self, maps: GistMaps, current: list[int], lefts: list[int]
    ) -> list[Localization]:
        """Localize all paths through the shared progress belief (``motion_prior``).

        Each path scores the segments of its local window and every segment where the belief
        holds mass (:meth:`ProgressFilter.support`). With ``a_s`` the angle between the path's
        view and segment s's reconstruction and ``a`` the smallest of them, segment s's
        log-likelihood is ``-(a_s^2 - a^2) / (2 max(threshold, a)^2)``: the route's threshold
        is the spread of views within a segment, and a view that no candidate explains well
        (other light, an obstacle) tells them apart less surely. The belief is weighed by the
        mean over paths of the log-likelihood of the segment each taught frame lies in; each
        path answers with the segment holding the belief's median frame (within the most
        probable local window, ``repeat.progress_estimate``).
        """
        filt = self._progress
        assert filt is not None
        rcfg = self.config.repeat
        sigma = self.config.teach.threshold_rad
        a, b = filt.support()
        frames = np.arange(a, b)
        ll = np.zeros(b - a)
        spans = []
        for p, path in enumerate(self.route.paths):
            seg_of = np.searchsorted(path.start_frames, frames, side="right") - 1
            lo, hi = local_window(path, current[p], rcfg.window_behind, rcfg.window_ahead)
            lo, hi = min(lo, int(seg_of[0])), max(hi, int(seg_of[-1]) + 1)
            loc = self._localize(maps, p, current[p], lefts[p], span=(lo, hi))
            angle = np.arccos(np.clip(loc.similarity, -1.0, 1.0))
            # The view's spread around the taught views: at least the route's own threshold,
            # and as much as the best candidate leaves unexplained (a view unlike any taught
            # one, in other light, tells the candidates apart less surely).
            spread2 = max(sigma**2, float(angle.min()) ** 2)
            path_ll = -(angle**2 - float(angle.min()) ** 2) / (2 * spread2)
            inside = (seg_of >= lo) & (seg_of < hi)
            ll += np.where(inside, path_ll[np.clip(seg_of - lo, 0, hi - lo - 1)], path_ll.min())
            spans.append(loc)
        filt.update(ll / len(self.route.paths), a)
        if rcfg.progress_estimate == "window_median":
            bins = self.route.paths[len(self.route.paths) // 2].start_frames
            median = filt.window_median(bins, rcfg.window_behind + rcfg.window_ahead + 1)
        else:
            median = filt.median
        out = []
        for path, loc in zip(self.route.paths, spans, strict=True):
            seg = int(np.searchsorted(path.start_frames, median, side="right") - 1)
            out.append(Localization(seg, loc.first, loc.similarity))
        return out

    def _localize(
        self, maps: GistMaps, p: int, i: int, left: int, span: tuple[int, int] | None = None
    ) -> Localization:
        """Localize path p around segment i with its window at ``left``.

        With ``localize_at="aligned"`` every candidate segment is compared at its own best
        alignment within ``align_px`` of ``left`` (found by its keyframe). ``span`` gives the
        candidate segments ``[lo, hi)`` (default: the local window around i).
        """
        rcfg = self.config.repeat
        path, w = self.route.paths[p], self.windows[p]
        if span is None:
            lo, hi = local_window(path, i, rcfg.window_behind, rcfg.window_ahead)
        else:
            lo, hi = span
        if rcfg.localize_at != "aligned":
            d = maps.descriptor(left, w.width)
            if span is None:
                return localize(d, path, i, rcfg.window_behind, rcfg.window_ahead)
            fixed = reconstruction_similarity(d, path.means[lo:hi], path.components[lo:hi])
            return Localization(lo + int(np.argmax(fixed)), lo, fixed)
        r = rcfg.align_px
        # Where each candidate's content should be: at the fused heading, minus the rotation
        # taught between segment i and the candidate (a segment taught facing further left
        # appears further left). Zero without recorded motion.
        centres = np.full(hi - lo, float(left))
        if rcfg.rotation_prior:
            # Only within the local window around i: the fused heading was measured against
            # segment i's keyframe, so the taught rotation from i says where a nearby candidate
            # should appear; for a far candidate (where the belief also holds mass, e.g. from
            # an unknown start) the robot is not near i if that candidate is right.
            yaw = self._yaw_px[p]
            near_lo, near_hi = local_window(path, i, rcfg.window_behind, rcfg.window_ahead)
            seg = np.arange(lo, hi)
            near = (seg >= near_lo) & (seg < near_hi)
            centres -= np.where(near, yaw[lo:hi] - yaw[i], 0.0)
        first, last = int(w.search_lefts[0]), int(w.search_lefts[-1])
        centres = np.clip(np.round(centres), first, last).astype(np.int64)
        lefts = np.arange(max(first, int(centres.min()) - r), min(last, int(centres.max()) + r) + 1)
        sims = maps.similarity_curves(path.keyframes[lo:hi], lefts, w.width)
        outside = np.abs(lefts[None, :] - centres[:, None]) > r
        sims = np.where(outside, -np.inf, sims)
        best = maps.descriptors(lefts[np.argmax(sims, axis=1)], w.width)
        recon = reconstruction_similarity(best, path.means[lo:hi], path.components[lo:hi])
        return Localization(lo + int(np.argmax(recon)), lo, recon)

    def _recover(
        self, locs: list[Localization], maps: GistMaps, lefts: list[int]
    ) -> list[Localization]:
        """Let each path also look where the other paths are.

        Positions are compared on the taught frame timeline. For a path whose position is
        further than ``tolerance`` frames from another path's, the local window around the
        other path's position is scored too, and the path moves there only if its own
        descriptor is reconstructed better there than at its current place. An independent
        path that has lost its place never finds it again inside its own window [i-1, i+4]
        (the thesis's tight-course failure); a path that is right stays, whatever the others do.
        """
        paths = self.route.paths
        if len(paths) < 2:
            return locs
        pos = [int(p.start_frames[loc.segment]) for p, loc in zip(paths, locs, strict=True)]
        out = list(locs)
        for p, path in enumerate(paths):
            best = out[p]
            best_sim = float(best.similarity[best.segment - best.first])
            for q in range(len(paths)):
                if q == p or abs(pos[q] - pos[p]) <= self._recover_tolerance:
                    continue
                seg = int(np.searchsorted(path.start_frames, pos[q], side="right") - 1)
                alt = self._localize(maps, p, seg, lefts[p])
                alt_sim = float(alt.similarity[alt.segment - alt.first])
                if alt_sim > best_sim:
                    best, best_sim = alt, alt_sim
            out[p] = best
        return out

    def _search(self, maps: GistMaps, paths: list[int], segments: list[int]) -> list[HeadingSearch]:
        """The configured heading search of each of ``paths`` against its segment."""
        rcfg = self.config.repeat
        return search_headings(
            maps,
            [self._templates[p][i] for p, i in zip(paths, segments, strict=True)],
            [self.windows[p] for p in paths],
            similarity=rcfg.heading_similarity,
            columns=self._heading_columns,
            transformed=True,
        )

    def _keyframe_search(
        self, maps: GistMaps, paths: list[int], segments: list[int]
    ) -> list[HeadingSearch]:
        """The thesis's search: cosine similarity of each of ``paths``' keyframe ``segments``."""
        return search_headings(
            maps,
            [self.route.paths[p].keyframes[i] for p, i in zip(paths, segments, strict=True)],
            [self.windows[p] for p in paths],
        )

    def _fuse(self, searches: list[HeadingSearch]) -> float:
        """Fused heading offset in working-image pixels."""
        if self.config.repeat.fusion == "combined":
            return combine_searches(searches).offset
        return fuse_headings(
            np.array([s.offset for s in searches]),
            np.array([s.weight for s in searches]),
            np.array([s.at_edge for s in searches]),
            self.config.repeat.fusion,
        )
