"""From an input frame to the working image (thesis 4.3: 600x200 from 640x480).

Procedure (:class:`~gisthoming.config.ImageConfig`): the frame is scaled by one factor so that
it covers ``width x height`` (for 640x480 -> 600x200 the factor is 0.9375, the frame becomes
600x450), then a band of ``height`` rows is cut at ``crop_center`` (default: the middle), and
the middle ``width`` columns if the scaled frame is wider. Only the input band that survives
the crop is resized: for 640x480, input rows 134-346 (213 rows, rounded to whole pixels) and
all 640 columns become the 600x200 working image. Colour is reduced to grey by the channel mean, as
LMgist does.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.config import ImageConfig
from gisthoming.errors import FrameError

FloatArray = NDArray[np.float32]

_MEAN3 = np.full((1, 3), 1.0 / 3.0, dtype=np.float32)


@dataclass(frozen=True)
class Crop:
    """Where the working image lies in the input frame.

    ``scale`` is working pixels per input pixel; ``x0``/``y0`` the input coordinates of the
    working image's top-left corner. An offset of ``d`` working pixels is ``d / scale`` input
    pixels.
    """

    scale: float
    x0: float
    y0: float
    input_size: tuple[int, int]


def check_frame(image: object) -> NDArray[np.generic]:
    """Validate a frame: a non-empty (H, W) or (H, W, 1|3|4) numeric array.

    Raises
    ------
    FrameError
        Naming what is wrong with the array.
    """
    if not isinstance(image, np.ndarray):
        raise FrameError(f"a frame must be a numpy array, got {type(image).__name__}")
    if image.ndim == 3 and image.shape[2] in (1, 3, 4):
        pass
    elif image.ndim != 2:
        raise FrameError(f"a frame must have shape (H, W) or (H, W, 3), got {image.shape}")
    if image.shape[0] < 2 or image.shape[1] < 2:
        raise FrameError(f"frame of shape {image.shape} is too small")
    if not (np.issubdtype(image.dtype, np.integer) or np.issubdtype(image.dtype, np.floating)):
        raise FrameError(f"frame dtype {image.dtype} is not numeric")
    return image


def crop_for(input_size: tuple[int, int], cfg: ImageConfig) -> Crop:
    """The :class:`Crop` that maps a frame of ``input_size`` (width, height) to ``cfg``.

    The input band is rounded to whole pixels, so ``scale`` is the horizontal factor
    ``cfg.width / band_width`` (the vertical one differs from it by under one pixel's worth).
    """
    w, h = input_size
    scale = max(cfg.width / w, cfg.height / h)
    bw = min(w, max(1, round(cfg.width / scale)))
    bh = min(h, max(1, round(cfg.height / scale)))
    x0 = (w - bw) // 2
    y0 = min(h - bh, max(0, round((h - bh) * cfg.crop_center)))
    return Crop(scale=cfg.width / bw, x0=float(x0), y0=float(y0), input_size=input_size)


def working_image(image: NDArray[np.generic], cfg: ImageConfig) -> tuple[FloatArray, Crop]:
    """Grey working image of a frame.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), any numeric dtype
    cfg : ImageConfig

    Returns
    -------
    working : ndarray of float32, shape (cfg.height, cfg.width)
        Grey values in the frame's own units (0-255 for uint8).
    crop : Crop
        How working-image pixels map back to the frame.
    """
    frame = check_frame(image)
    h, w = frame.shape[:2]
    crop = crop_for((w, h), cfg)
    x0, y0 = int(crop.x0), int(crop.y0)
    bw, bh = round(cfg.width / crop.scale), round(cfg.height / crop.scale)
    bh = min(h - y0, max(1, round(cfg.height * bw / cfg.width)))
    band: FloatArray = np.ascontiguousarray(frame[y0 : y0 + bh, x0 : x0 + bw]).astype(np.float32)
    if band.ndim == 3:
        band = (
            np.asarray(cv2.transform(band[:, :, :3], _MEAN3), dtype=np.float32)
            if band.shape[2] >= 3
            else band[:, :, 0]
        )
    interp = cv2.INTER_AREA if crop.scale < 0.7 else cv2.INTER_LINEAR
    out = cv2.resize(band, (cfg.width, cfg.height), interpolation=interp)
    if not np.isfinite(out).all():
        out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
    return np.ascontiguousarray(out, dtype=np.float32), crop
