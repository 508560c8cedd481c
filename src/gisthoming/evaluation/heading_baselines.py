"""Heading-offset baselines: ORB displacement histogram and NCC thumbnail sweep.

Both estimate the horizontal offset of a query image relative to a reference image of the same
place, in full-resolution pixels, with gisthoming's sign convention (README "Conventions"):
positive means content at column u of the reference appears near column u + offset in the query.

``orb-histogram`` (the vote Bearnav uses)
    ORB features of both grey images (``cv2.ORB_create(nfeatures=1000)``), brute-force
    Hamming matching (every reference feature's nearest query feature, no ratio test: under
    seasonal change a ratio test of 0.8 keeps too few true matches), matches whose vertical
    displacement exceeds 10 % of the image height dropped (the camera height does not change
    along a route), a histogram of the horizontal displacements ``x_query - x_reference`` of
    the matches with 10 px bins
    (at the image's own resolution), and the mean displacement of the matches in the modal bin
    as the estimate. Fewer than 5 matches: the estimate is 0.
``ncc-thumbnail`` (as QUT's teach-repeat does)
    Patch-normalised grey thumbnails (128 px wide, height keeping the aspect ratio rounded to a
    multiple of the 8 px patch; :func:`gisthoming.evaluation.baselines.thumbnail`), the query
    thumbnail shifted by every s in -64 .. 64 columns and its overlap with the reference
    compared by normalised cross-correlation; the best s (refined by a parabola through its
    neighbours) scaled back to full resolution.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.evaluation.baselines import thumbnail

ORB_FEATURES = 1000
ORB_MAX_DY_FRACTION = 0.1
ORB_BIN_PX = 10.0
ORB_MIN_MATCHES = 5
NCC_WIDTH = 128
NCC_PATCH = 8
NCC_MAX_SHIFT_FRACTION = 0.5

ORB_SETTINGS: dict[str, Any] = {
    "detector": f"cv2.ORB_create(nfeatures={ORB_FEATURES}) on the grey full-resolution image",
    "matching": "brute-force Hamming, nearest neighbour, no ratio test",
    "max_vertical_displacement": f"{ORB_MAX_DY_FRACTION} x image height",
    "bin_px": ORB_BIN_PX,
    "estimate": "mean horizontal displacement of the matches in the modal histogram bin",
    "min_matches": ORB_MIN_MATCHES,
    "fallback": "0 px with fewer matches",
}
NCC_SETTINGS: dict[str, Any] = {
    "thumbnail_width": NCC_WIDTH,
    "thumbnail_height": "width * H / W, rounded to a multiple of the patch",
    "patch": NCC_PATCH,
    "grey": "channel mean",
    "resize": "cv2.INTER_AREA",
    "shift_range": f"+-{NCC_MAX_SHIFT_FRACTION} of the thumbnail width",
    "score": "normalised cross-correlation of the overlapping columns",
    "estimate": "best shift (parabolic sub-column refinement) * W / thumbnail width",
}


def _grey_u8(image: NDArray[np.generic]) -> NDArray[np.uint8]:
    arr = np.asarray(image)
    if arr.ndim == 3:
        arr = arr.mean(axis=2)
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"image must have shape (H, W) or (H, W, C), got {np.shape(image)}")
    out: NDArray[np.uint8] = np.clip(arr, 0, 255).astype(np.uint8)
    return out


def orb_matches_dx(
    reference: NDArray[np.generic], query: NDArray[np.generic]
) -> NDArray[np.float64]:
    """Horizontal displacements ``x_query - x_reference`` of the vertically consistent matches.

    Parameters
    ----------
    reference, query : ndarray, shape (H, W) or (H, W, C)

    Returns
    -------
    ndarray of float64, shape (M,)
    """
    orb = cv2.ORB_create(nfeatures=ORB_FEATURES)  # type: ignore[attr-defined]
    kr, dr = orb.detectAndCompute(_grey_u8(reference), None)
    kq, dq = orb.detectAndCompute(_grey_u8(query), None)
    if dr is None or dq is None or len(kr) < 2 or len(kq) < 2:
        return np.zeros(0)
    max_dy = ORB_MAX_DY_FRACTION * np.asarray(reference).shape[0]
    dx: list[float] = []
    for m in cv2.BFMatcher(cv2.NORM_HAMMING).match(dr, dq):
        (xr, yr), (xq, yq) = kr[m.queryIdx].pt, kq[m.trainIdx].pt
        if abs(yq - yr) <= max_dy:
            dx.append(xq - xr)
    return np.asarray(dx, dtype=np.float64)


def orb_histogram_offset(reference: NDArray[np.generic], query: NDArray[np.generic]) -> float:
    """Offset of ``query`` relative to ``reference`` by the ORB displacement histogram.

    Parameters
    ----------
    reference, query : ndarray, shape (H, W) or (H, W, C)

    Returns
    -------
    float
        Pixels at the images' resolution (positive: content moved right); 0 with fewer than
        :data:`ORB_MIN_MATCHES` matches.
    """
    dx = orb_matches_dx(reference, query)
    if dx.size < ORB_MIN_MATCHES:
        return 0.0
    width = float(np.asarray(reference).shape[1])
    edges = np.arange(-width - ORB_BIN_PX / 2, width + ORB_BIN_PX, ORB_BIN_PX)
    counts, _ = np.histogram(dx, bins=edges)
    b = int(np.argmax(counts))
    inside = dx[(dx >= edges[b]) & (dx < edges[b + 1])]
    return float(inside.mean())


def _thumb(image: NDArray[np.generic]) -> NDArray[np.float32]:
    h, w = np.asarray(image).shape[:2]
    th = max(NCC_PATCH, round(NCC_WIDTH * h / w / NCC_PATCH) * NCC_PATCH)
    return thumbnail(image, (NCC_WIDTH, th), NCC_PATCH)


def _ncc(a: NDArray[np.float32], b: NDArray[np.float32]) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum()) / den if den > 1e-12 else -1.0


def ncc_curve(
    reference: NDArray[np.generic], query: NDArray[np.generic]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """NCC of the thumbnails' overlaps for every column shift.

    Parameters
    ----------
    reference, query : ndarray, shape (H, W) or (H, W, C)

    Returns
    -------
    shifts : ndarray of int64
        Thumbnail column shifts s (reference column u compared with query column u + s).
    scores : ndarray of float64
        NCC for each shift.
    """
    r, q = _thumb(reference), _thumb(query)
    if r.shape != q.shape:
        q = thumbnail(query, (r.shape[1], r.shape[0]), NCC_PATCH)
    width = r.shape[1]
    limit = int(NCC_MAX_SHIFT_FRACTION * width)
    shifts = np.arange(-limit, limit + 1, dtype=np.int64)
    scores = np.empty(shifts.size)
    for k, s in enumerate(shifts):
        if s >= 0:
            scores[k] = _ncc(r[:, : width - s], q[:, s:])
        else:
            scores[k] = _ncc(r[:, -s:], q[:, : width + s])
    return shifts, scores


def ncc_thumbnail_offset(reference: NDArray[np.generic], query: NDArray[np.generic]) -> float:
    """Offset of ``query`` relative to ``reference`` by the NCC thumbnail sweep.

    Parameters
    ----------
    reference, query : ndarray, shape (H, W) or (H, W, C)

    Returns
    -------
    float
        Pixels at the reference's resolution (positive: content moved right).
    """
    shifts, scores = ncc_curve(reference, query)
    k = int(np.argmax(scores))
    best = float(shifts[k])
    if 0 < k < scores.size - 1:
        y0, y1, y2 = scores[k - 1], scores[k], scores[k + 1]
        den = y0 - 2.0 * y1 + y2
        if den < 0:
            best += float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
    return float(best * np.asarray(reference).shape[1] / NCC_WIDTH)
