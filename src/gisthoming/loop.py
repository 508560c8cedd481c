"""The robot loop: what the robot does with each repeat step.

One place decides what a repeating robot is sent, for the command line's ``repeat``, the demos,
the simulator and the ROS 2 node alike, so that what the simulator measures is what a robot
does. Per frame, :meth:`RobotLoop.step` runs the :class:`~gisthoming.repeat.Repeater` and
applies the safety policy (:class:`~gisthoming.config.SafetyConfig`):

=============  ===============================================================  ============
action         when                                                             sent
=============  ===============================================================  ============
``drive``      a fresh, usable frame, confidence >= ``min_confidence``          the command
``finished``   the Repeater says the route is finished (latched)                zero
``blank``      the frame carries no information (constant: black, covered)      zero
``lost``       confidence below ``safety.min_confidence``                       zero
``stale``      the frame is older than ``safety.frame_timeout_s`` (not used)    zero
``no_frame``   no fresh frame for ``frame_timeout_s`` (:meth:`RobotLoop.idle`)  zero
=============  ===============================================================  ============

The Repeater is told what was sent (:meth:`~gisthoming.repeat.Repeater.sent`), so its progress
belief moves by what the robot was told to do. A loop over *recorded* frames
(``replay=True``: a video, an image folder, a bag) moved as the recording did, whatever was
sent: the Repeater is then told the recording drove on at full speed, and a caller that knows
the recorded distance passes it as ``travelled``.

Observers (:class:`Observer`) get every :class:`LoopStep`: the JSON-lines log
(:class:`JsonLinesLog`), dashboards and videos, progress bars, a live viewer. Nothing here does
file or network I/O of its own.
"""

from __future__ import annotations

import enum
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import IO, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import SafetyConfig
from gisthoming.control import STOP, Command
from gisthoming.repeat import Repeater, RepeatResult

PACE_WARNING_FRAMES = 50
"""Consecutive frames with the pace belief at the limit of its range before a warning."""


class Action(enum.Enum):
    """What the robot does with one frame (see the module docstring's table)."""

    DRIVE = "drive"
    FINISHED = "finished"
    BLANK = "blank"
    LOST = "lost"
    STALE = "stale"
    NO_FRAME = "no_frame"

    @property
    def stops(self) -> bool:
        """Whether the robot is sent zero velocity."""
        return self is not Action.DRIVE


@dataclass(frozen=True)
class LoopStep:
    """One turn of the robot loop.

    Attributes
    ----------
    index : int
        0-based count of the loop's steps (frames, stale frames and idle stops).
    action : Action
    command : Command
        What the robot is sent: the Repeater's command for ``drive``, zero otherwise.
    result : RepeatResult or None
        The Repeater's answer (None for ``stale`` and ``no_frame``: it did not run).
    image : ndarray of uint8, shape (H, W) or (H, W, 3), or None
        The frame, for observers that show it.
    stamp : float or None
        The frame's capture time in seconds, where the source gives one.
    name : str
        The frame's name in its source (file name, ``frame N``).
    changed : bool
        The action differs from the previous step's (for logs of what happened).
    truth_pose : ndarray, shape (3,), or None
        Ground truth ``(x, y, yaw)`` where a simulator knows it, for observers only.
    """

    index: int
    action: Action
    command: Command
    result: RepeatResult | None
    image: NDArray[np.uint8] | None = None
    stamp: float | None = None
    name: str = ""
    changed: bool = False
    truth_pose: NDArray[np.float64] | None = None

    def to_dict(self, *, curves: bool = False) -> dict[str, Any]:
        """JSON-ready record: the Repeater's answer with the action and the command sent.

        ``timestamp`` appears only where the frame had a stamp; ``curves=True`` adds each
        path's similarity curve.
        """
        out: dict[str, Any] = {"step": self.index, "action": self.action.value}
        if self.name:
            out["name"] = self.name
        if self.stamp is not None:
            out["timestamp"] = self.stamp
        if self.result is not None:
            out.update(self.result.to_dict(curves=curves))
        out["linear_velocity"] = round(self.command.linear, 6)
        out["angular_velocity"] = round(self.command.angular, 6)
        return out


class RecordedFrame(Protocol):
    """A frame of a recording (:class:`~gisthoming.sources.Frame` is one)."""

    @property
    def image(self) -> NDArray[np.uint8]:
        """The frame, shape (H, W) or (H, W, 3)."""

    @property
    def timestamp(self) -> float | None:
        """Capture time in seconds."""

    @property
    def name(self) -> str:
        """Name in its source."""

    @property
    def forward_speed(self) -> float | None:
        """Recorded forward speed in m/s."""


class Observer(Protocol):
    """Gets every step of a :class:`RobotLoop` (logs, dashboards, progress bars, viewers)."""

    def on_step(self, step: LoopStep) -> None:
        """Called after every step, with what the robot was sent."""

    def close(self) -> None:
        """Called once when the loop is closed.

        An observer may also have ``attach(loop)``: the loop then calls it when it is made,
        so that the observer can look at the loop's Repeater (e.g. its progress belief).
        """


class JsonLinesLog:
    """An observer writing one JSON object per step (:meth:`LoopStep.to_dict`) to a handle."""

    def __init__(self, handle: IO[str], *, curves: bool = False) -> None:
        self.handle, self.curves = handle, curves

    def on_step(self, step: LoopStep) -> None:
        """Write the step's record."""
        self.handle.write(json.dumps(step.to_dict(curves=self.curves)) + "\n")

    def close(self) -> None:
        """Flush (the caller owns the handle)."""
        self.handle.flush()


@dataclass
class LoopSummary:
    """What a loop did so far.

    Attributes
    ----------
    steps : int
    frames : int
        Frames the Repeater processed.
    finished_at : int or None
        Repeater frame at which the route was first finished.
    actions : dict of str to int
        Steps per action.
    last : RepeatResult or None
        The Repeater's latest answer.
    warnings : list of str
    """

    steps: int = 0
    frames: int = 0
    finished_at: int | None = None
    actions: dict[str, int] = field(default_factory=lambda: {a.value: 0 for a in Action})
    last: RepeatResult | None = None
    warnings: list[str] = field(default_factory=list)


class RobotLoop:
    """Drives a robot along a route through a :class:`~gisthoming.repeat.Repeater`.

    Parameters
    ----------
    repeater : Repeater
    safety : SafetyConfig, optional
        Default: the Repeater's configuration's.
    observers : sequence of Observer
    replay : bool
        The frames are a recording that moved whatever the robot was sent (see the module
        docstring).
    warn : callable, optional
        Called once with the text of each warning (e.g. the pace belief stuck at the limit of
        its range); the warnings are also kept in :attr:`summary`.
    """

    def __init__(self, repeater: Repeater, safety: SafetyConfig | None = None, *,
                 observers: Sequence[Observer] = (), replay: bool = False,
                 warn: Callable[[str], None] | None = None) -> None:
        self.repeater = repeater
        self.safety = safety or repeater.config.safety
        self.safety.validate()
        self.observers = list(observers)
        self.replay = replay
        self.summary = LoopSummary()
        self._warn = warn
        self._last_action: Action | None = None
        self._pace_limit_frames = 0
        for observer in self.observers:
            attach = getattr(observer, "attach", None)
            if callable(attach):
                attach(self)

    # --- one step ---------------------------------------------------------------------------

    def step(self, image: NDArray[np.uint8], *, stamp: float | None = None,
             travelled: float | None = None, age_s: float | None = None, name: str = "",
             truth_pose: NDArray[np.float64] | None = None) -> LoopStep:
        """Process one frame and decide what the robot is sent.

        Parameters
        ----------
        image : ndarray of uint8, shape (H, W) or (H, W, 3)
        stamp : float, optional
            Capture time in seconds.
        travelled : float, optional
            Distance driven since the last frame, measured (see
            :meth:`~gisthoming.repeat.Repeater.step`).
        age_s : float, optional
            How old the frame is by the robot's clock; older than
            ``safety.frame_timeout_s``, it is dropped (``stale``).
        name : str
        truth_pose : ndarray, shape (3,), optional
            Ground truth for observers (simulator).

        Raises
        ------
        FrameError
            If the image is not an image (nothing is sent; the caller decides).
        """
        if age_s is not None and (dropped := self.stale(age_s)) is not None:
            return dropped
        result = self.repeater.step(image, stamp=stamp, travelled=travelled)
        self.summary.frames += 1
        self.summary.last = result
        if result.finished and self.summary.finished_at is None:
            self.summary.finished_at = result.frame
        if result.finished:
            action = Action.FINISHED
        elif result.blank:
            action = Action.BLANK
        elif result.confidence < self.safety.min_confidence:
            action = Action.LOST
        else:
            action = Action.DRIVE
        self._check_pace()
        return self._emit(action, result, image, stamp, name, truth_pose)

    def stale(self, age_s: float) -> LoopStep | None:
        """A frame ``age_s`` seconds old: past ``safety.frame_timeout_s`` it is dropped.

        Returns the ``stale`` step (zero velocity; the Repeater does not see the frame), or
        None when the frame is fresh enough to process.
        """
        if age_s <= self.safety.frame_timeout_s:
            return None
        return self._emit(Action.STALE, None, None, None, "", None)

    def idle(self, silent_s: float) -> LoopStep | None:
        """The watchdog: with no fresh frame for ``silent_s`` seconds, stop the robot.

        Returns the ``no_frame`` step (zero velocity) once ``silent_s`` exceeds
        ``safety.frame_timeout_s``, else None (nothing to do).
        """
        if silent_s <= self.safety.frame_timeout_s:
            return None
        return self._emit(Action.NO_FRAME, None, None, None, "", None)

    def _emit(self, action: Action, result: RepeatResult | None,
              image: NDArray[np.uint8] | None, stamp: float | None, name: str,
              truth_pose: NDArray[np.float64] | None) -> LoopStep:
        command = STOP if action.stops or result is None else result.command
        if self.replay:
            if self.repeater.estimates_pace:
                self.repeater.sent(self.repeater.config.control.forward_speed)
        else:
            self.repeater.sent(command.linear)
        step = LoopStep(self.summary.steps, action, command, result, image, stamp, name,
                        changed=action is not self._last_action, truth_pose=truth_pose)
        self._last_action = action
        self.summary.steps += 1
        self.summary.actions[action.value] += 1
        for observer in self.observers:
            observer.on_step(step)
        return step

    def _check_pace(self) -> None:
        """Warn once when the pace belief has sat at the end of its range for a while."""
        rep = self.repeater
        self._pace_limit_frames = self._pace_limit_frames + 1 if rep.pace_at_limit else 0
        if self._pace_limit_frames == PACE_WARNING_FRAMES:
            self._warning_pace()

    def _warning_pace(self) -> None:
        rep = self.repeater
        r = rep.config.repeat.pace_range
        pace = rep.pace if rep.pace is not None else float("nan")
        self.warning(
            f"the pace along the route is at the limit of repeat.pace_range ({r:g}; believed "
            f"{pace:.2f}x): the frames move at another pace than the route was taught; widen "
            "repeat.pace_range")

    def warning(self, text: str) -> None:
        """Record a warning (once per text) and pass it to ``warn``."""
        if text in self.summary.warnings:
            return
        self.summary.warnings.append(text)
        if self._warn is not None:
            self._warn(text)

    # --- a whole run ------------------------------------------------------------------------

    def run(self, frames: Iterable[RecordedFrame]) -> LoopSummary:
        """Step through ``frames`` (:class:`~gisthoming.sources.Frame` objects), then close.

        A recorded frame's ``forward_speed`` and the time to the next frame give the distance
        the recording drove, where the Repeater uses the distance driven
        (:attr:`~gisthoming.repeat.Repeater.uses_motion`).
        """
        previous: RecordedFrame | None = None
        try:
            for frame in frames:
                travelled = None
                if self.repeater.uses_motion:
                    travelled = recorded_distance(previous, frame)
                self.step(frame.image, stamp=frame.timestamp, travelled=travelled,
                          name=frame.name)
                previous = frame
        finally:
            self.close()
        return self.summary

    def close(self) -> None:
        """Finish: a last pace warning where the run ended at the limit, close observers."""
        if (self.repeater.pace_at_limit and self.summary.frames
                and 0 < self._pace_limit_frames < PACE_WARNING_FRAMES):
            self._warning_pace()
        observers, self.observers = self.observers, []
        for observer in observers:
            observer.close()


def recorded_distance(previous: RecordedFrame | None, frame: RecordedFrame) -> float:
    """Metres a recording drove from ``previous`` to ``frame`` (0 if unknown).

    Both are :class:`~gisthoming.sources.Frame` objects (``previous`` may be None); the
    speed of ``previous`` acts until ``frame``.
    """
    if previous is None or previous.forward_speed is None:
        return 0.0
    if previous.timestamp is None or frame.timestamp is None:
        return 0.0
    return abs(float(previous.forward_speed)) * max(0.0, frame.timestamp - previous.timestamp)
