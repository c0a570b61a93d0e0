"""Foxglove-schema MCAP written by the third-party `foxglove-sdk`, and JSON-encoded
Foxglove channels written with the plain `mcap` writer."""

from __future__ import annotations

import base64
import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recordings import open_recording

foxglove = pytest.importorskip("foxglove")
from foxglove import channels  # noqa: E402
from foxglove import messages as fm  # noqa: E402


def ts(t):
    return fm.Timestamp(sec=t // 10**9, nsec=t % 10**9)


def transform(t, parent, child, T):
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return fm.FrameTransform(
        timestamp=ts(t),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=fm.Vector3(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        rotation=fm.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
    )


@pytest.mark.parametrize("compressed_depth", [False, True])
def test_foxglove_sdk_mcap(tmp_path, frame_factory, compressed_depth):
    frames = frame_factory(3, gt=False)
    path = tmp_path / "fox.mcap"
    T_world_base = np.eye(4)
    T_world_base[:3, 3] = [1.0, 2.0, 0.0]
    with foxglove.open_mcap(str(path)):
        color_ch = channels.RawImageChannel("/cam/color/image")
        depth_ch = (
            channels.CompressedImageChannel if compressed_depth else channels.RawImageChannel
        )("/cam/depth/image")
        calib_ch = channels.CameraCalibrationChannel("/cam/color/calibration")
        tf_ch = channels.FrameTransformChannel("/tf")
        for f in frames:
            t = f.t_ns
            tf_ch.log(transform(t, "world", "base", T_world_base), log_time=t)
            tf_ch.log(
                transform(t, "base", "cam_optical", np.linalg.inv(T_world_base) @ f.T_world_camera),
                log_time=t,
            )
            color_ch.log(
                fm.RawImage(
                    timestamp=ts(t),
                    frame_id="cam_optical",
                    width=f.width,
                    height=f.height,
                    encoding="bgr8",
                    step=f.width * 3,
                    data=f.color[..., ::-1].tobytes(),
                ),
                log_time=t,
            )
            mm = np.round(f.depth * 1000).astype(np.uint16)
            if compressed_depth:
                depth_ch.log(
                    fm.CompressedImage(
                        timestamp=ts(t),
                        frame_id="cam_optical",
                        data=cv2.imencode(".png", mm)[1].tobytes(),
                        format="png",
                    ),
                    log_time=t,
                )
            else:
                depth_ch.log(
                    fm.RawImage(
                        timestamp=ts(t),
                        frame_id="cam_optical",
                        width=f.width,
                        height=f.height,
                        encoding="16UC1",
                        step=f.width * 2,
                        data=mm.tobytes(),
                    ),
                    log_time=t,
                )
            calib_ch.log(
                fm.CameraCalibration(
                    timestamp=ts(t),
                    frame_id="cam_optical",
                    width=f.width,
                    height=f.height,
                    distortion_model="plumb_bob",
                    D=[0.0] * 5,
                    K=f.K.reshape(9).tolist(),
                    R=np.eye(3).reshape(9).tolist(),
                    P=np.hstack([f.K, np.zeros((3, 1))]).reshape(12).tolist(),
                ),
                log_time=t,
            )
    with open_recording(path) as rec:
        assert rec.format == "foxglove-mcap"
        assert rec.cameras[0].color == "/cam/color/image"
        assert rec.cameras[0].depth == "/cam/depth/image"
        assert rec.cameras[0].info == "/cam/color/calibration"
        got = list(rec)
    assert len(got) == 3
    for a, b in zip(frames, got, strict=True):
        np.testing.assert_array_equal(b.color, a.color)
        np.testing.assert_allclose(b.depth, a.depth, atol=1e-6)
        np.testing.assert_allclose(b.K, a.K)
        np.testing.assert_allclose(b.T_world_camera, a.T_world_camera, atol=1e-6)


def test_foxglove_json_encoding(tmp_path, frame_factory):
    from mcap.writer import Writer

    frames = frame_factory(2, gt=False)
    path = tmp_path / "json.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        ids = {}
        for name in ("foxglove.RawImage", "foxglove.CameraCalibration"):
            ids[name] = w.register_schema(name=name, encoding="jsonschema", data=b"{}")
        ch = {
            "/color": w.register_channel("/color", "json", ids["foxglove.RawImage"]),
            "/depth": w.register_channel("/depth", "json", ids["foxglove.RawImage"]),
            "/calibration": w.register_channel(
                "/calibration", "json", ids["foxglove.CameraCalibration"]
            ),
        }
        for f in frames:
            t = f.t_ns
            stamp = {"sec": t // 10**9, "nsec": t % 10**9}
            mm = np.round(f.depth * 1000).astype(np.uint16)
            docs = {
                "/color": {
                    "timestamp": stamp,
                    "frame_id": "cam",
                    "width": f.width,
                    "height": f.height,
                    "encoding": "rgb8",
                    "step": f.width * 3,
                    "data": base64.b64encode(f.color.tobytes()).decode(),
                },
                "/depth": {
                    "timestamp": stamp,
                    "frame_id": "cam",
                    "width": f.width,
                    "height": f.height,
                    "encoding": "16UC1",
                    "step": f.width * 2,
                    "data": base64.b64encode(mm.tobytes()).decode(),
                },
                "/calibration": {
                    "timestamp": stamp,
                    "frame_id": "cam",
                    "width": f.width,
                    "height": f.height,
                    "K": f.K.reshape(9).tolist(),
                },
            }
            for topic, doc in docs.items():
                w.add_message(ch[topic], log_time=t, publish_time=t, data=json.dumps(doc).encode())
        w.finish()
    got = list(open_recording(path))
    assert len(got) == 2
    np.testing.assert_array_equal(got[1].color, frames[1].color)
    np.testing.assert_allclose(got[1].depth, frames[1].depth, atol=1e-6)
    assert got[1].T_world_camera is None
