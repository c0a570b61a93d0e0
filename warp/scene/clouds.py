"""Point clouds from RGB-D: masked back-projection and the cleaning steps of an object cloud.

Order of cleaning (each step its own function, so it can be tested and reused):
depth range → table points removed → statistical outlier filter → DBSCAN main cluster →
voxel downsample. Clouds are `(N, 3) float32`; cameras follow OpenCV (z forward).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal, overload

import numpy as np
from scipy.spatial import cKDTree

from warp.scene.config import CloudConfig
from warp.transforms import transform_points

if TYPE_CHECKING:
    from warp.scene.table import TablePlane


@overload
def backproject(
    depth: np.ndarray,
    K: np.ndarray,
    mask: np.ndarray | None = ...,
    *,
    min_depth: float = ...,
    max_depth: float = ...,
    return_pixels: Literal[False] = ...,
) -> np.ndarray: ...


@overload
def backproject(
    depth: np.ndarray,
    K: np.ndarray,
    mask: np.ndarray | None = ...,
    *,
    min_depth: float = ...,
    max_depth: float = ...,
    return_pixels: Literal[True],
) -> tuple[np.ndarray, np.ndarray]: ...


def backproject(
    depth: np.ndarray,
    K: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    min_depth: float = 0.1,
    max_depth: float = 3.0,
    return_pixels: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Camera-frame points of the valid depth pixels (inside `mask` when given).

    A pixel is valid when its depth is finite and within [min_depth, max_depth].
    With `return_pixels` also returns the (N,) flat pixel indices (row * W + col).
    """
    depth = np.asarray(depth, dtype=np.float32)
    valid = np.isfinite(depth) & (depth >= min_depth) & (depth <= max_depth)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise ValueError(f"mask shape {mask.shape} != depth shape {depth.shape}")
        valid &= mask
    rows, cols = np.nonzero(valid)
    z = depth[rows, cols].astype(np.float64)
    K = np.asarray(K, dtype=np.float64)
    x = (cols - K[0, 2]) * z / K[0, 0]
    y = (rows - K[1, 2]) * z / K[1, 1]
    pts = np.stack([x, y, z], axis=1).astype(np.float32)
    if return_pixels:
        return pts, (rows * depth.shape[1] + cols).astype(np.int64)
    return pts


def project(points_camera: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) float64 (u, v) of camera-frame points (z > 0 assumed)."""
    p = np.asarray(points_camera, dtype=np.float64)
    z = np.maximum(p[:, 2], 1e-9)
    K = np.asarray(K, dtype=np.float64)
    return np.stack([K[0, 0] * p[:, 0] / z + K[0, 2], K[1, 1] * p[:, 1] / z + K[1, 2]], axis=1)


def remove_table_points(points: np.ndarray, table: TablePlane, margin: float) -> np.ndarray:
    """Keep only points higher than `margin` above the table plane (world frame)."""
    if len(points) == 0:
        return points
    return points[table.distance(points) > margin]


def statistical_outliers(points: np.ndarray, neighbors: int = 16, std: float = 2.0) -> np.ndarray:
    """Boolean inlier mask: mean distance to the k nearest neighbours within mean + std*sigma.

    The same rule as open3d's `remove_statistical_outlier`, on a scipy KD-tree so that the
    mask (not only the filtered cloud) is available.
    """
    n = len(points)
    if n <= neighbors:
        return np.ones(n, dtype=bool)
    dist, _ = cKDTree(points).query(points, k=neighbors + 1)
    mean = dist[:, 1:].mean(axis=1)
    return mean <= mean.mean() + std * mean.std()


def dbscan_labels(points: np.ndarray, eps: float, min_points: int) -> np.ndarray:
    """DBSCAN cluster labels (sklearn), -1 for noise."""
    from sklearn.cluster import DBSCAN

    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    return DBSCAN(eps=eps, min_samples=min_points).fit_predict(points).astype(np.int64)


def main_cluster(points: np.ndarray, eps: float, min_points: int, join: float = 0.0) -> np.ndarray:
    """The points of the largest DBSCAN cluster and of the clusters within `join` of it
    (empty when all points are noise)."""
    labels = dbscan_labels(points, eps, min_points)
    kept = labels[labels >= 0]
    if len(kept) == 0:
        return points[:0]
    biggest = np.bincount(kept).argmax()
    keep = labels == biggest
    if join > 0.0 and np.any(~keep & (labels >= 0)):
        d = cKDTree(points[keep]).query(points, distance_upper_bound=join)[0]
        near = np.unique(labels[np.isfinite(d) & (labels >= 0)])
        keep = np.isin(labels, near)
    return points[keep]


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the centroid) per occupied voxel, through open3d."""
    if len(points) == 0 or voxel <= 0:
        return np.asarray(points, dtype=np.float32)
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    return np.asarray(pcd.voxel_down_sample(voxel).points, dtype=np.float32)


def thin(points: np.ndarray, max_points: int, seed: int = 0) -> np.ndarray:
    """At most `max_points` points, chosen at random with an explicit seed."""
    if len(points) <= max_points:
        return points
    idx = np.random.default_rng(seed).choice(len(points), size=max_points, replace=False)
    return points[np.sort(idx)]


def clean_object_cloud(
    points_world: np.ndarray,
    table: TablePlane | None,
    config: CloudConfig = CloudConfig(),
    *,
    seed: int = 0,
) -> np.ndarray:
    """Cleaned world-frame object cloud: table removed, outliers dropped, main cluster, voxels."""
    pts = np.asarray(points_world, dtype=np.float32)
    if table is not None:
        pts = remove_table_points(pts, table, config.table_margin)
    # Voxels first keeps the neighbour queries cheap on near, dense objects; the
    # downsampled cloud is what the fit sees anyway.
    pts = voxel_downsample(pts, config.voxel)
    pts = pts[statistical_outliers(pts, config.outlier_neighbors, config.outlier_std)]
    pts = main_cluster(pts, config.dbscan_eps, config.dbscan_min_points, config.dbscan_join)
    return thin(pts, config.max_points, seed)


def object_cloud(
    depth: np.ndarray,
    K: np.ndarray,
    mask: np.ndarray,
    T_world_camera: np.ndarray,
    table: TablePlane | None,
    config: CloudConfig = CloudConfig(),
    *,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """(raw, cleaned) world-frame clouds of the pixels under `mask`."""
    raw_cam = backproject(depth, K, mask, min_depth=config.min_depth, max_depth=config.max_depth)
    raw = transform_points(T_world_camera, raw_cam, np.float32)
    return raw, clean_object_cloud(raw, table, config, seed=seed)
