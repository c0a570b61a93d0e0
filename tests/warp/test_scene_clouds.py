"""Object-cloud extraction: back-projection, table removal, outliers, DBSCAN, voxels."""

from __future__ import annotations

import numpy as np

from warp.scene.clouds import (
    backproject,
    clean_object_cloud,
    main_cluster,
    object_cloud,
    project,
    statistical_outliers,
    voxel_downsample,
)
from warp.scene.config import CloudConfig
from warp.scene.table import TablePlane
from warp.transforms import transform_points

K = np.array([[500.0, 0, 32], [0, 500.0, 24], [0, 0, 1]])


def test_backprojection_round_trips_through_projection():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 2.0, (48, 64)).astype(np.float32)
    pts, pix = backproject(depth, K, return_pixels=True)
    assert pts.dtype == np.float32 and pts.shape == (48 * 64, 3)
    uv = project(pts, K)
    rows, cols = np.divmod(pix, 64)
    assert np.allclose(uv[:, 0], cols, atol=1e-3) and np.allclose(uv[:, 1], rows, atol=1e-3)
    assert np.allclose(pts[:, 2], depth.reshape(-1))


def test_depth_range_and_mask_select_pixels():
    depth = np.full((48, 64), 1.0, dtype=np.float32)
    depth[0, :] = 0.0  # no reading
    depth[1, :] = 5.0  # too far
    depth[2, :] = np.nan
    mask = np.zeros_like(depth, dtype=bool)
    mask[:10, :10] = True
    assert len(backproject(depth, K, max_depth=3.0)) == 45 * 64
    assert len(backproject(depth, K, mask, max_depth=3.0)) == 7 * 10


def _cylinder_on_table(rng, n=4000):
    """Points of a 10 cm tall cylinder side standing on z = 0, plus table and far noise."""
    a = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0, 0.1, n)
    obj = np.stack([0.04 * np.cos(a), 0.04 * np.sin(a), z], axis=1)
    table = np.concatenate([rng.uniform(-0.1, 0.1, (800, 2)), np.zeros((800, 1))], axis=1)
    far = rng.uniform(0.3, 0.5, (40, 3))  # a separate blob (background)
    lone = np.array([[0.0, 0.0, 0.2]])  # a flying pixel
    return np.concatenate([obj, table, far, lone]).astype(np.float32)


def test_clean_object_cloud_keeps_only_the_object():
    rng = np.random.default_rng(1)
    pts = _cylinder_on_table(rng)
    table = TablePlane(normal=np.array([0.0, 0.0, 1.0]), offset=0.0)
    cfg = CloudConfig(voxel=0.004)
    clean = clean_object_cloud(pts, table, cfg, seed=0)
    assert clean.dtype == np.float32
    r = np.linalg.norm(clean[:, :2], axis=1)
    assert np.all(np.abs(r - 0.04) < 0.006)
    assert clean[:, 2].min() > cfg.table_margin and clean[:, 2].max() <= 0.1
    assert len(clean) <= cfg.max_points
    # deterministic for a seed
    assert np.array_equal(clean, clean_object_cloud(pts, table, cfg, seed=0))


def test_statistical_outliers_flags_isolated_points():
    rng = np.random.default_rng(2)
    blob = rng.normal(0, 0.01, (500, 3))
    pts = np.concatenate([blob, [[1.0, 1.0, 1.0]]]).astype(np.float32)
    inl = statistical_outliers(pts, 16, 2.0)
    assert not inl[-1] and inl[:-1].mean() > 0.95


def test_main_cluster_picks_the_biggest():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 0.005, (300, 3))
    b = rng.normal(0.5, 0.005, (100, 3))
    got = main_cluster(np.concatenate([a, b]).astype(np.float32), 0.01, 5)
    assert len(got) == 300 and np.abs(got.mean(axis=0)).max() < 0.01


def test_main_cluster_keeps_pieces_within_join():
    """A piece 2 cm from the body (a handle cut off by dropouts) stays with `join` 3 cm;
    one 50 cm away does not."""
    rng = np.random.default_rng(3)
    body = rng.normal(0, 0.005, (300, 3))
    piece = rng.normal(0, 0.002, (40, 3)) + [0.035, 0.0, 0.0]
    far = rng.normal(0.5, 0.005, (100, 3))
    pts = np.concatenate([body, piece, far]).astype(np.float32)
    assert len(main_cluster(pts, 0.01, 5)) == 300
    assert len(main_cluster(pts, 0.01, 5, join=0.03)) == 340


def test_voxel_downsample_one_point_per_voxel():
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 0.1, (20000, 3)).astype(np.float32)
    ds = voxel_downsample(pts, 0.01)
    assert 900 <= len(ds) <= 1331
    two = np.repeat(np.array([[0, 0, 0], [0.05, 0, 0]], np.float32), 50, axis=0)
    assert len(voxel_downsample(two, 0.01)) == 2


def test_object_cloud_is_in_world_frame():
    depth = np.full((48, 64), 1.0, dtype=np.float32)
    mask = np.zeros_like(depth, dtype=bool)
    mask[20:28, 28:36] = True
    T = np.eye(4)
    T[:3, 3] = (1.0, 2.0, 3.0)
    raw, clean = object_cloud(depth, K, mask, T, None, CloudConfig(voxel=0.0, min_points=1))
    assert np.allclose(raw[:, 2], 4.0)
    assert np.allclose(raw, transform_points(T, backproject(depth, K, mask)))
    assert len(clean) > 0
