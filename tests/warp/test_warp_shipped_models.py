"""Shipped category models: one per procedural category, loadable, <= 5 MB; build determinism."""

from __future__ import annotations

import numpy as np
import pytest

from warp.build_models import MAX_MODEL_BYTES, build_all, build_category, training_seeds
from warp.errors import WarpError
from warp.learn import LearnConfig
from warp.model import MODELS_DIR, load_model, shipped_categories
from warp.procedural import CATEGORIES

# Tiny learning settings: enough to exercise the whole build path in a few seconds.
TINY = LearnConfig(
    n_surface_samples=300,
    n_target_points=200,
    max_vertices=300,
    cpd_n_eig=20,
    cpd_max_iterations=5,
    cpd_n_control=200,
)


@pytest.mark.parametrize("category", CATEGORIES)
def test_every_category_is_shipped_small_and_loads(category):
    path = MODELS_DIR / f"{category}.npz"
    assert path.is_file(), f"missing {path}: run `make models`"
    assert path.stat().st_size <= MAX_MODEL_BYTES
    model = load_model(category)
    assert model.category == category
    assert model.metadata["source"] == "warp.procedural"
    seeds = [p["seed"] for p in model.metadata["procedural_params"]]
    assert len(seeds) >= 10 and seeds == training_seeds(len(seeds), category=category)
    # The mean shape is a plausible object in metres, resting near z = 0.
    pts = model.warp_points(np.zeros(model.n_components, dtype=np.float32))
    extent = pts.max(0) - pts.min(0)
    assert 0.04 < extent.max() < 0.5
    assert abs(pts[:, 2].min()) < 0.01


def test_shipped_list_covers_the_categories():
    assert set(CATEGORIES) <= set(shipped_categories())


@pytest.mark.slow
def test_build_is_deterministic_and_writes_models(tmp_path):
    a = build_category("cup", n_instances=3, config=TINY)
    b = build_category("cup", n_instances=3, config=TINY)
    for name in ("canonical_points", "faces", "pca_mean", "pca_components", "pca_variances"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert [p["seed"] for p in a.metadata["procedural_params"]] == [1000, 1001, 1002]
    (path,) = build_all(["bowl"], tmp_path, n_instances=3, config=TINY, progress=False)
    assert path == tmp_path / "bowl.npz"
    assert load_model(path).category == "bowl"


def test_build_refuses_bad_requests(tmp_path):
    with pytest.raises(WarpError, match="unknown categories"):
        build_all(["teapot"], tmp_path, progress=False)
    with pytest.raises(WarpError, match=">= 3 instances"):
        build_category("mug", n_instances=2)


def test_tree_model_learns_from_one_branch_trees_only():
    from warp.procedural import sample_params

    seeds = training_seeds(10, category="tree")
    assert all(sample_params("tree", s).n_branches == 1 for s in seeds)
    assert seeds == sorted(seeds) and seeds[0] >= 1000
    assert training_seeds(4, category="mug") == [1000, 1001, 1002, 1003]
    meta = load_model("tree").metadata
    assert [p["seed"] for p in meta["procedural_params"]] == seeds
