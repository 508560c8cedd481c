"""Scores of a closed-loop repeat against the taught path (ground truth; numpy only).

Convention: positions are metres in the world's x-y plane (z up); a trajectory is an array of
shape (n, 2) or (n, 3) whose first two columns are x, y (a third column, yaw, is ignored).
The *taught path* is the trajectory the robot actually drove while teaching; its last point is
the goal.

A trial succeeds when the robot ends within ``goal_tolerance_m`` of the goal and never strays
more than ``path_tolerance_m`` from the taught path (thesis 4.3 counts a trial as a success when
the robot completes the path; these two numbers make that measurable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

EARLY_FINISH_M = 0.3
"""A repeat that declares itself finished more than this many metres before the goal finished
early (:attr:`Summary.early_finishes`)."""


@dataclass(frozen=True)
class SuccessCriteria:
    """When a trial counts as a success.

    Attributes
    ----------
    goal_tolerance_m : float
        Largest final distance to the goal (default 0.5 m).
    path_tolerance_m : float
        Largest distance from the taught path at any time (default 1 m).
    """

    goal_tolerance_m: float = 0.5
    path_tolerance_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("goal_tolerance_m", "path_tolerance_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number of metres, got {value!r}")


def check_xy(points: ArrayLike, what: str) -> FloatArray:
    """Validate a trajectory and return its x, y columns.

    Parameters
    ----------
    points : array-like, shape (n, 2) or (n, 3)
    what : str
        Name used in error messages.

    Returns
    -------
    ndarray of float64, shape (n, 2)
    """
    a = np.asarray(points, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or a.shape[0] == 0:
        raise ValueError(f"{what} must have shape (n, 2) or (n, 3) with n >= 1, got {a.shape}")
    if not np.all(np.isfinite(a[:, :2])):
        raise ValueError(f"{what} contains non-finite coordinates")
    return np.ascontiguousarray(a[:, :2])


class Polyline:
    """A path through points, with arc length and point-to-path distance.

    Parameters
    ----------
    points : array-like, shape (n, 2) or (n, 3)
        The path's vertices in order; consecutive duplicates are dropped.
    """

    def __init__(self, points: ArrayLike) -> None:
        xy = check_xy(points, "path")
        keep = np.ones(len(xy), dtype=bool)
        keep[1:] = np.any(np.diff(xy, axis=0) != 0.0, axis=1)
        self.points: FloatArray = xy[keep]
        steps = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.arc: FloatArray = np.concatenate([[0.0], np.cumsum(steps)])

    @property
    def length(self) -> float:
        """Total length in metres."""
        return float(self.arc[-1])

    def project(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Closest point on the path of each query point.

        Parameters
        ----------
        points : array-like, shape (m, 2) or (m, 3)

        Returns
        -------
        distance : ndarray, shape (m,)
            Euclidean distance to the path (metres).
        along : ndarray, shape (m,)
            Arc length of the closest path point (metres from the start).
        """
        q = check_xy(points, "points")
        if len(self.points) == 1:
            return np.linalg.norm(q - self.points[0], axis=1), np.zeros(len(q))
        a = self.points[:-1]  # (s, 2)
        ab = np.diff(self.points, axis=0)  # (s, 2)
        denom = np.einsum("ij,ij->i", ab, ab)  # (s,)
        distance = np.empty(len(q))
        along = np.empty(len(q))
        for start in range(0, len(q), 256):  # bounded memory: (256, s) at a time
            block = q[start : start + 256]
            rel = block[:, None, :] - a[None, :, :]  # (b, s, 2)
            t = np.clip(np.einsum("bsk,sk->bs", rel, ab) / denom, 0.0, 1.0)
            d2 = np.sum((rel - t[..., None] * ab[None]) ** 2, axis=2)  # (b, s)
            best = np.argmin(d2, axis=1)
            rows = np.arange(len(block))
            distance[start : start + 256] = np.sqrt(d2[rows, best])
            along[start : start + 256] = self.arc[best] + t[rows, best] * np.sqrt(denom[best])
        return distance, along


@dataclass(frozen=True)
class TrialScore:
    """Scores of one repeat trial (see the module docstring for the success rule).

    Attributes
    ----------
    success : bool
    cross_track_mean_m, cross_track_max_m : float
        Mean and largest distance from the taught path over the repeat's poses.
    goal_error_m : float
        Final distance to the goal.
    progress_m : float
        Arc length along the taught path reached at the end (of ``path_length_m``).
    path_length_m : float
    segments_reached : int
        Median over paths of the last segment gisthoming localized (1-based count).
    segments : int
        Segments of the route (median over paths).
    frames : int
        Frames the repeat ran.
    reason : str
        ``"reached the goal"``, or why the trial failed.
    finish_along_m : float or None
        Arc length along the taught path at the first frame gisthoming declared the route
        finished (the robot loop's ``finished`` action), past the goal measured along the
        path's last leg; None if it never did.
    finish_short_m : float or None
        ``path_length_m - finish_along_m``: how far before the goal the repeat declared itself
        finished (negative: beyond the goal); None if it never did.
    """

    success: bool
    cross_track_mean_m: float
    cross_track_max_m: float
    goal_error_m: float
    progress_m: float
    path_length_m: float
    segments_reached: int
    segments: int
    frames: int
    reason: str
    finish_along_m: float | None = None
    finish_short_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (floats rounded to mm)."""
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in asdict(self).items()}


def score_trial(
    taught: ArrayLike,
    repeated: ArrayLike,
    *,
    criteria: SuccessCriteria | None = None,
    segments_reached: int = 0,
    segments: int = 0,
    stopped_because: str | None = None,
    finished_at: int | None = None,
) -> TrialScore:
    """Score a repeat trajectory against the taught one.

    Parameters
    ----------
    taught : array-like, shape (n, 2) or (n, 3)
        Poses of the teach run; the last one is the goal.
    repeated : array-like, shape (m, 2) or (m, 3)
        Poses of the repeat run, one per frame.
    criteria : SuccessCriteria, optional
    segments_reached, segments : int
        Passed through to the score.
    stopped_because : str, optional
        Why the run ended early (e.g. ``"timed out"``); such a run is not a success unless it
        still ends within the goal tolerance.
    finished_at : int, optional
        Index in ``repeated`` of the first frame at which gisthoming declared the route
        finished; scored as ``finish_along_m`` (that pose's arc length along the taught path,
        from its closest point, or beyond the goal along the last leg) and ``finish_short_m``.
        None: it never finished.

    Returns
    -------
    TrialScore
    """
    crit = criteria or SuccessCriteria()
    path = Polyline(taught)
    rep = check_xy(repeated, "repeat trajectory")
    distance, along = path.project(rep)
    if finished_at is not None and not 0 <= finished_at < len(rep):
        raise ValueError(f"finished_at {finished_at} is not a frame of the repeat "
                         f"(0 to {len(rep) - 1})")
    finish_along = None if finished_at is None else _along_beyond(path, rep[finished_at],
                                                                   float(along[finished_at]))
    goal = path.points[-1]
    goal_error = float(np.linalg.norm(rep[-1] - goal))
    worst = float(distance.max())
    if worst > crit.path_tolerance_m:
        k = int(np.argmax(distance > crit.path_tolerance_m))
        reason = (
            f"left the taught path by more than {crit.path_tolerance_m:g} m "
            f"at {along[k]:.1f} m of {path.length:.1f} m"
        )
    elif goal_error > crit.goal_tolerance_m:
        reason = f"stopped {goal_error:.2f} m from the goal" + (
            f" ({stopped_because})" if stopped_because else ""
        )
    else:
        reason = "reached the goal"
    return TrialScore(
        success=reason == "reached the goal",
        cross_track_mean_m=float(distance.mean()),
        cross_track_max_m=worst,
        goal_error_m=goal_error,
        progress_m=float(along.max()),
        path_length_m=path.length,
        segments_reached=int(segments_reached),
        segments=int(segments),
        frames=len(rep),
        reason=reason,
        finish_along_m=finish_along,
        finish_short_m=None if finish_along is None else path.length - finish_along,
    )


def _along_beyond(path: Polyline, point: FloatArray, along: float) -> float:
    """``along`` (``point``'s arc length on ``path``), extended past the goal along the last leg.

    A point whose closest path point is the goal gets ``length + `` its distance past the goal
    along the direction of the path's last leg, so a repeat declared finished beyond the goal
    scores a negative ``finish_short_m``.
    """
    if len(path.points) < 2 or along < path.length:
        return along
    leg = path.points[-1] - path.points[-2]
    past = float(np.dot(point - path.points[-1], leg) / np.linalg.norm(leg))
    return path.length + max(past, 0.0)


@dataclass(frozen=True)
class Summary:
    """Summary over trials.

    Attributes
    ----------
    trials : int
    successes : int
    success_rate : float
    cross_track_mean_m : float
        Mean over trials of each trial's mean cross-track error.
    cross_track_max_m : float
        Largest cross-track error of any trial.
    goal_error_m : float
        Median final goal error.
    finish_short_max_m : float or None
        Largest ``finish_short_m`` of the trials that declared themselves finished (None if
        none did).
    early_finishes : int
        Trials that declared themselves finished more than :data:`EARLY_FINISH_M` before the
        goal.
    """

    trials: int
    successes: int
    success_rate: float
    cross_track_mean_m: float
    cross_track_max_m: float
    goal_error_m: float
    finish_short_max_m: float | None = None
    early_finishes: int = 0


def summarize(scores: Sequence[TrialScore]) -> Summary:
    """Summarize trial scores (at least one)."""
    if not scores:
        raise ValueError("no trials to summarize")
    wins = sum(s.success for s in scores)
    short = [s.finish_short_m for s in scores if s.finish_short_m is not None]
    return Summary(
        trials=len(scores),
        successes=wins,
        success_rate=wins / len(scores),
        cross_track_mean_m=float(np.mean([s.cross_track_mean_m for s in scores])),
        cross_track_max_m=float(max(s.cross_track_max_m for s in scores)),
        goal_error_m=float(np.median([s.goal_error_m for s in scores])),
        finish_short_max_m=max(short) if short else None,
        early_finishes=sum(v > EARLY_FINISH_M for v in short),
    )
