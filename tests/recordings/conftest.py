"""Fixtures for recording tests: small deterministic frames with ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from recordings.frame import Frame, GroundTruth

W, H = 64, 48
K_SMALL = np.array([[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]])


def make_frames(n: int = 3, seed: int = 0, w: int = W, h: int = H, gt: bool = True) -> list[Frame]:
    """Random colour, depth in mm steps (exact in 16UC1), a moving camera pose, GT."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        color = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        depth = (rng.integers(300, 2500, (h, w)) / 1000.0).astype(np.float32)
        depth[:2] = 0.0
        T = np.eye(4)
        c, s = np.cos(0.1 * i), np.sin(0.1 * i)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:3, 3] = [0.1 * i, -0.05, 0.7]
        g = None
        if gt:
            mask = np.zeros((h, w), np.int32)
            mask[5:20, 5:20] = 1
            mask[25:40, 30:50] = 2
            P = np.eye(4)
            P[:3, 3] = [0.05, 0.02, 0.0]
            g = GroundTruth(
                mask,
                ("mug_0", "bowl_0"),
                ("mug", "bowl"),
                (P, np.eye(4)),
                (np.ones(3), np.array([1.0, 1.1, 0.9])),
            )
        frames.append(
            Frame(
                t_ns=1_700_000_000_000_000_000 + i * 33_333_333,
                color=color,
                depth=depth,
                K=K_SMALL.copy(),
                T_world_camera=T,
                frame_id="camera_color_optical_frame",
                index=i,
                ground_truth=g,
            )
        )
    return frames


@pytest.fixture
def frames() -> list[Frame]:
    return make_frames()


@pytest.fixture
def frame_factory():
    return make_frames


def rewrite_ros2_mcap(src, dst, edit) -> None:
    """Copy a ROS 2 MCAP, passing each deserialised message through
    `edit(topic, index_on_topic, msg)` (edit in place; return False to drop it)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    counts: dict[str, int] = {}
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        w = Writer(fout)
        w.start(profile="ros2")
        schemas, chans = {}, {}
        for schema, channel, message in make_reader(fin).iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in chans:
                chans[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id]
                )
            msg = ts.deserialize_cdr(message.data, schema.name)
            k = counts.get(channel.topic, 0)
            counts[channel.topic] = k + 1
            if edit(channel.topic, k, msg) is False:
                continue
            data = bytes(ts.serialize_cdr(msg, schema.name))
            w.add_message(chans[channel.id], message.log_time, data, message.publish_time)
        w.finish()


@pytest.fixture
def rewrite_mcap():
    return rewrite_ros2_mcap
