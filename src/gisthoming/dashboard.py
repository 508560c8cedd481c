"""The repeat dashboard of thesis Fig. 4.5, drawn with OpenCV, and its recorder.

Left: the current camera view, with a caption line on top and, at the bottom, what the robot
loop did (the action: DRIVE, LOST, FINISHED, ...) and the command it sent. Right, top: one
progress bar per path (segment reached of the path's segments). Right, below: each path's
heading-search curve, similarity against offset. The thesis plots cosine *distance* (lowest =
best); gisthoming plots similarity, so the best offset is the highest point (marked with a dot).

:class:`DashboardRecorder` is an observer of the robot loop (:class:`~gisthoming.loop.Observer`)
that draws the dashboard of every step into a video (:class:`~gisthoming.video.VideoWriter`:
H.264 where an encoder is installed) or a folder of PNG frames.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import GisthomingError
from gisthoming.repeat import RepeatResult
from gisthoming.video import VIDEO_SUFFIXES, VideoWriter

if TYPE_CHECKING:
    from gisthoming.loop import LoopStep

PATH_COLOURS = ((230, 120, 40), (60, 60, 220), (60, 170, 60))  # BGR: blue, red, green
_FONT = cv2.FONT_HERSHEY_SIMPLEX
BAR_ROW = 26
BARS_TOP = 30


def _text(img: NDArray[np.uint8], text: str, xy: tuple[int, int], scale: float = 0.45,
          colour: tuple[int, int, int] = (0, 0, 0)) -> None:
    cv2.putText(img, text, xy, _FONT, scale, colour, 1, cv2.LINE_AA)


def curves_panel(result: RepeatResult, size: tuple[int, int]) -> NDArray[np.uint8]:
    """Each path's similarity curve over the searched offsets.

    Parameters
    ----------
    result : RepeatResult
    size : (width, height)

    Returns
    -------
    ndarray of uint8, shape (height, width, 3)
    """
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    _text(img, "heading search: similarity vs offset (px)", (8, 18))
    n = max(len(result.paths), 1)
    for p, path in enumerate(result.paths):
        s = path.search
        if s.similarity.size < 2:
            continue
        y0, y1 = 30 + p * (h - 30) // n, 30 + (p + 1) * (h - 30) // n - 8
        lo, hi = float(s.similarity.min()), float(s.similarity.max())
        xs = np.linspace(8, w - 8, s.similarity.size)
        ys = y1 - (s.similarity - lo) / max(hi - lo, 1e-9) * (y1 - y0 - 14)
        pts = np.stack([xs, ys], axis=1).astype(np.int32)
        colour = PATH_COLOURS[p % len(PATH_COLOURS)]
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        best = int(np.argmax(s.similarity))
        cv2.circle(img, (int(xs[best]), int(ys[best])), 4, (0, 0, 0), -1)
        _text(img, f"path {p}: {path.offset_px:+.1f} px, weight {path.weight:.3f}",
              (12, y0 + 12), 0.4)
    return img


def progress_panel(result: RepeatResult, segments: tuple[int, ...], width: int
                   ) -> NDArray[np.uint8]:
    """One progress bar per path, shape (BARS_TOP + BAR_ROW * n_paths + 4, width, 3)."""
    img = np.full((BARS_TOP + BAR_ROW * len(segments) + 4, width, 3), 255, np.uint8)
    _text(img, "progress along the route, per path", (8, 18))
    for p, (path, n) in enumerate(zip(result.paths, segments, strict=True)):
        y = BARS_TOP + p * BAR_ROW
        colour = PATH_COLOURS[p % len(PATH_COLOURS)]
        cv2.rectangle(img, (8, y), (width - 8, y + 18), (210, 210, 210), -1)
        cv2.rectangle(img, (8, y), (8 + int((width - 16) * path.progress), y + 18), colour, -1)
        _text(img, f"path {p}: segment {path.segment + 1}/{n}", (14, y + 14), 0.45,
              (255, 255, 255))
    return img


def dashboard(image: NDArray[np.uint8], result: RepeatResult, segments: tuple[int, ...],
              caption: str = "", footer: str = "",
              footer_colour: tuple[int, int, int] = (255, 255, 255)) -> NDArray[np.uint8]:
    """The full dashboard for one repeat step.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W, 3) or (H, W)
        The camera view given to the repeater.
    result : RepeatResult
        Its answer.
    segments : tuple of int
        Segments per path of the route.
    caption : str
        A line drawn over the top of the camera view (e.g. frame number and heading).
    footer : str
        A line drawn over the bottom of the camera view (e.g. the action and the command sent).
    footer_colour : (int, int, int)
        Its BGR colour.

    Returns
    -------
    ndarray of uint8, shape (H, 2 * W, 3)
    """
    view = np.ascontiguousarray(
        cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image, dtype=np.uint8
    ).copy()
    h, w = view.shape[:2]
    if caption:
        cv2.rectangle(view, (0, 0), (w, 24), (0, 0, 0), -1)
        _text(view, caption, (6, 17), 0.5, (255, 255, 255))
    if footer:
        cv2.rectangle(view, (0, h - 24), (w, h), (0, 0, 0), -1)
        _text(view, footer, (6, h - 7), 0.5, footer_colour)
    bars = progress_panel(result, segments, w)
    curves = curves_panel(result, (w, max(h - bars.shape[0], 60)))
    right = np.vstack([bars, curves])[:h]
    if right.shape[0] < h:
        right = np.vstack([right, np.full((h - right.shape[0], w, 3), 255, np.uint8)])
    return np.hstack([view, right])


#: Footer colour (BGR) per robot-loop action; the stops are red.
ACTION_COLOURS = {"drive": (120, 230, 120), "finished": (255, 200, 90)}
STOP_COLOUR = (90, 90, 255)


def step_caption(step: LoopStep) -> tuple[str, str]:
    """The caption and the footer of a robot-loop step's dashboard (it has a result)."""
    result = step.result
    assert result is not None
    caption = (f"frame {result.frame}  progress {result.progress:.0%}  heading "
               f"{result.heading_px:+.1f} px  confidence {result.confidence:.2f}")
    footer = (f"{step.action.value.upper().replace('_', ' ')}  sent {step.command.linear:.2f} "
              f"m/s, {step.command.angular:+.2f} rad/s")
    return caption, footer


class DashboardRecorder:
    """An observer of the robot loop that draws and stores the dashboard of its steps.

    Only steps with a Repeater result are drawn (not ``stale`` or ``no_frame`` ones). The
    caption gives the frame, progress, heading and confidence; the footer the action
    (DRIVE, LOST, FINISHED, ...) and the command the robot was actually sent.

    Parameters
    ----------
    segments : tuple of int
        Segments per path of the route.
    video : path, optional
        ``*.mp4`` / ``*.avi`` for a video (:class:`~gisthoming.video.VideoWriter`: H.264 where
        an encoder is installed), any other path for a folder of PNG frames, None to keep
        only the :attr:`snapshot`.
    fps : float
        The camera's frame rate.
    every : int
        Keep one step in ``every`` (shorter, smaller videos; skipped steps are not drawn).
    speed : float
        Playback speed of the video relative to real time: its frame rate is
        ``fps * speed / every`` (``speed=every`` plays the kept frames at the camera rate).
    warn : callable, optional
        Gets the one-line warning of a video without H.264 (default: :func:`warnings.warn`).

    Attributes
    ----------
    frames : int
        Steps with a result seen so far.
    written : int
        Pictures stored (video frames or PNG files).
    snapshot : ndarray or None
        The dashboard of the step chosen with :meth:`snapshot_at`.
    codec : str or None
        ``h264``, ``mp4v`` or ``mjpg`` for a video, else None.
    """

    def __init__(self, segments: tuple[int, ...], video: str | os.PathLike[str] | None = None,
                 *, fps: float = 10.0, every: int = 1, speed: float = 1.0,
                 warn: Callable[[str], None] | None = None) -> None:
        self.segments = tuple(segments)
        self.every = max(1, int(every))
        self.frames = 0
        self.written = 0
        self.snapshot: NDArray[np.uint8] | None = None
        self._snapshot_at = 0
        self.path = Path(video) if video is not None else None
        self._video: VideoWriter | None = None
        self._png: list[Path] = []
        self.codec: str | None = None
        if self.path is not None and self.path.suffix.lower() in VIDEO_SUFFIXES:
            rate = fps * speed / self.every
            self._video = VideoWriter(self.path, rate, warn=warn)
            self.codec = self._video.codec
        elif self.path is not None:
            try:
                self.path.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise GisthomingError(f"cannot create frame folder {self.path}: {exc}") from exc

    def snapshot_at(self, frame: int) -> None:
        """Keep the dashboard of the ``frame``-th step with a result in :attr:`snapshot`."""
        self._snapshot_at = frame

    def on_step(self, step: LoopStep) -> None:
        """Draw one robot-loop step (an :class:`~gisthoming.loop.Observer` method)."""
        if step.result is None or step.image is None:
            return
        k = self.frames
        self.frames += 1
        keep = k == self._snapshot_at
        store = self.path is not None and k % self.every == 0
        if not (keep or store):
            return
        caption, footer = step_caption(step)
        colour = ACTION_COLOURS.get(step.action.value, STOP_COLOUR)
        picture = dashboard(step.image, step.result, self.segments, caption, footer, colour)
        if keep:
            self.snapshot = picture
        if not store:
            return
        if self._video is not None:
            self._video.write(picture)
        else:
            assert self.path is not None
            name = self.path / f"dashboard_{k:05d}.png"
            if not cv2.imwrite(str(name), picture):
                raise GisthomingError(f"cannot write {name}")
            self._png.append(name)
        self.written += 1

    def close(self) -> None:
        """Finish the video (renamed into place). Safe to call again."""
        if self._video is not None:
            self._video.close()

    def discard(self) -> None:
        """Drop what was recorded, after a failed run (safe to call again).

        The video goes, also one :meth:`close` had finished, and so do the PNG frames written.
        """
        if self._video is not None:
            self._video.discard()
        for name in self._png:
            name.unlink(missing_ok=True)
        self._png.clear()
        self.written = 0
