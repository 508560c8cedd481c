"""Matsumoto's View-Sequenced Route Representation (VSRR), as the thesis describes it.

Y. Matsumoto, M. Inaba, H. Inoue, "Visual navigation using view-sequenced route
representation", ICRA 1996; the thesis, chapter 2.2: "a sequence of front view images along a
route memorized in a training run"; "template matching, using the central rectangle portion of
one image as the template ... the horizontal displacement value of the template is acquired and
used as a steering correction signal"; localization "by matching between current view I_t and
the memorized view sequence using a correlation technique".

What this implementation chooses where the thesis leaves it open:

* **stored views**: grey, :data:`SIZE` pixels (the 1996 system matched low-resolution images
  on dedicated correlation hardware), one every :data:`SPACING_M` of odometry (the thesis's
  segment density, 3 per metre), and the last frame; PNG-compressed in the route;
* **template**: the central rectangle of the *memorized* view, half its width and half its
  height, searched in the current view over every horizontal position and +-:data:`ROWS_PX`
  rows, by zero-mean normalised cross-correlation (``cv2.matchTemplate`` with
  ``TM_CCOEFF_NORMED``); the best horizontal position, refined by a parabola, is the heading
  offset and its correlation the score;
* **localization**: views ``i`` and ``i + 1`` are matched each frame; the robot moves on to
  ``i + 1`` when it correlates better (:mod:`gisthoming.baselines.sequence`);
* **steering**: gisthoming's proportional controller on the offset (no feed-forward), at the
  constant repeat speed; the finish rule of :mod:`gisthoming.baselines.sequence`.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.baselines.common import parabola_peak, resized
from gisthoming.baselines.sequence import ViewSequenceRoute, ViewSequenceTeacher

NAME = "matsumoto"

#: Stored and compared view size (width, height).
SIZE = (160, 120)

#: Metres of odometry between stored views.
SPACING_M = 1.0 / 3.0

#: Rows the template may move up or down.
ROWS_PX = 6

SETTINGS: dict[str, Any] = {
    "view_size": list(SIZE),
    "spacing_m": SPACING_M,
    "template": "central rectangle of the memorized view, half its width and height",
    "search": f"every column, +-{ROWS_PX} rows",
    "score": "zero-mean normalised cross-correlation (cv2.TM_CCOEFF_NORMED)",
    "advance": "to view i + 1 when it correlates better than view i",
}


def prepare(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """A grey camera frame as a stored / compared view."""
    return resized(image, SIZE)


def template_match(stored: NDArray[np.uint8], current: NDArray[np.uint8]) -> tuple[float, float]:
    """The memorized view's central rectangle found in the current view.

    Parameters
    ----------
    stored, current : ndarray of uint8, shape (h, w)

    Returns
    -------
    (float, float)
        The horizontal offset of the template in the current view from its place in the stored
        view (pixels of these images; positive: the content moved right), and its correlation.
    """
    h, w = stored.shape
    th, tw = h // 2, w // 2
    top, left = (h - th) // 2, (w - tw) // 2
    template = stored[top:top + th, left:left + tw]
    lo, hi = max(0, top - ROWS_PX), min(h, top + th + ROWS_PX)
    result = cv2.matchTemplate(current[lo:hi], template, cv2.TM_CCOEFF_NORMED)
    result = np.nan_to_num(result, nan=-1.0)
    row = int(np.argmax(result.max(axis=1)))
    curve = result[row]
    k = int(np.argmax(curve))
    return parabola_peak(curve, k) - left, float(curve[k])


def teacher() -> ViewSequenceTeacher:
    """A teacher of VSRR routes."""
    return ViewSequenceTeacher(NAME, SPACING_M, prepare, template_match, dict(SETTINGS))


def attach(route: ViewSequenceRoute) -> ViewSequenceRoute:
    """The route with this method's view preparation and matching (after loading)."""
    route.prepare, route.match = prepare, template_match
    return route
