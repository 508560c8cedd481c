"""Closed-loop teach and repeat in the built-in worlds: a short hallway run must succeed."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("skimage")

from gisthoming.cli import main
from gisthoming.config import Config
from gisthoming.routefile import load_route
from gisthoming.sim.engine import CameraConfig, Simulator
from gisthoming.sim.experiment import builtin_scenes, run_experiment
from gisthoming.sim.runs import TeachRun, TrialConfig, repeat_trial, teach_run
from gisthoming.sources import open_source

pytestmark = pytest.mark.slow  # closed-loop runs

HALLWAY_M = 3.0


@pytest.fixture(scope="module")
def hallway_taught() -> Iterator[tuple[Simulator, TeachRun]]:
    scene, _ = builtin_scenes("hallway", length_m=HALLWAY_M)
    with Simulator(scene) as sim:
        yield sim, teach_run(sim, seed=0)


def test_teach_records_the_route_from_the_camera(hallway_taught: tuple[Simulator, TeachRun]
                                                 ) -> None:
    _, taught = hallway_taught
    route = taught.route
    assert route.input_size == (640, 480)
    assert route.config.control.hfov_deg == 60.0  # the simulated camera's
    assert abs(taught.length_m - HALLWAY_M) < 0.15
    assert min(route.segments) > 5
    # The follower's commands are stored as the taught motion (feed-forward in turns).
    assert np.nanmedian(route.motion.forward_speed) == pytest.approx(0.3, abs=0.01)
    assert taught.collisions == 0


def test_repeat_from_an_offset_start_reaches_the_goal(
    hallway_taught: tuple[Simulator, TeachRun],
) -> None:
    sim, taught = hallway_taught
    for index in range(2):
        trial = repeat_trial(sim, taught, TrialConfig(), index=index, seed=0)
        assert trial.score.success, trial.score.reason
        start_offset = math.hypot(trial.start.x, trial.start.y)
        assert 0.0 < start_offset <= 0.3
        assert trial.score.cross_track_mean_m < 0.25
        assert trial.score.goal_error_m < 0.5
        assert trial.score.segments_reached >= trial.score.segments - 3  # localized to the end


def test_a_route_taught_by_the_camera_alone_repeats_with_its_pace(
    hallway_taught: tuple[Simulator, TeachRun],
) -> None:
    """Taught from frames and stamps only (no odometry): the repeat estimates its pace and
    still reaches the goal."""
    sim, _ = hallway_taught
    tc = TrialConfig(record_motion=False)
    taught = teach_run(sim, trial=tc, seed=0)
    route = taught.route
    assert np.isnan(route.motion.forward_speed).all()
    assert np.isfinite(route.motion.timestamps).all()
    # How it turned, the views measured: the follower's small steering corrections, a few
    # degrees per second.
    from gisthoming.localize import px_per_radian
    from gisthoming.route import view_turn_rate

    assert np.isnan(route.motion.turn_rate).all()
    rate = view_turn_rate(route, px_per_radian(route.config.image.width,
                                               route.config.control.hfov_deg))
    assert rate is not None
    assert np.isfinite(rate).all() and np.abs(rate).max() < 0.5 and np.abs(rate).max() > 0.005
    trial = repeat_trial(sim, taught, tc, index=0, seed=0)
    assert trial.score.success, trial.score.reason
    assert trial.score.goal_error_m < 0.5
    from gisthoming.repeat import Repeater

    assert Repeater(route).estimates_pace


def test_the_simulated_robot_obeys_the_robot_loop(
    hallway_taught: tuple[Simulator, TeachRun],
) -> None:
    """The simulator drives through the robot loop: a normal repeat drives, and with a
    confidence threshold no view can meet the loop holds the robot still (lost) until the
    trial times out, exactly as the ROS node would."""
    from gisthoming.config import SafetyConfig

    sim, taught = hallway_taught
    tc = TrialConfig(timeout_factor=0.2)  # a start beside the route, turned away
    normal = repeat_trial(sim, taught, tc, seed=3)
    assert normal.actions.get("drive", 0) > 10 and "lost" not in normal.actions
    held = repeat_trial(sim, taught, tc, seed=3, safety=SafetyConfig(min_confidence=1.0))
    assert set(held.actions) == {"lost"} and held.actions["lost"] == len(held.trajectory)
    assert np.ptp(held.trajectory[:, :2], axis=0).max() < 1e-9  # it never moved
    assert not held.score.success and held.score.progress_m < 0.01


def test_thesis_controller_still_runs(hallway_taught: tuple[Simulator, TeachRun]) -> None:
    sim, taught = hallway_taught
    thesis = dataclasses.replace(Config().repeat, localization="algorithm2")
    trial = repeat_trial(sim, taught, TrialConfig(lateral_offset_m=0.1, heading_offset_deg=3),
                         seed=1, repeat=thesis)
    assert trial.score.frames > 20
    assert trial.score.progress_m > 1.0


def test_experiment_is_deterministic_under_a_seed() -> None:
    scene, again = builtin_scenes("hallway", length_m=1.5)
    tc = TrialConfig(camera=CameraConfig(width=320, height=240))
    runs = [run_experiment(scene, again, trials=1, seed=s, trial=tc) for s in (4, 4, 5)]
    a, b, c = (r.trials[0].trajectory for r in runs)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)
    for p, q in zip(runs[0].teach.route.paths, runs[1].teach.route.paths, strict=True):
        np.testing.assert_array_equal(p.keyframes, q.keyframes)


def test_sim_frame_source_teaches_from_the_command_line(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    with open_source("sim:hallway") as source:
        assert "hallway" in source.description and source.length and source.length > 300
    out = tmp_path / "h.route"
    assert main(["teach", "sim:tight@indoor", "-o", str(out), "-q"]) == 0
    assert "simulated drive through 'tight'" in capsys.readouterr().out
    route = load_route(out)
    assert route.n_frames > 100 and np.isfinite(route.motion.turn_rate).all()
    assert main(["teach", "sim:nowhere", "-o", str(out), "-q"]) == 2
    assert "unknown scenario 'nowhere'" in capsys.readouterr().err
    assert main(["teach", "sim:outdoor@midnight", "-o", str(out), "-q"]) == 2
    assert "midnight" in capsys.readouterr().err


def test_demo_writes_route_plot_video_and_dashboard(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "-q"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert sorted(p.name for p in out.iterdir()) == [
        "dashboard.mp4", "dashboard.png", "results.json", "top_down.png", "turn.route",
    ]
    assert "reached the goal" in printed
    results = json.loads((out / "results.json").read_text())
    assert results["scenario"] == "turn" and results["success_rate"] == 1.0
    assert load_route(out / "turn.route").n_frames == results["teach_frames"]
    picture = cv2.imread(str(out / "dashboard.png"))
    assert picture is not None and picture.shape == (480, 1280, 3)
    video = cv2.VideoCapture(str(out / "dashboard.mp4"))
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) == results["per_trial"][0]["frames"]


def test_outdoor_across_the_change_of_light_reaches_the_goal() -> None:
    """Taught in the afternoon, repeated in the morning light: the views of neighbouring segments
    are nearly alike, and the progress belief (the distance driven) carries the localization to
    the end of the route (measured: 20 m, 2 of 2 with it, 1 of 2 without)."""
    teach_scene, repeat_scene = builtin_scenes("outdoor", length_m=20.0)
    report = run_experiment(teach_scene, repeat_scene, trials=1, seed=0)
    trial = report.trials[0]
    assert report.teach.route.motion.known
    assert trial.score.success, trial.score.reason
    assert trial.score.segments_reached >= trial.score.segments - 3
