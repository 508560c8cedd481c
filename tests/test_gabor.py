"""The Gabor bank: shape, range, peak frequency and orientation, one-sidedness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gisthoming.gabor import frequency_grid, gabor_bank, gabor_parameters

BANKS = [(8, 8, 4), (8, 8, 8, 8), (4, 2)]


@pytest.mark.parametrize("orientations", BANKS)
@pytest.mark.parametrize("shape", [(64, 96), (101, 57), (128, 128)])
def test_shape_dtype_range(orientations: tuple[int, ...], shape: tuple[int, int]) -> None:
    bank = gabor_bank(orientations, shape)
    assert bank.shape == (sum(orientations), *shape)
    assert bank.dtype == np.float32
    assert np.isfinite(bank).all()
    # A Gaussian: in (0, 1] mathematically; far tails may underflow to 0 in float32.
    assert bank.min() >= 0.0 and bank.max() <= 1.0
    assert (bank.reshape(len(bank), -1).max(axis=1) > 0.5).all()
    assert (bank > 0).mean() > 0.3
    # At DC (f = 0) the radial term is exp(-3.5) at most (LMgist passes ~3% of the mean).
    assert bank[:, 0, 0].max() <= math.exp(-3.5) * (1 + 1e-5)


def test_parameters_follow_lmgist() -> None:
    params = gabor_parameters((8, 8, 4))
    assert params.shape == (20, 4)
    np.testing.assert_allclose(params[:, 0], 0.35)
    np.testing.assert_allclose(params[:8, 1], 0.3)
    np.testing.assert_allclose(params[8:16, 1], 0.3 / 1.85)
    np.testing.assert_allclose(params[16:, 1], 0.3 / 1.85**2)
    np.testing.assert_allclose(params[:8, 2], 16 * 64 / 1024)
    np.testing.assert_allclose(params[16:, 2], 16 * 16 / 1024)
    np.testing.assert_allclose(params[16:, 3], np.pi / 4 * np.arange(4))


@pytest.mark.parametrize("orientations", [(8, 8, 4), (8, 8, 8, 8)])
def test_peak_at_centre_frequency_and_orientation(orientations: tuple[int, ...]) -> None:
    n = 256
    bank = gabor_bank(orientations, (n, n))
    fr, angle = frequency_grid((n, n))
    k = 0
    for i, n_orient in enumerate(orientations):
        f0 = 0.3 / 1.85**i
        for j in range(n_orient):
            r, c = np.unravel_index(int(np.argmax(bank[k])), bank[k].shape)
            assert abs(fr[r, c] - f0) <= 2.0 / n, f"filter {k}: peak at {fr[r, c]}, want {f0}"
            # LMgist's filter j responds at angle(fx + i fy) = -pi j / n (mod 2 pi).
            want = -math.pi * j / n_orient
            diff = (angle[r, c] - want + math.pi) % (2 * math.pi) - math.pi
            tol = max(math.atan2(1.5, f0 * n), 0.02)
            assert abs(diff) <= tol, f"filter {k}: peak angle {angle[r, c]}, want {want}"
            assert bank[k, r, c] > 0.9
            k += 1
    assert k == len(bank)


@pytest.mark.parametrize("orientations", [(8, 8, 4), (8, 8, 8, 8)])
def test_one_sided(orientations: tuple[int, ...]) -> None:
    n = 128
    bank = gabor_bank(orientations, (n, n))
    for k, g in enumerate(bank):
        r, c = np.unravel_index(int(np.argmax(g)), g.shape)
        mirror = g[(-r) % n, (-c) % n]
        assert g[r, c] > 0.9
        assert mirror < 1e-6, f"filter {k}: G(-f) = {mirror}"
    # Over the whole plane: wherever G(f) is large, G(-f) is tiny.
    flipped = np.roll(bank[:, ::-1, ::-1], (1, 1), axis=(1, 2))  # G(-f) in FFT layout
    big = bank > 0.5
    assert flipped[big].max() < 1e-4


def test_frequency_grid_layout() -> None:
    fr, angle = frequency_grid((4, 6))
    assert fr[0, 0] == 0.0
    np.testing.assert_allclose(fr[0, 1], 1 / 6)
    np.testing.assert_allclose(fr[1, 0], 1 / 4)
    np.testing.assert_allclose(angle[0, 1], 0.0)
    np.testing.assert_allclose(angle[1, 0], np.pi / 2)  # row frequency is the y axis
