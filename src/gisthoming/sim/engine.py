"""The MuJoCo side of the simulator: a world with a robot and its forward camera.

The robot is a mocap body added to the world's MJCF with :class:`mujoco.MjSpec`: its pose is
set from :class:`~gisthoming.sim.robot.DiffDrive` every step (the base's motion is kinematic),
MuJoCo renders the camera off-screen and reports geometric contact of the robot's footprint with
the world (:meth:`Simulator.collides`).

Rendering is headless: ``MUJOCO_GL`` is set to ``egl`` (or ``osmesa`` when only OSMesa is
installed) before MuJoCo is imported, unless the user already set it. On Debian/Ubuntu EGL needs
``libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri``; OSMesa needs ``libosmesa6``.

Convention: camera images are BGR uint8, shape (height, width, 3), as OpenCV gives them; the
camera looks along the robot's heading, level with the floor.
"""

from __future__ import annotations

import csv
import ctypes.util
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import ImageConfig
from gisthoming.preprocess import crop_for
from gisthoming.sim.errors import SimulationError
from gisthoming.sim.robot import Pose
from gisthoming.sim.scoring import Polyline

FloatArray = NDArray[np.float64]

ROBOT_BODY = "gisthoming_robot"
ROBOT_CAMERA = "gisthoming_camera"
ROBOT_HALF_SIZE = (0.22, 0.2, 0.1)  # m: base box half extents (x forward, y left, z up)
ROBOT_BASE_Z = 0.13  # m: height of the base box's centre
CONTACT_MARGIN_M = 0.0
CAMERA_QUAT = (-0.5, -0.5, 0.5, 0.5)  # (w, x, y, z)
#: The geom group a culled geom is moved to while the scene is gathered (hidden by default).
HIDDEN_GROUP = 5


@dataclass(frozen=True)
class CameraConfig:
    """The robot's forward camera (default close to the thesis's 640x480 Dragonfly).

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    hfov_deg : float
        Horizontal field of view.
    height_m : float
        Height of the optical centre above the floor.
    forward_m : float
        Distance of the camera ahead of the base's centre.
    rate_hz : float
        Frames per second of simulated time (one gisthoming step per frame).
    """

    width: int = 640
    height: int = 480
    hfov_deg: float = 60.0
    height_m: float = 0.4
    forward_m: float = 0.15
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 16 <= v <= 4096):
                raise ValueError(f"camera {name} must be an integer in 16..4096, got {v!r}")
        if not 1.0 <= self.hfov_deg <= 170.0:
            raise ValueError(f"camera hfov_deg must be in 1..170, got {self.hfov_deg!r}")
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ValueError(f"camera rate_hz must be > 0, got {self.rate_hz!r}")

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view (MuJoCo's ``fovy``) for square pixels."""
        half = math.atan(math.tan(math.radians(self.hfov_deg) / 2) * self.height / self.width)
        return math.degrees(2 * half)


@dataclass(frozen=True)
class Footprint:
    """A geom's outline seen from above.

    Attributes
    ----------
    kind : str
        ``"polygon"`` (``points`` are its corners, shape (k, 2)) or ``"circle"`` (``points``
        is the centre, shape (1, 2), with ``radius``).
    points : ndarray
    radius : float
    rgb : tuple of float
        Colour in 0..1 (textured geoms report their material-less colour).
    """

    kind: str
    points: FloatArray
    radius: float
    rgb: tuple[float, ...]


def choose_gl_backend() -> str:
    """Set ``MUJOCO_GL`` for headless rendering (``egl``, else ``osmesa``) unless already set.

    Must run before MuJoCo is imported. Returns the backend.

    Raises
    ------
    SimulationError
        If neither EGL nor OSMesa is installed and ``MUJOCO_GL`` is unset.
    """
    if "MUJOCO_GL" not in os.environ:
        if ctypes.util.find_library("EGL"):
            os.environ["MUJOCO_GL"] = "egl"
        elif ctypes.util.find_library("OSMesa"):
            os.environ["MUJOCO_GL"] = "osmesa"
        else:
            raise SimulationError(
                "no headless OpenGL found for MuJoCo: install EGL (Debian/Ubuntu: apt-get install "
                "libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri) or OSMesa (libosmesa6), or set "
                "MUJOCO_GL"
            )
    backend = os.environ["MUJOCO_GL"].lower()
    if backend == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return backend


def import_mujoco() -> ModuleType:
    """Import MuJoCo with a headless GL backend, or raise :class:`SimulationError` saying how."""
    choose_gl_backend()
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise SimulationError(
            f"the simulator needs MuJoCo: pip install 'gisthoming[sim]' ({exc})"
        ) from exc
    module: ModuleType = mujoco
    return module


@dataclass(frozen=True)
class SceneSource:
    """Where a world comes from: MJCF text with in-memory assets, or an MJCF file.

    Attributes
    ----------
    name : str
    waypoints : ndarray, shape (n, 2)
        The route to teach, metres.
    mjcf : str
        MJCF text (used when ``path`` is None).
    assets : dict of str to bytes
        Files the text refers to.
    path : Path or None
        An MJCF file (its relative file references resolve next to it).
    lighting : str
    """

    name: str
    waypoints: FloatArray
    mjcf: str = ""
    assets: dict[str, bytes] | None = None
    path: Path | None = None
    lighting: str = ""


def read_route_csv(path: str | os.PathLike[str]) -> FloatArray:
    """Read waypoints from a CSV file of ``x, y`` rows (metres; a header row is allowed).

    Returns
    -------
    ndarray of float64, shape (n, 2)

    Raises
    ------
    SimulationError
        If the file is missing, has a malformed row, or fewer than two distinct points.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SimulationError(f"cannot read route {p}: {exc.strerror}") from exc
    except UnicodeDecodeError:
        raise SimulationError(f"route {p} is not a text CSV file") from None
    rows: list[tuple[float, float]] = []
    for n, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row if c.strip()]
        if not cells or cells[0].startswith("#"):
            continue
        try:
            x, y = (float(c) for c in cells[:2])
        except ValueError:
            if not rows and n == 1:
                continue  # header
            raise SimulationError(
                f"route {p} line {n}: expected 'x, y' in metres, got {row}"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise SimulationError(f"route {p} line {n}: expected two finite numbers x, y")
        rows.append((x, y))
    points = np.asarray(rows, dtype=np.float64).reshape(-1, 2)
    if len(points) < 2 or Polyline(points).length <= 0:
        raise SimulationError(f"route {p} needs at least two distinct waypoints (x, y rows)")
    return points


def user_scene(world: str | os.PathLike[str], route: str | os.PathLike[str]) -> SceneSource:
    """A user's world: an MJCF file (environment only) and a waypoint CSV file."""
    path = Path(world)
    if not path.is_file():
        raise SimulationError(f"no such world file: {path}")
    return SceneSource(name=path.stem, waypoints=read_route_csv(route), path=path,
                       lighting="as in the file")


def band_rows(camera: CameraConfig, image: ImageConfig) -> tuple[int, int]:
    """The camera rows ``[top, bottom)`` the working image is made from, centred.

    The band of the frame that :func:`~gisthoming.preprocess.working_image` cuts, widened to
    be symmetric about the optical axis (so a camera with the same focal length and a narrower
    vertical field of view renders exactly those rows).
    """
    crop = crop_for((camera.width, camera.height), image)
    rows = round(image.height / crop.scale)  # as working_image cuts them
    y0 = int(crop.y0)
    y1 = min(camera.height, y0 + rows)
    top = max(0, min(y0, camera.height - y1))
    return top, camera.height - top


class Simulator:
    """A compiled world with the robot; renders the camera at the robot's pose.

    Parameters
    ----------
    scene : SceneSource
    camera : CameraConfig, optional
    rows : (int, int), optional
        Render only the camera rows ``[top, bottom)`` (centred on the optical axis, as
        :func:`band_rows` gives them): :meth:`render` still returns the full frame, black
        outside the band. The rows are the pixels a full render has there, in less time.
    cull : bool
        Leave out of each render the geoms whose bounding spheres lie wholly outside the
        camera's view (the same pixels: a CPU renderer pays for every geom it is given, seen
        or not). False draws every geom, for comparison.

    Raises
    ------
    SimulationError
        If MuJoCo is missing, the MJCF does not compile, or no renderer can be made.
    """

    def __init__(self, scene: SceneSource, camera: CameraConfig | None = None, *,
                 rows: tuple[int, int] | None = None, cull: bool = True) -> None:
        self.mujoco: Any = import_mujoco()
        mj = self.mujoco
        self.scene = scene
        self.camera = camera or CameraConfig()
        height = self.camera.height
        if rows is None:
            rows = (0, height)
        top, bottom = rows
        if not (0 <= top < bottom <= height and top == height - bottom):
            raise ValueError(f"rows must be a band [top, bottom) centred in 0..{height}, "
                             f"got {rows}")
        self.rows = (top, bottom)
        try:
            if scene.path is not None:
                spec = mj.MjSpec.from_file(str(scene.path))
            else:
                spec = mj.MjSpec.from_string(scene.mjcf, assets=scene.assets or {})
            self._add_robot(spec)
            self.model = spec.compile()
        except (ValueError, RuntimeError, OSError) as exc:
            where = scene.path or f"world {scene.name!r}"
            raise SimulationError(f"cannot build {where}: {exc}") from exc
        self.data = mj.MjData(self.model)
        self._mocap = int(self.model.body(ROBOT_BODY).mocapid[0])
        try:
            self.renderer = mj.Renderer(self.model, bottom - top, self.camera.width)
        except Exception as exc:  # GL context creation fails with several exception types
            raise SimulationError(
                f"cannot start MuJoCo's off-screen renderer (MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL')}): {exc}"
            ) from exc
        self._obstacles = self._static_obstacles()
        self._camera_id = int(self.model.camera(ROBOT_CAMERA).id)
        self._groups = self.model.geom_group.copy()
        # Planes have no bounding sphere (rbound 0): they are always drawn.
        self._always = (self.model.geom_rbound <= 0) if cull else None
        # The view frustum's half-angle tangents, and each geom's reach (its bounding radius
        # with a margin for rounding) scaled for the distance to the side planes.
        self._tan_y = math.tan(math.radians(float(self.model.cam_fovy[self._camera_id])) / 2)
        self._tan_x = self._tan_y * self.camera.width / (bottom - top)
        self._reach = self.model.geom_rbound * 1.01 + 1e-3
        self.pose = Pose(0.0, 0.0, 0.0)

    def _add_robot(self, spec: Any) -> None:
        mj = self.mujoco
        cam = self.camera
        top, bottom = self.rows
        spec.visual.global_.offwidth = cam.width  # a larger buffer costs time per frame
        spec.visual.global_.offheight = bottom - top
        spec.option.disableflags |= mj.mjtDisableBit.mjDSBL_FILTERPARENT
        body = spec.worldbody.add_body(name=ROBOT_BODY, mocap=True)
        body.add_geom(name=f"{ROBOT_BODY}_base", type=mj.mjtGeom.mjGEOM_BOX,
                      size=list(ROBOT_HALF_SIZE), pos=[0, 0, ROBOT_BASE_Z],
                      rgba=[0.15, 0.15, 0.18, 1])
        # Camera axes in the body frame: x = robot's right (0,-1,0), y = up (0,0,1), looking
        # along -z = forward (+x): the rotation with those columns as a quaternion.
        # The band's vertical field of view at the full frame's focal length.
        half = math.atan(math.tan(math.radians(cam.vfov_deg) / 2) * (bottom - top) / cam.height)
        body.add_camera(name=ROBOT_CAMERA, pos=[cam.forward_m, 0, cam.height_m],
                        quat=CAMERA_QUAT, fovy=math.degrees(2 * half))

    def _static_obstacles(self) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        """Geoms the robot can hit: ids, xy centres (k, 2) and bounding radii (k,)."""
        mj, m = self.mujoco, self.model
        mj.mj_forward(m, self.data)
        robot = self.model.body(ROBOT_BODY).id
        ids = [
            g for g in range(m.ngeom)
            if m.geom_bodyid[g] != robot and m.geom_type[g] != mj.mjtGeom.mjGEOM_PLANE
            and (m.geom_contype[g] or m.geom_conaffinity[g])
            and self.data.geom_xpos[g][2] - m.geom_rbound[g] < 2 * ROBOT_BASE_Z
        ]
        idx = np.asarray(ids, dtype=np.int64)
        return idx, self.data.geom_xpos[idx, :2].copy(), m.geom_rbound[idx].copy()

    def footprints(self, max_height_m: float = 1.5, min_top_m: float = 0.05) -> list[Footprint]:
        """Outlines in the x-y plane of the geoms between ``min_top_m`` and ``max_height_m``.

        For top-down plots: boxes as rotated rectangles, everything else as circles of the
        geom's horizontal extent (upright). Planes, flat floor pieces (top below ``min_top_m``:
        paths, rugs), visual-only geoms (no collision) and the robot are left out.
        """
        mj, m, d = self.mujoco, self.model, self.data
        robot = m.body(ROBOT_BODY).id
        out: list[Footprint] = []
        for g in range(m.ngeom):
            kind = m.geom_type[g]
            visual_only = not (m.geom_contype[g] or m.geom_conaffinity[g])  # e.g. painted shadows
            if m.geom_bodyid[g] == robot or kind == mj.mjtGeom.mjGEOM_PLANE or visual_only:
                continue
            size = m.geom_size[g]
            centre = d.geom_xpos[g]
            rot = d.geom_xmat[g].reshape(3, 3)
            if kind == mj.mjtGeom.mjGEOM_BOX:
                half_z = float(np.abs(rot[2]) @ size)
                if centre[2] - half_z > max_height_m or centre[2] + half_z < min_top_m:
                    continue
                corners = np.array([[sx, sy, 0.0] for sx, sy in
                                    ((-1, -1), (1, -1), (1, 1), (-1, 1))]) * size
                xy = (corners @ rot.T)[:, :2] + centre[:2]
                out.append(Footprint("polygon", xy, 0.0, tuple(m.geom_rgba[g][:3])))
            else:
                radius = float(size[0])
                half_z = {mj.mjtGeom.mjGEOM_ELLIPSOID: size[2], mj.mjtGeom.mjGEOM_CYLINDER: size[1],
                          mj.mjtGeom.mjGEOM_CAPSULE: size[0] + size[1]}.get(kind, size[0])
                if centre[2] - half_z > max_height_m or centre[2] + half_z < min_top_m:
                    continue
                out.append(Footprint("circle", centre[None, :2].copy(), radius,
                                     tuple(m.geom_rgba[g][:3])))
        return out

    @property
    def waypoints(self) -> FloatArray:
        """The world's route, shape (n, 2)."""
        return self.scene.waypoints

    def set_pose(self, pose: Pose) -> None:
        """Place the robot."""
        self.pose = pose
        half = pose.yaw / 2
        self.data.mocap_pos[self._mocap] = (pose.x, pose.y, 0.0)
        self.data.mocap_quat[self._mocap] = (math.cos(half), 0.0, 0.0, math.sin(half))
        self.mujoco.mj_kinematics(self.model, self.data)
        self.mujoco.mj_camlight(self.model, self.data)

    def render(self) -> NDArray[np.uint8]:
        """The camera image at the current pose: BGR, shape (height, width, 3).

        With ``rows``, black outside the rendered band.
        """
        if self._always is None:
            self.renderer.update_scene(self.data, camera=ROBOT_CAMERA)
        else:
            model = self.model
            model.geom_group[:] = np.where(self._in_view() | self._always, self._groups,
                                           HIDDEN_GROUP)
            try:
                self.renderer.update_scene(self.data, camera=ROBOT_CAMERA)
            finally:
                model.geom_group[:] = self._groups
        rgb = self.renderer.render()
        top, bottom = self.rows
        if (top, bottom) == (0, self.camera.height):
            return np.ascontiguousarray(rgb[:, :, ::-1])
        frame = np.zeros((self.camera.height, self.camera.width, 3), dtype=np.uint8)
        frame[top:bottom] = rgb[:, :, ::-1]
        return frame

    def _in_view(self) -> NDArray[np.bool_]:
        """Geoms whose bounding spheres reach into the camera's view frustum, shape (ngeom,).

        Conservative (a sphere is kept if it reaches inside every side plane and in front of
        the camera), so a geom left out has no pixel in the image.
        """
        data = self.data
        rot = data.cam_xmat[self._camera_id].reshape(3, 3)  # columns: right, up, backwards
        rel = (data.geom_xpos - data.cam_xpos[self._camera_id]) @ rot
        x, y, depth = rel[:, 0], rel[:, 1], -rel[:, 2]
        tx, ty, reach = self._tan_x, self._tan_y, self._reach
        inside: NDArray[np.bool_] = (
            (depth > -reach)
            & (depth * tx - np.abs(x) > -reach * math.sqrt(1 + tx * tx))
            & (depth * ty - np.abs(y) > -reach * math.sqrt(1 + ty * ty)))
        return inside

    def collides(self) -> bool:
        """Whether the robot's base overlaps any obstacle at the current pose."""
        ids, xy, radius = self._obstacles
        if len(ids) == 0:
            return False
        reach = radius + math.hypot(ROBOT_HALF_SIZE[0], ROBOT_HALF_SIZE[1])
        near = ids[np.hypot(xy[:, 0] - self.pose.x, xy[:, 1] - self.pose.y) < reach]
        base = self.model.geom(f"{ROBOT_BODY}_base").id
        fromto = np.zeros(6)
        return any(
            self.mujoco.mj_geomDistance(self.model, self.data, base, int(g), 0.05, fromto)
            < CONTACT_MARGIN_M
            for g in near
        )

    def close(self) -> None:
        """Release the renderer's GL context."""
        renderer = getattr(self, "renderer", None)
        if renderer is not None:
            renderer.close()
            self.renderer = None

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
