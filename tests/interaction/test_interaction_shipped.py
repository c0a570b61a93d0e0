"""Shipped demos (warp/demos/) and the real category models and fits they work with."""

from __future__ import annotations

import numpy as np
import pytest

from warp.build_demos import GRASPS, PLACEMENTS, model_fingerprint, rim_pose
from warp.interaction import (
    GraspDemo,
    PlaceDemo,
    close_fingers,
    grasp_demos,
    load_demos,
    place_demos,
)
from warp.interaction.common import inverse
from warp.interaction.fits import canonical_fit, fit_object, object_points

UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def gripper():
    from warp.gripper import panda

    return panda()


@pytest.fixture(scope="module")
def models():
    from warp.model import load_model

    cats = {s.category for s in GRASPS} | {c for p in PLACEMENTS for c in (p.child, p.parent)}
    return {c: load_model(c) for c in sorted(cats)}


def test_every_shipped_demo_loads_and_matches_its_model(models) -> None:
    demos = load_demos()
    names = {d.name for d in demos}
    assert {s.name for s in GRASPS} | {p.name for p in PLACEMENTS} <= names
    for d in demos:
        if isinstance(d, GraspDemo):
            assert d.metadata["model_fingerprint"] == model_fingerprint(models[d.category]), (
                f"{d.name}: made for another {d.category} model; run `make demos`"
            )
        else:
            assert d.metadata["child_model_fingerprint"] == model_fingerprint(
                models[d.child_category]
            )
            assert d.metadata["parent_model_fingerprint"] == model_fingerprint(
                models[d.parent_category]
            )


def test_shipped_grasps_transfer_to_other_instances(models, gripper) -> None:
    rng = np.random.default_rng(0)
    table = (UP, 0.0)
    for demo in grasp_demos():
        m = models[demo.category]
        sd = np.sqrt(np.asarray(m.pca_variances))
        free = 0
        for _ in range(10):
            latent = (rng.normal(size=sd.shape) * sd).astype(np.float32)
            fit = canonical_fit(m, latent=latent)
            g = demo.transfer(fit, gripper, table=table)
            assert np.isfinite(g.T_world_gripper).all() and 0 <= g.width <= gripper.max_width
            free += g.collision_free
        assert free >= 7, f"{demo.name}: only {free}/10 transfers collision-free"


def test_shipped_placements_reproduce_themselves(models) -> None:
    for demo in place_demos():
        child = canonical_fit(models[demo.child_category])
        parent = canonical_fit(models[demo.parent_category])
        p = demo.transfer(child, parent, resolve=False, lift=0.0)
        np.testing.assert_allclose(p.T_parent_child[:3, 3], demo.T_parent_child[:3, 3], atol=3e-3)
        assert isinstance(demo, PlaceDemo) and demo.self_error < 0.01  # from a partial view


@pytest.mark.slow
def test_rim_grasp_on_fitted_procedural_mugs(models, gripper) -> None:
    """Demo on the fit of one procedural mug; transfer to the fit of a larger, differently
    shaped one; the fingers, closed on the *true* mesh of the new mug, meet its rim."""
    from warp.procedural import make_mesh

    model = models["mug"]
    mesh_a = make_mesh("mug", seed=3)
    mesh_b = make_mesh("mug", seed=11)
    mesh_b.apply_scale(1.2)  # larger, and a different random shape
    T_b = np.eye(4)
    T_b[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T_b[:3, 3] = (0.3, -0.1, 0.0)
    mesh_b.apply_transform(T_b)
    fit_a = fit_object(model, object_points(mesh_a, seed=0), seed=0)
    fit_b = fit_object(model, object_points(mesh_b, seed=1), seed=1)

    T_demo = rim_pose(fit_a, gripper, 0.04)  # in fit A's object frame
    demo = GraspDemo.from_fit(fit_a, gripper, fit_a.T_world_object @ T_demo, 0.04)
    grasp = demo.transfer(fit_b, gripper, table=(UP, 0.0))
    assert grasp.T_world_gripper[:3, 2] @ UP < -0.9

    true_g = mesh_b.copy()
    true_g.apply_transform(inverse(grasp.T_world_gripper))
    _, _, closed, side = close_fingers(true_g, gripper, min(gripper.max_width, grasp.width + 0.02))
    _, dist, _ = true_g.nearest.on_surface(closed)
    touch = dist < 0.002
    assert (touch & (side == 1)).any() and (touch & (side == -1)).any()
    world = closed[touch] @ grasp.T_world_gripper[:3, :3].T + grasp.T_world_gripper[:3, 3]
    top = float(mesh_b.vertices[:, 2].max())
    assert world[:, 2].min() > top - 0.035, "fingers close below the rim"


def test_shipped_placements_carry_their_release_height(models) -> None:
    """`transfer()` releases the child at the demo's own height above the Kabsch pose
    (resting tasks from 1.5 cm, the hang from 5 mm); an explicit `lift` overrides it."""
    from warp.build_demos import PLACEMENTS

    lifts = {p.name: p.release_lift for p in PLACEMENTS}
    for demo in place_demos():
        assert demo.metadata["release_lift"] == lifts[demo.name]
        child = canonical_fit(models[demo.child_category])
        parent = canonical_fit(models[demo.parent_category], shapes_pose())
        base = demo.transfer(child, parent, resolve=False, lift=0.0).T_world_child
        own = demo.transfer(child, parent, resolve=False).T_world_child
        up = parent.T_world_object[:3, 2]
        assert np.allclose(own[:3, 3] - base[:3, 3], lifts[demo.name] * up, atol=1e-9)
        forced = demo.transfer(child, parent, resolve=False, lift=0.03).T_world_child
        assert np.allclose(forced[:3, 3] - base[:3, 3], 0.03 * up, atol=1e-9)
    assert lifts["bowl_on_mug"] > lifts["mug_on_tree"]


def shapes_pose() -> np.ndarray:
    """A tilted parent pose, so "up" is the parent's axis and not the world's."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xz", [0.3, 1.1]).as_matrix()
    T[:3, 3] = (0.2, -0.1, 0.05)
    return T
