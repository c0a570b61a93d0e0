"""Mug on rack (the paper's mug-on-tree parents): the shipped demo, transferred to fits of
another procedural mug and rack, threads the new rack's peg through the new mug's handle."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from warp.interaction import PlaceDemo, load_demos
from warp.interaction.fits import fit_object, object_points
from warp.procedural import build, sample_params


def _posed(mesh: trimesh.Trimesh, yaw: float, xy) -> tuple[trimesh.Trimesh, np.ndarray]:
    T = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
    T[:2, 3] = xy
    m = mesh.copy()
    m.apply_transform(T)
    return m, T


def _peg_axis(params, mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """The peg's lower cap centre and unit direction in the built (recentred) mesh's frame:
    the post, alone near the floor, gives the shift `finish` applied."""
    v = mesh.vertices
    foot = v[v[:, 2] < 0.05 * params.height]
    post = 0.5 * (foot[:, :2].min(axis=0) + foot[:, :2].max(axis=0))
    a, b = params.peg_segment()
    shift = np.array([post[0], post[1], 0.0])
    return a + shift, (b - a) / np.linalg.norm(b - a)


def _encircled(mug: trimesh.Trimesh, start: np.ndarray, d: np.ndarray, length: float) -> float:
    """Along the peg axis, the largest share of 24 rays across it that hit the mug within
    5 cm: 1.0 where the handle's loop goes round the peg, about half beside the body."""
    e1 = np.cross(d, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    ang = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    dirs = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2
    best = 0.0
    for t in np.arange(0.0, length, 0.002):
        o = np.repeat((start + t * d)[None], len(dirs), axis=0)
        locs, rays, _ = mug.ray.intersects_location(o, dirs)
        if len(rays) == 0:
            continue
        dist = np.linalg.norm(np.reshape(locs, (-1, 3)) - o[rays], axis=1)
        best = max(best, len(np.unique(rays[dist < 0.05])) / len(dirs))
    return best


@pytest.mark.slow
def test_mug_on_rack_threads_the_peg_through_another_handle() -> None:
    from warp.model import load_model

    demo = next(d for d in load_demos() if isinstance(d, PlaceDemo) and d.name == "mug_on_rack")
    assert demo.support_indices is not None and demo.metadata["release"] == "hang"
    mug_p = sample_params("mug", 7, radius=0.043, height=0.1)
    rack_p = sample_params("rack", 11, peg_radius=0.006, height=0.2)
    mug, T_mug = _posed(build(mug_p), 0.8, (0.05, -0.2))
    rack, T_rack = _posed(build(rack_p), -2.0, (0.0, 0.25))
    mug_cloud = object_points(mug, 3000, seed=1)
    rack_cloud = object_points(rack, 3000, seed=2)
    fit_m = fit_object(load_model("mug"), mug_cloud, seed=0)
    fit_r = fit_object(load_model("rack"), rack_cloud, seed=0)
    placed = demo.transfer(fit_m, fit_r, parent_cloud=rack_cloud)
    # the true mug, moved by the motion predicted for its fitted frame
    motion = placed.T_world_child @ np.linalg.inv(fit_m.T_world_object)
    moved = mug.copy()
    moved.apply_transform(motion)
    start, d = _peg_axis(rack_p, build(rack_p))
    start = trimesh.transform_points(start[None], T_rack)[0]
    d = T_rack[:3, :3] @ d
    length = float(np.linalg.norm(np.subtract(*rack_p.peg_segment())))
    share = _encircled(moved, start, d, length)
    assert share >= 0.95, f"the handle goes round the peg on only {share:.0%} of the rays"
    # and the peg is not inside the mug: its axis keeps about a peg radius from the surface
    pts = trimesh.sample.sample_surface(moved, 20000, seed=0)[0]
    rel = pts - start
    t = np.clip(rel @ d, 0.0, length)
    gap = np.linalg.norm(rel - t[:, None] * d, axis=1).min()
    assert gap > rack_p.peg_radius - 0.003, f"the peg sits {1000 * gap:.1f} mm from the mug"
    # the mug left where it stood is not threaded: the check can fail
    assert _encircled(mug, start, d, length) < 0.8


@pytest.mark.slow
def test_process_hangs_the_seen_mug_on_the_seen_rack(tmp_path, capsys) -> None:
    """`iw process` on a rendered mug and rack (one view; the renderer's masks, so that this
    tests fitting and placing, not detection) writes a placement from the shipped rack demo
    that threads the true peg through the true handle."""
    from pipeline.cli import main
    from pipeline.sinks.annotations import read_annotations
    from recordings import open_recording

    seed = 2  # `iw record synthetic` draws make_mesh(name, seed * 1000 + k)
    mug_p, rack_p = sample_params("mug", seed * 1000), sample_params("rack", seed * 1000 + 1)
    opening = mug_p.handle_reach * (1 - abs(mug_p.handle_skew)) - mug_p.handle_thickness
    assert opening - mug_p.wall / 2 > 2 * rack_p.peg_radius + 0.006, "the peg cannot pass"
    rec, ann = tmp_path / "scene.mcap", tmp_path / "ann.jsonl"
    rc = main(["record", "synthetic", "--out", str(rec), "--objects", "mug,rack", "--frames",
               "1", "--seed", str(seed)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    rc = main(["process", str(rec), "--detector", "masks", "--categories", "mug,rack",
               "--annotations", str(ann), "--quiet"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    (frame,) = read_annotations(ann)
    by_label = {o["label"]: o for o in frame["objects"] if o["status"] == "ok"}
    assert set(by_label) == {"mug", "rack"}, frame["objects"]
    (placed,) = frame["placements"]
    assert placed["demo"] == "mug_on_rack"
    assert (placed["child"], placed["parent"]) == (by_label["mug"]["id"], by_label["rack"]["id"])
    # both clouds reached the transfer: it says how much of the demo the view saw
    assert all(0.0 <= placed["seen"][k] <= 1.0 for k in ("child", "parent")), placed["seen"]
    with open_recording(rec) as r:
        gt = next(iter(r)).ground_truth
    truth = {}
    for label, params in (("mug", mug_p), ("rack", rack_p)):
        i = gt.labels.index(label)
        T = np.asarray(gt.poses[i]) @ np.diag([*gt.scales[i], 1.0])
        truth[label] = (build(params), T)
    mesh, T_mug = truth["mug"]
    motion = np.asarray(placed["pose"]) @ np.linalg.inv(np.asarray(by_label["mug"]["pose"]))
    moved = mesh.copy()
    moved.apply_transform(motion @ T_mug)
    rack_mesh, T_rack = truth["rack"]
    start, d = _peg_axis(rack_p, rack_mesh)
    start = trimesh.transform_points(start[None], T_rack)[0]
    d = T_rack[:3, :3] @ d
    d /= np.linalg.norm(d)
    length = float(np.linalg.norm(np.subtract(*rack_p.peg_segment())))
    share = _encircled(moved, start, d, length)
    assert share >= 0.95, f"the handle goes round the peg on only {share:.0%} of the rays"
