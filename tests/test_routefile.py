from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import re
import stat
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import gisthoming.routefile as rf
from crafted import (
    bomb,
    canonical_sha,
    deflated,
    measured_call,
    members_of,
    npy,
    raw_zip,
    reseal,
)
from gisthoming.config import Config
from gisthoming.errors import RouteFileError
from gisthoming.route import PathModel, Route, TaughtMotion

SEGMENTS = (5, 7, 6)


def unit_rows(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    x = np.abs(rng.normal(size=shape)) + 0.05
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def make_route(
    storage: str = "float32",
    segments: tuple[int, ...] = SEGMENTS,
    seed: int = 0,
    heading_columns: int | None = None,
) -> Route:
    changes: dict[str, Any] = {"teach.storage": storage}
    if heading_columns is not None:
        changes["teach.heading_columns"] = heading_columns
    config = Config().replace(**changes)
    rng = np.random.default_rng(seed)
    d, k = config.gist.size, config.teach.n_components
    dh = config.teach.heading_size(config.gist)
    n = 40  # taught frames: each path's segments cover them all, one after the other
    paths = []
    for offset, s in zip(config.teach.path_offsets, segments, strict=True):
        components = np.stack([np.linalg.qr(rng.normal(size=(d, k)))[0].T for _ in range(s)])
        components[-1, -1] = 0.0  # a segment with too few frames for k components
        eigenvalues = rng.uniform(0.01, 1.0, size=(s, k))
        eigenvalues[-1, -1] = 0.0
        starts = np.concatenate([[0], np.sort(rng.choice(np.arange(1, n), s - 1, replace=False))])
        counts = np.diff(np.append(starts, n))
        paths.append(
            PathModel(
                offset_px=offset,
                keyframes=unit_rows(rng, (s, d)),
                means=unit_rows(rng, (s, d)),
                components=components.astype(np.float32),
                eigenvalues=eigenvalues.astype(np.float32),
                frame_counts=counts.astype(np.int64),
                start_frames=starts.astype(np.int64),
                contrast=rng.uniform(0.1, 0.5, size=s).astype(np.float32),
                heading_keyframes=unit_rows(rng, (s, dh)) if dh else None,
            )
        )
    speed = np.full(n, 0.3)
    speed[::7] = np.nan
    motion = TaughtMotion(
        timestamps=np.arange(n) / 15.0 + 1.7e9,
        forward_speed=speed,
        turn_rate=np.linspace(-0.4, 0.4, n),
    )
    metadata = {"source": "folder:/data/run 1", "skipped": [3, 9], "note": "ünïcode"}
    return Route(
        config=config,
        paths=tuple(paths),
        n_frames=n,
        input_size=(640, 480),
        motion=motion,
        metadata=metadata,
    )


def rewrite(src: Path, dst: Path, change: Callable[[str, bytes], bytes | None]) -> None:
    """Copy the archive ``src`` to ``dst`` member by member; ``change`` may alter or drop one."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for name in zin.namelist():
            data = change(name, zin.read(name))
            if data is not None:
                zout.writestr(name, data)


def edit_header(
    src: Path, dst: Path, edit: Callable[[dict[str, Any]], None], reseal: bool = True
) -> None:
    def change(name: str, data: bytes) -> bytes:
        if name != rf.HEADER_MEMBER:
            return data
        header = json.loads(data)
        edit(header)
        if reseal:
            header["header_sha256"] = canonical_sha(header)
        return json.dumps(header).encode()

    rewrite(src, dst, change)


@pytest.fixture
def saved(tmp_path: Path) -> tuple[Route, Path]:
    route = make_route("float32")
    path = tmp_path / "r.route"
    rf.save_route(route, path)
    return route, path


def assert_paths_close(a: Route, b: Route, atol: float) -> None:
    for pa, pb in zip(a.paths, b.paths, strict=True):
        assert pb.offset_px == pa.offset_px
        assert (pa.heading_keyframes is None) == (pb.heading_keyframes is None)
        names = ["keyframes", "means", "components", "eigenvalues", "contrast"]
        if pa.heading_keyframes is not None:
            names.append("heading_keyframes")
        for name in names:
            got = getattr(pb, name)
            assert got.dtype == np.float32 and got.shape == getattr(pa, name).shape
            np.testing.assert_allclose(got, getattr(pa, name), rtol=0, atol=atol, err_msg=name)
        for name in ("frame_counts", "start_frames"):
            assert getattr(pb, name).dtype == np.int64
            np.testing.assert_array_equal(getattr(pb, name), getattr(pa, name))


# -- round trips ------------------------------------------------------------------------------


def test_float32_round_trip_is_exact(saved: tuple[Route, Path]) -> None:
    route, path = saved
    loaded = rf.load_route(path)
    assert loaded.segments == SEGMENTS
    assert_paths_close(route, loaded, atol=0.0)


def test_float16_round_trip(tmp_path: Path) -> None:
    route = make_route("float16")
    rf.save_route(route, tmp_path / "r.route")
    loaded = rf.load_route(tmp_path / "r.route")
    assert_paths_close(route, loaded, atol=1e-3)
    assert loaded.config.teach.storage == "float16"


def test_q8_round_trip(tmp_path: Path) -> None:
    route = make_route("q8")
    rf.save_route(route, tmp_path / "r.route")
    loaded = rf.load_route(tmp_path / "r.route")
    for pa, pb in zip(route.paths, loaded.paths, strict=True):
        for name in ("keyframes", "means", "heading_keyframes"):
            a, b = getattr(pa, name), getattr(pb, name)
            assert b.dtype == np.float32 and b.shape == a.shape
            cos = (a * b).sum(axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
            assert cos.min() > 0.9999, name
        assert pb.components.dtype == np.float32
        np.testing.assert_allclose(pb.components, pa.components, rtol=0, atol=1e-2)
        assert np.all(pb.components[-1, -1] == 0.0)  # the zero row stays exactly zero
        assert np.any(pb.components[-1, 0] != 0.0)
        np.testing.assert_array_equal(pb.eigenvalues, pa.eigenvalues)  # always float32
        np.testing.assert_array_equal(pb.start_frames, pa.start_frames)


@pytest.mark.parametrize(("storage", "levels"), [("q8", 255), ("q4", 15)])
def test_quantised_error_is_at_most_half_a_step(tmp_path: Path, storage: str, levels: int
                                                ) -> None:
    route = make_route(storage, seed=3)
    rf.save_route(route, tmp_path / "r.route")
    loaded = rf.load_route(tmp_path / "r.route")
    half = levels // 2
    for pa, pb in zip(route.paths, loaded.paths, strict=True):
        for name in ("keyframes", "means", "heading_keyframes"):
            a, b = getattr(pa, name), getattr(pb, name)
            step = (a.max(axis=1) - a.min(axis=1)) / levels
            err = np.abs(a - b).max(axis=1)
            assert np.all(err <= step * 0.501 + 1e-7), name
            assert np.all(err >= step * 0.2), name  # as coarse as it says: not stored finer
        step = np.abs(pa.components).max(axis=2) / half
        assert np.all(np.abs(pa.components - pb.components).max(axis=2) <= step * 0.501 + 1e-7)
        grid = pb.components[:-1] / np.abs(pb.components[:-1]).max(axis=2, keepdims=True) * half
        assert np.abs(grid - np.rint(grid)).max() < 1e-3  # on the grid of 2 * half + 1 levels


def test_config_metadata_and_motion_round_trip(saved: tuple[Route, Path]) -> None:
    route, path = saved
    loaded = rf.load_route(path)
    assert loaded.config == route.config
    assert loaded.metadata == route.metadata
    assert loaded.n_frames == route.n_frames and loaded.input_size == (640, 480)
    np.testing.assert_array_equal(loaded.motion.timestamps, route.motion.timestamps)
    assert np.isnan(loaded.motion.forward_speed[::7]).all()
    np.testing.assert_allclose(
        loaded.motion.forward_speed, route.motion.forward_speed, rtol=1e-6
    )  # NaNs compare equal here
    np.testing.assert_allclose(loaded.motion.turn_rate, route.motion.turn_rate, rtol=1e-6)


def test_metadata_is_normalised_through_json(tmp_path: Path) -> None:
    route = make_route("float32")
    route.metadata.update({2: "two", 10: "ten"}, pair=(1, 2))
    rf.save_route(route, tmp_path / "r.route")
    loaded = rf.load_route(tmp_path / "r.route")
    assert loaded.metadata["2"] == "two" and loaded.metadata["10"] == "ten"
    assert loaded.metadata["pair"] == [1, 2]


def test_file_is_readable_without_gisthoming(saved: tuple[Route, Path]) -> None:
    route, path = saved
    with zipfile.ZipFile(path) as zf:
        assert zf.namelist()[0] == "gisthoming-route.json"
        assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in zf.infolist())
        header = json.loads(zf.read("gisthoming-route.json"))
        assert header["format"] == "gisthoming-route" and header["format_version"] == 5
        assert header["header_sha256"] == canonical_sha(header)
        assert header["created"].endswith("Z")
        assert [p["n_segments"] for p in header["paths"]] == list(SEGMENTS)
        for name, entry in header["arrays"].items():
            a = np.load(io.BytesIO(zf.read(name + ".npy")), allow_pickle=False)
            assert a.dtype.name == entry["dtype"] and list(a.shape) == entry["shape"]
            assert hashlib.sha256(a.tobytes()).hexdigest() == entry["sha256"]
        kf = np.load(io.BytesIO(zf.read("path1/keyframes.npy")))
        np.testing.assert_array_equal(kf, route.paths[1].keyframes)
        hk = np.load(io.BytesIO(zf.read("path2/heading_keyframes.npy")))
        np.testing.assert_array_equal(hk, route.paths[2].heading_keyframes)
        assert hk.shape == (6, 20 * 12 * 4)
        assert np.load(io.BytesIO(zf.read("path0/start_frames.npy"))).dtype == np.int32


@pytest.mark.parametrize(("q", "top"), [("q8", 255), ("q4", 15)])
def test_quantised_file_layout(tmp_path: Path, q: str, top: int) -> None:
    rf.save_route(make_route(q), tmp_path / "r.route")
    arrays = rf.read_header(tmp_path / "r.route")["arrays"]
    assert arrays["path0/keyframes"]["dtype"] == "uint8"
    assert arrays["path0/keyframes"]["encoding"] == q
    assert arrays[f"path2/keyframes_{q}_params"]["shape"] == [6, 2]
    assert arrays["path2/heading_keyframes"]["dtype"] == "uint8"
    assert arrays["path2/heading_keyframes"]["shape"] == [6, 960]
    assert arrays[f"path2/heading_keyframes_{q}_params"]["shape"] == [6, 2]
    assert arrays["path1/components"]["dtype"] == "int8"
    assert arrays[f"path1/components_{q}_scale"]["shape"] == [7, 2]
    assert arrays[f"path1/components_{q}_scale"]["encoding"] == "raw"
    assert not any("_q8_" in n for n in arrays) if q == "q4" else True
    with zipfile.ZipFile(tmp_path / "r.route") as zf:
        codes = np.load(io.BytesIO(zf.read("path0/keyframes.npy")), allow_pickle=False)
        signed = np.load(io.BytesIO(zf.read("path1/components.npy")), allow_pickle=False)
    assert codes.max() == top and codes.min() == 0
    assert np.abs(signed).max() == top // 2
    assert arrays["path1/eigenvalues"]["dtype"] == "float32"
    assert arrays["path1/eigenvalues"]["encoding"] == "raw"
    assert arrays["motion/timestamps"]["dtype"] == "float64"
    assert arrays["motion/turn_rate"]["dtype"] == "float32"


def test_bytes_returned_and_size_report(tmp_path: Path) -> None:
    sizes = {}
    for storage in ("float32", "float16", "q8", "q4"):
        route = make_route(storage)
        path = tmp_path / f"{storage}.route"
        n = rf.save_route(route, path)
        assert n == path.stat().st_size
        sizes[storage] = n
        report = rf.route_size_report(route, n)
        assert report == {
            "paths": 3,
            "segments": [5, 7, 6],
            "bytes": n,
            "bytes_per_segment": n / 6,
            "bytes_per_path_segment": n / 18,
            "storage": storage,
        }
    assert sizes["q4"] < sizes["q8"] < sizes["float16"] < sizes["float32"]


def test_save_replaces_an_existing_file(saved: tuple[Route, Path]) -> None:
    _, path = saved
    rf.save_route(make_route("float32", segments=(2, 3, 4), seed=5), path)
    assert rf.load_route(path).segments == (2, 3, 4)
    assert [p.name for p in path.parent.iterdir()] == ["r.route"]


def test_save_refuses_non_finite_descriptors(tmp_path: Path) -> None:
    route = make_route("float32")
    route.paths[0].keyframes[1, 3] = np.nan
    with pytest.raises(RouteFileError, match="non-finite"):
        rf.save_route(route, tmp_path / "r.route")
    assert list(tmp_path.iterdir()) == []


def test_save_refuses_float16_overflow(tmp_path: Path) -> None:
    route = make_route("float16")
    route.paths[2].means[0, 0] = 1e6
    with pytest.raises(RouteFileError, match="path2/means overflows float16"):
        rf.save_route(route, tmp_path / "r.route")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", [object(), float("nan"), {1, 2}])
def test_save_refuses_metadata_that_is_not_json(tmp_path: Path, value: Any) -> None:
    route = make_route("float32")
    route.metadata["bad"] = value
    with pytest.raises(RouteFileError, match="metadata or configuration is not JSON"):
        rf.save_route(route, tmp_path / "r.route")
    assert list(tmp_path.iterdir()) == []


# -- damaged, foreign and unsupported files ---------------------------------------------------


def assert_load_fails(path: Path, match: str | None = None) -> RouteFileError:
    with pytest.raises(RouteFileError, match=match) as info:
        rf.load_route(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    return info.value


@pytest.mark.parametrize("fraction", [0.0005, 0.1, 0.5, 0.9, -1])
def test_truncated_file(saved: tuple[Route, Path], fraction: float) -> None:
    _, path = saved
    data = path.read_bytes()
    cut = len(data) - 1 if fraction < 0 else max(1, int(len(data) * fraction))
    path.write_bytes(data[:cut])
    assert_load_fails(path, "truncated or corrupt")


@pytest.mark.parametrize("fraction", [0.25, 0.5, 0.75])
def test_raw_byte_flip(saved: tuple[Route, Path], fraction: float) -> None:
    _, path = saved
    data = bytearray(path.read_bytes())
    data[int(len(data) * fraction)] ^= 0xFF
    path.write_bytes(bytes(data))
    assert_load_fails(path)


def test_changed_array_payload_with_valid_crc(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("bad.route")

    def change(name: str, data: bytes) -> bytes:
        if name != "path0/keyframes.npy":
            return data
        flipped = bytearray(data)
        flipped[-5] ^= 0x01
        return bytes(flipped)

    rewrite(path, bad, change)
    assert_load_fails(bad, "corrupt: checksum mismatch in path0/keyframes")


def test_header_edit_without_checksum(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    edit_header(path, bad, lambda h: h.update(n_frames=41), reseal=False)
    assert_load_fails(bad, "checksum mismatch in header")
    with pytest.raises(RouteFileError, match="checksum mismatch in header"):
        rf.read_header(bad)


def test_without_heading_templates(tmp_path: Path) -> None:
    """teach.heading_columns = 0: no heading arrays in the file, None after loading."""
    route = make_route("float16", heading_columns=0)
    assert all(p.heading_keyframes is None for p in route.paths)
    rf.save_route(route, tmp_path / "r.route")
    assert not any("heading" in n for n in rf.read_header(tmp_path / "r.route")["arrays"])
    loaded = rf.load_route(tmp_path / "r.route")
    assert loaded.config.teach.heading_columns == 0
    assert_paths_close(route, loaded, atol=1e-3)


def test_reads_format_version_1(tmp_path: Path) -> None:
    """A version-1 file (before heading templates, no teach.heading_columns in its
    configuration) loads as a route without heading templates."""
    route = make_route("float32", heading_columns=0)
    src, old = tmp_path / "new.route", tmp_path / "v1.route"
    rf.save_route(route, src)

    def to_v1(h: dict[str, Any]) -> None:
        h["format_version"] = 1
        del h["config"]["teach"]["heading_columns"]

    edit_header(src, old, to_v1)
    loaded = rf.load_route(old)
    assert loaded.config.teach.heading_columns == 0
    assert_paths_close(route, loaded, atol=0.0)
    # A file that lacks the heading arrays its configuration promises is corrupt.
    bad = tmp_path / "bad.route"
    edit_header(src, bad, lambda h: h["config"]["teach"].update(heading_columns=20))
    assert_load_fails(bad, "layout heading 'none'")

    def to_v2(h: dict[str, Any]) -> None:
        h["format_version"] = 2
        h["config"]["teach"]["heading_columns"] = 20
        del h["layout"]

    edit_header(src, bad, to_v2)
    assert_load_fails(bad, "array list does not match")


def test_reads_format_version_2(tmp_path: Path) -> None:
    """A version-2 file (per-path heading templates, no frame coefficients, each path
    segmented on its own) loads, its configuration saying how it was segmented."""
    route = make_route("float16")
    assert all(p.frame_coefficients is None for p in route.paths)
    src, old = tmp_path / "new.route", tmp_path / "v2.route"
    rf.save_route(route, src)
    assert rf.read_header(src)["layout"]["heading"] == "per_path"

    def to_v2(h: dict[str, Any]) -> None:
        h["format_version"] = 2
        del h["layout"]
        for key in ("shared_segments", "segment_m", "segment_frames"):
            del h["config"]["teach"][key]

    edit_header(src, old, to_v2)
    loaded = rf.load_route(old)
    assert_paths_close(route, loaded, atol=1e-3)
    t = loaded.config.teach
    assert (t.shared_segments, t.segment_m, t.segment_frames) == (False, (0.0, 0.0), (0, 0))


def test_reads_format_version_3(tmp_path: Path, synthetic_runs: Any) -> None:
    """A version-3 file (no view yaw, no per-frame contrast) loads as a route without them; a
    version-4 file that says it has none but holds the array, or the other way round, is
    corrupt."""
    from gisthoming.teach import teach

    # Keyframes stored per path, as every version before 5 stores them.
    route = teach(synthetic_runs[0].frames[:20], Config().replace(**{"teach.heading_columns": 20}))
    assert route.view_yaw_px is not None
    src = tmp_path / "new.route"
    rf.save_route(route, src)
    loaded = rf.load_route(src)
    assert loaded.view_yaw_px is not None
    np.testing.assert_array_equal(loaded.view_yaw_px, route.view_yaw_px)
    for a, b in zip(route.paths, loaded.paths, strict=True):
        assert a.frame_contrast is not None and b.frame_contrast is not None
        np.testing.assert_allclose(b.frame_contrast, a.frame_contrast, rtol=1e-3)
    plain = tmp_path / "plain.route"
    bare = dataclasses.replace(route, view_yaw_px=None, paths=tuple(
        dataclasses.replace(p, frame_contrast=None) for p in route.paths))
    rf.save_route(bare, plain)
    names = rf.read_header(plain)["arrays"]
    assert "heading/view_yaw_px" not in names
    assert not any(n.endswith("frame_contrast") for n in names)

    def to_v3(h: dict[str, Any]) -> None:
        to_v4(h)
        h["format_version"] = 3
        del h["layout"]["view_yaw"]
        del h["layout"]["frame_contrast"]

    def to_v4(h: dict[str, Any]) -> None:  # version 4: no q4 storage, every keyframe stored
        h["format_version"] = 4
        del h["layout"]["keyframes"]

    assert rf.read_header(src)["layout"]["keyframes"] == "per_path"
    v4 = tmp_path / "v4.route"
    edit_header(src, v4, to_v4)
    assert_paths_close(rf.load_route(v4), rf.load_route(src), atol=0)

    old = tmp_path / "v3.route"
    edit_header(plain, old, to_v3)
    v3 = rf.load_route(old)
    assert v3.view_yaw_px is None and all(p.frame_contrast is None for p in v3.paths)
    bad = tmp_path / "bad.route"
    edit_header(src, bad, to_v3)
    assert_load_fails(bad, "array list does not match")
    edit_header(plain, bad, lambda h: h["layout"].update(view_yaw=True))
    assert_load_fails(bad, "array list does not match")
    edit_header(plain, bad, lambda h: h["layout"].update(frame_contrast=True))
    assert_load_fails(bad, "array list does not match")
    edit_header(plain, bad, lambda h: h["layout"].update(view_yaw=1))
    assert_load_fails(bad, "invalid 'layout'")


def test_a_file_without_the_relocalize_section_loads_with_its_defaults(
        saved: tuple[Route, Path], tmp_path: Path) -> None:
    """Files written before the lost-robot settings existed have no ``relocalize`` section."""
    from gisthoming.config import RelocalizeConfig

    _, path = saved
    old = tmp_path / "before.route"
    edit_header(path, old, lambda h: h["config"].pop("relocalize"))
    assert "relocalize" not in rf.read_header(old)["config"]
    assert rf.load_route(old).config.relocalize == RelocalizeConfig()


def test_newer_format_version(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("v6.route")
    edit_header(path, bad, lambda h: h.update(format_version=6))
    err = assert_load_fails(bad, "newer")
    assert "format version 6; this one reads 5" in str(err) and "upgrade" in str(err)
    with pytest.raises(RouteFileError, match="newer"):
        rf.read_header(bad)


@pytest.mark.parametrize("version", [0, -3, "1", 1.0, None, True])
def test_old_or_unknown_format_version(saved: tuple[Route, Path], version: Any) -> None:
    _, path = saved
    bad = path.with_name("old.route")
    edit_header(path, bad, lambda h: h.update(format_version=version))
    assert_load_fails(bad, "unsupported format version")


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda h: h.update(format="other-format"), "not a gisthoming route file"),
        (lambda h: h["config"]["teach"].update(threshold_rad=5.0), "invalid configuration"),
        (lambda h: h["config"]["teach"].update(path_offsets=[0]), "paths"),
        (lambda h: h["config"].update(bogus={}), "invalid configuration"),
        (lambda h: h.update(storage="float16"), "storage"),
        (lambda h: h["arrays"]["path0/means"].update(shape=[5, 479]), "path0/means"),
        (lambda h: h["arrays"]["path2/contrast"].update(dtype="float64"), "path2/contrast"),
        (lambda h: h["arrays"].pop("motion/turn_rate"), "array list"),
        (lambda h: h["paths"][1].update(n_segments=8), "8 segments"),
        (lambda h: h.pop("metadata"), "metadata"),
    ],
)
def test_inconsistent_header(
    saved: tuple[Route, Path], edit: Callable[[dict[str, Any]], None], match: str
) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    edit_header(path, bad, edit)
    assert_load_fails(bad, match)


def test_missing_array_member(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    rewrite(path, bad, lambda name, data: None if name == "path1/contrast.npy" else data)
    assert_load_fails(bad, "members do not match")


def test_non_finite_array_with_valid_checksums(saved: tuple[Route, Path]) -> None:
    route, path = saved
    bad = path.with_name("nan.route")
    kf = route.paths[0].keyframes.copy()
    kf[2, 7] = np.nan
    sha = hashlib.sha256(kf.tobytes()).hexdigest()

    def change(name: str, data: bytes) -> bytes:
        if name == "path0/keyframes.npy":
            return npy(kf)
        if name == rf.HEADER_MEMBER:
            header = json.loads(data)
            header["arrays"]["path0/keyframes"]["sha256"] = sha
            header["header_sha256"] = canonical_sha(header)
            return json.dumps(header).encode()
        return data

    rewrite(path, bad, change)
    assert_load_fails(bad, "non-finite values in path0/keyframes")


def test_zip_without_header_member(tmp_path: Path) -> None:
    bad = tmp_path / "other.zip"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("readme.txt", "hello")
    assert_load_fails(bad, "not a gisthoming route file")


def test_header_not_first_member(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(bad, "w") as zout:
        for name in reversed(zin.namelist()):
            zout.writestr(name, zin.read(name))
    assert_load_fails(bad, "not a gisthoming route file")


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"\x89PNG\r\n\x1a\n" + bytes(200), "not a ZIP archive"),
        (b"", "empty file"),
        (b"teach:\n  threshold_rad: 0.1\n", "not a ZIP archive"),
        (None, "not a gisthoming route file"),  # an .npz written by numpy
    ],
)
def test_foreign_files(tmp_path: Path, content: bytes | None, match: str) -> None:
    path = tmp_path / "foreign.route"
    if content is None:
        with path.open("wb") as f:
            np.savez(f, keyframes=np.ones((3, 480), np.float32))
    else:
        path.write_bytes(content)
    assert_load_fails(path, match)
    with pytest.raises(RouteFileError, match=match):
        rf.read_header(path)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    assert_load_fails(tmp_path / "nope.route", "no such route file")
    assert_load_fails(tmp_path / "nodir" / "nope.route", "no such route file")
    assert_load_fails(tmp_path, "is a directory")


def test_read_header_does_not_read_arrays(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    rewrite(path, bad, lambda name, data: b"garbage" if name.endswith(".npy") else data)
    header = rf.read_header(bad)
    assert header["format"] == rf.FORMAT_NAME and header["format_version"] == rf.FORMAT_VERSION
    assert header["storage"] == "float32" and header["n_frames"] == 40
    assert Config.from_dict(header["config"]) == Config().replace(**{"teach.storage": "float32"})
    assert_load_fails(bad, "corrupt: array path0/keyframes has no valid .npy header")


# -- atomic save ------------------------------------------------------------------------------


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt, OSError])
@pytest.mark.parametrize("existing", [False, True])
def test_interrupted_save_leaves_no_trace(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, error: type[BaseException], existing: bool
) -> None:
    path = tmp_path / "r.route"
    if existing:
        rf.save_route(make_route("float32", segments=(2, 2, 2)), path)
    before = path.read_bytes() if existing else None
    real = np.lib.format.write_array
    calls = []

    def failing(*args: Any, **kwargs: Any) -> None:
        calls.append(1)
        if len(calls) == 9:
            raise error("disk on fire")
        real(*args, **kwargs)

    monkeypatch.setattr(np.lib.format, "write_array", failing)
    expected = RouteFileError if error is OSError else error
    with pytest.raises(expected):
        rf.save_route(make_route("float32"), path)
    assert len(calls) == 9
    assert [p.name for p in tmp_path.iterdir()] == (["r.route"] if existing else [])
    if existing:
        assert path.read_bytes() == before
        assert rf.load_route(path).segments == (2, 2, 2)


@pytest.mark.parametrize("target", ["fsync", "replace"])
def test_failure_after_writing_leaves_no_trace(
    saved: tuple[Route, Path], monkeypatch: pytest.MonkeyPatch, target: str
) -> None:
    _, path = saved
    before = path.read_bytes()

    def boom(*args: Any, **kwargs: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rf.os, target, boom)
    with pytest.raises(RouteFileError, match=r"cannot write route file .*No space left"):
        rf.save_route(make_route("q8"), path)
    monkeypatch.undo()
    assert [p.name for p in path.parent.iterdir()] == ["r.route"]
    assert path.read_bytes() == before


def test_save_into_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(RouteFileError, match="cannot write route file"):
        rf.save_route(make_route("float32"), tmp_path / "missing" / "r.route")
    assert list(tmp_path.iterdir()) == []


# -- crafted files: limits on what a file declares ---------------------------------------------


def load_measured(path: Path) -> dict[str, Any]:
    """Load ``path`` in a fresh interpreter: the error, the seconds and its peak RSS (MB)."""
    return measured_call("gisthoming.routefile.load_route", path)


def assert_refused_cheaply(path: Path, match: str) -> dict[str, Any]:
    """Refused with a RouteFileError naming ``match``, under 500 MB and 2 s."""
    result = load_measured(path)
    assert result["error"] == "RouteFileError", result
    assert re.search(match, result["message"]) and "\n" not in result["message"], result
    assert result["peak_mb"] < 500 and result["seconds"] < 2, result
    return result


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda h: h.update(n_frames=10**9), r"n_frames 1000000000 is not in 1\.\.1000000"),
        (lambda h: h.update(n_frames=0), r"n_frames 0 is not in"),
        (lambda h: h.update(n_frames=41), r"motion/timestamps .* \(41 frames\)"),
        (lambda h: h.update(n_frames=2), r"paths\[0\]\.n_segments 5 is not in 1\.\.2"),
        (lambda h: h["paths"][0].update(n_segments=10**6), r"paths\[0\]\.n_segments 1000000"),
        (lambda h: h["paths"][2].update(offset_px=10**30), r"paths\[2\]\.offset_px"),
        (lambda h: h.update(input_size=[640, 10**9]), "input_size"),
        (lambda h: h.update(input_size=[640.0, 480]), "input_size"),
        (lambda h: h["config"]["image"].update(height=20_000), r"image\.height must be .*4096"),
        (lambda h: h["config"]["image"].update(width=float("inf")), "image.width must be an int"),
        (lambda h: h["config"]["image"].update(width=10**400), "image.width must be an integer"),
        (lambda h: h["config"]["control"].update(gain=10**400), "control.gain must be a finite"),
        (lambda h: h["config"]["gist"].update(boundary=10**6), r"gist\.boundary must be in"),
        (lambda h: h["config"]["gist"].update(orientations=[8] * 100), "gist.orientations"),
        (lambda h: h["config"]["teach"].update(path_offsets=[0, 0, 75]), "must not repeat"),
        (lambda h: h["config"]["teach"].update(n_components=10**6), "teach.n_components"),
        (lambda h: h["arrays"]["path0/keyframes"].update(shape=[10**12, 480]),
         r"array path0/keyframes .* expected float32, shape \[5, 480\]"),
        (lambda h: h["arrays"]["motion/turn_rate"].update(shape=[10**12]),
         r"motion/turn_rate .* \(40 frames\)"),
    ],
)
def test_declared_sizes_are_bounded_and_cross_checked(
    saved: tuple[Route, Path], edit: Callable[[dict[str, Any]], None], match: str
) -> None:
    """A crafted header with a recomputed checksum: refused, naming the field, before any
    array is read."""
    _, path = saved
    bad = path.with_name("bad.route")
    edit_header(path, bad, edit)
    err = assert_load_fails(bad)
    assert re.search(match, str(err)), str(err)
    with pytest.raises(RouteFileError):
        rf.read_header(bad) if "array" not in match and "motion" not in match else (
            rf.load_route(bad))


def test_n_frames_of_a_billion_is_refused_in_bounded_memory(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    edit_header(path, bad, lambda h: h.update(n_frames=10**9))
    assert_refused_cheaply(bad, "n_frames 1000000000")


def test_huge_working_image_is_refused_in_bounded_memory(saved: tuple[Route, Path]) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    edit_header(path, bad, lambda h: h["config"]["image"].update(height=20_000))
    assert_refused_cheaply(bad, r"image\.height")


def test_header_of_a_gigabyte_is_refused_without_reading_it(saved: tuple[Route, Path]) -> None:
    """1 GiB of whitespace after a valid header (JSON allows it): about 1 MB on disk."""
    _, path = saved
    members = members_of(path)
    header = bomb(members[rf.HEADER_MEMBER], ord(" "), 1024)
    bad = path.with_name("bad.route")
    bad.write_bytes(raw_zip([(rf.HEADER_MEMBER, *header),
                             *((n, *deflated(d)) for n, d in members.items()
                               if n != rf.HEADER_MEMBER)]))
    assert bad.stat().st_size < 2 * 2**20
    result = assert_refused_cheaply(bad, r"corrupt header: larger than 4194304 bytes")
    assert result["peak_mb"] < 200


@pytest.mark.parametrize("declared", ["true", "small"])
def test_zip_bomb_member_is_refused_without_decompressing_it(
    saved: tuple[Route, Path], declared: str
) -> None:
    """A member that decompresses to 1 GiB (about 1 MB on disk), its size declared truly or
    as the array's: reading stops just past the array's size."""
    _, path = saved
    members = members_of(path)
    name = "motion/timestamps.npy"
    data, crc, size = bomb(members[name][:128], 0, 1024)
    if declared == "small":
        size = len(members[name])
    bad = path.with_name("bad.route")
    bad.write_bytes(raw_zip([(n, data, crc, size) if n == name else (n, *deflated(d))
                             for n, d in members.items()]))
    assert bad.stat().st_size < 2 * 2**20
    match = ("member motion/timestamps.npy is larger than its array" if declared == "true"
             else "truncated or corrupt|checksum mismatch in motion/timestamps")
    result = assert_refused_cheaply(bad, match)
    assert result["peak_mb"] < 200


def test_arrays_that_decompress_far_beyond_the_file_are_refused(tmp_path: Path) -> None:
    """A consistent route whose arrays (zeros, 21 MB a path) compress 1000 to 1: refused by
    the ratio of its declared arrays to the file's size, before reading them."""
    route = make_route("float32", segments=(1, 1, 1))
    path = tmp_path / "r.route"
    rf.save_route(route, path)
    members = members_of(path)
    header = json.loads(members[rf.HEADER_MEMBER])
    s = 1500  # segments of zero descriptors per path
    out = []
    for p in range(3):
        header["paths"][p]["n_segments"] = s
    header["n_frames"] = s
    arrays: dict[str, np.ndarray] = {}
    for name, entry in header["arrays"].items():
        shape = [s if v in (1, 40) else v for v in entry["shape"]]
        if name.endswith("start_frames"):
            a = np.arange(s, dtype=np.int32)
        elif name.endswith("frame_counts"):
            a = np.ones(s, np.int32)
        else:
            a = np.zeros(shape, np.dtype(entry["dtype"]))
        arrays[name] = a
        entry.update(shape=list(a.shape), sha256=hashlib.sha256(a.tobytes()).hexdigest())
    out.append((rf.HEADER_MEMBER, *deflated(reseal(header))))
    out += [(name + ".npy", *deflated(npy(a), level=1)) for name, a in arrays.items()]
    bad = tmp_path / "zeros.route"
    bad.write_bytes(raw_zip(out))
    result = assert_refused_cheaply(bad, r"declares \d+ bytes of arrays in a file of \d+ bytes")
    assert result["peak_mb"] < 200


def test_npy_member_declaring_a_huge_shape(saved: tuple[Route, Path]) -> None:
    """A .npy header of shape (10**12,): refused by its header, nothing allocated."""
    _, path = saved
    members = members_of(path)
    huge = npy(np.zeros(3, np.float32)).replace(b"(3,)", b"(1000000000000,)", 1)
    bad = path.with_name("bad.route")
    bad.write_bytes(raw_zip([(n, *deflated(huge if n == "path0/contrast.npy" else d))
                             for n, d in members.items()]))
    assert_refused_cheaply(bad, r"corrupt: array path0/contrast \(<f4, shape \[1000000000000\]\) "
                                r"does not match the header \(<f4, shape \[5\]\)")


@pytest.mark.parametrize(
    ("header_text", "match"),
    [
        (b"[" * 200_000 + b"]" * 200_000, "nested too deeply"),
        (b'{"n": 1' + b"0" * 5000 + b"}", "corrupt header"),
        (b"\xff\xfe{}", "corrupt header"),
    ],
)
def test_header_that_python_cannot_parse(saved: tuple[Route, Path], header_text: bytes,
                                         match: str) -> None:
    _, path = saved
    members = members_of(path)
    members[rf.HEADER_MEMBER] = header_text
    bad = path.with_name("bad.route")
    bad.write_bytes(raw_zip([(n, *deflated(d)) for n, d in members.items()]))
    assert_load_fails(bad, match)


@pytest.mark.parametrize(
    ("name", "change", "match"),
    [
        ("path1/start_frames", lambda a: np.append(a[:-1], 45),
         r"path1/start_frames: segment 6 starts at frame 45, past the route's last frame"),
        ("path1/start_frames", lambda a: a - 1, r"path1/start_frames must be >= 0"),
        ("path0/frame_counts", lambda a: a + 1, r"path0/frame_counts: segment 0 .* runs past"),
        ("path2/frame_counts", lambda a: np.append(a[:-1], 0), r"path2/frame_counts: segment 5"),
    ],
)
def test_segments_must_cover_frames_of_the_route(
    saved: tuple[Route, Path], name: str, change: Callable[[np.ndarray], np.ndarray], match: str
) -> None:
    """Frames of segments past n_frames (an IndexError at repeat time before) are refused."""
    _, path = saved
    members = members_of(path)
    a = np.lib.format.read_array(io.BytesIO(members[name + ".npy"]))
    a = change(a).astype(np.int32)
    header = json.loads(members[rf.HEADER_MEMBER])
    header["arrays"][name]["sha256"] = hashlib.sha256(a.tobytes()).hexdigest()
    members[name + ".npy"] = npy(a)
    members[rf.HEADER_MEMBER] = reseal(header)
    bad = path.with_name("bad.route")
    bad.write_bytes(raw_zip([(n, *deflated(d)) for n, d in members.items()]))
    assert_load_fails(bad, match)


def test_save_refuses_what_load_would_refuse(tmp_path: Path) -> None:
    route = make_route("float32")
    bad_start = dataclasses.replace(route.paths[1], start_frames=np.append(
        route.paths[1].start_frames[:-1], 45))
    cases = [
        (dataclasses.replace(route, n_frames=10**9), "n_frames 1000000000"),
        (dataclasses.replace(route, n_frames=39), "motion/timestamps has 40 entries"),
        (dataclasses.replace(route, paths=(route.paths[0], bad_start, route.paths[2])),
         "path1/start_frames: segment 6 starts at frame 45"),
        (dataclasses.replace(route, input_size=(0, 480)), "input_size"),
        (dataclasses.replace(route, metadata={"blob": "x" * (5 * 2**20)}), "header takes"),
    ]
    for bad, match in cases:
        with pytest.raises(RouteFileError, match=match):
            rf.save_route(bad, tmp_path / "r.route")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("method", [zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA])
def test_members_compressed_otherwise_than_deflate_are_refused(
    saved: tuple[Route, Path], method: int
) -> None:
    _, path = saved
    bad = path.with_name("bad.route")
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(bad, "w", method) as zout:
        for name in zin.namelist():
            zout.writestr(name, zin.read(name))
    assert_load_fails(bad, "uses compression method")


def test_a_stored_archive_still_loads(saved: tuple[Route, Path]) -> None:
    """A ZIP tool may store the members uncompressed: the file is the same route."""
    route, path = saved
    stored = path.with_name("stored.route")
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(stored, "w", zipfile.ZIP_STORED) as zout:
        for name in zin.namelist():
            zout.writestr(name, zin.read(name))
    assert_paths_close(route, rf.load_route(stored), atol=0.0)


def test_a_route_of_the_largest_size_loads(tmp_path: Path) -> None:
    """The limits leave room: a route of a million frames loads (in bounded memory)."""
    route = make_route("float16", segments=(30, 35, 39))
    n = rf.MAX_FRAMES
    paths = []
    for p in route.paths:
        starts = np.linspace(0, n, p.n_segments, endpoint=False).astype(np.int64)
        paths.append(dataclasses.replace(p, start_frames=starts,
                                         frame_counts=np.diff(np.append(starts, n))))
    rng = np.random.default_rng(1)
    motion = TaughtMotion(np.arange(n) / 15.0, np.full(n, np.nan), rng.normal(size=n))
    big = dataclasses.replace(route, paths=tuple(paths), n_frames=n, motion=motion)
    path = tmp_path / "big.route"
    rf.save_route(big, path)
    result = load_measured(path)
    assert result["error"] is None and result["peak_mb"] < 500, result
    assert rf.load_route(path).n_frames == n


# -- output files: temporary names, modes, stale files, folders --------------------------------


def test_save_removes_stale_temporary_files_of_killed_saves(tmp_path: Path) -> None:
    path = tmp_path / "r.route"
    old = time.time() - 3600
    stale = [tmp_path / ".r.route.abcd1234.tmp", tmp_path / ".r.route.0123456789ab.tmp"]
    kept = [tmp_path / ".r.route.notes", tmp_path / ".other.route.abcd1234.tmp",
            tmp_path / ".r.route.abc.tmp"]
    for p in stale + kept:
        p.write_bytes(b"PK partial")
        os.utime(p, (old, old))
    recent = tmp_path / ".r.route.ffffffffffff.tmp"  # another save, still writing
    recent.write_bytes(b"PK")
    future = time.time() + 60
    os.utime(recent, (future, future))
    rf.save_route(make_route("float16"), path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [p.name for p in kept] + [recent.name, "r.route"])


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_new_route_file_has_the_mode_of_a_new_file(tmp_path: Path, umask: int) -> None:
    previous = os.umask(umask)
    try:
        rf.save_route(make_route("q8"), tmp_path / "r.route")
        (tmp_path / "plain").write_text("x")
    finally:
        os.umask(previous)
    mode = stat.S_IMODE((tmp_path / "r.route").stat().st_mode)
    assert mode == 0o666 & ~umask == stat.S_IMODE((tmp_path / "plain").stat().st_mode)


def test_replaced_route_file_keeps_its_mode(saved: tuple[Route, Path]) -> None:
    _, path = saved
    path.chmod(0o640)
    rf.save_route(make_route("q8"), path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o640


def test_save_syncs_the_file_and_its_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                            ) -> None:
    synced: list[bool] = []
    real = os.fsync

    def fsync(fd: int) -> None:
        synced.append(stat.S_ISDIR(os.fstat(fd).st_mode))
        real(fd)

    monkeypatch.setattr(rf.os, "fsync", fsync)
    rf.save_route(make_route("float16"), tmp_path / "r.route")
    assert synced == [False, True]  # the file, then (after the rename) the folder


def test_save_does_not_follow_a_link_planted_for_its_temporary_file(tmp_path: Path) -> None:
    """Temporary names are random and created exclusively: links planted at guessable names
    (the old fixed names among them) are neither followed nor written."""
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    for name in (".r.route.tmp", ".r.route.aaaaaaaa.tmp"):
        (tmp_path / name).symlink_to(victim)
    rf.save_route(make_route("float16"), tmp_path / "r.route")
    assert victim.read_text() == "precious"
    assert rf.load_route(tmp_path / "r.route").segments == SEGMENTS


@pytest.fixture
def unwritable_folder(tmp_path: Path) -> Iterator[Path]:
    """A folder this process cannot create files in (as root: /sys, where nobody can)."""
    if os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
        return
    probe = Path("/sys") / ".gisthoming-probe"
    try:
        os.close(os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except OSError:
        yield Path("/sys")
        return
    probe.unlink()
    pytest.skip("no folder here refuses files to root")


def test_unwritable_folder_error_names_the_target_and_folder(unwritable_folder: Path) -> None:
    target = unwritable_folder / "r.route"
    with pytest.raises(RouteFileError) as info:
        rf.save_route(make_route("float16"), target)
    message = str(info.value)
    assert message == (f"cannot write route file {target}: cannot create a file in folder "
                       f"{unwritable_folder} (Permission denied)")
    assert ".tmp" not in message


@pytest.mark.parametrize(("storage", "columns"),
                         [("float32", 20), ("q8", 20), ("q4", 20), ("float32", 12), ("q4", 12)])
def test_shared_segments_store_one_heading_template_per_segment(
    tmp_path: Path, storage: str, columns: int, synthetic_runs: Any
) -> None:
    """A route whose paths share their segments stores one heading template per segment for
    the union of the paths' windows, and each taught frame's coefficients; both come back.
    Where the templates' cells nest in the keyframes' (12 columns in 6), the keyframes are
    not stored but pooled from the templates."""
    from gisthoming.gistmaps import normalize_descriptors
    from gisthoming.teach import teach

    config = Config().replace(**{"teach.storage": storage, "teach.heading_columns": columns})
    route = teach(synthetic_runs[0].frames, config)
    path = tmp_path / "shared.route"
    n_bytes = rf.save_route(route, path)
    header = rf.read_header(path)
    union_columns = columns * 3 // 2  # the windows 75 px = a quarter window apart
    pooled = columns == 12
    assert header["layout"] == {"heading": "union", "union_columns": union_columns,
                                "frame_coefficients": True, "view_yaw": True,
                                "frame_contrast": True,
                                "keyframes": "union" if pooled else "per_path"}
    assert "heading/union" in header["arrays"]
    assert not any(name.endswith("heading_keyframes") for name in header["arrays"])
    assert any(name.endswith("/keyframes") for name in header["arrays"]) is not pooled
    loaded = rf.load_route(path)
    g, c = config.gist, config.teach.heading_columns
    tol = {"float32": 1e-5, "q8": 0.02, "q4": 0.05}[storage]
    for a, b in zip(route.paths, loaded.paths, strict=True):
        assert a.heading_keyframes is not None and b.heading_keyframes is not None
        np.testing.assert_allclose(
            normalize_descriptors(b.heading_keyframes, g.n_filters, c, g.grid[1]),
            normalize_descriptors(a.heading_keyframes, g.n_filters, c, g.grid[1]), atol=tol)
        np.testing.assert_allclose(np.linalg.norm(b.heading_keyframes, axis=1), 1.0, atol=1e-5)
        # The keyframes come back as taught: stored, or pooled from the templates.
        np.testing.assert_allclose(b.keyframes, a.keyframes, atol=tol)
        if pooled:  # (stored ones come back as decoded, not re-normalised)
            np.testing.assert_allclose(np.linalg.norm(b.keyframes, axis=1), 1.0, atol=1e-5)
        assert a.frame_coefficients is not None and b.frame_coefficients is not None
        np.testing.assert_allclose(b.frame_coefficients, a.frame_coefficients, atol=2e-3)
    s = route.paths[0].n_segments
    assert header["arrays"]["heading/union"]["shape"] == [s, g.n_filters * union_columns
                                                          * g.grid[1]]
    assert n_bytes == path.stat().st_size


@pytest.mark.parametrize("storage", ["float32", "q4"])
def test_a_route_with_pooled_keyframes_saved_again_keeps_them(
        tmp_path: Path, storage: str, synthetic_runs: Any) -> None:
    """Loaded and saved again (a simulator's or a user's copy), the keyframes and templates
    come back as the first load gave them, up to one more rounding."""
    from gisthoming.teach import teach

    config = Config().replace(**{"teach.storage": storage, "teach.heading_columns": 12})
    route = teach(synthetic_runs[0].frames, config)
    rf.save_route(route, tmp_path / "a.route")
    once = rf.load_route(tmp_path / "a.route")
    rf.save_route(once, tmp_path / "b.route")
    twice = rf.load_route(tmp_path / "b.route")
    tol = {"float32": 1e-6, "q4": 0.02}[storage]
    for a, b, c in zip(route.paths, once.paths, twice.paths, strict=True):
        np.testing.assert_allclose(c.keyframes, b.keyframes, atol=tol)
        np.testing.assert_allclose(c.keyframes, a.keyframes, atol=3 * tol)
        assert b.heading_keyframes is not None and c.heading_keyframes is not None
        np.testing.assert_allclose(c.heading_keyframes, b.heading_keyframes, atol=tol)
    assert rf.read_header(tmp_path / "b.route")["layout"]["keyframes"] == "union"


def test_means_are_stored_as_their_difference_from_the_pooled_keyframes(
        tmp_path: Path, synthetic_runs: Any) -> None:
    """Where the keyframes are pooled, each mean is stored as its (small) difference from its
    keyframe as a reader pools it, in signed codes: finer than the mean itself in as many
    bits."""
    from gisthoming.teach import teach

    config = Config().replace(**{"teach.storage": "q4", "teach.heading_columns": 12})
    route = teach(synthetic_runs[0].frames, config)
    rf.save_route(route, tmp_path / "r.route")
    arrays = rf.read_header(tmp_path / "r.route")["arrays"]
    assert arrays["path0/means"]["dtype"] == "int8" and "path0/means_q4_scale" in arrays
    assert "path0/means_q4_params" not in arrays
    loaded = rf.load_route(tmp_path / "r.route")
    for a, b in zip(route.paths, loaded.paths, strict=True):
        err = np.linalg.norm(b.means - a.means, axis=1)
        codes, params = rf._quantise_unsigned(a.means, 4)  # the mean itself in 4 bits
        plain = np.linalg.norm(codes * params[:, 1:] + params[:, :1] - a.means, axis=1)
        assert err.mean() < 0.6 * plain.mean()
        residual = a.means - b.keyframes
        step = np.abs(residual).max(axis=1) / 7
        assert np.all(np.abs(b.means - a.means).max(axis=1) <= step * 0.501 + 1e-6)


def test_a_keyframes_layout_that_does_not_fit_is_refused(tmp_path: Path, synthetic_runs: Any
                                                          ) -> None:
    """Pooled keyframes need a union heading whose columns split the grid's; a file that says
    otherwise, or names another layout, or holds negative cell norms, is corrupt."""
    from gisthoming.teach import teach

    stored = tmp_path / "stored.route"  # 20 columns: the keyframes are stored
    rf.save_route(teach(synthetic_runs[0].frames[:20],
                        Config().replace(**{"teach.heading_columns": 20})), stored)
    bad = tmp_path / "bad.route"
    edit_header(stored, bad, lambda h: h["layout"].update(keyframes="union"))
    assert_load_fails(bad, "layout keyframes 'union' does not fit")
    edit_header(stored, bad, lambda h: h["layout"].update(keyframes="pooled"))
    assert_load_fails(bad, "layout keyframes 'pooled'")
    pooled = tmp_path / "pooled.route"
    rf.save_route(teach(synthetic_runs[0].frames[:20], Config()), pooled)
    edit_header(pooled, bad, lambda h: h["layout"].update(keyframes="per_path"))
    assert_load_fails(bad, "array list does not match")

    with zipfile.ZipFile(pooled) as zf:
        flipped = -np.load(io.BytesIO(zf.read("heading/union_norms.npy")))  # negative norms
    buf = io.BytesIO()
    np.save(buf, flipped)
    rewrite(pooled, bad, lambda n, d: buf.getvalue() if n == "heading/union_norms.npy" else d)
    sealed = tmp_path / "sealed.route"
    edit_header(bad, sealed, lambda h: h["arrays"]["heading/union_norms"].update(
        sha256=hashlib.sha256(flipped.tobytes()).hexdigest()))
    assert_load_fails(sealed, "union_norms must be finite and >= 0")


def test_pooled_keyframes_are_the_windows_own_descriptors(synthetic_runs: Any) -> None:
    """Cut from the union template and pooled, each path's keyframe is the descriptor its own
    window gives (the cells average the same pixels), to float rounding."""
    from gisthoming.gistmaps import normalize_descriptors
    from gisthoming.teach import teach

    config = Config().replace(**{"teach.storage": "float32", "teach.heading_columns": 12})
    route = teach(synthetic_runs[0].frames, config)
    columns, firsts = rf._union(config) or (0, ())
    cells, norms = rf._union_templates(route, columns, firsts)
    g = config.gist
    s = route.paths[0].n_segments
    np.testing.assert_allclose(np.linalg.norm(cells.reshape(s, g.n_filters, -1), axis=1), 1.0,
                               atol=1e-5)  # every cell its own unit vector
    np.testing.assert_allclose(norms.max(axis=1), 1.0)
    raw = (cells.reshape(s, g.n_filters, -1) * norms[:, None, :]).reshape(s, -1)
    for path, first in zip(route.paths, firsts, strict=True):
        template = rf._path_templates(raw, config, first)
        assert path.heading_keyframes is not None
        np.testing.assert_allclose(template, path.heading_keyframes, atol=1e-6)
        np.testing.assert_allclose(rf._pooled_keyframes(template, config), path.keyframes,
                                   atol=1e-6)
    # Without the cells' norms (each cell normalised alone) they do not pool back.
    alone = normalize_descriptors(route.paths[1].heading_keyframes, g.n_filters, 12, g.grid[1])
    assert np.abs(rf._pooled_keyframes(alone, config) - route.paths[1].keyframes).max() > 1e-3
