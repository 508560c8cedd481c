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
``unusable``   the frame is far below the taught size (under                    zero
               ``safety.min_frame_fraction`` of its width or height) or has
               too little structure to search (:func:`structure` below
               ``safety.min_structure``); the Repeater does not use it
``blank``      the frame carries no information (constant: black, covered)      zero
``lost``       confidence below ``safety.min_confidence``, or the Repeater's        zero (or the
               localization state is ``lost`` (:mod:`gisthoming.lost`: the views  search turn,
               say the robot is not where its belief is, and no place on the     or creep)
               route stands out yet)
``relocal-     the Repeater found a place on the route and confirms it           zero
izing``        (``relocalizing``)
``stale``      the frame is older than ``safety.frame_timeout_s``, or stamped   zero
               further in the future than that (not used)
``no_frame``   no fresh frame for ``frame_timeout_s`` (:meth:`RobotLoop.idle`)  zero
=============  ===============================================================  ============

An ``unusable`` frame leaves the Repeater as it was (:meth:`~gisthoming.repeat.Repeater.hold`:
its place, belief and frame count do not move, as they would not for a frame that never came);
the step carries the Repeater's answer for where it is, with zero confidence, and the reason.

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
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import IO, Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.config import ImageConfig, SafetyConfig
from gisthoming.control import STOP, Command
from gisthoming.preprocess import Crop, check_frame, working_image
from gisthoming.repeat import Repeater, RepeatResult
from gisthoming.threads import single_threaded

PACE_WARNING_FRAMES = 50
"""Consecutive frames with the pace belief at the limit of its range before a warning."""

STRUCTURE_SIGMA_PX = 4.0
"""The scale of :func:`structure`: a Gaussian blur of this sigma in working-image pixels."""


def structure(working: NDArray[np.float32]) -> float:
    """How much fine structure a working image has for the gist to search (0..~1).

    The standard deviation of the image minus its Gaussian blur (sigma
    :data:`STRUCTURE_SIGMA_PX` working pixels) over the standard deviation of the image,
    computed at half the working resolution. It does not depend on brightness or contrast:
    0 for a constant image, about 0.01-0.02 for a frame of 8x8 pixels or fewer scaled up
    to the working size (at most 0.035 for any 8-pixel-wide pattern found), 0.1-0.7 for
    camera frames, about 1 for white noise at full size. ``docs/method.md`` gives the
    measured numbers behind ``safety.min_structure``.

    Parameters
    ----------
    working : ndarray of float32, shape (H, W)
        A working image (:func:`~gisthoming.preprocess.working_image`).
    """
    h, w = working.shape
    small = cv2.resize(working, (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA)
    lo, hi = float(small.min()), float(small.max())
    if not hi - lo > 1e-6 * max(1.0, abs(hi), abs(lo)):
        return 0.0
    detail = small - cv2.GaussianBlur(small, (0, 0), STRUCTURE_SIGMA_PX / 2)
    # A floor on the contrast (0.1 % of the grey level): float rounding in a flat image is
    # no structure.
    # cv2.meanStdDev: the population standard deviation as np.std, in a fifth of the time.
    contrast = max(float(cv2.meanStdDev(small)[1][0, 0]), 1e-3 * max(1.0, abs(hi), abs(lo)))
    return float(cv2.meanStdDev(detail)[1][0, 0]) / contrast


@dataclass(frozen=True)
class FrameCheck:
    """What the robot loop found about a frame before the Repeater sees it.

    Attributes
    ----------
    reason : str
        Why the frame is unusable; ``""`` when it is usable.
    working : ndarray of float32 or None
        The working image (None when the frame was refused by its size).
    crop : Crop or None
    structure : float or None
        :func:`structure` of the working image.
    """

    reason: str
    working: NDArray[np.float32] | None = None
    crop: Crop | None = None
    structure: float | None = None

    @property
    def usable(self) -> bool:
        """The Repeater may use the frame."""
        return not self.reason


def check_frame_use(image: NDArray[np.generic], input_size: tuple[int, int],
                    safety: SafetyConfig, image_config: ImageConfig) -> FrameCheck:
    """Whether a frame is usable for a route taught at ``input_size`` (width, height).

    Unusable: narrower or lower than ``safety.min_frame_fraction`` of the taught frame (or
    under 2 pixels), or, where it is not constant (constant frames are the Repeater's
    ``blank``), with a :func:`structure` below ``safety.min_structure``.

    Raises
    ------
    FrameError
        If the array is not an image (not 2-D or 3-D with 1, 3 or 4 channels, not numeric).
    """
    if isinstance(image, np.ndarray) and image.ndim in (2, 3):
        h, w = image.shape[:2]
        tw, th = input_size
        share = safety.min_frame_fraction
        if w < max(2.0, share * tw) or h < max(2.0, share * th):
            return FrameCheck(f"frame of {w}x{h} pixels is far below the taught {tw}x{th} "
                              f"(safety.min_frame_fraction {share:g})")
    working, crop = working_image(check_frame(image), image_config)
    found = structure(working)
    lo, hi = float(working.min()), float(working.max())
    constant = not hi - lo > 1e-6 * max(1.0, abs(hi))  # as the gist's blank test
    if not constant and found < safety.min_structure:
        return FrameCheck(f"too little structure to search ({found:.3f} < "
                          f"safety.min_structure {safety.min_structure:g})", working, crop, found)
    return FrameCheck("", working, crop, found)


class Action(enum.Enum):
    """What the robot does with one frame (see the module docstring's table)."""

    DRIVE = "drive"
    FINISHED = "finished"
    UNUSABLE = "unusable"
    BLANK = "blank"
    LOST = "lost"
    RELOCALIZING = "relocalizing"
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
        The Repeater's answer (None for ``stale`` and ``no_frame``: it did not run; for
        ``unusable``, where the Repeater is, :meth:`~gisthoming.repeat.Repeater.hold`).
    image : ndarray of uint8, shape (H, W) or (H, W, 3), or None
        The frame, for observers that show it (None for ``unusable``, ``stale`` and
        ``no_frame`` steps).
    stamp : float or None
        The frame's capture time in seconds, where the source gives one.
    name : str
        The frame's name in its source (file name, ``frame N``).
    changed : bool
        The action differs from the previous step's (for logs of what happened).
    truth_pose : ndarray, shape (3,), or None
        Ground truth ``(x, y, yaw)`` where a simulator knows it, for observers only.
    reason : str
        Why the robot stops, for ``unusable``, ``stale``, ``lost`` (by the localization state)
        and ``relocalizing`` steps (``""`` otherwise).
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
    reason: str = ""

    def to_dict(self, *, curves: bool = False) -> dict[str, Any]:
        """JSON-ready record: the Repeater's answer with the action and the command sent.

        ``timestamp`` appears only where the frame had a stamp, ``reason`` only where the
        step has one; ``curves=True`` adds each path's similarity curve.
        """
        out: dict[str, Any] = {"step": self.index, "action": self.action.value}
        if self.name:
            out["name"] = self.name
        if self.stamp is not None:
            out["timestamp"] = self.stamp
        if self.reason:
            out["reason"] = self.reason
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
        Frames the Repeater processed (not ``stale``, ``no_frame`` or ``unusable`` ones).
    finished_at : int or None
        Repeater frame at which the route was first finished.
    actions : dict of str to int
        Steps per action.
    last : RepeatResult or None
        The Repeater's latest answer (for an ``unusable`` frame: where it is).
    warnings : list of str
    observer_s : float
        Seconds spent in the observers (dashboards, videos, viewers), not in the Repeater.
    """

    steps: int = 0
    frames: int = 0
    finished_at: int | None = None
    actions: dict[str, int] = field(default_factory=lambda: {a.value: 0 for a in Action})
    last: RepeatResult | None = None
    warnings: list[str] = field(default_factory=list)
    observer_s: float = 0.0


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

    @single_threaded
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
            ``safety.frame_timeout_s``, or stamped further ahead than that (negative), it is
            dropped (``stale``).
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
        rep = self.repeater
        check = self.check(image)
        if not check.usable:
            held = rep.hold(stamp)
            self.summary.last = held
            # Not shown either (observers draw usable views; this one may be 2x2 pixels).
            return self._emit(Action.UNUSABLE, held, None, stamp, name, truth_pose,
                              check.reason)
        assert check.working is not None and check.crop is not None
        result = rep.step_maps(rep.extractor.maps(check.working), check.crop,
                               image_width=int(image.shape[1]), stamp=stamp,
                               travelled=travelled)
        self.summary.frames += 1
        self.summary.last = result
        if result.finished and self.summary.finished_at is None:
            self.summary.finished_at = result.frame
        if result.finished:
            action = Action.FINISHED
        elif result.blank:
            action = Action.BLANK
        elif result.state == "lost":
            action = Action.LOST
        elif result.state == "relocalizing":
            action = Action.RELOCALIZING
        elif result.confidence < self.safety.min_confidence:
            action = Action.LOST
        else:
            action = Action.DRIVE
        self._check_pace()
        return self._emit(action, result, image, stamp, name, truth_pose, result.state_reason
                          if action in (Action.LOST, Action.RELOCALIZING) else "")

    def check(self, image: NDArray[np.generic]) -> FrameCheck:
        """Whether ``image`` is usable for this loop's route (:func:`check_frame_use`)."""
        rep = self.repeater
        return check_frame_use(image, rep.route.input_size, self.safety, rep.config.image)

    def stale(self, age_s: float) -> LoopStep | None:
        """A frame ``age_s`` seconds old: past ``safety.frame_timeout_s`` it is dropped.

        A frame stamped further in the future than the timeout (``age_s`` below
        ``-frame_timeout_s``: a clock or a stamp is wrong) is dropped too. Returns the
        ``stale`` step (zero velocity; the Repeater does not see the frame), or None when the
        frame is fresh enough to process.
        """
        timeout = self.safety.frame_timeout_s
        if -timeout <= age_s <= timeout:
            return None
        why = (f"{age_s:.3f} s old" if age_s > 0 else f"stamped {-age_s:.3f} s in the future")
        return self._emit(Action.STALE, None, None, None, "", None,
                          f"frame {why} (safety.frame_timeout_s {timeout:g})")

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
              truth_pose: NDArray[np.float64] | None, reason: str = "") -> LoopStep:
        command = STOP if action.stops or result is None else result.command
        if action is Action.LOST and result is not None and result.state == "lost":
            command = result.command  # zero, the search turn on the spot, or the creep
        if self.replay:
            if self.repeater.estimates_pace:
                self.repeater.sent(self.repeater.config.control.forward_speed)
        else:
            self.repeater.sent(command.linear)
        step = LoopStep(self.summary.steps, action, command, result, image, stamp, name,
                        changed=action is not self._last_action, truth_pose=truth_pose,
                        reason=reason)
        self._last_action = action
        self.summary.steps += 1
        self.summary.actions[action.value] += 1
        t0 = time.perf_counter()
        for observer in self.observers:
            observer.on_step(step)
        self.summary.observer_s += time.perf_counter() - t0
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
