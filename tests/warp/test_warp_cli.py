"""`iw warp learn | fit | info` end to end, and their one-line errors (exit 2)."""

import json

import numpy as np
import pytest

from pipeline.cli import main
from warp.cloud_io import save_cloud
from warp.procedural import make_mesh


@pytest.fixture(scope="module")
def model_file(tmp_path_factory, small_mug_model):
    path = tmp_path_factory.mktemp("models") / "mug.npz"
    small_mug_model.save(path)
    return path


@pytest.fixture()
def cloud_file(tmp_path, small_mug_model):
    pts = small_mug_model.warp_points()[::7] + np.float32([0.2, 0.0, 0.0])
    return save_cloud(tmp_path / "cloud.npy", pts)


@pytest.mark.slow
def test_learn_info_fit(tmp_path, capsys):
    files = []
    for s in range(3):
        p = tmp_path / f"mug{s}.stl"
        make_mesh("mug", seed=s).export(p)
        files.append(str(p))
    out = tmp_path / "m.npz"
    assert (
        main(
            [
                "warp",
                "learn",
                *files,
                "--category",
                "mug",
                "--out",
                str(out),
                "--components",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    assert out.is_file()
    assert main(["warp", "info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "category     mug" in text and "mug1.stl" in text


@pytest.mark.slow
def test_fit_json_and_outputs(model_file, cloud_file, tmp_path, capsys, monkeypatch):
    import torch

    # one torch thread, as `iw process` runs (the default of one per core spins on
    # shared cores); restored afterwards for the other tests
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    mesh_out, pts_out = tmp_path / "fit.obj", tmp_path / "fit.ply"
    rc = main(
        [
            "warp",
            "fit",
            str(model_file),
            str(cloud_file),
            "--upright",
            "--json",
            "--mesh-out",
            str(mesh_out),
            "--points-out",
            str(pts_out),
            "--seed",
            "1",
        ]
    )
    threads = torch.get_num_threads()
    torch.set_num_threads(before)
    assert rc == 0 and threads == 1
    obj = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(obj) == {"category", "cost", "confidence", "latent", "scale", "pose", "seconds"}
    assert obj["category"] == "mug" and len(obj["scale"]) == 3
    pose = np.array(obj["pose"])
    assert pose.shape == (4, 4) and np.allclose(pose[3], [0, 0, 0, 1])
    assert abs(pose[0, 3] - 0.2) < 0.02  # it found the shifted cloud
    assert 0 <= obj["confidence"] <= 1
    assert mesh_out.stat().st_size > 0 and pts_out.stat().st_size > 0


def _err(capsys):
    err = capsys.readouterr().err.strip()
    assert err.startswith("iw: error:") and "\n" not in err
    return err


def test_errors_are_one_line_exit_2(model_file, tmp_path, capsys):
    assert main(["warp", "fit", str(model_file), str(tmp_path / "missing.ply")]) == 2
    assert "missing.ply" in _err(capsys)
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    assert main(["warp", "fit", str(model_file), str(tmp_path / "empty.npy")]) == 2
    assert "empty" in _err(capsys)
    bad = np.zeros((30, 3))
    bad[3] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    assert main(["warp", "fit", str(model_file), str(tmp_path / "nan.npy")]) == 2
    assert "NaN" in _err(capsys)
    np.save(tmp_path / "flat.npy", np.zeros((30, 2)))
    assert main(["warp", "fit", str(model_file), str(tmp_path / "flat.npy")]) == 2
    assert "(N,3)" in _err(capsys)
    assert main(["warp", "fit", "no_such_category", str(tmp_path / "flat.npy")]) == 2
    assert "unknown category" in _err(capsys)
    assert main(["warp", "info", str(tmp_path / "absent.npz")]) == 2
    assert "absent.npz" in _err(capsys)
    assert (
        main(
            [
                "warp",
                "learn",
                str(tmp_path / "nomesh.obj"),
                "--category",
                "mug",
                "--out",
                str(tmp_path / "o.npz"),
            ]
        )
        == 2
    )
    assert "nomesh.obj" in _err(capsys)
    assert (
        main(["warp", "fit", str(model_file), str(tmp_path / "nan.npy"), "--preset", "fast"]) == 2
    )
    assert "preset" in _err(capsys)
