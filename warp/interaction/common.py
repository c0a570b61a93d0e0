"""Small geometric helpers shared by grasp and place demos."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree


def farthest_point_indices(points: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """Indices of `k` points chosen by farthest point sampling (seeded first pick).

    Hand-written because open3d's FPS returns points, not the indices we need to
    keep pairs together; O(N k) numpy, a few ms for N = 10k, k = 100.
    """
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    if k >= n:
        return np.arange(n, dtype=np.int64)
    rng = np.random.default_rng(seed)
    out = np.empty(k, dtype=np.int64)
    out[0] = rng.integers(n)
    d = np.sum((pts - pts[out[0]]) ** 2, axis=1)
    for i in range(1, k):
        out[i] = int(np.argmax(d))
        d = np.minimum(d, np.sum((pts - pts[out[i]]) ** 2, axis=1))
    return out


def seen_fraction(points: np.ndarray, cloud: np.ndarray | None, within: float) -> float | None:
    """Fraction of `points` (N, 3) with an observed `cloud` point (M, 3, same frame)
    within `within` metres: how much of a transfer rests on geometry the view saw rather
    than on the shape prior. None without a cloud or without points, 0.0 for an empty
    cloud."""
    if cloud is None:
        return None
    cloud = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return None
    if len(cloud) == 0:
        return 0.0
    dist, _ = cKDTree(cloud).query(pts, distance_upper_bound=within)
    return float(np.mean(dist <= within))


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 pose."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def translation(x: float, y: float, z: float) -> np.ndarray:
    """A pure translation as a 4x4 pose."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def jsonable(value: Any) -> Any:
    """Numpy values and containers turned into plain JSON types."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
