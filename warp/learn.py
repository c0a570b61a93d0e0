"""Learn a category model from example meshes (paper Alg. 1, App. A.1-A.2).

Pick a canonical instance, warp its dense cloud (mesh vertices + even surface samples)
onto a small cloud of every other instance with CPD, and keep the PCA of the flattened
displacements. Clouds are moved to a 0.1 radius around the canonical's centre before
CPD (as the reference did) so the CPD parameters do not depend on object size.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from warp.errors import WarpError
from warp.geometry import sample_surface
from warp.model import CategoryModel

UP_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class LearnConfig:
    """Learning parameters. CPD as in the reference (alpha 0.01, beta 2, 100 eigenvectors,
    at most 100 iterations, clouds scaled to a 0.1 radius) except the tolerance: the
    reference's 1e-5 on sigma^2 stops elongated shapes (bottles) after ~6 iterations,
    mid-collapse, several times the Chamfer error of 1e-7."""

    n_surface_samples: int = 10000  # even samples added to the canonical mesh vertices
    n_target_points: int = 2000  # small clouds of the other instances
    max_vertices: int = 3000  # canonical meshes above this are decimated first
    cpd_alpha: float = 0.01
    cpd_beta: float = 2.0
    cpd_n_eig: int = 100
    cpd_tolerance: float = 1e-7
    cpd_max_iterations: int = 100
    cpd_n_control: int = 1000  # EM on this many canonical points; the field moves all
    normalize_radius: float = 0.1
    # How `canonical="auto"` picks the canonical instance: "chamfer" (Alg. 4, no warping)
    # or "exhaustive" (Alg. 3, every candidate CPD-warped onto every other; 12 warps for 4
    # meshes). Model floors of both: benchmarks/README.md, "Canonical choice".
    canonical_selection: str = "chamfer"
    # The canonical's own (zero) displacement joins the PCA's samples: n meshes span an
    # (n - 1)-dimensional latent space that holds the canonical itself, not only the
    # (n - 2)-dimensional span of the n - 1 warps. Off: a lower model floor, but mixed
    # fits (benchmarks/README.md, shape accuracy).
    include_canonical: bool = False
    device: str = "cpu"


def load_training_mesh(path: str | Path, up: str = "z", scale: float = 1.0) -> trimesh.Trimesh:
    """Read any mesh trimesh can (scenes are merged), make `up` the +Z axis, scale to metres,
    and move it to the canonical frame (centred in x, y, resting on z = 0).

    ShapeNet-style triangle soups are fine: nothing here assumes a watertight volume.
    """
    path = Path(path)
    if not path.is_file():
        raise WarpError(f"{path}: mesh file not found")
    if up not in UP_AXES:
        raise WarpError(f"up axis must be one of {', '.join(UP_AXES)}, got {up!r}")
    if not (np.isfinite(scale) and scale > 0):
        raise WarpError(f"scale must be a positive number, got {scale}")
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise WarpError(
            f"{path}: cannot read mesh ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise WarpError(f"{path}: no triangles in mesh")
    mesh = trimesh.Trimesh(
        vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=True
    )
    if up == "y":  # +90 deg about X: y -> z
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    elif up == "x":  # -90 deg about Y: x -> z
        mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [0, 1, 0]))
    mesh.apply_scale(float(scale))
    return to_canonical_frame(mesh)


def to_canonical_frame(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Translate so the bounding box is centred in x, y and its bottom is at z = 0."""
    lo, hi = mesh.bounds
    m = mesh.copy()
    m.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return m


def _decimate(mesh: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    if len(mesh.vertices) <= max_vertices:
        return mesh
    import open3d as o3d

    om = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, dtype=np.int32)),
    )
    target = max(8, int(len(mesh.faces) * max_vertices / len(mesh.vertices)))
    om = om.simplify_quadric_decimation(target_number_of_triangles=target)
    om.remove_unreferenced_vertices()
    return trimesh.Trimesh(np.asarray(om.vertices), np.asarray(om.triangles), process=False)


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric mean nearest-neighbour distance (KD-trees)."""
    from scipy.spatial import cKDTree

    return 0.5 * float(cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def _warp(
    source: np.ndarray, target: np.ndarray, centre, k: float, cfg: LearnConfig, seed: int
) -> np.ndarray:
    """CPD-warp `source` onto `target` in the normalised frame; returns metres."""
    from warp.cpd import cpd_deform

    out = cpd_deform(
        (source - centre) * k,
        (target - centre) * k,
        alpha=cfg.cpd_alpha,
        beta=cfg.cpd_beta,
        n_eig=cfg.cpd_n_eig,
        tolerance=cfg.cpd_tolerance,
        max_iterations=cfg.cpd_max_iterations,
        n_control=cfg.cpd_n_control,
        device=cfg.device,
        seed=seed,
    )
    return out.cpu().numpy().astype(np.float64) / k + centre


def _norm_frame(points: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    centre = 0.5 * (points.min(0) + points.max(0))
    r = float(np.linalg.norm(points - centre, axis=1).max())
    return centre, radius / max(r, 1e-9)


def _progress(iterable, total: int, desc: str, enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, leave=False)


def select_canonical(
    clouds: list[np.ndarray], method: str, cfg: LearnConfig, seed: int = 0, progress: bool = False
) -> tuple[int, list[float]]:
    """Index of the canonical instance and the per-candidate costs.

    'chamfer' (Alg. 4): least total Chamfer distance to the others, no warping.
    'exhaustive' (Alg. 3): warp every candidate onto every other, least total Chamfer
    after warping (the reference's cost). A candidate whose warps cannot reach the others
    (an odd one out) scores high.
    """
    n = len(clouds)
    costs = []
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    if method == "chamfer":
        cd = np.zeros((n, n))
        for i, j in pairs:
            if i < j:
                cd[i, j] = cd[j, i] = chamfer(clouds[i], clouds[j])
        costs = cd.sum(1).tolist()
    elif method == "exhaustive":
        tot = np.zeros(n)
        for i, j in _progress(pairs, len(pairs), "canonical search", progress):
            centre, k = _norm_frame(clouds[i], cfg.normalize_radius)
            warped = _warp(clouds[i], clouds[j], centre, k, cfg, seed)
            tot[i] += chamfer(warped, clouds[j])
        costs = tot.tolist()
    else:
        raise WarpError(
            f"unknown canonical selection {method!r} (auto, exhaustive, chamfer or an index)"
        )
    return int(np.argmin(costs)), costs


def _file_hash(path: str | Path) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    except OSError:
        return None


def learn_category(
    meshes: list[trimesh.Trimesh],
    *,
    category: str,
    canonical: str | int = "auto",
    n_components: int = 8,
    seed: int = 0,
    names: list[str] | None = None,
    progress: bool = True,
    config: LearnConfig | None = None,
) -> CategoryModel:
    """Learn a category model from >= 3 meshes already in metres, Z up, canonical frame.

    canonical: "auto" (= `config.canonical_selection`), "exhaustive", "chamfer", or an
    index into `meshes`.
    `names` (e.g. file paths) are stored in the metadata with their hashes when readable.
    """
    cfg = config or LearnConfig()
    if not category or not isinstance(category, str):
        raise WarpError("category name must be a non-empty string")
    if len(meshes) < 3:
        raise WarpError(f"learning a category needs at least 3 meshes, got {len(meshes)}")
    if names is not None and len(names) != len(meshes):
        raise WarpError(f"{len(names)} names given for {len(meshes)} meshes")
    if n_components < 1:
        raise WarpError(f"n_components must be >= 1, got {n_components}")
    for i, m in enumerate(meshes):
        if len(m.faces) == 0 or not np.isfinite(m.vertices).all():
            raise WarpError(f"mesh {names[i] if names else i}: empty or has NaN vertices")
    clouds = [sample_surface(m, cfg.n_target_points, seed + 17 * i) for i, m in enumerate(meshes)]
    if isinstance(canonical, str) and canonical.lstrip("-").isdigit():
        canonical = int(canonical)
    sel_costs: list[float]
    if isinstance(canonical, int):
        if not -len(meshes) <= canonical < len(meshes):
            raise WarpError(f"canonical index {canonical} out of range for {len(meshes)} meshes")
        ci, sel_costs, method = canonical % len(meshes), [], "index"
    else:
        method = cfg.canonical_selection if canonical == "auto" else canonical
        ci, sel_costs = select_canonical(clouds, method, cfg, seed, progress)
    cmesh = _decimate(meshes[ci], cfg.max_vertices)
    verts = np.asarray(cmesh.vertices, dtype=np.float64)
    canon = np.concatenate([verts, sample_surface(cmesh, cfg.n_surface_samples, seed)])
    centre, k = _norm_frame(canon, cfg.normalize_radius)
    others = [i for i in range(len(meshes)) if i != ci]
    disps = []
    for i in _progress(others, len(others), f"warping {category}", progress):
        warped = _warp(canon, clouds[i], centre, k, cfg, seed)
        disps.append((warped - canon).reshape(-1))
    from sklearn.decomposition import PCA

    if cfg.include_canonical:
        disps.append(np.zeros_like(disps[0]))
    X = np.stack(disps)
    d = min(n_components, X.shape[0])
    pca = PCA(n_components=d, svd_solver="full", random_state=seed).fit(X)
    keep = pca.explained_variance_ > max(float(pca.explained_variance_.max()), 1e-30) * 1e-8
    keep[0] = True  # numerically zero components are dropped (fewer warps than D)
    meta = {
        "canonical_index": ci,
        "canonical_selection": method,
        "selection_costs": [float(c) for c in sel_costs],
        "training": [
            {
                "name": str(names[i]) if names else f"mesh_{i}",
                "sha256_16": _file_hash(names[i]) if names else None,
            }
            for i in range(len(meshes))
        ],
        "learn_config": asdict(cfg),
        "seed": seed,
        "explained_variance_ratio": [float(x) for x in pca.explained_variance_ratio_[keep]],
    }
    return CategoryModel(
        category=category,
        canonical_points=canon.astype(np.float32),
        n_vertices=len(verts),
        faces=np.asarray(cmesh.faces, dtype=np.int64),
        pca_mean=pca.mean_.astype(np.float32),
        pca_components=pca.components_[keep].astype(np.float32),
        pca_variances=np.maximum(pca.explained_variance_[keep], 0).astype(np.float32),
        metadata=meta,
    )
