"""A third-party detector package, pip-installed into the running environment, is found by
name through the `iw.detectors` entry points and used by `iw process --detector NAME`."""

from __future__ import annotations

import importlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from detectors.base import Detector, DetectorConfig
from recordings.frame import Frame

PACKAGE = Path(__file__).parent / "iw_example_detector"
DIST = "iw-example-detector"
NAME = "example-bright"
SQUARES = ((20, 30), (90, 50))  # (x0, y0) of the two bright 30x30 patches


def _pip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pip", *args], capture_output=True, text=True, timeout=300
    )


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The example package installed (from a copy, so the tree stays clean), then removed."""
    src = tmp_path_factory.mktemp("plugin") / "iw_example_detector"
    shutil.copytree(PACKAGE, src)
    res = _pip("install", "--no-deps", "--no-build-isolation", "--quiet", str(src))
    assert res.returncode == 0, res.stderr
    importlib.invalidate_caches()
    try:
        yield
    finally:
        _pip("uninstall", "--yes", "--quiet", DIST)
        importlib.invalidate_caches()
        sys.modules.pop("iw_example_detector", None)


def _frame(index: int) -> Frame:
    """A grey wall 0.8 m away with two bright squares 5 cm in front of it."""
    h, w = 120, 160
    color = np.full((h, w, 3), 90, np.uint8)
    depth = np.full((h, w), 0.8, np.float32)
    for x0, y0 in SQUARES:
        color[y0 : y0 + 30, x0 + index : x0 + index + 30] = 230
        depth[y0 : y0 + 30, x0 + index : x0 + index + 30] = 0.75
    K = np.array([[150.0, 0, w / 2], [0, 150.0, h / 2], [0, 0, 1]])
    return Frame(t_ns=index * 100_000_000, color=color, depth=depth, K=K, index=index)


@pytest.mark.slow
def test_installed_plugin_is_found_and_used_by_iw_process(installed, tmp_path):
    from detectors.registry import available_detectors, load_detector

    assert NAME in available_detectors()
    det = load_detector(NAME, DetectorConfig(categories=("box", "mug")))
    assert isinstance(det, Detector) and det.name == NAME
    dets = det.detect(_frame(0))
    assert sorted(tuple(d.box_xyxy[:2].astype(int)) for d in dets) == sorted(SQUARES)
    assert all(d.label == "box" and d.mask.sum() == 900 for d in dets)

    from recordings import write_foxglove_mcap

    rec = tmp_path / "wall.mcap"
    write_foxglove_mcap(rec, [_frame(0), _frame(1)])
    out = tmp_path / "objects.jsonl"
    # a fresh process: the product discovers the plug-in by itself, unchanged
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "process",
            str(rec),
            "--detector",
            NAME,
            "--categories",
            "box",
            "--detector-option",
            "min_area=100",
            "--no-grasps",
            "--annotations",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert len(lines) == 2
    for k, line in enumerate(lines):
        boxes = sorted(tuple(int(v) for v in o["box_xyxy"][:2]) for o in line["objects"])
        assert boxes == sorted((x + k, y) for x, y in SQUARES)
        assert all(o["label"] == "box" for o in line["objects"])


def test_unknown_detector_lists_the_installed_ones():
    from detectors.base import DetectorError
    from detectors.registry import load_detector

    with pytest.raises(
        DetectorError, match="unknown detector 'no-such-detector'; installed: .*owlv2"
    ):
        load_detector("no-such-detector")
