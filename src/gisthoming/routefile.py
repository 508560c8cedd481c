"""Reading and writing route files (``.route``): a ZIP of one JSON header and NumPy arrays.

File format, version 5
----------------------
A route file is a ZIP archive (members compressed with DEFLATE) that any ZIP tool can open.
Its **first** member is ``gisthoming-route.json``, a UTF-8 JSON object with the keys:

``format``             the string ``"gisthoming-route"``.
``format_version``     the integer ``5``. Version 4 files are the same without the ``q4``
                       storage; version 3 files (no ``view_yaw`` or
                       ``frame_contrast`` in the layout) are read as routes without the
                       views' rotation or per-frame contrast; version 2 files (per-path
                       heading templates, no frame coefficients, no ``layout``) as routes
                       segmented each path on its own (:data:`OLD_SEGMENTATION`); version 1
                       files, written before heading templates, as routes with
                       ``teach.heading_columns = 0``.
``gisthoming_version`` the version of gisthoming that wrote the file (or ``"unknown"``).
``created``            ISO-8601 UTC time of writing, e.g. ``"2024-05-01T12:00:00Z"``.
``config``             the full configuration (``Config.to_dict()``; tuples are JSON lists).
``n_frames``           number of taught frames (int); ``input_size``: ``[width, height]``.
``metadata``           free-form JSON object (tuples come back as lists).
``paths``              one ``{"offset_px": int, "n_segments": S}`` per path, in path order.
``storage``            ``"float32"``, ``"float16"``, ``"q8"`` or ``"q4"``
                       (``config.teach.storage``).
``layout``             ``{"heading": H, "union_columns": C, "frame_coefficients": bool,
                       "view_yaw": bool, "frame_contrast": bool, "keyframes": K}``:
                       H ``"none"`` (no heading templates), ``"per_path"`` (``path{p}/
                       heading_keyframes``) or ``"union"`` (``heading/union``: the paths share
                       their segments and their windows lie on one grid of heading columns, C
                       columns wide); whether ``path{p}/frame_coefficients``,
                       ``heading/view_yaw_px`` and ``path{p}/frame_contrast`` are stored; K
                       ``"per_path"`` (``path{p}/keyframes`` stored) or ``"union"`` (H is
                       ``"union"`` and ``heading_columns`` is a multiple of the gist grid's
                       columns: each keyframe cell is the mean of ``heading_columns / grid
                       columns`` template cells, so the keyframes are pooled from
                       ``heading/union`` and ``heading/union_norms``, not stored).
``arrays``             ``{name: {"dtype", "shape", "encoding", "sha256"}}`` for every array.
``header_sha256``      SHA-256 (hex) of the canonical JSON text of the parsed header ``h``
                       without this key: ``json.dumps(h, sort_keys=True, separators=(",", ":"))``
                       (Python's defaults otherwise: ASCII escapes), encoded as UTF-8.

A reader checks ``format`` and ``format_version`` first (a newer version is refused, asking for
an upgrade), then ``header_sha256``, then each array's dtype, shape and ``sha256``.

Every other member is one array, named ``<name>.npy`` for the ``name`` in ``arrays``, in the
standard ``.npy`` format (read it with ``numpy.load``; no pickled objects). Arrays are always
little-endian; ``dtype`` is the NumPy dtype name (``"float32"``, ``"uint8"``, ...), ``shape``
a list, and ``sha256`` the hex SHA-256 of the array's raw data in C order (``a.tobytes()``).
For path ``p`` (``S`` segments, descriptor length ``D``, ``k`` components) the arrays are:

==============================  =========  ===============================================
name                            shape      stored dtype
==============================  =========  ===============================================
``path{p}/keyframes``           (S, D)     storage dtype (``uint8`` for q8, q4); layout
                                           keyframes ``"per_path"`` only
``path{p}/means``               (S, D)     storage dtype (``uint8`` for q8, q4); under
                                           layout keyframes ``"union"`` each mean minus
                                           its pooled keyframe (as a reader pools it), in
                                           signed codes (``int8``, a scale per row, as
                                           the components)
``path{p}/components``          (S, k, D)  storage dtype (``int8`` for q8, q4)
``path{p}/eigenvalues``         (S, k)     float32
``path{p}/frame_counts``        (S,)       int32
``path{p}/start_frames``        (S,)       int32
``path{p}/contrast``            (S,)       float32
``path{p}/heading_keyframes``   (S, Dh)    storage dtype (``uint8`` for q8, q4); layout
                                           ``"per_path"`` only
``heading/union``               (S, Du)    storage dtype (``uint8`` for q8, q4); layout
                                           ``"union"`` only: each cell's filter energies
                                           L2-normalised; path p's template is its
                                           ``heading_columns`` columns from column
                                           ``(left_p - min left) / (window / columns)``
``heading/union_norms``         (S, Cu)    float16 (float32 under float32 storage); layout
                                           keyframes ``"union"`` only: the norm of each
                                           cell of ``heading/union`` before it was
                                           normalised, in proportion (each segment's
                                           largest 1), ``Cu = C * grid rows``; cell times
                                           norm are the keyframe view's cells, from which
                                           path p's keyframe is its window's cells pooled
                                           and L2-normalised
``path{p}/frame_coefficients``  (N, k)     float16 (float32 under float32 storage), when
                                           the layout says so: each taught frame's
                                           coefficients along its segment's directions
``path{p}/frame_contrast``      (N,)       float16 (float32 under float32 storage), when
                                           the layout says so: the keyframe search's max -
                                           min similarity on each taught frame
``heading/view_yaw_px``         (N,)       float32, when the layout says so: how far each
                                           taught frame had turned from the first, as the
                                           views measure it (working px, left > 0)
``motion/timestamps``           (N,)       float64 (NaN where unknown)
``motion/forward_speed``        (N,)       float32 (NaN where unknown)
``motion/turn_rate``            (N,)       float32 (NaN where unknown)
==============================  =========  ===============================================

``Dh = n_filters * heading_columns * grid rows`` (960 with the defaults), ``Du`` the same
with ``C`` columns (1440 with the defaults).

``encoding`` is ``"raw"`` (the values themselves) except for the descriptor arrays under
``q8`` or ``q4`` storage (``Q``), whose encoding is ``Q``, with extra raw float32 arrays:

* ``path{p}/keyframes_Q_params``, ``path{p}/means_Q_params`` (and
  ``path{p}/heading_keyframes_Q_params`` or ``heading/union_Q_params``), shape (S, 2): per row
  ``[lo, scale]``; the value is ``lo + scale * code`` (code the uint8: 0..255 under q8, 0..15
  under q4).
* ``path{p}/components_Q_scale``, shape (S, k) (and ``path{p}/means_Q_scale``, shape (S,),
  for the means' residuals): the value is ``scale * code`` (code the int8: -127..127 under q8,
  -7..7 under q4); all-zero rows have scale 0 and stay exactly zero.

Under q4 each code still takes a byte of its ``.npy`` member, which DEFLATE's Huffman coding
shrinks to about the codes' entropy (2 - 3 bits); the member stays a plain ``numpy.load``.

Limits
------
The header's checksum protects the file against damage, not against a crafted file (anyone can
recompute it), so a reader also bounds what a file may declare, and checks it all against
itself before it allocates anything:

* the header member decompresses to at most :data:`MAX_HEADER_BYTES`;
* ``n_frames`` is 1 to :data:`MAX_FRAMES`; each path has 1 to :data:`MAX_SEGMENTS` segments and
  no more than ``n_frames``; ``input_size`` is 1 to :data:`MAX_INPUT_SIDE` each way; each
  ``offset_px`` is the configuration's ``teach.path_offsets`` entry; the configuration is within
  its own limits (:mod:`gisthoming.config`);
* every array's dtype, encoding and shape are those that the segments, ``n_frames`` and the
  configuration give it (the motion arrays have ``n_frames`` entries);
* the arrays hold at most :data:`MAX_ARRAY_BYTES` together, and at most
  :data:`ARRAY_BYTES_PER_FILE_BYTE` times the file's size (or :data:`ARRAY_BYTES_ALLOWANCE`,
  whichever is more), so that a small file cannot decompress into a large one;
* each member is decompressed incrementally, never past the size its header declares; members
  are stored or DEFLATE-compressed, and not encrypted;
* each ``.npy`` member's own header (version 1.0 or 2.0, C order) declares that dtype and shape;
* segment ``i`` of a path covers frames ``start_frames[i]`` to ``start_frames[i] +
  frame_counts[i] - 1``: at least one frame, within ``0 .. n_frames - 1``, before the next
  segment's first frame.

A file outside these limits is refused with a :class:`~gisthoming.errors.RouteFileError` that
names the field; :func:`save_route` refuses to write a route that would be.

Writes are atomic: the file is written to a temporary file next to the destination
(:mod:`gisthoming.jsonio`), synced, and renamed over it, and the folder is synced, so that an
interrupted save leaves either the old file or none; temporary files that killed saves left
behind are removed by the next save of the same file.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import stat
import struct
import time
import zipfile
import zlib
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format
from numpy.typing import NDArray

from gisthoming.config import Config, upgrade_config_dict
from gisthoming.errors import ConfigError, RouteError, RouteFileError
from gisthoming.jsonio import create_temp, place_temp, remove_stale_temps, write_error
from gisthoming.route import PathModel, Route, TaughtMotion

FORMAT_NAME = "gisthoming-route"
FORMAT_VERSION = 5
HEADER_MEMBER = "gisthoming-route.json"
#: Storage choices that quantise the descriptors, and their bits per value.
QUANTISED_BITS = {"q8": 8, "q4": 4}

#: Most taught frames a route may have (about 18 hours at 15 frames per second).
MAX_FRAMES = 1_000_000
#: Most segments of one path.
MAX_SEGMENTS = 100_000
#: Largest width or height of the taught input frames.
MAX_INPUT_SIDE = 65_535
#: Largest decompressed size of the JSON header (bytes).
MAX_HEADER_BYTES = 4 * 2**20
#: Largest total size of a route's arrays, as stored (bytes).
MAX_ARRAY_BYTES = 512 * 2**20
#: The arrays may hold at most this many bytes per byte of the file ...
ARRAY_BYTES_PER_FILE_BYTE = 32
#: ... or this many bytes, whichever is more (a small route's arrays of NaN motion compress
#: far better than that).
ARRAY_BYTES_ALLOWANCE = 32 * 2**20
# Largest header of one .npy member (numpy's own limit of what it parses is 10000 bytes).
_NPY_HEADER_BYTES = 10_000 + 64

_VECTORS = ("keyframes", "means", "components")
_MOTION = {"timestamps": "float64", "forward_speed": "float32", "turn_rate": "float32"}
_HEADER_KEYS: dict[str, type] = {
    "gisthoming_version": str,
    "created": str,
    "config": dict,
    "n_frames": int,
    "input_size": list,
    "metadata": dict,
    "paths": list,
    "storage": str,
    "arrays": dict,
    "header_sha256": str,
}
# Errors that the zipfile / zlib / numpy readers raise on a damaged file.
_READ_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    ValueError,
    KeyError,
    OSError,
    struct.error,
    NotImplementedError,
    RuntimeError,
    TypeError,
)


def _vectors(heading: bool, keyframes: bool = True) -> tuple[str, ...]:
    """The descriptor arrays stored for each path (with or without templates and keyframes)."""
    kept = _VECTORS if keyframes else tuple(v for v in _VECTORS if v != "keyframes")
    return (*kept, "heading_keyframes") if heading else kept


def _descriptor_layout(name: str, storage: str, signed: bool = False
                       ) -> dict[str, tuple[str, str]]:
    """Name -> (dtype, encoding) of one descriptor array and its quantisation parameters.

    Components (and ``signed`` arrays: residuals) take signed codes and one scale per row.
    """
    if storage not in QUANTISED_BITS:
        return {name: (storage, "raw")}
    if signed or name.endswith("components"):
        return {name: ("int8", storage), f"{name}_{storage}_scale": ("float32", "raw")}
    return {name: ("uint8", storage), f"{name}_{storage}_params": ("float32", "raw")}


def _layout(storage: str, n_paths: int, form: _Form) -> dict[str, tuple[str, str]]:
    """Name -> (stored dtype, encoding) of every array of a file, in member order."""
    per_path: dict[str, tuple[str, str]] = {}
    for name in _vectors(form.heading == "per_path", form.keyframes == "per_path"):
        per_path |= _descriptor_layout(name, storage, _residual(name, form))
    per_path |= {
        "eigenvalues": ("float32", "raw"),
        "frame_counts": ("int32", "raw"),
        "start_frames": ("int32", "raw"),
        "contrast": ("float32", "raw"),
    }
    if form.coefficients:
        per_path["frame_coefficients"] = ("float32" if storage == "float32" else "float16", "raw")
    if form.contrast:
        per_path["frame_contrast"] = ("float32" if storage == "float32" else "float16", "raw")
    out = {f"path{p}/{n}": v for p in range(n_paths) for n, v in per_path.items()}
    if form.heading == "union":
        out |= _descriptor_layout("heading/union", storage)
        if form.keyframes == "union":
            out["heading/union_norms"] = (_union_norms_dtype(storage), "raw")
    if form.view_yaw:
        out["heading/view_yaw_px"] = ("float32", "raw")
    return out | {f"motion/{n}": (d, "raw") for n, d in _MOTION.items()}


@dataclass(frozen=True)
class _Form:
    """Which arrays a file holds beyond the per-path segments (from its header's ``layout``).

    ``heading``: ``"none"`` (no heading templates), ``"per_path"`` (one per path and segment)
    or ``"union"`` (one per segment for the union of the paths' windows, ``union_columns``
    columns wide); ``coefficients``: whether each path keeps its frames' coefficients;
    ``view_yaw``: whether the route keeps its frames' rotation as the views measure it;
    ``contrast``: whether each path keeps its frames' keyframe-search contrast;
    ``keyframes``: ``"per_path"`` (stored) or ``"union"`` (pooled from the union heading
    templates, whose cells nest in the keyframes' cells).
    """

    heading: str
    union_columns: int
    coefficients: bool
    view_yaw: bool = False
    contrast: bool = False
    keyframes: str = "per_path"

    def to_dict(self) -> dict[str, Any]:
        return {"heading": self.heading, "union_columns": self.union_columns,
                "frame_coefficients": self.coefficients, "view_yaw": self.view_yaw,
                "frame_contrast": self.contrast, "keyframes": self.keyframes}


def _union(config: Config) -> tuple[int, tuple[int, ...]] | None:
    """The heading grid covering every path's window: (columns, each path's first column).

    None where the paths' windows do not lie on one grid of heading columns.
    """
    t, width = config.teach, config.image.width
    w, c = t.window[0], t.heading_columns
    if c == 0 or t.n_paths < 2 or w % c:
        return None
    cell = w // c
    lefts = [(width - w) // 2 + off for off in t.path_offsets]
    first = min(lefts)
    if any((left - first) % cell for left in lefts):
        return None
    return (max(lefts) + w - first) // cell, tuple((left - first) // cell for left in lefts)


def _form_of(route: Route) -> _Form:
    """The form :func:`save_route` writes ``route`` in."""
    t = route.config.teach
    coefficients = all(p.frame_coefficients is not None
                       and p.frame_coefficients.shape[0] == route.n_frames for p in route.paths)
    view_yaw = route.view_yaw_px is not None
    contrast = all(p.frame_contrast is not None and p.frame_contrast.shape[0] == route.n_frames
                   for p in route.paths)
    if t.heading_columns == 0:
        return _Form("none", 0, coefficients, view_yaw, contrast)
    union = _union(route.config)
    shared = all(np.array_equal(p.start_frames, route.paths[0].start_frames)
                 for p in route.paths)
    if union is None or not shared:
        return _Form("per_path", 0, coefficients, view_yaw, contrast)
    pooled = "union" if _pooling(route.config) else "per_path"
    return _Form("union", union[0], coefficients, view_yaw, contrast, pooled)


def _pooling(config: Config) -> int:
    """Heading columns per keyframe cell where the cells nest (0 where they do not)."""
    t, cols = config.teach, config.gist.grid[0]
    c = t.heading_columns
    if c == 0 or c % cols or t.window[0] % c:
        return 0
    return c // cols


def _union_templates(route: Route, columns: int, firsts: tuple[int, ...]
                     ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The paths' heading templates on one grid: (S, F * columns * R) and each cell's norm.

    The paths' templates are cells of one view (the segments' shared keyframe frame), each
    template scaled by its own norm; each path's template is scaled to agree with those
    placed before it where they overlap (least squares, exact up to rounding), so that the
    union holds the view's cells in proportion. Returned are each cell's vector of F filter
    energies L2-normalised (what the normalised heading search compares, every cell to the
    same precision, whatever its energy) and the cells' norms, shape (S, columns * R), in
    proportion within each segment (the largest 1), from which any window's cells can be
    rebuilt.
    """
    g, c = route.config.gist, route.config.teach.heading_columns
    f, rows = g.n_filters, g.grid[1]
    s = route.paths[0].n_segments
    out = np.zeros((s, f, columns, rows), np.float64)
    placed = np.zeros(columns, bool)
    for p in np.argsort(firsts, kind="stable"):
        template = route.paths[p].heading_keyframes
        assert template is not None
        t = template.reshape(s, f, c, rows).astype(np.float64)
        cols = np.arange(firsts[p], firsts[p] + c)
        seen = placed[cols]
        scale = np.ones(s)
        if seen.any():
            a, b = out[:, :, cols[seen]], t[:, :, seen]
            num, den = np.einsum("sfkr,sfkr->s", a, b), np.einsum("sfkr,sfkr->s", b, b)
            good = (num > 0) & (den > 0)
            scale[good] = num[good] / den[good]
        out[:, :, cols[~seen]] = t[:, :, ~seen] * scale[:, None, None, None]
        placed[cols] = True
    norm = np.sqrt(np.einsum("sfcr,sfcr->scr", out, out))  # (S, C, R)
    cells = np.where(norm[:, None] > 0, out / np.where(norm > 0, norm, 1.0)[:, None], 0.0)
    top = norm.reshape(s, -1).max(axis=1)[:, None, None]
    norms = np.where(top > 0, norm / np.where(top > 0, top, 1.0), 0.0)
    return cells.reshape(s, -1).astype(np.float32), norms.reshape(s, -1).astype(np.float32)


def _path_templates(union: NDArray[np.float32], config: Config, first: int
                    ) -> NDArray[np.float32]:
    """One path's heading templates cut from the union grid, L2-normalised, shape (S, Dh)."""
    g, c = config.gist, config.teach.heading_columns
    f, rows = g.n_filters, g.grid[1]
    s = union.shape[0]
    cut = union.reshape(s, f, -1, rows)[:, :, first : first + c, :].reshape(s, -1)
    norm = np.linalg.norm(cut, axis=1, keepdims=True)
    return np.where(norm > 0, cut / np.where(norm > 0, norm, 1.0), 0.0).astype(np.float32)


def _union_norms_dtype(storage: str) -> str:
    """How ``heading/union_norms`` is stored."""
    return "float32" if storage == "float32" else "float16"


def _raw_union(union: NDArray[np.float32], norms: NDArray[Any], config: Config
               ) -> NDArray[np.float32]:
    """The union's cells in proportion: each unit cell (S, F * C * R) times its norm (S, C * R)."""
    s = len(union)
    return np.asarray((union.reshape(s, config.gist.n_filters, -1)
                       * norms.astype(np.float32)[:, None, :]).reshape(s, -1), np.float32)


def _pooled_keyframes(templates: NDArray[np.float32], config: Config) -> NDArray[np.float32]:
    """Keyframe descriptors pooled from heading templates whose cells nest in theirs.

    ``templates`` (S, F * C * R), C = ``teach.heading_columns``, a multiple of the gist grid's
    columns G; each keyframe cell is the mean of its C / G template cells (equal widths, as
    :meth:`~gisthoming.gistmaps.GistMaps.descriptors` averages the same pixels). Returns
    (S, F * G * R), L2-normalised.
    """
    g, c = config.gist, config.teach.heading_columns
    s, k = templates.shape[0], _pooling(config)
    cells = templates.reshape(s, g.n_filters, c // k, k, g.grid[1]).astype(np.float64)
    out = cells.mean(axis=3).reshape(s, -1)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(norm > 0, out / np.where(norm > 0, norm, 1.0), 0.0).astype(np.float32)


def _sha256(a: NDArray[Any]) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).reshape(-1).view(np.uint8).data).hexdigest()


def _canonical_sha256(header: dict[str, Any]) -> str:
    body = {k: v for k, v in header.items() if k != "header_sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _quantise_unsigned(x: NDArray[Any], bits: int
                       ) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Quantise rows of ``x`` (..., D) to uint8 codes 0 .. 2**bits - 1 and ``[lo, scale]``.

    Returns the codes, shape (..., D), and the parameters, shape (..., 2).
    """
    top = (1 << bits) - 1
    x = x.astype(np.float64)
    lo = x.min(axis=-1).astype(np.float32)
    scale = ((x.max(axis=-1) - lo) / top).astype(np.float32)
    safe = np.where(scale > 0, scale, 1.0)[..., None]
    q = np.clip(np.rint((x - lo[..., None]) / safe), 0, top).astype(np.uint8)
    return q, np.stack([lo, scale], axis=-1)


def _quantise_signed(x: NDArray[Any], bits: int) -> tuple[NDArray[np.int8], NDArray[np.float32]]:
    """Quantise rows of ``x`` (..., D) to int8 codes -(2**(bits-1) - 1) .. 2**(bits-1) - 1.

    Returns the codes, shape (..., D), and one scale per row, shape (...,).
    """
    top = (1 << (bits - 1)) - 1
    x = x.astype(np.float64)
    scale = (np.abs(x).max(axis=-1) / top).astype(np.float32)
    safe = np.where(scale > 0, scale, 1.0)[..., None]
    return np.clip(np.rint(x / safe), -top, top).astype(np.int8), scale


def _residual(name: str, form: _Form) -> bool:
    """Whether array ``name`` is stored as its difference from the pooled keyframes."""
    return form.keyframes == "union" and name.endswith("means")


def _encode_descriptor(out: dict[str, NDArray[Any]], name: str, a: NDArray[Any], storage: str,
                       signed: bool = False) -> None:
    """Put descriptor array ``a`` under ``name`` (and its quantisation parameters) into ``out``."""
    bits = QUANTISED_BITS.get(storage)
    if bits is None:
        with np.errstate(over="ignore"):  # an overflow is refused when the arrays are laid out
            out[name] = np.asarray(a, dtype=storage)  # as stored: what a reader decodes
    elif signed or name.endswith("components"):
        out[name], out[f"{name}_{storage}_scale"] = _quantise_signed(a, bits)
    else:
        out[name], out[f"{name}_{storage}_params"] = _quantise_unsigned(a, bits)


def _encode(route: Route, form: _Form) -> dict[str, tuple[NDArray[Any], str]]:
    """Encode the arrays to store: name -> (array in its stored little-endian dtype, encoding)."""
    storage = route.config.teach.storage
    heading = route.config.teach.heading_columns > 0
    out: dict[str, NDArray[Any]] = {}
    extra = (("frame_coefficients",) if form.coefficients else ()) + (
        ("frame_contrast",) if form.contrast else ())
    for p, path in enumerate(route.paths):
        for name in (*_vectors(heading), "eigenvalues", "contrast", *extra):
            if not np.isfinite(getattr(path, name)).all():
                raise RouteFileError(f"cannot save route: non-finite values in path{p}/{name}")
    pooled: list[NDArray[np.float32]] = []  # each path's keyframes as a reader pools them
    if form.heading == "union":
        union = _union(route.config)
        assert union is not None
        cells, norms = _union_templates(route, *union)
        _encode_descriptor(out, "heading/union", cells, storage)
        if form.keyframes == "union":
            out["heading/union_norms"] = norms.astype(_union_norms_dtype(storage))
            raw = _raw_union(_decode(out, "heading", "union", storage),
                             out["heading/union_norms"], route.config)
            pooled = [_pooled_keyframes(_path_templates(raw, route.config, first), route.config)
                      for first in union[1]]
    for p, path in enumerate(route.paths):
        for name in _vectors(form.heading == "per_path", form.keyframes == "per_path"):
            a = getattr(path, name)
            if _residual(name, form):
                a = a - pooled[p]
            _encode_descriptor(out, f"path{p}/{name}", a, storage, _residual(name, form))
        out |= {
            f"path{p}/{n}": getattr(path, n)
            for n in ("eigenvalues", "frame_counts", "start_frames", "contrast", *extra)
        }
    if form.view_yaw:
        out["heading/view_yaw_px"] = np.asarray(route.view_yaw_px)
    out |= {f"motion/{n}": getattr(route.motion, n) for n in _MOTION}
    layout = _layout(storage, route.n_paths, form)
    stored: dict[str, tuple[NDArray[Any], str]] = {}
    for name, (dtype, encoding) in layout.items():
        a = np.asarray(out[name])
        if dtype == "int32" and a.size and (a.min() < -(2**31) or a.max() >= 2**31):
            raise RouteFileError(f"cannot save route: {name} does not fit in int32")
        with np.errstate(over="ignore"):
            a = np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<"))
        if not name.startswith("motion/") and not np.isfinite(a).all():
            raise RouteFileError(f"cannot save route: {name} overflows {dtype}")
        stored[name] = a, encoding
    return stored



def _shapes(
    config: Config, n_frames: int, segments: list[int], form: _Form
) -> dict[str, tuple[tuple[int, ...], str]]:
    """Name -> (shape, what sets it) of every array of a route of these sizes."""
    d, k = config.gist.size, config.teach.n_components
    dh = config.teach.heading_size(config.gist)
    out: dict[str, tuple[tuple[int, ...], str]] = {}
    for p, s in enumerate(segments):
        why = f"{s} segments in path {p}"
        per_path: dict[str, tuple[int, ...]] = {
            "keyframes": (s, d), "means": (s, d), "components": (s, k, d),
            "heading_keyframes": (s, dh), "eigenvalues": (s, k), "frame_counts": (s,),
            "start_frames": (s,), "contrast": (s,), "frame_coefficients": (n_frames, k),
            "frame_contrast": (n_frames,),
        }  # fmt: skip
        for q in QUANTISED_BITS:
            per_path |= {f"{n}_{q}_params": (s, 2)
                         for n in ("keyframes", "means", "heading_keyframes")}
            per_path[f"components_{q}_scale"] = (s, k)
            per_path[f"means_{q}_scale"] = (s,)  # the means' residuals (pooled keyframes)
        out |= {f"path{p}/{n}": (shape, why) for n, shape in per_path.items()}
    if form.heading == "union" and segments:
        du = config.gist.n_filters * form.union_columns * config.gist.grid[1]
        why = f"{segments[0]} segments, {form.union_columns} union columns"
        out["heading/union"] = ((segments[0], du), why)
        out["heading/union_norms"] = ((segments[0], form.union_columns * config.gist.grid[1]),
                                      why)
        out |= {f"heading/union_{q}_params": ((segments[0], 2), why) for q in QUANTISED_BITS}
    out["heading/view_yaw_px"] = ((n_frames,), f"{n_frames} frames")
    return out | {f"motion/{n}": ((n_frames,), f"{n_frames} frames") for n in _MOTION}


def _check_segments(
    starts: NDArray[np.int64], counts: NDArray[np.int64], n_frames: int, base: str
) -> str | None:
    """What is wrong with the frames of a path's segments (None if nothing)."""
    if (counts < 1).any():
        i = int(np.argmax(counts < 1))
        return f"{base}/frame_counts: segment {i} has {int(counts[i])} frames (at least 1)"
    if starts[0] < 0 or (np.diff(starts) < 1).any():
        return f"{base}/start_frames must be >= 0 and increasing"
    if starts[-1] >= n_frames:
        return (
            f"{base}/start_frames: segment {len(starts) - 1} starts at frame {int(starts[-1])}, "
            f"past the route's last frame (n_frames {n_frames})"
        )
    ends = np.append(starts[1:], n_frames)
    if (starts + counts > ends).any():
        i = int(np.argmax(starts + counts > ends))
        past = "the route's end" if i == len(starts) - 1 else "the next segment"
        return (
            f"{base}/frame_counts: segment {i} ({int(counts[i])} frames from frame "
            f"{int(starts[i])}) runs past {past} (n_frames {n_frames})"
        )
    return None


def _nbytes(shape: tuple[int, ...], dtype: str) -> int:
    return math.prod(shape) * np.dtype(dtype).itemsize


def _array_budget(file_bytes: int) -> int:
    """The most bytes of arrays that a route file of ``file_bytes`` bytes may hold."""
    return min(MAX_ARRAY_BYTES, max(ARRAY_BYTES_ALLOWANCE, ARRAY_BYTES_PER_FILE_BYTE * file_bytes))


def _check_route(route: Route) -> None:
    """Refuse to save a route that :func:`load_route` would refuse (its sizes and frames)."""
    n = int(route.n_frames)
    if not 1 <= n <= MAX_FRAMES:
        raise RouteFileError(f"cannot save route: n_frames {n} is not in 1..{MAX_FRAMES}")
    if len(route.input_size) != 2 or not all(
        1 <= int(v) <= MAX_INPUT_SIDE for v in route.input_size
    ):
        raise RouteFileError(
            f"cannot save route: input_size {tuple(route.input_size)} is not in "
            f"1..{MAX_INPUT_SIDE} each way"
        )
    for name in _MOTION:
        if getattr(route.motion, name).shape != (n,):
            raise RouteFileError(
                f"cannot save route: motion/{name} has {getattr(route.motion, name).size} "
                f"entries, not one per frame ({n})"
            )
    for p, (path, offset) in enumerate(zip(route.paths, route.config.teach.path_offsets,
                                           strict=True)):  # fmt: skip
        if int(path.offset_px) != offset:
            raise RouteFileError(
                f"cannot save route: path {p} has offset {path.offset_px} px, its "
                f"configuration {offset} px"
            )
        if path.n_segments > min(MAX_SEGMENTS, n):
            raise RouteFileError(
                f"cannot save route: path {p} has {path.n_segments} segments, more than "
                f"{min(MAX_SEGMENTS, n)} (n_frames {n})"
            )
        problem = _check_segments(np.asarray(path.start_frames, np.int64),
                                  np.asarray(path.frame_counts, np.int64), n, f"path{p}")
        if problem is not None:
            raise RouteFileError(f"cannot save route: {problem}")


def save_route(route: Route, path: str | os.PathLike[str]) -> int:
    """Write ``route`` to ``path`` atomically (see the module docstring for the format).

    Parameters
    ----------
    route : Route
        The route; descriptors are stored as ``route.config.teach.storage``.
    path : str or path-like
        Destination file; it is replaced only once the new file is complete and synced.

    Returns
    -------
    int
        Number of bytes written.

    Raises
    ------
    RouteFileError
        If the file cannot be written, or the route holds values the format cannot store, or
        is larger than the format's limits.
    """
    dest = Path(path)
    start = time.time()
    _check_route(route)
    form = _form_of(route)
    arrays = _encode(route, form)
    content = sum(a.nbytes for a, _ in arrays.values())
    if content > MAX_ARRAY_BYTES:
        raise RouteFileError(
            f"cannot save route: its arrays take {content} bytes, more than a route file holds "
            f"({MAX_ARRAY_BYTES})"
        )
    now = datetime.now(UTC)
    try:
        version = importlib_metadata.version("gisthoming")
    except importlib_metadata.PackageNotFoundError:
        version = "unknown"
    header: dict[str, Any] = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "gisthoming_version": version,
        "created": now.strftime("%Y-%m-%dT%H:%M:%SZ"),
        "config": route.config.to_dict(),
        "n_frames": int(route.n_frames),
        "input_size": [int(v) for v in route.input_size],
        "metadata": route.metadata,
        "storage": route.config.teach.storage,
        "paths": [{"offset_px": int(p.offset_px), "n_segments": p.n_segments} for p in route.paths],
        "layout": form.to_dict(),
        "arrays": {
            n: {
                "dtype": a.dtype.name,
                "shape": list(a.shape),
                "encoding": enc,
                "sha256": _sha256(a),
            }
            for n, (a, enc) in arrays.items()
        },
    }
    try:  # normalise through JSON first (tuples, keys) so that a reader hashes the same text
        header = json.loads(json.dumps(header, allow_nan=False))
        header["header_sha256"] = _canonical_sha256(header)
        header_bytes = json.dumps(header, indent=1, sort_keys=True).encode()
    except (TypeError, ValueError, RecursionError) as exc:
        raise RouteFileError(
            f"cannot save route to {dest}: metadata or configuration is not JSON ({exc})"
        ) from exc
    if len(header_bytes) > MAX_HEADER_BYTES:
        raise RouteFileError(
            f"cannot save route to {dest}: its header takes {len(header_bytes)} bytes, more "
            f"than a route file holds ({MAX_HEADER_BYTES}; is the metadata that large?)"
        )

    def member(zf: zipfile.ZipFile, name: str, data: bytes) -> None:
        info = zipfile.ZipInfo(name, date_time=now.timetuple()[:6])
        info.compress_type, info.external_attr = zipfile.ZIP_DEFLATED, 0o644 << 16
        zf.writestr(info, data)

    try:
        fd, tmp = create_temp(dest)
    except OSError as exc:
        raise RouteFileError(write_error(dest, exc, "route file")) from exc
    try:
        with os.fdopen(fd, "wb") as handle:
            with zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as zf:
                member(zf, HEADER_MEMBER, header_bytes)
                for name, (a, _) in arrays.items():
                    buf = io.BytesIO()
                    npy_format.write_array(buf, a, allow_pickle=False)
                    member(zf, name + ".npy", buf.getvalue())
            handle.flush()
            os.fsync(handle.fileno())
            n_bytes = os.fstat(handle.fileno()).st_size
        if content > _array_budget(n_bytes):
            raise RouteFileError(
                f"cannot save route to {dest}: its arrays compress more than a route file may "
                f"({content} bytes in {n_bytes})"
            )
        place_temp(tmp, dest)
    except OSError as exc:
        raise RouteFileError(write_error(dest, exc, "route file")) from exc
    finally:
        tmp.unlink(missing_ok=True)
    remove_stale_temps(dest, start)
    return n_bytes


def _fail(path: Path, problem: str) -> RouteFileError:
    return RouteFileError(f"{path}: {' '.join(problem.split())}")


def _damaged(path: Path, exc: BaseException) -> RouteFileError:
    return _fail(path, f"truncated or corrupt route file ({str(exc) or type(exc).__name__})")


def _open(path: Path) -> zipfile.ZipFile:
    """Open ``path`` as a ZIP archive, raising :class:`RouteFileError` for what it is instead."""
    magic = b""
    try:
        st = path.stat()
        if stat.S_ISDIR(st.st_mode):
            raise _fail(path, "is a directory, not a route file")
        if not stat.S_ISREG(st.st_mode):
            raise _fail(path, "is not a regular file, not a route file")
        if st.st_size == 0:
            raise _fail(path, "empty file, not a route file")
        with path.open("rb") as f:
            magic = f.read(4)
        return zipfile.ZipFile(path)
    except (FileNotFoundError, NotADirectoryError) as exc:
        raise _fail(path, "no such route file") from exc
    except OSError as exc:
        raise _fail(path, f"cannot read route file: {exc.strerror or exc}") from exc
    except _READ_ERRORS as exc:
        if magic == b"PK\x03\x04":
            raise _damaged(path, exc) from exc
        raise _fail(path, "not a gisthoming route file (not a ZIP archive)") from exc


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int) -> bytes | None:
    """The member's bytes, decompressed incrementally; None if it holds more than ``limit``."""
    if info.file_size > limit:
        return None
    with zf.open(info) as f:
        data = f.read(limit + 1)
    return None if len(data) > limit else data


def _check_members(zf: zipfile.ZipFile, path: Path) -> None:
    """Refuse members that are encrypted or compressed other than with DEFLATE (or stored)."""
    for info in zf.infolist():
        if info.flag_bits & 0x1:
            raise _fail(path, f"corrupt: member {info.filename!r} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise _fail(
                path,
                f"corrupt: member {info.filename!r} uses compression method "
                f"{info.compress_type} (route files use DEFLATE)",
            )


def _header(zf: zipfile.ZipFile, path: Path) -> tuple[dict[str, Any], Config]:
    """Read and check the header member; return it and its configuration."""
    infos = zf.infolist()
    if not infos or infos[0].filename != HEADER_MEMBER:
        raise _fail(path, f"not a gisthoming route file (no leading {HEADER_MEMBER})")
    _check_members(zf, path)
    raw = _read_member(zf, infos[0], MAX_HEADER_BYTES)
    if raw is None:
        raise _fail(path, f"corrupt header: larger than {MAX_HEADER_BYTES} bytes")
    try:
        header = json.loads(raw.decode("utf-8"))
    except RecursionError as exc:
        raise _fail(path, "corrupt header (nested too deeply)") from exc
    except ValueError as exc:  # not UTF-8, not JSON, or an integer of too many digits
        raise _fail(path, f"corrupt header ({exc})") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise _fail(path, "not a gisthoming route file (wrong 'format' in header)")
    version = header.get("format_version")
    if type(version) is int and version > FORMAT_VERSION:
        raise _fail(
            path,
            f"written by a newer gisthoming (format version {version}; this one "
            f"reads {FORMAT_VERSION}): upgrade gisthoming",
        )
    if type(version) is not int or not 1 <= version <= FORMAT_VERSION:
        raise _fail(
            path,
            f"unsupported format version {version!r} (this gisthoming reads 1 to "
            f"{FORMAT_VERSION})",
        )
    for key, kind in _HEADER_KEYS.items():
        if not isinstance(header.get(key), kind) or isinstance(header.get(key), bool):
            raise _fail(path, f"corrupt header: missing or invalid {key!r}")
    try:
        checksum = _canonical_sha256(header)
    except RecursionError as exc:
        raise _fail(path, "corrupt header (nested too deeply)") from exc
    if header["header_sha256"] != checksum:
        raise _fail(path, "corrupt: checksum mismatch in header")
    try:
        data = header["config"]
        if version == 1 and isinstance(data.get("teach"), dict):
            # Version 1 predates heading templates: such a route has none.
            data = {**data, "teach": {"heading_columns": 0, **data["teach"]}}
        if version <= 2 and isinstance(data.get("teach"), dict):
            # Versions 1 and 2 segmented each path on its own, without length bounds.
            data = {**data, "teach": {**OLD_SEGMENTATION, **data["teach"]}}
        # Repeat-time options of earlier versions map onto this version's (or are dropped).
        config = Config.from_dict(upgrade_config_dict(data))
    except (ConfigError, TypeError, ValueError, AttributeError, OverflowError,
            RecursionError) as exc:  # fmt: skip
        raise _fail(path, f"invalid configuration in header ({exc})") from exc
    n_frames, size, paths = header["n_frames"], header["input_size"], header["paths"]
    if not 1 <= n_frames <= MAX_FRAMES:
        raise _fail(path, f"corrupt header: n_frames {n_frames} is not in 1..{MAX_FRAMES}")
    if len(size) != 2 or not all(
        type(v) is int and 1 <= v <= MAX_INPUT_SIDE for v in size
    ):
        raise _fail(
            path, f"corrupt header: input_size must be [width, height] in 1..{MAX_INPUT_SIDE}"
        )
    if header["storage"] != config.teach.storage:
        raise _fail(
            path,
            f"header storage {header['storage']!r} does not match the "
            f"configuration's {config.teach.storage!r}",
        )
    if len(paths) != config.teach.n_paths or not all(
        isinstance(p, dict) and type(p.get("offset_px")) is int
        and type(p.get("n_segments")) is int
        for p in paths
    ):  # fmt: skip
        raise _fail(path, f"corrupt header: 'paths' must list {config.teach.n_paths} paths")
    most = min(MAX_SEGMENTS, n_frames)
    for p, (info, offset) in enumerate(zip(paths, config.teach.path_offsets, strict=True)):
        if info["offset_px"] != offset:
            raise _fail(
                path,
                f"corrupt header: paths[{p}].offset_px {info['offset_px']} is not the "
                f"configuration's teach.path_offsets[{p}] {offset}",
            )
        if not 1 <= info["n_segments"] <= most:
            raise _fail(
                path,
                f"corrupt header: paths[{p}].n_segments {info['n_segments']} is not in "
                f"1..{most} (n_frames {n_frames}, at most {MAX_SEGMENTS})",
            )
    header["layout"] = _read_form(header, config, version, path).to_dict()
    return header, config


#: How routes of format versions 1 and 2 were segmented, in this version's teach options.
OLD_SEGMENTATION: dict[str, Any] = {"shared_segments": False, "segment_m": [0.0, 0.0],
                                    "segment_frames": [0, 0]}


def _read_form(header: dict[str, Any], config: Config, version: int, path: Path) -> _Form:
    """The file's :class:`_Form`, from its ``layout`` (versions 3 to 5).

    Versions 1 and 2 hold per-path heading templates where the configuration has them, and no
    frame coefficients; version 3 holds no view yaw; versions before 5 store every keyframe.
    """
    heading = config.teach.heading_columns > 0
    if version <= 2:
        return _Form("per_path" if heading else "none", 0, False)
    layout = header.get("layout")
    keys = {"heading", "union_columns", "frame_coefficients"} | (
        {"view_yaw", "frame_contrast"} if version >= 4 else set()) | (
        {"keyframes"} if version >= 5 else set())
    if not isinstance(layout, dict) or set(layout) != keys:
        raise _fail(path, "corrupt header: missing or invalid 'layout'")
    form = _Form(layout["heading"], layout["union_columns"], layout["frame_coefficients"],
                 layout.get("view_yaw", False), layout.get("frame_contrast", False),
                 layout.get("keyframes", "per_path"))
    if form.keyframes not in ("per_path", "union") or (
            form.keyframes == "union" and (form.heading != "union" or not _pooling(config))):
        raise _fail(path, f"corrupt header: layout keyframes {form.keyframes!r} does not fit "
                    "the heading layout and configuration")
    if (type(form.coefficients) is not bool or type(form.union_columns) is not int
            or type(form.view_yaw) is not bool or type(form.contrast) is not bool):
        raise _fail(path, "corrupt header: invalid 'layout'")
    allowed = ("per_path", "union") if heading else ("none",)
    if form.heading not in allowed:
        raise _fail(path, f"corrupt header: layout heading {form.heading!r} with "
                    f"teach.heading_columns = {config.teach.heading_columns}")
    union = _union(config)
    if form.heading == "union" and (union is None or form.union_columns != union[0]
                                    or len({p["n_segments"] for p in header["paths"]}) != 1):
        raise _fail(path, "corrupt header: layout heading 'union' does not fit the paths "
                    "and configuration")
    if form.heading != "union" and form.union_columns != 0:
        raise _fail(path, "corrupt header: layout union_columns without a union heading")
    return form


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate only the JSON header of a route file (no arrays are read).

    Raises
    ------
    RouteFileError
        If the file is missing, foreign, corrupt, of an unsupported format version, or
        declares more than the format's limits.
    """
    p = Path(path)
    with _open(p) as zf:
        try:
            return _header(zf, p)[0]
        except RouteFileError:
            raise
        except _READ_ERRORS as exc:
            raise _damaged(p, exc) from exc


def _npy(data: bytes) -> tuple[tuple[int, ...], bool, np.dtype[Any], int]:
    """(shape, fortran_order, dtype, offset of the data) of a ``.npy`` member's bytes."""
    fp = io.BytesIO(data)
    version = npy_format.read_magic(fp)
    if version == (1, 0):
        shape, fortran, dtype = npy_format.read_array_header_1_0(fp)
    elif version == (2, 0):
        shape, fortran, dtype = npy_format.read_array_header_2_0(fp)
    else:
        raise ValueError(f"unsupported .npy format version {version}")
    return tuple(shape), bool(fortran), dtype, fp.tell()


def _arrays(
    zf: zipfile.ZipFile, header: dict[str, Any], config: Config, path: Path
) -> dict[str, NDArray[Any]]:
    """Read every array member, checking it against the header's dtype, shape and sha256.

    Every declared shape is checked against the segments, frames and configuration, and their
    total against the file's size, before any member is decompressed.
    """
    layout_info = header["layout"]
    form = _Form(layout_info["heading"], layout_info["union_columns"],
                 layout_info["frame_coefficients"], layout_info["view_yaw"],
                 layout_info["frame_contrast"], layout_info["keyframes"])
    layout = _layout(header["storage"], len(header["paths"]), form)
    entries: dict[str, Any] = header["arrays"]
    if set(entries) != set(layout):
        extra = sorted(set(entries) ^ set(layout))
        raise _fail(path, f"corrupt header: array list does not match the format ({extra[0]})")
    shapes = _shapes(config, header["n_frames"], [p["n_segments"] for p in header["paths"]],
                     form)
    for name, (dtype, encoding) in layout.items():
        entry = entries[name]
        shape, why = shapes[name]
        expected = {"dtype": dtype, "encoding": encoding, "shape": list(shape)}
        if not isinstance(entry, dict) or any(entry.get(k) != v for k, v in expected.items()):
            raise _fail(
                path,
                f"corrupt header: array {name} ({_brief(entry)}) does not match the route: "
                f"expected {dtype}, shape {list(shape)}, encoding {encoding!r} ({why})",
            )
    total = sum(_nbytes(shapes[n][0], d) for n, (d, _) in layout.items())
    file_bytes = path.stat().st_size
    if total > MAX_ARRAY_BYTES:
        raise _fail(
            path, f"corrupt header: declares {total} bytes of arrays, more than a route file "
            f"holds ({MAX_ARRAY_BYTES})"
        )  # fmt: skip
    if total > _array_budget(file_bytes):
        raise _fail(
            path,
            f"corrupt header: declares {total} bytes of arrays in a file of {file_bytes} bytes "
            f"(more than {ARRAY_BYTES_PER_FILE_BYTE} times its size: a compression bomb?)",
        )
    if sorted(zf.namelist()) != sorted([HEADER_MEMBER, *(n + ".npy" for n in layout)]):
        raise _fail(path, "corrupt: archive members do not match the header's arrays")
    out: dict[str, NDArray[Any]] = {}
    for name, (dtype, _) in layout.items():
        shape = shapes[name][0]
        want = np.dtype(dtype).newbyteorder("<")
        size = _nbytes(shape, dtype)
        data = _read_member(zf, zf.getinfo(name + ".npy"), size + _NPY_HEADER_BYTES)
        if data is None:
            raise _fail(path, f"corrupt: member {name}.npy is larger than its array")
        try:
            got_shape, fortran, got_dtype, offset = _npy(data)
        except Exception as exc:  # numpy parses the header text with ast and tokenize
            raise _fail(path, f"corrupt: array {name} has no valid .npy header "
                        f"({str(exc)[:200] or type(exc).__name__})") from exc
        if got_dtype != want or got_shape != shape or fortran:
            raise _fail(
                path,
                f"corrupt: array {name} ({got_dtype.str}, shape {str(list(got_shape))[:80]}"
                f"{', Fortran order' if fortran else ''}) does not match the header "
                f"({want.str}, shape {list(shape)})",
            )
        if len(data) - offset != size:
            raise _fail(path, f"corrupt: array {name} has {len(data) - offset} bytes of data, "
                        f"expected {size}")  # fmt: skip
        view = memoryview(data)[offset:]
        if entries[name].get("sha256") != hashlib.sha256(view).hexdigest():
            raise _fail(path, f"corrupt: checksum mismatch in {name}")
        out[name] = np.frombuffer(view, dtype=want).reshape(shape)
    return out


def _brief(entry: Any) -> str:
    if not isinstance(entry, dict):
        return f"entry {entry!r}"[:200]
    return ", ".join(f"{k} {entry.get(k)!r}"[:80] for k in ("dtype", "shape", "encoding"))


def _decode(arrays: dict[str, NDArray[Any]], base: str, name: str, storage: str,
            signed: bool = False) -> Any:
    """Descriptor array ``base/name`` as float32, undoing the q8 or q4 quantisation.

    Returns an array of shape (S, D) for keyframes and means, (S, Dh) for heading templates,
    (S, k, D) for components.
    """
    a = arrays[f"{base}/{name}"].astype(np.float32)
    if storage not in QUANTISED_BITS:
        return a
    if signed or name.endswith("components"):
        a *= arrays[f"{base}/{name}_{storage}_scale"][..., None]
        return a
    params = arrays[f"{base}/{name}_{storage}_params"]
    a *= params[..., 1:]
    a += params[..., :1]
    return a


def _route(
    header: dict[str, Any], config: Config, arrays: dict[str, NDArray[Any]], path: Path
) -> Route:
    """Build the :class:`Route` from checked arrays."""
    n_frames = header["n_frames"]
    layout = header["layout"]
    union = (_decode(arrays, "heading", "union", header["storage"])
             if layout["heading"] == "union" else None)
    raw_union = None
    if union is not None and layout["keyframes"] == "union":  # the cells in proportion
        norms = arrays["heading/union_norms"].astype(np.float32)
        if not (np.isfinite(norms).all() and (norms >= 0).all()):
            raise _fail(path, "corrupt: heading/union_norms must be finite and >= 0")
        raw_union = _raw_union(union, norms, config)
    firsts = _union(config)
    try:
        paths = []
        for p, info in enumerate(header["paths"]):
            base, storage = f"path{p}", header["storage"]
            counts = arrays[f"{base}/frame_counts"].astype(np.int64)
            starts = arrays[f"{base}/start_frames"].astype(np.int64)
            problem = _check_segments(starts, counts, n_frames, base)
            if problem is not None:
                raise _fail(path, f"corrupt: {problem}")
            if union is not None and not np.array_equal(starts, arrays["path0/start_frames"]):
                raise _fail(path, f"corrupt: {base}/start_frames differ from path0's in a "
                            "route with one heading template per segment")
            pooled = layout["keyframes"] == "union"
            vectors = _vectors(layout["heading"] == "per_path", not pooled)
            fields = {n: _decode(arrays, base, n, storage, pooled and n == "means")
                      for n in vectors}
            if union is not None and firsts is not None:
                # The path's own template (its cells in proportion where the norms are
                # stored, so that a route saved again keeps them), and its keyframe pooled.
                cut = _path_templates(union if raw_union is None else raw_union, config,
                                      firsts[1][p])
                fields["heading_keyframes"] = cut
                if raw_union is not None:  # the means are stored as their residuals
                    fields["keyframes"] = _pooled_keyframes(cut, config)
                    fields["means"] = fields["means"] + fields["keyframes"]
            fields |= {
                n: arrays[f"{base}/{n}"].astype(np.float32) for n in ("eigenvalues", "contrast")
            }
            for name in ("frame_coefficients", "frame_contrast"):
                if layout[name]:
                    fields[name] = arrays[f"{base}/{name}"].astype(np.float32)
            for n, a in fields.items():
                if not np.isfinite(a).all():
                    raise _fail(path, f"corrupt: non-finite values in {base}/{n}")
            paths.append(PathModel(offset_px=info["offset_px"], frame_counts=counts,
                                   start_frames=starts, **fields))
        motion = TaughtMotion(**{n: arrays[f"motion/{n}"].astype(np.float64) for n in _MOTION})
        view_yaw = (arrays["heading/view_yaw_px"].astype(np.float32) if layout["view_yaw"]
                    else None)
        if view_yaw is not None and not np.isfinite(view_yaw).all():
            raise _fail(path, "corrupt: non-finite values in heading/view_yaw_px")
        return Route(
            config=config,
            paths=tuple(paths),
            n_frames=n_frames,
            input_size=tuple(header["input_size"]),
            motion=motion,
            metadata=header["metadata"],
            view_yaw_px=view_yaw,
        )
    except RouteFileError:
        raise
    except (RouteError, ValueError) as exc:
        raise _fail(path, f"invalid route ({exc})") from exc


def load_route(path: str | os.PathLike[str]) -> Route:
    """Load a route written by :func:`save_route`.

    Returns
    -------
    Route
        Descriptor, eigenvalue and contrast arrays as float32 (dequantised for ``q8`` and ``q4``),
        frame counts and start frames as int64, motion as float64. Descriptors stored as
        float16, q8 or q4 are returned as decoded, not re-normalised.

    Raises
    ------
    RouteFileError
        On any problem (missing, foreign, truncated, corrupt, unsupported version, invalid
        content, more than the format's limits), with a one-line message naming the file and
        the problem.
    """
    p = Path(path)
    with _open(p) as zf:
        try:
            header, config = _header(zf, p)
            return _route(header, config, _arrays(zf, header, config, p), p)
        except RouteFileError:
            raise
        except _READ_ERRORS as exc:
            raise _damaged(p, exc) from exc


def route_size_report(route: Route, n_bytes: int) -> dict[str, Any]:
    """Storage cost of ``route`` saved in ``n_bytes`` bytes.

    Returns
    -------
    dict
        ``paths`` (int), ``segments`` (list of int, per path), ``bytes`` (int),
        ``bytes_per_segment`` (``n_bytes`` / mean segments per path: the cost of one route
        segment across all paths), ``bytes_per_path_segment`` (``n_bytes`` / total segments),
        ``storage`` (the descriptor storage dtype name).
    """
    segments = [int(s) for s in route.segments]
    total = sum(segments)
    return {
        "paths": route.n_paths,
        "segments": segments,
        "bytes": int(n_bytes),
        "bytes_per_segment": n_bytes / (total / len(segments)),
        "bytes_per_path_segment": n_bytes / total,
        "storage": route.config.teach.storage,
    }
