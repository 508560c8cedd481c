"""A differential-drive base and the teach run's path follower (numpy only).

Convention: the pose is ``(x, y, yaw)`` in metres and radians in the world's x-y plane, z up;
``yaw = 0`` faces +x and grows counter-clockwise. Commands follow ROS REP 103: ``linear`` m/s
forward, ``angular`` rad/s, positive = left.

The base turns a command into left and right wheel speeds, perturbs each wheel with actuation
noise (a fresh Gaussian factor every step) and wheel slip (a per-run loss of ground speed per
wheel, which makes an open-loop robot drift), limits the wheel speed, and integrates the
resulting unicycle motion exactly over the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gisthoming.control import Command
from gisthoming.sim.scoring import Polyline, check_xy

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Pose:
    """Planar pose: ``x``, ``y`` in metres, ``yaw`` in radians (0 = +x, counter-clockwise)."""

    x: float
    y: float
    yaw: float

    def as_array(self) -> FloatArray:
        """``[x, y, yaw]``, shape (3,)."""
        return np.array([self.x, self.y, self.yaw])


@dataclass(frozen=True)
class DriveConfig:
    """The simulated base.

    Attributes
    ----------
    wheel_base_m : float
        Distance between the wheels.
    max_wheel_speed : float
        Wheel ground-speed limit in m/s.
    actuation_noise : float
        Standard deviation of each wheel's relative speed error, drawn every step.
    wheel_slip : float
        Each wheel loses a fraction of its speed drawn once per run from ``[0, wheel_slip]``.
    """

    wheel_base_m: float = 0.4
    max_wheel_speed: float = 0.8
    actuation_noise: float = 0.05
    wheel_slip: float = 0.03

    def __post_init__(self) -> None:
        positive = ("wheel_base_m", "max_wheel_speed")
        for name in (*positive, "actuation_noise", "wheel_slip"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
            if name in positive and value == 0:
                raise ValueError(f"{name} must be > 0")
        if self.wheel_slip >= 1:
            raise ValueError(f"wheel_slip must be < 1, got {self.wheel_slip!r}")


class DiffDrive:
    """Integrates a differential-drive base under noisy commands.

    Parameters
    ----------
    pose : Pose
        Start pose.
    config : DriveConfig, optional
    rng : numpy.random.Generator, optional
        Source of the noise (seed it for repeatable runs).
    """

    def __init__(
        self, pose: Pose, config: DriveConfig | None = None, rng: np.random.Generator | None = None
    ) -> None:
        self.config = config or DriveConfig()
        self.rng = rng or np.random.default_rng(0)
        self.pose = pose
        self.slip: FloatArray = self.rng.uniform(0.0, self.config.wheel_slip, size=2)
        #: Distance the wheel encoders measured so far (m): the wheels' turning with the
        #: actuation noise, before the slip (which the encoders do not see).
        self.odometry_m = 0.0

    def step(self, command: Command, dt: float) -> Pose:
        """Drive ``dt`` seconds with ``command`` and return the new pose."""
        cfg = self.config
        half = cfg.wheel_base_m / 2
        wheels = np.array([command.linear - command.angular * half,
                           command.linear + command.angular * half])  # left, right
        if cfg.actuation_noise > 0:
            wheels = wheels * (1.0 + self.rng.normal(0.0, cfg.actuation_noise, size=2))
        turning = np.clip(wheels, -cfg.max_wheel_speed, cfg.max_wheel_speed)
        self.odometry_m += abs(float(turning.mean())) * dt
        wheels = np.clip(wheels * (1.0 - self.slip), -cfg.max_wheel_speed, cfg.max_wheel_speed)
        v = float(wheels.mean())
        w = float((wheels[1] - wheels[0]) / cfg.wheel_base_m)
        p = self.pose
        if abs(w) < 1e-9:
            x = p.x + v * dt * math.cos(p.yaw)
            y = p.y + v * dt * math.sin(p.yaw)
        else:
            r = v / w
            x = p.x + r * (math.sin(p.yaw + w * dt) - math.sin(p.yaw))
            y = p.y - r * (math.cos(p.yaw + w * dt) - math.cos(p.yaw))
        self.pose = Pose(x, y, wrap_angle(p.yaw + w * dt))
        return self.pose


def wrap_angle(a: float) -> float:
    """The angle in ``[-pi, pi)``."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def start_pose(waypoints: ArrayLike) -> Pose:
    """The pose at the first waypoint facing the second.

    Parameters
    ----------
    waypoints : array-like, shape (n, 2), n >= 2
    """
    w = check_xy(waypoints, "waypoints")
    if len(w) < 2:
        raise ValueError("a route needs at least two waypoints")
    d = w[1] - w[0]
    return Pose(float(w[0, 0]), float(w[0, 1]), math.atan2(d[1], d[0]))


def offset_pose(pose: Pose, lateral_m: float, yaw_rad: float) -> Pose:
    """``pose`` moved ``lateral_m`` to its left (negative: right) and turned ``yaw_rad`` left."""
    return Pose(
        pose.x - lateral_m * math.sin(pose.yaw),
        pose.y + lateral_m * math.cos(pose.yaw),
        wrap_angle(pose.yaw + yaw_rad),
    )


class PathFollower:
    """Pure-pursuit follower of a waypoint path, for the teach run (it sees ground truth).

    Parameters
    ----------
    waypoints : array-like, shape (n, 2)
    speed : float
        Forward speed in m/s.
    lookahead_m : float
        Pure-pursuit look-ahead distance.
    max_angular : float
        Angular velocity limit in rad/s.
    goal_tolerance_m : float
        :meth:`done` once the robot is this close to the last waypoint and past the rest.
    """

    def __init__(
        self,
        waypoints: ArrayLike,
        *,
        speed: float = 0.3,
        lookahead_m: float = 0.4,
        max_angular: float = 1.0,
        goal_tolerance_m: float = 0.05,
    ) -> None:
        self.path = Polyline(waypoints)
        if self.path.length <= 0:
            raise ValueError("the route has zero length")
        self.speed = speed
        self.lookahead_m = lookahead_m
        self.max_angular = max_angular
        self.goal_tolerance_m = goal_tolerance_m
        self._along = 0.0

    def point_at(self, s: float) -> FloatArray:
        """The path point at arc length ``s`` (clipped to the path), shape (2,)."""
        s = min(max(s, 0.0), self.path.length)
        return np.array([np.interp(s, self.path.arc, self.path.points[:, k]) for k in (0, 1)])

    def done(self, pose: Pose) -> bool:
        """Whether the robot has reached the end of the path."""
        end = self.path.points[-1]
        close = math.hypot(pose.x - end[0], pose.y - end[1]) <= self.goal_tolerance_m
        return close or self._along >= self.path.length - self.goal_tolerance_m

    def command(self, pose: Pose) -> Command:
        """The velocity command towards the look-ahead point (progress never goes backwards)."""
        _, along = self.path.project([[pose.x, pose.y]])
        # Search forward only, so a path that passes near itself is followed in order.
        self._along = max(self._along, min(float(along[0]), self._along + 1.0))
        target = self.point_at(self._along + self.lookahead_m)
        alpha = wrap_angle(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.yaw)
        remaining = self.path.length - self._along
        speed = self.speed * min(1.0, max(0.25, remaining / self.lookahead_m))
        angular = 2.0 * speed * math.sin(alpha) / self.lookahead_m
        angular = max(-self.max_angular, min(self.max_angular, angular))
        return Command(speed, angular)
