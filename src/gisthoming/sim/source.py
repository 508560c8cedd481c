"""The simulator as a frame source: ``sim:SCENARIO[@LIGHTING][#SEED]``.

``open_source("sim:hallway")`` drives the robot along the scenario's waypoints under the
ground-truth path follower and yields the camera frames, so every command that takes a source
works on the simulator: ``gisthoming teach sim:outdoor -o park.route``, then
``gisthoming repeat park.route sim:outdoor@morning`` (an open-loop replay of the same drive
under the other lighting; closed-loop repeats are ``gisthoming simulate``).

Frames carry the simulated time as ``timestamp`` and the follower's command as
``forward_speed`` / ``turn_rate``. :func:`gisthoming.sources.open_source` finds :func:`open_sim`
through the ``sim`` entry point of the ``gisthoming.sources`` group. Importing this module does
not import MuJoCo.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from gisthoming.errors import SourceError
from gisthoming.sim.engine import CameraConfig, SceneSource
from gisthoming.sim.robot import DiffDrive, DriveConfig, PathFollower, start_pose
from gisthoming.sources import BaseSource, Frame


class SimulatedDrive(BaseSource):
    """Frames of a ground-truth-controlled drive along a scene's waypoints.

    Parameters
    ----------
    scene : SceneSource
    camera : CameraConfig, optional
    drive : DriveConfig, optional
    speed : float
        Forward speed in m/s.
    seed : int
        Seeds the actuation noise.
    """

    def __init__(self, scene: SceneSource, *, camera: CameraConfig | None = None,
                 drive: DriveConfig | None = None, speed: float = 0.3, seed: int = 0) -> None:
        self.scene = scene
        self.camera = camera or CameraConfig()
        self.drive = drive or DriveConfig()
        self.speed = speed
        self.seed = seed
        length = PathFollower(scene.waypoints).path.length
        self._frames = int(length / (speed / self.camera.rate_hz)) + 1  # approximate
        self.length = self._frames
        self.description = (f"simulated drive through {scene.name!r} ({scene.lighting}), "
                            f"{length:.1f} m")

    def __iter__(self) -> Iterator[Frame]:
        """Drive and yield one frame per camera tick until the end of the route."""
        from gisthoming.sim.engine import Simulator

        self._check_open()
        follower = PathFollower(self.scene.waypoints, speed=self.speed)
        base = DiffDrive(start_pose(self.scene.waypoints), self.drive,
                         np.random.default_rng((self.seed, 0)))
        dt = 1.0 / self.camera.rate_hz
        with Simulator(self.scene, self.camera) as sim:
            for k in range(4 * self._frames + 100):
                pose = base.pose
                sim.set_pose(pose)
                command = follower.command(pose)
                yield Frame(sim.render(), k, timestamp=k * dt, forward_speed=command.linear,
                            turn_rate=command.angular)
                if follower.done(pose):
                    return
                base.step(command, dt)


def open_sim(rest: str) -> SimulatedDrive:
    """Opener of ``sim:SCENARIO[@LIGHTING][#SEED]`` (entry point of ``gisthoming.sources``)."""
    from gisthoming.errors import ConfigError
    from gisthoming.sim.worlds import SCENARIOS, build_world

    text, _, seed_text = rest.partition("#")
    name, _, lighting = text.partition("@")
    try:
        seed = int(seed_text) if seed_text else 0
    except ValueError:
        raise SourceError(f"bad seed {seed_text!r} in sim:{rest} (expected an integer)") from None
    if name not in SCENARIOS:
        raise SourceError(f"unknown scenario {name!r} in sim:{rest} "
                          f"(expected one of {', '.join(SCENARIOS)})")
    try:
        w = build_world(name, seed=seed, lighting=lighting or None)
    except ConfigError as exc:
        raise SourceError(f"sim:{rest}: {exc}") from None
    scene = SceneSource(name=name, waypoints=w.waypoints, mjcf=w.mjcf, assets=w.assets,
                        lighting=w.lighting)
    return SimulatedDrive(scene, seed=seed)
