"""Heading correction by horizontal window search (thesis 3.2.1, eq. 3.1).

The gist window slides across the current working image; at each left edge its descriptor is
compared with the keyframe by cosine similarity. The offset of the best window from the
window's taught position is the heading error.

Convention: offsets are in working-image pixels, positive to the right. A positive offset means
the taught view now appears further right, so the robot must turn right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gisthoming.gist import GistMaps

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
    maps: GistMaps, keyframes: list[FloatArray], windows: list[Window]
) -> list[HeadingSearch]:
    """:func:`search_heading` for several (keyframe, window) pairs of equal window width."""
    if len({w.width for w in windows}) != 1:
        return [search_heading(maps, k, w) for k, w in zip(keyframes, windows, strict=True)]
    curves = maps.search_curves(
        np.stack(keyframes), [w.search_lefts for w in windows], windows[0].width
    )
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
    if 0 < best < sim.size - 1:
        a, b, c = (float(sim[best - 1]), peak, float(sim[best + 1]))
        den = a - 2.0 * b + c
        if den < 0.0:
            offset += 0.5 * (a - c) / den
    at_edge = best == 0 or best == sim.size - 1
    return HeadingSearch(offsets, sim, offset, peak, weight, at_edge)
