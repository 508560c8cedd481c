"""The SeqSLAM-style baseline: patch-normalised grey thumbnails compared by SAD.

Each frame becomes a grey image (the mean of its colour channels), shrunk with
``cv2.resize(..., INTER_AREA)`` to a 64 x 32 thumbnail, and patch-normalised: in every 8 x 8
patch the mean is subtracted and the result divided by the patch's standard deviation (a
constant patch becomes zeros). A query is compared with every reference thumbnail by the sum of
absolute differences (SAD); the answer is the reference frame of least SAD.

*Tracking* restricts the same rule to the reference frames ``prev - behind .. prev + ahead``
around the previous answer (default 2 and 10; the first query around frame 0), the baseline's
counterpart of gisthoming's local window.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float32]

THUMBNAIL_SIZE = (64, 32)  # (width, height)
PATCH = 8
TRACK_BEHIND, TRACK_AHEAD = 2, 10


def thumbnail(
    image: NDArray[np.generic], size: tuple[int, int] = THUMBNAIL_SIZE, patch: int = PATCH
) -> FloatArray:
    """Patch-normalised grey thumbnail of one frame.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)
    size : (width, height)
        Thumbnail size; both must be multiples of ``patch``.
    patch : int
        Side of the normalisation patches.

    Returns
    -------
    ndarray of float32, shape (height, width)
    """
    w, h = size
    if w % patch or h % patch or w < patch or h < patch:
        raise ValueError(f"thumbnail size {size} must be positive multiples of patch {patch}")
    grey = np.asarray(image, dtype=np.float32)
    if grey.ndim == 3:
        grey = grey.mean(axis=2, dtype=np.float32)
    if grey.ndim != 2 or grey.size == 0:
        raise ValueError(f"image must have shape (H, W) or (H, W, C), got {np.shape(image)}")
    small = np.asarray(cv2.resize(grey, (w, h), interpolation=cv2.INTER_AREA), dtype=np.float32)
    blocks = small.reshape(h // patch, patch, w // patch, patch)
    mean = blocks.mean(axis=(1, 3), keepdims=True)
    std = blocks.std(axis=(1, 3), keepdims=True)
    centred = blocks - mean
    norm = np.divide(centred, std, out=np.zeros_like(centred), where=std > 1e-6)
    out: FloatArray = norm.reshape(h, w).astype(np.float32)
    return out


def sad(query: FloatArray, references: FloatArray) -> NDArray[np.float64]:
    """Sum of absolute differences of one thumbnail to each reference thumbnail.

    Parameters
    ----------
    query : ndarray, shape (P,)
        A flattened thumbnail.
    references : ndarray, shape (R, P)

    Returns
    -------
    ndarray of float64, shape (R,)
    """
    out: NDArray[np.float64] = np.abs(references - query[None, :]).sum(axis=1, dtype=np.float64)
    return out


def best_match(distances: NDArray[np.float64], previous: int | None = None,
               behind: int = TRACK_BEHIND, ahead: int = TRACK_AHEAD) -> int:
    """Index of the least distance, globally or in a window around ``previous``.

    Parameters
    ----------
    distances : ndarray, shape (R,)
    previous : int or None
        None: global (arg min over all R). Else only ``previous - behind .. previous + ahead``
        (clipped) is searched.
    behind, ahead : int

    Returns
    -------
    int
        The reference index.
    """
    if previous is None:
        return int(np.argmin(distances))
    lo = max(0, previous - behind)
    hi = min(distances.size, previous + ahead + 1)
    return lo + int(np.argmin(distances[lo:hi]))
