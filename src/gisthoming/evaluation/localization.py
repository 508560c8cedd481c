"""Localization accuracy of gisthoming and its baselines on a reference/query pair of runs.

A route is taught from the reference frames; every query frame is then localized by each
method, which answers with one *reference frame index* (a segment-based method: the middle
frame of its chosen segment, see :func:`~gisthoming.evaluation.metrics.segment_middle_frames`).

Methods (all in one pass over the query frames):

``gisthoming``
    The route taught with the default :class:`~gisthoming.config.Config` (only the threshold
    may change), repeated by a :class:`~gisthoming.repeat.Repeater` with its defaults. Folders
    of images record no motion, so the Repeater keeps its pace belief
    (``repeat.progress_belief``, :func:`~gisthoming.progress.pace_filter`): each query frame is
    expected to move about one reference frame, at a pace between 0.8x and 1.25x (by default)
    that the views estimate along with the place. *Tracking* starts at segment 0; *global*
    starts with the belief spread over the whole route
    (:meth:`~gisthoming.repeat.Repeater.reset` with ``anywhere=True``), so the views must find
    the place. It answers with the reference frame its progress belief places the query at
    (:attr:`~gisthoming.repeat.RepeatResult.place`), so a long segment gets no credit for its
    length.
``eigensegment-k2``, ``eigensegment-k10``, ``eigensegment-k50``
    The views frame by frame, with ``teach.n_components`` = 2, 10, 50 (thesis Fig. 4.3; with
    the default ``n_components = 2``, ``eigensegment-k2`` is the ``gisthoming`` route).
    *Global*: for every path, the query's descriptor at the path's taught window position is
    compared with the eigensegments of **all** segments
    (:func:`~gisthoming.localize.localize_global`). *Tracking*: a Repeater without the pace
    belief (``progress_belief=False``: local window [i-1, i+4], heading search, aligned
    localization, recovery), from segment 0.
``keyframe``
    The default route's keyframes compared directly by cosine similarity
    (:func:`~gisthoming.localize.keyframe_similarity`), arg max; global over all segments,
    tracking within [i-1, i+4] segments around each path's previous answer (no heading search).
``thumbnail-sad``
    The SeqSLAM-style baseline of :mod:`~gisthoming.evaluation.baselines`; tracking within
    reference frames prev-2 .. prev+10 of the previous answer.
``gisthoming-constant-speed``
    Folders of images record no motion, so ``gisthoming`` localizes by the views alone. A robot
    knows how far it drove (``repeat.progress_belief``, :mod:`~gisthoming.progress`). This method
    assumes what such a robot would know if both runs were driven at one constant speed and
    frame rate over the same stretch: the route is taught with one unit of distance per
    reference frame, and every query frame drives ``(N_ref - 1) / (N_query - 1)`` units.
    *Tracking* starts at the first frame; *global* starts with the belief spread over the whole
    route (:meth:`~gisthoming.repeat.Repeater.reset` with ``anywhere=True``), so the views must
    find the place. It is only as good as the assumption: compare it with ``dead-reckoning``.
``dead-reckoning``
    The same assumption without the views: query frame q answers reference frame
    ``round(q (N_ref - 1) / (N_query - 1))`` in tracking; in global (no known start) it answers
    the middle reference frame. What the distance alone explains.

The route is used in memory (float32), not through a (float16) route file.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from gisthoming.config import Config
from gisthoming.eigensegment import reconstruction_similarity
from gisthoming.errors import GisthomingError, RouteError, SourceError
from gisthoming.evaluation import baselines
from gisthoming.evaluation.groundtruth import GroundTruth
from gisthoming.evaluation.metrics import (
    json_safe,
    lower_median,
    median_frame_error,
    recall_at_1,
    segment_middle_frames,
    segment_stats,
    select_methods,
)
from gisthoming.gist import GistExtractor
from gisthoming.heading import path_windows
from gisthoming.localize import keyframe_similarity
from gisthoming.preprocess import working_image
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.sources import ImageFolder, read_image
from gisthoming.teach import Teacher

IntArray = NDArray[np.int64]
ImageList = Sequence[NDArray[np.generic]]
FloatArray = NDArray[np.float32]

DEFAULT_METHOD = "gisthoming"
EIGENSEGMENT_COMPONENTS = {"eigensegment-k2": 2, "eigensegment-k10": 10, "eigensegment-k50": 50}
METHODS = (
    DEFAULT_METHOD,
    *EIGENSEGMENT_COMPONENTS,
    "keyframe",
    "thumbnail-sad",
    "gisthoming-constant-speed",
    "dead-reckoning",
)
SUMMARY_KEYS = (
    "recall_at_1_global",
    "recall_at_1_tracking",
    "median_frame_error_global",
    "median_frame_error_tracking",
    "segments",
    "median_segment_frames",
)
OUTPUT_FORMAT = "gisthoming-localization-evaluation"


class FolderImages(Sequence[NDArray[np.uint8]]):
    """The images of a folder, read from disk when indexed (not held in memory).

    Parameters
    ----------
    files : sequence of Path
        Image files, all readable (:func:`load_frames` checks them).
    """

    def __init__(self, files: Sequence[Path]) -> None:
        self.files = list(files)

    def __len__(self) -> int:
        return len(self.files)

    @overload
    def __getitem__(self, index: int) -> NDArray[np.uint8]: ...

    @overload
    def __getitem__(self, index: slice) -> list[NDArray[np.uint8]]: ...

    def __getitem__(self, index: int | slice) -> NDArray[np.uint8] | list[NDArray[np.uint8]]:
        if isinstance(index, slice):
            return [read_image(f) for f in self.files[index]]
        return read_image(self.files[index])


@dataclass(frozen=True)
class Frames:
    """The frames of one run.

    Attributes
    ----------
    images : sequence of ndarray, each (H, W) or (H, W, 3) uint8
        A list, or :class:`FolderImages` (read from disk on use, so a run of thousands of
        frames does not fill the memory).
    names : list of str
        File names, in the order used (natural name order).
    description : str
    """

    images: Sequence[NDArray[np.uint8]]
    names: list[str]
    description: str

    def __len__(self) -> int:
        return len(self.images)


def load_frames(folder: str | Path, what: str = "images") -> Frames:
    """The images of a folder (natural name order), each read once now to check it.

    Only the file list is kept: the images are read again when used (:class:`FolderImages`).

    Parameters
    ----------
    folder : str or Path
    what : str
        What the folder is (``"reference"``, ``"query"``), for error messages.

    Raises
    ------
    SourceError
        Missing folder, not a folder, no images, or an unreadable image (one line, naming it).
    """
    try:
        source = ImageFolder(folder)
        with source:
            names = [f.name for f in source]  # reads (and checks) every image
    except SourceError as exc:
        raise SourceError(f"{what}: {exc}") from exc
    return Frames(FolderImages(source.files), names, source.description)


@dataclass
class MethodResult:
    """One method's answers for every query frame.

    Attributes
    ----------
    name : str
    global_answers, tracking_answers : ndarray of int64, shape (N_query,)
        Answered reference frame of every query frame (scored or not).
    segments : int
        Segments it chooses among (median over paths; reference frames for frame-based
        methods).
    median_segment_frames : float
        Median segment length in reference frames (1 for frame-based methods).
    tracking_states : list of str or None
        The localization state at every query frame in tracking (``gisthoming``, whose
        Repeater keeps one, :mod:`gisthoming.lost`); None for the others.
    """

    name: str
    global_answers: IntArray
    tracking_answers: IntArray
    segments: int
    median_segment_frames: float
    tracking_states: list[str] | None = None

    def summary(self, gt: GroundTruth) -> dict[str, float | int]:
        """The metrics over the scored queries of ``gt`` (keys :data:`SUMMARY_KEYS`)."""
        g, t = self.global_answers[gt.query], self.tracking_answers[gt.query]
        return {
            "recall_at_1_global": recall_at_1(g, gt.first, gt.last),
            "recall_at_1_tracking": recall_at_1(t, gt.first, gt.last),
            "median_frame_error_global": median_frame_error(g, gt.first, gt.last),
            "median_frame_error_tracking": median_frame_error(t, gt.first, gt.last),
            "segments": self.segments,
            "median_segment_frames": self.median_segment_frames,
        }


@dataclass
class SegmentCurves:
    """Thesis Fig. 4.2 for one query frame on the centre path.

    Attributes
    ----------
    query : int
        The query frame.
    reconstruction : dict of str to ndarray, each shape (S,)
        Reconstruction similarity of every segment, per eigensegment method.
    keyframe : ndarray, shape (S,)
        Cosine similarity to every keyframe.
    correct : ndarray of bool, shape (S,)
        Segments holding at least one ground-truth reference frame of the query.
    """

    query: int
    reconstruction: dict[str, NDArray[np.float64]]
    keyframe: NDArray[np.float64]
    correct: NDArray[np.bool_]


@dataclass
class LocalizationEvaluation:
    """Everything one evaluation produced.

    Attributes
    ----------
    dataset, settings : dict
        JSON-ready descriptions of the runs and of how each method was run.
    ground_truth : GroundTruth
    methods : dict of str to MethodResult
        In the order of :data:`METHODS`.
    similarity : ndarray of float32, shape (N_query, N_reference)
        ``gisthoming`` global reconstruction similarity of the centre path, each reference
        frame given its segment's value (NaN for blank reference frames).
    curves : SegmentCurves or None
        Fig. 4.2 data for the middle scored query.
    elapsed_s : float
        Wall time of the evaluation.
    """

    dataset: dict[str, Any]
    settings: dict[str, Any]
    ground_truth: GroundTruth
    methods: dict[str, MethodResult]
    similarity: NDArray[np.float32]
    curves: SegmentCurves | None = None
    elapsed_s: float = 0.0
    timings_s: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, float | int]]:
        """Metrics of every method (see :meth:`MethodResult.summary`)."""
        return {n: m.summary(self.ground_truth) for n, m in self.methods.items()}

    def to_json(self) -> dict[str, Any]:
        """``{"dataset", "settings", "methods"}``: what ``--json`` prints."""
        return {
            "dataset": self.dataset,
            "settings": self.settings,
            "methods": json_safe(self.summary()),
        }

    def to_output(self) -> dict[str, Any]:
        """The self-describing record ``--output`` writes: summary plus per-query answers."""
        q = self.ground_truth.query
        return {
            "format": OUTPUT_FORMAT,
            "version": 1,
            "description": (
                "Localization of each query frame by each method: answers are 0-based "
                "reference frame indices (natural name order) for every query frame; a query "
                "is correct when its answer lies in ref_first..ref_last of the ground truth. "
                "Summary metrics are over the scored queries only."
            ),
            "dataset": self.dataset,
            "settings": self.settings,
            "ground_truth": self.ground_truth.to_dict(),
            "answers": {
                name: {
                    "global": m.global_answers.tolist(),
                    "tracking": m.tracking_answers.tolist(),
                    "correct_global": _correct(m.global_answers[q], self.ground_truth),
                    "correct_tracking": _correct(m.tracking_answers[q], self.ground_truth),
                }
                for name, m in self.methods.items()
            },
            "methods": json_safe(self.summary()),
            "elapsed_s": round(self.elapsed_s, 3),
        }

    def table(self) -> str:
        """A human-readable table, one line per method."""
        rows = [
            ("method", "segments", "med seg", "R@1 glob", "R@1 track", "err glob", "err track")
        ]
        for name, s in self.summary().items():
            rows.append((
                name,
                str(s["segments"]),
                f"{s['median_segment_frames']:.1f}",
                f"{s['recall_at_1_global']:.3f}",
                f"{s['recall_at_1_tracking']:.3f}",
                f"{s['median_frame_error_global']:.1f}",
                f"{s['median_frame_error_tracking']:.1f}",
            ))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines = [
            "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(
                zip(r, widths, strict=True)))
            for r in rows
        ]
        d = self.dataset
        head = (
            f"localization: reference {d['reference']}, query {d['query']}\n"
            f"ground truth {d['ground_truth']}: {d['queries_scored']} queries scored; "
            f"threshold {self.settings['threshold_rad']} rad, {self.settings['n_paths']} paths "
            f"(answer = lower median over paths); {self.elapsed_s:.1f} s"
        )
        foot = (
            "segments / med seg: candidates each method chooses among and their median length "
            "in reference frames; err: median frames to the nearest correct reference frame"
        )
        return "\n".join([head, *lines, foot])


def _correct(answers: IntArray, gt: GroundTruth) -> list[bool]:
    return [bool(v) for v in (answers >= gt.first) & (answers <= gt.last)]


@dataclass
class _RouteRun:
    """One taught route and the per-path answers accumulated over the query frames."""

    name: str
    route: Route
    repeater: Repeater
    middles: list[IntArray]  # per path, shape (S_p,): reference frame of each segment's middle
    used: IntArray  # reference frame of each taught frame
    global_answers: list[list[int]] = field(default_factory=list)  # per query: per path
    tracking_answers: list[list[int]] = field(default_factory=list)


def _teach_all(
    images: ImageList, configs: Sequence[tuple[Config, bool]], *, thumbs: bool = False
) -> tuple[list[tuple[Route, IntArray]], FloatArray | None]:
    """Teach one route per configuration in one pass over the images.

    Each configuration comes with ``timeline``: record a constant speed of one unit of distance
    per reference frame. Returns every route with the reference index of each taught
    (non-blank) frame, and the images' thumbnails (``thumbs``; shape (N, P)) or None.
    """
    teachers = [Teacher(cfg) for cfg, _ in configs]
    used: list[list[int]] = [[] for _ in configs]
    small: list[FloatArray] = []
    for i, im in enumerate(images):
        for (_, timeline), teacher, u in zip(configs, teachers, used, strict=True):
            step = teacher.add(im, timestamp=float(i) if timeline else None,
                               forward_speed=1.0 if timeline else None)
            if not step.blank:
                u.append(i)
        if thumbs:
            small.append(baselines.thumbnail(im).ravel())
    out = []
    for teacher, u in zip(teachers, used, strict=True):
        try:
            route = teacher.finish()
        except RouteError as exc:
            raise RouteError(f"reference: {exc}") from exc
        out.append((route, np.asarray(u, dtype=np.int64)))
    return out, (np.stack(small).astype(np.float32) if thumbs else None)


def _route_run(name: str, route: Route, used: IntArray, config: Config | None = None
               ) -> _RouteRun:
    middles = [used[segment_middle_frames(p.start_frames, p.frame_counts)] for p in route.paths]
    repeat = None if config is None else config.repeat
    return _RouteRun(name, route, Repeater(route, repeat=repeat), middles, used)


def evaluate_localization(
    reference: Frames,
    query: Frames,
    ground_truth: GroundTruth,
    *,
    threshold_rad: float | None = None,
    config: Config | None = None,
    methods: Sequence[str] | None = None,
    progress: bool = False,
) -> LocalizationEvaluation:
    """Run every method of :data:`METHODS` on the query frames.

    Parameters
    ----------
    reference, query : Frames
        The reference run (taught) and the query run (localized), N_ref and N_query frames.
    ground_truth : GroundTruth
        Checked against N_query and N_ref (see :mod:`~gisthoming.evaluation.groundtruth`).
    threshold_rad : float, optional
        ``teach.threshold_rad`` of every taught route (default: the Config's, 0.1 rad).
    config : Config, optional
        What every method starts from (default ``Config()``); the methods then change only
        what they name (``teach.n_components``, ``repeat.progress_belief``).
    methods : sequence of str, optional
        Names from :data:`METHODS` to run and report (default: all); the others are not
        computed.
    progress : bool
        Show a progress bar over the query frames on stderr.

    Returns
    -------
    LocalizationEvaluation

    Raises
    ------
    GisthomingError
        Empty runs, a ground truth that does not fit them, a bad threshold, an unknown
        method, or no usable (non-blank) reference frame.
    """
    start = time.perf_counter()
    try:
        chosen = select_methods(methods, METHODS)
    except ValueError as exc:
        raise GisthomingError(str(exc)) from None
    n_ref, n_query = len(reference), len(query)
    if n_ref == 0 or n_query == 0:
        raise GisthomingError("reference and query runs need at least one frame each")
    gt = ground_truth
    if len(gt) == 0 or int(gt.query.max()) >= n_query or int(gt.last.max()) >= n_ref:
        raise GisthomingError(
            f"ground truth {gt.source} does not fit runs of {n_query} query and {n_ref} "
            "reference frames"
        )
    base = Config() if config is None else config
    if threshold_rad is not None:
        base = base.replace(**{"teach.threshold_rad": float(threshold_rad)})
    timings: dict[str, float] = {}

    # Teach one route per number of components (the default's k is reused, not re-taught),
    # and the constant-speed route, in one pass over the reference frames.
    t0 = time.perf_counter()
    wanted_k = {k for name, k in EIGENSEGMENT_COMPONENTS.items() if name in chosen}
    ks = sorted({base.teach.n_components, *wanted_k})
    constant_speed = "gisthoming-constant-speed" in chosen
    thumbs = "thumbnail-sad" in chosen
    configs = [(base.replace(**{"teach.n_components": k}), False) for k in ks]
    if constant_speed:
        configs.append((base, True))
    routes, ref_thumbs = _teach_all(reference.images, configs, thumbs=thumbs)
    taught: dict[int, tuple[Route, IntArray]] = dict(zip(ks, routes, strict=False))
    timings["teach"] = time.perf_counter() - t0
    default_k = base.teach.n_components
    frame_by_frame = base.replace(**{"repeat.progress_belief": False})
    droute, dused = taught[default_k]
    runs = [_route_run(name, *taught[k], frame_by_frame)
            for name, k in EIGENSEGMENT_COMPONENTS.items() if k in taught]
    # The run whose single-frame similarities make the similarity image (the default k).
    default = next((r for r in runs if r.route is droute), None)
    if default is None:  # a configured k that no eigensegment method uses: not reported
        default = _route_run(f"eigensegment-k{default_k}", droute, dused, frame_by_frame)
        runs.append(default)
    # gisthoming: the default Repeater with its pace belief, from segment 0 and from anywhere.
    gm_run = _route_run(DEFAULT_METHOD, droute, dused)
    gm_global = Repeater(droute)
    gm_global.reset(anywhere=True)
    # The constant-speed assumption: one unit of distance per reference frame, and this many
    # units per query frame.
    rate = (n_ref - 1) / max(1, n_query - 1)
    cs_route, cs_used = routes[-1] if constant_speed else (droute, dused)
    cs_run = _route_run("gisthoming-constant-speed", cs_route, cs_used)
    cs_global = Repeater(cs_route)
    cs_global.reset(anywhere=True)
    belief_runs = [
        (run, rep, answers, travelled)
        for run, rep, answers, travelled in (
            (gm_run, gm_run.repeater, gm_run.tracking_answers, 1.0),
            (gm_run, gm_global, gm_run.global_answers, 1.0),
            (cs_run, cs_run.repeater, cs_run.tracking_answers, rate),
            (cs_run, cs_global, cs_run.global_answers, rate),
        )
        if run.name in chosen
    ]
    paths = droute.paths
    centre = len(paths) // 2

    cfg = droute.config
    extractor = GistExtractor(cfg.image, cfg.gist, cfg.teach.window[1])
    t = cfg.teach
    windows = path_windows(cfg.image.width, t.window[0], t.path_offsets, None)  # as taught
    behind, ahead = cfg.repeat.window_behind, cfg.repeat.window_ahead

    # Reference frame -> its segment on the centre path (for the similarity image).
    seg_of_ref = np.full(n_ref, -1, dtype=np.int64)
    seg_of_ref[dused] = (
        np.searchsorted(paths[centre].start_frames, np.arange(dused.size), side="right") - 1
    )
    kf_global: list[list[int]] = []
    kf_tracking: list[list[int]] = []
    kf_prev = [0] * len(paths)
    th_global: list[int] = []
    th_tracking: list[int] = []
    th_prev = 0
    similarity = np.full((n_query, n_ref), np.nan, dtype=np.float32)
    curve_query = int(gt.query[len(gt) // 2])
    curves: SegmentCurves | None = None
    gm_states: list[str] = []

    from tqdm import tqdm

    t0 = time.perf_counter()
    bar = tqdm(query.images, desc="evaluate", unit="frame", disable=not progress or None,
               file=sys.stderr, dynamic_ncols=True, leave=False)
    for qi, image in enumerate(bar):
        working, crop = working_image(image, cfg.image)
        maps = extractor.maps(working)
        descriptors = [maps.descriptor(w.left, w.width) for w in windows]
        # Eigensegment methods: global over all segments, and tracking with a Repeater.
        for run in runs:
            if run.name not in chosen and run is not default:
                continue
            sims = [
                reconstruction_similarity(d, p.means, p.components)
                for d, p in zip(descriptors, run.route.paths, strict=True)
            ]
            run.global_answers.append(
                [int(m[int(np.argmax(s))]) for m, s in zip(run.middles, sims, strict=True)]
            )
            if run.name in chosen:
                result = run.repeater.step_maps(maps, crop, image_width=int(image.shape[1]))
                run.tracking_answers.append(
                    [int(m[r.segment]) for m, r in zip(run.middles, result.paths, strict=True)]
                )
            if run is default:
                valid = seg_of_ref >= 0
                similarity[qi, valid] = sims[centre][seg_of_ref[valid]]
        # gisthoming: about one reference frame per query frame, at the pace it believes.
        # Constant speed: the same Repeater on a route taught with a timeline, told how far
        # each query frame drove.
        for run, rep, answers, travelled in belief_runs:
            res = rep.step_maps(maps, crop, image_width=int(image.shape[1]),
                                travelled=0.0 if qi == 0 else travelled)
            if rep is gm_run.repeater:
                gm_states.append(res.state)
            if res.place is not None:  # the belief's taught frame
                answers.append([int(run.used[res.place])] * len(res.paths))
            else:
                answers.append([int(m[r.segment]) for m, r in zip(run.middles, res.paths,
                                                                  strict=True)])
        # Keyframes: global and within [i - behind, i + ahead] of the previous answer.
        kf_sims = [keyframe_similarity(d, p) for d, p in zip(descriptors, paths, strict=True)]
        kf_global.append(
            [int(m[int(np.argmax(s))]) for m, s in zip(default.middles, kf_sims, strict=True)]
        )
        for p, s in enumerate(kf_sims):
            lo, hi = max(0, kf_prev[p] - behind), min(s.size, kf_prev[p] + ahead + 1)
            kf_prev[p] = lo + int(np.argmax(s[lo:hi]))
        kf_tracking.append([int(default.middles[p][i]) for p, i in enumerate(kf_prev)])
        # Thumbnails: global and within prev - 2 .. prev + 10 reference frames.
        if ref_thumbs is not None:
            dist = baselines.sad(baselines.thumbnail(image).ravel(), ref_thumbs)
            th_global.append(baselines.best_match(dist))
            th_prev = baselines.best_match(dist, th_prev)
            th_tracking.append(th_prev)
        if qi == curve_query:
            curves = _curves(qi, descriptors[centre], runs, kf_sims[centre], dused, gt, centre)
    bar.close()
    timings["query"] = time.perf_counter() - t0

    results: dict[str, MethodResult] = {}
    for run in [gm_run, *runs, cs_run]:
        if run.name not in chosen:
            continue
        n_seg, med = segment_stats([p.frame_counts for p in run.route.paths])
        results[run.name] = MethodResult(
            run.name,
            lower_median(np.asarray(run.global_answers).T),
            lower_median(np.asarray(run.tracking_answers).T),
            n_seg,
            med,
            gm_states if run is gm_run else None,
        )
    n_seg, med = segment_stats([p.frame_counts for p in paths])
    results["keyframe"] = MethodResult(
        "keyframe", lower_median(np.asarray(kf_global).T), lower_median(np.asarray(kf_tracking).T),
        n_seg, med,
    )  # fmt: skip
    if thumbs:
        results["thumbnail-sad"] = MethodResult(
            "thumbnail-sad", np.asarray(th_global, dtype=np.int64),
            np.asarray(th_tracking, dtype=np.int64), n_ref, 1.0,
        )  # fmt: skip
    results["dead-reckoning"] = MethodResult(
        "dead-reckoning", np.full(n_query, (n_ref - 1) // 2, dtype=np.int64),
        np.rint(np.arange(n_query) * rate).astype(np.int64), n_ref, 1.0,
    )  # fmt: skip
    methods_out = {name: results[name] for name in chosen}

    dataset = {
        "reference": reference.description,
        "query": query.description,
        "n_reference": n_ref,
        "n_query": n_query,
        "reference_blank_frames": int(n_ref - dused.size),
        "ground_truth": gt.source,
        "queries_scored": len(gt),
    }
    settings = {
        "threshold_rad": cfg.teach.threshold_rad,
        "n_paths": len(paths),
        "path_offsets_px": list(cfg.teach.path_offsets),
        "segments_per_path": list(droute.segments),
        "answer": "lower median over paths of each path's answered reference frame; a segment "
        "answers with its middle frame (start + (count - 1) // 2)",
        "global": "eigensegment methods, keyframe, thumbnail-sad: all segments (or reference "
        "frames) compared, frame by frame; eigensegments with the query's descriptor at each "
        "path's taught window position",
        "gisthoming": "gisthoming.repeat.Repeater with its defaults and its pace belief "
        "(repeat.progress_belief: one reference frame per query frame at a pace of "
        f"1/{cfg.repeat.pace_range:g} to {cfg.repeat.pace_range:g} estimated from the views, "
        f"pace_change {cfg.repeat.pace_change:g}); tracking "
        "from segment 0, global from the belief spread over the whole route "
        "(reset(anywhere=True))",
        "tracking": {
            "eigensegment methods": "gisthoming.repeat.Repeater with progress_belief=false from "
            f"segment 0 (local window [i-{behind}, i+{ahead}], "
            f"localization={cfg.repeat.localization})",
            "keyframe": f"arg max over segments [i-{behind}, i+{ahead}] around each path's "
            "previous answer, from segment 0",
            "thumbnail-sad": f"arg min over reference frames prev-{baselines.TRACK_BEHIND} .. "
            f"prev+{baselines.TRACK_AHEAD}, from frame 0",
            "gisthoming-constant-speed": "Repeater with the progress belief from the first "
            f"frame, told {rate:.6g} reference frames of distance per query frame",
            "dead-reckoning": f"round(q * {rate:.6g})",
        },
        "global_constant_speed": "the same Repeater with the belief spread over the whole "
        "route at the first query frame (reset(anywhere=True)); dead-reckoning answers the "
        "middle reference frame",
        "constant_speed_assumption": "both runs driven at one constant speed and frame rate "
        "over the same stretch: (N_ref - 1) / (N_query - 1) reference frames per query frame",
        "n_components": {DEFAULT_METHOD: default_k, **EIGENSEGMENT_COMPONENTS},
        "thumbnail": {
            "size": list(baselines.THUMBNAIL_SIZE),
            "patch": baselines.PATCH,
            "grey": "channel mean",
            "resize": "cv2.INTER_AREA",
            "distance": "sum of absolute differences",
        },
        "methods": chosen,
        "route_precision": "float32 in memory (no route file)",
        "config": cfg.to_dict(),
    }
    elapsed = time.perf_counter() - start
    return LocalizationEvaluation(
        dataset, settings, gt, methods_out, similarity, curves, elapsed, timings
    )


def _curves(
    qi: int,
    descriptor: NDArray[np.float32],
    runs: list[_RouteRun],
    keyframe_sims: NDArray[np.float64],
    used: IntArray,
    gt: GroundTruth,
    centre: int,
) -> SegmentCurves:
    """Fig. 4.2 data of query ``qi`` on the centre path of every eigensegment route."""
    path = runs[0].route.paths[centre]
    recon = {
        run.name: reconstruction_similarity(
            descriptor, run.route.paths[centre].means, run.route.paths[centre].components
        )
        for run in runs
        if run.route.paths[centre].n_segments == path.n_segments
    }
    row = int(np.searchsorted(gt.query, qi))
    lo, hi = int(gt.first[row]), int(gt.last[row])
    ends = np.append(path.start_frames[1:], used.size) - 1  # last taught frame of each segment
    first_ref, last_ref = used[path.start_frames], used[ends]
    correct = (first_ref <= hi) & (last_ref >= lo)
    return SegmentCurves(qi, recon, keyframe_sims, correct)
