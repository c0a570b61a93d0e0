"""Physics checks in pybullet (DIRECT, no display): does a grasp hold, does a placement stay.

`check_grasp` closes a gripper at a predicted pose on the true object mesh, lifts it
10 cm and shakes it; `check_placement` releases a child object at its predicted pose
on a fixed parent (mug on tree, bowl on mug, bottle in container). Object meshes are
split into convex hulls with pybullet's V-HACD, cached on disk by mesh hash. Needs the
`physics` extra (pybullet).
"""

from warp.physics.convex import ConvexParts, VhacdConfig, convex_decomposition
from warp.physics.grasp_check import GraspCheckConfig, GraspOutcome, check_grasp
from warp.physics.place_check import (
    PlaceCheckConfig,
    PlaceOutcome,
    check_placement,
    rndf_settings,
)
from warp.physics.world import World, WorldConfig

__all__ = [
    "ConvexParts",
    "GraspCheckConfig",
    "GraspOutcome",
    "PlaceCheckConfig",
    "PlaceOutcome",
    "VhacdConfig",
    "World",
    "WorldConfig",
    "check_grasp",
    "check_placement",
    "convex_decomposition",
    "rndf_settings",
]
