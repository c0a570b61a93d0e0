"""ROS 2 logs written by a third-party writer (`rosbags`) with realsense2_camera names."""

from __future__ import annotations

import dataclasses
import shutil
import struct

import cv2
import numpy as np
import pytest
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from recordings import RecordingError, open_recording

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
RS = "/camera/camera"
OPTICAL = "camera_color_optical_frame"


def header(t_ns, frame_id):
    stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def image(t, arr, enc, frame_id=OPTICAL, pad=0):
    h, w = arr.shape[:2]
    row = arr[0].nbytes
    raw = np.zeros((h, row + pad), np.uint8)
    raw[:, :row] = np.ascontiguousarray(arr).view(np.uint8).reshape(h, row)
    return T["sensor_msgs/msg/Image"](
        header=header(t, frame_id),
        height=h,
        width=w,
        encoding=enc,
        is_bigendian=0,
        step=row + pad,
        data=raw.reshape(-1),
    )


def compressed(t, data: bytes, fmt, frame_id=OPTICAL):
    return T["sensor_msgs/msg/CompressedImage"](
        header=header(t, frame_id), format=fmt, data=np.frombuffer(data, np.uint8)
    )


def camera_info(t, K, w, h, frame_id=OPTICAL):
    roi = T["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    P = np.hstack([K, np.zeros((3, 1))])
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(t, frame_id),
        height=h,
        width=w,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=K.reshape(9),
        r=np.eye(3).reshape(9),
        p=P.reshape(12),
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def tf_msg(t, pairs):
    out = []
    for parent, child, M in pairs:
        q = Rotation.from_matrix(M[:3, :3]).as_quat()
        out.append(
            T["geometry_msgs/msg/TransformStamped"](
                header=header(t, parent),
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=M[0, 3], y=M[1, 3], z=M[2, 3]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                ),
            )
        )
    return T["tf2_msgs/msg/TFMessage"](transforms=out)


def pose(rx, t):
    M = np.eye(4)
    M[:3, :3] = Rotation.from_euler("xyz", rx).as_matrix()
    M[:3, 3] = t
    return M


# realsense2_camera's static chain camera_link -> color frame -> optical frame.
T_LINK_COLOR = pose([0, 0, 0], [0.0, 0.015, 0.0])
T_COLOR_OPT = pose([-np.pi / 2, 0, -np.pi / 2], [0, 0, 0])


def T_world_link(i):
    return pose([0, 0.5 + 0.05 * i, 0.1 * i], [0.4, 0.1 * i, 0.6])


def cdepth16(depth_m):
    mm = np.round(depth_m * 1000).astype(np.uint16)
    return struct.pack("<iff", 0, 0.0, 0.0) + cv2.imencode(".png", mm)[1].tobytes()


def cdepth32(depth_m, depth_max=10.0, quant=100.0):
    a = quant * (quant + 1.0)
    b = 1.0 - a / depth_max
    q = np.where(depth_m > 0, np.round(a / np.maximum(depth_m, 1e-6) + b), 0).astype(np.uint16)
    return struct.pack("<iff", 0, a, b) + cv2.imencode(".png", q)[1].tobytes()


def write_bag(
    path,
    frames,
    *,
    depth="raw16",
    color="rgb8",
    prefix=RS,
    tf=True,
    info=True,
    depth_frame=OPTICAL,
    skip_depth=False,
    compression=None,
):
    topics = {
        "color": f"{prefix}/color/image_raw" + ("/compressed" if color == "jpeg" else ""),
        "depth": f"{prefix}/aligned_depth_to_color/image_raw"
        + ("/compressedDepth" if depth.startswith("cdepth") else ""),
        "info": f"{prefix}/color/camera_info",
    }
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression is not None:
        writer.set_compression(compression, CompressionFormat.ZSTD)
    with writer as w:
        conns = {}

        def put(topic, msg, t):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
            w.write(conns[topic], t, bytes(TS.serialize_cdr(msg, msg.__msgtype__)))

        t0 = frames[0].t_ns
        if tf:
            put(
                "/tf_static",
                tf_msg(
                    t0,
                    [
                        ("camera_link", "camera_color_frame", T_LINK_COLOR),
                        ("camera_color_frame", OPTICAL, T_COLOR_OPT),
                    ],
                ),
                t0,
            )
        for i, f in enumerate(frames):
            t = f.t_ns
            if tf:
                put("/tf", tf_msg(t, [("world", "camera_link", T_world_link(i))]), t)
            c = f.color
            if color == "rgb8":
                put(topics["color"], image(t, c, "rgb8", pad=4), t)
            elif color == "bgr8":
                put(topics["color"], image(t, c[..., ::-1], "bgr8"), t)
            elif color == "rgba8":
                put(
                    topics["color"],
                    image(t, np.dstack([c, np.full(c.shape[:2], 255, np.uint8)]), "rgba8"),
                    t,
                )
            elif color == "bgra8":
                put(
                    topics["color"],
                    image(t, np.dstack([c[..., ::-1], np.zeros(c.shape[:2], np.uint8)]), "bgra8"),
                    t,
                )
            elif color == "mono8":
                put(topics["color"], image(t, c[..., 0], "mono8"), t)
            elif color == "jpeg":
                put(
                    topics["color"],
                    compressed(
                        t,
                        cv2.imencode(".jpg", c[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 98])[
                            1
                        ].tobytes(),
                        "rgb8; jpeg compressed bgr8",
                    ),
                    t,
                )
            if not skip_depth:
                d = f.depth
                # realsense stamps depth a little apart from colour
                td = t + 2_000_000
                if depth == "raw16":
                    msg = image(td, np.round(d * 1000).astype(np.uint16), "16UC1", depth_frame)
                elif depth == "raw32":
                    msg = image(td, d.astype(np.float32), "32FC1", depth_frame)
                elif depth == "cdepth16":
                    msg = compressed(td, cdepth16(d), "16UC1; compressedDepth png", depth_frame)
                else:
                    msg = compressed(td, cdepth32(d), "32FC1; compressedDepth png", depth_frame)
                put(topics["depth"], msg, td)
            if info:
                put(topics["info"], camera_info(t, f.K, f.width, f.height), t)
    return topics


def expected_T(i):
    return T_world_link(i) @ T_LINK_COLOR @ T_COLOR_OPT


@pytest.mark.parametrize("depth", ["raw16", "raw32", "cdepth16", "cdepth32"])
def test_rosbag2_realsense_depth_forms(tmp_path, frame_factory, depth):
    frames = frame_factory(3, gt=False)
    topics = write_bag(tmp_path / "bag", frames, depth=depth)
    with open_recording(tmp_path / "bag") as rec:
        assert rec.cameras[0].color == topics["color"]
        assert rec.cameras[0].depth == topics["depth"]
        assert rec.cameras[0].info == topics["info"]
        got = list(rec)
    assert len(got) == 3
    for i, (a, b) in enumerate(zip(frames, got, strict=True)):
        assert b.t_ns == a.t_ns
        np.testing.assert_array_equal(b.color, a.color)
        tol = 2e-3 if depth == "cdepth32" else 1e-6
        np.testing.assert_allclose(b.depth, a.depth, atol=tol)
        assert b.depth.dtype == np.float32
        np.testing.assert_allclose(b.K, a.K)
        np.testing.assert_allclose(b.T_world_camera, expected_T(i), atol=1e-9)
        assert b.frame_id == OPTICAL


@pytest.mark.parametrize("color", ["bgr8", "rgba8", "bgra8", "mono8", "jpeg"])
def test_rosbag2_colour_encodings(tmp_path, frame_factory, color):
    frames = frame_factory(2, gt=False)
    if color == "jpeg":  # JPEG needs smooth content to be near-lossless
        yy, xx = np.mgrid[0 : frames[0].height, 0 : frames[0].width]
        smooth = np.dstack([xx * 3, yy * 4, 255 - xx * 2]).astype(np.uint8)
        frames = [dataclasses.replace(f, color=smooth) for f in frames]
    write_bag(tmp_path / "bag", frames, color=color, tf=False)
    got = list(open_recording(tmp_path / "bag"))
    assert len(got) == 2
    a, b = frames[0], got[0]
    assert b.color.shape == a.color.shape and b.color.dtype == np.uint8
    if color == "mono8":
        np.testing.assert_array_equal(b.color, np.repeat(a.color[..., :1], 3, axis=2))
    elif color == "jpeg":
        assert np.abs(b.color.astype(int) - a.color.astype(int)).mean() < 3
    else:
        np.testing.assert_array_equal(b.color, a.color)
    assert b.T_world_camera is None


def test_bare_mcap_from_rosbag2_and_ros1_era_names(tmp_path, frame_factory):
    frames = frame_factory(2, gt=False)
    topics = write_bag(tmp_path / "bag", frames, prefix="/camera", depth="cdepth16")
    assert topics["color"] == "/camera/color/image_raw"
    mcap_file = next((tmp_path / "bag").glob("*.mcap"))
    shutil.copy(mcap_file, tmp_path / "bare.mcap")
    with open_recording(tmp_path / "bare.mcap") as rec:
        assert rec.format == "ros2-mcap"
        assert rec.cameras[0].depth == "/camera/aligned_depth_to_color/image_raw/compressedDepth"
        info = rec.info()
        got = list(rec)
    assert info.frame_count == 2 and info.has_tf
    assert len(got) == 2
    np.testing.assert_allclose(got[1].depth, frames[1].depth, atol=1e-6)


def test_topic_overrides_and_unknown_topic(tmp_path, frame_factory):
    frames = frame_factory(2, gt=False)
    write_bag(tmp_path / "bag", frames, prefix="/robot/head_cam")
    rec = open_recording(tmp_path / "bag")  # found by name heuristics
    assert rec.cameras[0].color == "/robot/head_cam/color/image_raw"
    rec = open_recording(
        tmp_path / "bag",
        color_topic="/robot/head_cam/color/image_raw",
        depth_topic="/robot/head_cam/aligned_depth_to_color/image_raw",
        info_topic="/robot/head_cam/color/camera_info",
    )
    assert len(list(rec)) == 2
    with pytest.raises(RecordingError, match="--depth-topic /nope is not"):
        open_recording(tmp_path / "bag", depth_topic="/nope")


def test_no_depth_no_info(tmp_path, frame_factory):
    frames = frame_factory(2, gt=False)
    write_bag(tmp_path / "nodepth", frames, skip_depth=True)
    with pytest.raises(RecordingError, match="no depth image topic") as e:
        open_recording(tmp_path / "nodepth")
    assert str(tmp_path / "nodepth") in str(e.value) and "\n" not in str(e.value)
    write_bag(tmp_path / "noinfo", frames, info=False)
    with pytest.raises(RecordingError, match="no camera intrinsics") as e:
        list(open_recording(tmp_path / "noinfo"))
    assert "\n" not in str(e.value)


def test_unregistered_depth_is_refused(tmp_path, frame_factory):
    frames = frame_factory(2, gt=False)
    write_bag(tmp_path / "bag", frames, depth_frame="camera_depth_optical_frame")
    with pytest.raises(RecordingError, match="not registered to colour.*aligned") as e:
        list(open_recording(tmp_path / "bag"))
    assert str(tmp_path / "bag") in str(e.value)


def test_unregistered_depth_aligned_from_info_and_tf(tmp_path, frame_factory):
    """Depth in its own optical frame with its own camera info and a static TF to the
    colour frame is re-projected into the colour camera."""
    frames = frame_factory(1, gt=False)
    f = frames[0]
    depth = np.full((f.height, f.width), 0.8, np.float32)
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}

        def put(topic, msg, t):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
            w.write(conns[topic], t, bytes(TS.serialize_cdr(msg, msg.__msgtype__)))

        t = f.t_ns
        shift = pose([0, 0, 0], [0.0, 0.0, 0.1])  # depth camera 10 cm behind colour
        put("/tf_static", tf_msg(t, [(OPTICAL, "camera_depth_optical_frame", shift)]), t)
        put(f"{RS}/color/image_raw", image(t, f.color, "rgb8"), t)
        put(f"{RS}/color/camera_info", camera_info(t, f.K, f.width, f.height), t)
        put(
            f"{RS}/depth/image_rect_raw",
            image(t, (depth * 1000).astype(np.uint16), "16UC1", "camera_depth_optical_frame"),
            t,
        )
        put(
            f"{RS}/depth/camera_info",
            camera_info(t, f.K, f.width, f.height, "camera_depth_optical_frame"),
            t,
        )
    got = list(open_recording(tmp_path / "bag"))
    assert len(got) == 1
    d = got[0].depth
    # a fronto-parallel plane 0.8 m from the depth camera is 0.9 m from the colour camera
    centre = d[10:-10, 10:-10]
    assert np.median(centre[centre > 0]) == pytest.approx(0.9, abs=1e-4)


def test_rosbag2_sqlite3_storage(tmp_path, frame_factory):
    frames = frame_factory(2, gt=False)
    with Writer(tmp_path / "db", version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {}
        for i, f in enumerate(frames):
            t = f.t_ns
            msgs = [
                (f"{RS}/color/image_raw", image(t, f.color, "rgb8")),
                (
                    f"{RS}/aligned_depth_to_color/image_raw/compressedDepth",
                    compressed(t, cdepth16(f.depth), "16UC1; compressedDepth png"),
                ),
                (f"{RS}/color/camera_info", camera_info(t, f.K, f.width, f.height)),
                ("/tf", tf_msg(t, [("world", OPTICAL, T_world_link(i))])),
            ]
            for topic, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
                w.write(conns[topic], t, bytes(TS.serialize_cdr(msg, msg.__msgtype__)))
    with open_recording(tmp_path / "db") as rec:
        assert rec.format == "rosbag2"
        assert rec.info().frame_count == 2
        got = list(rec)
    assert len(got) == 2
    np.testing.assert_array_equal(got[1].color, frames[1].color)
    np.testing.assert_allclose(got[1].depth, frames[1].depth, atol=1e-6)
    np.testing.assert_allclose(got[1].T_world_camera, T_world_link(1), atol=1e-9)


@pytest.mark.parametrize("mode", [CompressionMode.FILE, CompressionMode.MESSAGE])
def test_rosbag2_zstd_compressed(tmp_path, frame_factory, mode):
    frames = frame_factory(2, gt=False)
    write_bag(tmp_path / "bag", frames, depth="cdepth16", compression=mode)
    got = list(open_recording(tmp_path / "bag"))
    assert len(got) == 2
    np.testing.assert_array_equal(got[1].color, frames[1].color)
    np.testing.assert_allclose(got[1].T_world_camera, expected_T(1), atol=1e-9)
