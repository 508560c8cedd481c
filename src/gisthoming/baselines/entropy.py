"""Entropy (mutual-information) homing after Dame & Marchand, as the thesis compares with it.

A. Dame, E. Marchand, "A new information theoretic approach for appearance-based navigation
of non-holonomic vehicles", ICRA 2011; the thesis, chapters 2.2 and 4: a control law built
"directly from the maximization of the mutual information between a current image and the
current keyframe", key images at 3 per metre (5 in the tight course), 1.3 - 14 MB per route.

This is a **simplified control law**, not Dame's: Dame and Marchand servo on the gradient of the
mutual information with respect to the camera's motion (the interaction matrix of the MI). Here
the heading is the horizontal shift of the current view that maximizes the mutual information
with the key image, steered on by gisthoming's proportional controller at the constant repeat
speed: the same quantity (the rotation that best aligns the two images) found by search. The
other choices:

* **key images**: grey, half the camera's resolution (320 x 240 for a 640 x 480 camera, the
  resolution of Dame's experiments), one every :data:`SPACING_M` of odometry (3 per metre;
  :data:`TIGHT_SPACING_M`, 5 per metre, in the tight course, as the thesis had to), and the last
  frame; PNG-compressed in the route;
* **mutual information**: computed at :data:`MATCH_SIZE` (both images area-averaged and smoothed
  by a Gaussian of :data:`BLUR_SIGMA` px), on :data:`BINS` grey levels (Dame uses 8 with a
  B-spline Parzen window; hard bins need more), over the key image's central columns (all but
  :data:`MAX_SHIFT_FRACTION` of its width on either side) against the current view shifted by
  every column in +-that range: ``MI = sum p(a, b) log(p(a, b) / (p(a) p(b)))`` of the joint
  histogram; the best shift, refined by a parabola, is the heading offset and its MI the score;
* **localization**: the robot moves on to key image ``i + 1`` when its MI is higher
  (:mod:`gisthoming.baselines.sequence`).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.baselines.common import parabola_peak, resized
from gisthoming.baselines.sequence import ViewSequenceRoute, ViewSequenceTeacher

NAME = "entropy"

#: Metres of odometry between key images (3 per metre), and in the tight course (5 per metre).
SPACING_M = 1.0 / 3.0
TIGHT_SPACING_M = 1.0 / 5.0

#: Size of the mutual-information search (width, height).
MATCH_SIZE = (160, 120)

#: Grey levels of the joint histogram.
BINS = 16

#: Gaussian smoothing before the histogram, in pixels of the search size.
BLUR_SIGMA = 1.0

#: The shifts searched, as a fraction of the width either side (15 degrees of a 60-degree view).
MAX_SHIFT_FRACTION = 0.25

SETTINGS: dict[str, Any] = {
    "key_image": "grey, half the camera resolution",
    "match_size": list(MATCH_SIZE),
    "bins": BINS,
    "blur_sigma_px": BLUR_SIGMA,
    "max_shift_fraction": MAX_SHIFT_FRACTION,
    "control": "the shift maximizing MI, P controller (not Dame's MI-gradient control law)",
    "advance": "to key image i + 1 when its MI is higher",
}


def prepare(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """A grey camera frame at half its resolution (the stored key image)."""
    h, w = image.shape
    return resized(image, (max(1, w // 2), max(1, h // 2)))


def _levels(image: NDArray[np.uint8]) -> NDArray[np.int64]:
    small = resized(image, MATCH_SIZE).astype(np.float32)
    smooth = cv2.GaussianBlur(small, (0, 0), BLUR_SIGMA)
    out: NDArray[np.int64] = np.clip((smooth * (BINS / 256.0)).astype(np.int64), 0, BINS - 1)
    return out


def mi_curve(stored: NDArray[np.uint8], current: NDArray[np.uint8]
             ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Mutual information of the key image's central columns with the shifted current view.

    Parameters
    ----------
    stored, current : ndarray of uint8, shape (h, w)
        Prepared views (:func:`prepare`).

    Returns
    -------
    shifts : ndarray of int64, shape (S,)
        Column shifts at :data:`MATCH_SIZE` (key column u against current column u + s).
    mi : ndarray of float64, shape (S,)
        Mutual information in nats for each shift.
    """
    a, b = _levels(stored), _levels(current)
    w = a.shape[1]
    m = int(MAX_SHIFT_FRACTION * w)
    core = a[:, m:w - m]  # (h, w - 2m)
    windows = np.lib.stride_tricks.sliding_window_view(b, core.shape[1], axis=1)  # (h, S, wc)
    n_shift = windows.shape[1]
    joint = (core[:, None, :] * BINS + windows
             + (np.arange(n_shift, dtype=np.int64) * BINS * BINS)[None, :, None])
    counts = np.bincount(joint.ravel(), minlength=n_shift * BINS * BINS)
    p = counts.reshape(n_shift, BINS, BINS).astype(np.float64) / (core.size)
    pa = p.sum(axis=2, keepdims=True)
    pb = p.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log(p / (pa * pb)), 0.0)
    return np.arange(-m, -m + n_shift, dtype=np.int64), terms.sum(axis=(1, 2))


def mi_match(stored: NDArray[np.uint8], current: NDArray[np.uint8]) -> tuple[float, float]:
    """The shift maximizing the mutual information, in the stored view's pixels, and the MI."""
    shifts, mi = mi_curve(stored, current)
    k = int(np.argmax(mi))
    best = float(shifts[0]) + parabola_peak(mi, k)
    return best * stored.shape[1] / MATCH_SIZE[0], float(mi[k])


def teacher(spacing_m: float = SPACING_M) -> ViewSequenceTeacher:
    """A teacher of entropy-homing routes (key images every ``spacing_m``)."""
    return ViewSequenceTeacher(NAME, spacing_m, prepare, mi_match,
                               {**SETTINGS, "spacing_m": spacing_m})


def attach(route: ViewSequenceRoute) -> ViewSequenceRoute:
    """The route with this method's view preparation and matching (after loading)."""
    route.prepare, route.match = prepare, mi_match
    return route
