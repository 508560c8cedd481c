"""The lost robot in the closed loop: kidnapped mid-repeat, or started anywhere, it must notice,
stand, find the route again and reach the goal; a normal repeat never raises a false alarm."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("skimage")

from gisthoming.sim.engine import Simulator
from gisthoming.sim.experiment import builtin_scenes, lost_summary
from gisthoming.sim.runs import Kidnap, TeachRun, TrialConfig, repeat_trial, teach_run

pytestmark = pytest.mark.slow  # closed-loop runs

HALLWAY_M = 9.0


@pytest.fixture(scope="module")
def hallway() -> Iterator[tuple[Simulator, TeachRun]]:
    scene, _ = builtin_scenes("hallway", length_m=HALLWAY_M)
    with Simulator(scene) as sim:
        yield sim, teach_run(sim, seed=0)


def test_a_kidnapped_robot_notices_stands_and_goes_on(
        hallway: tuple[Simulator, TeachRun]) -> None:
    sim, taught = hallway
    tc = TrialConfig(kidnap=Kidnap(at_fraction=0.4, by_m=3.0, direction="back"))
    trials = [repeat_trial(sim, taught, tc, index=i, seed=0) for i in range(2)]
    for t in trials:
        r = t.relocation
        assert r is not None and r.kidnapped_at is not None
        assert r.kidnap_m == pytest.approx(-3.0, abs=1e-6)
        assert r.detect_frames is not None and r.detect_frames <= 30
        assert r.relocalize_frames is not None and r.relocalize_frames <= 45
        assert not r.false_lost
        assert r.states.get("lost", 0) + r.states.get("relocalizing", 0) > 0
        assert t.actions.get("lost", 0) + t.actions.get("relocalizing", 0) > 0
        assert t.score.success, t.score.reason
    summary = lost_summary(trials)
    assert summary is not None and summary["kidnap_detected_rate"] == 1.0


def test_started_anywhere_it_finds_its_place_and_reaches_the_goal(
        hallway: tuple[Simulator, TeachRun]) -> None:
    sim, taught = hallway
    t = repeat_trial(sim, taught, TrialConfig(start_anywhere=True), index=0, seed=0)
    r = t.relocation
    assert r is not None and r.relocalize_frames is not None and r.relocalize_frames <= 30
    assert r.states.get("relocalizing", 0) > 0  # it stood while it confirmed the place
    assert t.score.success, t.score.reason


def test_a_normal_repeat_raises_no_false_alarm(hallway: tuple[Simulator, TeachRun]) -> None:
    sim, taught = hallway
    t = repeat_trial(sim, taught, TrialConfig(), index=0, seed=0)
    assert t.score.success and t.relocation is not None
    assert not t.relocation.false_lost
    assert set(t.relocation.states) <= {"tracking", "uncertain"}
