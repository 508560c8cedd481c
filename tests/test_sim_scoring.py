"""Scoring of closed-loop trials on hand-made trajectories (numpy only, no simulator)."""

from __future__ import annotations

import numpy as np
import pytest

from gisthoming.sim.scoring import Polyline, SuccessCriteria, score_trial, summarize

L_PATH = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])  # 7 m, one right-angle corner


def test_polyline_length_and_projection() -> None:
    line = Polyline(L_PATH)
    assert line.length == pytest.approx(7.0)
    distance, along = line.project([[2.0, 0.5], [4.5, 1.0], [-1.0, 0.0], [5.0, 4.0]])
    np.testing.assert_allclose(distance, [0.5, 0.5, 1.0, np.hypot(1.0, 1.0)])
    np.testing.assert_allclose(along, [2.0, 5.0, 0.0, 7.0])


def test_polyline_drops_repeated_points_and_validates() -> None:
    line = Polyline([[0, 0], [0, 0], [1, 0], [1, 0]])
    assert len(line.points) == 2 and line.length == pytest.approx(1.0)
    with pytest.raises(ValueError, match="shape"):
        Polyline(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="non-finite"):
        Polyline([[0, 0], [np.nan, 1]])


def test_a_repeat_on_the_taught_path_succeeds_with_zero_error() -> None:
    taught = np.column_stack([np.linspace(0, 10, 101), np.zeros(101)])
    s = score_trial(taught, taught[::2], segments_reached=30, segments=31)
    assert s.success and s.reason == "reached the goal"
    assert s.cross_track_mean_m == pytest.approx(0.0, abs=1e-12)
    assert s.goal_error_m == pytest.approx(0.0, abs=1e-12)
    assert s.progress_m == pytest.approx(10.0) and s.path_length_m == pytest.approx(10.0)
    assert (s.segments_reached, s.segments, s.frames) == (30, 31, 51)


def test_parallel_offset_gives_that_cross_track_error() -> None:
    taught = np.column_stack([np.linspace(0, 10, 101), np.zeros(101)])
    repeat = taught + np.array([0.0, 0.3])
    repeat[-1] = [10.0, 0.2]
    s = score_trial(taught, repeat)
    assert s.success
    assert s.cross_track_max_m == pytest.approx(0.3)
    assert 0.29 < s.cross_track_mean_m < 0.3
    assert s.goal_error_m == pytest.approx(0.2)


def test_stopping_short_fails_and_says_how_far() -> None:
    taught = np.column_stack([np.linspace(0, 10, 101), np.zeros(101)])
    s = score_trial(taught, taught[:90], stopped_because="timed out")
    assert not s.success
    assert s.goal_error_m == pytest.approx(1.1)
    assert s.reason == "stopped 1.10 m from the goal (timed out)"


def test_leaving_the_path_fails_even_if_the_goal_is_reached() -> None:
    taught = np.array([[0.0, 0.0], [10.0, 0.0]])
    detour = np.array([[0.0, 0.0], [5.0, 1.5], [10.0, 0.0]])
    s = score_trial(taught, detour)
    assert not s.success and s.goal_error_m == 0.0
    assert s.cross_track_max_m == pytest.approx(1.5)
    assert s.reason.startswith("left the taught path by more than 1 m at 5.0 m")
    assert score_trial(taught, detour, criteria=SuccessCriteria(path_tolerance_m=2.0)).success


def test_cross_track_is_measured_to_the_nearest_leg_at_a_corner() -> None:
    # Cutting the corner along a diagonal from (3.5, 0) to (4, 0.5): its midpoint is 0.25 m
    # from both legs (not 0.35 m from the corner vertex).
    cut = np.array([[0.0, 0.0], [3.5, 0.0], [4.0, 0.5], [4.0, 3.0]])
    s = score_trial(L_PATH, cut)
    assert s.success
    assert s.cross_track_max_m == pytest.approx(0.0, abs=1e-12)  # vertices lie on the path
    dense = np.vstack([np.linspace(cut[i], cut[i + 1], 50) for i in range(3)])
    s = score_trial(L_PATH, dense)
    assert s.cross_track_max_m == pytest.approx(0.25, abs=0.01)


def test_criteria_validation() -> None:
    with pytest.raises(ValueError, match="goal_tolerance_m"):
        SuccessCriteria(goal_tolerance_m=0)
    with pytest.raises(ValueError, match="path_tolerance_m"):
        SuccessCriteria(path_tolerance_m=float("nan"))


def test_summary_over_trials() -> None:
    taught = np.column_stack([np.linspace(0, 10, 101), np.zeros(101)])
    good = score_trial(taught, taught + np.array([0, 0.1]))
    short = score_trial(taught, taught[:80])
    far = score_trial(taught, taught + np.array([0, 1.2]))
    s = summarize([good, short, far])
    assert (s.trials, s.successes) == (3, 1)
    assert s.success_rate == pytest.approx(1 / 3)
    assert s.cross_track_max_m == pytest.approx(1.2)
    assert s.cross_track_mean_m == pytest.approx((0.1 + 0.0 + 1.2) / 3)
    assert s.goal_error_m == pytest.approx(np.median([good.goal_error_m, 2.1, 1.2]))
    with pytest.raises(ValueError):
        summarize([])


def test_finish_short_is_the_path_left_when_the_repeat_declared_itself_finished() -> None:
    # Along the L: finished at (4.2, 1.5), 0.2 m beside the second leg, 5.5 m along the path.
    repeat = np.array([[0.0, 0.1], [2.0, 0.0], [4.0, 0.5], [4.2, 1.5], [4.1, 2.5]])
    s = score_trial(L_PATH, repeat, finished_at=3)
    assert s.finish_along_m == pytest.approx(5.5)
    assert s.finish_short_m == pytest.approx(7.0 - 5.5)
    at_goal = score_trial(L_PATH, np.vstack([repeat, [[4.1, 3.0]]]), finished_at=5)
    assert at_goal.finish_short_m == pytest.approx(0.0, abs=1e-12)
    beyond = score_trial(L_PATH, np.vstack([repeat, [[4.1, 3.2]]]), finished_at=5)
    assert beyond.finish_along_m == pytest.approx(7.2)  # along the last leg, past the goal
    assert beyond.finish_short_m == pytest.approx(-0.2)
    never = score_trial(L_PATH, repeat)
    assert never.finish_along_m is None and never.finish_short_m is None
    assert never.to_dict()["finish_short_m"] is None
    assert s.to_dict()["finish_short_m"] == 1.5
    with pytest.raises(ValueError, match="finished_at"):
        score_trial(L_PATH, repeat, finished_at=5)


def test_summary_counts_early_finishes_and_the_largest_shortfall() -> None:
    taught = np.column_stack([np.linspace(0, 10, 101), np.zeros(101)])
    on_time = score_trial(taught, taught, finished_at=100)  # 0 m short
    early = score_trial(taught, taught[:96], finished_at=95)  # 0.5 m short
    slightly = score_trial(taught, taught[:99], finished_at=98)  # 0.2 m short: not early
    lost = score_trial(taught, taught[:50])  # never finished
    s = summarize([on_time, early, slightly, lost])
    assert s.finish_short_max_m == pytest.approx(0.5)
    assert s.early_finishes == 1
    assert s.goal_error_m == pytest.approx(np.median([0.0, 0.5, 0.2, 5.1]))  # the median
    none = summarize([lost])
    assert none.finish_short_max_m is None and none.early_finishes == 0
