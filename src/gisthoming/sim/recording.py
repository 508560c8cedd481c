"""Record a repeat's dashboard (thesis Fig. 4.5) as an MP4 video or a folder of PNG frames.

A :class:`DashboardRecorder` is the ``on_frame`` callback of a repeat: every step it draws the
camera view, the per-path progress bars and the similarity curves
(:func:`gisthoming.dashboard.dashboard`). A video goes to a temporary file beside the target and
is renamed into place by :meth:`DashboardRecorder.close`, so an interrupted run leaves no
half-written video.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.dashboard import dashboard
from gisthoming.errors import GisthomingError
from gisthoming.repeat import RepeatResult
from gisthoming.sim.robot import Pose

VIDEO_SUFFIXES = (".mp4", ".avi")


class DashboardRecorder:
    """Draws and stores the dashboard of every repeat step.

    Parameters
    ----------
    segments : tuple of int
        Segments per path of the route.
    video : path, optional
        ``*.mp4`` / ``*.avi`` for a video, any other path for a folder of PNG frames.
    fps : float
        Video frame rate (the camera rate plays it in real time).
    every : int
        Keep one frame in ``every`` (for shorter videos).
    """

    def __init__(self, segments: tuple[int, ...], video: str | os.PathLike[str] | None = None,
                 *, fps: float = 10.0, every: int = 1) -> None:
        self.segments = segments
        self.every = max(1, every)
        self.fps = fps
        self.frames = 0
        self.snapshot: NDArray[np.uint8] | None = None
        self._snapshot_at = 0
        self.path = Path(video) if video is not None else None
        self._writer: cv2.VideoWriter | None = None
        self._tmp: Path | None = None
        if self.path is not None and self.path.suffix.lower() not in VIDEO_SUFFIXES:
            try:
                self.path.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise GisthomingError(f"cannot create frame folder {self.path}: {exc}") from exc

    def snapshot_at(self, frame: int) -> None:
        """Keep the dashboard of repeat step ``frame`` in :attr:`snapshot`."""
        self._snapshot_at = frame

    def __call__(self, image: NDArray[np.uint8], result: RepeatResult, pose: Pose) -> None:
        """Draw one step (the ``on_frame`` callback of a repeat)."""
        k = self.frames
        self.frames += 1
        keep = k == self._snapshot_at
        if not keep and (self.path is None or k % self.every):
            return
        caption = (f"frame {result.frame}  segment {result.segment + 1}  heading "
                   f"{result.heading_px:+.1f} px  turn {result.command.angular:+.2f} rad/s"
                   + ("  FINISHED" if result.finished else ""))
        picture = dashboard(image, result, self.segments, caption)
        if keep:
            self.snapshot = picture
        if self.path is None or k % self.every:
            return
        if self.path.suffix.lower() in VIDEO_SUFFIXES:
            self._write_video(picture)
        else:
            name = self.path / f"dashboard_{k:05d}.png"
            if not cv2.imwrite(str(name), picture):
                raise GisthomingError(f"cannot write {name}")

    def _write_video(self, picture: NDArray[np.uint8]) -> None:
        assert self.path is not None
        if self._writer is None:
            self._tmp = self.path.with_name(f".{self.path.name}.tmp{self.path.suffix}")
            fourcc = cv2.VideoWriter.fourcc(*("mp4v" if self.path.suffix.lower() == ".mp4"
                                              else "MJPG"))
            h, w = picture.shape[:2]
            fps = self.fps / self.every if math.isfinite(self.fps) else 10.0
            self._writer = cv2.VideoWriter(str(self._tmp), fourcc, fps, (w, h))
            if not self._writer.isOpened():
                self._writer = None
                raise GisthomingError(f"cannot write video {self.path} (OpenCV has no encoder)")
        self._writer.write(picture)

    def close(self) -> Path | None:
        """Finish the video (renamed into place) and return where the recording is."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            assert self._tmp is not None and self.path is not None
            self._tmp.replace(self.path)
        return self.path

    def discard(self) -> None:
        """Drop a video being written (after an error)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
