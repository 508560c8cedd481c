"""Route endings of the built-in worlds (``build_world(..., ending=...)``): wall, doorway, open.

Every ending keeps the route and the clearance; what lies ahead of the last waypoint differs,
measured with rays cast straight ahead (MuJoCo's ``mj_ray``) and with the robot's camera.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
mujoco = pytest.importorskip("mujoco")
pytest.importorskip("skimage")

from gisthoming.errors import ConfigError  # noqa: E402
from gisthoming.sim.engine import ROBOT_BODY, CameraConfig, Pose, SceneSource, Simulator  # noqa: E402
from gisthoming.sim.experiment import builtin_scenes  # noqa: E402
from gisthoming.sim.worlds import ENDINGS, SCENARIOS, World, build_world  # noqa: E402

MIN_CLEARANCE_M = 0.35  # route centreline to any obstacle surface
ROBOT_TOP_M = 0.6  # geoms entirely above this cannot touch the robot
GROUND_TOP_M = 0.03  # geoms entirely below this are floor coverings
RAY_BACK_M = 0.5  # rays start this far before the last waypoint ...
RAY_SIDE_M = 0.85  # ... on the route's line and this far to either side of it
RAY_Z_M = 1.2  # below a doorway's lintel, above the furniture
VIEW_BACK_M = 1.5  # the camera looks at the end from this far before the last waypoint
MIN_VIEW_DIFF = 5.0  # mean absolute grey difference from the corridor ending's view
FAR_M = 10.0
CAMERA = CameraConfig(width=160, height=120)


@dataclass(frozen=True)
class Probe:
    """What lies ahead of one world's last waypoint."""

    world: World
    rays: tuple[float, float, float]  # ahead along the route's line, its left, its right (m)
    view: np.ndarray  # grey levels (float) of the robot's camera VIEW_BACK_M before the end
    collides_at_end: bool  # the robot touches something on any of the last 10 waypoints
    clearances: dict[str, float]  # route to every geom the robot could touch (m)


_cache: dict[tuple[str, str], Probe] = {}


def probe(name: str, ending: str) -> Probe:
    if (name, ending) not in _cache:
        _cache[name, ending] = _probe(build_world(name, ending=ending))
    return _cache[name, ending]


def _probe(w: World) -> Probe:
    scene = SceneSource(name=w.name, waypoints=w.waypoints, mjcf=w.mjcf, assets=w.assets,
                        lighting=w.lighting)
    with Simulator(scene, CAMERA) as sim:
        p, q = w.waypoints[-2], w.waypoints[-1]
        yaw = math.atan2(q[1] - p[1], q[0] - p[0])
        ahead, left = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw),
                                                                            math.cos(yaw)])
        robot = sim.model.body(ROBOT_BODY).id
        rays = []
        for side in (0.0, RAY_SIDE_M, -RAY_SIDE_M):
            start = q - RAY_BACK_M * ahead + side * left
            hit = np.zeros(1, np.int32)
            d = mujoco.mj_ray(sim.model, sim.data, np.array([*start, RAY_Z_M]),
                              np.array([*ahead, 0.0]), None, 1, robot, hit)
            rays.append(math.inf if d < 0 else float(d))
        collides = False
        for a, b in zip(w.waypoints[-11:-1], w.waypoints[-10:], strict=True):
            sim.set_pose(Pose(float(b[0]), float(b[1]), math.atan2(b[1] - a[1], b[0] - a[0])))
            collides = collides or sim.collides()
        before = q - VIEW_BACK_M * ahead
        sim.set_pose(Pose(float(before[0]), float(before[1]), yaw))
        view = cv2.cvtColor(sim.render(), cv2.COLOR_BGR2GRAY).astype(np.float64)
        clearances = _clearances(sim.model, sim.data, robot, w.waypoints)
    return Probe(w, (rays[0], rays[1], rays[2]), view, collides, clearances)


def _clearances(m: Any, d: Any, robot: int, route: np.ndarray) -> dict[str, float]:
    """Distance from the (densified) route to each colliding geom's turned bounding box."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], int(s[-1] / 0.02) + 2)
    dense = np.stack([np.interp(t, s, route[:, 0]), np.interp(t, s, route[:, 1])], axis=1)
    out = {}
    for g in range(m.ngeom):
        if (m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE or m.geom_contype[g] == 0
                or m.geom_bodyid[g] == robot):
            continue
        rot = d.geom_xmat[g].reshape(3, 3)
        centre = d.geom_xpos[g] + rot @ m.geom_aabb[g, :3]
        half = m.geom_aabb[g, 3:]
        if centre[2] + half[2] < GROUND_TOP_M or centre[2] - half[2] > ROBOT_TOP_M:
            continue
        local = (dense - centre[:2]) @ rot[:2, :2]
        outside = np.maximum(np.abs(local) - half[:2], 0.0)
        out[m.geom(g).name] = float(np.linalg.norm(outside, axis=1).min())
    return out


OTHER_ENDINGS = [e for e in ENDINGS if e != "corridor"]
CASES = [(n, e) for n in SCENARIOS for e in OTHER_ENDINGS]


def test_unknown_ending_is_a_config_error_listing_the_choices() -> None:
    with pytest.raises(ConfigError, match="unknown ending 'cliff': choose one of corridor, "
                                          "wall, doorway, open"):
        build_world("hallway", ending="cliff")
    with pytest.raises(ConfigError, match="unknown ending"):
        builtin_scenes("turn", ending="Wall")


@pytest.mark.parametrize("name", SCENARIOS)
def test_corridor_is_the_default_and_the_world_as_before(name: str) -> None:
    default, corridor = build_world(name), build_world(name, ending="corridor")
    assert corridor.mjcf == default.mjcf and corridor.assets == default.assets
    assert corridor.description == default.description and corridor.ending == "corridor"
    assert np.array_equal(corridor.waypoints, default.waypoints)


@pytest.mark.parametrize(("name", "ending"), CASES)
def test_ending_keeps_the_route_and_the_clearance(name: str, ending: str) -> None:
    p, base = probe(name, ending), build_world(name)
    assert p.world.ending == ending and ending in p.world.description
    assert np.array_equal(p.world.waypoints, base.waypoints)
    assert p.world.mjcf != base.mjcf
    mujoco.MjSpec.from_string(p.world.mjcf, assets=p.world.assets).compile()
    near = {g: c for g, c in p.clearances.items() if c < MIN_CLEARANCE_M - 1e-6}
    assert not near, f"{name}/{ending}: too close to the route: {near}"
    assert not p.collides_at_end


@pytest.mark.parametrize("name", SCENARIOS)
def test_what_lies_ahead_of_the_last_waypoint(name: str) -> None:
    """Wall: 0.7 m ahead; doorway: jambs either side, a room through it; open: nothing near."""
    corridor, wall, doorway, opened = (probe(name, e) for e in ENDINGS)
    face = RAY_BACK_M + 0.7
    assert all(abs(r - face) < 0.1 for r in wall.rays), wall.rays
    centre, *sides = doorway.rays
    assert centre > 2.0 and all(r < RAY_BACK_M for r in sides), doorway.rays
    assert all(r > FAR_M for r in opened.rays), opened.rays
    if name != "outdoor":  # indoors the corridor (or the room) goes on a few metres
        assert all(2.0 < r < FAR_M for r in corridor.rays), corridor.rays
    for p in (wall, doorway, opened):
        diff = float(np.abs(p.view - corridor.view).mean())
        assert diff > MIN_VIEW_DIFF, f"{name}/{p.world.ending}: the view differs by {diff:.1f}"


def test_builtin_scenes_build_both_lightings_with_the_ending() -> None:
    teach, repeat = builtin_scenes("outdoor", ending="wall", length_m=5.0)
    wall = build_world("outdoor", ending="wall")
    assert teach.mjcf == wall.mjcf and "garden_wall" in repeat.mjcf
    assert teach.lighting == "afternoon" and repeat.lighting == "morning"
    assert len(teach.waypoints) < len(wall.waypoints)  # --length still cuts the route
