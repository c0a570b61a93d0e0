"""`iw record synthetic` and `iw info` through the real CLI entry point."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main
from recordings import open_recording


def test_record_synthetic_then_info(tmp_path, capsys):
    out = tmp_path / "scene.mcap"
    rc = main(
        [
            "record",
            "synthetic",
            "--out",
            str(out),
            "--objects",
            "mug,bowl",
            "--frames",
            "2",
            "--seed",
            "4",
            "--width",
            "160",
            "--height",
            "120",
            "--quiet",
        ]
    )
    assert rc == 0 and out.is_file()
    frames = list(open_recording(out))
    assert len(frames) == 2
    gt = frames[0].ground_truth
    assert gt.labels == ("mug", "bowl")
    assert {int(v) for v in np.unique(gt.instance_mask)} == {0, 1, 2}
    assert frames[0].color.shape == (120, 160, 3)
    assert not np.allclose(frames[0].T_world_camera, frames[1].T_world_camera)
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ros2-mcap" in text and "frames:    2" in text
    assert "/camera/camera/aligned_depth_to_color/image_raw" in text
    assert "ground truth: yes" in text
    assert main(["info", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["frame_count"] == 2 and doc["has_ground_truth"]


def test_record_synthetic_same_seed_same_file_content(tmp_path):
    args = ["record", "synthetic", "--objects", "cup", "--width", "96", "--height", "72", "-q"]
    assert main([*args, "--out", str(tmp_path / "a.mcap")]) == 0
    assert main([*args, "--out", str(tmp_path / "b.mcap")]) == 0
    a, b = (list(open_recording(tmp_path / n)) for n in ("a.mcap", "b.mcap"))
    np.testing.assert_array_equal(a[0].depth, b[0].depth)
    np.testing.assert_array_equal(a[0].color, b[0].color)


def test_record_synthetic_foxglove_no_noise(tmp_path):
    out = tmp_path / "fox.mcap"
    assert (
        main(
            [
                "record",
                "synthetic",
                "--out",
                str(out),
                "--objects",
                "box",
                "--format",
                "foxglove",
                "--no-noise",
                "--width",
                "96",
                "--height",
                "72",
                "-q",
            ]
        )
        == 0
    )
    with open_recording(out) as rec:
        assert rec.format == "foxglove-mcap"
        (f,) = list(rec)
    assert f.ground_truth.labels == ("box",)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--objects", "spoon"], "spoon"),
        (["--objects", ","], "at least one category"),
        (["--format", "rosbag9"], "--format"),
    ],
)
def test_record_synthetic_bad_input(tmp_path, capsys, args, needle):
    rc = main(["record", "synthetic", "--out", str(tmp_path / "x.mcap"), "-q", *args])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err
    assert not (tmp_path / "x.mcap").exists()


def test_record_synthetic_unwritable_output(tmp_path, capsys):
    (tmp_path / "dir.mcap").mkdir()
    assert main(["record", "synthetic", "--out", str(tmp_path / "dir.mcap"), "-q"]) == 2
    assert "dir.mcap" in capsys.readouterr().err
