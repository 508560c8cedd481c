"""Eigensegments: PCA of a segment's descriptors and reconstruction similarity (eq. 3.3-3.4)."""

from __future__ import annotations

import numpy as np
import pytest

from gisthoming.eigensegment import Eigensegment, fit_eigensegment, reconstruction_similarity

D = 480


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def _plane(seed: int = 0, n: int = 30, noise: float = 1e-5):
    """Descriptors mean + a u1 + b u2 (+ tiny noise); returns (X, mean, U (3, D), a, b)."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(D, 3)))
    u = q.T  # orthonormal rows u1, u2, u3
    mean = np.abs(rng.normal(size=D)) + 0.5
    mean /= np.linalg.norm(mean)
    a = rng.normal(scale=0.2, size=n)
    b = rng.normal(scale=0.05, size=n)
    # Zero-mean, uncorrelated coefficients: the principal axes are exactly u1 and u2.
    a -= a.mean()
    b -= b.mean()
    b -= (b @ a) / (a @ a) * a
    x = mean + a[:, None] * u[0] + b[:, None] * u[1] + noise * rng.normal(size=(n, D))
    return x, mean, u, a, b


def _sim(v: np.ndarray, seg: Eigensegment) -> float:
    return float(reconstruction_similarity(v, seg.mean[None], seg.components[None])[0])


def test_plane_is_reconstructed() -> None:
    x, mean, u, _, _ = _plane()
    seg = fit_eigensegment(x, 2)
    assert seg.mean.shape == (D,) and seg.components.shape == (2, D)
    assert seg.eigenvalues.shape == (2,)
    assert seg.components.dtype == np.float32
    rng = np.random.default_rng(1)
    for _ in range(5):
        v = mean + rng.normal(scale=0.3) * u[0] + rng.normal(scale=0.3) * u[1]
        assert _sim(v, seg) > 0.9999
        # The reconstruction itself lies in the plane: eq. 3.3-3.4 by hand.
        coeffs = seg.components @ (v - seg.mean)
        recon = seg.components.T @ coeffs + seg.mean
        assert _cos(recon, v) == pytest.approx(_sim(v, seg), abs=1e-9)
    off = mean + 0.5 * u[2]
    assert _sim(off, seg) < 0.95
    # Fitting with k = 1 misses the second direction.
    seg1 = fit_eigensegment(x, 1)
    assert _sim(mean + 0.5 * u[1], seg1) < 0.95
    assert _sim(mean + 0.5 * u[1], seg) > 0.9999


def test_components_orthonormal_and_span_plane() -> None:
    x, _, u, _, _ = _plane(seed=2)
    seg = fit_eigensegment(x, 2)
    c = seg.components.astype(np.float64)
    np.testing.assert_allclose(c @ c.T, np.eye(2), atol=1e-5)
    # Each component lies in span(u1, u2), the first along u1 (the larger variance).
    proj = c @ u[:2].T
    np.testing.assert_allclose(np.linalg.norm(proj, axis=1), 1.0, atol=1e-3)
    assert abs(float(c[0] @ u[0])) > 0.999
    assert abs(float(c[1] @ u[1])) > 0.999


def test_eigenvalues_sorted_and_equal_variances() -> None:
    x, _, _, a, b = _plane(seed=3, n=200)
    seg = fit_eigensegment(x, 3)
    ev = seg.eigenvalues.astype(np.float64)
    assert ev[0] >= ev[1] >= ev[2] >= 0
    # The variance of the projections on each component (unbiased, like the eigenvalues).
    centred = x - x.mean(axis=0)
    proj = centred @ seg.components[:2].T.astype(np.float64)
    np.testing.assert_allclose(ev[:2], proj.var(axis=0, ddof=1), rtol=1e-3)
    # ... and the variances of the generating (uncorrelated) coefficients.
    np.testing.assert_allclose(ev[:2], [a.var(ddof=1), b.var(ddof=1)], rtol=1e-3)
    assert ev[2] < 1e-6  # only noise left
    # The eigenvalues are those of the sample covariance matrix.
    cov_ev = np.sort(np.linalg.eigvalsh(np.cov(x.T)))[::-1][:2]
    np.testing.assert_allclose(ev[:2], cov_ev, rtol=1e-4)


def test_mean_is_sample_mean() -> None:
    x, _, _, _, _ = _plane(seed=4)
    np.testing.assert_allclose(fit_eigensegment(x, 2).mean, x.mean(axis=0), atol=1e-6)


def test_one_frame() -> None:
    rng = np.random.default_rng(5)
    v0 = np.abs(rng.normal(size=D)).astype(np.float32)
    seg = fit_eigensegment(v0[None], 2)
    np.testing.assert_array_equal(seg.components, 0.0)
    np.testing.assert_array_equal(seg.eigenvalues, 0.0)
    np.testing.assert_allclose(seg.mean, v0)
    v = np.abs(rng.normal(size=D)).astype(np.float32)
    coeffs = seg.components @ (v - seg.mean)
    np.testing.assert_allclose(seg.components.T @ coeffs + seg.mean, seg.mean)
    assert _sim(v, seg) == pytest.approx(_cos(v, v0), abs=1e-6)


def test_two_frames_k2() -> None:
    rng = np.random.default_rng(6)
    x = np.abs(rng.normal(size=(2, D)))
    seg = fit_eigensegment(x, 2)
    assert seg.components.shape == (2, D)
    assert float(np.linalg.norm(seg.components[0])) == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_array_equal(seg.components[1], 0.0)
    assert seg.eigenvalues[1] == 0.0
    diff = x[1] - x[0]
    assert abs(_cos(seg.components[0].astype(np.float64), diff)) == pytest.approx(1.0, abs=1e-5)
    assert seg.eigenvalues[0] == pytest.approx(float(diff @ diff) / 2, rel=1e-5)
    # Both frames, and every point on the line through them, are reconstructed exactly.
    for t in (0.0, 1.0, 0.3, 2.0):
        assert _sim(x[0] + t * diff, seg) > 0.99999


def test_identical_frames_give_no_components() -> None:
    v = np.abs(np.random.default_rng(7).normal(size=D))
    seg = fit_eigensegment(np.stack([v, v, v]), 2)
    np.testing.assert_array_equal(seg.components, 0.0)
    np.testing.assert_array_equal(seg.eigenvalues, 0.0)


def test_deterministic_sign() -> None:
    x, _, _, _, _ = _plane(seed=8)
    seg = fit_eigensegment(x, 2)
    for row in seg.components:
        assert row[np.argmax(np.abs(row))] > 0
    # The same frames in another order (or negated deviations) give the same components.
    rng = np.random.default_rng(9)
    shuffled = fit_eigensegment(x[rng.permutation(len(x))], 2)
    np.testing.assert_allclose(shuffled.components, seg.components, atol=1e-5)
    mirrored = fit_eigensegment(2 * x.mean(axis=0) - x, 2)
    np.testing.assert_allclose(mirrored.components, seg.components, atol=1e-5)
    again = fit_eigensegment(x, 2)
    np.testing.assert_array_equal(again.components, seg.components)


def test_bad_input() -> None:
    with pytest.raises(ValueError):
        fit_eigensegment(np.zeros((0, D)), 2)
    with pytest.raises(ValueError):
        fit_eigensegment(np.zeros(D), 2)


def test_k0_is_mean_only() -> None:
    x, _, _, _, _ = _plane(seed=10)
    seg = fit_eigensegment(x, 0)
    assert seg.components.shape == (0, D) and seg.eigenvalues.shape == (0,)
    v = x[3]
    assert _sim(v, seg) == pytest.approx(_cos(v, seg.mean.astype(np.float64)), abs=1e-6)


def test_batch_matches_loop() -> None:
    rng = np.random.default_rng(11)
    segments = []
    for s in range(7):
        n = int(rng.integers(1, 12))
        segments.append(fit_eigensegment(np.abs(rng.normal(size=(n, D))) + s, 2))
    means = np.stack([s.mean for s in segments])
    comps = np.stack([s.components for s in segments])
    for _ in range(3):
        v = np.abs(rng.normal(size=D)).astype(np.float32) + 2
        batch = reconstruction_similarity(v, means, comps)
        assert batch.shape == (7,)
        loop = [_sim(v, s) for s in segments]
        np.testing.assert_allclose(batch, loop, rtol=1e-12, atol=1e-12)
        by_hand = []
        for s in segments:
            c = s.components.astype(np.float64)
            m = s.mean.astype(np.float64)
            by_hand.append(_cos(c.T @ (c @ (v - m)) + m, v.astype(np.float64)))
        np.testing.assert_allclose(batch, by_hand, atol=1e-6)


def test_zero_vector_gives_zero_similarity() -> None:
    x, _, _, _, _ = _plane(seed=12)
    seg = fit_eigensegment(x, 2)
    sims = reconstruction_similarity(np.zeros(D, np.float32), seg.mean[None], seg.components[None])
    assert sims.shape == (1,) and np.isfinite(sims).all()
    zero_mean = reconstruction_similarity(
        x[0].astype(np.float32), np.zeros((1, D), np.float32), np.zeros((1, 2, D), np.float32)
    )
    assert zero_mean[0] == 0.0


def test_global_localization_and_keyframe_comparison() -> None:
    """Over a whole path, the eigensegment of the segment a descriptor came from wins; the plain
    keyframe comparison scores the segment's keyframe itself highest."""
    from gisthoming.localize import keyframe_similarity, localize
    from gisthoming.route import PathModel

    rng = np.random.default_rng(3)
    d, s, k = 480, 8, 2
    means = np.abs(rng.normal(1.0, 0.2, (s, d)))
    means /= np.linalg.norm(means, axis=1, keepdims=True)
    comps = np.stack([np.linalg.qr(rng.normal(size=(d, k)))[0].T for _ in range(s)])
    path = PathModel(
        offset_px=0,
        keyframes=means.astype(np.float32),
        means=means.astype(np.float32),
        components=comps.astype(np.float32),
        eigenvalues=np.ones((s, k), np.float32),
        frame_counts=np.full(s, 5, np.int64),
        start_frames=np.arange(0, 5 * s, 5, dtype=np.int64),
        contrast=np.ones(s, np.float32),
    )
    v = (means[5] + 0.05 * comps[5, 0] - 0.03 * comps[5, 1]).astype(np.float32)
    glob = localize(v, path, current=0, behind=0, ahead=s)  # every segment
    assert glob.segment == 5 and glob.first == 0 and glob.similarity.shape == (s,)
    assert glob.margin > 0 and glob.best == glob.similarity.max()
    near = localize(v, path, current=4)  # window [3, 8]
    assert near.segment == 5 and near.first == 3
    far = localize(v, path, current=0)  # window [0, 4]: segment 5 is out of reach
    assert far.segment != 5 and far.first == 0
    kf = keyframe_similarity(v, path)
    assert kf.shape == (s,) and int(np.argmax(kf)) == 5
    assert np.all(keyframe_similarity(np.zeros(d, np.float32), path) == 0)


def test_frame_coefficients_reconstruct_their_frames() -> None:
    """A segment of k + 1 frames lies in its eigensegment: each frame's own coefficients give
    it back; with more frames than that, a frame's own reconstruction is its nearest."""
    from gisthoming.eigensegment import frame_reconstructions, project

    rng = np.random.default_rng(3)
    frames = rng.uniform(0.0, 1.0, (3, 40))
    frames /= np.linalg.norm(frames, axis=1, keepdims=True)
    seg = fit_eigensegment(frames, 2)
    c = project(frames, seg)
    assert c.shape == (3, 2)
    r = frame_reconstructions(np.repeat(seg.mean[None], 3, 0),
                              np.repeat(seg.components[None], 3, 0), c)
    np.testing.assert_allclose(r, frames, atol=1e-5)
    many = rng.uniform(0.0, 1.0, (12, 40)) + np.linspace(0, 1, 12)[:, None] * rng.uniform(0, 1, 40)
    seg = fit_eigensegment(many, 2)
    r = frame_reconstructions(np.repeat(seg.mean[None], 12, 0),
                              np.repeat(seg.components[None], 12, 0), project(many, seg))
    unit = many / np.linalg.norm(many, axis=1, keepdims=True)
    nearest = np.argmax(unit @ r.T, axis=1)
    assert (nearest == np.arange(12)).mean() >= 0.75
