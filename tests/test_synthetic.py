from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from gisthoming import synthetic
from gisthoming.synthetic import CorridorWorld, render, repeat_run, teach_run

SMALL = {"width": 80, "height": 60}


@pytest.fixture(scope="module")
def corridor() -> synthetic.Corridor:
    return CorridorWorld().build()


def _mad(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> float:
    return float(np.mean(np.abs(a.astype(np.float64) - b.astype(np.float64))))


def _shift_sad(a: NDArray[np.uint8], b: NDArray[np.uint8], max_shift: int = 40) -> int:
    """Shift s (px) minimising SAD between a[:, u] and b[:, u + s]; s > 0 = moved right."""
    ga, gb = a.astype(np.float64).mean(axis=2), b.astype(np.float64).mean(axis=2)
    width = ga.shape[1]
    lo, hi = max_shift, width - max_shift
    costs = [
        np.mean(np.abs(ga[:, lo:hi] - gb[:, lo + s : hi + s]))
        for s in range(-max_shift, max_shift + 1)
    ]
    return int(np.argmin(costs)) - max_shift


def test_same_seed_gives_identical_frames_and_textures() -> None:
    world = CorridorWorld(seed=5)
    fresh = synthetic._build.__wrapped__(world)  # bypass the cache: really regenerate
    cached = world.build()
    assert fresh is not cached
    for name, tex in cached.textures.items():
        np.testing.assert_array_equal(tex, fresh.textures[name])
    np.testing.assert_array_equal(render(cached, 4.0, 0.1, 0.2), render(fresh, 4.0, 0.1, 0.2))


def test_different_seed_gives_different_frames(corridor: synthetic.Corridor) -> None:
    other = CorridorWorld(seed=1).build()
    assert _mad(render(corridor, 4.0, 0.0, 0.0), render(other, 4.0, 0.0, 0.0)) > 10.0


@pytest.mark.parametrize(
    ("x", "y", "yaw"),
    [
        (0.5, 0.0, 0.0),
        (6.0, 0.9, 0.0),
        (11.5, -0.9, 1.2),
        (6.0, 0.0, math.pi / 2),
        (3.0, 0.2, math.pi),
    ],
)
def test_frames_have_shape_dtype_and_content(
    corridor: synthetic.Corridor, x: float, y: float, yaw: float
) -> None:
    img = render(corridor, x, y, yaw, width=160, height=100, hfov_deg=90.0)
    assert img.shape == (100, 160, 3)
    assert img.dtype == np.uint8
    assert img.std() > 10.0
    # a failed ray (NaN map / atlas gap) would sample black: no pure-black pixels in this world
    assert np.mean(np.all(img == 0, axis=2)) < 0.001


@pytest.mark.parametrize("yaw_deg", [3.0, -3.0])
def test_positive_yaw_moves_content_right(corridor: synthetic.Corridor, yaw_deg: float) -> None:
    width, hfov = 320, 60.0
    straight = render(corridor, 4.0, 0.0, 0.0, width=width, hfov_deg=hfov)
    turned = render(corridor, 4.0, 0.0, math.radians(yaw_deg), width=width, hfov_deg=hfov)
    expected = width / hfov * yaw_deg  # positive yaw (left) -> content moves right (+x)
    shift = _shift_sad(straight, turned)
    assert np.sign(shift) == np.sign(yaw_deg)
    assert abs(shift - expected) <= 0.3 * abs(expected)
    grey = [im.astype(np.float64).mean(axis=2) for im in (straight, turned)]
    (dx, dy), _ = cv2.phaseCorrelate(grey[0], grey[1])  # dx > 0: second image moved right
    assert abs(dx - expected) <= 0.3 * abs(expected)
    assert abs(dy) < 1.0


def test_moving_forward_changes_the_view(corridor: synthetic.Corridor) -> None:
    here = render(corridor, 4.0, 0.0, 0.0)
    near = render(corridor, 4.05, 0.0, 0.0)
    far = render(corridor, 5.0, 0.0, 0.0)
    assert _mad(here, far) > 2.0 * _mad(here, near)
    assert _mad(here, near) > 0.0


def test_teach_run_lengths_and_poses(corridor: synthetic.Corridor) -> None:
    run = teach_run(corridor, step_m=0.5, start_m=0.5, end_m=12.0, **SMALL)
    assert len(run) == len(run.frames) == run.x.shape[0] == 24  # 0.5, 1.0, ..., 12.0
    np.testing.assert_allclose(np.diff(run.x), 0.5)
    assert run.x[0] == pytest.approx(0.5)
    assert run.x[-1] == pytest.approx(12.0)
    assert not run.y.any()
    assert not run.yaw.any()
    assert run.frames[0].shape == (60, 80, 3)
    default = teach_run(corridor, step_m=1.0, **SMALL)
    assert default.x[-1] == pytest.approx(11.5)  # end_m defaults to length_m


def test_repeat_run_follows_teach_with_offset_and_weave(corridor: synthetic.Corridor) -> None:
    teach = teach_run(corridor, step_m=0.25, **SMALL)
    rep = repeat_run(corridor, step_m=0.25, lateral_m=0.2, yaw_amplitude_deg=8.0, **SMALL)
    assert len(rep) == len(teach)
    np.testing.assert_allclose(rep.x, teach.x)
    np.testing.assert_allclose(rep.y, 0.2)
    assert rep.yaw.max() == pytest.approx(math.radians(8.0), rel=0.02)
    assert rep.yaw.min() == pytest.approx(-math.radians(8.0), rel=0.02)
    assert rep.yaw[0] == pytest.approx(0.0)
    assert np.mean([f.mean() for f in rep.frames]) < np.mean([f.mean() for f in teach.frames])
    again = repeat_run(corridor, step_m=0.25, lateral_m=0.2, **SMALL)
    np.testing.assert_array_equal(rep.frames[3], again.frames[3])  # seeded noise


def test_brightness_scales_mean_intensity(corridor: synthetic.Corridor) -> None:
    full = render(corridor, 5.0, 0.0, 0.1).astype(np.float64).mean()
    half = render(corridor, 5.0, 0.0, 0.1, brightness=0.5).astype(np.float64).mean()
    assert half / full == pytest.approx(0.5, abs=0.02)


def test_noise_is_added_and_reproducible_with_rng(corridor: synthetic.Corridor) -> None:
    clean = render(corridor, 5.0, 0.0, 0.0)
    a = render(corridor, 5.0, 0.0, 0.0, noise_std=5.0, rng=np.random.default_rng(3))
    b = render(corridor, 5.0, 0.0, 0.0, noise_std=5.0, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    residual = a.astype(np.float64) - clean.astype(np.float64)
    assert 3.5 < residual.std() < 6.0


def test_rejects_camera_outside_corridor(corridor: synthetic.Corridor) -> None:
    with pytest.raises(ValueError, match="outside"):
        render(corridor, 4.0, 1.5, 0.0)
    with pytest.raises(ValueError, match="hfov"):
        render(corridor, 4.0, 0.0, 0.0, hfov_deg=180.0)
    with pytest.raises(ValueError, match="step_m"):
        teach_run(corridor, step_m=0.0)
