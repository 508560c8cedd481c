"""Windowed gist descriptors and window searches from a frame's gist maps (thesis 3.2.1).

:class:`GistMaps` holds, for every filter and every row band of the gist grid, the integral
(cumulative sum along x) of the mean response magnitude at every integer pixel edge of one
working image (made by :meth:`gisthoming.gist.GistExtractor.maps`). The descriptor of a window
at any horizontal position then costs O(cells x filters) (thesis 3.2.1, footnote 1), and the
similarity of *every* window position to a keyframe is a handful of vectorised operations
(:meth:`GistMaps.similarity_curve`, :meth:`GistMaps.search_curves`), as is the correlation of
the normalised horizontal structure (:meth:`GistMaps.normalized_curves`,
:func:`normalize_descriptors`).

Descriptor layout: ``[filter, column, row]`` flattened, the row index fastest (LMgist's order),
L2-normalised. A blank (constant) image gives an all-zero descriptor.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

FloatArray = NDArray[np.float32]
IntArray = NDArray[np.int64]

_EPS = 1e-12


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
        rel, _, uniform = _cell_widths(n_cols, window_width)
        lefts = np.asarray(lefts, dtype=np.int64)
        lo, hi = int(lefts.min()), int(lefts.max()) + window_width
        if lo < 0 or hi > self.width:
            raise ValueError(f"window edges {lo}..{hi} leave the working image")
        f, r, _ = self.integral.shape
        if uniform:  # every cell as wide: one gather from the cached cell means
            idx = lefts[:, None] + rel[None, :-1]  # (n, C) left edge of each cell
            cells = self._cell_means(uniform)[0][:, idx].reshape(f, r, len(lefts), n_cols)
        else:
            vals = self.integral[:, :, lefts[:, None] + rel[None, :]]  # (F, R, n, C + 1)
            cells = (vals[..., 1:] - vals[..., :-1]) * _inverse_widths(n_cols, window_width)
        d = cells.transpose(2, 0, 3, 1).reshape(len(lefts), -1)  # (n, F * C * R), row fastest
        norm = np.sqrt(np.einsum("ij,ij->i", d, d))
        inv = np.divide(1.0, norm, out=np.zeros_like(norm), where=norm > _EPS)
        return np.asarray(d * inv[:, None], dtype=np.float32)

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
        rel, widths, uniform = _cell_widths(n_cols, window_width)
        f = self.integral.shape[0]
        p = len(keyframes)
        # keys[p, c] = keyframe p's entries of grid column c, in the (filter, row) order of
        # the integral image rows.
        keys = keyframes.reshape(p, f, n_cols, n_rows).transpose(0, 2, 1, 3).reshape(p, n_cols, -1)
        cols = np.arange(n_cols)[:, None]
        out = []
        if uniform:
            means, energy = self._cell_means(uniform)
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
        rel, widths, uniform = _cell_widths(n_cols, window_width)
        den = self._centred_energy(window_width, n_cols)  # (W - window_width + 1,)
        n = den.size
        # num[k, x]: template k against the window at left edge x, for every x.
        if uniform:
            # Cells of one width w side by side: the window at x reads column c of the cell
            # means at x + c * w, so the sum over columns is a strided (diagonal) view.
            w = uniform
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
            rel, widths, uniform = _cell_widths(n_cols, window_width)
            n = self.width - window_width + 1
            if uniform:
                w = uniform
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
        rel, widths, uniform = _cell_widths(n_cols, window_width)
        f = self.integral.shape[0]
        keys = (
            keyframes.reshape(len(keyframes), f, n_cols, n_rows)
            .transpose(0, 2, 1, 3)
            .reshape(len(keyframes), -1)
        )  # (n, C*F*R), grid column by grid column
        if uniform:  # one gather: cells[c, :, j] = the cell means at lefts[j] + rel[c]
            means, energy = self._cell_means(uniform)
            idx = rel[:-1, None] + np.asarray(lefts)[None, :]  # (C, m)
            cells = np.ascontiguousarray(means[:, idx].transpose(1, 0, 2))
            den = energy[idx].sum(axis=0, dtype=np.float64)
        else:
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
def _cell_widths(n_cols: int, window_width: int) -> tuple[IntArray, IntArray, int]:
    """Cell edges (as :func:`_cell_offsets`), widths, and the common width (0 if they differ)."""
    rel = _cell_offsets(n_cols, window_width)
    widths = np.diff(rel)
    widths.flags.writeable = False
    return rel, widths, int(widths[0]) if bool(np.all(widths == widths[0])) else 0


@functools.lru_cache(maxsize=64)
def _cell_offsets(n_cols: int, window_width: int) -> IntArray:
    """Column edges of ``n_cols`` cells across a window, relative to its left edge."""
    edges = np.round(np.arange(n_cols + 1) * window_width / n_cols).astype(np.int64)
    edges.flags.writeable = False
    return edges
