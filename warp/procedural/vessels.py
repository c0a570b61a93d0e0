"""Open vessels: mugs (with a loop handle along +x), cups and bowls.

Each is a revolved wall profile (outside, rounded rim, inside, floor), so the result is
one watertight solid with a hollow interior: a bowl can sit in a mug's opening and a
branch can pass through a mug's handle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from warp.procedural import _geometry as geo
from warp.procedural._params import check, positive, uniform


def _vessel_profile(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """(r, z) profile: axis -> outer wall (bottom to rim) -> round rim -> inner wall -> axis.

    `outer` runs from a point on z = 0 up to the rim; `inner` from the rim down to the
    floor's edge; both end/start at the same z, joined by a half circle (rounded rim).
    """
    a, b = outer[-1], inner[0]
    centre = (a + b) / 2.0
    radius = abs(a[0] - b[0]) / 2.0
    t = np.linspace(0.0, np.pi, 9)[1:-1]
    rim = np.column_stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)])
    floor_z = inner[-1, 1]
    return np.vstack([[[0.0, 0.0]], outer, rim, inner, [[0.0, floor_z]]])


def _check_wall(category: str, outer: np.ndarray, inner: np.ndarray, wall: float) -> None:
    """The inner surface must stay at least half a wall away from the outer one."""
    o = geo.resample_polyline(outer, wall / 4.0)
    i = geo.resample_polyline(inner, wall / 4.0)
    gap = float(cKDTree(o).query(i)[0].min())
    check(
        gap >= 0.45 * wall,
        category,
        f"wall too thin or profile self-intersecting (gap {gap:.4f} m)",
    )


@dataclass(frozen=True)
class CupParams:
    """A handle-less cup / tumbler: a tapered open cylinder with a floor."""

    radius: float = 0.038  # outer radius at the rim, m
    height: float = 0.095  # m
    taper: float = 0.2  # bottom radius = radius * (1 - taper); negative widens the base
    wall: float = 0.003  # m
    base: float = 0.005  # floor thickness, m
    sections: int = 48  # segments around the axis

    def __post_init__(self) -> None:
        positive("cup", radius=self.radius, height=self.height, wall=self.wall, base=self.base)
        check(-0.3 <= self.taper <= 0.6, "cup", f"taper must be in [-0.3, 0.6], got {self.taper}")
        check(self.wall < 0.4 * self.radius * (1 - max(self.taper, 0)), "cup", "wall too thick")
        check(self.base < 0.5 * self.height, "cup", "base too thick for the height")
        check(self.sections >= 8, "cup", "sections must be >= 8")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> CupParams:
        return cls(
            radius=uniform(rng, 0.03, 0.045),
            height=uniform(rng, 0.075, 0.12),
            taper=uniform(rng, 0.05, 0.3),
            wall=uniform(rng, 0.0022, 0.004),
            base=uniform(rng, 0.004, 0.008),
        )

    def r_out(self, z: np.ndarray | float) -> np.ndarray | float:
        """Outer radius at height z (linear taper)."""
        r_bot = self.radius * (1.0 - self.taper)
        return r_bot + (self.radius - r_bot) * np.asarray(z) / self.height

    def walls(self) -> tuple[np.ndarray, np.ndarray]:
        """Outer (bottom -> rim) and inner (rim -> floor) (r, z) polylines."""
        h, w = self.height, self.wall
        bevel = min(0.003, 0.3 * self.base)
        top = h - w / 2.0
        outer = np.array(
            [[self.r_out(0.0) - bevel, 0.0], [self.r_out(bevel), bevel], [self.r_out(top), top]]
        )
        inner = np.array([[self.r_out(top) - w, top], [self.r_out(self.base) - w, self.base]])
        return outer, inner


def build_cup(p: CupParams) -> trimesh.Trimesh:
    """Watertight open cup from its parameters."""
    outer, inner = p.walls()
    _check_wall("cup", outer, inner, p.wall)
    return geo.finish(geo.revolve_profile(_vessel_profile(outer, inner), p.sections))


@dataclass(frozen=True)
class MugParams:
    """A mug: a cup body plus a loop handle in the x-z plane on the +x side.

    The handle centreline is a superellipse arc from the wall's mid-thickness, reaching
    `handle_reach` out from it; `handle_squareness` 2 is round, 3 is D-shaped;
    `handle_skew` > 0 makes the top reach further than the bottom.
    """

    radius: float = 0.04
    height: float = 0.095
    taper: float = 0.0
    wall: float = 0.004
    base: float = 0.006
    handle_reach: float = 0.03  # outward extent of the centreline from the wall, m
    handle_height: float = 0.055  # vertical span between the attachment centrelines, m
    handle_z: float = 0.5  # handle centre height as a fraction of the body height
    handle_thickness: float = 0.005  # half thickness in the x-z plane, m
    handle_width: float = 0.007  # half thickness along y, m
    handle_squareness: float = 2.4  # superellipse exponent
    handle_skew: float = 0.0  # relative extra reach at the top
    sections: int = 48

    def __post_init__(self) -> None:
        positive(
            "mug",
            radius=self.radius,
            height=self.height,
            wall=self.wall,
            base=self.base,
            handle_reach=self.handle_reach,
            handle_height=self.handle_height,
            handle_thickness=self.handle_thickness,
            handle_width=self.handle_width,
        )
        check(-0.3 <= self.taper <= 0.5, "mug", f"taper must be in [-0.3, 0.5], got {self.taper}")
        check(self.wall < 0.3 * self.radius * (1 - max(self.taper, 0)), "mug", "wall too thick")
        check(self.base < 0.5 * self.height, "mug", "base too thick for the height")
        check(1.5 <= self.handle_squareness <= 4.0, "mug", "handle_squareness must be in [1.5, 4]")
        check(abs(self.handle_skew) <= 0.5, "mug", "handle_skew must be in [-0.5, 0.5]")
        zc = self.handle_z * self.height
        half = self.handle_height / 2.0
        check(
            zc + half + self.handle_thickness <= self.height - 0.002,
            "mug",
            "handle reaches above the rim",
        )
        check(
            zc - half - self.handle_thickness >= self.base, "mug", "handle reaches below the floor"
        )
        clearance = (
            self.handle_reach * (1 - abs(self.handle_skew)) - self.handle_thickness - self.wall / 2
        )
        check(clearance >= 0.01, "mug", f"handle opening too small ({clearance:.4f} m < 0.01 m)")
        check(self.sections >= 8, "mug", "sections must be >= 8")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> MugParams:
        height = uniform(rng, 0.08, 0.12)
        base = uniform(rng, 0.005, 0.01)
        thick = uniform(rng, 0.004, 0.0065)
        span = height * uniform(rng, 0.45, 0.7)
        lo = base + span / 2 + thick + 0.004
        hi = height - span / 2 - thick - 0.006
        zc = uniform(rng, lo, max(lo, hi))
        return cls(
            radius=uniform(rng, 0.035, 0.05),
            height=height,
            taper=uniform(rng, -0.12, 0.2),
            wall=uniform(rng, 0.003, 0.006),
            base=base,
            handle_reach=uniform(rng, 0.027, 0.04),
            handle_height=span,
            handle_z=zc / height,
            handle_thickness=thick,
            handle_width=thick * uniform(rng, 1.0, 1.7),
            handle_squareness=uniform(rng, 2.0, 3.0),
            handle_skew=uniform(rng, -0.15, 0.25),
        )

    def body(self) -> CupParams:
        return CupParams(self.radius, self.height, self.taper, self.wall, self.base, self.sections)

    def handle_path(self, n: int = 48) -> np.ndarray:
        """(n, 2) handle centreline in (x, z), evenly spaced by arc length, top to bottom."""
        body = self.body()
        zc = self.handle_z * self.height
        b = self.handle_height / 2.0
        theta = np.linspace(np.pi / 2, -np.pi / 2, 801)
        e = 2.0 / self.handle_squareness
        c, s = np.cos(theta), np.sin(theta)
        z = zc + b * np.sign(s) * np.abs(s) ** e
        reach = self.handle_reach * (1.0 + self.handle_skew * (z - zc) / b)
        x = body.r_out(z) - self.wall / 2.0 + reach * np.abs(c) ** e
        dense = np.column_stack([x, z])
        seg = np.linalg.norm(np.diff(dense, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        u = np.linspace(0.0, arc[-1], n)
        return np.column_stack([np.interp(u, arc, x), np.interp(u, arc, z)])


def build_mug(p: MugParams) -> trimesh.Trimesh:
    """Watertight open mug: revolved body + swept handle, unioned, cavity kept clear."""
    body_p = p.body()
    outer, inner = body_p.walls()
    _check_wall("mug", outer, inner, p.wall)
    body = geo.revolve_profile(_vessel_profile(outer, inner), p.sections)
    path = p.handle_path()
    check(
        geo.min_curvature_radius(path) > 1.05 * p.handle_thickness,
        "mug",
        "handle bends tighter than its thickness (lower handle_squareness or thickness)",
    )
    handle = geo.planar_tube(path, p.handle_thickness, p.handle_width, segments=16)
    # The cavity (inner wall extended above the rim) is subtracted after the union so
    # the handle's embedded ends can never show inside the mug.
    top = p.height + 0.01
    slope = (inner[0, 0] - inner[-1, 0]) / (inner[0, 1] - inner[-1, 1])
    cavity_profile = np.array(
        [
            [0.0, p.base],
            [inner[-1, 0], p.base],
            [inner[-1, 0] + slope * (top - p.base), top],
            [0.0, top],
        ]
    )
    cavity = geo.revolve_profile(cavity_profile, p.sections)
    mesh = geo.difference(geo.union([body, handle]), cavity)
    return geo.finish(mesh)


@dataclass(frozen=True)
class BowlParams:
    """A bowl: a curved wall from a flat foot to the rim, `roundness` bulges it outwards."""

    radius: float = 0.075  # outer rim radius, m
    height: float = 0.06
    foot: float = 0.45  # foot radius as a fraction of the rim radius
    foot_height: float = 0.004  # m (a short foot ring; 0 for none)
    roundness: float = 2.0  # exponent of the wall curve (1 = conical)
    wall: float = 0.004
    base: float = 0.006
    sections: int = 64

    def __post_init__(self) -> None:
        positive("bowl", radius=self.radius, height=self.height, wall=self.wall, base=self.base)
        check(0.2 <= self.foot <= 0.8, "bowl", f"foot must be in [0.2, 0.8], got {self.foot}")
        check(0.0 <= self.foot_height < 0.3 * self.height, "bowl", "foot_height out of range")
        check(1.0 <= self.roundness <= 3.5, "bowl", "roundness must be in [1, 3.5]")
        check(self.base > self.foot_height, "bowl", "base must be thicker than the foot ring")
        check(self.base < 0.5 * self.height, "bowl", "base too thick for the height")
        check(self.sections >= 8, "bowl", "sections must be >= 8")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> BowlParams:
        foot_height = uniform(rng, 0.0, 0.006)
        return cls(
            radius=uniform(rng, 0.06, 0.1),
            height=uniform(rng, 0.045, 0.085),
            foot=uniform(rng, 0.35, 0.55),
            foot_height=foot_height,
            roundness=uniform(rng, 1.4, 2.6),
            wall=uniform(rng, 0.003, 0.006),
            base=foot_height + uniform(rng, 0.004, 0.007),
        )

    def walls(self) -> tuple[np.ndarray, np.ndarray]:
        r_foot = self.foot * self.radius
        top = self.height - self.wall / 2.0
        u = np.linspace(0.0, 1.0, 25)
        bulge = 1.0 - (1.0 - u) ** self.roundness
        fh = self.foot_height
        outer_curve = np.column_stack(
            [r_foot + (self.radius - r_foot) * bulge, fh + (top - fh) * u]
        )
        outer = outer_curve if fh == 0 else np.vstack([[[r_foot, 0.0]], outer_curve])
        r_in_top = self.radius - self.wall
        r_in_foot = max(r_foot - self.wall, 0.3 * r_foot)
        inner = np.column_stack(
            [
                r_in_foot + (r_in_top - r_in_foot) * bulge,
                self.base + (top - self.base) * u,
            ]
        )[::-1]
        return outer, inner


def build_bowl(p: BowlParams) -> trimesh.Trimesh:
    """Watertight open bowl from its parameters."""
    outer, inner = p.walls()
    _check_wall("bowl", outer, inner, p.wall)
    return geo.finish(geo.revolve_profile(_vessel_profile(outer, inner), p.sections))
