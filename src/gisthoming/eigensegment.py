"""Eigensegments: PCA of a segment's descriptors, and reconstruction similarity (thesis 3.2.2).

An eigensegment is the mean ``mu`` of a segment's descriptors and the top-k principal
directions ``U`` (rows). A descriptor ``v`` is projected, reconstructed and compared
(thesis eq. 3.3-3.4)::

    v_U  = U (v - mu)                       # eq. 3.3
    v'   = U^T v_U + mu                     # eq. 3.4
    sim  = cos(v, v')

and the segment whose eigensegment reconstructs ``v`` best (highest ``sim``) localizes the
robot. A segment of n frames has at most n - 1 principal directions: when n - 1 < k the missing
rows of ``U`` are zero (eigenvalue 0), so a one-frame segment reduces to comparing with its mean
(its keyframe).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float32]

_EPS = 1e-12


@dataclass(frozen=True)
class Eigensegment:
    """Mean, principal directions and variances of one segment's descriptors.

    Attributes
    ----------
    mean : ndarray, shape (D,)
    components : ndarray, shape (k, D)
        Orthonormal rows, sorted by decreasing variance; zero rows where unavailable.
    eigenvalues : ndarray, shape (k,)
        Variance along each row of ``components`` (0 for zero rows).
    """

    mean: FloatArray
    components: FloatArray
    eigenvalues: FloatArray


def fit_eigensegment(descriptors: NDArray[np.floating], k: int) -> Eigensegment:
    """PCA of a segment's descriptors.

    Parameters
    ----------
    descriptors : array-like, shape (n, D)
        The descriptors of the segment's frames, n >= 1.
    k : int
        Number of principal directions to keep.

    Returns
    -------
    Eigensegment
        With exactly k rows; rows beyond ``min(k, n - 1, rank)`` are zero.
    """
    x = np.asarray(descriptors, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"descriptors must have shape (n >= 1, D), got {x.shape}")
    n, d = x.shape
    mean = x.mean(axis=0)
    comps = np.zeros((k, d), dtype=np.float64)
    evals = np.zeros(k, dtype=np.float64)
    if n >= 2 and k > 0:
        _, s, vt = np.linalg.svd(x - mean, full_matrices=False)
        var = s**2 / (n - 1)
        keep = min(k, int(np.sum(var > 1e-12 * max(1.0, float(var[0])))))
        comps[:keep] = vt[:keep]
        evals[:keep] = var[:keep]
        # Deterministic sign: the largest-magnitude entry of each direction is positive.
        for i in range(keep):
            if comps[i, np.argmax(np.abs(comps[i]))] < 0:
                comps[i] = -comps[i]
    return Eigensegment(
        mean=mean.astype(np.float32),
        components=comps.astype(np.float32),
        eigenvalues=evals.astype(np.float32),
    )


def project(descriptors: NDArray[np.floating], segment: Eigensegment) -> FloatArray:
    """Coefficients of descriptors along a segment's principal directions (eq. 3.3).

    Parameters
    ----------
    descriptors : array-like, shape (n, D)
    segment : Eigensegment

    Returns
    -------
    ndarray of float32, shape (n, k)
        ``U (v - mu)`` for each descriptor ``v``.
    """
    x = np.asarray(descriptors, dtype=np.float64) - segment.mean.astype(np.float64)
    return np.asarray(x @ segment.components.astype(np.float64).T, dtype=np.float32)


def frame_reconstructions(
    means: NDArray[np.floating], components: NDArray[np.floating],
    coefficients: NDArray[np.floating],
) -> FloatArray:
    """The taught frames as their segments' eigensegments reconstruct them, L2-normalised.

    A taught frame j of segment s is kept as its coefficients ``c_j`` along the segment's
    principal directions (:func:`project`); its reconstruction is ``mu_s + U_s^T c_j`` (thesis
    eq. 3.4 with the frame's own coefficients), so that the eigensegment tells where *within*
    its segment a view lies, not only whether the segment explains it.

    Parameters
    ----------
    means : ndarray, shape (n, D)
        The mean of each frame's segment.
    components : ndarray, shape (n, k, D)
        The principal directions of each frame's segment.
    coefficients : ndarray, shape (n, k)

    Returns
    -------
    ndarray of float32, shape (n, D)
        Zero rows where the reconstruction is zero.
    """
    r = np.asarray(means, np.float64) + np.einsum(
        "nk,nkd->nd", np.asarray(coefficients, np.float64), np.asarray(components, np.float64))
    norm = np.linalg.norm(r, axis=1, keepdims=True)
    return np.where(norm > _EPS, r / np.maximum(norm, _EPS), 0.0).astype(np.float32)


def reconstruction_similarity(
    v: FloatArray, means: FloatArray, components: FloatArray
) -> NDArray[np.float64]:
    """Cosine similarity of ``v`` to its reconstruction by each of several eigensegments.

    Parameters
    ----------
    v : ndarray, shape (D,) or (S, D)
        One descriptor for all segments, or one per segment.
    means : ndarray, shape (S, D)
    components : ndarray, shape (S, k, D)

    Returns
    -------
    ndarray, shape (S,)
        ``cos(v, U_s^T U_s (v - mu_s) + mu_s)`` for each s (thesis eq. 3.3-3.4); 0 where ``v``
        or the reconstruction is zero.
    """
    v64 = np.broadcast_to(np.asarray(v, dtype=np.float64), means.shape)
    centred = v64 - means  # (S, D)
    coeffs = np.einsum("skd,sd->sk", components, centred)  # eq. 3.3
    recon = np.einsum("sk,skd->sd", coeffs, components) + means  # eq. 3.4
    num = np.einsum("sd,sd->s", recon, v64)
    den = np.linalg.norm(recon, axis=1) * np.linalg.norm(v64, axis=1)
    return np.where(den > _EPS, num / np.maximum(den, _EPS), 0.0)
