"""Open boxes / containers: a rounded-rectangle tray with walls, a floor and an open top.

Sized to hold a bottle standing up (the "bottle in container" placement task).
"""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d
import numpy as np
import trimesh

from warp.procedural import _geometry as geo
from warp.procedural._params import check, positive, uniform


@dataclass(frozen=True)
class BoxParams:
    """Outer length (x), width (y), height; wall / floor thickness; corner radius; flare."""

    length: float = 0.18
    width: float = 0.15
    height: float = 0.09
    wall: float = 0.005
    floor: float = 0.006
    corner: float = 0.01  # outer corner radius in plan, m (0 = sharp)
    flare: float = 1.0  # top outline scale relative to the bottom (>= 1 widens upwards)

    def __post_init__(self) -> None:
        positive(
            "box",
            length=self.length,
            width=self.width,
            height=self.height,
            wall=self.wall,
            floor=self.floor,
        )
        inner = min(self.length, self.width) - 2 * self.wall
        check(inner > 0.02, "box", "walls leave no room inside")
        check(self.floor < 0.5 * self.height, "box", "floor too thick for the height")
        check(
            0.0 <= self.corner < 0.5 * min(self.length, self.width) - self.wall,
            "box",
            "corner radius too large",
        )
        check(1.0 <= self.flare <= 1.3, "box", "flare must be in [1, 1.3]")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> BoxParams:
        return cls(
            length=uniform(rng, 0.15, 0.26),
            width=uniform(rng, 0.13, 0.22),
            height=uniform(rng, 0.06, 0.12),
            wall=uniform(rng, 0.004, 0.008),
            floor=uniform(rng, 0.004, 0.01),
            corner=uniform(rng, 0.0, 0.025),
            flare=uniform(rng, 1.0, 1.12),
        )


def _rounded_rect(length: float, width: float, radius: float) -> manifold3d.CrossSection:
    if radius <= 1e-4:
        return manifold3d.CrossSection.square((length, width), center=True)
    core = manifold3d.CrossSection.square((length - 2 * radius, width - 2 * radius), center=True)
    # manifold3d < 4 (pinned): 4.0 calls this keyword `quality`
    return core.offset(radius, manifold3d.JoinType.Round, circular_segments=32)


def _to_trimesh(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    mesh = solid.to_mesh()
    return trimesh.Trimesh(
        vertices=np.asarray(mesh.vert_properties)[:, :3],
        faces=np.asarray(mesh.tri_verts, dtype=np.int64),
    )


def build_box(p: BoxParams) -> trimesh.Trimesh:
    """Watertight open container: the outer block minus the inner cavity (manifold3d)."""
    f = p.flare
    outer = _rounded_rect(p.length, p.width, p.corner).extrude(p.height, scale_top=(f, f))
    # Inner outline at height z: the outer outline at z shrunk by the wall on each side.
    # The cavity runs from the floor to above the rim with the same linear growth.
    top = p.height * 1.2

    def size(z: float) -> tuple[float, float]:
        s = 1.0 + (f - 1.0) * z / p.height
        return p.length * s - 2 * p.wall, p.width * s - 2 * p.wall

    l0, w0 = size(p.floor)
    l1, w1 = size(top)
    r_in = max(p.corner - p.wall, 0.0)
    cavity = _rounded_rect(l0, w0, r_in).extrude(top - p.floor, scale_top=(l1 / l0, w1 / w0))
    solid = outer - cavity.translate((0.0, 0.0, p.floor))
    mesh = _to_trimesh(solid)
    # Subdivide the long flat faces so the mesh has evenly spread vertices to warp.
    v, fc = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=0.02)
    return geo.finish(trimesh.Trimesh(vertices=v, faces=fc))
