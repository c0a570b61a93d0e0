"""Gram-Schmidt rotations and rotation helpers."""

import numpy as np
import pytest
import torch

from warp.geometry import (
    align_z_to,
    axis_angle_error,
    gram_schmidt,
    random_rotations,
    rotation_angle,
    spread_rotations,
)


def test_gram_schmidt_gives_proper_rotations():
    m = torch.randn(500, 2, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    R = gram_schmidt(m)
    eye = torch.eye(3, dtype=torch.float64).expand(500, 3, 3)
    assert torch.allclose(R @ R.transpose(1, 2), eye, atol=1e-10)
    assert torch.allclose(torch.linalg.det(R), torch.ones(500, dtype=torch.float64), atol=1e-10)
    # The first row keeps the direction of the first input row.
    cos = (R[:, 0] * m[:, 0]).sum(-1) / m[:, 0].norm(dim=-1)
    assert torch.allclose(cos, torch.ones_like(cos), atol=1e-10)


def test_gram_schmidt_round_trips_a_rotation_and_has_gradients():
    R0 = random_rotations(8, torch.Generator().manual_seed(1))
    assert torch.allclose(gram_schmidt(R0[:, :2, :]), R0, atol=1e-10)
    m = torch.randn(4, 2, 3, requires_grad=True)
    gram_schmidt(m).sum().backward()
    assert m.grad is not None and torch.isfinite(m.grad).all()


def test_gram_schmidt_rejects_wrong_shape():
    with pytest.raises(ValueError):
        gram_schmidt(torch.zeros(3, 3))


def test_spread_rotations_and_align():
    R = spread_rotations(12, 6)
    assert R.shape == (72, 3, 3)
    assert np.allclose(np.linalg.det(R), 1.0)
    ups = R[:, :, 2]
    assert ups[:, 2].max() > 0.9 and ups[:, 2].min() < -0.9  # covers up and down
    for up in ([0, 0, 1], [0, 0, -1], [1, 2, 3]):
        A = align_z_to(np.array(up, float))
        assert np.allclose(A @ [0, 0, 1], np.array(up) / np.linalg.norm(up))
        assert np.isclose(np.linalg.det(A), 1.0)


def test_angle_errors():
    R = align_z_to(np.array([0.0, 1.0, 1.0]))
    assert np.isclose(axis_angle_error(np.eye(3), R), np.pi / 4)
    assert np.isclose(rotation_angle(R, R), 0.0, atol=1e-7)
