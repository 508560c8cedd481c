"""Heading-offset baselines: ORB histogram, NCC thumbnails, Matsumoto's template, MI.

Each estimates the horizontal offset of a query image relative to a reference image of the same
place, in full-resolution pixels, with gisthoming's sign convention (README "Conventions"):
positive means content at column u of the reference appears near column u + offset in the query.

``orb-histogram`` (the vote Bearnav uses)
    ORB features of both grey images, brute-force Hamming matching (every reference feature's
    nearest query feature, no ratio test: under seasonal change a ratio test of 0.8 keeps too
    few true matches), matches whose vertical displacement exceeds 10 % of the image height
    dropped (the camera height does not change along a route), a histogram of the horizontal
    displacements ``x_query - x_reference`` with 10 px bins (at the image's own resolution),
    and the mean displacement of the matches in the modal bin as the estimate
    (:mod:`gisthoming.baselines.bearnav`). Fewer than 5 matches: the estimate is 0.
``ncc-thumbnail`` (as QUT's teach-repeat does)
    Patch-normalised grey thumbnails (128 px wide, height keeping the aspect ratio rounded to a
    multiple of the 8 px patch; :func:`gisthoming.evaluation.baselines.thumbnail`), the query
    thumbnail shifted by every s in -64 .. 64 columns and its overlap with the reference
    compared by normalised cross-correlation; the best s (refined by a parabola through its
    neighbours) scaled back to full resolution.
``matsumoto-template`` (Matsumoto's VSRR)
    The central rectangle of the reference, at 160 x 120, found in the query by normalised
    cross-correlation (:func:`gisthoming.baselines.matsumoto.template_match`).
``mutual-information`` (entropy homing)
    The horizontal shift of the query maximizing its mutual information with the reference
    (:func:`gisthoming.baselines.entropy.mi_match`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.baselines import bearnav, entropy, matsumoto
from gisthoming.baselines.common import grey, parabola_peak
from gisthoming.evaluation.baselines import thumbnail

NCC_WIDTH = 128
NCC_PATCH = 8
NCC_MAX_SHIFT_FRACTION = 0.5

ORB_SETTINGS: dict[str, Any] = {
    k: v for k, v in bearnav.SETTINGS.items() if k not in ("spacing_m", "velocities")}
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


def orb_histogram_offset(reference: NDArray[np.generic], query: NDArray[np.generic]) -> float:
    """Offset of ``query`` relative to ``reference`` by the ORB displacement histogram.

    Parameters
    ----------
    reference, query : ndarray, shape (H, W) or (H, W, C)

    Returns
    -------
    float
        Pixels at the images' resolution (positive: content moved right); 0 with fewer than
        :data:`~gisthoming.baselines.bearnav.MIN_MATCHES` matches.
    """
    ref = np.asarray(reference)
    dx = bearnav.displacements(bearnav.features(ref), bearnav.features(query), ref.shape[0])
    offset = bearnav.histogram_offset(dx, ref.shape[1])
    return 0.0 if offset is None else offset


def matsumoto_offset(reference: NDArray[np.generic], query: NDArray[np.generic]) -> float:
    """Offset of ``query`` relative to ``reference`` by Matsumoto's central template (px)."""
    ref = matsumoto.prepare(grey(reference))
    offset, _ = matsumoto.template_match(ref, matsumoto.prepare(grey(query)))
    return float(offset * np.asarray(reference).shape[1] / ref.shape[1])


def mutual_information_offset(reference: NDArray[np.generic],
                              query: NDArray[np.generic]) -> float:
    """Offset of ``query`` relative to ``reference`` maximizing their mutual information (px)."""
    ref = entropy.prepare(grey(reference))
    qry = entropy.prepare(grey(query))
    if qry.shape != ref.shape:
        qry = np.asarray(cv2.resize(qry, (ref.shape[1], ref.shape[0]),
                                    interpolation=cv2.INTER_AREA), dtype=np.uint8)
    offset, _ = entropy.mi_match(ref, qry)
    return float(offset * np.asarray(reference).shape[1] / ref.shape[1])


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
    best = float(shifts[0]) + parabola_peak(scores, int(np.argmax(scores)))
    return float(best * np.asarray(reference).shape[1] / NCC_WIDTH)


MATSUMOTO_SETTINGS: dict[str, Any] = {
    k: v for k, v in matsumoto.SETTINGS.items() if k not in ("spacing_m", "advance")}
MI_SETTINGS: dict[str, Any] = {
    k: v for k, v in entropy.SETTINGS.items() if k not in ("control", "advance")}

#: The peers of ``evaluate heading``: name -> (offset function, its settings).
PEERS: dict[str, tuple[Callable[[NDArray[np.generic], NDArray[np.generic]], float],
                       dict[str, Any]]] = {
    "orb-histogram": (orb_histogram_offset, ORB_SETTINGS),
    "ncc-thumbnail": (ncc_thumbnail_offset, NCC_SETTINGS),
    "matsumoto-template": (matsumoto_offset, MATSUMOTO_SETTINGS),
    "mutual-information": (mutual_information_offset, MI_SETTINGS),
}
