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

from gisthoming.config import Config, ImageConfig, RepeatConfig, SafetyConfig
from gisthoming.loop import Action, LoopStep, Observer, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.routefile import load_route, save_route
from gisthoming.sim.engine import CameraConfig, Simulator, band_rows
from gisthoming.sim.robot import DiffDrive, DriveConfig, PathFollower, Pose, offset_pose, start_pose
from gisthoming.sim.scoring import Polyline, SuccessCriteria, TrialScore, score_trial
from gisthoming.teach import Teacher

FloatArray = NDArray[np.float64]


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

    def __post_init__(self) -> None:
        for name in ("teach_speed", "timeout_factor", "abort_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        for name in ("lateral_offset_m", "heading_offset_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v!r}")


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
    """

    route: Route
    trajectory: FloatArray
    collisions: int
    timing: Timing

    @property
    def length_m(self) -> float:
        """Length of the driven path."""
        return Polyline(self.trajectory).length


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
    """
    tc = trial or TrialConfig()
    cfg = sim_config(config or Config(), tc)
    teacher = Teacher(cfg)
    follower = PathFollower(sim.waypoints, speed=tc.teach_speed)
    drive = DiffDrive(start_pose(sim.waypoints), tc.drive, np.random.default_rng((seed, 0)))
    dt = 1.0 / tc.camera.rate_hz
    longest = int(4 * follower.path.length / (tc.teach_speed * dt)) + 100
    timing, poses, collisions = Timing(), [], 0
    t_start = time.perf_counter()
    for k in range(longest):
        pose = drive.pose
        image, hit = _look(sim, pose, timing)
        collisions += hit
        t1 = time.perf_counter()
        command = follower.command(pose)
        if tc.record_motion:
            teacher.add(image, timestamp=k * dt, forward_speed=command.linear,
                        turn_rate=command.angular)
        else:
            teacher.add(image, timestamp=k * dt)
        timing.gisthoming_s += time.perf_counter() - t1
        poses.append(pose.as_array())
        if progress is not None:
            progress.update(1)
        if follower.done(pose):
            break
        drive.step(command, dt)
    timing.frames = len(poses)
    timing.total_s = time.perf_counter() - t_start
    meta = {"source": f"simulated world {sim.scene.name!r}", "lighting": sim.scene.lighting}
    meta.update(metadata or {})
    return TeachRun(teacher.finish(meta), np.asarray(poses), collisions, timing)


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
    """
    tc = trial or TrialConfig()
    rng = np.random.default_rng((seed, index + 1))
    lateral = float(rng.uniform(-tc.lateral_offset_m, tc.lateral_offset_m))
    yaw = math.radians(float(rng.uniform(-tc.heading_offset_deg, tc.heading_offset_deg)))
    start = offset_pose(Pose(*taught.trajectory[0]), lateral, yaw)
    drive = DiffDrive(start, tc.drive, rng)
    loop = RobotLoop(Repeater(taught.route, repeat=repeat), safety, observers=observers)
    path = Polyline(taught.trajectory)
    dt = 1.0 / tc.camera.rate_hz
    limit = int(tc.timeout_factor * len(taught.trajectory)) + 100
    abort_m = tc.abort_factor * tc.criteria.path_tolerance_m
    timing, poses, segments, heading = Timing(), [], [], []
    collisions, stopped = 0, "timed out"
    finished_at: int | None = None  # the first frame whose action was ``finished``
    t_start = time.perf_counter()
    try:
        for k in range(limit):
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
            if progress is not None:
                progress.update(1)
            if step.action is Action.FINISHED:
                stopped, finished_at = "finished", len(poses) - 1
                break
            if float(path.project([[pose.x, pose.y]])[0][0]) > abort_m:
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
    return Trial(index, start, score, traj, np.asarray(segments, dtype=np.int64),
                 np.asarray(heading), collisions, timing,
                 {k: v for k, v in loop.summary.actions.items() if v})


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
