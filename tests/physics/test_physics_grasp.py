"""Grasp check in real pybullet: good hand-made grasps hold, misplaced ones do not."""

from __future__ import annotations

import numpy as np
import pytest

from warp.gripper import panda
from warp.physics import check_grasp
from warp.procedural import BoxParams, build


@pytest.fixture(scope="module")
def box():
    """The default procedural open box: 18 x 15 x 9 cm, 5 mm walls, centred in x, y."""
    return build(BoxParams())


def _wall_grasp(box, top_down, dy: float = 0.0):
    """Tool point 1.5 cm below the rim in the middle of the +y wall, fingers across it."""
    p = BoxParams()
    y = p.width / 2 - p.wall / 2 + dy
    return top_down([0.0, y, p.height - 0.015])


def test_wall_grasp_on_box_holds(box, top_down, grasp_config):
    out = check_grasp(box, np.eye(4), panda(), _wall_grasp(box, top_down), 0.005, grasp_config)
    assert out.success, out
    assert out.rise == pytest.approx(grasp_config.lift, abs=0.02)
    assert out.touching_finger


def test_grasp_beside_the_box_drops(box, top_down, grasp_config):
    out = check_grasp(
        box, np.eye(4), panda(), _wall_grasp(box, top_down, dy=0.08), 0.005, grasp_config
    )
    assert not out.success
    assert out.reason == "dropped"
    assert out.rise < 0.01


def test_gripper_inside_the_wall_is_a_collision(box, top_down, grasp_config):
    """Palm pushed 3 cm down into the wall: refused before any step."""
    T = _wall_grasp(box, top_down)
    T[2, 3] -= 0.045
    out = check_grasp(box, np.eye(4), panda(), T, 0.005, grasp_config)
    assert not out.success
    assert out.reason == "collision"
    assert out.penetration > grasp_config.max_penetration


def test_grasp_check_is_deterministic(box, top_down, grasp_config):
    T = _wall_grasp(box, top_down)
    a = check_grasp(box, np.eye(4), panda(), T, 0.005, grasp_config, seed=3)
    b = check_grasp(box, np.eye(4), panda(), T, 0.005, grasp_config, seed=3)
    assert a == b


def _mug_axis(mug) -> np.ndarray:
    """The body axis (x, y) of a bounding-box-centred mug: the centre of its floor."""
    v = np.asarray(mug.vertices)
    return v[v[:, 2] < 1e-6][:, :2].mean(0)


@pytest.mark.slow
def test_rim_grasp_on_mug_holds_and_beside_it_drops(mug, top_down, grasp_config):
    """One finger inside, one outside the rim opposite the handle; then the same 8 cm off."""
    from warp.procedural import MugParams

    p = MugParams()
    ax, ay = _mug_axis(mug)
    rim = [ax - (p.radius - p.wall / 2), ay, p.height - 0.015]
    T = top_down(rim, along_x=True)
    T_mug = np.eye(4)
    T_mug[:2, 3] = [0.1, -0.05]  # anywhere on the table
    T_world = T_mug @ T
    out = check_grasp(mug, T_mug, panda(), T_world, p.wall, grasp_config)
    assert out.success, out
    T_off = T_world.copy()
    T_off[0, 3] -= 0.08
    miss = check_grasp(mug, T_mug, panda(), T_off, p.wall, grasp_config)
    assert not miss.success
    assert miss.reason == "dropped"


def _tippy_bottle():
    """A 4 cm x 18 cm cylinder on a 1 cm wide, 1.5 cm tall foot, posed 12 degrees off
    vertical (top away from +x): alone on the table it falls over in 0.4 s."""
    import trimesh

    body = trimesh.creation.cylinder(radius=0.02, height=0.18, sections=32)
    body.apply_translation([0, 0, 0.09 + 0.015])
    foot = trimesh.creation.cylinder(radius=0.005, height=0.016, sections=16)
    foot.apply_translation([0, 0, 0.008])
    mesh = trimesh.util.concatenate([body, foot])
    T = trimesh.transformations.rotation_matrix(np.radians(-12.0), [0, 1, 0])
    T[2, 3] = -float((mesh.vertices @ T[:3, :3].T)[:, 2].min())  # resting on z = 0
    return mesh, T


def test_object_held_until_the_fingers_close(grasp_config):
    """A good side grasp of an object that cannot stand: held where it stands until
    the fingers close, it is judged on the grasp; unheld it tips over first."""
    import dataclasses

    bottle, T_obj = _tippy_bottle()
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])  # approach -x
    T[:3, 3] = T_obj[:3, :3] @ [0.0, 0.0, 0.08] + T_obj[:3, 3]  # on the axis, 8 cm up
    held = check_grasp(bottle, T_obj, panda(), T, 0.04, grasp_config, opening=0.07)
    assert held.success, held
    loose = dataclasses.replace(grasp_config, hold_force=0.0)
    out = check_grasp(bottle, T_obj, panda(), T, 0.04, loose, opening=0.07)
    assert not out.success and out.rise < 0.0
