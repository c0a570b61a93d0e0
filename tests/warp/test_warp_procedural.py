"""Procedural category shapes: determinism, watertight solids, canonical frame, sizes, openings."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from warp.errors import WarpError
from warp.procedural import (
    CATEGORIES,
    PARAMS,
    MugParams,
    RackParams,
    TreeParams,
    build,
    make_mesh,
    sample_params,
)

SEEDS = range(4)


def _first_hit(mesh: trimesh.Trimesh, origin, direction) -> np.ndarray | None:
    loc, ray_idx, _ = mesh.ray.intersects_location(
        np.asarray([origin], float), np.asarray([direction], float), multiple_hits=True
    )
    if len(loc) == 0:
        return None
    d = (loc - np.asarray(origin)) @ np.asarray(direction, float)
    return loc[np.argmin(d)]


def test_category_list_matches_params():
    assert CATEGORIES == ("mug", "cup", "bowl", "bottle", "box", "tree", "rack")
    assert set(PARAMS) == set(CATEGORIES)


@pytest.mark.parametrize("category", CATEGORIES)
def test_same_seed_same_mesh_other_seed_other_mesh(category):
    a = make_mesh(category, seed=5)
    b = make_mesh(category, seed=5)
    c = make_mesh(category, seed=6)
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.faces, b.faces)
    assert a.vertices.shape != c.vertices.shape or not np.allclose(a.vertices, c.vertices)


@pytest.mark.parametrize("category", CATEGORIES)
def test_watertight_solid_resting_on_z0_centred(category):
    for seed in SEEDS:
        mesh = make_mesh(category, seed=seed)
        assert mesh.is_watertight, (category, seed)
        assert mesh.is_volume, (category, seed)
        assert mesh.volume > 1e-5, (category, seed)  # > 10 cm^3
        lo, hi = mesh.bounds
        assert lo[2] == pytest.approx(0.0, abs=1e-9)
        assert (lo[:2] + hi[:2]) / 2 == pytest.approx([0.0, 0.0], abs=1e-9)


def test_realistic_sizes():
    for seed in range(10):
        mug = make_mesh("mug", seed=seed)
        assert 0.08 <= mug.extents[2] <= 0.12
        cup = make_mesh("cup", seed=seed)
        assert 0.07 <= cup.extents[2] <= 0.12
        bowl = make_mesh("bowl", seed=seed)
        assert 0.12 <= bowl.extents[0] <= 0.20
        assert bowl.extents[2] < bowl.extents[0]
        bottle = make_mesh("bottle", seed=seed)
        assert 0.15 <= bottle.extents[2] <= 0.30
        tree = make_mesh("tree", seed=seed)
        assert 0.25 <= tree.extents[2] <= 0.40
        rack = make_mesh("rack", seed=seed)
        assert 0.14 <= rack.extents[2] <= 0.26
        box = sample_params("box", seed)
        # Inner plan room for the widest bottle (diameter 9 cm) with a margin.
        assert min(box.length, box.width) - 2 * box.wall > 0.1


@pytest.mark.parametrize("category", ["mug", "cup", "bowl"])
def test_vessels_are_open_with_a_floor(category):
    """A ray down the axis enters through the opening and first meets the floor."""
    for seed in SEEDS:
        p = sample_params(category, seed)
        mesh = build(p)
        lo, hi = mesh.bounds
        axis_x = lo[0] + max(p.radius, p.radius * (1 - p.taper)) if category == "mug" else 0.0
        hit = _first_hit(mesh, [axis_x, 0.0, hi[2] + 0.1], [0.0, 0.0, -1.0])
        assert hit is not None
        assert hit[2] == pytest.approx(p.base, abs=1e-3)
        # The walls are hollow: a point half-way up the axis is outside the solid.
        assert not mesh.contains([[axis_x, 0.0, hi[2] / 2]])[0]


def test_mug_handle_is_a_closed_loop_with_a_hole():
    for seed in range(6):
        p = sample_params("mug", seed)
        mesh = build(p)
        lo, _ = mesh.bounds
        shift = lo[0] + max(p.radius, p.radius * (1 - p.taper))  # body axis x in the mesh
        path = p.handle_path()
        zc = p.handle_z * p.height
        wall_x = p.body().r_out(zc) + shift
        outer_x = path[np.argmin(np.abs(path[:, 1] - zc)), 0] + shift
        hole_x = (wall_x + outer_x - p.handle_thickness) / 2
        assert outer_x - p.handle_thickness - wall_x > 0.009
        y0 = -0.2
        # Through the opening along y: nothing.
        assert _first_hit(mesh, [hole_x, y0, zc], [0, 1, 0]) is None, seed
        # The handle's outer side, top and bottom all close the loop around that opening.
        assert _first_hit(mesh, [outer_x, y0, zc], [0, 1, 0]) is not None
        assert _first_hit(mesh, [hole_x, 0.0, p.height + 0.05], [0, 0, -1])[2] > zc
        assert _first_hit(mesh, [hole_x, 0.0, -0.05], [0, 0, 1])[2] < zc
        # And the handle is on the +x side.
        assert outer_x > 0


def test_tree_branch_counts_and_tips():
    counts = {sample_params("tree", s).n_branches for s in range(30)}
    assert counts == {1, 2, 3}
    base = sample_params("tree", 0)
    volumes = []
    for n in (1, 2, 3):
        p = TreeParams(**{**base.__dict__, "n_branches": n})
        mesh = build(p)
        volumes.append(mesh.volume)
        shift = _post_axis(mesh, p)  # the x,y centring moved the post off the origin
        for _, tip in p.branch_segments():
            assert mesh.contains([tip + shift])[0]
    assert volumes[0] < volumes[1] < volumes[2]


def _post_axis(mesh: trimesh.Trimesh, p: TreeParams) -> np.ndarray:
    """Where the post axis ended up after x,y bounding-box centring (from the base disk)."""
    base = mesh.vertices[mesh.vertices[:, 2] < p.base_height * 0.5]
    centre = (base[:, :2].min(0) + base[:, :2].max(0)) / 2
    return np.array([centre[0], centre[1], 0.0])


def test_tree_branches_fit_through_mug_handles():
    """Every sampled branch is thinner than every sampled handle opening."""
    widest_branch = max(sample_params("tree", s).branch_radius for s in range(20))
    for s in range(20):
        p = sample_params("mug", s)
        opening = p.handle_reach * (1 - abs(p.handle_skew)) - p.handle_thickness - p.wall / 2
        assert opening > 2 * widest_branch + 0.002


def test_overrides_and_bad_parameters():
    tall = make_mesh("mug", seed=2, height=0.115)
    assert tall.extents[2] == pytest.approx(0.115, abs=1e-6)
    with pytest.raises(WarpError, match="unknown mug parameter"):
        make_mesh("mug", seed=0, colour=3)
    with pytest.raises(WarpError, match="unknown procedural category"):
        make_mesh("teapot")
    with pytest.raises(WarpError, match="handle opening too small"):
        MugParams(handle_reach=0.01)
    with pytest.raises(WarpError, match="radius must be > 0"):
        make_mesh("bowl", radius=-1.0)
    with pytest.raises(WarpError):
        TreeParams(n_branches=4)


def test_tree_styles_stands_and_posts():
    """Both families are drawn: stands with a round foot, and posts (round or square)
    that end flat at z = 0 with nothing wider than the post down there."""
    draws = [sample_params("tree", s) for s in range(40)]
    assert {p.base for p in draws} == {True, False}
    assert {p.square_post for p in draws if not p.base} == {True, False}
    for p in draws[:12]:
        mesh = build(p)
        assert mesh.is_watertight
        foot = mesh.section(plane_origin=[0, 0, 0.004], plane_normal=[0, 0, 1]).bounds
        width = foot[1][:2] - foot[0][:2]
        if p.base:
            assert width.min() == pytest.approx(2 * p.base_radius, rel=0.02)
        elif p.square_post:
            side = p.post_radius * np.sqrt(2.0)
            assert width == pytest.approx([side, side], abs=1e-4)  # faces along x and y
        else:
            assert width.max() == pytest.approx(2 * p.post_radius, rel=0.02)


def test_tree_first_branch_is_highest_and_posts_reach_far():
    for s in range(30):
        p = sample_params("tree", s)
        h = p.branch_height[: p.n_branches]
        assert h[0] == max(h)
        if not p.base:
            assert 0.35 * p.height <= p.branch_length[0] <= 0.55 * p.height


def _ray_hit(mesh, origin, direction) -> bool:
    locs, _, _ = mesh.ray.intersects_location([origin], [direction])
    return len(locs) > 0


def test_rack_peg_rises_along_x_through_the_post():
    """One peg, thinner than the post, crossing it and rising towards +x at the drawn
    elevation; nothing of it on the -x side but the short stub below the crossing."""
    for s in range(8):
        p = sample_params("rack", s)
        assert p.peg_radius < p.post_radius
        assert np.deg2rad(35) <= p.peg_elevation <= np.deg2rad(55)
        mesh = build(p)
        assert mesh.is_watertight
        v = mesh.vertices
        foot = v[v[:, 2] < 0.05 * p.height]
        post = 0.5 * (foot[:, :2].min(axis=0) + foot[:, :2].max(axis=0))
        a, b = p.peg_segment()
        tip = b + np.array([post[0], post[1], 0.0])
        # the highest point far out along +x is the peg's tip cap
        out = v[v[:, 0] - post[0] > p.post_radius + p.peg_radius]
        assert out[:, 0].max() == pytest.approx(tip[0] + p.peg_radius, abs=2e-3)
        # a ray across the peg halfway out meets it; one beside it does not
        mid = 0.5 * (a + b) + np.array([post[0], post[1], 0.0])
        if mid[0] - post[0] > p.post_radius + 2 * p.peg_radius:
            assert _ray_hit(mesh, mid + [0, -0.2, 0], [0, 1, 0])
            assert not _ray_hit(mesh, mid + [0, -0.2, 3 * p.peg_radius], [0, 1, 0])


def test_rack_refuses_impossible_parameters():
    with pytest.raises(WarpError, match="peg thicker than the post"):
        RackParams(peg_radius=0.02, post_radius=0.01)
    with pytest.raises(WarpError, match="reaches the table"):
        RackParams(peg_height=0.2, stub_length=0.2)
    with pytest.raises(WarpError, match="does not reach out"):
        RackParams(peg_length=0.01)
    with pytest.raises(WarpError, match="peg_elevation"):
        make_mesh("rack", seed=0, peg_elevation=1.5)
