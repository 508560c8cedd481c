"""Write videos that browsers play: H.264 MP4 where an encoder is installed.

OpenCV's FFmpeg in the ``opencv-python-headless`` wheels has no H.264 encoder, and its MPEG-4
Part 2 (``mp4v``) plays in desktop players but in no browser. :class:`VideoWriter` writes
``*.mp4`` as H.264 (``libx264``, ``yuv420p``, ``+faststart``) through the FFmpeg executable of
the ``imageio-ffmpeg`` package (in the ``sim`` extra; ``IMAGEIO_FFMPEG_EXE`` picks another)
and falls back to OpenCV's ``mp4v`` with a one-line warning when there is none; ``*.avi`` is
Motion JPEG through OpenCV.

The video goes to a hidden temporary file beside the target, of a name of its own created
exclusively (:func:`gisthoming.jsonio.create_temp`), and is renamed into place by
:meth:`VideoWriter.close`: an interrupted or failed run leaves no half-written video.
"""

from __future__ import annotations

import functools
import importlib
import math
import os
import re
import subprocess
import time
import warnings
from collections.abc import Callable, Generator
from pathlib import Path
from types import TracebackType
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import GisthomingError
from gisthoming.jsonio import TEMP_SUFFIX, create_temp, place_temp, remove_stale_temps, write_error

VIDEO_SUFFIXES = (".mp4", ".avi")
H264_CRF = 23
"""x264 constant rate factor (lower: better and larger; 23 is x264's default)."""
H264_PRESET = "veryfast"
"""x264 speed preset: about half the time of ``medium`` for the same size on dashboards."""


@functools.lru_cache(maxsize=1)
def h264_ffmpeg() -> str | None:
    """The FFmpeg executable of ``imageio-ffmpeg`` if it has the ``libx264`` encoder, else None."""
    try:
        imageio_ffmpeg: Any = importlib.import_module("imageio_ffmpeg")
        exe = str(imageio_ffmpeg.get_ffmpeg_exe())
        listing = subprocess.run([exe, "-hide_banner", "-encoders"], capture_output=True,
                                 text=True, timeout=30, check=False).stdout
    except (ImportError, RuntimeError, OSError, subprocess.SubprocessError):
        return None
    return exe if re.search(r"^\s*V\S*\s+libx264\s", listing, re.MULTILINE) else None


def video_codec(path: str | os.PathLike[str]) -> str:
    """The codec :class:`VideoWriter` writes ``path`` with: ``h264``, ``mp4v`` or ``mjpg``."""
    suffix = Path(path).suffix.lower()
    if suffix == ".avi":
        return "mjpg"
    if suffix != ".mp4":
        raise GisthomingError(f"video {path}: give a .mp4 or .avi file")
    return "h264" if h264_ffmpeg() is not None else "mp4v"


class VideoWriter:
    """Frames (BGR or grey uint8) into an MP4 or AVI file, renamed into place when closed.

    Parameters
    ----------
    path : path
        ``*.mp4`` (H.264, or ``mp4v`` without an H.264 encoder) or ``*.avi`` (Motion JPEG).
    fps : float
        Frame rate of the video.
    codec : str, optional
        ``h264``, ``mp4v`` or ``mjpg``; default: the best for the suffix
        (:func:`video_codec`).
    warn : callable, optional
        Gets the one-line warning when an MP4 falls back to ``mp4v``; default
        :func:`warnings.warn`.

    All frames have the size of the first (an odd width or height is padded by one pixel). Use
    it as a context manager, or call :meth:`close` (or :meth:`discard` after an error).
    """

    def __init__(self, path: str | os.PathLike[str], fps: float, *, codec: str | None = None,
                 warn: Callable[[str], None] | None = None) -> None:
        self.path = Path(path)
        self.codec = codec or video_codec(self.path)
        if self.codec not in ("h264", "mp4v", "mjpg"):
            raise GisthomingError(f"unknown video codec {self.codec!r} (h264, mp4v, mjpg)")
        if self.codec == "h264" and h264_ffmpeg() is None:
            raise GisthomingError("no H.264 encoder: pip install imageio-ffmpeg")
        if self.codec == "mp4v" and codec is None:
            text = (f"{self.path}: no H.264 encoder (pip install imageio-ffmpeg, in "
                    "gisthoming's 'sim' extra); writing MPEG-4 Part 2 (mp4v), which browsers "
                    "do not play")
            if warn is None:
                warnings.warn(text, RuntimeWarning, stacklevel=2)
            else:
                warn(text)
        self.fps = fps if math.isfinite(fps) and fps > 0 else 10.0
        self.frames = 0
        self.size: tuple[int, int] | None = None  # (width, height) of the first frame
        self._tmp: Path | None = None  # created with the first frame
        self._suffix = TEMP_SUFFIX + self.path.suffix  # the encoders go by the suffix
        self._start = time.time()
        self._cv: cv2.VideoWriter | None = None
        self._pipe: Generator[None, Any, None] | None = None
        self._closed = False
        self._placed = False  # close() renamed the video into place

    def write(self, frame: NDArray[np.uint8]) -> None:
        """Append one frame: shape (H, W, 3) BGR or (H, W), uint8."""
        if self._closed:
            raise GisthomingError(f"video {self.path} is closed")
        img: NDArray[np.uint8] = np.asarray(frame)
        if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3
                                                               and img.shape[2] != 3):
            raise GisthomingError(f"a video frame is (H, W, 3) or (H, W) uint8, got "
                                  f"{img.dtype} {img.shape}")
        if img.ndim == 2:
            img = np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
        h, w = img.shape[:2]
        if self.size is None:
            self.size = (w, h)
            self._open()
        elif self.size != (w, h):
            raise GisthomingError(f"video {self.path}: frame size {w}x{h} differs from the "
                                  f"first frame's {self.size[0]}x{self.size[1]}")
        if w % 2 or h % 2:  # the encoders need even sizes (OpenCV's would crop)
            img = np.pad(img, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        try:
            if self._pipe is not None:
                self._pipe.send(np.ascontiguousarray(img))
            else:
                assert self._cv is not None
                self._cv.write(np.ascontiguousarray(img))
        except OSError as exc:
            self.discard()
            raise GisthomingError(f"cannot write video {self.path}: {exc}") from exc
        self.frames += 1

    def _drop_tmp(self) -> None:
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)

    def _open(self) -> None:
        assert self.size is not None
        w, h = self.size
        try:
            fd, self._tmp = create_temp(self.path, self._suffix)
        except OSError as exc:
            raise GisthomingError(write_error(self.path, exc, "video")) from exc
        os.close(fd)
        if self.codec == "h264":
            imageio_ffmpeg: Any = importlib.import_module("imageio_ffmpeg")
            pipe: Generator[None, Any, None] = imageio_ffmpeg.write_frames(
                str(self._tmp), (w + w % 2, h + h % 2), fps=self.fps, codec="libx264",
                pix_fmt_in="bgr24", pix_fmt_out="yuv420p", quality=None, macro_block_size=1,
                ffmpeg_log_level="error",
                output_params=["-preset", H264_PRESET, "-crf", str(H264_CRF),
                               "-movflags", "+faststart"],
            )
            pipe.send(None)  # starts FFmpeg
            self._pipe = pipe
            return
        fourcc = cv2.VideoWriter.fourcc(*("mp4v" if self.codec == "mp4v" else "MJPG"))
        writer = cv2.VideoWriter(str(self._tmp), fourcc, self.fps, (w + w % 2, h + h % 2))
        if not writer.isOpened():
            writer.release()
            self._drop_tmp()
            raise GisthomingError(f"cannot write video {self.path} (OpenCV has no "
                                  f"{self.codec} encoder)")
        self._cv = writer

    def _finish(self) -> None:
        """End the encoder (the file is then complete, still under its temporary name)."""
        pipe, self._pipe = self._pipe, None
        writer, self._cv = self._cv, None
        if pipe is not None:
            pipe.close()
        if writer is not None:
            writer.release()

    def close(self) -> Path | None:
        """Finish the video and rename it into place; its path, or None if no frame came.

        Safe to call again (it then does nothing and returns the same).
        """
        if self._closed:
            return self.path if self.frames else None
        self._closed = True
        try:
            self._finish()
        except OSError as exc:
            self._drop_tmp()
            raise GisthomingError(write_error(self.path, exc, "video")) from exc
        if not self.frames or self._tmp is None:
            self._drop_tmp()
            return None
        if not self._tmp.is_file() or self._tmp.stat().st_size == 0:
            self._drop_tmp()
            raise GisthomingError(f"cannot write video {self.path}: the encoder wrote nothing")
        try:
            place_temp(self._tmp, self.path)
        except OSError as exc:
            self._drop_tmp()
            raise GisthomingError(write_error(self.path, exc, "video")) from exc
        self._placed = True
        remove_stale_temps(self.path, self._start, self._suffix)
        return self.path

    def discard(self) -> None:
        """Drop the video, after an error (safe to call again).

        Both the one being written and the one :meth:`close` put in place go.
        """
        self._closed = True
        try:
            self._finish()
        except OSError:
            pass
        finally:
            self._drop_tmp()
            if self._placed:
                self.path.unlink(missing_ok=True)
                self._placed = False
        self.frames = 0

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is None:
            self.close()
        else:
            self.discard()
