"""Localization along a path with eigensegments (thesis 3.2.2, Algorithm 2).

While repeating, only a local window of segments ``[i - behind, i + ahead]`` around the current
segment i is compared (thesis: [i-1, i+4]); :func:`localize_global` compares all of them (for
evaluation and for a robot that does not know where it starts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gisthoming.eigensegment import reconstruction_similarity
from gisthoming.route import PathModel

FloatArray = NDArray[np.float32]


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
    sims = reconstruction_similarity(descriptor, path.means[lo:hi], path.components[lo:hi])
    return Localization(lo + int(np.argmax(sims)), lo, sims)


def localize_global(descriptor: FloatArray, path: PathModel) -> Localization:
    """Best-reconstructing segment among all of the path's segments."""
    sims = reconstruction_similarity(descriptor, path.means, path.components)
    return Localization(int(np.argmax(sims)), 0, sims)


def keyframe_similarity(descriptor: FloatArray, path: PathModel) -> NDArray[np.float64]:
    """Cosine similarity of a descriptor to every keyframe (the comparison eigensegments replace).

    Returns shape (S,).
    """
    n = float(np.linalg.norm(descriptor))
    if n == 0.0:
        return np.zeros(path.n_segments)
    return (path.keyframes.astype(np.float64) @ descriptor.astype(np.float64)) / n

