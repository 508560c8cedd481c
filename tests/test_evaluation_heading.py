"""Tests of ``gisthoming evaluate heading`` (metrics, methods, offsets file, the command)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from gisthoming.errors import GisthomingError
from gisthoming.evaluation import heading_baselines as hb
from gisthoming.evaluation.heading import (
    default_tolerance,
    error_rate,
    evaluate_heading,
    load_offsets,
    median_abs_error,
    method_names,
)
from gisthoming.evaluation.heading_cli import main
from gisthoming.evaluation.localization import Frames
from gisthoming.synthetic import CorridorWorld, render

STROMOVKA = ("datasets", "stromovka")


def _all_methods(ref: NDArray[np.generic], qry: NDArray[np.generic]) -> dict[str, float]:
    frames_r = Frames([np.asarray(ref, dtype=np.uint8)], ["r"], "ref")
    frames_q = Frames([np.asarray(qry, dtype=np.uint8)], ["q"], "qry")
    result = evaluate_heading(frames_r, frames_q, [0.0])
    return {name: float(e[0]) for name, e in result.estimates.items()}


def test_metrics_on_hand_made_numbers() -> None:
    est = [0.0, 10.0, -40.0, 100.0]
    lab = [5.0, 45.0, -40.0, 0.0]  # errors 5, 35, 0, 100
    assert error_rate(est, lab, 35.0) == pytest.approx(0.25)  # exactly 35 is correct
    assert error_rate(est, lab, 4.0) == pytest.approx(0.75)
    assert median_abs_error(est, lab) == pytest.approx(20.0)
    assert math.isnan(error_rate([], [], 35.0))
    assert default_tolerance(1024) == pytest.approx(35.0)
    assert default_tolerance(640) == pytest.approx(21.875)
    with pytest.raises(ValueError):
        error_rate([1.0], [1.0, 2.0], 1.0)


def test_load_offsets(tmp_path: Path) -> None:
    f = tmp_path / "off.txt"
    f.write_text("# dx dy\n-109 -27\n\n12.5 3\n4,0\n")
    assert load_offsets(f, 3).tolist() == [-109.0, 12.5, 4.0]
    assert load_offsets(f, 2).tolist() == [-109.0, 12.5]
    with pytest.raises(GisthomingError, match="3 offset lines but there are 4"):
        load_offsets(f, 4)
    f.write_text("1 2\nabc 3\n")
    with pytest.raises(GisthomingError, match="line 2"):
        load_offsets(f, 2)
    with pytest.raises(GisthomingError, match="does not exist"):
        load_offsets(tmp_path / "none.txt", 1)


@pytest.mark.parametrize("shift", [40, -60])
def test_methods_recover_shift_on_real_photo(shared_dir: Callable[..., Path], shift: int) -> None:
    path = shared_dir(*STROMOVKA, "autumn", "0000.jpg")
    read = cv2.imread(str(path))
    assert read is not None
    image = np.asarray(read, dtype=np.uint8)
    x0 = 192
    ref = np.ascontiguousarray(image[72:312, x0 : x0 + 640])
    # content at column u of ref is at column u + shift of qry
    qry = np.ascontiguousarray(image[72:312, x0 - shift : x0 - shift + 640])
    tol = default_tolerance(640)
    estimates = _all_methods(ref, qry)
    assert set(estimates) == set(method_names(3))
    for name, value in estimates.items():
        assert abs(value - shift) <= tol, (name, value)


@pytest.fixture(scope="module")
def corridor_views() -> dict[float, NDArray[np.uint8]]:
    corridor = CorridorWorld(length_m=4).build()
    return {
        yaw: render(corridor, 1.0, 0.0, math.radians(yaw), width=640, height=480)
        for yaw in (0.0, 3.0, -3.0)
    }


@pytest.mark.parametrize("yaw", [0.0, 3.0, -3.0])
def test_methods_follow_sign_convention_on_render(
    corridor_views: dict[float, NDArray[np.uint8]], yaw: float
) -> None:
    # Positive yaw turns the camera left, so the content moves right: positive offset.
    focal = 320 / math.tan(math.radians(30))
    expected = focal * math.tan(math.radians(yaw))  # about +-29 px
    estimates = _all_methods(corridor_views[0.0], corridor_views[yaw])
    tol = default_tolerance(640)
    for name, value in estimates.items():
        assert abs(value - expected) <= tol, (name, value, expected)
        if yaw:
            assert np.sign(value) == np.sign(yaw), (name, value)


def test_ncc_curve_peaks_at_shift() -> None:
    rng = np.random.default_rng(0)
    base = (rng.random((48, 200)) * 255).astype(np.uint8)
    base = np.asarray(cv2.resize(cv2.GaussianBlur(base, (5, 5), 0), (1600, 384)), np.uint8)
    ref, qry = base[:, 200:1224], base[:, 120:1144]  # content moved right by 80 px
    assert hb.ncc_thumbnail_offset(ref, qry) == pytest.approx(80.0, abs=8.0)
    assert hb.orb_histogram_offset(np.zeros((50, 60), np.uint8), np.zeros((50, 60), np.uint8)) == 0


def _write_pairs(root: Path, shifts: list[int]) -> tuple[Path, Path, Path]:
    corridor = CorridorWorld(length_m=4).build()
    ref_dir, qry_dir = root / "ref", root / "qry"
    ref_dir.mkdir()
    qry_dir.mkdir()
    focal = 160 / math.tan(math.radians(30))
    lines = []
    for i, yaw in enumerate(shifts):
        x = 0.5 + 0.8 * i
        cv2.imwrite(str(ref_dir / f"{i:03d}.png"), render(corridor, x, 0.0, 0.0))
        cv2.imwrite(str(qry_dir / f"{i:03d}.png"), render(corridor, x, 0.0, math.radians(yaw)))
        lines.append(f"{focal * math.tan(math.radians(yaw)):.1f} 0")
    offsets = root / "offsets.txt"
    offsets.write_text("\n".join(lines) + "\n")
    return ref_dir, qry_dir, offsets


def test_command_on_tiny_folders(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref, qry, offsets = _write_pairs(tmp_path, [0, 4, -4])
    out, png = tmp_path / "r.json", tmp_path / "f.png"
    args = ["--reference", str(ref), "--query", str(qry), "--offsets", str(offsets), "-q"]
    assert main([*args, "--json", "--output", str(out), "--plot", str(png)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"dataset", "settings", "methods"}
    assert next(iter(data["methods"])) == "gisthoming"
    assert set(data["methods"]) == set(method_names(3))
    assert data["settings"]["tolerance_px"] == pytest.approx(35 * 320 / 1024)
    for m in data["methods"].values():
        assert set(m) == {"error_rate", "median_abs_error_px", "n_pairs"}
        assert m["n_pairs"] == 3
    assert data["methods"]["gisthoming"]["error_rate"] == 0.0
    record = json.loads(out.read_text())
    assert record["format"] == "gisthoming-heading-evaluation"
    assert len(record["estimates_px"]["ncc-thumbnail"]) == 3
    assert png.stat().st_size > 0
    assert main([*args, "--tolerance", "50"]) == 0
    text = capsys.readouterr().out
    assert "tolerance 50.0 px" in text and "STAR+GRIEF 5.0 %" in text


def test_config_sets_what_the_gisthoming_methods_start_from(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ref, qry, offsets = _write_pairs(tmp_path, [0, 6, -6])
    args = ["--reference", str(ref), "--query", str(qry), "--offsets", str(offsets), "-q"]
    cfg = tmp_path / "keyframe.json"
    cfg.write_text(json.dumps({"teach": {"heading_columns": 0}}))
    runs = {}
    for name, extra in (("default", []), ("keyframe", ["--config", str(cfg)])):
        out = tmp_path / f"{name}.json"
        assert main([*args, *extra, "--output", str(out)]) == 0
        capsys.readouterr()
        runs[name] = json.loads(out.read_text())
    default, keyframe = runs["default"], runs["keyframe"]
    assert default["settings"]["config"]["teach"]["heading_columns"] == 12
    assert keyframe["settings"]["config"]["teach"]["heading_columns"] == 0
    # Without heading templates the default method searches with the keyframes, as the
    # gisthoming-keyframe variant of the default run does.
    np.testing.assert_allclose(
        keyframe["estimates_px"]["gisthoming"], default["estimates_px"]["gisthoming-keyframe"]
    )
    assert keyframe["estimates_px"]["gisthoming"] != default["estimates_px"]["gisthoming"]
    assert keyframe["estimates_px"]["orb-histogram"] == default["estimates_px"]["orb-histogram"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"repeat": {"fusion": "vote"}}))
    assert main([*args, "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gisthoming: error: ") and "repeat.fusion" in err


def test_method_runs_and_reports_only_the_chosen_methods(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ref, qry, offsets = _write_pairs(tmp_path, [0, 6, -6])
    args = ["--reference", str(ref), "--query", str(qry), "--offsets", str(offsets), "-q"]
    runs = {}
    for name, extra in (
        ("all", []),
        ("some", ["--method", "ncc-thumbnail,gisthoming-path2", "--method", "gisthoming-mean"]),
    ):
        out = tmp_path / f"{name}.json"
        assert main([*args, *extra, "--output", str(out)]) == 0
        runs[name] = json.loads(out.read_text())
        table = capsys.readouterr().out
    assert "orb-histogram" not in table and "gisthoming-thesis" not in table
    some, full = runs["some"], runs["all"]
    assert list(some["methods"]) == ["gisthoming-path2", "gisthoming-mean", "ncc-thumbnail"]
    assert "orb-histogram" not in some["settings"] and "ncc-thumbnail" in some["settings"]
    for name in some["methods"]:
        assert some["estimates_px"][name] == full["estimates_px"][name], name
    assert set(some["timings_s"]) == {"gisthoming", "ncc-thumbnail"}
    assert main([*args, "--method", "sift"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gisthoming: error: --method: unknown method sift")


def test_command_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref, qry, offsets = _write_pairs(tmp_path, [0, 3])

    def run(*extra: str, reference: Path = ref, query: Path = qry, off: Path = offsets) -> str:
        argv = [
            "--reference",
            str(reference),
            "--query",
            str(query),
            "--offsets",
            str(off),
            "-q",
            *extra,
        ]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("gisthoming: error: ") and err.count("\n") == 1
        return err

    assert "reference" in run(reference=tmp_path / "missing")
    (qry / "001.png").unlink()
    assert "pairs need equal numbers" in run()
    cv2.imwrite(str(qry / "001.png"), render(CorridorWorld(length_m=4).build(), 1.3, 0.0, 0.0))
    short = tmp_path / "short.txt"
    short.write_text("1 0\n")
    assert "1 offset lines but there are 2" in run(off=short)
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0\n2\n")
    assert "line 2" in run(off=bad)
    assert "positive" in run("--tolerance", "-1")
    assert "is a folder" in run("--output", str(tmp_path))


@pytest.mark.slow
def test_stromovka(shared_dir: Callable[..., Path], capsys: pytest.CaptureFixture[str]) -> None:
    root = shared_dir(*STROMOVKA)
    argv = [
        "--reference",
        str(root / "autumn"),
        "--query",
        str(root / "winter"),
        "--offsets",
        str(root / "winter_displacements.txt"),
        "-q",
    ]
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["dataset"]["n_pairs"] == 101
    for m in data["methods"].values():
        assert 0.0 <= m["error_rate"] <= 1.0
        assert m["n_pairs"] == 101
    rate = {k: v["error_rate"] for k, v in data["methods"].items()}
    # Measured: 10.9 % (thesis 46.5 %, orb-histogram 48.5 %, ncc-thumbnail 60.4 %,
    # matsumoto-template 34.7 %, mutual-information 26.7 %).
    assert rate["gisthoming"] <= 0.15
    for other in ("gisthoming-thesis", "gisthoming-cosine", "orb-histogram", "ncc-thumbnail"):
        assert rate["gisthoming"] < rate[other] - 0.2, other
    for other in ("matsumoto-template", "mutual-information"):
        assert rate["gisthoming"] < rate[other] - 0.1, other
    with capsys.disabled():
        rows = [
            f"{k:18s} {100 * v['error_rate']:5.1f} %  {v['median_abs_error_px']:6.1f} px"
            for k, v in data["methods"].items()
        ]
        print("\nStromovka autumn -> winter\n" + "\n".join(rows))
