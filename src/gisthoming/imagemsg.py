"""ROS image messages <-> numpy images, without ROS: for bag files, the ROS 2 node and tools.

The functions read the fields every ROS 1 and ROS 2 ``sensor_msgs/Image`` and
``sensor_msgs/CompressedImage`` message has (``height``, ``width``, ``encoding``,
``is_bigendian``, ``step``, ``data``; ``format`` and ``data``), so they take messages from
``rosbags`` and from ``rclpy`` alike. Results are what gisthoming's frame sources give: 8-bit
``(H, W)`` grey or ``(H, W, 3)`` BGR (16-bit values scaled by 1/257, alpha dropped).

Supported ``Image`` encodings (:data:`SUPPORTED_ENCODINGS`): ``mono8``, ``mono16``, ``bgr8``,
``rgb8``, ``bgra8``, ``rgba8``, ``bgr16``, ``rgb16``, ``bgra16``, ``rgba16``, ``8UC1``,
``8UC3`` and ``8UC4`` (taken as BGR/BGRA, as OpenCV and cv_bridge do), ``16UC1``, ``16UC3``,
``bayer_rggb8/bggr8/gbrg8/grbg8`` and their 16-bit forms (demosaiced), ``yuv422`` (UYVY) and
``yuv422_yuy2`` (YUYV). Anything else (floating point depth, ``8UC2``, ...) raises
:class:`~gisthoming.errors.SourceError` naming the encoding.

Messages come from cameras, bags and networks, so nothing in them is trusted: the size,
``step`` and encoding are checked against the data before anything is allocated (a message
never costs much more memory than its data and the decoded image), images of more than
:data:`MAX_MESSAGE_PIXELS` pixels are refused, and so are compressed images whose header
declares more (read before decoding) or that end before their image does. Every failure is
a :class:`~gisthoming.errors.SourceError` naming the message.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import SourceError
from gisthoming.sources import (
    ImageArray,
    ImageHeaderError,
    image_size,
    normalise_image,
)

MAX_MESSAGE_PIXELS = 1 << 24
"""The largest image a message may hold, in pixels (16.8 million: 4096x4096; 4K UHD fits).

A frame of this size costs the robot loop about 250 MB while it is processed (the decoded
image and the working image's float copy of its middle band); 16-bit compressed images
more while they are decoded.
"""

# encoding -> (bytes per channel value, channels, OpenCV conversion to BGR or None)
_LAYOUTS: dict[str, tuple[int, int, int | None]] = {
    "mono8": (1, 1, None),
    "8uc1": (1, 1, None),
    "mono16": (2, 1, None),
    "16uc1": (2, 1, None),
    "bgr8": (1, 3, None),
    "8uc3": (1, 3, None),
    "rgb8": (1, 3, cv2.COLOR_RGB2BGR),
    "bgra8": (1, 4, cv2.COLOR_BGRA2BGR),
    "8uc4": (1, 4, cv2.COLOR_BGRA2BGR),
    "rgba8": (1, 4, cv2.COLOR_RGBA2BGR),
    "bgr16": (2, 3, None),
    "16uc3": (2, 3, None),
    "rgb16": (2, 3, cv2.COLOR_RGB2BGR),
    "bgra16": (2, 4, cv2.COLOR_BGRA2BGR),
    "rgba16": (2, 4, cv2.COLOR_RGBA2BGR),
    # ROS names the colour of the first 2x2 block; OpenCV names that of the second row's
    # second and third pixels, hence the crossed names (as cv_bridge maps them).
    "bayer_rggb8": (1, 1, cv2.COLOR_BayerBG2BGR),
    "bayer_bggr8": (1, 1, cv2.COLOR_BayerRG2BGR),
    "bayer_gbrg8": (1, 1, cv2.COLOR_BayerGR2BGR),
    "bayer_grbg8": (1, 1, cv2.COLOR_BayerGB2BGR),
    "bayer_rggb16": (2, 1, cv2.COLOR_BayerBG2BGR),
    "bayer_bggr16": (2, 1, cv2.COLOR_BayerRG2BGR),
    "bayer_gbrg16": (2, 1, cv2.COLOR_BayerGR2BGR),
    "bayer_grbg16": (2, 1, cv2.COLOR_BayerGB2BGR),
    "yuv422": (1, 2, cv2.COLOR_YUV2BGR_UYVY),
    "uyvy": (1, 2, cv2.COLOR_YUV2BGR_UYVY),
    "yuv422_yuy2": (1, 2, cv2.COLOR_YUV2BGR_YUY2),
    "yuyv": (1, 2, cv2.COLOR_YUV2BGR_YUY2),
}
#: Conversions of packed 4:2:2 data, where two neighbouring pixels share their colour.
_PAIRED_COLUMNS = {cv2.COLOR_YUV2BGR_UYVY, cv2.COLOR_YUV2BGR_YUY2}

SUPPORTED_ENCODINGS: tuple[str, ...] = (
    "mono8", "mono16", "bgr8", "rgb8", "bgra8", "rgba8", "bgr16", "rgb16", "bgra16", "rgba16",
    "8UC1", "8UC3", "8UC4", "16UC1", "16UC3", "bayer_rggb8", "bayer_bggr8", "bayer_gbrg8",
    "bayer_grbg8", "bayer_rggb16", "bayer_bggr16", "bayer_gbrg16", "bayer_grbg16", "yuv422",
    "yuv422_yuy2",
)  # fmt: skip


def decode_raw(
    height: int,
    width: int,
    encoding: str,
    step: int,
    data: Any,
    *,
    is_bigendian: bool = False,
    what: str = "image message",
) -> ImageArray:
    """Decode the fields of a ``sensor_msgs/Image`` into an 8-bit grey or BGR image.

    Parameters
    ----------
    height, width : int
        Image size in pixels.
    encoding : str
        The message's ``encoding`` (case-insensitive), see :data:`SUPPORTED_ENCODINGS`.
    step : int
        Bytes per row, at least ``width`` x bytes per pixel (rows may be padded).
    data : bytes-like
        ``height * step`` bytes (``bytes``, ``array.array``, numpy array, memoryview).
    is_bigendian : bool
        Byte order of 16-bit values.
    what : str
        Names the message in error messages (e.g. ``"/camera/image_raw message 12"``).

    Returns
    -------
    ndarray of uint8, shape (height, width) or (height, width, 3)

    Raises
    ------
    SourceError
        Unsupported encoding, an empty or too large image, a ``step`` shorter than a row or
        longer than the data, data shorter than ``height`` rows of ``step`` bytes (the last
        one may lack its padding), or packed YUV 4:2:2 of odd width.
    """
    layout = _LAYOUTS.get(encoding.strip().lower())
    if layout is None:
        supported = ", ".join(SUPPORTED_ENCODINGS)
        raise SourceError(
            f"unsupported image encoding {encoding[:40]!r} in {what} (supported: {supported})"
        )
    nbytes, channels, conversion = layout
    if height < 1 or width < 1:
        raise SourceError(f"empty image ({width}x{height}) in {what}")
    if height * width > MAX_MESSAGE_PIXELS:
        raise SourceError(f"{what}: a {width}x{height} image is larger than the "
                          f"{MAX_MESSAGE_PIXELS} pixels accepted")
    if conversion in _PAIRED_COLUMNS and width % 2:
        raise SourceError(f"{what}: {encoding} needs an even width (two pixels share their "
                          f"colour), got {width}x{height}")
    row = width * channels * nbytes
    if step < row:
        raise SourceError(f"{what}: step {step} is less than {row} bytes per row")
    buf = np.frombuffer(data, dtype=np.uint8)
    need = (height - 1) * step + row  # the last row may come without its padding
    if buf.size < need:
        raise SourceError(
            f"{what}: {buf.size} bytes of data, a {width}x{height} {encoding} image with "
            f"step {step} needs {need}"
        )
    if step > buf.size:  # one row
        raise SourceError(f"{what}: step {step} is longer than the {buf.size} bytes of data")
    # A view of the rows in the data: nothing is allocated for the padding.
    rows = np.lib.stride_tricks.as_strided(
        buf, shape=(height, row), strides=(step if height > 1 else row, 1), writeable=False
    )
    pixels: NDArray[Any]
    if nbytes == 2:
        dtype = np.dtype(">u2" if is_bigendian else "<u2")
        pixels = np.ascontiguousarray(rows).view(dtype).astype(np.uint16)
    else:
        pixels = rows
    shape = (height, width) if channels == 1 else (height, width, channels)
    pixels = np.ascontiguousarray(pixels.reshape(shape))
    if conversion is not None:  # packed YUV 4:2:2 goes in as (H, W, 2), as OpenCV wants
        try:
            pixels = cv2.cvtColor(pixels, conversion)
        except cv2.error as exc:
            why = str(exc).strip().splitlines()[-1][:200]
            raise SourceError(f"{what}: cannot convert {encoding} ({width}x{height}): {why}"
                              ) from None
    return normalise_image(pixels, what)


def decode_compressed(fmt: str, data: Any, *, what: str = "compressed image") -> ImageArray:
    """Decode a ``sensor_msgs/CompressedImage`` (JPEG, PNG, BMP, TIFF, WebP or PNM data).

    ``compressedDepth`` messages (``image_transport``'s depth plugin) carry a 12-byte header
    before the PNG; it is skipped. 16-bit results are scaled to 8 bits. The image's size is
    read from its header before it is decoded.

    Raises
    ------
    SourceError
        If the data is not an image of those formats, is truncated or corrupt, or declares
        more than :data:`MAX_MESSAGE_PIXELS` pixels.
    """
    buf = np.frombuffer(data, dtype=np.uint8)
    if "compresseddepth" in fmt.replace(" ", "").lower() and buf.size > 12:
        buf = buf[12:]
    name = repr(fmt[:40] or "compressed")
    if not buf.size:
        raise SourceError(f"{what}: no {name} data")
    try:  # the size from the header first: a few bytes may declare billions of pixels
        width, height = image_size(buf.tobytes())
    except ImageHeaderError as exc:
        raise SourceError(f"{what}: cannot decode {name} data ({buf.size} bytes: {exc})"
                          ) from None
    if width < 1 or height < 1:
        raise SourceError(f"{what}: cannot decode {name} data (an empty {width}x{height} "
                          "image)")
    if width * height > MAX_MESSAGE_PIXELS:
        raise SourceError(f"{what}: a {width}x{height} image is larger than the "
                          f"{MAX_MESSAGE_PIXELS} pixels accepted")
    why = ""
    try:
        image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # e.g. out of memory
        image, why = None, ": " + str(exc).strip().splitlines()[-1].rpartition("error: ")[2][:200]
    if image is None or image.size == 0:
        raise SourceError(f"{what}: cannot decode {name} data ({buf.size} bytes{why})")
    return normalise_image(image, what)


def image_from_msg(msg: Any, what: str = "image message") -> ImageArray:
    """Decode a ``sensor_msgs/Image`` message (ROS 1 or 2, rclpy or rosbags)."""
    return decode_raw(
        int(msg.height), int(msg.width), str(msg.encoding), int(msg.step), msg.data,
        is_bigendian=bool(msg.is_bigendian), what=what,
    )  # fmt: skip


def compressed_from_msg(msg: Any, what: str = "compressed image") -> ImageArray:
    """Decode a ``sensor_msgs/CompressedImage`` message (ROS 1 or 2, rclpy or rosbags)."""
    return decode_compressed(str(msg.format), msg.data, what=what)


def encode_raw(image: NDArray[np.uint8], encoding: str = "") -> dict[str, Any]:
    """Fields of a ``sensor_msgs/Image`` holding ``image`` (the inverse of :func:`decode_raw`).

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W) or (H, W, 3)
        Grey or BGR.
    encoding : str
        ``mono8`` / ``bgr8`` (default from the shape), or ``rgb8`` for a BGR image to be sent
        as RGB.

    Returns
    -------
    dict
        ``height``, ``width``, ``encoding``, ``is_bigendian``, ``step`` and ``data`` (bytes).
    """
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise ValueError(f"need a uint8 (H, W) or (H, W, 3) image, got {image.dtype} {image.shape}")
    encoding = encoding or ("mono8" if image.ndim == 2 else "bgr8")
    pixels: NDArray[Any] = cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if encoding == "rgb8" else image
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    height, width = pixels.shape[:2]
    return {
        "height": int(height),
        "width": int(width),
        "encoding": encoding,
        "is_bigendian": 0,
        "step": int(width * channels),
        "data": np.ascontiguousarray(pixels).tobytes(),
    }
