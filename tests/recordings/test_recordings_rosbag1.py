"""ROS 1 bags written by `rosbags.rosbag1.Writer` (the format of RealSense Viewer and
`rosbag record`), including a truncated one."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

from recordings import RecordingError, open_recording

TS = get_typestore(Stores.ROS1_NOETIC)
# rosbags' ROS 1 store lacks tf2_msgs; ROS 1 /tf carries tf2_msgs/TFMessage.
TS.register(
    get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
)
T = TS.types


def header(t, frame_id, seq=0):
    stamp = T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
    return T["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)


def write_ros1_bag(path, frames, compression=None, chunk_threshold=None):
    w = Writer(path)
    if compression:
        w.set_compression(compression)
    if chunk_threshold:
        w.chunk_threshold = chunk_threshold
    with w:
        conns = {}

        def put(topic, msg, t):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
            w.write(conns[topic], t, TS.serialize_ros1(msg, msg.__msgtype__))

        for i, f in enumerate(frames):
            t, fid = f.t_ns, "camera_color_optical_frame"
            h, wd = f.depth.shape
            q = Rotation.from_matrix(f.T_world_camera[:3, :3]).as_quat()
            tr = f.T_world_camera[:3, 3]
            ts = T["geometry_msgs/msg/TransformStamped"](
                header=header(t, "/map"),
                child_frame_id=fid,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=tr[0], y=tr[1], z=tr[2]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                ),
            )
            put("/tf", T["tf2_msgs/msg/TFMessage"](transforms=[ts]), t)
            put(
                "/camera/color/image_raw",
                T["sensor_msgs/msg/Image"](
                    header=header(t, fid, i),
                    height=h,
                    width=wd,
                    encoding="rgb8",
                    is_bigendian=0,
                    step=wd * 3,
                    data=f.color.reshape(-1),
                ),
                t,
            )
            mm = np.round(f.depth * 1000).astype(np.uint16)
            put(
                "/camera/aligned_depth_to_color/image_raw",
                T["sensor_msgs/msg/Image"](
                    header=header(t, fid, i),
                    height=h,
                    width=wd,
                    encoding="16UC1",
                    is_bigendian=0,
                    step=wd * 2,
                    data=mm.view(np.uint8).reshape(-1),
                ),
                t,
            )
            roi = T["sensor_msgs/msg/RegionOfInterest"](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
            )
            put(
                "/camera/color/camera_info",
                T["sensor_msgs/msg/CameraInfo"](
                    header=header(t, fid, i),
                    height=h,
                    width=wd,
                    distortion_model="plumb_bob",
                    D=np.zeros(5),
                    K=f.K.reshape(9),
                    R=np.eye(3).reshape(9),
                    P=np.hstack([f.K, np.zeros((3, 1))]).reshape(12),
                    binning_x=0,
                    binning_y=0,
                    roi=roi,
                ),
                t,
            )
    return path


@pytest.mark.parametrize("compression", [None, Writer.CompressionFormat.LZ4])
def test_ros1_bag(tmp_path, frame_factory, compression):
    frames = frame_factory(3, gt=False)
    path = write_ros1_bag(tmp_path / "rs.bag", frames, compression)
    with open_recording(path) as rec:
        assert rec.format == "rosbag1"
        info = rec.info()
        got = list(rec)
    assert info.frame_count == 3 and not info.truncated
    assert [g.t_ns for g in got] == [f.t_ns for f in frames]
    for a, b in zip(frames, got, strict=True):
        np.testing.assert_array_equal(b.color, a.color)
        np.testing.assert_allclose(b.depth, a.depth, atol=1e-6)
        np.testing.assert_allclose(b.K, a.K)
        # world = root of the TF tree ("/map" normalised to "map")
        np.testing.assert_allclose(b.T_world_camera, a.T_world_camera, atol=1e-9)


def test_truncated_ros1_bag_keeps_complete_frames(tmp_path, frame_factory):
    frames = frame_factory(4, gt=False)
    path = write_ros1_bag(tmp_path / "rs.bag", frames, chunk_threshold=2000)
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    rec = open_recording(cut)
    got = []
    with pytest.raises(RecordingError) as e:
        for f in rec:
            got.append(f)
    msg = str(e.value)
    assert str(cut) in msg and "\n" not in msg
    assert 1 <= len(got) < 4
    for a, b in zip(frames, got, strict=False):
        np.testing.assert_array_equal(b.color, a.color)


def test_corrupt_bag_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\x07" * 100)
    with pytest.raises(RecordingError) as e:
        list(open_recording(bad))
    assert str(bad) in str(e.value) and "\n" not in str(e.value)
