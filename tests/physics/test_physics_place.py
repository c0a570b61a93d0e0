"""Placement check in real pybullet: a mug hung on a procedural tree stays; a mug in mid-air
falls to the table; a mug deep inside the tree is refused before release."""

from __future__ import annotations

import numpy as np
import pytest

from warp.physics import check_placement
from warp.procedural import BottleParams, BoxParams, build


@pytest.mark.slow
def test_mug_hung_on_branch_stays(mug, tree, hang_pose, place_config):
    tree_mesh, start, d, radius = tree
    out = check_placement(mug, hang_pose(mug, start, d), tree_mesh, np.eye(4), place_config)
    assert out.success, out
    assert out.reason == "ok"
    assert out.touching_parent and not out.touching_table
    assert out.penetration <= place_config.max_penetration


@pytest.mark.slow
def test_mug_in_mid_air_falls_to_table(mug, tree, hang_pose, place_config):
    tree_mesh, start, d, _ = tree
    T = hang_pose(mug, start, d, shift=(0.0, 0.25, 0.0))  # same height, 25 cm sideways
    out = check_placement(mug, T, tree_mesh, np.eye(4), place_config)
    assert not out.success
    assert out.reason == "fell to table"
    assert out.penetration == 0.0
    assert out.drop > 0.1


@pytest.mark.slow
def test_mug_hung_low_enough_to_reach_the_table_touches_it(mug, tree, hang_pose, place_config):
    """The same hang with the tree sunk until the mug's bottom is 1 mm above the table: it
    swings onto the table top while its handle stays on the branch, which fails as
    "touches table" (still on the tree), not "fell to table"."""
    tree_mesh, start, d, _ = tree
    T = hang_pose(mug, start, d)
    low = float((np.asarray(mug.vertices) @ T[2, :3] + T[2, 3]).min())
    sink = np.eye(4)
    sink[2, 3] = 0.001 - low
    out = check_placement(mug, sink @ T, tree_mesh, sink, place_config)
    assert not out.success
    assert out.reason == "touches table", out
    assert out.touching_parent and out.touching_table
    assert out.penetration <= place_config.max_penetration


@pytest.mark.slow
def test_mug_in_deep_penetration_is_refused(mug, tree, hang_pose, place_config):
    tree_mesh, start, d, _ = tree
    # the branch through the mug's wall instead of its handle: 3 cm along the hole axis
    # puts the body on the branch; moving the mug onto the post puts the post inside it
    side = np.cross(d, [0, 0, 1.0])
    through_wall = hang_pose(mug, start, d, shift=0.035 * side / np.linalg.norm(side))
    on_post = np.eye(4)
    on_post[:3, 3] = [start[0], start[1], 0.12]
    for T in (through_wall, on_post):
        out = check_placement(mug, T, tree_mesh, np.eye(4), place_config)
        assert not out.success
        assert out.reason == "penetration"
        assert out.penetration > place_config.max_penetration


@pytest.mark.slow
def test_bottle_in_container_stays_and_beside_it_falls(place_config):
    box, bottle = build(BoxParams()), build(BottleParams())
    p = BoxParams()
    inside = np.eye(4)
    inside[2, 3] = p.floor + 0.002  # standing on the floor, 2 mm drop
    out = check_placement(bottle, inside, box, np.eye(4), place_config)
    assert out.success, out
    beside = inside.copy()
    beside[0, 3] = p.length / 2 + 0.06
    miss = check_placement(bottle, beside, box, np.eye(4), place_config)
    assert not miss.success and miss.reason == "fell to table"


@pytest.mark.slow
def test_placement_check_is_deterministic(place_config):
    """A small bottle dropped a few mm onto the box floor; the same inputs replay exactly."""
    box = build(BoxParams(length=0.1, width=0.08, height=0.05))
    bottle = build(BottleParams())
    T = np.eye(4)
    T[2, 3] = 0.012
    a = check_placement(bottle, T, box, np.eye(4), place_config)
    b = check_placement(bottle, T, box, np.eye(4), place_config)
    assert a.reason == b.reason and a.drop == b.drop
    assert np.array_equal(a.T_world_child_final, b.T_world_child_final)


def test_container_with_the_table_as_floor_holds_its_bottle(place_config):
    """Four walls and a zero-thickness floor on the table top (like the R-NDF STL boxes):
    a bottle standing inside touches the table within the container's footprint."""
    import trimesh

    walls = []
    for size, centre in (
        ((0.16, 0.006, 0.08), (0.0, 0.06, 0.04)),
        ((0.16, 0.006, 0.08), (0.0, -0.06, 0.04)),
        ((0.006, 0.12, 0.08), (0.08, 0.0, 0.04)),
        ((0.006, 0.12, 0.08), (-0.08, 0.0, 0.04)),
    ):
        w = trimesh.creation.box(size)
        w.apply_translation(centre)
        walls.append(w)
    floor = trimesh.Trimesh(
        vertices=[[-0.08, -0.06, 0], [0.08, -0.06, 0], [0.08, 0.06, 0], [-0.08, 0.06, 0]],
        faces=[[0, 1, 2], [0, 2, 3]],
    )
    container = trimesh.util.concatenate([*walls, floor])
    bottle = build(BottleParams())
    T = np.eye(4)
    T[2, 3] = 0.001
    out = check_placement(bottle, T, container, np.eye(4), place_config)
    assert out.success, out
    T[0, 3] = 0.2  # outside the walls: on the table
    out = check_placement(bottle, T, container, np.eye(4), place_config)
    assert not out.success and out.reason == "fell to table"


@pytest.mark.slow
def test_hang_rule_judges_where_the_mug_rests(mug, tree, hang_pose, place_config):
    """With `min_support_height`, a mug resting on the tree's foot is "dropped" however
    little it fell, and a hung mug passes however far it swung (no `max_drop`)."""
    import dataclasses

    tree_mesh, start, d, _ = tree
    hang = dataclasses.replace(place_config, max_drop=None, min_support_height=0.15)
    out = check_placement(mug, hang_pose(mug, start, d), tree_mesh, np.eye(4), hang)
    assert out.success, out
    # standing on the round base beside the post (handle turned away), 2 mm above it:
    # it touches the tree only low down
    from warp.procedural import MugParams

    p = tree_mesh.vertices
    base_top = float(p[p[:, 2] < 0.03][:, 2].max())
    axis_x = mug.bounds[0][0] + MugParams().radius  # body axis in the mug frame
    on_foot = np.diag([-1.0, -1.0, 1.0, 1.0])  # 180 deg about z: handle along -x
    on_foot[:3, 3] = [start[0] - 0.062 + axis_x, start[1], base_top + 0.002]
    strict = check_placement(mug, on_foot, tree_mesh, np.eye(4), hang)
    assert strict.touching_parent and strict.drop < 0.01, strict
    assert not strict.success and strict.reason == "dropped"
    loose = check_placement(mug, on_foot, tree_mesh, np.eye(4), place_config)
    assert loose.success  # the default rule only looks at how far it fell


def test_watertight_parent_penetration_is_exact(place_config):
    """A cube sunk a known depth into a watertight block reads that depth (no hull
    inflation), and the reading decides the refusal at the threshold."""
    import trimesh

    block = trimesh.creation.box((0.1, 0.1, 0.1))
    block.apply_translation([0.0, 0.0, 0.05])  # resting on the table
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    cube.apply_translation([0.0, 0.0, 0.02])  # object frame: resting on z = 0
    assert block.is_watertight
    for depth in (0.003, 0.008):
        T = np.eye(4)
        T[2, 3] = 0.1 - depth
        out = check_placement(cube, T, block, np.eye(4), place_config)
        assert abs(out.penetration - depth) < 0.0005, (depth, out.penetration)
        assert (out.reason == "penetration") == (depth > place_config.max_penetration)


@pytest.mark.slow
def test_child_passes_through_table_when_its_collisions_are_off(mug, tree, hang_pose, place_config):
    """R-NDF's setting: a mug released in mid-air sinks through the table and is judged
    fallen; the hung mug still hangs."""
    import dataclasses

    cfg = dataclasses.replace(place_config, child_table_collision=False)
    tree_mesh, start, d, _ = tree
    hung = check_placement(mug, hang_pose(mug, start, d), tree_mesh, np.eye(4), cfg)
    assert hung.success, hung
    T = hang_pose(mug, start, d, shift=(0.0, 0.25, 0.0))
    out = check_placement(mug, T, tree_mesh, np.eye(4), cfg)
    assert out.reason == "fell to table"
    assert out.T_world_child_final[2, 3] < -0.05  # below the table top
