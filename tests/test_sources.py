from __future__ import annotations

import itertools
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from crafted import measured_call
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


# --- images from disk: sized from their headers, truncated files refused -----------------------


def png_of_zeros(width: int, height: int) -> bytes:
    """A valid grey PNG of zeros, streamed (a 20000 x 20000 one is 1.7 MB)."""
    c = zlib.compressobj(1)
    chunk, left, parts = bytes(2**22), (width + 1) * height, []
    while left:
        n = min(left, len(chunk))
        parts.append(c.compress(memoryview(chunk)[:n]))
        left -= n
    parts.append(c.flush())

    def chunk_of(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk_of(b"IHDR", ihdr) + chunk_of(b"IDAT", b"".join(parts))
            + chunk_of(b"IEND", b""))


def textured(h: int = 60, w: int = 80) -> np.ndarray:
    rng = np.random.default_rng(3)
    return cv2.GaussianBlur((rng.random((h, w, 3)) * 255).astype(np.uint8), (5, 5), 2)


def test_a_huge_png_is_refused_before_decoding(tmp_path: Path) -> None:
    """20000 x 20000 pixels in 1.7 MB: refused from its header, in bounded memory and time."""
    path = tmp_path / "huge.png"
    path.write_bytes(png_of_zeros(20_000, 20_000))
    assert path.stat().st_size < 2 * 2**20
    result = measured_call("gisthoming.sources.read_image", path)
    assert result["error"] == "SourceError", result
    assert result["message"] == (
        f"cannot read image {path} (20000x20000 pixels; images of at most 33554432 pixels "
        "are read, e.g. 7680x4320)")
    assert result["peak_mb"] < 200 and result["seconds"] < 1, result
    with pytest.raises(SourceError, match="20000x20000 pixels"):
        list(ImageFolder(tmp_path))


def test_an_image_past_opencvs_own_limit_is_a_source_error(tmp_path: Path) -> None:
    """A header of 2^31 pixels (above OpenCV's limit, whose cv2.error escaped) is refused."""
    path = tmp_path / "big.png"
    path.write_bytes(png_of_zeros(16, 16).replace(
        struct.pack(">II", 16, 16), struct.pack(">II", 65536, 32768), 1))
    with pytest.raises(SourceError, match="65536x32768 pixels"):
        sources.read_image(path)


def test_a_decoder_error_is_a_source_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    path = write(tmp_path / "a.png", grey(9))

    def fails(*args: Any) -> None:
        raise cv2.error("OpenCV(5.0) imgcodecs: out of memory")

    monkeypatch.setattr(sources.cv2, "imdecode", fails)
    with pytest.raises(SourceError, match=r"cannot read image .*a\.png \(corrupt or not an"):
        sources.read_image(path)


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".webp"])
@pytest.mark.parametrize("keep", [0.5, 0.98])
def test_truncated_images_are_refused(tmp_path: Path, ext: str, keep: float) -> None:
    _, buf = cv2.imencode(ext, textured())
    data = buf.tobytes()
    path = tmp_path / f"cut{ext}"
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(SourceError, match=r"\(truncated: the .* file ends before its image does\)"):
        sources.read_image(path)


def test_truncated_jpeg_is_refused_though_opencv_reads_it(tmp_path: Path) -> None:
    """OpenCV's imread gives an image (libjpeg only warns); the frame source refuses it."""
    _, buf = cv2.imencode(".jpg", textured(240, 320))
    path = tmp_path / "cut.jpg"
    path.write_bytes(buf.tobytes()[:-2000])
    assert cv2.imread(str(path)) is not None
    with pytest.raises(SourceError, match="truncated"):
        list(ImageFolder(tmp_path))


def test_jpeg_with_a_thumbnail_and_trailing_data(tmp_path: Path) -> None:
    """The end marker of an embedded thumbnail (before the scan) does not count; data after
    the image's own end marker (as phones append) is fine."""
    _, thumb = cv2.imencode(".jpg", textured(16, 16))
    _, main = cv2.imencode(".jpg", textured())
    app1 = b"Exif\x00\x00" + thumb.tobytes()
    data = main.tobytes()
    data = data[:2] + b"\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + data[2:]
    (tmp_path / "whole.jpg").write_bytes(data + b"trailing video data \xff\xd8")
    assert sources.read_image(tmp_path / "whole.jpg").shape == (60, 80, 3)
    (tmp_path / "cut.jpg").write_bytes(data[:-500])
    with pytest.raises(SourceError, match="truncated"):
        sources.read_image(tmp_path / "cut.jpg")


@pytest.mark.parametrize(
    ("ext", "image"),
    [(".png", textured()), (".png", grey(3)), (".png", np.full((H, W), 999, np.uint16)),
     (".jpg", textured()), (".bmp", textured()), (".bmp", grey(5)), (".tif", textured()),
     (".tiff", np.full((H, W, 3), 999, np.uint16)), (".webp", textured()),
     (".ppm", textured()), (".pgm", grey(7)), (".pbm", grey(255)), (".pam", textured())],
)
def test_every_format_is_sized_from_its_header(tmp_path: Path, ext: str, image: np.ndarray
                                               ) -> None:
    path = write(tmp_path / f"x{ext}", image)
    assert sources.image_size(path.read_bytes()) == (image.shape[1], image.shape[0])
    assert sources.read_image(path).shape[:2] == image.shape[:2]


def test_lossless_webp_is_sized_from_its_header(tmp_path: Path) -> None:
    _, buf = cv2.imencode(".webp", textured(), [cv2.IMWRITE_WEBP_QUALITY, 101])
    assert buf.tobytes()[12:16] == b"VP8L"
    assert sources.image_size(buf.tobytes()) == (80, 60)


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"GIF89a" + bytes(100), "not a PNG, JPEG, BMP, TIFF, WebP or PNM image"),
        (b"\x89PNG\r\n\x1a\n" + bytes(30), "corrupt or not an image"),
        (b"II*\x00\xff\xff\xff\x00", "corrupt or not an image"),
        (b"P6\n# only a comment\n", "corrupt or not an image"),
        (b"", "not a PNG, JPEG, BMP, TIFF, WebP or PNM image"),
    ],
)
def test_foreign_or_broken_headers(tmp_path: Path, content: bytes, reason: str) -> None:
    path = tmp_path / "x.png"
    path.write_bytes(content)
    with pytest.raises(SourceError) as err:
        sources.read_image(path)
    assert str(err.value) == f"cannot read image {path} ({reason})"


def test_too_large_a_file_is_refused_before_reading(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    path = write(tmp_path / "a.png", textured())
    monkeypatch.setattr(sources, "MAX_IMAGE_FILE_BYTES", 100)
    with pytest.raises(SourceError, match=r"a file of \d+ bytes; images of at most 100 bytes"):
        sources.read_image(path)


def test_the_largest_image_is_read(tmp_path: Path) -> None:
    """The limit leaves room: 8K UHD (7680 x 4320) is read."""
    path = tmp_path / "8k.png"
    path.write_bytes(png_of_zeros(7680, 4320))
    assert sources.read_image(path).shape == (4320, 7680)
