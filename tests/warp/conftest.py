"""Fixtures for the warp core tests: small procedural models and partial views."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from warp.learn import LearnConfig, learn_category
from warp.procedural import make_mesh

SMALL_LEARN = LearnConfig(
    n_surface_samples=2000, n_target_points=600, cpd_max_iterations=40, cpd_n_control=600
)


@pytest.fixture(scope="session")
def mug_meshes() -> list[trimesh.Trimesh]:
    """Five procedural mugs (metres, Z up, handle along +x)."""
    return [make_mesh("mug", seed=s) for s in range(5)]


@pytest.fixture(scope="session")
def small_mug_model(mug_meshes):
    """A quickly learned mug model (small clouds) from four procedural mugs."""
    return learn_category(
        mug_meshes[:4], category="mug", seed=0, progress=False, config=SMALL_LEARN
    )


@pytest.fixture()
def posed_view():
    """Factory: (posed mesh, T_world_object, camera centre, partial cloud) for a mesh."""
    from warp.fit_views import render_partial_cloud

    def make(mesh, yaw=0.7, t=(0.1, -0.05, 0.0), camera=(0.45, 0.15, 0.3), seed=0):
        T = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
        T[:3, 3] = t
        posed = mesh.copy()
        posed.apply_transform(T)
        cam = np.asarray(camera, dtype=np.float64)
        target = np.asarray(t) + [0, 0, 0.5 * mesh.extents[2]]
        pts = render_partial_cloud(posed, cam, target, n_points=1500, noise=0.001, seed=seed)
        return posed, T, cam, pts

    return make
