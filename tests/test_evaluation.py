"""Tests of ``gisthoming.evaluation``: metrics, ground truth, thumbnail baseline, the command."""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from gisthoming.errors import GisthomingError
from gisthoming.evaluation.baselines import best_match, sad, thumbnail
from gisthoming.evaluation.cli import main
from gisthoming.evaluation.groundtruth import (
    GroundTruthError,
    load_ground_truth,
    same_index_ground_truth,
)
from gisthoming.evaluation.localization import METHODS, SUMMARY_KEYS
from gisthoming.evaluation.metrics import (
    frame_errors,
    lower_median,
    median_frame_error,
    recall_at_1,
    segment_middle_frames,
    segment_stats,
    select_methods,
)
from gisthoming.synthetic import SyntheticRun

# --- metrics ---------------------------------------------------------------------------------


def test_frame_errors_inside_before_and_after_the_range() -> None:
    first, last = [2, 2, 2, 10], [4, 4, 4, 10]
    assert frame_errors([3, 0, 7, 10], first, last).tolist() == [0, 2, 3, 0]
    assert frame_errors([2, 4, 1, 11], first, last).tolist() == [0, 0, 1, 1]


def test_recall_and_median_error_on_known_answers() -> None:
    first = np.array([0, 5, 10, 20])
    last = np.array([2, 5, 12, 22])
    answers = np.array([1, 5, 15, 30])  # right, right, 3 off, 8 off
    assert recall_at_1(answers, first, last) == pytest.approx(0.5)
    assert median_frame_error(answers, first, last) == pytest.approx(1.5)
    assert recall_at_1(first, first, last) == 1.0
    assert median_frame_error(last, first, last) == 0.0
    assert np.isnan(recall_at_1([], [], []))


def test_metrics_reject_bad_input() -> None:
    with pytest.raises(ValueError, match="shapes differ"):
        frame_errors([1, 2], [0], [3])
    with pytest.raises(ValueError, match="first <= last"):
        frame_errors([1], [3], [2])
    with pytest.raises(ValueError, match="integer"):
        frame_errors([1.5], [0], [3])


def test_segment_helpers() -> None:
    assert segment_middle_frames([0, 1, 4, 10], [1, 3, 6, 2]).tolist() == [0, 2, 6, 10]
    assert segment_stats([[1, 1, 3], [2, 2], [5, 1, 1, 1]]) == (3, 1.0)
    assert lower_median(np.array([[3, 9], [1, 7], [2, 8], [4, 6]])).tolist() == [2, 7]


# --- ground truth ----------------------------------------------------------------------------


def test_select_methods() -> None:
    known = ["a", "b-1", "c"]
    assert select_methods(None, known) == known
    assert select_methods([], known) == known
    assert select_methods(["c,a", "a"], known) == ["a", "c"]  # table order, once each
    assert select_methods([" b-1 "], known) == ["b-1"]
    with pytest.raises(ValueError, match="unknown method d, e; choose from a, b-1, c"):
        select_methods(["e", "a,d"], known)
    with pytest.raises(ValueError, match="no method named"):
        select_methods([","], known)


def _csv(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "gt.csv"
    p.write_text(text, encoding="utf-8")
    return p


def test_ground_truth_csv_any_column_order_and_blank_lines(tmp_path: Path) -> None:
    gt = load_ground_truth(_csv(tmp_path, "ref_last,query,ref_first\n3,1,0\n\n2,0,0\n"), 5, 5)
    assert gt.query.tolist() == [0, 1]
    assert gt.first.tolist() == [0, 0]
    assert gt.last.tolist() == [2, 3]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "is empty"),
        ("a,b,c\n1,2,3\n", "line 1: header must name"),
        ("query,ref_first,ref_last\n", "no rows"),
        ("query,ref_first,ref_last\n0,0,1\n1,x,2\n", "line 3: .*integers"),
        ("query,ref_first,ref_last\n0,0\n", "line 2: expected 3 values"),
        ("query,ref_first,ref_last\n9,0,1\n", "line 2: query frame 9 does not exist"),
        ("query,ref_first,ref_last\n0,3,12\n", "line 2: reference range 3..12"),
        ("query,ref_first,ref_last\n0,3,1\n", "line 2: reference range 3..1"),
        ("query,ref_first,ref_last\n0,0,1\n0,1,2\n", "line 3: query frame 0 already"),
    ],
)
def test_ground_truth_csv_errors_name_file_and_row(
    tmp_path: Path, text: str, message: str
) -> None:
    path = _csv(tmp_path, text)
    with pytest.raises(GroundTruthError, match=message) as info:
        load_ground_truth(path, n_query=5, n_reference=10)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_ground_truth_missing_file(tmp_path: Path) -> None:
    with pytest.raises(GisthomingError, match="does not exist"):
        load_ground_truth(tmp_path / "nope.csv", 3, 3)


def test_same_index_ground_truth() -> None:
    gt = same_index_ground_truth(4, 5, tolerance=1)
    assert gt.first.tolist() == [0, 0, 1, 2]
    assert gt.last.tolist() == [1, 2, 3, 4]
    with pytest.raises(GroundTruthError, match="no reference frame"):
        same_index_ground_truth(8, 5, tolerance=1)
    with pytest.raises(GroundTruthError, match=">= 0"):
        same_index_ground_truth(3, 3, tolerance=-1)


# --- thumbnail baseline ----------------------------------------------------------------------


def _random_frames(n: int, seed: int = 0) -> list[np.ndarray[Any, Any]]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (48, 80, 3), dtype=np.uint8) for _ in range(n)]


def test_thumbnail_is_patch_normalised() -> None:
    t = thumbnail(_random_frames(1)[0])
    assert t.shape == (32, 64)
    patches = t.reshape(4, 8, 8, 8)
    assert np.allclose(patches.mean(axis=(1, 3)), 0.0, atol=1e-4)
    assert np.allclose(patches.std(axis=(1, 3)), 1.0, atol=1e-3)
    assert not thumbnail(np.full((40, 40), 7, np.uint8)).any()  # constant: zeros, no NaN


def test_thumbnail_sad_identical_sequences_give_perfect_recall() -> None:
    frames = _random_frames(12)
    refs = np.stack([thumbnail(im).ravel() for im in frames])
    answers_global, answers_track, prev = [], [], 0
    for im in frames:
        d = sad(thumbnail(im).ravel(), refs)
        answers_global.append(best_match(d))
        prev = best_match(d, prev)
        answers_track.append(prev)
    q = np.arange(12)
    assert recall_at_1(answers_global, q, q) == 1.0
    assert recall_at_1(answers_track, q, q) == 1.0


def test_best_match_window_is_clipped_around_previous() -> None:
    d = np.array([0.0, 5, 5, 5, 5, 5, 1, 5])
    assert best_match(d) == 0
    assert best_match(d, 5, behind=2, ahead=10) == 6


# --- the command on a synthetic corridor -----------------------------------------------------


def _write_run(folder: Path, run: SyntheticRun) -> Path:
    folder.mkdir()
    for i, frame in enumerate(run.frames):
        cv2.imwrite(str(folder / f"f{i}.png"), frame)
    return folder


@pytest.fixture(scope="module")
def synthetic_dataset(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, Path, Path]:
    teach, repeat = synthetic_runs
    root = tmp_path_factory.mktemp("synthetic_eval")
    ref = _write_run(root / "ref", teach)
    query = _write_run(root / "query", repeat)
    n_ref, n_q = len(teach), len(repeat)
    rows = ["query,ref_first,ref_last"] + [
        f"{q},{max(0, q - 2)},{min(n_ref - 1, q + 2)}" for q in range(n_q)
    ]
    gt = root / "gt.csv"
    gt.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return ref, query, gt


@pytest.fixture(scope="module")
def synthetic_json(
    synthetic_dataset: tuple[Path, Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> tuple[dict[str, Any], dict[str, Any]]:
    ref, query, gt = synthetic_dataset
    out = tmp_path_factory.mktemp("synthetic_out") / "results.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["localization", "--reference", str(ref), "--query", str(query),
                   "--ground-truth", str(gt), "--json", "--output", str(out), "-q"])
    assert rc == 0
    return json.loads(buf.getvalue()), json.loads(out.read_text(encoding="utf-8"))


@pytest.mark.slow
def test_synthetic_every_method_reports_numbers(
    synthetic_json: tuple[dict[str, Any], dict[str, Any]],
) -> None:
    summary, _ = synthetic_json
    assert set(summary) == {"dataset", "settings", "methods"}
    assert list(summary["methods"]) == list(METHODS)
    for name, m in summary["methods"].items():
        assert set(m) == set(SUMMARY_KEYS), name
        for key in ("recall_at_1_global", "recall_at_1_tracking"):
            assert 0.0 <= m[key] <= 1.0, (name, key)
        assert m["median_frame_error_global"] >= 0
        assert m["segments"] >= 1 and m["median_segment_frames"] >= 1
    assert summary["settings"]["threshold_rad"] == 0.25
    # Frame by frame, measured: tracking 0.59 (global 0.23) with the +-2 frame ground truth.
    # The misses are segment granularity (a segment answers with its middle frame; they span
    # about 6 frames), not lost tracking: the median tracking error is 0 frames.
    f = summary["methods"]["eigensegment-k2"]
    assert f["recall_at_1_tracking"] > 0.5
    assert f["recall_at_1_tracking"] > f["recall_at_1_global"] + 0.3
    assert f["median_frame_error_tracking"] == 0
    # With the pace belief, measured 0.75 tracking and 0.73 global, answering with its taught
    # frame (this query runs 0.15 m to the side of the taught run, which moves the place the
    # views give by a few frames either way): from anywhere on the route, the sequence of
    # views finds the place that single frames do not.
    g = summary["methods"]["gisthoming"]
    assert g["recall_at_1_tracking"] > 0.7 and g["median_frame_error_tracking"] == 0
    assert g["recall_at_1_global"] > f["recall_at_1_global"] + 0.4


def test_synthetic_output_file_is_self_describing(
    synthetic_json: tuple[dict[str, Any], dict[str, Any]],
) -> None:
    summary, output = synthetic_json
    assert output["format"] == "gisthoming-localization-evaluation"
    assert output["methods"] == summary["methods"]
    n = summary["dataset"]["n_query"]
    for m in METHODS:
        assert len(output["answers"][m]["global"]) == n
        assert len(output["answers"][m]["tracking"]) == n
    assert len(output["ground_truth"]["query"]) == summary["dataset"]["queries_scored"]


@pytest.mark.slow
def test_same_ground_truth_and_table(
    synthetic_dataset: tuple[Path, Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    ref, _, _ = synthetic_dataset
    rc = main(["localization", "--reference", str(ref), "--query", str(ref),
               "--ground-truth", "same", "--tolerance", "1", "-q"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "R@1 glob" in out and "thumbnail-sad" in out
    line = next(x for x in out.splitlines() if x.startswith("thumbnail-sad"))
    assert line.split()[3:5] == ["1.000", "1.000"]  # identical runs: perfect recall


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing_ref", "reference: image folder does not exist"),
        ("empty_query", "query: no images"),
        ("gt_beyond", "line 2: query frame 999 does not exist"),
        ("tolerance_without_same", "--tolerance is only used"),
        ("bad_config", "repeat.pace_range must be in [1, 10]"),
        ("bad_method", "--method: unknown method sift; choose from gisthoming, "),
    ],
)
def test_command_user_errors_are_one_line_exit_2(
    synthetic_dataset: tuple[Path, Path, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str], case: str, message: str,
) -> None:
    ref, query, gt = synthetic_dataset
    args = {"ref": str(ref), "query": str(query), "gt": str(gt)}
    extra: list[str] = []
    if case == "missing_ref":
        args["ref"] = str(tmp_path / "absent")
    elif case == "empty_query":
        (tmp_path / "empty").mkdir()
        args["query"] = str(tmp_path / "empty")
    elif case == "gt_beyond":
        bad = tmp_path / "bad.csv"
        bad.write_text("query,ref_first,ref_last\n999,0,1\n", encoding="utf-8")
        args["gt"] = str(bad)
    elif case == "bad_config":
        bad = tmp_path / "bad.json"
        bad.write_text('{"repeat": {"pace_range": 0.5}}', encoding="utf-8")
        extra = ["--config", str(bad)]
    elif case == "bad_method":
        extra = ["--method", "gisthoming,sift"]
    else:
        extra = ["--tolerance", "2"]
    rc = main(["localization", "--reference", args["ref"], "--query", args["query"],
               "--ground-truth", args["gt"], "-q", *extra])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("gisthoming: error: ")
    assert message in err


@pytest.mark.slow
def test_config_sets_what_every_method_starts_from(
    synthetic_dataset: tuple[Path, Path, Path], synthetic_json: tuple[dict[str, Any], Any],
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """With the pace belief off, gisthoming answers as the frame-by-frame route does in
    tracking (the local window)."""
    ref, query, gt = synthetic_dataset
    cfg = tmp_path / "off.json"
    cfg.write_text('{"repeat": {"progress_belief": false}}', encoding="utf-8")
    out = tmp_path / "off.out.json"
    rc = main(["localization", "--reference", str(ref), "--query", str(query),
               "--ground-truth", str(gt), "--config", str(cfg), "--output", str(out), "-q"])
    assert rc == 0
    capsys.readouterr()
    off = json.loads(out.read_text(encoding="utf-8"))
    assert off["settings"]["config"]["repeat"]["progress_belief"] is False
    answers = off["answers"]
    assert answers["gisthoming"]["tracking"] == answers["eigensegment-k2"]["tracking"]
    default = synthetic_json[1]["answers"]
    assert default["gisthoming"]["tracking"] != answers["gisthoming"]["tracking"]


@pytest.mark.slow
def test_method_runs_and_reports_only_the_chosen_methods(
    synthetic_dataset: tuple[Path, Path, Path], synthetic_json: tuple[dict[str, Any], Any],
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    ref, query, gt = synthetic_dataset
    out = tmp_path / "two.json"
    rc = main(["localization", "--reference", str(ref), "--query", str(query),
               "--ground-truth", str(gt), "--method", "thumbnail-sad",
               "--method", "eigensegment-k10,gisthoming", "--output", str(out), "-q"])
    assert rc == 0
    table = capsys.readouterr().out
    assert "keyframe" not in table and "dead-reckoning" not in table
    two = json.loads(out.read_text(encoding="utf-8"))
    # In the order of the full table, with the same answers as when every method runs.
    assert list(two["methods"]) == ["gisthoming", "eigensegment-k10", "thumbnail-sad"]
    assert two["settings"]["methods"] == list(two["methods"])
    full = synthetic_json[1]
    for name in two["methods"]:
        assert two["answers"][name] == full["answers"][name], name
        assert two["methods"][name] == full["methods"][name], name
    # A configured number of components that no eigensegment row uses.
    k5 = tmp_path / "k5.json"
    k5.write_text('{"teach": {"n_components": 5}}', encoding="utf-8")
    rc = main(["localization", "--reference", str(ref), "--query", str(query),
               "--ground-truth", str(gt), "--config", str(k5), "--method", "gisthoming",
               "--json", "-q"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert list(data["methods"]) == ["gisthoming"]
    assert data["settings"]["config"]["teach"]["n_components"] == 5


@pytest.mark.slow
def test_plot_writes_a_png(synthetic_dataset: tuple[Path, Path, Path], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    ref, query, gt = synthetic_dataset
    png = tmp_path / "eval.png"
    rc = main(["localization", "--reference", str(ref), "--query", str(query),
               "--ground-truth", str(gt), "--plot", str(png), "-q"])
    assert rc == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*tmp*"))


# --- the real corridor data ------------------------------------------------------------------


@pytest.mark.slow
def test_corridor_tracking_beats_keyframe_global(
    shared_dir: Callable[..., Path], capsys: pytest.CaptureFixture[str]
) -> None:
    ref = shared_dir("datasets", "corridor", "ref")
    query = shared_dir("datasets", "corridor", "query")
    gt = shared_dir("datasets", "corridor", "ground_truth.csv")
    rc = main(["localization", "--reference", str(ref), "--query", str(query),
               "--ground-truth", str(gt), "--json", "-q"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0
    m = summary["methods"]
    assert summary["dataset"]["n_reference"] == 111 and summary["dataset"]["n_query"] == 111
    # By the views alone, with the pace belief: measured 1.000 tracking and 0.973 global (the
    # whole-route search places the start; 0.865 without it), against 0.757 and 0.342 frame by
    # frame (eigensegment-k2) and 0.396 for thumbnails.
    g, f = m["gisthoming"], m["eigensegment-k2"]
    assert g["recall_at_1_tracking"] >= 0.98 and g["recall_at_1_global"] >= 0.89
    assert g["recall_at_1_global"] > f["recall_at_1_global"] + 0.4
    assert g["recall_at_1_global"] > m["thumbnail-sad"]["recall_at_1_global"] + 0.4
    assert f["recall_at_1_tracking"] > m["keyframe"]["recall_at_1_global"]
    # Global with the distance driven: the robot starts lost, so the views must find the
    # place (dead reckoning alone, knowing no start, is at chance); then the distance keeps
    # it. Measured 0.973 against 0.342 single-frame and 0.045 blind.
    cs, dr = m["gisthoming-constant-speed"], m["dead-reckoning"]
    assert cs["recall_at_1_global"] > f["recall_at_1_global"] + 0.3
    assert dr["recall_at_1_global"] < 0.1 and dr["recall_at_1_tracking"] == 1.0
    assert cs["recall_at_1_tracking"] >= 0.98
    with capsys.disabled():
        print()
        for name, s in m.items():
            print(f"{name:18s} " + " ".join(f"{k}={s[k]}" for k in SUMMARY_KEYS))


def test_frames_of_a_folder_are_read_when_used_and_checked_when_listed(tmp_path: Path) -> None:
    from gisthoming.errors import SourceError
    from gisthoming.evaluation.localization import FolderImages, load_frames

    frames = _random_frames(3)
    folder = tmp_path / "run"
    folder.mkdir()
    for i, im in enumerate(frames):
        cv2.imwrite(str(folder / f"f{i}.png"), im)
    run = load_frames(folder, "reference")
    assert isinstance(run.images, FolderImages) and len(run) == 3  # file names, no pixels
    assert run.names == ["f0.png", "f1.png", "f2.png"]
    for a, b in zip(run.images, frames, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(run.images[-1], frames[-1])
    (folder / "f1.png").write_bytes(b"not a png")
    with pytest.raises(SourceError, match=r"reference: .*f1\.png"):
        load_frames(folder, "reference")


def test_corridor_jumps_are_detected_and_recovered(
    shared_dir: Callable[..., Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """The query run spliced with 5 seeded jumps: gisthoming's lost state notices every one
    and its answers are right again before the next (measured: detected after a median of 3
    frames, recovered after 15; keyframes and thumbnails recover from 1 and 2 of the 5)."""
    ref = shared_dir("datasets", "corridor", "ref")
    query = shared_dir("datasets", "corridor", "query")
    gt = shared_dir("datasets", "corridor", "ground_truth.csv")
    rc = main(["localization", "--reference", str(ref), "--query", str(query),
               "--ground-truth", str(gt), "--jumps", "5", "--json", "-q",
               "--method", "gisthoming,keyframe,thumbnail-sad"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    g = out["jumps"]["gisthoming"]
    assert g["jumps"] == 5 and g["detected"] == 5 and g["recovered"] == 5
    assert g["recall_at_1_after_recovery"] >= 0.95
    for other in ("keyframe", "thumbnail-sad"):
        assert out["jumps"][other]["recovered"] < 5 and "detected" not in out["jumps"][other]
    moved = out["settings"]["jumps"]["moved_frames"]
    assert len(moved) == 5 and min(abs(v) for v in moved) >= 15
