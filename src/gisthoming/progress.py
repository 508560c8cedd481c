"""Where along the taught route the robot is: a histogram filter over the taught frames.

The thesis localizes by a hard choice among the segments ``[i-1, i+4]`` around the current one
(Algorithm 2). Where the views of neighbouring segments are nearly alike (a change of light, a
long uniform stretch) that choice keeps the current segment too often, and the robot falls
behind its place on the route (it then stops late, or never). A robot knows roughly how far it
has driven since the last frame: it commanded the speed itself, and the frames carry
timestamps. :class:`ProgressFilter` keeps a belief over the taught frames, moves it by that
distance (with an uncertainty that grows with the distance), and weighs it by the views'
likelihood, so neither the views nor dead reckoning alone decide.

Positions are *taught distances*: the arc length the teach run had driven at each taught frame
(:func:`taught_distance`, from the recorded speeds and timestamps). Each frame k covers the
interval of distances closer to it than to its neighbours; the belief is the probability of each
frame. Pure numpy; no I/O.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

FloatArray = NDArray[np.float64]

#: Belief below this fraction of the total is not worth looking at (per tail).
TAIL_MASS = 5e-4


def taught_distance(
    timestamps: NDArray[np.floating], forward_speed: NDArray[np.floating]
) -> FloatArray | None:
    """Arc length driven at each taught frame, from the recorded speeds and timestamps.

    The speed of frame k - 1 acts until frame k. Parameters are shape (N,), seconds and m/s.

    Returns
    -------
    ndarray, shape (N,), or None
        Non-decreasing, 0 at the first frame. None when a timestamp or speed is unknown, the
        timestamps go backwards, or the route covers no distance.
    """
    t = np.asarray(timestamps, dtype=np.float64)
    v = np.asarray(forward_speed, dtype=np.float64)
    if t.ndim != 1 or t.shape != v.shape or t.size < 2:
        return None
    if not (np.isfinite(t).all() and np.isfinite(v).all()):
        return None
    dt = np.diff(t)
    if (dt < 0).any():
        return None
    s = np.concatenate([[0.0], np.cumsum(np.abs(v[:-1]) * dt)])
    return s if s[-1] > 0 else None


class ProgressFilter:
    """Belief over the taught frames, moved by the distance driven, weighed by the views.

    Parameters
    ----------
    distance : ndarray, shape (N,)
        Taught distance of each frame (:func:`taught_distance`), non-decreasing.
    noise : float
        Relative standard deviation of the distance actually driven against the distance
        predicted (wheel slip, a speed the base did not reach): each prediction spreads the
        belief by ``noise * |d| + floor`` (1 sigma).
    floor : float, optional
        Diffusion per prediction in metres, so the belief can move even while the robot
        believes itself stopped; default a quarter of the median taught frame spacing.
    start : (int, int)
        Taught frames ``[a, b)`` the belief starts spread evenly over.
    """

    def __init__(
        self,
        distance: NDArray[np.floating],
        noise: float,
        *,
        floor: float | None = None,
        start: tuple[int, int] = (0, 1),
    ) -> None:
        s = np.asarray(distance, dtype=np.float64)
        if s.ndim != 1 or s.size < 1 or not np.isfinite(s).all() or (np.diff(s) < 0).any():
            raise ValueError("distance must be a finite, non-decreasing 1-D array")
        if not (math.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise must be a finite number >= 0, got {noise}")
        self.distance = s
        self.noise = float(noise)
        step = np.diff(s)
        spacing = float(np.median(step[step > 0])) if (step > 0).any() else 1.0
        self.floor = spacing / 4 if floor is None else float(floor)
        # Frame k covers [edges[k], edges[k + 1]): the midpoints to its neighbours, the first
        # and last open towards the route's ends (a robot before the start or past the end is
        # at the first or last frame).
        mid = (s[1:] + s[:-1]) / 2
        self._edges = np.concatenate([[-np.inf], mid, [np.inf]])
        self.belief = np.zeros(s.size)
        self.reset(start)

    def __len__(self) -> int:
        return int(self.distance.size)

    def reset(self, start: tuple[int, int]) -> None:
        """Spread the belief evenly over taught frames ``[a, b)`` (clipped to the route)."""
        a = min(max(0, int(start[0])), len(self) - 1)
        b = min(max(a + 1, int(start[1])), len(self))
        self.belief[:] = 0.0
        self.belief[a:b] = 1.0 / (b - a)

    def predict(self, travelled: float) -> None:
        """Move the belief ``travelled`` metres along the route (negative: backwards)."""
        sigma = self.noise * abs(travelled) + self.floor
        lo, hi = self.support(tail=1e-9)
        src = np.arange(lo, hi)
        w = self.belief[src]
        centre = self.distance[src] + travelled
        # Destination frames that can receive mass: within 6 sigma of any source.
        a = int(np.searchsorted(self._edges, centre.min() - 6 * sigma, side="right")) - 1
        b = int(np.searchsorted(self._edges, centre.max() + 6 * sigma, side="left"))
        a, b = max(0, a), min(len(self), max(b, a + 1))
        edges = self._edges[a : b + 1]
        # Mass of source k landing in frame j: Phi((e_j+1 - c_k) / s) - Phi((e_j - c_k) / s).
        if sigma > 0:
            cdf = ndtr((edges[None, :] - centre[:, None]) / sigma)  # (K, J + 1)
        else:
            cdf = (edges[None, :] > centre[:, None]).astype(np.float64)
        moved = w @ np.diff(cdf, axis=1)
        self.belief[:] = 0.0
        self.belief[a:b] = moved
        self._normalize()

    def update(self, log_likelihood: NDArray[np.floating], first: int) -> None:
        """Weigh the belief by the views' likelihood of frames ``first .. first + n - 1``.

        Frames outside that range get the range's smallest log-likelihood (they were not
        looked at because the belief holds little there; they are not favoured).
        """
        ll = np.asarray(log_likelihood, dtype=np.float64)
        if ll.size == 0 or not np.isfinite(ll).any():
            return
        ll = np.where(np.isfinite(ll), ll, np.nanmin(np.where(np.isfinite(ll), ll, np.nan)))
        full = np.full(len(self), float(ll.min()))
        full[first : first + ll.size] = ll
        w = self.belief * np.exp(full - full.max())
        if w.sum() <= 0 or not np.isfinite(w.sum()):
            return  # evidence contradicts the belief completely: keep the prediction
        self.belief[:] = w
        self._normalize()

    def support(self, tail: float = TAIL_MASS) -> tuple[int, int]:
        """Frames ``[a, b)`` holding all but ``tail`` of the belief at either end."""
        c = np.cumsum(self.belief)
        total = float(c[-1])
        a = int(np.searchsorted(c, tail * total, side="right"))
        b = int(np.searchsorted(c, (1.0 - tail) * total, side="left")) + 1
        return min(a, len(self) - 1), min(max(b, a + 1), len(self))

    @property
    def median(self) -> int:
        """The frame at which the belief's cumulative mass reaches one half."""
        return min(int(np.searchsorted(np.cumsum(self.belief), 0.5, side="left")), len(self) - 1)

    @property
    def spread_m(self) -> float:
        """Standard deviation of the belief, in metres of taught distance."""
        mean = float(self.belief @ self.distance)
        return math.sqrt(max(0.0, float(self.belief @ (self.distance - mean) ** 2)))

    def _normalize(self) -> None:
        total = float(self.belief.sum())
        if total > 0 and math.isfinite(total):
            self.belief /= total
