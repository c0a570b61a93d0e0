"""Our writers read back by `open_recording`: pixels, intrinsics, poses, ground truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from recordings import RecordingError, open_recording, write_foxglove_mcap, write_ros2_mcap


def _check_same(a, b, depth_tol=1e-6, color_exact=True):
    assert b.t_ns == a.t_ns
    if color_exact:
        np.testing.assert_array_equal(b.color, a.color)
    np.testing.assert_allclose(b.depth, a.depth, atol=depth_tol)
    np.testing.assert_allclose(b.K, a.K)
    np.testing.assert_allclose(b.T_world_camera, a.T_world_camera, atol=1e-9)
    ga, gb = a.ground_truth, b.ground_truth
    assert gb is not None
    assert gb.ids == ga.ids and gb.labels == ga.labels
    np.testing.assert_array_equal(gb.instance_mask, ga.instance_mask)
    assert gb.instance_mask.dtype == np.int32
    for pa, pb in zip(ga.poses, gb.poses, strict=True):
        np.testing.assert_allclose(pb, pa)
    for sa, sb in zip(ga.scales, gb.scales, strict=True):
        np.testing.assert_allclose(sb, sa)


WRITERS = {
    "ros2-raw.mcap": (write_ros2_mcap, {}),
    "ros2-compressed.mcap": (write_ros2_mcap, {"compressed": True}),
    "ros2-32fc1.mcap": (write_ros2_mcap, {"depth_format": "32FC1"}),
    "ros2-c32fc1.mcap": (write_ros2_mcap, {"compressed": True, "depth_format": "32FC1"}),
    "rosbag2_folder": (write_ros2_mcap, {}),
    "foxglove.mcap": (write_foxglove_mcap, {}),
    "foxglove-compressed.mcap": (write_foxglove_mcap, {"compressed": True}),
}


@pytest.mark.parametrize("name", sorted(WRITERS))
def test_round_trip(tmp_path, frames, name):
    fn, kw = WRITERS[name]
    path = fn(tmp_path / name, frames, **kw)
    with open_recording(path) as rec:
        info = rec.info()
        got = list(rec)
    assert info.frame_count == 3 and info.has_ground_truth and info.has_tf
    assert len(got) == 3
    tol = 1.5e-3 if name == "ros2-c32fc1.mcap" else 1e-6
    for a, b in zip(frames, got, strict=True):
        _check_same(a, b, depth_tol=tol)


def test_jpeg_colour_and_no_pose(tmp_path, frames):
    plain = [dataclasses.replace(f, T_world_camera=None, ground_truth=None) for f in frames]
    path = write_ros2_mcap(tmp_path / "j.mcap", plain, compressed=True, color_format="jpeg")
    with open_recording(path) as rec:
        got = list(rec)
        assert not rec.info().has_tf
    assert len(got) == 3 and got[0].T_world_camera is None and got[0].ground_truth is None
    assert got[0].color.shape == frames[0].color.shape


def test_selection_options(tmp_path, frame_factory):
    frames = frame_factory(8)
    path = write_ros2_mcap(tmp_path / "s.mcap", frames)
    idx = [f.index for f in open_recording(path, every=3)]
    assert idx == [0, 3, 6]
    assert [f.index for f in open_recording(path, max_frames=2)] == [0, 1]
    assert [f.index for f in open_recording(path, start=0.09)] == [3, 4, 5, 6, 7]
    assert [f.index for f in open_recording(path, start=0.05, end=0.17, every=2)] == [2, 4]


def test_multi_camera_views(tmp_path, frame_factory):
    main = frame_factory(3, seed=1)
    side = frame_factory(3, seed=2, gt=False)
    frames = [
        dataclasses.replace(m, views=(dataclasses.replace(s, frame_id="side_optical"),))
        for m, s in zip(main, side, strict=True)
    ]
    path = write_ros2_mcap(tmp_path / "multi.mcap", frames)
    cams = [
        (
            "/camera/camera/color/image_raw",
            "/camera/camera/aligned_depth_to_color/image_raw",
            "/camera/camera/color/camera_info",
        ),
        (
            "/camera2/camera/color/image_raw",
            "/camera2/camera/aligned_depth_to_color/image_raw",
            "/camera2/camera/color/camera_info",
        ),
    ]
    with open_recording(path, cameras=cams) as rec:
        assert len(rec.cameras) == 2
        got = list(rec)
    assert len(got) == 3
    for m, s, g in zip(main, side, got, strict=True):
        np.testing.assert_array_equal(g.color, m.color)
        assert len(g.views) == 1
        v = g.views[0]
        np.testing.assert_array_equal(v.color, s.color)
        assert v.frame_id == "side_optical"
        np.testing.assert_allclose(v.T_world_camera, s.T_world_camera, atol=1e-9)
    # without `cameras` the first camera alone is read
    assert all(not f.views for f in open_recording(path))


def test_colour_depth_pairing_tolerance(tmp_path, frame_factory, rewrite_mcap):
    """Depth stamped 10 ms after colour pairs within the default tolerance, not within 5 ms."""
    frames = frame_factory(3)
    path = write_ros2_mcap(tmp_path / "a.mcap", frames)

    def shift_depth(topic, _k, msg):
        if "aligned_depth" in topic:
            msg.header.stamp.nanosec += 10_000_000

    rewrite_mcap(path, tmp_path / "shifted.mcap", shift_depth)
    assert len(list(open_recording(tmp_path / "shifted.mcap"))) == 3
    with pytest.raises(RecordingError, match="within 0.005 s"):
        list(open_recording(tmp_path / "shifted.mcap", sync_tolerance_s=0.005))


def test_colour_without_depth_is_skipped(tmp_path, frame_factory, rewrite_mcap):
    frames = frame_factory(4)
    path = write_ros2_mcap(tmp_path / "a.mcap", frames)

    def drop_second_depth(topic, k, _msg):
        return not ("aligned_depth" in topic and k == 1)

    rewrite_mcap(path, tmp_path / "gap.mcap", drop_second_depth)
    got = list(open_recording(tmp_path / "gap.mcap"))
    assert [f.t_ns for f in got] == [frames[i].t_ns for i in (0, 2, 3)]
