"""Grasp check: close a parallel-jaw gripper on the true object, lift 10 cm, shake.

The gripper becomes a pybullet multibody: the palm is the base, driven by a fixed
constraint whose pivot is moved along the lift and shake trajectory (a kinematic arm
with a force limit), and each finger is a link on a prismatic joint along its closing
direction, position-controlled towards closed with a force limit (the grip force).
The object is the *true* mesh as a compound of V-HACD hulls, resting on the table.

Success: after closing, lifting, shaking and holding, the object is still touching a
finger, is off the table and has risen at least half the lift height. A gripper that
starts interpenetrating the object or the table by more than `max_penetration` fails
at once (the arm could not have put it there); that depth is measured against the
exact object mesh, so V-HACD's inflated hulls do not count against a grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from warp.errors import WarpError
from warp.physics.world import World, WorldConfig, pose_to_bullet


@dataclass(frozen=True)
class GraspCheckConfig:
    """Grasp check protocol and contact settings (defaults: Panda-like, 0.25 kg object)."""

    world: WorldConfig = WorldConfig()
    object_mass: float = 0.25  # kg
    object_friction: float = 0.8
    finger_friction: float = 1.0
    finger_force: float = 40.0  # N per finger (Panda: 70 N continuous, both fingers)
    finger_speed: float = 0.1  # m/s closing speed
    open_margin: float = 0.02  # m opened beyond `width` when no `opening` is given
    max_penetration: float = 0.005  # m, gripper vs object/table before closing
    settle_s: float = 0.3
    close_s: float = 0.6
    lift: float = 0.10  # m
    lift_s: float = 1.0
    shake_s: float = 1.5
    shake_amplitude: float = 0.02  # m
    shake_angle: float = 0.25  # rad
    shake_hz: float = 2.0
    hold_s: float = 0.5
    arm_force: float = 800.0  # N, constraint holding the palm on its trajectory
    contact_tolerance: float = 0.003  # m
    # The object is held where it stands (a fixed constraint of at most this force, N)
    # until the fingers have closed, then let go for the lift: a mesh that cannot stand
    # on its own (a ShapeNet bottle resting on a 1 mm bump under a 2 cm base tips over
    # in 0.5 s untouched) is judged on the grasp, not on falling over before it. Small
    # next to the fingers' 40 N, so a finger that hits the object still shoves it.
    # 0 = off.
    hold_force: float = 5.0


@dataclass(frozen=True)
class GraspOutcome:
    """What happened to a grasped object."""

    success: bool
    reason: str  # "ok" | "collision" | "dropped" | "not lifted" | "on table"
    penetration: float  # m, deepest initial gripper interpenetration
    rise: float  # m the object's centre rose over the whole test
    touching_finger: bool


@dataclass(frozen=True)
class GripperBodyGeometry:
    """What the simulator needs of a gripper: hull point sets and finger strokes."""

    palm: np.ndarray | None  # (P, 3) palm points (their convex hull is the palm)
    fingers_open: tuple[np.ndarray, np.ndarray]  # finger points at max opening
    directions: tuple[np.ndarray, np.ndarray]  # unit closing direction of each finger
    stroke: float  # m each finger travels from max to min opening
    max_width: float
    min_width: float


def gripper_geometry(gripper) -> GripperBodyGeometry:
    """Palm and finger hulls from a `warp.gripper.Gripper`.

    `finger_meshes(width)` at the full and the smallest opening give each finger's
    closing direction and stroke; the palm is `palm_mesh()` (or, for a gripper that
    only offers `meshes(width)`, the vertices of it that are on neither finger).
    """
    w_max = float(gripper.max_width)
    w_min = float(getattr(gripper, "min_width", 0.0))
    if not w_max > w_min:
        raise WarpError(f"gripper {getattr(gripper, 'name', '?')}: max_width must exceed min_width")
    open_l, open_r = gripper.finger_meshes(w_max)
    shut_l, shut_r = gripper.finger_meshes(w_min)
    dirs, strokes = [], []
    for a, b in ((open_l, shut_l), (open_r, shut_r)):
        d = np.asarray(b.vertices).mean(0) - np.asarray(a.vertices).mean(0)
        n = float(np.linalg.norm(d))
        if n < 1e-6:
            raise WarpError("gripper fingers do not move between max and min opening")
        dirs.append(d / n)
        strokes.append(n)
    if hasattr(gripper, "palm_mesh"):
        palm = np.asarray(gripper.palm_mesh().vertices, dtype=np.float64)
    else:
        whole = np.asarray(gripper.meshes(w_max).vertices, dtype=np.float64)
        dist, _ = cKDTree(np.vstack([open_l.vertices, open_r.vertices])).query(whole)
        palm = whole[dist > 1e-7]
    return GripperBodyGeometry(
        palm=palm if len(palm) >= 4 else None,
        fingers_open=(np.asarray(open_l.vertices, float), np.asarray(open_r.vertices, float)),
        directions=(dirs[0], dirs[1]),
        stroke=float(np.mean(strokes)),
        max_width=w_max,
        min_width=w_min,
    )


def _add_gripper(w: World, geo: GripperBodyGeometry, T_world_gripper: np.ndarray, cfg):
    """The gripper multibody (base frame = gripper frame) and its arm constraint."""
    import pybullet

    c = w.client
    if geo.palm is not None:
        palm_shape = c.createCollisionShape(pybullet.GEOM_MESH, vertices=geo.palm.tolist())
    else:  # a tiny sphere at the tool point stands in for a missing palm
        palm_shape = c.createCollisionShape(pybullet.GEOM_SPHERE, radius=1e-3)
    shapes, positions = [], []
    for pts in geo.fingers_open:
        centre = pts.mean(0)
        shapes.append(c.createCollisionShape(pybullet.GEOM_MESH, vertices=(pts - centre).tolist()))
        positions.append(centre.tolist())
    pos, quat = pose_to_bullet(T_world_gripper)
    body = c.createMultiBody(
        baseMass=0.7,
        baseCollisionShapeIndex=palm_shape,
        basePosition=pos,
        baseOrientation=quat,
        baseInertialFramePosition=[0, 0, 0],
        linkMasses=[0.05, 0.05],
        linkCollisionShapeIndices=shapes,
        linkVisualShapeIndices=[-1, -1],
        linkPositions=positions,
        linkOrientations=[[0, 0, 0, 1]] * 2,
        linkInertialFramePositions=[[0, 0, 0]] * 2,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
        linkParentIndices=[0, 0],
        linkJointTypes=[pybullet.JOINT_PRISMATIC] * 2,
        linkJointAxis=[d.tolist() for d in geo.directions],
    )
    for j in (0, 1):
        c.changeDynamics(
            body,
            j,
            lateralFriction=cfg.finger_friction,
            jointLowerLimit=0.0,
            jointUpperLimit=geo.stroke,
            rollingFriction=1e-3,
            spinningFriction=1e-3,
        )
    c.setCollisionFilterPair(body, body, 0, 1, 0)
    for j in (0, 1):
        c.setCollisionFilterPair(body, body, -1, j, 0)
    return body, _pin(c, body, pos, quat, cfg.arm_force)


def _pin(c, body: int, pos, quat, max_force: float) -> int:
    """A fixed constraint holding `body` at world pose (pos, quat) with at most `max_force`."""
    import pybullet

    pin = c.createConstraint(
        body, -1, -1, -1, pybullet.JOINT_FIXED, [0, 0, 0], [0, 0, 0], pos,
        childFrameOrientation=quat,
    )  # fmt: skip
    c.changeConstraint(pin, maxForce=max_force)
    return pin


def check_grasp(
    object_mesh: trimesh.Trimesh,
    T_world_object: np.ndarray,
    gripper,
    T_world_gripper: np.ndarray,
    width: float,
    config: GraspCheckConfig = GraspCheckConfig(),
    *,
    seed: int = 0,
    opening: float | None = None,
) -> GraspOutcome:
    """Close `gripper` at `T_world_gripper` on the object, lift, shake; judge the hold.

    `object_mesh` is the true mesh in its own frame (metres), resting on the table
    z = 0 at `T_world_object`; `width` is the predicted contact width: the fingers start
    at `opening` (a `Grasp.opening`, the pre-grasp opening the transfer checked) or else
    at `width + open_margin`, capped at the gripper's stroke. `seed` draws the shake
    axes, so the same inputs and seed replay exactly.
    """
    geo = gripper_geometry(gripper)
    T_wg = np.asarray(T_world_gripper, dtype=np.float64)
    rng = np.random.default_rng(seed)
    start = float(width) + config.open_margin if opening is None else float(opening)
    start_width = float(np.clip(start, geo.min_width, geo.max_width))
    # joint travel from fully open (the finger links are built at max_width)
    q0 = (geo.max_width - start_width) / (geo.max_width - geo.min_width) * geo.stroke
    with World(config.world) as w:
        c = w.client
        table = w.add_table()
        obj = w.add_mesh(
            object_mesh,
            T_world_object,
            mass=config.object_mass,
            friction=config.object_friction,
        )
        body, arm = _add_gripper(w, geo, T_wg, config)
        for j in (0, 1):
            c.resetJointState(body, j, q0)
        # against the exact object mesh (a static probe, removed again): the object's
        # hulls are inflated by V-HACD's voxels, the gripper's box hulls are exact
        probe = w.add_mesh(object_mesh, T_world_object, mass=0.0, exact=True)
        pen = max(w.penetration(body, probe.id), w.penetration(body, table))
        w.remove(probe.id)
        if pen > config.max_penetration:
            return GraspOutcome(False, "collision", pen, 0.0, False)
        import pybullet

        def com_z() -> float:
            return float((w.object_pose(obj) @ np.append(obj.com, 1.0))[2])

        hold = None
        if config.hold_force > 0:
            pos0, quat0 = c.getBasePositionAndOrientation(obj.id)
            hold = _pin(c, obj.id, pos0, quat0, config.hold_force)
        w.step(w.steps_for(config.settle_s))
        z_start = com_z()
        for j in (0, 1):
            c.setJointMotorControl2(
                body,
                j,
                pybullet.POSITION_CONTROL,
                targetPosition=geo.stroke,
                force=config.finger_force,
                maxVelocity=config.finger_speed,
            )
        w.step(w.steps_for(config.close_s))
        if hold is not None:
            c.removeConstraint(hold)

        def move(T: np.ndarray) -> None:
            pos, quat = pose_to_bullet(T)
            c.changeConstraint(
                arm, jointChildPivot=pos, jointChildFrameOrientation=quat, maxForce=config.arm_force
            )
            c.stepSimulation()

        lift_T = np.eye(4)
        n_lift = w.steps_for(config.lift_s)
        for k in range(1, n_lift + 1):
            lift_T[2, 3] = config.lift * k / n_lift
            move(lift_T @ T_wg)
        T_top = lift_T @ T_wg
        axis_t = rng.normal(size=3)
        axis_t[2] *= 0.5
        axis_t /= np.linalg.norm(axis_t)
        axis_r = rng.normal(size=3)
        axis_r /= np.linalg.norm(axis_r)
        n_shake = w.steps_for(config.shake_s)
        dt = config.world.time_step
        for k in range(1, n_shake + 1):
            s = np.sin(2.0 * np.pi * config.shake_hz * k * dt)
            T = np.eye(4)
            T[:3, :3] = Rotation.from_rotvec(axis_r * config.shake_angle * s).as_matrix()
            T[:3, 3] = axis_t * config.shake_amplitude * s
            # rotate about the tool point, translate in the world
            T_k = T_top.copy()
            T_k[:3, :3] = T[:3, :3] @ T_top[:3, :3]
            T_k[:3, 3] = T_top[:3, 3] + T[:3, 3]
            move(T_k)
        move(T_top)
        w.step(w.steps_for(config.hold_s))
        rise = com_z() - z_start
        held = any(
            bool(c.getClosestPoints(body, obj.id, config.contact_tolerance, linkIndexA=j))
            for j in (0, 1)
        )
        on_table = w.touching(obj.id, table, config.contact_tolerance)
    if not held:
        reason = "dropped"
    elif on_table:
        reason = "on table"
    elif rise < 0.5 * config.lift:
        reason = "not lifted"
    else:
        reason = "ok"
    return GraspOutcome(reason == "ok", reason, pen, rise, held)
