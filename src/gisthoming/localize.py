"""Localization along a path with eigensegments (thesis 3.2.2, Algorithm 2).

The thesis compares the current descriptor with the eigensegments of a local window of segments
``[i - 1, i + 4]`` around the current segment i (:func:`local_window`, :func:`localize`), and
the best reconstruction becomes the current segment. A :class:`Localizer` does this for every
path of a route, once per frame; :func:`make_localizer` builds the configured one:

* :class:`LocalWindow` -- the thesis's hard choice in the local window of each path (with
  ``repeat.localization="aligned"``: the paths also look where the other paths are, and move
  there when their view is reconstructed better, :meth:`LocalWindow.recover`).
* :class:`BeliefLocalizer` -- ``repeat.progress_belief``: one belief over the taught frames
  shared by the paths (:class:`~gisthoming.progress.ProgressFilter`), moved by the distance
  driven (a route that recorded its motion) or at a pace it estimates (a route that did not),
  and weighed by how well the candidate segments reconstruct each path's view.

Where each path's view is taken from is the :class:`CandidateScorer`'s business: Algorithm 2
takes the window at the path's own best keyframe offset; ``"aligned"`` compares every
candidate segment at its own best alignment near the paths' fused heading, shifted by the
rotation the route was taught with between the current segment and the candidate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import RepeatConfig
from gisthoming.eigensegment import frame_reconstructions, reconstruction_similarity
from gisthoming.gistmaps import GistMaps
from gisthoming.heading import HeadingSearch, Window
from gisthoming.progress import ProgressFilter, pace_filter, taught_distance
from gisthoming.route import PathModel, Route, frame_period, rotation_px

FloatArray = NDArray[np.float32]
IntArray = NDArray[np.int64]

#: Frames in a row the views must fit one of the route's last ``END_SLACK + 1`` taught frames
#: best for the pace belief to finish before its place reaches the end
#: (:meth:`BeliefLocalizer.at_end`): the last frames of a teach run that slowed down to stop
#: lie a centimetre or two apart, closer than the views tell apart.
END_VIEWS = 2
END_SLACK = 2


@dataclass(frozen=True)
class Localization:
    """Where a descriptor fits best among the compared segments.

    Attributes
    ----------
    segment : int
        Best segment (index into the path).
    first : int
        Index of the first compared segment.
    similarity : ndarray, shape (n,)
        Reconstruction similarity of segments ``first .. first + n - 1``.
    """

    segment: int
    first: int
    similarity: NDArray[np.float64]

    @property
    def margin(self) -> float:
        """Best minus second-best similarity (0 when only one segment was compared)."""
        if self.similarity.size < 2:
            return 0.0
        top = np.partition(self.similarity, -2)[-2:]
        return float(top[1] - top[0])

    @property
    def best(self) -> float:
        """Similarity of the chosen segment."""
        return float(self.similarity[self.segment - self.first])


def local_window(path: PathModel, current: int, behind: int, ahead: int) -> tuple[int, int]:
    """Segments ``[lo, hi)`` compared around segment ``current`` (clipped to the path)."""
    return max(0, current - behind), min(path.n_segments, current + ahead + 1)


def localize(
    descriptor: FloatArray, path: PathModel, current: int, behind: int = 1, ahead: int = 4
) -> Localization:
    """Best-reconstructing segment in ``[current - behind, current + ahead]`` (clipped).

    Parameters
    ----------
    descriptor : ndarray, shape (D,) or (n, D)
        The current descriptor, or one per compared segment (n = size of the clipped window,
        see :func:`local_window`).
    path : PathModel
    current : int
        The current segment.
    behind, ahead : int
        Extent of the local window.
    """
    lo, hi = local_window(path, current, behind, ahead)
    return _best(lo, reconstruction_similarity(descriptor, path.means[lo:hi],
                                               path.components[lo:hi]))


def keyframe_similarity(descriptor: FloatArray, path: PathModel) -> NDArray[np.float64]:
    """Cosine similarity of a descriptor to every keyframe (the comparison eigensegments replace).

    Returns shape (S,).
    """
    n = float(np.linalg.norm(descriptor))
    if n == 0.0:
        return np.zeros(path.n_segments)
    return (path.keyframes.astype(np.float64) @ descriptor.astype(np.float64)) / n


#: Taught frames either side of the belief's support whose reconstructions are kept for the
#: next steps (:meth:`CandidateScorer.frame_similarity`).
RECON_MARGIN = 32


def _best(lo: int, sims: NDArray[np.float64]) -> Localization:
    return Localization(lo + int(np.argmax(sims)), lo, sims)


class CandidateScorer:
    """Scores candidate segments of a path against the current view.

    Parameters
    ----------
    route : Route
    windows : sequence of Window
        The paths' gist windows (:class:`~gisthoming.heading.HeadingSearcher`).
    repeat : RepeatConfig
        ``localization``, ``align_px``, ``window_behind`` / ``window_ahead``.
    px_per_rad : float
        Working-image pixels per radian of rotation (the rotation prior of ``"aligned"``).
    """

    def __init__(self, route: Route, windows: Sequence[Window], repeat: RepeatConfig,
                 px_per_rad: float) -> None:
        self.route = route
        self.windows = tuple(windows)
        self.behind, self.ahead = repeat.window_behind, repeat.window_ahead
        self.aligned = not repeat.algorithm2
        self.align_px = repeat.align_px
        # The taught heading at each frame and segment start, in working px (zeros without
        # motion).
        self._frame_yaw_px = rotation_px(route, px_per_rad)
        self._yaw_px = [self._frame_yaw_px[p.start_frames] for p in route.paths]
        # Each path's taught frames' reconstructions over a range of frames around the last
        # ones asked for (first frame, rows): the belief's support moves a frame or so a step.
        self._recon: list[tuple[int, FloatArray] | None] = [None] * route.n_paths

    def _reconstructions(self, p: int, frames: IntArray) -> FloatArray:
        """Path p's reconstructions of taught ``frames``, shape (n, D).

        As :func:`~gisthoming.eigensegment.frame_reconstructions`, from the kept range where
        it covers contiguous ``frames``.
        """
        path = self.route.paths[p]
        assert path.frame_coefficients is not None
        a, b = int(frames[0]), int(frames[-1]) + 1
        contiguous = b - a == frames.size and bool((np.diff(frames) == 1).all())
        cached = self._recon[p]
        if contiguous and cached is not None and cached[0] <= a and b <= cached[0] + len(
                cached[1]):
            return cached[1][a - cached[0] : b - cached[0]]
        if contiguous:  # a range of frames either side, for the next steps
            lo, hi = max(0, a - RECON_MARGIN), min(self.route.n_frames, b + RECON_MARGIN)
            span = np.arange(lo, hi)
        else:
            span = frames
        seg_of = np.searchsorted(path.start_frames, span, side="right") - 1
        recon = frame_reconstructions(path.means[seg_of], path.components[seg_of],
                                      path.frame_coefficients[span])
        if not contiguous:
            return recon
        self._recon[p] = (lo, recon)
        return recon[a - lo : b - lo]

    def window_lefts(self, keyframe_searches: Sequence[HeadingSearch], fused: float
                     ) -> list[int]:
        """Where each path's localization window sits (left edges, working px).

        Algorithm 2: at the path's own best keyframe offset. ``"aligned"``: at the paths'
        fused offset, the rotation common to all of them (forward motion pushes the side
        windows' own best offsets outwards, which biases localization backwards).
        """
        out = []
        for w, search in zip(self.windows, keyframe_searches, strict=True):
            shift = fused if self.aligned else search.offset
            out.append(int(np.clip(w.left + round(shift), w.search_lefts[0], w.search_lefts[-1])))
        return out

    def shifted_lefts(self, shift: float) -> list[int]:
        """Each path's window moved ``shift`` working px from its taught place (left edges)."""
        return [int(np.clip(w.left + round(shift), w.search_lefts[0], w.search_lefts[-1]))
                for w in self.windows]

    def score(self, maps: GistMaps, p: int, i: int, left: int,
              span: tuple[int, int] | None = None) -> Localization:
        """Reconstruction similarity of path p's view (its window at ``left``) for candidates.

        The candidates are segments ``span`` ``[lo, hi)``, by default the local window around
        segment i; the view compared with each is :meth:`views`'s.
        """
        path = self.route.paths[p]
        lo, hi = span if span is not None else local_window(path, i, self.behind, self.ahead)
        views = maps.descriptors(self.lefts(maps, p, i, left, (lo, hi)), self.windows[p].width)
        return _best(lo, reconstruction_similarity(views, path.means[lo:hi],
                                                   path.components[lo:hi]))

    def frame_similarity(self, maps: GistMaps, p: int, i: int, left: int, frames: IntArray,
                         aligned_to: tuple[int, int] | None = None) -> NDArray[np.float64]:
        """Similarity of path p's view to each taught frame's reconstruction, at its alignment.

        Each frame's reconstruction (:func:`~gisthoming.eigensegment.frame_reconstructions`)
        is compared with the window at its own best alignment within ``align_px`` of where
        the frame's view should appear: at ``left`` (where the paths' fused heading against
        segment i's keyframe puts the window), shifted by the rotation taught between that
        keyframe and the frame for frames in the local window around i. A view aligned by a
        segment's keyframe would look like the keyframe (forward motion moves the best
        keyframe match), which holds the place back towards the segment's start; aligned by
        the frame's own reconstruction it does not. Algorithm 2: every frame at ``left``.

        Parameters
        ----------
        frames : ndarray of int, shape (n,)
            Taught frames; the path must keep its frames' coefficients.
        aligned_to : (int, int), optional
            A taught frame and where path p's window shows the route's view of it (e.g. the
            predicted place and the heading there): the frames are then expected where that
            window is, shifted by the rotation taught between that frame and each of them,
            instead of by segment i's keyframe.

        Returns
        -------
        ndarray, shape (n,)
        """
        path, w = self.route.paths[p], self.windows[p]
        seg_of = np.searchsorted(path.start_frames, frames, side="right") - 1
        recon = self._reconstructions(p, frames)
        if not self.aligned:
            lefts = np.array([left], dtype=np.int64)
            return np.asarray(maps.similarity_curves(recon, lefts, w.width)[:, 0], np.float64)
        near_lo, near_hi = local_window(path, i, self.behind, self.ahead)
        near = (seg_of >= near_lo) & (seg_of < near_hi)
        ref = int(path.start_frames[i])
        if aligned_to is not None:
            ref, left = aligned_to
        turned = self._frame_yaw_px[frames] - self._frame_yaw_px[ref]
        first, last = int(w.search_lefts[0]), int(w.search_lefts[-1])
        centres = np.clip(np.round(np.where(near, left - turned, float(left))), first, last)
        r = self.align_px
        lefts = np.arange(max(first, int(centres.min()) - r), min(last, int(centres.max()) + r) + 1)
        sims = maps.similarity_curves(recon, lefts, w.width)
        sims = np.where(np.abs(lefts[None, :] - centres[:, None]) > r, -np.inf, sims)
        return np.asarray(sims.max(axis=1), dtype=np.float64)

    def lefts(self, maps: GistMaps, p: int, i: int, left: int, span: tuple[int, int]
              ) -> IntArray:
        """Left edges of path p's window as compared with each candidate segment of ``span``.

        Algorithm 2: ``left`` for all of them. ``"aligned"``: every candidate gets the window
        at its own best alignment (found by its keyframe) within ``align_px`` of where it
        should appear: at ``left``, shifted by the rotation taught between segment i and the
        candidate when the candidate lies in the local window around i.

        Returns
        -------
        ndarray of int, shape (hi - lo,)
        """
        path, w = self.route.paths[p], self.windows[p]
        lo, hi = span
        if not self.aligned:
            return np.full(hi - lo, left, dtype=np.int64)
        # A segment taught facing further left appears further left. Only within the local
        # window around i: the fused heading was measured against segment i's keyframe, so
        # for a far candidate (where the belief also holds mass) the robot is not near i if
        # that candidate is right.
        yaw = self._yaw_px[p]
        near_lo, near_hi = local_window(path, i, self.behind, self.ahead)
        seg = np.arange(lo, hi)
        near = (seg >= near_lo) & (seg < near_hi)
        centres = float(left) - np.where(near, yaw[lo:hi] - yaw[i], 0.0)
        first, last = int(w.search_lefts[0]), int(w.search_lefts[-1])
        centres = np.clip(np.round(centres), first, last).astype(np.int64)
        r = self.align_px
        lefts = np.arange(max(first, int(centres.min()) - r), min(last, int(centres.max()) + r) + 1)
        sims = maps.similarity_curves(path.keyframes[lo:hi], lefts, w.width)
        sims = np.where(np.abs(lefts[None, :] - centres[:, None]) > r, -np.inf, sims)
        return np.asarray(lefts[np.argmax(sims, axis=1)], dtype=np.int64)


@dataclass(frozen=True)
class Motion:
    """What the robot did since the last frame, for the progress belief.

    Attributes
    ----------
    stamp : float or None
        This frame's capture time, seconds.
    travelled : float or None
        Distance driven since the last frame as measured by the caller (odometry), metres;
        for a route without recorded motion the nominal number of taught frames moved.
    speed : float
        Forward speed (m/s) the robot was last sent.
    full_speed : float
        ``control.forward_speed``: the speed at which a route without recorded motion is
        repeated at its taught pace.
    """

    stamp: float | None
    travelled: float | None
    speed: float
    full_speed: float


class Localizer(Protocol):
    """Places every path of a route along it, once per frame."""

    description: str

    def reset(self, segments: Sequence[int], anywhere: bool) -> None:
        """Start again at ``segments`` (one per path), or anywhere along the route."""

    def predict(self, motion: Motion, first_frame: bool) -> None:
        """Account for the robot's motion since the last frame."""

    def localize(self, maps: GistMaps, segments: Sequence[int], lefts: Sequence[int],
                 aligned_to: tuple[int, Sequence[int]] | None = None) -> list[Localization]:
        """Each path's localization, from its current segment and window position.

        ``aligned_to``: a taught frame and where each path's window shows the route's view of
        it (the progress belief compares taught frames there; others ignore it).
        """


class LocalWindow:
    """The thesis's localization: the best segment of each path's local window.

    With ``recover`` each path also scores the local window around every other path's place
    when they disagree by more than a window's span of taught frames, and moves there if its
    own view is reconstructed better (an independent path that lost its place never finds it
    again inside its own window, the thesis's tight-course failure).
    """

    def __init__(self, route: Route, scorer: CandidateScorer, recover: bool) -> None:
        self.route, self.scorer, self.recover_paths = route, scorer, recover
        self.description = (f"local window of segments [i-{scorer.behind}, i+{scorer.ahead}]"
                            + ("" if recover else ", independent paths"))
        span = scorer.behind + scorer.ahead + 1
        per_segment = float(np.median([route.n_frames / p.n_segments for p in route.paths]))
        self._tolerance = max(1.0, span * per_segment)

    def reset(self, segments: Sequence[int], anywhere: bool) -> None:
        """Nothing to reset: the state is the paths' segments."""

    def predict(self, motion: Motion, first_frame: bool) -> None:
        """The local window does not use the motion."""

    def localize(self, maps: GistMaps, segments: Sequence[int], lefts: Sequence[int],
                 aligned_to: tuple[int, Sequence[int]] | None = None) -> list[Localization]:
        """Each path's best segment in its local window (then :meth:`recover`)."""
        locs = [self.scorer.score(maps, p, i, left)
                for p, (i, left) in enumerate(zip(segments, lefts, strict=True))]
        return self.recover(locs, maps, lefts) if self.recover_paths else locs

    def recover(self, locs: list[Localization], maps: GistMaps, lefts: Sequence[int]
                ) -> list[Localization]:
        """Let each path also look where the other paths are (positions in taught frames)."""
        paths = self.route.paths
        if len(paths) < 2:
            return locs
        pos = [int(p.start_frames[loc.segment]) for p, loc in zip(paths, locs, strict=True)]
        out = list(locs)
        for p, path in enumerate(paths):
            best = out[p]
            for q in range(len(paths)):
                if q == p or abs(pos[q] - pos[p]) <= self._tolerance:
                    continue
                seg = int(np.searchsorted(path.start_frames, pos[q], side="right") - 1)
                alt = self.scorer.score(maps, p, seg, lefts[p])
                if alt.best > best.best:
                    best = alt
            out[p] = best
        return out


class BeliefLocalizer:
    """Localization through one progress belief over the taught frames, shared by the paths.

    Parameters
    ----------
    route : Route
    scorer : CandidateScorer
    repeat : RepeatConfig
        ``motion_noise``, ``pace_range``, ``pace_change``, ``view_spread_rad``.
    distance : ndarray, shape (N,), or None
        Taught distance of each frame (:func:`~gisthoming.progress.taught_distance`); None
        for a route that recorded no motion: the belief then spaces the frames one unit apart
        and estimates the pace (:func:`~gisthoming.progress.pace_filter`).
    approach_m : float
        The final approach (``control.approach_m``): for a belief by distance the route's
        last metres, over which the distance driven also counts down to the end; for the pace
        belief those metres at the taught pace, where views that fit the last taught frames
        best finish the route (:meth:`at_end`; 0: the belief alone).
    """

    def __init__(self, route: Route, scorer: CandidateScorer, repeat: RepeatConfig,
                 distance: NDArray[np.float64] | None, approach_m: float = 0.0) -> None:
        self.route, self.scorer = route, scorer
        self.spread = repeat.view_spread_rad
        self.estimates_pace = distance is None
        self._frame_period = frame_period(route)  # the taught frame period (0: unknown)
        if distance is not None:
            self.filter = ProgressFilter(distance, repeat.motion_noise)
            self.description = "progress belief moved by the distance driven"
        else:
            self.filter = pace_filter(route.n_frames, repeat.motion_noise, repeat.pace_range,
                                      repeat.pace_change)
            r = repeat.pace_range
            self.description = (f"progress belief at about one taught frame per frame, pace "
                                f"{1 / r:.2g}x to {r:.3g}x estimated from the views")
        self._last_stamp: float | None = None
        self._centre = route.n_paths // 2
        #: The taught frame the views alone fit best at the last :meth:`localize` (among
        #: those the belief holds), and for how many frames in a row that was one of the
        #: route's last ones (:data:`END_SLACK`).
        self.views_best = 0
        self._views_at_end = 0
        # The pace belief's view of the end: the last metres (``approach_m``) in taught
        # frames at the taught pace (see :meth:`at_end`).
        self._end_zone_m = float(approach_m) if distance is None else 0.0
        #: The taught frame the paths answered with at the last :meth:`localize` (the median
        #: of the belief's most probable window).
        self.place = 0
        self.approach_m = 0.0 if distance is None else float(approach_m)
        #: The final approach, once the belief has placed the robot in it: the taught metres
        #: left then, and the metres driven since (see :meth:`at_end`).
        self.approach: tuple[float, float] | None = None
        #: The belief's last move (taught metres, or taught frames at the believed pace).
        self.last_move = 0.0

    def reset(self, segments: Sequence[int], anywhere: bool) -> None:
        """Spread the belief evenly over the centre path's segment and its two neighbours."""
        path = self.route.paths[self._centre]
        lo, hi = local_window(path, segments[self._centre], 1, 1)
        ends = np.append(path.start_frames, self.route.n_frames)
        self.filter.reset((0, self.route.n_frames) if anywhere else (int(ends[lo]), int(ends[hi])))
        self._last_stamp = None
        self.place = self.filter.median
        self.approach = None
        self.views_best, self._views_at_end = self.place, 0

    def seed(self, frames: tuple[int, int]) -> None:
        """Spread the belief evenly over taught frames ``[a, b)`` (a lost robot found there).

        The final approach starts again; the pace belief keeps its rates' prior.
        """
        self.filter.reset(frames)
        self.place = self.filter.median
        self.approach = None
        self.views_best, self._views_at_end = self.place, 0

    def predict(self, motion: Motion, first_frame: bool) -> None:
        """Move the belief by the distance driven since the last frame.

        Measured (``motion.travelled``), or the speed last sent times the time between the
        stamps (the taught frame period without stamps). For a route without recorded motion:
        about one taught frame per frame while the robot was sent full speed, scaled by the
        time between frames over the taught frame period where both are known.
        """
        travelled = motion.travelled
        if self.estimates_pace and travelled is None:
            frames = 1.0
            if (motion.stamp is not None and self._last_stamp is not None
                    and self._frame_period > 0):
                frames = max(0.0, motion.stamp - self._last_stamp) / self._frame_period
            full = max(motion.full_speed, 1e-9)
            travelled = frames * min(1.0, max(0.0, motion.speed) / full)
        elif travelled is None:
            dt = self._frame_period
            if motion.stamp is not None and self._last_stamp is not None:
                dt = max(0.0, motion.stamp - self._last_stamp)
            travelled = motion.speed * dt
        if motion.stamp is not None:
            self._last_stamp = float(motion.stamp)
        self.last_move = 0.0
        if not first_frame or travelled != 0.0:
            self.filter.predict(float(travelled))
            self.last_move = float(travelled) * (self.filter.rate if self.estimates_pace else 1.0)
            if self.approach is not None:
                self.approach = (self.approach[0], self.approach[1] + float(travelled))

    def localize(self, maps: GistMaps, segments: Sequence[int], lefts: Sequence[int],
                 aligned_to: tuple[int, Sequence[int]] | None = None) -> list[Localization]:
        """Weigh the belief by every path's view; each path answers where the belief is.

        Each path scores every taught frame where the belief holds mass
        (:meth:`~gisthoming.progress.ProgressFilter.support`). With ``a_j`` the angle between
        the path's view and taught frame j's reconstruction by its segment's eigensegment and
        its own coefficients (:meth:`CandidateScorer.frame_similarity`; a route without them:
        the segment's reconstruction of the view, the same for all its frames, over the
        path's local window and the support)
        and ``a`` the smallest of them, frame j's log-likelihood is
        ``-(a_j^2 - a^2) / (2 max(view_spread_rad, a)^2)``: a view that no candidate explains
        well (other light, an obstacle) tells them apart less surely. The belief is weighed by
        the mean over paths; each path answers with the segment holding the median of the
        local window that holds most of the belief
        (:meth:`~gisthoming.progress.ProgressFilter.window_median`); its
        :class:`Localization` holds the best frame similarity of each segment of the support
        (without frame coefficients: the segments' reconstruction similarities).
        """
        filt, scorer = self.filter, self.scorer
        a, b = filt.support()
        frames = np.arange(a, b)
        ll = np.zeros(b - a)
        scored = []
        for p, path in enumerate(self.route.paths):
            seg_of = np.searchsorted(path.start_frames, frames, side="right") - 1
            coeffs = path.frame_coefficients
            if coeffs is not None and coeffs.shape[0] == self.route.n_frames:
                # Each taught frame by its own reconstruction, the window where that frame's
                # view appears: the place within a segment. The path's Localization reports
                # the best of each segment's frames (no segment-level scoring is needed).
                sim = scorer.frame_similarity(
                    maps, p, segments[p], lefts[p], frames,
                    None if aligned_to is None else (aligned_to[0], aligned_to[1][p]))
                angle = np.arccos(np.clip(sim, -1.0, 1.0))
                firsts = np.flatnonzero(np.diff(seg_of, prepend=-1))  # each segment's first
                loc = _best(int(seg_of[0]), np.maximum.reduceat(sim, firsts))
            else:
                lo, hi = local_window(path, segments[p], scorer.behind, scorer.ahead)
                lo, hi = min(lo, int(seg_of[0])), max(hi, int(seg_of[-1]) + 1)
                seg_lefts = scorer.lefts(maps, p, segments[p], lefts[p], (lo, hi))
                views = maps.descriptors(seg_lefts, scorer.windows[p].width)
                loc = _best(lo, reconstruction_similarity(views, path.means[lo:hi],
                                                          path.components[lo:hi]))
                angle = np.arccos(np.clip(loc.similarity, -1.0, 1.0))[seg_of - lo]
            least = float(angle.min())
            ll += -(angle**2 - least**2) / (2 * max(self.spread, least) ** 2)
            scored.append(loc)
        self.views_best = a + int(np.argmax(ll))
        near = self.views_best >= len(filt) - 1 - END_SLACK
        self._views_at_end = self._views_at_end + 1 if near else 0
        filt.update(ll / self.route.n_paths, a)
        bins = self.route.paths[self._centre].start_frames
        median = filt.window_median(bins, scorer.behind + scorer.ahead + 1)
        self.place = median
        self._enter_approach()
        return [Localization(int(np.searchsorted(path.start_frames, median, side="right") - 1),
                             loc.first, loc.similarity)
                for path, loc in zip(self.route.paths, scored, strict=True)]

    def _enter_approach(self) -> None:
        """Start counting the final approach down where the belief, sure enough, enters it.

        The views of a route's last metres often tell its places apart badly (a wall coming
        close, open space): a view past the goal can pull the belief back by a quarter of a
        metre, and the robot drives on. Over those metres the distance driven is the surer
        measure (the final approach, ``control.approach_m``, over which the robot also slows).
        """
        zone = self.approach_m
        if self.approach is not None or zone <= 0:
            return
        s = self.filter.distance
        left = float(s[-1] - s[self.place])
        if left <= zone and self.filter.spread_m <= zone / 3:
            self.approach = (left, 0.0)

    def approach_left_m(self) -> float | None:
        """Taught metres to the end by the distance driven in the final approach (None before)."""
        if self.approach is None:
            return None
        return max(0.0, self.approach[0] - self.approach[1])

    def at_end(self, distance_m: float, full_speed: float) -> bool:
        """Whether the robot is within ``distance_m`` of the route's last taught frame.

        By :attr:`place`, or (in the final approach, :meth:`approach_left_m`) by the distance
        driven since the belief placed the robot in it. In taught metres for a belief by
        distance. For the pace belief (taught frames, no distances; no final approach) the
        distance is converted at the speed a route without recorded motion is repeated at its
        taught pace (``full_speed``, m/s) and the taught frame period, and is at least one
        taught frame (the belief's resolution; without stamps, one frame); with stamps it is
        also finished where the views fit one of the last :data:`END_SLACK` + 1 taught frames
        best for :data:`END_VIEWS` frames in a row while half the belief lies within
        ``approach_m`` of the end.
        """
        last = len(self.filter) - 1
        if not self.estimates_pace:
            s = self.filter.distance
            driven = self.approach_left_m()
            return bool(s[self.place] >= s[last] - distance_m
                        or (driven is not None and driven <= distance_m))
        per_frame = full_speed * self._frame_period
        frames = max(1.0, distance_m / per_frame if per_frame > 0 else 0.0)
        if self.place >= last - frames:
            return True
        # Where the teach run slowed down towards its end, its last frames lie closer
        # together than the taught pace says, and the belief, moving at that pace, falls
        # behind the robot there. The views still tell: finished where they fit one of the
        # last taught frames best for END_VIEWS frames in a row while most of the belief lies
        # within the last ``approach_m`` (at the taught pace) of the end.
        if self._views_at_end < END_VIEWS or per_frame <= 0 or self._end_zone_m <= 0:
            return False
        zone = max(1, math.ceil(self._end_zone_m / per_frame))
        return self.filter.mass(max(0, last + 1 - zone), last + 1) >= 0.5

    def remaining_m(self, full_speed: float) -> float | None:
        """Taught metres from :attr:`place` to the route's end.

        In the final approach the fewer of those and :meth:`approach_left_m`. For the pace
        belief, taught frames at ``full_speed`` (m/s) times the taught frame period, from
        :attr:`place` or the frame the views fit best (:attr:`views_best`), whichever is
        further on; None without stamps (the distance is not known).
        """
        last = len(self.filter) - 1
        if not self.estimates_pace:
            s = self.filter.distance
            left = float(s[last] - s[self.place])
            driven = self.approach_left_m()
            return left if driven is None else min(left, driven)
        # The views run ahead of the pace belief where the teach run slowed down (see
        # :meth:`at_end`): the robot slows down where they say the end is near.
        per_frame = full_speed * self._frame_period
        at = max(self.place, self.views_best)
        return float((last - at) * per_frame) if per_frame > 0 else None

    @property
    def progress(self) -> float:
        """Fraction of the route done at :attr:`place`, 0 to 1.

        By taught distance, or taught frames for the pace belief.
        """
        s = self.filter.distance
        return 1.0 if s[-1] <= s[0] else float((s[self.place] - s[0]) / (s[-1] - s[0]))

    @property
    def spread_m(self) -> float | None:
        """Standard deviation of the belief in metres of taught distance (None: pace belief)."""
        return None if self.estimates_pace else self.filter.spread_m

    @property
    def pace(self) -> float | None:
        """The believed pace, taught frames per nominal step (None with known distances)."""
        return self.filter.rate if self.estimates_pace else None

    @property
    def pace_at_limit(self) -> bool:
        """Most of the pace belief sits at the slowest or fastest pace it allows."""
        r = self.filter.rate_belief
        return bool(self.estimates_pace and r.size > 1 and max(r[0], r[-1]) > 0.5)


def make_localizer(route: Route, scorer: CandidateScorer, repeat: RepeatConfig,
                   approach_m: float = 0.0) -> LocalWindow | BeliefLocalizer:
    """The configured localizer for ``route``.

    With ``repeat.progress_belief``: the belief by distance for a route that recorded its
    motion (speeds and stamps; its final approach over the last ``approach_m`` metres, see
    :meth:`BeliefLocalizer.at_end`), the pace belief for one that recorded no speeds; else
    (the thesis) the local window, with recovery unless ``localization="algorithm2"``.
    """
    if repeat.progress_belief and route.n_frames > 1:
        distance = taught_distance(route.motion.timestamps, route.motion.forward_speed)
        if distance is not None and distance.size == route.n_frames:
            return BeliefLocalizer(route, scorer, repeat, distance, approach_m)
        if distance is None:
            return BeliefLocalizer(route, scorer, repeat, None, approach_m)
    return LocalWindow(route, scorer, recover=not repeat.algorithm2)


def px_per_radian(image_width: int, hfov_deg: float) -> float:
    """Working-image pixels per radian of rotation for a camera of ``hfov_deg``."""
    return image_width / math.radians(hfov_deg)
