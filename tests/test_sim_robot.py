"""The simulated base and the teach run's path follower (kinematics only, no MuJoCo)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gisthoming.control import Command
from gisthoming.sim.robot import (
    DiffDrive,
    DriveConfig,
    PathFollower,
    Pose,
    offset_pose,
    start_pose,
    wrap_angle,
)
from gisthoming.sim.scoring import Polyline

EXACT = DriveConfig(actuation_noise=0.0, wheel_slip=0.0)


def test_straight_and_arc_motion_are_exact() -> None:
    base = DiffDrive(Pose(0, 0, 0), EXACT)
    for _ in range(10):
        base.step(Command(0.5, 0.0), 0.1)
    assert (base.pose.x, base.pose.y, base.pose.yaw) == pytest.approx((0.5, 0.0, 0.0))
    # A quarter circle of radius 1 m to the left (REP 103: positive angular = left).
    base = DiffDrive(Pose(0, 0, 0), EXACT)
    steps = 100
    w = (math.pi / 2) / (steps * 0.1)
    for _ in range(steps):
        base.step(Command(w * 1.0, w), 0.1)
    assert (base.pose.x, base.pose.y) == pytest.approx((1.0, 1.0), abs=1e-9)
    assert base.pose.yaw == pytest.approx(math.pi / 2)


def test_wheel_speed_limit() -> None:
    base = DiffDrive(Pose(0, 0, 0), DriveConfig(actuation_noise=0, wheel_slip=0,
                                                max_wheel_speed=0.2))
    base.step(Command(1.0, 0.0), 1.0)
    assert base.pose.x == pytest.approx(0.2)


def test_noise_is_seeded_and_slip_makes_an_open_loop_robot_drift() -> None:
    def drive(seed: int, cfg: DriveConfig) -> Pose:
        base = DiffDrive(Pose(0, 0, 0), cfg, np.random.default_rng(seed))
        for _ in range(200):
            base.step(Command(0.3, 0.0), 0.1)
        return base.pose

    noisy = DriveConfig(actuation_noise=0.05, wheel_slip=0.05)
    assert drive(3, noisy) == drive(3, noisy)
    assert drive(3, noisy) != drive(4, noisy)
    drifted = drive(3, noisy)
    assert abs(drifted.y) > 0.05  # 6 m open loop: unequal slip turns the robot
    assert drifted.x < 6.0  # slip only loses speed


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="wheel_base_m"):
        DriveConfig(wheel_base_m=0)
    with pytest.raises(ValueError, match="wheel_slip"):
        DriveConfig(wheel_slip=1.0)
    with pytest.raises(ValueError, match="actuation_noise"):
        DriveConfig(actuation_noise=-0.1)


def test_pose_helpers() -> None:
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    p = start_pose([[1, 1], [1, 3]])
    assert (p.x, p.y, p.yaw) == pytest.approx((1, 1, math.pi / 2))
    q = offset_pose(p, 0.3, math.radians(10))  # 0.3 m to the left of a robot facing +y
    assert (q.x, q.y) == pytest.approx((0.7, 1.0))
    assert q.yaw == pytest.approx(math.pi / 2 + math.radians(10))
    with pytest.raises(ValueError, match="two waypoints"):
        start_pose([[0, 0]])


@pytest.mark.parametrize("seed", [0, 1])
def test_follower_drives_an_l_shaped_route_closely(seed: int) -> None:
    corner = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    follower = PathFollower(corner, speed=0.3)
    base = DiffDrive(start_pose(corner), DriveConfig(), np.random.default_rng(seed))
    poses = []
    for _ in range(1000):
        poses.append((base.pose.x, base.pose.y))
        if follower.done(base.pose):
            break
        base.step(follower.command(base.pose), 0.1)
    assert follower.done(base.pose)
    distance, _ = Polyline(corner).project(np.array(poses))
    assert distance.max() < 0.3  # corner cut of pure pursuit with a 0.4 m look-ahead
    assert np.hypot(*(np.array(poses[-1]) - corner[-1])) < 0.1
