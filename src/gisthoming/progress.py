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

Where the distance driven is not known, only that the robot keeps a roughly steady pace (a route
taught from a video or an image folder, one unit of distance per taught frame), the filter can
also estimate the pace: it then keeps the belief jointly over the taught frames and a set of
*rates* (how many units one repeat frame moves for each nominal unit), lets a small part of
the belief take a new rate at each step, and the views pick the rate as they pick the place.
This is sequence matching in the manner of SeqSLAM (Milford and Wyeth 2012), which searches
straight lines of several speeds through a difference matrix, done causally and recursively.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

FloatArray = NDArray[np.float64]

#: Belief below this fraction of the total is not worth looking at (per tail).
TAIL_MASS = 5e-4

#: Source frames moved together by :meth:`ProgressFilter.predict` (bounds its memory).
PREDICT_CHUNK = 512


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
    rates : sequence of float, optional
        Rate hypotheses, shape (R,): each moves the belief by ``rate * travelled``. Default
        ``(1.0,)``: the distance is known. With several, the belief is joint over rates and
        frames (:attr:`joint`) and starts even over the rates.
    rate_change : float, optional
        Fraction of the belief whose rate is drawn anew from the prior at each prediction (the
        pace changes now and then); 0..1.
    rate_prior : ndarray, shape (R,), optional
        Relative prior weight of each rate (default even); :meth:`reset` starts from it.
    """

    def __init__(
        self,
        distance: NDArray[np.floating],
        noise: float,
        *,
        floor: float | None = None,
        start: tuple[int, int] = (0, 1),
        rates: tuple[float, ...] | NDArray[np.floating] = (1.0,),
        rate_change: float = 0.0,
        rate_prior: NDArray[np.floating] | None = None,
    ) -> None:
        s = np.asarray(distance, dtype=np.float64)
        if s.ndim != 1 or s.size < 1 or not np.isfinite(s).all() or (np.diff(s) < 0).any():
            raise ValueError("distance must be a finite, non-decreasing 1-D array")
        if not (math.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise must be a finite number >= 0, got {noise}")
        r = np.asarray(rates, dtype=np.float64).ravel()
        if r.size < 1 or not np.isfinite(r).all() or (np.diff(r) <= 0).any():
            raise ValueError("rates must be finite and increasing")
        if not (math.isfinite(rate_change) and 0 <= rate_change <= 1):
            raise ValueError(f"rate_change must be in [0, 1], got {rate_change}")
        prior = np.ones(r.size) if rate_prior is None else np.asarray(rate_prior, np.float64)
        if prior.shape != r.shape or not np.isfinite(prior).all() or (prior < 0).any() or (
                prior.sum() <= 0):
            raise ValueError("rate_prior must be one finite weight >= 0 per rate, not all 0")
        self.distance = s
        self.noise = float(noise)
        self.rates = r
        self._rate_prior = prior / prior.sum()
        self.rate_change = float(rate_change)
        step = np.diff(s)
        spacing = float(np.median(step[step > 0])) if (step > 0).any() else 1.0
        self.floor = spacing / 4 if floor is None else float(floor)
        # Frame k covers [edges[k], edges[k + 1]): the midpoints to its neighbours, the first
        # and last open towards the route's ends (a robot before the start or past the end is
        # at the first or last frame).
        mid = (s[1:] + s[:-1]) / 2
        self._edges = np.concatenate([[-np.inf], mid, [np.inf]])
        # The joint belief over rates and frames, shape (R, N), summing to 1; exactly 0 outside
        # the frames [lo, hi) of ``_active``, so that a frame's work is bounded by the belief's
        # extent, not by the route's length (see :attr:`joint`).
        self._joint = np.zeros((r.size, s.size))
        self._active = (0, s.size)
        self.reset(start)

    def __len__(self) -> int:
        return int(self.distance.size)

    @property
    def joint(self) -> FloatArray:
        """Joint belief over rates and frames, shape (R, N), summing to 1 (writable)."""
        self._active = (0, len(self))  # the caller may write anywhere
        return self._joint

    def _part(self) -> tuple[int, FloatArray]:
        """The first frame of the active range and the belief over it (shape (hi - lo,))."""
        lo, hi = self._active
        return lo, np.asarray(self._joint[:, lo:hi].sum(axis=0), dtype=np.float64)

    def _cumulative(self) -> tuple[int, FloatArray]:
        """The first active frame and the cumulative belief over the active frames."""
        lo, part = self._part()
        return lo, np.cumsum(part)

    def mass(self, a: int, b: int) -> float:
        """The belief's mass over taught frames ``[a, b)``."""
        lo, hi = self._active
        a, b = max(a, lo), min(b, hi)
        return float(self._joint[:, a:b].sum()) if b > a else 0.0

    def reset(self, start: tuple[int, int]) -> None:
        """Spread the belief evenly over taught frames ``[a, b)`` (clipped to the route).

        The rates start from their prior.
        """
        a = min(max(0, int(start[0])), len(self) - 1)
        b = min(max(a + 1, int(start[1])), len(self))
        lo, hi = self._active
        self._joint[:, lo:hi] = 0.0
        self._joint[:, a:b] = self._rate_prior[:, None] / (b - a)
        self._active = (a, b)

    @property
    def belief(self) -> FloatArray:
        """Probability of each taught frame, shape (N,) (the joint summed over rates)."""
        out = np.zeros(len(self))
        lo, part = self._part()
        out[lo : lo + part.size] = part
        return out

    @property
    def rate_belief(self) -> FloatArray:
        """Probability of each rate, shape (R,)."""
        lo, hi = self._active
        return np.asarray(self._joint[:, lo:hi].sum(axis=1), dtype=np.float64)

    def set_state(self, other: ProgressFilter) -> None:
        """Take ``other``'s belief, a filter over the same frames.

        Over other rates, the belief over the frames is kept and the rates start from their
        prior.
        """
        if other._joint.shape[1] != self._joint.shape[1]:
            raise ValueError("set_state needs a filter over the same taught frames")
        if other._joint.shape == self._joint.shape and np.array_equal(other.rates, self.rates):
            self._joint[:] = other._joint
        else:
            self._joint[:] = np.outer(self._rate_prior, other.belief)
        self._active = other._active

    def predict(self, travelled: float) -> None:
        """Move the belief ``travelled`` metres along the route (negative: backwards).

        With several rates, a ``rate_change`` of the belief first takes a rate drawn from the
        prior, then rate r moves its part of the belief ``r * travelled``.
        """
        m = self.rate_change
        act_lo, act_hi = self._active
        if m > 0 and self.rates.size > 1:
            part = self._joint[:, act_lo:act_hi]
            part[:] = (1 - m) * part + m * np.outer(self._rate_prior, part.sum(axis=0))
        lo, hi = self.support(tail=1e-9)
        w = self._joint[:, lo:hi]  # (R, K)
        src = np.flatnonzero(w.any(axis=0))
        if src.size == 0:
            return
        w = w[:, src]
        d = self.rates * travelled  # (R,)
        sigma = self.noise * np.abs(d) + self.floor  # (R,)
        safe = np.where(sigma > 0, sigma, 1.0)[:, None, None]
        # Destination frames that can receive mass: within 6 sigma of a source. Sources are
        # taken PREDICT_CHUNK at a time, so that memory stays bounded however wide the belief
        # is (e.g. spread evenly over long segments).
        reach = 6 * float(sigma.max())
        # Every destination lies in [dest_lo, dest_hi): the sources' reach either way.
        low = float(self.distance[lo + src[0]] + d.min()) - reach
        high = float(self.distance[lo + src[-1]] + d.max()) + reach
        dest_lo = max(0, int(np.searchsorted(self._edges, low, side="right")) - 1)
        dest_hi = min(len(self), max(int(np.searchsorted(self._edges, high, side="left")),
                                     dest_lo + 1))
        moved = np.zeros((self.rates.size, dest_hi - dest_lo))
        for first in range(0, src.size, PREDICT_CHUNK):
            chunk = src[first : first + PREDICT_CHUNK]
            centre = self.distance[lo + chunk][None, :] + d[:, None]  # (R, K)
            a = int(np.searchsorted(self._edges, centre.min() - reach, side="right")) - 1
            b = int(np.searchsorted(self._edges, centre.max() + reach, side="left"))
            a, b = max(0, a), min(len(self), max(b, a + 1))
            edges = self._edges[a : b + 1]
            # Mass of source k landing in frame j: Phi((e_j+1 - c_k) / s) - Phi((e_j - c_k) / s).
            z = edges[None, None, :] - centre[:, :, None]  # (R, K, J + 1)
            cdf = np.where(sigma[:, None, None] > 0, ndtr(z / safe), (z > 0).astype(np.float64))
            moved[:, a - dest_lo : b - dest_lo] += np.einsum(
                "rk,rkj->rj", w[:, first : first + PREDICT_CHUNK], np.diff(cdf, axis=2))
        self._joint[:, act_lo:act_hi] = 0.0
        self._joint[:, dest_lo:dest_hi] = moved
        self._active = (dest_lo, dest_hi)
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
        lo, hi = self._active  # the belief is 0 elsewhere, whatever the weight
        full = np.full(hi - lo, float(ll.min()))
        a, b = max(first, lo), min(first + ll.size, hi)
        if b > a:
            full[a - lo : b - lo] = ll[a - first : b - first]
        w = self._joint[:, lo:hi] * np.exp(full - float(ll.max()))[None, :]
        if w.sum() <= 0 or not np.isfinite(w.sum()):
            return  # evidence contradicts the belief completely: keep the prediction
        self._joint[:, lo:hi] = w
        self._normalize()

    def support(self, tail: float = TAIL_MASS) -> tuple[int, int]:
        """Frames ``[a, b)`` holding all but ``tail`` of the belief at either end."""
        lo, c = self._cumulative()
        total = float(c[-1])
        a = lo + int(np.searchsorted(c, tail * total, side="right"))
        b = lo + int(np.searchsorted(c, (1.0 - tail) * total, side="left")) + 1
        return min(a, len(self) - 1), min(max(b, a + 1), len(self))

    @property
    def median(self) -> int:
        """The frame at which the belief's cumulative mass reaches one half."""
        lo, c = self._cumulative()
        return min(lo + int(np.searchsorted(c, 0.5, side="left")), len(self) - 1)

    def window_median(self, starts: NDArray[np.integer], span: int) -> int:
        """The median within the ``span`` consecutive bins that hold the most belief.

        A belief with several modes (from an unknown start, before the views have told the
        places apart) has its median between them, where it holds no mass; this answers
        from the most probable one instead. Where the belief's :meth:`support` fits in that
        window (a single compact mode, as while tracking) the answer is :attr:`median`.

        Parameters
        ----------
        starts : ndarray of int, shape (S,)
            First frame of each bin (e.g. the segments of a path), increasing, ``starts[0]``
            = 0; bin s covers frames ``starts[s] .. starts[s + 1] - 1``, the last one to the
            end.
        span : int
            Number of consecutive bins in a window (>= 1).

        Returns
        -------
        int
            A frame index in ``[0, len(self))``.
        """
        n = len(self)
        edges = np.append(np.clip(np.asarray(starts, dtype=np.int64), 0, n), n)
        first, part = self._cumulative()
        # c[e]: the mass of frames [0, e), from the active frames' cumulative sum.
        part = np.concatenate([[0.0], part])
        at = np.clip(edges - first, 0, part.size - 1)
        c_edges = part[at]
        k = max(1, min(int(span), edges.size - 1))
        mass = c_edges[k:] - c_edges[:-k]  # window of bins s .. s + k - 1
        s = int(np.argmax(mass))
        lo, hi = int(edges[s]), int(edges[s + k])
        a, b = self.support()
        if (lo <= a and b <= hi) or hi <= lo:
            return self.median
        c_lo, c_hi = float(c_edges[s]), float(c_edges[s + k])
        half = c_lo + 0.5 * (c_hi - c_lo)
        # The first e with c[e] >= half, minus one (as a search of the whole cumulative sum).
        e = first + int(np.searchsorted(part, half, side="left")) if half > 0 else 0
        return min(max(e - 1, lo), hi - 1)

    @property
    def spread_m(self) -> float:
        """Standard deviation of the belief, in metres of taught distance."""
        lo, part = self._part()
        s = self.distance[lo : lo + part.size]
        mean = float(part @ s)
        return math.sqrt(max(0.0, float(part @ (s - mean) ** 2)))

    @property
    def rate(self) -> float:
        """The belief's mean rate."""
        return float(self.rate_belief @ self.rates)

    def _normalize(self) -> None:
        lo, hi = self._active
        part = self._joint[:, lo:hi]
        total = float(part.sum())
        if total > 0 and math.isfinite(total):
            part /= total


#: Spacing of the pace hypotheses of :func:`pace_filter`, in log pace (about 4 %).
PACE_STEP = 0.04


def pace_filter(n_frames: int, noise: float, pace_range: float, change: float
                ) -> ProgressFilter:
    """A filter over ``n_frames`` taught frames one unit apart that also estimates the pace.

    For a route that recorded no motion: each repeat frame is expected to move about one taught
    frame (times what the caller knows of the timing), at an unknown pace between
    ``1 / pace_range`` and ``pace_range`` (evenly likely, log-spaced about 4 % apart, as
    SeqSLAM searches the speeds between about 0.8 and 1.25); at each frame a fraction
    ``change`` of the belief takes a new pace from that range.
    """
    if not (math.isfinite(pace_range) and pace_range >= 1):
        raise ValueError(f"pace_range must be >= 1, got {pace_range}")
    half = math.ceil(math.log(pace_range) / PACE_STEP)
    rates = np.geomspace(1 / pace_range, pace_range, 2 * half + 1) if half else np.ones(1)
    return ProgressFilter(np.arange(n_frames, dtype=np.float64), noise, rates=rates,
                          rate_change=change)
