"""Fixtures for detector tests: RGB-D frames ray-cast (open3d) from trimesh primitives."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from recordings.frame import Frame, GroundTruth


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """`T_world_camera` of an OpenCV camera at `eye` looking at `target`."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def render(
    meshes: list[tuple[str, str, trimesh.Trimesh]],
    T_world_camera: np.ndarray,
    *,
    width: int = 320,
    height: int = 240,
    fx: float = 300.0,
    with_tf: bool = True,
) -> Frame:
    """Ray-cast (id, label, world mesh) triples plus a 1.2 x 0.8 m table top at z = 0."""
    import open3d as o3d

    table = trimesh.creation.box((1.2, 0.8, 0.04))
    table.apply_translation((0, 0, -0.02))
    scene = o3d.t.geometry.RaycastingScene()
    ids = []
    for mesh in [table] + [m for _, _, m in meshes]:
        ids.append(
            scene.add_triangles(
                o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
            )
        )
    K = np.array([[fx, 0, width / 2], [0, fx, height / 2], [0, 0, 1]], dtype=np.float64)
    T_cw = np.linalg.inv(T_world_camera)
    rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        o3d.core.Tensor(K), o3d.core.Tensor(T_cw), width, height
    )
    ans = scene.cast_rays(rays)
    r = rays.numpy().reshape(-1, 6)
    t = ans["t_hit"].numpy().reshape(-1)
    gid = ans["geometry_ids"].numpy().reshape(-1).astype(np.int64)
    hit = np.isfinite(t)
    pts_w = r[:, :3] + r[:, 3:] * np.where(hit, t, 0)[:, None]
    pts_c = pts_w @ T_cw[:3, :3].T + T_cw[:3, 3]
    depth = np.where(hit, pts_c[:, 2], 0).astype(np.float32).reshape(height, width)
    inst = np.zeros(height * width, dtype=np.int32)
    for k, g in enumerate(ids[1:], start=1):
        inst[hit & (gid == g)] = k
    inst = inst.reshape(height, width)
    color = np.full((height, width, 3), 120, dtype=np.uint8)
    color[inst > 0] = 200
    gt = GroundTruth(
        instance_mask=inst,
        ids=tuple(i for i, _, _ in meshes),
        labels=tuple(lab for _, lab, _ in meshes),
    )
    return Frame(
        t_ns=0,
        color=color,
        depth=depth,
        K=K,
        T_world_camera=T_world_camera if with_tf else None,
        ground_truth=gt,
    )


def primitives() -> list[tuple[str, str, trimesh.Trimesh]]:
    """A tall cylinder (bottle-like), a flat wide one (bowl-like), a box, apart on z = 0."""
    bottle = trimesh.creation.cylinder(radius=0.035, height=0.22)
    bottle.apply_translation((-0.2, 0.05, 0.11))
    bowl = trimesh.creation.cylinder(radius=0.08, height=0.06)
    bowl.apply_translation((0.02, -0.05, 0.03))
    box = trimesh.creation.box((0.12, 0.08, 0.10))
    box.apply_translation((0.22, 0.08, 0.05))
    return [("bottle_a", "bottle", bottle), ("bowl_a", "bowl", bowl), ("box_a", "box", box)]


@pytest.fixture
def tabletop_frame():
    """Factory: `tabletop_frame(with_tf=True, meshes=None)` -> Frame with ground truth."""

    def make(with_tf: bool = True, meshes=None, eye=(0.0, -0.6, 0.55)) -> Frame:
        return render(
            primitives() if meshes is None else meshes, look_at(eye, (0, 0, 0)), with_tf=with_tf
        )

    return make
