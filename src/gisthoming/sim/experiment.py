"""A scenario's experiment: teach once, repeat N seeded trials, summarize (thesis 4.3).

As in the thesis, every trial repeats the same taught route. A built-in scenario is taught under
its teach lighting and repeated under its repeat lighting (``outdoor``: afternoon, then the next
morning); a user's world (``--world FILE.xml --route FILE.csv``) is taught and repeated as the
file describes it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gisthoming.baselines import BaselineTeacher, load
from gisthoming.baselines.common import unpack
from gisthoming.config import Config, RepeatConfig
from gisthoming.loop import Observer
from gisthoming.route import Route
from gisthoming.sim.engine import SceneSource, Simulator
from gisthoming.sim.parallel import ParallelTrials, TrialJob
from gisthoming.sim.runs import (
    TeachRun,
    Timing,
    Trial,
    TrialConfig,
    WholeFrames,
    render_rows,
    repeat_trial,
    saved_route,
    teach_run,
)
from gisthoming.sim.scoring import Polyline, Summary, summarize

ProgressFactory = Callable[[int | None, str], Any]


def builtin_scenes(name: str, *, seed: int = 0, length_m: float | None = None,
                   teach_lighting: str | None = None, repeat_lighting: str | None = None,
                   ending: str = "corridor") -> tuple[SceneSource, SceneSource]:
    """The teach and repeat scenes of a built-in scenario (see :mod:`gisthoming.sim.worlds`).

    ``length_m`` cuts the route to its first ``length_m`` metres; the lightings default to the
    scenario's (``outdoor``: afternoon, then morning). ``ending`` is what lies around the
    route's end (:data:`gisthoming.sim.worlds.ENDINGS`), the same in both scenes.

    Raises
    ------
    ConfigError
        Unknown scenario, lighting or ending.
    """
    from gisthoming.sim.worlds import build_world, lightings

    teach_light, repeat_light = lightings(name)
    teach_light = teach_lighting or teach_light
    repeat_light = repeat_lighting or repeat_light
    scenes = []
    for light in (teach_light, repeat_light):
        w = build_world(name, seed=seed, lighting=light, ending=ending)
        scenes.append(SceneSource(name=name, waypoints=truncate(w.waypoints, length_m),
                                  mjcf=w.mjcf, assets=w.assets, lighting=w.lighting))
    return scenes[0], scenes[1]


def truncate(waypoints: np.ndarray[Any, Any], length_m: float | None) -> np.ndarray[Any, Any]:
    """The first ``length_m`` metres of a waypoint path, shape (k, 2) (all if None)."""
    if length_m is None:
        return waypoints
    if length_m <= 0:
        raise ValueError(f"route length must be > 0 m, got {length_m}")
    line = Polyline(waypoints)
    keep = line.points[line.arc <= length_m]
    if line.arc[-1] > length_m:
        end = np.array([np.interp(length_m, line.arc, line.points[:, k]) for k in (0, 1)])
        keep = np.vstack([keep, end])
    return keep


@dataclass
class Report:
    """Everything one ``gisthoming simulate`` run measured.

    Attributes
    ----------
    scenario : str
    teach : TeachRun
    trials : list of Trial
    summary : Summary
    route_bytes : int
        Size of the route file (``to_dict`` adds ``bytes_per_segment``, per mean segments per
        path as ``gisthoming info`` counts it, and ``bytes_per_m``, per metre of the taught
        path).
    settings : dict
        What was run (seed, offsets, noise, camera, repeat options).
    teach_timing, repeat_timing : Timing
    ending : str or None
        What lies around the route's end in a built-in scenario
        (:data:`gisthoming.sim.worlds.ENDINGS`); None for a user's world.
    method : str
        The method repeated: ``gisthoming``, ``thesis`` (``Config.thesis()``) or a baseline
        (:data:`gisthoming.baselines.METHODS`; its stored views count as segments).
    repeat_wall_s : float or None
        Wall-clock seconds of all repeats (less than the trials' own seconds when they ran in
        parallel).
    taught_route : Route or None
        The route as taught, before it was saved and loaded (``teach.route``, what the trials
        repeated): saved again it is the file the trials loaded, ``route_bytes`` long; a
        loaded route saved again is rounded twice.
    """

    scenario: str
    teach: TeachRun
    trials: list[Trial]
    summary: Summary
    route_bytes: int
    settings: dict[str, Any] = field(default_factory=dict)
    teach_timing: Timing = field(default_factory=Timing)
    repeat_timing: Timing = field(default_factory=Timing)
    ending: str | None = None
    repeat_wall_s: float | None = None
    method: str = "gisthoming"
    taught_route: Route | None = None

    @property
    def segments_per_path(self) -> list[int]:
        """Segments of each path (a baseline's stored views, as one path)."""
        if self.teach.baseline is not None:
            return [load(self.teach.baseline).n_places]
        return list(self.teach.route.segments)

    @property
    def segments(self) -> int:
        """Segments of the route (median over paths)."""
        return int(np.median(self.segments_per_path))

    def to_dict(self, *, per_trial: bool = True) -> dict[str, Any]:
        """JSON-ready summary (the ``--json`` output)."""
        length = self.teach.length_m
        segments = self.segments_per_path
        finish_short = self.summary.finish_short_max_m
        repeat_ms = self.repeat_timing.per_frame_ms()
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "method": self.method,
            "ending": self.ending,
            "trials": self.summary.trials,
            "successes": self.summary.successes,
            "success_rate": round(self.summary.success_rate, 4),
            "cross_track_mean_m": round(self.summary.cross_track_mean_m, 4),
            "cross_track_max_m": round(self.summary.cross_track_max_m, 4),
            "goal_error_m": round(self.summary.goal_error_m, 4),
            "finish_short_max_m": None if finish_short is None else round(finish_short, 4),
            "early_finishes": self.summary.early_finishes,
            "route_bytes": self.route_bytes,
            "bytes_per_segment": round(self.route_bytes / (sum(segments) / len(segments)), 1),
            "segments": self.segments,
            "segments_per_path": segments,
            "path_length_m": round(length, 3),
            "segments_per_m": round(self.segments / length, 3) if length > 0 else None,
            "bytes_per_m": round(self.route_bytes / length, 1) if length > 0 else None,
            "teach_frames": self.teach.timing.frames,
            "teach_collisions": self.teach.collisions,
            # The repeat loop's milliseconds per frame in gisthoming and in the renderer.
            "gisthoming_ms_per_frame": round(repeat_ms["gisthoming_ms"], 3),
            "render_ms_per_frame": round(repeat_ms["render_ms"], 3),
            "timing": {
                "teach": _timing_dict(self.teach_timing),
                "repeat": _timing_dict(self.repeat_timing),
                "repeat_wall_seconds": (None if self.repeat_wall_s is None
                                        else round(self.repeat_wall_s, 3)),
            },
            "settings": self.settings,
        }
        lost = lost_summary(self.trials)
        if lost is not None:
            out["lost"] = lost
            out.update({k: lost[k] for k in LOST_KEYS})
        if per_trial:
            out["per_trial"] = [
                {"trial": t.index, "start": {"x": round(t.start.x, 4), "y": round(t.start.y, 4),
                                             "yaw_deg": round(float(np.degrees(t.start.yaw)), 3)},
                 "collisions": t.collisions, "fps": round(t.timing.fps, 2),
                 "actions": dict(t.actions), **t.score.to_dict(),
                 **({} if t.relocation is None else {"localization": t.relocation.to_dict()})}
                for t in self.trials
            ]
        return out


#: The lost-robot figures also given at the top level of ``--json``.
LOST_KEYS = ("kidnap_detected_rate", "detect_frames_median", "relocalize_frames_median",
             "false_lost_rate")


def lost_summary(trials: Sequence[Trial]) -> dict[str, Any] | None:
    """The lost-robot figures over trials (None: no trial kept a progress belief).

    ``kidnap_detected_rate`` (share of kidnapped trials that went ``lost`` or
    ``relocalizing`` after the kidnap), ``detect_frames_median``, ``relocalized_rate`` and
    ``relocalize_frames_median`` (kidnapped or started anywhere: frames until the belief was
    within 1 m of the truth for good), ``false_lost_rate`` (share of trials held lost while
    their belief was right). Medians over the trials that have the figure; None where none.
    """
    relocs = [t.relocation for t in trials if t.relocation is not None]
    if not relocs:
        return None
    kidnapped = [r for r in relocs if r.kidnapped_at is not None]
    anywhere = bool(trials) and any(r.kidnapped_at is None and r.relocalize_frames is not None
                                    for r in relocs)
    searched = kidnapped or ([r for r in relocs] if anywhere else [])

    def median(values: list[int]) -> float | None:
        return float(np.median(values)) if values else None

    detected = [r.detect_frames for r in kidnapped if r.detect_frames is not None]
    found = [r.relocalize_frames for r in searched if r.relocalize_frames is not None]
    return {
        "kidnap_detected_rate": (round(len(detected) / len(kidnapped), 4) if kidnapped
                                 else None),
        "detect_frames_median": median(detected),
        "relocalized_rate": round(len(found) / len(searched), 4) if searched else None,
        "relocalize_frames_median": median(found),
        "false_lost_rate": round(sum(r.false_lost for r in relocs) / len(relocs), 4),
        "states": {k: sum(r.states.get(k, 0) for r in relocs)
                   for k in ("tracking", "uncertain", "lost", "relocalizing")},
    }


def _timing_dict(t: Timing) -> dict[str, Any]:
    ms = t.per_frame_ms()
    return {"frames": t.frames, "seconds": round(t.total_s, 3), "fps": round(t.fps, 2),
            **{k: round(v, 3) for k, v in ms.items()}}


def run_experiment(
    teach_scene: SceneSource,
    repeat_scene: SceneSource,
    *,
    trials: int = 20,
    seed: int = 0,
    config: Config | None = None,
    trial: TrialConfig | None = None,
    repeat: RepeatConfig | None = None,
    progress: ProgressFactory | None = None,
    watch: Callable[[Route, np.ndarray[Any, np.dtype[np.float64]]], Sequence[Observer]]
    | None = None,
    ending: str | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    method: str = "gisthoming",
    baseline: BaselineTeacher | None = None,
    teach_jobs: int | None = None,
) -> Report:
    """Teach ``teach_scene`` once and repeat it ``trials`` times in ``repeat_scene``.

    Parameters
    ----------
    teach_scene, repeat_scene : SceneSource
    trials : int
        At least 1.
    seed : int
    config : Config, optional
        gisthoming's configuration for teaching.
    trial : TrialConfig, optional
    repeat : RepeatConfig, optional
        Overrides the route's repeat settings.
    progress : callable, optional
        ``progress(total, description)`` returns a tqdm-like bar (context manager).
    watch : callable, optional
        ``watch(route, trajectory)`` (the taught route and its ground-truth poses
        ``(x, y, yaw)``, shape (n_frames, 3)) returns the observer(s) of the first trial's
        robot loop (e.g. a :class:`~gisthoming.dashboard.DashboardRecorder` or a
        :class:`~gisthoming.viewer.RerunViewer`).
    ending : str, optional
        The route ending the scenes were built with (:func:`builtin_scenes`), for the report;
        None for a user's world.
    jobs : int
        Repeat the trials in this many processes (:mod:`gisthoming.sim.parallel`); the
        results are those of a serial run.
    scheduler : str, optional
        Repeat the trials on the Dask cluster at this address instead.
    method : str
        The method's name for the report (``config`` is the thesis's for ``thesis``).
    baseline : BaselineTeacher, optional
        Teach and repeat this baseline method instead of gisthoming (on whole frames).
    teach_jobs : int, optional
        Render the teach run's frames and compute their gist maps in this many processes
        (:func:`~gisthoming.sim.runs.teach_run`; default ``jobs``); the route is that of a
        serial run.
    """
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    teach_jobs = jobs if teach_jobs is None else teach_jobs
    if jobs < 1 or teach_jobs < 1:
        raise ValueError(f"jobs and teach_jobs must be >= 1, got {jobs} and {teach_jobs}")
    tc = trial or TrialConfig()
    if baseline is not None:
        if watch is not None:
            raise ValueError("a baseline method's trials are not watched (no video or view)")
        tc = dataclasses.replace(tc, render_band=False)  # the baselines use whole frames
    cfg = config or Config()
    with Simulator(teach_scene, tc.camera, rows=render_rows(tc, cfg.image)) as sim:
        expected = int(Polyline(teach_scene.waypoints).length * tc.camera.rate_hz / tc.teach_speed)
        bar = progress(expected, "teach") if progress else None
        try:
            taught = teach_run(sim, cfg, tc, seed=seed, progress=bar, baseline=baseline,
                               jobs=teach_jobs)
        finally:
            if bar is not None:
                bar.close()
    # Every trial repeats the route as saved and loaded, as a robot would.
    as_taught = taught.route
    stored, n_bytes = saved_route(as_taught)
    taught = dataclasses.replace(taught, route=stored)
    if taught.baseline is not None:
        n_bytes = len(taught.baseline)
    observers = list(watch(taught.route, taught.trajectory)) if watch is not None else []
    rows = render_rows(tc, taught.route.config.image)
    results: list[Trial] = []
    repeat_timing = Timing()
    t_repeats = time.perf_counter()
    if jobs > 1 or scheduler is not None:
        # Trial 0 runs here when it is watched (its observers live in this process).
        here = [0] if observers else []
        job = TrialJob(repeat_scene, taught, tc, seed, repeat, rows)
        bar = progress(trials, "repeats") if progress else None
        try:
            with ParallelTrials(job, range(len(here), trials), jobs=max(1, jobs - len(here)),
                                scheduler=scheduler) as pool:
                if here:
                    with (Simulator(repeat_scene, tc.camera, rows=rows) as sim,
                          _shown(repeat_scene, tc, rows, observers) as shown):
                        results.append(repeat_trial(sim, taught, tc, index=0, seed=seed,
                                                    repeat=repeat, observers=shown))
                    if bar is not None:
                        bar.update(1)
                for t in pool:
                    results.append(t)
                    if bar is not None:
                        bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        results.sort(key=lambda t: t.index)
    else:
        with (Simulator(repeat_scene, tc.camera, rows=rows) as sim,
              _shown(repeat_scene, tc, rows, observers) as shown):
            for k in range(trials):
                bar = (progress(len(taught.trajectory), f"repeat {k + 1}/{trials}")
                       if progress else None)
                try:
                    results.append(repeat_trial(sim, taught, tc, index=k, seed=seed,
                                                repeat=repeat,
                                                observers=shown if k == 0 else (),
                                                progress=bar))
                finally:
                    if bar is not None:
                        bar.close()
    for t in results:
        repeat_timing.add(t.timing)
    repeat_wall_s = time.perf_counter() - t_repeats
    settings = {
        "seed": seed,
        "teach_lighting": teach_scene.lighting,
        "repeat_lighting": repeat_scene.lighting,
        "trial": _plain(dataclasses.asdict(tc)),
        "paths": list(taught.route.config.teach.path_offsets),
        "repeat": _plain(dataclasses.asdict(repeat or taught.route.config.repeat)),
        "jobs": 1 if scheduler is not None else jobs,
        "teach_jobs": teach_jobs,
        "scheduler": scheduler,
    }
    if taught.baseline is not None:
        settings["baseline"] = unpack(taught.baseline)[1]
        compact = getattr(load(taught.baseline), "compact_bytes", None)
        if compact is not None:  # bearnav: its map in a leaner format than its own
            settings["baseline_compact_bytes"] = compact()
    return Report(
        scenario=teach_scene.name, ending=ending, teach=taught, trials=results,
        summary=summarize([t.score for t in results]),
        route_bytes=n_bytes, settings=settings,
        teach_timing=taught.timing, repeat_timing=repeat_timing, repeat_wall_s=repeat_wall_s,
        method=method, taught_route=as_taught,
    )


@contextmanager
def _shown(scene: SceneSource, tc: TrialConfig, rows: tuple[int, int] | None,
           observers: Sequence[Observer]) -> Iterator[Sequence[Observer]]:
    """The watched trial's observers, shown whole frames where the trial renders a band."""
    if not observers or rows is None:
        yield observers
        return
    with Simulator(scene, tc.camera) as whole:
        yield [WholeFrames(whole, observers)]


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else _plain(v) if isinstance(v, dict) else v
            for k, v in d.items()}
