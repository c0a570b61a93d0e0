"""Mesh-building helpers for the procedural categories: revolved profiles, swept tubes, booleans.

Everything returns closed, outward-facing `trimesh.Trimesh` solids in metres so that the
category builders can combine them with manifold3d booleans and stay watertight.
"""

from __future__ import annotations

import numpy as np
import trimesh

from warp.errors import WarpError


def resample_polyline(points: np.ndarray, max_step: float) -> np.ndarray:
    """Insert points so that no segment of the (N, D) polyline is longer than `max_step`.

    Even sampling of long straight walls keeps triangles well shaped, which matters when
    the mesh is later warped by CPD.
    """
    points = np.asarray(points, dtype=np.float64)
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / max_step)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.asarray(out)


def revolve_profile(
    profile_rz: np.ndarray, sections: int, max_step: float = 0.006
) -> trimesh.Trimesh:
    """Revolve an (N, 2) (radius, z) profile about +z into a closed solid.

    The profile must start and end on the axis (r = 0) and run counter-clockwise in the
    (r, z) plane (out along the bottom, up the outside, back in along the top) so that
    the faces point outwards.
    """
    profile = np.asarray(profile_rz, dtype=np.float64)
    if profile[0, 0] != 0.0 or profile[-1, 0] != 0.0:
        raise WarpError("revolve profile must start and end on the axis (r = 0)")
    profile = resample_polyline(profile, max_step)
    mesh = trimesh.creation.revolve(profile, sections=int(sections))
    mesh.merge_vertices()
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _rings_to_tube(
    centres: np.ndarray,
    normals: np.ndarray,
    binormals: np.ndarray,
    half_n: float,
    half_b: float,
    segments: int,
) -> trimesh.Trimesh:
    """Closed tube with an elliptical cross-section through the given frames, capped at both ends."""
    angles = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ca, sa = np.cos(angles), np.sin(angles)
    rings = (
        centres[:, None, :]
        + half_n * ca[None, :, None] * normals[:, None, :]
        + half_b * sa[None, :, None] * binormals[:, None, :]
    )
    n_rings = len(centres)
    verts = rings.reshape(-1, 3)
    faces = []
    for i in range(n_rings - 1):
        for j in range(segments):
            a = i * segments + j
            b = i * segments + (j + 1) % segments
            c = (i + 1) * segments + j
            d = (i + 1) * segments + (j + 1) % segments
            faces.append((a, b, d))
            faces.append((a, d, c))
    start = len(verts)
    end = start + 1
    verts = np.vstack([verts, centres[0], centres[-1]])
    last = (n_rings - 1) * segments
    for j in range(segments):
        faces.append((start, (j + 1) % segments, j))
        faces.append((end, last + j, last + (j + 1) % segments))
    mesh = trimesh.Trimesh(vertices=verts, faces=np.asarray(faces, dtype=np.int64), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def planar_tube(
    path_xz: np.ndarray, half_width: float, half_depth: float, segments: int = 16
) -> trimesh.Trimesh:
    """Sweep an ellipse along a curve in the y = 0 plane.

    `path_xz` is (N, 2) (x, z); `half_width` is the semi-axis in the curve's plane,
    `half_depth` the semi-axis along y. A planar path has a twist-free frame (binormal
    = y), so no rotation-minimising frame computation is needed. trimesh's
    `sweep_polygon` would need shapely, which we do not otherwise depend on.
    """
    path = np.asarray(path_xz, dtype=np.float64)
    centres = np.column_stack([path[:, 0], np.zeros(len(path)), path[:, 1]])
    tangent = np.gradient(centres, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    binormal = np.tile([0.0, 1.0, 0.0], (len(path), 1))
    normal = np.cross(binormal, tangent)
    return _rings_to_tube(centres, normal, binormal, half_width, half_depth, segments)


def min_curvature_radius(path: np.ndarray) -> float:
    """Smallest radius of curvature along a polyline (circumradius of consecutive triples)."""
    p = np.asarray(path, dtype=np.float64)
    a, b, c = p[:-2], p[1:-1], p[2:]
    ab = np.linalg.norm(b - a, axis=1)
    bc = np.linalg.norm(c - b, axis=1)
    ca = np.linalg.norm(a - c, axis=1)
    ba, bc_v = a - b, c - b
    cross = (
        np.abs(ba[:, 0] * bc_v[:, 1] - ba[:, 1] * bc_v[:, 0])
        if p.shape[1] == 2
        else (np.linalg.norm(np.cross(ba, bc_v), axis=1))
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        r = ab * bc * ca / (2.0 * cross)
    r = r[np.isfinite(r)]
    return float(r.min()) if len(r) else float("inf")


def capsule(a: np.ndarray, b: np.ndarray, radius: float, sections: int) -> trimesh.Trimesh:
    """A capsule of the given radius with its cap centres at a and b.

    Revolved from an evenly resampled profile (rather than trimesh's capsule, whose body
    is one long band of slivers) so that the vertices are spread along the branch.
    """
    axis = b - a
    length = float(np.linalg.norm(axis))
    t = np.linspace(-np.pi / 2, np.pi / 2, 9)
    low = np.column_stack([radius * np.cos(t[:5]), radius * np.sin(t[:5])])
    high = np.column_stack([radius * np.cos(t[4:]), length + radius * np.sin(t[4:])])
    profile = np.vstack([low, high])
    profile[[0, -1], 0] = 0.0
    cap = revolve_profile(profile, sections, max_step=0.008)
    T = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / length)
    T[:3, 3] = a
    cap.apply_transform(T)
    return cap


def union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Boolean union (manifold3d): one watertight solid without inner faces."""
    if len(meshes) == 1:
        return meshes[0]
    return trimesh.boolean.union(meshes, engine="manifold")


def difference(a: trimesh.Trimesh, b: trimesh.Trimesh) -> trimesh.Trimesh:
    """Boolean difference a - b (manifold3d)."""
    return trimesh.boolean.difference([a, b], engine="manifold")


def finish(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Canonical frame: resting on z = 0, bounding box centred in x and y."""
    mesh = mesh.copy()
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2]])
    return mesh
