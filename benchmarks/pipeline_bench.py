"""Pipeline speed: seconds per stage and per frame, peak memory.

Two inputs: a 640x480 synthetic tabletop with 5 procedural objects (the project's own
renderer, seeded), and real RealSense frames (`--real DIR`, default
`../shared/data/real_rgbd/tabletop` when present). Targets: <= 3 s per frame with 5
objects on 2 CPU cores, <= 2 GB peak. Results go to `benchmarks/results/pipeline.json`.

    python -m benchmarks.pipeline_bench [--frames 3] [--real DIR] [--no-grasps] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_REAL = REPO.parent / "shared" / "data" / "real_rgbd" / "tabletop"
SYNTH_LABELS = ("mug", "bowl", "bottle", "box", "mug")


class Keep:
    """A sink that keeps results in memory (for the per-frame summary)."""

    def __init__(self) -> None:
        self.results = []

    def log_frame(self, result) -> None:
        self.results.append(result)


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(frames, config, name: str, warm_up: bool = False) -> dict:
    """Process `frames` once and time every stage (optionally after one warm-up frame,
    which pays for imports and first-use set-up)."""
    from pipeline.run import process_recording

    if warm_up:
        process_recording(frames[:1], config, [], quiet=True)
    keep = Keep()
    t0 = time.perf_counter()
    summary = process_recording(frames, config, [keep], quiet=True)
    wall = time.perf_counter() - t0
    n = max(summary.frames, 1)
    per_frame = [
        {
            "frame": r.frame.index,
            "table": r.table is not None,
            "objects": [
                {
                    "id": o.id,
                    "label": o.label,
                    "status": o.status,
                    "confidence": None if o.fit is None else round(float(o.fit.confidence), 3),
                    "reason": o.reason,
                }
                for o in r.objects
            ],
            "seconds": round(sum(r.timings.values()), 3),
        }
        for r in keep.results
    ]
    return {
        "input": name,
        "frames": summary.frames,
        "objects": summary.objects,
        "labels": summary.labels,
        "ok": summary.ok,
        "rejected": summary.rejected,
        "failed": summary.failed,
        "seconds_per_frame": round(wall / n, 3),
        "seconds_per_stage_per_frame": {
            k: round(v / n, 3) for k, v in summary.stage_seconds.items()
        },
        "per_frame": per_frame,
    }


def synthetic_frames(n_frames: int, seed: int):
    from recordings.synthetic import place_on_table, render_tabletop
    from warp.procedural import make_mesh

    meshes = [(lab, make_mesh(lab, seed=seed + k)) for k, lab in enumerate(SYNTH_LABELS)]
    objects = place_on_table(meshes, seed=seed, area=(0.3, 0.22))
    return render_tabletop(objects, n_frames=n_frames, width=640, height=480, seed=seed)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3, help="synthetic frames (moving camera)")
    ap.add_argument("--real", type=Path, default=DEFAULT_REAL, help="real RGB-D folder")
    ap.add_argument("--no-grasps", action="store_true", help="time without the grasp stages")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=REPO / "benchmarks" / "results" / "pipeline.json")
    args = ap.parse_args(argv)

    import torch

    from pipeline.config import GraspSettings, RunConfig
    from recordings import open_recording

    load_start = list(os.getloadavg())
    config = RunConfig(seed=args.seed, grasps=GraspSettings(enabled=not args.no_grasps))
    runs = [
        run(synthetic_frames(args.frames, args.seed), config, "synthetic 640x480, 5 objects", True)
    ]
    if args.real.is_dir():
        with open_recording(args.real) as rec:
            real = list(rec)
        runs.append(run(real, config, f"real RealSense frames ({args.real.name})"))
    else:
        print(f"real frames not found at {args.real}; skipped", file=sys.stderr)
    out = {
        "format_version": 1,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
            "load_average_start": load_start,
            "load_average_end": list(os.getloadavg()),
            "torch_threads": torch.get_num_threads(),
        },
        "targets": {"seconds_per_frame_5_objects": 3.0, "peak_memory_mb": 2048},
        "grasps": not args.no_grasps,
        "runs": runs,
        "peak_memory_mb": round(peak_rss_mb(), 1),
    }
    for r in runs:
        stages = ", ".join(f"{k} {v:.2f}" for k, v in r["seconds_per_stage_per_frame"].items())
        print(f"{r['input']}: {r['seconds_per_frame']:.2f} s/frame ({stages})")
        for f in r["per_frame"]:
            objs = ", ".join(
                f"{o['label']}:{o['status']}"
                + ("" if o["confidence"] is None else f"@{o['confidence']:.2f}")
                for o in f["objects"]
            )
            print(f"  frame {f['frame']}: {len(f['objects'])} objects [{objs}]")
    print(f"peak memory: {out['peak_memory_mb']:.0f} MiB")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
