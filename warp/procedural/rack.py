"""Mug racks: a thick vertical post with one straight peg through it, rising at about 45°.

The family of R-NDF's synthetic racks (`syn_rack_easy`, the parents of the paper's
mug-on-tree task): a cylindrical post and one cylindrical peg, thick next to a mug
tree's branch, crossing the post near its middle. The peg's upper arm points along +x
in the canonical frame; the arm below the post (a stub, possibly none) points along -x
and down. Drawn heights are a mug rack's (the benchmark scales each rack to its mug).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from warp.procedural import _geometry as geo
from warp.procedural._params import check, positive, uniform


@dataclass(frozen=True)
class RackParams:
    """Post and peg, in metres and radians. Fractions are of the post height."""

    height: float = 0.2  # post top above z = 0, m
    post_radius: float = 0.012
    peg_radius: float = 0.0075
    peg_height: float = 0.55  # where the peg's axis crosses the post's, fraction of height
    peg_elevation: float = np.pi / 4  # above the horizontal
    peg_length: float = 0.065  # post axis to the upper tip's cap centre, m
    stub_length: float = 0.03  # post axis to the lower end's cap centre, m (0: none)
    sections: int = 24

    def __post_init__(self) -> None:
        positive(
            "rack",
            height=self.height,
            post_radius=self.post_radius,
            peg_radius=self.peg_radius,
            peg_length=self.peg_length,
        )
        check(self.peg_radius < self.post_radius, "rack", "peg thicker than the post")
        check(0.2 <= self.peg_height <= 0.9, "rack", "peg_height must be in [0.2, 0.9]")
        check(0.1 <= self.peg_elevation <= 1.3, "rack", "peg_elevation must be in [0.1, 1.3] rad")
        check(
            self.peg_length > self.post_radius + self.peg_radius,
            "rack",
            "peg does not reach out of the post",
        )
        check(self.stub_length >= 0.0, "rack", "stub_length must be >= 0")
        low = self.peg_height * self.height - self.stub_length * np.sin(self.peg_elevation)
        check(low > self.peg_radius, "rack", "the peg's lower end reaches the table")
        check(self.sections >= 8, "rack", "sections must be >= 8")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> RackParams:
        """A post 4-9 % of its height in radius, a peg 2.5-5 % (always thinner), crossing
        at 45-65 % of the height at 35-55 degrees, reaching out 30-40 % of the height, and
        a stub below of up to 10 % (longer stubs made the learned mean lose its peg)."""
        height = uniform(rng, 0.14, 0.26)
        post_radius = uniform(rng, 0.04, 0.09) * height
        peg_radius = min(uniform(rng, 0.025, 0.05) * height, 0.8 * post_radius)
        return cls(
            height=height,
            post_radius=post_radius,
            peg_radius=peg_radius,
            peg_height=uniform(rng, 0.45, 0.65),
            peg_elevation=float(np.deg2rad(rng.uniform(35.0, 55.0))),
            peg_length=uniform(rng, 0.3, 0.4) * height,
            stub_length=uniform(rng, 0.0, 0.1) * height,
        )

    def peg_segment(self) -> np.ndarray:
        """(2, 3): the peg's lower and upper cap centres (before `finish` recentres)."""
        el = self.peg_elevation
        d = np.array([np.cos(el), 0.0, np.sin(el)])
        cross = np.array([0.0, 0.0, self.peg_height * self.height])
        # with no stub, the peg starts inside the post so the union has no seam
        back = max(self.stub_length, 0.5 * self.post_radius)
        return np.array([cross - back * d, cross + self.peg_length * d])


def build_rack(p: RackParams) -> trimesh.Trimesh:
    """Watertight rack: revolved post and one capsule peg (manifold3d union)."""
    r, h = p.post_radius, p.height
    profile = np.array([[0.0, 0.0], [r, 0.0], [r, h - 0.2 * r], [0.8 * r, h], [0.0, h]])
    post = geo.revolve_profile(profile, p.sections, max_step=0.008)
    a, b = p.peg_segment()
    peg = geo.capsule(a, b, p.peg_radius, max(12, p.sections // 2))
    return geo.finish(geo.union([post, peg]))
