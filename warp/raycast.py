"""One open3d ray-casting scene per triangle mesh, for the inside / distance / ray queries
that the warp and interaction code make on fitted meshes, grippers and true meshes."""

from __future__ import annotations

from typing import Any

import numpy as np


def raycasting_scene(vertices: np.ndarray, faces: np.ndarray) -> Any:
    """An `open3d.t.geometry.RaycastingScene` holding one triangle mesh."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(faces, dtype=np.uint32)),
    )
    return scene


def occupied(scene: Any, points: np.ndarray) -> np.ndarray:
    """(N,) bool: which points lie inside the scene's mesh (ray parity, so exact for a
    closed mesh; ~20-80x cheaper than a signed distance)."""
    import open3d as o3d

    q = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
    return scene.compute_occupancy(q).numpy() > 0.5
