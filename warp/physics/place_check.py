"""Placement check, the R-NDF / Interaction Warping simulated protocol (paper Table 1).

The parent (tree, mug, container) is fixed at its pose on the table (as its exact
triangle mesh, see `WorldConfig.exact_static`); the child (V-HACD hulls) is put at the
predicted pose and released. It fails at once if it starts interpenetrating the
parent or the table by more than `max_penetration` (measured with pybullet closest
points before any step, so a prediction cannot "succeed" by being pushed out of a
collision); otherwise the world runs for `settle_s` seconds and the placement succeeds
when the child touches the parent, does not touch the table, and has not "dropped":
fallen more than `max_drop`, or (with `min_support_height`) come to rest touching the
parent only low down, as a mug that slid off a branch onto the tree's foot does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from warp.physics.world import World, WorldConfig


@dataclass(frozen=True)
class PlaceCheckConfig:
    """Placement check thresholds and settings."""

    world: WorldConfig = WorldConfig()
    child_mass: float = 0.2  # kg
    friction: float = 0.6
    max_penetration: float = 0.005  # m, before release
    settle_s: float = 2.0
    max_drop: float | None = 0.10  # m the child's centre may fall while settling (None: any)
    # fraction of the parent's height: the child must touch the parent above it (None: off).
    # For hanging, where swinging into the hang drops a mug's centre by up to ~10 cm.
    min_support_height: float | None = None
    contact_tolerance: float = 0.002  # m


@dataclass(frozen=True)
class PlaceOutcome:
    """What happened to a released child."""

    success: bool
    reason: str  # "ok" | "penetration" | "fell to table" | "dropped" | "no support"
    penetration: float  # m, deepest initial interpenetration (parent or table)
    drop: float  # m the child's centre of mass fell
    touching_parent: bool
    touching_table: bool
    T_world_child_final: np.ndarray  # (4, 4) pose after settling


def _penetration(
    w: World, child_mesh, T_child, child_id, parent_mesh, T_parent, parent_id
) -> float:
    """Child/parent interpenetration before release, from pybullet closest points.

    Measured twice, each time exact on one side: child hulls against the exact parent,
    and the exact child (a probe, removed again) against the parent's hulls. V-HACD
    artefacts (voxel inflation, a hull's chord across a mug handle's opening) only add
    depth, so the smaller reading is the better estimate of the true depth.
    """
    one = w.penetration(child_id, parent_id)
    probe_child = w.add_mesh(child_mesh, T_child, mass=0.0, exact=True)
    probe_parent = w.add_mesh(parent_mesh, T_parent, mass=0.0, exact=False)
    other = w.penetration(probe_child.id, probe_parent.id)
    w.remove(probe_child.id)
    w.remove(probe_parent.id)
    return min(one, other)


def _z_range(mesh: trimesh.Trimesh, T_world: np.ndarray) -> tuple[float, float]:
    z = np.asarray(mesh.vertices) @ np.asarray(T_world)[2, :3] + np.asarray(T_world)[2, 3]
    return float(z.min()), float(z.max())


def _table_penetration(mesh: trimesh.Trimesh, T_world: np.ndarray) -> float:
    """How far the exact mesh reaches below the table plane z = 0, metres."""
    z = np.asarray(mesh.vertices) @ np.asarray(T_world)[2, :3] + np.asarray(T_world)[2, 3]
    return max(0.0, -float(z.min()))


def _outside_footprint(xy: np.ndarray, mesh: trimesh.Trimesh, T_world: np.ndarray) -> bool:
    """Whether any of the table points `xy` lies outside the parent's footprint (the 2D
    convex hull of its world vertices)."""
    if len(xy) == 0:
        return False
    from scipy.spatial import Delaunay, QhullError

    v = np.asarray(mesh.vertices) @ np.asarray(T_world)[:3, :3].T + np.asarray(T_world)[:3, 3]
    try:
        inside = Delaunay(v[:, :2]).find_simplex(xy) >= 0
    except QhullError:  # a degenerate (flat) footprint holds nothing
        return True
    return bool((~inside).any())


def check_placement(
    child_mesh: trimesh.Trimesh,
    T_world_child: np.ndarray,
    parent_mesh: trimesh.Trimesh,
    T_world_parent: np.ndarray,
    config: PlaceCheckConfig = PlaceCheckConfig(),
) -> PlaceOutcome:
    """Release `child_mesh` at `T_world_child` onto the fixed `parent_mesh`; judge it.

    Meshes are in their own frames (metres); the table is the plane z = 0 of the world.
    """
    T_world_child = np.asarray(T_world_child, dtype=np.float64)
    with World(config.world) as w:
        table = w.add_table()
        parent = w.add_mesh(parent_mesh, T_world_parent, mass=0.0, friction=config.friction)
        child = w.add_mesh(
            child_mesh, T_world_child, mass=config.child_mass, friction=config.friction
        )
        pen = max(
            _penetration(
                w, child_mesh, T_world_child, child.id, parent_mesh, T_world_parent, parent.id
            ),
            _table_penetration(child_mesh, T_world_child),
        )
        if pen > config.max_penetration:
            return PlaceOutcome(False, "penetration", pen, 0.0, True, False, T_world_child)
        z0 = (T_world_child @ np.append(child.com, 1.0))[2]
        w.step(w.steps_for(config.settle_s))
        T_end = w.object_pose(child)
        drop = float(z0 - (T_end @ np.append(child.com, 1.0))[2])
        contacts = w.client.getClosestPoints(child.id, parent.id, config.contact_tolerance)
        on_parent = bool(contacts)
        low = False
        if config.min_support_height is not None and on_parent:
            z = max(p[6][2] for p in contacts)  # highest contact point on the parent
            lo, hi = _z_range(parent_mesh, T_world_parent)
            low = bool(z < lo + config.min_support_height * (hi - lo))
        table_pts = w.client.getClosestPoints(child.id, table, config.contact_tolerance)
        on_table = _outside_footprint(
            np.asarray([p[6][:2] for p in table_pts]).reshape(-1, 2), parent_mesh, T_world_parent
        )
    if on_table:
        reason = "fell to table"
    elif low or (config.max_drop is not None and drop > config.max_drop):
        reason = "dropped"
    elif not on_parent:
        reason = "no support"
    else:
        reason = "ok"
    return PlaceOutcome(reason == "ok", reason, pen, drop, on_parent, on_table, T_end)
