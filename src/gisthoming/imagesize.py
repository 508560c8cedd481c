"""The pixel size of an encoded image from its header, without decoding it.

A few bytes of JPEG, PNG or TIFF can declare an image of billions of pixels, which a decoder
then allocates. Readers of untrusted images (camera messages, bag files, image folders) ask
:func:`read_size` first and refuse what :func:`check_pixels` finds too large, so that memory
stays bounded whatever the input.

Formats read: JPEG (baseline, progressive, lossless: the first SOF marker), PNG (``IHDR``),
BMP, GIF, WebP (lossy, lossless, extended), TIFF (the first image directory; not BigTIFF) and
the PNM family (``P1``-``P6``). Anything else, or a header cut short, gives None.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Any, NamedTuple

from gisthoming.errors import SourceError

MAX_PIXELS = 1 << 25
"""The largest image accepted, in pixels (33.5 million: 8192x4096, 8K UHD fits)."""

FORMATS = ("JPEG", "PNG", "BMP", "GIF", "WebP", "TIFF", "PNM")
"""The formats whose size :func:`read_size` reads."""

_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


class ImageSize(NamedTuple):
    """An encoded image's format and declared size in pixels."""

    format: str
    width: int
    height: int

    @property
    def pixels(self) -> int:
        """``width * height``."""
        return self.width * self.height


def read_size(data: Any) -> ImageSize | None:
    """The format and declared size of an encoded image, from its first bytes.

    Parameters
    ----------
    data : bytes-like
        The encoded image, or a prefix of it (a JPEG's size may come after its metadata).

    Returns
    -------
    ImageSize or None
        None when the format is none of :data:`FORMATS` or the header is cut short.
    """
    buf = memoryview(data).cast("B")
    head = bytes(buf[:32])
    try:
        if head.startswith(b"\x89PNG\r\n\x1a\n"):
            if head[12:16] != b"IHDR":
                return None
            width, height = struct.unpack_from(">II", head, 16)
            return ImageSize("PNG", width, height)
        if head.startswith(b"\xff\xd8"):
            return _jpeg(buf)
        if head.startswith(b"BM"):
            return _bmp(head)
        if head[:6] in (b"GIF87a", b"GIF89a"):
            width, height = struct.unpack_from("<HH", head, 6)
            return ImageSize("GIF", width, height)
        if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
            return _webp(head)
        if head[:4] in (b"II*\x00", b"MM\x00*"):
            return _tiff(buf)
        if len(head) >= 2 and head[0:1] == b"P" and head[1:2] in b"123456":
            return _pnm(bytes(buf[:4096]))
    except (struct.error, IndexError, ValueError):
        return None
    return None


def read_file_size(path: str | os.PathLike[str], max_bytes: int = 1 << 20) -> ImageSize | None:
    """:func:`read_size` of an image file's first ``max_bytes`` bytes (None: unknown)."""
    with Path(path).open("rb") as handle:
        return read_size(handle.read(max_bytes))


def check_pixels(size: ImageSize | None, what: str, limit: int = MAX_PIXELS) -> None:
    """Refuse an image whose size is unknown, zero, or over ``limit`` pixels.

    Raises
    ------
    SourceError
        Naming ``what`` and the declared size.
    """
    if size is None:
        raise SourceError(
            f"{what}: cannot read the image size from its header (formats read: "
            f"{', '.join(FORMATS)})"
        )
    if size.width < 1 or size.height < 1:
        raise SourceError(f"{what}: {size.format} header declares an empty image "
                          f"({size.width}x{size.height})")
    if size.pixels > limit:
        raise SourceError(
            f"{what}: {size.format} image of {size.width}x{size.height} pixels is larger than "
            f"the {limit} pixels accepted"
        )


def _jpeg(buf: memoryview) -> ImageSize | None:
    i, n = 2, len(buf)
    while i + 4 <= n:
        if buf[i] != 0xFF:
            return None
        marker = buf[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            i += 2
            continue
        if marker in (0xD9, 0xDA):  # end of image, start of scan: no frame header before
            return None
        length = (buf[i + 2] << 8) | buf[i + 3]
        if length < 2:
            return None
        if marker in _JPEG_SOF:
            if i + 9 > n:
                return None
            height = (buf[i + 5] << 8) | buf[i + 6]
            width = (buf[i + 7] << 8) | buf[i + 8]
            return ImageSize("JPEG", width, height)
        i += 2 + length
    return None


def _bmp(head: bytes) -> ImageSize | None:
    (dib,) = struct.unpack_from("<I", head, 14)
    if dib == 12:  # OS/2 BITMAPCOREHEADER
        width, height = struct.unpack_from("<HH", head, 18)
        return ImageSize("BMP", width, height)
    if dib < 40:
        return None
    width, height = struct.unpack_from("<ii", head, 18)
    return ImageSize("BMP", abs(width), abs(height))  # negative height: rows top-down


def _webp(head: bytes) -> ImageSize | None:
    chunk = head[12:16]
    if chunk == b"VP8 ":
        if head[23:26] != b"\x9d\x01\x2a":  # the key frame's start code
            return None
        width, height = struct.unpack_from("<HH", head, 26)
        return ImageSize("WebP", width & 0x3FFF, height & 0x3FFF)
    if chunk == b"VP8L":
        (bits,) = struct.unpack_from("<I", head, 21)
        return ImageSize("WebP", 1 + (bits & 0x3FFF), 1 + ((bits >> 14) & 0x3FFF))
    if chunk == b"VP8X":
        if len(head) < 30:
            return None
        width = 1 + int.from_bytes(head[24:27], "little")
        height = 1 + int.from_bytes(head[27:30], "little")
        return ImageSize("WebP", width, height)
    return None


def _tiff(buf: memoryview) -> ImageSize | None:
    order = "<" if bytes(buf[:2]) == b"II" else ">"
    (ifd,) = struct.unpack_from(order + "I", buf, 4)
    (count,) = struct.unpack_from(order + "H", buf, ifd)
    found: dict[int, int] = {}
    for k in range(count):
        tag, kind, n, value = struct.unpack_from(order + "HHI4s", buf, ifd + 2 + 12 * k)
        if tag in (256, 257) and n == 1:
            if kind == 3:  # SHORT
                found[tag] = struct.unpack_from(order + "H", value)[0]
            elif kind == 4:  # LONG
                found[tag] = struct.unpack_from(order + "I", value)[0]
        if len(found) == 2:
            return ImageSize("TIFF", found[256], found[257])
    return None


def _pnm(head: bytes) -> ImageSize | None:
    tokens: list[bytes] = []
    i, n = 2, len(head)
    while len(tokens) < 2 and i < n:
        c = head[i : i + 1]
        if c == b"#":  # comment to the end of the line
            end = head.find(b"\n", i)
            if end < 0:
                return None
            i = end + 1
        elif c.isspace():
            i += 1
        else:
            j = i
            while j < n and head[j : j + 1].isdigit():
                j += 1
            if j in (i, n):
                return None
            tokens.append(head[i:j])
            i = j
    if len(tokens) < 2:
        return None
    return ImageSize("PNM", int(tokens[0]), int(tokens[1]))
