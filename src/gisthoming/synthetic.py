"""A tiny procedural renderer of a textured corridor, for demos and tests with ground truth.

Conventions
-----------
World axes: x runs down the corridor, y points to the LEFT, z points up (right-handed).
The walls are the planes y = +half_width (left) and y = -half_width (right), the floor is
z = 0, the ceiling z = height, the end wall x = length + 2 and a back wall x = -2.

Yaw is in radians about +z: 0 looks along +x, POSITIVE yaw = turned LEFT (counter-clockwise
seen from above, ROS REP 103). Consequence: when the camera yaws left, the scene content moves
to the RIGHT in the image (image x grows to the right), by about ``f * tan(yaw)`` pixels with
``f = (width / 2) / tan(hfov / 2)``. This matches the heading-offset sign in
:mod:`gisthoming.config`.

Images are BGR ``uint8`` arrays of shape (height, width, 3), as OpenCV produces them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

U8Array = NDArray[np.uint8]
F32Array = NDArray[np.float32]
F64Array = NDArray[np.float64]

PX_PER_M = 100  # texture resolution of every surface
_PAD = 2  # replicated border around each texture inside the atlas
_BACK_X = -2.0  # the back wall; wall textures span [_BACK_X, length + 2]
_SHADING = 0.03  # intensity factor 1 / (1 + _SHADING * depth_m)


@dataclass(frozen=True)
class CorridorWorld:
    """Geometry and texture seed of a straight corridor (all lengths in metres).

    Call :meth:`build` to get the textured :class:`Corridor` that :func:`render` draws.
    """

    length_m: float = 12.0
    half_width_m: float = 1.0
    height_m: float = 2.5
    camera_height_m: float = 1.0
    seed: int = 0

    def build(self) -> Corridor:
        """Return the textured corridor (built once per distinct world, then cached)."""
        return _build(self)


@dataclass(frozen=True, eq=False)
class Corridor:
    """A :class:`CorridorWorld` with its textures, packed into one atlas for sampling.

    Attributes
    ----------
    world : CorridorWorld
    textures : dict of str to ndarray, each shape (rows, cols, 3), uint8 BGR
        ``left``, ``right`` (walls, rows = height, cols = x from -2 m), ``floor``, ``ceiling``
        (rows = y from -half_width, cols = x from -2 m), ``end``, ``back`` (rows = height).
    atlas : ndarray, shape (A, B, 3), uint8
        All textures with a replicated border, stacked.
    origins : dict of str to (row, col)
        Atlas position of each texture's first texel.
    """

    world: CorridorWorld
    textures: dict[str, U8Array]
    atlas: U8Array
    origins: dict[str, tuple[int, int]]


@dataclass
class SyntheticRun:
    """Frames of one drive through the corridor with their ground-truth poses.

    Attributes
    ----------
    frames : list of ndarray, each shape (height, width, 3), uint8 BGR
    x, y, yaw : ndarray, shape (N,)
        Camera position (m) and yaw (rad, positive = left) of each frame.
    """

    frames: list[U8Array]
    x: F64Array
    y: F64Array
    yaw: F64Array

    def __len__(self) -> int:
        return len(self.frames)


def _noise(rng: np.random.Generator, rows: int, cols: int) -> F32Array:
    """Return multi-scale smooth noise of roughly unit amplitude, shape (rows, cols)."""
    out = np.zeros((rows, cols), np.float32)
    for cell, amp in ((150, 1.0), (40, 0.6), (12, 0.4), (3, 0.25)):
        small = rng.standard_normal((rows // cell + 2, cols // cell + 2)).astype(np.float32)
        out += amp * cv2.resize(small, (cols, rows), interpolation=cv2.INTER_CUBIC)
    return out


def _surface(rng: np.random.Generator, rows: int, cols: int, lo: int, hi: int) -> F32Array:
    """Return a base colour modulated by smooth noise, shape (rows, cols, 3), float32."""
    base = rng.uniform(lo, hi, 3).astype(np.float32)
    return base + 14.0 * _noise(rng, rows, cols)[..., None]


def _poster(rng: np.random.Generator, img: F32Array, r0: int, r1: int, c0: int, c1: int) -> None:
    """Paint a framed poster with a random pattern into ``img[r0:r1, c0:c1]``."""
    r1, c1 = min(r1, img.shape[0]), min(c1, img.shape[1])
    if r1 - r0 < 8 or c1 - c0 < 8:
        return
    a, b = rng.uniform(20, 235, (2, 3)).astype(np.float32)
    rr, cc = np.mgrid[0 : r1 - r0, 0 : c1 - c0]
    period = int(rng.integers(6, 30))
    kind = int(rng.integers(4))
    if kind == 0:
        mask = (rr // period) % 2 == 0
    elif kind == 1:
        mask = (cc // period) % 2 == 0
    elif kind == 2:
        mask = (rr // period + cc // period) % 2 == 0
    else:
        blocks = rng.random((4, 4)) < 0.5
        mask = blocks[rr * 4 // (r1 - r0), cc * 4 // (c1 - c0)]
    img[r0:r1, c0:c1] = np.where(mask[..., None], a, b)
    img[r0:r1, c0:c1][[0, 1, 2, -3, -2, -1], :] = 30.0
    img[r0:r1, c0:c1][:, [0, 1, 2, -3, -2, -1]] = 30.0


def _wall(rng: np.random.Generator, w: CorridorWorld, doors: F32Array) -> F32Array:
    """Return one side wall: noise, skirting, pilasters, doors and posters (rows = height)."""
    rows, cols = round(w.height_m * PX_PER_M), round((w.length_m + 4.0) * PX_PER_M)
    img = _surface(rng, rows, cols, 150, 215)
    img[rows - 12 :] = (55.0, 60.0, 70.0)  # skirting board, identical everywhere
    for xp in np.arange(1.5, w.length_m + 4.0, 3.0):  # pilasters every 3 m (repetition)
        c = round(xp * PX_PER_M)
        img[:, c : c + 12] = (228.0, 230.0, 226.0)
        img[:, c + 12 : c + 15] = (90.0, 90.0, 95.0)
    x = float(rng.uniform(0.5, 1.5))
    while x < w.length_m + 3.0:
        c0 = round(x * PX_PER_M)
        if rng.random() < 0.3:  # a door from a small palette, in a dark frame
            c1, r0 = c0 + 90, max(0, rows - round(2.05 * PX_PER_M))
            img[r0:rows, c0 - 5 : c1 + 5] = 40.0
            img[r0 + 5 : rows, c0:c1] = doors[int(rng.integers(len(doors)))]
            img[rows - 105 : rows - 97, c1 - 18 : c1 - 8] = 200.0  # handle
        else:
            wid, hgt = rng.uniform(0.4, 1.2), rng.uniform(0.3, 0.9)
            top = min(w.height_m - 0.15, rng.uniform(0.8, 1.4) + hgt)
            r0 = round((w.height_m - top) * PX_PER_M)
            _poster(rng, img, r0, r0 + round(hgt * PX_PER_M), c0, c0 + round(wid * PX_PER_M))
        x += float(rng.uniform(1.0, 3.0))
    return img


def _flat(rng: np.random.Generator, w: CorridorWorld, ceiling: bool) -> F32Array:
    """Return the floor (tiles) or ceiling (grid with light panels); rows = y, cols = x."""
    rows, cols = round(2 * w.half_width_m * PX_PER_M), round((w.length_m + 4.0) * PX_PER_M)
    img = _surface(rng, rows, cols, 170 if ceiling else 90, 200 if ceiling else 150)
    rr, cc = np.mgrid[0:rows, 0:cols]
    tile = 60 if ceiling else 50
    if not ceiling:
        jitter = rng.uniform(-18, 18, (rows // tile + 1, cols // tile + 1, 3)).astype(np.float32)
        img += jitter[rr // tile, cc // tile] + 15.0 * ((rr // tile + cc // tile) % 2)[..., None]
    img[(rr % tile < 2) | (cc % tile < 2)] = 70.0 if ceiling else 45.0
    if ceiling:
        for xp in np.arange(1.0, w.length_m + 3.0, 2.0):
            c, r = round(xp * PX_PER_M), rows // 2
            img[r - 30 : r + 30, c : c + 120] = 252.0
    return img


def _end(rng: np.random.Generator, w: CorridorWorld) -> F32Array:
    """Return an end wall with a door and a green sign; rows = height, cols = across."""
    rows, cols = round(w.height_m * PX_PER_M), round(2 * w.half_width_m * PX_PER_M)
    img = _surface(rng, rows, cols, 60, 200)
    c0 = cols // 2 - 45
    img[max(0, rows - round(2.05 * PX_PER_M)) : rows, c0 : c0 + 90] = rng.uniform(30, 120, 3)
    img[20:50, c0 : c0 + 90] = (60.0, 190.0, 40.0)
    return img


@functools.cache
def _build(world: CorridorWorld) -> Corridor:
    """Generate the textures of ``world`` deterministically and pack them into an atlas."""
    if min(world.length_m, world.half_width_m) <= 0 or not (
        0 < world.camera_height_m < world.height_m
    ):
        raise ValueError(f"invalid corridor geometry: {world}")
    rng = np.random.default_rng(world.seed)
    doors = rng.uniform(40, 200, (3, 3)).astype(np.float32)
    raw = {
        "left": _wall(rng, world, doors),
        "right": _wall(rng, world, doors),
        "floor": _flat(rng, world, ceiling=False),
        "ceiling": _flat(rng, world, ceiling=True),
        "end": _end(rng, world),
        "back": _end(rng, world),
    }
    fine = {
        k: 5.0 * rng.standard_normal(v.shape[:2], np.float32)[..., None] for k, v in raw.items()
    }
    tex = {k: np.clip(v + fine[k] + 0.5, 0, 255).astype(np.uint8) for k, v in raw.items()}
    padded = {
        k: cv2.copyMakeBorder(v, _PAD, _PAD, _PAD, _PAD, cv2.BORDER_REPLICATE)
        for k, v in tex.items()
    }
    origins: dict[str, tuple[int, int]] = {}
    row = 0
    for name in ("left", "right", "floor", "ceiling"):
        origins[name] = (row, 0)
        row += padded[name].shape[0]
    origins["end"], origins["back"] = (row, 0), (row, padded["end"].shape[1])
    rows = row + padded["end"].shape[0]
    cols = max(padded["left"].shape[1], 2 * padded["end"].shape[1])
    atlas = np.zeros((rows, cols, 3), np.uint8)
    for name, (r, c) in origins.items():
        atlas[r : r + padded[name].shape[0], c : c + padded[name].shape[1]] = padded[name]
    origins = {k: (r + _PAD, c + _PAD) for k, (r, c) in origins.items()}
    return Corridor(world=world, textures=tex, atlas=atlas, origins=origins)


@functools.lru_cache(maxsize=16)
def _rays(width: int, height: int, hfov_deg: float) -> tuple[F64Array, F64Array]:
    """Return camera-frame ray slopes (left per forward, shape (W,); up per forward, (H,))."""
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    left = -(np.arange(width) + 0.5 - width / 2) / f
    up = -(np.arange(height) + 0.5 - height / 2) / f
    return np.asarray(left, np.float64), np.asarray(up, np.float64)


def render(
    corridor: Corridor,
    x: float,
    y: float,
    yaw: float,
    *,
    width: int = 320,
    height: int = 240,
    hfov_deg: float = 60.0,
    brightness: float = 1.0,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
) -> U8Array:
    """Render the view of a pinhole camera at (x, y, camera_height) looking along ``yaw``.

    Parameters
    ----------
    corridor : Corridor
        The textured corridor, from :meth:`CorridorWorld.build`.
    x, y : float
        Position (m); must lie inside the corridor (``|y| < half_width``, ``-2 < x < length+2``).
    yaw : float
        Heading (rad); 0 = down the corridor (+x), positive = turned LEFT, so the image content
        moves RIGHT as yaw grows.
    width, height, hfov_deg : int, int, float
        Image size (px) and horizontal field of view (degrees); square pixels.
    brightness : float
        Factor on all intensities (before noise), e.g. 0.8 for a darker run.
    noise_std : float
        Standard deviation of additive Gaussian pixel noise (intensity units).
    rng : numpy.random.Generator, optional
        Source of the noise; a fresh unseeded one if None (pass one for reproducible noise).

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
        BGR image, with a mild darkening of distant surfaces.
    """
    w = corridor.world
    hw, ppm = w.half_width_m, float(PX_PER_M)
    if not (abs(y) < hw and _BACK_X < x < w.length_m + 2.0) or width < 1 or height < 1:
        raise ValueError(f"camera ({x}, {y}) {width}x{height} is outside the corridor / invalid")
    if not 0.0 < hfov_deg < 180.0:
        raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
    left, up = _rays(width, height, float(hfov_deg))
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = c - s * left, s + c * left  # per column, world direction per unit forward depth
    with np.errstate(divide="ignore"):
        t_wall = (np.copysign(hw, dy) - y) / dy
        t_end = np.where(dx > 0, w.length_m + 2.0 - x, _BACK_X - x) / dx
        h0 = w.camera_height_m
        t_flat = np.where(up < 0, -h0, w.height_m - h0) / up  # per row
    is_wall = t_wall <= t_end
    t_col = np.minimum(t_wall, t_end)
    o = corridor.origins
    col_row = np.where(is_wall, np.where(dy > 0, o["left"][0], o["right"][0]), o["end"][0])
    end_a = np.where(dx > 0, 2 * hw * ppm + o["end"][1], o["back"][1]) - 0.5
    end_b = np.where(dx > 0, -ppm, ppm)
    flat_row = np.where(up < 0, o["floor"][0], o["ceiling"][0])

    t = np.minimum(t_flat[:, None], t_col[None, :]).astype(np.float32)  # depth, (H, W)
    flat = t_flat[:, None] <= t_col[None, :]
    py = (y + hw) + t * dy.astype(np.float32)  # measured from the right wall
    u_along = ((x - _BACK_X) * ppm - 0.5 + o["left"][1]) + t * (dx * ppm).astype(np.float32)
    u_end = end_a.astype(np.float32) + py * end_b.astype(np.float32)
    mapx = np.where(flat | is_wall[None, :], u_along, u_end)
    up_px = (up * ppm).astype(np.float32)[:, None]
    v_side = ((w.height_m - h0) * ppm - 0.5 + col_row).astype(np.float32) - t * up_px
    v_flat = py * ppm + (flat_row - 0.5).astype(np.float32)[:, None]
    mapy = np.where(flat, v_flat, v_side)
    img = cv2.remap(corridor.atlas, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    gain = (brightness / (1.0 + _SHADING * t))[..., None]
    out = img * gain
    if noise_std > 0:
        gen = rng if rng is not None else np.random.default_rng()
        out += gen.standard_normal(out.shape, np.float32) * np.float32(noise_std)
    np.clip(out, 0.0, 255.0, out=out)
    return (out + 0.5).astype(np.uint8)


def _drive(corridor: Corridor, step_m: float, start_m: float, end_m: float | None) -> F64Array:
    """Return the x positions from ``start_m`` to ``end_m`` (inclusive) every ``step_m``."""
    end = corridor.world.length_m if end_m is None else end_m
    if step_m <= 0 or end < start_m:
        raise ValueError(f"need step_m > 0 and end_m >= start_m, got {step_m}, {start_m}, {end}")
    n = math.floor((end - start_m) / step_m + 1e-9) + 1
    return np.asarray(start_m + step_m * np.arange(n), np.float64)


def teach_run(
    corridor: Corridor,
    *,
    step_m: float = 0.05,
    start_m: float = 0.5,
    end_m: float | None = None,
    **render_kw: Any,
) -> SyntheticRun:
    """Drive the centre line (y = 0, yaw = 0) from ``start_m`` to ``end_m`` (default length).

    Frames are taken every ``step_m`` metres, both ends included, so
    ``N = floor((end_m - start_m) / step_m) + 1``. ``render_kw`` goes to :func:`render`.
    """
    xs = _drive(corridor, step_m, start_m, end_m)
    frames = [render(corridor, xi, 0.0, 0.0, **render_kw) for xi in xs.tolist()]
    return SyntheticRun(frames, xs, np.zeros_like(xs), np.zeros_like(xs))


def repeat_run(
    corridor: Corridor,
    *,
    step_m: float = 0.05,
    lateral_m: float = 0.15,
    yaw_amplitude_deg: float = 8.0,
    yaw_period_m: float = 4.0,
    brightness: float = 0.8,
    noise_std: float = 3.0,
    seed: int = 1,
    start_m: float = 0.5,
    end_m: float | None = None,
    **render_kw: Any,
) -> SyntheticRun:
    """Drive the same stretch as :func:`teach_run`, offset and weaving, darker and noisier.

    The camera keeps ``y = lateral_m`` (positive = left of the taught line) and its yaw
    oscillates as ``yaw_amplitude * sin(2 pi (x - start_m) / yaw_period_m)`` (positive = left,
    so the scene appears shifted right). Noise is drawn from ``default_rng(seed)``, so a run is
    reproducible.
    """
    xs = _drive(corridor, step_m, start_m, end_m)
    ys = np.full_like(xs, lateral_m)
    yaws = math.radians(yaw_amplitude_deg) * np.sin(2 * np.pi * (xs - start_m) / yaw_period_m)
    gen = np.random.default_rng(seed)
    kw: dict[str, Any] = {"brightness": brightness, "noise_std": noise_std, "rng": gen}
    poses = zip(xs.tolist(), ys.tolist(), yaws.tolist(), strict=True)
    frames = [render(corridor, a, b, c, **kw, **render_kw) for a, b, c in poses]
    return SyntheticRun(frames, xs, ys, yaws)
