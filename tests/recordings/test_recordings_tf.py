"""The TF buffer: chains to the root, interpolation, static edges."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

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


def _robot_tf(t0: int, t1: int):
    """A panda-like chain: world -> base (static), base -> hand (two samples), hand -> tcp."""
    base = pose_matrix((0.4, -0.2, 0.0), Rotation.from_euler("z", 30, degrees=True).as_quat())
    hand0 = pose_matrix((0.3, 0.0, 0.5), Rotation.from_euler("x", 180, degrees=True).as_quat())
    hand1 = pose_matrix(
        (0.5, 0.2, 0.3), Rotation.from_euler("xz", [180, 60], degrees=True).as_quat()
    )
    tcp = pose_matrix((0.0, 0.0, 0.1034), Rotation.from_euler("z", -45, degrees=True).as_quat())
    dynamic = [(t0, "panda_link0", "panda_hand", hand0), (t1, "panda_link0", "panda_hand", hand1)]
    static = [("world", "panda_link0", base), ("panda_hand", "panda_tcp", tcp)]
    return dynamic, static, (base, hand0, hand1, tcp)


@pytest.mark.parametrize("name", ["robot.mcap", "robot_bag"])
def test_recording_lookup_transform(tmp_path, frame_factory, name):
    """Extra /tf and /tf_static in a ROS 2 log: chains, interpolation, named errors."""
    from recordings import RecordingError, open_recording, write_ros2_mcap

    frames = frame_factory(3, gt=False)
    t0, t2 = frames[0].t_ns, frames[2].t_ns
    dynamic, static, (base, hand0, hand1, tcp) = _robot_tf(t0, t2)
    path = write_ros2_mcap(tmp_path / name, frames, transforms=dynamic, static_transforms=static)
    with open_recording(path) as rec:
        got = list(rec)
        np.testing.assert_allclose(
            rec.lookup_transform(None, "panda_tcp", t0), base @ hand0 @ tcp, atol=1e-9
        )
        np.testing.assert_allclose(
            rec.lookup_transform("world", "/panda_tcp", t2), base @ hand1 @ tcp, atol=1e-9
        )
        # halfway between the two samples of the dynamic edge: lerp + slerp
        mid = (t0 + t2) // 2
        rots = Rotation.from_matrix(np.stack([hand0[:3, :3], hand1[:3, :3]]))
        a = (mid - t0) / (t2 - t0)
        hand = np.eye(4)
        hand[:3, :3] = Slerp([0.0, 1.0], rots)([a]).as_matrix()[0]
        hand[:3, 3] = (1 - a) * hand0[:3, 3] + a * hand1[:3, 3]
        np.testing.assert_allclose(
            rec.lookup_transform(None, "panda_tcp", mid), base @ hand @ tcp, atol=1e-9
        )
        np.testing.assert_allclose(
            rec.lookup_transform("panda_hand", "panda_tcp", mid), tcp, atol=1e-12
        )
        # relative to the camera: consistent with the frame's T_world_camera
        f = got[1]
        T_cam_tcp = rec.lookup_transform(f.frame_id, "panda_tcp", f.t_ns)
        np.testing.assert_allclose(
            f.T_world_camera @ T_cam_tcp, rec.lookup_transform(None, "panda_tcp", f.t_ns), atol=1e-9
        )
        np.testing.assert_allclose(rec.lookup_transform(None, "world", t0), np.eye(4))
        with pytest.raises(RecordingError, match=r"robot.*no TF frame 'panda_grip'.*panda_tcp"):
            rec.lookup_transform(None, "panda_grip", t0)
        with pytest.raises(RecordingError, match="no TF frame 'map'"):
            rec.lookup_transform("map", "panda_tcp", t0)


def test_recording_lookup_transform_errors(tmp_path, frame_factory):
    """No TF at all, and two trees that are not connected: one line naming the file."""
    from dataclasses import replace

    from recordings import RecordingError, open_recording, write_ros2_mcap

    bare = [replace(f, T_world_camera=None) for f in frame_factory(2, gt=False)]
    path = write_ros2_mcap(tmp_path / "no_tf.mcap", bare)
    with open_recording(path) as rec, pytest.raises(RecordingError) as err:
        rec.lookup_transform(None, "panda_tcp", bare[0].t_ns)
    assert str(err.value) == f"{path}: the recording has no TF (no /tf or /tf_static)"

    frames = frame_factory(2, gt=False)
    path = write_ros2_mcap(
        tmp_path / "two_trees.mcap", frames, static_transforms=[("odom", "panda_tcp", np.eye(4))]
    )
    with open_recording(path) as rec, pytest.raises(RecordingError) as err:
        rec.lookup_transform(frames[0].frame_id, "panda_tcp", frames[0].t_ns)
    msg = str(err.value)
    assert msg.startswith(str(path)) and "not connected" in msg and "\n" not in msg


def test_lookup_transform_in_a_foxglove_log(tmp_path, frame_factory):
    """FrameTransforms in a Foxglove MCAP: the camera's pose is looked up like any frame."""
    from recordings import open_recording, write_foxglove_mcap

    frames = frame_factory(3, gt=False)
    path = write_foxglove_mcap(tmp_path / "fox.mcap", frames)
    with open_recording(path) as rec:
        for f in frames:
            T = rec.lookup_transform(None, f.frame_id, f.t_ns)
            np.testing.assert_allclose(T, f.T_world_camera, atol=1e-9)
            np.testing.assert_allclose(rec.lookup_transform("world", f.frame_id, f.t_ns), T)
