"""Knowing when the robot is lost, and finding the route again (``relocalize`` settings).

The progress belief places the robot in a window of the route. Every frame a
:class:`Relocalizer` also searches the whole route for the recent views
(:class:`~gisthoming.relocalize.RouteIndex`, :class:`~gisthoming.relocalize.SequenceSearch`)
and compares the two. A :class:`LostMonitor` turns that evidence into a state:

================  ==========================================================  ===============
state             when                                                        the robot
================  ==========================================================  ===============
``tracking``      the best place on the whole route lies in the local window   drives
                  around the belief's place (or does not beat it by
                  ``relocalize.margin``)
``uncertain``     a place outside that window explains the recent             drives
                  views better than the belief's place and than the rest of
                  the route, by more than the margin each, for fewer than
                  ``relocalize.lost_frames`` frames in a row
``lost``          it did for ``lost_frames`` frames (or the repeat started     stops (or turns
                  anywhere, or a relocalization was asked for), and no place   on the spot at
                  on the route stands out by the margin yet                    ``search_turn``,
                                                                               or creeps on at
                                                                               ``search_speed``;
                                                                               started anywhere
                                                                               and not yet
                                                                               found, it creeps
                                                                               on at
                                                                               ``start_speed``)
``relocalizing``  a place stands out: the belief is seeded there and must     stops
                  agree with the search for ``relocalize.confirm_frames``
                  frames (while the robot moves, frames in which the place
                  still stands out); then ``tracking``
================  ==========================================================  ===============

The search's score is a weighted mean of the recent views' fit
(:meth:`~gisthoming.relocalize.RouteIndex.fit`: 1 where views fit a segment as well as the teach
run's views fit their own, 0 no better than a typical place on the route), so the margin means
the same on any route. A single blank, dark or occluded frame
cannot make the robot lost: the robot loop does not give the Repeater blank or unusable frames,
and a place must stand out from the whole route, not only from the belief's window, for
``lost_frames`` frames in a row: views that fit nowhere (noise, an obstacle in front of the
camera) fit some places a little better than others, but rarely one place clearly.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import RelocalizeConfig
from gisthoming.gistmaps import GistMaps
from gisthoming.heading import Window
from gisthoming.relocalize import RouteIndex, SearchAnswer, SequenceSearch
from gisthoming.route import Route

#: The fit (see :meth:`~gisthoming.relocalize.RouteIndex.fit`) the search's best place must
#: have for a lost robot to creep on (``relocalize.search_speed``): the views look like the
#: route there, clearly better than a typical place on it, even if they look as much like
#: another place.
CREEP_FIT = 0.3

#: The fit below which a creeping robot stops: once on its way it drives through views that
#: fit a little less than those it set off on, and stops where they fit almost no place (a
#: robot that stops sees the same view for ever).
CREEP_KEEP_FIT = 0.2

#: Horizontal shifts of the paths' windows at which the views are scored, as fractions of a
#: window's width (the robot's heading is not known when it is lost).
SHIFT_FRACTIONS = (-0.5, -0.375, -0.25, -0.125, 0.0, 0.125, 0.25, 0.375, 0.5)


class State(enum.Enum):
    """Where the robot stands with its localization (see the module docstring's table)."""

    TRACKING = "tracking"
    UNCERTAIN = "uncertain"
    LOST = "lost"
    RELOCALIZING = "relocalizing"

    @property
    def stops(self) -> bool:
        """Whether the robot is held (lost or relocalizing)."""
        return self in (State.LOST, State.RELOCALIZING)


@dataclass(frozen=True)
class Decision:
    """What the monitor decided after a frame.

    Attributes
    ----------
    state : State
    reason : str
        The evidence for the state, in words.
    changed : bool
        The state differs from the previous frame's.
    """

    state: State
    reason: str
    changed: bool = False


class LostMonitor:
    """The state machine of the module docstring, on per-frame evidence.

    Parameters
    ----------
    config : RelocalizeConfig
        ``lost_frames``, ``confirm_frames``, ``margin``.
    """

    def __init__(self, config: RelocalizeConfig) -> None:
        self.config = config
        self.state = State.TRACKING
        self.count = 0
        self.reason = ""

    def reset(self, lost: bool = False, reason: str = "") -> None:
        """Start tracking, or lost (``reason``: why, e.g. the robot may be anywhere)."""
        self.state = State.LOST if lost else State.TRACKING
        self.count = 0
        self.reason = reason

    def update(self, answer: SearchAnswer, window: tuple[int, int], at_place: float,
               moved: bool = True) -> Decision:
        """One frame's evidence.

        Parameters
        ----------
        answer : SearchAnswer
            The whole-route search's best place (centre-path segment), score and margin.
        window : (int, int)
            The segments ``[lo, hi)`` of the local window around the belief's place.
        at_place : float
            The search's best score at the belief's place (its segment and the two beside).
        moved : bool
            The robot moved since the last frame. While relocalizing, a frame of a moving
            robot confirms the place only if the place still stands out; a standing robot sees
            the same view again, which cannot stand out more than it did.
        """
        cfg = self.config
        before = self.state
        inside = window[0] <= answer.segment < window[1]
        lead = answer.score - at_place
        if before in (State.TRACKING, State.UNCERTAIN):
            if not inside and lead > cfg.margin and answer.margin > cfg.margin:
                self.count += 1
                self.state = State.UNCERTAIN
                self.reason = (f"segment {answer.segment} fits the recent views better than "
                               f"the belief's place by {lead:.2f} "
                               f"(frame {self.count} of {cfg.lost_frames})")
                if self.count >= cfg.lost_frames:
                    self.state, self.count = State.LOST, 0
                    self.reason = (f"lost: segment {answer.segment} fitted the views better "
                                   f"than the belief's place by more than {cfg.margin:g} for "
                                   f"{cfg.lost_frames} frames")
            else:
                self.state, self.count, self.reason = State.TRACKING, 0, ""
        elif before is State.RELOCALIZING:
            if inside and moved and answer.margin < cfg.margin:
                self.reason = (f"relocalizing at segment {answer.segment}: waiting for views "
                               f"that tell it apart (margin {answer.margin:.2f} < "
                               f"{cfg.margin:g})")
            elif inside:
                self.count += 1
                self.reason = (f"relocalizing at segment {answer.segment}: the belief agrees "
                               f"(frame {self.count} of {cfg.confirm_frames})")
                if self.count >= cfg.confirm_frames:
                    self.state, self.count = State.TRACKING, 0
                    self.reason = f"relocalized at segment {answer.segment}"
            else:
                self.state, self.count = State.LOST, 0
                self.reason = (f"lost: the belief did not confirm the place, the search moved "
                               f"to segment {answer.segment}")
        elif answer.margin >= cfg.margin:
            # Lost, and the belief was seeded at the search's best place for this frame.
            self.state, self.count = State.RELOCALIZING, 0
            self.reason = (f"relocalizing at segment {answer.segment}: it stands out by "
                           f"{answer.margin:.2f}")
        else:
            self.reason = (f"lost: no place on the route stands out (best segment "
                           f"{answer.segment}, margin {answer.margin:.2f} < {cfg.margin:g})")
        return Decision(self.state, self.reason, self.state is not before)


class Relocalizer:
    """The whole-route search and the monitor, for a Repeater.

    Parameters
    ----------
    route : Route
    windows : sequence of Window
        The paths' gist windows.
    config : RelocalizeConfig
    distance : ndarray, shape (N,)
        Each taught frame's place in the units the belief moves in (taught metres, or taught
        frames for the pace belief: :attr:`~gisthoming.progress.ProgressFilter.distance`).
    reach : int
        Segments either side of a place that the belief's local window covers (the search's
        margin is against the places further away: the belief sorts out the nearer ones).
    """

    def __init__(self, route: Route, windows: Sequence[Window], config: RelocalizeConfig,
                 distance: NDArray[np.floating], reach: int = 4) -> None:
        self.config = config
        self.index = RouteIndex.of_route(route, config.index_dims)
        d = np.asarray(distance, dtype=np.float64)
        step = np.diff(d)
        spacing = float(np.median(step[step > 0])) if (step > 0).any() else 1.0
        edges = np.append(d[self.index.starts], d[-1] + spacing)
        self.search = SequenceSearch(np.diff(edges), config.memory_frames, exclude=reach)
        self.monitor = LostMonitor(config)
        self.windows = tuple(windows)
        self._lefts = [shifted_lefts(w) for w in self.windows]
        # Windows of one width: every path's views in one gather (np.split gives them back).
        self._all_lefts = (np.concatenate(self._lefts)
                           if len({w.width for w in self.windows}) == 1 else None)
        #: The search's answer after the last frame (None before the first).
        self.answer: SearchAnswer | None = None
        self._moved = True
        #: Started anywhere on the route and not yet tracking since (``start_speed`` applies).
        self.unplaced = False
        #: Creeping on at the last frame (it goes on down to :data:`CREEP_KEEP_FIT`).
        self._creeping = False

    @property
    def state(self) -> State:
        """The monitor's state."""
        return self.monitor.state

    def reset(self, lost: bool = False, reason: str = "", anywhere: bool = False) -> None:
        """Forget the views; start tracking, or lost.

        ``anywhere``: started anywhere on the route (lost, and :attr:`unplaced` until tracking).
        """
        self.search.reset()
        self.monitor.reset(lost or anywhere, reason)
        self.answer = None
        self.unplaced = anywhere
        self._creeping = False

    def force(self, reason: str = "lost: a relocalization was asked for") -> None:
        """Search the whole route now: lost until a place stands out (the views are kept)."""
        self.monitor.reset(True, reason)
        self._creeping = False

    def observe(self, maps: GistMaps, travelled: float) -> SearchAnswer:
        """Score a frame's views against the whole route and update the sequence search.

        ``travelled``: the distance driven since the last frame, in the belief's units.
        """
        if self._all_lefts is not None:
            views = np.split(maps.descriptors(self._all_lefts, self.windows[0].width),
                             len(self.windows))
        else:
            views = [maps.descriptors(lefts, w.width)
                     for lefts, w in zip(self._lefts, self.windows, strict=True)]
        self.answer = self.search.update(self.index.fit(views), travelled)
        self._moved = travelled > 0
        return self.answer

    @property
    def lost_speed(self) -> float:
        """The speed (m/s) at which a lost robot creeps on where its views fit the route.

        ``search_speed``, or at least ``start_speed`` while :attr:`unplaced` (0: it stands).
        """
        speed = self.config.search_speed
        return max(speed, self.config.start_speed) if self.unplaced else speed

    def creep_speed(self) -> float:
        """The forward speed (m/s) of a lost robot now.

        :attr:`lost_speed` (0 unless ``search_speed`` is set, or the robot was started anywhere
        and has not been tracking since: ``start_speed``) where the search's best place fits
        the views by at least :data:`CREEP_FIT` (a robot already creeping: at least
        :data:`CREEP_KEEP_FIT`), else 0.

        Views that alias between places of the route fit each of them well, so they steer a
        robot along the route wherever on it it is; driving on shows it new views, one of
        which may tell the places apart, where a robot standing still sees the same view
        for ever. Views that fit nowhere (an obstacle, a place off the route) stop it.
        """
        speed = self.lost_speed
        if speed <= 0 or self.state is not State.LOST or self.answer is None:
            self._creeping = False
            return 0.0
        self._creeping = self.answer.score >= (CREEP_KEEP_FIT if self._creeping else CREEP_FIT)
        return speed if self._creeping else 0.0

    def decide(self, place: int, window: tuple[int, int]) -> Decision:
        """The monitor's decision.

        ``place``: the centre-path segment the belief places the robot in; ``window``: the
        segments ``[lo, hi)`` of the local window around it.
        """
        assert self.answer is not None, "observe a frame first"
        decision = self.monitor.update(self.answer, window,
                                       self.search.best_in(place - 1, place + 2), self._moved)
        if decision.state is State.TRACKING:
            self.unplaced = False
        if decision.state is not State.LOST:
            self._creeping = False
        return decision


def shifted_lefts(window: Window) -> NDArray[np.int64]:
    """The left edges at which a window's views are scored (:data:`SHIFT_FRACTIONS`).

    Shifts beyond the window's search range are clipped to it (every path scores as many
    views, in the same order of shifts).
    """
    lo, hi = int(window.search_lefts[0]), int(window.search_lefts[-1])
    lefts = [min(hi, max(lo, window.left + round(f * window.width))) for f in SHIFT_FRACTIONS]
    return np.asarray(lefts, dtype=np.int64)
