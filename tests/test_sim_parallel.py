"""Trials in parallel (local processes and a local Dask cluster) give a serial run's numbers."""

from __future__ import annotations

import dataclasses
import json
import socket
from typing import Any

import numpy as np
import pytest

pytest.importorskip("mujoco")

from gisthoming.cli import main
from gisthoming.config import Config
from gisthoming.gistmaps import GistMaps
from gisthoming.sim import runs, teachpool
from gisthoming.sim.engine import CameraConfig, Simulator
from gisthoming.sim.experiment import Report, builtin_scenes, run_experiment
from gisthoming.sim.runs import TrialConfig
from gisthoming.teach import Teacher

pytestmark = pytest.mark.slow  # closed-loop runs

TC = TrialConfig(camera=CameraConfig(width=320, height=240))


@pytest.fixture(scope="module")
def serial() -> Report:
    scene, again = builtin_scenes("hallway", length_m=1.5)
    return run_experiment(scene, again, trials=3, seed=2, trial=TC)


def _same(a: Report, b: Report) -> None:
    assert [t.index for t in b.trials] == [0, 1, 2]
    for s, p in zip(a.trials, b.trials, strict=True):
        np.testing.assert_array_equal(s.trajectory, p.trajectory)
        np.testing.assert_array_equal(s.heading_px, p.heading_px)
        assert s.score == p.score and s.actions == p.actions
    assert a.summary == b.summary


def test_trials_in_two_processes_are_the_serial_trials(serial: Report) -> None:
    scene, again = builtin_scenes("hallway", length_m=1.5)
    parallel = run_experiment(scene, again, trials=3, seed=2, trial=TC, jobs=2)
    _same(serial, parallel)
    assert parallel.settings["jobs"] == 2
    # The trials differ from each other (so equality above says something).
    assert not np.array_equal(serial.trials[0].trajectory[:20], serial.trials[1].trajectory[:20])


def _same_fields(a: Any, b: Any) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        elif f.name != "metadata":  # the time it was made
            assert x == y, f.name


def test_teach_frames_rendered_in_two_processes_make_the_serial_route(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runs, "PARALLEL_TEACH_FRAMES", 0)  # this short drive too
    scene, _ = builtin_scenes("hallway", length_m=1.5)
    taught = []
    for jobs in (1, 2):
        with Simulator(scene, TC.camera, rows=runs.render_rows(TC, Config().image)) as sim:
            taught.append(runs.teach_run(sim, trial=TC, seed=0, jobs=jobs))
    serial, parallel = taught
    assert parallel.timing.frames == serial.timing.frames > teachpool.CHUNK  # two chunks
    np.testing.assert_array_equal(serial.trajectory, parallel.trajectory)
    assert serial.collisions == parallel.collisions
    assert serial.route.n_frames == parallel.route.n_frames == serial.timing.frames
    for a, b in zip(serial.route.paths, parallel.route.paths, strict=True):
        _same_fields(a, b)
    _same_fields(serial.route.motion, parallel.route.motion)
    np.testing.assert_array_equal(serial.route.view_yaw_px, parallel.route.view_yaw_px)
    assert parallel.timing.render_s > 0 and parallel.timing.gisthoming_s > 0
    with pytest.raises(ValueError, match="jobs must be >= 1"):
        runs.teach_run(sim, trial=TC, jobs=0)


def test_teach_workers_that_cannot_build_the_world_are_one_error() -> None:
    from gisthoming.sim.engine import SceneSource
    from gisthoming.sim.errors import SimulationError
    from gisthoming.sim.robot import Pose

    cfg = Config()
    broken = SceneSource("broken", np.zeros((2, 2)), mjcf="<mujoco><nonsense/></mujoco>")
    job = teachpool.MapsJob(broken, TC.camera, None, cfg.image, cfg.gist, cfg.teach.window[1])
    with pytest.raises(SimulationError, match="cannot build world 'broken'"):
        list(teachpool.teach_maps(job, [Pose(0.0, 0.0, 0.0)] * 3, jobs=2))


def test_teacher_refuses_maps_of_another_configuration() -> None:
    teacher = Teacher()
    maps = GistMaps(np.zeros((20, 4, 101), np.float32), (4, 4), blank=False)
    with pytest.raises(ValueError, match="do not come from this configuration"):
        teacher.add_maps(maps, (640, 480))


def test_trials_on_a_local_dask_cluster_are_the_serial_trials(serial: Report) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        scene, again = builtin_scenes("hallway", length_m=1.5)
        remote = run_experiment(scene, again, trials=3, seed=2, trial=TC,
                                scheduler=cluster.scheduler_address)
    _same(serial, remote)
    assert remote.settings["scheduler"].startswith("tcp://127.0.0.1:")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(("extra", "message"), [
    (["--jobs", "0"], "--jobs must be >= 1"),
    (["--scheduler", "tcp://127.0.0.1:{port}"], "cannot reach the Dask scheduler"),
    (["--scheduler", "nonsense"], "address is [tcp://]HOST:PORT"),
])
def test_bad_parallel_options_are_one_line(extra: list[str], message: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    extra = [e.format(port=_free_port()) for e in extra]
    args = ["simulate", "hallway", "--length", "1.5", "--trials", "2", "-q",
            "--width", "320", "--height", "240", *extra]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_json_reports_where_the_time_goes(capsys: pytest.CaptureFixture[str]) -> None:
    main(["simulate", "hallway", "--length", "1.5", "--trials", "2", "--jobs", "2", "-q",
          "--json", "--width", "320", "--height", "240"])
    d = json.loads(capsys.readouterr().out)
    assert d["gisthoming_ms_per_frame"] > 0 and d["render_ms_per_frame"] > 0
    assert d["gisthoming_ms_per_frame"] == d["timing"]["repeat"]["gisthoming_ms"]
    wall = d["timing"]["repeat_wall_seconds"]
    assert wall > 0 and d["settings"]["jobs"] == 2 and d["settings"]["teach_jobs"] == 2


class _Count:
    """An observer of the watched trial: counts its steps and keeps the frames' shapes."""

    def __init__(self) -> None:
        self.steps = 0
        self.shapes: set[tuple[int, ...]] = set()

    def on_step(self, step: object) -> None:
        self.steps += 1
        image = getattr(step, "image", None)
        if image is not None:
            self.shapes.add(image.shape)

    def close(self) -> None:
        pass


def test_a_watched_trial_runs_here_beside_the_workers(serial: Report) -> None:
    scene, again = builtin_scenes("hallway", length_m=1.5)
    seen = _Count()
    watched = run_experiment(scene, again, trials=3, seed=2, trial=TC, jobs=2,
                             watch=lambda route, path: [seen])
    _same(serial, watched)  # watching changes no number
    assert seen.steps == serial.trials[0].score.frames
    here = _Count()
    _same(serial, run_experiment(scene, again, trials=3, seed=2, trial=TC, jobs=1,
                                 watch=lambda route, path: [here]))
    assert here.steps == seen.steps and here.shapes == seen.shapes
    # The observers are shown whole frames.
    assert seen.shapes == {(240, 320, 3)}
