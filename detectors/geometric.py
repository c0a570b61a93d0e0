"""The default detector, no weights: objects are what stands on the table.

RANSAC table plane → DBSCAN clusters of the points above it (inside the table's outline)
→ touching objects split by colour (DBSCAN over position + Lab colour; a part must stand
on the table and have an object's size, and parts stacked over one footprint stay one)
and where their footprint on the table is two blobs joined by a neck (a watershed of the
footprint's distance to its edge)
→ clusters that do not reach down to the table kept where the table under them is hidden
by something nearer (an object behind another) or joined to the object whose footprint
they lie over → each cluster projected back to an image mask → a label: the shipped
shape classifier (`detectors.labelling`) picks a category or `other` from the cleaned
cloud's descriptors, and only that category's model is fitted (warp's public API);
`unknown` when `other` wins, the category is unlikely, or even the fit's cost is above a
threshold. The score is the calibrated chance that the label is right.

Options (`DetectorConfig.options`, strings): `accept` (the classifier probability under
which the label is `unknown`, default 0.5), `unknown_cost` (the fit cost, squared
metres, above which the label is `unknown`; default 1e-3, about 3 cm RMS), `fit` (`"0"`
labels without fitting), `preset` (fit preset, default `default`), `labeller` (`"0"`:
the older way, a size/shape shortlist of `shortlist` categories, default 2, all fitted,
lowest cost wins), `calibrate` (`"0"`: the score is the classifier's probability, not
the calibrated chance that the label is right, `detectors.labelling.Calibration`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from detectors.base import Detection, DetectorConfig, DetectorError, boxes_from_masks
from recordings.frame import Frame
from warp.results import ShapeFit
from warp.scene.clouds import clean_object_cloud, dbscan_labels, voxel_downsample
from warp.scene.config import CloudConfig
from warp.scene.table import TablePlane, find_table, plane_frame, scene_cloud
from warp.transforms import transform_points

if TYPE_CHECKING:
    from detectors.labelling import Calibration, Labeller
    from warp.fit import FitConfig


@dataclass(frozen=True)
class ClusterParams:
    """How clusters above the table are found (metres)."""

    min_height: float = 0.008  # above the local table surface
    surface_cell: float = 0.05  # grid of the local table height (see `_surface_offset`)
    surface_band: float = 0.025  # points this close to the plane sample the local surface
    max_height: float = 0.45
    voxel: float = 0.005
    eps: float = 0.01
    min_points: int = 10
    assign_radius: float = 0.015  # pixels join the nearest cluster point within this
    hole_gap_px: int = 6  # clusters meeting across depth holes this wide (pixels) ...
    hole_gap_m: float = 0.03  # ... and this close in 3-D are one object if (`_merge_through_holes`)
    hole_piece_points: int = 600  # the smaller has fewer points (a piece: joins its nearest only),
    hole_touch_m: float = 0.01  # or they come this close,
    hole_overlap: float = 0.3  # or this share of one's footprint lies inside the other's,
    hole_blob_gain: float = 1.25  # or together they are one blob this much deeper (`_one_blob`)
    min_cluster_points: int = 60  # after voxels
    min_object_height: float = 0.02
    min_object_extent: float = 0.03
    # a cluster this tall may be narrower (down to `min_tall_extent`): a tree's trunk or a
    # rack's post holds most of its points, so its 2-98 % extent is the trunk's 1.5-3 cm
    tall_height: float = 0.1
    min_tall_extent: float = 0.01
    max_base_height: float = 0.05  # a cluster's lowest point must be this close to the table
    # ... unless the table under it is hidden by something nearer the camera (an object
    # behind another shows only its top): then it stays, if it is no sliver ...
    min_hidden_depth: float = 0.012  # (smallest horizontal extent of such a cluster)
    hidden_margin: float = 0.02  # the view of the table is cut this much nearer, metres
    # ... and a raised cluster over another's footprint is a piece of that object
    merge_overlap: float = 0.5
    max_extent: float = 0.45
    hull_margin: float = 0.0  # clusters must stand inside the table inliers' 2-D hull
    split_colour: bool = True  # split clusters of touching objects by colour (`_split_by_colour`)
    split_lab_scale: float = 0.001  # metres per Lab unit in the joint xyz + colour space
    split_lab_bin: float = 6.0  # Lab units per colour cell of the joint voxel grid
    split_min_points: int = 150  # joint-grid cells of a part that may become an object
    split_max_overlap: float = 0.3  # parts whose footprints overlap more are one object
    split_max_base: float = 0.04  # a part's lowest point is this close to the table
    split_min_contrast: float = 23.0  # parts whose mean colours differ less are one object
    split_lightness_weight: float = 0.5  # of L in that contrast: shading changes lightness
    split_neck: bool = True  # split clusters whose footprint is two blobs (`_split_by_neck`)
    neck_cell: float = 0.005  # footprint grid, metres
    neck_min_radius: float = 0.02  # a blob's widest point is at least this far from its edge
    neck_ratio: float = 0.5  # blobs joined by a neck under this share of the smaller's depth: two


@dataclass(frozen=True)
class Cluster:
    """Points of one object candidate: world cloud, image mask, table-frame size."""

    points: np.ndarray  # (N, 3) float32 world frame, all pixels of the cluster
    mask: np.ndarray  # HxW bool in the frame's own image
    height: float
    extents: tuple[float, float]  # horizontal, largest first


# Plausible sizes (metres) per category: height range, largest horizontal extent
# range, height / width range. Ranges are wide on purpose: the test only shortlists.
SIZE_PRIORS: Mapping[str, tuple[tuple[float, float], ...]] = MappingProxyType(
    {
        "mug": ((0.05, 0.17), (0.05, 0.19), (0.5, 2.2)),
        "cup": ((0.05, 0.17), (0.04, 0.13), (0.6, 2.5)),
        "bowl": ((0.025, 0.13), (0.08, 0.35), (0.1, 0.8)),
        "bottle": ((0.08, 0.40), (0.03, 0.14), (1.3, 8.0)),
        "box": ((0.02, 0.35), (0.04, 0.42), (0.1, 3.0)),
        "tree": ((0.18, 0.50), (0.05, 0.40), (0.8, 6.0)),
        "rack": ((0.09, 0.45), (0.03, 0.30), (1.0, 8.0)),
    }
)


def shortlist(categories: tuple[str, ...], height: float, width: float, k: int) -> list[str]:
    """Up to `k` categories whose size priors fit best.

    Misfit is the log-space distance outside each range (0 inside); ties inside the
    ranges go to the category whose range centres are nearest (log space).
    """

    def miss(value: float, lo: float, hi: float) -> tuple[float, float]:
        value = max(value, 1e-4)
        outside = max(0.0, np.log(lo / value), np.log(value / hi))
        return outside, abs(np.log(value / np.sqrt(lo * hi)))

    scored = []
    for i, cat in enumerate(categories):
        if cat not in SIZE_PRIORS:
            scored.append((0.5, 0.0, i, cat))  # no prior: neither favoured nor excluded
            continue
        (h0, h1), (w0, w1), (r0, r1) = SIZE_PRIORS[cat]
        parts = [
            miss(height, h0, h1),
            miss(width, w0, w1),
            miss(height / max(width, 1e-4), r0, r1),
        ]
        scored.append((sum(p[0] for p in parts), sum(p[1] for p in parts), i, cat))
    scored.sort()
    return [c for *_, c in scored[: max(1, k)]]


def find_clusters(
    frame: Frame,
    table: TablePlane,
    params: ClusterParams = ClusterParams(),
    cloud: CloudConfig = CloudConfig(),
) -> list[Cluster]:
    """Object candidates standing on `table`, seen by the frame's own camera."""
    scene = scene_cloud(_single_view(frame), min_depth=cloud.min_depth, max_depth=cloud.max_depth)
    pts, pix = scene.points, scene.pixel
    T_table_world = np.linalg.inv(plane_frame(table))
    keep = np.abs(table.distance(pts)) < params.max_height
    pts, pix = pts[keep], pix[keep]
    local = transform_points(T_table_world, pts, np.float32)
    h = local[:, 2].astype(np.float64)
    if table.inliers is not None and len(table.inliers) >= 3:
        inl = transform_points(T_table_world, table.inliers, np.float32)
        near_plane = local[np.abs(h) < params.surface_band]
        h = h - _surface_offset(near_plane, local[:, :2], params.surface_cell)
    keep = (h > params.min_height) & (h < params.max_height)
    if table.inliers is not None and len(table.inliers) >= 3:
        keep[keep] = _inside_hull(inl[:, :2], local[keep, :2])
    h = h[keep]
    pts, pix = pts[keep], pix[keep]
    if len(pts) < params.min_cluster_points:
        return []
    sparse = voxel_downsample(pts, params.voxel)
    if len(sparse) < params.min_cluster_points:
        return []
    labels = dbscan_labels(sparse, params.eps, params.min_points)
    counts = np.bincount(labels[labels >= 0]) if np.any(labels >= 0) else np.zeros(0, int)
    big = np.nonzero(counts >= params.min_cluster_points)[0]
    if len(big) == 0:
        return []
    # Every above-table pixel joins the cluster of its nearest voxel point (within
    # `assign_radius`): the masks are then exactly the object's pixels, not a splat of projected points.
    dist, nearest = cKDTree(sparse).query(pts, k=1, distance_upper_bound=params.assign_radius)
    near = np.isfinite(dist)
    pixel_label = np.full(len(pts), -1, dtype=np.int64)
    pixel_label[near] = labels[nearest[near]]
    order = np.argsort(pixel_label, kind="stable")
    bounds = np.searchsorted(pixel_label[order], [big, big + 1])
    groups = [order[bounds[0][i] : bounds[1][i]] for i in range(len(big))]
    local = transform_points(T_table_world, pts, np.float32)
    groups = _merge_through_holes(groups, pix, pts, local, frame.depth, params)
    if params.split_colour:
        lab = _lab_image(frame.color).reshape(-1, 3)[pix]
        groups = [part for g in groups for part in _split_by_colour(g, local, lab, params)]
    if params.split_neck:
        groups = [part for g in groups for part in _split_by_neck(g, local, params)]
    H, W = frame.depth.shape
    groups = _attach_raised(groups, pts, T_table_world, frame, params)
    out = []
    for sel in groups:
        cp = pts[sel]
        local = transform_points(T_table_world, cp, np.float32)
        height = float(np.percentile(local[:, 2], 99))
        ext = _horizontal_extents(local[:, :2])
        if height > params.max_height:
            continue
        narrow = (
            params.min_tall_extent if height >= params.tall_height else params.min_object_extent
        )
        if ext[0] > params.max_extent or ext[0] < narrow:
            continue
        if height < params.min_object_height:
            continue
        mask = np.zeros(H * W, dtype=bool)
        mask[pix[sel]] = True
        out.append(Cluster(points=cp, mask=mask.reshape(H, W), height=height, extents=ext))
    out.sort(key=lambda c: -len(c.points))
    return out


def _attach_raised(
    groups: list[np.ndarray],
    pts: np.ndarray,
    T_table_world: np.ndarray,
    frame: Frame,
    params: ClusterParams,
) -> list[np.ndarray]:
    """Groups that stand on the table, plus raised ones (lowest point over
    `max_base_height`) that are objects seen over an occluder or pieces of an object.

    A raised group whose footprint lies mostly (`merge_overlap`) over a standing group's
    joins it (a box's top cut off by edge dropouts); one whose table below is hidden from
    the camera by a nearer surface (`_base_hidden`) and is no sliver stays an object of
    its own (a bottle behind a box); the rest are dropped.
    """
    local = [transform_points(T_table_world, pts[g], np.float32) for g in groups]
    raised = [float(p[:, 2].min()) > params.max_base_height for p in local]
    standing = [i for i, r in enumerate(raised) if not r]
    out = {i: [groups[i]] for i in standing}
    for i in (i for i, r in enumerate(raised) if r):
        xy = local[i][:, :2]
        over = [(_footprint_overlap(xy, local[j][:, :2]), j) for j in standing]
        best = max(over, default=(0.0, -1))
        if best[0] >= params.merge_overlap:
            out[best[1]].append(groups[i])
        elif _horizontal_extents(xy)[1] >= params.min_hidden_depth and _base_hidden(
            local[i], T_table_world, frame, params.hidden_margin
        ):
            out[i] = [groups[i]]
    return [np.concatenate(v) for v in out.values()]


def _base_hidden(local: np.ndarray, T_table_world: np.ndarray, frame: Frame, margin: float) -> bool:
    """Whether the table under the lowest tenth of table-frame points `local` is hidden
    from the frame's camera: most of it lies behind nearer depth (or no depth)."""
    low = local[local[:, 2] <= np.percentile(local[:, 2], 10)].astype(np.float64)
    low[:, 2] = 0.0
    T_camera_table = np.linalg.inv(frame.world_from_camera()) @ np.linalg.inv(T_table_world)
    c = low @ T_camera_table[:3, :3].T + T_camera_table[:3, 3]
    c = c[c[:, 2] > 1e-3]
    if len(c) == 0:
        return False
    K = frame.K
    u = np.round(c[:, 0] / c[:, 2] * K[0, 0] + K[0, 2]).astype(int)
    v = np.round(c[:, 1] / c[:, 2] * K[1, 1] + K[1, 2]).astype(int)
    H, W = frame.depth.shape
    ok = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    if not ok.any():
        return False
    d = frame.depth[v[ok], u[ok]]
    seen_nearer = (d > 0) & (d < c[ok, 2] - margin)
    return float(np.mean(seen_nearer)) > 0.5


def _inside_hull(outline: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Which 2-D points `xy` lie inside the convex hull of `outline` (half-plane tests:
    the same set as a Delaunay point location, about 10x faster on a frame's points)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        eq = ConvexHull(outline).equations
    except (QhullError, ValueError):  # degenerate outline: no inside to test against
        return np.ones(len(xy), dtype=bool)
    return np.all(xy @ eq[:, :2].T + eq[:, 2] <= 1e-9, axis=1)


def _lab_image(color: np.ndarray) -> np.ndarray:
    """CIE Lab (L 0-100) of an RGB uint8 image, median-filtered against sensor noise."""
    import cv2

    rgb = cv2.medianBlur(np.ascontiguousarray(color, dtype=np.uint8), 5)
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab)


def _plausible_part(local: np.ndarray, params: ClusterParams) -> bool:
    """Whether table-frame points could be an object of their own (stands on the table, has size)."""
    height = float(np.percentile(local[:, 2], 99))
    ext = _horizontal_extents(local[:, :2])
    return (
        float(local[:, 2].min()) <= params.split_max_base
        and height >= params.min_object_height
        and ext[0] >= params.min_object_extent
    )


def _footprint_overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of the 2-D points `a` inside the convex hull of the 2-D points `b`."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        eq = ConvexHull(b).equations
    except (QhullError, ValueError):  # degenerate hull (collinear or too few points)
        return 0.0
    return float(np.mean(np.all(a @ eq[:, :2].T + eq[:, 2] <= 0.0, axis=1)))


def _split_by_colour(
    group: np.ndarray, local: np.ndarray, lab: np.ndarray, params: ClusterParams
) -> list[np.ndarray]:
    """The cluster `group` (indices into `local`, table-frame points) split into touching objects.

    Points are binned on a joint grid of position (`voxel`) and Lab colour
    (`split_lab_bin`); DBSCAN over the cells' mean position and scaled colour separates
    surfaces that touch in 3-D but differ in colour. Components that could be objects
    (`_plausible_part`, at least `split_min_points` cells) become seeds; the other cells
    join the nearest seed in 3-D; seeds of about one colour (`split_min_contrast`, with
    lightness down-weighted against shading) or whose footprints on the table overlap (a
    bowl's inside and outside) are merged back. One part: `[group]`.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    xyz, col = local[group].astype(np.float64), lab[group].astype(np.float64)
    keys = np.concatenate(
        [np.floor(xyz / params.voxel), np.floor(col / params.split_lab_bin)], axis=1
    ).astype(np.int64)
    _, cell, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    cell = cell.reshape(-1)
    feats = np.concatenate([xyz, col * params.split_lab_scale], axis=1)
    means = np.stack([np.bincount(cell, feats[:, d]) for d in range(6)], axis=1) / counts[:, None]
    labels = dbscan_labels(means.astype(np.float32), params.eps, params.min_points)
    sizes = np.bincount(labels[labels >= 0]) if np.any(labels >= 0) else np.zeros(0, int)
    point_label = labels[cell]
    seeds = [
        k
        for k in np.nonzero(sizes >= params.split_min_points)[0]
        if _plausible_part(xyz[point_label == k], params)
    ]
    if len(seeds) < 2:
        return [group]
    is_seed = np.isin(point_label, seeds)
    _, nearest = cKDTree(xyz[is_seed]).query(xyz[~is_seed], k=1)
    owner = np.searchsorted(seeds, point_label)
    owner[~is_seed] = owner[is_seed][nearest]
    weight = np.array([params.split_lightness_weight, 1.0, 1.0])
    tone = np.stack([col[owner == i].mean(axis=0) * weight for i in range(len(seeds))])
    same = np.linalg.norm(tone[:, None] - tone[None], axis=2) < params.split_min_contrast
    for i, j in zip(*np.nonzero(~same), strict=True):
        a, b = xyz[owner == i, :2], xyz[owner == j, :2]
        same[i, j] = _footprint_overlap(a, b) > params.split_max_overlap
    _, merged = connected_components(coo_matrix(same), directed=False)
    parts = [group[merged[owner] == m] for m in np.unique(merged)]
    return parts if len(parts) > 1 else [group]


def _footprint(xy: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 2-D points `xy` on a `cell` grid: each point's cell, the occupied cells (gaps
    of one cell closed, holes filled: a bowl's rim seen without its floor is a disc) and
    each cell's distance to the footprint's edge (metres)."""
    from scipy import ndimage

    ij = np.floor((xy - xy.min(axis=0)) / cell).astype(np.int64) + 2
    occ = np.zeros(tuple(ij.max(axis=0) + 3), dtype=bool)
    occ[ij[:, 0], ij[:, 1]] = True
    occ = ndimage.binary_fill_holes(ndimage.binary_closing(occ, np.ones((3, 3), bool)))
    return ij, occ, ndimage.distance_transform_edt(occ) * cell


def _footprint_blobs(xy: np.ndarray, params: ClusterParams) -> np.ndarray | None:
    """Which blob of their footprint on the table each 2-D point `xy` lies in, or None
    when no part of the footprint is `neck_min_radius` from its edge (a thin thing).

    The footprint (`_footprint`, a `neck_cell` grid) is cut by a watershed of its distance
    to the edge from every local maximum at least `neck_min_radius` deep. Two blobs are one when the
    widest point of the boundary between them is over `neck_ratio` of the smaller blob's
    depth (so a neck, as where two round objects touch, keeps them apart).
    """
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from skimage.segmentation import watershed

    ij, occ, dist = _footprint(xy, params.neck_cell)
    peaks = (dist == ndimage.maximum_filter(dist, size=5)) & (dist >= params.neck_min_radius)
    markers, n = ndimage.label(peaks, np.ones((3, 3), bool))
    if n == 0:
        return None
    depth = np.asarray(ndimage.maximum(dist, markers, np.arange(1, n + 1)))
    region = watershed(-dist, markers, mask=occ)
    # cells the flood cannot reach (a detached speck) go to the nearest region
    _, (ni, nj) = ndimage.distance_transform_edt(region == 0, return_indices=True)
    region = region[ni, nj]
    # widest point of each boundary: the smaller distance across a 4-neighbour pair
    saddle = np.zeros((n + 1, n + 1))
    for a, b, da, db in (
        (region[1:], region[:-1], dist[1:], dist[:-1]),
        (region[:, 1:], region[:, :-1], dist[:, 1:], dist[:, :-1]),
    ):
        edge = (a != b) & (a > 0) & (b > 0)
        np.maximum.at(saddle, (a[edge], b[edge]), np.minimum(da[edge], db[edge]))
    saddle = np.maximum(saddle, saddle.T)[1:, 1:]
    joined = saddle > params.neck_ratio * np.minimum.outer(depth, depth)
    _, blob = connected_components(coo_matrix(joined), directed=False)
    return blob[region[ij[:, 0], ij[:, 1]] - 1]


def _split_by_neck(group: np.ndarray, local: np.ndarray, params: ClusterParams) -> list[np.ndarray]:
    """The cluster `group` (indices into `local`, table-frame points) split where its
    footprint is two or more blobs joined by a narrow neck (`_footprint_blobs`): touching
    objects of one colour. Each part must be an object of its own (`_plausible_part`),
    else the cluster stays whole. One part: `[group]`.
    """
    blob = _footprint_blobs(local[group, :2].astype(np.float64), params)
    if blob is None:
        return [group]
    parts = [group[blob == k] for k in np.unique(blob)]
    if len(parts) < 2 or not all(_plausible_part(local[p], params) for p in parts):
        return [group]
    return parts


def _one_blob(a: np.ndarray, b: np.ndarray, params: ClusterParams) -> bool:
    """Whether the 2-D footprints `a` and `b` are halves of one: together they make one
    blob with no neck, much deeper (`hole_blob_gain`) than either alone (the front wall
    and the inside of a bowl, cut apart at the rim, against a bottle beside a box)."""
    ab = np.concatenate([a, b]).astype(np.float64)
    blob = _footprint_blobs(ab, params)
    if blob is None or np.any(blob != blob[0]):
        return False
    alone = max(float(_footprint(x.astype(np.float64), params.neck_cell)[2].max()) for x in (a, b))
    return float(_footprint(ab, params.neck_cell)[2].max()) >= params.hole_blob_gain * alone


def _pieces_overlap(a: np.ndarray, b: np.ndarray, share: float) -> bool:
    """Whether at least `share` of either 2-D footprint lies inside the other's hull."""
    return max(_footprint_overlap(a, b), _footprint_overlap(b, a)) >= share


def _merge_through_holes(
    groups: list[np.ndarray],
    pix: np.ndarray,
    pts: np.ndarray,
    local: np.ndarray,
    depth: np.ndarray,
    params: ClusterParams,
) -> list[np.ndarray]:
    """Merge clusters whose image regions meet across pixels without depth.

    Seen from above at an angle, the thin rim of a bowl, mug or box often loses its
    depth (edge dropouts), which cuts the outside of the wall off from the inside.
    Two clusters are one object when, in the image, they are separated only by such
    holes (within `hole_gap_px`), their 3-D points come within `hole_gap_m`, and either
    the smaller is a piece (under `hole_piece_points`; it joins only its nearest
    neighbour) or they come within `hole_touch_m` or their footprints overlap
    (`hole_overlap`) or make one blob (`_one_blob`): two objects side by side with a
    dropout between them stay two.
    """
    import cv2

    H, W = depth.shape
    holes = ~(np.isfinite(depth) & (depth > 0))
    groups = sorted(groups, key=len, reverse=True)
    masks = []
    for g in groups:
        m = np.zeros(H * W, dtype=np.uint8)
        m[pix[g]] = 1
        masks.append(m.reshape(H, W))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * params.hole_gap_px + 1,) * 2)
    parent = list(range(len(groups)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(len(groups)):
        # grow cluster i only through holes, then see whom it touches
        grown = cv2.dilate(masks[i], kernel).astype(bool) & (holes | masks[i].astype(bool))
        grown = cv2.dilate(grown.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        tree = None
        near = []  # (closest distance, j) of the larger clusters met across holes
        for j in range(i):
            if root(i) == root(j) or not np.any(grown & masks[j].astype(bool)):
                continue
            if tree is None:
                tree = cKDTree(pts[groups[i]])
            d = tree.query(pts[groups[j]], k=1, distance_upper_bound=params.hole_gap_m)[0]
            if np.isfinite(d).any():
                near.append((float(np.min(d)), j))
        piece = len(groups[i]) < params.hole_piece_points
        if piece:
            near = sorted(near)[:1]  # a piece joins one object, never bridges two
        for d_min, j in near:
            if (
                piece
                or d_min <= params.hole_touch_m
                or _pieces_overlap(local[groups[i], :2], local[groups[j], :2], params.hole_overlap)
                or _one_blob(local[groups[i], :2], local[groups[j], :2], params)
            ):
                parent[root(i)] = root(j)
    merged: dict[int, list[np.ndarray]] = {}
    for i, g in enumerate(groups):
        merged.setdefault(root(i), []).append(g)
    return [np.concatenate(v) for v in merged.values()]


def _surface_offset(surface_local: np.ndarray, xy: np.ndarray, cell: float) -> np.ndarray:
    """Height of the real table surface above the fitted plane under each `xy` (table frame).

    Real tables sag and depth cameras bend large planes by a centimetre or more; the
    median height of the points within `surface_band` of the plane, per `cell`-sized
    square, taken from the nearest square, follows
    that so that the table around an object is not mistaken for part of it.
    """
    keys = np.floor(surface_local[:, :2] / cell).astype(np.int64)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    splits = np.searchsorted(inverse[order], np.arange(1, len(uniq)))
    heights = np.array([np.median(g) for g in np.split(surface_local[order, 2], splits)])
    _, nearest = cKDTree((uniq + 0.5) * cell).query(xy, k=1)
    return heights[nearest]


def _single_view(frame: Frame) -> Frame:
    """The frame without its other cameras (masks live in this camera's image)."""
    if not frame.views:
        return frame
    from dataclasses import replace

    return replace(frame, views=())


def _horizontal_extents(xy: np.ndarray) -> tuple[float, float]:
    """Largest and smallest horizontal extent (2nd-98th percentile along PCA axes)."""
    c = xy - xy.mean(axis=0)
    if len(c) < 3:
        return (0.0, 0.0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    proj = c @ vt.T
    lo, hi = np.percentile(proj, [2, 98], axis=0)
    e = hi - lo
    return (float(max(e)), float(min(e)))


class GeometricDetector:
    """Objects on the table from depth alone; labels by fitting category models.

    Uses the run's table (`needs_table`) and the run's cloud and table settings
    (`DetectorConfig.cloud` / `.table`); each detection carries the fit that chose its
    label (`Detection.label_fit`) and the time labelling took.
    """

    name = "geometric"
    needs_table = True

    def __init__(self, config: DetectorConfig | None = None) -> None:
        self.config = config or DetectorConfig()
        opts = dict(self.config.options)
        known = ("accept", "calibrate", "shortlist", "unknown_cost", "fit", "preset", "labeller")
        unknown = sorted(set(opts) - set(known))
        if unknown:
            raise DetectorError(
                f"geometric detector: unknown option(s) {', '.join(unknown)} "
                f"(known: {', '.join(known)})"
            )
        try:
            self.shortlist_size = int(opts.get("shortlist", 2))
            self.unknown_cost = float(opts.get("unknown_cost", 1e-3))
            self.accept = float(opts.get("accept", 0.5))
        except ValueError as exc:
            raise DetectorError(f"geometric detector: bad option value: {exc}") from exc
        if self.shortlist_size < 1 or not 0.0 <= self.unknown_cost < float("inf"):
            raise DetectorError(
                "geometric detector: shortlist must be >= 1 and unknown_cost finite and >= 0"
            )
        self.use_fit = opts.get("fit", "1") not in ("0", "false", "no")
        self.preset = opts.get("preset", "default")
        self.use_labeller = opts.get("labeller", "1") not in ("0", "false", "no")
        self.calibrate = opts.get("calibrate", "1") not in ("0", "false", "no")
        self._labeller: Labeller | None = None  # loaded on first use
        self._calibration: Calibration | None = None  # loaded on first use
        self.params = ClusterParams()
        self.cloud = self.config.cloud
        self.table_config = self.config.table
        self._models: dict = {}  # category -> CategoryModel, loaded on first use (a cache)

    def _model(self, category: str):
        from warp.model import load_model

        if category not in self._models:
            self._models[category] = load_model(category)
        return self._models[category]

    def detect(self, frame: Frame, table: TablePlane | None = None) -> list[Detection]:
        """Clusters on the table as labelled detections (empty when no table is found)."""
        if table is None:
            table = find_table(frame, config=self.table_config, seed=self.config.seed)
        if table is None:
            return []
        clusters = find_clusters(frame, table, self.params, self.cloud)
        camera = frame.world_from_camera()[:3, 3]
        dets: list[Detection] = []
        for k, cl in enumerate(clusters):
            t0 = time.perf_counter()
            if self.use_labeller:
                label, score, fit, why, seconds = self._classify(
                    cl, table, camera, seed=self.config.seed + k
                )
            else:
                label, score, fit = self._label(cl, table, camera, seed=self.config.seed + k)
                why, seconds = None, time.perf_counter() - t0 if self.use_fit else 0.0
            box = boxes_from_masks([cl.mask])[0]
            dets.append(
                Detection(
                    label,
                    score,
                    box,
                    cl.mask,
                    label_fit=fit,
                    label_fit_seconds=seconds,
                    label_reason=why,
                )
            )
        return dets

    def _classify(
        self, cl: Cluster, table: TablePlane, camera: np.ndarray, *, seed: int
    ) -> tuple[str, float, ShapeFit | None, str, float]:
        """(label, classifier probability, the category's fit, reason, fit seconds)."""
        from detectors.labelling import label_cloud, load_labeller

        if self._labeller is None:
            self._labeller = load_labeller()
        pts = clean_object_cloud(cl.points, table, self.cloud, seed=seed)
        d = label_cloud(
            pts,
            table,
            camera,
            tuple(self.config.categories),
            self._labeller,
            self.accept,
            self.cloud.min_points,
        )
        if d.label == "unknown" or not self.use_fit:
            return d.label, d.confidence, None, d.reason, 0.0
        from warp.fit import fit_shape

        # a mug's fit is its final fit: its handle needs the wide search (median handle
        # error 25 -> 11 deg; benchmarks/README.md, detection); others stay narrow
        cfg = self._fit_config(table, camera, seed, wide_search=d.label == "mug")
        t0 = time.perf_counter()
        if d.label == "mug":
            # the cluster's pieces within `hole_gap_m` of its largest stay in the fit's
            # cloud (a handle cut from its body by edge dropouts); the label is the body's
            join = replace(self.cloud, dbscan_join=self.params.hole_gap_m)
            pts = clean_object_cloud(cl.points, table, join, seed=seed)
        try:
            fit = fit_shape(self._model(d.label), pts, cfg)
        except Exception:  # the fit stage refits and records the reason
            return d.label, d.confidence, None, d.reason, time.perf_counter() - t0
        seconds = time.perf_counter() - t0
        if not np.isfinite(fit.cost) or fit.cost > self.unknown_cost:
            why = f"label: the {d.label} model fits badly (cost {fit.cost:.1e})"
            return "unknown", d.confidence, None, why, seconds
        if not self.calibrate:
            return d.label, d.confidence, fit, d.reason, seconds
        if self._calibration is None:
            from detectors.labelling import load_calibration

            self._calibration = load_calibration()
        score = self._calibration(d.confidence, fit.cost, int(cl.mask.sum()))
        return d.label, score, fit, f"{d.reason}, fit cost {fit.cost:.1e}: {score:.2f}", seconds

    def _fit_config(
        self, table: TablePlane, camera: np.ndarray, seed: int, *, wide_search: bool
    ) -> FitConfig:
        """An upright labelling fit on `table`, seen from `camera`."""
        from warp.fit import FitConfig

        return FitConfig(
            preset=self.preset,
            upright=True,
            up=np.asarray(table.normal, dtype=np.float64),
            camera=np.asarray(camera, dtype=np.float64),
            device=self.config.device,
            seed=seed,
            wide_search=wide_search,
        )

    def _label(
        self, cl: Cluster, table: TablePlane, camera: np.ndarray, *, seed: int
    ) -> tuple[str, float, ShapeFit | None]:
        """(label, score, winning fit) for one cluster."""
        cats = shortlist(self.config.categories, cl.height, cl.extents[0], self.shortlist_size)
        if not self.use_fit:
            return cats[0], 0.5, None
        from warp.fit import fit_shape

        pts = clean_object_cloud(cl.points, table, self.cloud, seed=seed)
        if len(pts) < self.cloud.min_points:
            return "unknown", 0.0, None
        # labelling within the frame budget: the wide search costs more per fit
        # (benchmarks/README.md, pipeline benchmark)
        cfg = self._fit_config(table, camera, seed, wide_search=False)
        # With several candidates, compare coarse fits and polish only the winner
        # (warm start): the fine stage is most of a fit's time.
        coarse = replace(cfg, polish=len(cats) == 1)
        fits = []
        for c in cats:
            try:
                fits.append(fit_shape(self._model(c), pts, coarse))
            except Exception:  # the fit stage refits and records the reason
                continue
        if not fits:
            return cats[0], 0.0, None
        best = min(fits, key=lambda f: f.cost)
        if not coarse.polish:
            best = fit_shape(self._model(best.category), pts, replace(cfg, init=best))
        if not np.isfinite(best.cost) or best.cost > self.unknown_cost:
            return "unknown", float(best.confidence), None
        return best.category, float(best.confidence), best
