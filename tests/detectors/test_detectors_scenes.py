"""The benchmark scenes' mug handle truth: its yaw convention and what counts as seen."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from detectors.scenes import _handle_seen, _upright, handle_direction, procedural_shape, yaw_of

from .conftest import look_at, render


def _mug() -> trimesh.Trimesh:
    return _upright(procedural_shape("mug", np.random.default_rng(0)))


@pytest.mark.parametrize("yaw", [0.0, 1.0, 2.5, -2.0])
def test_handle_yaw_of_a_turned_mug_is_the_turned_yaw(yaw):
    """The truth turns the object-frame direction by the pose; the fit's yaw is measured
    on its world mesh: both give one yaw, so they can be compared."""
    mug = _mug()
    d = handle_direction(mug)
    assert d is not None
    R = trimesh.transformations.rotation_matrix(yaw, (0, 0, 1))
    turned = handle_direction(mug.copy().apply_transform(R))
    assert turned is not None
    err = (yaw_of(turned) - yaw_of(R[:2, :2] @ d) + np.pi) % (2 * np.pi) - np.pi
    assert abs(err) < np.radians(3)


def test_a_handle_seen_counts_only_points_whose_depth_was_kept():
    """A handle in plain view counts as seen; with its depth lost it does not."""
    mug = _mug()
    d = handle_direction(mug)
    assert d is not None
    T = np.eye(4)
    T[:3, :3] = trimesh.transformations.rotation_matrix(-np.pi / 2 - yaw_of(d), (0, 0, 1))[:3, :3]
    world = mug.copy().apply_transform(T)  # handle towards -y, the camera's side
    frame = render([("mug_0", "mug", world)], look_at((0.0, -0.5, 0.4), (0, 0, 0.05)))
    pix = frame.ground_truth.instance_mask == 1
    K, pose, clean = frame.K, frame.T_world_camera, frame.depth

    def seen(kept: np.ndarray) -> float:
        return _handle_seen(mug, d, T, pose, K, pix, clean, kept, np.random.default_rng(0))

    assert seen(clean > 0) > 0.25
    assert seen(np.zeros_like(pix)) == 0.0
