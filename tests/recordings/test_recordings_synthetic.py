"""The synthetic tabletop renderer: geometry, ground truth, noise, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from recordings.synthetic import (
    CameraConfig,
    SceneObject,
    look_at,
    place_on_table,
    render_tabletop,
)


def _objects():
    box = trimesh.creation.box(extents=(0.08, 0.06, 0.10))
    box.apply_translation((0, 0, 0.05))
    cyl = trimesh.creation.cylinder(radius=0.04, height=0.12)
    cyl.apply_translation((0, 0, 0.06))
    return place_on_table([("box", box), ("bottle", cyl)], seed=3)


def _backproject(frame, mask):
    v, u = np.nonzero(mask)
    z = frame.depth[v, u].astype(np.float64)
    K = frame.K
    pts = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], 1)
    T = frame.T_world_camera
    return pts @ T[:3, :3].T + T[:3, 3]


def test_look_at_is_opencv():
    T = look_at((1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(T[:3, 2], [-1, 0, 0])  # z forward
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1])  # y down
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_noiseless_render_geometry_and_ground_truth():
    objs = _objects()
    frames = render_tabletop(objs, n_frames=2, width=160, height=120, seed=1, noise=False)
    assert len(frames) == 2
    f = frames[0]
    assert f.color.shape == (120, 160, 3) and f.depth.dtype == np.float32
    gt = f.ground_truth
    assert gt.labels == ("box", "bottle") and gt.ids == ("box_0", "bottle_0")
    table = (gt.instance_mask == 0) & (f.depth > 0)
    pts = _backproject(f, table)
    on_top = np.abs(pts[:, 2]) < 1e-3
    assert on_top.mean() > 0.5  # most background pixels are the table top, z = 0
    for k, obj in enumerate(objs, start=1):
        m = gt.instance_mask == k
        assert m.sum() > 30
        local = (_backproject(f, m) - obj.T_world_object[:3, 3]) @ obj.T_world_object[:3, :3]
        # visible surface points lie on the mesh surface
        _, dist, _ = trimesh.proximity.closest_point(obj.mesh, local)
        assert np.percentile(dist, 95) < 2e-3
        np.testing.assert_allclose(gt.poses[k - 1], obj.T_world_object)
    # camera moves between frames, looking down at 30..60 degrees
    assert not np.allclose(frames[0].T_world_camera, frames[1].T_world_camera)
    for fr in frames:
        z_axis = fr.T_world_camera[:3, 2]
        elevation = np.degrees(np.arcsin(-z_axis[2]))
        assert 30 <= elevation <= 60
        assert 0.6 <= np.linalg.norm(fr.T_world_camera[:3, 3] - CameraConfig().target) <= 0.9


def test_noise_model_and_determinism():
    objs = _objects()
    clean = render_tabletop(objs, width=160, height=120, seed=5, noise=False)[0]
    a = render_tabletop(objs, width=160, height=120, seed=5, noise=True)[0]
    b = render_tabletop(objs, width=160, height=120, seed=5, noise=True)[0]
    c = render_tabletop(objs, width=160, height=120, seed=6, noise=True)[0]
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.color, b.color)
    assert not np.array_equal(a.depth, c.depth)
    both = (a.depth > 0) & (clean.depth > 0)
    err = a.depth[both] - clean.depth[both]
    assert 0.0002 < np.std(err) < 0.005  # ~ k z^2 at ~0.8 m, plus mm quantisation
    assert np.allclose(a.depth[both] * 1000, np.round(a.depth[both] * 1000), atol=1e-3)
    dropped = (clean.depth > 0) & (a.depth == 0)
    assert dropped.sum() > 0  # edge dropouts and holes
    np.testing.assert_array_equal(a.ground_truth.instance_mask, clean.ground_truth.instance_mask)


def test_place_on_table_no_overlap():
    meshes = [("c", trimesh.creation.cylinder(radius=0.05, height=0.1)) for _ in range(6)]
    objs = place_on_table(meshes, seed=0)
    assert [o.id for o in objs] == [f"c_{k}" for k in range(6)]
    xy = np.array([o.T_world_object[:2, 3] for o in objs])
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(6)
    assert d.min() >= 0.1
    for o in objs:  # resting on the table
        placed = o.mesh.copy().apply_transform(o.T_world_object)
        assert placed.bounds[0, 2] == pytest.approx(0.0, abs=1e-9)
    again = place_on_table(meshes, seed=0)
    for a, b in zip(objs, again, strict=True):
        np.testing.assert_array_equal(a.T_world_object, b.T_world_object)


def test_scene_object_scale():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    box.apply_translation((0, 0, 0.05))
    T = np.eye(4)
    obj = SceneObject("b", "box", box, T, scale=(1.0, 1.0, 2.0))
    f = render_tabletop(
        [obj], width=160, height=120, seed=0, noise=False, camera=CameraConfig(azimuth_deg=0.0)
    )[0]
    top = _backproject(f, f.ground_truth.instance_mask == 1)[:, 2].max()
    assert top == pytest.approx(0.2, abs=2e-3)
