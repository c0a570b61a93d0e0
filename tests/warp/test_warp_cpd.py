"""Torch CPD against pycpd, and the low-rank / control-point variants."""

import numpy as np
import pytest
import torch
from pycpd import DeformableRegistration
from scipy.spatial import cKDTree

from warp.cpd import cpd_deform, gaussian_kernel, low_rank_kernel


def _clouds(seed=0, n=150, m=120):
    rng = np.random.default_rng(seed)
    Y = rng.normal(size=(n, 3))
    X = (Y * 1.2 + 0.1 * np.sin(3 * Y) + rng.normal(scale=0.01, size=Y.shape))[:m]
    return Y, X


@pytest.mark.parametrize("alpha,beta", [(2.0, 2.0), (0.5, 1.0)])
def test_full_kernel_matches_pycpd(alpha, beta):
    Y, X = _clouds()
    ref = DeformableRegistration(
        X=X, Y=Y, alpha=alpha, beta=beta, tolerance=1e-8, max_iterations=60
    )
    TY, _ = ref.register()
    ours = cpd_deform(Y, X, alpha=alpha, beta=beta, n_eig=None, tolerance=1e-8, max_iterations=60)
    assert ours.dtype == torch.float64
    assert np.abs(ours.numpy() - TY).max() < 1e-4


def test_low_rank_approaches_full_kernel():
    Y, X = _clouds(1)
    full = cpd_deform(Y, X, n_eig=None, alpha=2.0, beta=2.0).numpy()
    low = cpd_deform(Y, X, n_eig=80, alpha=2.0, beta=2.0).numpy()
    assert np.abs(full - low).max() < 0.02


def test_low_rank_kernel_is_orthonormal_and_near_the_best_rank_k():
    pts = torch.as_tensor(np.random.default_rng(2).normal(size=(900, 3)))
    Q, S = low_rank_kernel(pts, beta=1.5, n_eig=60, n_landmarks=400)
    assert torch.allclose(Q.T @ Q, torch.eye(Q.shape[1], dtype=Q.dtype), atol=1e-8)
    G = gaussian_kernel(pts, pts, 1.5)
    lam, U = torch.linalg.eigh(G)
    best = U[:, -60:] @ torch.diag(lam[-60:]) @ U[:, -60:].T  # exact top-60
    err_best = torch.linalg.matrix_norm(best - G)
    err = torch.linalg.matrix_norm(Q @ torch.diag(S) @ Q.T - G)
    assert err < 1.5 * err_best


def _sphere(rng, n, r=0.05):
    p = rng.normal(size=(n, 3))
    return r * p / np.linalg.norm(p, axis=1, keepdims=True)


def test_control_points_warp_every_source_point_onto_the_target_surface():
    rng = np.random.default_rng(3)
    stretch = np.array([1.3, 1.1, 0.9])
    src, tgt = _sphere(rng, 3000), _sphere(rng, 800) * stretch
    surface = cKDTree(_sphere(rng, 50000) * stretch)
    out = cpd_deform(src, tgt, alpha=0.01, beta=0.05, n_control=500, seed=0).numpy()
    assert out.shape == src.shape and out.dtype == np.float64
    before, after = surface.query(src)[0].mean(), surface.query(out)[0].mean()
    assert after < 0.3 * before
    again = cpd_deform(src, tgt, alpha=0.01, beta=0.05, n_control=500, seed=0).numpy()
    assert np.array_equal(out, again)


def test_bad_inputs():
    with pytest.raises(ValueError):
        cpd_deform(np.zeros((5, 2)), np.zeros((5, 3)))
    with pytest.raises(ValueError):
        cpd_deform(np.full((5, 3), np.nan), np.zeros((5, 3)))
    with pytest.raises(ValueError):
        cpd_deform(np.zeros((0, 3)), np.zeros((5, 3)))
