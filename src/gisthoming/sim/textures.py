"""Textures of the simulator worlds: scikit-image's bundled photographs and procedural patterns.

Every function returns an RGB ``uint8`` image of shape (rows, cols, 3), at most 512 x 512; row 0
is the top of a wall texture. :func:`encode_png` turns one into the PNG bytes that MuJoCo reads
as an asset. Nothing here imports MuJoCo, and nothing is fetched from the network: the
photographs are the files that the scikit-image wheel bundles, read from its ``data`` folder
(scikit-image is imported lazily; without it :func:`photo` raises :class:`SimExtraMissingError`).

Photographs used, as scikit-image documents them (``skimage/data/_fetchers.py``)
--------------------------------------------------------------------------------

=================  ==============================================================  ==============
scikit-image       Origin                                                          Licence
=================  ==============================================================  ==============
data.brick()       Bricks25 from CC0Textures (cc0textures.com), perspective-       CC0 1.0
                   corrected, rotated, cropped and scaled by scikit-image
data.grass()       "Grass-01" by linolafett on DeviantArt, cropped and             CC0 1.0
                   greyscaled by scikit-image
data.gravel()      Gravel04 from CC0Textures (cc0textures.com), rescaled,          CC0 1.0
                   cropped and greyscaled by scikit-image
data.astronaut()   Eileen Collins, NASA Great Images database (flic.kr/p/r9qvLn)   public domain
data.coffee()      Coffee cup, Rachel Michetti, courtesy of Pikolo Espresso Bar    CC0 1.0
data.chelsea()     Chelsea the cat, Stefan van der Walt                            CC0 1.0
data.rocket()      DSCOVR launch on Falcon 9, SpaceX Photos on Flickr              public domain
data.camera()      "camera" photograph by Lav Varshney                             CC0 1.0
data.coins()       Greek coins from Pompeii, Brooklyn Museum Collection            no known
                                                                                   copyright
                                                                                   restrictions
data.clock()       Motion-blurred wall clock, Stefan van der Walt                  public domain
data.hubble_deep_  Hubble eXtreme Deep Field, NASA (hubblesite.org, release        public domain
field()            2012-37)                                                        (NASA)
data.text()        Wikipedia File:Corner.png                                       public domain
=================  ==============================================================  ==============

The photographs are tinted (brick, grass, gravel), tiled, framed or composited with procedural
drawing; each world lists the credits of the textures it uses (:class:`TextureCredit`).
Procedural textures (numpy noise and OpenCV drawing, this module) are gisthoming's own, MIT.

Noise is periodic (filtered in the Fourier domain), so every noise texture tiles seamlessly.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import GisthomingError

RGBImage = NDArray[np.uint8]
F32Array = NDArray[np.float32]
RGB = tuple[int, int, int]

MAX_TEXTURE_PX = 512
PROCEDURAL_SOURCE = "procedural (numpy noise, OpenCV drawing): gisthoming.sim.textures"
PROCEDURAL_LICENCE = "MIT (gisthoming)"
_SIM_EXTRA_HINT = "pip install 'gisthoming[sim]'"
_FONT = cv2.FONT_HERSHEY_DUPLEX
_PHOTO_TILE_PX = 256  # photographs are resized to this before tinting into surface textures


class SimExtraMissingError(GisthomingError, ImportError):
    """scikit-image (the ``sim`` extra) is not installed."""


@dataclass(frozen=True)
class TextureCredit:
    """Where one texture of a world comes from.

    Attributes
    ----------
    name : str
        The texture's name in the MJCF.
    source : str
        For example ``"scikit-image data.brick(): <origin>"`` or ``"procedural (numpy) ..."``.
    licence : str
    """

    name: str
    source: str
    licence: str


@dataclass(frozen=True)
class PhotoInfo:
    """A photograph bundled with scikit-image: file, loader, origin and licence."""

    file: str
    loader: str
    origin: str
    licence: str

    def credit(self, name: str, note: str = "") -> TextureCredit:
        """The credit of texture ``name`` made from this photograph (``note``: how)."""
        extra = f"; {note}" if note else ""
        source = f"scikit-image {self.loader}: {self.origin}{extra}"
        return TextureCredit(name, source, self.licence)


CC0 = "CC0 1.0 (Creative Commons public domain dedication)"
PUBLIC_DOMAIN = "public domain"
PHOTOS: dict[str, PhotoInfo] = {
    "brick": PhotoInfo("brick.png", "data.brick()",
                       "Bricks25 from CC0Textures (cc0textures.com), perspective-corrected, "
                       "rotated, cropped and scaled by scikit-image", CC0),
    "grass": PhotoInfo("grass.png", "data.grass()",
                       "'Grass-01' by linolafett on DeviantArt, cropped and greyscaled by "
                       "scikit-image", CC0),
    "gravel": PhotoInfo("gravel.png", "data.gravel()",
                        "Gravel04 from CC0Textures (cc0textures.com), rescaled, cropped and "
                        "greyscaled by scikit-image", CC0),
    "astronaut": PhotoInfo("astronaut.png", "data.astronaut()",
                           "Eileen Collins, NASA Great Images database (flic.kr/p/r9qvLn)",
                           f"{PUBLIC_DOMAIN} (no known copyright restrictions)"),
    "coffee": PhotoInfo("coffee.png", "data.coffee()",
                        "coffee cup by Rachel Michetti, courtesy of Pikolo Espresso Bar", CC0),
    "chelsea": PhotoInfo("chelsea.png", "data.chelsea()",
                         "Chelsea the cat by Stefan van der Walt", CC0),
    "rocket": PhotoInfo("rocket.jpg", "data.rocket()",
                        "DSCOVR launch on Falcon 9, SpaceX Photos on Flickr",
                        f"{PUBLIC_DOMAIN} (released by SpaceX)"),
    "camera": PhotoInfo("camera.png", "data.camera()",
                        "'camera' photograph by Lav Varshney", CC0),
    "coins": PhotoInfo("coins.png", "data.coins()",
                       "Greek coins from Pompeii, Brooklyn Museum Collection",
                       "no known copyright restrictions"),
    "clock": PhotoInfo("clock_motion.png", "data.clock()",
                       "motion-blurred wall clock by Stefan van der Walt", PUBLIC_DOMAIN),
    "hubble": PhotoInfo("hubble_deep_field.jpg", "data.hubble_deep_field()",
                        "Hubble eXtreme Deep Field, NASA (hubblesite.org release 2012-37)",
                        f"{PUBLIC_DOMAIN} (NASA media guidelines)"),
    "text": PhotoInfo("text.png", "data.text()", "Wikipedia File:Corner.png", PUBLIC_DOMAIN),
}
POSTER_PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "camera", "coins", "clock", "hubble")


def procedural_credit(name: str) -> TextureCredit:
    """The credit of a texture drawn entirely by this module."""
    return TextureCredit(name, PROCEDURAL_SOURCE, PROCEDURAL_LICENCE)


# ----------------------------------------------------------------------------- basics


def encode_png(image: RGBImage) -> bytes:
    """PNG bytes of an RGB image of shape (rows, cols, 3) (OpenCV writes BGR, so flip)."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 images
        raise GisthomingError("OpenCV failed to encode a texture as PNG")
    return bytes(buf.tobytes())


def _skimage_data_dir() -> Path:
    try:
        import skimage.data
    except ImportError as exc:
        raise SimExtraMissingError(
            f"the simulator worlds need scikit-image's photographs: {_SIM_EXTRA_HINT} ({exc})"
        ) from exc
    return Path(skimage.data.__file__).parent


@functools.cache
def _read_photo(key: str) -> RGBImage:
    path = _skimage_data_dir() / PHOTOS[key].file
    raw = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if raw is None:
        raise SimExtraMissingError(
            f"scikit-image's photograph {path} is missing: {_SIM_EXTRA_HINT}")
    scale = min(1.0, MAX_TEXTURE_PX / max(raw.shape[:2]))
    if scale < 1.0:
        raw = cv2.resize(raw, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    rgb: RGBImage = np.ascontiguousarray(raw[:, :, ::-1])
    rgb.setflags(write=False)
    return rgb


def photo(key: str) -> RGBImage:
    """A bundled scikit-image photograph (key of :data:`PHOTOS`), RGB, at most 512 px a side.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    return _read_photo(key).copy()


def photo_gray(key: str, size: int = _PHOTO_TILE_PX) -> F32Array:
    """A photograph as grey levels in [0, 1], resized to (size, size)."""
    g = cv2.cvtColor(_read_photo(key), cv2.COLOR_RGB2GRAY)
    g = cv2.resize(g, (size, size), interpolation=cv2.INTER_AREA)
    return np.asarray(g, dtype=np.float32) / 255.0


def noise(rng: np.random.Generator, shape: tuple[int, int], sigma_px: float) -> F32Array:
    """Periodic smooth noise: white noise low-passed with a Gaussian of ``sigma_px``.

    Returns
    -------
    ndarray, shape ``shape``, float32, zero mean and unit standard deviation; it tiles.
    """
    white = rng.standard_normal(shape)
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.rfftfreq(shape[1])[None, :]
    gain = np.exp(-2.0 * (math.pi * sigma_px) ** 2 * (fx**2 + fy**2))
    out = np.fft.irfft2(np.fft.rfft2(white) * gain, s=shape)
    out -= out.mean()
    return np.asarray(out / max(float(out.std()), 1e-9), dtype=np.float32)


def fbm(rng: np.random.Generator, shape: tuple[int, int], sigma_px: float,
        octaves: int = 4) -> F32Array:
    """Fractal (multi-octave) periodic noise: octave k has ``sigma_px / 2**k`` and weight 2**-k.

    Returns
    -------
    ndarray, shape ``shape``, float32, zero mean and unit standard deviation.
    """
    total = np.zeros(shape, np.float32)
    for k in range(octaves):
        total += noise(rng, shape, sigma_px / 2**k) * np.float32(0.5**k)
    total -= total.mean()
    return np.asarray(total / max(float(total.std()), 1e-9), dtype=np.float32)


def blend(t: F32Array, dark: RGB, light: RGB) -> RGBImage:
    """Map values ``t`` (any shape, clipped to [0, 1]) linearly from ``dark`` to ``light``.

    Returns
    -------
    ndarray, shape ``t.shape + (3,)``, uint8
    """
    tt = np.clip(t, 0.0, 1.0)[..., None]
    lo = np.asarray(dark, np.float32)
    hi = np.asarray(light, np.float32)
    return np.asarray(np.clip(lo + (hi - lo) * tt, 0, 255), dtype=np.uint8)


def modulate(image: RGBImage, factor: F32Array) -> RGBImage:
    """``image`` times a per-pixel brightness ``factor`` of shape (rows, cols)."""
    out = image.astype(np.float32) * factor[..., None]
    return np.asarray(np.clip(out, 0, 255), dtype=np.uint8)


def darker(rgb: RGB, factor: float) -> RGB:
    """``rgb`` scaled by ``factor`` (< 1 darkens)."""
    return (int(rgb[0] * factor), int(rgb[1] * factor), int(rgb[2] * factor))


def flat(shape: tuple[int, int], rgb: RGB) -> RGBImage:
    """A uniform image of shape (rows, cols, 3)."""
    out = np.empty((*shape, 3), np.uint8)
    out[:] = rgb
    return out


def _stretch(g: F32Array, low_pct: float = 2.0, high_pct: float = 98.0) -> F32Array:
    lo, hi = np.percentile(g, [low_pct, high_pct])
    return np.asarray((g - lo) / max(float(hi - lo), 1e-6), dtype=np.float32)


def _rect(img: RGBImage, x0: float, y0: float, x1: float, y1: float, rgb: RGB,
          thickness: int = -1) -> None:
    cv2.rectangle(img, (round(x0), round(y0)), (round(x1), round(y1)), rgb, thickness)


def _bevel(img: RGBImage, x0: int, y0: int, x1: int, y1: int, width: int, depth: float) -> None:
    """Lighten the top/left and darken the bottom/right border of a rectangle (a raised panel)."""
    region = img[y0:y1, x0:x1].astype(np.float32)
    up, down = 1.0 + depth, 1.0 - depth
    region[:width, :] *= up
    region[:, :width] *= up
    region[-width:, :] *= down
    region[:, -width:] *= down
    img[y0:y1, x0:x1] = np.clip(region, 0, 255).astype(np.uint8)


def _text(img: RGBImage, text: str, x: float, y: float, scale: float, rgb: RGB,
          thickness: int = 2) -> None:
    cv2.putText(img, text, (round(x), round(y)), _FONT, scale, rgb, thickness, cv2.LINE_AA)


def _text_lines(img: RGBImage, rng: np.random.Generator, x0: int, y0: int, x1: int, y1: int,
                rgb: RGB, pitch: int) -> None:
    """Grey bars of random length standing for lines of small print."""
    for y in range(y0, y1 - pitch // 2, pitch):
        length = int((x1 - x0) * rng.uniform(0.45, 1.0))
        _rect(img, x0, y, x0 + length, y + max(1, pitch // 3), rgb)


# ----------------------------------------------------------------------------- indoor


def painted_wall(rng: np.random.Generator, *, paint: RGB, wainscot: RGB, skirting: RGB,
                 height_m: float, width_m: float, dado_m: float = 1.0,
                 skirting_m: float = 0.1, rows: int = MAX_TEXTURE_PX) -> RGBImage:
    """One full-height tile of a corridor wall: painted plaster above a panelled dado.

    The dado (below ``dado_m``) is a raised panel per tile behind a rail, so a wall of many
    tiles repeats at the tile pitch ``width_m`` (visual aliasing, thesis 4.3.1).

    Returns
    -------
    ndarray, shape (rows, round(rows * width_m / height_m), 3), uint8
    """
    px = rows / height_m
    cols = round(width_m * px)
    img = modulate(flat((rows, cols), paint), 1.0 + 0.025 * fbm(rng, (rows, cols), 24.0))
    dado_top = rows - round(dado_m * px)
    skirt_top = rows - round(skirting_m * px)
    panel = modulate(flat((rows - dado_top, cols), wainscot),
                     1.0 + 0.04 * fbm(rng, (rows - dado_top, cols), 6.0))
    img[dado_top:] = panel
    inset = round(0.08 * px)
    _bevel(img, inset, dado_top + inset, cols - inset, skirt_top - inset, max(2, inset // 3), 0.18)
    rail = round(0.04 * px)
    _rect(img, 0, dado_top - rail, cols, dado_top, darker(wainscot, 0.8))
    _rect(img, 0, skirt_top, cols, rows, skirting)
    _rect(img, 0, dado_top, 1, rows, darker(wainscot, 0.6))
    return img


def terrazzo_tiles(rng: np.random.Generator, colours: Sequence[RGB], tiles: int = 2,
                   size: int = 256) -> RGBImage:
    """Floor tiles: ``tiles x tiles`` tiles in alternating colours, speckled like terrazzo.

    The speckle is scikit-image's gravel photograph; the grout lines are darker.

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
    """
    half = photo_gray("gravel", size // 2)
    pair = np.hstack([half, half[:, ::-1]])
    speckle = _stretch(np.vstack([pair, pair[::-1]]))  # finer grain: the photo tiled 2 x 2
    img = np.zeros((size, size, 3), np.uint8)
    step = size // tiles
    for i in range(tiles):
        for j in range(tiles):
            colour = colours[(i + j) % len(colours)]
            tile = modulate(flat((step, step), colour),
                            0.9 + 0.16 * speckle[i * step:(i + 1) * step, j * step:(j + 1) * step])
            img[i * step:(i + 1) * step, j * step:(j + 1) * step] = tile
    grout = max(1, size // 128)
    for k in range(tiles):
        lines = slice(k * step, k * step + grout)
        img[lines, :] = (img[lines, :] * 0.55).astype(np.uint8)
        img[:, lines] = (img[:, lines] * 0.55).astype(np.uint8)
    return img


def ceiling_tiles(rng: np.random.Generator, tiles: int = 2, size: int = 256) -> RGBImage:
    """Suspended-ceiling tiles: light grey with fissure speckle, in a metal T-bar grid.

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
    """
    speck = fbm(rng, (size, size), 1.5, octaves=2)
    img = modulate(flat((size, size), (228, 228, 222)), 1.0 - 0.06 * np.clip(speck - 0.8, 0, 3))
    step = size // tiles
    bar = max(2, size // 64)
    for k in range(tiles):
        img[k * step:k * step + bar, :] = (200, 200, 196)
        img[:, k * step:k * step + bar] = (200, 200, 196)
    return img


def wood(rng: np.random.Generator, shape: tuple[int, int], base: RGB, grain_along_rows: bool = True,
         contrast: float = 0.18) -> RGBImage:
    """Wood grain: anisotropic noise, streaks along the rows (or the columns).

    Returns
    -------
    ndarray, shape ``shape + (3,)``, uint8
    """
    rows, cols = shape
    small = (max(4, rows // 16), cols) if grain_along_rows else (rows, max(4, cols // 16))
    grain = fbm(rng, small, 2.0, octaves=3)
    big = np.asarray(cv2.resize(grain, (cols, rows), interpolation=cv2.INTER_CUBIC), np.float32)
    return modulate(flat(shape, base), 1.0 + contrast * big)


def door(rng: np.random.Generator, *, leaf: RGB, height_m: float = 2.05, width_m: float = 0.9,
         rows: int = MAX_TEXTURE_PX) -> RGBImage:
    """A wooden office door: two raised panels, a vision strip, a lever handle, a kick plate.

    Returns
    -------
    ndarray, shape (rows, round(rows * width_m / height_m), 3), uint8
    """
    px = rows / height_m
    cols = round(width_m * px)
    img = wood(rng, (rows, cols), leaf, grain_along_rows=False)
    m = round(0.1 * px)
    mid = round(rows * 0.5)
    _bevel(img, m, m, cols - m, mid - m // 2, 4, 0.2)
    _bevel(img, m, mid + m // 2, cols - m, rows - round(0.3 * px), 4, 0.2)
    glass_x = round(cols * 0.62)
    _rect(img, glass_x, round(0.25 * px), glass_x + round(0.1 * px), round(0.9 * px), (58, 70, 84))
    hx, hy = round(cols * 0.86), rows - round(1.0 * px)
    cv2.circle(img, (hx, hy), round(0.035 * px), (170, 170, 175), -1)
    _rect(img, hx - round(0.13 * px), hy - 3, hx, hy + 3, (190, 190, 196))
    _rect(img, 0, rows - round(0.22 * px), cols, rows, (150, 152, 158))
    return img


def framed_photo(rng: np.random.Generator, picture: RGBImage, *, frame: RGB,
                 mat: RGB = (245, 243, 236), caption: str = "") -> RGBImage:
    """A photograph in a passe-partout and a frame, with an optional caption strip below it.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8, at most 512 a side (the picture's aspect ratio)
    """
    inner = picture
    limit = MAX_TEXTURE_PX * 0.8
    scale = min(1.0, limit / max(inner.shape[:2]))
    if scale < 1.0:
        inner = np.asarray(cv2.resize(inner, None, fx=scale, fy=scale,
                                      interpolation=cv2.INTER_AREA), np.uint8)
    h, w = inner.shape[:2]
    border = max(8, round(0.08 * max(h, w)))
    cap = round(0.16 * h) if caption else 0
    rows, cols = h + 2 * border + cap, w + 2 * border
    img = flat((rows, cols), mat)
    img[border:border + h, border:border + w] = inner
    if caption:
        _text(img, caption, border, border + h + cap * 0.8, cap / 40.0, (40, 40, 40), 1)
    edge = max(4, border // 3)
    cv2.rectangle(img, (0, 0), (cols - 1, rows - 1), frame, edge * 2)
    return img


def text_poster(rng: np.random.Generator, *, title: str, background: RGB, accent: RGB,
                rows: int = 360, cols: int = 256) -> RGBImage:
    """A printed notice: coloured header block, a big title, small print, a logo disc.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    img = flat((rows, cols), background)
    header = round(rows * rng.uniform(0.25, 0.4))
    _rect(img, 0, 0, cols, header, accent)
    _text(img, title, cols * 0.08, header * 0.7, cols / 180.0, (250, 250, 250), 3)
    _text_lines(img, rng, round(cols * 0.08), header + 20, round(cols * 0.92), round(rows * 0.82),
                (90, 90, 96), 14)
    cv2.circle(img, (round(cols * 0.8), round(rows * 0.9)), round(rows * 0.06), accent, -1)
    return img


def notice_board(rng: np.random.Generator, rows: int = 300, cols: int = 400) -> RGBImage:
    """A cork board with pinned sheets (one of them scikit-image's ``text`` photograph).

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    img = blend(0.5 + 0.25 * fbm(rng, (rows, cols), 1.2, octaves=2), (120, 80, 45),
                (205, 160, 110))
    sheet = photo("text")
    for k in range(int(rng.integers(4, 7))):
        w = int(rng.integers(cols // 6, cols // 3))
        h = int(w * rng.uniform(1.1, 1.45))
        x = int(rng.integers(6, cols - w - 6))
        y = int(rng.integers(6, rows - h - 6))
        if k == 0:
            img[y:y + h, x:x + w] = cv2.resize(sheet, (w, h), interpolation=cv2.INTER_AREA)
        else:
            tone = int(rng.integers(225, 252))
            paper = (tone, tone, int(rng.integers(200, tone + 1)))
            _rect(img, x, y, x + w, y + h, paper)
            _text_lines(img, rng, x + w // 10, y + h // 8, x + w - w // 10, y + h - h // 10,
                        (110, 110, 120), 10)
        pin = tuple(int(c) for c in rng.integers(40, 230, 3))
        cv2.circle(img, (x + w // 2, y + 5), 4, pin, -1)
    cv2.rectangle(img, (0, 0), (cols - 1, rows - 1), (150, 110, 70), 12)
    return img


def radiator(rows: int = 160, cols: int = 320, fins: int = 24) -> RGBImage:
    """A panel radiator seen from the front: off-white vertical fins.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    x = np.arange(cols, dtype=np.float32)
    ribs = 0.88 + 0.12 * np.cos(2 * math.pi * fins * x / cols)
    img = modulate(flat((rows, cols), (236, 234, 226)), np.repeat(ribs[None, :], rows, axis=0))
    _rect(img, 0, 0, cols, 8, (210, 208, 200))
    return img


def exit_wall(rng: np.random.Generator, *, paint: RGB, height_m: float, width_m: float,
              rows: int = MAX_TEXTURE_PX) -> RGBImage:
    """An end wall with glazed double doors, push bars and a green EXIT sign above them.

    Returns
    -------
    ndarray, shape (rows, round(rows * width_m / height_m), 3), uint8
    """
    px = rows / height_m
    cols = round(width_m * px)
    img = modulate(flat((rows, cols), paint), 1.0 + 0.02 * fbm(rng, (rows, cols), 16.0))
    dw, dh = round(1.6 * px), round(2.1 * px)
    x0, y0 = (cols - dw) // 2, rows - dh
    _rect(img, x0 - 6, y0 - 6, x0 + dw + 6, rows, (90, 95, 100))
    for k in range(2):
        lx = x0 + k * dw // 2
        _rect(img, lx + 3, y0, lx + dw // 2 - 3, rows, (120, 130, 140))
        sky = blend(np.linspace(0.0, 1.0, round(1.2 * px), dtype=np.float32)[:, None]
                    * np.ones((1, dw // 2 - round(0.2 * px)), np.float32),
                    (150, 190, 230), (215, 225, 215))
        gy, gx = y0 + round(0.15 * px), lx + round(0.1 * px)
        img[gy:gy + sky.shape[0], gx:gx + sky.shape[1]] = sky
        _rect(img, lx + 8, rows - round(1.0 * px), lx + dw // 2 - 8, rows - round(0.95 * px),
              (200, 200, 205))
    sx, sy = cols // 2 - round(0.3 * px), y0 - round(0.32 * px)
    _rect(img, sx, sy, sx + round(0.6 * px), sy + round(0.22 * px), (20, 140, 60))
    _text(img, "EXIT", sx + round(0.1 * px), sy + round(0.17 * px), px / 150.0, (245, 250, 245), 2)
    return img


def window_view(rng: np.random.Generator, rows: int = 320, cols: int = 400) -> RGBImage:
    """A window with mullions looking out on sky and trees (bright, for a corridor's end).

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    t = np.linspace(0.0, 1.0, rows, dtype=np.float32)[:, None] * np.ones((1, cols), np.float32)
    img = blend(t, (120, 170, 230), (225, 232, 236))
    canopy = fbm(rng, (rows, cols), 10.0)
    line = rows * 0.55 + 30.0 * noise(rng, (1, cols), 20.0)
    yy = np.arange(rows, dtype=np.float32)[:, None]
    trees = (yy > line - 25.0 * canopy) & (canopy > -1.2)
    green = blend(0.5 + 0.3 * canopy, (30, 70, 30), (110, 160, 80))
    img[trees] = green[trees]
    frame = (235, 235, 232)
    cv2.rectangle(img, (0, 0), (cols - 1, rows - 1), frame, 24)
    _rect(img, cols // 2 - 6, 0, cols // 2 + 6, rows, frame)
    _rect(img, 0, rows // 3 - 6, cols, rows // 3 + 6, frame)
    return img


def bookshelf(rng: np.random.Generator, rows: int = MAX_TEXTURE_PX, cols: int = 256,
              shelves: int = 5) -> RGBImage:
    """A bookcase front: shelves of book spines in random widths, heights and colours.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    img = wood(rng, (rows, cols), (120, 85, 55))
    palette = np.array([(160, 30, 35), (30, 60, 120), (40, 110, 60), (200, 170, 60),
                        (90, 50, 110), (220, 220, 210), (30, 30, 35), (200, 100, 40)], np.int32)
    step = rows // shelves
    board = max(6, step // 10)
    side = 10
    for s in range(shelves):
        top, bottom = s * step + board, (s + 1) * step
        _rect(img, side, top, cols - side, bottom, (45, 32, 22))
        x = side + 2
        while x < cols - side - 8:
            w = int(rng.integers(6, 18))
            h = int((bottom - top) * rng.uniform(0.6, 0.95))
            colour = palette[int(rng.integers(len(palette)))] * rng.uniform(0.7, 1.1)
            r, g, b = (int(c) for c in np.clip(colour, 0, 255))
            _rect(img, x, bottom - h, min(x + w, cols - side - 1), bottom - 1, (r, g, b))
            if rng.random() < 0.3:
                _rect(img, x + 2, bottom - h * 0.7, x + w - 2, bottom - h * 0.6, (230, 220, 190))
            x += w + int(rng.integers(0, 3))
    return img


def whiteboard(rng: np.random.Generator, rows: int = 256, cols: int = 384) -> RGBImage:
    """A whiteboard in an aluminium frame, with marker boxes, arrows and writing.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    img = flat((rows, cols), (246, 247, 248))
    markers = [(30, 60, 170), (180, 30, 30), (30, 30, 30), (20, 120, 50)]
    for _ in range(int(rng.integers(5, 9))):
        colour = markers[int(rng.integers(len(markers)))]
        x, y = int(rng.integers(20, cols - 120)), int(rng.integers(30, rows - 50))
        kind = rng.random()
        if kind < 0.35:
            w, h = int(rng.integers(40, 100)), int(rng.integers(20, 45))
            _rect(img, x, y, x + w, y + h, colour, 2)
        elif kind < 0.6:
            tip = (x + int(rng.integers(-60, 90)), y + int(rng.integers(-30, 40)))
            cv2.arrowedLine(img, (x, y), tip, colour, 2, cv2.LINE_AA)
        else:
            word = "".join(chr(int(c)) for c in rng.integers(65, 91, int(rng.integers(3, 7))))
            _text(img, word, x, y + 20, 0.7, colour, 2)
    cv2.rectangle(img, (0, 0), (cols - 1, rows - 1), (175, 178, 182), 10)
    _rect(img, 0, rows - 14, cols, rows, (160, 162, 166))
    return img


def cardboard(rng: np.random.Generator, size: int = 256) -> RGBImage:
    """Corrugated cardboard with a tape strip and printed handling arrows.

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
    """
    fibres = wood(rng, (size, size), (190, 150, 100), contrast=0.08)
    img = modulate(fibres, 1.0 + 0.06 * fbm(rng, (size, size), 12.0))
    tape = round(size * 0.1)
    _rect(img, 0, size // 2 - tape // 2, size, size // 2 + tape // 2, (205, 180, 130))
    for k in range(2):
        x = round(size * (0.2 + 0.15 * k))
        cv2.arrowedLine(img, (x, round(size * 0.3)), (x, round(size * 0.12)), (40, 30, 25), 4,
                        cv2.LINE_AA, tipLength=0.4)
    label = round(size * 0.18)
    _rect(img, size * 0.55, size * 0.7, size * 0.55 + 1.6 * label, size * 0.7 + label,
          (236, 232, 220))
    for k in range(12):  # a bar-code label (text would read mirrored on half the faces)
        if (k * 7) % 3:
            bar = size * 0.58 + k * label * 0.12
            _rect(img, bar, size * 0.72, bar + 2, size * 0.7 + label * 0.85, (30, 30, 30))
    return img


def fabric(rng: np.random.Generator, rgb: RGB, size: int = 128) -> RGBImage:
    """Upholstery: a fine weave (2-px checker) with slight mottling.

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
    """
    yy, xx = np.mgrid[0:size, 0:size]
    weave = np.where(((yy // 2) + (xx // 2)) % 2 == 0, 1.06, 0.94).astype(np.float32)
    return modulate(flat((size, size), rgb), weave * (1.0 + 0.06 * fbm(rng, (size, size), 8.0)))


def parquet(rng: np.random.Generator, size: int = 256, planks: int = 4) -> RGBImage:
    """Oak plank flooring: ``planks`` rows of staggered planks, each slightly different in tone.

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
    """
    img = np.zeros((size, size, 3), np.uint8)
    step = size // planks
    for r in range(planks):
        offset = (r * size // 3) % size
        row = wood(rng, (step, size), (176, 128, 82))
        tone = np.ones((step, size), np.float32)
        for start in (offset, (offset + size // 2) % size):
            cut = slice(start, min(size, start + 2))
            tone[:, cut] = 0.6
        shade = float(rng.uniform(0.85, 1.12))
        img[r * step:(r + 1) * step] = modulate(row, tone * shade)
        img[r * step:r * step + 2] = (img[r * step:r * step + 2] * 0.6).astype(np.uint8)
    return img


# ----------------------------------------------------------------------------- outdoor


def grass(rng: np.random.Generator, size: int = MAX_TEXTURE_PX) -> RGBImage:
    """Lawn: scikit-image's grass photograph tinted green, with large soft patches.

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
    """
    g = _stretch(photo_gray("grass", size))
    patches = 1.0 + 0.12 * fbm(rng, (size, size), 60.0, octaves=2)
    return modulate(blend(g, (28, 50, 14), (150, 185, 80)), patches)


def concrete_slab(rng: np.random.Generator, *, length_m: float, width_m: float,
                  size: int = MAX_TEXTURE_PX) -> RGBImage:
    """One walkway slab: pale concrete (scikit-image's gravel, low contrast) with a dark joint.

    Columns run along the walkway (``length_m``), rows across it (``width_m``).

    Returns
    -------
    ndarray, shape (round(size * width_m / length_m), size, 3), uint8, or (size, ...) if wider
    """
    if width_m > length_m:
        rows, cols = size, round(size * length_m / width_m)
    else:
        rows, cols = round(size * width_m / length_m), size
    g = _stretch(np.asarray(cv2.resize(photo_gray("gravel", MAX_TEXTURE_PX), (cols, rows),
                                       interpolation=cv2.INTER_AREA), np.float32))
    stains = 1.0 + 0.07 * fbm(rng, (rows, cols), 40.0, octaves=3)
    img = modulate(blend(0.35 + 0.4 * g, (120, 118, 112), (205, 202, 194)), stains)
    joint = max(2, cols // 128)
    img[:, :joint] = (img[:, :joint] * 0.45).astype(np.uint8)
    return img


def bark(rng: np.random.Generator, rows: int = 256, cols: int = 128) -> RGBImage:
    """Tree bark: vertical fissured ridges in grey-brown.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8
    """
    ridges = cv2.resize(fbm(rng, (max(4, rows // 8), cols), 1.5, octaves=3), (cols, rows),
                        interpolation=cv2.INTER_CUBIC)
    ridges = np.asarray(ridges, np.float32) + 0.3 * fbm(rng, (rows, cols), 2.0, octaves=2)
    return blend(0.5 + 0.28 * ridges, (38, 30, 24), (140, 122, 100))


def foliage(rng: np.random.Generator, *, dark: RGB, light: RGB, size: int = 256,
            gaps: float = 0.15) -> RGBImage:
    """Leaves: clumps of light and dark green from multi-scale noise, with dark gaps.

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
    """
    clumps = fbm(rng, (size, size), 6.0, octaves=4)
    leaves = noise(rng, (size, size), 1.0)
    t = 0.5 + 0.2 * clumps + 0.2 * leaves
    img = blend(t, dark, light)
    hole = clumps < np.quantile(clumps, gaps)
    img[hole] = (np.asarray(dark, np.float32) * 0.7).astype(np.uint8)
    return img


@dataclass(frozen=True)
class FacadeStyle:
    """A brick facade bay: brick tint, window size and colours (lengths in metres)."""

    brick_dark: RGB
    brick_light: RGB
    frame: RGB
    glass_top: RGB
    glass_bottom: RGB
    window_w: float = 1.5
    window_h: float = 1.7
    sill_z: float = 0.9
    course_m: float = 0.075  # height of one brick course in the photograph's scale


def brick_facade(rng: np.random.Generator, style: FacadeStyle, *, bay_w_m: float, storey_m: float,
                 size: int = MAX_TEXTURE_PX) -> RGBImage:
    """One bay of one storey of a brick building: tinted brick photograph and a window.

    The brick is scikit-image's photograph (rotated to horizontal courses, tiled with mirrored
    copies to hide the seams); the window has a frame, a sill, a lintel and glass with a sky
    reflection.

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8, rows / cols = storey_m / bay_w_m, max side ``size``
    """
    rows, cols = _fit(size, storey_m, bay_w_m)
    px = rows / storey_m
    img = _brickwork(rng, (rows, cols), px, style.brick_dark, style.brick_light, style.course_m)
    ww, wh = round(style.window_w * px), round(style.window_h * px)
    x0 = (cols - ww) // 2
    y1 = rows - round(style.sill_z * px)
    y0 = y1 - wh
    _rect(img, x0 - 6, y0 - round(0.12 * px), x0 + ww + 6, y0, darker(style.brick_dark, 0.75))
    t = np.linspace(0.0, 1.0, wh, dtype=np.float32)[:, None] * np.ones((1, ww), np.float32)
    glass = blend(t, style.glass_top, style.glass_bottom)
    diagonal = (np.arange(ww)[None, :] + np.arange(wh)[:, None] * 0.6) % ww
    streak = np.abs(diagonal - ww * 0.3) < ww * 0.08  # a sky reflection across the glass
    glass[streak] = np.clip(glass[streak].astype(np.int32) + 35, 0, 255).astype(np.uint8)
    img[y0:y1, x0:x0 + ww] = glass
    f = max(3, round(0.06 * px))
    cv2.rectangle(img, (x0, y0), (x0 + ww - 1, y1 - 1), style.frame, 2 * f)
    _rect(img, x0 + ww // 2 - f // 2, y0, x0 + ww // 2 + f // 2, y1, style.frame)
    _rect(img, x0, y0 + wh // 3 - f // 2, x0 + ww, y0 + wh // 3 + f // 2, style.frame)
    _rect(img, x0 - 10, y1, x0 + ww + 10, y1 + round(0.08 * px), (200, 196, 186))
    return img


def _fit(size: int, height_m: float, width_m: float) -> tuple[int, int]:
    """(rows, cols) of a picture of ``height_m`` x ``width_m`` whose longer side is ``size``."""
    if height_m >= width_m:
        return size, round(size * width_m / height_m)
    return round(size * height_m / width_m), size


def _brickwork(rng: np.random.Generator, shape: tuple[int, int], px: float, dark: RGB,
               light: RGB, course_m: float) -> RGBImage:
    """Tinted brick courses from the photograph, ``px`` pixels per metre, shape (rows, cols, 3).

    The photograph is rotated to horizontal courses and tiled with mirrored copies (no seams).
    """
    rows, cols = shape
    brick = np.rot90(photo_gray("brick", MAX_TEXTURE_PX))
    courses_in_photo = 11.0
    tile_px = max(16, round(courses_in_photo * course_m * px))
    tile = cv2.resize(np.ascontiguousarray(brick), (tile_px, tile_px), interpolation=cv2.INTER_AREA)
    pair = np.hstack([tile, tile[:, ::-1]])
    block = np.vstack([pair, pair[::-1]])
    reps = (rows // block.shape[0] + 1, cols // block.shape[1] + 1)
    g = _stretch(np.tile(block, reps)[:rows, :cols])
    img = blend(g, dark, light)
    return modulate(img, 1.0 + 0.06 * fbm(rng, (rows, cols), 30.0, octaves=2))


def brick_wall(rng: np.random.Generator, *, dark: RGB, light: RGB, width_m: float,
               height_m: float, coping: RGB = (182, 176, 166), course_m: float = 0.075,
               size: int = MAX_TEXTURE_PX) -> RGBImage:
    """A free-standing garden wall: brick courses under a stone coping band (top 6 %).

    Returns
    -------
    ndarray, shape (rows, cols, 3), uint8, rows / cols = height_m / width_m, max side ``size``
    """
    rows, cols = _fit(size, height_m, width_m)
    px = rows / height_m
    img = _brickwork(rng, (rows, cols), px, dark, light, course_m)
    band = max(2, round(0.06 * rows))
    _rect(img, 0, 0, cols, band, coping)
    _rect(img, 0, band, cols, band + max(1, band // 4), darker(coping, 0.6))
    return img


@dataclass(frozen=True)
class SkyStyle:
    """Colours and clouds of a procedural sky (RGB, elevations in degrees)."""

    zenith: RGB
    horizon: RGB
    cloud_lit: RGB
    cloud_shade: RGB
    cloud_cover: float  # fraction of the sky under cloud
    cloud_softness: float  # width of the cloud edge in noise standard deviations
    sun_azimuth_deg: float
    sun_glow: RGB
    ground: RGB


SKY_FACES = ("right", "left", "up", "down", "front", "back")
_SKY_TOP_DEG = 35.0  # above this the sky is the zenith colour and cloudless (never in view)
_SKY_MAP = (96, 1024)  # cloud map: rows = elevation 0.._SKY_TOP_DEG, cols = azimuth 0..360


def _face_directions(face: str, size: int) -> F32Array:
    """Unit view directions of a MuJoCo skybox face's texels, shape (size, size, 3).

    MuJoCo shows a skybox side file mirrored, upright: for ``fileright`` (the +x face) the
    file's columns run towards +y, its rows downwards (checked by rendering labelled faces).
    """
    a = (2.0 * np.arange(size, dtype=np.float32) + 1.0) / size - 1.0
    cols = np.repeat(a[None, :], size, axis=0)
    rows = np.repeat(a[:, None], size, axis=1)
    one = np.ones_like(cols)
    axes = {
        "right": (one, cols, -rows),
        "back": (-cols, one, -rows),
        "left": (-one, -cols, -rows),
        "front": (cols, -one, -rows),
        "up": (cols, rows, one),
        "down": (cols, rows, -one),
    }
    d = np.stack(axes[face], axis=-1)
    return np.asarray(d / np.linalg.norm(d, axis=-1, keepdims=True), dtype=np.float32)


def sky_faces(rng: np.random.Generator, style: SkyStyle, size: int = 256) -> dict[str, RGBImage]:
    """The six faces of a seamless skybox: a horizon-to-zenith gradient, clouds, a sun glow.

    The clouds are periodic noise on (azimuth, elevation), so the four side faces join without
    seams; the up face is the uniform zenith colour, the down face the ground colour.

    Returns
    -------
    dict of face name (:data:`SKY_FACES`) to ndarray, shape (size, size, 3), uint8
    """
    cloud_map = fbm(rng, _SKY_MAP, 18.0, octaves=5)
    threshold = float(np.quantile(cloud_map, 1.0 - style.cloud_cover))
    out: dict[str, RGBImage] = {}
    for face in SKY_FACES:
        if face in ("up", "down"):
            out[face] = flat((size, size), style.zenith if face == "up" else style.ground)
            continue
        d = _face_directions(face, size)
        el = np.degrees(np.arcsin(np.clip(d[..., 2], -1.0, 1.0)))
        az = np.degrees(np.arctan2(d[..., 1], d[..., 0])) % 360.0
        t = np.clip(el / _SKY_TOP_DEG, 0.0, 1.0) ** 0.6
        img = blend(t.astype(np.float32), style.horizon, style.zenith).astype(np.float32)
        glow = np.cos(np.radians(az - style.sun_azimuth_deg)).clip(0.0, 1.0) ** 8 * (1.0 - t)
        img += (np.asarray(style.sun_glow, np.float32) - img) * (0.6 * glow)[..., None]
        map_x = (az / 360.0 * _SKY_MAP[1]).astype(np.float32)
        rows_per_deg = (_SKY_MAP[0] - 1) / _SKY_TOP_DEG
        map_y = (np.clip(el, 0.0, _SKY_TOP_DEG) * rows_per_deg).astype(np.float32)
        density = cv2.remap(cloud_map, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        cover = np.clip((density - threshold) / style.cloud_softness, 0.0, 1.0)
        cover *= np.clip((_SKY_TOP_DEG - el) / 8.0, 0.0, 1.0) * (el > -2.0)
        shade = np.clip((density - threshold) / (3.0 * style.cloud_softness), 0.0, 1.0)
        cloud = blend(shade, style.cloud_lit, style.cloud_shade).astype(np.float32)
        img += (cloud - img) * cover[..., None]
        below = el < 0.0
        img[below] = np.asarray(style.ground, np.float32)
        out[face] = np.asarray(np.clip(img, 0, 255), dtype=np.uint8)
    return out
