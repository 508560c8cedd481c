"""The progress belief over the taught frames: taught distance, prediction, update, Repeater use."""

from __future__ import annotations

import numpy as np
import pytest

from gisthoming.config import RepeatConfig
from gisthoming.progress import ProgressFilter, taught_distance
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


# --- in the Repeater ---------------------------------------------------------------------------


def _route(run: SyntheticRun, motion: bool):  # type: ignore[no-untyped-def]
    """Teach the synthetic run, recording 0.05 m steps at 0.5 m/s and 10 Hz when ``motion``."""
    teacher = Teacher()
    for k, image in enumerate(run.frames):
        if motion:
            teacher.add(image, timestamp=0.1 * k, forward_speed=0.5, turn_rate=0.0)
        else:
            teacher.add(image)
    return teacher.finish()


def _taught_frame_errors(rep: Repeater, run: SyntheticRun, step: float | None) -> np.ndarray:
    errors = []
    centre = rep.route.paths[len(rep.route.paths) // 2]
    ends = np.append(centre.start_frames, rep.route.n_frames)
    for k, frame in enumerate(run.frames):
        result = rep.step(frame, travelled=step)
        seg = result.paths[len(result.paths) // 2].segment
        lo, hi = int(ends[seg]), int(ends[seg + 1]) - 1
        errors.append(0 if lo <= k <= hi else min(abs(k - lo), abs(k - hi)))
    return np.asarray(errors)


def test_motion_prior_tracks_the_synthetic_repeat(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    teach_run, repeat_run = synthetic_runs
    route = _route(teach_run, motion=True)
    rep = Repeater(route)
    assert rep.uses_motion
    errors = _taught_frame_errors(rep, repeat_run, step=0.05)  # the true step
    assert errors.max() <= 3, errors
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
    moving = Repeater(route)
    for frame in still:
        moving.step(frame, travelled=0.05)
    blind = Repeater(route, repeat=RepeatConfig(motion_prior=False))
    assert not blind.uses_motion
    for frame in still:
        blind.step(frame)
    centre = route.paths[1]
    ends = np.append(centre.start_frames, route.n_frames)
    assert int(ends[blind.segments[1] + 1]) < 20  # the local window cannot move it far
    lo, hi = ends[moving.segments[1]], ends[moving.segments[1] + 1] - 1
    assert lo - 5 <= 30 <= hi + 5


def test_route_without_motion_localizes_as_before(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    teach_run, repeat_run = synthetic_runs
    bare = _route(teach_run, motion=False)
    rep = Repeater(bare)
    assert not rep.uses_motion
    off = Repeater(bare, repeat=RepeatConfig(motion_prior=False))
    for frame in repeat_run.frames[:40]:
        a, b = rep.step(frame), off.step(frame)
        assert [p.segment for p in a.paths] == [p.segment for p in b.paths]
    assert a.spread_m is None and a.to_dict()["spread_m"] is None


def test_commanded_speed_and_stamps_move_the_belief(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun],
) -> None:
    """Without a measured distance, the belief moves by the last command's speed x the time
    between the stamps."""
    teach_run, _ = synthetic_runs
    route = _route(teach_run, motion=True)
    rep = Repeater(route)
    assert rep._progress is not None
    rep.step(teach_run.frames[0], stamp=10.0)
    speed = rep._last_speed
    assert speed > 0
    before = rep._progress.belief @ rep._progress.distance
    rep._progress.predict(0.0)  # no-op reference
    rep._predict(stamp=12.0, travelled=None)  # 2 s later
    after = rep._progress.belief @ rep._progress.distance
    assert after - before == pytest.approx(2.0 * speed, abs=0.02)


def test_sent_speed_and_take_state(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    """A robot the caller stopped does not move along the route; a new Repeater with other
    settings continues from the old one's belief."""
    teach_run, _ = synthetic_runs
    route = _route(teach_run, motion=True)
    rep = Repeater(route)
    assert rep._progress is not None
    rep.step(teach_run.frames[0], stamp=0.0)
    rep.sent(0.0)
    mean = rep._progress.belief @ rep._progress.distance
    rep._predict(stamp=5.0, travelled=None)  # 5 s later, stopped all along
    assert rep._progress.belief @ rep._progress.distance == pytest.approx(mean, abs=0.02)
    for k in range(1, 20):
        rep.step(teach_run.frames[k], travelled=0.05)
    other = Repeater(route, repeat=RepeatConfig(align_px=8))
    other.take_state(rep)
    assert other._progress is not None
    np.testing.assert_array_equal(other._progress.belief, rep._progress.belief)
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
    assert rep._progress is not None
    before = rep._progress.belief.copy()
    with pytest.raises(FrameError, match="must be a finite number"):
        rep.step(teach_run.frames[0], **kwargs)  # type: ignore[arg-type]
    np.testing.assert_array_equal(rep._progress.belief, before)
    assert rep.frame == 0
