"""Learning category models from procedural and (when present) ShapeNet meshes."""

import numpy as np
import pytest

from warp.errors import WarpError
from warp.learn import LearnConfig, chamfer, learn_category, load_training_mesh, sample_surface

TINY = LearnConfig(
    n_surface_samples=800, n_target_points=300, cpd_max_iterations=20, cpd_n_control=300
)


def test_learned_model_layout(small_mug_model, mug_meshes):
    m = small_mug_model
    ci = m.metadata["canonical_index"]
    verts = np.asarray(mug_meshes[ci].vertices, dtype=np.float32)
    if len(verts) == m.n_vertices:  # not decimated: rows are the mesh vertices
        assert np.allclose(m.canonical_points[: m.n_vertices], verts)
    assert m.n_points == m.n_vertices + 2000
    assert 1 <= m.n_components <= 3  # 3 warps (4 meshes, one canonical)
    assert m.faces.max() < m.n_vertices
    assert len(m.metadata["training"]) == 4


def test_warps_span_the_training_shapes(small_mug_model, mug_meshes):
    """Some latent reproduces each training mug better than the canonical shape does."""
    m = small_mug_model
    ci = m.metadata["canonical_index"]
    j = (ci + 1) % 4
    target = sample_surface(mug_meshes[j], 3000, 5)
    base = chamfer(m.canonical_points, target)
    # Project the true warp onto the PCA space: latent = components @ (disp - mean).
    from scipy.optimize import minimize

    def cost(v):
        return chamfer(m.warp_points(v)[::4], target)

    res = minimize(cost, np.zeros(m.n_components), method="Powell", options={"maxfev": 200})
    assert res.fun < 0.8 * base


def test_canonical_choices_and_determinism(mug_meshes):
    a = learn_category(mug_meshes[:3], category="mug", canonical=1, progress=False, config=TINY)
    assert a.metadata["canonical_index"] == 1 and a.metadata["canonical_selection"] == "index"
    b = learn_category(mug_meshes[:3], category="mug", canonical="1", progress=False, config=TINY)
    assert np.array_equal(a.pca_components, b.pca_components)
    c = learn_category(
        mug_meshes[:3], category="mug", canonical="exhaustive", progress=False, config=TINY
    )
    assert len(c.metadata["selection_costs"]) == 3
    assert c.metadata["canonical_index"] == int(np.argmin(c.metadata["selection_costs"]))


def test_bad_learning_inputs(mug_meshes):
    with pytest.raises(WarpError, match="at least 3"):
        learn_category(mug_meshes[:2], category="mug", progress=False)
    with pytest.raises(WarpError, match="canonical"):
        learn_category(mug_meshes[:3], category="mug", canonical="nonsense", progress=False)
    with pytest.raises(WarpError, match="out of range"):
        learn_category(mug_meshes[:3], category="mug", canonical=7, progress=False)


def test_load_training_mesh_axes_and_scale(tmp_path, mug_meshes):
    import trimesh

    m = mug_meshes[0].copy()
    # Store it Y up (as ShapeNet does), in centimetres.
    m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    m.apply_scale(100.0)
    path = tmp_path / "mug_y_up_cm.obj"
    m.export(path)
    back = load_training_mesh(path, up="y", scale=0.01)
    assert np.allclose(back.extents, mug_meshes[0].extents, atol=1e-4)
    assert abs(back.bounds[0, 2]) < 1e-9
    with pytest.raises(WarpError, match="not found"):
        load_training_mesh(tmp_path / "absent.obj")
    with pytest.raises(WarpError, match="up axis"):
        load_training_mesh(path, up="w")


@pytest.mark.slow
def test_learning_on_shapenet_mugs(shared_data):
    files = sorted((shared_data / "meshes" / "mug").glob("*.obj"))
    assert len(files) >= 3
    meshes = [load_training_mesh(f, up="y", scale=0.15) for f in files]
    for m in meshes:  # ~10 cm mugs, Z up, on the ground
        assert 0.05 < m.extents[2] < 0.15 and abs(m.bounds[0, 2]) < 1e-9
    model = learn_category(meshes, category="mug", names=[str(f) for f in files], progress=False)
    assert model.n_components == len(files) - 2  # 4 warps, centred: rank 3
    assert model.metadata["training"][0]["sha256_16"]
    # The mean warp moves the canonical towards the others.
    ci = model.metadata["canonical_index"]
    others = [sample_surface(meshes[i], 2000, 1) for i in range(len(meshes)) if i != ci]
    before = np.mean([chamfer(model.canonical_points, o) for o in others])
    after = np.mean([chamfer(model.warp_points(), o) for o in others])
    assert after < before


def _cylinder(radius: float, height: float):
    import trimesh

    from warp.learn import to_canonical_frame

    return to_canonical_frame(trimesh.creation.cylinder(radius=radius, height=height, sections=32))


def test_exhaustive_selection_passes_over_the_odd_one_out():
    """Four similar cylinders and a flat ring: warping the ring onto the cylinders
    leaves the largest Chamfer, so Alg. 3 never picks it; `canonical="auto"` follows
    `LearnConfig.canonical_selection`."""
    import dataclasses

    import trimesh

    from warp.learn import select_canonical, to_canonical_frame

    ring = to_canonical_frame(trimesh.creation.annulus(r_min=0.03, r_max=0.05, height=0.02))
    meshes = [_cylinder(0.04, 0.10), _cylinder(0.045, 0.11), ring, _cylinder(0.038, 0.095)]
    meshes.append(_cylinder(0.042, 0.10))
    clouds = [sample_surface(m, TINY.n_target_points, 17 * i) for i, m in enumerate(meshes)]
    ci, costs = select_canonical(clouds, "exhaustive", TINY, seed=0)
    assert ci != 2 and len(costs) == 5
    assert costs[2] > 1.5 * max(c for i, c in enumerate(costs) if i != 2)
    cfg = dataclasses.replace(TINY, canonical_selection="exhaustive")
    m = learn_category(meshes, category="can", progress=False, config=cfg)
    assert m.metadata["canonical_selection"] == "exhaustive"
    assert m.metadata["canonical_index"] == ci
    assert m.metadata["learn_config"]["canonical_selection"] == "exhaustive"
    with pytest.raises(WarpError, match="canonical selection"):
        bad = dataclasses.replace(TINY, canonical_selection="median")
        learn_category(meshes, category="can", progress=False, config=bad)


def test_the_canonical_joins_the_latent_space(mug_meshes):
    """With `include_canonical` n meshes give n - 1 components and some latent
    reproduces the canonical itself; without (the default), the n - 1 warps give n - 2."""
    from dataclasses import replace

    cfg = replace(TINY, include_canonical=True)
    with_c = learn_category(mug_meshes[:4], category="mug", seed=0, progress=False, config=cfg)
    assert with_c.n_components == 3
    mean = with_c.pca_mean.astype(np.float64)
    comps = with_c.pca_components.astype(np.float64)
    v = np.linalg.lstsq(comps.T, -mean, rcond=None)[0]  # latent of the zero displacement
    assert np.abs(with_c.warp_points(v.astype(np.float32)) - with_c.canonical_points).max() < 1e-4
    without = learn_category(mug_meshes[:4], category="mug", seed=0, progress=False, config=TINY)
    assert without.n_components == 2
