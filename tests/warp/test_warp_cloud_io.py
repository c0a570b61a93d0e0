"""Cloud files: round trips and one-line errors."""

import numpy as np
import pytest

from warp.cloud_io import load_cloud, save_cloud
from warp.errors import WarpError


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".npy", ".xyz"])
def test_round_trip(tmp_path, suffix):
    pts = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    path = save_cloud(tmp_path / f"c{suffix}", pts)
    back = load_cloud(path)
    assert back.dtype == np.float32 and back.shape == (50, 3)
    assert np.allclose(back, pts, atol=1e-5)


def test_errors(tmp_path):
    with pytest.raises(WarpError, match="not found"):
        load_cloud(tmp_path / "missing.ply")
    np.save(tmp_path / "flat.npy", np.zeros((5, 2)))
    with pytest.raises(WarpError, match=r"\(N,3\)"):
        load_cloud(tmp_path / "flat.npy")
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    with pytest.raises(WarpError, match="empty"):
        load_cloud(tmp_path / "empty.npy")
    bad = np.zeros((5, 3))
    bad[2, 1] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    with pytest.raises(WarpError, match="NaN"):
        load_cloud(tmp_path / "nan.npy")
    (tmp_path / "empty.ply").write_text("")
    with pytest.raises(WarpError, match="empty.ply"):
        load_cloud(tmp_path / "empty.ply")
    with pytest.raises(WarpError, match="unsupported"):
        load_cloud(tmp_path / "x.txt")
