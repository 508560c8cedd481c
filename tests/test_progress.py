"""The progress belief over the taught frames: taught distance, prediction, update, Repeater use."""

from __future__ import annotations

import numpy as np
import pytest

from gisthoming.config import Config, ControlConfig, RelocalizeConfig, RepeatConfig
from gisthoming.localize import BeliefLocalizer
from gisthoming.progress import ProgressFilter, pace_filter, taught_distance
from gisthoming.repeat import Repeater
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import Teacher

SPACING = 0.1  # m between taught frames in the hand-made routes


def _filter(n: int = 101, noise: float = 0.1, **kw: object) -> ProgressFilter:
    return ProgressFilter(SPACING * np.arange(n), noise, **kw)  # type: ignore[arg-type]


def test_taught_distance_integrates_the_previous_frames_speed() -> None:
    t = np.array([0.0, 1.0, 3.0, 4.0])
    v = np.array([0.5, 0.2, 0.0, 9.0])  # the last speed acts after the last frame: unused
    np.testing.assert_allclose(taught_distance(t, v), [0.0, 0.5, 0.9, 0.9])


@pytest.mark.parametrize(
    "t, v",
    [
        ([0.0, np.nan, 2.0], [0.3, 0.3, 0.3]),  # a timestamp unknown
        ([0.0, 1.0, 2.0], [0.3, np.nan, 0.3]),  # a speed unknown
        ([0.0, 2.0, 1.0], [0.3, 0.3, 0.3]),  # time going backwards
        ([0.0, 1.0, 2.0], [0.0, 0.0, 0.0]),  # never moved
        ([0.0], [0.3]),  # one frame
    ],
)
def test_taught_distance_unknown(t: list[float], v: list[float]) -> None:
    assert taught_distance(np.array(t), np.array(v)) is None


def test_prediction_moves_the_belief_by_the_distance() -> None:
    f = _filter(noise=0.0)
    assert f.median == 0
    for _ in range(10):
        f.predict(0.2)
    assert f.median == 20  # 10 x 0.2 m at 0.1 m per frame
    assert f.belief.sum() == pytest.approx(1.0)
    f.predict(-0.5)
    assert f.median == 15


def test_prediction_spreads_with_the_noise() -> None:
    quiet, noisy = _filter(noise=0.02), _filter(noise=0.2)
    for _ in range(20):
        quiet.predict(0.2)
        noisy.predict(0.2)
    assert quiet.median == noisy.median == 40
    assert noisy.spread_m > 2 * quiet.spread_m
    # Independent steps: sigma grows like sqrt(steps) * (noise * d + floor).
    expected = np.sqrt(20) * (0.2 * 0.2 + SPACING / 4)
    assert noisy.spread_m == pytest.approx(expected, rel=0.15)


def test_belief_stops_at_the_ends_of_the_route() -> None:
    f = _filter(n=11, noise=0.0)
    f.predict(5.0)  # far past the last frame (1.0 m)
    assert f.median == 10 and f.belief[10] == pytest.approx(1.0)
    f.predict(-50.0)
    assert f.median == 0


def test_update_weighs_the_prediction_by_the_views() -> None:
    f = _filter(noise=0.0, floor=0.3, start=(30, 31))
    f.predict(0.0)  # spread +- 3 frames around frame 30
    a, b = f.support()
    assert a < 30 < b
    ll = np.zeros(b - a)
    ll[33 - a] = 5.0  # the views clearly prefer frame 33, which the belief allows
    f.update(ll, a)
    assert f.median == 33
    # Evidence for a frame the belief rules out does not teleport the robot there.
    g = _filter(noise=0.0, floor=0.1, start=(30, 31))
    g.predict(0.0)
    far = np.zeros(101)
    far[80] = 5.0
    g.update(far, 0)
    assert abs(g.median - 30) <= 1


def test_reset_and_support() -> None:
    f = _filter()
    f.reset((10, 20))
    assert f.support(tail=0.0) == (10, 20)
    np.testing.assert_allclose(f.belief[10:20], 0.1)
    with pytest.raises(ValueError):
        ProgressFilter(np.array([0.0, 1.0, 0.5]), 0.1)
    with pytest.raises(ValueError):
        ProgressFilter(np.arange(3.0), -0.1)


def test_window_median_answers_from_the_most_probable_mode() -> None:
    f = _filter()  # 100 frames
    belief = np.zeros(len(f))
    belief[10:14] = 0.12  # 0.48 of the mass around frame 11.5
    belief[20:70] = 0.002  # 0.1 spread thinly between the modes
    belief[70:74] = 0.105  # 0.42 around 71.5
    f.joint[:] = belief[None, :] / f.joint.shape[0]
    starts = np.arange(0, 100, 2)  # two-frame bins
    assert 20 <= f.median < 70  # between the modes, where the belief is thin
    assert f.window_median(starts, 3) in (11, 12)
    belief[10:14], belief[70:74] = 0.105, 0.12  # the other mode is now the heavier
    f.joint[:] = belief[None, :] / f.joint.shape[0]
    assert f.window_median(starts, 3) in (71, 72)


def test_window_median_is_the_median_of_a_compact_belief() -> None:
    f = _filter()
    f.reset((40, 47))
    f.predict(3.0)
    starts = np.arange(0, 100, 5)
    assert f.window_median(starts, 6) == f.median
    assert f.window_median(np.array([0]), 1) == f.median  # one bin: the whole route
    # A window narrower than the belief: the median of its heaviest part, inside the support.
    a, b = f.support()
    assert a <= f.window_median(np.arange(100), 1) < b


# --- in the Repeater ---------------------------------------------------------------------------


def _route(run: SyntheticRun, motion: bool):  # type: ignore[no-untyped-def]
    """Teach the synthetic run, recording 0.05 m steps at 0.5 m/s and 10 Hz when ``motion``.

    Segments are bounded alike with and without motion (5 to 60 frames; 0.24 to 2.99 m is
    the same at 5 cm a frame).
    """
    teacher = Teacher(Config().replace(**{"teach.segment_m": (0.24, 2.99),
                                          "teach.segment_frames": (5, 60)}))
    for k, image in enumerate(run.frames):
        if motion:
            teacher.add(image, timestamp=0.1 * k, forward_speed=0.5, turn_rate=0.0)
        else:
            teacher.add(image)
    return teacher.finish()


def _taught_frame_errors(rep: Repeater, run: SyntheticRun, step: float | None) -> np.ndarray:
    """Per repeat frame k, how many taught frames the belief's place is from frame k."""
    errors = []
    for k, frame in enumerate(run.frames):
        result = rep.step(frame, travelled=step)
        assert result.place is not None
        errors.append(abs(result.place - k))
    return np.asarray(errors)


def test_motion_prior_tracks_the_synthetic_repeat(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    teach_run, repeat_run = synthetic_runs
    route = _route(teach_run, motion=True)
    rep = Repeater(route)
    assert rep.uses_motion
    errors = _taught_frame_errors(rep, repeat_run, step=0.05)  # the true step
    # The place in taught frames (5 cm each): the views of this run, 0.15 m to the side of the
    # taught one, pull it up to a few frames ahead or behind.
    assert errors.max() <= 5 and np.median(errors) <= 2, errors
    assert rep.finished
    # How sure it is, reported per frame: well within a metre on this run.
    result = rep.step(repeat_run.frames[-1], travelled=0.0)
    assert result.spread_m is not None and 0.0 < result.spread_m < 0.5
    assert result.to_dict()["spread_m"] == pytest.approx(result.spread_m, abs=1e-4)


def test_motion_prior_outweighs_a_view_that_says_nothing(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """A view like no taught one (the camera sees noise) while the robot drives 1.5 m: with the
    distance driven the place moves on by about 30 taught frames; without, it stays put."""
    teach_run, _ = synthetic_runs
    route = _route(teach_run, motion=True)
    noise = np.random.default_rng(0).integers(0, 256, teach_run.frames[0].shape, dtype=np.uint8)
    still = [noise] * 30
    # The belief alone (the whole-route search would place this noise: the synthetic
    # corridor's walls are noise textures).
    moving = Repeater(route, relocalize=RelocalizeConfig(enabled=False))
    start = moving.localizer.place  # type: ignore[union-attr]  # the start segments' middle
    for frame in still:
        moving.step(frame, travelled=0.05)
    blind = Repeater(route, repeat=RepeatConfig(progress_belief=False))
    assert not blind.uses_motion
    for frame in still:
        blind.step(frame)
    centre = route.paths[1]
    ends = np.append(centre.start_frames, route.n_frames)
    assert int(ends[blind.segments[1] + 1]) < 20  # the local window cannot move it far
    moved = moving.localizer.place - start  # type: ignore[union-attr]
    assert moved == pytest.approx(30, abs=5)


def test_route_without_motion_and_no_pace_belief_localizes_in_the_window(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Without the belief, a route with and without recorded motion localize alike."""
    teach_run, repeat_run = synthetic_runs
    bare = _route(teach_run, motion=False)
    rep = Repeater(bare, repeat=RepeatConfig(progress_belief=False))
    assert not rep.uses_motion and not rep.estimates_pace and rep.pace is None
    assert "local window" in rep.localization
    moving = _route(teach_run, motion=True)
    off = Repeater(moving, repeat=RepeatConfig(progress_belief=False))
    assert not off.uses_motion
    for frame in repeat_run.frames[:40]:
        a, b = rep.step(frame), off.step(frame)
        assert [p.segment for p in a.paths] == [p.segment for p in b.paths]
    assert a.spread_m is None and a.to_dict()["spread_m"] is None


# --- the pace belief (routes without recorded motion) ---------------------------------------


def test_pace_filter_rates_span_the_range() -> None:
    f = pace_filter(20, 0.1, 1.25, 0.05)
    assert f.rates.size % 2 == 1 and f.rates.size > 5
    assert f.rates[0] == pytest.approx(0.8) and f.rates[-1] == pytest.approx(1.25)
    assert f.rates[f.rates.size // 2] == pytest.approx(1.0)
    np.testing.assert_allclose(f.rate_belief, 1 / f.rates.size)
    np.testing.assert_allclose(f.distance, np.arange(20))
    assert pace_filter(20, 0.1, 1.0, 0.05).rates.tolist() == [1.0]
    for bad in (0.5, float("nan")):
        with pytest.raises(ValueError, match="pace_range"):
            pace_filter(20, 0.1, bad, 0.05)
    with pytest.raises(ValueError, match="rates"):
        ProgressFilter(np.arange(5.0), 0.1, rates=(1.0, 0.5))
    with pytest.raises(ValueError, match="rate_prior"):
        ProgressFilter(np.arange(5.0), 0.1, rates=(0.5, 1.0), rate_prior=np.zeros(2))


def _views(n: int, at: float, sigma: float = 2.0) -> np.ndarray:
    """Log-likelihood of frames 0..n-1 for a view taken at (fractional) frame ``at``."""
    return -0.5 * ((np.arange(n) - at) / sigma) ** 2


def test_the_pace_is_estimated_from_the_views() -> None:
    """The views come from a robot 1.5 taught frames per frame while the nominal step is 1:
    the joint belief finds the pace and keeps up; a belief with the nominal pace alone
    lags behind between views."""
    n = 200
    pace = ProgressFilter(np.arange(n, dtype=float), 0.1, rates=np.geomspace(0.5, 2.0, 13))
    fixed = ProgressFilter(np.arange(n, dtype=float), 0.1)
    for f in (pace, fixed):
        f.update(_views(n, 0.0), 0)
    errors = {id(pace): [], id(fixed): []}
    for k in range(1, 60):
        truth = 1.5 * k
        for f in (pace, fixed):
            f.predict(1.0)
            errors[id(f)].append(abs(f.median - truth))
            if k % 4 == 0:  # a view every fourth frame only
                f.update(_views(n, truth), 0)
    assert pace.rate == pytest.approx(1.5, abs=0.08)
    assert max(errors[id(pace)][-20:]) <= 2
    assert max(errors[id(fixed)][-20:]) > max(errors[id(pace)][-20:]) + 1


def test_rate_change_draws_the_pace_anew() -> None:
    f = ProgressFilter(np.arange(50.0), 0.1, rates=(0.5, 1.0, 2.0), rate_change=1.0,
                       rate_prior=np.array([1.0, 2.0, 1.0]))
    f.joint[:] = 0.0
    f.joint[2, 10] = 1.0  # sure of pace 2
    f.predict(1.0)
    np.testing.assert_allclose(f.rate_belief, [0.25, 0.5, 0.25])
    still = ProgressFilter(np.arange(50.0), 0.1, rates=(0.5, 1.0, 2.0))
    still.joint[:] = 0.0
    still.joint[2, 10] = 1.0
    still.predict(1.0)
    np.testing.assert_allclose(still.rate_belief, [0.0, 0.0, 1.0], atol=1e-12)
    assert still.median == 12


def test_which_belief_the_repeater_keeps(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    teach_run, _ = synthetic_runs
    bare, moved = _route(teach_run, motion=False), _route(teach_run, motion=True)
    assert Repeater(bare).estimates_pace and not Repeater(bare).uses_motion
    assert "pace" in Repeater(bare).localization
    assert Repeater(moved).uses_motion and not Repeater(moved).estimates_pace
    thesis = Config().thesis()
    assert not Repeater(bare, repeat=thesis.repeat).estimates_pace
    assert not Repeater(moved, repeat=thesis.repeat).uses_motion


def test_take_state_across_pace_settings(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Changing the pace range mid-run (a ROS parameter) keeps the place along the route."""
    teach_run, _ = synthetic_runs
    bare = _route(teach_run, motion=False)
    rep = Repeater(bare)
    for k in range(25):
        rep.step(teach_run.frames[k])
        rep.sent(rep.config.control.forward_speed)
    wider = Repeater(bare, repeat=RepeatConfig(pace_range=2.0))
    wider.take_state(rep)
    assert wider.belief is not None and rep.belief is not None
    assert wider.belief.joint.shape != rep.belief.joint.shape
    np.testing.assert_allclose(wider.belief.belief, rep.belief.belief)
    np.testing.assert_allclose(wider.belief.rate_belief, 1 / wider.belief.rates.size)
    assert wider.segments == rep.segments


def _replay(rep: Repeater, frames: list[np.ndarray], taught: list[int],
            stamps: list[float] | None = None) -> np.ndarray:
    """Replay recorded frames (the recording drove on); return |belief median - taught frame|."""
    assert rep.belief is not None
    errors = []
    for j, (frame, k) in enumerate(zip(frames, taught, strict=True)):
        rep.step(frame, stamp=None if stamps is None else stamps[j])
        rep.sent(rep.config.control.forward_speed)
        errors.append(abs(rep.belief.median - k))
    return np.asarray(errors)


def test_pace_belief_keeps_up_with_a_faster_repeat(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """The taught frames replayed skipping every fifth (1.25 taught frames per frame): the pace
    belief follows and believes a pace above 1."""
    teach_run, _ = synthetic_runs
    bare = _route(teach_run, motion=False)
    taught = [k for k in range(len(teach_run.frames)) if k % 5 != 4]
    rep = Repeater(bare)
    errors = _replay(rep, [teach_run.frames[k] for k in taught], taught)
    assert errors.max() <= 3, errors  # one frame more near the end, at the pace limit
    assert rep.pace is not None and rep.pace > 1.1
    assert not rep.pace_at_limit


def test_a_pace_beyond_the_range_is_reported(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Every other taught frame (pace 2, beyond the default 1.25): the belief sits at its
    fastest pace, and says so."""
    teach_run, _ = synthetic_runs
    rep = Repeater(_route(teach_run, motion=False))
    taught = list(range(0, 40, 2))
    _replay(rep, [teach_run.frames[k] for k in taught], taught)
    assert rep.pace_at_limit and rep.pace is not None and rep.pace > 1.2
    assert not Repeater(_route(teach_run, motion=True)).pace_at_limit


def test_pace_belief_uses_the_stamps(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    """A route taught with timestamps (but no speed), repeated at half the frame rate: the
    stamps say each frame moves two taught frames, so the pace stays about 1."""
    teach_run, _ = synthetic_runs
    teacher = Teacher()
    for k, image in enumerate(teach_run.frames):
        teacher.add(image, timestamp=0.1 * k)
    route = teacher.finish()
    rep = Repeater(route)
    assert rep.estimates_pace
    taught = list(range(0, len(teach_run.frames), 2))
    errors = _replay(rep, [teach_run.frames[k] for k in taught], taught,
                     stamps=[0.1 * k for k in taught])
    assert errors.max() <= 2, errors
    assert rep.pace == pytest.approx(1.0, abs=0.1)


def test_pace_belief_finds_the_place_from_anywhere(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    teach_run, _ = synthetic_runs
    rep = Repeater(_route(teach_run, motion=False))
    rep.reset(anywhere=True)
    taught = list(range(30, 60))
    errors = _replay(rep, [teach_run.frames[k] for k in taught], taught)
    assert errors[10:].max() <= 2, errors


def test_paths_answer_from_the_most_probable_window(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Each path answers with the segment of the window median of the belief (which differs
    from the median of the whole belief while the belief has several modes: see
    test_window_median_answers_from_the_most_probable_mode), and from anywhere on the route
    the views find the place."""
    from gisthoming.localize import BeliefLocalizer

    teach_run, _ = synthetic_runs
    route = _route(teach_run, motion=False)
    centre = route.paths[len(route.paths) // 2]
    rep = Repeater(route)
    rep.reset(anywhere=True)
    assert isinstance(rep.localizer, BeliefLocalizer)
    filt = rep.localizer.filter
    for j, k in enumerate(range(30, 60)):
        result = rep.step(teach_run.frames[k], travelled=0.0 if j == 0 else 1.0)
        window = filt.window_median(centre.start_frames, 6)
        seg = int(np.searchsorted(centre.start_frames, window, side="right") - 1)
        assert result.paths[len(result.paths) // 2].segment == seg
        assert result.place == window
        if j >= 10:
            assert abs(window - k) <= 2


def test_commanded_speed_and_stamps_move_the_belief(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Without a measured distance, the belief moves by the last command's speed x the time
    between the stamps."""
    teach_run, _ = synthetic_runs
    route = _route(teach_run, motion=True)
    rep = Repeater(route)
    assert rep.belief is not None
    rep.step(teach_run.frames[0], stamp=10.0)
    speed = rep._last_speed
    assert speed > 0
    before = rep.belief.belief @ rep.belief.distance
    rep.belief.predict(0.0)  # no-op reference
    from gisthoming.localize import Motion

    rep.localizer.predict(Motion(12.0, None, speed, rep.config.control.forward_speed),
                          first_frame=False)  # 2 s later
    after = rep.belief.belief @ rep.belief.distance
    assert after - before == pytest.approx(2.0 * speed, abs=0.02)


def test_sent_speed_and_take_state(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    """A robot the caller stopped does not move along the route; a new Repeater with other
    settings continues from the old one's belief."""
    teach_run, _ = synthetic_runs
    route = _route(teach_run, motion=True)
    rep = Repeater(route)
    assert rep.belief is not None
    rep.step(teach_run.frames[0], stamp=0.0)
    rep.sent(0.0)
    mean = rep.belief.belief @ rep.belief.distance
    from gisthoming.localize import Motion

    rep.localizer.predict(Motion(5.0, None, rep._last_speed, rep.config.control.forward_speed),
                          first_frame=False)  # 5 s later, stopped all along
    assert rep.belief.belief @ rep.belief.distance == pytest.approx(mean, abs=0.02)
    for k in range(1, 20):
        rep.step(teach_run.frames[k], travelled=0.05)
    other = Repeater(route, repeat=RepeatConfig(align_px=8))
    other.take_state(rep)
    assert other.belief is not None
    np.testing.assert_array_equal(other.belief.belief, rep.belief.belief)
    assert other.segments == rep.segments and other.frame == rep.frame
    with pytest.raises(ValueError):
        other.take_state(Repeater(_route(teach_run, motion=True)))


@pytest.mark.parametrize("kwargs", [{"stamp": float("nan")}, {"travelled": float("inf")}])
def test_non_finite_stamp_or_distance_is_refused_and_changes_nothing(
    kwargs: dict[str, float], synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    from gisthoming.errors import FrameError

    teach_run, _ = synthetic_runs
    rep = Repeater(_route(teach_run, motion=True))
    assert rep.belief is not None
    before = rep.belief.belief.copy()
    with pytest.raises(FrameError, match="must be a finite number"):
        rep.step(teach_run.frames[0], **kwargs)  # type: ignore[arg-type]
    np.testing.assert_array_equal(rep.belief.belief, before)
    assert rep.frame == 0


@pytest.mark.slow
def test_predict_is_the_same_in_chunks_and_bounded_over_a_wide_belief(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Moving a belief spread over many frames costs memory per chunk of source frames, not
    per frame squared; the chunks give the same belief as one pass."""
    import tracemalloc

    from gisthoming import progress

    rng = np.random.default_rng(4)
    distance = np.cumsum(rng.uniform(0.0, 0.1, 3000))
    whole = ProgressFilter(distance, 0.1, start=(0, 3000), rates=(0.9, 1.0, 1.1))
    parts = ProgressFilter(distance, 0.1, start=(0, 3000), rates=(0.9, 1.0, 1.1))
    whole.predict(0.4)
    monkeypatch.setattr(progress, "PREDICT_CHUNK", 37)
    parts.predict(0.4)
    np.testing.assert_allclose(parts.joint, whole.joint, atol=1e-12)
    monkeypatch.undo()
    wide = pace_filter(30_000, 0.1, 1.25, 0.05)  # 11 paces
    wide.reset((0, 30_000))
    tracemalloc.start()
    wide.predict(1.0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200e6, peak  # 11 x 30,000 x 30,000 float64 in one pass: 79 GB
    assert wide.belief.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("pace", [False, True])
def test_a_compact_belief_on_a_long_route_works_on_its_frames_only(pace: bool) -> None:
    """The filter's answers are those of the whole-route computation (the same filter told
    before every step that any frame may hold mass), and its work stays near the belief."""
    n = 50_000
    def make() -> ProgressFilter:
        if pace:
            return pace_filter(n, 0.1, 1.5, 0.05)
        return ProgressFilter(SPACING * np.arange(n), 0.1, start=(20_000, 20_010))
    lean, whole = make(), make()
    if pace:
        lean.reset((20_000, 20_010))
        whole.reset((20_000, 20_010))
    rng = np.random.default_rng(4)
    for k in range(40):
        move = float(rng.uniform(0.5, 1.5)) * (1.0 if pace else SPACING)
        a, b = lean.support()
        first = a - (300 if k % 2 else 5)  # some views scored beyond the belief's frames
        ll = -0.5 * ((np.arange(first, b + 5) - (20_005 + k)) / 3.0) ** 2  # near 20005 + k
        for f in (lean, whole):
            if f is whole:
                _ = f.joint  # any frame may hold mass (reading the joint says so)
            f.predict(move)
            if f is whole:
                _ = f.joint
            if k % 3 != 2:
                f.update(ll, first)
        np.testing.assert_allclose(lean.belief, whole.belief, rtol=0, atol=1e-12)
        assert lean.support() == whole.support()
        assert lean.median == whole.median
        starts = np.arange(0, n, 7)
        assert lean.window_median(starts, 3) == whole.window_median(starts, 3)
        assert lean.spread_m == pytest.approx(whole.spread_m, rel=1e-9)
        assert lean.mass(n - 100, n) == whole.mass(n - 100, n) == 0.0
        assert lean.mass(20_000, 20_100) == pytest.approx(whole.mass(20_000, 20_100), abs=1e-12)
        lo, hi = lean._active
        assert hi - lo < 200, (lo, hi)  # the work follows the belief, not the route


def test_the_final_approach_counts_down_the_distance_driven(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Once the belief, sure of itself, places the robot in the route's last 0.3 m, the rest is
    counted down by the distance driven: a belief the views then pull back finishes anyway,
    and the approach speed follows the fewer metres left."""
    from gisthoming.localize import Motion

    teach_run, _ = synthetic_runs
    route = _route(teach_run, motion=True)
    rep = Repeater(route)
    n = route.n_frames
    for k in range(n - 5):
        rep.step(teach_run.frames[k], travelled=0.05)
    loc = rep.localizer
    assert isinstance(loc, BeliefLocalizer)
    assert loc.approach is not None  # entered with the belief's metres left
    left0 = loc.approach[0]
    assert 0.1 < left0 <= 0.3 and loc.approach_left_m() == pytest.approx(left0 - loc.approach[1])
    # The views pull the belief a quarter of a metre back; the robot drives on 5 cm a frame.
    back = n - 11
    driven0 = loc.approach[1]
    finished_after = None
    for j in range(8):
        loc.predict(Motion(None, 0.05, 0.3, 0.3), first_frame=False)
        loc.place = back
        left = loc.approach_left_m()
        assert left is not None
        assert loc.remaining_m(0.3) == pytest.approx(left)  # fewer than the belief's 0.5 m
        if finished_after is None and loc.at_end(0.02, 0.3):
            finished_after = j + 1
    expected = next(j for j in range(1, 9) if left0 - (driven0 + 0.05 * j) <= 0.02 + 1e-9)
    assert finished_after == expected
    # Without the final approach the belief alone decides: pulled back, not finished.
    plain = Repeater(route, control=ControlConfig(approach_m=0.0))
    for k in range(n - 5):
        plain.step(teach_run.frames[k], travelled=0.05)
    ploc = plain.localizer
    assert isinstance(ploc, BeliefLocalizer) and ploc.approach is None
    ploc.place = back
    assert not ploc.at_end(0.02, 0.3)
    # A reset starts over.
    rep.reset()
    assert loc.approach is None



def test_pace_belief_finishes_where_the_views_fit_the_last_frame(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """A route taught with stamps but no speed, repeated up to 12 frames before its end and
    then from its end: once the views have fitted one of its last taught frames best for
    ``END_VIEWS`` frames in a row (half the belief near the end), the repeat is finished,
    before the pace belief itself gets there; without the final approach it finishes later."""
    from gisthoming.localize import END_VIEWS

    teach_run, _ = synthetic_runs
    n = len(teach_run.frames)
    teacher = Teacher()
    for k, image in enumerate(teach_run.frames):
        teacher.add(image, timestamp=0.1 * k)
    route = teacher.finish()
    taught = list(range(n - 12)) + [n - 1] * 12
    finished = {}
    for approach in (0.3, 0.0):
        rep = Repeater(route, control=ControlConfig(approach_m=approach))
        loc = rep.localizer
        assert isinstance(loc, BeliefLocalizer) and loc.estimates_pace
        for j, k in enumerate(taught):
            result = rep.step(teach_run.frames[k], stamp=0.1 * j)
            rep.sent(rep.config.control.forward_speed)
            if result.finished:
                finished[approach] = (j, loc.place, loc._views_at_end)
                break
    j, place, views = finished[0.3]
    assert views == END_VIEWS and place < n - 2  # by the views, the belief not yet there
    assert finished[0.0][0] > j
