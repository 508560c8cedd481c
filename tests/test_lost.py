"""The lost robot: the whole-route index, the sequence search, the states, the Repeater's use."""

from __future__ import annotations

import numpy as np
import pytest

from gisthoming.config import Config, RelocalizeConfig, SafetyConfig
from gisthoming.loop import Action, RobotLoop
from gisthoming.lost import CREEP_FIT, CREEP_KEEP_FIT, LostMonitor, State
from gisthoming.relocalize import RouteIndex, SearchAnswer, SequenceSearch
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.synthetic import SyntheticRun

CFG = RelocalizeConfig(margin=0.1, lost_frames=3, confirm_frames=2)


def answer(segment: int, score: float = 0.9, margin: float = 0.3) -> SearchAnswer:
    return SearchAnswer(segment, score, margin)


# --- the state machine, on hand-made evidence --------------------------------------------------

def test_a_place_elsewhere_must_win_lost_frames_in_a_row() -> None:
    mon = LostMonitor(CFG)
    # The best place lies in the belief's window: tracking, whatever its score.
    assert mon.update(answer(5), (3, 9), at_place=0.2).state is State.TRACKING
    # Outside, and better than the belief's place by more than the margin: uncertain...
    d = mon.update(answer(20), (3, 9), at_place=0.5)
    assert d.state is State.UNCERTAIN and d.changed and "segment 20" in d.reason
    assert mon.update(answer(20), (3, 9), at_place=0.5).state is State.UNCERTAIN
    # ... one frame that agrees with the belief again starts the count over.
    assert mon.update(answer(6), (3, 9), at_place=0.9).state is State.TRACKING
    for _ in range(CFG.lost_frames - 1):
        assert mon.update(answer(20), (3, 9), at_place=0.5).state is State.UNCERTAIN
    d = mon.update(answer(20), (3, 9), at_place=0.5)
    assert d.state is State.LOST and d.reason.startswith("lost")


def test_a_small_lead_or_an_aliased_place_does_not_count() -> None:
    mon = LostMonitor(CFG)
    for _ in range(10):  # better than the belief's place, but by less than the margin
        assert mon.update(answer(20, 0.9), (3, 9), at_place=0.85).state is State.TRACKING
    for _ in range(10):  # far better, but the rest of the route fits nearly as well
        assert mon.update(answer(20, 0.9, margin=0.05), (3, 9),
                          at_place=0.2).state is State.TRACKING


def test_lost_until_a_place_stands_out_then_confirmed_by_the_belief() -> None:
    mon = LostMonitor(CFG)
    mon.reset(lost=True, reason="lost: started anywhere")
    d = mon.update(answer(12, margin=0.05), (0, 40), at_place=0.0)
    assert d.state is State.LOST and "no place" in d.reason
    d = mon.update(answer(12, margin=0.3), (0, 40), at_place=0.0)
    assert d.state is State.RELOCALIZING and d.changed
    # The belief, seeded there, must agree for confirm_frames frames; while the robot moves,
    # frames in which the place no longer stands out do not count; a robot standing still
    # sees the same view, which need not stand out again.
    for _ in range(3):
        d = mon.update(answer(12, margin=0.02), (10, 17), 0.9, moved=True)
        assert d.state is State.RELOCALIZING and "waiting" in d.reason
    assert mon.update(answer(12, margin=0.02), (10, 17), 0.9,
                      moved=False).state is State.RELOCALIZING
    d = mon.update(answer(13), (10, 17), 0.9)
    assert d.state is State.TRACKING and "relocalized" in d.reason


def test_relocalizing_falls_back_to_lost_when_the_search_moves_away() -> None:
    mon = LostMonitor(CFG)
    mon.reset(lost=True)
    assert mon.update(answer(12), (0, 40), 0.0).state is State.RELOCALIZING
    d = mon.update(answer(30), (10, 17), 0.9)
    assert d.state is State.LOST and "did not confirm" in d.reason


# --- the sequence search ---------------------------------------------------------------------

def test_the_sequence_settles_where_single_views_alias() -> None:
    """Every frame fits its true segment and one decoy equally well; only the sequence of
    places, moving as the robot drives, tells them apart."""
    rng = np.random.default_rng(0)
    search = SequenceSearch(np.full(40, 1.0), memory=8)
    true, decoys, got = 10.0, [], []
    for _ in range(24):
        fit = rng.normal(0.0, 0.05, 40)
        decoy = int(rng.integers(0, 40))
        fit[int(true)] = fit[decoy] = 1.0
        decoys.append(decoy)
        got.append(search.update(fit, travelled=0.5).segment)
        true += 0.5
    assert got[-1] == int(true - 0.5)
    assert all(abs(g - (10 + 0.5 * k)) <= 1 for k, g in enumerate(got) if k >= 6)


def test_repeating_one_view_does_not_make_the_search_surer() -> None:
    search = SequenceSearch(np.full(10, 1.0), memory=5)
    fit = np.linspace(0.0, 1.0, 10)
    first = search.update(fit, 0.0)
    for _ in range(30):
        last = search.update(fit, 0.0)
    assert last.segment == first.segment == 9
    assert last.score == pytest.approx(first.score, abs=1e-9)  # a weighted mean, not a sum


def test_the_index_finds_a_taught_view_and_is_calibrated(moving_route: Route) -> None:
    index = RouteIndex.of_route(moving_route, 32)
    centre = moving_route.paths[1]
    hits = 0
    for s in range(index.n_segments):
        views = [np.asarray(p.keyframes[np.searchsorted(p.start_frames, centre.start_frames[s],
                                                        side="right") - 1])[None, :]
                 for p in moving_route.paths]
        fit = index.fit(views)
        hits += int(np.argmax(fit)) == s
    assert hits >= index.n_segments - 1
    assert index.scale > 0 and index.rows.shape == (3, index.n_segments, index.dims)


def test_the_index_scores_each_segment_by_its_best_shift() -> None:
    """Scores: for each segment, the best over the shifts of the paths' mean correlation of
    projected view and projected mean (here against the definition, computed directly)."""
    rng = np.random.default_rng(4)
    means = [rng.random((40, 24)) for _ in range(3)]
    index = RouteIndex(np.arange(40) * 3, means, means, 8)
    views = [rng.random((5, 24)) for _ in range(3)]

    def unit(x: np.ndarray) -> np.ndarray:
        y = (x - index.centre) @ index.basis.T
        return y / np.linalg.norm(y, axis=-1, keepdims=True)

    corr = np.mean([unit(v) @ unit(m).T for v, m in zip(views, means, strict=True)], axis=0)
    np.testing.assert_allclose(index.scores(views), corr.max(axis=0), atol=1e-5)
    best = [int(np.argmax(corr[:, s])) for s in range(40)]
    assert len(set(best)) > 1  # the best shift differs between segments


# --- in the Repeater and the robot loop --------------------------------------------------------

def test_start_anywhere_stands_or_creeps_until_the_place_is_found(
        moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    frames = synthetic_runs[1].frames
    rep = Repeater(moving_route)
    rep.reset(anywhere=True)
    assert rep.relocalizer is not None and rep.relocalizer.unplaced
    other = Repeater(moving_route)  # new settings mid-run keep it
    other.take_state(rep)
    assert other.relocalizer is not None and other.relocalizer.unplaced
    start = 30
    states, places = [], []
    for k, image in enumerate(frames[start:start + 20]):
        res = rep.step(image, stamp=0.1 * k)
        states.append(res.state)
        places.append(res.place)
        if res.state == "relocalizing":
            assert res.command.linear == 0.0 and res.command.angular == 0.0
        elif res.state == "lost":  # creeping on where the views fit the route, else standing
            assert res.command.linear in (0.0, pytest.approx(rep.config.relocalize.start_speed))
    assert states[0] in ("lost", "relocalizing")
    assert "tracking" in states
    assert not rep.relocalizer.unplaced  # found: a later lost state stands (search_speed 0)
    found = states.index("tracking")
    assert found <= 10
    # The repeat run's frame q shows about the teach run's frame q (same speed, same start).
    assert places[found] is not None and abs(places[found] - (start + found)) <= 6


def test_a_kidnapped_repeater_notices_and_finds_the_route_again(
        moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    frames = synthetic_runs[1].frames
    rep = Repeater(moving_route)
    seen = []
    order = list(range(0, 20)) + list(range(45, len(frames)))
    for k, q in enumerate(order):
        res = rep.step(frames[q], stamp=0.1 * k)
        seen.append((q, res.state, res.place))
    before = [s for q, s, _ in seen[:20]]
    assert set(before) <= {"tracking", "uncertain"}  # no false alarm before the kidnap
    after = [s for _, s, _ in seen[20:]]
    assert "lost" in after or "relocalizing" in after
    q, state, place = seen[-1]
    assert state == "tracking" and place is not None and abs(place - q) <= 6


def test_the_thesis_has_no_lost_state(moving_route: Route) -> None:
    thesis = Config().thesis()
    rep = Repeater(moving_route, repeat=thesis.repeat, relocalize=thesis.relocalize)
    assert rep.relocalizer is None and rep.state is State.TRACKING
    assert rep.relocalize() is False
    off = Repeater(moving_route, relocalize=RelocalizeConfig(enabled=False))
    assert off.relocalizer is None


def test_the_loop_holds_a_lost_robot_or_turns_it_on_the_spot(
        moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    frame = synthetic_runs[1].frames[10]
    for turn in (0.0, 0.3):
        rep = Repeater(moving_route, relocalize=RelocalizeConfig(search_turn=turn))
        assert rep.relocalize() is True
        step = RobotLoop(rep, SafetyConfig(min_confidence=0.0)).step(frame, stamp=0.0)
        assert step.action in (Action.LOST, Action.RELOCALIZING)
        assert step.reason and step.command.linear == 0.0
        if step.action is Action.LOST:
            assert step.command.angular == pytest.approx(turn)
        else:
            assert step.command.angular == 0.0


def test_a_lost_robot_creeps_on_only_where_the_views_fit_the_route(
        moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    # A margin no place can reach: the robot stays lost whatever it sees.
    cfg = RelocalizeConfig(search_speed=0.1, margin=100.0)
    rep = Repeater(moving_route, relocalize=cfg)
    loop = RobotLoop(rep, SafetyConfig(min_confidence=0.0, min_structure=0.0))
    rep.relocalize()
    step = loop.step(synthetic_runs[1].frames[10], stamp=0.0)
    assert step.action is Action.LOST and rep.relocalizer is not None
    assert rep.relocalizer.answer is not None and rep.relocalizer.answer.score >= CREEP_FIT
    assert step.command.linear == pytest.approx(0.1)
    assert abs(step.command.angular) <= rep.config.control.max_angular
    # Views that fit no place of the route: it stands.
    noise = np.random.default_rng(0).integers(0, 256, synthetic_runs[1].frames[10].shape,
                                              dtype=np.uint8)
    rep.relocalize()
    step = loop.step(noise, stamp=0.1)
    assert step.action is Action.LOST and rep.relocalizer.answer.score < CREEP_FIT
    assert step.command.linear == 0.0
    # Off by default: a lost robot stands still ...
    still = Repeater(moving_route, relocalize=RelocalizeConfig(margin=100.0))
    still.relocalize()
    step = RobotLoop(still, SafetyConfig(min_confidence=0.0)).step(synthetic_runs[1].frames[10],
                                                                  stamp=0.0)
    assert step.action is Action.LOST and step.command.linear == 0.0
    # ... but one started anywhere creeps on at start_speed (0.1 m/s by default) until found,
    # and stands with start_speed 0.
    for start_speed in (0.1, 0.0):
        rep = Repeater(moving_route, relocalize=RelocalizeConfig(margin=100.0,
                                                                 start_speed=start_speed))
        rep.reset(anywhere=True)
        step = RobotLoop(rep, SafetyConfig(min_confidence=0.0)).step(
            synthetic_runs[1].frames[10], stamp=0.0)
        assert step.action is Action.LOST
        assert step.command.linear == pytest.approx(start_speed)


def test_a_creeping_robot_goes_on_through_views_that_fit_a_little_less(
        moving_route: Route) -> None:
    rep = Repeater(moving_route, relocalize=RelocalizeConfig(search_speed=0.1))
    reloc = rep.relocalizer
    assert reloc is not None
    reloc.force()
    assert CREEP_KEEP_FIT < 0.25 < CREEP_FIT < 0.35
    # It sets off only where the views fit by CREEP_FIT, and stops below CREEP_KEEP_FIT.
    for score, speed in ((0.25, 0.0), (0.35, 0.1), (0.25, 0.1), (0.15, 0.0), (0.25, 0.0)):
        reloc.answer = SearchAnswer(3, score, 0.0)
        assert reloc.creep_speed() == pytest.approx(speed), score


def test_relocalize_settings_are_checked() -> None:
    from gisthoming.errors import ConfigError

    for key, bad in (("relocalize.margin", 0.0), ("relocalize.memory_frames", 0.5),
                     ("relocalize.lost_frames", 0), ("relocalize.search_turn", -1.0),
                     ("relocalize.search_speed", -0.1), ("relocalize.start_speed", -0.1),
                     ("relocalize.start_speed", float("nan"))):
        with pytest.raises(ConfigError, match=key):
            Config().replace(**{key: bad})
