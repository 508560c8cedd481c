"""The robot loop: the one place that decides what a repeating robot is sent."""

from __future__ import annotations

import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from gisthoming.config import RelocalizeConfig, SafetyConfig
from gisthoming.errors import ConfigError, FrameError
from gisthoming.loop import (
    Action,
    JsonLinesLog,
    LoopStep,
    RobotLoop,
    recorded_distance,
    structure,
)
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.sources import Frame
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import teach


@pytest.fixture(scope="module")
def route(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> Route:
    return teach(synthetic_runs[0].frames)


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
    assert loop.summary.actions == {"drive": 2, "finished": 0, "unusable": 0, "blank": 1,
                                    "lost": 1, "relocalizing": 0, "stale": 0, "no_frame": 0}


def test_a_lost_robot_is_not_moved_along_the_route(
    moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """Closed loop: the Repeater is told zero was sent while lost, so its belief stands; with
    the same views (noise: they say nothing) a robot that drives moves on by dead reckoning."""
    shape = synthetic_runs[1].frames[0].shape
    noise = np.random.default_rng(2).integers(0, 256, shape, dtype=np.uint8)
    # The confidence rule alone (the whole-route search would place this noise: the synthetic
    # corridor's walls are noise textures).
    off = RelocalizeConfig(enabled=False)
    stopped = RobotLoop(Repeater(moving_route, relocalize=off), SafetyConfig(min_confidence=1.0))
    driving = RobotLoop(Repeater(moving_route, relocalize=off), SafetyConfig(min_confidence=0.0))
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
    # A view that is not the route's (mirrored): less than full confidence.
    loop.step(np.ascontiguousarray(synthetic_runs[1].frames[0][:, ::-1]), stamp=1.5,
              name="a.png")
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


# --- unusable frames -------------------------------------------------------------------------


def _state(loop: RobotLoop) -> tuple[object, ...]:
    rep = loop.repeater
    belief = rep.belief
    return (list(rep.segments), rep.finished, rep.frame, rep._last_speed,
            None if belief is None else belief.belief.copy())


def test_tiny_frames_are_unusable_and_leave_the_repeater_as_it_was(
    moving_route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """The 2x2-8x8 noise frames that once drove at confidence 0.33-0.60: zero, with a reason;
    the Repeater stays where it was, but for the distance the robot drove until the first of
    them (its belief moves by that, as for any frame), and the next real frame goes on."""
    import copy

    out = io.StringIO()
    loop = RobotLoop(Repeater(moving_route), SafetyConfig(min_confidence=0.2),
                     observers=[JsonLinesLog(out)])
    frames = synthetic_runs[1].frames
    for k in range(5):
        assert loop.step(frames[k], stamp=0.1 * k).action is Action.DRIVE
    before = _state(loop)
    belief = loop.repeater.belief
    assert belief is not None
    moved = copy.deepcopy(belief)
    moved.predict(loop.repeater._last_speed * 0.1)  # sent at 0.4 s, until the first at 0.5 s
    for _ in range(13):
        moved.predict(0.0)  # the others, at the same time: only the belief's own diffusion
    rng = np.random.default_rng(4)
    for n in range(2, 9):
        for shape in ((n, n), (n, n, 3)):
            step = loop.step(rng.integers(0, 256, shape, dtype=np.uint8), stamp=0.5)
            assert step.action is Action.UNUSABLE
            assert (step.command.linear, step.command.angular) == (0.0, 0.0)
            assert "far below the taught 320x240" in step.reason
            assert step.result is not None and step.result.confidence == 0.0
            assert step.result.frame == 5 and not step.result.blank
    after = _state(loop)
    assert after[:3] == before[:3] and after[3] == 0.0  # stopped by the loop
    assert not np.array_equal(after[4], before[4])  # type: ignore[arg-type]
    np.testing.assert_allclose(after[4], moved.belief, atol=1e-12)  # type: ignore[arg-type]
    assert loop.summary.frames == 5 and loop.summary.actions["unusable"] == 14
    assert loop.step(frames[5], stamp=0.5).action is Action.DRIVE
    assert loop.repeater.frame == 6
    records = [json.loads(line) for line in out.getvalue().splitlines()]
    assert records[5]["action"] == "unusable" and "far below" in records[5]["reason"]
    assert records[5]["linear_velocity"] == 0.0 and "reason" not in records[4]


def test_frames_without_structure_are_unusable_whatever_their_size(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """With the size rule off, small noise frames scaled up to the working size have too
    little structure; real views and full-size noise have plenty; a constant frame is blank."""
    loop = RobotLoop(Repeater(route), SafetyConfig(min_frame_fraction=0.0))
    rng = np.random.default_rng(5)
    for shape in ((2, 2), (8, 8, 3), (3, 8), (8, 5, 3)):
        check = loop.check(rng.integers(0, 256, shape, dtype=np.uint8))
        assert not check.usable and "too little structure" in check.reason
        assert check.structure is not None and check.structure < 0.03
    for image in synthetic_runs[1].frames:
        check = loop.check(image)
        assert check.usable and check.structure is not None and check.structure > 0.12
    noise = loop.check(rng.integers(0, 256, (240, 320), dtype=np.uint8))
    assert noise.usable and noise.structure is not None and noise.structure > 0.9
    gradient = np.tile(np.linspace(0, 255, 320).astype(np.uint8), (240, 1))
    assert not loop.check(gradient).usable
    constant = loop.step(np.full((240, 320, 3), 90, np.uint8))
    assert constant.action is Action.BLANK
    assert loop.step(np.zeros((5, 5), np.uint8)).action is Action.BLANK  # constant: blank
    with pytest.raises(FrameError):
        loop.step(np.zeros((10, 10, 2), np.uint8))  # not an image: the caller decides


def test_structure_is_contrast_invariant() -> None:
    image = np.random.default_rng(6).random((200, 600)).astype(np.float32)
    assert structure(image) == pytest.approx(structure(10 + 50 * image), rel=1e-4)
    assert structure(np.full((200, 600), 7.0, np.float32)) == 0.0
    flat = np.full((200, 600), 113.0, np.float32)
    flat[0, 0] += 1e-3  # float rounding in a flat image is no structure
    assert structure(flat) < 0.01


def test_frames_stamped_in_the_future_are_stale(route: Route,
                                                synthetic_runs: tuple[SyntheticRun, SyntheticRun]
                                                ) -> None:  # fmt: skip
    loop = RobotLoop(Repeater(route), SafetyConfig(frame_timeout_s=0.5))
    ahead = loop.step(synthetic_runs[1].frames[0], age_s=-3.0)
    assert ahead.action is Action.STALE and "3.000 s in the future" in ahead.reason
    assert loop.step(synthetic_runs[1].frames[0], age_s=-0.3).action is Action.DRIVE


@pytest.mark.parametrize("field", ["min_frame_fraction", "min_structure"])
def test_unusable_thresholds_are_validated(route: Route, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        RobotLoop(Repeater(route), SafetyConfig(**{field: 1.5}))


def test_cli_repeat_sends_zero_on_unusable_frames(
    route: Route, synthetic_runs: tuple[SyntheticRun, SyntheticRun], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from gisthoming import cli
    from gisthoming.routefile import save_route

    save_route(route, tmp_path / "r.route")
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, image in enumerate(synthetic_runs[1].frames[:6]):
        cv2.imwrite(str(folder / f"{k:02d}.png"), image)
    noise = np.random.default_rng(7).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    cv2.imwrite(str(folder / "02a.png"), noise)
    log = tmp_path / "run.jsonl"
    assert cli.main(["repeat", str(tmp_path / "r.route"), str(folder), "--jsonl", str(log),
                     "-q"]) == 0
    out = capsys.readouterr().out
    assert "repeated 6 frames" in out and "1 unusable" in out
    records = [json.loads(line) for line in log.read_text().splitlines()]
    tiny = records[3]
    assert tiny["name"] == "02a.png" and tiny["action"] == "unusable"
    assert (tiny["linear_velocity"], tiny["angular_velocity"]) == (0.0, 0.0)
    assert "far below the taught" in tiny["reason"]
    assert [r["action"] for r in records].count("drive") == 6


@pytest.mark.slow
def test_the_simulator_stops_on_unusable_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    """Closed loop: every fourth camera frame comes as 6x8 pixels; those steps send zero, the
    Repeater does not see them, and the robot still reaches the goal on the others."""
    pytest.importorskip("mujoco")
    from gisthoming.sim import runs
    from gisthoming.sim.engine import Simulator
    from gisthoming.sim.experiment import builtin_scenes

    scene, _ = builtin_scenes("hallway", length_m=1.5)
    seen = Collect()
    with Simulator(scene) as sim:
        taught = runs.teach_run(sim, seed=0)
        look, calls = runs._look, [0]

        def tiny_every_fourth(*args: object) -> tuple[np.ndarray, bool]:
            image, hit = look(*args)  # type: ignore[arg-type]
            calls[0] += 1
            return (image[::80, ::80] if calls[0] % 4 == 0 else image), hit

        monkeypatch.setattr(runs, "_look", tiny_every_fourth)
        trial = runs.repeat_trial(sim, taught, index=0, seed=0, observers=[seen])
    assert trial.actions["unusable"] >= 5 and trial.score.success, trial.score.reason
    unusable = [s for s in seen.steps if s.action is Action.UNUSABLE]
    assert all((s.command.linear, s.command.angular) == (0.0, 0.0) for s in unusable)
    assert all("far below the taught 640x480" in s.reason for s in unusable)
    frames = [s.result.frame for s in seen.steps if s.action is not Action.UNUSABLE]
    assert frames == list(range(len(frames)))  # the Repeater saw only the usable frames
