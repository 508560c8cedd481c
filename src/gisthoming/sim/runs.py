"""Teach and repeat in the closed loop, and seeded trials over a scenario.

Teach: the robot follows the world's waypoints with a pure-pursuit controller that sees ground
truth (:class:`~gisthoming.sim.robot.PathFollower`), and a :class:`~gisthoming.teach.Teacher`
records the route from the camera frames alone. Repeat: the robot starts from a perturbed pose
(a lateral and a heading offset drawn uniformly from ``+-lateral_offset_m`` and
``+-heading_offset_deg``) and drives on what the robot loop (:class:`~gisthoming.loop.RobotLoop`,
the same safety policy as the command line and the ROS 2 node) sends it, through the noisy base;
ground truth is used for scoring only. A repeat ends when gisthoming says it finished, when it
strays more than ``abort_factor`` times the path tolerance from the taught path (it cannot
succeed any more), or after ``timeout_factor`` times the teach run's frames (a robot the loop
stopped as lost stands until then).

Every trial is seeded: the start offsets, the actuation noise and the wheel slip come from
``numpy.random.default_rng((seed, trial))``, so a run is repeatable.

A lost robot (:mod:`gisthoming.lost`) is tried two ways: ``TrialConfig.kidnap`` moves the robot
mid-repeat to another place on the route (:class:`Kidnap`), and ``TrialConfig.start_anywhere``
starts each trial at a random place along the route with the Repeater told it may be anywhere.
:class:`Relocation` scores both from ground truth: when the lost state came, when the belief was
back within :data:`LOCALIZED_M` of the truth for good, and whether the robot was ever held as
lost while its belief was right.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.baselines import BaselineTeacher, load
from gisthoming.config import Config, ImageConfig, RepeatConfig, SafetyConfig
from gisthoming.loop import Action, LoopStep, Observer, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.routefile import load_route, save_route
from gisthoming.sim.engine import CameraConfig, Simulator, band_rows
from gisthoming.sim.robot import DiffDrive, DriveConfig, PathFollower, Pose, offset_pose, start_pose
from gisthoming.sim.scoring import Polyline, SuccessCriteria, TrialScore, score_trial
from gisthoming.sim.teachpool import MapsJob, teach_maps
from gisthoming.teach import Teacher

FloatArray = NDArray[np.float64]

#: Teach drives of fewer frames than this are rendered in the calling process even with
#: ``jobs`` > 1 (starting the workers and building their worlds would cost more than it saves).
PARALLEL_TEACH_FRAMES = 300

#: A belief within this distance of the truth (along the route) counts as localized.
LOCALIZED_M = 1.0

#: ``start_anywhere`` starts between these fractions of the route's length.
ANYWHERE_RANGE = (0.05, 0.8)

#: A kidnap moves the robot this share of the route's length, and at least
#: :data:`KIDNAP_MIN_M`, unless told how far.
KIDNAP_SHARE = 0.25

#: The least distance of a kidnap unless told how far (metres; a move of a metre or so, in a
#: course that repeats itself every metre, is a nudge more than a kidnap).
KIDNAP_MIN_M = 3.0


@dataclass(frozen=True)
class Kidnap:
    """Move the robot to another place on the route in the middle of a repeat.

    Attributes
    ----------
    at_fraction : float
        The robot is moved when it first reaches this fraction of the route's length (0..1).
    by_m : float or None
        How far along the route it is moved (> 0); None: :data:`KIDNAP_SHARE` of the
        route's length, at least :data:`KIDNAP_MIN_M` (3 m in the indoor scenarios, 25 m on
        the 100 m outdoor route).
    direction : str
        ``forward``, ``back`` or ``either`` (drawn per trial). A move that would leave the
        route goes the other way (and is clipped to the route).
    """

    at_fraction: float = 0.4
    by_m: float | None = None
    direction: str = "either"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.at_fraction) and 0 < self.at_fraction < 1):
            raise ValueError(f"kidnap at_fraction must be in (0, 1), got {self.at_fraction!r}")
        if self.by_m is not None and not (math.isfinite(self.by_m) and self.by_m > 0):
            raise ValueError(f"kidnap by_m must be > 0 metres, got {self.by_m!r}")
        if self.direction not in ("forward", "back", "either"):
            raise ValueError(f"kidnap direction must be forward, back or either, got "
                             f"{self.direction!r}")


@dataclass(frozen=True)
class TrialConfig:
    """How trials are run and scored.

    Attributes
    ----------
    camera : CameraConfig
    drive : DriveConfig
        Actuation noise and wheel slip (used in both teach and repeat).
    teach_speed : float
        Forward speed of the teach run in m/s (the repeat uses ``control.forward_speed``).
    lateral_offset_m, heading_offset_deg : float
        Largest start offsets of a repeat (drawn uniformly from +- these).
    criteria : SuccessCriteria
    timeout_factor : float
        A repeat stops after this many times the teach run's frames.
    abort_factor : float
        A repeat stops once it is this many path tolerances away from the taught path.
    record_motion : bool
        The teach run records the commanded speed and turn rate with each frame (as from
        odometry or ``cmd_vel``). False: only the frames and their stamps, as a camera without
        odometry gives; the route then repeats with the pace belief
        (``repeat.progress_belief``), no curvature feed-forward and no rotation prior.
    render_band : bool
        Render only the rows of the camera frame that the working image is cut from
        (:func:`~gisthoming.sim.engine.band_rows`; the frame is black elsewhere), in less
        time. The observers of a watched trial (video, live view) are shown whole frames
        (:class:`WholeFrames`).
    kidnap : Kidnap or None
        Move the robot mid-repeat (with a lateral and heading offset drawn as at the start).
    start_anywhere : bool
        Start each trial at a random place along the route (:data:`ANYWHERE_RANGE`, with
        the start offsets), the Repeater told it may be anywhere.
    """

    camera: CameraConfig = field(default_factory=CameraConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    teach_speed: float = 0.3
    lateral_offset_m: float = 0.3
    heading_offset_deg: float = 10.0
    criteria: SuccessCriteria = field(default_factory=SuccessCriteria)
    timeout_factor: float = 2.0
    abort_factor: float = 2.0
    record_motion: bool = True
    render_band: bool = True
    kidnap: Kidnap | None = None
    start_anywhere: bool = False

    def __post_init__(self) -> None:
        for name in ("teach_speed", "timeout_factor", "abort_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        for name in ("lateral_offset_m", "heading_offset_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v!r}")
        if self.kidnap is not None and self.start_anywhere:
            raise ValueError("a trial either starts anywhere or is kidnapped, not both")


@dataclass
class Timing:
    """Wall-clock seconds spent rendering and in gisthoming, over ``frames`` frames."""

    frames: int = 0
    render_s: float = 0.0
    gisthoming_s: float = 0.0
    total_s: float = 0.0

    @property
    def fps(self) -> float:
        """Frames per second of the whole loop."""
        return self.frames / self.total_s if self.total_s > 0 else 0.0

    def per_frame_ms(self) -> dict[str, float]:
        """Milliseconds per frame: render, gisthoming, total."""
        n = max(self.frames, 1)
        return {"render_ms": 1e3 * self.render_s / n, "gisthoming_ms": 1e3 * self.gisthoming_s / n,
                "total_ms": 1e3 * self.total_s / n}

    def add(self, other: Timing) -> None:
        """Accumulate another timing."""
        self.frames += other.frames
        self.render_s += other.render_s
        self.gisthoming_s += other.gisthoming_s
        self.total_s += other.total_s


@dataclass
class TeachRun:
    """A taught route with its ground truth.

    Attributes
    ----------
    route : Route
    trajectory : ndarray, shape (n_frames, 3)
        Pose ``(x, y, yaw)`` at every frame.
    collisions : int
        Frames at which the base touched an obstacle.
    timing : Timing
    baseline : bytes or None
        The route of a baseline method (:mod:`gisthoming.baselines`) taught on the same drive,
        as that method stores it; None: gisthoming's route is repeated.
    """

    route: Route
    trajectory: FloatArray
    collisions: int
    timing: Timing
    baseline: bytes | None = None

    @property
    def length_m(self) -> float:
        """Length of the driven path."""
        return Polyline(self.trajectory).length


@dataclass(frozen=True)
class Relocation:
    """How a trial's localization went, from ground truth (:mod:`gisthoming.lost`).

    Attributes
    ----------
    kidnapped_at : int or None
        The frame at which the robot was moved (None: no kidnap).
    kidnap_m : float or None
        How far along the route it was moved (negative: back).
    detect_frames : int or None
        Frames from the kidnap to the first ``lost`` or ``relocalizing`` state (None: never,
        or no kidnap).
    relocalize_frames : int or None
        Frames from the kidnap (or the start, with ``start_anywhere``) until the belief was
        within :data:`LOCALIZED_M` of the truth and stayed there to the end (None: never).
    false_lost : bool
        The robot became ``lost`` or ``relocalizing`` at a frame where its belief had been
        within :data:`LOCALIZED_M` of the truth at the frame before (a false alarm; not
        counted: the start of a repeat started anywhere, and the detection of a kidnap).
    states : dict of str to int
        Frames per localization state.
    """

    kidnapped_at: int | None
    kidnap_m: float | None
    detect_frames: int | None
    relocalize_frames: int | None
    false_lost: bool
    states: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        out = dataclasses.asdict(self)
        if self.kidnap_m is not None:
            out["kidnap_m"] = round(self.kidnap_m, 4)
        return out


def relocation(truth_m: Sequence[float], believed_m: Sequence[float | None],
               states: Sequence[str], kidnapped_at: int | None, kidnap_m: float | None,
               anywhere: bool) -> Relocation:
    """Score a trial's localization (see :class:`Relocation`).

    Parameters
    ----------
    truth_m, believed_m : sequences of float, length n
        The true and the believed place along the taught path per frame, metres (None where
        the Repeater has no belief).
    states : sequence of str, length n
        The localization state per frame.
    """
    n = len(states)
    err = np.array([math.inf if b is None else abs(b - t)
                    for t, b in zip(truth_m, believed_m, strict=True)])
    ok = err <= LOCALIZED_M
    origin = kidnapped_at if kidnapped_at is not None else (0 if anywhere else None)
    held = ("lost", "relocalizing")
    detect = None
    if kidnapped_at is not None:
        found = [k for k in range(kidnapped_at, n) if states[k] in held]
        detect = found[0] - kidnapped_at if found else None
    recovered = None
    if origin is not None:
        bad = np.flatnonzero(~ok[origin:])
        first_good = origin if bad.size == 0 else origin + int(bad[-1]) + 1
        recovered = first_good - origin if first_good < n else None
    # False alarms: the robot became lost while its belief was right (at the frame before),
    # except at a start anywhere and at the first time after a kidnap.
    entries = [k for k in range(1, n) if states[k] in held and states[k - 1] not in held]
    if kidnapped_at is not None and detect is not None:
        entries = [k for k in entries if k != kidnapped_at + detect]
    alarms = [k for k in entries if ok[k - 1]]
    counts: dict[str, int] = {}
    for st in states:
        counts[st] = counts.get(st, 0) + 1
    return Relocation(kidnapped_at, kidnap_m, detect, recovered, bool(alarms), counts)


@dataclass
class Trial:
    """One repeat: its score, ground-truth trajectory and per-frame answers.

    Attributes
    ----------
    index : int
    start : Pose
        The perturbed start pose.
    score : TrialScore
        Its ``finish_short_m`` is how far before the goal the robot loop's action was first
        ``finished`` (None if it never was).
    trajectory : ndarray, shape (n_frames, 3)
    segments : ndarray of int, shape (n_frames,)
        Median segment over paths, per frame.
    heading_px : ndarray, shape (n_frames,)
    collisions : int
    timing : Timing
    actions : dict of str to int
        Frames per robot-loop action (``drive``, ``lost``, ``finished``, ...).
    relocation : Relocation or None
        The localization's score (None for a Repeater without a progress belief).
    """

    index: int
    start: Pose
    score: TrialScore
    trajectory: FloatArray
    segments: NDArray[np.int64]
    heading_px: FloatArray
    collisions: int
    timing: Timing
    actions: dict[str, int] = field(default_factory=dict)
    relocation: Relocation | None = None


class WholeFrames:
    """Observers shown whole camera frames of a trial that renders only the band.

    Each step's frame is rendered again, whole, at the step's true pose by ``sim`` (a
    :class:`~gisthoming.sim.engine.Simulator` without ``rows``), and the observers (a
    dashboard, a live view) get that; the robot loop keeps the band it was given. So watching
    a trial does not change its numbers. The time counts as the observers' (not gisthoming's).
    """

    def __init__(self, sim: Simulator, observers: Sequence[Observer]) -> None:
        self.sim = sim
        self.observers = list(observers)

    def on_step(self, step: LoopStep) -> None:
        """Pass ``step`` on with its whole frame."""
        if step.image is not None and step.truth_pose is not None:
            self.sim.set_pose(Pose(*(float(v) for v in step.truth_pose)))
            step = dataclasses.replace(step, image=self.sim.render())
        for observer in self.observers:
            observer.on_step(step)

    def close(self) -> None:
        """Close the observers."""
        for observer in self.observers:
            observer.close()


def _look(sim: Simulator, pose: Pose, timing: Timing) -> tuple[NDArray[np.uint8], bool]:
    """Place the robot, check it for contact and render its camera (render time counted)."""
    sim.set_pose(pose)
    hit = sim.collides()
    t0 = time.perf_counter()
    image = sim.render()
    timing.render_s += time.perf_counter() - t0
    return image, hit


def render_rows(trial: TrialConfig, image: ImageConfig) -> tuple[int, int] | None:
    """The camera rows a trial renders (``Simulator(rows=...)``): the band, or None (all)."""
    return band_rows(trial.camera, image) if trial.render_band else None


def sim_config(config: Config, trial: TrialConfig) -> Config:
    """``config`` with the control's field of view set to the simulated camera's."""
    return config.replace(**{"control.hfov_deg": trial.camera.hfov_deg})


def teach_run(
    sim: Simulator,
    config: Config | None = None,
    trial: TrialConfig | None = None,
    *,
    seed: int = 0,
    progress: Any = None,
    metadata: dict[str, Any] | None = None,
    baseline: BaselineTeacher | None = None,
    jobs: int = 1,
) -> TeachRun:
    """Drive the waypoints under ground-truth control and teach a route from the camera.

    Parameters
    ----------
    sim : Simulator
    config : Config, optional
        gisthoming's configuration (thesis defaults); its ``control.hfov_deg`` is set to the
        camera's.
    trial : TrialConfig, optional
    seed : int
        Seeds the actuation noise and wheel slip of the teach drive.
    progress : tqdm-like, optional
        Gets ``update(1)`` per frame.
    metadata : dict, optional
        Stored in the route.
    baseline : BaselineTeacher, optional
        Also teaches a baseline method from the same frames, with the base's odometry
        (:attr:`~gisthoming.sim.robot.DiffDrive.odometry_m`) and the velocities sent.
    jobs : int
        Processes that render the frames and compute their gist maps
        (:mod:`~gisthoming.sim.teachpool`; the drive does not depend on the frames, so it is
        driven first). The route is the one ``jobs=1`` gives. A baseline, and a drive of
        fewer than :data:`PARALLEL_TEACH_FRAMES` frames, are taught in this process.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    tc = trial or TrialConfig()
    cfg = sim_config(config or Config(), tc)
    teacher = Teacher(cfg)
    follower = PathFollower(sim.waypoints, speed=tc.teach_speed)
    drive = DiffDrive(start_pose(sim.waypoints), tc.drive, np.random.default_rng((seed, 0)))
    dt = 1.0 / tc.camera.rate_hz
    longest = int(4 * follower.path.length / (tc.teach_speed * dt)) + 100
    timing, poses, collisions = Timing(), [], 0
    odometry = 0.0
    t_start = time.perf_counter()
    expected = int(follower.path.length / (tc.teach_speed * dt))
    elsewhere = jobs > 1 and baseline is None and expected >= PARALLEL_TEACH_FRAMES
    driven: list[tuple[Pose, float, float, float]] = []  # pose, stamp, speed, turn rate
    for k in range(longest):
        pose = drive.pose
        if elsewhere:  # the frame is rendered later, in a worker
            sim.set_pose(pose)
            collisions += sim.collides()
            command = follower.command(pose)
            driven.append((pose, k * dt, command.linear, command.angular))
        else:
            image, hit = _look(sim, pose, timing)
            collisions += hit
            t1 = time.perf_counter()
            command = follower.command(pose)
            if baseline is not None:
                baseline.add(image, drive.odometry_m - odometry, command.linear,
                             command.angular)
                odometry = drive.odometry_m
            if tc.record_motion:
                teacher.add(image, timestamp=k * dt, forward_speed=command.linear,
                            turn_rate=command.angular)
            else:
                teacher.add(image, timestamp=k * dt)
            timing.gisthoming_s += time.perf_counter() - t1
            if progress is not None:
                progress.update(1)
        poses.append(pose.as_array())
        if follower.done(pose):
            break
        drive.step(command, dt)
    if elsewhere:
        tcfg = teacher.config
        job = MapsJob(sim.scene, sim.camera, sim.rows, tcfg.image, tcfg.gist,
                      tcfg.teach.window[1])
        frames = teach_maps(job, [d[0] for d in driven], jobs)
        for (_, stamp, speed, turn), (got, render_s, maps_s) in zip(driven, frames,
                                                                    strict=True):
            t1 = time.perf_counter()
            if tc.record_motion:
                teacher.add_maps(got.maps, got.input_size, timestamp=stamp,
                                 forward_speed=speed, turn_rate=turn)
            else:
                teacher.add_maps(got.maps, got.input_size, timestamp=stamp)
            timing.render_s += render_s
            timing.gisthoming_s += maps_s + time.perf_counter() - t1
            if progress is not None:
                progress.update(1)
    timing.frames = len(poses)
    timing.total_s = time.perf_counter() - t_start
    meta = {"source": f"simulated world {sim.scene.name!r}", "lighting": sim.scene.lighting}
    meta.update(metadata or {})
    return TeachRun(teacher.finish(meta), np.asarray(poses), collisions, timing,
                    None if baseline is None else baseline.finish().to_bytes())


def repeat_trial(
    sim: Simulator,
    taught: TeachRun,
    trial: TrialConfig | None = None,
    *,
    index: int = 0,
    seed: int = 0,
    repeat: RepeatConfig | None = None,
    safety: SafetyConfig | None = None,
    observers: Sequence[Observer] = (),
    progress: Any = None,
) -> Trial:
    """Repeat a taught route from a perturbed start, on gisthoming's commands only.

    Parameters
    ----------
    sim : Simulator
        The world to repeat in (may have another lighting than the teach run's).
    taught : TeachRun
    trial : TrialConfig, optional
    index, seed : int
        The trial's random stream is ``default_rng((seed, index + 1))``.
    repeat : RepeatConfig, optional
        Overrides the route's repeat settings (e.g. the thesis's Algorithm 2).
    safety : SafetyConfig, optional
        Overrides the route's safety settings (when the robot loop stops the robot).
    observers : sequence of Observer
        Get every step of the robot loop, with the true pose (dashboards, videos, viewers);
        closed at the end of the trial.
    progress : tqdm-like, optional

    A ``taught`` run with a baseline route repeats that method instead
    (:func:`repeat_baseline_trial`; no observers).
    """
    if taught.baseline is not None:
        return repeat_baseline_trial(sim, taught, trial, index=index, seed=seed,
                                     progress=progress)
    tc = trial or TrialConfig()
    rng = np.random.default_rng((seed, index + 1))
    path = Polyline(taught.trajectory)
    lateral, yaw = start_offset(tc, rng)
    # A separate stream for the lost-robot draws, so that the other draws stay the same.
    lost_rng = np.random.default_rng((seed, index + 1, 1))
    origin = Pose(*taught.trajectory[0])
    if tc.start_anywhere:
        origin = pose_at(taught.trajectory, path.arc,
                         float(lost_rng.uniform(*ANYWHERE_RANGE)) * path.length)
    start = offset_pose(origin, lateral, yaw)
    drive = DiffDrive(start, tc.drive, rng)
    repeater = Repeater(taught.route, repeat=repeat)
    if tc.start_anywhere:
        repeater.reset(anywhere=True)
    loop = RobotLoop(repeater, safety, observers=observers)
    kidnap = tc.kidnap
    kidnapped_at: int | None = None
    kidnap_m: float | None = None
    truth_m: list[float] = []
    believed_m: list[float | None] = []
    states: list[str] = []
    dt = 1.0 / tc.camera.rate_hz
    limit = int(tc.timeout_factor * len(taught.trajectory)) + 100
    abort_m = tc.abort_factor * tc.criteria.path_tolerance_m
    timing, poses, segments, heading = Timing(), [], [], []
    collisions, stopped = 0, "timed out"
    finished_at: int | None = None  # the first frame whose action was ``finished``
    t_start = time.perf_counter()
    try:
        for k in range(limit):
            if kidnap is not None and kidnapped_at is None:
                along = float(path.project([[drive.pose.x, drive.pose.y]])[1][0])
                if along >= kidnap.at_fraction * path.length:
                    kidnap_m, moved = kidnap_pose(kidnap, path, taught.trajectory, along,
                                                  tc, lost_rng)
                    drive.pose, kidnapped_at = moved, k
            pose = drive.pose
            image, hit = _look(sim, pose, timing)
            collisions += hit
            t1, watched = time.perf_counter(), loop.summary.observer_s
            step = loop.step(image, stamp=k * dt, truth_pose=pose.as_array())
            # gisthoming's own time: the observers (dashboards, videos) are not counted.
            timing.gisthoming_s += (time.perf_counter() - t1
                                    - (loop.summary.observer_s - watched))
            assert step.result is not None
            poses.append(pose.as_array())
            segments.append(step.result.segment)
            heading.append(step.result.heading_px)
            truth_m.append(float(path.project([[pose.x, pose.y]])[1][0]))
            place = step.result.place
            believed_m.append(None if place is None else float(path.arc[place]))
            states.append(step.result.state)
            if progress is not None:
                progress.update(1)
            if step.action is Action.FINISHED:
                stopped, finished_at = "finished", len(poses) - 1
                break
            if float(path.project([[pose.x, pose.y]])[0][0]) > abort_m and (
                    kidnapped_at is None or k > kidnapped_at):
                stopped = "left the route"
                break
            drive.step(step.command, dt)
    finally:
        loop.close()
    timing.frames = len(poses)
    timing.total_s = time.perf_counter() - t_start
    traj = np.asarray(poses)
    reached = max(segments) + 1
    score = score_trial(
        taught.trajectory, traj, criteria=tc.criteria, segments_reached=reached,
        segments=int(np.median(taught.route.segments)),
        stopped_because=None if stopped == "finished" else stopped, finished_at=finished_at,
    )
    reloc = None
    if repeater.belief is not None:
        reloc = relocation(truth_m, believed_m, states, kidnapped_at, kidnap_m,
                           tc.start_anywhere)
    return Trial(index, start, score, traj, np.asarray(segments, dtype=np.int64),
                 np.asarray(heading), collisions, timing,
                 {k: v for k, v in loop.summary.actions.items() if v}, reloc)


def repeat_baseline_trial(
    sim: Simulator,
    taught: TeachRun,
    trial: TrialConfig | None = None,
    *,
    index: int = 0,
    seed: int = 0,
    progress: Any = None,
) -> Trial:
    """Repeat a baseline method's route (``taught.baseline``) as :func:`repeat_trial` does.

    The same start offsets (the same draws of the trial's random stream), the same noisy base,
    the same limits and scoring; the method gets each frame and the base's odometry since the
    last, and steers with the route's control settings (gain, speed, limits; no feed-forward).
    A baseline keeps no localization state: no kidnaps or starts anywhere.
    """
    tc = trial or TrialConfig()
    if taught.baseline is None:
        raise ValueError("repeat_baseline_trial needs a TeachRun with a baseline route")
    if tc.kidnap is not None or tc.start_anywhere:
        raise ValueError("the baseline methods do not relocalize: no --kidnap or --start "
                         "anywhere")
    rng = np.random.default_rng((seed, index + 1))
    path = Polyline(taught.trajectory)
    lateral, yaw = start_offset(tc, rng)
    start = offset_pose(Pose(*taught.trajectory[0]), lateral, yaw)
    drive = DiffDrive(start, tc.drive, rng)
    method = load(taught.baseline)
    repeater = method.repeater(taught.route.config.control)
    dt = 1.0 / tc.camera.rate_hz
    limit = int(tc.timeout_factor * len(taught.trajectory)) + 100
    abort_m = tc.abort_factor * tc.criteria.path_tolerance_m
    timing, poses, places, heading = Timing(), [], [], []
    collisions, stopped, odometry = 0, "timed out", 0.0
    finished_at: int | None = None
    t_start = time.perf_counter()
    for _ in range(limit):
        pose = drive.pose
        image, hit = _look(sim, pose, timing)
        collisions += hit
        t1 = time.perf_counter()
        step = repeater.step(image, drive.odometry_m - odometry)
        odometry = drive.odometry_m
        timing.gisthoming_s += time.perf_counter() - t1
        poses.append(pose.as_array())
        places.append(step.place)
        heading.append(step.heading_px)
        if progress is not None:
            progress.update(1)
        if step.finished:
            stopped, finished_at = "finished", len(poses) - 1
            break
        if float(path.project([[pose.x, pose.y]])[0][0]) > abort_m:
            stopped = "left the route"
            break
        drive.step(step.command, dt)
    timing.frames = len(poses)
    timing.total_s = time.perf_counter() - t_start
    score = score_trial(
        taught.trajectory, np.asarray(poses), criteria=tc.criteria,
        segments_reached=max(places) + 1, segments=repeater.n_places,
        stopped_because=None if stopped == "finished" else stopped, finished_at=finished_at,
    )
    actions = {"drive": len(poses) - (finished_at is not None)}
    if finished_at is not None:
        actions["finished"] = 1
    return Trial(index, start, score, np.asarray(poses), np.asarray(places, dtype=np.int64),
                 np.asarray(heading), collisions, timing, actions, None)


def start_offset(trial: TrialConfig, rng: np.random.Generator) -> tuple[float, float]:
    """A start's lateral offset (m) and yaw offset (rad).

    Drawn uniformly within the trial's limits: two draws of ``rng``, in that order.
    """
    lateral = float(rng.uniform(-trial.lateral_offset_m, trial.lateral_offset_m))
    yaw = math.radians(float(rng.uniform(-trial.heading_offset_deg, trial.heading_offset_deg)))
    return lateral, yaw


def pose_at(trajectory: FloatArray, arc: FloatArray, along: float) -> Pose:
    """The taught pose ``along`` metres along the taught path (interpolated; clipped).

    ``trajectory`` shape (n, 3), ``arc`` shape (n,) its arc length at each pose.
    """
    along = min(max(0.0, along), float(arc[-1]))
    k = int(np.clip(np.searchsorted(arc, along, side="right") - 1, 0, len(arc) - 2))
    span = float(arc[k + 1] - arc[k])
    u = 0.0 if span <= 0 else (along - float(arc[k])) / span
    a, b = trajectory[k], trajectory[k + 1]
    yaw = float(a[2]) + u * math.remainder(float(b[2]) - float(a[2]), 2 * math.pi)
    return Pose(float(a[0] + u * (b[0] - a[0])), float(a[1] + u * (b[1] - a[1])), yaw)


def kidnap_pose(kidnap: Kidnap, path: Polyline, trajectory: FloatArray, along: float,
                trial: TrialConfig, rng: np.random.Generator) -> tuple[float, Pose]:
    """Where a kidnapped robot is put: (metres moved along the route, the pose).

    ``kidnap.by_m`` (or :data:`KIDNAP_SHARE` of the route, at least :data:`KIDNAP_MIN_M`)
    forward or back from ``along``
    (``either``: drawn), the other way where the route ends first, with a lateral and heading
    offset drawn as at a trial's start.
    """
    sign = {"forward": 1.0, "back": -1.0}.get(kidnap.direction,
                                              1.0 if rng.uniform() < 0.5 else -1.0)
    by = (kidnap.by_m if kidnap.by_m is not None
          else max(KIDNAP_MIN_M, KIDNAP_SHARE * path.length))
    target = along + sign * by
    if not 0.0 <= target <= 0.9 * path.length:
        target = along - sign * by
    target = min(max(0.0, target), 0.9 * path.length)
    lateral, yaw = start_offset(trial, rng)
    return target - along, offset_pose(pose_at(trajectory, path.arc, target), lateral, yaw)


def route_bytes(route: Route) -> int:
    """Size of the route file gisthoming writes for ``route``."""
    return saved_route(route)[1]


def saved_route(route: Route) -> tuple[Route, int]:
    """``route`` as a robot gets it, and the size of its file in bytes.

    The route is written to a route file and read back, its storage's rounding included.
    """
    with tempfile.TemporaryDirectory() as tmp:
        n_bytes = save_route(route, Path(tmp) / "route.route")
        return load_route(Path(tmp) / "route.route"), n_bytes
