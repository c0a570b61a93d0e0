"""Physics benchmark: one-demo placements (paper Table 1) and grasps, checked in pybullet.

Each trial draws unseen objects from a mesh folder laid out like `../shared/data/meshes`
(ShapeNet mugs/bowls/bottles, Y up, rotated +90 deg about X and scaled to real sizes;
`tree_simple/` trees; `tree_rack/` racks sized to the mug as in R-NDF's evaluation;
`box/` containers sized to the bottle), renders ONE noisy partial
view of each object with the project's renderer (`recordings.synthetic`; `--views rndf`:
the four fused views of R-NDF's evaluation cameras, as the paper's numbers were made;
`--views all`: the whole true surface), fits the
category models (shipped `warp/models/`, learned from procedural shapes, or `--models
DIR`), transfers the shipped one-demo interaction points (`warp/demos/`, recorded on the
models' canonical procedural shapes, so never on an object under test) and checks the
result in physics (`warp.physics`): the child is released at the predicted pose on the
fixed parent; the gripper closes at the predicted grasp on the true mesh, lifts and
shakes it.

    .venv/bin/python benchmarks/physics_bench.py                 # default: 3 trials each
    .venv/bin/python benchmarks/physics_bench.py --trials 100    # the issue's protocol
    .venv/bin/python benchmarks/physics_bench.py --trials 100 --views rndf  # four cameras
    .venv/bin/python benchmarks/physics_bench.py --meshes DIR --seed 3 --json out.json

Start conditions (R-NDF): "upright" = child standing on the table at a random yaw,
"arbitrary" = child in a uniformly random orientation resting on the table (fitted
without the upright prior).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from warp.physics.convex import quiet_native_stdout

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

FORMAT = "iw-physics-bench"
VERSION = 1
DEFAULT_MESHES = REPO.parent / "shared" / "data" / "meshes"
DEFAULT_JSON = REPO / "benchmarks" / "results" / "physics.json"

# Paper (Biza et al. 2023) Table 1, one demonstration: upright / arbitrary success %.
# Its mug-on-tree row was measured on R-NDF's synthetic racks (`syn_rack_easy`, the
# `tree_rack/` folder; the reference code's run script passes `--parent_class
# syn_rack_easy`), each drawn at 0.25-0.35 of its normalized mesh like the mug, with
# four fused cameras, not on `tree_simple` trees (the run script writes it to
# `mug_on_tree_*.txt`). See the README's physics section.
PAPER = {
    "mug_on_tree": (86, 83),
    "bowl_on_mug": (82, 84),
    "bottle_in_container": (62, 60),
    "mug_on_rack": (86, 83),  # the same row: both tasks compare with it
}
GRASP_TARGET = 95  # issue 4: target grasp success on unseen objects, %
FIT_RETRIES = 2  # refits of a fit under 0.5 confidence (`iw process --fit-retries`, off there)


@dataclass(frozen=True)
class Task:
    name: str
    child: str  # category of the child (model name and mesh folder)
    parent: str  # category of the parent model
    parent_folder: str  # mesh folder of the parent instances
    demo: str  # shipped demo file stem
    hang: bool = False  # judged by where the child rests (on the parent above its foot)


TASKS = (
    Task("mug_on_tree", "mug", "tree", "tree_simple", "mug_on_tree", hang=True),
    Task("bowl_on_mug", "bowl", "mug", "mug", "bowl_on_mug"),
    Task("bottle_in_container", "bottle", "box", "box", "bottle_in_box"),
    # last, so that the other tasks' draws (seeded by the task's index) stay as they were
    Task("mug_on_rack", "mug", "rack", "tree_rack", "mug_on_rack", hang=True),
)
CONDITIONS = ("upright", "arbitrary")
GRASP_CATEGORIES = ("mug", "bowl", "bottle")

# Real sizes (metres): (quantity, low, high) where quantity is "height" or "across".
SIZES = {
    "mug": ("height", 0.08, 0.12),
    "bowl": ("across", 0.12, 0.20),
    "bottle": ("height", 0.15, 0.30),
    "tree": ("height", 0.25, 0.40),
}
Y_UP = {"mug", "bowl", "bottle"}  # ShapeNet folders


# ----------------------------------------------------------------------------- objects
def mesh_files(root: Path, folder: str) -> list[Path]:
    d = root / folder
    files = sorted(p for p in d.glob("*") if p.suffix.lower() in (".obj", ".stl", ".ply"))
    if not files:
        raise SystemExit(f"physics_bench: error: no meshes in {d}")
    return files


def load_raw(path: Path, y_up: bool) -> trimesh.Trimesh:
    """A mesh file as one Trimesh, Z up (ShapeNet's Y up rotated +90 deg about X)."""
    mesh = trimesh.load(path, force="mesh", process=False)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SystemExit(f"physics_bench: error: {path} holds no triangles")
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)  # merge soup vertices
    if y_up:
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return mesh


def canonical(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Resting on z = 0, bounding box centred in x and y (the project's object frame)."""
    lo, hi = mesh.bounds
    m = mesh.copy()
    m.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return m


def sized(mesh: trimesh.Trimesh, category: str, rng: np.random.Generator) -> trimesh.Trimesh:
    """Uniformly scaled to a size drawn from the category's real range."""
    quantity, lo, hi = SIZES[category]
    ext = mesh.extents
    now = ext[2] if quantity == "height" else max(ext[0], ext[1])
    m = mesh.copy()
    m.apply_scale(float(rng.uniform(lo, hi)) / float(now))
    return canonical(m)


def container_for(box: trimesh.Trimesh, child: trimesh.Trimesh, rng) -> trimesh.Trimesh:
    """A container scaled so its smaller opening side is 1.3-1.6x the child's width and
    its walls at least 40 % of the child's height (a box "a little larger" than it)."""
    ext = box.extents
    across = max(child.extents[0], child.extents[1])
    s_xy = float(rng.uniform(1.3, 1.6)) * across / min(ext[0], ext[1])
    s_z = max(s_xy, 0.4 * child.extents[2] / ext[2])
    m = box.copy()
    m.apply_scale([s_xy, s_xy, s_z])
    return canonical(m)


# R-NDF's evaluation draws the scale of a mug and of a rack, each from 0.25-0.35 of its
# normalized mesh (`scale_hl` in evaluate_relations_multi_ndf.py; the paper's run_warp.py
# keeps it): the pair's relative size, which decides whether the peg passes the handle.
RNDF_PAIR_SCALE = (0.25, 0.35)


def rack_for(rack: trimesh.Trimesh, child_raw: trimesh.Trimesh, child: trimesh.Trimesh, rng):
    """A rack sized to its mug as in R-NDF's evaluation: both normalized meshes drawn at
    0.25-0.35 scale, then the pair scaled together so the mug has its real size. With
    8-12 cm mugs and the `tree_rack` meshes that makes racks of 9-36 cm (about 19 cm for
    a 10 cm mug), pegs about 1-2 cm thick."""
    s_mug, s_rack = rng.uniform(*RNDF_PAIR_SCALE, size=2)
    per_unit = child.extents[2] / (s_mug * child_raw.extents[2])  # metres per R-NDF unit
    m = rack.copy()
    m.apply_scale(float(per_unit * s_rack))
    return canonical(m)


# A mug's handle counts as seen when at least this many points of the child's view lie
# within HANDLE_NEAR of its true surface. One view, seed 3: seen handles showed 48-1370
# points on the rack views, 43 or more on the tree views; unseen ones at most 26 and 37.
HANDLE_SEEN_MIN = 40
HANDLE_NEAR = 0.003  # m
# The method's own view of the same thing: a placement's `child_seen` (the fraction of the
# demo's child anchors with an observed point within 1 cm of where the fit put them). One
# view, seed 3, mug on rack: below 0.5 the rack held 33 / 18 % of mugs, above it 73 / 79 %.
CHILD_SEEN_SPLIT = 0.5


def foot_axis(vertices: np.ndarray) -> np.ndarray:
    """(x, y) of an upright mug's vertical axis: the centre of its lowest 3 % (the round
    foot, which no handle reaches down to)."""
    v = np.asarray(vertices)
    foot = v[v[:, 2] < v[:, 2].min() + 0.03 * np.ptp(v[:, 2])]
    return 0.5 * (foot[:, :2].min(axis=0) + foot[:, :2].max(axis=0))


def handle_surface(mesh: trimesh.Trimesh, n: int = 20000, seed: int = 0) -> np.ndarray:
    """Surface samples (mesh frame, (M, 3)) of an upright mug's handle: those farther from
    the axis through its foot's centre than 1.25x the body's median radius above 30 % of
    its height. On the five ShapeNet mugs: 3-8 % of the surface, within 11 degrees of
    one direction about the axis."""
    v = np.asarray(mesh.vertices)
    axis = foot_axis(v)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    r = np.linalg.norm(pts[:, :2] - axis, axis=1)
    body = r[pts[:, 2] > v[:, 2].min() + 0.3 * np.ptp(v[:, 2])]
    return pts[r > 1.25 * np.median(body)]


def handle_seen_points(mesh: trimesh.Trimesh, T_world_object: np.ndarray, cloud) -> int:
    """How many observed points (world) lie within HANDLE_NEAR of the mug's true handle."""
    from scipy.spatial import cKDTree

    from warp.kabsch import transform_points

    h = handle_surface(mesh)
    c = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
    c = c[np.isfinite(c).all(axis=1)]
    if not len(h) or not len(c):
        return 0
    handle = transform_points(np.asarray(T_world_object, dtype=np.float64), h)
    return int((cKDTree(handle).query(c)[0] < HANDLE_NEAR).sum())


def random_yaw_pose(rng, xy_centre, spread=0.05) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
    T[:2, 3] = np.asarray(xy_centre) + rng.uniform(-spread, spread, 2)
    return T


def resting_pose(mesh: trimesh.Trimesh, R: np.ndarray, xy) -> np.ndarray:
    """Rotation R, then moved so the mesh rests on z = 0 with its bounding box at xy."""
    v = np.asarray(mesh.vertices) @ R.T
    lo, hi = v.min(0), v.max(0)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [xy[0] - (lo[0] + hi[0]) / 2, xy[1] - (lo[1] + hi[1]) / 2, -lo[2]]
    return T


# ---------------------------------------------------------------------------- perception
RNDF_AZIMUTHS_DEG = (20.0, 160.0, 210.0, 330.0)  # R-NDF's eval cameras (default_cam_cfg)
RNDF_DISTANCE = 0.9  # m from the focus point
RNDF_ELEVATION_DEG = 25.0  # looking down (R-NDF's pitch -25)
SCENE_FOCUS = (0.0, 0.025, 0.1)  # between the child's and the parent's spots, above the table


@dataclasses.dataclass(frozen=True)
class Seen:
    """What the method sees of one object: its points (world, (N, 3) float32) and the
    centres of the cameras that saw them ((K, 3), None when nothing is hidden), with
    `camera_index` (N,) saying which camera saw each point when there are several."""

    cloud: np.ndarray
    camera: np.ndarray | None
    camera_index: np.ndarray | None = None


def rndf_cameras():
    """The four cameras of R-NDF's evaluation, whose fused clouds the paper's numbers
    come from: 0.9 m from the scene's focus, 25 degrees down, at yaws 20, 160, 210, 330."""
    from recordings.synthetic import CameraConfig

    return [
        CameraConfig(
            distance=RNDF_DISTANCE,
            elevation_deg=RNDF_ELEVATION_DEG,
            azimuth_deg=a,
            target=SCENE_FOCUS,
        )
        for a in RNDF_AZIMUTHS_DEG
    ]


def observe(mesh, T_world_object, rng, noise=True, cameras=None) -> Seen:
    """One rendered, noisy depth view of the object alone on the table, from a camera drawn
    from `rng`; with `cameras`, their views fused instead (the same numbers are drawn from
    `rng` either way, so a trial's later draws do not depend on it)."""
    from recordings.synthetic import CameraConfig, SceneObject, render_tabletop

    world = mesh.copy()
    world.apply_transform(T_world_object)
    lo, hi = world.bounds
    target = tuple(float(v) for v in (lo + hi) / 2)
    cam = CameraConfig(
        distance=float(0.45 + 1.2 * np.linalg.norm(hi - lo)),
        elevation_deg=float(rng.uniform(25, 55)),
        azimuth_deg=float(rng.uniform(-180, 180)),
        target=target,
    )
    seed = int(rng.integers(2**31))
    clouds, centres, index = [], [], []
    # Back-projected in float64 here, not with `pipeline.clouds.backproject` (float32):
    # the committed results were made this way, and a fit moves with the last bit.
    for i, c in enumerate(cameras or [cam]):
        frame = render_tabletop(
            [SceneObject("obj", "object", mesh, T_world_object)],
            n_frames=1,
            seed=seed + i,
            noise=noise,
            camera=c,
        )[0]
        mask = (frame.ground_truth.instance_mask == 1) & (frame.depth > 0)
        v, u = np.nonzero(mask)
        z = frame.depth[v, u].astype(np.float64)
        K = frame.K
        pc = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=1)
        T = frame.world_from_camera()
        if cameras is not None and not len(pc):
            continue  # this camera does not see the object: it tells the fit nothing
        clouds.append(pc @ T[:3, :3].T + T[:3, 3])
        index.append(np.full(len(pc), len(centres), dtype=np.int64))
        centres.append(T[:3, 3].copy())
    cloud = np.concatenate(clouds).astype(np.float32)
    if cameras is None:
        return Seen(cloud, centres[0])
    return Seen(cloud, np.stack(centres), np.concatenate(index))


def surface_cloud(mesh, T_world_object, seed: int, n: int = 4000) -> np.ndarray:
    """Points all over the object's true surface above the table (world, (N, 3) float32):
    `--views all`, perception without occlusion or noise, an upper bound for one view."""
    world = mesh.copy()
    world.apply_transform(T_world_object)
    pts, _ = trimesh.sample.sample_surface(world, n, seed=seed)
    return pts[pts[:, 2] > 0.002].astype(np.float32)


def fit(model, seen: Seen, upright: bool, seed: int, retries: int = FIT_RETRIES):
    from warp.fit import FitConfig, fit_shape

    cfg = FitConfig(
        upright=upright,
        up=(0.0, 0.0, 1.0) if upright else None,
        camera=seen.camera,
        camera_index=seen.camera_index,
        seed=seed,
        retries=retries,
    )
    return fit_shape(model, seen.cloud, cfg)


def handle_along_x(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mug turned about z so that its handle points along +x: the handle is what
    reaches farthest from the axis through the centre of the (round) foot, which no
    handle reaches down to."""
    v = np.asarray(mesh.vertices)
    off = v[:, :2] - foot_axis(v)
    r = np.linalg.norm(off, axis=1)
    d = off[r >= np.percentile(r, 97)].mean(axis=0)
    m = mesh.copy()
    m.apply_transform(trimesh.transformations.rotation_matrix(-np.arctan2(d[1], d[0]), [0, 0, 1]))
    return m


def holdout_model(category: str, train: list[Path], y_up: bool, cache: Path | None, seed: int = 0):
    """A category model learned (as the shipped ones, `warp.build_models`) from the mesh
    files `train`, each sized to the middle of the category's real range: the paper's
    protocol, where models come from training instances of the test set's own family.
    Cached under `cache` by the training files' contents and the learning settings."""
    import hashlib

    from warp.build_models import ROUND, SHIPPED_CONFIG
    from warp.learn import learn_category
    from warp.model import load_model

    # the preparation's version too (3: mugs turned handle +x), so a change refreshes it
    key = f"3|{category}|{y_up}|{seed}|{SHIPPED_CONFIG}|{SIZES[category]}"
    h = hashlib.sha256(key.encode())
    for f in sorted(train):
        h.update(f.name.encode() + f.read_bytes())
    path = cache / f"{category}-{h.hexdigest()[:16]}.npz" if cache else None
    if path is not None and path.is_file():
        return load_model(path)
    quantity, lo, hi = SIZES[category]
    meshes = []
    for f in train:
        m = canonical(load_raw(f, y_up))
        if category == "mug":  # the project's mug frame: handle along +x (the demos need it)
            m = canonical(handle_along_x(m))
        ext = m.extents
        m.apply_scale(0.5 * (lo + hi) / float(ext[2] if quantity == "height" else max(ext[:2])))
        meshes.append(canonical(m))
    model = learn_category(
        meshes,
        category=category,
        seed=seed,
        names=[str(f) for f in train],
        progress=False,
        config=SHIPPED_CONFIG,
    )
    meta = dict(model.metadata, source="physics_bench --holdout", round=category in ROUND)
    model = dataclasses.replace(model, metadata=meta)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        model.save(path)
    return model


# -------------------------------------------------------------------------------- trials
def placement_trial(task, condition, k, ctx) -> dict:
    from warp.physics import check_placement, rndf_settings

    rng = np.random.default_rng([ctx.seed, TASKS.index(task), CONDITIONS.index(condition), k])
    files_c = ctx.files[task.child]
    files_p = ctx.files[task.parent_folder]
    fc = files_c[int(rng.integers(len(files_c)))]
    fp = files_p[int(rng.integers(len(files_p)))]
    child = sized(ctx.raw(fc, task.child in Y_UP), task.child, rng)
    parent_raw = ctx.raw(fp, task.parent_folder in Y_UP)
    if task.parent_folder == "box":
        parent = container_for(canonical(parent_raw), child, rng)
    elif task.parent == "rack":
        parent = rack_for(canonical(parent_raw), ctx.raw(fc, task.child in Y_UP), child, rng)
    else:
        parent = sized(canonical(parent_raw), task.parent, rng)
    T_parent = random_yaw_pose(rng, (0.0, 0.25))
    if condition == "upright":
        R = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
    else:
        R = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    T_child = resting_pose(child, R, (0.0, -0.2) + rng.uniform(-0.05, 0.05, 2))
    rec = {
        "task": task.name,
        "condition": condition,
        "trial": k,
        "child": fc.name,
        "parent": fp.name,
    }
    try:
        seen_c = ctx.perceive(child, T_child, rng, k)
        seen_p = ctx.perceive(parent, T_parent, rng, k, views=ctx.parent_views)
        if task.child == "mug":  # what a hang can know of the handle it hangs by
            rec["handle_seen_points"] = handle_seen_points(child, T_child, seen_c.cloud)
        model_c = ctx.trial_model(task.child, task.child, fc)
        model_p = ctx.trial_model(task.parent, task.parent_folder, fp)
        fit_c = fit(model_c, seen_c, condition == "upright", ctx.seed + k, ctx.fit_retries)
        fit_p = fit(model_p, seen_p, True, ctx.seed + k, ctx.fit_retries)
        demo = ctx.trial_place_demo(task, model_c, model_p)
        placement = demo.transfer(
            fit_c,
            fit_p,
            parent_cloud=seen_p.cloud,
            child_cloud=seen_c.cloud,
            **ctx.transfer_options,
        )
    except Exception as exc:  # a failed fit or transfer is a failed trial, with its reason
        why = f"perception: {type(exc).__name__}: {exc}"
        extra = {"rndf_success": False, "rndf_reason": why} if len(ctx.judges) > 1 else {}
        return {**rec, "success": False, "reason": why, **extra}
    # move the TRUE child by the motion predicted for its fitted frame
    motion = placement.T_world_child @ np.linalg.inv(fit_c.T_world_object)
    T_new = motion @ T_child
    rec["fit_confidence"] = [round(float(fit_c.confidence), 3), round(float(fit_p.confidence), 3)]
    rec["child_seen"] = round(float(placement.child_seen), 3)
    rec["parent_seen"] = round(float(placement.parent_seen), 3)
    for judge in ctx.judges:
        config = ctx.place_config if judge == "ours" else rndf_settings(ctx.place_config)
        if task.hang:  # swinging into a hang drops the centre far; judge where it rests
            config = dataclasses.replace(config, max_drop=None, min_support_height=0.15)
        out = check_placement(child, T_new, parent, T_parent, config)
        key = "" if judge == ctx.judges[0] else f"{judge}_"
        rec[f"{key}success"] = out.success
        rec[f"{key}reason"] = out.reason
        rec[f"{key}penetration_mm"] = round(out.penetration * 1000, 2)
        rec[f"{key}drop_mm"] = round(out.drop * 1000, 1)
    return rec


def grasp_trial(category, k, ctx) -> dict:
    from warp.interaction import rank_grasps
    from warp.physics import check_grasp

    rng = np.random.default_rng([ctx.seed, 100 + GRASP_CATEGORIES.index(category), k])
    files = ctx.files[category]
    f = files[int(rng.integers(len(files)))]
    mesh = sized(ctx.raw(f, category in Y_UP), category, rng)
    T_obj = random_yaw_pose(rng, (0.0, 0.0))
    rec = {"category": category, "trial": k, "object": f.name}
    try:
        seen = ctx.perceive(mesh, T_obj, rng, k)
        model = ctx.trial_model(category, category, f)
        fitted = fit(model, seen, True, ctx.seed + k, ctx.fit_retries)
        up = np.array([0.0, 0.0, 1.0])
        grasps = rank_grasps(
            ctx.trial_grasp_demos(category, model),
            fitted,
            ctx.gripper,
            cloud=seen.cloud,
            up=up,
            table=(up, 0.0),
        )
    except Exception as exc:
        return {**rec, "success": False, "reason": f"perception: {type(exc).__name__}: {exc}"}
    if not grasps:
        return {**rec, "success": False, "reason": "no grasp"}
    g = grasps[0]
    out = check_grasp(
        mesh,
        T_obj,
        ctx.gripper,
        g.T_world_gripper,
        g.width,
        ctx.grasp_config,
        seed=k,
        opening=g.opening,
    )
    return {
        **rec,
        "success": out.success,
        "reason": out.reason,
        "demo": g.demo,
        "collision_free": bool(g.collision_free),
        "penetration_mm": round(out.penetration * 1000, 2),
        "rise_mm": round(out.rise * 1000, 1),
    }


class Context:
    """Loaded models, demos, gripper, mesh lists and physics configs (one per run)."""

    def __init__(self, args) -> None:
        from warp.gripper import load_gripper
        from warp.physics import GraspCheckConfig, PlaceCheckConfig, WorldConfig

        self.seed = args.seed
        # "paper": the Kabsch pose as it comes; "ours": pushed out of the fitted parent
        # and lifted (`PlaceDemo.transfer` defaults)
        self.transfer_options = {"resolve": False, "lift": 0.0} if args.placement == "paper" else {}
        if args.lift is not None:
            self.transfer_options["lift"] = args.lift
        self.noise = not args.no_noise
        self.views = args.views
        self.parent_views = args.parent_views
        self.models_dir = args.models
        self.fit_retries = args.fit_retries
        self.demos_dir = args.demos
        world = WorldConfig(cache_dir=args.cache)
        self.place_config = PlaceCheckConfig(world=world)
        self.judges = ("ours", "rndf") if args.judge == "both" else (args.judge,)
        self.grasp_config = GraspCheckConfig(world=world)
        self.gripper = load_gripper(args.gripper)
        folders = {t.child for t in args.tasks} | {t.parent_folder for t in args.tasks}
        folders |= set(args.grasp)
        self.files = {f: mesh_files(args.meshes, f) for f in sorted(folders)}
        self._raw: dict = {}
        self._models: dict = {}
        self._demos = None
        self.demos_rebuilt = False
        self.holdout = frozenset(args.holdout)
        self.holdout_cache = args.cache / "holdout" if args.cache else None
        self.holdout_seconds = 0.0  # learning the held-out models (not cached ones)
        self._held: dict = {}  # (category, test file) -> model
        self._held_demos: dict = {}  # (demo name, fingerprints) -> demo

    def perceive(self, mesh, T_world_object, rng, k: int, views: str | None = None) -> Seen:
        """What the method sees of one object: one rendered view (`single`), the four fused
        views of R-NDF's evaluation cameras (`rndf`), or its whole surface (`all`, no
        camera: nothing is hidden); `views` None: the run's `--views`. The single view is
        drawn every time, so all settings test the same objects in the same poses."""
        views = views or self.views
        if views == "rndf":
            return observe(mesh, T_world_object, rng, self.noise, cameras=rndf_cameras())
        seen = observe(mesh, T_world_object, rng, self.noise)
        if views == "all":
            return Seen(surface_cloud(mesh, T_world_object, seed=self.seed + k), None)
        return seen

    def raw(self, path: Path, y_up: bool) -> trimesh.Trimesh:
        if path not in self._raw:
            self._raw[path] = load_raw(path, y_up)
        return self._raw[path]

    def model(self, category: str):
        from warp.model import load_model

        if category not in self._models:
            src = category if self.models_dir is None else self.models_dir / f"{category}.npz"
            self._models[category] = load_model(src)
        return self._models[category]

    def trial_model(self, category: str, folder: str, test: Path):
        """The model a trial fits `category` with: the shipped (or `--models`) one, or,
        for a `--holdout` category, one learned from every other mesh of its folder."""
        if category not in self.holdout:
            return self.model(category)
        key = (category, test)
        if key not in self._held:
            train = [f for f in self.files[folder] if f != test]
            if len(train) < 3:
                raise SystemExit(
                    f"physics_bench: error: --holdout {category} needs >= 4 meshes in "
                    f"{folder}/, found {len(train) + 1}"
                )
            t0 = time.perf_counter()
            self._held[key] = holdout_model(category, train, folder in Y_UP, self.holdout_cache)
            self.holdout_seconds += time.perf_counter() - t0
        return self._held[key]

    def trial_place_demo(self, task: Task, child_model, parent_model):
        """The task's demo; re-recorded on the trial's models when one is held out."""
        if child_model is self.model(task.child) and parent_model is self.model(task.parent):
            return self.place_demo(task.demo)
        from warp.build_demos import PLACEMENTS, model_fingerprint, place_demo

        key = (task.demo, model_fingerprint(child_model), model_fingerprint(parent_model))
        if key not in self._held_demos:
            spec = next(p for p in PLACEMENTS if p.name == task.demo)
            self._held_demos[key] = place_demo(spec, child_model, parent_model)
        return self._held_demos[key]

    def trial_grasp_demos(self, category: str, model) -> list:
        """The category's grasp demos; re-recorded on a held-out model."""
        if model is self.model(category):
            return self.grasp_demos(category)
        from warp.build_demos import GRASPS, grasp_demo, model_fingerprint

        key = (category, model_fingerprint(model))
        if key not in self._held_demos:
            self._held_demos[key] = [
                grasp_demo(g, model, self.gripper) for g in GRASPS if g.category == category
            ]
        return self._held_demos[key]

    def demos(self) -> list:
        """The demos; shipped ones are rebuilt (same code, `warp.build_demos`) into a
        temporary folder when they were not made on the models in use."""
        import tempfile

        from warp.build_demos import build
        from warp.interaction import load_demos

        if self._demos is None:
            demos = load_demos(self.demos_dir)
            if self.demos_dir is None and not all(self._matches(d) for d in demos):
                with tempfile.TemporaryDirectory() as tmp:
                    with quiet_native_stdout():
                        build(Path(tmp), quiet=True, models_dir=self.models_dir)
                    demos = load_demos(tmp)
                self.demos_rebuilt = True
            self._demos = demos
        return self._demos

    def _matches(self, demo) -> bool:
        """Whether a demo's recorded model fingerprints are those of the models in use."""
        from warp.build_demos import model_fingerprint
        from warp.interaction import GraspDemo

        m = demo.metadata
        if isinstance(demo, GraspDemo):
            pairs = [(demo.category, m.get("model_fingerprint"))]
        else:
            pairs = [
                (demo.child_category, m.get("child_model_fingerprint")),
                (demo.parent_category, m.get("parent_model_fingerprint")),
            ]
        try:
            return all(fp == model_fingerprint(self.model(cat)) for cat, fp in pairs)
        except Exception:
            return False

    def place_demo(self, name: str):
        from warp.interaction import PlaceDemo

        for d in self.demos():
            if isinstance(d, PlaceDemo) and d.name == name:
                return d
        raise LookupError(f"no placement demo named {name!r} in {self.demos_dir or 'warp/demos'}")

    def grasp_demos(self, category: str) -> list:
        from warp.interaction import GraspDemo

        return [d for d in self.demos() if isinstance(d, GraspDemo) and d.category == category]


# ------------------------------------------------------------------------------- report
def summarise(records: list[dict], args, ctx, seconds: float) -> dict:
    def placement_table(key: str) -> dict:
        placement = {}
        for task in args.tasks:
            entry: dict = {"trials": args.trials}
            for cond in args.conditions:
                rs = [r for r in records if r.get("task") == task.name and r["condition"] == cond]
                entry[cond] = sum(r[f"{key}success"] for r in rs) / len(rs) if rs else None
                entry[f"{cond}_failures"] = dict(
                    Counter(r[f"{key}reason"].split(":")[0] for r in rs if not r[f"{key}success"])
                )
                for name, split in (("handle", handle_split), ("child_seen", seen_split)):
                    by = split(rs, key)
                    if by:
                        entry[f"{cond}_by_{name}"] = by
            entry["paper"] = {
                "upright": PAPER[task.name][0] / 100,
                "arbitrary": PAPER[task.name][1] / 100,
            }
            placement[task.name] = entry
        return placement

    placement = placement_table("")
    extra = {"placement_rndf": placement_table("rndf_")} if len(ctx.judges) > 1 else {}
    grasp = {}
    for cat in args.grasp:
        rs = [r for r in records if r.get("category") == cat]
        grasp[cat] = {
            "rate": sum(r["success"] for r in rs) / len(rs) if rs else None,
            "trials": len(rs),
            "failures": dict(Counter(r["reason"].split(":")[0] for r in rs if not r["success"])),
        }
    return {
        "format": FORMAT,
        "version": VERSION,
        "placement": placement,
        **extra,
        "grasp": grasp,
        "grasp_target": GRASP_TARGET / 100,
        "config": {
            "trials": args.trials,
            "seed": args.seed,
            "meshes": str(args.meshes),
            "models": str(args.models or "shipped (warp/models, procedural training shapes)"),
            "demos": str(args.demos or "shipped (warp/demos, one per task)"),
            "demos_rebuilt_for_models": ctx.demos_rebuilt,
            "gripper": args.gripper,
            "placement": args.placement,
            "lift": args.lift,
            "noise": not args.no_noise,
            "views": args.views,
            "parent_views": args.parent_views,
            "conditions": list(args.conditions),
            "judge": args.judge,
            "fit_retries": args.fit_retries,
            "holdout": sorted(args.holdout),
            "holdout_learning_seconds": round(ctx.holdout_seconds, 1),
        },
        "seconds": round(seconds, 1),
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}",
        "records": records,
    }


def success_split(records: list[dict], key: str, field: str, at_least: float) -> dict:
    """Success of the trials that record `field`, split at `at_least`: {"seen" |
    "unseen": {"trials": n, "rate": rate}} ({} when no record has the field)."""
    rs = [r for r in records if field in r]
    if not rs:
        return {}
    out = {}
    for name, seen in (("seen", True), ("unseen", False)):
        sel = [r for r in rs if (r[field] >= at_least) == seen]
        rate = sum(r[f"{key}success"] for r in sel) / len(sel) if sel else None
        out[name] = {"trials": len(sel), "rate": rate}
    return out


def handle_split(records: list[dict], key: str = "") -> dict:
    """Mug-child trials split by whether the view saw the true handle (ground truth)."""
    return success_split(records, key, "handle_seen_points", HANDLE_SEEN_MIN)


def seen_split(records: list[dict], key: str = "") -> dict:
    """Trials split by the placement's own `child_seen` (what the method can know)."""
    return success_split(records, key, "child_seen", CHILD_SEEN_SPLIT)


def pct(v) -> str:
    return "  -" if v is None else f"{100 * v:3.0f}"


def table(summary: dict) -> str:
    judge = summary["config"]["judge"]
    rndf = summary.get("placement_rndf")
    first = "R-NDF" if judge == "rndf" else "ours"
    head = f"Placement success % (1 demo)     {first:>5} up / arb"
    head += "    R-NDF up / arb" if rndf else ""
    lines = [head + "    paper up / arb    trials"]
    for name, e in summary["placement"].items():
        up, arb = PAPER[name]
        row = f"  {name:<28}   {pct(e.get('upright'))} / {pct(e.get('arbitrary'))}"
        if rndf:
            r = rndf[name]
            row += f"         {pct(r.get('upright'))} / {pct(r.get('arbitrary'))}"
        lines.append(row + f"          {up:3d} / {arb:3d}      {e['trials']:4d}")
    titles = (
        ("handle", f"Mug children by handle in view (>= {HANDLE_SEEN_MIN} points)"),
        ("child_seen", f"Placements by child_seen (>= {CHILD_SEEN_SPLIT})"),
    )
    for field, title in titles:
        split = [
            (name, cond, judge_name, e[f"{cond}_by_{field}"])
            for judge_name, section in ((first, summary["placement"]), ("R-NDF", rndf or {}))
            for name, e in section.items()
            for cond in CONDITIONS
            if f"{cond}_by_{field}" in e
        ]
        if split:
            lines.append(f"{title}: success % (trials)")
        for name, cond, judge_name, h in split:
            seen, unseen = h["seen"], h["unseen"]
            lines.append(
                f"  {name:<20} {cond:<9} {judge_name:>5}   seen {pct(seen['rate'])} "
                f"({seen['trials']:3d})   unseen {pct(unseen['rate'])} ({unseen['trials']:3d})"
            )
    lines.append("Grasp success %                  ours              target            trials")
    for cat, e in summary["grasp"].items():
        lines.append(
            f"  {cat:<28}   {pct(e['rate'])}                 {GRASP_TARGET:3d}              {e['trials']:4d}"
        )
    return "\n".join(lines)


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--meshes", type=Path, default=DEFAULT_MESHES, help="folder like ../shared/data/meshes"
    )
    ap.add_argument(
        "--trials", type=int, default=3, help="trials per task and start condition (paper: 100)"
    )
    ap.add_argument(
        "--grasp-trials", type=int, default=None, help="per category (default: --trials)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=DEFAULT_JSON)
    ap.add_argument(
        "--models", type=Path, default=None, help="folder of <category>.npz (default: shipped)"
    )
    ap.add_argument(
        "--fit-retries",
        type=int,
        default=FIT_RETRIES,
        help="refits of a fit under 0.5 confidence (FitConfig.retries)",
    )
    ap.add_argument("--demos", type=Path, default=None, help="demo folder (default: shipped)")
    ap.add_argument(
        "--holdout",
        default="",
        metavar="CATEGORIES",
        help="comma-separated model categories (of " + ", ".join(SIZES) + ") learned per "
        "trial from the other meshes of their folder, leaving the one under test out (the "
        "paper's protocol: models from training instances of the same family); their demos "
        "are re-recorded on those models. Default: none (the --models / shipped ones)",
    )
    ap.add_argument("--gripper", default="panda")
    ap.add_argument("--cache", type=Path, default=None, help="V-HACD cache folder")
    ap.add_argument("--tasks", default=",".join(t.name for t in TASKS))
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    ap.add_argument(
        "--grasp", default=",".join(GRASP_CATEGORIES), help="grasp categories ('' = none)"
    )
    ap.add_argument(
        "--placement",
        choices=("ours", "paper"),
        default="ours",
        help="placement transfer: ours (push-out of the fitted parent + the demo's release "
        "height, the default) or the paper's plain Kabsch",
    )
    ap.add_argument(
        "--lift",
        type=float,
        default=None,
        help="release height above the predicted placement, m (default: the transfer's)",
    )
    ap.add_argument(
        "--judge",
        choices=("ours", "rndf", "both"),
        default="both",
        help="placement physics: ours (200 g child, light damping, the table collides), "
        "R-NDF's (10 g, damping 5, no child-table collisions; the paper's numbers), or both "
        "(ours in 'placement', R-NDF's in 'placement_rndf')",
    )
    ap.add_argument("--no-noise", action="store_true", help="render without depth noise")
    ap.add_argument(
        "--views",
        choices=("single", "rndf", "all"),
        default="single",
        help="what the method sees of each object: one rendered noisy view (the issue's "
        "protocol, default), the four fused views of R-NDF's evaluation cameras (whose "
        "numbers the paper reports), or points all over its true surface, to measure what "
        "perception costs (the same objects and poses)",
    )
    ap.add_argument(
        "--parent-views",
        choices=("single", "rndf", "all"),
        default=None,
        help="what the method sees of each placement's parent, where it should differ "
        "from --views (which then applies to the child): which object's view costs what",
    )
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument(
        "--combine",
        type=Path,
        nargs="+",
        default=None,
        metavar="JSON",
        help="merge result files of runs over different tasks (same seed and trials, e.g. "
        "run side by side) into --json, and print its table; runs nothing",
    )
    args = ap.parse_args(argv)
    if args.combine:
        return args
    args.parent_views = args.parent_views or args.views
    by_name = {t.name: t for t in TASKS}
    names = [n for n in args.tasks.split(",") if n]
    unknown = [n for n in names if n not in by_name]
    if unknown:
        ap.error(f"unknown task(s) {', '.join(unknown)}; known: {', '.join(by_name)}")
    args.tasks = [by_name[n] for n in names]
    args.conditions = [c for c in args.conditions.split(",") if c]
    if any(c not in CONDITIONS for c in args.conditions):
        ap.error(f"conditions must be among {', '.join(CONDITIONS)}")
    args.holdout = [c for c in args.holdout.split(",") if c]
    if any(c not in SIZES for c in args.holdout):
        ap.error(f"--holdout categories must be among {', '.join(SIZES)}")
    args.grasp = [c for c in args.grasp.split(",") if c]
    if any(c not in GRASP_CATEGORIES for c in args.grasp):
        ap.error(f"grasp categories must be among {', '.join(GRASP_CATEGORIES)}")
    if args.trials < 1:
        ap.error("--trials must be >= 1")
    if args.grasp_trials is None:
        args.grasp_trials = args.trials
    if not args.meshes.is_dir():
        ap.error(f"mesh folder not found: {args.meshes}")
    return args


def combine(paths: list[Path]) -> dict:
    """One summary from several runs' JSON files over disjoint tasks / grasp categories."""
    runs = [json.loads(p.read_text()) for p in paths]
    for p, r in zip(paths, runs, strict=True):
        if r.get("format") != FORMAT:
            raise SystemExit(f"physics_bench: error: {p} is not a {FORMAT} result")
    keys = (
        "seed",
        "trials",
        "judge",
        "noise",
        "views",
        "parent_views",
        "placement",
        "models",
        "demos",
        "meshes",
        "holdout",
    )
    defaults = {"holdout": [], "views": "single"}  # runs from before these options existed

    def setting(run: dict, key: str):
        if key == "parent_views":  # runs from before it existed saw parents like children
            return run["config"].get(key) or setting(run, "views")
        return run["config"].get(key, defaults.get(key))

    for p, r in zip(paths[1:], runs[1:], strict=True):
        for k in keys:
            if setting(r, k) != setting(runs[0], k):
                raise SystemExit(f"physics_bench: error: {p} has another {k} than {paths[0]}")
    out = dict(runs[0])
    for section in ("placement", "placement_rndf", "grasp"):
        merged: dict = {}
        for p, r in zip(paths, runs, strict=True):
            for name, entry in r.get(section, {}).items():
                if name not in merged:
                    merged[name] = dict(entry)
                    continue
                # one task's start conditions from separate runs (each run's own keys)
                mine = [c for c in CONDITIONS if c in entry]
                if section == "grasp" or not mine or any(c in merged[name] for c in mine):
                    raise SystemExit(f"physics_bench: error: {p} repeats {section} {name!r}")
                merged[name].update(entry)
        if merged or section != "placement_rndf":
            out[section] = merged
    out["config"] = dict(
        runs[0]["config"],
        conditions=[c for c in CONDITIONS if any(c in r["config"]["conditions"] for r in runs)],
    )
    out["records"] = [rec for r in runs for rec in r["records"]]
    out["seconds"] = max(r["seconds"] for r in runs)  # wall clock of runs side by side
    out["runs"] = [
        {
            "json": str(p),
            "seconds": r["seconds"],
            "tasks": list(r["placement"]),
            "grasp": list(r["grasp"]),
        }
        for p, r in zip(paths, runs, strict=True)
    ]
    return out


def main(argv=None) -> int:
    args = parse(argv)
    if args.combine:
        summary = combine(args.combine)
        print(table(summary))
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=1) + "\n")
        print(f"combined {len(args.combine)} runs; results: {args.json}")
        return 0
    from tqdm import tqdm

    ctx = Context(args)
    jobs = [
        ("place", t, c, k) for t in args.tasks for c in args.conditions for k in range(args.trials)
    ]
    jobs += [("grasp", c, None, k) for c in args.grasp for k in range(args.grasp_trials)]
    t0 = time.perf_counter()
    records = []
    bar = tqdm(jobs, unit="trial", disable=args.quiet or not sys.stderr.isatty())
    for kind, a, b, k in bar:
        with quiet_native_stdout():
            rec = placement_trial(a, b, k, ctx) if kind == "place" else grasp_trial(a, k, ctx)
        records.append(rec)
        bar.set_postfix_str(
            f"{a.name if kind == 'place' else a} {'ok' if rec['success'] else rec['reason'][:24]}"
        )
    summary = summarise(records, args, ctx, time.perf_counter() - t0)
    print(table(summary))
    print(f"{len(jobs)} trials in {summary['seconds']:.0f} s; results: {args.json}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
