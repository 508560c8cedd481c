"""The procedural MuJoCo worlds (gisthoming.sim.worlds): compile, routes, clearance, renders."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
mujoco = pytest.importorskip("mujoco")
pytest.importorskip("skimage")

from gisthoming.errors import ConfigError  # noqa: E402
from gisthoming.sim import textures  # noqa: E402
from gisthoming.sim.worlds import (  # noqa: E402
    SCENARIOS,
    World,
    build_world,
    lightings,
    route_length,
)

MIN_CLEARANCE_M = 0.35  # route centreline to any obstacle surface (the robot is ~0.4 m wide)
MIN_TURN_RADIUS_M = 0.5
EXPECTED_LENGTH_M = {"hallway": 12.0, "turn": 10.0, "tight": 5.0, "outdoor": 100.0}
LENGTH_TOLERANCE = 0.15
MAX_SPACING_M = 0.25
CAMERA_HEIGHT_M = 0.4
RENDER_W, RENDER_H = 160, 120  # small renders keep the suite quick on a CPU renderer
ROBOT_TOP_M = 0.6  # geoms entirely above this cannot touch the robot
GROUND_TOP_M = 0.03  # geoms entirely below this are floor coverings (walkway, shadows)
MIN_VIEW_STD = 15.0  # grey-level standard deviation of a view with visible structure
MIN_PLACE_DIFF = 12.0  # mean absolute grey difference between two places on a route


@pytest.fixture(scope="module")
def worlds() -> dict[str, World]:
    return {name: build_world(name) for name in SCENARIOS}


@pytest.fixture(scope="module")
def compiled(worlds: dict[str, World]) -> dict[str, tuple[Any, Any]]:
    out = {}
    for name, w in worlds.items():
        m = mujoco.MjModel.from_xml_string(w.mjcf, w.assets)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        out[name] = (m, d)
    return out


class Views:
    """Renders a compiled world from poses along its route (free camera, robot-like)."""

    def __init__(self, model: Any, data: Any) -> None:
        self.model, self.data = model, data
        self.renderer = mujoco.Renderer(model, RENDER_H, RENDER_W)

    def at(self, waypoints: np.ndarray, i: int) -> np.ndarray:
        """Grey levels (float) of the view from waypoint ``i`` along the route."""
        rgb = self.rgb(waypoints, i)
        return np.asarray(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), dtype=np.float64)

    def rgb(self, waypoints: np.ndarray, i: int) -> np.ndarray:
        i = int(np.clip(i, 0, len(waypoints) - 2))
        p, q = waypoints[i], waypoints[i + 1]
        yaw = math.atan2(q[1] - p[1], q[0] - p[0])
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        ahead = 0.5
        cam.lookat[:] = [p[0] + ahead * math.cos(yaw), p[1] + ahead * math.sin(yaw),
                         CAMERA_HEIGHT_M]
        cam.distance, cam.azimuth, cam.elevation = ahead, math.degrees(yaw), 0.0
        self.renderer.update_scene(self.data, camera=cam)
        return np.asarray(self.renderer.render())

    def close(self) -> None:
        self.renderer.close()


@pytest.fixture
def views(compiled: dict[str, tuple[Any, Any]]) -> Iterator[dict[str, Views]]:
    made: dict[str, Views] = {}

    class Lazy(dict[str, Views]):
        def __missing__(self, name: str) -> Views:
            made[name] = Views(*compiled[name])
            return made[name]

    yield Lazy()
    for v in made.values():
        v.close()


def _circumradii(p: np.ndarray) -> np.ndarray:
    a, b, c = p[:-2], p[1:-1], p[2:]
    ab, bc, ca = (np.linalg.norm(x, axis=1) for x in (b - a, c - b, a - c))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    safe = np.where(cross > 1e-12, cross, 1.0)
    return np.where(cross > 1e-12, ab * bc * ca / (2 * safe), np.inf)


def _densify(p: np.ndarray, step: float = 0.02) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], int(s[-1] / step) + 2)
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)


def _obstacle_clearances(model: Any, data: Any, route: np.ndarray) -> dict[str, float]:
    """Distance from the route to every colliding geom the robot could touch (from the model).

    Each geom's footprint is its bounding box in the geom frame (MuJoCo's ``geom_aabb``),
    turned by the geom's yaw: exact for boxes, conservative for cylinders and ellipsoids.
    """
    out = {}
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE or model.geom_contype[g] == 0:
            continue
        rot = data.geom_xmat[g].reshape(3, 3)
        assert abs(rot[2, 2]) > 1 - 1e-6, "static geoms turn about z only"
        centre = data.geom_xpos[g] + rot @ model.geom_aabb[g, :3]
        half = model.geom_aabb[g, 3:]
        if centre[2] + half[2] < GROUND_TOP_M or centre[2] - half[2] > ROBOT_TOP_M:
            continue
        local = (route - centre[:2]) @ rot[:2, :2]
        outside = np.maximum(np.abs(local) - half[:2], 0.0)
        out[model.geom(g).name] = float(np.linalg.norm(outside, axis=1).min())
    return out


# ----------------------------------------------------------------------------- documents


@pytest.mark.parametrize("name", SCENARIOS)
def test_compiles_with_both_loaders_and_holds_no_robot(
        name: str, worlds: dict[str, World], compiled: dict[str, tuple[Any, Any]]) -> None:
    w = worlds[name]
    m, _ = compiled[name]
    assert w.name == name and w.lighting == lightings(name)[0]
    assert w.mjcf.lstrip().startswith("<mujoco model=")
    spec_model = mujoco.MjSpec.from_string(w.mjcf, assets=w.assets).compile()
    assert spec_model.ngeom == m.ngeom
    assert m.nbody == 1 and m.ncam == 0 and m.nmocap == 0  # the environment only
    assert m.vis.quality.offsamples == 0
    assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (1280, 960)
    floor = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
             and m.geom_pos[g, 2] == 0.0]
    assert floor, "a floor plane at z = 0"
    static = [g for g in range(m.ngeom) if m.geom_contype[g]]
    assert all(m.geom_conaffinity[g] == 1 and m.geom_contype[g] == 1 for g in static)


@pytest.mark.parametrize("name", SCENARIOS)
def test_deterministic_under_a_seed(name: str, worlds: dict[str, World]) -> None:
    again = build_world(name, seed=0)
    other = build_world(name, seed=1)
    assert again.mjcf == worlds[name].mjcf
    assert again.assets == worlds[name].assets
    assert other.mjcf != worlds[name].mjcf
    assert other.assets != worlds[name].assets
    np.testing.assert_array_equal(other.waypoints, worlds[name].waypoints)  # same route


@pytest.mark.parametrize("name", SCENARIOS)
def test_assets_are_small_pngs_and_credited(name: str, worlds: dict[str, World]) -> None:
    w = worlds[name]
    referenced = set(re.findall(r'file\w*="([^"]+)"', w.mjcf))
    assert referenced == set(w.assets)
    for blob in w.assets.values():
        img = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and max(img.shape[:2]) <= textures.MAX_TEXTURE_PX
    names = set(re.findall(r'<texture name="([^"]+)"', w.mjcf))
    credits = {c.name: c for c in w.textures}
    assert set(credits) == names
    assert all(c.source and c.licence for c in credits.values())
    photos = [c for c in credits.values() if c.source.startswith("scikit-image data.")]
    assert photos, "real photographs are used"


def test_lightings_and_errors() -> None:
    assert lightings("outdoor") == ("afternoon", "morning")
    assert lightings("hallway") == ("indoor", "indoor")
    with pytest.raises(ConfigError, match="hallway"):
        build_world("corridor")
    with pytest.raises(ConfigError, match="hallway"):
        lightings("corridor")
    with pytest.raises(ConfigError, match="afternoon"):
        build_world("outdoor", lighting="indoor")
    with pytest.raises(ConfigError, match="indoor"):
        build_world("tight", lighting="morning")


def test_missing_scikit_image_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    textures._read_photo.cache_clear()
    monkeypatch.setitem(sys.modules, "skimage.data", None)
    try:
        with pytest.raises(textures.SimExtraMissingError, match=r"gisthoming\[sim\]"):
            textures.photo("brick")
    finally:
        textures._read_photo.cache_clear()


def test_world_generation_does_not_import_mujoco() -> None:
    code = ("import sys, gisthoming.sim; before = 'mujoco' in sys.modules; "
            "import gisthoming.sim.worlds; print(before or 'mujoco' not in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


# ----------------------------------------------------------------------------- routes


@pytest.mark.parametrize("name", SCENARIOS)
def test_route_length_spacing_and_turn_radius(name: str, worlds: dict[str, World]) -> None:
    wp = worlds[name].waypoints
    assert wp.dtype == np.float64 and wp.ndim == 2 and wp.shape[1] == 2
    expected = EXPECTED_LENGTH_M[name]
    assert abs(route_length(wp) - expected) <= LENGTH_TOLERANCE * expected
    steps = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    assert steps.min() > 0.0 and steps.max() <= MAX_SPACING_M
    assert _circumradii(wp).min() >= MIN_TURN_RADIUS_M * 0.98


def test_turn_has_one_sharp_left_turn(worlds: dict[str, World]) -> None:
    wp = worlds["turn"].waypoints
    heading = np.unwrap(np.arctan2(*np.diff(wp, axis=0).T[::-1]))
    assert heading[0] == pytest.approx(0.0, abs=1e-6)
    assert heading[-1] == pytest.approx(math.pi / 2, abs=0.02)
    turning = np.abs(np.diff(heading)) > 1e-3
    assert 0.5 < turning.sum() * 0.1 < 3.0  # the turn happens within a few metres


def test_tight_weaves(worlds: dict[str, World]) -> None:
    wp = worlds["tight"].waypoints
    heading = np.unwrap(np.arctan2(*np.diff(wp, axis=0).T[::-1]))
    turn = np.diff(heading)
    sign_changes = np.count_nonzero(np.diff(np.sign(turn[np.abs(turn) > 1e-3])))
    assert sign_changes >= 3  # left, right, left, right ...


# ----------------------------------------------------------------------------- clearance


@pytest.mark.parametrize("name", SCENARIOS)
def test_clearance_from_route_to_obstacles(name: str, worlds: dict[str, World],
                                           compiled: dict[str, tuple[Any, Any]]) -> None:
    m, d = compiled[name]
    clear = _obstacle_clearances(m, d, _densify(worlds[name].waypoints))
    assert clear, "the route passes obstacles"
    worst = min(clear, key=clear.__getitem__)
    assert clear[worst] >= MIN_CLEARANCE_M, f"{worst} is {clear[worst]:.3f} m from the route"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_tight_clearance_holds_for_other_seeds(seed: int) -> None:
    w = build_world("tight", seed=seed)
    m = mujoco.MjModel.from_xml_string(w.mjcf, w.assets)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert min(_obstacle_clearances(m, d, _densify(w.waypoints)).values()) >= MIN_CLEARANCE_M


def test_tight_is_tight(worlds: dict[str, World], compiled: dict[str, tuple[Any, Any]]) -> None:
    m, d = compiled["tight"]
    clear = _obstacle_clearances(m, d, _densify(worlds["tight"].waypoints))
    chairs = {n: c for n, c in clear.items() if n.startswith("chair_seat")}
    assert len(chairs) >= 4
    assert sum(c < MIN_CLEARANCE_M + 0.2 for c in clear.values()) >= 3  # close on several sides


# ----------------------------------------------------------------------------- renders


@pytest.mark.parametrize("name", SCENARIOS)
def test_renders_along_the_route_show_structure_and_differ(name: str, worlds: dict[str, World],
                                                           views: dict[str, Views]) -> None:
    wp = worlds[name].waypoints
    idx = np.linspace(0, len(wp) - 2, 4).astype(int)
    images = [views[name].at(wp, int(i)) for i in idx]
    for i, img in zip(idx, images, strict=True):
        assert img.std() > MIN_VIEW_STD, f"view at waypoint {i} is nearly blank"
        top, bottom = img[: RENDER_H // 3], img[-RENDER_H // 3:]
        assert abs(top.mean() - bottom.mean()) > 3 or top.std() > MIN_VIEW_STD / 2
    for a in range(len(images)):
        for b in range(a + 1, len(images)):
            diff = np.abs(images[a] - images[b]).mean()
            assert diff > MIN_PLACE_DIFF, f"views {idx[a]} and {idx[b]} look alike ({diff:.1f})"


def test_outdoor_morning_differs_from_afternoon_at_the_same_pose(
        worlds: dict[str, World], views: dict[str, Views]) -> None:
    afternoon = worlds["outdoor"]
    morning = build_world("outdoor", lighting="morning")
    assert morning.lighting == "morning"
    np.testing.assert_array_equal(morning.waypoints, afternoon.waypoints)

    assert _solids(morning) == _solids(afternoon)
    assert any('name="shadow_' in g for g in re.findall(r"<geom [^>]*>", afternoon.mjcf))
    m = mujoco.MjModel.from_xml_string(morning.mjcf, morning.assets)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    other = Views(m, d)
    try:
        for i in (30, 400):  # among the trees and beside the first building
            a = views["outdoor"].rgb(afternoon.waypoints, i).astype(np.float64)
            b = other.rgb(morning.waypoints, i).astype(np.float64)
            assert np.abs(a - b).mean() > 10.0
            sky_a, sky_b = a[: RENDER_H // 6], b[: RENDER_H // 6]
            blue_a = (sky_a[..., 2] - sky_a[..., 0]).mean()
            blue_b = (sky_b[..., 2] - sky_b[..., 0]).mean()
            assert blue_a > blue_b + 20.0  # a blue afternoon sky, a grey overcast morning
    finally:
        other.close()


def _solids(w: World) -> list[str]:
    """The geoms of a document, without the baked sun shadows (the geometry of the place)."""
    return [g for g in re.findall(r"<geom [^>]*>", w.mjcf) if 'name="shadow_' not in g]


def test_indoor_dim_is_the_same_place_darker(worlds: dict[str, World],
                                             views: dict[str, Views]) -> None:
    bright = worlds["hallway"]
    dim = build_world("hallway", lighting="indoor_dim")
    assert _solids(dim) == _solids(bright) and dim.mjcf != bright.mjcf
    m = mujoco.MjModel.from_xml_string(dim.mjcf, dim.assets)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    other = Views(m, d)
    try:
        a = views["hallway"].at(bright.waypoints, 40)
        b = other.at(dim.waypoints, 40)
        assert b.mean() < 0.9 * a.mean()
    finally:
        other.close()
