"""Where on the whole route the views are: a coarse index and a sequence search over it.

The progress belief (:mod:`gisthoming.progress`) follows the robot along a window of the route;
it cannot notice that the robot is somewhere else (pushed, lifted, started in the middle), and
spread over a long route it diffuses instead of settling. This module searches the whole route
at a cost that grows only with a small matrix product per frame:

* :class:`RouteIndex` -- every segment's eigensegment mean, of every path, centred on the
  route's mean descriptor and projected on the ``dims`` principal directions of the means
  (:func:`numpy.linalg.eigh` of their covariance), one unit row per segment and path. A view is
  scored against all segments at once, at a few horizontal shifts of the paths' windows (the
  robot's heading is not known when it is lost), by one matrix product per path.
* :class:`SequenceSearch` -- the frames' fits accumulated along the best
  forward path through the segments, forgetting old frames at a rate of ``1 / memory``::

      acc_t(s) = (1 - g) z_t(s) + g max_k (acc_{t-1}(s - k) + (1 - g) w log P_k(s - k))

  for k = 0, 1, 2 segments moved since the last frame, where ``P_k`` is how likely a move of
  k segments is for the distance driven since (a Gaussian in k around that distance over the
  segment's length, sd 1/2, at least 1 %), ``w`` is :data:`TRANSITION_WEIGHT`,
  ``g = 1 - 1 / memory``, and ``z_t`` the frame's fit (:meth:`RouteIndex.fit`: 1 where the
  views fit a segment as well as the teach run's views fit their own, 0 no better than a
  typical place). It is a Viterbi search with exponential forgetting: the best place is where
  a run of recent views fits a forward path through the route, which single views that alias
  cannot give, and its score is a weighted mean of those views' fits, so repeating one view
  does not make it surer, and views that fit nowhere (noise, a covered lens) score low
  everywhere.

The segments are those of the route's centre path; another path's mean for a centre segment is
that of its own segment holding the centre segment's first frame. Pure numpy; no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gisthoming.route import Route

FloatArray = NDArray[np.float32]

#: Segments (at most) whose keyframes calibrate :attr:`RouteIndex.scale`.
CALIBRATION = 256

#: Segments (at most), spread along the route, whose scores give a frame's median score.
MEDIAN_SAMPLE = 4096

#: Fit per unit of log probability of the sequence search's moves (how much better a path's
#: views must fit to pay for an unlikely move).
TRANSITION_WEIGHT = 0.1

#: Standard deviation, in segments, of a frame's move around the distance driven.
MOVE_SD = 0.5

#: Least probability of a move of 0, 1 or 2 segments.
MOVE_FLOOR = 0.01


class RouteIndex:
    """The segment means of a route, projected and normalised for a whole-route search.

    Parameters
    ----------
    starts : ndarray of int, shape (S,)
        The first taught frame of each segment (the centre path's).
    means, keyframes : sequences of P arrays, shape (S, D)
        Each path's eigensegment mean and keyframe for each of those segments.
    dims : int
        Principal directions kept (at most the descriptor length and the number of means).

    Attributes
    ----------
    rows : ndarray of float32, shape (P, S, d)
        Path p's unit projected mean for each segment s.
    n_segments : int
        S.
    """

    def __init__(self, starts: NDArray[np.integer], means: Sequence[NDArray[np.floating]],
                 keyframes: Sequence[NDArray[np.floating]], dims: int) -> None:
        self.starts = np.asarray(starts, dtype=np.int64)
        self.n_segments = int(self.starts.size)
        means = [np.asarray(m, dtype=np.float64) for m in means]
        stack = np.concatenate(means)
        self.centre = stack.mean(axis=0)
        d = max(1, min(int(dims), stack.shape[1], stack.shape[0]))
        x = stack - self.centre
        # The principal directions from the D x D covariance (cheaper than an SVD of the
        # P S x D means on a long route).
        _, vectors = np.linalg.eigh(x.T @ x)
        self.basis = np.ascontiguousarray(vectors[:, ::-1][:, :d].T)  # (d, D)
        self.rows = np.stack([self._project(m) for m in means]).astype(np.float32)  # (P, S, d)
        # The same side by side, (S, P d), for one matrix product per frame.
        self._wide = np.ascontiguousarray(self.rows.transpose(1, 0, 2).reshape(self.n_segments,
                                                                                -1))
        # The segments whose scores' median stands for the route's (all, up to MEDIAN_SAMPLE).
        self._sample = np.unique(np.linspace(0, self.n_segments - 1,
                                             min(self.n_segments, MEDIAN_SAMPLE)).astype(np.int64))
        # How much better a taught view fits its own segment than the route's typical one:
        # each segment's keyframes (views the teach run saw) scored against the route.
        picks = np.unique(np.linspace(0, self.n_segments - 1, min(self.n_segments, CALIBRATION)
                                      ).round().astype(np.int64))
        gains = []
        for s in picks:
            sc = self.scores([np.asarray(k[s], dtype=np.float64)[None, :] for k in keyframes])
            gains.append(sc[s] - np.median(sc))
        #: The median, over taught views, of their own segment's score minus the median
        #: score over the route (the unit of :meth:`fit`).
        self.scale = max(float(np.median(gains)), 1e-3)

    @classmethod
    def of_route(cls, route: Route, dims: int) -> RouteIndex:
        """The index of a route: its centre path's segments, every path's means and keyframes.

        Another path's entry for a centre segment is that of its own segment holding the
        centre segment's first frame.
        """
        starts = np.asarray(route.paths[route.n_paths // 2].start_frames, dtype=np.int64)
        own = [np.searchsorted(p.start_frames, starts, side="right") - 1 for p in route.paths]
        return cls(starts, [p.means[o] for p, o in zip(route.paths, own, strict=True)],
                   [p.keyframes[o] for p, o in zip(route.paths, own, strict=True)], dims)

    @property
    def dims(self) -> int:
        """Principal directions kept."""
        return int(self.basis.shape[0])

    @property
    def nbytes(self) -> int:
        """Memory held by the index rows."""
        return int(self.rows.nbytes)

    def _project(self, descriptors: NDArray[np.floating]) -> NDArray[np.float64]:
        y = (np.asarray(descriptors, dtype=np.float64) - self.centre) @ self.basis.T
        norm = np.linalg.norm(y, axis=-1, keepdims=True)
        return np.asarray(y / np.maximum(norm, 1e-12), dtype=np.float64)

    def scores(self, views: Sequence[NDArray[np.floating]]) -> NDArray[np.float64]:
        """How well each segment explains the views, the best over the views' shifts.

        Parameters
        ----------
        views : sequence of P arrays, shape (n, D)
            Path p's descriptors at ``n`` horizontal shifts of its window (the same shifts
            for every path).

        Returns
        -------
        ndarray, shape (S,)
            For each segment, the best over the shifts of the mean over paths of the
            correlation between the projected view and the projected mean (-1 .. 1).
        """
        if len(views) != self.rows.shape[0]:
            raise ValueError(f"need views of {self.rows.shape[0]} paths, got {len(views)}")
        # (P d, n): each path's projected views stacked, matching the side-by-side rows.
        stacked = np.concatenate([self._project(v).T for v in views]).astype(np.float32)
        total = self._wide @ stacked  # (S, n): summed over paths
        # The best shift, column by column: numpy reduces each row's few values in a loop of
        # its own, ten times slower on a long route (1.5 ms for 30,000 segments).
        best = total[:, 0].copy()
        for k in range(1, total.shape[1]):
            np.maximum(best, total[:, k], out=best)
        return np.asarray(best, dtype=np.float64) / len(views)

    def fit(self, views: Sequence[NDArray[np.floating]]) -> NDArray[np.float64]:
        """How well each segment fits the views, in units of how taught views fit their own.

        :meth:`scores` minus their median over the route (over :data:`MEDIAN_SAMPLE`
        segments spread along it, on a long route), over :attr:`scale`: about 1 where
        the views fit a segment as well as the teach run's views fit theirs, about 0 where
        they fit it no better than a typical place on the route. Shape (S,).
        """
        sc = self.scores(views)
        return (sc - float(np.median(sc[self._sample]))) / self.scale

    def segment_of(self, frame: int) -> int:
        """The centre-path segment holding taught frame ``frame``."""
        return max(0, int(np.searchsorted(self.starts, frame, side="right")) - 1)


@dataclass(frozen=True)
class SearchAnswer:
    """The sequence search's answer after a frame.

    Attributes
    ----------
    segment : int
        The best segment (centre path).
    score : float
        Its accumulated score (a weighted mean of the views' fits).
    margin : float
        Its score minus the best score more than ``exclude`` segments from it.
    """

    segment: int
    score: float
    margin: float


class SequenceSearch:
    """Recent views accumulated along the best forward path through the route's segments.

    Parameters
    ----------
    lengths : ndarray, shape (S,)
        Each segment's length in the units the distance driven comes in (taught metres, or
        taught frames for a route without recorded motion); > 0.
    memory : float
        Frames over which the views are remembered (``g = 1 - 1 / memory``; >= 1).
    exclude : int
        Segments either side of the best one left out of its :attr:`SearchAnswer.margin`.
    """

    def __init__(self, lengths: NDArray[np.floating], memory: float, exclude: int = 2) -> None:
        lengths = np.asarray(lengths, dtype=np.float64)
        if lengths.ndim != 1 or lengths.size < 1 or not memory >= 1 or exclude < 0:
            raise ValueError("SequenceSearch needs one length per segment (at least one), "
                             "memory >= 1, exclude >= 0")
        self.lengths = np.maximum(lengths, 1e-9)
        self.keep = 1.0 - 1.0 / float(memory)
        self.exclude = int(exclude)
        self.acc = np.zeros(lengths.size)
        self._moves: tuple[float, NDArray[np.float64]] | None = None  # the last move's log P
        #: The weight the accumulated scores carry so far (1 - g^t): early scores are
        #: divided by it, so that the first frames count as a mean too.
        self.weight = 0.0

    def reset(self) -> None:
        """Forget every view."""
        self.acc[:] = 0.0
        self.weight = 0.0

    def update(self, z: NDArray[np.floating], travelled: float) -> SearchAnswer:
        """Add one frame's fits (:meth:`RouteIndex.fit`, shape (S,)) and answer.

        ``travelled``: the distance driven since the last frame (units of ``lengths``).
        """
        prev = self.acc
        logp = self._move_log_p(max(0.0, float(travelled)))
        w = (1.0 - self.keep) * TRANSITION_WEIGHT
        best = prev + w * logp[0]
        for a in (1, 2):
            if prev.size > a:
                np.maximum(best[a:], prev[:-a] + w * logp[a, :-a], out=best[a:])
        self.acc = self.keep * best + (1.0 - self.keep) * np.asarray(z, dtype=np.float64)
        self.weight = self.keep * self.weight + (1.0 - self.keep)
        return self.answer()

    def _move_log_p(self, travelled: float) -> NDArray[np.float64]:
        """Log-probabilities of moving 0, 1, 2 segments from each segment, shape (3, S)."""
        if self._moves is not None and self._moves[0] == travelled:
            return self._moves[1]
        mu = travelled / self.lengths  # (S,) segments moved, expected
        k = np.arange(3.0)[:, None]
        p = np.exp(-0.5 * ((k - mu[None, :]) / MOVE_SD) ** 2)
        logp = np.asarray(np.log(np.maximum(p / p.sum(axis=0), MOVE_FLOOR)), dtype=np.float64)
        self._moves = (travelled, logp)
        return logp

    def answer(self) -> SearchAnswer:
        """The best segment now, its score and its margin."""
        scale = 1.0 / max(self.weight, 1e-12)
        s = int(np.argmax(self.acc))
        lo, hi = max(0, s - self.exclude), min(self.acc.size, s + self.exclude + 1)
        best = float(self.acc[s]) * scale
        parts = [float(part.max()) for part in (self.acc[:lo], self.acc[hi:]) if part.size]
        runner = max(parts) * scale if parts else best
        return SearchAnswer(s, best, best - runner)

    def best_in(self, lo: int, hi: int) -> float:
        """The best score among segments ``[lo, hi)``."""
        acc = self.acc[max(0, lo):max(lo + 1, hi)] / max(self.weight, 1e-12)
        return float(acc.max()) if acc.size else float("-inf")
