"""Heading correction by horizontal window search (thesis 3.2.1, eq. 3.1).

The gist window slides across the current working image; at each left edge its descriptor is
compared with the keyframe by cosine similarity. The offset of the best window from the
window's taught position is the heading error.

The paths' offsets are fused by the thesis's weighted mean (weights = max - min similarity of
each search, :func:`weighted_mean_offset`).

Improvements (``RepeatConfig.heading_similarity="normalized"``, ``fusion="combined"``): the
search compares the segment's finer heading template by the correlation of the normalised
horizontal structure (:meth:`~gisthoming.gist.GistMaps.normalized_curves`), and the paths'
similarity curves are combined on a common axis of offsets (:func:`combine_searches`).
:class:`HeadingSearcher` holds a route's windows and templates and does both kinds of search.

Convention: offsets are in working-image pixels, positive to the right. A positive offset means
the taught view now appears further right, so the robot must turn right.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import RepeatConfig
from gisthoming.gistmaps import GistMaps, normalize_descriptors
from gisthoming.route import Route

FloatArray = NDArray[np.float32]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Window:
    """A gist window: its taught left edge and size in working-image pixels."""

    left: int
    width: int
    search_lefts: IntArray  # (n,) left edges searched at repeat time

    @property
    def offsets(self) -> IntArray:
        """Searched offsets relative to the taught position, shape (n,)."""
        return self.search_lefts - self.left


def path_windows(
    image_width: int, window_width: int, path_offsets: tuple[int, ...], max_shift: int | None
) -> tuple[Window, ...]:
    """The window of each path (thesis Fig. 4.4) and the left edges its search covers.

    Parameters
    ----------
    image_width : int
        Working-image width W.
    window_width : int
    path_offsets : tuple of int
        Offset of each window's centre from the image centre (negative = left).
    max_shift : int or None
        Largest search offset either side; None = as far as the image allows.
    """
    windows = []
    for off in path_offsets:
        left = (image_width - window_width) // 2 + off
        lo, hi = 0, image_width - window_width
        if max_shift is not None:
            lo, hi = max(lo, left - max_shift), min(hi, left + max_shift)
        windows.append(Window(left, window_width, np.arange(lo, hi + 1, dtype=np.int64)))
    return tuple(windows)


@dataclass(frozen=True)
class HeadingSearch:
    """Result of one window search.

    Attributes
    ----------
    offsets : ndarray of int, shape (n,)
        Searched offsets (working px) relative to the taught window position.
    similarity : ndarray, shape (n,)
        Cosine similarity of each window to the keyframe.
    offset : float
        Best offset with sub-pixel (parabolic) refinement, working px.
    peak : float
        Highest similarity.
    weight : float
        max - min similarity: how decisive the search was (the thesis's fusion weight).
    at_edge : bool
        The best offset is the first or last searched one: the true one may lie beyond.
    """

    offsets: IntArray
    similarity: FloatArray
    offset: float
    peak: float
    weight: float
    at_edge: bool


def search_headings(
    maps: GistMaps,
    templates: list[FloatArray],
    windows: list[Window],
    *,
    similarity: Literal["cosine", "normalized"] = "cosine",
    columns: int | None = None,
    transformed: bool = False,
) -> list[HeadingSearch]:
    """:func:`search_heading` for several (template, window) pairs of equal window width.

    Parameters
    ----------
    maps : GistMaps
        Of the current working image.
    templates : list of P ndarrays, shape (D,)
        What each window is compared with: keyframes (L2-normalised descriptors) or heading
        templates of ``columns`` grid columns.
    windows : list of P Window
    similarity : {"cosine", "normalized"}
        ``cosine``: the thesis's cosine similarity of the descriptors
        (:meth:`GistMaps.search_curves`); ``normalized``: the correlation of the normalised
        horizontal structure (:meth:`GistMaps.normalized_curves`).
    columns : int, optional
        Number of grid columns of the templates (default: the maps' grid).
    transformed : bool
        For ``normalized``: the templates are already
        :func:`~gisthoming.gist.normalize_descriptors` of the descriptors.

    Returns
    -------
    list of P HeadingSearch
    """
    if not templates:
        return []
    if len({w.width for w in windows}) != 1:
        return [
            search_headings(
                maps, [k], [w], similarity=similarity, columns=columns, transformed=transformed
            )[0]
            for k, w in zip(templates, windows, strict=True)
        ]
    lefts = [w.search_lefts for w in windows]
    keys = np.stack(templates)
    if similarity == "normalized":
        curves = maps.normalized_curves(
            keys, lefts, windows[0].width, columns, transformed=transformed
        )
    else:
        curves = maps.search_curves(keys, lefts, windows[0].width, columns)
    return [_best(c, w.offsets) for c, w in zip(curves, windows, strict=True)]


def search_heading(maps: GistMaps, keyframe: FloatArray, window: Window) -> HeadingSearch:
    """Slide ``window`` across ``maps`` and find where it best matches ``keyframe``.

    Parameters
    ----------
    maps : GistMaps
        Of the current working image.
    keyframe : ndarray, shape (D,)
        L2-normalised descriptor of the segment's keyframe.
    window : Window

    Returns
    -------
    HeadingSearch
    """
    sim = maps.similarity_curve(keyframe, window.search_lefts, window.width)
    return _best(sim, window.offsets)


def combine_searches(searches: Sequence[HeadingSearch]) -> HeadingSearch:
    """Combine the paths' similarity curves on their common axis of offsets.

    Offset d scores ``sum_p s_p(d) / sqrt(n(d) * P)``, the sum over the n(d) of the P
    searches whose offsets include d: the mean of the curves where every path reaches d,
    scaled by ``sqrt(n(d) / P)`` where only some do. For P noisy curves of equal spread this is
    proportional to the z-score of their average, so an offset that only one window reaches
    needs a correspondingly clearer match to win. The answer is the peak of the combined
    curve, refined to sub-pixel as in :func:`search_heading`.

    Parameters
    ----------
    searches : sequence of HeadingSearch
        One per path; offsets in working-image pixels relative to each taught window (the
        rotation common to all paths), integer and increasing.

    Returns
    -------
    HeadingSearch
        ``offsets`` the union of the searched offsets, ``similarity`` the combined score,
        ``weight`` its max - min, ``at_edge`` whether the peak is at the end of the union.
    """
    nonempty = [s for s in searches if s.offsets.size]
    if not nonempty:
        return _best(np.zeros(0, np.float32), np.zeros(0, np.int64))
    lo = min(int(s.offsets[0]) for s in nonempty)
    hi = max(int(s.offsets[-1]) for s in nonempty)
    total = np.zeros(hi - lo + 1, dtype=np.float64)
    count = np.zeros(hi - lo + 1, dtype=np.float64)
    for s in nonempty:
        # Searched offsets are increasing integers: contiguous ranges add as slices.
        first, last = int(s.offsets[0]) - lo, int(s.offsets[-1]) - lo
        if last - first + 1 == s.offsets.size:
            total[first : last + 1] += s.similarity
            count[first : last + 1] += 1.0
        else:
            total[s.offsets - lo] += s.similarity
            count[s.offsets - lo] += 1.0
    if count.all():
        score = total / np.sqrt(count * len(searches))
        return _best(score.astype(np.float32), np.arange(lo, hi + 1, dtype=np.int64))
    reached = np.flatnonzero(count > 0)
    score = total[reached] / np.sqrt(count[reached] * len(searches))
    return _best(score.astype(np.float32), reached.astype(np.int64) + lo)


def _best(sim: FloatArray, offsets: IntArray) -> HeadingSearch:
    """Peak, sub-pixel offset, weight and edge flag of one similarity curve."""
    if sim.size == 0:
        return HeadingSearch(offsets, sim, 0.0, 0.0, 0.0, False)
    best = int(np.argmax(sim))
    peak = float(sim[best])
    weight = float(peak - sim.min())
    if weight <= 0.0:  # flat curve (blank frame): no information
        return HeadingSearch(offsets, sim, 0.0, peak, 0.0, False)
    offset = float(offsets[best])
    if 0 < best < sim.size - 1 and offsets[best + 1] - offsets[best - 1] == 2:
        a, b, c = (float(sim[best - 1]), peak, float(sim[best + 1]))
        den = a - 2.0 * b + c
        if den < 0.0:
            offset += 0.5 * (a - c) / den
    at_edge = best == 0 or best == sim.size - 1
    return HeadingSearch(offsets, sim, offset, peak, weight, at_edge)


def blend_searches(a: HeadingSearch, b: HeadingSearch, shift_a: float, shift_b: float,
                   u: float) -> HeadingSearch:
    """One search from two, each moved by its own shift: ``(1 - u) a + u b``.

    Curve ``a`` is moved by ``shift_a`` working px (rounded) and ``b`` by ``shift_b``, and the
    two are mixed on the offsets both reach; the peak is found anew (:func:`search_heading`'s
    sub-pixel refinement). The repeat uses it for the keyframes on either side of the robot's
    place, each allowing for the rotation taught between it and that place.

    Parameters
    ----------
    a, b : HeadingSearch
        Searches over increasing integer offsets.
    shift_a, shift_b : float
        Working px added to each search's offsets.
    u : float
        Weight of ``b``, 0..1.
    """
    oa = a.offsets + round(shift_a)
    ob = b.offsets + round(shift_b)
    if _contiguous(oa) and _contiguous(ob):  # the usual case: slices of both
        lo, hi = max(int(oa[0]), int(ob[0])), min(int(oa[-1]), int(ob[-1]))
        if hi < lo:
            return _best(a.similarity, oa)
        sa = a.similarity[lo - int(oa[0]) : hi - int(oa[0]) + 1]
        sb = b.similarity[lo - int(ob[0]) : hi - int(ob[0]) + 1]
        sim = (1.0 - u) * sa + u * sb
        return _best(sim.astype(np.float32), np.arange(lo, hi + 1, dtype=np.int64))
    common, ia, ib = np.intersect1d(oa, ob, assume_unique=True, return_indices=True)
    if common.size == 0:
        return _best(a.similarity, oa)
    sim = (1.0 - u) * a.similarity[ia] + u * b.similarity[ib]
    return _best(sim.astype(np.float32), common.astype(np.int64))


def _contiguous(offsets: IntArray) -> bool:
    """Whether increasing integer ``offsets`` are one unbroken run (and not empty)."""
    return offsets.size > 0 and int(offsets[-1]) - int(offsets[0]) + 1 == offsets.size


def weighted_mean_offset(searches: Sequence[HeadingSearch]) -> float:
    """The thesis's fusion: the paths' offsets weighted by their searches' max - min similarity.

    0 when no search carries any weight (a blank frame).
    """
    offsets = np.array([s.offset for s in searches], dtype=np.float64)
    weights = np.maximum(np.array([s.weight for s in searches], dtype=np.float64), 0.0)
    if weights.sum() <= 0:
        return 0.0
    return float(np.sum(weights * offsets) / np.sum(weights))


class HeadingSearcher:
    """The window searches of a route's paths and their fusion, set up once per route.

    Two searches are made per frame. :meth:`keyframe_searches` is the thesis's (cosine
    similarity of the keyframes, eq. 3.1): it places the localization windows and gives the
    confidence. :meth:`heading_searches` is the configured heading search: the same with
    ``heading_similarity="cosine"``; with ``"normalized"`` the correlation of the normalised
    horizontal structure against the segments' heading templates (the keyframes for a route
    taught without them).

    Parameters
    ----------
    route : Route
    repeat : RepeatConfig
    """

    def __init__(self, route: Route, repeat: RepeatConfig) -> None:
        cfg = route.config
        self.route = route
        self.fusion = repeat.fusion
        self.similarity = repeat.heading_similarity
        self.windows: tuple[Window, ...] = path_windows(
            cfg.image.width, cfg.teach.window[0], cfg.teach.path_offsets, None
        )
        templates = all(p.heading_keyframes is not None for p in route.paths)
        #: Whether the heading search is the keyframe search itself (the thesis's heading).
        self.uses_keyframes = self.similarity == "cosine"
        self._columns = cfg.teach.heading_columns if templates else cfg.gist.grid[0]
        self._templates: list[FloatArray] = []
        if not self.uses_keyframes:
            f, rows = cfg.gist.n_filters, cfg.gist.grid[1]
            for p in route.paths:
                k = p.heading_keyframes if p.heading_keyframes is not None else p.keyframes
                self._templates.append(normalize_descriptors(k, f, self._columns, rows))

    def keyframe_searches(
        self, maps: GistMaps, segments: Sequence[int], paths: Sequence[int] | None = None
    ) -> list[HeadingSearch]:
        """The thesis's search of each path's keyframe ``segments[p]`` (or of ``paths`` only)."""
        chosen = list(range(len(self.windows))) if paths is None else list(paths)
        return search_headings(
            maps,
            [self.route.paths[p].keyframes[segments[p]] for p in chosen],
            [self.windows[p] for p in chosen],
        )

    def heading_searches(
        self, maps: GistMaps, segments: Sequence[int],
        keyframe_searches: Sequence[HeadingSearch],
    ) -> list[HeadingSearch]:
        """The configured heading search of every path against segment ``segments[p]``.

        ``keyframe_searches`` are this frame's keyframe searches of the same segments; with
        the thesis's heading they are the answer.
        """
        if self.uses_keyframes:
            return list(keyframe_searches)
        return search_headings(
            maps,
            [self._templates[p][i] for p, i in enumerate(segments)],
            list(self.windows),
            similarity="normalized",
            columns=self._columns,
            transformed=True,
        )

    def heading_search_pair(
        self, maps: GistMaps, segments: Sequence[int], nexts: Sequence[int],
        keyframe_searches: Sequence[HeadingSearch],
    ) -> tuple[list[HeadingSearch], list[HeadingSearch]]:
        """:meth:`heading_searches` against ``segments`` and against ``nexts``, in one batch.

        ``keyframe_searches`` are this frame's keyframe searches of ``segments``.
        """
        if self.uses_keyframes:
            return list(keyframe_searches), self.keyframe_searches(maps, nexts)
        n = len(self.windows)
        both = search_headings(
            maps,
            [self._templates[p][i] for p, i in enumerate(segments)]
            + [self._templates[p][i] for p, i in enumerate(nexts)],
            list(self.windows) * 2,
            similarity="normalized",
            columns=self._columns,
            transformed=True,
        )
        return both[:n], both[n:]

    def fuse(self, searches: Sequence[HeadingSearch]) -> float:
        """The paths' searches fused into one offset (working px), by ``repeat.fusion``."""
        if self.fusion == "combined":
            return combine_searches(searches).offset
        return weighted_mean_offset(searches)
