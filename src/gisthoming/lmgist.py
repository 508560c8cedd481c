"""Oliva & Torralba's LMgist, reproduced step for step (thesis 2.2).

This is the oracle mode: it follows ``LMgist.m`` exactly (single precision, full-resolution
FFTs, square prefilter padding) and matches the descriptors of the original MATLAB code. It is
slow (one full-size inverse FFT per filter); the route-following code uses
:mod:`gisthoming.gist` instead, which computes the same kind of descriptor much faster.

Steps, as in ``LMgist.m``:

1. grey = mean of the colour channels; resize-crop to ``image_size`` (identity for inputs that
   already have that size; otherwise OpenCV's bilinear resize, which is close to but not
   bit-identical with MATLAB's ``imresize``);
2. rescale to [0, 255];
3. ``prefilt``: ``log(img + 1)``, symmetric pad of 5 px (then to a square of even side),
   whitening by a Gaussian high-pass with ``s1 = fc / sqrt(log 2)``, local contrast
   normalisation ``/ (0.2 + sqrt(local energy))``, crop;
4. symmetric pad by ``boundary``, FFT, each Gabor transfer function, inverse FFT, magnitude,
   crop;
5. mean of each response over a ``blocks x blocks`` grid (``downN``).

Order of the output: filters from the highest to the lowest scale, orientations in order; for
each filter the block means with the row index varying fastest (MATLAB's column-major order).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import scipy.fft
from numpy.typing import NDArray

from gisthoming.gabor import gabor_bank

FloatArray = NDArray[np.float32]


def grey_mean(image: NDArray[np.generic]) -> FloatArray:
    """Grey image as the mean of the colour channels (LMgist's rule, not luma).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)

    Returns
    -------
    ndarray of float32, shape (H, W)
    """
    arr = np.asarray(image)
    if arr.ndim == 3:
        return np.asarray(arr.mean(axis=2, dtype=np.float32), dtype=np.float32)
    return arr.astype(np.float32, copy=False)


def prefilter_lmgist(image: FloatArray, fc: float = 4.0) -> FloatArray:
    """LMgist's ``prefilt``: log, whitening and local contrast normalisation.

    Parameters
    ----------
    image : ndarray of float32, shape (H, W)
        Grey image in [0, 255].
    fc : float
        Cut-off of the whitening filter in cycles per (padded, square) image.

    Returns
    -------
    ndarray of float32, shape (H, W)
    """
    w = 5
    s1 = fc / math.sqrt(math.log(2.0))
    img = np.log(image.astype(np.float32) + np.float32(1.0))
    img = np.pad(img, w, mode="symmetric")
    sn, sm = img.shape
    n = max(sn, sm)
    n += n % 2
    img = np.pad(img, ((0, n - sn), (0, n - sm)), mode="symmetric")
    f = np.fft.fftfreq(n) * n
    gf = np.exp(-(f[:, None] ** 2 + f[None, :] ** 2) / s1**2).astype(np.float32)
    out = img - np.real(scipy.fft.ifft2(scipy.fft.fft2(img) * gf)).astype(np.float32)
    local = np.sqrt(np.abs(scipy.fft.ifft2(scipy.fft.fft2(out**2) * gf))).astype(np.float32)
    out = out / (np.float32(0.2) + local)
    return np.ascontiguousarray(out[w : sn - w, w : sm - w], dtype=np.float32)


def down_n(x: FloatArray, n: int) -> FloatArray:
    """LMgist's ``downN``: means over an ``n x n`` grid of blocks.

    Parameters
    ----------
    x : ndarray, shape (F, H, W)

    Returns
    -------
    ndarray, shape (F, n, n)
        ``[f, row_block, col_block]``.
    """
    rows = np.fix(np.linspace(0, x.shape[1], n + 1)).astype(int)
    cols = np.fix(np.linspace(0, x.shape[2], n + 1)).astype(int)
    out = np.empty((x.shape[0], n, n), dtype=np.float32)
    for i in range(n):
        for j in range(n):
            out[:, i, j] = x[:, rows[i] : rows[i + 1], cols[j] : cols[j + 1]].mean(axis=(1, 2))
    return out


def resize_crop(image: FloatArray, size: int) -> FloatArray:
    """LMgist's ``imresizecrop`` to a ``size x size`` square (scale to cover, centre crop)."""
    h, w = image.shape
    if (h, w) == (size, size):
        return image
    scale = size / min(h, w)
    nh, nw = max(size, round(h * scale)), max(size, round(w * scale))
    resized = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
    top, left = (nh - size) // 2, (nw - size) // 2
    return np.ascontiguousarray(resized[top : top + size, left : left + size])


def lmgist(
    image: NDArray[np.generic],
    *,
    image_size: int = 256,
    orientations: tuple[int, ...] = (8, 8, 8, 8),
    blocks: int = 4,
    fc_prefilt: float = 4.0,
    boundary: int = 32,
) -> FloatArray:
    """The LMgist descriptor of one image, as the original MATLAB code computes it.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)
        Any numeric image; colour is reduced by the channel mean.
    image_size, orientations, blocks, fc_prefilt, boundary
        LMgist's ``param`` fields (defaults: LMgist's).

    Returns
    -------
    ndarray of float32, shape (sum(orientations) * blocks**2,)
        512 values with the defaults, in LMgist's order.
    """
    grey = resize_crop(grey_mean(image), image_size)
    grey = grey - grey.min()
    top = float(grey.max())
    if top > 0:
        grey = grey * np.float32(255.0 / top)
    pre = prefilter_lmgist(grey, fc_prefilt)
    padded = np.pad(pre, boundary, mode="symmetric")
    bank = gabor_bank(orientations, padded.shape)
    spectrum = scipy.fft.fft2(padded).astype(np.complex64)
    responses = np.abs(scipy.fft.ifft2(spectrum[None] * bank, axes=(-2, -1))).astype(np.float32)
    b = boundary
    responses = responses[:, b : padded.shape[0] - b, b : padded.shape[1] - b]
    blocks_mean = down_n(responses, blocks)
    # Row index fastest within each filter (MATLAB column-major).
    return np.ascontiguousarray(blocks_mean.transpose(0, 2, 1).reshape(-1), dtype=np.float32)
