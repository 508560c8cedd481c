"""Reading and writing route files (``.route``): a ZIP of one JSON header and NumPy arrays.

File format, version 2
----------------------
A route file is a ZIP archive (members compressed with DEFLATE) that any ZIP tool can open.
Its **first** member is ``gisthoming-route.json``, a UTF-8 JSON object with the keys:

``format``             the string ``"gisthoming-route"``.
``format_version``     the integer ``2`` (version 1 files, written before heading templates,
                       are read as routes with ``teach.heading_columns = 0``).
``gisthoming_version`` the version of gisthoming that wrote the file (or ``"unknown"``).
``created``            ISO-8601 UTC time of writing, e.g. ``"2024-05-01T12:00:00Z"``.
``config``             the full configuration (``Config.to_dict()``; tuples are JSON lists).
``n_frames``           number of taught frames (int); ``input_size``: ``[width, height]``.
``metadata``           free-form JSON object (tuples come back as lists).
``paths``              one ``{"offset_px": int, "n_segments": S}`` per path, in path order.
``storage``            ``"float32"``, ``"float16"`` or ``"q8"`` (``config.teach.storage``).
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
``path{p}/keyframes``           (S, D)     storage dtype (``uint8`` for q8)
``path{p}/means``               (S, D)     storage dtype (``uint8`` for q8)
``path{p}/components``          (S, k, D)  storage dtype (``int8`` for q8)
``path{p}/eigenvalues``         (S, k)     float32
``path{p}/frame_counts``        (S,)       int32
``path{p}/start_frames``        (S,)       int32
``path{p}/contrast``            (S,)       float32
``path{p}/heading_keyframes``   (S, Dh)    storage dtype (``uint8`` for q8); only when
                                           ``config.teach.heading_columns`` > 0
``motion/timestamps``           (N,)       float64 (NaN where unknown)
``motion/forward_speed``        (N,)       float32 (NaN where unknown)
``motion/turn_rate``            (N,)       float32 (NaN where unknown)
==============================  =========  ===============================================

``Dh = n_filters * heading_columns * grid rows`` (1600 with the defaults).

``encoding`` is ``"raw"`` (the values themselves) except for the descriptor arrays under
``q8`` storage, which are ``"q8"``, with extra raw float32 arrays:

* ``path{p}/keyframes_q8_params``, ``path{p}/means_q8_params`` (and
  ``path{p}/heading_keyframes_q8_params``), shape (S, 2): per row
  ``[lo, scale]``; the value is ``lo + scale * code`` (code the uint8, 0..255).
* ``path{p}/components_q8_scale``, shape (S, k): the value is ``scale * code`` (code the int8,
  -127..127); all-zero rows have scale 0 and stay exactly zero.

Writes are atomic: the file is written to a temporary file next to the destination, synced,
and renamed over it, so an interrupted save leaves either the old file or none.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import stat
import struct
import tempfile
import zipfile
import zlib
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format
from numpy.typing import NDArray

from gisthoming.config import Config, upgrade_config_dict
from gisthoming.errors import ConfigError, RouteError, RouteFileError
from gisthoming.route import PathModel, Route, TaughtMotion

FORMAT_NAME = "gisthoming-route"
FORMAT_VERSION = 2
HEADER_MEMBER = "gisthoming-route.json"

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


def _vectors(heading: bool) -> tuple[str, ...]:
    """The descriptor arrays of each path (with or without heading templates)."""
    return (*_VECTORS, "heading_keyframes") if heading else _VECTORS


def _layout(storage: str, n_paths: int, heading: bool) -> dict[str, tuple[str, str]]:
    """Name -> (stored dtype, encoding) of every array of a file, in member order."""
    per_path: dict[str, tuple[str, str]] = {}
    for name in _vectors(heading):
        if storage != "q8":
            per_path[name] = (storage, "raw")
        elif name == "components":
            per_path |= {name: ("int8", "q8"), f"{name}_q8_scale": ("float32", "raw")}
        else:
            per_path |= {name: ("uint8", "q8"), f"{name}_q8_params": ("float32", "raw")}
    per_path |= {
        "eigenvalues": ("float32", "raw"),
        "frame_counts": ("int32", "raw"),
        "start_frames": ("int32", "raw"),
        "contrast": ("float32", "raw"),
    }
    out = {f"path{p}/{n}": v for p in range(n_paths) for n, v in per_path.items()}
    return out | {f"motion/{n}": (d, "raw") for n, d in _MOTION.items()}


def _sha256(a: NDArray[Any]) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _canonical_sha256(header: dict[str, Any]) -> str:
    body = {k: v for k, v in header.items() if k != "header_sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _q8_unsigned(x: NDArray[Any]) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Quantise rows of ``x`` (..., D) to uint8 codes (..., D) and ``[lo, scale]`` (..., 2)."""
    x = x.astype(np.float64)
    lo = x.min(axis=-1).astype(np.float32)
    scale = ((x.max(axis=-1) - lo) / 255.0).astype(np.float32)
    safe = np.where(scale > 0, scale, 1.0)[..., None]
    q = np.clip(np.rint((x - lo[..., None]) / safe), 0, 255).astype(np.uint8)
    return q, np.stack([lo, scale], axis=-1)


def _q8_signed(x: NDArray[Any]) -> tuple[NDArray[np.int8], NDArray[np.float32]]:
    """Quantise rows of ``x`` (..., D) to int8 codes (..., D) and a scale (...,)."""
    x = x.astype(np.float64)
    scale = (np.abs(x).max(axis=-1) / 127.0).astype(np.float32)
    safe = np.where(scale > 0, scale, 1.0)[..., None]
    return np.clip(np.rint(x / safe), -127, 127).astype(np.int8), scale


def _encode(route: Route) -> dict[str, tuple[NDArray[Any], str]]:
    """Encode the arrays to store: name -> (array in its stored little-endian dtype, encoding)."""
    storage = route.config.teach.storage
    heading = route.config.teach.heading_columns > 0
    out: dict[str, NDArray[Any]] = {}
    for p, path in enumerate(route.paths):
        for name in (*_vectors(heading), "eigenvalues", "contrast"):
            if not np.isfinite(getattr(path, name)).all():
                raise RouteFileError(f"cannot save route: non-finite values in path{p}/{name}")
        for name in _vectors(heading):
            a = getattr(path, name)
            if storage != "q8":
                out[f"path{p}/{name}"] = a
            elif name == "components":
                out[f"path{p}/{name}"], out[f"path{p}/{name}_q8_scale"] = _q8_signed(a)
            else:
                out[f"path{p}/{name}"], out[f"path{p}/{name}_q8_params"] = _q8_unsigned(a)
        out |= {
            f"path{p}/{n}": getattr(path, n)
            for n in ("eigenvalues", "frame_counts", "start_frames", "contrast")
        }
    out |= {f"motion/{n}": getattr(route.motion, n) for n in _MOTION}
    layout = _layout(storage, route.n_paths, heading)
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
        If the file cannot be written, or the route holds values the format cannot store.
    """
    dest = Path(path)
    arrays = _encode(route)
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
    except (TypeError, ValueError) as exc:
        raise RouteFileError(
            f"cannot save route to {dest}: metadata or configuration is not JSON ({exc})"
        ) from exc

    def member(zf: zipfile.ZipFile, name: str, data: bytes) -> None:
        info = zipfile.ZipInfo(name, date_time=now.timetuple()[:6])
        info.compress_type, info.external_attr = zipfile.ZIP_DEFLATED, 0o644 << 16
        zf.writestr(info, data)

    tmp_name: str | None = None
    try:
        with tempfile.NamedTemporaryFile(
            dir=dest.parent, prefix="." + dest.name + ".", suffix=".tmp", delete=False
        ) as tmp:
            tmp_name = tmp.name
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
                member(zf, HEADER_MEMBER, header_bytes)
                for name, (a, _) in arrays.items():
                    buf = io.BytesIO()
                    npy_format.write_array(buf, a, allow_pickle=False)
                    member(zf, name + ".npy", buf.getvalue())
            tmp.flush()
            os.fsync(tmp.fileno())
            n_bytes = os.fstat(tmp.fileno()).st_size
        Path(tmp_name).chmod(stat.S_IMODE(dest.stat().st_mode) if dest.is_file() else 0o644)
        Path(tmp_name).replace(dest)
        tmp_name = None
    except BaseException as exc:
        if tmp_name is not None:
            with contextlib.suppress(OSError):
                Path(tmp_name).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise RouteFileError(f"cannot write route file {dest}: {exc}") from exc
        raise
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
        if st.st_size == 0:
            raise _fail(path, "empty file, not a route file")
        with path.open("rb") as f:
            magic = f.read(4)
        return zipfile.ZipFile(path)
    except (FileNotFoundError, NotADirectoryError) as exc:
        raise _fail(path, "no such route file") from exc
    except OSError as exc:
        raise _fail(path, f"cannot read route file: {exc}") from exc
    except _READ_ERRORS as exc:
        if magic == b"PK\x03\x04":
            raise _damaged(path, exc) from exc
        raise _fail(path, "not a gisthoming route file (not a ZIP archive)") from exc


def _header(zf: zipfile.ZipFile, path: Path) -> tuple[dict[str, Any], Config]:
    """Read and check the header member; return it and its configuration."""
    names = zf.namelist()
    if not names or names[0] != HEADER_MEMBER:
        raise _fail(path, f"not a gisthoming route file (no leading {HEADER_MEMBER})")
    try:
        header = json.loads(zf.read(HEADER_MEMBER).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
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
    if header["header_sha256"] != _canonical_sha256(header):
        raise _fail(path, "corrupt: checksum mismatch in header")
    try:
        data = header["config"]
        if version == 1 and isinstance(data.get("teach"), dict):
            # Version 1 predates heading templates: such a route has none.
            data = {**data, "teach": {"heading_columns": 0, **data["teach"]}}
        # Repeat-time options of earlier versions map onto this version's (or are dropped).
        config = Config.from_dict(upgrade_config_dict(data))
    except (ConfigError, TypeError, ValueError, AttributeError) as exc:
        raise _fail(path, f"invalid configuration in header ({exc})") from exc
    size, paths = header["input_size"], header["paths"]
    if len(size) != 2 or not all(isinstance(v, int) for v in size) or header["n_frames"] < 0:
        raise _fail(path, "corrupt header: invalid 'input_size' or 'n_frames'")
    if header["storage"] != config.teach.storage:
        raise _fail(
            path,
            f"header storage {header['storage']!r} does not match the "
            f"configuration's {config.teach.storage!r}",
        )
    if len(paths) != config.teach.n_paths or not all(
        isinstance(p, dict)
        and isinstance(p.get("offset_px"), int)
        and isinstance(p.get("n_segments"), int)
        for p in paths
    ):
        raise _fail(path, f"corrupt header: 'paths' must list {config.teach.n_paths} paths")
    return header, config


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate only the JSON header of a route file (no arrays are read).

    Raises
    ------
    RouteFileError
        If the file is missing, foreign, corrupt, or of an unsupported format version.
    """
    p = Path(path)
    with _open(p) as zf:
        try:
            return _header(zf, p)[0]
        except RouteFileError:
            raise
        except _READ_ERRORS as exc:
            raise _damaged(p, exc) from exc


def _arrays(
    zf: zipfile.ZipFile, header: dict[str, Any], config: Config, path: Path
) -> dict[str, NDArray[Any]]:
    """Read every array member, checking it against the header's dtype, shape and sha256."""
    heading = config.teach.heading_columns > 0
    layout = _layout(header["storage"], len(header["paths"]), heading)
    entries: dict[str, Any] = header["arrays"]
    if set(entries) != set(layout):
        extra = sorted(set(entries) ^ set(layout))
        raise _fail(path, f"corrupt header: array list does not match the format ({extra[0]})")
    if sorted(zf.namelist()) != sorted([HEADER_MEMBER, *(n + ".npy" for n in layout)]):
        raise _fail(path, "corrupt: archive members do not match the header's arrays")
    out: dict[str, NDArray[Any]] = {}
    for name, (dtype, encoding) in layout.items():
        entry = entries[name]
        a = npy_format.read_array(io.BytesIO(zf.read(name + ".npy")), allow_pickle=False)
        expected = {"dtype": dtype, "encoding": encoding, "shape": list(a.shape)}
        if not isinstance(entry, dict) or any(entry.get(k) != v for k, v in expected.items()):
            raise _fail(
                path,
                f"corrupt: array {name} ({a.dtype.name}, shape {list(a.shape)}) "
                f"does not match the header ({_brief(entry)})",
            )
        if a.dtype != np.dtype(dtype).newbyteorder("<"):
            raise _fail(path, f"corrupt: array {name} is {a.dtype.str}, expected {dtype}")
        if entry.get("sha256") != _sha256(a):
            raise _fail(path, f"corrupt: checksum mismatch in {name}")
        out[name] = a
    return out


def _brief(entry: Any) -> str:
    if not isinstance(entry, dict):
        return f"entry {entry!r}"
    return ", ".join(f"{k} {entry.get(k)!r}" for k in ("dtype", "shape", "encoding"))


def _decode(arrays: dict[str, NDArray[Any]], base: str, name: str, storage: str) -> Any:
    """Descriptor array ``base/name`` as float32, undoing the q8 quantisation.

    Returns an array of shape (S, D) for keyframes and means, (S, Dh) for heading templates,
    (S, k, D) for components.
    """
    a = arrays[f"{base}/{name}"].astype(np.float32)
    if storage != "q8":
        return a
    if name == "components":
        scale = arrays[f"{base}/{name}_q8_scale"]
        if scale.shape != a.shape[:-1]:
            raise ValueError(f"{base}/{name}_q8_scale has shape {scale.shape}")
        return a * scale[..., None]
    params = arrays[f"{base}/{name}_q8_params"]
    if params.shape != (*a.shape[:-1], 2):
        raise ValueError(f"{base}/{name}_q8_params has shape {params.shape}")
    return params[..., :1] + a * params[..., 1:]


def _route(
    header: dict[str, Any], config: Config, arrays: dict[str, NDArray[Any]], path: Path
) -> Route:
    """Build the :class:`Route` from checked arrays."""
    try:
        paths = []
        for p, info in enumerate(header["paths"]):
            base, storage = f"path{p}", header["storage"]
            vectors = _vectors(config.teach.heading_columns > 0)
            fields = {n: _decode(arrays, base, n, storage) for n in vectors}
            fields |= {
                n: arrays[f"{base}/{n}"].astype(np.float32) for n in ("eigenvalues", "contrast")
            }
            fields |= {
                n: arrays[f"{base}/{n}"].astype(np.int64) for n in ("frame_counts", "start_frames")
            }
            for n, a in fields.items():
                if not np.isfinite(a).all():
                    raise _fail(path, f"corrupt: non-finite values in {base}/{n}")
            if fields["keyframes"].ndim != 2 or len(fields["keyframes"]) != info["n_segments"]:
                raise _fail(
                    path, f"corrupt: {base}/keyframes does not have {info['n_segments']} segments"
                )
            paths.append(PathModel(offset_px=info["offset_px"], **fields))
        motion = TaughtMotion(**{n: arrays[f"motion/{n}"].astype(np.float64) for n in _MOTION})
        return Route(
            config=config,
            paths=tuple(paths),
            n_frames=header["n_frames"],
            input_size=tuple(header["input_size"]),
            motion=motion,
            metadata=header["metadata"],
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
        Descriptor, eigenvalue and contrast arrays as float32 (dequantised for ``q8``),
        frame counts and start frames as int64, motion as float64. Descriptors stored as
        float16 or q8 are returned as decoded, not re-normalised.

    Raises
    ------
    RouteFileError
        On any problem (missing, foreign, truncated, corrupt, unsupported version, invalid
        content), with a one-line message naming the file and the problem.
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
