"""Mug trees: a vertical post, with or without a round base, and 1-3 branches (capsules).

The first branch points along +x in the canonical frame and is the highest; the others
are spread around the post below it. Two families are sampled: stands (a base, a thin
post, short rising branches) and posts (no base, as when the tree is clamped or screwed
down, a thick post and one long, nearly level branch). Branches are thin enough to pass
through a procedural mug's handle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from warp.procedural import _geometry as geo
from warp.procedural._params import check, positive, uniform

MAX_BRANCHES = 3


@dataclass(frozen=True)
class TreeParams:
    """Base, post and branches. Only the first `n_branches` entries of each branch tuple are used.

    Branch heights are fractions of the post height; elevations (radians above the
    horizontal) and azimuths (radians about +z, 0 = +x) are per branch.
    """

    height: float = 0.32  # post top above z = 0, m
    post_radius: float = 0.01
    base_radius: float = 0.07
    base_height: float = 0.015
    n_branches: int = 2
    branch_radius: float = 0.005
    branch_length: tuple[float, ...] = (0.1, 0.09, 0.09)
    branch_height: tuple[float, ...] = (0.75, 0.55, 0.65)
    branch_elevation: tuple[float, ...] = (0.5, 0.45, 0.4)
    branch_azimuth: tuple[float, ...] = (0.0, np.pi, np.pi / 2)
    sections: int = 24
    base: bool = True  # False: the post ends flat at z = 0 (a clamped or mounted tree)
    square_post: bool = (
        False  # a square post (faces towards +-x, +-y); post_radius = half its diagonal
    )

    def __post_init__(self) -> None:
        positive(
            "tree",
            height=self.height,
            post_radius=self.post_radius,
            base_radius=self.base_radius,
            base_height=self.base_height,
            branch_radius=self.branch_radius,
        )
        check(1 <= self.n_branches <= MAX_BRANCHES, "tree", "n_branches must be 1, 2 or 3")
        for name in ("branch_length", "branch_height", "branch_elevation", "branch_azimuth"):
            check(
                len(getattr(self, name)) >= self.n_branches,
                "tree",
                f"{name} needs {self.n_branches} entries",
            )
        if self.base:
            check(self.base_radius > 2 * self.post_radius, "tree", "base narrower than the post")
        check(self.branch_radius < self.post_radius, "tree", "branches thicker than the post")
        for i in range(self.n_branches):
            check(
                0.25 <= self.branch_height[i] <= 0.95,
                "tree",
                "branch_height must be in [0.25, 0.95]",
            )
            check(
                0.0 <= self.branch_elevation[i] <= 1.2,
                "tree",
                "branch_elevation must be in [0, 1.2] rad",
            )
            check(
                self.branch_length[i] > 2 * self.post_radius,
                "tree",
                "branch shorter than the post width",
            )
            tip = self.branch_height[i] * self.height + self.branch_length[i] * np.sin(
                self.branch_elevation[i]
            )
            check(tip <= 1.5 * self.height, "tree", "branch reaches far above the post")
        check(self.sections >= 8, "tree", "sections must be >= 8")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> TreeParams:
        """A stand (half of the draws) or a post (see the module docstring)."""
        post = bool(rng.random() < 0.5)
        n = int(rng.choice([1, 2, 3], p=[0.6, 0.25, 0.15] if post else [0.3, 0.4, 0.3]))
        # The +x branch is always the highest so that instances share their main branch
        # (which keeps CPD correspondences, and so transferred mug-on-tree demos,
        # consistent); the others take separate lower bands so branches do not cross.
        top = float(rng.uniform(0.45, 0.88) if post else rng.uniform(0.76, 0.86))
        lower = rng.permutation(MAX_BRANCHES - 1)
        heights = (top,) + tuple(
            float(0.3 + (top - 0.42) * (b + rng.uniform(0.2, 0.8)) / (MAX_BRANCHES - 1))
            for b in lower
        )
        spread = 2 * np.pi / n
        azimuths = tuple(
            0.0 if i == 0 else float(i * spread + rng.uniform(-0.35, 0.35))
            for i in range(MAX_BRANCHES)
        )
        height = uniform(rng, 0.25, 0.38)
        square = post and bool(rng.random() < 0.5)
        if post:
            lengths = rng.uniform(0.35, 0.55, MAX_BRANCHES) * height
            elevations = rng.uniform(0.0, 0.6, MAX_BRANCHES)
            # square posts are 6-9 % of the height across (a wooden stand's batten)
            side = uniform(rng, 0.06, 0.09) * height
            post_radius = side / np.sqrt(2.0) if square else uniform(rng, 0.009, 0.015)
        else:
            lengths = rng.uniform(0.08, 0.12, MAX_BRANCHES)
            elevations = rng.uniform(0.26, 0.7, MAX_BRANCHES)
            post_radius = uniform(rng, 0.008, 0.013)
        return cls(
            height=height,
            post_radius=post_radius,
            base_radius=uniform(rng, 0.06, 0.09),
            base_height=uniform(rng, 0.01, 0.02),
            n_branches=n,
            branch_radius=uniform(rng, 0.0035, 0.0065),
            branch_length=tuple(float(v) for v in lengths),
            branch_height=heights,
            branch_elevation=tuple(float(v) for v in elevations),
            branch_azimuth=azimuths,
            base=not post,
            square_post=square,
        )

    def branch_segments(self) -> np.ndarray:
        """(n_branches, 2, 3) start (on the post axis) and tip centre of each branch."""
        segs = []
        for i in range(self.n_branches):
            start = np.array([0.0, 0.0, self.branch_height[i] * self.height])
            el, az = self.branch_elevation[i], self.branch_azimuth[i]
            direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            segs.append([start, start + self.branch_length[i] * direction])
        return np.asarray(segs)


def build_tree(p: TreeParams) -> trimesh.Trimesh:
    """Watertight mug tree: revolved base + post and capsule branches (manifold3d union)."""
    r, h = p.post_radius, p.height
    foot = [[p.base_radius, 0.0], [p.base_radius, p.base_height], [r, p.base_height]]
    stand = np.array(
        [[0.0, 0.0], *(foot if p.base else [[r, 0.0]]), [r, h - 0.3 * r], [0.7 * r, h], [0.0, h]]
    )
    if p.square_post:
        post = geo.revolve_profile(stand, 4, max_step=0.008)
        post.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 4, [0, 0, 1]))
    else:
        post = geo.revolve_profile(stand, p.sections, max_step=0.008)
    parts = [post]
    for a, b in p.branch_segments():
        parts.append(geo.capsule(a, b, p.branch_radius, max(12, p.sections // 2)))
    return geo.finish(geo.union(parts))
