"""Repeating a taught route, one frame at a time (thesis 3.2, Algorithm 2).

:meth:`Repeater.step` reads as the thesis's replay loop: the working image, its gist maps, each
path's window search against its current keyframe (:mod:`gisthoming.heading`), the fusion of
the paths, localization along the route (:mod:`gisthoming.localize`), the finish rule, and the
steering command (:mod:`gisthoming.control`). :func:`algorithm2_step` is the loop body of
Algorithm 2 as printed, for reference and for tests; ``Config.thesis()`` repeats that way.

Departures from Algorithm 2 as printed: the heading search takes the *arg max of similarity*
(the algorithm writes ``arg max (1 - v . k)``, a distance, which would pick the worst window);
segment indices start at 0; without a progress belief the route is finished when every path is
within :data:`THESIS_FINISH_SEGMENTS` of its last segment (the text's rule, thesis 4.3.1), not when
the index passes the end (which the bounded window [i-1, i+4] never reaches). With the progress
belief (the default) it is finished when the belief places the robot within
``repeat.finish_distance_m`` of the route's end: a distance, whatever the segments' length.

gisthoming's improvements, each selectable (``docs/method.md`` says why and what they change):
``repeat.localization="aligned"`` (the localization windows at the paths' fused heading,
every candidate at its own alignment, the heading from the newly localized segment, paths
that recover each other's place), ``repeat.progress_belief`` (one belief over the taught frames,
:class:`~gisthoming.localize.BeliefLocalizer`), the heading by normalised structure against
finer heading templates and the paths' combined curves (``heading_similarity``, ``fusion``),
and the taught curvature as feed-forward (``control.feedforward``).

Confidence: for each path, the weight (max - min similarity) of the thesis's keyframe search
over the path's window positions, divided by the weight the same keyframe gave on its own
taught frame (``PathModel.contrast``), clipped to [0, 1]; fused as the mean over paths. 1 means
"the match is as decisive as when taught", 0 "no information" (e.g. a black frame).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import Config, ControlConfig, RelocalizeConfig, RepeatConfig
from gisthoming.control import Command, heading_angle, integrate, steer
from gisthoming.errors import FrameError
from gisthoming.gist import GistExtractor
from gisthoming.gistmaps import GistMaps
from gisthoming.heading import HeadingSearch, HeadingSearcher, blend_searches, search_heading
from gisthoming.localize import (
    BeliefLocalizer,
    CandidateScorer,
    Localization,
    Motion,
    local_window,
    localize,
    make_localizer,
    px_per_radian,
)
from gisthoming.lost import Relocalizer, State
from gisthoming.preprocess import Crop, crop_for, working_image
from gisthoming.progress import ProgressFilter
from gisthoming.route import (
    PathModel,
    Route,
    frame_curvature,
    frame_period,
    rotation_px,
    segment_curvature,
)
from gisthoming.threads import single_threaded

FloatArray = NDArray[np.float32]

#: Without a progress belief (the thesis), the route is finished when every path is within this
#: many segments of its last (thesis 4.3.1).
THESIS_FINISH_SEGMENTS = 2


@dataclass(frozen=True)
class PathResult:
    """One path's answer for one frame.

    Attributes
    ----------
    segment : int
        The path's segment after this frame's localization.
    heading_segment : int
        The segment whose keyframe (or heading template) gave the heading: the newly localized
        one, or with ``repeat.localization="algorithm2"`` the one before localization.
    offset_px : float
        The path's own best horizontal offset in *input-image* pixels (positive: taught view is
        to the right).
    search : HeadingSearch
        The path's heading search as configured (template and similarity): curve over offsets
        (working-image pixels), weight, peak.
    localization : Localization
        Reconstruction similarity of the compared segments (with the progress belief and a
        route that keeps its frames' coefficients: the best of each segment's taught frames
        over the belief's support).
    confidence : float
        In [0, 1].
    progress : float
        0 at the first segment, 1 at the last; with a progress belief, the belief's place
        (the same for every path).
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
        The robot is at the route's end (latched): within ``repeat.finish_distance_m`` by
        the progress belief, or every path within :data:`THESIS_FINISH_SEGMENTS` of its last.
    blank : bool
        The frame was constant (e.g. black); the state did not change.
    command : Command
        Velocity command (zero when finished or on a blank frame).
    spread_m : float or None
        Standard deviation of the progress belief in metres of taught distance (how sure the
        Repeater is of its place along the route); None without the belief
        (:attr:`Repeater.uses_motion`).
    place : int or None
        The taught frame the progress belief places the robot at (the frame whose view the
        robot should now see); None without the belief.
    state : str
        The localization state (:class:`~gisthoming.lost.State`: ``tracking``,
        ``uncertain``, ``lost``, ``relocalizing``); always ``tracking`` without
        ``relocalize.enabled`` or the progress belief.
    state_reason : str
        The evidence for the state, in words (``""`` while tracking).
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
    place: int | None = None
    state: str = State.TRACKING.value
    state_reason: str = ""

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
            "place": self.place,
            "state": self.state,
            "finished": self.finished,
            "blank": self.blank,
            "paths": [],
        }
        if self.state_reason:
            out["state_reason"] = self.state_reason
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




def algorithm2_step(maps: GistMaps, route: Route, segments: Sequence[int],
                    searcher: HeadingSearcher) -> list[tuple[HeadingSearch, Localization]]:
    """The body of the thesis's Algorithm 2 for one frame, as printed (slips fixed).

    For each path with current segment i: ``e(t)``, the window search of the current view
    against ``keyframes[i]`` (arg max of the similarity); then, for j = i-1 .. i+4, the view's
    descriptor at ``e(t)`` projected into and reprojected from ``eigensegments[j]``; the best
    reconstruction becomes the new i. :class:`Repeater` with ``Config.thesis()`` gives the same
    segments and offsets (it also fuses the paths' headings and steers).

    Returns
    -------
    list of (HeadingSearch, Localization), one per path
    """
    out = []
    for p, (path, window) in enumerate(zip(route.paths, searcher.windows, strict=True)):
        i = segments[p]
        e = search_heading(maps, path.keyframes[i], window)
        left = int(np.clip(window.left + round(e.offset), window.search_lefts[0],
                           window.search_lefts[-1]))
        out.append((e, localize(maps.descriptor(left, window.width), path, i, 1, 4)))
    return out


class Repeater:
    """Follows a taught route: call :meth:`step` with each new frame.

    Parameters
    ----------
    route : Route
    repeat, control, relocalize : optional
        Override the route's stored repeat / control / relocalize settings.
    start_segment : int
        Segment every path starts in (default 0, the start of the route).
    """

    def __init__(
        self,
        route: Route,
        *,
        repeat: RepeatConfig | None = None,
        control: ControlConfig | None = None,
        relocalize: RelocalizeConfig | None = None,
        start_segment: int = 0,
    ) -> None:
        cfg = route.config
        self.config: Config = Config(
            image=cfg.image, gist=cfg.gist, teach=cfg.teach, repeat=repeat or cfg.repeat,
            control=control or cfg.control, safety=cfg.safety,
            relocalize=relocalize or cfg.relocalize,
        ).validate()
        self.route = route
        rcfg, ccfg = self.config.repeat, self.config.control
        self.extractor = GistExtractor(cfg.image, cfg.gist, cfg.teach.window[1])
        self.heading = HeadingSearcher(route, rcfg)
        self.windows = self.heading.windows
        scorer = CandidateScorer(route, self.windows, rcfg,
                                 px_per_radian(cfg.image.width, ccfg.hfov_deg))
        self.localizer = make_localizer(route, scorer, rcfg, ccfg.approach_m)
        # A route that knows its turns but not its speeds (a camera-only route: the turns its
        # views measured) is assumed to be repeated at the speed it was taught, as the pace
        # belief assumes.
        assumed = ccfg.forward_speed if np.isnan(route.motion.forward_speed).all() else None
        px_per_rad = px_per_radian(cfg.image.width, ccfg.hfov_deg)
        self._curvature = [segment_curvature(route, p, assumed, px_per_rad)
                           for p in range(route.n_paths)]
        # With a progress belief the place is a taught frame: the feed-forward takes that
        # frame's taught curvature, and the heading allows for the rotation taught since the
        # keyframe it was measured against (both as the views measured them, where the route
        # has that).
        self._frame_curvature = frame_curvature(route, assumed, px_per_rad=px_per_rad)
        self._yaw_px = rotation_px(route, px_per_rad)
        # Seconds between frames where no stamps say (the taught frame period; 0: unknown).
        self._frame_period = frame_period(route)
        self._blank_maps: GistMaps | None = None
        #: The whole-route search and the lost state (None: ``relocalize.enabled`` is off or
        #: the route has no progress belief).
        self.relocalizer: Relocalizer | None = None
        if self.config.relocalize.enabled and isinstance(self.localizer, BeliefLocalizer):
            self.relocalizer = Relocalizer(route, self.windows, self.config.relocalize,
                                           self.localizer.filter.distance,
                                           reach=max(rcfg.window_behind, rcfg.window_ahead))
        self.reset(start_segment)

    def reset(self, segment: int = 0, *, anywhere: bool = False) -> None:
        """Start again from ``segment`` on every path.

        ``anywhere`` (with a progress belief only, see :attr:`uses_motion` and
        :attr:`estimates_pace`): the robot may be anywhere along the route; the belief starts
        even over the whole route, and the first frames find the place among all segments.
        With :attr:`relocalizer` the robot starts ``lost`` while the whole-route search finds
        the place (the belief follows the search's best place meanwhile); it creeps on at
        ``relocalize.start_speed`` where its views fit the route (a robot standing still
        sees one view, which may look as much like another place of the route for ever),
        until it is first tracking.
        """
        self.segments = [min(max(0, segment), p.n_segments - 1) for p in self.route.paths]
        self.finished = False
        self.frame = 0
        self._last_speed = 0.0
        self._integral = 0.0  # the steering's integral term (rad)
        self._last_stamp: float | None = None
        self.localizer.reset(self.segments, anywhere)
        if self.relocalizer is not None:
            self.relocalizer.reset(anywhere=anywhere,
                                   reason="lost: started anywhere on the route" if anywhere
                                   else "")

    def relocalize(self) -> bool:
        """Search the whole route for the robot's place now (the robot stands meanwhile).

        The state becomes ``lost`` until a place stands out, then ``relocalizing`` until the
        belief agrees, then ``tracking``. Returns False (nothing happens) without
        :attr:`relocalizer`.
        """
        if self.relocalizer is None:
            return False
        self.relocalizer.force()
        return True

    @property
    def state(self) -> State:
        """The localization state (``tracking`` without :attr:`relocalizer`)."""
        return State.TRACKING if self.relocalizer is None else self.relocalizer.state

    def _seed(self, segment: int) -> None:
        """Seed the belief and the paths at centre-path segment ``segment`` (lost robot)."""
        belief = self.localizer
        assert isinstance(belief, BeliefLocalizer)
        centre = self.route.paths[self.route.n_paths // 2]
        ends = np.append(centre.start_frames, self.route.n_frames)
        lo, hi = local_window(centre, segment, 1, 1)
        belief.seed((int(ends[lo]), int(ends[hi])))
        first = int(centre.start_frames[segment])
        self.segments = [int(np.searchsorted(p.start_frames, first, side="right") - 1)
                         for p in self.route.paths]

    def _belief_window(self, belief: BeliefLocalizer) -> tuple[int, int]:
        """The local window of centre-path segments around the belief's place."""
        assert self.relocalizer is not None
        index, rcfg = self.relocalizer.index, self.config.repeat
        place = index.segment_of(belief.place)
        return (max(0, place - rcfg.window_behind),
                min(index.n_segments, place + rcfg.window_ahead + 1))

    def sent(self, linear: float) -> None:
        """Tell the Repeater the forward speed (m/s) actually sent after the last step.

        :class:`~gisthoming.loop.RobotLoop` calls it with what it sent (zero while it holds
        the robot still), so that the progress belief moves by what the robot was told to do.
        """
        self._last_speed = float(linear)

    def take_state(self, other: Repeater) -> None:
        """Continue where ``other``, a Repeater of the same route, is.

        Copies the segments, finished flag, frame count, last speed, and the progress belief
        where both keep one (e.g. when the settings change mid-run).
        """
        if other.route is not self.route:
            raise ValueError("take_state needs a Repeater of the same route")
        self.segments, self.finished, self.frame = list(other.segments), other.finished, other.frame
        self._last_speed = other._last_speed
        self._integral, self._last_stamp = other._integral, other._last_stamp
        mine, theirs = self.localizer, other.localizer
        if isinstance(mine, BeliefLocalizer) and isinstance(theirs, BeliefLocalizer):
            mine.filter.set_state(theirs.filter)
            mine._last_stamp = theirs._last_stamp
            mine.place, mine.approach = theirs.place, theirs.approach
        if self.relocalizer is not None and other.relocalizer is not None:
            ours, old = self.relocalizer, other.relocalizer
            ours.search.acc[:] = old.search.acc
            ours.search.weight, ours.answer = old.search.weight, old.answer
            ours.monitor.state, ours.monitor.count = old.monitor.state, old.monitor.count
            ours.monitor.reason = old.monitor.reason
            ours.unplaced, ours._creeping = old.unplaced, old._creeping

    @property
    def uses_motion(self) -> bool:
        """Whether localization uses the distance driven (progress belief, recorded motion)."""
        return isinstance(self.localizer, BeliefLocalizer) and not self.localizer.estimates_pace

    @property
    def estimates_pace(self) -> bool:
        """Whether localization uses the pace belief (progress belief, no recorded motion)."""
        return isinstance(self.localizer, BeliefLocalizer) and self.localizer.estimates_pace

    @property
    def belief(self) -> ProgressFilter | None:
        """The progress belief over the taught frames (None: the local window, no belief)."""
        return self.localizer.filter if isinstance(self.localizer, BeliefLocalizer) else None

    @property
    def localization(self) -> str:
        """How this Repeater localizes, in words (for logs and summaries)."""
        return self.localizer.description

    @property
    def pace(self) -> float | None:
        """The believed pace, taught frames per nominal step (None without the pace belief)."""
        return self.localizer.pace if isinstance(self.localizer, BeliefLocalizer) else None

    @property
    def pace_at_limit(self) -> bool:
        """The pace belief holds most of its mass at the slowest or fastest pace it allows.

        The repeat then probably runs at another pace than ``repeat.pace_range`` covers (the
        robot drives much slower or faster than the route was taught, or the camera runs at
        another frame rate without stamps); widen the range.
        """
        return isinstance(self.localizer, BeliefLocalizer) and self.localizer.pace_at_limit

    @single_threaded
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
            Capture time in seconds. With the progress belief the distance driven since the
            last frame is the last speed sent times the time between the stamps (without
            stamps: the taught frame period).
        travelled : float, optional
            Distance in metres driven since the last frame, measured by the caller (e.g.
            wheel odometry); replaces the estimate from the speed sent. With the pace belief
            (:attr:`estimates_pace`, a route without recorded motion) it is the nominal number
            of taught frames moved instead, which the believed pace scales.

        Raises
        ------
        FrameError
            If the array is not an image, or ``stamp`` / ``travelled`` is not finite.
        """
        working, crop = working_image(image, self.config.image)
        maps = self.extractor.maps(working)
        return self.step_maps(maps, crop, image_width=int(image.shape[1]), stamp=stamp,
                              travelled=travelled)

    @single_threaded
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
        ccfg = self.config.control
        self.localizer.predict(Motion(stamp, travelled, self._last_speed, ccfg.forward_speed),
                               first_frame=self.frame == 0)
        dt = self._frame_period
        if stamp is not None:
            if self._last_stamp is not None:
                dt = max(0.0, stamp - self._last_stamp)
            self._last_stamp = float(stamp)
        return self._answer(maps, crop, image_width, dt=dt)

    def hold(self, stamp: float | None = None) -> RepeatResult:
        """The answer for a frame the Repeater does not use: only the time passes.

        The robot loop's ``unusable`` frames (:mod:`gisthoming.loop`): the result says where
        the Repeater is (segments, progress, finished, the belief's spread) with zero heading,
        confidence and command. The progress belief moves by the distance driven until this
        frame (``stamp``, seconds; without it the taught frame period) at the speed last sent,
        which the robot did drive; its segments, frame count, last speed and the steering's
        integral term stay as they were. ``frame`` is the count of frames processed so far
        (the index the next one gets).

        Raises
        ------
        FrameError
            If ``stamp`` is not finite.
        """
        if stamp is not None and not math.isfinite(stamp):
            raise FrameError(f"stamp (s) must be a finite number, got {stamp}")
        ccfg = self.config.control
        self.localizer.predict(Motion(stamp, None, self._last_speed, ccfg.forward_speed),
                               first_frame=self.frame == 0)
        if stamp is not None:
            self._last_stamp = float(stamp)
        if self._blank_maps is None:
            icfg = self.config.image
            self._blank_maps = self.extractor.maps(np.zeros((icfg.height, icfg.width),
                                                            np.float32))
        state = (list(self.segments), self.finished, self.frame, self._last_speed)
        try:
            result = self._answer(self._blank_maps, crop_for(self.route.input_size,
                                                             self.config.image),
                                  self.route.input_size[0])
        finally:
            self.segments, self.finished, self.frame, self._last_speed = state
        return dataclasses.replace(result, blank=False)

    def _heading_pair(self, maps: GistMaps, segments: Sequence[int],
                      keyframe_searches: Sequence[HeadingSearch]
                      ) -> tuple[list[HeadingSearch], list[HeadingSearch]]:
        """Each path's heading search against its segment and against the next segment."""
        nexts = [min(i + 1, path.n_segments - 1) for path, i in zip(self.route.paths, segments,
                                                                    strict=True)]
        return self.heading.heading_search_pair(maps, segments, nexts, keyframe_searches)

    def _between_keyframes(self, place: int, segments: Sequence[int],
                           pair: tuple[list[HeadingSearch], list[HeadingSearch]]
                           ) -> list[HeadingSearch]:
        """Each path's heading from the keyframes on either side of the belief's place.

        A keyframe faces where the route faced at its segment's start; at ``place`` (a taught
        frame) the route had turned on by the taught rotation since then, and an aligned robot
        sees the keyframe's view shifted by it (left turn: to the right). Each path's search
        against its segment's keyframe and the one against the next segment's
        (:meth:`_heading_pair`) are moved by their rotation to ``place`` and mixed by how far
        ``place`` lies between the two keyframes (in taught frames), so that the heading refers
        to the route where the robot is, however long the segments.
        """
        yaw, out = self._yaw_px, []
        for path, i, cur, nxt in zip(self.route.paths, segments, *pair, strict=True):
            j = min(i + 1, path.n_segments - 1)
            a, b = int(path.start_frames[i]), int(path.start_frames[j])
            u = 0.0 if b <= a else min(1.0, max(0.0, (place - a) / (b - a)))
            out.append(blend_searches(cur, nxt, yaw[a] - yaw[place], yaw[b] - yaw[place], u))
        return out

    @staticmethod
    def _taught_contrast(path: PathModel, segment: int, belief: BeliefLocalizer | None
                         ) -> float:
        """How decisive segment ``segment``'s keyframe search was when taught, where it is.

        At the belief's place, where the route keeps each frame's contrast and the place lies
        in that segment (far from its keyframe a view matches the keyframe less sharply, a
        long segment's end most of all: a wall seen close up that the keyframe saw from
        metres away); else on the keyframe's own frame (the thesis).
        """
        fc = path.frame_contrast
        if belief is not None and fc is not None:
            first = int(path.start_frames[segment])
            last = first + int(path.frame_counts[segment])
            if first <= belief.place < last:
                return float(fc[belief.place])
        return float(path.contrast[segment])

    def _search_command(self, heading_rad: float) -> Command:
        """What a lost robot is sent (zero by default: it stands still).

        A creep at ``relocalize.search_speed``, steered by the heading at the search's best
        place (:meth:`Relocalizer.creep_speed`), or a turn on the spot at ``search_turn``.
        """
        rcfg = self.config.relocalize
        speed = 0.0 if self.relocalizer is None else self.relocalizer.creep_speed()
        if speed > 0 and math.isfinite(heading_rad):
            creep = dataclasses.replace(self.config.control, forward_speed=speed,
                                        feedforward=False, approach_m=0.0)
            return steer(heading_rad, creep)
        return Command(0.0, rcfg.search_turn)

    def _answer(self, maps: GistMaps, crop: Crop, image_width: int, dt: float = 0.0
                ) -> RepeatResult:
        """Steps 1-5 of :meth:`step` after the belief's prediction: search, localize, steer.

        ``dt``: seconds since the last frame, for the steering's integral term (0: none).
        """
        rcfg, ccfg = self.config.repeat, self.config.control
        belief = self.localizer if isinstance(self.localizer, BeliefLocalizer) else None
        # 0. The whole-route search (lost robot): while lost, the belief follows its best place.
        reloc = self.relocalizer if not maps.blank else None
        if reloc is not None:
            assert belief is not None
            answer = reloc.observe(maps, belief.last_move)
            # While lost, the belief goes where the search's best place is (its own evidence
            # is what failed); it places the robot within that place.
            if reloc.state is State.LOST:
                self._seed(answer.segment)
        before = list(self.segments)
        # 1. The thesis's window search of every path's current keyframe, and their fusion.
        keyframe_searches = self.heading.keyframe_searches(maps, before)
        fused_keyframes = self.heading.fuse(keyframe_searches)
        # 2. Localization along the route, each path's view where its window sits. With the
        # progress belief, the taught frames are compared where the route's view at the
        # predicted place appears: the heading against the keyframes either side of it.
        pair = None
        if maps.blank:
            locs = [Localization(i, i, np.zeros(1)) for i in before]
        else:
            lefts = self.localizer.scorer.window_lefts(keyframe_searches, fused_keyframes)
            aligned_to = None
            if belief is not None:
                predicted = belief.filter.median
                pair = self._heading_pair(maps, before, keyframe_searches)
                fused = self.heading.fuse(self._between_keyframes(predicted, before, pair))
                aligned_to = (predicted, self.localizer.scorer.shifted_lefts(fused))
            locs = self.localizer.localize(maps, before, lefts, aligned_to=aligned_to)
            self.segments = [loc.segment for loc in locs]
        # 3. The heading against the segment each path is now in (Algorithm 2: was in).
        heading_segments = before if rcfg.algorithm2 else list(self.segments)
        moved = [p for p, (a, b) in enumerate(zip(heading_segments, before, strict=True))
                 if a != b]
        if moved:
            again = self.heading.keyframe_searches(maps, heading_segments, moved)
            for p, k in zip(moved, again, strict=True):
                keyframe_searches[p] = k
        if belief is not None and not maps.blank:
            if pair is None or moved:
                pair = self._heading_pair(maps, heading_segments, keyframe_searches)
            searches = self._between_keyframes(belief.place, heading_segments, pair)
        else:
            searches = self.heading.heading_searches(maps, heading_segments, keyframe_searches)
        heading_px = 0.0 if maps.blank else self.heading.fuse(searches) / crop.scale
        heading_rad = heading_angle(heading_px, image_width, ccfg)
        # 4. Each path's answer, with its confidence.
        paths = []
        for path, search, key, loc, hs in zip(self.route.paths, searches, keyframe_searches,
                                              locs, heading_segments, strict=True):
            taught = self._taught_contrast(path, hs, belief)
            conf = 0.0 if taught <= 0 else min(1.0, max(0.0, key.weight / taught))
            paths.append(PathResult(
                segment=loc.segment, heading_segment=hs, offset_px=search.offset / crop.scale,
                search=search, localization=loc, confidence=conf,
                progress=(belief.progress if belief is not None
                          else path.progress(loc.segment)),
            ))
        # 5. The lost state, the finish rule, then the command (zero where there is nothing to
        # steer by, or the robot is lost).
        state, reason = self.state, ""
        if reloc is not None and belief is not None:
            place = reloc.index.segment_of(belief.place)
            decision = reloc.decide(place, self._belief_window(belief))
            state, reason = decision.state, decision.reason
        if self.finished or state.stops:
            pass
        elif belief is not None:
            self.finished = belief.at_end(rcfg.finish_distance_m, ccfg.forward_speed)
        else:
            self.finished = all(r.segment >= path.n_segments - 1 - THESIS_FINISH_SEGMENTS
                                for r, path in zip(paths, self.route.paths, strict=True))
        if belief is not None:
            curvature = float(self._frame_curvature[belief.place])
        else:
            curvature = float(np.mean([c[r.segment] for c, r in zip(self._curvature, paths,
                                                                     strict=True)]))
        remaining = None if belief is None else belief.remaining_m(ccfg.forward_speed)
        stop = self.finished or maps.blank or state.stops
        if not stop and self._last_speed > 0:  # summed while driving only
            self._integral = integrate(self._integral, heading_rad, dt, ccfg)
        command = steer(heading_rad, ccfg, stop=stop, curvature=curvature,
                        remaining_m=remaining, integral_rad=self._integral)
        if state is State.LOST and not self.finished:
            command = self._search_command(heading_rad)
        self._last_speed = float(command.linear)
        segs = sorted(r.segment for r in paths)
        result = RepeatResult(
            frame=self.frame,
            paths=tuple(paths),
            heading_px=heading_px,
            heading_rad=heading_rad,
            progress=(belief.progress if belief is not None
                      else float(np.mean([r.progress for r in paths]))),
            segment=segs[(len(segs) - 1) // 2],
            confidence=0.0 if maps.blank else float(np.mean([r.confidence for r in paths])),
            finished=self.finished,
            blank=maps.blank,
            command=command,
            spread_m=None if belief is None else belief.spread_m,
            place=None if belief is None else int(belief.place),
            state=state.value,
            state_reason=reason,
        )
        self.frame += 1
        return result
