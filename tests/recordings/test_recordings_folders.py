"""Image-folder recordings: the real tabletop frames, TUM RGB-D and the generic layout."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from recordings import RecordingError, open_recording


def test_real_tabletop_folder(shared_data):
    folder = shared_data / "real_rgbd" / "tabletop"
    params = json.loads((folder / "camera_params.json").read_text())
    with open_recording(folder) as rec:
        assert rec.format == "folder:tabletop"
        assert rec.info().frame_count == 3
        frames = list(rec)
    assert len(frames) == 3
    for f in frames:
        assert f.color.shape == (480, 640, 3) and f.color.dtype == np.uint8
        assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
        valid = f.depth[f.depth > 0]
        assert valid.size > 0.5 * f.depth.size
        assert 0.2 < np.median(valid) < 3.0  # metres, not millimetres
        assert f.K[0, 0] == pytest.approx(params["fx"]) and f.K[1, 2] == pytest.approx(
            params["y_offset"]
        )
        assert f.T_world_camera is None
    raw = cv2.imread(str(folder / "000001-depth.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_allclose(frames[0].depth, raw / 1000.0, atol=1e-6)
    assert [f.index for f in open_recording(folder, every=2)] == [0, 2]


def _write_tum(folder, frames, with_gt=True):
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    rgb, dep, gt = ["# color images"], ["# depth"], ["# timestamp tx ty tz qx qy qz qw"]
    from scipy.spatial.transform import Rotation

    for i, f in enumerate(frames):
        t = 1305031102.175304 + i * 0.0333
        cv2.imwrite(str(folder / f"rgb/{t:.6f}.png"), f.color[..., ::-1])
        cv2.imwrite(
            str(folder / f"depth/{t + 0.004:.6f}.png"), np.round(f.depth * 5000).astype(np.uint16)
        )
        rgb.append(f"{t:.6f} rgb/{t:.6f}.png")
        dep.append(f"{t + 0.004:.6f} depth/{t + 0.004:.6f}.png")
        q = Rotation.from_matrix(f.T_world_camera[:3, :3]).as_quat()
        gt.append(" ".join(f"{v:.9f}" for v in [t, *f.T_world_camera[:3, 3], *q]))
    (folder / "rgb.txt").write_text("\n".join(rgb) + "\n")
    (folder / "depth.txt").write_text("\n".join(dep) + "\n")
    if with_gt:
        (folder / "groundtruth.txt").write_text("\n".join(gt) + "\n")


def test_tum_folder(tmp_path, frame_factory):
    frames = frame_factory(3, gt=False)
    folder = tmp_path / "rgbd_dataset_freiburg1_desk"
    _write_tum(folder, frames)
    with open_recording(folder) as rec:
        assert rec.format == "folder:tum"
        got = list(rec)
    assert len(got) == 3
    np.testing.assert_array_equal(got[0].color, frames[0].color)
    np.testing.assert_allclose(got[0].depth, frames[0].depth, atol=1e-4)
    assert got[0].K[0, 0] == pytest.approx(517.3)
    np.testing.assert_allclose(got[2].T_world_camera, frames[2].T_world_camera, atol=1e-6)


def test_tum_without_intrinsics_is_refused(tmp_path, frame_factory):
    folder = tmp_path / "my_tum_capture"
    _write_tum(folder, frame_factory(1, gt=False), with_gt=False)
    with pytest.raises(RecordingError, match="no intrinsics"):
        open_recording(folder)
    (folder / "intrinsics.json").write_text(json.dumps({"fx": 50, "fy": 51, "cx": 30, "cy": 20}))
    (f,) = list(open_recording(folder))
    assert f.K[1, 1] == 51 and f.T_world_camera is None


def _write_generic(folder, frames, scale=0.001):
    (folder / "color").mkdir(parents=True)
    (folder / "depth").mkdir()
    f0 = frames[0]
    (folder / "intrinsics.json").write_text(
        json.dumps(
            {
                "fx": f0.K[0, 0],
                "fy": f0.K[1, 1],
                "cx": f0.K[0, 2],
                "cy": f0.K[1, 2],
                "depth_scale": scale,
            }
        )
    )
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"color/{i:04d}.png"), f.color[..., ::-1])
        cv2.imwrite(str(folder / f"depth/{i:04d}.png"), np.round(f.depth / scale).astype(np.uint16))


def test_generic_folder_and_selection(tmp_path, frame_factory):
    frames = frame_factory(6, gt=False)
    _write_generic(tmp_path / "g", frames, scale=0.0005)
    got = list(open_recording(tmp_path / "g"))
    assert len(got) == 6
    np.testing.assert_allclose(got[3].depth, frames[3].depth, atol=1e-6)
    np.testing.assert_allclose(got[3].K, frames[3].K)
    sel = list(open_recording(tmp_path / "g", start=0.05, every=2, max_frames=2))
    assert [f.index for f in sel] == [2, 4]
    assert [f.index for f in open_recording(tmp_path / "g", end=0.04)] == [0, 1]


def test_folder_bad_inputs(tmp_path, frame_factory):
    frames = frame_factory(3, gt=False)
    _write_generic(tmp_path / "g", frames)
    (tmp_path / "g" / "depth" / "0002.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    got = []
    with pytest.raises(RecordingError, match="0002.png: corrupt") as e:
        for f in open_recording(tmp_path / "g"):
            got.append(f)
    assert len(got) == 2 and "\n" not in str(e.value)
    (tmp_path / "g" / "depth" / "0002.png").unlink()
    with pytest.raises(RecordingError, match="no depth"):
        list(open_recording(tmp_path / "g"))
    (tmp_path / "g" / "intrinsics.json").unlink()
    with pytest.raises(RecordingError, match="no intrinsics"):
        open_recording(tmp_path / "g")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="unknown recording folder"):
        open_recording(tmp_path / "empty")
