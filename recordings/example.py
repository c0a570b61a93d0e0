"""The bundled example recording (a small synthetic tabletop made by our own code) and
the procedural-scene helper behind `iw record synthetic`.

`example_recording()` returns the checked-in `recordings/data/example.mcap`; when it is
missing (a trimmed install) the same scene is generated deterministically into the
cache directory (`$IW_CACHE`, else `~/.cache/iw`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from recordings.frame import Frame

EXAMPLE_OBJECTS = ("mug", "bowl", "bottle", "box", "cup")
EXAMPLE_FRAMES = 3
EXAMPLE_SEED = 7
EXAMPLE_FILE = Path(__file__).with_name("data") / "example.mcap"


def procedural_scene(
    objects: Sequence[str],
    *,
    n_frames: int = 1,
    seed: int = 0,
    noise: bool = True,
    width: int = 640,
    height: int = 480,
    progress: bool = False,
) -> list[Frame]:
    """Frames of procedural category instances (`warp.procedural.make_mesh`, one seeded
    instance per name) placed without overlap on the table with random yaw."""
    # Procedural shapes are plain geometry from warp/ (no warping); imported lazily so
    # that reading recordings never needs warp/.
    from recordings.synthetic import place_on_table, render_tabletop
    from warp.procedural import make_mesh

    meshes = [(name, make_mesh(name, seed=seed * 1000 + k)) for k, name in enumerate(objects)]
    placed = place_on_table(meshes, seed=seed)
    return render_tabletop(
        placed,
        n_frames=n_frames,
        width=width,
        height=height,
        seed=seed,
        noise=noise,
        progress=progress,
    )


def build_example(path: str | Path) -> Path:
    """Write the example scene (fixed objects, frames and seed) to `path`."""
    from recordings.writers import write_ros2_mcap

    frames = procedural_scene(EXAMPLE_OBJECTS, n_frames=EXAMPLE_FRAMES, seed=EXAMPLE_SEED)
    return write_ros2_mcap(path, frames, compressed=True, color_format="jpeg")


def cache_dir() -> Path:
    return Path(os.environ.get("IW_CACHE") or Path.home() / ".cache" / "iw")


def example_recording() -> Path:
    """Path of the bundled example recording (ROS 2 MCAP with ground truth)."""
    if EXAMPLE_FILE.is_file():
        return EXAMPLE_FILE
    target = cache_dir() / "example.mcap"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(f".tmp{os.getpid()}.mcap")
        build_example(tmp)
        os.replace(tmp, target)
    return target


if __name__ == "__main__":  # python -m recordings.example: rebuild the checked-in file
    EXAMPLE_FILE.parent.mkdir(parents=True, exist_ok=True)
    print(build_example(EXAMPLE_FILE))
