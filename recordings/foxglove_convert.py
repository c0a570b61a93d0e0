"""Foxglove-schema messages (protobuf objects or JSON dicts) to neutral messages."""

from __future__ import annotations

import base64

from recordings.messages import ImageMsg, InfoMsg, K_from_flat, TextMsg, TfMsg, Transform
from recordings.tf import pose_matrix
from recordings.topics import IMAGE, INFO, OTHER, TEXT, TF

GT_SCHEMA = "iw.GroundTruthObjects"

KIND_BY_SCHEMA = {
    "foxglove.RawImage": IMAGE,
    "foxglove.CompressedImage": IMAGE,
    "foxglove.CameraCalibration": INFO,
    "foxglove.FrameTransform": TF,
    "foxglove.FrameTransforms": TF,
    GT_SCHEMA: TEXT,
}


def kind_of(schema_name: str) -> str:
    return KIND_BY_SCHEMA.get(schema_name, OTHER)


def _get(obj, name, default=None):
    if isinstance(obj, dict):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _stamp(obj) -> int:
    ts = _get(obj, "timestamp")
    if ts is None:
        return 0
    if isinstance(ts, dict):
        return int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", 0))
    return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)


def _data(obj) -> bytes:
    d = _get(obj, "data", b"")
    if isinstance(d, str):  # JSON encoding carries bytes as base64
        return base64.b64decode(d)
    return bytes(d)


def _xyz(v, names):
    return tuple(float(_get(v, n, 0.0) or 0.0) for n in names) if v is not None else None


def _transform(t) -> Transform:
    tr = _xyz(_get(t, "translation"), "xyz") or (0.0, 0.0, 0.0)
    q = _xyz(_get(t, "rotation"), "xyzw") or (0.0, 0.0, 0.0, 1.0)
    return Transform(
        str(_get(t, "parent_frame_id", "")).lstrip("/"),
        str(_get(t, "child_frame_id", "")).lstrip("/"),
        _stamp(t),
        pose_matrix(tr, q),
    )


def convert(schema_name: str, msg):
    """The neutral message for a decoded Foxglove message (None for other schemas)."""
    if schema_name == "foxglove.RawImage":
        return ImageMsg(
            stamp_ns=_stamp(msg),
            frame_id=str(_get(msg, "frame_id", "")).lstrip("/"),
            format=str(_get(msg, "encoding", "")),
            data=_data(msg),
            width=int(_get(msg, "width", 0)),
            height=int(_get(msg, "height", 0)),
            step=int(_get(msg, "step", 0)),
        )
    if schema_name == "foxglove.CompressedImage":
        return ImageMsg(
            stamp_ns=_stamp(msg),
            frame_id=str(_get(msg, "frame_id", "")).lstrip("/"),
            format=str(_get(msg, "format", "")),
            data=_data(msg),
            compressed=True,
        )
    if schema_name == "foxglove.CameraCalibration":
        return InfoMsg(
            _stamp(msg),
            str(_get(msg, "frame_id", "")).lstrip("/"),
            K_from_flat(list(_get(msg, "K", []) or [])),
            int(_get(msg, "width", 0)),
            int(_get(msg, "height", 0)),
        )
    if schema_name == "foxglove.FrameTransform":
        return TfMsg((_transform(msg),), static=False)
    if schema_name == "foxglove.FrameTransforms":
        return TfMsg(tuple(_transform(t) for t in _get(msg, "transforms", []) or []), False)
    if schema_name == GT_SCHEMA:
        import json

        return TextMsg(0, json.dumps(msg) if isinstance(msg, dict) else str(msg))
    return None
