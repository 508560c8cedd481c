"""Repeating a route: progress, heading vs ground truth, control, blank frames, fusion rules."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from gisthoming.config import ControlConfig, RepeatConfig
from gisthoming.control import heading_angle, steer
from gisthoming.heading import HeadingSearch, weighted_mean_offset
from gisthoming.repeat import Repeater, RepeatResult
from gisthoming.route import Route, TaughtMotion
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import Teacher, teach

F_PX = (320 / 2) / math.tan(math.radians(30))  # focal length of the 320-px, 60-degree camera


@pytest.fixture(scope="module")
def route(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> Route:
    return teach(synthetic_runs[0].frames)


def _run(route: Route, frames: list[np.ndarray], **kwargs: object) -> list[RepeatResult]:
    """Replay recorded frames: the recording drove on whatever the Repeater commanded."""
    repeater = Repeater(route, **kwargs)  # type: ignore[arg-type]
    results = []
    for f in frames:
        results.append(repeater.step(f))
        repeater.sent(repeater.config.control.forward_speed)
    return results


@pytest.fixture(scope="module")
def on_teach(route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
             ) -> list[RepeatResult]:
    return _run(route, synthetic_runs[0].frames)


@pytest.fixture(scope="module")
def on_repeat(route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
              ) -> list[RepeatResult]:
    return _run(route, synthetic_runs[1].frames)


def _segments(results: list[RepeatResult], p: int) -> np.ndarray:
    return np.array([r.paths[p].segment for r in results])


def _assert_finite(result: RepeatResult) -> None:
    values = [result.heading_px, result.heading_rad, result.progress, result.confidence,
              result.command.linear, result.command.angular]
    for p in result.paths:
        values += [p.offset_px, p.confidence, p.progress, p.search.weight, p.search.peak]
        assert np.isfinite(p.search.similarity).all()
        assert np.isfinite(p.localization.similarity).all()
    assert np.isfinite(values).all(), values


def test_belief_localization_reports_each_segment_of_its_support(
    route: Route, on_repeat: list[RepeatResult]
) -> None:
    """With the progress belief, each path's Localization holds one similarity per segment
    around the belief's place (the best of the segment's taught frames), the place among them."""
    assert route.paths[0].frame_coefficients is not None
    for r in on_repeat:
        assert r.place is not None
        for p, path in zip(r.paths, route.paths, strict=True):
            loc = p.localization
            place_segment = int(np.searchsorted(path.start_frames, r.place, side="right") - 1)
            assert loc.first <= place_segment < loc.first + loc.similarity.size
            assert loc.first + loc.similarity.size <= path.n_segments
            assert (loc.similarity <= 1.0).all() and (loc.similarity >= -1.0).all()
            assert loc.segment == place_segment == p.segment


def test_repeat_on_teach_frames(route: Route, on_teach: list[RepeatResult]) -> None:
    assert len(on_teach) == route.n_frames
    for p, path in enumerate(route.paths):
        segs = _segments(on_teach, p)
        assert segs[0] == 0
        assert np.diff(segs).min() >= -1, f"path {p} goes back: {segs.tolist()}"
        assert segs[-1] >= path.n_segments - 1 - 2
        assert ((segs >= 0) & (segs < path.n_segments)).all()
    assert on_teach[-1].finished
    heading = np.array([r.heading_px for r in on_teach])
    assert np.median(np.abs(heading)) < 3.0
    for r in on_teach:
        _assert_finite(r)
        assert 0.0 <= r.progress <= 1.0 and 0.0 <= r.confidence <= 1.0


def test_progress_increases_on_teach_frames(route: Route, on_teach: list[RepeatResult]) -> None:
    progress = np.array([r.progress for r in on_teach])
    assert progress[0] <= 1.5 / (route.n_frames - 1)  # the first taught frame, or the next
    assert progress[-1] >= 0.95
    assert np.corrcoef(progress, np.arange(len(progress)))[0, 1] > 0.95


def test_repeat_run_finishes(route: Route, on_repeat: list[RepeatResult]) -> None:
    finished = [r.finished for r in on_repeat]
    assert finished[-1]
    first = finished.index(True)
    assert first > len(on_repeat) // 2  # not finished before having driven most of it
    assert all(finished[first:])  # latched
    for r in on_repeat:
        _assert_finite(r)
        assert not r.blank
        assert 0.0 <= r.progress <= 1.0 and 0.0 <= r.confidence <= 1.0
        assert len(r.paths) == route.n_paths


def test_heading_follows_ground_truth_yaw(
    on_repeat: list[RepeatResult], synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    run = synthetic_runs[1]
    truth = F_PX * np.tan(run.yaw)  # positive yaw = left = scene shifted right
    heading = np.array([r.heading_px for r in on_repeat])
    assert np.corrcoef(heading, truth)[0, 1] > 0.9
    slope = np.polyfit(truth, heading, 1)[0]
    assert slope > 0.5  # the correct sign, and roughly the right size
    # Where the yaw is large the sign is right on every frame (the lateral offset of the run
    # adds a small bias near zero yaw).
    big = np.abs(truth) > 20
    assert big.sum() > 10
    assert (np.sign(heading[big]) == np.sign(truth[big])).all()


def test_angular_velocity_opposes_heading(on_repeat: list[RepeatResult]) -> None:
    control = ControlConfig()
    checked = 0
    for r in on_repeat:
        assert r.heading_rad == pytest.approx(heading_angle(r.heading_px, 320, control))
        if r.finished:
            assert r.command.linear == 0.0 and r.command.angular == 0.0
            continue
        assert r.command.linear == pytest.approx(control.forward_speed)
        assert abs(r.command.angular) <= control.max_angular
        if abs(r.heading_px) > 1.0:
            assert np.sign(r.command.angular) == -np.sign(r.heading_px)
            checked += 1
    assert checked > 20


def test_angular_velocity_is_clipped(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    control = ControlConfig(gain=2.0, max_angular=0.1)
    results = _run(route, synthetic_runs[1].frames[:40], control=control)
    angular = np.array([r.command.angular for r in results if not r.finished])
    assert np.abs(angular).max() == pytest.approx(0.1)
    assert (np.abs(angular) <= 0.1 + 1e-12).all()
    clipped = 0
    for r in results:
        want = -2.0 * r.heading_rad
        if abs(want) > 0.1:
            assert r.command.angular == pytest.approx(math.copysign(0.1, want))
            clipped += 1
        else:
            assert r.command.angular == pytest.approx(want)
    assert clipped > 5


def test_steer() -> None:
    cfg = ControlConfig(gain=1.0, max_angular=0.5, forward_speed=0.2)
    assert steer(0.1, cfg).angular == pytest.approx(-0.1)
    assert steer(-0.1, cfg).angular == pytest.approx(0.1)
    assert steer(3.0, cfg).angular == -0.5
    assert steer(-3.0, cfg).angular == 0.5
    assert steer(0.1, cfg).linear == 0.2
    stop = steer(0.3, cfg, stop=True)
    assert stop.linear == 0.0 and stop.angular == 0.0
    assert heading_angle(320.0, 320, ControlConfig(hfov_deg=60.0)) == pytest.approx(math.pi / 3)


def test_final_approach_slows_down_and_keeps_the_taught_curvature() -> None:
    """Within control.approach_m of the end the speed falls linearly to a quarter; the
    feed-forward turn is curvature times the speed actually sent."""
    from gisthoming.control import APPROACH_SPEED, approach_factor

    cfg = ControlConfig(gain=0.0, forward_speed=0.4, approach_m=0.3)
    assert approach_factor(None, 0.3) == approach_factor(1.0, 0.3) == 1.0
    assert approach_factor(0.0, 0.3) == APPROACH_SPEED == 0.25
    assert approach_factor(0.15, 0.3) == pytest.approx(0.625)
    assert approach_factor(0.0, 0.0) == 1.0  # no final approach (the thesis)
    far, near = steer(0.0, cfg, curvature=0.5), steer(0.0, cfg, curvature=0.5, remaining_m=0.0)
    assert (far.linear, far.angular) == pytest.approx((0.4, 0.2))
    assert (near.linear, near.angular) == pytest.approx((0.1, 0.05))


def test_integral_term_sums_a_standing_heading_error_within_its_limit() -> None:
    from gisthoming.control import MAX_INTEGRAL_RAD, integrate

    cfg = ControlConfig(gain=1.0, integral_s=10.0)
    assert integrate(0.0, 0.05, 1.0, cfg) == pytest.approx(0.005)
    assert integrate(0.0, 0.05, 0.0, cfg) == 0.0
    assert integrate(0.02, 0.05, 1.0, ControlConfig(integral_s=0.0)) == 0.02  # the thesis
    assert integrate(0.0, 5.0, 100.0, cfg) == MAX_INTEGRAL_RAD
    assert integrate(0.0, -5.0, 100.0, cfg) == -MAX_INTEGRAL_RAD
    assert integrate(0.01, math.nan, 1.0, cfg) == 0.01
    assert steer(0.05, cfg, integral_rad=0.02).angular == pytest.approx(-0.07)


def test_repeater_sums_the_heading_error_while_driving_only(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """The same view over and over (a standing heading error), 0.1 s apart: with the integral
    term the turn differs from the thesis's P controller's by gain times the heading errors
    summed over integral_s while the robot is sent forward; stopped, or after a reset, not."""
    frame = synthetic_runs[1].frames[5]

    def run(rep: Repeater, n: int, *, driving: bool = True) -> tuple[np.ndarray, np.ndarray]:
        turn, heading = [], []
        for _ in range(n):
            r = rep.step(frame, stamp=0.1 * rep.frame)
            if not driving:
                rep.sent(0.0)
            turn.append(r.command.angular)
            heading.append(r.heading_rad)
        return np.array(turn), np.array(heading)

    cfg = ControlConfig()
    assert cfg.integral_s == 10.0 and cfg.gain == 1.0
    plain, heading = run(Repeater(route, control=ControlConfig(integral_s=0.0)), 6)
    assert np.abs(heading).min() > 0.01
    pi_rep = Repeater(route)
    pi, _ = run(pi_rep, 6)
    # Frame 0 starts at rest; from frame 1 on each frame adds heading * 0.1 s / 10 s.
    summed = np.concatenate([[0.0], np.cumsum(heading[1:] * 0.1 / 10.0)])
    np.testing.assert_allclose(pi - plain, -summed, atol=1e-9)
    still, _ = run(Repeater(route), 6, driving=False)
    stopped_plain, _ = run(Repeater(route, control=ControlConfig(integral_s=0.0)), 6,
                           driving=False)
    np.testing.assert_allclose(still, stopped_plain, atol=1e-12)
    pi_rep.reset()
    again, _ = run(pi_rep, 6)
    np.testing.assert_allclose(again, pi, atol=1e-12)


def test_confidence_is_relative_to_the_taught_frame_where_the_belief_is(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """With a progress belief each path's confidence is its keyframe search's weight over
    that search's weight on the taught frame at the belief's place (the keyframe's own without
    per-frame contrast, the thesis): taught twice as decisive there, half the confidence."""
    def with_contrast(factor: float | None) -> Route:
        paths = []
        for p in route.paths:
            seg = np.searchsorted(p.start_frames, np.arange(route.n_frames), side="right") - 1
            fc = None if factor is None else (p.contrast[seg] * factor).astype(np.float32)
            paths.append(dataclasses.replace(p, frame_contrast=fc))
        return dataclasses.replace(route, paths=tuple(paths))

    frames = synthetic_runs[1].frames[:8]
    runs = [_run(with_contrast(f), frames) for f in (None, 2.0)]
    checked = 0
    for plain, doubled in zip(*runs, strict=True):
        assert plain.place == doubled.place
        for a, b in zip(plain.paths, doubled.paths, strict=True):
            if a.confidence < 1.0:
                assert b.confidence == pytest.approx(a.confidence / 2)
                checked += 1
    assert checked > 5


def test_frame_curvature_is_the_taught_turn_over_the_speed(route: Route) -> None:
    """Per taught frame, turn rate over speed, averaged over the usable frames nearby; 0 where
    the route recorded no motion."""
    from gisthoming.route import frame_curvature

    n = route.n_frames
    motion = TaughtMotion(np.arange(n) * 0.1, np.full(n, 0.5), np.full(n, 0.25))
    moving = dataclasses.replace(route, motion=motion)
    np.testing.assert_allclose(frame_curvature(moving), 0.5)
    assert not frame_curvature(route).any()
    rate = np.where(np.arange(n) < n // 2, 0.0, 0.5)
    ramp = frame_curvature(dataclasses.replace(route, motion=TaughtMotion(
        motion.timestamps, motion.forward_speed, rate)), smooth=1)
    assert ramp[0] == 0.0 and ramp[-1] == pytest.approx(1.0)
    assert 0.0 < ramp[n // 2] < 1.0  # averaged across the change


def test_black_frame_mid_run(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    frames = synthetic_runs[1].frames
    repeater = Repeater(route)
    before = [repeater.step(f) for f in frames[:30]]
    segments = list(repeater.segments)
    assert segments == [p.segment for p in before[-1].paths]
    black = repeater.step(np.zeros_like(frames[0]))
    assert black.blank and black.confidence == 0.0
    assert black.heading_px == 0.0 and black.command.angular == 0.0
    assert black.command.linear == 0.0  # no information: stop, do not drive on blind
    assert [p.segment for p in black.paths] == segments
    assert repeater.segments == segments
    assert black.frame == 30
    _assert_finite(black)
    json.dumps(black.to_dict(curves=True), allow_nan=False)
    grey = repeater.step(np.full_like(frames[0], 100))
    assert grey.blank and grey.confidence == 0.0 and repeater.segments == segments
    # It carries on afterwards.
    after = [repeater.step(f) for f in frames[30:45]]
    assert not any(r.blank for r in after)
    assert max(r.segment for r in after) > black.segment
    assert after[-1].confidence > 0
    assert after[-1].command.linear > 0


def test_reset(route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    frames = synthetic_runs[0].frames
    repeater = Repeater(route)
    for f in frames[:20]:
        repeater.step(f)
    repeater.reset()
    assert repeater.segments == [0] * route.n_paths and repeater.frame == 0
    repeater.reset(10**6)
    assert repeater.segments == [p.n_segments - 1 for p in route.paths]
    late = Repeater(route, start_segment=5)
    assert late.segments == [5] * route.n_paths


@pytest.mark.parametrize(
    "repeat",
    [
        RepeatConfig(localization="algorithm2"),
        RepeatConfig(progress_belief=False),
        RepeatConfig(fusion="weighted_mean"),
        RepeatConfig(heading_similarity="cosine"),
        RepeatConfig(
            heading_similarity="cosine", fusion="weighted_mean", localization="algorithm2",
            progress_belief=False,
        ),
    ],
    ids=["algorithm2", "no-belief", "mean", "cosine", "thesis"],
)
def test_config_options_run(
    repeat: RepeatConfig, route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    run = synthetic_runs[1]
    if repeat.algorithm2 and not repeat.progress_belief:  # the thesis: its own route too
        from gisthoming.config import Config

        route = teach(synthetic_runs[0].frames, Config().thesis())
    results = _run(route, run.frames, repeat=repeat)
    # Algorithm 2's per-path window placement lets the belief trail the last taught frames
    # by a few frames here, short of the finish distance.
    assert results[-1].finished or (repeat.algorithm2 and repeat.progress_belief)
    for r in results:
        _assert_finite(r)
    heading = np.array([r.heading_px for r in results])
    truth = F_PX * np.tan(run.yaw)
    assert np.corrcoef(heading, truth)[0, 1] > 0.9
    if repeat.algorithm2:
        # Algorithm 2's order: the heading comes from the segment before localization.
        for prev, cur in itertools.pairwise(results):
            assert [p.heading_segment for p in cur.paths] == [p.segment for p in prev.paths]
    else:
        for r in results:
            assert [p.heading_segment for p in r.paths] == [p.segment for p in r.paths]


def test_heading_settings_change_only_the_heading(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """The heading similarity changes the heading; localization, which compares the taught
    frames where the heading puts the route's view, mostly agrees (measured: the same place on
    most frames, 7 frames apart at most)."""
    frames = synthetic_runs[1].frames
    default = _run(route, frames)
    cosine = _run(route, frames, repeat=RepeatConfig(heading_similarity="cosine"))
    places = np.array([[a.place, b.place] for a, b in zip(default, cosine, strict=True)])
    gap = np.abs(places[:, 0] - places[:, 1])
    assert np.median(gap) <= 1 and default[-1].finished and cosine[-1].finished, gap.tolist()
    differ = sum(abs(a.heading_px - b.heading_px) > 0.5
                 for a, b in zip(default, cosine, strict=True))
    assert differ > len(frames) // 4


def test_route_without_heading_templates(synthetic_runs: tuple[SyntheticRun, SyntheticRun]
                                         ) -> None:
    """A route taught with heading_columns=0 (or read from a version-1 file) repeats with its
    keyframes: the same localization as a route with templates; the heading comes from the
    templates where there are any."""
    from gisthoming.config import Config

    frames = synthetic_runs[0].frames
    plain = teach(frames, Config().replace(**{"teach.heading_columns": 0}))
    assert all(p.heading_keyframes is None for p in plain.paths)
    full = teach(frames)
    assert all(
        p.heading_keyframes is not None and p.heading_keyframes.shape == (p.n_segments, 960)
        for p in full.paths
    )
    repeat = synthetic_runs[1].frames[::4]
    a = _run(plain, repeat)
    b = _run(full, repeat)
    from gisthoming.evaluation.heading import without_heading_templates

    # The views' rotation was measured at teach time with the templates' finer columns.
    c = _run(dataclasses.replace(without_heading_templates(full),
                                 view_yaw_px=plain.view_yaw_px), repeat)
    differ = 0
    for ra, rb, rc in zip(a, b, c, strict=True):
        assert [p.segment for p in ra.paths] == [p.segment for p in rb.paths]
        assert ra.heading_px == pytest.approx(rc.heading_px, abs=1e-6)
        differ += abs(ra.heading_px - rb.heading_px) > 1e-3
    assert differ > 0


def test_to_dict(on_repeat: list[RepeatResult]) -> None:
    r = on_repeat[10]
    d = r.to_dict()
    for key in ("frame", "segment", "progress", "heading_px", "angular_velocity", "confidence",
                "finished", "paths"):
        assert key in d
    assert d["frame"] == 10 and d["segment"] == r.segment
    assert d["heading_px"] == pytest.approx(r.heading_px, abs=1e-3)
    assert d["angular_velocity"] == pytest.approx(r.command.angular, abs=1e-6)
    assert len(d["paths"]) == 3 and d["paths"][1]["segment"] == r.paths[1].segment
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text) == d
    curves = on_repeat[-1].to_dict(curves=True)
    json.dumps(curves, allow_nan=False)
    assert len(curves["paths"][0]["similarity"]) == len(curves["paths"][0]["offsets_px"]) > 1


def test_fused_segment_is_median(on_repeat: list[RepeatResult]) -> None:
    for r in on_repeat:
        segs = sorted(p.segment for p in r.paths)
        assert r.segment == segs[1]
        assert r.progress == pytest.approx(np.mean([p.progress for p in r.paths]))


# --- fusion rules on hand-made numbers -------------------------------------------------------


def _search(offset: float, weight: float) -> HeadingSearch:
    return HeadingSearch(np.arange(3), np.zeros(3, np.float32), offset, 0.0, weight, False)


def test_weighted_mean_is_thesis_formula() -> None:
    offsets, weights = [1.0, 2.0, 10.0], [1.0, 1.0, 2.0]
    want = sum(o * w for o, w in zip(offsets, weights, strict=True)) / sum(weights)
    searches = [_search(o, w) for o, w in zip(offsets, weights, strict=True)]
    assert weighted_mean_offset(searches) == pytest.approx(want)
    assert want == pytest.approx(5.75)
    # Negative weights count as zero; all-zero weights give zero.
    assert weighted_mean_offset([_search(4.0, 1.0), _search(-8.0, -1.0)]) == pytest.approx(4.0)
    assert weighted_mean_offset([_search(4.0, 0.0), _search(-8.0, 0.0)]) == 0.0


# --- real corridor data --------------------------------------------------------------------


def _corridor(shared_dir: Callable[..., Path], name: str) -> list[np.ndarray]:
    folder = shared_dir("datasets", "corridor", name)
    frames = [cv2.imread(str(p)) for p in sorted(folder.glob("*.jpg"))]
    assert len(frames) == 111 and all(f is not None for f in frames)
    return frames


@pytest.fixture(scope="module")
def corridor_route(shared_dir: Callable[..., Path]) -> Route:
    return teach(_corridor(shared_dir, "ref"))


@pytest.fixture(scope="module")
def corridor_on_ref(corridor_route: Route, shared_dir: Callable[..., Path]
                    ) -> list[RepeatResult]:
    return _run(corridor_route, _corridor(shared_dir, "ref"))


def test_corridor_ref_on_ref_is_monotonic(
    corridor_route: Route, corridor_on_ref: list[RepeatResult]
) -> None:
    """With the combined curves placing the localization windows, no path steps back."""
    for p in range(corridor_route.n_paths):
        segs = _segments(corridor_on_ref, p)
        assert (np.diff(segs) >= 0).all(), f"path {p}: {segs.tolist()}"


@pytest.mark.xfail(
    strict=True,
    reason="known limitation of fusing the paths' peaks (weighted mean): repeating the taught "
    "corridor frames themselves localizes some paths one segment BACK at a few frames (e.g. "
    "frames 53-54 and 60), where the camera turned sharply between consecutive reference frames",
)
def test_corridor_ref_on_ref_is_monotonic_with_weighted_mean(
    corridor_route: Route, shared_dir: Callable[..., Path]
) -> None:
    results = _run(
        corridor_route, _corridor(shared_dir, "ref"),
        repeat=RepeatConfig(fusion="weighted_mean", progress_belief=False),
    )
    for p in range(corridor_route.n_paths):
        segs = _segments(results, p)
        assert (np.diff(segs) >= 0).all(), f"path {p}: {segs.tolist()}"


def test_corridor_ref_on_ref(corridor_route: Route, corridor_on_ref: list[RepeatResult]) -> None:
    for p, path in enumerate(corridor_route.paths):
        segs = _segments(corridor_on_ref, p)
        assert np.diff(segs).min() >= -1, f"path {p}: {segs.tolist()}"
        assert segs.max() == path.n_segments - 1
        assert segs[-1] >= path.n_segments - 2
    assert corridor_on_ref[-1].finished
    for r in corridor_on_ref:
        _assert_finite(r)


def test_corridor_query(corridor_route: Route, shared_dir: Callable[..., Path]) -> None:
    results = _run(corridor_route, _corridor(shared_dir, "query"))
    for r in results:
        _assert_finite(r)
        assert 0.0 <= r.progress <= 1.0
        assert 0.0 <= r.confidence <= 1.0
    final = results[-1]
    print(
        f"corridor query: final progress {final.progress:.3f}, max "
        f"{max(r.progress for r in results):.3f}, finished {final.finished}, "
        f"segments {[p.segment for p in final.paths]} of {list(corridor_route.segments)}"
    )


def test_corridor_query_reaches_the_end(
    corridor_route: Route, shared_dir: Callable[..., Path]
) -> None:
    """The laterally offset query run is followed to the end, in step with the ground truth.

    The Corridor frames are one place each; the ground truth pairs query q with reference
    q-2..q+2. The belief's place is the reference frame the query matches.
    """
    results = _run(corridor_route, _corridor(shared_dir, "query"))
    assert results[-1].finished
    places = np.array([r.place for r in results])
    err = np.abs(places - np.arange(len(results)))
    assert np.median(err) <= 2, places.tolist()


def test_recovery_is_what_keeps_the_query_on_track(
    corridor_route: Route, shared_dir: Callable[..., Path]
) -> None:
    """With Algorithm 2's localization (independent paths, each at its own offset) a path loses
    its place for good; aligned localization with recovery keeps it (both in the local window,
    without the pace belief)."""
    frames = _corridor(shared_dir, "query")
    on = _run(corridor_route, frames, repeat=RepeatConfig(progress_belief=False))
    off = _run(corridor_route, frames,
               repeat=RepeatConfig(localization="algorithm2", progress_belief=False))
    assert on[-1].progress > off[-1].progress
    assert not off[-1].finished


def test_thesis_algorithm_on_the_taught_frames_runs(
    corridor_route: Route, shared_dir: Callable[..., Path]
) -> None:
    """Algorithm 2 as printed (localization at each path's own offset, heading from the previous
    segment, independent paths) stays available and produces sane output."""
    thesis = corridor_route.config.thesis().repeat
    results = _run(corridor_route, _corridor(shared_dir, "ref"), repeat=thesis)
    for r in results:
        _assert_finite(r)
    assert results[0].paths[0].segment == 0


@pytest.mark.parametrize("localization", ["aligned", "algorithm2"])
def test_a_lost_path_finds_the_others(
    localization: str, route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """Put path 1 far behind the other two; recovery brings it to them, Algorithm 2's
    independent paths do not."""
    frames = synthetic_runs[0].frames
    k = len(frames) - 10
    recover = localization == "aligned"
    rep = Repeater(route, repeat=RepeatConfig(localization=localization,  # type: ignore[arg-type]
                                              progress_belief=False))
    place = [int(np.searchsorted(p.start_frames, k, side="right") - 1) for p in route.paths]
    rep.segments = [place[0], 0, place[2]]
    result = rep.step(frames[k])
    pairs = zip(route.paths, result.paths, strict=True)
    taught = [int(p.start_frames[r.segment]) for p, r in pairs]
    if recover:
        assert abs(taught[1] - k) <= 3
    else:
        assert taught[1] < k - 10


# --- taught motion: curvature feed-forward and rotation prior --------------------------------


def _route_with_motion(frames: list[np.ndarray], rate: float | None, speed: float = 0.3) -> Route:
    teacher = Teacher()
    for k, image in enumerate(frames):
        teacher.add(image, timestamp=0.1 * k if rate is not None else None,
                    forward_speed=speed if rate is not None else None, turn_rate=rate)
    return teacher.finish()


def test_taught_curvature_and_yaw_per_segment(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    from gisthoming.route import segment_curvature, segment_yaw

    route = _route_with_motion(synthetic_runs[0].frames, rate=0.15)
    for p, path in enumerate(route.paths):
        np.testing.assert_allclose(segment_curvature(route, p), 0.5)  # 0.15 rad/s / 0.3 m/s
        np.testing.assert_allclose(segment_yaw(route, p), 0.015 * path.start_frames, atol=1e-12)
    bare = _route_with_motion(synthetic_runs[0].frames, rate=None)
    assert not segment_curvature(bare, 0).any() and not segment_yaw(bare, 0).any()


def test_feedforward_adds_the_taught_turn_and_the_thesis_controller_does_not(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    # Recorded turn rates that the views do not show: without the views' own measure of the
    # rotation the feed-forward is the recorded turn.
    route = dataclasses.replace(_route_with_motion(synthetic_runs[0].frames, rate=0.15),
                                view_yaw_px=None)
    frame = synthetic_runs[0].frames[3]
    with_ff = Repeater(route).step(frame)
    thesis = Repeater(route, control=ControlConfig(feedforward=False)).step(frame)
    assert with_ff.heading_rad == pytest.approx(thesis.heading_rad)
    assert with_ff.command.angular - thesis.command.angular == pytest.approx(0.5 * 0.3, abs=1e-9)
    assert steer(0.0, ControlConfig(), curvature=10.0).angular == ControlConfig().max_angular


def test_thesis_repeater_is_algorithm2_as_printed(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """Config.thesis()'s Repeater gives, frame by frame, the segments and per-path offsets of
    the short algorithm2_step (the thesis's loop body), and the thesis's weighted mean."""
    from gisthoming.heading import HeadingSearcher, weighted_mean_offset
    from gisthoming.preprocess import working_image
    from gisthoming.repeat import algorithm2_step

    thesis = route.config.thesis()
    rep = Repeater(route, repeat=thesis.repeat, control=thesis.control)
    searcher = HeadingSearcher(route, thesis.repeat)
    segments = [0] * route.n_paths
    moved = 0
    for frame in synthetic_runs[1].frames[::2]:
        working, crop = working_image(frame, route.config.image)
        maps = rep.extractor.maps(working)
        printed = algorithm2_step(maps, route, segments, searcher)
        result = rep.step_maps(maps, crop, image_width=frame.shape[1])
        assert [loc.segment for _, loc in printed] == [p.segment for p in result.paths]
        # The same searches in float32 by two code paths: the sub-pixel peak of a flat
        # similarity curve can differ by a thousandth of a pixel.
        for (search, _), path in zip(printed, result.paths, strict=True):
            assert search.offset / crop.scale == pytest.approx(path.offset_px, abs=5e-3)
        fused = weighted_mean_offset([search for search, _ in printed]) / crop.scale
        assert result.heading_px == pytest.approx(fused, abs=5e-3)
        moved += [loc.segment for _, loc in printed] != segments
        segments = [loc.segment for _, loc in printed]
    assert moved > 5


def test_kept_reconstructions_are_the_frames_own(route: Route) -> None:
    """The scorer's kept range of reconstructions gives each frame's own, wherever the frames
    asked for lie against it (inside, past either end, at the route's ends, not contiguous)."""
    from gisthoming.eigensegment import frame_reconstructions

    scorer = Repeater(route).localizer.scorer
    n = route.n_frames
    for p, path in enumerate(route.paths):
        for a, b in [(10, 20), (12, 18), (0, 5), (n - 6, n), (5, 60), (n // 2, n // 2 + 1)]:
            frames = np.arange(a, min(b, n))
            seg_of = np.searchsorted(path.start_frames, frames, side="right") - 1
            assert path.frame_coefficients is not None
            want = frame_reconstructions(path.means[seg_of], path.components[seg_of],
                                         path.frame_coefficients[frames])
            np.testing.assert_array_equal(scorer._reconstructions(p, frames), want)
        for frames in (np.array([3, 9, 4]), np.array([10, 12, 11, 13])):
            seg_of = np.searchsorted(path.start_frames, frames, side="right") - 1
            want = frame_reconstructions(path.means[seg_of], path.components[seg_of],
                                         path.frame_coefficients[frames])
            np.testing.assert_array_equal(scorer._reconstructions(p, frames), want)
