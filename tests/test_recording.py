"""The dashboard recorder as a robot-loop observer, and the video writer under it."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

import gisthoming.video as video_module
from gisthoming.control import STOP
from gisthoming.dashboard import STOP_COLOUR, DashboardRecorder, step_caption
from gisthoming.errors import GisthomingError
from gisthoming.loop import Action, LoopStep, RobotLoop
from gisthoming.repeat import Repeater
from gisthoming.synthetic import SyntheticRun
from gisthoming.teach import teach
from gisthoming.video import VideoWriter, h264_ffmpeg, video_codec

REPEAT_FRAMES = 12


@pytest.fixture(scope="module")
def steps(synthetic_runs: tuple[SyntheticRun, SyntheticRun]) -> list[LoopStep]:
    """Robot-loop steps: 12 repeat frames, then a stale frame and a no-frame stop."""
    taught, repeated = synthetic_runs
    loop = RobotLoop(Repeater(teach(taught.frames)), replay=True)
    out = [loop.step(f, stamp=0.1 * k) for k, f in enumerate(repeated.frames[:REPEAT_FRAMES])]
    out.append(loop.step(repeated.frames[REPEAT_FRAMES], age_s=1e3))
    idle = loop.idle(1e3)
    assert idle is not None
    out.append(idle)
    assert [s.action for s in out[-2:]] == [Action.STALE, Action.NO_FRAME]
    assert all(s.result is not None for s in out[:REPEAT_FRAMES])
    return out


@pytest.fixture()
def segments() -> tuple[int, ...]:
    return (4, 4, 4)  # segments per path, for the progress bars' labels only


def _read(path: Path) -> tuple[list[np.ndarray], str, float]:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), path
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode("ascii", "replace")
    fps = cap.get(cv2.CAP_PROP_FPS)
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames, fourcc.lower(), fps


def _feed(rec: DashboardRecorder, steps: list[LoopStep]) -> None:
    for s in steps:
        rec.on_step(s)


def test_a_video_of_the_steps_with_results(tmp_path: Path, steps: list[LoopStep],
                                           segments: tuple[int, ...]) -> None:
    target = tmp_path / "dash.mp4"
    rec = DashboardRecorder(segments, target, fps=10.0)
    _feed(rec, steps)
    assert not target.exists()  # written beside it until closed
    rec.close()
    rec.close()  # the loop closes it, then the command line: fine
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dash.mp4"]
    frames, fourcc, fps = _read(target)
    h, w = steps[0].image.shape[:2]  # type: ignore[union-attr]
    assert len(frames) == REPEAT_FRAMES == rec.written == rec.frames  # stale, no_frame: not drawn
    assert frames[0].shape == (h, 2 * w, 3)
    assert rec.codec == video_codec(target)
    assert fourcc in (("h264", "avc1") if rec.codec == "h264" else ("mp4v", "fmp4"))
    assert fps == pytest.approx(10.0)


def test_h264_when_imageio_ffmpeg_is_installed(tmp_path: Path, steps: list[LoopStep],
                                                segments: tuple[int, ...]) -> None:
    pytest.importorskip("imageio_ffmpeg")
    assert h264_ffmpeg() is not None  # its FFmpeg has libx264
    warned: list[str] = []
    rec = DashboardRecorder(segments, tmp_path / "d.mp4", warn=warned.append)
    _feed(rec, steps)
    rec.close()
    assert rec.codec == "h264" and not warned
    assert _read(tmp_path / "d.mp4")[1] in ("h264", "avc1")


def test_without_h264_mp4v_and_one_warning(tmp_path: Path, steps: list[LoopStep],
                                           segments: tuple[int, ...],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(video_module, "h264_ffmpeg", lambda: None)
    warned: list[str] = []
    rec = DashboardRecorder(segments, tmp_path / "d.mp4", warn=warned.append)
    _feed(rec, steps)
    rec.close()
    assert rec.codec == "mp4v"
    assert len(warned) == 1 and "\n" not in warned[0] and "imageio-ffmpeg" in warned[0]
    frames, fourcc, _ = _read(tmp_path / "d.mp4")
    assert fourcc in ("mp4v", "fmp4") and len(frames) == REPEAT_FRAMES  # MPEG-4 Part 2


def test_every_keeps_one_frame_in_n_and_speed_sets_the_rate(
        tmp_path: Path, steps: list[LoopStep], segments: tuple[int, ...]) -> None:
    rec = DashboardRecorder(segments, tmp_path / "d.avi", fps=10.0, every=4, speed=4.0)
    _feed(rec, steps)
    rec.close()
    frames, fourcc, fps = _read(tmp_path / "d.avi")
    assert rec.codec == "mjpg" and fourcc == "mjpg"
    assert len(frames) == rec.written == 3  # steps 0, 4, 8 of 12
    assert fps == pytest.approx(10.0)  # 10 Hz camera x 4 speed / 4 kept


def test_discard_leaves_nothing_before_or_after_close(tmp_path: Path, steps: list[LoopStep],
                                                      segments: tuple[int, ...]) -> None:
    rec = DashboardRecorder(segments, tmp_path / "a.mp4")
    _feed(rec, steps[:3])
    [tmp] = [p.name for p in tmp_path.iterdir()]  # a name of its own, the suffix kept last
    assert re.fullmatch(r"\.a\.mp4\.[0-9a-f]{12}\.tmp\.mp4", tmp), tmp
    rec.discard()
    rec.discard()
    assert list(tmp_path.iterdir()) == []
    rec = DashboardRecorder(segments, tmp_path / "b.mp4")
    _feed(rec, steps[:3])
    rec.close()  # the loop closed it at the end of its trial; then the run failed
    assert (tmp_path / "b.mp4").is_file()
    rec.discard()
    assert list(tmp_path.iterdir()) == []


def test_png_frames_and_snapshot(tmp_path: Path, steps: list[LoopStep],
                                 segments: tuple[int, ...]) -> None:
    folder = tmp_path / "frames"
    rec = DashboardRecorder(segments, folder, every=5)
    rec.snapshot_at(7)
    _feed(rec, steps)
    rec.close()
    assert sorted(p.name for p in folder.iterdir()) == [
        "dashboard_00000.png", "dashboard_00005.png", "dashboard_00010.png"]
    assert rec.snapshot is not None  # step 7 is not stored but kept
    assert cv2.imread(str(folder / "dashboard_00005.png")).shape == rec.snapshot.shape
    rec.discard()
    assert list(folder.iterdir()) == []
    only = DashboardRecorder(segments)  # no video: the snapshot alone
    only.snapshot_at(2)
    _feed(only, steps)
    assert only.snapshot is not None and only.written == 0


def test_the_footer_shows_the_action_and_the_command_sent(steps: list[LoopStep],
                                                          segments: tuple[int, ...]) -> None:
    drive = steps[5]
    lost = dataclasses.replace(drive, action=Action.LOST, command=STOP)
    assert drive.action is Action.DRIVE
    caption, footer = step_caption(drive)
    assert f"frame {drive.result.frame}" in caption  # type: ignore[union-attr]
    assert footer.startswith("DRIVE  sent ") and f"{drive.command.linear:.2f} m/s" in footer
    assert step_caption(lost)[1] == "LOST  sent 0.00 m/s, +0.00 rad/s"

    def red_in_footer(step: LoopStep) -> int:
        rec = DashboardRecorder(segments)
        rec.snapshot_at(0)
        rec.on_step(step)
        assert rec.snapshot is not None
        h = step.image.shape[0]  # type: ignore[union-attr]
        band = rec.snapshot[h - 24:h, : rec.snapshot.shape[1] // 2].astype(int)
        b, g, r = STOP_COLOUR
        return int((np.abs(band - (b, g, r)).sum(axis=2) < 60).sum())

    assert red_in_footer(lost) > 50  # the stop is written in red
    assert red_in_footer(drive) == 0


def test_video_writer_grey_odd_sizes_and_errors(tmp_path: Path) -> None:
    for name in ("odd.mp4", "odd.avi"):
        with VideoWriter(tmp_path / name, 5.0) as out:
            for k in range(4):
                out.write(np.full((37, 51), 40 * k, np.uint8))  # grey, odd width and height
        frames, _, _ = _read(tmp_path / name)
        assert len(frames) == 4
        assert frames[0].shape[:2] == (38, 52)  # odd sizes padded by one pixel
    out = VideoWriter(tmp_path / "bad.mp4", 5.0)
    out.write(np.zeros((32, 32, 3), np.uint8))
    with pytest.raises(GisthomingError, match="differs"):
        out.write(np.zeros((16, 32, 3), np.uint8))
    out.discard()
    with pytest.raises(GisthomingError, match="uint8"):
        VideoWriter(tmp_path / "f.mp4", 5.0).write(np.zeros((8, 8, 3), np.float32))
    with pytest.raises(RuntimeError, match="boom"), VideoWriter(tmp_path / "c.mp4", 5.0) as out:
        out.write(np.zeros((32, 32, 3), np.uint8))
        raise RuntimeError("boom")
    assert not (tmp_path / "bad.mp4").exists() and not (tmp_path / "c.mp4").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.avi", "odd.mp4"]
    assert VideoWriter(tmp_path / "none.mp4", 5.0).close() is None  # no frame: no file
    assert not (tmp_path / "none.mp4").exists()
    with pytest.raises(GisthomingError, match=r"\.mp4 or \.avi"):
        video_codec("x.mkv")


def test_a_long_demo_says_how_long_it_takes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    pytest.importorskip("matplotlib")
    import gisthoming.sim.demo as demo

    class StopError(Exception):
        pass

    def stop(*args: object, **kwargs: object) -> None:
        raise StopError

    monkeypatch.setattr(demo, "run_experiment", stop)
    for scenario, note in (("outdoor", True), ("turn", False)):
        with pytest.raises(StopError):
            demo.run_sim_demo(tmp_path / scenario, scenario=scenario, quiet=True)
        err = capsys.readouterr().err
        assert ("expect roughly" in err) is note
        if note:
            assert len(err.strip().splitlines()) == 1
            assert re.search(r"about \d+ frames .* one frame in 4, at 4x speed", err)
        assert list((tmp_path / scenario).iterdir()) == []
