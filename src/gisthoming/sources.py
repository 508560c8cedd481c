"""Frame sources: one iterator interface for every place frames come from.

A source is anything that satisfies :class:`FrameSource`: it has a ``description``, a
``length`` (``None`` when unknown), yields :class:`Frame` objects when iterated, and is a
context manager whose exit calls ``close()``. The built-in sources are :class:`ImageFolder`,
:class:`VideoFile` and :class:`Camera`; :func:`open_source` picks one from a user's spec string.

Other modules add sources (ROS bags, topics, simulators) by subclassing :class:`BaseSource` and
naming an opener for a URL-like scheme, after which ``open_source("bag:x.bag")`` calls the
opener with ``"x.bag"``. An installed package names its openers as entry points of the group
``gisthoming.sources`` (gisthoming's own: ``bag`` and ``sim``), loaded only when a spec uses
the scheme, so that importing gisthoming imports no ROS or simulator code; a program can also
call :func:`register_source` at run time.

Images are 8-bit: ``(H, W)`` grey or ``(H, W, 3)`` BGR as OpenCV gives them. 16-bit images are
scaled by 1/257, alpha channels are dropped. An image file's size is read from its header before
it is decoded (:func:`read_image`): images of more than :data:`MAX_IMAGE_PIXELS` pixels, and
files that end before their image does, are refused.
"""

from __future__ import annotations

import os
import re
import struct
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol, Self, runtime_checkable

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import FrameError, SourceError

ImageArray = NDArray[np.uint8]

IMAGE_EXTENSIONS: tuple[str, ...] = (
    ".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp"
)  # fmt: skip


@dataclass(frozen=True)
class Frame:
    """One frame from a source.

    Attributes
    ----------
    image : ndarray of uint8, shape (H, W) or (H, W, 3)
        Grey or BGR image.
    index : int
        0-based position of the frame in its source.
    timestamp : float or None
        Seconds (source clock; monotonic for cameras), or None if unknown.
    name : str
        File name for image files, otherwise ``"frame <index>"`` (the default when empty).
    forward_speed : float or None
        Forward speed in m/s when the source records odometry.
    turn_rate : float or None
        Angular velocity in rad/s, positive = left (ROS REP 103), when recorded.
    """

    image: ImageArray
    index: int
    timestamp: float | None = None
    name: str = ""
    forward_speed: float | None = None
    turn_rate: float | None = None

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8:
            raise FrameError(f"frame {self.index}: image must be a uint8 numpy array")
        if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)) or img.size == 0:
            raise FrameError(
                f"frame {self.index}: image shape must be (H, W) or (H, W, 3), got {img.shape}"
            )
        if not self.name:
            object.__setattr__(self, "name", f"frame {self.index}")


@runtime_checkable
class FrameSource(Protocol):
    """What every frame source provides (see :class:`BaseSource` for a base class)."""

    @property
    def description(self) -> str:
        """Human-readable summary, e.g. ``"image folder /x/y (111 images)"``."""
        ...

    @property
    def length(self) -> int | None:
        """Number of frames if known (for progress bars), else None."""
        ...

    def __iter__(self) -> Iterator[Frame]:
        """Yield the frames in order."""
        ...

    def close(self) -> None:
        """Release the underlying resources; safe to call more than once."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...  # fmt: skip


class BaseSource(ABC):
    """Base class for sources: context-manager support and a default :meth:`close`.

    Subclasses set ``description`` and ``length`` and implement ``__iter__``; iterating a
    closed source raises :class:`SourceError` (subclasses call :meth:`_check_open`).
    """

    description: str = ""
    length: int | None = None
    closed: bool = False

    @abstractmethod
    def __iter__(self) -> Iterator[Frame]:
        """Yield the frames in order."""

    def close(self) -> None:
        """Mark the source closed (subclasses also release their resources)."""
        self.closed = True

    def _check_open(self) -> None:
        if self.closed:
            raise SourceError(f"{self.description} is closed")

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__}: {self.description}>"


def natural_key(name: str) -> tuple[Any, ...]:
    """Sort key for natural ordering: digit runs compare as numbers, text case-insensitively.

    ``"img2" < "img10"``; names equal under that rule (``"img2"``, ``"img02"``) fall back to
    plain string order, so the order is total and deterministic.
    """
    parts = re.split(r"(\d+)", name)
    return (*(int(p) if i % 2 else p.casefold() for i, p in enumerate(parts)), name)


def normalise_image(image: NDArray[Any], what: str) -> ImageArray:
    """Convert an image as ``cv2.imread(..., IMREAD_UNCHANGED)`` gives it to 8-bit grey or BGR.

    Parameters
    ----------
    image : ndarray, shape (H, W), (H, W, 1), (H, W, 2), (H, W, 3) or (H, W, 4)
        uint8 or uint16 image (grey, grey+alpha, BGR or BGRA).
    what : str
        Name of the image for error messages.

    Returns
    -------
    ndarray of uint8, shape (H, W) or (H, W, 3)
    """
    if image.dtype == np.uint16:
        image = ((image.astype(np.uint32) + 128) // 257).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise SourceError(f"unsupported pixel type {image.dtype} in {what} (need 8 or 16 bit)")
    if image.ndim == 3 and image.shape[2] in (1, 2):
        image = image[:, :, 0]
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    elif not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise SourceError(f"unsupported image shape {image.shape} in {what}")
    return np.ascontiguousarray(image, dtype=np.uint8)


#: Most pixels (width x height) of an image read from a file: 8K UHD (7680 x 4320) fits.
MAX_IMAGE_PIXELS = 2**25
#: Largest image file read (bytes): an uncompressed 16-bit RGB TIFF of MAX_IMAGE_PIXELS fits.
MAX_IMAGE_FILE_BYTES = 2**28

_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


class ImageHeaderError(ValueError):
    """What is wrong with an image file's bytes (the reason of a :class:`SourceError`)."""


def _u16(data: bytes, at: int, order: str = ">") -> int:
    return int(struct.unpack_from(f"{order}H", data, at)[0])


def _u32(data: bytes, at: int, order: str = ">") -> int:
    return int(struct.unpack_from(f"{order}I", data, at)[0])


def _png_size(data: bytes) -> tuple[int, int]:
    if data[12:16] != b"IHDR":
        raise ImageHeaderError("corrupt or not an image")
    if data.rfind(b"\x00\x00\x00\x00IEND") < 0:
        raise ImageHeaderError("truncated: the PNG file ends before its image does")
    return _u32(data, 16), _u32(data, 20)


def _jpeg_size(data: bytes) -> tuple[int, int]:
    """Width and height from the frame header; the file must end its scans (EOI marker)."""
    pos, size = 2, None
    while True:
        pos = data.index(b"\xff", pos)  # (libjpeg too skips stray bytes before a marker)
        while data[pos] == 0xFF:  # fill bytes
            pos += 1
        marker = data[pos]
        pos += 1
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # no length
            continue
        if marker == 0xD9:
            raise ImageHeaderError("corrupt or not an image")
        length = _u16(data, pos)
        if length < 2:
            raise ImageHeaderError("corrupt or not an image")
        if marker in _JPEG_SOF:
            size = _u16(data, pos + 5), _u16(data, pos + 3)
        if marker == 0xDA:  # start of scan: the entropy-coded data follows
            break
        pos += length
    if size is None or 0 in size:
        raise ImageHeaderError("corrupt or not an image")
    # Inside the scans 0xFF is always followed by 0x00 or a restart marker, so the end of
    # image marker is found only where the image ends.
    if data.find(b"\xff\xd9", pos) < 0:
        raise ImageHeaderError("truncated: the JPEG file ends before its image does")
    return size


def _bmp_size(data: bytes) -> tuple[int, int]:
    header = _u32(data, 14, "<")
    if header == 12:
        w, h, bits, compression = _u16(data, 18, "<"), _u16(data, 20, "<"), _u16(data, 24, "<"), 0
    else:
        w, h = struct.unpack_from("<ii", data, 18)
        bits, compression = _u16(data, 28, "<"), _u32(data, 30, "<")
        h = abs(h)
    rows = ((bits * w + 31) // 32) * 4 * h  # uncompressed rows: their size is known
    if compression in (0, 3) and w > 0 and _u32(data, 10, "<") + rows > len(data):
        raise ImageHeaderError("truncated: the BMP file ends before its image does")
    return int(w), int(h)


def _tiff_size(data: bytes) -> tuple[int, int]:
    """Width and height of the first image (the one OpenCV reads) of a TIFF or BigTIFF file."""
    order = "<" if data[:2] == b"II" else ">"
    big = _u16(data, 2, order) == 43
    if big:
        (at,) = struct.unpack_from(f"{order}Q", data, 8)
        (count,) = struct.unpack_from(f"{order}Q", data, at)
        entry, first = 20, at + 8
    else:
        at = _u32(data, 4, order)
        count, entry, first = _u16(data, at, order), 12, at + 2
    found: dict[int, int] = {}
    for k in range(min(int(count), 4096)):
        e = first + k * entry
        tag, kind = struct.unpack_from(f"{order}HH", data, e)
        if tag in (256, 257):
            value_at = e + (12 if big else 8)
            found[tag] = _u16(data, value_at, order) if kind == 3 else (
                int(struct.unpack_from(f"{order}Q", data, value_at)[0]) if kind == 16
                else _u32(data, value_at, order))  # fmt: skip
    if 256 not in found or 257 not in found:
        raise ImageHeaderError("corrupt or not an image")
    return found[256], found[257]


def _webp_size(data: bytes) -> tuple[int, int]:
    if _u32(data, 4, "<") + 8 > len(data):
        raise ImageHeaderError("truncated: the WebP file ends before its image does")
    chunk = data[12:16]
    if chunk == b"VP8 " and data[23:26] == b"\x9d\x01\x2a":
        return _u16(data, 26, "<") & 0x3FFF, _u16(data, 28, "<") & 0x3FFF
    if chunk == b"VP8L" and data[20] == 0x2F:
        bits = _u32(data, 21, "<")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8X":
        return int.from_bytes(data[24:27], "little") + 1, int.from_bytes(data[27:30], "little") + 1
    raise ImageHeaderError("corrupt or not an image")


def _pnm_size(data: bytes) -> tuple[int, int]:
    """Width and height of a PBM/PGM/PPM (P1-P6), PAM (P7) or PFM (PF, Pf) header."""
    head = data[:4096]
    if head[:2] == b"P7":
        fields = dict(
            line.split(None, 1) for line in head.split(b"\n")[1:] if len(line.split(None, 1)) == 2
        )
        return int(fields[b"WIDTH"]), int(fields[b"HEIGHT"])
    tokens: list[bytes] = []
    for line in head.split(b"\n"):
        tokens += line.split(b"#", 1)[0].split()
        if len(tokens) >= 3:
            return int(tokens[1]), int(tokens[2])
    raise ImageHeaderError("corrupt or not an image")


def image_size(data: bytes) -> tuple[int, int]:
    """(width, height) from an image file's header, without decoding it.

    Raises
    ------
    ImageHeaderError
        If the format is not one gisthoming reads, or the header is corrupt or truncated.
    """
    readers: list[tuple[bytes, Callable[[bytes], tuple[int, int]]]] = [
        (b"\x89PNG\r\n\x1a\n", _png_size), (b"\xff\xd8", _jpeg_size), (b"BM", _bmp_size),
        (b"II*\x00", _tiff_size), (b"MM\x00*", _tiff_size), (b"II+\x00", _tiff_size),
        (b"MM\x00+", _tiff_size),
    ]  # fmt: skip
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        readers.append((data[:4], _webp_size))
    if data[:1] == b"P" and data[1:2] in b"1234567fF" and data[1:2]:
        readers.append((data[:2], _pnm_size))
    for magic, reader in readers:
        if data.startswith(magic):
            try:
                return reader(data)
            except (struct.error, IndexError, ValueError, KeyError) as exc:
                if isinstance(exc, ImageHeaderError):
                    raise
                raise ImageHeaderError("corrupt or not an image") from None
    raise ImageHeaderError("not a PNG, JPEG, BMP, TIFF, WebP or PNM image")


def read_image(path: str | os.PathLike[str]) -> ImageArray:
    """Read an image file as 8-bit grey or BGR (see :func:`normalise_image`).

    The header is read first: an image of more than :data:`MAX_IMAGE_PIXELS` pixels, or a
    file larger than :data:`MAX_IMAGE_FILE_BYTES`, is refused before it is decoded, and so is
    a PNG, JPEG, BMP or WebP file that ends before its image does. PNG, JPEG, BMP, TIFF, WebP
    and PNM (PBM, PGM, PPM, PAM, PFM) files are read, whatever their names' extensions.

    Raises
    ------
    SourceError
        ``cannot read image PATH (REASON)``: missing, unreadable, too large, truncated,
        corrupt, or not an image.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_IMAGE_FILE_BYTES:
                raise SourceError(f"cannot read image {path} (a file of {size} bytes; images of "
                                  f"at most {MAX_IMAGE_FILE_BYTES} bytes are read)")
            data = f.read(MAX_IMAGE_FILE_BYTES + 1)
    except FileNotFoundError:
        raise SourceError(f"cannot read image {path} (file vanished)") from None
    except OSError as exc:
        raise SourceError(f"cannot read image {path} ({exc.strerror or exc})") from None
    try:
        width, height = image_size(data)
    except ImageHeaderError as exc:
        raise SourceError(f"cannot read image {path} ({exc})") from None
    if width < 1 or height < 1:
        raise SourceError(f"cannot read image {path} (corrupt or not an image)")
    if width * height > MAX_IMAGE_PIXELS:
        raise SourceError(
            f"cannot read image {path} ({width}x{height} pixels; images of at most "
            f"{MAX_IMAGE_PIXELS} pixels are read, e.g. 7680x4320)"
        )
    try:
        raw = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        raw = None
    if raw is None or raw.size == 0:
        raise SourceError(f"cannot read image {path} (corrupt or not an image)")
    return normalise_image(raw, str(path))


class ImageFolder(BaseSource):
    """Images in a folder (not recursive), in natural name order (see :func:`natural_key`).

    Files are selected by extension (case-insensitive); hidden files (names starting with
    ``"."``) and other files are ignored. Unreadable, truncated or too large images
    (:func:`read_image`) raise :class:`SourceError` when iteration reaches them. Frames have no
    timestamps.

    Parameters
    ----------
    path : str or PathLike
        The folder.
    extensions : iterable of str
        File extensions to accept, with or without the leading dot.
    """

    def __init__(
        self, path: str | os.PathLike[str], *, extensions: Iterable[str] = IMAGE_EXTENSIONS
    ) -> None:
        folder = Path(path)
        if not folder.exists():
            raise SourceError(f"image folder does not exist: {folder}")
        if not folder.is_dir():
            raise SourceError(f"not a folder: {folder}")
        exts = list(dict.fromkeys("." + e.lower().lstrip(".") for e in extensions))
        if not exts:
            raise SourceError("no image extensions given")
        files = [
            p for p in folder.iterdir()
            if p.suffix.lower() in exts and not p.name.startswith(".") and p.is_file()
        ]  # fmt: skip
        if not files:
            listed = ", ".join(exts[:2]) + (", ..." if len(exts) > 2 else "")
            raise SourceError(f"no images ({listed}) in {folder}")
        self.files: list[Path] = sorted(files, key=lambda p: natural_key(p.name))
        self.length = len(self.files)
        self.description = f"image folder {folder} ({self.length} images)"

    @classmethod
    def from_files(cls, paths: Sequence[str | os.PathLike[str]]) -> ImageFolder:
        """Make a source of the given image files, in the given order (e.g. one image)."""
        files = [Path(p) for p in paths]
        if not files:
            raise SourceError("no image files given")
        for p in files:
            if not p.is_file():
                raise SourceError(f"image file does not exist: {p}")
        self = cls.__new__(cls)
        self.files = files
        self.length = len(files)
        self.description = (
            f"image file {files[0]}" if len(files) == 1 else f"{len(files)} image files"
        )
        return self

    def __iter__(self) -> Iterator[Frame]:
        """Yield one frame per file; raise :class:`SourceError` at an unreadable file."""
        self._check_open()
        for index, path in enumerate(self.files):
            yield Frame(read_image(path), index, name=path.name)


class _CaptureSource(BaseSource):
    """Shared reading loop of :class:`VideoFile` and :class:`Camera`."""

    _cap: Any = None

    def close(self) -> None:
        """Release the capture device or file."""
        if self._cap is not None:
            self._cap.release()
            self._cap = None
        super().close()

    @abstractmethod
    def _timestamp(self, cap: Any, index: int) -> float | None:
        """Timestamp of the frame just read."""

    def _read_frames(self, cap: Any) -> Iterator[Frame]:
        index = 0
        while True:
            ok, raw = cap.read()
            if not ok or raw is None:
                return
            ts = self._timestamp(cap, index)
            yield Frame(normalise_image(raw, f"{self.description}, frame {index}"), index, ts)
            index += 1


class VideoFile(_CaptureSource):
    """Frames of a video file, read with ``cv2.VideoCapture``; may be iterated more than once.

    Timestamps come from the container (``CAP_PROP_POS_MSEC``) or, failing that, ``index / fps``.
    ``length`` is the container's frame count when it states one (may be approximate).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise SourceError(f"video file does not exist: {self.path}")
        if not self.path.is_file():
            raise SourceError(f"not a video file: {self.path}")
        cap = self._open()
        try:
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
            ok, _ = cap.read()
        finally:
            cap.release()
        if not ok:
            raise SourceError(f"video {self.path} contains no frames")
        self.length = count if count > 0 else None
        frames = f"{count} frames" if count > 0 else "unknown length"
        self.description = f"video {self.path} ({frames})"

    def _open(self) -> Any:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"cannot open video {self.path} (unknown format or corrupt)")
        return cap

    def _timestamp(self, cap: Any, index: int) -> float | None:
        msec = float(cap.get(cv2.CAP_PROP_POS_MSEC))
        if msec > 0 or index == 0:
            return msec / 1000.0
        return index / self.fps if self.fps > 0 else None

    def __iter__(self) -> Iterator[Frame]:
        """Yield the frames from the start of the video."""
        self._check_open()
        if self._cap is not None:
            self._cap.release()
        cap = self._cap = self._open()
        try:
            yield from self._read_frames(cap)
        finally:
            cap.release()
            if self._cap is cap:
                self._cap = None


class Camera(_CaptureSource):
    """A live camera (``cv2.VideoCapture(index)``); timestamps from ``time.monotonic()``.

    ``length`` is None. Iteration stops when a read fails (camera unplugged); the camera stays
    open between iterations until :meth:`close`.
    """

    def __init__(self, index: int) -> None:
        self.index = index
        self.description = f"camera {index}"
        cap = cv2.VideoCapture(index)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"cannot open camera {index}")
        self._cap = cap

    def _timestamp(self, cap: Any, index: int) -> float | None:
        return time.monotonic()

    def __iter__(self) -> Iterator[Frame]:
        """Yield frames until a read fails."""
        self._check_open()
        yield from self._read_frames(self._cap)


SourceOpener = Callable[[str], FrameSource]
_OPENERS: dict[str, SourceOpener] = {}
_SCHEME = re.compile(r"[a-z][a-z0-9+.-]+")
#: Entry-point group of the openers that installed packages provide (``scheme = module:func``).
ENTRY_POINT_GROUP = "gisthoming.sources"


def register_source(scheme: str, opener: SourceOpener) -> None:
    """Make ``open_source("SCHEME:REST")`` return ``opener("REST")``.

    Parameters
    ----------
    scheme : str
        At least two characters (so Windows drive letters never match), letters first, then
        letters, digits, ``+ . -``; case-insensitive. Registering a scheme again replaces it.
    opener : callable
        Takes the text after the colon; should raise :class:`SourceError` on bad input.
    """
    if not _SCHEME.fullmatch(scheme.lower()):
        raise ValueError(f"invalid source scheme {scheme!r}")
    _OPENERS[scheme.lower()] = opener


def _open_camera(rest: str) -> FrameSource:
    if not rest.strip().isdigit():
        raise SourceError(f"bad camera index {rest!r} (expected camera:N, N = 0, 1, ...)")
    return Camera(int(rest))


register_source("camera", _open_camera)


def _entry_points() -> dict[str, Any]:
    """The installed openers by scheme (first of each name), not loaded."""
    from importlib.metadata import entry_points

    found: dict[str, Any] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name.lower(), ep)
    return found


def _opener(scheme: str) -> SourceOpener | None:
    """The opener of ``scheme``: registered, or loaded from its entry point (then registered)."""
    scheme = scheme.lower()
    if scheme in _OPENERS:
        return _OPENERS[scheme]
    if not _SCHEME.fullmatch(scheme):
        return None
    ep = _entry_points().get(scheme)
    if ep is None:
        return None
    try:
        opener: SourceOpener = ep.load()
    except ImportError as exc:
        raise SourceError(f"the {scheme}: source cannot be loaded ({ep.value}): {exc}") from exc
    if not callable(opener):
        raise SourceError(f"the {scheme}: source's entry point {ep.value} is not callable")
    _OPENERS[scheme] = opener
    return opener


def source_schemes() -> list[str]:
    """Every scheme :func:`open_source` knows: registered ones and installed entry points."""
    return sorted(set(_OPENERS) | set(_entry_points()))


def open_source(spec: str | os.PathLike[str]) -> FrameSource:
    """Open the source a user named.

    In order: an existing folder -> :class:`ImageFolder`; an existing file with an image
    extension -> a one-image :class:`ImageFolder`; another existing file -> :class:`VideoFile`;
    ``"N"`` -> ``Camera(N)``; ``"SCHEME:REST"`` with a registered scheme (``camera`` built in)
    -> that scheme's opener (registered with :func:`register_source`, or installed as an entry
    point of :data:`ENTRY_POINT_GROUP`). ``~`` is expanded in paths.
    """
    path = Path(spec).expanduser()
    if path.is_dir():
        return ImageFolder(path)
    if path.is_file():
        if path.suffix.lower() in IMAGE_EXTENSIONS:
            return ImageFolder.from_files([path])
        return VideoFile(path)
    text = os.fspath(spec).strip()
    if text.isdigit():
        return Camera(int(text))
    scheme, colon, rest = text.partition(":")
    opener = _opener(scheme) if colon else None
    if opener is not None:
        return opener(rest)
    others = ", ".join(f"{s}:" for s in source_schemes() if s != "camera")
    expected = f"camera:N, or one of: {others}" if others else "or camera:N"
    raise SourceError(
        f"no such file, folder or source: {text!r} "
        f"(expected a folder of images, a video file, {expected})"
    )
