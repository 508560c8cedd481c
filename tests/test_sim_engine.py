"""The MuJoCo side: robot injection, camera, collisions, user worlds and route files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from gisthoming.sim.engine import (
    CameraConfig,
    SceneSource,
    Simulator,
    read_route_csv,
    user_scene,
)
from gisthoming.sim.errors import SimulationError
from gisthoming.sim.robot import Pose

# A red box 3 m ahead on +x, a blue one 3 m to the left (+y); grey floor.
WORLD = """
<mujoco model="probe">
  <visual><quality offsamples="0"/><headlight ambient=".6 .6 .6" diffuse=".4 .4 .4"/></visual>
  <worldbody>
    <geom type="plane" size="10 10 .1" rgba=".5 .5 .5 1"/>
    <geom name="red" type="box" pos="3 0 .5" size=".3 1 .5" rgba="1 0 0 1"/>
    <geom name="blue" type="box" pos="0 3 .5" size="1 .3 .5" rgba="0 0 1 1"/>
  </worldbody>
</mujoco>
"""
SMALL = CameraConfig(width=160, height=120, hfov_deg=60.0)


@pytest.fixture(scope="module")
def sim() -> Simulator:
    scene = SceneSource(name="probe", waypoints=np.array([[0.0, 0.0], [1.0, 0.0]]), mjcf=WORLD)
    with Simulator(scene, SMALL) as s:
        yield s


def _centre_bgr(image: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    return image[h // 2 - 5 : h // 2 + 5, w // 2 - 5 : w // 2 + 5].reshape(-1, 3).mean(axis=0)


def test_camera_looks_along_the_robot_heading(sim: Simulator) -> None:
    sim.set_pose(Pose(0.0, 0.0, 0.0))
    img = sim.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    b, _, r = _centre_bgr(img)
    assert r > 150 and r > b + 100  # the red box ahead, in BGR order
    sim.set_pose(Pose(0.0, 0.0, math.pi / 2))  # turned left: the blue box
    b, _, r = _centre_bgr(sim.render())
    assert b > 150 and b > r + 100


def test_turning_left_moves_the_scene_right_in_the_image(sim: Simulator) -> None:
    sim.set_pose(Pose(0.0, 0.0, 0.0))
    red0 = np.nonzero(sim.render()[60, :, 2] > 150)[0]
    sim.set_pose(Pose(0.0, 0.0, math.radians(10)))
    red1 = np.nonzero(sim.render()[60, :, 2] > 150)[0]
    assert red1.mean() > red0.mean() + 10  # content shifts towards +x (right)


def test_field_of_view() -> None:
    cam = CameraConfig(width=640, height=480, hfov_deg=60.0)
    assert cam.vfov_deg == pytest.approx(46.83, abs=0.01)
    with pytest.raises(ValueError, match="width"):
        CameraConfig(width=8)
    with pytest.raises(ValueError, match="hfov"):
        CameraConfig(hfov_deg=0)


def test_collision_with_obstacles(sim: Simulator) -> None:
    sim.set_pose(Pose(0.0, 0.0, 0.0))
    assert not sim.collides()
    sim.set_pose(Pose(2.6, 0.0, 0.0))  # base (0.22 m half length) overlaps the red box
    assert sim.collides()
    sim.set_pose(Pose(2.45, 0.0, 0.0))
    assert not sim.collides()


def test_footprints_outline_the_boxes(sim: Simulator) -> None:
    shapes = sim.footprints()
    assert len(shapes) == 2 and all(f.kind == "polygon" for f in shapes)
    red = next(f for f in shapes if f.rgb[0] > 0.9)
    np.testing.assert_allclose(red.points.min(axis=0), [2.7, -1.0], atol=1e-9)
    np.testing.assert_allclose(red.points.max(axis=0), [3.3, 1.0], atol=1e-9)


def test_bad_world_text_is_a_clear_error() -> None:
    scene = SceneSource(name="broken", waypoints=np.zeros((2, 2)), mjcf="<mujoco><worldbody>")
    with pytest.raises(SimulationError, match="cannot build world 'broken'"):
        Simulator(scene, SMALL)


def test_user_world_and_route_files(tmp_path: Path) -> None:
    world = tmp_path / "probe.xml"
    world.write_text(WORLD)
    route = tmp_path / "route.csv"
    route.write_text("x,y\n0,0\n# a comment\n1.5, 0\n1.5,1\n")
    scene = user_scene(world, route)
    np.testing.assert_allclose(scene.waypoints, [[0, 0], [1.5, 0], [1.5, 1]])
    with Simulator(scene, SMALL) as s:
        s.set_pose(Pose(0.0, 0.0, 0.0))
        assert _centre_bgr(s.render())[2] > 150


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x,y\n0,0\n", "at least two distinct"),
        ("0,0\n0,0\n", "at least two distinct"),
        ("0,0\n1,zz\n", "line 2: expected 'x, y'"),
        ("0,0\n1\n", "line 2"),
        ("0,0\n1,nan\n", "line 2: expected two finite numbers"),
        ("", "at least two distinct"),
    ],
)
def test_bad_route_files(tmp_path: Path, text: str, message: str) -> None:
    route = tmp_path / "route.csv"
    route.write_text(text)
    with pytest.raises(SimulationError, match=message):
        read_route_csv(route)


def test_missing_files(tmp_path: Path) -> None:
    with pytest.raises(SimulationError, match="cannot read route"):
        read_route_csv(tmp_path / "none.csv")
    (tmp_path / "r.csv").write_text("0,0\n1,0\n")
    with pytest.raises(SimulationError, match="no such world file"):
        user_scene(tmp_path / "none.xml", tmp_path / "r.csv")
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><geom type='nonsense'/></worldbody>"
                                      "</mujoco>")
    with pytest.raises(SimulationError, match=r"bad\.xml"):
        Simulator(user_scene(tmp_path / "bad.xml", tmp_path / "r.csv"), SMALL)


def test_band_rows_cover_the_working_image_and_are_centred() -> None:
    from gisthoming.config import ImageConfig
    from gisthoming.preprocess import crop_for
    from gisthoming.sim.engine import band_rows

    for cam in (CameraConfig(), SMALL, CameraConfig(width=320, height=240),
                CameraConfig(width=640, height=360)):
        top, bottom = band_rows(cam, ImageConfig())
        crop = crop_for((cam.width, cam.height), ImageConfig())
        used = round(ImageConfig().height / crop.scale)
        assert top == cam.height - bottom  # centred on the optical axis
        assert top <= crop.y0 and crop.y0 + used <= bottom
        assert bottom - top <= used + 2  # and no more than that


def test_a_band_render_is_the_full_render_there_and_black_elsewhere() -> None:
    from gisthoming.config import ImageConfig
    from gisthoming.preprocess import working_image
    from gisthoming.sim.engine import band_rows

    cam = CameraConfig(width=320, height=240, hfov_deg=60.0)
    rows = band_rows(cam, ImageConfig())
    scene = SceneSource(name="probe", waypoints=np.array([[0.0, 0.0], [1.0, 0.0]]), mjcf=WORLD)
    with Simulator(scene, cam) as full, Simulator(scene, cam, rows=rows) as band:
        for pose in (Pose(0.0, 0.0, 0.0), Pose(0.5, 0.2, 0.4), Pose(-1.0, 0.5, 1.2)):
            full.set_pose(pose)
            band.set_pose(pose)
            a, b = full.render(), band.render()
            assert b.shape == a.shape
            assert not b[: rows[0]].any() and not b[rows[1]:].any()
            inside = np.abs(a[rows[0]:rows[1]].astype(int) - b[rows[0]:rows[1]])
            # The same rays: pixels agree but for a grey level of rounding here and there.
            assert inside.mean() < 0.2 and (inside <= 1).mean() > 0.99
            wa, _ = working_image(a, ImageConfig())
            wb, _ = working_image(b, ImageConfig())
            assert np.abs(wa - wb).mean() < 0.2


def _drawn(sim: Simulator) -> set[str]:
    """Names of the geoms in the renderer's last scene."""
    scene = sim.renderer.scene
    return {sim.model.geom(int(scene.geoms[i].objid)).name for i in range(scene.ngeom)
            if scene.geoms[i].objtype == 5}  # mjOBJ_GEOM


def test_culling_draws_only_geoms_in_view_and_changes_no_pixel() -> None:
    from gisthoming.config import ImageConfig
    from gisthoming.sim.engine import band_rows

    cam = CameraConfig(width=320, height=240, hfov_deg=60.0)
    scene = SceneSource(name="probe", waypoints=np.array([[0.0, 0.0], [1.0, 0.0]]), mjcf=WORLD)
    for rows in (None, band_rows(cam, ImageConfig())):
        with (Simulator(scene, cam, rows=rows) as culled,
              Simulator(scene, cam, rows=rows, cull=False) as full):
            # Yaws every 5 degrees from two places: the boxes enter and leave the view's edges.
            for x, y in ((0.0, 0.0), (1.5, 1.0)):
                for yaw in np.radians(np.arange(0, 360, 5)):
                    pose = Pose(x, y, float(yaw))
                    culled.set_pose(pose)
                    full.set_pose(pose)
                    assert np.array_equal(culled.render(), full.render()), (x, y, yaw)
            culled.set_pose(Pose(0.0, 0.0, 0.0))  # the red box ahead, the blue one at 90 deg
            culled.render()
            full.set_pose(Pose(0.0, 0.0, 0.0))
            full.render()
            assert "red" in _drawn(culled) and "blue" not in _drawn(culled)
            assert {"red", "blue"} <= _drawn(full)
            culled.set_pose(Pose(0.0, 0.0, math.pi / 2))
            culled.render()
            assert "blue" in _drawn(culled) and "red" not in _drawn(culled)
            # The model's groups are left as they were.
            assert not culled.model.geom_group.any()


def test_a_band_must_be_centred_in_the_frame() -> None:
    scene = SceneSource(name="probe", waypoints=np.array([[0.0, 0.0], [1.0, 0.0]]), mjcf=WORLD)
    for rows in ((0, 100), (10, 130), (60, 60)):
        with pytest.raises(ValueError, match="centred"):
            Simulator(scene, SMALL, rows=rows)
