"""Localization metrics: pure functions of answers and ground truth (no I/O).

Every method answers each query frame with one *reference frame index*. The ground truth of
query q is the inclusive range ``first[q] .. last[q]`` of reference frames showing the same
place. A segment-based method answers with the middle frame of its chosen segment (see
:func:`segment_middle_frames`), so a coarse segmentation cannot look better than its
resolution allows; its number of segments and median segment length are reported beside every
figure (:func:`segment_stats`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

IntArray = NDArray[np.int64]


def _as_int(values: ArrayLike, name: str) -> IntArray:
    out = np.asarray(values)
    if out.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {out.shape}")
    integral = np.issubdtype(out.dtype, np.integer)
    if out.size and not integral and not np.all(np.equal(np.mod(out, 1), 0)):
        raise ValueError(f"{name} must hold integer frame indices")
    return out.astype(np.int64)


def frame_errors(answers: ArrayLike, first: ArrayLike, last: ArrayLike) -> IntArray:
    """Distance (frames) from each answer to the nearest ground-truth frame; 0 inside.

    Parameters
    ----------
    answers, first, last : array-like of int, shape (Q,)
        Answered reference frame, first and last correct reference frame of each query.

    Returns
    -------
    ndarray of int64, shape (Q,)
        ``max(first - answer, 0, answer - last)``.
    """
    a, f, la = _as_int(answers, "answers"), _as_int(first, "first"), _as_int(last, "last")
    if not a.shape == f.shape == la.shape:
        raise ValueError(f"shapes differ: answers {a.shape}, first {f.shape}, last {la.shape}")
    if (f > la).any():
        raise ValueError("every ground-truth range needs first <= last")
    out: IntArray = np.maximum(np.maximum(f - a, a - la), 0)
    return out


def recall_at_1(answers: ArrayLike, first: ArrayLike, last: ArrayLike) -> float:
    """Fraction of queries whose answer lies in its ground-truth range (NaN for no query).

    Parameters
    ----------
    answers, first, last : array-like of int, shape (Q,)

    Returns
    -------
    float
        In [0, 1].
    """
    err = frame_errors(answers, first, last)
    return float(np.mean(err == 0)) if err.size else float("nan")


def median_frame_error(answers: ArrayLike, first: ArrayLike, last: ArrayLike) -> float:
    """Median of :func:`frame_errors` (NaN for no query).

    Parameters
    ----------
    answers, first, last : array-like of int, shape (Q,)

    Returns
    -------
    float
        Frames; 0 when at least half of the answers are correct.
    """
    err = frame_errors(answers, first, last)
    return float(np.median(err)) if err.size else float("nan")


def segment_middle_frames(start_frames: ArrayLike, frame_counts: ArrayLike) -> IntArray:
    """The middle frame of each segment: ``start + (count - 1) // 2``.

    Parameters
    ----------
    start_frames, frame_counts : array-like of int, shape (S,)
        First frame and number of frames of each segment (as in
        :class:`~gisthoming.route.PathModel`).

    Returns
    -------
    ndarray of int64, shape (S,)
    """
    s, c = _as_int(start_frames, "start_frames"), _as_int(frame_counts, "frame_counts")
    if s.shape != c.shape or (c < 1).any():
        raise ValueError("start_frames and frame_counts must match and counts be >= 1")
    out: IntArray = s + (c - 1) // 2
    return out


def lower_median(values: Sequence[int] | IntArray, axis: int = 0) -> IntArray:
    """Median that is always one of the values (the lower one of the middle two).

    Parameters
    ----------
    values : array-like of int, shape (P, ...) for ``axis=0``
        E.g. the answers of P paths for each query, shape (P, Q).
    axis : int

    Returns
    -------
    ndarray of int64
        ``values`` reduced along ``axis``, e.g. shape (Q,).
    """
    v = np.sort(np.asarray(values, dtype=np.int64), axis=axis)
    n = v.shape[axis]
    out: IntArray = np.take(v, (n - 1) // 2, axis=axis)
    return out


def segment_stats(frame_counts: Sequence[ArrayLike]) -> tuple[int, float]:
    """Number of segments and median segment length of a route's paths.

    Parameters
    ----------
    frame_counts : sequence of array-like of int, each shape (S_p,)
        Frames per segment of each path.

    Returns
    -------
    segments : int
        The median number of segments over paths (lower median).
    median_segment_frames : float
        The median segment length (frames) over all segments of all paths.
    """
    counts = [np.asarray(c, dtype=np.int64) for c in frame_counts]
    if not counts or any(c.size == 0 for c in counts):
        raise ValueError("need at least one path with at least one segment")
    n = int(lower_median([c.size for c in counts]))
    return n, float(np.median(np.concatenate(counts)))


def json_safe(value: Any) -> Any:
    """NaN -> None (JSON has no NaN), recursively through dictionaries."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def select_methods(requested: Sequence[str] | None, available: Sequence[str]) -> list[str]:
    """The methods to run, in the order of ``available``.

    ``requested`` holds names, each possibly a comma-separated list; None or empty means all
    of ``available``.

    Raises
    ------
    ValueError
        Naming an unknown method and listing the known ones.
    """
    if not requested:
        return list(available)
    names = {n.strip() for item in requested for n in str(item).split(",") if n.strip()}
    unknown = sorted(names - set(available))
    if unknown:
        raise ValueError(
            f"unknown method {', '.join(unknown)}; choose from {', '.join(available)}"
        )
    if not names:
        raise ValueError(f"no method named; choose from {', '.join(available)}")
    return [n for n in available if n in names]
