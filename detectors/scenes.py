"""Cluttered tabletop scenes with RealSense failure modes, for training and measuring labelling.

A scene is 3-10 objects (in-category shapes and out-of-category distractors) packed so
that they touch, seen from a table-side camera height and angle, rendered by
`recordings.synthetic` and then degraded the way a RealSense degrades: depth missing
in patches on dark or shiny objects, at depth edges, and on one side of a bowl's
inside; depth noise growing with range. The shapes come from the caller
(`procedural_shape` for training, real meshes in `benchmarks/detect_bench.py`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from recordings.frame import Frame

CATEGORIES: tuple[str, ...] = ("mug", "bowl", "bottle", "box")
DISTRACTORS: tuple[str, ...] = ("can", "block", "tool", "packet", "marker", "marker_lying")
OTHER = "other"


@dataclass(frozen=True)
class SceneConfig:
    """How scenes are drawn: object count, share of distractors, camera, failure modes."""

    min_objects: int = 3
    max_objects: int = 10
    distractor_share: float = 0.3
    distance: tuple[float, float] = (0.55, 0.95)  # camera to the table centre, metres
    elevation_deg: tuple[float, float] = (15.0, 70.0)  # real frames: 17-60 degrees
    gap: tuple[float, float] = (-0.01, 0.01)  # between bounding circles: < 0 touches
    area: tuple[float, float] = (0.16, 0.12)  # half-size of the packing area, metres
    dark_share: float = 0.25  # objects with depth missing in patches (black, shiny)
    dark_drop: tuple[float, float] = (0.2, 0.7)  # fraction of such an object's pixels
    bowl_inside_drop: float = 0.5  # share of a bowl's inside lost (one side)
    width: int = 640
    height: int = 480


@dataclass(frozen=True)
class SceneTruth:
    """What was placed: per object its benchmark label (a category or `other`), what it
    is (the category or distractor kind) and, for mugs, the handle's yaw in the world
    (radians about +z; None for other objects) and the share of handle points seen."""

    labels: tuple[str, ...]
    kinds: tuple[str, ...]
    handle_yaw: tuple[float | None, ...]
    handle_seen: tuple[float | None, ...]


def handle_direction(mesh: trimesh.Trimesh, seed: int = 0) -> np.ndarray | None:
    """Unit (x, y) direction from a Z-up mug's body axis to its handle: the side that
    reaches furthest from the median of its surface (area-weighted samples, as meshes
    are tessellated unevenly; the body holds most of the area)."""
    v, _ = trimesh.sample.sample_surface(mesh, 4000, seed=seed)
    v = np.asarray(v, np.float64)
    if len(v) < 10:
        return None
    xy = v[:, :2] - np.median(v[:, :2], axis=0)
    c = xy - xy.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    # the farthest reach along the principal axes, both ways (the first of equal reaches)
    _, d = max(
        ((float(np.max(sign * (xy @ axis))), sign * axis) for axis in vt for sign in (1.0, -1.0)),
        key=lambda c: c[0],
    )
    return d / np.linalg.norm(d)


def yaw_of(direction: np.ndarray) -> float:
    return float(np.arctan2(direction[1], direction[0]))


def _joined(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """`parts` as one mesh (trimesh types the result as any geometry)."""
    out = trimesh.util.concatenate(parts)
    if not isinstance(out, trimesh.Trimesh):
        raise TypeError(f"joining meshes gave a {type(out).__name__}")
    return out


def _upright(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    m = mesh.copy()
    m.apply_translation(
        (
            -(m.bounds[0, 0] + m.bounds[1, 0]) / 2,
            -(m.bounds[0, 1] + m.bounds[1, 1]) / 2,
            -m.bounds[0, 2],
        )
    )
    return m


def closed_box(rng: np.random.Generator) -> trimesh.Trimesh:
    """A closed box of ordinary to odd proportions (cracker box, tub, brick-shaped carton)."""
    kind = rng.integers(3)
    if kind == 0:  # tall and thin, standing on its narrow side
        ext = (rng.uniform(0.12, 0.2), rng.uniform(0.05, 0.08), rng.uniform(0.16, 0.26))
    elif kind == 1:  # wide and low (a food tub)
        ext = (rng.uniform(0.12, 0.22), rng.uniform(0.09, 0.16), rng.uniform(0.06, 0.1))
    else:
        ext = (rng.uniform(0.08, 0.16), rng.uniform(0.07, 0.13), rng.uniform(0.08, 0.16))
    return _upright(trimesh.creation.box(extents=ext))


def straight_bottle(rng: np.random.Generator) -> trimesh.Trimesh:
    """A straight-sided bottle (water, shampoo, spray): a cylinder whose short shoulder
    narrows to a neck near the top; the procedural bottles all have long necks."""
    r, h = rng.uniform(0.02, 0.04), rng.uniform(0.14, 0.28)
    shoulder = h * rng.uniform(0.75, 0.92)
    neck = r * rng.uniform(0.35, 0.8)
    top = shoulder + (h - shoulder) * rng.uniform(0.3, 0.7)
    profile = [(0.0, 0.0), (r, 0.0), (r, shoulder), (neck, top), (neck, h), (0.0, h)]
    return _upright(trimesh.creation.revolve(np.array(profile), sections=32))


def distractor(kind: str, rng: np.random.Generator) -> trimesh.Trimesh:
    """An out-of-category object of `kind` (one of `DISTRACTORS`), Z up, on z = 0."""
    if kind == "can":  # soup can, tin, shaker: a closed cylinder
        r, h = rng.uniform(0.025, 0.05), rng.uniform(0.05, 0.13)
        return _upright(trimesh.creation.cylinder(radius=r, height=h, sections=32))
    if kind == "block":  # a toy block with studs, or a small brick
        ext = np.array([rng.uniform(0.04, 0.14), rng.uniform(0.03, 0.07), rng.uniform(0.025, 0.06)])
        parts = [trimesh.creation.box(extents=ext)]
        n = int(rng.integers(1, 4))
        r = min(ext[1] * 0.35, ext[0] / (2 * n) * 0.8)
        for i in range(n):
            stud = trimesh.creation.cylinder(radius=r, height=r * 0.8, sections=20)
            x = -ext[0] / 2 + ext[0] * (i + 0.5) / n
            stud.apply_translation((x, 0.0, ext[2] / 2 + r * 0.4))
            parts.append(stud)
        return _upright(_joined(parts))
    if kind == "tool":  # a drill-like L: a body lying across a grip on a foot
        L, w = rng.uniform(0.12, 0.2), rng.uniform(0.04, 0.06)
        gh = rng.uniform(0.1, 0.16)
        foot = trimesh.creation.box(extents=(w * 1.6, w * 1.4, 0.03))
        foot.apply_translation((0, 0, 0.015))
        grip = trimesh.creation.box(extents=(w * 0.9, w * 0.8, gh))
        grip.apply_translation((0, 0, 0.03 + gh / 2))
        body = trimesh.creation.cylinder(radius=w / 2, height=L, sections=24)
        body.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
        body.apply_translation((L * 0.25, 0, 0.03 + gh + w / 2))
        return _upright(_joined([foot, grip, body]))
    if kind == "packet":  # a flat packet: soft (a flattened ellipsoid) or a thin carton
        if rng.random() < 0.5:
            m = trimesh.creation.icosphere(subdivisions=3)
            m.apply_scale(
                (rng.uniform(0.06, 0.11), rng.uniform(0.04, 0.07), rng.uniform(0.01, 0.025))
            )
            return _upright(m)
        size = (rng.uniform(0.1, 0.2), rng.uniform(0.06, 0.12), rng.uniform(0.015, 0.04))
        return _upright(trimesh.creation.box(extents=size))
    if kind == "marker":  # tall and thin, standing
        r, h = rng.uniform(0.008, 0.014), rng.uniform(0.1, 0.16)
        return _upright(trimesh.creation.cylinder(radius=r, height=h, sections=16))
    if kind == "marker_lying":
        r, h = rng.uniform(0.008, 0.014), rng.uniform(0.1, 0.16)
        m = trimesh.creation.cylinder(radius=r, height=h, sections=16)
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
        return _upright(m)
    raise ValueError(f"unknown distractor kind {kind!r}")


def procedural_shape(category: str, rng: np.random.Generator) -> trimesh.Trimesh:
    """A training shape of `category` from the project's own generators (warp.procedural);
    boxes are half open containers (the `box` model's shape), half closed boxes; some
    bottles are straight-sided, some squashed flat."""
    from warp.errors import WarpError
    from warp.procedural import make_mesh

    if category == "box" and rng.random() < 0.5:
        return closed_box(rng)
    if category == "bottle" and rng.random() < 0.3:
        return straight_bottle(rng)
    for _ in range(20):  # a few random draws break a generator's own checks: draw again
        try:
            mesh = make_mesh(category, seed=int(rng.integers(1 << 30)))
        except WarpError:
            continue
        if category == "bottle" and rng.random() < 0.4:  # flat bottles (mustard, shampoo)
            mesh.apply_scale((1.0, float(rng.uniform(0.5, 0.85)), 1.0))
        return _upright(mesh)
    raise WarpError(f"procedural {category}: no valid shape in 20 draws")


ShapeSource = Callable[[str, np.random.Generator], trimesh.Trimesh]


def draw_items(
    rng: np.random.Generator, shapes: ShapeSource, config: SceneConfig
) -> list[tuple[str, str, trimesh.Trimesh]]:
    """(label, kind, mesh) for one scene: a category's label is itself, a distractor's `other`."""
    n = int(rng.integers(config.min_objects, config.max_objects + 1))
    items = []
    for _ in range(n):
        if rng.random() < config.distractor_share:
            kind = str(rng.choice(DISTRACTORS))
            items.append((OTHER, kind, distractor(kind, rng)))
        else:
            cat = str(rng.choice(CATEGORIES))
            items.append((cat, cat, shapes(cat, rng)))
    return items


def render_scene(
    items: Sequence[tuple[str, str, trimesh.Trimesh]],
    rng: np.random.Generator,
    config: SceneConfig = SceneConfig(),
) -> tuple[Frame, SceneTruth]:
    """One degraded RGB-D frame of `items` packed on the table, and what it shows.

    Ground-truth instance `k + 1` in `frame.ground_truth.instance_mask` is `items[k]` (0 = table,
    background, or an object hidden entirely)."""
    from dataclasses import replace

    from recordings.synthetic import (
        CameraConfig,
        NoiseConfig,
        _depth_noise,
        camera_path,
        place_on_table,
        render_tabletop,
    )

    gap = float(rng.uniform(*config.gap))
    objects = place_on_table(
        [(kind, mesh) for _, kind, mesh in items],
        seed=int(rng.integers(1 << 30)),
        area=config.area,
        gap=gap,
    )
    # colours by a random name, not by label: colour must not give the category away
    objects = [replace(o, label=f"c{rng.integers(1 << 20)}") for o in objects]
    cam = CameraConfig(
        distance=float(rng.uniform(*config.distance)),
        elevation_deg=float(rng.uniform(*config.elevation_deg)),
        azimuth_deg=float(rng.uniform(-180, 180)),
        target=(float(rng.uniform(-0.03, 0.03)), float(rng.uniform(-0.03, 0.03)), 0.04),
    )
    pose = camera_path(1, cam, rng)[0]
    frame = render_tabletop(
        objects,
        width=config.width,
        height=config.height,
        seed=int(rng.integers(1 << 30)),
        noise=False,
        camera=cam,
        camera_poses=[pose],
    )[0]
    if frame.ground_truth is None:
        raise ValueError("render_tabletop gave a frame without ground truth")
    inst = frame.ground_truth.instance_mask
    clean = frame.depth
    depth = clean.copy()
    H, W = depth.shape
    K = frame.K
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    world = rays * clean[..., None] @ pose[:3, :3].T + pose[:3, 3]
    for k, ((_, kind, _), obj) in enumerate(zip(items, objects, strict=True)):
        pix = inst == k + 1
        if not pix.any():
            continue
        if rng.random() < config.dark_share:
            depth[pix & _blobs(rng, (H, W), float(rng.uniform(*config.dark_drop)))] = 0.0
        if kind == "bowl":
            # the inside of a bowl: points of the bowl within its rim, below the rim
            T = np.asarray(obj.T_world_object)
            local = (world[pix] - T[:3, 3]) @ T[:3, :3]
            r = np.linalg.norm(local[:, :2], axis=1)
            rim = float(np.percentile(r, 99))
            top = float(local[:, 2].max())
            inside = (r < 0.85 * rim) & (local[:, 2] < 0.9 * top)
            side = rng.normal(size=2)
            half = local[:, :2] @ side > np.quantile(
                local[:, :2] @ side, 1.0 - config.bowl_inside_drop
            )
            ys, xs = np.nonzero(pix)
            drop = inside & half
            depth[ys[drop], xs[drop]] = 0.0
    depth = _depth_noise(depth, rng, NoiseConfig())
    yaws: list[float | None] = []
    seen: list[float | None] = []
    for k, ((_, kind, mesh), obj) in enumerate(zip(items, objects, strict=True)):
        if kind != "mug":
            yaws.append(None)
            seen.append(None)
            continue
        T = np.asarray(obj.T_world_object)
        d = handle_direction(mesh)
        world_d = T[:2, :2] @ d
        yaws.append(yaw_of(world_d))
        seen.append(_handle_seen(mesh, d, T, pose, K, inst == k + 1, clean, depth > 0, rng))
    truth = SceneTruth(
        labels=tuple(label for label, _, _ in items),
        kinds=tuple(kind for _, kind, _ in items),
        handle_yaw=tuple(yaws),
        handle_seen=tuple(seen),
    )
    return replace(frame, depth=depth.astype(np.float32)), truth


def _blobs(rng: np.random.Generator, shape: tuple[int, int], share: float) -> np.ndarray:
    """A random blotchy HxW mask covering about `share` of the image (smoothed noise)."""
    import cv2

    small = rng.random((shape[0] // 16 + 1, shape[1] // 16 + 1)).astype(np.float32)
    field = cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return field < np.quantile(field, share)


def _handle_seen(mesh, d, T, pose, K, pix, clean, kept, rng) -> float:
    """Share of a mug's handle surface points (beyond the body) that the camera sees: in
    view, not hidden (`clean` depth) and with depth left after the dropouts (`kept`)."""
    pts, _ = trimesh.sample.sample_surface(mesh, 3000, seed=int(rng.integers(1 << 30)))
    xy = pts[:, :2] - np.median(pts[:, :2], axis=0)
    along = xy @ d
    across = np.abs(xy @ np.array([-d[1], d[0]]))
    body = float(np.percentile(np.abs(xy @ np.array([-d[1], d[0]])), 98))
    handle = pts[(along > body * 1.08) & (across < body * 0.6)]
    if len(handle) == 0:
        return 0.0
    w = handle @ T[:3, :3].T + T[:3, 3]
    c = (w - pose[:3, 3]) @ pose[:3, :3]
    z = c[:, 2]
    uv = (c[:, :2] / z[:, None]) * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    H, W = clean.shape
    ok = (u >= 0) & (u < W) & (v >= 0) & (v < H) & (z > 0)
    vis = np.zeros(len(w), bool)
    vis[ok] = pix[v[ok], u[ok]] & kept[v[ok], u[ok]] & (np.abs(clean[v[ok], u[ok]] - z[ok]) < 0.01)
    return float(vis.mean())
