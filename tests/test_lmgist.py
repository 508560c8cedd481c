"""LMgist oracle mode against the original MATLAB descriptors, colour rule and output layout."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from gisthoming.lmgist import grey_mean, lmgist

NAMES = ("astronaut", "camera", "chelsea", "coffee", "rocket")


def _grey_texture(seed: int = 0, size: int = 256) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (size, size)).astype(np.float32), (0, 0), 1.5)
    return np.clip(img, 0, 255).round().astype(np.float32)


@pytest.mark.parametrize("name", NAMES)
def test_matches_matlab_reference(name: str, shared_dir: Callable[..., Path]) -> None:
    root = shared_dir("reference", "lmgist")
    image = cv2.imread(str(root / "images" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    assert image is not None and image.shape == (256, 256)
    ref = np.loadtxt(root / "descriptors" / f"{name}.txt")
    assert ref.shape == (512,)

    got = lmgist(image)

    assert got.shape == (512,) and got.dtype == np.float32
    assert np.isfinite(got).all()
    assert np.corrcoef(got.astype(np.float64), ref)[0, 1] >= 0.9999
    mask = np.abs(ref) > 1e-6 * np.abs(ref).max()
    rel = np.abs(got[mask] - ref[mask]) / np.abs(ref[mask])
    assert rel.max() < 1e-4, f"{name}: max relative difference {rel.max():.3g}"


def test_colour_is_reduced_by_channel_mean() -> None:
    grey = _grey_texture(1)
    grey = np.clip(grey, 20, 235)
    # Differently coloured channels whose mean is exactly the grey image.
    rgb = np.stack([grey - 20.0, grey, grey + 20.0], axis=2).astype(np.float32)
    np.testing.assert_array_equal(grey_mean(rgb), grey)
    d_grey = lmgist(grey)
    d_rgb = lmgist(rgb)
    np.testing.assert_allclose(d_rgb, d_grey, rtol=1e-5, atol=1e-7)
    # Scaled channels (0.5, 1, 1.5) x grey also average to the grey image.
    scaled = np.stack([0.5 * grey, grey, 1.5 * grey], axis=2)
    np.testing.assert_allclose(lmgist(scaled), d_grey, rtol=1e-4, atol=1e-6)


def test_colour_is_not_luma() -> None:
    """A colour image differs from its luma version when the channels differ a lot."""
    grey = _grey_texture(2)
    other = _grey_texture(3)
    rgb = np.stack([grey, other, 255.0 - grey], axis=2).astype(np.float32)
    luma = 0.299 * rgb[..., 2] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 0]
    d_rgb = lmgist(rgb)
    np.testing.assert_allclose(d_rgb, lmgist(rgb.mean(axis=2)), rtol=1e-4, atol=1e-6)
    assert not np.allclose(d_rgb, lmgist(luma.astype(np.float32)), rtol=1e-3)


@pytest.mark.parametrize(("block_row", "block_col"), [(0, 0), (1, 0), (0, 1), (2, 3)])
def test_layout_is_filter_major_row_fastest(block_row: int, block_col: int) -> None:
    """A texture confined to one 64x64 block peaks at ``k*16 + col*4 + row`` for every filter."""
    img = np.full((256, 256), 128.0, dtype=np.float32)
    r0, c0 = 64 * block_row, 64 * block_col
    img[r0 : r0 + 64, c0 : c0 + 64] = _grey_texture(4, 64)
    d = lmgist(img).reshape(32, 16)
    expected = 4 * block_col + block_row
    np.testing.assert_array_equal(np.argmax(d, axis=1), np.full(32, expected))


def test_top_left_block_first() -> None:
    img = np.full((256, 256), 60.0, dtype=np.float32)
    img[:64, :64] = _grey_texture(5, 64)
    d = lmgist(img)
    for k in range(32):
        block = d[k * 16 : (k + 1) * 16]
        assert np.argmax(block) == 0, f"filter {k}: largest block {np.argmax(block)}"


def test_constant_image_is_finite() -> None:
    d = lmgist(np.full((256, 256), 77, dtype=np.uint8))
    assert d.shape == (512,)
    assert np.isfinite(d).all()


def test_non_square_input_is_resize_cropped() -> None:
    rng = np.random.default_rng(6)
    img = rng.uniform(0, 255, (300, 500)).astype(np.float32)
    d = lmgist(img)
    assert d.shape == (512,)
    assert np.isfinite(d).all() and d.max() > 0
