"""A live view of the robot loop in `Rerun <https://rerun.io>`_.

:class:`RerunViewer` is an observer of the robot loop (:class:`~gisthoming.loop.Observer`): it
logs every step into a Rerun recording file (``FILE.rrd``, opened later with
``rerun FILE.rrd``) and, with ``spawn=True``, into a Rerun viewer it starts. It needs the
``view`` extra (``pip install "gisthoming[view]"``); nothing imports Rerun until a viewer is
made.

What it logs, on the timeline ``step`` (the loop's step index) and, where the frames carry
stamps, ``time`` (seconds):

=========================  ====================================================================
entity                     what
=========================  ====================================================================
``camera``                 the frame (JPEG)
``search/path_N``          path N's heading search: similarity above its minimum per offset
                           (working px); the highest bar is the best offset, its height the
                           thesis's fusion weight
``progress/path_N``        path N's progress along the route, 0..1; ``progress/fused`` the
                           Repeater's
``heading/path_N``         path N's best offset, px; ``heading/fused`` the fused heading, px
``command/linear``         what the robot was sent, m/s; ``command/angular`` rad/s
``confidence``             the Repeater's confidence, 0..1
``spread_m``               spread of the progress belief, m (where the Repeater has one)
``action``                 the loop's action (drive, lost, finished, ...) whenever it changes
``belief``                 the progress belief over the taught frames (where there is one)
``world/taught``           the taught path, top down (where given: the simulator)
``world/robot``            the robot's true pose and ``world/trail`` its path (simulator)
``route``                  a description of the route (static)
=========================  ====================================================================
"""

from __future__ import annotations

import contextlib
import importlib
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import NDArray

from gisthoming.errors import GisthomingError
from gisthoming.localize import BeliefLocalizer

if TYPE_CHECKING:
    from gisthoming.loop import LoopStep, RobotLoop
    from gisthoming.repeat import Repeater
    from gisthoming.route import Route

INSTALL_HINT = 'pip install "gisthoming[view]"'
PATH_COLOURS = ((40, 120, 230), (220, 60, 60), (60, 170, 60))  # RGB: the dashboard's colours
STOP_ACTIONS_LEVEL = "WARN"
TRAIL_EVERY = 5
"""Steps between re-logs of the robot's trail (the whole trail each time)."""
FLUSH_TIMEOUT_S = 5.0
"""How long :meth:`RerunViewer.close` waits for a spawned viewer to take what is left."""


def require_rerun() -> Any:
    """The ``rerun`` module; :class:`GisthomingError` naming the extra when it is missing."""
    try:
        return importlib.import_module("rerun")
    except ImportError as exc:
        raise GisthomingError(
            f"the live view needs the Rerun SDK: {INSTALL_HINT} ({exc})") from None


class RerunViewer:
    """Logs every robot-loop step to a Rerun recording (see the module docstring).

    Parameters
    ----------
    route : Route
        The route being repeated.
    recording : path, optional
        The ``.rrd`` file to write (open it with ``rerun FILE.rrd``). Needed unless ``spawn``.
    spawn : bool
        Also start a Rerun viewer and stream to it (needs a display).
    taught_path : ndarray, shape (n, 2) or (n, 3), optional
        The taught path ``(x, y[, yaw])`` in metres, drawn top down under the robot's true
        pose (``LoopStep.truth_pose``, from the simulator).
    repeater : Repeater, optional
        The loop's Repeater, for its progress belief (or call :meth:`attach`).
    image_every : int
        Log one camera frame in ``image_every`` (the rest of every step is always logged).
    jpeg_quality : int
        JPEG quality of the camera frames, 1..100.

    Raises
    ------
    GisthomingError
        Rerun is not installed, or there is nowhere to log to.
    """

    def __init__(self, route: Route, recording: str | os.PathLike[str] | None = None, *,
                 spawn: bool = False, taught_path: NDArray[np.float64] | None = None,
                 repeater: Repeater | None = None, image_every: int = 1,
                 jpeg_quality: int = 85) -> None:
        if recording is None and not spawn:
            raise GisthomingError("the live view needs a recording file (.rrd) or spawn=True")
        self.rr = require_rerun()
        self.route = route
        self.path = Path(recording) if recording is not None else None
        if self.path is not None and not self.path.parent.resolve().is_dir():
            raise GisthomingError(f"cannot write {self.path}: folder {self.path.parent} does "
                                  "not exist")
        self.image_every = max(1, int(image_every))
        self.jpeg_quality = int(min(max(jpeg_quality, 1), 100))
        self.steps = 0
        self._repeater: Repeater | None = repeater
        self._trail: list[tuple[float, float]] = []
        self._closed = False
        rr = self.rr
        self.stream = rr.RecordingStream("gisthoming")
        blueprint = self._blueprint(taught_path is not None)
        sinks: list[Any] = []
        if self.path is not None:
            sinks.append(rr.FileSink(str(self.path)))
        if spawn:
            self.stream.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        try:
            self.stream.set_sinks(*sinks, default_blueprint=blueprint)
        except Exception as exc:  # Rerun raises its own errors for unwritable sinks
            raise GisthomingError(f"cannot start the live view: {exc}") from exc
        self._log_static(taught_path)

    # --- setup ------------------------------------------------------------------------------

    def _blueprint(self, world: bool) -> Any:
        rrb = importlib.import_module("rerun.blueprint")
        left = rrb.Vertical(
            rrb.Spatial2DView(origin="camera", name="camera"),
            rrb.BarChartView(origin="search", name="heading search (similarity above its min)"),
            row_shares=[3, 2],
        )
        plots = rrb.Vertical(
            rrb.TimeSeriesView(origin="progress", name="progress along the route"),
            rrb.TimeSeriesView(origin="heading", name="heading, px"),
            rrb.TimeSeriesView(origin="command", name="command sent"),
            rrb.TimeSeriesView(origin="/", contents=["/confidence", "/spread_m"],
                               name="confidence, belief spread (m)"),
        )
        right = [rrb.BarChartView(origin="belief", name="progress belief over taught frames"),
                 rrb.TextLogView(origin="action", name="actions")]
        if world:
            right.insert(0, rrb.Spatial3DView(origin="world", name="top down (ground truth)"))
        return rrb.Blueprint(
            rrb.Horizontal(left, plots, rrb.Vertical(*right), column_shares=[3, 3, 2]),
            collapse_panels=True,
        )

    def _log_static(self, taught_path: NDArray[np.float64] | None) -> None:
        rr, log = self.rr, self.stream.log
        route = self.route
        lines = [f"# route: {route.n_paths} path(s), {route.n_frames} taught frames", ""]
        for p, n in enumerate(route.segments):
            lines.append(f"* path {p}: {n} segments")
        log("route", rr.TextDocument("\n".join(lines), media_type="text/markdown"),
            static=True)
        for p in range(route.n_paths):
            colour = PATH_COLOURS[p % len(PATH_COLOURS)]
            log(f"progress/path_{p}", rr.SeriesLines(colors=[colour], names=[f"path {p}"]),
                static=True)
            log(f"heading/path_{p}", rr.SeriesLines(colors=[colour], names=[f"path {p}"]),
                static=True)
        for name in ("progress/fused", "heading/fused"):
            log(name, rr.SeriesLines(colors=[(0, 0, 0)], widths=[2.0], names=["fused"]),
                static=True)
        log("command/linear", rr.SeriesLines(names=["linear, m/s"]), static=True)
        log("command/angular", rr.SeriesLines(names=["angular, rad/s"]), static=True)
        if taught_path is not None:
            path = np.asarray(taught_path, dtype=np.float64)
            if path.ndim != 2 or path.shape[1] not in (2, 3) or len(path) < 1:
                raise GisthomingError(f"taught_path must be (n, 2) or (n, 3), got {path.shape}")
            log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            log("world/taught", rr.LineStrips3D([_ground(path[:, :2])], colors=[(0, 0, 0)],
                                                radii=[0.02]), static=True)

    def attach(self, source: RobotLoop | Repeater) -> None:
        """Show the progress belief of a robot loop's (or a Repeater's) localizer."""
        from gisthoming.loop import RobotLoop

        self._repeater = source.repeater if isinstance(source, RobotLoop) else source

    # --- per step ---------------------------------------------------------------------------

    def on_step(self, step: LoopStep) -> None:
        """Log one robot-loop step (an :class:`~gisthoming.loop.Observer` method)."""
        if self._closed:
            return
        rr, s = self.rr, self.stream
        s.set_time("step", sequence=step.index)
        if step.stamp is not None and math.isfinite(step.stamp):
            s.set_time("time", duration=float(step.stamp))
        else:
            s.disable_timeline("time")
        if step.image is not None and self.steps % self.image_every == 0:
            ok, jpeg = cv2.imencode(".jpg", step.image,
                                    [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            if ok:
                s.log("camera", rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"))
        self.steps += 1
        s.log("command/linear", rr.Scalars(step.command.linear))
        s.log("command/angular", rr.Scalars(step.command.angular))
        if step.changed:
            level = "INFO" if step.action.value in ("drive", "finished") else STOP_ACTIONS_LEVEL
            s.log("action", rr.TextLog(f"step {step.index}: {step.action.value}", level=level))
        result = step.result
        if result is not None:
            for p, path in enumerate(result.paths):
                s.log(f"progress/path_{p}", rr.Scalars(path.progress))
                s.log(f"heading/path_{p}", rr.Scalars(path.offset_px))
                sim = np.asarray(path.search.similarity, dtype=np.float32)
                if sim.size:
                    s.log(f"search/path_{p}", rr.BarChart(
                        sim - sim.min(), abscissa=np.asarray(path.search.offsets, np.float32),
                        color=PATH_COLOURS[p % len(PATH_COLOURS)]))
            s.log("progress/fused", rr.Scalars(result.progress))
            s.log("heading/fused", rr.Scalars(result.heading_px))
            s.log("confidence", rr.Scalars(result.confidence))
            if result.spread_m is not None:
                s.log("spread_m", rr.Scalars(result.spread_m))
            belief = self._belief()
            if belief is not None:
                s.log("belief", rr.BarChart(belief))
        if step.truth_pose is not None:
            x, y, yaw = (float(v) for v in np.asarray(step.truth_pose, dtype=np.float64)[:3])
            s.log("world/robot", rr.Arrows3D(vectors=[(0.4 * math.cos(yaw), 0.4 * math.sin(yaw),
                                                       0.0)],
                                             origins=[(x, y, 0.0)], colors=[(220, 60, 60)]))
            self._trail.append((x, y))
            if len(self._trail) % TRAIL_EVERY == 1:
                self._log_trail()

    def _belief(self) -> NDArray[np.float32] | None:
        localizer = getattr(self._repeater, "localizer", None)
        if not isinstance(localizer, BeliefLocalizer):
            return None
        return np.asarray(localizer.filter.belief, dtype=np.float32)

    def _log_trail(self) -> None:
        if len(self._trail) > 1:
            self.stream.log("world/trail", self.rr.LineStrips3D(
                [_ground(np.asarray(self._trail))], colors=[(220, 60, 60)], radii=[0.015]))

    def close(self) -> None:
        """Flush the recording and stop logging. Safe to call again."""
        if self._closed:
            return
        self._closed = True
        if self._trail:
            self._log_trail()
        # A spawned viewer that never came up raises (Rerun has said so); the file is written.
        with contextlib.suppress(RuntimeError):
            self.stream.flush(timeout_sec=FLUSH_TIMEOUT_S)
        self.stream.disconnect()


def _ground(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points ``(x, y)`` on the ground plane, shape (n, 3)."""
    return np.column_stack([xy[:, 0], xy[:, 1], np.zeros(len(xy))])
