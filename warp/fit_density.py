"""Observed points weighted by the surface they stand for (default preset, round models).

A depth camera samples a surface evenly in its image, not on the surface: a side seen
at a grazing angle gets a few points per square centimetre where the side facing the
camera gets many. An unweighted one-sided Chamfer then follows the front, and a solid of
revolution can shrink its radius and move towards the camera while the few grazing
points pay little (the benchmark's bottles came out too thin). Weighting each observed
point by the area around it (its squared distance to the k-th nearest observed point)
counts the seen surface evenly (benchmarks/README.md, shape accuracy).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from warp.errors import WarpError

# Neighbours that measure a point's area, and the most (and 1 / the least) weight a point
# may get against the median, so that a few isolated points (outliers, a thin part seen
# edge on) do not carry the fit; chosen on bottles and bowls (benchmarks/README.md).
NEIGHBOURS = 6
CLIP = 10.0


def area_weights(points: np.ndarray, k: int = NEIGHBOURS, clip: float = CLIP) -> np.ndarray:
    """(N,) float32 weights, mean 1: each observed point's share of the seen surface, as its
    squared distance to its `k`-th nearest neighbour, clipped to [1/clip, clip] times the
    median. Fewer than two points get weight 1."""
    if k < 1:
        raise WarpError(f"area weights need k >= 1 neighbours, got {k}")
    if not clip >= 1.0:
        raise WarpError(f"area weight clip must be >= 1, got {clip}")
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if n < 2:
        return np.ones(n, dtype=np.float32)
    k = min(k, n - 1)
    d = cKDTree(pts).query(pts, k=k + 1)[0][:, -1]
    area = d * d
    med = float(np.median(area))
    if not med > 0:  # most points duplicated: nothing to weigh by
        return np.ones(n, dtype=np.float32)
    w = np.clip(area / med, 1.0 / clip, clip)
    return (w / w.mean()).astype(np.float32)
