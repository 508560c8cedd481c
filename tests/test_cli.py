"""End-to-end tests of the ``gisthoming`` command line, run as a user would run it.

The workflows start the real program in a child process (``python -m gisthoming.cli ...``) on
frames the tests write into temporary folders. Most error cases call :func:`gisthoming.cli.main`
in-process (faster; one of each kind still runs as a child process), and so do the tests that
patch the library to interrupt a teach. Real-data tests skip when the shared data is absent.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import math
import os
import stat
import struct
import subprocess
import sys
import time
import zipfile
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

import gisthoming
from crafted import measured_cli
from gisthoming import cli
from gisthoming.config import Config
from gisthoming.synthetic import SyntheticRun

N_FRAMES = 40
ERROR_PREFIX = "gisthoming: error:"
RECORD_KEYS = {
    "frame", "segment", "progress", "heading_px", "angular_velocity", "confidence", "finished",
    "paths",
}  # fmt: skip
PATH_KEYS = {"segment", "offset_px", "weight"}


# --- helpers ---------------------------------------------------------------------------------


def run_cli(*args: str | os.PathLike[str], cwd: Path | None = None,
            timeout: float = 60) -> subprocess.CompletedProcess[str]:  # fmt: skip
    """Run ``python -m gisthoming.cli ARGS`` in a child process and capture its output."""
    return subprocess.run(
        [sys.executable, "-m", "gisthoming.cli", *map(os.fspath, args)],
        cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False,
    )  # fmt: skip


def run_main(capsys: pytest.CaptureFixture[str],
             *args: str | os.PathLike[str]) -> subprocess.CompletedProcess[str]:  # fmt: skip
    """Run ``gisthoming.cli.main(ARGS)`` in-process; its status and output as a child's would be.

    Faster than :func:`run_cli`; an exception escaping ``main`` fails the calling test (where a
    child process would print a traceback).
    """
    argv = [os.fspath(a) for a in args]
    capsys.readouterr()
    try:
        status = cli.main(argv)
    except SystemExit as exc:  # argparse: --help, --version, usage errors
        status = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(argv, status, out, err)


def _reject_constant(name: str) -> Any:
    raise AssertionError(f"non-finite number {name} in JSON output")


def loads(text: str) -> Any:
    """``json.loads`` that fails on NaN / Infinity."""
    return json.loads(text, parse_constant=_reject_constant)


def jsonl(text: str) -> list[dict[str, Any]]:
    """Parse JSON lines (every line must be one JSON object)."""
    records = [loads(line) for line in text.splitlines()]
    assert records and all(isinstance(r, dict) for r in records)
    return records


def ok(result: subprocess.CompletedProcess[str]) -> subprocess.CompletedProcess[str]:
    """Assert a successful run without a traceback; return it."""
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    return result


def assert_user_error(
    result: subprocess.CompletedProcess[str], *, usage: bool = False, mentions: str = ""
) -> str:
    """Exit 2, one ``gisthoming: error:`` line and nothing else, no traceback.

    ``usage``: an argparse error, whose line ends by pointing to the command's ``--help``
    (instead of printing the usage block). Returns the error line.
    """
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    errors = [line for line in lines if line.startswith(ERROR_PREFIX)]
    assert len(errors) == 1, result.stderr
    assert lines == errors, result.stderr
    if usage:
        assert errors[0].endswith(" --help')") and "(see 'gisthoming" in errors[0], errors[0]
    assert mentions.lower() in errors[0].lower(), errors[0]
    return errors[0]


def listing(folder: Path) -> list[str]:
    """Every name in ``folder``, hidden ones included."""
    return sorted(p.name for p in folder.iterdir())


def write_frames(folder: Path, frames: Sequence[np.ndarray], ext: str = "png") -> Path:
    """Write ``frame_0.EXT`` .. ``frame_{N-1}.EXT`` (unpadded numbers: natural sort matters)."""
    folder.mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(frames):
        assert cv2.imwrite(str(folder / f"frame_{i}.{ext}"), frame)
    return folder


def info_json(route: Path, capsys: pytest.CaptureFixture[str] | None = None) -> dict[str, Any]:
    """``gisthoming info ROUTE --json`` parsed (in-process when given ``capsys``)."""
    args = ("info", route, "--json")
    result = ok(run_main(capsys, *args) if capsys is not None else run_cli(*args))
    data = loads(result.stdout)
    assert isinstance(data, dict)
    return data


def teach_to(source: Path, out: Path, *options: str) -> subprocess.CompletedProcess[str]:
    """``gisthoming teach SOURCE -o OUT -q OPTIONS`` that must succeed."""
    result = ok(run_cli("teach", source, "-o", out, "-q", *options))
    assert out.is_file()
    return result


def rebuild_route(src: Path, dst: Path, **header_changes: Any) -> None:
    """Copy a route file member by member, patching its JSON header and re-signing it.

    The header hash is recomputed as ``routefile`` documents it: SHA-256 of
    ``json.dumps(h, sort_keys=True, separators=(",", ":"))`` of the header without the hash.
    """
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for member in zin.infolist():
            data = zin.read(member)
            if member.filename == "gisthoming-route.json":
                header = json.loads(data)
                header.update(header_changes)
                header.pop("header_sha256")
                canonical = json.dumps(header, sort_keys=True, separators=(",", ":"))
                header["header_sha256"] = hashlib.sha256(canonical.encode()).hexdigest()
                data = json.dumps(header, indent=1, sort_keys=True).encode()
            zout.writestr(member, data)


# --- fixtures --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def folders(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, Path]:
    """(teach folder of PNGs, repeat folder of JPEGs), 40 frames each, 320x240."""
    taught, repeated = synthetic_runs
    base = tmp_path_factory.mktemp("frames")
    return (
        write_frames(base / "teach", taught.frames[:N_FRAMES], "png"),
        write_frames(base / "repeat", repeated.frames[:N_FRAMES], "jpg"),
    )


@pytest.fixture(scope="module")
def taught(
    folders: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """A route taught with default options from the teach folder, and the teach run."""
    out = tmp_path_factory.mktemp("route") / "r.route"
    return out, teach_to(folders[0], out)


@pytest.fixture(scope="module")
def route(taught: tuple[Path, subprocess.CompletedProcess[str]]) -> Path:
    return taught[0]


@pytest.fixture(scope="module")
def default_info(route: Path) -> dict[str, Any]:
    return info_json(route)


# --- 1. folder of images: teach -> info -> repeat ----------------------------------------------


def test_python_dash_m_and_installed_script_agree() -> None:
    result = ok(run_cli("--version"))
    assert result.stdout.strip() == f"gisthoming {gisthoming.__version__}"
    script = Path(sys.executable).with_name("gisthoming")
    if not script.exists():
        pytest.skip(f"no installed script at {script}")
    other = subprocess.run([script, "--version"], capture_output=True, text=True, check=False)
    assert other.returncode == 0 and other.stdout == result.stdout


def test_teach_prints_segments_and_bytes(
    taught: tuple[Path, subprocess.CompletedProcess[str]], folders: tuple[Path, Path]
) -> None:
    out, result = taught
    text = result.stdout
    assert f"taught {N_FRAMES} frames from image folder {folders[0]}" in text
    seg_line = next(line for line in text.splitlines() if line.startswith("segments per path:"))
    segments = [int(v) for v in seg_line.split(":")[1].split(",")]
    assert len(segments) == 3 and all(1 <= s <= N_FRAMES for s in segments)
    wrote = next(line for line in text.splitlines() if line.startswith("wrote "))
    assert f"wrote {out}: {out.stat().st_size} bytes" in wrote
    assert "(3 paths, q4)" in wrote
    assert result.stderr == ""  # -q: no progress bar
    assert listing(out.parent) == ["r.route"]  # no temporary file left next to it


def test_info_text(route: Path, default_info: dict[str, Any]) -> None:
    text = ok(run_cli("info", route)).stdout
    assert text.startswith(f"route {route}\n")
    assert f"({N_FRAMES} frames, 320x240)" in text
    assert "paths           3 (window centres at -75, 0, 75 px)" in text
    assert f"{route.stat().st_size} bytes" in text and "(q4)" in text
    assert "segments        " + ", ".join(map(str, default_info["segments"])) in text
    assert ("heading         templates of 12 columns, 960 floats, one per segment for all "
            "paths; keyframes pooled from them") in text
    assert "motion          not recorded" in text


def test_info_json(
    route: Path, default_info: dict[str, Any],
    taught: tuple[Path, subprocess.CompletedProcess[str]],
) -> None:  # fmt: skip
    info = default_info
    assert {"paths", "segments", "bytes", "bytes_per_segment"} <= info.keys()
    assert info["paths"] == 3
    assert info["bytes"] == route.stat().st_size
    segments = info["segments"]
    assert len(segments) == 3
    assert f"segments per path: {', '.join(map(str, segments))}" in taught[1].stdout
    assert info["bytes_per_segment"] == pytest.approx(info["bytes"] / (sum(segments) / 3))
    assert info["n_frames"] == N_FRAMES and info["input_size"] == [320, 240]
    assert info["path_offsets_px"] == [-75, 0, 75]
    assert info["storage"] == "q4" and info["motion_known"] is False
    assert info["layout"]["heading"] == "union" and info["layout"]["keyframes"] == "union"
    assert info["metadata"]["source"].startswith("image folder ")


def test_info_without_motion_knows_no_distance(route: Path, default_info: dict[str, Any]
                                               ) -> None:
    """A route of image files records no speeds: no per-metre figures, and the text says so."""
    info, segments = default_info, default_info["segments"]
    assert info["length_m"] is None
    assert info["segments_per_m"] is None and info["bytes_per_m"] is None
    assert info["frames_per_segment"] == [round(N_FRAMES / s, 2) for s in segments]
    assert info["mean_frames_per_segment"] == round(N_FRAMES / (sum(segments) / 3), 2)
    text = ok(run_cli("info", route)).stdout
    assert "per metre       taught distance unknown" in text


def test_info_reports_storage_per_metre_of_a_route_with_speeds(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    from gisthoming.routefile import save_route
    from gisthoming.teach import Teacher

    teacher = Teacher(Config())
    n, dt, speed = 12, 0.2, 0.5
    for k, frame in enumerate(synthetic_runs[0].frames[:n]):
        teacher.add(frame, timestamp=k * dt, forward_speed=speed, turn_rate=0.0)
    out = tmp_path / "speeds.route"
    n_bytes = save_route(teacher.finish({"source": "test"}), out)
    info = info_json(out, capsys)
    segments = info["segments"]
    assert info["bytes"] == n_bytes == out.stat().st_size
    assert info["length_m"] == pytest.approx((n - 1) * dt * speed)
    assert info["bytes_per_m"] * info["length_m"] == pytest.approx(n_bytes)
    mean_segments = sum(segments) / len(segments)
    assert info["segments_per_m"] == pytest.approx(mean_segments / info["length_m"])
    assert info["bytes_per_segment"] * info["segments_per_m"] == pytest.approx(
        info["bytes_per_m"])
    assert info["mean_frames_per_segment"] == pytest.approx(n / mean_segments, abs=0.005)
    text = ok(run_main(capsys, "info", out)).stdout
    line = next(x for x in text.splitlines() if x.startswith("  per metre       "))
    assert line == (
        f"  per metre       {info['segments_per_m']:.2f} segments, "
        f"{info['bytes_per_m'] / 1024:.2f} KB (taught distance {info['length_m']:.2f} m)"
    )


def test_repeat_writes_one_json_object_per_frame(
    route: Path, folders: tuple[Path, Path], default_info: dict[str, Any], tmp_path: Path
) -> None:
    out = tmp_path / "out.jsonl"
    result = ok(run_cli("repeat", route, folders[1], "--jsonl", out, "-q"))
    assert result.stdout.startswith(f"repeated {N_FRAMES} frames of image folder {folders[1]}")
    records = jsonl(out.read_text())
    assert len(records) == N_FRAMES
    assert [r["frame"] for r in records] == list(range(N_FRAMES))
    # natural order: frame_2 before frame_10
    assert [r["name"] for r in records] == [f"frame_{i}.jpg" for i in range(N_FRAMES)]
    for r in records:
        assert r.keys() >= RECORD_KEYS
        assert 0.0 <= r["progress"] <= 1.0 and 0.0 <= r["confidence"] <= 1.0
        assert isinstance(r["finished"], bool)
        assert len(r["paths"]) == 3
        for p, n_segments in zip(r["paths"], default_info["segments"], strict=True):
            assert p.keys() >= PATH_KEYS and "similarity" not in p
            assert 0 <= p["segment"] < n_segments
            assert math.isfinite(p["offset_px"]) and p["weight"] >= 0
    # the repeat run drives the same stretch: it must get well along the route
    assert records[-1]["progress"] > 0.5


def test_repeat_jsonl_to_stdout_with_curves_and_json_summary(
    route: Path, folders: tuple[Path, Path]
) -> None:
    result = ok(run_cli("repeat", route, folders[1], "--jsonl", "-", "--curves",
                        "--json-summary"))  # fmt: skip
    records = jsonl(result.stdout)  # stdout holds nothing but the JSON lines
    assert [r["frame"] for r in records] == list(range(N_FRAMES))
    for r in records:
        for p in r["paths"]:
            sim = p["similarity"]
            assert isinstance(sim, list) and len(sim) >= 2
            assert len(p["offsets_px"]) == len(sim)
            assert all(math.isfinite(s) for s in sim)
    # with --jsonl - the summary goes to stderr (and no progress bar)
    summary = loads(result.stderr.strip())
    assert summary["frames"] == N_FRAMES
    assert summary["progress"] == pytest.approx(records[-1]["progress"], abs=1e-4)
    assert summary["finished"] == records[-1]["finished"]


def test_repeat_on_the_teach_frames_finishes(
    route: Path, folders: tuple[Path, Path], default_info: dict[str, Any], tmp_path: Path
) -> None:
    out = tmp_path / "self.jsonl"
    result = ok(run_cli("repeat", route, folders[0], "--jsonl", out, "--json-summary", "-q"))
    summary = loads(result.stdout)
    records = jsonl(out.read_text())
    assert summary["frames"] == len(records) == N_FRAMES
    assert summary["segments"] == default_info["segments"]
    assert summary["finished"] is True and summary["progress"] == 1.0
    # A route taught from image files records no motion: the pace belief localizes.
    assert summary["localization"].startswith("progress belief at about one taught frame")
    assert summary["actions"]["drive"] + summary["actions"].get("finished", 0) <= N_FRAMES
    assert summary["final_segments"] == [s - 1 for s in default_info["segments"]]
    last = records[-1]
    assert last["finished"] is True and last["progress"] == 1.0
    first = summary["finished_at_frame"]
    assert first is not None and 0 < first < N_FRAMES
    assert [r["finished"] for r in records] == [i >= first for i in range(N_FRAMES)]
    assert last["angular_velocity"] == 0.0  # a finished route commands a stop


def test_summary_text_without_jsonl(route: Path, folders: tuple[Path, Path]) -> None:
    result = ok(run_cli("repeat", route, folders[0], "-q"))
    assert result.stdout.startswith(f"repeated {N_FRAMES} frames")
    assert "progress 100.0%" in result.stdout and "finished at frame" in result.stdout
    lines = result.stdout.splitlines()
    assert len(lines) == 3
    drive = int(lines[1].split("actions: ")[1].split(" drive")[0])
    finished = int(lines[1].split(", ")[-1].split(" finished")[0])
    assert drive + finished == N_FRAMES and finished >= 1
    assert lines[2].startswith("localization: progress belief")


@pytest.mark.slow
def test_repeat_config_thesis_and_safety(route: Path, folders: tuple[Path, Path],
                                        tmp_path: Path) -> None:
    """repeat --config sets the repeat, control and safety sections; --thesis the thesis's
    repeat; a lost robot (min_confidence above every confidence) is sent nothing."""
    cfg = tmp_path / "strict.json"
    cfg.write_text('{"safety": {"min_confidence": 1.0}, "control": {"gain": 2.0}}',
                   encoding="utf-8")
    log = tmp_path / "strict.jsonl"
    ok(run_cli("repeat", route, folders[0], "--config", cfg, "--jsonl", log, "-q"))
    records = [json.loads(line) for line in log.read_text(encoding="utf-8").splitlines()]
    # Only a frame as decisive as when taught (confidence 1, e.g. a keyframe's own frame)
    # reaches min_confidence 1.
    driven = [r for r in records if r["action"] not in ("lost", "finished")]
    assert all(r["action"] == "drive" and r["confidence"] == 1.0 for r in driven)
    assert sum(r["action"] == "lost" for r in records) > len(records) // 2
    assert all(r["linear_velocity"] == 0 and r["angular_velocity"] == 0
               for r in records if r["action"] == "lost")
    thesis = json.loads(ok(run_cli("repeat", route, folders[0], "--thesis", "--json-summary",
                                   "-q")).stdout)
    assert thesis["localization"].startswith("local window")
    assert "independent paths" in thesis["localization"]
    bad = tmp_path / "teach.json"
    bad.write_text('{"teach": {"threshold_rad": 0.2}}', encoding="utf-8")
    refused = run_cli("repeat", route, folders[0], "--config", bad, "-q")
    assert refused.returncode == 2
    assert "fixed by the route" in refused.stderr and len(refused.stderr.splitlines()) == 1


def test_repeat_search_speed_sets_the_lost_robots_creep() -> None:
    import argparse

    from gisthoming.cli import repeat_config
    from gisthoming.config import Config
    from gisthoming.errors import ConfigError

    args = argparse.Namespace(thesis=False, config=None, gain=None, speed=None,
                              max_angular=None, min_confidence=None, search_speed=0.1)
    assert repeat_config(Config(), args).relocalize.search_speed == pytest.approx(0.1)
    args.search_speed = None
    assert repeat_config(Config(), args).relocalize.search_speed == 0.0
    args.search_speed = -1.0
    with pytest.raises(ConfigError, match=r"relocalize\.search_speed"):
        repeat_config(Config(), args)


@pytest.mark.parametrize(
    ("options", "expect"),
    [
        (["--storage", "q8"], {"storage": "q8"}),
        (["--storage", "float16"], {"storage": "float16"}),
        (["--storage", "float32"], {"storage": "float32"}),
        (["--paths=-100,0,100"], {"path_offsets_px": [-100, 0, 100], "paths": 3}),
        (["--paths", "0"], {"path_offsets_px": [0], "paths": 1}),
        (["--threshold", "0.3"], {"threshold_rad": 0.3}),
        (["--components", "1"], {"n_components": 1}),
    ],
    ids=["q8", "float16", "float32", "paths-eq", "one-path", "threshold", "components"],
)
def test_teach_options_change_info(
    options: list[str], expect: dict[str, Any], folders: tuple[Path, Path],
    default_info: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    out = tmp_path / "opt.route"
    result = teach_to(folders[0], out, *options)
    info = info_json(out, capsys)
    teach_cfg = info["config"]["teach"]
    for key, value in expect.items():
        got = teach_cfg[key] if key in ("threshold_rad", "n_components") else info[key]
        assert got == value, (key, got)
    assert len(info["segments"]) == info["paths"] == len(info["path_offsets_px"])
    assert info["bytes"] == out.stat().st_size
    assert f"({info['paths']} paths, {info['storage']})" in result.stdout
    default_bytes = default_info["bytes"]
    if "storage" in expect:  # q4 is the default; q8 is larger, float16 and float32 larger still
        assert teach_cfg["storage"] == expect["storage"]
        larger = {"q8": 1.4, "float16": 2.5, "float32": 5.0}[expect["storage"]]
        assert info["bytes"] > larger * default_bytes
    if "threshold_rad" in expect:  # a coarser threshold makes fewer, longer segments
        assert all(s < d for s, d in zip(info["segments"], default_info["segments"], strict=True))
    if "n_components" in expect:
        assert info["bytes"] < default_bytes
    if expect.get("paths") == 1:
        assert info["bytes"] < 0.5 * default_bytes


def test_teach_paths_with_negative_offset_as_separate_argument(
    folders: tuple[Path, Path], tmp_path: Path
) -> None:
    out = tmp_path / "neg.route"
    teach_to(folders[0], out, "--paths", "-100,0,100")
    assert info_json(out)["path_offsets_px"] == [-100, 0, 100]


def test_config_file_and_flag_override(folders: tuple[Path, Path], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps({"teach": {"threshold_rad": 0.25, "storage": "q8"}}))
    out = tmp_path / "cfg.route"
    teach_to(folders[0], out, "--config", str(config), "--storage", "float32")
    teach_cfg = info_json(out, capsys)["config"]["teach"]
    assert teach_cfg["threshold_rad"] == 0.25  # from the file
    assert teach_cfg["storage"] == "float32"  # the flag wins over the file


def test_teach_skips_a_blank_frame(synthetic_runs: tuple[SyntheticRun, SyntheticRun],
                                   tmp_path: Path) -> None:  # fmt: skip
    frames = list(synthetic_runs[0].frames[:12])
    frames[4] = np.zeros_like(frames[4])
    out = tmp_path / "b.route"
    result = teach_to(write_frames(tmp_path / "src", frames), out)
    assert "taught 11 frames" in result.stdout and "(1 blank frames skipped)" in result.stdout
    info = info_json(out)
    assert info["n_frames"] == 11 and info["metadata"]["blank_frames_skipped"] == 1


def test_broken_pipe_on_jsonl_stdout_is_quiet(route: Path, folders: tuple[Path, Path]) -> None:
    """``gisthoming repeat ... --jsonl - | head -1``: no traceback, exit status 0."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gisthoming.cli", "repeat", str(route), str(folders[1]),
         "--jsonl", "-", "--curves"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()
    stderr = proc.stderr.read()
    assert proc.wait(timeout=60) == 0, stderr
    assert loads(first)["frame"] == 0
    assert "Traceback" not in stderr and "Exception ignored" not in stderr


# --- 2. a video file -------------------------------------------------------------------------


@pytest.mark.slow
def test_teach_and_repeat_from_mjpg_video(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], route: Path, tmp_path: Path
) -> None:
    video = tmp_path / "teach.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (320, 240))
    if not writer.isOpened():
        pytest.skip("this OpenCV cannot write MJPG .avi files")
    for frame in synthetic_runs[0].frames[:N_FRAMES]:
        writer.write(frame)
    writer.release()
    assert video.stat().st_size > 0

    out = tmp_path / "video.route"
    result = teach_to(video, out)
    assert f"taught {N_FRAMES} frames from video {video}" in result.stdout
    info = info_json(out)
    assert info["n_frames"] == N_FRAMES and info["input_size"] == [320, 240]
    assert info["motion_known"] is True  # the container gives timestamps
    # ... but no speeds or turn rates: how it turned, the views measured
    assert info["motion"] == "timestamps only (no speeds or turn rates)"
    assert info["rotation"] == "measured by the views"
    text = ok(run_cli("info", out)).stdout
    assert f"motion          {info['motion']}" in text
    assert "rotation        measured by the views" in text

    # repeating the folder-taught route on the video: timestamps in the log, and it finishes
    log = tmp_path / "video.jsonl"
    summary = loads(ok(run_cli("repeat", route, video, "--jsonl", log, "--json-summary",
                               "-q")).stdout)  # fmt: skip
    records = jsonl(log.read_text())
    stamps = [r["timestamp"] for r in records]
    assert len(records) == N_FRAMES and stamps == sorted(stamps) and stamps[-1] > stamps[0]
    assert summary["finished"] is True


# --- 3. real data ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def corridor_route(
    shared_dir: Callable[..., Path], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, Path]:
    """(route taught from corridor/ref, the corridor folder)."""
    corridor = shared_dir("datasets", "corridor")
    out = tmp_path_factory.mktemp("corridor") / "corridor.route"
    teach_to(corridor / "ref", out)
    return out, corridor


def _segments_never_step_back_more_than_one(records: list[dict[str, Any]]) -> None:
    fused = np.array([r["segment"] for r in records])
    per_path = np.array([[p["segment"] for p in r["paths"]] for r in records])
    assert np.diff(fused).min() >= -1
    assert np.diff(per_path, axis=0).min() >= -1


def test_corridor_repeat_on_its_own_reference_run(
    corridor_route: tuple[Path, Path], tmp_path: Path
) -> None:
    out, corridor = corridor_route
    n_images = len(list((corridor / "ref").glob("*.jpg")))
    log = tmp_path / "ref.jsonl"
    ok(run_cli("repeat", out, corridor / "ref", "--jsonl", log, "-q"))
    records = jsonl(log.read_text())
    assert len(records) == n_images
    _segments_never_step_back_more_than_one(records)
    assert records[-1]["finished"] is True and records[-1]["progress"] == 1.0


def test_corridor_repeat_on_the_query_run(
    corridor_route: tuple[Path, Path], tmp_path: Path
) -> None:
    out, corridor = corridor_route
    log = tmp_path / "query.jsonl"
    result = ok(run_cli("repeat", out, corridor / "query", "--jsonl", log, "--json-summary",
                        "-q"))  # fmt: skip
    summary = loads(result.stdout)
    records = jsonl(log.read_text())
    assert summary["frames"] == len(records) > 0
    progress = summary["progress"]
    print(f"corridor query: final progress {progress:.3f}, finished {summary['finished']}, "
          f"final segments {summary['final_segments']} of {summary['segments']}")  # fmt: skip
    assert 0.0 <= progress <= 1.0
    assert progress == pytest.approx(records[-1]["progress"], abs=1e-4)


# --- 4. gist ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def two_images(folders: tuple[Path, Path]) -> tuple[Path, Path]:
    return folders[0] / "frame_0.png", folders[0] / "frame_30.png"


def test_gist_json_default_descriptor(two_images: tuple[Path, Path]) -> None:
    a, b = two_images
    results = loads(ok(run_cli("gist", a, b, "--json")).stdout)
    assert isinstance(results, list) and [r["image"] for r in results] == [str(a), str(b)]
    size = Config().gist.size
    assert size == 480
    da, db = (np.array(r["descriptor"]) for r in results)
    assert da.shape == db.shape == (size,)
    assert np.isfinite(da).all() and np.linalg.norm(da) > 0
    assert not np.allclose(da, db)  # different places, different descriptors


def test_gist_lmgist_json_and_text_output(two_images: tuple[Path, Path]) -> None:
    a, b = two_images
    results = loads(ok(run_cli("gist", a, b, "--lmgist", "--json")).stdout)
    assert [len(r["descriptor"]) for r in results] == [512, 512]

    text = ok(run_cli("gist", a, b)).stdout
    lines = text.splitlines()
    assert len(lines) == 2
    for line, image in zip(lines, (a, b), strict=True):
        name, *values = line.split(" ")
        assert name == str(image) and len(values) == 480
        assert all(math.isfinite(float(v)) for v in values)


def test_gist_lmgist_matches_matlab(shared_dir: Callable[..., Path]) -> None:
    root = shared_dir("reference", "lmgist")
    image = root / "images" / "camera.png"
    results = loads(ok(run_cli("gist", image, "--lmgist", "--json")).stdout)
    got = np.array(results[0]["descriptor"], dtype=np.float64)
    ref = np.loadtxt(root / "descriptors" / "camera.txt")
    assert got.shape == ref.shape == (512,)
    assert np.corrcoef(got, ref)[0, 1] > 0.9999


# --- 5. bad input ----------------------------------------------------------------------------


def _bad_source(case: str, root: Path, folders: tuple[Path, Path]) -> Path:
    """A source that teach must refuse."""
    folder = root / case
    if case == "missing":
        return folder
    folder.mkdir(parents=True)
    if case == "text_only":
        (folder / "notes.txt").write_text("not an image\n")
    elif case in ("corrupt", "corrupt_jpeg_header"):
        for i in range(4):
            (folder / f"frame_{i}.png").write_bytes((folders[0] / f"frame_{i}.png").read_bytes())
        head = b"\xff\xd8\xff\xe0" if case == "corrupt_jpeg_header" else b""
        (folder / "frame_2.jpg").write_bytes(head + b" this is not really a jpeg")
    elif case == "black":
        write_frames(folder, [np.zeros((240, 320, 3), np.uint8)] * 5)
    return folder


@pytest.mark.parametrize(
    ("case", "mentions"),
    [
        ("missing", "no such file, folder or source"),
        ("empty", "no images"),
        ("text_only", "no images"),
        ("corrupt", "frame_2.jpg"),
        ("corrupt_jpeg_header", "frame_2.jpg"),
        ("black", "blank frames"),
    ],
)
def test_teach_refuses_bad_sources(
    case: str, mentions: str, folders: tuple[Path, Path], tmp_path: Path
) -> None:
    source = _bad_source(case, tmp_path / "src", folders)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    result = run_cli("teach", source, "-o", out_dir / "r.route", "-q")
    if case == "corrupt_jpeg_header":
        # libjpeg itself writes "Premature end of JPEG file" to fd 2 before gisthoming's line,
        # so only the gisthoming part of the contract is checked here.
        stderr = result.stderr.splitlines()
        result = subprocess.CompletedProcess(result.args, result.returncode, result.stdout,
                                             "\n".join(stderr[-1:]) + "\n")  # fmt: skip
        assert not any(line.startswith(ERROR_PREFIX) for line in stderr[:-1])
    assert_user_error(result, mentions=mentions)
    assert listing(out_dir) == []
    assert result.stdout == ""


@pytest.fixture(scope="module")
def bad_routes(route: Path, folders: tuple[Path, Path],
               tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:  # fmt: skip
    root = tmp_path_factory.mktemp("bad_routes")
    data = route.read_bytes()
    (root / "truncated.route").write_bytes(data[: len(data) // 2])
    (root / "image.route").write_bytes((folders[0] / "frame_0.png").read_bytes())
    rebuild_route(route, root / "current.route")
    rebuild_route(route, root / "v6.route", format_version=6)
    return {
        "missing": root / "missing.route",
        "truncated": root / "truncated.route",
        "image": root / "image.route",
        "current": root / "current.route",
        "v6": root / "v6.route",
    }


def test_rebuilt_route_with_the_current_format_version_still_loads(
    bad_routes: dict[str, Path],
) -> None:
    """Control for the version-5 case: the rebuild itself keeps the file valid."""
    assert info_json(bad_routes["current"])["paths"] == 3


@pytest.mark.parametrize("command", ["info", "repeat"])
@pytest.mark.parametrize(
    ("case", "mentions"),
    [
        ("missing", "no such route file"),
        ("truncated", "truncated or corrupt"),
        ("image", "not a gisthoming route file"),
        ("v6", "upgrade gisthoming"),
    ],
)
def test_bad_route_files(
    command: str, case: str, mentions: str, bad_routes: dict[str, Path],
    folders: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    path = bad_routes[case]
    log = tmp_path / "out.jsonl"
    args = ["info", path] if command == "info" else ["repeat", path, folders[1], "--jsonl", log]
    # one of each in a real child process, the rest in-process (faster)
    run = run_cli if case == "truncated" else functools.partial(run_main, capsys)
    line = assert_user_error(run(*args), mentions=mentions)
    assert str(path) in line
    if case == "v6":
        assert "format version 6" in line
    assert listing(tmp_path) == []  # no log written


def test_output_path_is_a_folder(folders: tuple[Path, Path], tmp_path: Path) -> None:
    target = tmp_path / "routes"
    target.mkdir()
    assert_user_error(run_cli("teach", folders[0], "-o", target, "-q"), mentions="is a folder")
    assert listing(target) == [] and listing(tmp_path) == ["routes"]


@pytest.mark.parametrize(
    "args",
    [
        ["teach", "SRC", "-o", "OUT", "--paths", "a,b"],
        ["teach", "SRC", "-o", "OUT", "--paths", "1.5"],
        ["teach", "SRC", "-o", "OUT", "--storage", "float64"],
        ["teach", "SRC"],
        ["frobnicate"],
        [],
    ],
    ids=["paths-text", "paths-float", "storage", "no-output", "unknown-command", "no-command"],
)
def test_argparse_errors(args: list[str], folders: tuple[Path, Path], tmp_path: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    out = tmp_path / "r.route"
    real = [str(folders[0]) if a == "SRC" else str(out) if a == "OUT" else a for a in args]
    run = run_cli if args == ["frobnicate"] else functools.partial(run_main, capsys)
    assert_user_error(run(*real), usage=True)
    assert listing(tmp_path) == []


def test_invalid_paths_message_names_the_value(folders: tuple[Path, Path],
                                               tmp_path: Path) -> None:  # fmt: skip
    result = run_cli("teach", folders[0], "-o", tmp_path / "r.route", "--paths", "a,b")
    line = assert_user_error(result, usage=True, mentions="--paths")
    assert "'a,b'" in line


@pytest.mark.parametrize(
    ("content", "mentions"),
    [
        (None, "cannot read configuration"),
        (b'{"teach": {', "not valid JSON"),
        (b'{"teech": {}}', "teech"),
        (b'{"teach": {"treshold_rad": 0.2}}', "treshold_rad"),
        (b'{"teach": {"threshold_rad": 5}}', "threshold_rad"),
        pytest.param(
            b"[1, 2]", "configuration",
        ),
        pytest.param(
            b'\xff\xfe{"teach": {}}', "configuration",
        ),
    ],
    ids=["missing", "invalid-json", "unknown-section", "unknown-key", "out-of-range",
         "json-list", "not-utf8"],
)  # fmt: skip
def test_bad_config_files(
    content: bytes | None, mentions: str, folders: tuple[Path, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    config = tmp_path / "cfg.json"
    if content is not None:
        config.write_bytes(content)
    before = listing(tmp_path)
    args = ("teach", folders[0], "-o", tmp_path / "r.route", "--config", config, "-q")
    result = run_cli(*args) if content is None else run_main(capsys, *args)
    assert_user_error(result, mentions=mentions)
    assert listing(tmp_path) == before


@pytest.mark.parametrize(
    ("case", "mentions"),
    [("missing", "does not exist"), ("corrupt", "cannot read image")],
)
def test_gist_bad_images(case: str, mentions: str, tmp_path: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    image = tmp_path / "x.png"
    if case == "corrupt":
        image.write_bytes(b"not a png")
    result = run_main(capsys, "gist", image, "--json")
    assert_user_error(result, mentions=mentions)
    assert result.stdout == ""


def test_repeat_log_folder_that_does_not_exist(
    route: Path, folders: tuple[Path, Path], tmp_path: Path
) -> None:
    log = tmp_path / "no_such_folder" / "out.jsonl"
    assert_user_error(run_cli("repeat", route, folders[1], "--jsonl", log, "-q"),
                      mentions="cannot write")  # fmt: skip
    assert listing(tmp_path) == []


def _interrupt_on_call(monkeypatch: pytest.MonkeyPatch, owner: Any, name: str, n: int) -> None:
    """Make ``owner.name`` raise KeyboardInterrupt on its ``n``-th call (1-based)."""
    original = getattr(owner, name)
    calls = [0]

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        if calls[0] == n:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, wrapper)


def test_interrupted_teach_leaves_nothing(
    folders: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    from gisthoming.teach import Teacher

    _interrupt_on_call(monkeypatch, Teacher, "add", 5)
    status = cli.main(["teach", str(folders[0]), "-o", str(tmp_path / "r.route"), "-q"])
    assert status == 130
    assert listing(tmp_path) == []
    captured = capsys.readouterr()
    assert "interrupted" in captured.err and "Traceback" not in captured.err
    assert captured.out == ""


def test_interrupted_save_keeps_the_old_route(
    folders: tuple[Path, Path], route: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """Ctrl-C while the file is being written: the previous route survives, no temp file."""
    from numpy.lib import format as npy_format

    out = tmp_path / "r.route"
    old = route.read_bytes()
    out.write_bytes(old)
    _interrupt_on_call(monkeypatch, npy_format, "write_array", 3)
    status = cli.main(["teach", str(folders[0]), "-o", str(out), "-q"])
    assert status == 130
    assert listing(tmp_path) == ["r.route"] and out.read_bytes() == old
    assert "interrupted" in capsys.readouterr().err


# --- 6. odd frames in a repeat folder --------------------------------------------------------


def test_repeat_with_a_black_and_a_wrong_sized_frame(
    route: Path, synthetic_runs: tuple[SyntheticRun, SyntheticRun], tmp_path: Path
) -> None:
    frames = [cv2.resize(f, (640, 480)) for f in synthetic_runs[1].frames[:12]]
    black, small = 4, 7
    frames[black] = np.zeros_like(frames[black])
    frames[small] = cv2.resize(frames[small], (320, 240))
    source = write_frames(tmp_path / "mixed", frames)
    log = tmp_path / "mixed.jsonl"
    result = ok(run_cli("repeat", route, source, "--jsonl", log, "--curves", "-q"))
    text = log.read_text()
    assert "NaN" not in text and "Infinity" not in text and "NaN" not in result.stdout
    records = jsonl(text)  # also rejects NaN / Infinity
    assert [r["frame"] for r in records] == list(range(len(frames)))
    assert records[black]["blank"] is True and records[black]["confidence"] == 0
    assert records[black]["angular_velocity"] == 0
    assert [r["name"] for r in records if r["blank"]] == [f"frame_{black}.png"]
    assert records[small]["blank"] is False and records[small]["confidence"] > 0
    assert all(math.isfinite(r["heading_px"]) for r in records)


# --- 7. version and help ---------------------------------------------------------------------


def test_version() -> None:
    result = ok(run_cli("--version"))
    assert result.stdout.strip() == f"gisthoming {gisthoming.__version__}"
    assert gisthoming.__version__[0].isdigit()


def test_help_lists_the_subcommands() -> None:
    text = ok(run_cli("--help")).stdout
    assert text.startswith("usage: gisthoming")
    for command in ("teach", "repeat", "info", "gist", "bench", "demo"):
        assert f"    {command} " in text, command


@pytest.mark.parametrize("command", ["teach", "repeat", "info", "gist"])
def test_subcommand_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: gisthoming {command}")


def _parsers(parser: Any) -> Any:
    """``parser`` and every subcommand parser below it."""
    import argparse

    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                yield from _parsers(sub)


def test_help_texts_are_plain_text() -> None:
    parsers = list(_parsers(cli.build_parser()))
    assert {"gisthoming evaluate heading", "gisthoming simulate", "gisthoming ros2 repeat"} <= {
        p.prog for p in parsers}
    for p in parsers:
        text = p.format_help()
        for markup in ("``", ":class:", ":func:", ":mod:", ":meth:", ":data:"):
            assert markup not in text, (p.prog, markup)
        assert p.description, p.prog


@pytest.mark.parametrize(
    ("command", "says"),
    [
        (["bench"], ["ms", "one thread", "reference"]),
        (["info"], ["motion", "size per segment"]),
        (["teach"], ["(default 0.25)", "(default 2)", "(default q4)", "(default -75,0,75"]),
        (["evaluate"], ["localization", "heading"]),
        (["simulate"], ["goal (default 0.5)", "taught path (default 1.0)", "exit status"]),
        (["demo"], ["(default turn)", "(default gisthoming-demo)"]),
    ],
)
def test_help_says_what_a_command_measures_and_the_defaults(
    command: list[str], says: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main([*command, "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # unwrapped
    for words in says:
        assert words in text, (command, words)


@pytest.mark.parametrize(
    ("args", "mentions", "command"),
    [
        (["teach", "x", "-o", "r.route", "--threshold", "abc"], "--threshold", "teach"),
        (["simulate", "hallway", "--trials", "x"], "--trials", "simulate"),
        (["simulate", "nowhere"], "invalid choice", "simulate"),
        (["evaluate", "localization", "--reference", "a", "--query", "b", "--ground-truth",
          "same", "--tolerance", "x"], "--tolerance", "evaluate localization"),
        (["evaluate", "heading"], "required", "evaluate heading"),
        (["evaluate"], "required", "evaluate"),
        (["ros2", "repeat"], "route", "ros2 repeat"),
        (["ros2", "repeat", "r.route", "--gain", "fast"], "--gain", "ros2 repeat"),
        (["info"], "route", "info"),
        (["frobnicate"], "invalid choice", ""),
    ],
)
def test_bad_option_values_are_one_line_for_every_command(
    args: list[str], mentions: str, command: str, capsys: pytest.CaptureFixture[str],
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    line = assert_user_error(run_main(capsys, *args), usage=True, mentions=mentions)
    assert line.endswith(f"(see '{' '.join(['gisthoming', *command.split()])} --help')")
    assert listing(tmp_path) == []


def test_motion_summary_says_what_the_route_knows() -> None:
    from gisthoming.route import TaughtMotion

    nan, one = np.full(4, np.nan), np.ones(4)

    def summary(t: np.ndarray, v: np.ndarray, w: np.ndarray) -> str:
        return cli.motion_summary(TaughtMotion(t, v, w))

    assert summary(nan, nan, nan) == "not recorded"
    assert summary(one, nan, nan) == "timestamps only (no speeds or turn rates)"
    assert summary(one, nan, one) == "turn rates recorded (no speeds)"
    assert summary(one, one, nan) == "speeds recorded (no turn rates)"
    assert summary(one, one, one) == "speeds and turn rates recorded"


# --- demo ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_demo_writes_route_log_and_picture(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = ok(run_cli("demo", "--synthetic", "--out", out, "-q", timeout=120))
    assert listing(out) == ["corridor.route", "dashboard.png", "repeat.jsonl"]
    assert "finished at frame" in result.stdout
    records = jsonl((out / "repeat.jsonl").read_text())
    assert records[-1]["finished"] is True
    assert info_json(out / "corridor.route")["bytes"] == (out / "corridor.route").stat().st_size
    picture = cv2.imread(str(out / "dashboard.png"))
    assert picture is not None and picture.shape[1] == 2 * 640


@pytest.mark.slow
def test_repeat_records_a_video_and_a_live_view(route: Path, folders: tuple[Path, Path],
                                               tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    video, view = tmp_path / "dash.mp4", tmp_path / "run.rrd"
    ok(run_cli("repeat", route, folders[1], "--video", video, "--view", view, "-q"))
    cap = cv2.VideoCapture(str(video))
    frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    assert frames == N_FRAMES
    assert view.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dash.mp4", "run.rrd"]  # no temp


# --- hostile input: crafted route files, names, output files, start-up ----------------------


@pytest.fixture(scope="module")
def crafted_routes(route: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Route files a tester crafted from the taught one (checksums recomputed)."""
    from crafted import bomb, members_of, rezip

    root = tmp_path_factory.mktemp("crafted")
    header = json.loads(members_of(route)[HEADER])
    config = header["config"]
    cases: dict[str, Path] = {}
    for name, changes in {
        "frames": {"n_frames": 10**9},
        "height": {"config": {**config, "image": {**config["image"], "height": 20_000}}},
        "infinity": {"config": {**config, "gist": {**config["gist"], "boundary": math.inf}}},
    }.items():
        cases[name] = root / f"{name}.route"
        rebuild_route(route, cases[name], **changes)
    members = members_of(route)
    cases["header"] = root / "header.route"  # 1 GiB of whitespace after the header's JSON
    cases["header"].write_bytes(rezip(members, {HEADER: bomb(members[HEADER], 32, 1024)}))
    cases["bomb"] = root / "bomb.route"  # a member that decompresses to 1 GiB
    member = "motion/timestamps.npy"
    cases["bomb"].write_bytes(rezip(members, {member: bomb(members[member][:128], 0, 1024)}))
    starts = members["path1/start_frames.npy"]
    cases["starts"] = root / "starts.route"  # the last segment starts past the last frame
    from crafted import npy, reseal

    a = np.load(io.BytesIO(starts))
    a[-1] = N_FRAMES + 5
    header["arrays"]["path1/start_frames"]["sha256"] = hashlib.sha256(a.tobytes()).hexdigest()
    cases["starts"].write_bytes(rezip({**members, HEADER: reseal(header),
                                       "path1/start_frames.npy": npy(a)}))
    return cases


HEADER = "gisthoming-route.json"


@pytest.fixture(scope="module")
def startup_seconds(folders: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
                    ) -> dict[str, float]:
    """How long ``info`` and ``repeat`` take to refuse a missing route: their start-up."""
    missing = tmp_path_factory.mktemp("startup") / "missing.route"
    return {command: measured_cli(*args)["seconds"] for command, args in (
        ("info", ["info", missing]), ("repeat", ["repeat", missing, folders[1], "-q"]))}


@pytest.mark.parametrize("command", ["info", "repeat"])
@pytest.mark.parametrize(
    ("case", "mentions"),
    [
        ("frames", "n_frames 1000000000 is not in 1..1000000"),
        ("height", "image.height must be an integer in 16..4096, got 20000"),
        ("infinity", "gist.boundary must be an integer, got inf"),
        ("header", "corrupt header: larger than 4194304 bytes"),
        ("bomb", "member motion/timestamps.npy is larger than its array"),
        ("starts", f"path1/start_frames: segment {{}} starts at frame {N_FRAMES + 5}"),
    ],
)
def test_crafted_route_files_are_refused_in_bounded_memory_and_time(
    command: str, case: str, mentions: str, crafted_routes: dict[str, Path],
    folders: tuple[Path, Path], tmp_path: Path, startup_seconds: dict[str, float],
) -> None:  # fmt: skip
    """One line, exit status 2, under 500 MB, and within a second of the command's start-up
    (importing what ``repeat`` needs takes a second or two of its own on a busy machine)."""
    path = crafted_routes[case]
    log = tmp_path / "out.jsonl"
    args = ["info", path] if command == "info" else ["repeat", path, folders[1], "--jsonl", log]
    result = measured_cli(*args)
    done = subprocess.CompletedProcess(args, result["status"], result["stdout"],
                                       result["stderr"])
    if "{}" in mentions:
        mentions = mentions.partition("{}")[2]
    line = assert_user_error(done, mentions=mentions)
    assert str(path) in line
    assert result["peak_mb"] < 500, result
    assert result["seconds"] < startup_seconds[command] + 1, (result, startup_seconds)
    assert listing(tmp_path) == []


def test_info_prints_metadata_as_printable_text(route: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """Terminal escapes, line breaks and bidi overrides in metadata.source come out escaped."""
    evil = tmp_path / "evil.route"
    source = "folder \x1b[2J\x1b]0;owned\x07 \u202eexe.gpj\nsecond line"
    rebuild_route(route, evil, metadata={"source": source})
    text = ok(run_main(capsys, "info", evil)).stdout
    assert "\x1b" not in text and "\u202e" not in text and "\x07" not in text
    assert r"taught from     folder \x1b[2J\x1b]0;owned\x07 \u202eexe.gpj\nsecond line (" in text
    assert len(text.splitlines()) == 12
    data = info_json(evil, capsys)  # JSON keeps the value as it is
    assert data["metadata"]["source"] == source


def test_teach_prints_a_source_name_as_printable_text(
    folders: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frames = tmp_path / "run\x1b[31m"
    frames.mkdir()
    for p in sorted(folders[0].iterdir())[:5]:
        (frames / p.name).write_bytes(p.read_bytes())
    result = ok(run_main(capsys, "teach", frames, "-o", tmp_path / "r.route", "-q"))
    assert "\x1b" not in result.stdout and r"run\x1b[31m" in result.stdout


def test_repeat_log_does_not_follow_a_planted_link(
    route: Path, folders: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The log's temporary file has a name of its own, created exclusively: a link planted at
    the old fixed name (or any other) is not written through."""
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    log = tmp_path / "out.jsonl"
    (tmp_path / ".out.jsonl.tmp").symlink_to(victim)
    ok(run_main(capsys, "repeat", route, folders[1], "--jsonl", log, "-q"))
    assert victim.read_text() == "precious"
    assert len(jsonl(log.read_text())) == N_FRAMES
    assert listing(tmp_path) == [".out.jsonl.tmp", "out.jsonl", "victim.txt"]


def test_output_files_have_the_mode_of_a_new_file(
    route: Path, folders: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The route, the log and JSON results (as the demo's results.json) are 0666 less the
    umask, as open() makes them; a replaced file keeps its mode."""
    from gisthoming.jsonio import write_json_atomic

    previous = os.umask(0o022)
    try:
        ok(run_main(capsys, "repeat", route, folders[1], "--jsonl", tmp_path / "log.jsonl",
                    "-q"))
        write_json_atomic(tmp_path / "results.json", {"a": 1})
        ok(run_main(capsys, "teach", folders[0], "-o", tmp_path / "r.route", "-q"))
    finally:
        os.umask(previous)
    for name in ("log.jsonl", "results.json", "r.route"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name
    (tmp_path / "results.json").chmod(0o600)
    write_json_atomic(tmp_path / "results.json", {"a": 2})
    assert stat.S_IMODE((tmp_path / "results.json").stat().st_mode) == 0o600


def test_stale_temporary_files_go_with_the_next_write(tmp_path: Path) -> None:
    from gisthoming.jsonio import write_json_atomic

    old = time.time() - 600
    stale = tmp_path / ".results.json.k3j4h5g6.tmp"
    other = tmp_path / ".results.json.k3j4h5g6.tmp.bak"
    for p in (stale, other):
        p.write_text("{")
        os.utime(p, (old, old))
    write_json_atomic(tmp_path / "results.json", [1])
    assert listing(tmp_path) == [other.name, "results.json"]


@pytest.mark.skipif(not Path("/sys").is_dir(), reason="needs a folder nobody can write")
def test_unwritable_output_folder_names_the_target_and_its_folder(
    folders: tuple[Path, Path], capsys: pytest.CaptureFixture[str], route: Path
) -> None:
    """The error names the output and its folder, never the temporary file."""
    if os.geteuid() != 0:
        pytest.skip("as another user the folder check refuses it earlier (also one line)")
    target = Path("/sys/r.route")
    line = assert_user_error(run_main(capsys, "teach", folders[0], "-o", target, "-q"))
    assert line == (f"{ERROR_PREFIX} cannot write route file {target}: cannot create a file in "
                    "folder /sys (Permission denied)")
    line = assert_user_error(run_main(capsys, "repeat", route, folders[1], "--jsonl",
                                      "/sys/log.jsonl", "-q"))
    assert line == (f"{ERROR_PREFIX} cannot write /sys/log.jsonl: cannot create a file in folder "
                    "/sys (Permission denied)")


@pytest.mark.parametrize(
    ("config", "mentions"),
    [
        ('{"repeat": {"window_ahead": Infinity}}', "repeat.window_ahead must be an integer"),
        ('{"repeat": {"window_ahead": 1e999}}', "repeat.window_ahead must be an integer"),
        ('{"control": {"gain": 1' + "0" * 400 + "}}", "control.gain must be a finite number"),
        ('{"repeat": {"align_px": 100000000000000000000}}', "repeat.align_px must be in"),
    ],
)
def test_repeat_config_with_infinite_or_huge_numbers(
    config: str, mentions: str, route: Path, folders: tuple[Path, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    path = tmp_path / "cfg.json"
    path.write_text(config)
    assert_user_error(run_main(capsys, "repeat", route, folders[1], "--config", path, "-q"),
                      mentions=mentions)


def test_teach_refuses_repeated_path_offsets(folders: tuple[Path, Path], tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.route"
    assert_user_error(run_main(capsys, "teach", folders[0], "-o", out, "--paths", "0,0"),
                      mentions="teach.path_offsets must not repeat an offset")
    assert listing(tmp_path) == []


INTERRUPT_AT = r"""
import os, signal, sys
from gisthoming import cli
where = sys.argv[1]
if where == "parser":  # Ctrl-C while the parser imports the commands' modules
    real = cli.build_parser
    def build_parser():
        os.kill(os.getpid(), signal.SIGINT)
        return real()
    cli.build_parser = build_parser
else:  # Ctrl-C while a command imports the library
    class Interrupt:
        def find_spec(self, name, path=None, target=None):
            if name == "gisthoming.teach":
                os.kill(os.getpid(), signal.SIGINT)
            return None
    sys.meta_path.insert(0, Interrupt())
sys.exit(cli.main(sys.argv[2:]))
"""


@pytest.mark.parametrize("where", ["parser", "import"])
def test_ctrl_c_while_starting_up(where: str, folders: tuple[Path, Path], tmp_path: Path
                                  ) -> None:
    done = subprocess.run([sys.executable, "-c", INTERRUPT_AT, where, "teach", str(folders[0]),
                           "-o", str(tmp_path / "r.route"), "-q"],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 130, done.stderr
    assert done.stderr == "gisthoming: interrupted\n"
    assert done.stdout == "" and listing(tmp_path) == []


@pytest.mark.parametrize("case", ["huge", "truncated"])
def test_teach_refuses_a_huge_or_truncated_image_in_one_line(
    case: str, folders: tuple[Path, Path], tmp_path: Path
) -> None:
    """A 20000 x 20000 PNG of 1.7 MB (decoded in full it took 3.3 GB), a truncated JPEG (that
    OpenCV reads with a warning): one line, exit status 2, in bounded memory, no route."""
    source = tmp_path / "frames"
    source.mkdir()
    for p in sorted(folders[1].iterdir())[:3]:
        (source / p.name).write_bytes(p.read_bytes())
    if case == "huge":
        c = zlib.compressobj(1)
        data = b"".join(c.compress(bytes(20_001 * 500)) for _ in range(40)) + c.flush()

        def chunk(kind: bytes, body: bytes) -> bytes:
            return (struct.pack(">I", len(body)) + kind + body
                    + struct.pack(">I", zlib.crc32(kind + body)))

        bad = source / "frame_1.png"
        bad.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(
            ">IIBBBBB", 20_000, 20_000, 8, 0, 0, 0, 0)) + chunk(b"IDAT", data)
            + chunk(b"IEND", b""))
        mentions = "20000x20000 pixels"
    else:
        bad = source / "frame_1.jpg"
        bad.write_bytes(bad.read_bytes()[:-300])
        mentions = "truncated: the JPEG file ends before its image does"
    result = measured_cli("teach", source, "-o", tmp_path / "r.route", "-q")
    line = assert_user_error(subprocess.CompletedProcess([], result["status"], result["stdout"],
                                                         result["stderr"]), mentions=mentions)
    assert str(bad) in line and result["peak_mb"] < 500, result
    assert not (tmp_path / "r.route").exists()


@pytest.mark.slow
def test_bench_measures_every_stage_and_prints_them() -> None:
    """A short run of the benchmark: every figure present, positive, and in the report."""
    from gisthoming.bench import format_report, run_benchmark

    r = run_benchmark(frames=12, reference_frames=3)
    assert r["frames"] == 12 and r["reference_frames"] == 3
    for key in ("repeat_ms_median", "repeat_motion_ms_median", "repeat_window_ms_median",
                "reference_repeat_ms_median", "teach_ms_median", "speedup"):
        assert r[key] > 0, key
    assert set(r["stages"]) == {"working_image_ms", "gist_maps_ms", "search_localize_control_ms"}
    assert all(v > 0 for v in r["stages"].values())
    text = format_report(r)
    assert f"{r['repeat_ms_median']:.2f} ms" in text and "search+localize+control" in text
