"""`iw warp learn | fit | info`: learn category models, fit them to clouds, inspect them."""

from __future__ import annotations

import json
from pathlib import Path

import typer

warp_app = typer.Typer(
    name="warp",
    help=(
        "Category models: learn one from meshes, fit one to a point cloud, show one.\n\n"
        "  iw warp learn a.obj b.obj c.obj --category mug --out mug.npz\n\n"
        "  iw warp fit mug cloud.ply --upright --json\n\n"
        "  iw warp info mug"
    ),
    no_args_is_help=True,
)

MESH_OUT_SUFFIXES = (".obj", ".ply", ".glb")
POINTS_OUT_SUFFIXES = (".ply", ".npy")


@warp_app.command("learn")
def learn(
    meshes: list[Path] = typer.Argument(..., help="Training meshes (any format trimesh reads)."),
    category: str = typer.Option(
        ..., "--category", "-c", help="Category name stored in the model."
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Model file to write (.npz)."),
    up: str = typer.Option("z", "--up", help="Up axis of the input meshes: x, y or z."),
    scale: float = typer.Option(1.0, "--scale", help="Multiply coordinates by this to get metres."),
    canonical: str = typer.Option(
        "auto", "--canonical", help="auto, exhaustive, chamfer, or the index of the canonical mesh."
    ),
    components: int = typer.Option(8, "--components", min=1, help="PCA components (latent size)."),
    seed: int = typer.Option(
        0, "--seed", min=0, max=2**32 - 1, help="Seed for surface sampling and CPD."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar or summary."),
) -> None:
    """Learn a category model: canonical mesh + PCA of CPD warps to the other meshes.

    Meshes are rotated so `--up` becomes +Z, scaled by `--scale`, centred in x, y and
    put on z = 0. ShapeNet-style triangle soups are fine.

    Examples:

      iw warp learn mugs/*.obj --category mug --out mug.npz --up y --scale 0.15

      iw warp learn m0.stl m1.stl m2.stl -c mug -o mug.npz --canonical exhaustive
    """
    from warp.errors import WarpError
    from warp.learn import learn_category, load_training_mesh

    if out.suffix != ".npz":
        raise WarpError(f"{out}: model files end in .npz")
    if canonical not in ("auto", "exhaustive", "chamfer") and not canonical.lstrip("-").isdigit():
        raise WarpError(
            f"--canonical must be auto, exhaustive, chamfer or an index, not {canonical!r}"
        )
    _check_out_dir(out)
    loaded = [load_training_mesh(p, up=up, scale=scale) for p in meshes]
    model = learn_category(
        loaded,
        category=category,
        canonical=canonical,
        n_components=components,
        seed=seed,
        names=[str(p) for p in meshes],
        progress=not quiet,
    )
    path = model.save(out)
    if not quiet:
        ci = model.metadata["canonical_index"]
        typer.echo(
            f"wrote {path}: category {model.category}, {model.n_points} points "
            f"({model.n_vertices} mesh vertices), {model.n_components} components, "
            f"canonical {meshes[ci]}"
        )


@warp_app.command("fit")
def fit(
    model: str = typer.Argument(..., help="Model file (.npz) or shipped category name (mug)."),
    cloud: Path = typer.Argument(..., help="Observed cloud: .ply, .pcd, .npy (N x 3) or .xyz."),
    preset: str = typer.Option("default", "--preset", help="default (fast) or paper (reference)."),
    upright: bool = typer.Option(False, "--upright", help="Object stands on a surface, +Z up."),
    up: tuple[float, float, float] = typer.Option(
        None, "--up", help="World up vector X Y Z (implies --upright)."
    ),
    camera: tuple[float, float, float] = typer.Option(
        None, "--camera", help="Camera centre X Y Z in the cloud frame (visibility-aware cost)."
    ),
    mesh_out: Path = typer.Option(
        None, "--mesh-out", help="Write the fitted mesh (.obj .ply .glb)."
    ),
    points_out: Path = typer.Option(
        None, "--points-out", help="Write the completed cloud (.ply .npy)."
    ),
    seed: int = typer.Option(
        0, "--seed", min=0, max=2**32 - 1, help="Seed (same input + seed = same fit)."
    ),
    device: str = typer.Option("cpu", "--device", help="torch device: cpu or cuda."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Fit a category model's shape, scale and pose to an observed point cloud.

    `pose` (T_world_object) maps the canonical frame to the cloud's frame; `scale` is
    applied in the canonical frame before it.

    Examples:

      iw warp fit mug cloud.ply --upright --json

      iw warp fit mug.npz view.npy --up 0 0 1 --camera 0.5 0 0.4 --mesh-out mug.obj

      iw warp fit mug cloud.xyz --preset paper --points-out completed.ply
    """
    from pipeline.run import configure_threads
    from warp.cloud_io import load_cloud, save_cloud
    from warp.errors import WarpError
    from warp.fit import PRESETS, FitConfig, fit_shape
    from warp.model import load_model

    if preset not in PRESETS:
        raise WarpError(f"--preset must be {' or '.join(PRESETS)}, not {preset!r}")
    for path, ok in ((mesh_out, MESH_OUT_SUFFIXES), (points_out, POINTS_OUT_SUFFIXES)):
        if path is not None:
            if path.suffix.lower() not in ok:
                raise WarpError(f"{path}: output must end in {', '.join(ok)}")
            _check_out_dir(path)
    check_device(device)
    m = load_model(model)
    pts = load_cloud(cloud)
    if len(pts) < 10:
        raise WarpError(f"{cloud}: only {len(pts)} points (need >= 10)")
    cfg = FitConfig(preset=preset, upright=upright, up=up, camera=camera, device=device, seed=seed)
    configure_threads()  # as `iw process` does: one thread unless OMP_NUM_THREADS says
    result = fit_shape(m, pts, cfg)
    if points_out is not None:
        save_cloud(points_out, result.points)
    if mesh_out is not None:
        result.mesh().export(str(mesh_out))
    if as_json:
        typer.echo(
            json.dumps(
                {
                    "category": result.category,
                    "cost": result.cost,
                    "confidence": result.confidence,
                    "latent": [float(x) for x in result.latent],
                    "scale": [float(x) for x in result.scale],
                    "pose": [[float(x) for x in row] for row in result.T_world_object],
                    "seconds": result.seconds,
                }
            )
        )
        return
    t = result.T_world_object[:3, 3]
    typer.echo(
        f"{result.category}: confidence {result.confidence:.2f}, cost {result.cost:.3g}, "
        f"residual {result.residual * 1000:.1f} mm, inliers {result.inlier_fraction:.0%}, "
        f"{result.seconds:.2f} s"
    )
    typer.echo(
        f"  translation {t[0]:.4f} {t[1]:.4f} {t[2]:.4f} m, scale "
        + " ".join(f"{s:.3f}" for s in result.scale)
    )


@warp_app.command("info")
def info(
    model: str = typer.Argument(..., help="Model file (.npz) or shipped category name."),
) -> None:
    """Show a category model: category, sizes, latent dimension, training meshes.

    Example:

      iw warp info mug
    """
    import numpy as np

    from warp.model import load_model

    m = load_model(model)
    ext = m.canonical_points.max(0) - m.canonical_points.min(0)
    meta = m.metadata
    lines = [
        f"category     {m.category}",
        f"format       {meta.get('format')} v{meta.get('format_version')}",
        f"points       {m.n_points} ({m.n_vertices} mesh vertices, {len(m.faces)} faces)",
        f"extent       {ext[0]:.3f} x {ext[1]:.3f} x {ext[2]:.3f} m",
        f"components   {m.n_components} (std "
        + " ".join(f"{x:.3g}" for x in np.sqrt(m.pca_variances))
        + ")",
    ]
    train = meta.get("training")
    train = (
        [t if isinstance(t, dict) else {"name": str(t)} for t in train or []]
        if isinstance(train, list)
        else []
    )
    if train:
        ci = meta.get("canonical_index")
        lines.append(
            f"training     {len(train)} meshes, canonical #{ci} ({meta.get('canonical_selection')})"
        )
        lines += [f"  {'*' if i == ci else ' '} {t.get('name')}" for i, t in enumerate(train)]
    typer.echo("\n".join(lines))


def _check_out_dir(path: Path) -> None:
    from warp.errors import WarpError

    parent = path.expanduser().resolve().parent
    if parent.exists() and not parent.is_dir():
        raise WarpError(f"{path}: parent is not a directory")
    parent.mkdir(parents=True, exist_ok=True)
    if path.is_dir():
        raise WarpError(f"{path}: is a directory")


def register(app: typer.Typer) -> None:
    """Attach `iw warp ...` to the top-level app."""
    app.add_typer(warp_app, name="warp")


def check_device(device: str) -> str:
    """WarpError unless `device` is cpu, or cuda / cuda:N with a GPU torch can use."""
    from warp.errors import WarpError

    d = device.strip().lower()
    if d == "cpu":
        return d
    if d != "cuda" and not (d.startswith("cuda:") and d[5:].isdigit()):
        raise WarpError(f"--device {device!r}: want cpu, cuda or cuda:N")
    import torch

    if not torch.cuda.is_available():
        raise WarpError(f"--device {device}: this torch build has no CUDA or no GPU is visible")
    index = int(d[5:]) if ":" in d else 0
    if index >= torch.cuda.device_count():
        raise WarpError(f"--device {device}: only {torch.cuda.device_count()} GPU(s) visible")
    return d
