"""Heading by window search: known shifts of real and rendered photos, flat curves, edges.

Sign convention under test: content at column u of the taught image that appears at u + s in
the current image gives offset +s (the taught view lies to the right: turn right).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from gisthoming.config import GistConfig, ImageConfig, RepeatConfig
from gisthoming.gist import GistExtractor, GistMaps
from gisthoming.heading import HeadingSearch, combine_searches, path_windows, search_heading
from gisthoming.preprocess import working_image
from gisthoming.repeat import Repeater
from gisthoming.synthetic import CorridorWorld, render
from gisthoming.teach import teach

SHIFTS = (-40, -15, 0, 10, 25, 40)
CROP_W, CROP_H = 640, 240
TOL_PX = 2.0


def _check_shifts(photo: np.ndarray, x0: int, y0: int) -> None:
    """Teach one frame from a crop at x0 and repeat on crops shifted by every s in SHIFTS."""
    crop1 = photo[y0 : y0 + CROP_H, x0 : x0 + CROP_W]
    route = teach([crop1])
    assert route.segments == (1, 1, 1)
    errors = []
    for s in SHIFTS:
        crop2 = photo[y0 : y0 + CROP_H, x0 - s : x0 - s + CROP_W]
        assert crop2.shape == crop1.shape
        result = Repeater(route).step(crop2)
        for p, path in enumerate(result.paths):
            if abs(path.offset_px - s) > TOL_PX:
                errors.append(f"shift {s}: path {p} offset {path.offset_px:.2f}")
            assert not path.search.at_edge
        if abs(result.heading_px - s) > TOL_PX:
            errors.append(f"shift {s}: fused heading {result.heading_px:.2f}")
        assert np.sign(result.heading_rad) == np.sign(s) or s == 0
    assert not errors, "; ".join(errors)


@pytest.mark.parametrize("index", [0, 37, 100])
def test_known_shift_stromovka(index: int, shared_dir: Callable[..., Path]) -> None:
    folder = shared_dir("datasets", "stromovka", "autumn")
    files = sorted(folder.glob("*.jpg"))
    assert len(files) > index
    photo = cv2.imread(str(files[index]))
    assert photo is not None and photo.shape == (384, 1024, 3)
    _check_shifts(photo, x0=192, y0=72)


def test_known_shift_winter(shared_dir: Callable[..., Path]) -> None:
    folder = shared_dir("datasets", "stromovka", "winter")
    photo = cv2.imread(str(sorted(folder.glob("*.jpg"))[50]))
    assert photo is not None
    _check_shifts(photo, x0=200, y0=100)


@pytest.mark.parametrize(("x", "yaw"), [(1.0, 0.0), (2.5, 0.1)])
def test_known_shift_synthetic(x: float, yaw: float) -> None:
    corridor = CorridorWorld(length_m=4.0).build()
    photo = render(corridor, x, 0.0, yaw, width=1024, height=384, hfov_deg=90.0)
    _check_shifts(photo, x0=192, y0=72)


def test_offsets_scale_to_input_pixels() -> None:
    """Offsets are reported in input pixels whatever the input resolution."""
    corridor = CorridorWorld(length_m=4.0).build()
    photo = render(corridor, 1.5, 0.0, 0.0, width=2048, height=768, hfov_deg=90.0)
    x0, y0, w, h = 384, 144, 1280, 480  # the 640x240 protocol at twice the resolution
    route = teach([photo[y0 : y0 + h, x0 : x0 + w]])
    result = Repeater(route).step(photo[y0 : y0 + h, x0 - 60 : x0 - 60 + w])
    assert result.heading_px == pytest.approx(60.0, abs=2 * TOL_PX)


@pytest.fixture(scope="module")
def extractor() -> GistExtractor:
    return GistExtractor(ImageConfig(), GistConfig(), 200)


@pytest.fixture(scope="module")
def textured_maps(extractor: GistExtractor) -> GistMaps:
    corridor = CorridorWorld(length_m=4.0).build()
    frame = render(corridor, 1.2, 0.0, 0.0, width=640, height=480)
    return extractor.maps(working_image(frame, ImageConfig())[0])


def test_flat_curve_on_blank_maps(extractor: GistExtractor) -> None:
    maps = extractor.maps(np.zeros((200, 600), np.float32))
    assert maps.blank
    window = path_windows(600, 300, (0,), None)[0]
    key = np.full(480, 1 / np.sqrt(480), dtype=np.float32)
    result = search_heading(maps, key, window)
    assert result.weight == 0.0 and result.offset == 0.0 and not result.at_edge
    np.testing.assert_array_equal(result.offsets, np.arange(-150, 151))


def test_flat_curve_on_uniform_texture() -> None:
    """Maps whose every window is the same (responses constant along x): weight 0, offset 0."""
    f, r, w = 20, 4, 600
    levels = np.arange(1, f * r + 1, dtype=np.float32).reshape(f, r, 1)
    integral = levels * np.arange(w + 1, dtype=np.float32)[None, None, :]
    maps = GistMaps(integral, (6, 4), blank=False)
    window = path_windows(600, 300, (-75,), 40)[0]
    key = maps.descriptor(100, 300)
    result = search_heading(maps, key, window)
    assert result.similarity.max() == pytest.approx(1.0, abs=1e-6)
    assert np.ptp(result.similarity) == 0.0
    assert result.weight == 0.0 and result.offset == 0.0 and not result.at_edge


def test_at_edge(textured_maps: GistMaps) -> None:
    window = path_windows(600, 300, (0,), None)[0]
    assert window.left == 150
    last = search_heading(textured_maps, textured_maps.descriptor(300, 300), window)
    assert last.at_edge and last.offset == 150.0 and last.weight > 0
    first = search_heading(textured_maps, textured_maps.descriptor(0, 300), window)
    assert first.at_edge and first.offset == -150.0
    inside = search_heading(textured_maps, textured_maps.descriptor(170, 300), window)
    assert not inside.at_edge and inside.offset == pytest.approx(20.0, abs=0.5)
    assert inside.peak == pytest.approx(1.0, abs=1e-5)


def test_at_edge_with_max_shift(textured_maps: GistMaps) -> None:
    window = path_windows(600, 300, (0,), 20)[0]
    np.testing.assert_array_equal(window.offsets, np.arange(-20, 21))
    right = search_heading(textured_maps, textured_maps.descriptor(170, 300), window)
    assert right.at_edge and right.offset == 20.0
    left = search_heading(textured_maps, textured_maps.descriptor(130, 300), window)
    assert left.at_edge and left.offset == -20.0
    within = search_heading(textured_maps, textured_maps.descriptor(160, 300), window)
    assert not within.at_edge and within.offset == pytest.approx(10.0, abs=0.5)


def test_path_windows() -> None:
    windows = path_windows(600, 300, (-75, 0, 75), None)
    assert [w.left for w in windows] == [75, 150, 225]
    for w in windows:
        assert w.width == 300
        assert w.search_lefts[0] == 0 and w.search_lefts[-1] == 300
        assert w.offsets[w.left] == 0
    clipped = path_windows(600, 300, (-75, 75), 100)
    assert clipped[0].search_lefts[0] == 0 and clipped[0].search_lefts[-1] == 175
    assert clipped[1].search_lefts[0] == 125 and clipped[1].search_lefts[-1] == 300


# --- combined curves and the range of the side windows -------------------------------------


def _search(offsets: np.ndarray, similarity: np.ndarray) -> HeadingSearch:
    return HeadingSearch(
        offsets.astype(np.int64), similarity.astype(np.float32), 0.0, 0.0, 0.0, False
    )


def test_combined_rule_on_a_hand_made_case() -> None:
    """Two paths whose own peaks are wrong in opposite directions agree on +10 as a curve.

    Path A peaks at -40 (0.9) and has 0.8 at +10; path B peaks at +60 (0.9) and has 0.8 at
    +10. Averaging the peaks gives +10 only by luck of symmetry; weighting them by (max - min)
    does not help either; the combined curve is 0.8 at +10 and at most (0.9 + 0.1) / 2 = 0.5
    elsewhere.
    """
    x = np.arange(-50, 71)
    a = np.full(x.size, 0.1)
    b = np.full(x.size, 0.1)
    a[x == -40], a[x == 10] = 0.9, 0.8
    b[x == 60], b[x == 10] = 0.9, 0.8
    combined = combine_searches([_search(x, a), _search(x, b)])
    np.testing.assert_array_equal(combined.offsets, x)
    assert combined.offset == pytest.approx(10.0, abs=0.5)
    assert combined.peak == pytest.approx(0.8)
    assert combined.similarity[x == -40][0] == pytest.approx(0.5)
    assert not combined.at_edge
    assert combined.weight == pytest.approx(0.8 - 0.1)


def test_combined_rule_weights_offsets_that_fewer_paths_reach() -> None:
    """Score = sum / sqrt(n * P): an offset reached by one path of two scores s / sqrt(2)."""
    left = _search(np.arange(-10, 11), np.full(21, 0.5))  # reaches -10..10
    right = _search(np.arange(0, 31), np.full(31, 0.5))  # reaches 0..30
    right.similarity[30] = 0.9  # only this path reaches +30: 0.9 / sqrt(2) = 0.636
    right.similarity[5] = 0.8  # both reach +5: (0.5 + 0.8) / 2 = 0.65
    combined = combine_searches([left, right])
    np.testing.assert_array_equal(combined.offsets, np.arange(-10, 31))
    s = dict(zip(combined.offsets.tolist(), combined.similarity.tolist(), strict=True))
    assert s[-10] == pytest.approx(0.5 / np.sqrt(2))
    assert s[0] == pytest.approx(0.5)
    assert s[5] == pytest.approx(0.65)
    assert s[30] == pytest.approx(0.9 / np.sqrt(2))
    assert combined.offset == pytest.approx(5.0, abs=0.5)
    # Raise the lone path's peak enough and it wins, at the edge of the union.
    right.similarity[30] = 0.95
    again = combine_searches([left, right])
    assert again.offset == 30.0 and again.at_edge


def test_combined_rule_with_a_gap_and_flat_curves() -> None:
    """Disjoint ranges (far-apart windows of limited reach): no sub-pixel step across the gap;
    flat curves (a blank frame): offset 0, weight 0."""
    lo = _search(np.arange(-20, -9), np.linspace(0.1, 0.6, 11))  # rising to -10
    hi = _search(np.arange(10, 21), np.linspace(0.55, 0.1, 11))  # falling from +10
    combined = combine_searches([lo, hi])
    assert -10 in combined.offsets and 0 not in combined.offsets
    assert combined.offset == -10.0  # the neighbours of -10 are -11 and +10: no parabola
    flat = combine_searches([_search(np.arange(-5, 6), np.zeros(11))] * 3)
    assert flat.offset == 0.0 and flat.weight == 0.0


@pytest.mark.parametrize("shift", [-180, 180])
def test_shift_beyond_the_centre_window_synthetic(shift: int) -> None:
    """A rotation of 180 input px (169 working px) is beyond the centre window's +-150 search
    and the thesis's fused estimate; the combined curve of the side windows recovers it."""
    corridor = CorridorWorld(length_m=4.0).build()
    photo = render(corridor, 1.0, 0.0, 0.0, width=1024, height=384, hfov_deg=90.0)
    _check_big_shift(photo, shift)


@pytest.mark.parametrize(("index", "shift"), [(0, -180), (0, 180), (100, 180)])
def test_shift_beyond_the_centre_window_stromovka(
    index: int, shift: int, shared_dir: Callable[..., Path]
) -> None:
    folder = shared_dir("datasets", "stromovka", "autumn")
    photo = cv2.imread(str(sorted(folder.glob("*.jpg"))[index]))
    assert photo is not None
    _check_big_shift(photo, shift)


def _check_big_shift(photo: np.ndarray, shift: int) -> None:
    x0, y0 = 192, 72
    route = teach([photo[y0 : y0 + CROP_H, x0 : x0 + CROP_W]])
    current = photo[y0 : y0 + CROP_H, x0 - shift : x0 - shift + CROP_W]
    result = Repeater(route).step(current)
    assert result.heading_px == pytest.approx(shift, abs=TOL_PX)
    # The centre window alone cannot reach it (offsets in working px, 600 per 640 input px).
    assert np.abs(result.paths[1].search.offsets).max() < abs(shift) * 600 / CROP_W
    thesis = RepeatConfig(heading_similarity="cosine", fusion="weighted_mean")
    old = Repeater(route, repeat=thesis).step(current)
    assert abs(old.heading_px - shift) > 20.0


def test_blend_searches_moves_and_mixes_two_curves() -> None:
    """Each curve is moved by its own shift, then mixed: peaks 10 px and 20 px to the right,
    moved back by 10 and 20, agree at 0 whatever the mix; unmoved, the mix picks between."""
    from gisthoming.heading import _best, blend_searches

    offsets = np.arange(-50, 51, dtype=np.int64)

    def peaked(at: float) -> HeadingSearch:
        return _best(np.exp(-0.5 * ((offsets - at) / 4.0) ** 2).astype(np.float32), offsets)

    a, b = peaked(10), peaked(20)
    for u in (0.0, 0.3, 1.0):
        assert blend_searches(a, b, -10, -20, u).offset == pytest.approx(0.0, abs=0.05)
    assert blend_searches(a, b, 0, 0, 0.0).offset == pytest.approx(10.0, abs=0.05)
    assert blend_searches(a, b, 0, 0, 1.0).offset == pytest.approx(20.0, abs=0.05)
    moved = blend_searches(a, b, 5, 5, 0.0)
    assert moved.offset == pytest.approx(15.0, abs=0.05) and moved.offsets[0] == -45


def test_blend_searches_mixes_on_the_offsets_both_reach() -> None:
    """Unbroken ranges of offsets (sliced) and broken ones (intersected) mix alike: on the
    offsets both moved curves reach, and nowhere else."""
    from gisthoming.heading import _best, blend_searches

    rng = np.random.default_rng(3)
    full = np.arange(-30, 31, dtype=np.int64)
    broken = np.concatenate([full[:20], full[25:]])
    sa = rng.random(full.size).astype(np.float32)
    sb = rng.random(full.size).astype(np.float32)
    for ob in (full, broken):
        a, b = _best(sa, full), _best(sb[np.isin(full, ob)], ob)
        got = blend_searches(a, b, 3, -4, 0.25)
        common = np.intersect1d(full + 3, ob - 4)
        np.testing.assert_array_equal(got.offsets, common)
        want = 0.75 * sa[np.searchsorted(full + 3, common)] + 0.25 * b.similarity[
            np.searchsorted(ob - 4, common)]
        np.testing.assert_allclose(got.similarity, want, rtol=1e-6)
    apart = blend_searches(_best(sa, full), _best(sb, full), 100, -100, 0.5)
    np.testing.assert_array_equal(apart.offsets, full + 100)  # nothing in common: a alone
