"""Interaction warping: grasp and placement demos as interaction points, and their transfer.

    from warp.interaction import grasp_demos, rank_grasps
    grasps = rank_grasps(grasp_demos(), fit, panda())   # shipped demos (warp/demos/)

See `grasp.py` (GraspDemo) and `place.py` (PlaceDemo) for the method.
"""

from __future__ import annotations

from pathlib import Path

from warp.demo_io import read_demo
from warp.errors import WarpError
from warp.interaction.common import seen_fraction
from warp.interaction.grasp import (
    GraspDemo,
    GraspDemoConfig,
    GraspTransferConfig,
    GripperGeometry,
    close_fingers,
    gripper_geometry,
    rank_grasps,
)
from warp.interaction.place import (
    PlaceDemo,
    PlaceDemoConfig,
    best_place_demos,
    resolve_penetration,
    select_place_demo,
)

Demo = GraspDemo | PlaceDemo

__all__ = [
    "Demo",
    "GraspDemo",
    "GraspDemoConfig",
    "GraspTransferConfig",
    "GripperGeometry",
    "PlaceDemo",
    "PlaceDemoConfig",
    "best_place_demos",
    "close_fingers",
    "grasp_demos",
    "gripper_geometry",
    "load_demo",
    "load_demos",
    "place_demos",
    "rank_grasps",
    "resolve_penetration",
    "seen_fraction",
    "select_place_demo",
    "shipped_demos_dir",
]


def shipped_demos_dir() -> Path:
    """The folder of demos shipped with the package (made by `python -m warp.build_demos`)."""
    return Path(__file__).resolve().parent.parent / "demos"


def load_demo(path: str | Path) -> GraspDemo | PlaceDemo:
    """Read one demo file of either kind (validated on load)."""
    f = read_demo(path)
    return GraspDemo.from_file(f) if f.kind == "grasp" else PlaceDemo.from_file(f)


def load_demos(directory: str | Path | None = None) -> list[GraspDemo | PlaceDemo]:
    """Every `*.npz` demo in `directory` (default: the shipped ones), sorted by file name.

    A bad file is an error (one line naming it), never silently skipped.
    """
    d = shipped_demos_dir() if directory is None else Path(directory)
    if not d.exists():
        raise FileNotFoundError(f"demo folder not found: {d}")
    if not d.is_dir():
        raise WarpError(f"{d}: not a folder of demos")
    return [load_demo(p) for p in sorted(d.glob("*.npz"))]


def grasp_demos(directory: str | Path | None = None) -> list[GraspDemo]:
    """The grasp demos in `directory` (default: shipped)."""
    return [x for x in load_demos(directory) if isinstance(x, GraspDemo)]


def place_demos(directory: str | Path | None = None) -> list[PlaceDemo]:
    """The placement demos in `directory` (default: shipped)."""
    return [x for x in load_demos(directory) if isinstance(x, PlaceDemo)]
