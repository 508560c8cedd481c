"""Gabor-gist response maps and windowed descriptors (thesis 2.2, eq. 2.2-2.6).

:class:`GistExtractor` turns a working image into :class:`GistMaps`: for every filter and
every row band of the gist grid, the integral (cumulative sum along x) of the mean response
magnitude, at every integer pixel edge. The descriptor of a window at any horizontal position
then costs O(cells x filters) (thesis 3.2.1, footnote 1), and the similarity of *every* window
position to a keyframe is a handful of vectorised operations (:meth:`GistMaps.similarity_curve`).

Fast responses (``GistConfig.mode = "fast"``). Each Gabor transfer function is band-limited.
The spectrum of the padded image is multiplied by the transfer function only inside the
filter's support (``G > support_threshold``), and the product is folded (summed modulo the
grid size) onto a grid ``stride = (sy, sx)`` times coarser. The inverse FFT of that
small grid gives the response at every ``sy``-th row and ``sx``-th column exactly (folding is
the frequency-domain image of subsampling); its magnitude is unaffected by the phase ramps
that the choice of frequency origin introduces. Cell means are then means over those samples
(each sample standing for its ``sy x sx`` block). Cost: one forward FFT, a multiply over each
filter's support, and small inverse FFTs, instead of one full-size inverse FFT per filter.

``mode = "exact"`` is the straightforward implementation: one full-size complex inverse FFT
per filter and every pixel averaged. It is the benchmark reference and a check.

The whitening and local contrast normalisation of LMgist's ``prefilt`` use a Gaussian low-pass
of ``sigma = 0.1874 * width / prefilter_fc`` pixels (LMgist's ``s1 = fc / sqrt(log 2)`` in
cycles per image width). The fast mode evaluates it on a coarser copy of the image.

Descriptor layout: ``[filter, column, row]`` flattened, the row index fastest (LMgist's order),
L2-normalised. A blank (constant) image gives an all-zero descriptor.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import scipy.fft
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from gisthoming.config import GistConfig, ImageConfig
from gisthoming.gabor import gabor_bank

FloatArray = NDArray[np.float32]
IntArray = NDArray[np.int64]

_EPS = 1e-12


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


@dataclass(frozen=True)
class _Band:
    """The part of the spectrum one filter needs: a block of the centred spectrum.

    ``pieces`` lists, for each tile of the sample grid that the block overlaps, the block
    rows/columns that fold onto the grid's ``[0:h, 0:w]``.
    """

    rows: slice
    cols: slice
    weights: FloatArray  # (n_rows, n_cols) transfer function on the block
    pieces: tuple[tuple[slice, slice, int, int], ...]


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
        yy, xx = np.indices(self.padded)
        self._checker = np.where((yy + xx) % 2 == 0, 1.0, -1.0).astype(np.float32)
        bank = gabor_bank(gist.orientations, self.padded)
        # Scratch buffer of the folded spectra (so an extractor is not thread-safe).
        self._folded = np.empty((gist.n_filters, *self.grid) if self.fast else (0, 0, 0),
                                dtype=np.complex64)
        if self.fast:
            self._bands = [self._band(np.fft.fftshift(g)) for g in bank]
            self._bank = None
        else:
            self._bands = []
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
        # cumulative sum at the sample edges (exact for samples standing for sx-wide blocks).
        xs = np.arange(self.grid[1]) * sx - self.pad_x + 0.5
        x0 = xs[0] - sx / 2.0
        pos = (np.arange(self.width + 1, dtype=np.float64) - x0) / sx  # in sample units
        self._col_index = np.floor(pos).astype(np.int64)
        self._col_frac = (pos - self._col_index).astype(np.float32)
        self._col_scale = np.float32(sx)
        if self.fast:  # the IFFT of the folded grid is (sy * sx) times the true response
            self._row_weights /= np.float32(sy * sx)

    def _band(self, g_shifted: NDArray[np.float32]) -> _Band:
        gh, gw = self.grid
        support = g_shifted > self.gist.support_threshold
        rows = np.flatnonzero(support.any(axis=1))
        cols = np.flatnonzero(support.any(axis=0))
        if rows.size == 0:  # a filter entirely below threshold: keep its peak bin
            r, c = np.unravel_index(int(np.argmax(g_shifted)), g_shifted.shape)
            rows, cols = np.array([r]), np.array([c])
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        c0, c1 = int(cols[0]), int(cols[-1]) + 1
        block = g_shifted[r0:r1, c0:c1].copy()
        block[block <= self.gist.support_threshold] = 0.0
        pieces = []
        for i in range(0, r1 - r0, gh):
            for j in range(0, c1 - c0, gw):
                h, w = min(gh, r1 - r0 - i), min(gw, c1 - c0 - j)
                pieces.append((slice(i, i + h), slice(j, j + w), h, w))
        return _Band(slice(r0, r1), slice(c0, c1), block.astype(np.float32), tuple(pieces))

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
        # Modulating by (-1)^(x+y) centres the spectrum (an fftshift without the copy).
        spectrum = scipy.fft.fft2(padded * self._checker, workers=1)
        folded = self._folded
        for k, band in enumerate(self._bands):
            prod = spectrum[band.rows, band.cols] * band.weights
            out = folded[k]
            first = True
            for rs, cs, h, w in band.pieces:
                if first and (h, w) == out.shape:
                    out[...] = prod[rs, cs]
                elif first:
                    out.fill(0)
                    out[:h, :w] = prod[rs, cs]
                else:
                    out[:h, :w] += prod[rs, cs]
                first = False
        z = scipy.fft.ifft2(folded, axes=(-2, -1), workers=1)
        return np.asarray(np.abs(z), dtype=np.float32)

    def maps(self, working: FloatArray) -> GistMaps:
        """Gist maps of a working image (shape (H, W), float32)."""
        mag = self.responses(working)
        n_rows = self.gist.grid[1]
        if mag is None:
            integral = np.zeros((self.gist.n_filters, n_rows, self.width + 1), np.float32)
            return GistMaps(integral, self.gist.grid, blank=True)
        rows = np.matmul(self._row_weights, mag)  # (F, R, grid_cols)
        cum = np.zeros((*rows.shape[:2], rows.shape[2] + 1), dtype=np.float32)
        np.cumsum(rows, axis=2, out=cum[:, :, 1:])
        cum *= self._col_scale
        lo = cum[:, :, self._col_index]
        integral = lo + self._col_frac * (cum[:, :, self._col_index + 1] - lo)
        integral -= integral[:, :, :1]  # integral from column 0
        return GistMaps(np.ascontiguousarray(integral), self.gist.grid, blank=False)


@dataclass(frozen=True)
class GistMaps:
    """Integral images of one working image's gist responses.

    Attributes
    ----------
    integral : ndarray of float32, shape (n_filters, grid_rows, width + 1)
        ``integral[k, r, x]`` = sum over columns ``[0, x)`` of filter k's mean magnitude in row
        band r of the window.
    grid : (columns, rows)
    blank : bool
        True for a constant image (every descriptor is zero).
    """

    integral: FloatArray
    grid: tuple[int, int]
    blank: bool
    _cache: dict[int, tuple[FloatArray, FloatArray]] = field(
        default_factory=dict, repr=False, compare=False
    )
    _unit_cache: dict[int, tuple[FloatArray, FloatArray]] = field(
        default_factory=dict, repr=False, compare=False
    )
    _centred_cache: dict[tuple[int, int], FloatArray] = field(
        default_factory=dict, repr=False, compare=False
    )

    def _cell_means(self, w: int) -> tuple[FloatArray, FloatArray]:
        """Means of cells of width ``w`` at every left edge, and their squared norms.

        Returns arrays of shape (F * R, W + 1 - w) and (W + 1 - w,).
        """
        if w not in self._cache:
            flat = self.integral.reshape(-1, self.integral.shape[2])
            means = (flat[:, w:] - flat[:, :-w]) * np.float32(1.0 / w)
            self._cache[w] = (means, np.einsum("ij,ij->j", means, means))
        return self._cache[w]

    def _unit_cell_means(self, w: int) -> tuple[FloatArray, FloatArray]:
        """Cell means of width ``w`` with each cell's filter vector L2-normalised.

        Returns arrays of shape (F * R, W + 1 - w) (rows in (filter, row) order, as the
        integral image's) and (W + 1 - w,), the squared norm over all F * R values at each left
        edge (the number of row bands with any energy).
        """
        if w not in self._unit_cache:
            f, r, _ = self.integral.shape
            sums = self.integral[:, :, w:] - self.integral[:, :, :-w]  # w * mean: scale-free
            norm = np.sqrt(np.einsum("frx,frx->rx", sums, sums))
            ok = norm > _EPS * w
            inv = np.divide(1.0, norm, out=np.zeros_like(norm), where=ok)
            sums *= inv[None]
            self._unit_cache[w] = (sums.reshape(f * r, -1), ok.sum(axis=0).astype(np.float32))
        return self._unit_cache[w]

    @property
    def width(self) -> int:
        """Width of the working image (px)."""
        return int(self.integral.shape[2] - 1)

    def cell_edges(self, left: int, window_width: int, columns: int | None = None) -> IntArray:
        """Integer column edges of the grid cells of a window whose left edge is ``left``.

        ``columns`` overrides the grid's number of columns (e.g. for heading templates).
        """
        return left + _cell_offsets(columns or self.grid[0], window_width)

    def descriptor(self, left: int, window_width: int, columns: int | None = None) -> FloatArray:
        """L2-normalised descriptor of one window.

        Parameters
        ----------
        left : int
            Left edge of the window in working-image pixels (0 <= left <= W - window_width).
        window_width : int
        columns : int, optional
            Number of grid columns (default: the grid's).

        Returns
        -------
        ndarray of float32, shape (n_filters * columns * rows,)
        """
        out: FloatArray = self.descriptors(np.array([left]), window_width, columns)[0]
        return out

    def descriptors(
        self, lefts: IntArray, window_width: int, columns: int | None = None
    ) -> FloatArray:
        """L2-normalised descriptors of several windows.

        Parameters
        ----------
        lefts : ndarray of int, shape (n,)
            Left edges in working-image pixels.
        window_width : int
        columns : int, optional
            Number of grid columns (default: the grid's).

        Returns
        -------
        ndarray of float32, shape (n, n_filters * columns * rows)
            All zero for a blank image.
        """
        n_cols = columns or self.grid[0]
        rel = _cell_offsets(n_cols, window_width)
        edges = np.asarray(lefts, dtype=np.int64)[:, None] + rel[None, :]  # (n, C + 1)
        if edges.min() < 0 or edges.max() > self.width:
            raise ValueError(f"window edges {edges.min()}..{edges.max()} leave the working image")
        vals = self.integral[:, :, edges]  # (F, R, n, C + 1)
        cells = (vals[..., 1:] - vals[..., :-1]) * _inverse_widths(n_cols, window_width)
        d = np.ascontiguousarray(cells.transpose(2, 0, 3, 1)).reshape(len(edges), -1)
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        return np.where(norm > _EPS, d / np.maximum(norm, _EPS), 0.0).astype(np.float32)

    def similarity_curve(
        self, keyframe: FloatArray, lefts: IntArray, window_width: int
    ) -> FloatArray:
        """Cosine similarity of a keyframe to the window at each left edge.

        Parameters
        ----------
        keyframe : ndarray, shape (D,)
            L2-normalised descriptor.
        lefts : ndarray of int, shape (n,)
            Left edges of the windows to compare (contiguous or not).
        window_width : int

        Returns
        -------
        ndarray of float32, shape (n,)
            0 for a blank image.
        """
        return self.search_curves(keyframe[None, :], [lefts], window_width)[0]

    def search_curves(
        self,
        keyframes: FloatArray,
        lefts: list[IntArray],
        window_width: int,
        columns: int | None = None,
    ) -> list[FloatArray]:
        """Similarity curves of several keyframes, each over its own left edges, in one pass.

        Parameters
        ----------
        keyframes : ndarray, shape (P, D)
            L2-normalised descriptors (e.g. the current keyframe of every path).
        lefts : list of P ndarrays of int
            The left edges searched for each keyframe.
        window_width : int
        columns : int, optional
            Number of grid columns of the keyframes (default: the grid's).

        Returns
        -------
        list of P ndarrays of float32
            ``out[p][j]`` = cosine similarity of ``keyframes[p]`` to the window at
            ``lefts[p][j]``; 0 for a blank image.
        """
        if self.blank:
            return [np.zeros(len(x), dtype=np.float32) for x in lefts]
        n_cols, n_rows = columns or self.grid[0], self.grid[1]
        rel = self.cell_edges(0, window_width, n_cols)
        widths = np.diff(rel)
        f = self.integral.shape[0]
        p = len(keyframes)
        # keys[p, c] = keyframe p's entries of grid column c, in the (filter, row) order of
        # the integral image rows.
        keys = keyframes.reshape(p, f, n_cols, n_rows).transpose(0, 2, 1, 3).reshape(p, n_cols, -1)
        cols = np.arange(n_cols)[:, None]
        out = []
        if np.all(widths == widths[0]):
            means, energy = self._cell_means(int(widths[0]))
            q = (keys.reshape(p * n_cols, -1) @ means).reshape(p, n_cols, -1)  # every position
            for k, x in enumerate(lefts):
                idx = x[None, :] + rel[:-1, None]  # (C, n) left edge of each cell
                num = q[k][cols, idx].sum(axis=0, dtype=np.float64)
                den = energy[idx].sum(axis=0, dtype=np.float64)
                out.append(num / np.sqrt(np.maximum(den, _EPS)))
        else:
            for k, x in enumerate(lefts):
                num = np.zeros(len(x), dtype=np.float64)
                den = np.zeros(len(x), dtype=np.float64)
                for c in range(n_cols):
                    means, energy = self._cell_means(int(widths[c]))
                    num += (keys[k, c] @ means)[x + rel[c]]
                    den += energy[x + rel[c]]
                out.append(num / np.sqrt(np.maximum(den, _EPS)))
        # Clip: float32 rounding can take a perfect match a hair above 1.
        return [np.asarray(np.clip(o, -1.0, 1.0), dtype=np.float32) for o in out]

    def normalized_curves(
        self,
        templates: FloatArray,
        lefts: list[IntArray],
        window_width: int,
        columns: int | None = None,
        *,
        transformed: bool = False,
    ) -> list[FloatArray]:
        """Normalised-structure similarity of several templates, each over its own left edges.

        Both the template and every window are transformed by :func:`normalize_descriptors`
        (each cell's filter vector L2-normalised, each (filter, row) profile centred across
        the window's columns) and compared by cosine: the correlation of the horizontal
        structure, in [-1, 1].

        Parameters
        ----------
        templates : ndarray, shape (P, D)
            Descriptors in the usual layout (``D = n_filters * columns * rows``), e.g. the
            heading templates of every path; any positive scale.
        lefts : list of P ndarrays of int
            The left edges searched for each template (0 <= left <= W - window_width).
        window_width : int
        columns : int, optional
            Number of grid columns of the templates (default: the grid's).
        transformed : bool
            ``templates`` are already :func:`normalize_descriptors` of the descriptors.

        Returns
        -------
        list of P ndarrays of float32
            ``out[p][j]`` = similarity of ``templates[p]`` to the window at ``lefts[p][j]``;
            0 for a blank image, a blank template or a window without horizontal structure.
        """
        if self.blank:
            return [np.zeros(len(x), dtype=np.float32) for x in lefts]
        n_cols = columns or self.grid[0]
        f, n_rows = self.integral.shape[:2]
        p = len(templates)
        keys = templates if transformed else normalize_descriptors(templates, f, n_cols, n_rows)
        # keys[p, c] = template p's grid column c, in the (filter, row) order of the maps.
        keys = keys.reshape(p, f, n_cols, n_rows).transpose(0, 2, 1, 3).reshape(p, n_cols, -1)
        rel = self.cell_edges(0, window_width, n_cols)
        widths = np.diff(rel)
        den = self._centred_energy(window_width, n_cols)  # (W - window_width + 1,)
        n = den.size
        # num[k, x]: template k against the window at left edge x, for every x.
        if np.all(widths == widths[0]):
            # Cells of one width w side by side: the window at x reads column c of the cell
            # means at x + c * w, so the sum over columns is a strided (diagonal) view.
            w = int(widths[0])
            unit = self._unit_cell_means(w)[0]
            x_len = unit.shape[1]
            q = np.matmul(keys.reshape(p * n_cols, -1), unit)  # (P * C, positions)
            item = q.itemsize
            num = as_strided(
                q, shape=(p, n_cols, n),
                strides=(n_cols * x_len * item, (x_len + w) * item, item), writeable=False,
            ).sum(axis=1)  # fmt: skip
        else:
            num = np.zeros((p, n), dtype=np.float32)
            for w in np.unique(widths):
                unit = self._unit_cell_means(int(w))[0]
                for c in np.flatnonzero(widths == w):
                    num += keys[:, c, :] @ unit[:, rel[c] : rel[c] + n]
        ok = den > 0.0
        inv = np.divide(1.0, np.sqrt(den, where=ok, out=np.ones_like(den)), where=ok,
                        out=np.zeros_like(den))  # fmt: skip
        sim = np.clip(num * inv[None, :], -1.0, 1.0).astype(np.float32)
        return [sim[k, x] for k, x in enumerate(lefts)]

    def _centred_energy(self, window_width: int, n_cols: int) -> FloatArray:
        """Squared norm of every window's transformed (centred, not yet unit) cells.

        For the window at left edge x with unit cells ``u_c``: ``sum_c |u_c|^2 -
        |sum_c u_c|^2 / n_cols``, set to 0 where it is within rounding of 0 (no horizontal
        structure). Returns shape (W - window_width + 1,).
        """
        key = (window_width, n_cols)
        if key not in self._centred_cache:
            rel = _cell_offsets(n_cols, window_width)
            widths = np.diff(rel)
            n = self.width - window_width + 1
            if np.all(widths == widths[0]):
                w = int(widths[0])
                unit, unit_energy = self._unit_cell_means(w)
                item = unit.itemsize
                total = as_strided(
                    unit, shape=(unit.shape[0], n_cols, n),
                    strides=(unit.strides[0], w * item, item), writeable=False,
                ).sum(axis=1)  # fmt: skip
                energy = as_strided(
                    unit_energy, shape=(n_cols, n), strides=(w * item, item), writeable=False
                ).sum(axis=0)
            else:
                total = np.zeros((self.integral.shape[0] * self.integral.shape[1], n), np.float32)
                energy = np.zeros(n, dtype=np.float32)
                for c in range(n_cols):
                    unit, unit_energy = self._unit_cell_means(int(widths[c]))
                    total += unit[:, rel[c] : rel[c] + n]
                    energy += unit_energy[rel[c] : rel[c] + n]
            centred = energy - np.einsum("ij,ij->j", total, total) / n_cols
            # No horizontal structure (within float32 rounding of the difference): exactly 0.
            centred[centred <= 1e-5 * energy] = 0.0
            self._centred_cache[key] = centred.astype(np.float32)
        return self._centred_cache[key]

    def similarity_curves(
        self, keyframes: FloatArray, lefts: IntArray, window_width: int
    ) -> FloatArray:
        """Cosine similarity of several keyframes to the windows at a few left edges.

        Cheaper than :meth:`similarity_curve` per keyframe when ``lefts`` is short: only the
        cells those windows use are read.

        Parameters
        ----------
        keyframes : ndarray, shape (n, D)
            L2-normalised descriptors.
        lefts : ndarray of int, shape (m,)
        window_width : int

        Returns
        -------
        ndarray of float32, shape (n, m)
        """
        if self.blank:
            return np.zeros((len(keyframes), len(lefts)), dtype=np.float32)
        n_cols, n_rows = self.grid
        rel = self.cell_edges(0, window_width)
        widths = np.diff(rel)
        f = self.integral.shape[0]
        keys = (
            keyframes.reshape(len(keyframes), f, n_cols, n_rows)
            .transpose(0, 2, 1, 3)
            .reshape(len(keyframes), -1)
        )  # (n, C*F*R), grid column by grid column
        cells = np.empty((n_cols, f * n_rows, len(lefts)), dtype=np.float32)
        den = np.zeros(len(lefts), dtype=np.float64)
        for c in range(n_cols):
            means, energy = self._cell_means(int(widths[c]))
            cells[c] = means[:, lefts + rel[c]]
            den += energy[lefts + rel[c]]
        num = keys @ cells.reshape(-1, len(lefts))
        sim = np.clip(num / np.sqrt(np.maximum(den, _EPS))[None, :], -1.0, 1.0)
        return np.asarray(sim, dtype=np.float32)


def normalize_descriptors(
    descriptors: FloatArray, n_filters: int, columns: int, rows: int
) -> FloatArray:
    """The transform behind :meth:`GistMaps.normalized_curves`.

    Each cell's vector of ``n_filters`` energies is divided by its L2 norm (the distribution
    over orientations and scales, without the local contrast), each (filter, row) profile has
    its mean across the ``columns`` subtracted (the horizontal structure, without the level),
    and the result is L2-normalised.

    Parameters
    ----------
    descriptors : ndarray, shape (n, n_filters * columns * rows)
        In the usual layout ``[filter, column, row]``, row fastest.
    n_filters, columns, rows : int

    Returns
    -------
    ndarray of float32, shape (n, n_filters * columns * rows)
        All zero for a descriptor without horizontal structure (e.g. blank).
    """
    d = np.asarray(descriptors, dtype=np.float32).reshape(-1, n_filters, columns, rows)
    norm = np.sqrt(np.einsum("nfcr,nfcr->ncr", d, d))
    u = d * np.where(norm > _EPS, 1.0 / np.maximum(norm, _EPS), 0.0)[:, None]
    u = u - u.mean(axis=2, keepdims=True)
    flat = u.reshape(len(u), -1)
    length = np.linalg.norm(flat, axis=1, keepdims=True)
    out = np.where(length > 1e-6, flat / np.maximum(length, 1e-6), 0.0)
    return np.asarray(out, dtype=np.float32)


@functools.lru_cache(maxsize=64)
def _inverse_widths(n_cols: int, window_width: int) -> FloatArray:
    """1 / width of each of the ``n_cols`` cells across a window."""
    inv = (1.0 / np.diff(_cell_offsets(n_cols, window_width))).astype(np.float32)
    inv.flags.writeable = False
    return inv


@functools.lru_cache(maxsize=64)
def _cell_offsets(n_cols: int, window_width: int) -> IntArray:
    """Column edges of ``n_cols`` cells across a window, relative to its left edge."""
    edges = np.round(np.arange(n_cols + 1) * window_width / n_cols).astype(np.int64)
    edges.flags.writeable = False
    return edges
