"""Settings of the RGB-D scene geometry: how object clouds are cleaned, how the table is found.

Plain frozen dataclasses (no numpy), so that the command line can read their defaults
without importing the geometry.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CloudConfig:
    """How object clouds are extracted and cleaned (metres)."""

    min_depth: float = 0.1
    max_depth: float = 3.0
    outlier_neighbors: int = 16
    outlier_std: float = 2.0
    dbscan_eps: float = 0.012
    dbscan_min_points: int = 8
    dbscan_join: float = 0.0  # clusters this close to the largest stay too (0: only the largest)
    voxel: float = 0.004
    table_margin: float = 0.006  # points lower than this above the table are table points
    min_points: int = 30  # fewer cleaned points than this: the object cannot be fitted
    max_points: int = 2500  # cleaned clouds are randomly thinned to at most this many
    fuse_views: bool = True  # add the frame's other cameras' points to each object's cloud


@dataclass(frozen=True)
class TableConfig:
    """RANSAC plane search (metres)."""

    distance: float = 0.008  # inlier distance to the plane
    iterations: int = 1500  # hypotheses; fewer let the plane of a narrow table wander by ~0.5 deg
    voxel: float = 0.01  # the scene is downsampled to this before RANSAC
    max_points: int = 30000
    max_planes: int = 4  # candidate planes peeled off the scene, largest first
    min_inlier_fraction: float = 0.05  # of the downsampled scene, for a plane to count
    nearer_fraction: float = 0.1  # a nearer parallel plane wins with this share of the best's
    # inliers
    min_rise: float = 0.3  # ... and this far above it: nearer, it is the tops of objects on it
    parallel_deg: float = 15.0  # planes this close in angle are "the same orientation"
    max_tilt_deg: float = 65.0  # table normal vs. `_reference_up`
    min_depth: float = 0.1
    max_depth: float = 3.0
