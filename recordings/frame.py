"""The `Frame`: one registered colour + depth image pair with its camera."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class GroundTruth:
    """Per-frame ground truth written by the synthetic renderer (or a mask topic).

    `instance_mask` is HxW int32, 0 = background, k = object `ids[k-1]`.
    `poses` are `T_world_object` (4x4 float64), `scales` per-axis (3,) floats.
    """

    instance_mask: np.ndarray
    ids: tuple[str, ...]
    labels: tuple[str, ...]
    poses: tuple[np.ndarray, ...] = ()
    scales: tuple[np.ndarray, ...] = ()


@dataclass(frozen=True)
class Frame:
    """One RGB-D frame in OpenCV camera conventions.

    color: HxWx3 uint8 RGB. depth: HxW float32 metres, 0 = no reading, registered to
    colour. K: 3x3 float64 intrinsics. T_world_camera: 4x4 float64 or None when the
    log has no TF (then the world frame is the camera frame).
    """

    t_ns: int
    color: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_camera: np.ndarray | None = None
    frame_id: str = "camera"
    index: int = 0
    source: str = ""
    ground_truth: GroundTruth | None = None
    # Other cameras' frames at the same time step (multi-camera logs), each with its
    # own K and T_world_camera; empty for single-camera logs.
    views: tuple[Frame, ...] = ()
    extras: dict = field(default_factory=dict, compare=False)

    @property
    def height(self) -> int:
        return int(self.depth.shape[0])

    @property
    def width(self) -> int:
        return int(self.depth.shape[1])

    def world_from_camera(self) -> np.ndarray:
        """`T_world_camera`, or identity when the log has no TF."""
        if self.T_world_camera is None:
            return np.eye(4)
        return np.asarray(self.T_world_camera, dtype=np.float64)
