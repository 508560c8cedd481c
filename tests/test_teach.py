"""Teaching: keyframe selection (the greedy angle rule), blank frames, paths, errors."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
import pytest

from gisthoming.config import Config, TeachConfig
from gisthoming.errors import ConfigError, FrameError, RouteError
from gisthoming.gist import GistExtractor
from gisthoming.preprocess import working_image
from gisthoming.route import Route
from gisthoming.synthetic import CorridorWorld, SyntheticRun, render
from gisthoming.teach import Teacher, descriptor_angle, teach

#: The angle rule alone: no shortest or longest segment.
UNBOUNDED = Config().replace(**{"teach.segment_m": (0.0, 0.0), "teach.segment_frames": (0, 0),
                                "teach.closing_keyframe": False})


def _blocks(scenes: Sequence[np.ndarray], lengths: Sequence[int], noise: float, seed: int = 0
            ) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    frames = []
    for scene, n in zip(scenes, lengths, strict=True):
        for _ in range(n):
            if noise > 0:
                noisy = scene.astype(np.float32) + rng.normal(0, noise, scene.shape)
                frames.append(np.clip(noisy, 0, 255).round().astype(np.uint8))
            else:
                frames.append(scene.copy())
    return frames


def _assert_one_segment_per_block(route_paths: Sequence, lengths: Sequence[int]) -> None:
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    for p, path in enumerate(route_paths):
        assert path.n_segments == len(lengths), f"path {p}: {path.frame_counts.tolist()}"
        np.testing.assert_array_equal(path.frame_counts, lengths)
        np.testing.assert_array_equal(path.start_frames, starts)


@pytest.fixture(scope="module")
def synthetic_scenes() -> list[np.ndarray]:
    corridor = CorridorWorld(length_m=4.0).build()
    other = CorridorWorld(length_m=4.0, seed=3).build()
    return [
        render(corridor, 0.6, 0.0, 0.0),
        render(corridor, 2.5, 0.0, 0.3),
        render(other, 1.0, 0.2, -0.2),
        render(corridor, 4.5, -0.3, 0.0),
    ]


def test_blocks_of_identical_synthetic_frames(synthetic_scenes: list[np.ndarray]) -> None:
    lengths = (3, 5, 1, 4)
    route = teach(_blocks(synthetic_scenes, lengths, noise=0.0), UNBOUNDED)
    assert route.n_frames == sum(lengths)
    _assert_one_segment_per_block(route.paths, lengths)


def test_blocks_of_noisy_synthetic_frames(synthetic_scenes: list[np.ndarray]) -> None:
    # Scenes may come back (A B A C): only the current keyframe matters.
    scenes = [synthetic_scenes[0], synthetic_scenes[1], synthetic_scenes[0], synthetic_scenes[2]]
    lengths = (4, 2, 6, 3)
    route = teach(_blocks(scenes, lengths, noise=1.0, seed=1), UNBOUNDED)
    _assert_one_segment_per_block(route.paths, lengths)
    # Noisy copies give eigensegments with real components; one-frame segments would not.
    for path in route.paths:
        assert (path.eigenvalues[:, 0] > 0).all()


def test_blocks_of_real_photos(shared_dir: Callable[..., Path]) -> None:
    images = shared_dir("reference", "lmgist", "images")
    autumn = shared_dir("datasets", "stromovka", "autumn")
    corridor = shared_dir("datasets", "corridor", "ref")
    scenes = [
        cv2.imread(str(images / "camera.png"), cv2.IMREAD_UNCHANGED),
        cv2.imread(str(sorted(autumn.glob("*.jpg"))[10])),
        cv2.imread(str(sorted(corridor.glob("*.jpg"))[40])),
        cv2.imread(str(images / "coffee.png")),  # colour read of a grey file: same grey
        cv2.imread(str(sorted(autumn.glob("*.jpg"))[80])),
    ]
    assert all(s is not None for s in scenes)
    lengths = (2, 3, 4, 1, 3)
    route = teach(_blocks(scenes, lengths, noise=0.0), UNBOUNDED)
    _assert_one_segment_per_block(route.paths, lengths)
    assert route.metadata["frames_of_other_size"] == sum(lengths) - lengths[0] - lengths[3]


def test_blank_frames_are_skipped(synthetic_scenes: list[np.ndarray]) -> None:
    black = np.zeros_like(synthetic_scenes[0])
    grey = np.full_like(synthetic_scenes[0], 128)
    a, b = synthetic_scenes[0], synthetic_scenes[1]
    frames = [black, a, a, black, grey, a, b, black, b]
    teacher = Teacher(UNBOUNDED)
    steps = [teacher.add(f) for f in frames]
    assert [s.blank for s in steps] == [True, False, False, True, True, False, False, True, False]
    assert all(not any(s.new_segment) for s in steps if s.blank)
    assert steps[1].new_segment == (True, True, True)
    assert steps[2].new_segment == (False, False, False)
    assert steps[6].new_segment == (True, True, True)
    route = teacher.finish()
    assert route.metadata["blank_frames_skipped"] == 4
    assert route.n_frames == 5
    _assert_one_segment_per_block(route.paths, (3, 2))


@pytest.mark.parametrize("value", [0, 255])
def test_only_blank_frames_raise(value: int) -> None:
    frames = [np.full((120, 160, 3), value, dtype=np.uint8)] * 3
    with pytest.raises(RouteError, match="blank"):
        teach(frames)


def test_no_frames_raise() -> None:
    with pytest.raises(RouteError):
        teach([])


def test_bad_frame_raises_frame_error() -> None:
    teacher = Teacher()
    with pytest.raises(FrameError):
        teacher.add(np.zeros(10, dtype=np.uint8))
    assert teacher.n_frames == 0


@pytest.mark.parametrize("threshold", [math.pi / 2, 2.0, 0.0, -0.1])
def test_threshold_out_of_range(threshold: float) -> None:
    with pytest.raises(ConfigError, match="threshold_rad"):
        Config().replace(**{"teach.threshold_rad": threshold})
    # A Config built without validation is still rejected by the Teacher.
    cfg = Config(teach=TeachConfig(threshold_rad=threshold))
    with pytest.raises(ConfigError):
        Teacher(cfg)


@pytest.mark.parametrize("offsets", [(0,), (-100, 100), (-150, -75, 0, 75, 150)])
def test_number_of_paths(offsets: tuple[int, ...], synthetic_scenes: list[np.ndarray]) -> None:
    cfg = UNBOUNDED.replace(**{"teach.path_offsets": offsets})
    route = teach(_blocks(synthetic_scenes[:2], (2, 2), noise=0.0), cfg)
    assert route.n_paths == len(offsets)
    assert tuple(p.offset_px for p in route.paths) == offsets
    _assert_one_segment_per_block(route.paths, (2, 2))


def test_path_offset_leaving_the_image() -> None:
    with pytest.raises(ConfigError, match="path_offsets"):
        Config().replace(**{"teach.path_offsets": (0, 151)})
    with pytest.raises(ConfigError, match="path_offsets"):
        Config().replace(**{"teach.path_offsets": ()})


def test_route_model(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    run = synthetic_runs[0]
    route = teach(run.frames)
    assert route.n_frames == len(run.frames)
    assert route.input_size == (320, 240)
    assert route.metadata["blank_frames_skipped"] == 0
    for path in route.paths:
        s = path.n_segments
        assert 2 <= s <= len(run.frames)
        assert int(path.frame_counts.sum()) == len(run.frames)
        assert path.start_frames[0] == 0
        np.testing.assert_array_equal(
            path.start_frames[1:], np.cumsum(path.frame_counts)[:-1]
        )
        assert (path.contrast > 0).all()
        assert np.isfinite(path.contrast).all()
        np.testing.assert_allclose(np.linalg.norm(path.keyframes, axis=1), 1.0, atol=1e-5)
        assert path.components.shape == (s, 2, 480)
        assert path.progress(0) == 0.0 and path.progress(s - 1) == 1.0


def test_greedy_angle_rule(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    """The thesis's segmentation is exactly: a path starts a new segment when
    angle(d_t, its keyframe) > threshold, each path on its own."""
    run = synthetic_runs[0]
    cfg = Config().thesis().replace(**{"teach.threshold_rad": 0.12})
    route = teach(run.frames, cfg)
    t = cfg.teach
    extractor = GistExtractor(cfg.image, cfg.gist, t.window[1])
    maps = [extractor.maps(working_image(f, cfg.image)[0]) for f in run.frames]
    for path, offset in zip(route.paths, t.path_offsets, strict=True):
        left = (cfg.image.width - t.window[0]) // 2 + offset
        descriptors = [m.descriptor(left, t.window[0]) for m in maps]
        starts = [0]
        key = descriptors[0]
        exceeded = 0
        for i, d in enumerate(descriptors[1:], start=1):
            if descriptor_angle(d, key) > t.threshold_rad:
                starts.append(i)
                key = d
                exceeded += 1
        np.testing.assert_array_equal(path.start_frames, starts)
        np.testing.assert_array_equal(path.keyframes, np.stack([descriptors[i] for i in starts]))
        assert exceeded >= 1
        # Every member of a segment is within the threshold of the segment's keyframe.
        bounds = [*starts, len(descriptors)]
        for s, (lo, hi) in enumerate(itertools.pairwise(bounds)):
            members = np.stack(descriptors[lo:hi])
            for d in members[1:]:
                assert descriptor_angle(d, descriptors[lo]) <= t.threshold_rad
            np.testing.assert_allclose(path.means[s], members.mean(axis=0), atol=1e-6)
    # A larger threshold gives fewer segments on every path.
    coarse = teach(run.frames, cfg.replace(**{"teach.threshold_rad": 0.3}))
    for fine_path, coarse_path in zip(route.paths, coarse.paths, strict=True):
        assert coarse_path.n_segments < fine_path.n_segments


def test_shared_segments_within_bounds(synthetic_runs: tuple[SyntheticRun, SyntheticRun]
                                       ) -> None:
    """The default: the paths cut together, on the mean of their angles, within the length
    bounds (taught metres with speeds and stamps, frames without); the last frame starts a
    segment of its own (the closing keyframe)."""
    run = synthetic_runs[0]
    cfg = Config()
    t = cfg.teach
    extractor = GistExtractor(cfg.image, cfg.gist, t.window[1])
    maps = [extractor.maps(working_image(f, cfg.image)[0]) for f in run.frames]
    lefts = [(cfg.image.width - t.window[0]) // 2 + o for o in t.path_offsets]
    desc = [[m.descriptor(left, t.window[0]) for left in lefts] for m in maps]
    for bounds in ((0, 0), (3, 8)):
        c = cfg.replace(**{"teach.segment_frames": bounds, "teach.threshold_rad": 0.12})
        route = teach(run.frames, c)
        starts, key = [0], desc[0]
        for i, d in enumerate(desc[1:], start=1):
            angle = float(np.mean([descriptor_angle(a, b) for a, b in zip(d, key, strict=True)]))
            length = i - starts[-1]
            if (angle > 0.12 and length >= bounds[0]) or (bounds[1] and length >= bounds[1]):
                starts.append(i)
                key = d
        closing = [len(desc) - 1] if starts[-1] < len(desc) - 1 else []
        for path in route.paths:
            np.testing.assert_array_equal(path.start_frames, starts + closing)
        if bounds[1]:
            assert np.diff([*starts, len(desc)]).max() <= bounds[1]
            assert np.diff(starts).min() >= bounds[0]
    # With speeds and stamps the bounds are metres of taught distance.
    teacher = Teacher(cfg.replace(**{"teach.segment_m": (0.2, 0.5)}))
    for k, frame in enumerate(run.frames):
        teacher.add(frame, timestamp=0.1 * k, forward_speed=0.5)  # 5 cm a frame
    starts_m = teacher.finish().paths[0].start_frames
    gaps = np.diff([*starts_m, len(run.frames)])
    assert gaps[:-2].min() >= 4 and gaps.max() <= 10 and gaps[-1] == 1, gaps


def test_descriptor_angle() -> None:
    a = np.array([1.0, 0.0], np.float32)
    b = np.array([1.0, 1.0], np.float32) / np.sqrt(2)
    assert descriptor_angle(a, a) == pytest.approx(0.0, abs=1e-6)
    assert descriptor_angle(a, b) == pytest.approx(math.pi / 4, abs=1e-6)
    assert descriptor_angle(a, np.zeros(2, np.float32)) == pytest.approx(math.pi / 2)
    assert descriptor_angle(a, 1.0000001 * a) == 0.0  # rounding never leaves acos's domain


def test_teach_step_flags(synthetic_scenes: list[np.ndarray]) -> None:
    teacher = Teacher(dataclasses.replace(UNBOUNDED, teach=dataclasses.replace(
        UNBOUNDED.teach, path_offsets=(0,))))
    s0 = teacher.add(synthetic_scenes[0], timestamp=1.0, forward_speed=0.3, turn_rate=0.0)
    s1 = teacher.add(synthetic_scenes[0], timestamp=2.0)
    s2 = teacher.add(synthetic_scenes[1])
    assert (s0.index, s1.index, s2.index) == (0, 1, 2)
    assert (s0.new_segment, s1.new_segment, s2.new_segment) == ((True,), (False,), (True,))
    route = teacher.finish({"source": "test"})
    assert route.metadata["source"] == "test"
    np.testing.assert_array_equal(route.motion.timestamps[:2], [1.0, 2.0])
    assert np.isnan(route.motion.timestamps[2])
    assert route.motion.known


# --- the views' rotation (Route.view_yaw_px) ------------------------------------------------


def test_view_yaw_follows_the_camera_yaw(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Each frame's rotation from the first, measured against its segment's keyframe, follows
    the camera's true yaw (the synthetic repeat run sways +-8 degrees), with or without stamps
    and turn rates."""
    from gisthoming.localize import px_per_radian

    _, run = synthetic_runs
    config = Config()
    teacher = Teacher(config)
    for frame in run.frames:
        teacher.add(frame)
    route = teacher.finish()
    assert route.view_yaw_px is not None and route.view_yaw_px.shape == (route.n_frames,)
    assert route.view_yaw_px[0] == 0.0
    px = px_per_radian(config.image.width, config.control.hfov_deg)
    seen = route.view_yaw_px / px
    true = np.asarray(run.yaw) - run.yaw[0]
    assert np.corrcoef(seen, true)[0, 1] > 0.95
    # The corridor's walls are close: their parallax as the camera moves on counts towards
    # the measure, so it is near the yaw in scale, not equal to it.
    scale = float(seen @ true / (true @ true))
    assert 0.7 < scale < 1.3


@pytest.mark.parametrize("recorded", [True, False])
def test_a_keyframe_turn_no_robot_makes_is_not_taken(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], recorded: bool,
) -> None:
    """A keyframe whose view jumps by 0.3 rad (a search across a segment's change of view that
    matched the wrong part of a bland view measures such turns) keeps the predicted yaw: the
    last frame's, turned on by the recorded turn rate where the route has one; with
    ``teach.yaw_step_rad = 0`` it is taken. The same jump inside a segment is taken: the
    repeat's search against that keyframe there measures it again."""
    from gisthoming.localize import px_per_radian

    frames = synthetic_runs[0].frames[:12]
    width = frames[0].shape[1]
    shift = round(0.3 / math.radians(60.0) * width)
    jumped = 6

    def taught(step: float, in_segment: bool = False) -> Route:
        # A segment starts at the jumped frame (its longest length reached there), or, inside
        # a segment, none before frame 20.
        bounds = {"teach.segment_m": (0.0, 0.17), "teach.segment_frames": (0, jumped)}
        if in_segment:
            bounds = {"teach.segment_m": (5.0, 10.0), "teach.segment_frames": (20, 60)}
        config = Config().replace(**{"teach.yaw_step_rad": step, **bounds})
        teacher = Teacher(config)
        for k, frame in enumerate(frames):
            image = np.roll(frame, shift, axis=1) if k == jumped else frame
            motion = {"forward_speed": 0.3, "turn_rate": 0.1} if recorded else {}
            teacher.add(image, timestamp=0.1 * k, **motion)
        return teacher.finish()

    def step_at(route: Route) -> float:
        assert route.view_yaw_px is not None
        return float(route.view_yaw_px[jumped] - route.view_yaw_px[jumped - 1])

    px = px_per_radian(Config().image.width, Config().control.hfov_deg)
    turn = 0.1 * 0.1 * px if recorded else 0.0  # predicted px per frame
    free, gated = taught(0.0), taught(0.2)
    assert all(jumped in p.start_frames for p in gated.paths)  # the jump starts a segment
    assert abs(step_at(free)) > 0.25 * px
    assert step_at(gated) == pytest.approx(turn, abs=1e-3)
    assert gated.metadata["rotation_measures_held"] >= 1
    assert "rotation_measures_held" in free.metadata
    # The frames before the jump are measured alike.
    assert free.view_yaw_px is not None and gated.view_yaw_px is not None
    np.testing.assert_array_equal(free.view_yaw_px[:jumped], gated.view_yaw_px[:jumped])
    # Inside a segment the measure is taken.
    inside = taught(0.2, in_segment=True)
    assert all(jumped not in p.start_frames for p in inside.paths)
    assert abs(step_at(inside)) > 0.25 * px
    assert step_at(inside) == pytest.approx(step_at(taught(0.0, in_segment=True)))
    assert inside.metadata["rotation_measures_held"] == 0


def test_frame_contrast_is_the_keyframe_search_on_each_frame(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Each taught frame keeps how decisive its segment keyframe's search was on it: the
    keyframe's own contrast at the segment's first frame, mostly less further on (without
    the closing keyframe, whose view, the route's last, is itself less decisive)."""
    route = teach(synthetic_runs[0].frames,
                  Config().replace(**{"teach.closing_keyframe": False}))
    for path in route.paths:
        fc = path.frame_contrast
        assert fc is not None and fc.shape == (route.n_frames,)
        np.testing.assert_allclose(fc[path.start_frames], path.contrast, rtol=1e-6)
        later = np.setdiff1d(np.arange(route.n_frames), path.start_frames)
        assert (fc > 0).all() and np.median(fc[later]) < np.median(path.contrast)


def test_no_view_yaw_where_the_paths_segment_on_their_own() -> None:
    """The thesis's segmentation (each path on its own) gives no common keyframe to measure
    the rotation against: the route falls back to its recorded turn rates."""
    from gisthoming.route import rotation_px

    rng = np.random.default_rng(0)
    teacher = Teacher(Config().thesis())
    for k in range(6):
        teacher.add(rng.random((60, 80)), timestamp=0.1 * k, forward_speed=0.3, turn_rate=0.1)
    route = teacher.finish()
    assert route.view_yaw_px is None
    np.testing.assert_allclose(rotation_px(route, 10.0), 10.0 * 0.1 * 0.1 * np.arange(6))


def test_view_turn_rates_give_the_repeat_its_turns(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """A camera-only route (stamps, no speeds or turn rates) turns by what its views saw: the
    curvature feed-forward assumes the route is repeated at the speed it was taught."""
    from gisthoming.localize import px_per_radian
    from gisthoming.repeat import Repeater
    from gisthoming.route import frame_curvature, view_turn_rate

    _, run = synthetic_runs
    teacher = Teacher()
    for k, frame in enumerate(run.frames):
        teacher.add(frame, timestamp=0.1 * k)
    route = teacher.finish()
    assert np.isnan(route.motion.turn_rate).all()
    px = px_per_radian(route.config.image.width, route.config.control.hfov_deg)
    rate = view_turn_rate(route, px)
    assert rate is not None
    true = np.gradient(np.asarray(run.yaw), 0.1)
    assert np.corrcoef(rate, true)[0, 1] > 0.8
    assert not frame_curvature(route, px_per_rad=px).any()  # no speed: no curvature
    curvature = frame_curvature(route, assumed_speed=0.3, px_per_rad=px)
    assert np.abs(curvature).max() > 0.1
    np.testing.assert_allclose(Repeater(route)._frame_curvature, curvature)
    no_stamps = Teacher()
    for frame in run.frames[:10]:
        no_stamps.add(frame)
    bare = no_stamps.finish()
    turn = view_turn_rate(bare, px)
    assert turn is not None and np.isnan(turn).all()


def test_the_last_frame_is_the_closing_keyframe(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """By default the route's last frame starts a segment of its own: its keyframe, heading
    template and contrast are that frame's; the segments before are those of the rule. The
    thesis (and ``teach.closing_keyframe=false``) keeps the last frame in its segment."""
    frames = synthetic_runs[0].frames
    n = len(frames)
    closed = teach(frames, Config())
    plain = teach(frames, Config().replace(**{"teach.closing_keyframe": False}))
    last = teach(frames[-1:], Config())  # the last frame alone: its own keyframe
    for c, p, one in zip(closed.paths, plain.paths, last.paths, strict=True):
        assert p.start_frames[-1] < n - 1  # the rule alone leaves it inside a segment
        np.testing.assert_array_equal(c.start_frames, [*p.start_frames, n - 1])
        assert c.frame_counts[-1] == 1 and c.frame_counts.sum() == n
        assert c.frame_counts[-2] == p.frame_counts[-1] - 1
        np.testing.assert_allclose(c.keyframes[-1], one.keyframes[0], rtol=1e-6)
        assert c.heading_keyframes is not None and one.heading_keyframes is not None
        np.testing.assert_allclose(c.heading_keyframes[-1], one.heading_keyframes[0],
                                   rtol=1e-6)
        assert c.contrast[-1] == pytest.approx(one.contrast[0], rel=1e-6)
        assert c.frame_contrast is not None and c.frame_contrast[-1] == c.contrast[-1]
        # Every segment before is the rule's.
        np.testing.assert_array_equal(c.keyframes[:-1], p.keyframes)
    assert Config().thesis().teach.closing_keyframe is False
