"""The Rerun live view: an observer of the robot loop that writes a recording file."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from gisthoming.errors import GisthomingError
from gisthoming.loop import Action, LoopStep, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.route import Route
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import teach

REPEAT_FRAMES = 10
CHUNK = re.compile(r"^Chunk\(\S+\) with (\d+) rows .* - (/\S+) - data columns: \[(.*)\]$")


@pytest.fixture(scope="module")
def route(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> Route:
    return teach(synthetic_runs[0].frames)


def _rows(path: Path, home: Path) -> Counter[tuple[str, str]]:
    """Rows per (entity, component) of a recording, as the Rerun command line reads it.

    ``home``: the command line's home folder (its settings files go there).
    """
    done = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "verify", str(path)],
                          capture_output=True, text=True, timeout=60, env={"HOME": str(home)})
    assert done.returncode == 0, done.stderr
    listing = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "print", str(path)],
                             capture_output=True, text=True, timeout=60, check=True,
                             env={"HOME": str(home)}).stdout
    rows: Counter[tuple[str, str]] = Counter()
    for line in listing.splitlines():
        m = CHUNK.match(line.strip())
        if m:
            for column in m.group(3).split():
                rows[(m.group(2), column)] += int(m.group(1))
    return rows


def _run(route: Route, frames: list[np.ndarray], viewer: object, *,
         truth: bool) -> list[LoopStep]:
    """Drive a loop over the frames with the viewer attached; end with a stale and an idle step."""
    repeater = Repeater(route)
    viewer.attach(repeater)  # type: ignore[attr-defined]
    loop = RobotLoop(repeater, observers=[viewer], replay=True)  # type: ignore[list-item]
    steps = []
    for k, f in enumerate(frames[:REPEAT_FRAMES]):
        pose = np.array([0.1 * k, 0.02 * k, 0.05]) if truth else None
        steps.append(loop.step(f, stamp=0.1 * k, truth_pose=pose))
    steps.append(loop.step(frames[REPEAT_FRAMES], age_s=1e3))
    idle = loop.idle(1e3)
    assert idle is not None
    steps.append(idle)
    loop.close()
    return steps


def test_the_recording_holds_every_step(tmp_path: Path, route: Route,
                                        synthetic_runs: tuple[SyntheticRun, SyntheticRun]
                                        ) -> None:
    pytest.importorskip("rerun")
    from gisthoming.viewer import RerunViewer

    out = tmp_path / "live.rrd"
    taught = np.column_stack([np.linspace(0, 4, 30), np.zeros(30), np.zeros(30)])
    viewer = RerunViewer(route, out, taught_path=taught)
    steps = _run(route, synthetic_runs[1].frames, viewer, truth=True)
    viewer.close()  # the loop closed it already: fine
    assert [s.action for s in steps[-2:]] == [Action.STALE, Action.NO_FRAME]
    data = out.read_bytes()
    assert data[:4] == b"RRF2" and len(data) > 10_000
    rows = _rows(out, tmp_path / "home")
    n, with_result = len(steps), REPEAT_FRAMES
    assert rows[("/command/linear", "Scalars:scalars")] == n  # every step, results or not
    assert rows[("/command/angular", "Scalars:scalars")] == n
    framed = sum(s.image is not None for s in steps)  # not the idle step
    assert framed >= REPEAT_FRAMES and rows[("/camera", "EncodedImage:blob")] == framed
    assert rows[("/confidence", "Scalars:scalars")] == with_result
    assert rows[("/heading/fused", "Scalars:scalars")] == with_result
    for p in range(route.n_paths):
        assert rows[(f"/progress/path_{p}", "Scalars:scalars")] == with_result
        assert rows[(f"/heading/path_{p}", "Scalars:scalars")] == with_result
        assert rows[(f"/search/path_{p}", "BarChart:values")] == with_result
    assert rows[("/belief", "BarChart:values")] == with_result  # the pace belief of the route
    changes = sum(s.changed for s in steps)
    assert changes >= 3  # at least the first action, stale, no_frame
    assert rows[("/action", "TextLog:text")] == changes
    assert rows[("/world/taught", "LineStrips3D:strips")] == 1
    assert rows[("/world/robot", "Arrows3D:vectors")] == with_result
    assert rows[("/world/trail", "LineStrips3D:strips")] >= 2
    assert rows[("/route", "TextDocument:text")] == 1


def test_without_the_simulator_or_a_belief(tmp_path: Path, route: Route,
                                           synthetic_runs: tuple[SyntheticRun, SyntheticRun]
                                           ) -> None:
    """As ``gisthoming repeat --view`` makes it: the route and a file, nothing else."""
    pytest.importorskip("rerun")
    from gisthoming.viewer import RerunViewer

    empty = tmp_path / "empty.rrd"
    RobotLoop(Repeater(route), observers=[RerunViewer(route, empty)], replay=True).run([])
    assert _rows(empty, tmp_path / "home")[("/route", "TextDocument:text")] == 1
    out = tmp_path / "repeat.rrd"
    repeater = Repeater(route, repeat=dataclasses.replace(route.config.repeat,
                                                          progress_belief=False))
    viewer = RerunViewer(route, out, repeater=repeater)
    loop = RobotLoop(repeater, observers=[viewer], replay=True)
    for f in synthetic_runs[1].frames[:REPEAT_FRAMES]:
        loop.step(f)
    loop.close()
    rows = _rows(out, tmp_path / "home")
    assert rows[("/confidence", "Scalars:scalars")] == REPEAT_FRAMES
    assert ("/belief", "BarChart:values") not in rows  # no belief localizer
    assert not any(entity.startswith("/world") for entity, _ in rows)
    viewer.on_step(loop.step(synthetic_runs[1].frames[0]))  # after close: ignored
    assert viewer.steps == REPEAT_FRAMES


def test_image_every_thins_the_camera_only(tmp_path: Path, route: Route,
                                           synthetic_runs: tuple[SyntheticRun, SyntheticRun]
                                           ) -> None:
    pytest.importorskip("rerun")
    from gisthoming.viewer import RerunViewer

    out = tmp_path / "thin.rrd"
    steps = _run(route, synthetic_runs[1].frames, RerunViewer(route, out, image_every=4),
                 truth=False)
    rows = _rows(out, tmp_path / "home")
    kept = sum(s.image is not None for s in steps[::4])  # steps 0, 4, 8
    assert kept == 3 and rows[("/camera", "EncodedImage:blob")] == kept
    assert rows[("/command/linear", "Scalars:scalars")] == len(steps)


def test_bad_arguments(tmp_path: Path, route: Route) -> None:
    pytest.importorskip("rerun")
    from gisthoming.viewer import RerunViewer

    with pytest.raises(GisthomingError, match="recording file"):
        RerunViewer(route)
    with pytest.raises(GisthomingError, match="does not exist"):
        RerunViewer(route, tmp_path / "no" / "such.rrd")
    with pytest.raises(GisthomingError, match=r"\(n, 2\) or \(n, 3\)"):
        RerunViewer(route, tmp_path / "a.rrd", taught_path=np.zeros((4, 5)))


def test_without_rerun_a_clear_error(tmp_path: Path, route: Route,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    from gisthoming.viewer import RerunViewer

    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun now raises ImportError
    with pytest.raises(GisthomingError, match=re.escape('pip install "gisthoming[view]"')):
        RerunViewer(route, tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()


def test_the_viewer_imports_neither_the_simulator_nor_ros() -> None:
    code = ("import sys, gisthoming.viewer; print(sorted(m for m in sys.modules if m.split('.')"
            "[0] in ('mujoco', 'rclpy', 'rosbags') or m.startswith(('gisthoming.sim', "
            "'gisthoming.ros2', 'rerun'))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=True)
    assert done.stdout.strip() == "[]"  # nor Rerun, until a viewer is made


@pytest.mark.slow
def test_simulate_view_records_the_first_trial_over_the_taught_path(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("rerun")
    pytest.importorskip("mujoco")
    import cv2

    from gisthoming.cli import main

    view, video, results = tmp_path / "sim.rrd", tmp_path / "sim.mp4", tmp_path / "r.json"
    main(["simulate", "tight", "--length", "1.0", "--trials", "2", "-q", "--json",
          "--width", "320", "--height", "240", "--view", str(view), "--video", str(video),
          "--output", str(results)])
    capsys.readouterr()
    frames = json.loads(results.read_text())["per_trial"][0]["frames"]  # the first trial's
    rows = _rows(view, tmp_path / "home")
    assert rows[("/world/taught", "LineStrips3D:strips")] == 1
    assert rows[("/world/robot", "Arrows3D:vectors")] == frames
    assert rows[("/confidence", "Scalars:scalars")] == frames
    assert cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT) == frames
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith((".sim", "sim"))) == [
        "sim.mp4", "sim.rrd"]  # no temporary files left


def test_the_commands_fail_early_without_rerun(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    from gisthoming.cli import main

    assert main(["demo", "--synthetic", "--view", str(tmp_path / "d.rrd")]) == 2
    assert "does not go with --synthetic" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "rerun", None)
    for command in (["simulate", "tight", "--trials", "1"], ["demo", "--out", str(tmp_path)]):
        assert main([*command, "-q", "--view", str(tmp_path / "v.rrd")]) == 2
        assert 'pip install "gisthoming[view]"' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # failed before teaching anything
