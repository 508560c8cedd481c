from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from gisthoming import sources
from gisthoming.errors import FrameError, GisthomingError, SourceError
from gisthoming.sources import (
    BaseSource,
    Camera,
    Frame,
    FrameSource,
    ImageFolder,
    VideoFile,
    natural_key,
    normalise_image,
    open_source,
    register_source,
)

H, W = 24, 32


def grey(value: int) -> np.ndarray:
    return np.full((H, W), value, np.uint8)


def write(path: Path, image: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), image)
    return path


def write_video(path: Path, values: list[int], fps: float = 10.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (W, H))
    assert writer.isOpened()
    for v in values:
        frame = np.zeros((H, W, 3), np.uint8)
        frame[:, :] = (v, 255 - v, 128)
        writer.write(frame)
    writer.release()
    return path


# --- Frame -----------------------------------------------------------------------------------


def test_frame_default_name_and_validation() -> None:
    frame = Frame(grey(1), 12)
    assert frame.name == "frame 12"
    assert frame.timestamp is None and frame.forward_speed is None and frame.turn_rate is None
    assert Frame(grey(1), 0, name="a.png").name == "a.png"
    with pytest.raises(FrameError):
        Frame(np.zeros((H, W), np.float32), 0)
    with pytest.raises(FrameError):
        Frame(np.zeros((H, W, 4), np.uint8), 0)


# --- helpers ---------------------------------------------------------------------------------


def test_natural_key_orders_numbers_numerically() -> None:
    names = ["img10.png", "img2.png", "IMG1.png", "img02.png", "b.png", "a10b2.png", "a10b10.png"]
    assert sorted(names, key=natural_key) == [
        "a10b2.png", "a10b10.png", "b.png", "IMG1.png", "img02.png", "img2.png", "img10.png",
    ]  # fmt: skip


def test_normalise_image_variants() -> None:
    sixteen = np.array([[0, 257, 65535, 128 * 257]], np.uint16)
    assert normalise_image(sixteen, "x").tolist() == [[0, 1, 255, 128]]
    bgra = np.zeros((2, 3, 4), np.uint8)
    bgra[..., 0], bgra[..., 3] = 7, 99
    out = normalise_image(bgra, "x")
    assert out.shape == (2, 3, 3) and out[0, 0].tolist() == [7, 0, 0]
    assert normalise_image(np.zeros((2, 3, 2), np.uint8), "x").shape == (2, 3)
    with pytest.raises(SourceError, match="pixel type float32 in pic"):
        normalise_image(np.zeros((2, 3), np.float32), "pic")


# --- ImageFolder -----------------------------------------------------------------------------


def test_folder_natural_order_names_and_pixels(tmp_path: Path) -> None:
    for name, v in [("img10.png", 10), ("img2.png", 2), ("img1.png", 1), ("IMG3.PNG", 3)]:
        write(tmp_path / name, grey(v))
    with ImageFolder(tmp_path) as source:
        assert source.length == 4
        assert source.description == f"image folder {tmp_path} (4 images)"
        frames = list(source)
    assert [f.name for f in frames] == ["img1.png", "img2.png", "IMG3.PNG", "img10.png"]
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert [int(f.image[0, 0]) for f in frames] == [1, 2, 3, 10]
    assert all(f.timestamp is None for f in frames)


def test_folder_grey_and_colour(tmp_path: Path) -> None:
    colour = np.zeros((H, W, 3), np.uint8)
    colour[..., 2] = 200  # red in BGR
    write(tmp_path / "a.png", grey(50))
    write(tmp_path / "b.jpg", colour)
    a, b = list(ImageFolder(tmp_path))
    assert a.image.shape == (H, W) and a.image.dtype == np.uint8
    assert b.image.shape == (H, W, 3)
    assert abs(int(b.image[5, 5, 2]) - 200) <= 3 and int(b.image[5, 5, 0]) <= 3


def test_folder_16bit_png_and_bgra(tmp_path: Path) -> None:
    write(tmp_path / "a.png", np.full((H, W), 40000, np.uint16))
    bgra = np.zeros((H, W, 4), np.uint8)
    bgra[..., 1] = 77
    bgra[..., 3] = 10
    write(tmp_path / "b.png", bgra)
    a, b = list(ImageFolder(tmp_path))
    assert a.image.dtype == np.uint8 and a.image.shape == (H, W)
    assert int(a.image[0, 0]) == round(40000 / 257)
    assert b.image.shape == (H, W, 3) and b.image[0, 0].tolist() == [0, 77, 0]


def test_folder_ignores_non_images_hidden_files_and_subfolders(tmp_path: Path) -> None:
    write(tmp_path / "a.png", grey(1))
    (tmp_path / "notes.txt").write_text("not an image")
    (tmp_path / ".hidden.png").write_bytes(b"AppleDouble junk")
    (tmp_path / "dir.png").mkdir()
    source = ImageFolder(tmp_path)
    assert source.length == 1
    assert [f.name for f in source] == ["a.png"]


def test_folder_custom_extensions(tmp_path: Path) -> None:
    write(tmp_path / "a.png", grey(1))
    write(tmp_path / "b.bmp", grey(2))
    assert [f.name for f in ImageFolder(tmp_path, extensions=["BMP"])] == ["b.bmp"]


def test_folder_iterates_twice(tmp_path: Path) -> None:
    write(tmp_path / "a.png", grey(1))
    source = ImageFolder(tmp_path)
    assert len(list(source)) == len(list(source)) == 1


def test_empty_folder_error(tmp_path: Path) -> None:
    (tmp_path / "readme.txt").write_text("x")
    with pytest.raises(SourceError, match=r"no images \(\.png, \.jpg, \.\.\.\) in ") as err:
        ImageFolder(tmp_path)
    assert str(tmp_path) in str(err.value) and "\n" not in str(err.value)


def test_missing_folder_and_not_a_folder(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="does not exist") as err:
        ImageFolder(tmp_path / "nope")
    assert str(tmp_path / "nope") in str(err.value)
    file = tmp_path / "file.txt"
    file.write_text("x")
    with pytest.raises(SourceError, match="not a folder"):
        ImageFolder(file)


def test_corrupt_image_raised_when_reached(tmp_path: Path) -> None:
    write(tmp_path / "a1.png", grey(1))
    bad = tmp_path / "a2.jpg"
    bad.write_bytes(b"\xff\xd8 this is not really a jpeg")
    write(tmp_path / "a3.png", grey(3))
    iterator = iter(ImageFolder(tmp_path))
    assert next(iterator).name == "a1.png"
    with pytest.raises(SourceError) as err:
        next(iterator)
    assert str(err.value) == f"cannot read image {bad} (corrupt or not an image)"
    assert isinstance(err.value, GisthomingError)


def test_from_files_keeps_given_order(tmp_path: Path) -> None:
    b = write(tmp_path / "b.png", grey(2))
    a = write(tmp_path / "a.png", grey(1))
    source = ImageFolder.from_files([b, a])
    assert source.length == 2 and source.description == "2 image files"
    assert [f.name for f in source] == ["b.png", "a.png"]
    with pytest.raises(SourceError, match="does not exist"):
        ImageFolder.from_files([tmp_path / "missing.png"])
    with pytest.raises(SourceError):
        ImageFolder.from_files([])


# --- VideoFile -------------------------------------------------------------------------------


def test_video_round_trip(tmp_path: Path) -> None:
    values = [0, 50, 100, 150, 200, 250]
    path = write_video(tmp_path / "v.avi", values)
    with VideoFile(path) as video:
        assert video.length == len(values)
        assert str(path) in video.description
        frames = list(video)
        again = list(video)
    assert len(frames) == len(again) == len(values)
    assert [f.index for f in frames] == list(range(len(values)))
    assert [f.name for f in frames][:2] == ["frame 0", "frame 1"]
    for f, v in zip(frames, values, strict=True):
        assert f.image.shape == (H, W, 3) and f.image.dtype == np.uint8
        b, g, r = (int(x) for x in f.image[H // 2, W // 2])
        assert abs(b - v) <= 12 and abs(g - (255 - v)) <= 12 and abs(r - 128) <= 12
    stamps = [f.timestamp for f in frames if f.timestamp is not None]
    assert len(stamps) == len(values)
    assert stamps[0] == pytest.approx(0.0)
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert stamps[-1] == pytest.approx(0.5, abs=0.05)


def test_video_closed_source_refuses_iteration(tmp_path: Path) -> None:
    video = VideoFile(write_video(tmp_path / "v.avi", [10, 20]))
    it = iter(video)
    next(it)
    video.close()
    assert video.closed
    assert list(it) == []  # capture released: iteration ends
    with pytest.raises(SourceError, match="closed"):
        list(video)


def test_missing_video(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="does not exist") as err:
        VideoFile(tmp_path / "missing.avi")
    assert "missing.avi" in str(err.value)


def test_corrupt_video(tmp_path: Path) -> None:
    path = tmp_path / "bad.avi"
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, np.uint8).tobytes())
    with pytest.raises(SourceError) as err:
        VideoFile(path)
    assert str(err.value) == f"cannot open video {path} (unknown format or corrupt)"


def test_video_without_frames(tmp_path: Path) -> None:
    path = write_video(tmp_path / "empty.avi", [])
    with pytest.raises(SourceError, match="no frames"):
        VideoFile(path)


# --- Camera ----------------------------------------------------------------------------------


def test_missing_camera() -> None:
    with pytest.raises(SourceError, match=r"^cannot open camera 97$"):
        Camera(97)


# --- open_source -----------------------------------------------------------------------------


def test_open_source_paths(tmp_path: Path) -> None:
    image = write(tmp_path / "one.PNG", grey(9))
    folder = open_source(tmp_path)
    assert isinstance(folder, ImageFolder) and folder.length == 1
    single = open_source(str(image))
    assert isinstance(single, ImageFolder) and single.description == f"image file {image}"
    assert [int(f.image[0, 0]) for f in single] == [9]
    video = open_source(write_video(tmp_path / "clip.avi", [1, 2, 3]))
    assert isinstance(video, VideoFile) and video.length == 3
    assert isinstance(video, FrameSource)


def test_open_source_camera_specs() -> None:
    for spec in ["camera:97", "97", "CAMERA:97"]:
        with pytest.raises(SourceError, match="cannot open camera 97"):
            open_source(spec)
    with pytest.raises(SourceError, match="bad camera index"):
        open_source("camera:front")


class ListSource(BaseSource):
    def __init__(self, rest: str) -> None:
        self.rest = rest
        self.description = f"list {rest}"
        self.length = 2

    def __iter__(self) -> Iterator[Frame]:
        self._check_open()
        for i in range(2):
            yield Frame(grey(i), i, timestamp=float(i), forward_speed=0.5, turn_rate=-0.1)


def test_registered_scheme(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sources, "_OPENERS", dict(sources._OPENERS))  # keep the registry clean
    register_source("testlist", ListSource)
    source = open_source("TestList:some/where:1")
    assert isinstance(source, ListSource) and source.rest == "some/where:1"
    assert isinstance(source, FrameSource)
    assert [f.forward_speed for f in source] == [0.5, 0.5]
    with pytest.raises(SourceError, match=r"one of: .*testlist:"):
        open_source("nothing-here-at-all")
    with pytest.raises(ValueError, match="invalid source scheme"):
        register_source("c", ListSource)  # would shadow Windows drive letters
    assert "c" not in sources._OPENERS


def test_unknown_spec(tmp_path: Path) -> None:
    spec = str(tmp_path / "missing.mp4")
    with pytest.raises(SourceError) as err:
        open_source(spec)
    message = str(err.value)
    assert message.startswith(f"no such file, folder or source: {spec!r} (expected a folder")
    assert "camera:N" in message
    with pytest.raises(SourceError, match="no such file"):
        open_source("nosuchscheme:abc")


def test_context_manager_closes() -> None:
    with ListSource("x") as source:
        assert not source.closed
        assert len(list(source)) == 2
    assert source.closed
    with pytest.raises(SourceError, match="list x is closed"):
        list(source)
    source.close()  # idempotent
    assert repr(source) == "<ListSource: list x>"
