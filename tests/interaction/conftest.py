"""Hand-made ShapeFits with exact correspondences, for interaction-warping tests.

Each shape is sampled on a fixed parameter grid, so point i of one instance
corresponds to point i of any other instance of the same category, exactly as the
warped canonical points of two fits of one category model do. The mesh is the
grid triangulated (open surfaces are fine for ray casting and proximity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from warp.results import ShapeFit


def _grid_faces(nu: int, nv: int, offset: int, wrap_u: bool) -> np.ndarray:
    faces = []
    for i in range(nu if wrap_u else nu - 1):
        i2 = (i + 1) % nu
        for j in range(nv - 1):
            a, b = offset + i * nv + j, offset + i2 * nv + j
            faces.append((a, b, b + 1))
            faces.append((a, b + 1, a + 1))
    return np.asarray(faces, dtype=np.int64).reshape(-1, 3)


class _Builder:
    def __init__(self) -> None:
        self.points: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.n = 0

    def grid(self, pts: np.ndarray, wrap_u: bool = True) -> None:
        nu, nv, _ = pts.shape
        self.faces.append(_grid_faces(nu, nv, self.n, wrap_u))
        self.points.append(pts.reshape(-1, 3))
        self.n += nu * nv

    def done(self) -> tuple[np.ndarray, np.ndarray]:
        return np.vstack(self.points).astype(np.float32), np.vstack(self.faces)


@dataclass(frozen=True)
class MugShape:
    radius: float = 0.04  # outer body radius
    height: float = 0.10
    wall: float = 0.004
    handle_radius: float = 0.03  # centreline radius of the half-ring handle
    handle_tube: float = 0.006
    handle_z: float = 0.055

    def hole(self) -> tuple[np.ndarray, float]:
        """Centre (object frame) and radius of the handle opening (in the y = 0 plane)."""
        return np.array([self.radius, 0.0, self.handle_z]), self.handle_radius - self.handle_tube


def mug_points(s: MugShape) -> tuple[np.ndarray, np.ndarray]:
    """Mug on z = 0, handle along +x in the x-z plane; (points, faces)."""
    b = _Builder()
    th = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    c, si = np.cos(th)[:, None], np.sin(th)[:, None]
    z = np.linspace(0.0, s.height, 30)[None, :]
    b.grid(np.stack([s.radius * c + 0 * z, s.radius * si + 0 * z, 0 * c + z], -1))
    ri = s.radius - s.wall
    zi = np.linspace(s.wall, s.height, 30)[None, :]
    b.grid(np.stack([ri * c + 0 * zi, ri * si + 0 * zi, 0 * c + zi], -1))
    rr = np.linspace(ri, s.radius, 4)[None, :]
    b.grid(np.stack([rr * c, rr * si, s.height + 0 * rr * c], -1))
    rb = np.linspace(0.0, s.radius, 12)[None, :]
    b.grid(np.stack([rb * c, rb * si, 0 * rb * c], -1))
    rf = np.linspace(0.0, ri, 12)[None, :]
    b.grid(np.stack([rf * c, rf * si, s.wall + 0 * rf * c], -1))
    phi = np.linspace(-np.pi / 2, np.pi / 2, 40)[:, None]
    psi = np.linspace(0, 2 * np.pi, 16, endpoint=False)[None, :]
    cx = s.radius + s.handle_radius * np.cos(phi)
    cz = s.handle_z + s.handle_radius * np.sin(phi)
    nx, nz = np.cos(phi), np.sin(phi)
    tube = np.stack(
        [
            cx + s.handle_tube * np.cos(psi) * nx,
            s.handle_tube * np.sin(psi) + 0 * phi,
            cz + s.handle_tube * np.cos(psi) * nz,
        ],
        -1,
    )
    b.grid(tube, wrap_u=False)
    return b.done()


@dataclass(frozen=True)
class TreeShape:
    post_radius: float = 0.01
    post_height: float = 0.35
    branch_z: float = 0.22
    branch_elevation: float = np.deg2rad(30.0)
    branch_length: float = 0.14
    branch_radius: float = 0.006

    def branch_axis(self) -> tuple[np.ndarray, np.ndarray]:
        """Start point and unit direction of the branch centreline (object frame)."""
        d = np.array([np.cos(self.branch_elevation), 0.0, np.sin(self.branch_elevation)])
        return np.array([0.0, 0.0, self.branch_z]), d


def tree_points(s: TreeShape) -> tuple[np.ndarray, np.ndarray]:
    """A post along z with one branch in the x-z plane; (points, faces)."""
    b = _Builder()
    th = np.linspace(0, 2 * np.pi, 24, endpoint=False)[:, None]
    z = np.linspace(0, s.post_height, 60)[None, :]
    b.grid(
        np.stack(
            [s.post_radius * np.cos(th) + 0 * z, s.post_radius * np.sin(th) + 0 * z, 0 * th + z], -1
        )
    )
    o, d = s.branch_axis()
    u = np.array([0.0, 1.0, 0.0])
    v = np.cross(d, u)
    t = np.linspace(0, s.branch_length, 40)[None, :]
    ring = s.branch_radius * (np.cos(th)[..., None] * u + np.sin(th)[..., None] * v)
    b.grid(o + t[..., None] * d + ring)
    return b.done()


def make_fit(
    category: str, points: np.ndarray, faces: np.ndarray, T_world_object: np.ndarray
) -> ShapeFit:
    """A ShapeFit whose warped cloud is `points` (object frame), posed at T_world_object."""
    T = np.asarray(T_world_object, dtype=np.float64)
    world = (points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
    return ShapeFit(
        category=category,
        latent=np.zeros(0, dtype=np.float32),
        scale=np.ones(3, dtype=np.float32),
        T_world_object=T,
        cost=0.0,
        confidence=1.0,
        points=world,
        points_object=points.astype(np.float32),
        n_vertices=int(points.shape[0]),
        faces=faces,
    )


def pose(rz: float = 0.0, t: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """A yaw-and-translate pose."""
    T = np.eye(4)
    c, s = np.cos(rz), np.sin(rz)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = t
    return T


def object_result(oid: str, fit: ShapeFit, cloud: np.ndarray | None = None, status: str = "ok"):
    """A pipeline ObjectResult holding `fit`; its cleaned cloud is `cloud` (default: every
    7th fitted point)."""
    from pipeline.types import ObjectResult

    return ObjectResult(
        id=oid,
        label=fit.category,
        score=1.0,
        box_xyxy=np.zeros(4, np.float32),
        mask=None,
        cloud_raw=None,
        cloud=(fit.points[::7] if cloud is None else cloud).astype(np.float32),
        fit=fit,
        status=status,
    )


def blank_frame():
    """A 4x4 black frame with no depth, for stages that only read the objects."""
    from recordings.frame import Frame

    return Frame(
        t_ns=0,
        color=np.zeros((4, 4, 3), np.uint8),
        depth=np.zeros((4, 4), np.float32),
        K=np.eye(3),
    )


@pytest.fixture()
def shapes():
    """The helpers above, as one namespace (test modules may not import each other)."""

    class NS:
        MugShape = MugShape
        TreeShape = TreeShape
        mug_points = staticmethod(mug_points)
        tree_points = staticmethod(tree_points)
        make_fit = staticmethod(make_fit)
        pose = staticmethod(pose)
        object_result = staticmethod(object_result)
        blank_frame = staticmethod(blank_frame)

    return NS
