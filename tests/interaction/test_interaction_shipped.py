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
    """On 30 random instances (1 sd in every latent) of each category, the ranked
    shipped grasps give a collision-free one nearly always, and every demo is often
    collision-free on its own (a fallback such as the bottle's neck takes over where
    the main one is infeasible). Seeded per category, so adding a demo leaves the
    draws alone."""
    import zlib

    from warp.interaction import rank_grasps

    table = (UP, 0.0)
    demos = grasp_demos()
    for category in sorted({d.category for d in demos}):
        mine = [d for d in demos if d.category == category]
        rng = np.random.default_rng([0, zlib.crc32(category.encode())])
        m = models[category]
        sd = np.sqrt(np.asarray(m.pca_variances))
        best_free, free = 0, dict.fromkeys((d.name for d in mine), 0)
        for _ in range(30):
            latent = (rng.normal(size=sd.shape) * sd).astype(np.float32)
            fit = canonical_fit(m, latent=latent)
            ranked = rank_grasps(mine, fit, gripper, table=table)
            for g in ranked:
                assert np.isfinite(g.T_world_gripper).all() and 0 <= g.width <= gripper.max_width
                free[g.demo] += g.collision_free
            best_free += ranked[0].collision_free
        assert best_free >= 27, f"{category}: a collision-free grasp for only {best_free}/30"
        for name, n in free.items():
            assert n >= 12, f"{name}: only {n}/30 transfers collision-free"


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
    (resting tasks from 1.5 cm, the hang from 5 mm, here without the hung release); an
    explicit `lift` overrides it."""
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


def test_bottle_too_wide_for_the_fingers_is_taken_by_the_neck(models, gripper) -> None:
    """The fit says the body fits between the fingers; the observed points say it is
    wider than the gripper opens (a single view undercuts widths): the body grasp is
    infeasible and the neck grasp (priority 1, the fallback) comes first. Seen as
    narrow as it is fitted, the body grasp (priority 0) wins."""
    from warp.interaction import rank_grasps

    fit = canonical_fit(models["bottle"])
    demos = [d for d in grasp_demos() if d.category == "bottle"]
    assert {d.name for d in demos} >= {"bottle_body", "bottle_neck"}
    mesh = fit.mesh("world")
    pts = np.asarray(mesh.sample(20000), np.float32)
    table = (UP, 0.0)
    narrow = rank_grasps(demos, fit, gripper, cloud=pts, table=table)
    assert narrow[0].demo == "bottle_body" and narrow[0].collision_free
    wide = pts.copy()
    wide[:, :2] *= 0.088 / float(np.ptp(pts[:, 1]))  # 8.8 cm across: wider than 8 cm
    # the points between the fingers of the body grasp now span more than the stroke
    ranked = rank_grasps(demos, fit, gripper, cloud=wide, table=table)
    body = next(g for g in ranked if g.demo == "bottle_body")
    assert not body.collision_free
    assert ranked[0].demo == "bottle_neck" and ranked[0].collision_free


def test_observed_width_ignores_points_away_from_the_object(models, gripper) -> None:
    from warp.interaction.grasp import gripper_geometry, observed_width

    fit = canonical_fit(models["bottle"])
    body = next(d for d in grasp_demos() if d.name == "bottle_body")
    g = body.transfer(fit, gripper)
    geo = gripper_geometry(gripper)
    pts = np.asarray(fit.mesh("world").sample(20000), np.float32)
    w = observed_width(geo, g.T_world_gripper, pts, fit.points)
    assert abs(w - g.width) < 0.006  # the fitted body, seen all round
    far = np.array([[0.0, 0.0, 0.0]]) + g.T_world_gripper[:3, 1] * 0.039  # a neighbour's point
    far = far + g.T_world_gripper[:3, 3]
    assert observed_width(geo, g.T_world_gripper, np.vstack([pts, far]), fit.points) == w
    assert observed_width(geo, g.T_world_gripper, pts[:1], fit.points) == 0.0


def test_observed_diameter_of_a_round_object_from_one_side(models, gripper) -> None:
    """Half a bottle seen (the side away from the fingers' closing axis): its slice
    still spans the full diameter, which bounds the width across the fingers."""
    from warp.interaction.grasp import gripper_geometry, observed_diameter

    fit = canonical_fit(models["bottle"])
    body = next(d for d in grasp_demos() if d.name == "bottle_body")
    g = body.transfer(fit, gripper)
    pts = np.asarray(fit.mesh("world").sample(20000), np.float32)
    seen = pts[pts[:, 0] > 0.0]  # one half, split across the closing axis (y)
    geo = gripper_geometry(gripper)
    d = observed_diameter(geo, g.T_world_gripper, seen, fit)
    assert abs(d - g.width) < 0.006
    # a neighbour's points at the pads' height, 2 radii from the axis, do not count
    z = float(np.median(seen[np.abs(seen[:, 2] - g.T_world_gripper[2, 3]) < 0.005, 2]))
    neighbour = np.array([[2.0 * g.width, 0.0, z], [0.0, -2.0 * g.width, z]], np.float32)
    assert observed_diameter(geo, g.T_world_gripper, np.vstack([seen, neighbour]), fit) == d
    assert observed_diameter(geo, g.T_world_gripper, seen[:2], fit) == 0.0


def test_round_width_bound_only_for_grasps_around_the_axis(models, gripper) -> None:
    """A bottle's body grasp holds a whole round slice, a bowl's rim grasp pinches a
    wall: only the first takes the slice's diameter as the width across the fingers,
    so a bowl seen all round still gets its rim grasp."""
    from warp.interaction import rank_grasps
    from warp.interaction.grasp import _encloses_axis, gripper_geometry

    geo = gripper_geometry(gripper)
    for name, category, around in (("bottle_body", "bottle", True), ("bowl_rim", "bowl", False)):
        fit = canonical_fit(models[category])
        demo = next(d for d in grasp_demos() if d.name == name)
        assert demo.metadata["round"] is True
        g = demo.transfer(fit, gripper)
        assert _encloses_axis(geo, g.T_world_gripper, fit, g.width) is around
    bowl = canonical_fit(models["bowl"])
    pts = np.asarray(bowl.mesh("world").sample(20000), np.float32)
    ranked = rank_grasps(grasp_demos(), bowl, gripper, cloud=pts, table=(UP, 0.0))
    assert ranked[0].demo == "bowl_rim" and ranked[0].collision_free
