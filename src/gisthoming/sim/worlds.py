"""Procedurally generated MuJoCo worlds modelled on the thesis's homing experiments (4.3).

Four scenarios, each an MJCF document with in-memory PNG assets, deterministic under a seed:

``hallway``
    A straight 12 m corridor, 2 m wide and 2.5 m tall (thesis Fig. 4.6): identical doors, dado
    panels, radiators and ceiling lights at regular pitches on both sides (visual aliasing),
    a long blank stretch, and framed photographs that differ (places can be told apart).
``turn``
    A 10 m L-shaped corridor with one 90 degree left turn (thesis Fig. 4.7), same style.
``tight``
    A 5 m slalom between chairs and cardboard boxes in a furnished room (thesis Fig. 4.8);
    every obstacle surface is at least :data:`MIN_CLEARANCE_M` from the route.
``outdoor``
    A 100 m walkway (thesis Fig. 4.9-4.11): trees and shrubs along the first half, two brick
    buildings along the second; grass, a concrete walkway and a sky box.

Lightings (:func:`lightings` gives the teach and repeat pair of a scenario):

``indoor`` / ``indoor_dim``
    Ceiling light panels and soft fill light; ``indoor_dim`` is a quarter darker and warmer.
``afternoon`` (outdoor teach)
    A low warm sun from the left of the first leg, a blue sky with cumulus, hard shadows. The
    shadows are *baked*: translucent dark ellipses and strips on the ground where each tree,
    shrub, lamp post, bench and building blocks the sun (computed from the sun's direction),
    because a MuJoCo shadow map multiplies the render time on a CPU renderer.
``morning`` (outdoor repeat)
    Overcast: dimmer, mostly ambient light from another direction, a grey sky, no shadows.
``afternoon_shadowmap``
    ``afternoon`` with MuJoCo's own shadow map (``shadowsize`` :data:`SHADOW_SIZE`) instead
    of the baked shadows: self-shadowing too, but several times slower to render.

The geometry does not depend on the lighting (only the baked shadows are added), so the teach
and repeat worlds of a seed are the same place.

Endings (:data:`ENDINGS`): what lies around the route's last waypoint. The route itself (its
waypoints) is the same for every ending; so is the rest of the world, except fittings that
would stand where the ending builds.

``corridor`` (the default)
    As above: the corridors go on :data:`HALL_BEYOND_M` past the last waypoint (the end wall
    never fills the view), the walkway and a grove go on ahead outdoors.
``wall``
    The route ends facing a wall :data:`END_WALL_AHEAD_M` ahead: the corridor's (or the
    room's) end wall moves there indoors, with a radiator or shelves on it; outdoors a brick
    garden wall stands across the path.
``doorway``
    The last waypoint stops in a door opening (:data:`DOORWAY_WIDTH_M` wide) of an end wall
    whose far face it stands on: indoors a room of :data:`ROOM_BEYOND_M` lies behind it (in
    ``tight`` the rest of the furnished room), outdoors a garden gate with a fountain ahead.
``open``
    The walls stop :data:`OPEN_AHEAD_M` past the last waypoint: indoors the corridor (or the
    room) opens into an empty hall of :data:`OPEN_HALL_M`, 4 m tall; outdoors the walkway runs
    onto a paved plaza with nothing nearer than the distant trees.

Conventions: z up, the floor is z = 0, lengths in metres, angles about +z counter-clockwise.
The route (:attr:`World.waypoints`) starts at the origin heading +x; its corners are circular
arcs of radius >= :data:`MIN_TURN_RADIUS_M`, sampled every :data:`ROUTE_SPACING_M`. The
documents hold the environment only (no robot, no camera); static geoms keep MuJoCo's default
``contype = conaffinity = 1`` (the baked shadows are visual only, ``contype = 0``). Every
world sets ``offsamples = 0``; the free camera's ``fovy`` matches a 640x480 camera of 60
degrees horizontal field of view.

This module generates text and bytes only; it does not import MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import ConfigError, GisthomingError
from gisthoming.sim import textures as tx
from gisthoming.sim.textures import TextureCredit

__all__ = [
    "ENDINGS",
    "MIN_CLEARANCE_M",
    "MIN_TURN_RADIUS_M",
    "ROUTE_SPACING_M",
    "SCENARIOS",
    "TextureCredit",
    "World",
    "build_world",
    "check_ending",
    "lightings",
    "route_length",
    "turn_radii",
]

F64Array = NDArray[np.float64]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]

SCENARIOS: tuple[str, ...] = ("hallway", "turn", "tight", "outdoor")
INDOOR_LIGHTINGS = ("indoor", "indoor_dim")
OUTDOOR_LIGHTINGS = ("afternoon", "morning", "afternoon_shadowmap")
_VALID_LIGHTINGS = {"hallway": INDOOR_LIGHTINGS, "turn": INDOOR_LIGHTINGS,
                    "tight": INDOOR_LIGHTINGS, "outdoor": OUTDOOR_LIGHTINGS}
_TEACH_REPEAT = {"hallway": ("indoor", "indoor"), "turn": ("indoor", "indoor"),
                 "tight": ("indoor", "indoor"), "outdoor": ("afternoon", "morning")}
ENDINGS: tuple[str, ...] = ("corridor", "wall", "doorway", "open")

ROUTE_SPACING_M = 0.1
MIN_TURN_RADIUS_M = 0.5
MIN_CLEARANCE_M = 0.35  # route centreline to any obstacle surface
_CLEARANCE_MARGIN_M = 0.05  # obstacles are placed this much further away than required
_DENSE_STEP_M = 0.01  # analytic route pieces are sampled this finely before resampling
_CLEARANCE_CHECK_STEP_M = 0.05

OFFSCREEN_SIZE = (1280, 960)
CAMERA_HFOV_DEG = 60.0  # the free camera's fovy matches the robot's 640x480, 60 degree camera
CAMERA_ASPECT = 4.0 / 3.0
ZNEAR_M = 0.05
ZFAR_INDOOR_M = 60.0
ZFAR_OUTDOOR_M = 600.0
SHADOW_SIZE = 2048  # lighting afternoon_shadowmap only
ROUND_SLICES, ROUND_STACKS = 12, 8  # tessellation of spheres, ellipsoids, cylinders (speed)

# indoor architecture
WALL_THICKNESS_M = 0.1
CORRIDOR_WIDTH_M = 2.0
CORRIDOR_HEIGHT_M = 2.5
WALL_TILE_M = 1.2  # pitch of the dado panels
FLOOR_TILE_M = 0.5
CEILING_TILE_M = 0.6
DOOR_SIZE_M = (0.9, 2.05)
DOOR_DEPTH_M = 0.04
FRAME_MARGIN_M = 0.06
POSTER_DEPTH_M = 0.02
POSTER_CENTRE_Z_M = 1.45
LIGHT_PANEL_M = (0.6, 1.2)
LIGHT_PITCH_M = 2.4
POSTER_JITTER_M = 0.1
NOTICE_BOARD_M = (1.2, 0.9)
NOTICE_BOARD_Z_M = 0.9
PARQUET_REPEAT_M = 0.8  # one parquet texture (4 rows of planks) per 0.8 m

# scenario routes
HALLWAY_LENGTH_M = 12.0
HALL_BEHIND_M = 2.0  # corridor behind the start
HALL_BEYOND_M = 4.0  # corridor past the end (the end wall never fills the view)
TURN_LEG1_M = 5.5  # start to the corner (centrelines)
TURN_LEG2_M = 5.0  # corner to the end
TURN_RADIUS_M = 1.0
TIGHT_RADIUS_M = 0.75
TIGHT_ARCS_DEG = (45.0, -90.0, 90.0, -90.0, 45.0)
TIGHT_STRAIGHT_M = 0.2
OUTDOOR_LEG_M = 50.0
OUTDOOR_BEND_DEG = 25.0
OUTDOOR_RADIUS_M = 10.0
WALKWAY_WIDTH_M = 2.0
WALKWAY_SLAB_M = 1.5
WALKWAY_TOP_M = 0.02  # below the robot base's underside (a step it never touches)
DECAL_Z_M = 0.03  # baked shadows lie 1 cm above the walkway (visual only, no contacts)
DECAL_HALF_THICKNESS_M = 0.001
SHADOW_RGBA = (0.02, 0.03, 0.07, 0.25)  # both faces blend: about 45 % darker in shadow
SHADOW_REACH_M = 3.0  # shadows not reaching this close to the route are not baked
CROWN_SHADOW_SCALE = 1.15  # one shadow for a tree's crown, a little wider than its main canopy

# route endings (distances ahead of the last waypoint along its heading)
END_WALL_AHEAD_M = 0.7  # ``wall``: the face of the wall ahead
DOORWAY_WIDTH_M = 1.2  # ``doorway``: the clear opening (the jambs 0.6 m either side)
DOORWAY_HEIGHT_M = 2.1
DOORWAY_WALL_M = 0.1  # the door wall's thickness: its faces at -0.1 m and 0 m
DOOR_CASING_M = 0.04  # width of the frame round the opening (it stands 2 cm proud each side)
ROOM_BEYOND_M = (3.5, 5.0)  # ``doorway``: depth and width of the room behind the door wall
OPEN_AHEAD_M = 0.7  # ``open``: the face of the hall's near wall, where the side walls stop
OPEN_HALL_M = (14.0, 16.0)  # ``open``: depth and width of the hall
OPEN_HALL_HEIGHT_M = 4.0
GARDEN_WALL_M = (12.0, 2.2, 0.3)  # outdoors: width, height and thickness of the garden wall
GATE_PILLAR_M = (0.4, 2.6)  # ``doorway`` outdoors: side and height of the gate pillars
GATE_WIDTH_M = 1.6
FOUNTAIN_AHEAD_M = 6.0  # ``doorway`` outdoors: the fountain's centre
FOUNTAIN_RADIUS_M = 1.2
GROVE_SHIFT_M = {"corridor": 0.0, "wall": 0.0, "doorway": 2.0, "open": 22.0}  # trees ahead
PLAZA_M = (32.0, 28.0)  # ``open`` outdoors: length (from 2 m before the end) and width


@dataclass(frozen=True)
class World:
    """A generated environment: MJCF text, its assets, the route to teach and credits.

    Attributes
    ----------
    name : str
        The scenario.
    mjcf : str
        Complete MJCF document (``<mujoco model=...>``): environment only, no robot, no camera.
    assets : dict of str to bytes
        Files the MJCF references, for ``mujoco.MjModel.from_xml_string(mjcf, assets)`` or
        ``mujoco.MjSpec.from_string(mjcf, assets=assets)``.
    waypoints : ndarray, shape (n, 2), float64
        The route to teach, in order, metres; start at ``waypoints[0]`` facing ``waypoints[1]``.
        Spacing :data:`ROUTE_SPACING_M`, corner radii >= :data:`MIN_TURN_RADIUS_M`.
    lighting : str
        The lighting this document was built with.
    description : str
    textures : tuple of TextureCredit
        Source and licence of every texture in the document.
    ending : str
        What lies around the route's end (one of :data:`ENDINGS`).
    """

    name: str
    mjcf: str
    assets: dict[str, bytes]
    waypoints: F64Array
    lighting: str
    description: str
    textures: tuple[TextureCredit, ...]
    ending: str = "corridor"


def lightings(name: str) -> tuple[str, str]:
    """(teach lighting, repeat lighting) of a built-in scenario.

    ``("afternoon", "morning")`` for ``outdoor``, ``("indoor", "indoor")`` indoors (a mild
    variant ``indoor_dim`` can be built explicitly).
    """
    _check_name(name)
    return _TEACH_REPEAT[name]


def build_world(name: str, *, seed: int = 0, lighting: str | None = None,
                ending: str = "corridor") -> World:
    """Generate scenario ``name`` (one of :data:`SCENARIOS`).

    Parameters
    ----------
    name : str
    seed : int
        Layout jitter, photograph choice and texture noise; the route does not depend on it.
    lighting : str, optional
        None: the scenario's teach lighting (:func:`lightings`).
    ending : str
        What lies around the route's last waypoint, one of :data:`ENDINGS` (see the module
        notes): ``"corridor"`` (the worlds as they always were), ``"wall"``, ``"doorway"`` or
        ``"open"``. The waypoints are the same for every ending.

    Raises
    ------
    ConfigError
        Unknown scenario, lighting or ending (the message lists the valid choices).
    """
    _check_name(name)
    light = _TEACH_REPEAT[name][0] if lighting is None else lighting
    if light not in _VALID_LIGHTINGS[name]:
        raise ConfigError(f"unknown lighting {light!r} for scenario {name!r}: "
                          f"choose one of {', '.join(_VALID_LIGHTINGS[name])}")
    check_ending(ending)
    scene = _Scene(name, np.random.default_rng([seed, SCENARIOS.index(name)]), light,
                   ending=ending)
    builder = _BUILDERS[name]
    route, description = builder(scene)
    if ending != "corridor":
        description = f"{description}; {_ENDING_NOTES[ending]}"
    _check_clearance(scene, route)
    return World(name=name, mjcf=scene.document(route), assets=dict(scene.assets),
                 waypoints=route, lighting=light, description=description,
                 textures=tuple(scene.credits), ending=ending)


def check_ending(ending: str) -> None:
    """Refuse an unknown route ending.

    Raises
    ------
    ConfigError
        Naming the ending and listing :data:`ENDINGS`.
    """
    if ending not in ENDINGS:
        raise ConfigError(f"unknown ending {ending!r}: choose one of {', '.join(ENDINGS)}")


_ENDING_NOTES = {
    "wall": f"the route ends facing a wall {END_WALL_AHEAD_M:g} m ahead",
    "doorway": f"the route ends in a {DOORWAY_WIDTH_M:g} m doorway, a room (a garden) beyond",
    "open": f"the walls stop {OPEN_AHEAD_M:g} m past the end: an open hall (a plaza) beyond",
}


def route_length(waypoints: F64Array) -> float:
    """Sum of the steps between consecutive waypoints (metres); ``waypoints`` shape (n, 2)."""
    return float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())


def turn_radii(waypoints: F64Array) -> F64Array:
    """Radius of the circle through each three consecutive waypoints, shape (n - 2,).

    Straight stretches give ``inf``.
    """
    a, b, c = waypoints[:-2], waypoints[1:-1], waypoints[2:]
    ab = np.linalg.norm(b - a, axis=1)
    bc = np.linalg.norm(c - b, axis=1)
    ca = np.linalg.norm(a - c, axis=1)
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    with np.errstate(divide="ignore"):
        radii = np.where(cross > 1e-12, ab * bc * ca / (2.0 * np.maximum(cross, 1e-300)), np.inf)
    return np.asarray(radii, dtype=np.float64)


def _check_clearance(scene: _Scene, route: F64Array) -> None:
    """Every obstacle keeps :data:`MIN_CLEARANCE_M` from the route (a generator invariant)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    t = np.arange(0.0, s[-1], _CLEARANCE_CHECK_STEP_M)
    dense = np.stack([np.interp(t, s, route[:, 0]), np.interp(t, s, route[:, 1])], axis=1)
    for fp in scene.obstacles:
        gap = float(fp.distance(dense).min())
        if gap < MIN_CLEARANCE_M:  # pragma: no cover - a bug in a generator
            raise GisthomingError(f"world {scene.name!r}: {fp.name} is {gap:.3f} m from the route")


def _check_name(name: str) -> None:
    if name not in SCENARIOS:
        raise ConfigError(f"unknown scenario {name!r}: choose one of {', '.join(SCENARIOS)}")


# ----------------------------------------------------------------------------- routes


@dataclass(frozen=True)
class _Arc:
    """A circular piece of a route: centre, radius, and the signed turn (radians, + = left)."""

    centre: Vec2
    radius: float
    start_heading: float
    turn: float


@dataclass
class _Route:
    """A route built from straight and circular pieces, starting at the origin heading +x."""

    dense: list[F64Array] = field(default_factory=list)
    arcs: list[_Arc] = field(default_factory=list)
    pos: Vec2 = (0.0, 0.0)
    heading: float = 0.0

    def straight(self, length: float) -> _Route:
        n = max(2, math.ceil(length / _DENSE_STEP_M) + 1)
        s = np.linspace(0.0, length, n)
        x0, y0 = self.pos
        pts = np.stack([x0 + s * math.cos(self.heading), y0 + s * math.sin(self.heading)], axis=1)
        self._append(pts)
        return self

    def arc(self, turn_deg: float, radius: float) -> _Route:
        turn = math.radians(turn_deg)
        side = math.copysign(1.0, turn)
        x0, y0 = self.pos
        cx = x0 - side * radius * math.sin(self.heading)
        cy = y0 + side * radius * math.cos(self.heading)
        n = max(2, math.ceil(abs(turn) * radius / _DENSE_STEP_M) + 1)
        phi = self.heading - side * math.pi / 2 + np.linspace(0.0, turn, n)
        pts = np.stack([cx + radius * np.cos(phi), cy + radius * np.sin(phi)], axis=1)
        self.arcs.append(_Arc((cx, cy), radius, self.heading, turn))
        self._append(pts)
        self.heading += turn
        return self

    def _append(self, pts: F64Array) -> None:
        self.dense.append(pts if not self.dense else pts[1:])
        self.pos = (float(pts[-1, 0]), float(pts[-1, 1]))

    def polyline(self) -> F64Array:
        """The dense polyline, shape (m, 2)."""
        return np.concatenate(self.dense, axis=0)

    def waypoints(self, spacing: float = ROUTE_SPACING_M) -> F64Array:
        """Evenly spaced points along the route (linear interpolation of the dense samples)."""
        line = self.polyline()
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        n = max(2, math.ceil(s[-1] / spacing) + 1)
        t = np.linspace(0.0, s[-1], n)
        return np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], axis=1)

    def point_at(self, distance: float) -> tuple[Vec2, float]:
        """Position and heading at ``distance`` along the route (clamped to its ends)."""
        line = self.polyline()
        seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        d = float(np.clip(distance, 0.0, s[-1]))
        i = int(np.clip(np.searchsorted(s, d) - 1, 0, len(seg) - 1))
        f = (d - s[i]) / max(seg[i], 1e-12)
        p = line[i] + f * (line[i + 1] - line[i])
        step = line[i + 1] - line[i]
        return (float(p[0]), float(p[1])), math.atan2(float(step[1]), float(step[0]))


# ----------------------------------------------------------------------------- MJCF scene


def _fmt(*values: float) -> str:
    out = []
    for v in values:
        s = f"{v:.4f}".rstrip("0").rstrip(".")
        out.append("0" if s in ("-0", "") else s)
    return " ".join(out)


def _yaw_quat(yaw: float) -> str:
    return _fmt(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


@dataclass(frozen=True)
class _Footprint:
    """An obstacle's outline seen from above: a rectangle (centre, half extents, yaw)."""

    name: str
    centre: Vec2
    half: Vec2
    yaw: float

    def distance(self, points: F64Array) -> F64Array:
        """Distance from each point, shape (n, 2), to the rectangle (0 inside), shape (n,)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = points - np.asarray(self.centre)
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        outside = np.maximum(np.abs(local) - np.asarray(self.half), 0.0)
        return np.asarray(np.linalg.norm(outside, axis=1), dtype=np.float64)


@dataclass(frozen=True)
class _Caster:
    """Something that casts a baked sun shadow.

    ``kind``: ``"blob"`` (an ellipsoid: ``centre``, radii ``size``), ``"column"`` (a vertical
    cylinder on the ground: ``centre`` = foot, ``size`` = (radius, height, 0)) or ``"block"`` (a
    box on the ground: ``centre`` = footprint centre, ``size`` = (half length, half depth,
    height), turned by ``yaw``).
    """

    kind: str
    centre: Vec3
    size: Vec3
    yaw: float = 0.0


@dataclass(frozen=True)
class _Lighting:
    headlight_ambient: Vec3
    headlight_diffuse: Vec3
    lights: tuple[str, ...]  # <light .../> elements
    shadows: bool  # MuJoCo shadow map (slow on a CPU renderer)
    sky: tx.SkyStyle | None = None
    emission: float = 0.0  # ceiling light panels
    shadow_decals: bool = False  # baked sun shadows: translucent dark shapes on the ground


@dataclass
class _Scene:
    """Accumulates textures, materials and geoms, then writes the MJCF document."""

    name: str
    rng: np.random.Generator
    lighting: str
    ending: str = "corridor"
    assets: dict[str, bytes] = field(default_factory=dict)
    credits: list[TextureCredit] = field(default_factory=list)
    asset_xml: list[str] = field(default_factory=list)
    body_xml: list[str] = field(default_factory=list)
    plane_xml: list[str] = field(default_factory=list)  # written last (see :meth:`document`)
    obstacles: list[_Footprint] = field(default_factory=list)
    casters: list[_Caster] = field(default_factory=list)
    route_hint: F64Array | None = None  # waypoints, once known (culls far shadow decals)
    light: _Lighting | None = None
    centre: Vec2 = (0.0, 0.0)
    extent: float = 10.0
    _materials: set[str] = field(default_factory=set)
    _counter: int = 0

    # -- assets
    def texture(self, name: str, image: tx.RGBImage, credit: TextureCredit) -> str:
        """Add a 2-D texture from an RGB image of shape (rows, cols, 3); returns its name."""
        if f"{name}.png" not in self.assets:
            self.assets[f"{name}.png"] = tx.encode_png(image)
            self.asset_xml.append(f'<texture name="{name}" type="2d" file="{name}.png"/>')
            self.credits.append(credit)
        return name

    def procedural(self, name: str, make: Callable[[], tx.RGBImage]) -> str:
        """Add a procedural texture (made only once per world)."""
        if f"{name}.png" in self.assets:
            return name
        return self.texture(name, make(), tx.procedural_credit(name))

    def material(self, name: str, texture: str | None = None, *, repeat: Vec2 = (1.0, 1.0),
                 uniform: bool = False, rgba: tuple[float, float, float, float] = (1, 1, 1, 1),
                 emission: float = 0.0, specular: float = 0.1, shininess: float = 0.2) -> str:
        """Add a material (once per name); ``repeat`` is per face (per metre if ``uniform``)."""
        if name in self._materials:
            return name
        self._materials.add(name)
        tex = f' texture="{texture}" texrepeat="{_fmt(*repeat)}"' if texture else ""
        uni = ' texuniform="true"' if uniform else ""
        self.asset_xml.append(
            f'<material name="{name}"{tex}{uni} rgba="{_fmt(*rgba)}" emission="{_fmt(emission)}" '
            f'specular="{_fmt(specular)}" shininess="{_fmt(shininess)}"/>')
        return name

    def skybox(self, faces: dict[str, tx.RGBImage]) -> None:
        """Add the sky box from six face images (:data:`textures.SKY_FACES`)."""
        files = []
        for face in tx.SKY_FACES:
            self.assets[f"sky_{face}.png"] = tx.encode_png(faces[face])
            files.append(f'file{face}="sky_{face}.png"')
        self.asset_xml.append(f'<texture name="sky" type="skybox" {" ".join(files)}/>')
        self.credits.append(tx.procedural_credit("sky"))

    # -- geoms
    def _name(self, prefix: str) -> str:
        self._counter += 1
        return f"{prefix}_{self._counter}"

    def geom(self, prefix: str, kind: str, pos: Vec3, size: Sequence[float], material: str,
             yaw: float = 0.0, obstacle: bool = False) -> str:
        """Add a static geom (``size`` as MJCF, half extents); returns its name."""
        name = self._name(prefix)
        quat = f' quat="{_yaw_quat(yaw)}"' if yaw else ""
        self.body_xml.append(f'<geom name="{name}" type="{kind}" pos="{_fmt(*pos)}" '
                             f'size="{_fmt(*size)}"{quat} material="{material}"/>')
        if obstacle:
            half = (size[0], size[1]) if kind in ("box", "ellipsoid") else (size[0], size[0])
            self.obstacles.append(_Footprint(name, (pos[0], pos[1]), (half[0], half[1]), yaw))
        return name

    def box(self, prefix: str, pos: Vec3, half: Vec3, material: str, yaw: float = 0.0,
            obstacle: bool = True) -> str:
        """Add a box with half extents ``half`` rotated by ``yaw`` about z."""
        return self.geom(prefix, "box", pos, half, material, yaw, obstacle)

    def decal(self, kind: str, xy: Vec2, half: Vec2, yaw: float, material: str) -> None:
        """A flat, visual-only (no contacts) ellipse or rectangle lying just above the ground."""
        name = self._name("shadow")
        self.body_xml.append(
            f'<geom name="{name}" type="{kind}" pos="{_fmt(*xy, DECAL_Z_M)}" '
            f'size="{_fmt(*half, DECAL_HALF_THICKNESS_M)}" quat="{_yaw_quat(yaw)}" '
            f'material="{material}" contype="0" conaffinity="0"/>')

    def plane(self, prefix: str, centre: Vec2, half: Vec2, z: float, material: str,
              facing_down: bool = False) -> None:
        """Add a horizontal plane (the floor, or a ceiling seen from below)."""
        name = self._name(prefix)
        axis = ' zaxis="0 0 -1"' if facing_down else ""
        grid = max(half)  # rendering grid spacing: one cell (directional lights need no more)
        self.plane_xml.append(f'<geom name="{name}" type="plane" pos="{_fmt(*centre, z)}" '
                             f'size="{_fmt(*half, grid)}"{axis} material="{material}"/>')

    # -- document
    def document(self, route: F64Array) -> str:
        """The complete MJCF text.

        Floor and ceiling planes come after every other geom: MuJoCo draws geoms in document
        order, and a plane drawn last skips (by the depth test) the pixels the objects in front
        of it already cover, which saves texturing work on a CPU renderer.
        """
        if self.light is None:
            raise ConfigError(f"world {self.name!r} has no lighting")  # pragma: no cover
        lt = self.light
        zfar = ZFAR_OUTDOOR_M if lt.sky is not None else ZFAR_INDOOR_M
        fovy = math.degrees(2 * math.atan(math.tan(math.radians(CAMERA_HFOV_DEG) / 2)
                                          / CAMERA_ASPECT))
        shadow = SHADOW_SIZE if lt.shadows else 0
        mid = route[len(route) // 2]
        head = [
            f'<mujoco model="gisthoming_{self.name}_{self.lighting}">',
            f'  <statistic center="{_fmt(*self.centre, 1.0)}" extent="{_fmt(self.extent)}"/>',
            "  <visual>",
            f'    <global offwidth="{OFFSCREEN_SIZE[0]}" offheight="{OFFSCREEN_SIZE[1]}" '
            f'fovy="{_fmt(fovy)}" azimuth="0" elevation="0"/>',
            f'    <quality offsamples="0" shadowsize="{shadow}" numslices="{ROUND_SLICES}" '
            f'numstacks="{ROUND_STACKS}"/>',
            f'    <headlight ambient="{_fmt(*lt.headlight_ambient)}" '
            f'diffuse="{_fmt(*lt.headlight_diffuse)}" specular="0.05 0.05 0.05"/>',
            f'    <map znear="{ZNEAR_M / self.extent:.6g}" zfar="{zfar / self.extent:.6g}" '
            f'shadowclip="1" shadowscale="0.6" haze="0.2"/>',
        ]
        if lt.sky is not None:
            head.append(f'    <rgba haze="{_fmt(*(c / 255 for c in lt.sky.horizon), 1.0)}"/>')
        head.append("  </visual>")
        body = [f"    {line}" for line in (*self.body_xml, *self.plane_xml)]
        lights = [f"    {line}" for line in lt.lights]
        return "\n".join([
            *head,
            "  <asset>", *(f"    {a}" for a in self.asset_xml), "  </asset>",
            "  <worldbody>",
            f"    <!-- route from {_fmt(*route[0])} via {_fmt(*mid)} to {_fmt(*route[-1])} -->",
            *lights, *body,
            "  </worldbody>",
            "</mujoco>",
            "",
        ])


# ----------------------------------------------------------------------------- lighting


def _directional(name: str, direction: Vec3, diffuse: Vec3, *, pos: Vec3 = (0.0, 0.0, 30.0),
                 shadow: bool = False, specular: float = 0.1) -> str:
    return (f'<light name="{name}" type="directional" pos="{_fmt(*pos)}" dir="{_fmt(*direction)}" '
            f'diffuse="{_fmt(*diffuse)}" specular="{_fmt(specular, specular, specular)}" '
            f'castshadow="{"true" if shadow else "false"}"/>')


def _scaled(colour: Vec3, k: float) -> Vec3:
    return (colour[0] * k, colour[1] * k, colour[2] * k)


INDOOR_DIM_FACTOR = 0.75  # indoor_dim: a quarter less light, warmer
INDOOR_DIM_TINT = (1.0, 0.93, 0.82)


def _indoor_lighting(lighting: str) -> _Lighting:
    dim = lighting == "indoor_dim"
    k = INDOOR_DIM_FACTOR if dim else 1.0
    tint = INDOOR_DIM_TINT if dim else (1.0, 1.0, 1.0)
    return _Lighting(
        headlight_ambient=_scaled((0.34, 0.34, 0.34), k),
        headlight_diffuse=_scaled((0.3, 0.3, 0.3), k),
        lights=(_directional("ceiling_main", (0.25, 0.45, -1.0), _scaled(tint, 0.42 * k)),
                _directional("ceiling_fill", (-0.4, -0.3, -1.0), _scaled(tint, 0.22 * k))),
        shadows=False, emission=0.55 * k)


def _sun_direction(azimuth_deg: float, elevation_deg: float) -> Vec3:
    """Direction the sunlight travels, for a sun at this azimuth (from +x) and elevation."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return (-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el))


AFTERNOON_SUN = (120.0, 27.0)  # azimuth, elevation (deg): low, from the left of the first leg
MORNING_SUN = (-70.0, 38.0)
AFTERNOON_SKY = tx.SkyStyle(zenith=(62, 112, 196), horizon=(196, 212, 228),
                            cloud_lit=(250, 246, 238), cloud_shade=(176, 178, 186),
                            cloud_cover=0.3, cloud_softness=0.35,
                            sun_azimuth_deg=AFTERNOON_SUN[0], sun_glow=(252, 226, 180),
                            ground=(96, 104, 80))
MORNING_SKY = tx.SkyStyle(zenith=(158, 163, 172), horizon=(206, 208, 210),
                          cloud_lit=(196, 198, 204), cloud_shade=(138, 142, 152),
                          cloud_cover=0.75, cloud_softness=0.9,
                          sun_azimuth_deg=MORNING_SUN[0], sun_glow=(220, 220, 216),
                          ground=(92, 98, 84))


def _outdoor_lighting(lighting: str, centre: Vec2, extent: float) -> _Lighting:
    sun_pos = (centre[0], centre[1], extent)
    if lighting.startswith("afternoon"):
        shadow_map = lighting == "afternoon_shadowmap"
        sun = _directional("sun", _sun_direction(*AFTERNOON_SUN), (0.95, 0.8, 0.6),
                           pos=sun_pos, shadow=shadow_map, specular=0.2)
        sky = _directional("sky_fill", (0.3, -0.5, -1.0), (0.1, 0.12, 0.16))
        return _Lighting((0.2, 0.21, 0.25), (0.12, 0.12, 0.12), (sun, sky), shadow_map,
                         AFTERNOON_SKY, shadow_decals=not shadow_map)
    sun = _directional("sun", _sun_direction(*MORNING_SUN), (0.26, 0.27, 0.3), pos=sun_pos)
    sky = _directional("sky_fill", (0.0, 0.0, -1.0), (0.22, 0.22, 0.24))
    return _Lighting((0.42, 0.43, 0.46), (0.16, 0.16, 0.17), (sun, sky), False, MORNING_SKY)


# ----------------------------------------------------------------------------- indoor kit


@dataclass(frozen=True)
class _Wall:
    """A straight wall from ``start`` to ``end`` (its room-side face); the room is on the left."""

    start: Vec2
    end: Vec2
    height: float

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def direction(self) -> Vec2:
        n = self.length
        return ((self.end[0] - self.start[0]) / n, (self.end[1] - self.start[1]) / n)

    @property
    def inward(self) -> Vec2:
        dx, dy = self.direction
        return (-dy, dx)

    def s_of(self, point: Vec2) -> float:
        """Distance along the wall of the foot of ``point``."""
        dx, dy = self.direction
        return (point[0] - self.start[0]) * dx + (point[1] - self.start[1]) * dy

    def at(self, s: float, off: float = 0.0) -> Vec2:
        """The point ``s`` along the wall and ``off`` into the room."""
        (dx, dy), (nx, ny) = self.direction, self.inward
        return (self.start[0] + s * dx + off * nx, self.start[1] + s * dy + off * ny)


@dataclass(frozen=True)
class _IndoorStyle:
    paint: tx.RGB
    dado: tx.RGB
    skirting: tx.RGB
    door: tx.RGB


def _indoor_style(rng: np.random.Generator) -> _IndoorStyle:
    paints = [(228, 224, 210), (222, 226, 220), (232, 226, 214)]
    dados = [(112, 132, 150), (150, 118, 86), (122, 140, 118)]
    doors = [(150, 104, 64), (128, 88, 58), (168, 126, 84)]
    return _IndoorStyle(paint=paints[int(rng.integers(len(paints)))],
                        dado=dados[int(rng.integers(len(dados)))], skirting=(70, 62, 56),
                        door=doors[int(rng.integers(len(doors)))])


class _Indoor:
    """Walls, doors, posters and fittings of the indoor scenarios, all on one :class:`_Scene`."""

    def __init__(self, scene: _Scene, style: _IndoorStyle, height: float) -> None:
        self.scene, self.style, self.height = scene, style, height
        rng = scene.rng
        self.wall_tex = scene.procedural("wall", lambda: tx.painted_wall(
            rng, paint=style.paint, wainscot=style.dado, skirting=style.skirting,
            height_m=height, width_m=WALL_TILE_M))
        door_tex = scene.procedural("door", lambda: tx.door(rng, leaf=style.door))
        self.door_mat = scene.material("door", door_tex, specular=0.2)
        self.frame_mat = scene.material("door_frame", rgba=(0.86, 0.86, 0.84, 1))
        self._posters = list(tx.POSTER_PHOTOS)
        rng.shuffle(self._posters)
        #: ``cull(wall, point)``: True drops a panel with an end at ``point`` on ``wall`` (a
        #: fitting where the route's ending removed the wall). Its texture is still made, so
        #: the random draws, and with them the rest of the world, stay as they were.
        self.cull: Callable[[_Wall, Vec2], bool] | None = None

    def wall(self, wall: _Wall, texture: str | None = None, tile_m: float = WALL_TILE_M) -> None:
        """A wall box behind ``wall``'s face, textured with full-height tiles of ``tile_m``.

        The box is turned so that its local -y face (mapped upright and unmirrored) faces the
        room.
        """
        tex = texture or self.wall_tex
        reps = (wall.length / tile_m, 1.0)
        mat = self.scene.material(f"{tex}_x{_fmt(reps[0])}", tex, repeat=reps)
        mid = wall.at(wall.length / 2, -WALL_THICKNESS_M / 2)
        yaw = math.atan2(wall.direction[1], wall.direction[0]) + math.pi
        self.scene.box("wall", (*mid, wall.height / 2),
                       (wall.length / 2 + WALL_THICKNESS_M, WALL_THICKNESS_M / 2, wall.height / 2),
                       mat, yaw)

    def panel(self, wall: _Wall, s: float, z0: float, size: Vec2, depth: float, material: str,
              prefix: str = "panel") -> None:
        """A flat box on the wall, ``s`` along it: width x height ``size``, bottom at ``z0``.

        Its local +x face (the face MuJoCo maps a 2-D texture onto upright and unmirrored)
        faces the room.
        """
        if self.cull is not None and any(self.cull(wall, wall.at(s + e * size[0] / 2))
                                         for e in (-1.0, 1.0)):
            return
        x, y = wall.at(s, depth / 2)
        yaw = math.atan2(wall.inward[1], wall.inward[0])
        self.scene.box(prefix, (x, y, z0 + size[1] / 2), (depth / 2, size[0] / 2, size[1] / 2),
                       material, yaw)

    def door(self, wall: _Wall, s: float) -> None:
        """A door in a frame, centred ``s`` along the wall."""
        w, h = DOOR_SIZE_M
        self.panel(wall, s, 0.0, (w + 2 * FRAME_MARGIN_M, h + FRAME_MARGIN_M), DOOR_DEPTH_M / 2,
                   self.frame_mat, "door_frame")
        self.panel(wall, s, 0.0, (w, h), DOOR_DEPTH_M, self.door_mat, "door")

    def poster(self, wall: _Wall, s: float, width: float = 0.7) -> None:
        """A framed photograph (the next of the shuffled scikit-image photos) centred at ``s``."""
        rng = self.scene.rng
        key = self._posters.pop(0) if self._posters else tx.POSTER_PHOTOS[0]
        name = f"poster_{key}"
        frame = [(40, 40, 44), (150, 110, 60), (230, 230, 230)][int(rng.integers(3))]
        img = tx.framed_photo(rng, tx.photo(key), frame=frame)
        self.scene.texture(name, img, tx.PHOTOS[key].credit(name, "framed (procedural)"))
        mat = self.scene.material(name, name)
        height = width * img.shape[0] / img.shape[1]
        self.panel(wall, s, POSTER_CENTRE_Z_M - height / 2, (width, height), POSTER_DEPTH_M, mat,
                   "poster")

    def notice(self, wall: _Wall, s: float, title: str, accent: tx.RGB) -> None:
        """A printed notice with a coloured header."""
        rng = self.scene.rng
        name = f"notice_{title.lower()}"
        tex = self.scene.procedural(name, lambda: tx.text_poster(
            rng, title=title, background=(242, 240, 232), accent=accent))
        mat = self.scene.material(name, tex)
        self.panel(wall, s, POSTER_CENTRE_Z_M - 0.35, (0.5, 0.7), POSTER_DEPTH_M, mat, "notice")

    def notice_board(self, wall: _Wall, s: float) -> None:
        """A cork board (1.2 m x 0.9 m) with pinned sheets, one of them a photograph."""
        rng = self.scene.rng
        name = "notice_board"
        if f"{name}.png" not in self.scene.assets:
            self.scene.texture(name, tx.notice_board(rng), tx.PHOTOS["text"].credit(
                name, "pinned on a procedural cork board with procedural sheets"))
        mat = self.scene.material(name, name)
        self.panel(wall, s, NOTICE_BOARD_Z_M, NOTICE_BOARD_M, POSTER_DEPTH_M, mat, name)

    def textured_panel(self, wall: _Wall, s: float, z0: float, size: Vec2, depth: float, name: str,
                       make: Callable[[], tx.RGBImage]) -> None:
        """A panel with a procedural texture ``name`` (made once)."""
        mat = self.scene.material(name, self.scene.procedural(name, make))
        self.panel(wall, s, z0, size, depth, mat, name)

    def floor_and_ceiling(self, centre: Vec2, half: Vec2, floor_texture: str, floor_repeat_m: float,
                          ceiling_lights: Sequence[Vec2]) -> None:
        """Floor plane (one texture every ``floor_repeat_m``), ceiling plane, light panels."""
        rng = self.scene.rng
        fmat = self.scene.material("floor", floor_texture, repeat=(1 / floor_repeat_m,) * 2,
                                   uniform=True, specular=0.3, shininess=0.4)
        self.scene.plane("floor", centre, half, 0.0, fmat)
        ctex = self.scene.procedural("ceiling", lambda: tx.ceiling_tiles(rng))
        cmat = self.scene.material("ceiling", ctex, repeat=(1 / (2 * CEILING_TILE_M),) * 2,
                                   uniform=True)
        self.scene.plane("ceiling", centre, half, self.height, cmat, facing_down=True)
        assert self.scene.light is not None
        lamp = self.scene.material("light_panel", rgba=(1.0, 0.99, 0.95, 1.0),
                                   emission=self.scene.light.emission)
        for x, y in ceiling_lights:
            self.scene.box("light", (x, y, self.height - 0.01),
                           (LIGHT_PANEL_M[0] / 2, LIGHT_PANEL_M[1] / 2, 0.01), lamp, obstacle=False)

    def bin(self, xy: Vec2) -> None:
        """A waste-paper bin (grey cylinder) standing on the floor."""
        mat = self.scene.material("bin", rgba=(0.35, 0.37, 0.4, 1.0), specular=0.4)
        self.scene.geom("bin", "cylinder", (*xy, 0.25), (0.17, 0.25), mat, obstacle=True)

    def plant(self, xy: Vec2) -> None:
        """A potted plant: a terracotta pot and a leafy ball."""
        rng = self.scene.rng
        pot = self.scene.material("pot", rgba=(0.62, 0.34, 0.22, 1.0))
        leaves = self.scene.procedural("plant_leaves", lambda: tx.foliage(
            rng, dark=(20, 60, 20), light=(90, 150, 60)))
        lmat = self.scene.material("plant_leaves", leaves, repeat=(3.0, 2.0))
        self.scene.geom("pot", "cylinder", (*xy, 0.22), (0.2, 0.22), pot, obstacle=True)
        self.scene.geom("plant", "ellipsoid", (*xy, 0.8), (0.32, 0.32, 0.45), lmat, obstacle=True)


def _plain(kit: _Indoor, name: str, rgb: tx.RGB) -> str:
    """A matt untextured material of colour ``rgb`` (0-255)."""
    return kit.scene.material(name, rgba=(rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, 1.0))


# ----------------------------------------------------------------------------- route endings


@dataclass(frozen=True)
class _EndFrame:
    """Coordinates about the route's last waypoint: ``u`` ahead along its heading, ``v`` left."""

    origin: Vec2
    heading: float

    @staticmethod
    def of(route: _Route) -> _EndFrame:
        total = route_length(route.polyline())
        origin, _ = route.point_at(total)
        return _EndFrame(origin, route.heading)

    def at(self, u: float, v: float) -> Vec2:
        c, s = math.cos(self.heading), math.sin(self.heading)
        return (self.origin[0] + u * c - v * s, self.origin[1] + u * s + v * c)

    def ahead(self, point: Vec2) -> float:
        """``u`` of ``point``: its distance ahead of the last waypoint."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        return (point[0] - self.origin[0]) * c + (point[1] - self.origin[1]) * s

    def facing_back(self, u: float, v0: float, v1: float, height: float) -> _Wall:
        """A wall across the route at ``u`` from ``v0`` to ``v1`` (> v0), facing the route."""
        return _Wall(self.at(u, v0), self.at(u, v1), height)

    def facing_ahead(self, u: float, v0: float, v1: float, height: float) -> _Wall:
        """A wall across the route at ``u`` from ``v0`` to ``v1`` (> v0), facing away from it."""
        return _Wall(self.at(u, v1), self.at(u, v0), height)

    def rect(self, u0: float, u1: float, v0: float, v1: float) -> tuple[Vec2, Vec2]:
        """Centre and half extents of the axis-aligned box around a ``u``, ``v`` rectangle."""
        pts = np.array([self.at(u, v) for u in (u0, u1) for v in (v0, v1)])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return ((float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2),
                (float(hi[0] - lo[0]) / 2, float(hi[1] - lo[1]) / 2))

    def box(self, scene: _Scene, prefix: str, u: float, v: float, z: float, half: Vec3,
            material: str, obstacle: bool = True) -> None:
        """A box at (``u``, ``v``, ``z``) with half extents (along ``u``, along ``v``, up)."""
        scene.box(prefix, (*self.at(u, v), z), half, material, self.heading, obstacle)


#: ``u`` of the corridor's side walls' far end, per ending (indoor corridors and rooms).
def _walls_stop(ending: str, corridor_beyond: float) -> float:
    return {"corridor": corridor_beyond, "wall": END_WALL_AHEAD_M,
            "doorway": -DOORWAY_WALL_M, "open": OPEN_AHEAD_M - WALL_THICKNESS_M}[ending]


def _cull_past(frame: _EndFrame, walls: Sequence[_Wall], stop: float
               ) -> Callable[[_Wall, Vec2], bool]:
    """Drop fittings on ``walls`` that reach further ahead than ``stop`` (metres)."""
    def cull(wall: _Wall, point: Vec2) -> bool:
        return wall in walls and frame.ahead(point) > stop + 1e-6
    return cull


def _door_wall(kit: _Indoor, frame: _EndFrame, half_span: float, texture: str) -> None:
    """A wall across the route's end with a doorway the last waypoint stands in.

    Its faces lie at ``u`` = -:data:`DOORWAY_WALL_M` (towards the route) and 0; it spans ``v``
    from -``half_span`` to ``half_span`` with a :data:`DOORWAY_WIDTH_M` opening, cased in a
    frame, centred on the route.
    """
    scene, h = kit.scene, kit.height
    t, o, c = DOORWAY_WALL_M, DOORWAY_WIDTH_M / 2, DOOR_CASING_M
    u = -t / 2
    piece = half_span - o - c
    mat = scene.material(f"{texture}_x{_fmt(piece / WALL_TILE_M)}", texture,
                         repeat=(piece / WALL_TILE_M, 1.0))
    for side in (1.0, -1.0):
        frame.box(scene, "door_wall", u, side * (o + c + piece / 2), h / 2,
                  (t / 2, piece / 2, h / 2), mat)
        frame.box(scene, "doorway_jamb", u, side * (o + c / 2), DOORWAY_HEIGHT_M / 2,
                  (t / 2 + 0.02, c / 2, DOORWAY_HEIGHT_M / 2), kit.frame_mat)
    lintel = _plain(kit, "lintel", kit.style.paint)
    frame.box(scene, "lintel", u, 0.0, (h + DOORWAY_HEIGHT_M) / 2,
              (t / 2, o + c, (h - DOORWAY_HEIGHT_M) / 2), lintel, obstacle=False)
    frame.box(scene, "doorway_head", u, 0.0, DOORWAY_HEIGHT_M + c / 2,
              (t / 2 + 0.02, o + 2 * c, c / 2), kit.frame_mat, obstacle=False)


def _room_ahead(kit: _Indoor, frame: _EndFrame, u0: float, depth: float, half_width: float,
                height: float, texture: str, tile_m: float) -> tuple[_Wall, _Wall, _Wall]:
    """Left, right and far walls of a room from ``u0`` to ``u0 + depth`` (walls built)."""
    u1 = u0 + depth
    left = _Wall(frame.at(u1, half_width), frame.at(u0, half_width), height)
    right = _Wall(frame.at(u0, -half_width), frame.at(u1, -half_width), height)
    far = frame.facing_back(u1, -half_width, half_width, height)
    for wall in (left, right, far):
        kit.wall(wall, texture, tile_m)
    return left, right, far


def _far_wall(frame: _EndFrame, ending: str, height: float) -> _Wall | None:
    """The wall facing the route across the room or hall of an ending (None: no such room)."""
    if ending == "doorway":
        depth, width = ROOM_BEYOND_M
        return frame.facing_back(depth, -width / 2, width / 2, height)
    if ending == "open":
        depth, width = OPEN_HALL_M
        return frame.facing_back(OPEN_AHEAD_M + depth, -width / 2, width / 2, OPEN_HALL_HEIGHT_M)
    return None


def _panel_lights(kit: _Indoor, frame: _EndFrame, spots: Sequence[Vec2], z: float) -> None:
    lamp = kit.scene.material("light_panel")  # made with the corridor's ceiling
    for u, v in spots:
        kit.scene.box("light", (*frame.at(u, v), z - 0.01),
                      (LIGHT_PANEL_M[0] / 2, LIGHT_PANEL_M[1] / 2, 0.01), lamp, obstacle=False)


def _floor_and_ceiling_ahead(kit: _Indoor, frame: _EndFrame, u0: float, u1: float,
                             half_width: float, height: float) -> None:
    centre, half = frame.rect(u0, u1, -half_width, half_width)
    kit.scene.plane("floor", centre, half, 0.0, "floor")
    kit.scene.plane("ceiling", centre, half, height, "ceiling", facing_down=True)


def _indoor_ending(kit: _Indoor, frame: _EndFrame, ending: str, half_width: float,
                   far_decor: Callable[[_Wall], None], radiator: bool = True) -> None:
    """Build the end of an indoor route (after the rest of the world).

    ``half_width``: of the corridor or room the route ends in (its side walls at +-this,
    already built up to :func:`_walls_stop`; a ``wall`` ending's end wall too).
    ``far_decor(wall)`` dresses the wall facing the route across a ``doorway`` room or an
    ``open`` hall; ``radiator``: one under the end wall of a ``wall`` ending.
    """
    scene, h, rng = kit.scene, kit.height, kit.scene.rng
    if ending == "wall":
        if radiator:
            end = frame.facing_back(END_WALL_AHEAD_M, -half_width, half_width, h)
            kit.textured_panel(end, half_width, 0.15, (1.0, 0.5), 0.08, "radiator", tx.radiator)
        return
    if ending == "doorway":
        depth, width = ROOM_BEYOND_M
        _door_wall(kit, frame, width / 2, kit.wall_tex)
        left, right, far = _room_ahead(kit, frame, 0.0, depth, width / 2, h, kit.wall_tex,
                                       WALL_TILE_M)
        near = frame.facing_ahead(0.0, -width / 2, width / 2, h)
        far_decor(far)
        kit.textured_panel(left, left.length * 0.55, 0.0, (0.9, 1.9), 0.3, "bookshelf",
                           lambda: tx.bookshelf(rng, rows=456, cols=216))
        kit.textured_panel(right, right.length * 0.5, 0.8, (1.6, 1.3), POSTER_DEPTH_M,
                           "window", lambda: tx.window_view(rng))
        kit.poster(near, near.length * 0.15, width=0.6)
        table = scene.material("table", scene.procedural("table_wood", lambda: tx.wood(
            rng, (128, 256), (170, 130, 90))), repeat=(1.0, 1.0))
        frame.box(scene, "table", depth * 0.5, -width / 2 + 0.6, 0.72, (0.6, 0.35, 0.03), table)
        for du in (-0.5, 0.5):
            for dv in (-0.28, 0.28):
                frame.box(scene, "table_leg", depth * 0.5 + du, -width / 2 + 0.6 + dv, 0.35,
                          (0.025, 0.025, 0.35), kit.frame_mat)
        kit.plant(frame.at(depth - 0.45, width / 2 - 0.45))
        _floor_and_ceiling_ahead(kit, frame, -DOORWAY_WALL_M, depth, width / 2, h)
        _panel_lights(kit, frame, [(depth / 2, 0.0)], h)
        return
    if ending == "open":
        depth, width = OPEN_HALL_M
        hh, u0, w2 = OPEN_HALL_HEIGHT_M, OPEN_AHEAD_M, width / 2
        hall_tex = scene.procedural("hall_wall", lambda: tx.painted_wall(
            rng, paint=(214, 216, 222), wainscot=(96, 100, 110), skirting=(60, 60, 64),
            height_m=hh, width_m=2.0, dado_m=1.2))
        inner = half_width + WALL_THICKNESS_M  # the pieces' boxes reach back to the side walls
        for v0, v1 in ((inner, w2), (-w2, -inner)):
            kit.wall(frame.facing_ahead(u0, v0, v1, hh), hall_tex, 2.0)
        transom = _plain(kit, "transom", (214, 216, 222))
        frame.box(scene, "transom", u0 - WALL_THICKNESS_M / 2, 0.0, (h + hh) / 2,
                  (WALL_THICKNESS_M / 2, inner, (hh - h) / 2), transom, obstacle=False)
        left, right, far = _room_ahead(kit, frame, u0, depth, w2, hh, hall_tex, 2.0)
        far_decor(far)
        for wall in (left, right):
            kit.poster(wall, wall.length * 0.3, width=0.9)
        _floor_and_ceiling_ahead(kit, frame, u0 - WALL_THICKNESS_M, u0 + depth, w2, hh)
        _panel_lights(kit, frame, [(u0 + du, dv) for du in (3.0, 7.0, 11.0)
                                   for dv in (-4.0, 0.0, 4.0)], hh)
        return


def _terrazzo(scene: _Scene) -> str:
    rng = scene.rng
    image = tx.terrazzo_tiles(rng, [(200, 190, 172), (172, 162, 148)])
    return scene.texture("floor_tiles", image, tx.PHOTOS["gravel"].credit(
        "floor_tiles", "tinted into terrazzo floor tiles with grout lines (procedural)"))


def _lights_along(start: Vec2, end: Vec2, pitch: float, margin: float) -> list[Vec2]:
    length = math.dist(start, end)
    n = max(1, int((length - 2 * margin) // pitch) + 1)
    return [(start[0] + (end[0] - start[0]) * (margin + k * pitch) / length,
             start[1] + (end[1] - start[1]) * (margin + k * pitch) / length) for k in range(n)]


# ----------------------------------------------------------------------------- hallway


def _build_hallway(scene: _Scene) -> tuple[F64Array, str]:
    rng = scene.rng
    route = _Route().straight(HALLWAY_LENGTH_M)
    w, h = CORRIDOR_WIDTH_M / 2, CORRIDOR_HEIGHT_M
    ending, frame = scene.ending, _EndFrame.of(route)
    stop = _walls_stop(ending, HALL_BEYOND_M)
    x0, x1 = -HALL_BEHIND_M, HALLWAY_LENGTH_M + stop
    scene.centre, scene.extent = ((x0 + x1) / 2, 0.0), (x1 - x0) / 2 + 2
    scene.light = _indoor_lighting(scene.lighting)
    kit = _Indoor(scene, _indoor_style(rng), h)
    left = _Wall((x1, w), (x0, w), h)  # room on the left of start->end: faces -y
    right = _Wall((x0, -w), (x1, -w), h)
    back = _Wall((x0, w), (x0, -w), h)
    end = _Wall((x1, -w), (x1, w), h)
    for wall in (left, right, back):
        kit.wall(wall)
    exit_tex = scene.procedural("exit_wall", lambda: tx.exit_wall(
        rng, paint=kit.style.paint, height_m=h, width_m=CORRIDOR_WIDTH_M))
    if ending in ("corridor", "wall"):
        kit.wall(end, exit_tex, tile_m=CORRIDOR_WIDTH_M)
    if ending != "corridor":
        kit.cull = _cull_past(frame, (left, right), stop)

    def along(wall: _Wall, x: float) -> float:  # corridor x -> distance along the wall
        return wall.s_of((x, 0.0))

    def jitter() -> float:
        return float(rng.uniform(-POSTER_JITTER_M, POSTER_JITTER_M))
    for x in (1.5, 4.5, 7.5, 10.5, 13.5):  # doors at a 3 m pitch: aliasing
        kit.door(left, along(left, x))
    for x in (3.0, 6.0, 12.0):  # photographs between the doors (x = 9 stays blank)
        kit.poster(left, along(left, x + jitter()))
    kit.notice_board(left, along(left, 0.0))
    for x in (0.0, 1.5, 3.0, 4.5):  # radiators at a 1.5 m pitch
        kit.textured_panel(right, along(right, x), 0.15, (1.0, 0.5), 0.08, "radiator", tx.radiator)
    for x in (10.5, 13.5):  # a blank stretch from 5.5 m to 10 m, then doors
        kit.door(right, along(right, x))
    kit.poster(right, along(right, 12.0 + jitter()), width=0.6)
    kit.notice(right, along(right, -1.2), "SEMINAR", (40, 90, 160))
    kit.poster(back, 1.0, width=0.6)
    kit.bin((9.0 + jitter(), -w + 0.25))
    kit.floor_and_ceiling(scene.centre, ((x1 - x0) / 2, w), _terrazzo(scene), 2 * FLOOR_TILE_M,
                          _lights_along((x0, 0.0), (x1, 0.0), LIGHT_PITCH_M, 1.0))
    if ending != "corridor":
        kit.cull = None

        def exit_doors(wall: _Wall) -> None:  # the glazed exit doors across the room or hall
            mat = scene.material("exit_doors", exit_tex)
            kit.panel(wall, wall.length / 2, 0.0, (CORRIDOR_WIDTH_M, h), POSTER_DEPTH_M, mat,
                      "exit_doors")
        _indoor_ending(kit, frame, ending, w, exit_doors, radiator=False)
    return route.waypoints(), (
        f"straight corridor {HALLWAY_LENGTH_M:g} m x {CORRIDOR_WIDTH_M:g} m x {h:g} m: doors "
        "every 3 m, radiators, dado panels and ceiling lights at fixed pitches, a blank stretch, "
        "framed photographs")


# ----------------------------------------------------------------------------- turn


def _build_turn(scene: _Scene) -> tuple[F64Array, str]:
    rng = scene.rng
    r = TURN_RADIUS_M
    route = _Route().straight(TURN_LEG1_M - r).arc(90.0, r).straight(TURN_LEG2_M - r)
    w, h = CORRIDOR_WIDTH_M / 2, CORRIDOR_HEIGHT_M
    ending, frame = scene.ending, _EndFrame.of(route)
    stop = _walls_stop(ending, HALL_BEYOND_M)
    cx = TURN_LEG1_M  # x of the second leg's centreline
    x0, y1 = -HALL_BEHIND_M, TURN_LEG2_M + stop
    scene.centre, scene.extent = ((x0 + cx + w) / 2, (y1 - w) / 2), 9.0
    scene.light = _indoor_lighting(scene.lighting)
    kit = _Indoor(scene, _indoor_style(rng), h)
    outer1 = _Wall((x0, -w), (cx + w, -w), h)  # right wall of leg 1
    outer2 = _Wall((cx + w, -w), (cx + w, y1), h)  # ahead at the corner, then leg 2's right
    inner1 = _Wall((cx - w, w), (x0, w), h)  # left wall of leg 1
    inner2 = _Wall((cx - w, y1), (cx - w, w), h)  # left wall of leg 2
    back = _Wall((x0, w), (x0, -w), h)
    end = _Wall((cx + w, y1), (cx - w, y1), h)
    for wall in (outer1, outer2, inner1, inner2, back, end):
        if wall is not end or ending in ("corridor", "wall"):
            kit.wall(wall)
    if ending != "corridor":
        kit.cull = _cull_past(frame, (outer2, inner2), stop)
    board_wall = _far_wall(frame, ending, h) or end  # the notice board faces the route's end
    def jitter() -> float:
        return float(rng.uniform(-POSTER_JITTER_M, POSTER_JITTER_M))

    # leg 1 (along +x): doors on the left, radiators and a photograph on the right
    kit.door(inner1, inner1.s_of((-1.0, 0.0)))
    kit.door(inner1, inner1.s_of((2.0, 0.0)))
    kit.poster(inner1, inner1.s_of((0.5 + jitter(), 0.0)))
    kit.poster(outer1, outer1.s_of((2.5 + jitter(), 0.0)))
    for x in (0.5, 4.0):
        kit.textured_panel(outer1, outer1.s_of((x, 0.0)), 0.15, (1.0, 0.5), 0.08, "radiator",
                           tx.radiator)
    # the corner: a window straight ahead before the turn
    kit.textured_panel(outer2, outer2.s_of((0.0, 0.0)), 0.8, (1.6, 1.3), POSTER_DEPTH_M,
                       "window", lambda: tx.window_view(rng))
    # leg 2 (along +y)
    kit.textured_panel(outer2, outer2.s_of((0.0, 2.6)), 0.0, (0.9, 1.9), 0.3, "bookshelf",
                       lambda: tx.bookshelf(rng, rows=456, cols=216))
    kit.door(outer2, outer2.s_of((0.0, 4.6)))
    kit.poster(inner2, inner2.s_of((0.0, 3.0 + jitter())), width=0.6)
    kit.notice(inner2, inner2.s_of((0.0, 4.6)), "LAB", (170, 50, 40))
    kit.door(inner2, inner2.s_of((0.0, 6.2)))
    kit.notice_board(board_wall, board_wall.length / 2)
    kit.poster(back, 1.0, width=0.6)
    kit.plant((cx + w - 0.4, -w + 0.4))
    half = ((cx + w - x0) / 2, (y1 + w) / 2)
    centre = ((cx + w + x0) / 2, (y1 - w) / 2)
    lamps = (_lights_along((x0, 0.0), (cx, 0.0), LIGHT_PITCH_M, 1.0)
             + _lights_along((cx, w + 0.6), (cx, y1), LIGHT_PITCH_M, 0.8))
    kit.floor_and_ceiling(centre, half, _terrazzo(scene), 2 * FLOOR_TILE_M, lamps)
    if ending != "corridor":
        kit.cull = None
        _indoor_ending(kit, frame, ending, w, lambda wall: None)
    return route.waypoints(), (
        f"L-shaped corridor, {TURN_LEG1_M:g} m then a 90 degree left turn (radius {r:g} m) "
        f"and {TURN_LEG2_M:g} m; doors, posters, a window ahead at the corner")


# ----------------------------------------------------------------------------- tight


TIGHT_ROOM = ((-1.6, 7.2), (-2.6, 2.6))  # x range, y range of the room (the route is inside)
TIGHT_HEIGHT_M = 2.8
CHAIR_HALF_M = 0.21
CHAIR_SEAT_Z_M = 0.45
CHAIR_BACK_M = 0.42
CHAIR_LEG_RADIUS_M = 0.015
CHAIR_COLOURS = ((0.75, 0.18, 0.15, 1.0), (0.16, 0.3, 0.62, 1.0), (0.3, 0.3, 0.32, 1.0),
                 (0.2, 0.52, 0.3, 1.0))


def _clear_of_route(fp: _Footprint, route: F64Array, others: Sequence[_Footprint]) -> bool:
    need = MIN_CLEARANCE_M + _CLEARANCE_MARGIN_M
    if float(fp.distance(route).min()) < need:
        return False
    corners = np.array([[sx * fp.half[0], sy * fp.half[1]] for sx in (-1, 1) for sy in (-1, 1)])
    c, s = math.cos(fp.yaw), math.sin(fp.yaw)
    world = corners @ np.array([[c, s], [-s, c]]) + np.asarray(fp.centre)
    pts = np.vstack([world, np.asarray(fp.centre)[None, :]])
    return all(float(o.distance(pts).min()) > 0.05 for o in others)


def _push_clear(fp: _Footprint, route: F64Array, direction: Vec2,
                others: Sequence[_Footprint]) -> _Footprint:
    """Move ``fp`` along ``direction`` in 2 cm steps until it clears the route and the others."""
    step = 0.02
    for k in range(400):
        moved = _Footprint(fp.name, (fp.centre[0] + k * step * direction[0],
                                    fp.centre[1] + k * step * direction[1]), fp.half, fp.yaw)
        if _clear_of_route(moved, route, others):
            return moved
    raise ConfigError(f"could not place {fp.name} clear of the route")  # pragma: no cover


def _chair(scene: _Scene, fp: _Footprint, seat_mat: str, frame_mat: str) -> None:
    """Seat, back rest and four legs; the seat's outline ``fp`` contains all of them."""
    (x, y), yaw, half = fp.centre, fp.yaw, fp.half[0]
    c, s = math.cos(yaw), math.sin(yaw)

    def local(u: float, v: float) -> Vec2:
        return (x + c * u - s * v, y + s * u + c * v)

    seat_t = 0.025
    scene.box("chair_seat", (x, y, CHAIR_SEAT_Z_M), (half, half, seat_t), seat_mat, yaw)
    back_t = 0.02
    bx, by = local(-half + back_t, 0.0)
    scene.box("chair_back", (bx, by, CHAIR_SEAT_Z_M + seat_t + CHAIR_BACK_M / 2 + 0.05),
              (back_t, half, CHAIR_BACK_M / 2), seat_mat, yaw)
    leg_h = (CHAIR_SEAT_Z_M - seat_t) / 2
    inset = half - 0.03
    for u in (-inset, inset):
        for v in (-inset, inset):
            scene.geom("chair_leg", "cylinder", (*local(u, v), leg_h),
                       (CHAIR_LEG_RADIUS_M, leg_h), frame_mat, obstacle=True)


def _carton(scene: _Scene, fp: _Footprint, height: float, mat: str) -> None:
    scene.box("box", (*fp.centre, height / 2), (*fp.half, height / 2), mat, fp.yaw)
    if height < 0.5 and scene.rng.random() < 0.5:  # a smaller box on top
        top = (fp.half[0] * 0.75, fp.half[1] * 0.7, height * 0.4)
        scene.box("box", (*fp.centre, height + top[2]), top, mat, fp.yaw + 0.3)


def _build_tight(scene: _Scene) -> tuple[F64Array, str]:
    rng = scene.rng
    route = _Route().straight(TIGHT_STRAIGHT_M)
    for turn in TIGHT_ARCS_DEG:
        route.arc(turn, TIGHT_RADIUS_M)
    route.straight(TIGHT_STRAIGHT_M)
    dense = route.polyline()
    (rx0, rx1), (ry0, ry1) = TIGHT_ROOM
    h = TIGHT_HEIGHT_M
    scene.centre, scene.extent = ((rx0 + rx1) / 2, (ry0 + ry1) / 2), 6.0
    scene.light = _indoor_lighting(scene.lighting)
    kit = _Indoor(scene, _indoor_style(rng), h)
    north = _Wall((rx1, ry1), (rx0, ry1), h)
    south = _Wall((rx0, ry0), (rx1, ry0), h)
    west = _Wall((rx0, ry1), (rx0, ry0), h)
    east = _Wall((rx1, ry0), (rx1, ry1), h)
    ending, frame = scene.ending, _EndFrame.of(route)
    room_x1 = rx1  # the room's far end, nearer in a wall or open ending
    walls = [north, south, west, east]
    if ending in ("wall", "open"):
        stop = _walls_stop(ending, 0.0)
        room_x1 = frame.at(stop, 0.0)[0]
        walls = [_Wall((room_x1, ry1), (rx0, ry1), h), west, _Wall((rx0, ry0), (room_x1, ry0), h)]
        if ending == "wall":
            walls.append(_Wall((room_x1, ry0), (room_x1, ry1), h))
        kit.cull = _cull_past(frame, (north, south, east), stop)
    for wall in walls:
        kit.wall(wall)
    kit.textured_panel(east, 2.6, 0.0, (1.0, 2.0), 0.3, "bookshelf", lambda: tx.bookshelf(rng))
    kit.textured_panel(east, 1.2, 0.85, (1.5, 1.0), 0.03, "whiteboard", lambda: tx.whiteboard(rng))
    kit.door(east, 4.2)
    kit.textured_panel(north, 2.0, 0.8, (1.6, 1.3), POSTER_DEPTH_M, "window",
                       lambda: tx.window_view(rng))
    kit.poster(north, 4.6)
    kit.poster(north, 6.6, width=0.6)
    kit.textured_panel(south, 1.4, 0.0, (1.0, 2.0), 0.3, "bookshelf", lambda: tx.bookshelf(rng))
    kit.poster(south, 3.6)
    kit.notice(south, 5.2, "MEETING", (30, 120, 90))
    kit.door(south, 6.8)
    kit.poster(west, 2.6, width=0.6)
    kit.notice_board(west, 4.0)

    fabric = scene.procedural("fabric", lambda: tx.fabric(rng, (215, 215, 215)))
    seat_mats = [scene.material(f"chair_{k}", fabric, repeat=(2.0, 2.0), rgba=rgba)
                 for k, rgba in enumerate(CHAIR_COLOURS)]
    frame_mat = scene.material("chair_frame", rgba=(0.2, 0.2, 0.22, 1.0), specular=0.5)
    carton = scene.material("carton", scene.procedural("cardboard", lambda: tx.cardboard(rng)))
    placed: list[_Footprint] = []
    # one chair in the middle of each full bend (the route weaves around them) ...
    for k, arc in enumerate(a for a in route.arcs if abs(a.turn) > math.radians(60)):
        mid = arc.start_heading + arc.turn / 2
        side = math.copysign(1.0, arc.turn)
        away = (-side * math.sin(mid), side * math.cos(mid))  # from the apex to the centre
        yaw = mid + float(rng.uniform(-0.4, 0.4))
        fp = _push_clear(_Footprint(f"chair{k}", arc.centre, (CHAIR_HALF_M,) * 2, yaw), dense,
                         away, placed)
        placed.append(fp)
        _chair(scene, fp, seat_mats[k % len(seat_mats)], frame_mat)
        # ... and an obstacle outside the bend, so the robot passes between the two
        apex = (arc.centre[0] - away[0] * arc.radius, arc.centre[1] - away[1] * arc.radius)
        half = (float(rng.uniform(0.2, 0.3)), float(rng.uniform(0.2, 0.3)))
        outer = _push_clear(_Footprint(f"outer{k}", apex, half, float(rng.uniform(0, math.pi))),
                            dense, (-away[0], -away[1]), placed)
        placed.append(outer)
        if k % 2:
            _chair(scene, _Footprint(outer.name, outer.centre, (CHAIR_HALF_M,) * 2, outer.yaw),
                   seat_mats[(k + 1) % len(seat_mats)], frame_mat)
        else:
            _carton(scene, outer, float(rng.uniform(0.35, 0.6)), carton)
    # clutter at the start and the end of the course (before a doorway's wall)
    end_s = route_length(dense) - (0.9 if ending == "doorway" else 0.2)
    for k, (s, side) in enumerate(((0.3, 1.0), (0.3, -1.0), (end_s, 1.0), (end_s, -1.0))):
        (px, py), heading = route.point_at(s)
        normal = (-math.sin(heading) * side, math.cos(heading) * side)
        half = (float(rng.uniform(0.18, 0.3)), float(rng.uniform(0.18, 0.3)))
        fp = _push_clear(_Footprint(f"clutter{k}", (px + normal[0] * 0.6, py + normal[1] * 0.6),
                                   half, float(rng.uniform(0, math.pi))), dense, normal, placed)
        placed.append(fp)
        if k % 2:
            _carton(scene, fp, float(rng.uniform(0.3, 0.7)), carton)
        else:
            chair = _Footprint(fp.name, fp.centre, (CHAIR_HALF_M,) * 2, fp.yaw)
            _chair(scene, chair, seat_mats[(k + 2) % len(seat_mats)], frame_mat)
    floor = scene.procedural("parquet", lambda: tx.parquet(rng))
    lamps = [(x, y) for x in (0.0, 2.4, 4.8) for y in (-1.2, 1.2)]
    if ending == "corridor":
        kit.floor_and_ceiling(scene.centre, ((rx1 - rx0) / 2, (ry1 - ry0) / 2), floor,
                              PARQUET_REPEAT_M, lamps)
    else:
        if ending == "doorway":  # the last row of lights moves past the door wall
            lamps = [(x + 0.8 if x > 4.0 else x, y) for x, y in lamps]
        kit.floor_and_ceiling(((rx0 + room_x1) / 2, (ry0 + ry1) / 2),
                              ((room_x1 - rx0) / 2, (ry1 - ry0) / 2), floor, PARQUET_REPEAT_M,
                              lamps)
        kit.cull = None
        half_width = (ry1 - ry0) / 2
        if ending == "doorway":  # the room goes on behind the door wall
            _door_wall(kit, frame, half_width, kit.wall_tex)
        else:
            _indoor_ending(kit, frame, ending, half_width, lambda wall: None)
        if ending == "wall":
            end = walls[-1]
            kit.textured_panel(end, half_width, 0.85, (1.5, 1.0), 0.03, "whiteboard",
                               lambda: tx.whiteboard(rng))
            kit.textured_panel(end, half_width + 1.6, 0.0, (1.0, 2.0), 0.3, "bookshelf",
                               lambda: tx.bookshelf(rng))
    return route.waypoints(), (
        f"slalom of {route_length(dense):.1f} m between chairs and boxes in a furnished room "
        f"(turn radius {TIGHT_RADIUS_M:g} m, clearance >= {MIN_CLEARANCE_M:g} m)")


# ----------------------------------------------------------------------------- outdoor


GROUND_HALF_M = 160.0
GRASS_TILE_M = 2.0
TREE_ZONE_M = (0.0, 54.0)  # route distance with trees and shrubs
BUILDINGS = (  # (route distance from, to, side (+1 left), setback, depth, storeys)
    (55.0, 79.0, 1.0, 5.5, 12.0, 3),
    (69.0, 98.0, -1.0, 6.5, 14.0, 4),
)
STOREY_M = 3.5
BAY_M = 3.5
LAMP_PITCH_M = 16.0
BENCH_AT_M = (14.0, 38.0)  # route distances of the benches (left side)
BENCH_LATERAL_M = 1.75
BENCH_KEEPOUT_M = 1.6  # no shrubs this close (along the route) to a bench
FAR_TREES = 10
SECOND_HALF_TREES = ((60.0, -5.0), (64.0, -9.0), (84.0, 5.0), (90.0, 8.5), (97.0, 4.5))
END_TREES = 9
SKYLINE_CLUMPS = 12
SKYLINE_DISTANCE_M = (75.0, 115.0)


@dataclass(frozen=True)
class _OutdoorMaterials:
    bark: str
    leaves: tuple[str, ...]
    shrub: tuple[str, ...]
    metal: str
    bench: str


def _walkway(scene: _Scene, route: _Route) -> None:
    """Concrete slabs along the route (from 3 m before the start to 6 m past the end)."""
    rng = scene.rng
    slab_tex = scene.texture("walkway", tx.concrete_slab(rng, length_m=WALKWAY_SLAB_M,
                                                         width_m=WALKWAY_WIDTH_M),
                             tx.PHOTOS["gravel"].credit("walkway",
                                                        "lightened into concrete slabs "
                                                        "(procedural joints and stains)"))
    total = route_length(route.polyline())
    s = -3.0
    long_run = 4
    while s < total + 6.0:
        (x0, y0), h0 = route.point_at(max(s, 0.0))
        if s < 0.0:
            x0, y0 = x0 + s * math.cos(h0), y0 + s * math.sin(h0)
        (_, _), h1 = route.point_at(s + long_run * WALKWAY_SLAB_M)
        slabs = long_run if abs(h1 - h0) < 1e-3 or s > total else 1
        length = slabs * WALKWAY_SLAB_M
        mat = scene.material(f"walkway_{slabs}", slab_tex, repeat=(slabs, 1.0), specular=0.15)
        cx, cy = x0 + length / 2 * math.cos(h0), y0 + length / 2 * math.sin(h0)
        scene.box("walkway", (cx, cy, WALKWAY_TOP_M / 2),
                  (length / 2, WALKWAY_WIDTH_M / 2, WALKWAY_TOP_M / 2), mat, h0, obstacle=False)
        s += length


def _tree(scene: _Scene, xy: Vec2, mats: _OutdoorMaterials, scale: float = 1.0) -> None:
    """A trunk and a crown of one or two ellipsoids (``scale`` 1: about 6 m tall)."""
    rng = scene.rng
    trunk_h = float(rng.uniform(2.0, 3.2)) * scale
    radius = float(rng.uniform(0.14, 0.26)) * scale
    scene.geom("trunk", "cylinder", (*xy, (trunk_h + 0.6) / 2), (radius, (trunk_h + 0.6) / 2),
               mats.bark, obstacle=True)
    scene.casters.append(_Caster("column", (*xy, 0.0), (radius, trunk_h, 0.0)))
    rh, rv = float(rng.uniform(1.6, 2.6)) * scale, float(rng.uniform(1.4, 2.1)) * scale
    leaves = mats.leaves[int(rng.integers(len(mats.leaves)))]
    scene.geom("canopy", "ellipsoid", (*xy, trunk_h + rv), (rh, rh, rv), leaves)
    crown = (rh * CROWN_SHADOW_SCALE, rh * CROWN_SHADOW_SCALE, rv)  # main and side canopies
    scene.casters.append(_Caster("blob", (*xy, trunk_h + rv), crown))
    for _ in range(int(rng.integers(0, 2))):
        a = float(rng.uniform(0, 2 * math.pi))
        d = rh * float(rng.uniform(0.4, 0.7))
        sub = (rh * 0.65, rh * 0.6, rv * 0.7)
        centre = (xy[0] + d * math.cos(a), xy[1] + d * math.sin(a),
                  trunk_h + rv * float(rng.uniform(0.6, 1.3)))
        scene.geom("canopy", "ellipsoid", centre, sub, leaves, yaw=a)  # inside the main shadow


def _beside(route: _Route, s: float, lateral: float) -> tuple[Vec2, float]:
    """The point ``lateral`` to the left of the route at distance ``s``, and the heading there."""
    (x, y), h = route.point_at(s)
    return (x - lateral * math.sin(h), y + lateral * math.cos(h)), h


def _vegetation(scene: _Scene, route: _Route, mats: _OutdoorMaterials) -> None:
    """Trees and shrubs along the first half, trees by the buildings and past the end, skyline.

    The skyline is a ring of distant tree clumps standing on the horizon.
    """
    rng = scene.rng
    dense = route.polyline()
    total = route_length(dense)
    for side in (1.0, -1.0):
        s = float(rng.uniform(0.0, 3.0))
        while s < TREE_ZONE_M[1]:
            _tree(scene, _beside(route, s, side * float(rng.uniform(3.2, 8.0)))[0], mats)
            s += float(rng.uniform(4.0, 7.5))
        s = float(rng.uniform(0.0, 2.0))
        while s < TREE_ZONE_M[1] + 2.0:
            near_bench = side > 0 and any(abs(s - b) < BENCH_KEEPOUT_M for b in BENCH_AT_M)
            if not near_bench:
                _shrub(scene, route, dense, s, side, mats)
            s += float(rng.uniform(1.5, 4.0))
    for _ in range(FAR_TREES):  # behind the first half's rows
        s = float(rng.uniform(*TREE_ZONE_M))
        side = float(rng.choice([-1.0, 1.0]))
        _tree(scene, _beside(route, s, side * float(rng.uniform(14.0, 26.0)))[0], mats,
              scale=float(rng.uniform(1.2, 1.6)))
    for s, lateral in SECOND_HALF_TREES:
        _tree(scene, _beside(route, s, lateral + float(rng.uniform(-1.0, 1.0)))[0], mats,
              scale=float(rng.uniform(0.9, 1.3)))
    for _ in range(END_TREES):  # a grove ahead of the end of the route (further: open ending)
        s = total + float(rng.uniform(8.0, 30.0)) + GROVE_SHIFT_M[scene.ending]
        (x, y), h = route.point_at(total)
        lateral = float(rng.uniform(-14.0, 14.0))
        xy = (x + (s - total) * math.cos(h) - lateral * math.sin(h),
              y + (s - total) * math.sin(h) + lateral * math.cos(h))
        _tree(scene, xy, mats, scale=float(rng.uniform(1.0, 1.5)))
    for k in range(SKYLINE_CLUMPS):  # distant clumps of trees standing on the horizon
        a = 2 * math.pi * (k + float(rng.uniform(-0.3, 0.3))) / SKYLINE_CLUMPS
        d = float(rng.uniform(*SKYLINE_DISTANCE_M))
        rh, rv = float(rng.uniform(8.0, 14.0)), float(rng.uniform(5.0, 9.0))
        xy = (scene.centre[0] + d * math.cos(a), scene.centre[1] + d * math.sin(a))
        scene.geom("skyline", "ellipsoid", (*xy, 0.5 * rv), (rh, rh * 0.8, rv),
                   mats.leaves[k % len(mats.leaves)], yaw=a)


def _shrub(scene: _Scene, route: _Route, dense: F64Array, s: float, side: float,
           mats: _OutdoorMaterials) -> None:
    rng = scene.rng
    size = float(rng.uniform(0.35, 0.8))
    lateral = side * (WALKWAY_WIDTH_M / 2 + MIN_CLEARANCE_M + _CLEARANCE_MARGIN_M + size
                      + float(rng.uniform(0.4, 2.5)))
    xy, h = _beside(route, s, lateral)
    mat = mats.shrub[int(rng.integers(len(mats.shrub)))]
    if _clear_of_route(_Footprint("shrub", xy, (size, size * 0.8), h), dense, ()):
        radii = (size, size * 0.8, size * 0.75)
        scene.geom("shrub", "ellipsoid", (*xy, size * 0.55), radii, mat, yaw=h, obstacle=True)
        scene.casters.append(_Caster("blob", (*xy, size * 0.55), radii, h))


def _building(scene: _Scene, route: _Route, spec: tuple[float, float, float, float, float, int],
              index: int) -> None:
    rng = scene.rng
    s0, s1, side, setback, depth, storeys = spec
    styles = [tx.FacadeStyle((92, 38, 28), (196, 176, 160), (236, 234, 226), (70, 88, 112),
                             (150, 170, 186)),
              tx.FacadeStyle((118, 62, 40), (206, 190, 170), (60, 62, 66), (62, 76, 90),
                             (170, 184, 190), window_w=1.2, window_h=1.9, sill_z=0.8)]
    style = styles[index % len(styles)]
    name = f"facade{index}"
    img = tx.brick_facade(rng, style, bay_w_m=BAY_M, storey_m=STOREY_M)
    tex = scene.texture(name, img, tx.PHOTOS["brick"].credit(
        name, "tinted, tiled, with procedural windows"))
    (ax, ay), heading = _beside(route, s0, side * setback)
    length = s1 - s0
    height = storeys * STOREY_M
    dx, dy = math.cos(heading), math.sin(heading)
    nx, ny = -dy * side, dx * side  # away from the route
    corners = [(ax, ay), (ax + length * dx, ay + length * dy),
               (ax + length * dx + depth * nx, ay + length * dy + depth * ny),
               (ax + depth * nx, ay + depth * ny)]
    thick = 0.3
    for k in range(4):
        p, q = corners[k], corners[(k + 1) % 4]
        wall_len = math.dist(p, q)
        mat = scene.material(f"{name}_x{_fmt(wall_len)}", tex,
                             repeat=(wall_len / BAY_M, storeys), specular=0.05)
        yaw = math.atan2(q[1] - p[1], q[0] - p[0])
        inward = (-(q[1] - p[1]) / wall_len * side, (q[0] - p[0]) / wall_len * side)
        mid = ((p[0] + q[0]) / 2 + inward[0] * thick / 2, (p[1] + q[1]) / 2 + inward[1] * thick / 2)
        scene.box("building", (*mid, height / 2), (wall_len / 2, thick / 2, height / 2), mat, yaw)
    roof = scene.material("roof", rgba=(0.3, 0.3, 0.32, 1.0))
    coping = scene.material("coping", rgba=(0.78, 0.76, 0.72, 1.0))
    centre = (ax + length / 2 * dx + depth / 2 * nx, ay + length / 2 * dy + depth / 2 * ny)
    scene.casters.append(_Caster("block", (*centre, 0.0), (length / 2, depth / 2, height),
                                 heading))
    scene.box("roof", (*centre, height - 0.05), (length / 2, depth / 2, 0.05), roof, heading,
              obstacle=False)
    scene.box("coping", (*centre, height + 0.15), (length / 2 + 0.1, depth / 2 + 0.1, 0.15), coping,
              heading, obstacle=False)
    door_s = length * float(rng.uniform(0.3, 0.7))
    door_xy = (ax + door_s * dx - nx * 0.05, ay + door_s * dy - ny * 0.05)
    door = scene.material("building_door", scene.procedural("entrance", lambda: tx.door(
        rng, leaf=(70, 60, 55), width_m=1.6, height_m=2.4)))
    scene.box("entrance", (*door_xy, 1.2), (0.08, 0.8, 1.2), door, math.atan2(-ny, -nx))
    scene.box("canopy_roof", (door_xy[0] - nx * 0.6, door_xy[1] - ny * 0.6, 2.7),
              (0.7, 1.3, 0.06), coping, math.atan2(-ny, -nx), obstacle=False)


def _furniture(scene: _Scene, route: _Route, mats: _OutdoorMaterials) -> None:
    total = route_length(route.polyline())
    s = 6.0
    while s < total:
        xy, _ = _beside(route, s, -1.5)
        scene.geom("lamp_post", "cylinder", (*xy, 2.0), (0.06, 2.0), mats.metal, obstacle=True)
        scene.geom("lamp", "sphere", (*xy, 4.1), (0.2,), mats.metal)
        scene.casters.append(_Caster("column", (*xy, 0.0), (0.06, 4.0, 0.0)))
        scene.casters.append(_Caster("blob", (*xy, 4.1), (0.2, 0.2, 0.2)))
        s += LAMP_PITCH_M
    for s in BENCH_AT_M:
        xy, h = _beside(route, s, BENCH_LATERAL_M)
        c, n = (math.cos(h), math.sin(h)), (-math.sin(h), math.cos(h))
        scene.box("bench_seat", (*xy, 0.45), (0.8, 0.2, 0.03), mats.bench, h)
        scene.box("bench_back", (xy[0] + n[0] * 0.2, xy[1] + n[1] * 0.2, 0.7), (0.8, 0.03, 0.2),
                  mats.bench, h)
        for u in (-0.7, 0.7):
            scene.box("bench_leg", (xy[0] + c[0] * u, xy[1] + c[1] * u, 0.21), (0.04, 0.2, 0.21),
                      mats.metal, h)
        scene.casters.append(_Caster("block", (*xy, 0.0), (0.8, 0.2, 0.6), h))


def _shadow_decals(scene: _Scene, azimuth_deg: float, elevation_deg: float) -> None:
    """Bake the sun's shadows of the casters near the route onto the ground.

    A point at height z throws its shadow z / tan(elevation) away from the sun; an ellipsoid's
    shadow is an ellipse stretched by 1 / sin(elevation) along the sun's azimuth. Only shadows
    reaching within :data:`SHADOW_REACH_M` of the route are kept (translucent geoms cost two
    blended passes on a CPU renderer).
    """
    mat = scene.material("shadow", rgba=SHADOW_RGBA, specular=0.0)
    el = math.radians(elevation_deg)
    away = math.radians(azimuth_deg) + math.pi  # direction the shadows point
    sd = (math.cos(away), math.sin(away))
    cot = 1.0 / math.tan(el)
    route = scene.route_hint
    for c in scene.casters:
        x, y, z = c.centre
        if c.kind == "blob":
            across = (c.size[0] + c.size[1]) / 2
            along = math.hypot(across * math.sin(el), c.size[2] * math.cos(el)) / math.sin(el)
            kind, centre = "ellipsoid", (x + z * cot * sd[0], y + z * cot * sd[1])
            half, yaw = (along, across), away
        elif c.kind == "column":
            r, reach = c.size[0], c.size[1] * cot
            kind, centre = "box", (x + reach / 2 * sd[0], y + reach / 2 * sd[1])
            half, yaw = (reach / 2 + r, r), away
        else:
            kx, ky = c.size[2] * cot * sd[0], c.size[2] * cot * sd[1]
            u = (math.cos(c.yaw), math.sin(c.yaw))
            ku, kv = kx * u[0] + ky * u[1], -kx * u[1] + ky * u[0]
            kind, centre = "box", (x + kx / 2, y + ky / 2)
            half, yaw = (c.size[0] + abs(ku) / 2, c.size[1] + abs(kv) / 2), c.yaw
        outline = _Footprint("shadow", centre, half, yaw)
        if route is None or float(outline.distance(route).min()) <= SHADOW_REACH_M:
            scene.decal(kind, centre, half, yaw, mat)


def _outdoor_ending(scene: _Scene, frame: _EndFrame) -> None:
    """A garden wall across the path (``wall``), a garden gate (``doorway``) or a plaza."""
    rng = scene.rng
    if scene.ending == "open":
        length, width = PLAZA_M
        tex = scene.texture("plaza", tx.concrete_slab(rng, length_m=3.0, width_m=3.0),
                            tx.PHOTOS["gravel"].credit("plaza", "lightened into paving slabs "
                                                       "(procedural joints and stains)"))
        mat = scene.material("plaza", tex, repeat=(1 / 3.0, 1 / 3.0), uniform=True,
                             specular=0.1)
        top = WALKWAY_TOP_M / 2  # under the walkway's slabs where the two overlap
        frame.box(scene, "plaza", length / 2 - 2.0, 0.0, top / 2,
                  (length / 2, width / 2, top / 2), mat, obstacle=False)
        return
    wall_w, wall_h, thick = GARDEN_WALL_M
    tex = scene.texture("garden_wall", tx.brick_wall(
        rng, dark=(104, 46, 32), light=(200, 168, 146), width_m=2.4, height_m=wall_h),
        tx.PHOTOS["brick"].credit("garden_wall", "tinted, with a procedural coping"))
    stone = scene.material("stone", rgba=(0.72, 0.7, 0.66, 1.0), specular=0.05)
    gate = scene.ending == "doorway"
    u = -thick / 2 if gate else END_WALL_AHEAD_M + thick / 2  # the wall's centre line
    inner = GATE_WIDTH_M / 2 + GATE_PILLAR_M[0] if gate else -wall_w / 2
    pieces = ((inner, wall_w / 2), (-wall_w / 2, -inner)) if gate else ((-wall_w / 2, wall_w / 2),)
    yaw = frame.heading + math.pi / 2
    for v0, v1 in pieces:
        span = v1 - v0
        mat = scene.material(f"garden_wall_x{_fmt(span / 2.4)}", tex, repeat=(span / 2.4, 1.0),
                             specular=0.05)
        v = (v0 + v1) / 2
        frame.box(scene, "garden_wall", u, v, wall_h / 2, (thick / 2, span / 2, wall_h / 2), mat)
        frame.box(scene, "coping", u, v, wall_h + 0.04, (thick / 2 + 0.04, span / 2, 0.04), stone,
                  obstacle=False)
        scene.casters.append(_Caster("block", (*frame.at(u, v), 0.0),
                                     (span / 2, thick / 2, wall_h), yaw))
    if not gate:
        return
    side, tall = GATE_PILLAR_M
    for sign in (1.0, -1.0):
        v = sign * (GATE_WIDTH_M / 2 + side / 2)
        frame.box(scene, "gate_pillar", u, v, tall / 2, (side / 2 + 0.05, side / 2, tall / 2),
                  stone)
        frame.box(scene, "pillar_cap", u, v, tall + 0.08, (side / 2 + 0.1, side / 2 + 0.05, 0.08),
                  stone, obstacle=False)
        scene.casters.append(_Caster("block", (*frame.at(u, v), 0.0),
                                     (side / 2, side / 2 + 0.05, tall), yaw))
    water = scene.material("water", rgba=(0.3, 0.45, 0.55, 1.0), specular=0.6, shininess=0.8)
    centre = frame.at(FOUNTAIN_AHEAD_M, 0.0)
    r = FOUNTAIN_RADIUS_M
    scene.geom("fountain", "cylinder", (*centre, 0.225), (r, 0.225), stone, obstacle=True)
    scene.geom("water", "cylinder", (*centre, 0.44), (r - 0.12, 0.02), water)
    scene.geom("fountain_column", "cylinder", (*centre, 1.0), (0.18, 0.6), stone)
    scene.geom("fountain_bowl", "cylinder", (*centre, 1.6), (0.5, 0.06), stone)
    scene.casters.append(_Caster("column", (*centre, 0.0), (r, 0.45, 0.0)))
    scene.casters.append(_Caster("column", (*centre, 0.0), (0.5, 1.66, 0.0)))


LEAF_PALETTES = (((22, 58, 18), (110, 160, 60)), ((30, 66, 30), (130, 170, 80)),
                 ((40, 60, 20), (150, 150, 60)))
SHRUB_PALETTES = (((16, 46, 16), (80, 130, 50)), ((28, 50, 24), (120, 140, 70)))


def _foliage_material(scene: _Scene, name: str, palette: tuple[tx.RGB, tx.RGB],
                      repeat: Vec2, gaps: float) -> str:
    rng = scene.rng
    dark, light = palette
    tex = scene.procedural(name, lambda: tx.foliage(rng, dark=dark, light=light, gaps=gaps))
    return scene.material(name, tex, repeat=repeat, specular=0.05)


def _build_outdoor(scene: _Scene) -> tuple[F64Array, str]:
    rng = scene.rng
    t = OUTDOOR_RADIUS_M * math.tan(math.radians(OUTDOOR_BEND_DEG) / 2)
    route = (_Route().straight(OUTDOOR_LEG_M - t).arc(OUTDOOR_BEND_DEG, OUTDOOR_RADIUS_M)
             .straight(OUTDOOR_LEG_M - t))
    way = route.waypoints()
    scene.route_hint = way
    lo, hi = way.min(axis=0), way.max(axis=0)
    scene.centre = (float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2)
    scene.extent = float(np.linalg.norm(hi - lo)) / 2 + 10.0
    scene.light = _outdoor_lighting(scene.lighting, scene.centre, scene.extent)
    assert scene.light.sky is not None
    scene.skybox(tx.sky_faces(np.random.default_rng(rng.integers(2**31)), scene.light.sky))
    grass = scene.texture("grass", tx.grass(rng), tx.PHOTOS["grass"].credit(
        "grass", "tinted green with procedural patches"))
    scene.plane("ground", scene.centre, (GROUND_HALF_M, GROUND_HALF_M), 0.0,
                scene.material("grass", grass, repeat=(1 / GRASS_TILE_M,) * 2, uniform=True,
                               specular=0.0))
    _walkway(scene, route)
    leaves = tuple(_foliage_material(scene, f"leaves{k}", pal, (4.0, 3.0), 0.15)
                   for k, pal in enumerate(LEAF_PALETTES))
    shrub = tuple(_foliage_material(scene, f"shrub{k}", pal, (3.0, 2.0), 0.08)
                  for k, pal in enumerate(SHRUB_PALETTES))
    bark = scene.material("bark", scene.procedural("bark", lambda: tx.bark(rng)), repeat=(3.0, 2.0))
    metal = scene.material("metal", rgba=(0.18, 0.2, 0.2, 1.0), specular=0.4)
    bench = scene.material("bench", scene.procedural("bench_wood", lambda: tx.wood(
        rng, (128, 256), (150, 100, 60))), repeat=(1.0, 1.0))
    mats = _OutdoorMaterials(bark, leaves, shrub, metal, bench)
    _vegetation(scene, route, mats)
    for k, spec in enumerate(BUILDINGS):
        _building(scene, route, spec, k)
    _furniture(scene, route, mats)
    if scene.ending != "corridor":
        _outdoor_ending(scene, _EndFrame.of(route))
    if scene.light.shadow_decals:
        _shadow_decals(scene, *AFTERNOON_SUN)
    return way, (
        f"{route_length(way):.0f} m walkway: trees and shrubs along the first half, two brick "
        "buildings along the second; grass, concrete slabs, sky box; lighting "
        f"{scene.lighting!r}")


_BUILDERS: dict[str, Callable[[_Scene], tuple[F64Array, str]]] = {
    "hallway": _build_hallway,
    "turn": _build_turn,
    "tight": _build_tight,
    "outdoor": _build_outdoor,
}
