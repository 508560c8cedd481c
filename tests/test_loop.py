"""The robot loop: the one place that decides what a repeating robot is sent."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from gisthoming.config import SafetyConfig
from gisthoming.errors import ConfigError
from gisthoming.loop import Action, JsonLinesLog, LoopStep, RobotLoop, recorded_distance
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.sources import Frame
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import Teacher, teach


@pytest.fixture(scope="module")
def route(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> Route:
    return teach(synthetic_runs[0].frames)


@pytest.fixture(scope="module")
def moving_route(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> Route:
    teacher = Teacher()
    for k, image in enumerate(synthetic_runs[0].frames):
        teacher.add(image, timestamp=0.1 * k, forward_speed=0.5, turn_rate=0.0)
    return teacher.finish()


class Collect:
    def __init__(self) -> None:
        self.steps: list[LoopStep] = []
        self.closed = 0

    def on_step(self, step: LoopStep) -> None:
        self.steps.append(step)

    def close(self) -> None:
        self.closed += 1


def test_drive_then_finished(route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
                             ) -> None:
    seen = Collect()
    loop = RobotLoop(Repeater(route), observers=[seen], replay=True)
    for frame in synthetic_runs[1].frames:
        loop.step(frame)
    loop.close()
    actions = [s.action for s in seen.steps]
    assert actions[0] is Action.DRIVE and actions[-1] is Action.FINISHED
    first = actions.index(Action.FINISHED)
    assert set(actions[first:]) == {Action.FINISHED}  # latched
    for s in seen.steps:
        assert s.result is not None
        if s.action is Action.DRIVE:
            assert s.command == s.result.command and s.command.linear > 0
        else:
            assert (s.command.linear, s.command.angular) == (0.0, 0.0)
    assert [s.index for s in seen.steps] == list(range(len(seen.steps)))
    assert sum(s.changed for s in seen.steps) == 2  # drive, then finished
    assert loop.summary.finished_at == seen.steps[first].result.frame  # type: ignore[union-attr]
    assert seen.closed == 1
    loop.close()
    assert seen.closed == 1  # observers are closed once


def test_blank_and_lost_stop_the_robot_and_it_drives_on_after(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    frames = synthetic_runs[1].frames
    loop = RobotLoop(Repeater(route), SafetyConfig(min_confidence=0.3))
    assert loop.step(frames[0]).action is Action.DRIVE
    black = loop.step(np.zeros_like(frames[1]))
    assert black.action is Action.BLANK and black.command.linear == 0.0
    noise = np.random.default_rng(1).integers(0, 256, frames[2].shape, dtype=np.uint8)
    lost = loop.step(noise)
    assert lost.result is not None and lost.result.confidence < 0.3
    assert lost.action is Action.LOST and (lost.command.linear, lost.command.angular) == (0, 0)
    again = loop.step(frames[3])
    assert again.action is Action.DRIVE and again.changed
    assert loop.summary.actions == {"drive": 2, "finished": 0, "blank": 1, "lost": 1,
                                    "stale": 0, "no_frame": 0}


def test_a_lost_robot_is_not_moved_along_the_route(
    moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """Closed loop: the Repeater is told zero was sent while lost, so its belief stands; with
    the same views (noise: they say nothing) a robot that drives moves on by dead reckoning."""
    shape = synthetic_runs[1].frames[0].shape
    noise = np.random.default_rng(2).integers(0, 256, shape, dtype=np.uint8)
    stopped = RobotLoop(Repeater(moving_route), SafetyConfig(min_confidence=1.0))
    driving = RobotLoop(Repeater(moving_route), SafetyConfig(min_confidence=0.0))
    for k in range(30):
        a = stopped.step(noise, stamp=0.1 * k)
        b = driving.step(noise, stamp=0.1 * k)
        assert a.action is Action.LOST and b.action is Action.DRIVE
    belief_a, belief_b = stopped.repeater.belief, driving.repeater.belief
    assert belief_a is not None and belief_b is not None
    mean_a = float(belief_a.belief @ belief_a.distance)
    mean_b = float(belief_b.belief @ belief_b.distance)
    assert mean_a < 0.2 and mean_b > 0.6  # 29 x 0.1 s at 0.3 m/s = 0.87 m


def test_stale_frames_and_silence(route: Route,
                                  synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    loop = RobotLoop(Repeater(route), SafetyConfig(frame_timeout_s=0.5))
    frame = synthetic_runs[1].frames[0]
    stale = loop.step(frame, age_s=0.8)
    assert stale.action is Action.STALE and stale.result is None
    assert stale.command.linear == 0.0 and loop.repeater.frame == 0  # not processed
    assert loop.step(frame, age_s=0.2).action is Action.DRIVE
    assert loop.idle(0.4) is None
    silent = loop.idle(0.6)
    assert silent is not None and silent.action is Action.NO_FRAME and silent.result is None
    assert loop.repeater._last_speed == 0.0  # told the robot was stopped


def test_jsonl_records_the_action_and_what_was_sent(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    out = io.StringIO()
    loop = RobotLoop(Repeater(route), SafetyConfig(min_confidence=1.0),
                     observers=[JsonLinesLog(out)])
    loop.step(synthetic_runs[1].frames[0], stamp=1.5, name="a.png")
    loop.step(synthetic_runs[1].frames[1], name="b.png")
    first, second = (json.loads(line) for line in out.getvalue().splitlines())
    assert first["action"] == "lost" and first["name"] == "a.png"
    assert first["timestamp"] == 1.5 and "timestamp" not in second
    assert first["linear_velocity"] == 0.0 and first["angular_velocity"] == 0.0
    assert first["frame"] == 0 and second["frame"] == 1 and len(first["paths"]) == 3


def test_run_replays_recorded_motion(
    moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """A recording's speeds move the belief by distance; its frames end finished."""
    frames = [Frame(image, k, timestamp=0.1 * k, forward_speed=0.5)
              for k, image in enumerate(synthetic_runs[1].frames)]
    assert recorded_distance(None, frames[0]) == 0.0
    assert recorded_distance(frames[0], frames[1]) == pytest.approx(0.05)
    loop = RobotLoop(Repeater(moving_route), replay=True)
    assert loop.repeater.uses_motion
    summary = loop.run(frames)
    assert summary.frames == len(frames) and summary.last is not None
    assert summary.last.finished and summary.finished_at is not None


def test_pace_at_the_limit_warns_once(route: Route,
                                      synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> None:
    """Every other taught frame (pace 2, beyond pace_range 1.25): one warning, at the latest
    when the loop closes."""
    said: list[str] = []
    loop = RobotLoop(Repeater(route), replay=True, warn=said.append)
    for image in synthetic_runs[0].frames[0:40:2]:
        loop.step(image)
    assert loop.repeater.estimates_pace and loop.repeater.pace_at_limit
    assert said == []  # fewer than PACE_WARNING_FRAMES at the limit so far
    loop.close()
    loop.close()
    assert len(said) == 1 and "repeat.pace_range" in said[0]
    assert loop.summary.warnings == said


def test_safety_is_validated(route: Route) -> None:
    with pytest.raises(ConfigError, match="min_confidence"):
        RobotLoop(Repeater(route), SafetyConfig(min_confidence=2.0))
