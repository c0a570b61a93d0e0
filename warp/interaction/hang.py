"""Release poses for hung children (a mug by its handle on a branch or a peg).

A hanging demo transfers the pose the child had in the demo, but a hung child does not
stay there: released with its centre of mass beside the support it swings through up
to 90 degrees, and the swing carries a mug's handle along the branch, off its tip or
down onto the post. `hang_release` turns the Kabsch pose about the support's axis (the
principal direction of the demo's warped parent points, which lie along the branch
through the handle) until the centre of mass is straight below it, the rest pose of a
body hung on a rod; then it slides the child, across the axis, to where it is farthest
from colliding with the fitted parent: the middle of the handle's opening, which leaves
the most room for the fits' errors. Ours, not in the paper; measured in
`benchmarks/physics_bench.py`.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from warp.kabsch import transform_points
from warp.raycast import occupied, raycasting_scene
from warp.results import ShapeFit


def support_axis(
    support: np.ndarray, min_ratio: float = 2.0
) -> tuple[np.ndarray, np.ndarray] | None:
    """(centre, unit axis) of a rod-like set of support points (their mean and principal
    direction), or None when they are not elongated (`min_ratio`: first to second
    singular value), so there is no rod to hang on."""
    p = np.asarray(support, dtype=np.float64)
    if len(p) < 3:
        return None
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    if s[0] < min_ratio * s[1]:
        return None
    return c, vt[0]


def rest_rotation(
    com: np.ndarray, centre: np.ndarray, axis: np.ndarray, up: np.ndarray
) -> np.ndarray:
    """(4, 4) rotation about the line (centre, axis) that brings `com` straight below it."""
    a = axis / np.linalg.norm(axis)
    r = com - centre
    r = r - (r @ a) * a
    g = -np.asarray(up, dtype=np.float64)
    g = g - (g @ a) * a
    M = np.eye(4)
    if np.linalg.norm(r) < 1e-9 or np.linalg.norm(g) < 1e-9:  # on the axis, or axis vertical
        return M
    r /= np.linalg.norm(r)
    g /= np.linalg.norm(g)
    angle = np.arctan2(np.cross(r, g) @ a, r @ g)
    M[:3, :3] = Rotation.from_rotvec(a * angle).as_matrix()
    M[:3, 3] = centre - M[:3, :3] @ centre
    return M


def _thin(points: np.ndarray, at_most: int) -> np.ndarray:
    """Every k-th point, k chosen so at most `at_most` remain (the fits' points are
    spread evenly over the surface, so a stride keeps the coverage)."""
    return points[:: max(1, -(-len(points) // at_most))]


def hang_release(
    T_world_child: np.ndarray,
    child_fit: ShapeFit,
    parent_fit: ShapeFit,
    support: np.ndarray,
    *,
    span: float = 0.016,
    step: float = 0.001,
    radius: float = 0.06,
    max_points: int = 1000,
) -> np.ndarray:
    """Where to let go of a hung child: `T_world_child` turned to its rest pose about
    the axis of the `support` points (world frame; the demo's warped parent points) and
    then moved, within `span` across that axis, to the collision-free offset farthest
    from any collision (a distance transform over a `step` grid, inside the free region
    the unmoved pose is in or next to), testing at most `max_points` points of each fit
    within `radius` of the support. Collisions are tested both ways on the fits (child
    points inside the fitted parent, parent points inside the fitted child) by
    ray-parity occupancy, ~80x cheaper than signed distance. Returns the pose unchanged
    when the support is not rod-like, and turned but unmoved when no offset is free."""
    T = np.asarray(T_world_child, dtype=np.float64)
    found = support_axis(support)
    if found is None:
        return T
    centre, axis = found
    up = np.asarray(parent_fit.T_world_object, dtype=np.float64)[:3, 2]
    mesh = child_fit.mesh("object")
    com = mesh.center_mass if mesh.is_watertight else np.asarray(child_fit.points_object).mean(0)
    T = rest_rotation(transform_points(T, np.asarray(com)[None])[0], centre, axis, up) @ T

    e1 = up - (up @ axis) * axis
    if np.linalg.norm(e1) < 1e-6:  # a vertical support: nothing to hang on
        return T
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    g = np.arange(-span, span + 0.5 * step, step)
    n = len(g)
    offsets = (g[:, None, None] * e1 + g[None, :, None] * e2).reshape(-1, 3)
    # both ways, only near the support: child points in the parent, parent points in the child
    child_pts = transform_points(T, np.asarray(child_fit.points_object, dtype=np.float64))
    child_pts = _thin(child_pts[np.linalg.norm(child_pts - centre, axis=1) < radius], max_points)
    parent_pts = np.asarray(parent_fit.points, dtype=np.float64)
    parent_pts = _thin(parent_pts[np.linalg.norm(parent_pts - centre, axis=1) < radius], max_points)
    hit = np.zeros(len(offsets), dtype=bool)
    if len(child_pts):
        q = (child_pts[None] + offsets[:, None]).reshape(-1, 3)
        parent_mesh = parent_fit.mesh("world")
        scene = raycasting_scene(parent_mesh.vertices, parent_mesh.faces)
        hit |= occupied(scene, q).reshape(len(offsets), -1).any(1)
    if len(parent_pts):
        # moving the child by +o is moving the parent points by -o in the child's frame
        T_inv = np.linalg.inv(T)
        local = transform_points(T_inv, parent_pts)
        off_local = offsets @ T_inv[:3, :3].T
        q = (local[None] - off_local[:, None]).reshape(-1, 3)
        scene = raycasting_scene(mesh.vertices, mesh.faces)
        hit |= occupied(scene, q).reshape(len(offsets), -1).any(1)
    free = ~hit.reshape(n, n)
    if not free.any():
        return T
    labels, _ = ndimage.label(free)
    ii, jj = np.nonzero(free)
    mid = n // 2
    nearest = np.argmin((ii - mid) ** 2 + (jj - mid) ** 2)
    component = labels == labels[ii[nearest], jj[nearest]]
    # the grid's edge counts as a collision, so the search stays near the Kabsch pose
    room = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1]
    room = np.where(component, room, -1.0)
    bi, bj = np.unravel_index(np.argmax(room), room.shape)
    T = T.copy()
    T[:3, 3] += g[bi] * e1 + g[bj] * e2
    return T
