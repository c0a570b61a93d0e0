"""ROS message objects (as deserialised by `rosbags`, ROS 1 or ROS 2) to neutral messages."""

from __future__ import annotations

import numpy as np

from recordings.messages import (
    ImageMsg,
    InfoMsg,
    K_from_flat,
    TextMsg,
    TfMsg,
    Transform,
    stamp_ns,
)
from recordings.tf import pose_matrix
from recordings.topics import IMAGE, INFO, OTHER, TEXT, TF

KIND_BY_TYPE = {
    "sensor_msgs/msg/Image": IMAGE,
    "sensor_msgs/msg/CompressedImage": IMAGE,
    "sensor_msgs/msg/CameraInfo": INFO,
    "tf2_msgs/msg/TFMessage": TF,
    "tf/msg/tfMessage": TF,
    "std_msgs/msg/String": TEXT,
}


def normalise_type(name: str) -> str:
    """'sensor_msgs/Image' (ROS 1) -> 'sensor_msgs/msg/Image'."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def kind_of(msgtype: str) -> str:
    return KIND_BY_TYPE.get(normalise_type(msgtype), OTHER)


def _stamp(header) -> int:
    return stamp_ns(header.stamp.sec, header.stamp.nanosec)


def _bytes(data) -> bytes:
    return data.tobytes() if isinstance(data, np.ndarray) else bytes(data)


def convert(msgtype: str, msg, topic: str):
    """The neutral message for a deserialised ROS message (None for unknown types)."""
    t = normalise_type(msgtype)
    if t == "sensor_msgs/msg/Image":
        return ImageMsg(
            stamp_ns=_stamp(msg.header),
            frame_id=msg.header.frame_id.lstrip("/"),
            format=msg.encoding,
            data=_bytes(msg.data),
            width=int(msg.width),
            height=int(msg.height),
            step=int(msg.step),
            bigendian=bool(msg.is_bigendian),
        )
    if t == "sensor_msgs/msg/CompressedImage":
        return ImageMsg(
            stamp_ns=_stamp(msg.header),
            frame_id=msg.header.frame_id.lstrip("/"),
            format=msg.format,
            data=_bytes(msg.data),
            compressed=True,
        )
    if t == "sensor_msgs/msg/CameraInfo":
        k = msg.k if hasattr(msg, "k") else msg.K
        return InfoMsg(
            _stamp(msg.header),
            msg.header.frame_id.lstrip("/"),
            K_from_flat(k),
            int(msg.width),
            int(msg.height),
        )
    if t in ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"):
        tfs = []
        for ts in msg.transforms:
            tr, q = ts.transform.translation, ts.transform.rotation
            tfs.append(
                Transform(
                    ts.header.frame_id.lstrip("/"),
                    ts.child_frame_id.lstrip("/"),
                    _stamp(ts.header),
                    pose_matrix((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w)),
                )
            )
        return TfMsg(tuple(tfs), static=topic.endswith("tf_static"))
    if t == "std_msgs/msg/String":
        return TextMsg(0, msg.data)
    return None
