"""Gabor-gist maps and windowed descriptors: fast vs exact, integral curves, odd inputs."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from gisthoming.config import GistConfig, ImageConfig
from gisthoming.errors import FrameError
from gisthoming.gist import GistExtractor, GistMaps, normalize_descriptors
from gisthoming.preprocess import working_image
from gisthoming.synthetic import SyntheticRun

WINDOW = (300, 200)
LMGIST_NAMES = ("astronaut", "camera", "chelsea", "coffee", "rocket")


@pytest.fixture(scope="module")
def fast() -> GistExtractor:
    return GistExtractor(ImageConfig(), GistConfig(), WINDOW[1])


@pytest.fixture(scope="module")
def exact() -> GistExtractor:
    return GistExtractor(ImageConfig(), GistConfig(mode="exact"), WINDOW[1])


def _maps(extractor: GistExtractor, image: np.ndarray) -> GistMaps:
    working, _ = working_image(image, ImageConfig())
    return extractor.maps(working)


def _photos(shared_dir: Callable[..., Path]) -> list[np.ndarray]:
    root = shared_dir("reference", "lmgist", "images")
    images = [cv2.imread(str(root / f"{n}.png"), cv2.IMREAD_UNCHANGED) for n in LMGIST_NAMES]
    assert all(im is not None for im in images)
    return images


def _assert_fast_matches_exact(fast: GistExtractor, exact: GistExtractor, image: np.ndarray
                               ) -> None:
    mf, me = _maps(fast, image), _maps(exact, image)
    for left in (0, 75, 150, 225, 300):
        df, de = mf.descriptor(left, WINDOW[0]), me.descriptor(left, WINDOW[0])
        corr = np.corrcoef(df, de)[0, 1]
        assert corr >= 0.999, f"window at {left}: fast/exact correlation {corr:.5f}"


def test_fast_matches_exact_on_photos(
    fast: GistExtractor, exact: GistExtractor, shared_dir: Callable[..., Path]
) -> None:
    for image in _photos(shared_dir):
        _assert_fast_matches_exact(fast, exact, image)


def test_fast_matches_exact_on_synthetic(
    fast: GistExtractor, exact: GistExtractor, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    teach_frames, repeat_frames = synthetic_runs[0].frames, synthetic_runs[1].frames
    for image in (teach_frames[0], teach_frames[40], repeat_frames[25]):
        _assert_fast_matches_exact(fast, exact, image)


@pytest.mark.parametrize(("size", "stride"), [((600, 200), (4, 4)), ((600, 200), (8, 4)),
                                             ((320, 120), (2, 6))])
def test_fast_responses_are_the_full_responses_sampled(
    size: tuple[int, int], stride: tuple[int, int]
) -> None:
    """The folded half spectrum gives |response| at every stride-th padded pixel, exactly."""
    from scipy.fft import fft2, ifft2

    from gisthoming.gabor import gabor_bank
    from gisthoming.gist import prefilter

    image, gist = ImageConfig(width=size[0], height=size[1]), GistConfig(stride=stride)
    ex = GistExtractor(image, gist, size[1])
    rng = np.random.default_rng(5)
    working = cv2.GaussianBlur(rng.uniform(0, 255, (size[1], size[0])).astype(np.float32),
                               (0, 0), 1.5)
    fast = ex.responses(working)
    assert fast is not None
    pre = prefilter(working, gist.prefilter_fc, fast=True)
    assert pre is not None
    hp, wp = ex.padded
    padded = cv2.copyMakeBorder(pre, ex.pad_y, hp - size[1] - ex.pad_y, ex.pad_x,
                                wp - size[0] - ex.pad_x, cv2.BORDER_REFLECT)
    bank = gabor_bank(gist.orientations, ex.padded)
    bank[bank <= gist.support_threshold] = 0.0  # the fast mode's support
    full = np.abs(ifft2(fft2(padded.astype(np.float64))[None] * bank, axes=(-2, -1)))
    sampled = full[:, :: stride[0], :: stride[1]] * (stride[0] * stride[1])
    assert fast.shape == sampled.shape
    assert np.abs(fast - sampled).max() <= 1e-4 * sampled.max()


@pytest.mark.parametrize("mode", ["fast", "exact"])
def test_integral_is_the_samples_area_up_to_each_pixel_edge(mode: str) -> None:
    """``integral[k, r, x]`` sums each sample's row-band value times the part of its sx-pixel
    block that lies in pixel columns [0, x): brute force over samples and edges."""
    image = ImageConfig(width=160, height=60)
    ex = GistExtractor(image, GistConfig(mode=mode), 40)
    rng = np.random.default_rng(11)
    working = cv2.GaussianBlur(rng.uniform(0, 255, (60, 160)).astype(np.float32), (0, 0), 1.0)
    mag = ex.responses(working)
    assert mag is not None
    rows = np.einsum("rg,fgc->frc", ex._row_weights.astype(np.float64), mag)  # (F, R, gc)
    sx = ex.stride[1]
    a = np.arange(mag.shape[2]) * sx - ex.pad_x + 0.5 - sx / 2.0  # each block's left edge
    x = np.arange(image.width + 1, dtype=np.float64)
    part = np.clip(x[:, None] - a[None, :], 0, sx) - np.clip(-a, 0, sx)[None, :]  # (W + 1, gc)
    want = rows @ part.T
    got = ex.maps(working).integral
    assert got.shape == want.shape
    assert np.abs(got - want).max() <= 2e-6 * np.abs(want).max()


def test_maps_do_not_depend_on_the_callers_blas_threads(
    fast: GistExtractor, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    """The same maps, bit for bit, with the caller's BLAS on one thread or on several."""
    from threadpoolctl import threadpool_limits

    working, _ = working_image(synthetic_runs[0].frames[5], ImageConfig())
    with threadpool_limits(limits=1, user_api="blas"):
        one = fast.maps(working).integral
    with threadpool_limits(limits=4, user_api="blas"):
        many = fast.maps(working).integral
    np.testing.assert_array_equal(one, many)


@pytest.mark.parametrize("mode", ["fast", "exact"])
@pytest.mark.parametrize("window_width", [300, 250, 97])
def test_similarity_curve_is_brute_force_cosine(
    mode: str, window_width: int, synthetic_runs: tuple[SyntheticRun, SyntheticRun],
    fast: GistExtractor, exact: GistExtractor,
) -> None:
    extractor = fast if mode == "fast" else exact
    teach_frames, repeat_frames = synthetic_runs[0].frames, synthetic_runs[1].frames
    key_maps = _maps(extractor, teach_frames[10])
    maps = _maps(extractor, repeat_frames[12])
    keyframe = key_maps.descriptor(150, window_width)
    lefts = np.arange(0, 600 - window_width + 1, dtype=np.int64)
    curve = maps.similarity_curve(keyframe, lefts, window_width)
    brute = np.array([float(keyframe @ maps.descriptor(int(x), window_width)) for x in lefts])
    assert curve.shape == lefts.shape
    np.testing.assert_allclose(curve, brute, atol=1e-5, rtol=0)
    assert brute.max() - brute.min() > 0.01  # the comparison is not between two flat curves
    # Non-contiguous, unordered left edges.
    some = np.array([lefts[-1], 0, 7, 150, 151, lefts[-1] // 2], dtype=np.int64)
    np.testing.assert_allclose(
        maps.similarity_curve(keyframe, some, window_width), brute[some], atol=1e-5, rtol=0
    )
    # A keyframe against its own frame peaks at its own position.
    own = key_maps.similarity_curve(keyframe, lefts, window_width)
    assert int(np.argmax(own)) == 150
    assert own[150] == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize("window_width", [300, 97])
def test_similarity_curves_match_one_at_a_time(
    window_width: int, synthetic_runs: tuple[SyntheticRun, SyntheticRun], fast: GistExtractor
) -> None:
    teach_frames, repeat_frames = synthetic_runs[0].frames, synthetic_runs[1].frames
    keys = np.stack(
        [_maps(fast, teach_frames[k]).descriptor(150, window_width) for k in (5, 9, 30)]
    )
    maps = _maps(fast, repeat_frames[12])
    lefts = np.array([120, 121, 140, 160, 3, 600 - window_width], dtype=np.int64)
    many = maps.similarity_curves(keys, lefts, window_width)
    assert many.shape == (3, len(lefts))
    for key, row in zip(keys, many, strict=True):
        np.testing.assert_allclose(row, maps.similarity_curve(key, lefts, window_width), atol=1e-5)
    assert np.ptp(many) > 0.01


def test_descriptor_is_normalised_480(
    fast: GistExtractor, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    maps = _maps(fast, synthetic_runs[0].frames[5])
    assert maps.integral.shape == (20, 4, 601)
    assert maps.width == 600 and not maps.blank
    for left in (0, 150, 300):
        d = maps.descriptor(left, WINDOW[0])
        assert d.shape == (480,) and d.dtype == np.float32
        assert float(np.linalg.norm(d)) == pytest.approx(1.0, abs=1e-5)
        assert (d >= 0).all()  # means of magnitudes
    with pytest.raises(ValueError):
        maps.descriptor(301, WINDOW[0])
    with pytest.raises(ValueError):
        maps.descriptor(-1, WINDOW[0])


def test_descriptor_layout_filter_column_row(fast: GistExtractor) -> None:
    """Layout [filter, column, row], row fastest: texture in one cell peaks at that index."""
    rng = np.random.default_rng(0)
    img = np.full((200, 600), 128.0, dtype=np.float32)
    # Window at left 150, 6 columns of 50 px, 4 rows of 50 px: texture in column 2, row 1.
    img[50:100, 250:300] = rng.uniform(0, 255, (50, 50))
    d = fast.maps(img).descriptor(150, 300).reshape(20, 6 * 4)
    np.testing.assert_array_equal(np.argmax(d, axis=1), np.full(20, 2 * 4 + 1))


@pytest.mark.parametrize("value", [0, 1, 128, 255])
def test_blank_frame(fast: GistExtractor, value: int) -> None:
    frame = np.full((480, 640, 3), value, dtype=np.uint8)
    maps = _maps(fast, frame)
    assert maps.blank
    assert np.isfinite(maps.integral).all() and not maps.integral.any()
    d = maps.descriptor(150, WINDOW[0])
    assert d.shape == (480,) and not d.any() and np.isfinite(d).all()
    key = np.full(480, 1 / np.sqrt(480), dtype=np.float32)
    curve = maps.similarity_curve(key, np.arange(301), WINDOW[0])
    assert curve.shape == (301,) and np.isfinite(curve).all() and not curve.any()


def test_blank_float_frame(fast: GistExtractor) -> None:
    maps = _maps(fast, np.full((120, 160), 0.37, dtype=np.float64))
    assert maps.blank and not maps.descriptor(0, 300).any()


def test_equivalent_inputs_give_equal_descriptors(
    fast: GistExtractor, synthetic_runs: tuple[SyntheticRun, SyntheticRun]
) -> None:
    colour = synthetic_runs[0].frames[20]
    grey_u8 = np.round(colour.astype(np.float64).mean(axis=2)).astype(np.uint8)
    grey3 = np.repeat(grey_u8[:, :, None], 3, axis=2)
    variants = {
        "grey uint8": grey_u8,
        "grey float32": grey_u8.astype(np.float32),
        "grey float64": grey_u8.astype(np.float64),
        "grey (H, W, 1)": grey_u8[:, :, None],
        "colour of grey uint8": grey3,
        "colour of grey float": grey3.astype(np.float32),
        "grey int16": grey_u8.astype(np.int16),
    }
    ref = _maps(fast, grey_u8).descriptor(150, 300)
    assert ref.any()
    for name, image in variants.items():
        d = _maps(fast, image).descriptor(150, 300)
        np.testing.assert_allclose(d, ref, atol=2e-5, err_msg=name)
    # Black and constant grey frames are both blank: the same (zero) descriptor.
    black = _maps(fast, np.zeros_like(colour)).descriptor(150, 300)
    grey = _maps(fast, np.full_like(colour, 90)).descriptor(150, 300)
    np.testing.assert_array_equal(black, grey)
    assert not black.any()


@pytest.mark.parametrize(
    ("height", "width"),
    [(201, 333), (333, 201), (1000, 100), (100, 1000), (100, 2000), (2000, 100), (2, 2), (7, 3)],
)
def test_odd_sizes(fast: GistExtractor, height: int, width: int) -> None:
    rng = np.random.default_rng(height * 7919 + width)
    frame = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    working, crop = working_image(frame, ImageConfig())
    assert working.shape == (200, 600) and working.dtype == np.float32
    assert np.isfinite(working).all()
    assert crop.input_size == (width, height)
    # The working image covers the frame's crop: its size in input pixels fits the frame.
    assert 600 / crop.scale <= width + 1e-6 and 200 / crop.scale <= height + 1e-6
    maps = fast.maps(working)
    assert np.isfinite(maps.integral).all()
    for left in (0, 150, 300):
        d = maps.descriptor(left, 300)
        assert np.isfinite(d).all()
        assert float(np.linalg.norm(d)) == pytest.approx(1.0, abs=1e-5)


def test_working_image_keeps_grey_values() -> None:
    frame = np.full((480, 640), 42, dtype=np.uint8)
    frame[:, 320:] = 200
    working, crop = working_image(frame, ImageConfig())
    assert crop.scale == pytest.approx(600 / 640)
    assert working[:, :250].max() == pytest.approx(42, abs=0.01)
    assert working[:, 350:].min() == pytest.approx(200, abs=0.01)


@pytest.mark.parametrize(
    "bad",
    [
        [[1, 2], [3, 4]],
        "image",
        None,
        np.arange(10, dtype=np.uint8),
        np.zeros((10, 10, 2), dtype=np.uint8),
        np.zeros((0, 0), dtype=np.uint8),
        np.zeros((0, 10, 3), dtype=np.uint8),
        np.zeros((10, 0), dtype=np.float32),
        np.array([], dtype=np.float32),
        np.zeros((2, 2, 2, 2), dtype=np.uint8),
        np.zeros((10, 10), dtype=bool),
        np.full((10, 10), "a"),
    ],
    ids=lambda b: type(b).__name__ if not isinstance(b, np.ndarray) else f"{b.shape}{b.dtype}",
)
def test_working_image_rejects_bad_frames(bad: object) -> None:
    with pytest.raises(FrameError):
        working_image(bad, ImageConfig())  # type: ignore[arg-type]


# --- normalised-structure similarity (heading templates) ---------------------------------


def _transformed_brute_force(
    maps: GistMaps, template: np.ndarray, lefts: np.ndarray, width: int, columns: int
) -> np.ndarray:
    f, rows = maps.integral.shape[:2]
    windows = normalize_descriptors(maps.descriptors(lefts, width, columns), f, columns, rows)
    key = normalize_descriptors(template[None], f, columns, rows)[0]
    out: np.ndarray = windows @ key
    return out


@pytest.mark.parametrize(("window_width", "columns"), [(300, 20), (300, 24), (250, 6), (97, 7)])
def test_normalized_curves_are_brute_force(
    window_width: int, columns: int, synthetic_runs: tuple[SyntheticRun, SyntheticRun],
    fast: GistExtractor,
) -> None:
    """Equal-width (strided) and unequal-width cells give the transform-then-cosine values."""
    teach_frames, repeat_frames = synthetic_runs[0].frames, synthetic_runs[1].frames
    keys = np.stack(
        [_maps(fast, teach_frames[k]).descriptor(150, window_width, columns) for k in (5, 30)]
    )
    maps = _maps(fast, repeat_frames[12])
    lefts = [np.arange(0, 601 - window_width), np.array([3, 140, 600 - window_width, 141])]
    curves = maps.normalized_curves(keys, lefts, window_width, columns)
    for key, x, curve in zip(keys, lefts, curves, strict=True):
        brute = _transformed_brute_force(maps, key, x, window_width, columns)
        np.testing.assert_allclose(curve, brute, atol=2e-5)
    assert np.ptp(curves[0]) > 0.2
    pre = normalize_descriptors(keys, maps.integral.shape[0], columns, maps.grid[1])
    again = maps.normalized_curves(pre, lefts, window_width, columns, transformed=True)
    for a, b in zip(curves, again, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_normalized_similarity_ignores_cell_contrast(
    synthetic_runs: tuple[SyntheticRun, SyntheticRun], fast: GistExtractor
) -> None:
    """Scaling every filter's energy in each cell (e.g. brighter, snowier ground under one
    cell) leaves the normalised similarity at 1 where the cosine drops."""
    maps = _maps(fast, synthetic_runs[0].frames[20])
    left, width, columns = 140, 300, 20
    template = maps.descriptor(left, width, columns)
    rate = np.diff(maps.integral, axis=2)  # per-column energy
    gain = np.ones(rate.shape[2], np.float32)
    edges = maps.cell_edges(left, width, columns)
    rng = np.random.default_rng(0)
    for a, b in itertools.pairwise(edges):
        gain[a:b] = rng.uniform(0.2, 5.0)
    changed = np.concatenate(
        [np.zeros((*rate.shape[:2], 1), np.float32), np.cumsum(rate * gain, axis=2)], axis=2
    ).astype(np.float32)
    other = GistMaps(changed, maps.grid, blank=False)
    lefts = np.array([left])
    normalized = other.normalized_curves(template[None], [lefts], width, columns)[0]
    assert normalized[0] == pytest.approx(1.0, abs=1e-5)
    cosine = other.search_curves(template[None], [lefts], width, columns)[0]
    assert cosine[0] < 0.95


def test_normalized_curves_on_blank_and_flat_maps(fast: GistExtractor) -> None:
    blank = fast.maps(np.zeros((200, 600), np.float32))
    key = np.full(20 * 20 * 4, 1.0, np.float32)
    out = blank.normalized_curves(key[None], [np.arange(301)], 300, 20)
    assert out[0].shape == (301,) and not out[0].any()
    # Responses constant along x: no horizontal structure anywhere, similarity 0 (not NaN).
    f, r, w = 20, 4, 600
    levels = np.arange(1, f * r + 1, dtype=np.float32).reshape(f, r, 1)
    flat = GistMaps(levels * np.arange(w + 1, dtype=np.float32), (6, 4), blank=False)
    curve = flat.normalized_curves(key[None], [np.arange(301)], 300, 20)[0]
    assert np.isfinite(curve).all() and not curve.any()
    # A template without horizontal structure gives 0 too.
    assert not normalize_descriptors(key[None], 20, 20, 4).any()
