"""The repeat dashboard of thesis Fig. 4.5, drawn with OpenCV.

Left: the current camera view. Right, top: one progress bar per path (segment reached of the
path's segments). Right, below: each path's heading-search curve, similarity against offset.
The thesis plots cosine *distance* (lowest = best); gisthoming plots similarity, so the best
offset is the highest point (marked with a dot).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.repeat import RepeatResult

PATH_COLOURS = ((230, 120, 40), (60, 60, 220), (60, 170, 60))  # BGR: blue, red, green
_FONT = cv2.FONT_HERSHEY_SIMPLEX
BAR_ROW = 26
BARS_TOP = 30


def _text(img: NDArray[np.uint8], text: str, xy: tuple[int, int], scale: float = 0.45,
          colour: tuple[int, int, int] = (0, 0, 0)) -> None:
    cv2.putText(img, text, xy, _FONT, scale, colour, 1, cv2.LINE_AA)


def curves_panel(result: RepeatResult, size: tuple[int, int]) -> NDArray[np.uint8]:
    """Each path's similarity curve over the searched offsets.

    Parameters
    ----------
    result : RepeatResult
    size : (width, height)

    Returns
    -------
    ndarray of uint8, shape (height, width, 3)
    """
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    _text(img, "heading search: similarity vs offset (px)", (8, 18))
    n = max(len(result.paths), 1)
    for p, path in enumerate(result.paths):
        s = path.search
        if s.similarity.size < 2:
            continue
        y0, y1 = 30 + p * (h - 30) // n, 30 + (p + 1) * (h - 30) // n - 8
        lo, hi = float(s.similarity.min()), float(s.similarity.max())
        xs = np.linspace(8, w - 8, s.similarity.size)
        ys = y1 - (s.similarity - lo) / max(hi - lo, 1e-9) * (y1 - y0 - 14)
        pts = np.stack([xs, ys], axis=1).astype(np.int32)
        colour = PATH_COLOURS[p % len(PATH_COLOURS)]
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        best = int(np.argmax(s.similarity))
        cv2.circle(img, (int(xs[best]), int(ys[best])), 4, (0, 0, 0), -1)
        _text(img, f"path {p}: {path.offset_px:+.1f} px, weight {path.weight:.3f}",
              (12, y0 + 12), 0.4)
    return img


def progress_panel(result: RepeatResult, segments: tuple[int, ...], width: int
                   ) -> NDArray[np.uint8]:
    """One progress bar per path, shape (BARS_TOP + BAR_ROW * n_paths + 4, width, 3)."""
    img = np.full((BARS_TOP + BAR_ROW * len(segments) + 4, width, 3), 255, np.uint8)
    _text(img, "progress along the route, per path", (8, 18))
    for p, (path, n) in enumerate(zip(result.paths, segments, strict=True)):
        y = BARS_TOP + p * BAR_ROW
        colour = PATH_COLOURS[p % len(PATH_COLOURS)]
        cv2.rectangle(img, (8, y), (width - 8, y + 18), (210, 210, 210), -1)
        cv2.rectangle(img, (8, y), (8 + int((width - 16) * path.progress), y + 18), colour, -1)
        _text(img, f"path {p}: segment {path.segment + 1}/{n}", (14, y + 14), 0.45,
              (255, 255, 255))
    return img


def dashboard(image: NDArray[np.uint8], result: RepeatResult, segments: tuple[int, ...],
              caption: str = "") -> NDArray[np.uint8]:
    """The full dashboard for one repeat step.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W, 3) or (H, W)
        The camera view given to the repeater.
    result : RepeatResult
        Its answer.
    segments : tuple of int
        Segments per path of the route.
    caption : str
        A line drawn over the camera view (e.g. frame number and command).

    Returns
    -------
    ndarray of uint8, shape (H, 2 * W, 3)
    """
    view = np.ascontiguousarray(
        cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image, dtype=np.uint8
    ).copy()
    h, w = view.shape[:2]
    if caption:
        cv2.rectangle(view, (0, 0), (w, 24), (0, 0, 0), -1)
        _text(view, caption, (6, 17), 0.5, (255, 255, 255))
    bars = progress_panel(result, segments, w)
    curves = curves_panel(result, (w, max(h - bars.shape[0], 60)))
    right = np.vstack([bars, curves])[:h]
    if right.shape[0] < h:
        right = np.vstack([right, np.full((h - right.shape[0], w, 3), 255, np.uint8)])
    return np.hstack([view, right])
