"""The TF buffer: chains to the root, interpolation, static edges."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recordings.tf import TfBuffer, pose_matrix


def test_chain_to_root_and_interpolation():
    tf = TfBuffer()
    tf.add(
        "cam_link",
        "cam_optical",
        0,
        pose_matrix((0, 0.02, 0), Rotation.from_euler("x", -90, degrees=True).as_quat()),
        static=True,
    )
    tf.add("/world", "cam_link", 100, pose_matrix((0, 0, 1), (0, 0, 0, 1)), static=False)
    tf.add(
        "world",
        "cam_link",
        200,
        pose_matrix((1, 0, 1), Rotation.from_euler("z", 90, degrees=True).as_quat()),
        static=False,
    )
    root, T = tf.lookup_root("cam_optical", 150)
    assert root == "world"
    mid = pose_matrix((0.5, 0, 1), Rotation.from_euler("z", 45, degrees=True).as_quat())
    expected = mid @ pose_matrix(
        (0, 0.02, 0), Rotation.from_euler("x", -90, degrees=True).as_quat()
    )
    np.testing.assert_allclose(T, expected, atol=1e-9)
    # outside the sampled span: clamp to the nearest sample
    np.testing.assert_allclose(tf.lookup_root("cam_link", 10)[1][:3, 3], [0, 0, 1])
    np.testing.assert_allclose(tf.lookup_root("cam_link", 999)[1][:3, 3], [1, 0, 1])
    assert tf.lookup_root("unknown", 0) is None
    T_link_opt = tf.lookup("cam_link", "cam_optical", 150)
    np.testing.assert_allclose(T_link_opt[:3, 3], [0, 0.02, 0])
    np.testing.assert_allclose(
        tf.lookup("cam_optical", "cam_link", 150), np.linalg.inv(T_link_opt), atol=1e-12
    )
    assert tf.lookup("cam_optical", "elsewhere", 0) is None


def test_static_edge_replaces_and_long_logs_are_bounded():
    tf = TfBuffer()
    for i in range(10_000):
        tf.add("world", "cam", i, pose_matrix((i, 0, 0), (0, 0, 0, 1)), static=False)
    assert tf.lookup_root("cam", 9_999)[1][0, 3] == pytest.approx(9_999)
    tf.add("base", "cam", 0, np.eye(4), static=True)  # re-parented: new edge
    assert tf.lookup_root("cam", 5)[0] == "base"
