"""Shape-warping benchmark: leave-one-out fits of ShapeNet mugs, bowls and bottles.

For each category: learn a model from all meshes but one (leave-one-out), render
single-view partial clouds of the held-out mesh (realistic size, ~2k points, 1 mm noise)
in an upright pose (random yaw on a table, up vector known) and an arbitrary pose
(random rotation), fit with the `default` and the `paper` presets, and report per
category the median and 90th percentile of: two-sided Chamfer (completed cloud vs true
surface, mm), up-axis error, full rotation error (mugs), the mug handle's yaw error
about the true up axis on views that saw the handle (and how many are within 15 deg),
and seconds per fit; the speed-up of `default` over `paper` on the same clouds, fitted
one after the other in the same run; with `--curve`, Chamfer against seconds for the
default preset at several `effort` budgets; with `--one-thread`, each default fit timed
again on one torch thread. Plus seconds to learn a category from 10 procedural meshes.

The paper preset is slow (180 SE(3) starts): by default it runs on fewer clouds, in its
upright 12-yaw mode; the JSON says exactly which clouds each side used.

    python -m benchmarks.warp_bench --quick --curve 0.5,2    # 2 folds, 1 view: minutes
    python -m benchmarks.warp_bench --folds 5 --clouds 2 --curve 0.5,0.75,1.5 --one-thread

`--model-floor chamfer,exhaustive` instead measures only the model floor (the learned
model fitted to the complete held-out surface, upright) of each canonical selection
(`LearnConfig.canonical_selection`), leave-one-out: cheap, no partial views.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from warp.build_models import ROUND
from warp.fit import FitConfig, completed_surface, fit_shape
from warp.fit_views import render_partial_cloud
from warp.geometry import axis_angle_error, random_rotations, rotation_angle
from warp.learn import (
    LearnConfig,
    chamfer,
    learn_category,
    load_training_mesh,
    sample_surface,
)

REPO = Path(__file__).resolve().parents[1]
SYMMETRIC = {"bowl", "bottle"}
# Realistic sizes: (what to measure, metres).
SIZES = {"mug": ("height", 0.10), "bowl": ("width", 0.16), "bottle": ("height", 0.22)}


def realistic(mesh: trimesh.Trimesh, category: str) -> trimesh.Trimesh:
    what, size = SIZES[category]
    ext = mesh.extents
    s = size / (ext[2] if what == "height" else max(ext[0], ext[1]))
    m = mesh.copy()
    m.apply_scale(s)
    return m


def make_view(mesh, mode, rng):
    """(posed mesh, R_world_object, camera centre, cloud) for one random view."""
    centre_obj = np.array([0.0, 0.0, mesh.extents[2] / 2])
    if mode == "upright":
        yaw = rng.uniform(0, 2 * np.pi)
        R = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])[:3, :3]
    else:
        g = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
        R = random_rotations(1, g)[0].numpy()
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ centre_obj + [0.0, 0.0, 0.1]  # object centre at (0, 0, 0.1)
    posed = mesh.copy()
    posed.apply_transform(T)
    dist = rng.uniform(0.5, 0.8)
    elev = np.radians(rng.uniform(20, 60))
    az = rng.uniform(0, 2 * np.pi)
    target = np.array([0.0, 0.0, 0.1])
    cam = target + dist * np.array(
        [np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)]
    )
    pts = render_partial_cloud(
        posed,
        cam,
        target,
        n_points=2000,
        noise=0.001,
        width=320,
        height=240,
        fov_deg=25,
        seed=int(rng.integers(1 << 31)),
    )
    return posed, T, cam, pts


def errors(fit, posed, T, category, dense):
    cd = chamfer(fit.points, dense)
    Rf, Rt = fit.T_world_object[:3, :3], T[:3, :3]
    rot = axis_angle_error(Rf, Rt) if category in SYMMETRIC else rotation_angle(Rf, Rt)
    return cd * 1000.0, math.degrees(rot)


# A mug's handle counts as seen when this many observed points lie within HANDLE_NEAR of
# its true surface (as in physics_bench.py).
HANDLE_SEEN_MIN = 40
HANDLE_NEAR = 0.003  # m


def handle_points(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The handle of an upright mug's points (object frame, z up) and the (x, y) of its
    body axis: points farther from the axis through the foot's centre (lowest 3 %) than
    1.25x the body's median radius above 30 % of the height."""
    P = np.asarray(points, dtype=np.float64)
    z0, h = P[:, 2].min(), np.ptp(P[:, 2])
    foot = P[P[:, 2] < z0 + 0.03 * h]
    axis = 0.5 * (foot[:, :2].min(0) + foot[:, :2].max(0))
    r = np.linalg.norm(P[:, :2] - axis, axis=1)
    return P[r > 1.25 * np.median(r[P[:, 2] > z0 + 0.3 * h])], axis


def handle_direction(points: np.ndarray) -> np.ndarray:
    """Unit bearing (3,) of an upright mug's handle in its object frame: the mean offset
    of the 3 % of points farthest from the foot's axis (physics_bench's handle_along_x);
    steadier than the handle_points mean on fitted shapes, whose bodies can be oval."""
    P = np.asarray(points, dtype=np.float64)
    z0, h = P[:, 2].min(), np.ptp(P[:, 2])
    foot = P[P[:, 2] < z0 + 0.03 * h]
    off = P[:, :2] - 0.5 * (foot[:, :2].min(0) + foot[:, :2].max(0))
    r = np.linalg.norm(off, axis=1)
    d = off[r >= np.percentile(r, 97)].mean(0)
    return np.array([d[0], d[1], 0.0]) / max(float(np.linalg.norm(d)), 1e-12)


def handle_error(fit, mesh, T, cloud, true_surface) -> tuple[float, int]:
    """(yaw error of the fitted handle about the true up axis in degrees, observed points
    on the true handle). `mesh` is the held-out mug in its object frame, T its pose."""
    from scipy.spatial import cKDTree

    H, _ = handle_points(true_surface)
    seen = int((cKDTree(H @ T[:3, :3].T + T[:3, 3]).query(cloud)[0] < HANDLE_NEAR).sum())
    a = T[:3, :3] @ handle_direction(true_surface)
    b = fit.T_world_object[:3, :3] @ handle_direction(fit.points_object)
    up = T[:3, 2]
    a, b = a - up * (up @ a), b - up * (up @ b)
    return abs(math.degrees(math.atan2(float(np.cross(a, b) @ up), float(a @ b)))), seen


# Points of the true surface the model-only fit sees (`breakdown`).
COMPLETE_POINTS = 3000
# Even samples of the fitted mesh for the fixed-density output (`completed_surface`).
SURFACE_POINTS = 20000


def complete_fit(model, dense, up, seed: int, device: str = "cpu"):
    """The model fitted to COMPLETE_POINTS of the complete true surface `dense` (no
    camera, up prior `up`): what its latent space and pose reach at best. An even
    sample needs no area weights (they would only add the sample's noise)."""
    pick = np.random.default_rng(seed).choice(len(dense), COMPLETE_POINTS, replace=False)
    cfg = FitConfig(up=up, seed=seed, device=device, area_weighting=False)
    return fit_shape(model, dense[pick], cfg)


def model_floor(
    meshes,
    files,
    cat: str,
    selections,
    folds: int,
    views: int,
    seed: int,
    device,
    include_canonical: bool = LearnConfig.include_canonical,
):
    """Per-fit rows of the model floor (mm) for each canonical selection, leave-one-out:
    learn from the other meshes, fit `views` upright poses of the held-out mesh's complete
    surface. A selection that picks the same canonical as an earlier one reuses its model
    (same canonical and seed give the same model)."""
    rows = []
    for k in range(min(folds, len(meshes))):
        train = [m for i, m in enumerate(meshes) if i != k]
        rng = np.random.default_rng(seed + k)
        poses = []
        for _ in range(views):
            posed, _, _, _ = make_view(meshes[k], "upright", rng)
            poses.append(sample_surface(posed, 20000, 7))
        by_index: dict[int, list[float]] = {}
        for sel in selections:
            t0 = time.perf_counter()
            cfg = LearnConfig(canonical_selection=sel, include_canonical=include_canonical)
            model = learn_category(train, category=cat, seed=seed, progress=False, config=cfg)
            learn_s = time.perf_counter() - t0
            ci = int(model.metadata["canonical_index"])
            if ci not in by_index:
                model = dataclasses.replace(
                    model, metadata={**model.metadata, "round": cat in ROUND}
                )
                by_index[ci] = [
                    chamfer(complete_fit(model, d, (0.0, 0.0, 1.0), seed, device).points, d)
                    * 1000.0
                    for d in poses
                ]
            for v, mm in enumerate(by_index[ci]):
                rows.append(
                    {
                        "category": cat,
                        "held_out": files[k].name,
                        "selection": sel,
                        "canonical": files[[i for i in range(len(meshes)) if i != k][ci]].name,
                        "selection_costs": model.metadata["selection_costs"],
                        "learn_seconds": learn_s,
                        "view": v,
                        "model_mm": mm,
                    }
                )
            print(
                f"{cat} fold {k} {sel}: canonical {ci}, {np.round(by_index[ci], 2)} mm", flush=True
            )
    return rows


def model_floor_main(args) -> None:
    """`--model-floor`: medians of the model floor per category and canonical selection."""
    selections = [s.strip() for s in args.model_floor.split(",") if s.strip()]
    load_start, t_start = os.getloadavg(), time.time()
    result: dict = {"categories": {}, "per_fit": []}
    for cat in [c.strip() for c in args.categories.split(",") if c.strip()]:
        files = sorted((args.meshes / cat).glob("*.obj"))
        meshes = [realistic(load_training_mesh(f, up="y"), cat) for f in files]
        rows = model_floor(
            meshes,
            files,
            cat,
            selections,
            args.folds,
            args.clouds,
            args.seed,
            args.device,
            args.include_canonical == "on",
        )
        result["per_fit"] += rows
        result["categories"][cat] = {
            sel: {"n": len(r), **_stats([x["model_mm"] for x in r])}
            for sel in selections
            if (r := [x for x in rows if x["selection"] == sel])
        }
    medians = {
        sel: float(np.median([c[sel]["median"] for c in result["categories"].values()]))
        for sel in selections
    }
    result["median_over_categories"] = medians
    result["conditions"] = {
        "machine": platform.platform(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "loadavg_start": load_start,
        "loadavg_end": os.getloadavg(),
        "wall_seconds": time.time() - t_start,
        "args": {k: str(v) for k, v in vars(args).items()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print("| category | " + " | ".join(f"{s} median / p90 mm" for s in selections) + " |")
    print("| --- " * (len(selections) + 1) + "|")
    for cat, c in result["categories"].items():
        cells = " | ".join(
            f"{c[s]['median']:.2f} / {c[s]['p90']:.2f}" for s in selections if s in c
        )
        print(f"| {cat} | {cells} |")
    print("median over categories: " + ", ".join(f"{s} {m:.2f}" for s, m in medians.items()))


def breakdown(model, fit, dense, cloud, up, seed: int, device: str = "cpu") -> dict:
    """Where a fit's millimetres go, as two-sided Chamfer (mm) against `dense`, the true
    surface in the world frame: `model_mm` fits the complete true surface (COMPLETE_POINTS
    of `dense`, no camera, the same up prior), the best the model's latent space and pose
    reach; `search_mm` is what the partial view adds on top (this fit minus model);
    output: the fit as its canonical points (`chamfer_mm`), its mesh vertices alone and
    an even SURFACE_POINTS sample of its mesh; `observed_mm` the observed points alone."""
    whole = complete_fit(model, dense, up, seed, device)
    out = {
        "model_mm": chamfer(whole.points, dense) * 1000.0,
        "model_surface_mm": chamfer(completed_surface(whole, SURFACE_POINTS, seed), dense) * 1000.0,
        "points_mm": chamfer(fit.points, dense) * 1000.0,
        "vertices_mm": chamfer(fit.points[: fit.n_vertices], dense) * 1000.0,
        "surface_mm": chamfer(completed_surface(fit, SURFACE_POINTS, seed), dense) * 1000.0,
        "observed_mm": chamfer(cloud, dense) * 1000.0,
    }
    out["search_mm"] = out["points_mm"] - out["model_mm"]
    return out


BREAKDOWN_KEYS = (
    "model_mm",
    "search_mm",
    "points_mm",
    "surface_mm",
    "vertices_mm",
    "model_surface_mm",
    "observed_mm",
)


def fit_record(fit, posed, T, cat, dense, held, true_surface, pts) -> dict:
    cd, rot = errors(fit, posed, T, cat, dense)
    r = {
        "chamfer_mm": cd,
        "surface_chamfer_mm": chamfer(completed_surface(fit, SURFACE_POINTS, 0), dense) * 1000.0,
        "rot_err_deg": rot,
        "up_err_deg": math.degrees(axis_angle_error(fit.T_world_object[:3, :3], T[:3, :3])),
        "seconds": fit.seconds,
        "confidence": fit.confidence,
    }
    if cat == "mug":
        r["handle_err_deg"], r["handle_seen_points"] = handle_error(fit, held, T, pts, true_surface)
    return r


def _stats(values) -> dict:
    v = np.asarray(values, dtype=np.float64)
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}


def summarise(rows):
    if not rows:
        return None
    out = {"n": len(rows)}
    keys = ("chamfer_mm", "surface_chamfer_mm", "up_err_deg", "rot_err_deg", "seconds")
    for key in (*keys, "seconds_1thread", *(f"breakdown_{k}" for k in BREAKDOWN_KEYS)):
        vals = [r[key] for r in rows if key in r]
        if vals:
            st = _stats(vals)
            out[f"{key}_median"], out[f"{key}_p90"] = st["median"], st["p90"]
    seen = [r["handle_err_deg"] for r in rows if r.get("handle_seen_points", 0) >= HANDLE_SEEN_MIN]
    if seen:
        st = _stats(seen)
        out.update(
            handle_seen=len(seen),
            handle_err_deg_median=st["median"],
            handle_err_deg_p90=st["p90"],
            handle_within_15deg=int(sum(e <= 15.0 for e in seen)),
        )
    return out


def warm_up(device: str) -> None:
    """One untimed fit per preset (shipped mug model, procedural mug cloud): the first
    fit of a process also pays for imports and torch's first kernels (a second or more),
    which would land on whichever cloud comes first."""
    from warp.model import load_model
    from warp.procedural import make_mesh

    rng = np.random.default_rng(0)
    _, _, cam, pts = make_view(make_mesh("mug", seed=0), "upright", rng)
    model = load_model("mug")
    fit_shape(model, pts, FitConfig(up=(0.0, 0.0, 1.0), camera=cam, device=device))
    fit_shape(model, pts, FitConfig(preset="paper", upright=True, device=device))


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--meshes", type=Path, default=REPO.parent / "shared" / "data" / "meshes")
    ap.add_argument("--categories", default="mug,bowl,bottle")
    ap.add_argument("--folds", type=int, default=5, help="held-out meshes per category")
    ap.add_argument(
        "--clouds",
        type=int,
        default=2,
        help="views per held-out mesh and pose mode (default preset)",
    )
    ap.add_argument(
        "--paper-clouds",
        type=int,
        default=1,
        help="upright views per held-out mesh for the paper preset",
    )
    ap.add_argument(
        "--paper-arbitrary",
        action="store_true",
        help="also run the paper preset on arbitrary poses (180 starts; very slow)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="a smaller run: 2 folds, 1 view per pose mode (overrides --folds, --clouds)",
    )
    ap.add_argument(
        "--curve",
        default="",
        help="comma-separated `effort` values: refit each default cloud at each and "
        "report Chamfer against seconds (e.g. 0.5,0.75,1.5)",
    )
    ap.add_argument(
        "--one-thread",
        action="store_true",
        help="also time each default fit on one torch thread (seconds_1thread)",
    )
    ap.add_argument(
        "--breakdown",
        action="store_true",
        help="also split each default fit's Chamfer into model, search and output "
        "(fits the complete true surface too; see `breakdown`)",
    )
    ap.add_argument(
        "--model-floor",
        default="",
        help="comma-separated canonical selections (chamfer, exhaustive): measure only "
        "the model floor of each, --folds held-out meshes, --clouds upright poses each",
    )
    ap.add_argument(
        "--two-sided",
        type=float,
        default=FitConfig.two_sided_weight,
        help="FitConfig.two_sided_weight for the default preset's fits",
    )
    ap.add_argument(
        "--area-weighting",
        choices=("auto", "on", "off"),
        default="auto",
        help="FitConfig.area_weighting for the default preset's fits (auto: round models)",
    )
    ap.add_argument(
        "--include-canonical",
        choices=("on", "off"),
        default="on" if LearnConfig.include_canonical else "off",
        help="LearnConfig.include_canonical for the leave-one-out models",
    )
    ap.add_argument("--learn-meshes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch CPU threads for both presets (default: as `iw` runs, OMP_NUM_THREADS or 1)",
    )
    ap.add_argument("--device", default="cpu", help="torch device for the fits (cpu, cuda)")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "warp.json")
    args = ap.parse_args()
    if args.quick:
        args.folds, args.clouds = 2, 1
    if args.threads:
        torch.set_num_threads(args.threads)
    else:
        from pipeline.run import configure_threads

        configure_threads()
    if args.model_floor:
        if not args.meshes.is_dir():
            raise SystemExit(f"meshes folder not found: {args.meshes} (pass --meshes)")
        model_floor_main(args)
        return
    threads = torch.get_num_threads()
    efforts = [float(e) for e in args.curve.split(",") if e.strip()]
    if not args.meshes.is_dir():
        raise SystemExit(f"meshes folder not found: {args.meshes} (pass --meshes)")
    warm_up(args.device)
    load_start = os.getloadavg()
    t_start = time.time()
    rng = np.random.default_rng(args.seed)
    result = {"categories": {}, "per_fit": []}
    for cat in [c.strip() for c in args.categories.split(",") if c.strip()]:
        files = sorted((args.meshes / cat).glob("*.obj"))
        meshes = [realistic(load_training_mesh(f, up="y"), cat) for f in files]
        rows = {
            "default_upright": [],
            "default_arbitrary": [],
            "paper_upright": [],
            "paper_arbitrary": [],
            "default_on_paper_clouds": [],
        }
        curve = {e: {"upright": [], "arbitrary": []} for e in efforts}
        learn_s = []
        for k in range(min(args.folds, len(meshes))):
            train = [m for i, m in enumerate(meshes) if i != k]
            t0 = time.perf_counter()
            model = learn_category(
                train,
                category=cat,
                seed=args.seed,
                progress=False,
                config=LearnConfig(include_canonical=args.include_canonical == "on"),
            )
            learn_s.append(time.perf_counter() - t0)
            # solids of revolution fitted as the shipped models are: one x/y scale, and
            # the cheaper yaw search (warp.build_models.ROUND)
            model = dataclasses.replace(model, metadata={**model.metadata, "round": cat in ROUND})
            held = meshes[k]
            true_surface = sample_surface(held, 20000, 11)
            for mode in ("upright", "arbitrary"):
                n_paper = args.paper_clouds if mode == "upright" or args.paper_arbitrary else 0
                for j in range(max(args.clouds, n_paper)):
                    posed, T, cam, pts = make_view(held, mode, rng)
                    dense = sample_surface(posed, 20000, 7)
                    up = (0.0, 0.0, 1.0) if mode == "upright" else None
                    record = {
                        "category": cat,
                        "held_out": files[k].name,
                        "mode": mode,
                        "n_points": len(pts),
                    }
                    cfg = FitConfig(
                        up=up,
                        camera=cam,
                        seed=args.seed,
                        device=args.device,
                        two_sided_weight=args.two_sided,
                        area_weighting={"auto": None, "on": True, "off": False}[
                            args.area_weighting
                        ],
                    )
                    fit = fit_shape(model, pts, cfg)
                    r = {
                        **record,
                        "preset": "default",
                        **fit_record(fit, posed, T, cat, dense, held, true_surface, pts),
                    }
                    if args.breakdown:
                        b = breakdown(model, fit, dense, pts, up, args.seed, args.device)
                        r.update({f"breakdown_{k}": v for k, v in b.items()})
                    if args.one_thread:
                        torch.set_num_threads(1)
                        r["seconds_1thread"] = fit_shape(model, pts, cfg).seconds
                        torch.set_num_threads(threads)
                    if j < args.clouds:
                        rows[f"default_{mode}"].append(r)
                        for e in efforts:
                            fe = fit_shape(model, pts, dataclasses.replace(cfg, effort=e))
                            re = fit_record(fe, posed, T, cat, dense, held, true_surface, pts)
                            curve[e][mode].append(re)
                            result["per_fit"].append(
                                {**record, "preset": f"default, effort {e}", **re}
                            )
                    result["per_fit"].append(r)
                    if j < n_paper:
                        rows["default_on_paper_clouds"].append(r)
                        fitp = fit_shape(
                            model,
                            pts,
                            FitConfig(
                                preset="paper",
                                upright=mode == "upright",
                                seed=args.seed,
                                device=args.device,
                            ),
                        )
                        rp = {
                            **record,
                            "preset": "paper",
                            **fit_record(fitp, posed, T, cat, dense, held, true_surface, pts),
                        }
                        rows[f"paper_{mode}"].append(rp)
                        result["per_fit"].append(rp)
                    print(
                        f"{cat} fold {k} {mode} view {j}: default {r['chamfer_mm']:.2f} mm "
                        f"{r['rot_err_deg']:.1f} deg {r['seconds']:.2f} s",
                        flush=True,
                    )
        c = {
            "rotation_error": "up-axis" if cat in SYMMETRIC else "full rotation",
            "n_meshes": len(meshes),
            "learn_seconds_median_4_meshes": float(np.median(learn_s)),
            **{k: summarise(v) for k, v in rows.items()},
        }
        if efforts:
            c["effort_curve"] = {
                f"{e:g}": {m: summarise(v) for m, v in curve[e].items()} for e in efforts
            }
        d, p = c["default_on_paper_clouds"], c["paper_upright"]
        if d and p:
            c["speedup_paper_over_default"] = p["seconds_median"] / d["seconds_median"]
            # per cloud, default and paper fitted back to back: robust to a changing load
            upright = [r for r in rows["default_on_paper_clouds"] if r["mode"] == "upright"]
            ratios = [
                b["seconds"] / a["seconds"]
                for a, b in zip(upright, rows["paper_upright"], strict=True)
            ]
            c["speedup_paper_over_default_per_cloud_median"] = float(np.median(ratios))
        result["categories"][cat] = c
    # Seconds to learn a category from 10 procedural meshes.
    from warp.procedural import make_mesh

    proc = [make_mesh("mug", seed=i) for i in range(args.learn_meshes)]
    t0 = time.perf_counter()
    learn_category(proc, category="mug", seed=args.seed, progress=False)
    result["learn_seconds_10_procedural_mugs"] = time.perf_counter() - t0
    result["conditions"] = {
        "machine": platform.platform(),
        "cpu_count": os.cpu_count(),
        "torch_threads": threads,
        "loadavg_start": load_start,
        "loadavg_end": os.getloadavg(),
        "note": "timings are noisy when other jobs share the CPUs; see loadavg",
        "wall_seconds": time.time() - t_start,
        "args": {k: str(v) for k, v in vars(args).items()},
        "paper_clouds": "upright 12-yaw mode only"
        if not args.paper_arbitrary
        else "upright and arbitrary (180 SE(3) starts)",
        "default_inputs": "up vector (upright mode) and camera centre (both modes)",
        "paper_inputs": "upright flag (12 yaws) or nothing (180 random SE(3) starts); no camera",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(table(result))


def _cells(s: dict) -> str:
    handle = (
        f"{s['handle_err_deg_median']:.1f} / {s['handle_err_deg_p90']:.1f} "
        f"({s['handle_within_15deg']}/{s['handle_seen']})"
        if "handle_seen" in s
        else "-"
    )
    one = f"{s['seconds_1thread_median']:.2f}" if "seconds_1thread_median" in s else "-"
    return (
        f"{s['n']} | {s['chamfer_mm_median']:.2f} / {s['chamfer_mm_p90']:.2f} | "
        f"{s['surface_chamfer_mm_median']:.2f} / {s['surface_chamfer_mm_p90']:.2f} | "
        f"{s['up_err_deg_median']:.1f} / {s['up_err_deg_p90']:.1f} | "
        f"{s['rot_err_deg_median']:.1f} / {s['rot_err_deg_p90']:.1f} | {handle} | "
        f"{s['seconds_median']:.2f} / {s['seconds_p90']:.2f} | {one}"
    )


def table(result) -> str:
    lines = [
        "| category | preset / poses | clouds | Chamfer mm (median / p90) "
        "| surface Chamfer mm | up-axis deg | rotation deg "
        "| handle yaw deg (within 15 / seen) | s / fit (median / p90) | s / fit, 1 thread |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for cat, c in result["categories"].items():
        for key, label in (
            ("default_upright", "default, upright"),
            ("default_arbitrary", "default, arbitrary"),
            ("default_on_paper_clouds", "default, paper's clouds"),
            ("paper_upright", "paper, upright (12 yaws)"),
            ("paper_arbitrary", "paper, arbitrary (180 starts)"),
        ):
            s = c.get(key)
            if s:
                lines.append(f"| {cat} | {label} | {_cells(s)} |")
        for e, modes in c.get("effort_curve", {}).items():
            for mode, s in modes.items():
                if s:
                    lines.append(f"| {cat} | default, {mode}, effort {e} | {_cells(s)} |")
    for cat, c in result["categories"].items():
        if "speedup_paper_over_default" in c:
            lines.append(
                f"\n{cat}: paper / default seconds on the same clouds "
                f"{c['speedup_paper_over_default']:.1f}x (medians), "
                f"{c['speedup_paper_over_default_per_cloud_median']:.1f}x (per cloud)"
            )
    lines += breakdown_table(result)
    lines.append(
        f"\nLearning a category from 10 procedural mugs: {result['learn_seconds_10_procedural_mugs']:.1f} s"
    )
    return "\n".join(lines)


def breakdown_table(result) -> list[str]:
    """Markdown rows of the model / search / output split (medians), if it was run."""
    rows = []
    for cat, c in result["categories"].items():
        for key in ("default_upright", "default_arbitrary"):
            s = c.get(key) or {}
            if "breakdown_model_mm_median" in s:
                cells = " | ".join(f"{s[f'breakdown_{k}_median']:.2f}" for k in BREAKDOWN_KEYS)
                rows.append(f"| {cat} | {key.split('_')[1]} | {s['n']} | {cells} |")
    if not rows:
        return []
    head = (
        "\n| category | poses | clouds | model (complete surface) | search (partial view) "
        "| fit: canonical points | fit: even surface | fit: vertices "
        "| model: even surface | observed points alone |"
    )
    return [head, "| --- " * 10 + "|", *rows]


if __name__ == "__main__":
    main()
