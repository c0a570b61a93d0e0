"""`benchmarks/physics_bench.py --views all`: the method sees each object's whole surface
instead of one rendered view, on the same objects and poses, to measure what perception
costs; runs with other views do not combine."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from warp.procedural import make_mesh


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """A mesh folder like ../shared/data/meshes holding one tree."""
    root = tmp_path_factory.mktemp("meshes")
    (root / "tree_simple").mkdir()
    make_mesh("tree", seed=4, n_branches=1, base=False).export(root / "tree_simple" / "0.stl")
    (root / "mug").mkdir()
    make_mesh("mug", seed=3).export(root / "mug" / "m.obj")
    return root


def _context(physics_bench, meshes, views: str):
    args = physics_bench.parse(
        ["--meshes", str(meshes), "--tasks", "mug_on_tree", "--grasp", "", "--views", views]
    )
    return physics_bench.Context(args)


def test_all_views_see_the_whole_surface_of_the_same_draw(physics_bench, meshes) -> None:
    single = _context(physics_bench, meshes, "single")
    every = _context(physics_bench, meshes, "all")
    mesh = make_mesh("mug", seed=3)
    T = physics_bench.resting_pose(mesh, np.eye(3), (0.1, -0.2))
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    seen, cam = single.perceive(mesh, T, rng_a, 0)
    whole, none = every.perceive(mesh, T, rng_b, 0)
    # the view is drawn either way: the trial's later draws stay the same
    assert rng_a.integers(2**31) == rng_b.integers(2**31)
    assert cam is not None and none is None
    assert whole.dtype == np.float32 and whole.shape[1] == 3
    # one view covers the side facing its camera; all views cover the whole surface
    world = mesh.copy()
    world.apply_transform(T)
    truth, _ = trimesh.sample.sample_surface(world, 3000, seed=1)
    truth = truth[truth[:, 2] > 0.005]

    def covered(cloud):
        return float(np.mean(cKDTree(cloud).query(truth)[0] < 0.004))

    assert covered(seen) < 0.7
    assert covered(whole) > 0.95
    # on the true surface, above the table, with no noise
    assert whole[:, 2].min() > 0.0
    assert np.abs(world.nearest.signed_distance(whole[::20])).max() < 1e-4


def test_runs_with_other_views_do_not_combine(physics_bench, tmp_path) -> None:
    def run(name, views):
        cfg = {"seed": 3, "trials": 2, "judge": "both", "conditions": ["upright"]}
        if views is not None:
            cfg["views"] = views
        path = tmp_path / f"{name}.json"
        path.write_text(
            json.dumps(
                {
                    "format": physics_bench.FORMAT,
                    "placement": {name: {"trials": 2, "upright": 1.0}},
                    "grasp": {},
                    "config": cfg,
                    "seconds": 1.0,
                    "records": [],
                }
            )
        )
        return path

    # a run from before --views existed saw single views
    assert physics_bench.combine([run("a", None), run("b", "single")])["placement"].keys() == {
        "a",
        "b",
    }
    with pytest.raises(SystemExit, match="another views"):
        physics_bench.combine([run("c", "single"), run("d", "all")])
