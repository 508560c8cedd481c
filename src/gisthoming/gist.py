"""Gabor-gist responses of a working image (thesis 2.2, eq. 2.2-2.6).

:class:`GistExtractor` turns a working image into :class:`~gisthoming.gistmaps.GistMaps`: for
every filter and every row band of the gist grid, the integral (cumulative sum along x) of the
mean response magnitude, at every integer pixel edge, from which any window's descriptor and
every window position's similarity follow cheaply (:mod:`gisthoming.gistmaps`).

Fast responses (``GistConfig.mode = "fast"``). Each Gabor transfer function is band-limited.
The spectrum of the padded image is multiplied by the transfer function only inside the
filter's support (``G > support_threshold``), and the product is folded (summed modulo the
grid size) onto a grid ``stride = (sy, sx)`` times coarser. The inverse FFT of that
small grid gives the response at every ``sy``-th row and ``sx``-th column exactly (folding is
the frequency-domain image of subsampling). Cell means are then means over those samples
(each sample standing for its ``sy x sx`` block). The image is real, so only half its spectrum
is computed (``rfft2``); the other half is the complex conjugate, mirrored. Multiplying,
mirroring and folding are linear in the real and imaginary parts of that half spectrum, so
all filters' folded grids are one sparse matrix-vector product (built once per extractor).
Cost: one real forward FFT, that product, and small inverse FFTs, instead of one full-size
inverse FFT per filter. The pooling that follows (row bands, then the integral along x at
every pixel edge) is two small dense matrix products.

``mode = "exact"`` is the straightforward implementation: one full-size complex inverse FFT
per filter and every pixel averaged. It is the benchmark reference and a check.

The whitening and local contrast normalisation of LMgist's ``prefilt`` use a Gaussian low-pass
of ``sigma = 0.1874 * width / prefilter_fc`` pixels (LMgist's ``s1 = fc / sqrt(log 2)`` in
cycles per image width). The fast mode evaluates it on a coarser copy of the image.

Descriptor layout: ``[filter, column, row]`` flattened, the row index fastest (LMgist's order),
L2-normalised. A blank (constant) image gives an all-zero descriptor.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import scipy.fft
import scipy.sparse
from numpy.typing import NDArray

from gisthoming.config import GistConfig, ImageConfig
from gisthoming.gabor import gabor_bank
from gisthoming.gistmaps import GistMaps, normalize_descriptors

__all__ = ["GistExtractor", "GistMaps", "lowpass_sigma", "normalize_descriptors", "prefilter"]

FloatArray = NDArray[np.float32]



def lowpass_sigma(width: int, fc: float) -> float:
    """Spatial sigma (px) of LMgist's prefilter Gaussian for ``fc`` cycles per ``width``."""
    return width * math.sqrt(math.log(2.0)) / (math.sqrt(2.0) * math.pi * fc)


def _lowpass_exact(x: FloatArray, sigma: float) -> FloatArray:
    out = cv2.GaussianBlur(x, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
    return np.asarray(out, dtype=np.float32)


def _lowpass_fast(x: FloatArray, sigma: float) -> FloatArray:
    """Gaussian low-pass evaluated on a copy ``q`` times smaller (q a power of two)."""
    q = 1
    while sigma / (2 * q) >= 2.0 and min(x.shape) // (2 * q) >= 8:
        q *= 2
    if q == 1:
        return _lowpass_exact(x, sigma)
    h, w = x.shape
    small = cv2.resize(x, (max(1, w // q), max(1, h // q)), interpolation=cv2.INTER_AREA)
    s = math.sqrt(max(sigma**2 / q**2 - 0.25, 0.25))
    small = cv2.GaussianBlur(small, (0, 0), sigmaX=s, sigmaY=s, borderType=cv2.BORDER_REFLECT)
    return np.asarray(cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR), np.float32)


def prefilter(x: FloatArray, fc: float, *, fast: bool) -> FloatArray | None:
    """LMgist-style normalisation: [0, 255] rescale, log, whitening, local contrast.

    Parameters
    ----------
    x : ndarray of float32, shape (H, W)
    fc : float
        Cut-off in cycles per image width.
    fast : bool
        Evaluate the Gaussian low-passes at reduced resolution.

    Returns
    -------
    ndarray of float32, shape (H, W), or None if the image is constant (blank).
    """
    lo, hi, _, _ = cv2.minMaxLoc(x)
    if not hi - lo > 1e-6 * max(1.0, abs(hi)):
        return None
    scale = 255.0 / (hi - lo)
    # In-place OpenCV operations: each pass over the image is memory-bound.
    img = np.empty_like(x)
    cv2.multiply(x, scale, dst=img)
    cv2.add(img, 1.0 - lo * scale, dst=img)
    cv2.log(img, dst=img)  # log(1 + [0, 255])
    sigma = lowpass_sigma(x.shape[1], fc)
    lowpass = _lowpass_fast if fast else _lowpass_exact
    cv2.subtract(img, lowpass(img, sigma), dst=img)  # whitened
    energy = lowpass(np.asarray(cv2.multiply(img, img), dtype=np.float32), sigma)
    cv2.max(energy, 0.0, dst=energy)
    cv2.sqrt(energy, dst=energy)
    cv2.add(energy, 0.2, dst=energy)
    cv2.divide(img, energy, dst=img)
    return img


def _fast_length(n: int, stride: int) -> int:
    """Smallest even multiple of ``stride`` >= n whose quotient is a 5-smooth FFT length."""
    m = -(-n // stride)
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1 and (m * stride) % 2 == 0:
            return m * stride
        m += 1


def _coverage(edges: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
              ) -> NDArray[np.float64]:
    """Overlap length of sample intervals ``[edges[m], edges[m+1])`` with ``[lo[j], hi[j])``.

    Returns shape (len(lo), len(edges) - 1).
    """
    a = np.maximum(edges[None, :-1], lo[:, None])
    b = np.minimum(edges[None, 1:], hi[:, None])
    return np.asarray(np.clip(b - a, 0.0, None), dtype=np.float64)


class GistExtractor:
    """Computes :class:`GistMaps` of working images for one configuration.

    Parameters
    ----------
    image : ImageConfig
        Size of the working image.
    gist : GistConfig
        Filter bank, grid and speed settings.
    window_height : int
        Height of the gist windows (px); they are centred vertically in the working image.

    Notes
    -----
    Everything that depends only on the configuration (padding, filter supports, folding and
    averaging matrices) is computed once here.
    """

    def __init__(self, image: ImageConfig, gist: GistConfig, window_height: int) -> None:
        gist.validate()
        self.image = image
        self.gist = gist
        self.width = image.width
        self.height = image.height
        self.fast = gist.mode == "fast"
        sy, sx = gist.stride if self.fast else (1, 1)
        self.stride = (sy, sx)
        # Padding: at least ``boundary``, a multiple of the stride so that samples fall on
        # image pixels 0, s, 2s, ...
        self.pad_y = -(-gist.boundary // sy) * sy
        self.pad_x = -(-gist.boundary // sx) * sx
        self.padded = (
            _fast_length(self.height + 2 * self.pad_y, sy),
            _fast_length(self.width + 2 * self.pad_x, sx),
        )
        self.grid = (self.padded[0] // sy, self.padded[1] // sx)
        bank = gabor_bank(gist.orientations, self.padded)
        if self.fast:
            self._fold: scipy.sparse.csr_array | None = self._folding(bank)
            self._bank = None
        else:
            self._fold = None
            self._bank = bank
        # Row bands of the window, as weights over sample rows (each sample row stands for
        # ``s`` pixel rows centred on it).
        n_rows = gist.grid[1]
        top = (self.height - window_height) / 2.0
        ys = np.arange(self.grid[0]) * sy - self.pad_y + 0.5
        edges = np.concatenate([ys - sy / 2.0, [ys[-1] + sy / 2.0]])
        band_lo = top + np.arange(n_rows) * window_height / n_rows
        band_hi = band_lo + window_height / n_rows
        self._row_weights = (
            _coverage(edges, band_lo, band_hi) / (window_height / n_rows)
        ).astype(np.float32)  # (R, grid_rows)
        # Integral along x at every integer pixel edge 0..W: linear interpolation of the
        # cumulative sum at the sample edges (exact for samples standing for sx-wide blocks),
        # from column 0 (see :meth:`maps`).
        xs = np.arange(self.grid[1]) * sx - self.pad_x + 0.5
        x0 = xs[0] - sx / 2.0
        pos = (np.arange(self.width + 1, dtype=np.float64) - x0) / sx  # in sample units
        index = np.floor(pos).astype(np.int64)
        frac = pos - index
        self._x_index = index  # (W + 1,): the sample edge at or left of each pixel edge
        self._x_frac = frac.astype(np.float32)  # (W + 1,): how far on towards the next
        if self.fast:  # the IFFT of the folded grid is (sy * sx) times the true response
            self._row_weights /= np.float32(sy * sx)

    def _folding(self, bank: NDArray[np.float32]) -> scipy.sparse.csr_array:
        """The sparse matrix from the half spectrum to every filter's folded grid.

        Input: ``rfft2`` of the padded image, as interleaved float32 (re, im) pairs (shape
        ``2 * rows * (cols // 2 + 1)``). Output: the folded spectra of all filters, interleaved
        the same way (shape ``2 * n_filters * grid_rows * grid_cols``). Coefficient ``(r, c)``
        of filter ``k`` inside its support adds ``G_k(r, c) X(r, c)`` to bin ``(r mod gh, c mod
        gw)`` of grid ``k``; where ``c`` lies in the half ``rfft2`` leaves out, ``X(r, c)`` is the
        conjugate of ``X(-r, -c)``.
        """
        hp, wp = self.padded
        gh, gw = self.grid
        half = wp // 2 + 1
        out_rows, in_cols, values = [], [], []
        for k, g in enumerate(bank):
            r, c = np.nonzero(g > self.gist.support_threshold)
            if r.size == 0:  # a filter entirely below threshold: keep its peak bin
                r, c = (np.array([v]) for v in np.unravel_index(int(np.argmax(g)), g.shape))
            weight = g[r, c].astype(np.float64)
            target = k * gh * gw + (r % gh) * gw + (c % gw)
            kept = c < half
            source = np.where(kept, r * half + c, ((-r) % hp) * half + (wp - c) % wp)
            out_rows += [2 * target, 2 * target + 1]
            in_cols += [2 * source, 2 * source + 1]
            values += [weight, np.where(kept, weight, -weight)]  # conj: the imaginary part flips
        shape = (2 * len(bank) * gh * gw, 2 * hp * half)
        matrix = scipy.sparse.coo_array(
            (np.concatenate(values), (np.concatenate(out_rows), np.concatenate(in_cols))),
            shape=shape,
        ).tocsr()  # sums duplicates
        return scipy.sparse.csr_array(matrix.astype(np.float32))

    def responses(self, working: FloatArray) -> FloatArray | None:
        """Response magnitudes on the sample grid.

        Parameters
        ----------
        working : ndarray of float32, shape (H, W)

        Returns
        -------
        ndarray of float32, shape (n_filters, grid_rows, grid_cols), or None if blank.
            Sample ``[k, m, n]`` is the magnitude at padded pixel ``(sy * m, sx * n)``.
        """
        if working.shape != (self.height, self.width):
            raise ValueError(
                f"working image has shape {working.shape}, expected {(self.height, self.width)}"
            )
        pre = prefilter(working, self.gist.prefilter_fc, fast=self.fast)
        if pre is None:
            return None
        hp, wp = self.padded
        by, bx = self.pad_y, self.pad_x
        padded = cv2.copyMakeBorder(
            pre, by, hp - self.height - by, bx, wp - self.width - bx, cv2.BORDER_REFLECT
        )
        if self._bank is not None:
            spectrum = scipy.fft.fft2(padded, workers=1).astype(np.complex64)
            z = scipy.fft.ifft2(spectrum[None] * self._bank, axes=(-2, -1), workers=1)
            return np.asarray(np.abs(z), dtype=np.float32)
        half = scipy.fft.rfft2(padded, workers=1)  # complex64, shape (hp, wp // 2 + 1)
        folded = (self._fold @ half.view(np.float32).ravel()).view(np.complex64)
        z = scipy.fft.ifft2(folded.reshape(-1, *self.grid), axes=(-2, -1), workers=1)
        return np.asarray(np.abs(z), dtype=np.float32)

    def maps(self, working: FloatArray) -> GistMaps:
        """Gist maps of a working image (shape (H, W), float32)."""
        mag = self.responses(working)
        n_rows = self.gist.grid[1]
        if mag is None:
            integral = np.zeros((self.gist.n_filters, n_rows, self.width + 1), np.float32)
            return GistMaps(integral, self.gist.grid, blank=True)
        f, gc = mag.shape[0], mag.shape[2]
        rows = np.matmul(self._row_weights, mag).reshape(f * n_rows, gc)  # (F * R, grid_cols)
        # The cumulative sum at the sample edges (sx pixels a sample), interpolated linearly
        # at each pixel edge and counted from pixel edge 0: a gather, not a matrix product
        # (twice as fast, and the same on any number of BLAS threads).
        cum = np.zeros((f * n_rows, gc + 1), dtype=np.float32)
        np.cumsum(rows, axis=1, out=cum[:, 1:])
        cum *= np.float32(self.stride[1])
        lo = np.take(cum, self._x_index, axis=1)
        integral = np.take(cum, self._x_index + 1, axis=1)
        integral -= lo
        integral *= self._x_frac
        integral += lo
        integral -= integral[:, :1]
        return GistMaps(integral.reshape(f, n_rows, -1), self.gist.grid, blank=False)
