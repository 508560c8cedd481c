"""The Gabor filter bank of LMgist (``createGabor``), as frequency-domain transfer functions.

For scale ``i`` (0 = highest frequency) and orientation ``j`` of ``n_i``, LMgist's transfer
function is real and one-sided::

    G(f, t) = exp(-10 * 0.35 * (f / f_i - 1)**2 - 2 * b_i * pi * wrap(t + pi * j / n_i)**2)

with ``f`` the radial frequency in cycles per pixel, ``t`` its angle, ``f_i = 0.3 / 1.85**i``
and ``b_i = 16 * n_i**2 / 32**2``.

Departure from LMgist: LMgist measures both frequency axes in units of the image *width*
(``fr / n(2)``), which distorts the filters of non-square images. Here each axis is measured in
cycles per pixel of its own length; for square images (the exact-LMgist mode) the two agree.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def gabor_parameters(orientations: tuple[int, ...]) -> NDArray[np.float64]:
    """LMgist's per-filter parameters.

    Parameters
    ----------
    orientations : tuple of int
        Orientations per scale, highest frequency first.

    Returns
    -------
    ndarray, shape (n_filters, 4)
        Columns: radial width factor (0.35), centre frequency in cycles/px, angular
        width factor, orientation in radians.
    """
    rows = []
    for i, n in enumerate(orientations):
        for j in range(n):
            rows.append((0.35, 0.3 / 1.85**i, 16.0 * n**2 / 32.0**2, np.pi / n * j))
    return np.asarray(rows, dtype=np.float64)


def frequency_grid(shape: tuple[int, int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Radial frequency (cycles/px) and angle of every DFT coefficient.

    Parameters
    ----------
    shape : (rows, cols)

    Returns
    -------
    fr, angle : ndarray, shape (rows, cols)
        In unshifted FFT layout (DC at ``[0, 0]``); angle as ``atan2(fy, fx)`` with ``fy``
        the row frequency, as LMgist's ``angle(fx + i*fy)``.
    """
    rows, cols = shape
    fy = np.fft.fftfreq(rows)[:, None]
    fx = np.fft.fftfreq(cols)[None, :]
    # fftfreq puts the Nyquist bin at -0.5; LMgist's grid (-n/2 : n/2-1) does the same.
    fr = np.sqrt(fx**2 + fy**2)
    angle = np.arctan2(np.broadcast_to(fy, shape), np.broadcast_to(fx, shape))
    return fr, angle


def gabor_bank(orientations: tuple[int, ...], shape: tuple[int, int]) -> NDArray[np.float32]:
    """Transfer functions of the whole bank.

    Parameters
    ----------
    orientations : tuple of int
        Orientations per scale, highest frequency first (LMgist's order).
    shape : (rows, cols)
        Size of the (padded) image the filters apply to.

    Returns
    -------
    ndarray of float32, shape (n_filters, rows, cols)
        Real transfer functions in unshifted FFT layout, in LMgist's filter order.
    """
    fr, angle = frequency_grid(shape)
    params = gabor_parameters(orientations)
    bank = np.empty((len(params), *shape), dtype=np.float32)
    for n, (a, f0, b, theta) in enumerate(params):
        tr = angle + theta
        tr = tr + 2 * np.pi * (tr < -np.pi) - 2 * np.pi * (tr > np.pi)
        bank[n] = np.exp(-10.0 * a * (fr / f0 - 1.0) ** 2 - 2.0 * b * np.pi * tr**2)
    return bank
