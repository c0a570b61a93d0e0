"""Bottles: a closed solid of revolution (body, shoulder, neck, cap).

Solid rather than hollow: a bottle is only ever grasped or put into a container, and a
solid gives physics a sensible mass distribution and a simple convex decomposition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from warp.procedural import _geometry as geo
from warp.procedural._params import check, positive, uniform


@dataclass(frozen=True)
class BottleParams:
    """Body radius and height, shoulder shape, neck and cap sizes (all metres)."""

    height: float = 0.22  # total, cap included
    radius: float = 0.035  # body radius
    body: float = 0.6  # cylindrical body height as a fraction of the total
    shoulder: float = 0.18  # shoulder height as a fraction of the total
    shoulder_shape: float = 1.0  # < 1 rounder (fuller) shoulder, > 1 more conical
    waist: float = 0.0  # relative narrowing at mid body (0 = straight)
    neck_radius: float = 0.013
    cap_radius: float = 0.015
    cap_height: float = 0.018
    sections: int = 48

    def __post_init__(self) -> None:
        positive(
            "bottle",
            height=self.height,
            radius=self.radius,
            neck_radius=self.neck_radius,
            cap_radius=self.cap_radius,
            cap_height=self.cap_height,
        )
        check(0.2 <= self.body <= 0.85, "bottle", "body must be in [0.2, 0.85]")
        check(0.03 <= self.shoulder <= 0.4, "bottle", "shoulder must be in [0.03, 0.4]")
        check(self.body + self.shoulder < 0.95, "bottle", "body + shoulder leave no neck")
        neck_z = self.height * (self.body + self.shoulder)
        check(neck_z < self.height - self.cap_height, "bottle", "cap overlaps the shoulder")
        check(0.3 <= self.shoulder_shape <= 3.0, "bottle", "shoulder_shape must be in [0.3, 3]")
        check(0.0 <= self.waist <= 0.25, "bottle", "waist must be in [0, 0.25]")
        check(self.neck_radius < 0.8 * self.radius, "bottle", "neck wider than the body")
        check(self.cap_radius >= self.neck_radius, "bottle", "cap narrower than the neck")
        check(self.cap_radius < self.radius, "bottle", "cap wider than the body")
        check(self.sections >= 8, "bottle", "sections must be >= 8")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> BottleParams:
        radius = uniform(rng, 0.025, 0.045)
        neck = uniform(rng, 0.009, min(0.016, 0.55 * radius))
        return cls(
            height=uniform(rng, 0.15, 0.30),
            radius=radius,
            body=uniform(rng, 0.45, 0.68),
            shoulder=uniform(rng, 0.1, 0.22),
            shoulder_shape=uniform(rng, 0.5, 1.6),
            waist=uniform(rng, 0.0, 0.08),
            neck_radius=neck,
            cap_radius=neck + uniform(rng, 0.0008, 0.003),
            cap_height=uniform(rng, 0.012, 0.024),
        )

    def profile(self) -> np.ndarray:
        """(r, z) profile from the axis at the bottom to the axis at the top."""
        h, r = self.height, self.radius
        bevel = min(0.004, 0.2 * r)
        z_body = h * self.body
        z_neck = z_body + h * self.shoulder
        z_cap = h - self.cap_height
        zb = np.linspace(bevel, z_body, 12)
        rb = r * (1.0 - self.waist * np.sin(np.pi * zb / z_body))
        u = np.linspace(0.0, 1.0, 14)[1:]
        shoulder = np.column_stack(
            [
                self.neck_radius
                + (r - self.neck_radius) * np.cos(u * np.pi / 2) ** self.shoulder_shape,
                z_body + (z_neck - z_body) * u,
            ]
        )
        edge = min(0.0015, 0.3 * self.cap_height)
        return np.vstack(
            [
                [[0.0, 0.0], [r - bevel, 0.0]],
                np.column_stack([rb, zb]),
                shoulder,
                [
                    [self.neck_radius, z_cap],
                    [self.cap_radius, z_cap],
                    [self.cap_radius, h - edge],
                    [self.cap_radius - edge, h],
                    [0.0, h],
                ],
            ]
        )


def build_bottle(p: BottleParams) -> trimesh.Trimesh:
    """Watertight solid bottle from its parameters."""
    return geo.finish(geo.revolve_profile(p.profile(), p.sections))
