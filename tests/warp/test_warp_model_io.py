"""CategoryModel save/load round trip and refusal of bad files."""

import json

import numpy as np
import pytest

from warp.errors import WarpError
from warp.model import CategoryModel, load_model, shipped_categories


def test_round_trip(small_mug_model, tmp_path):
    path = small_mug_model.save(tmp_path / "mug.npz")
    back = CategoryModel.load(path)
    for k in ("canonical_points", "faces", "pca_mean", "pca_components", "pca_variances"):
        a, b = getattr(small_mug_model, k), getattr(back, k)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert back.n_vertices == small_mug_model.n_vertices and back.category == "mug"
    assert back.metadata["format_version"] == 1 and back.metadata["units"] == "m"
    assert load_model(str(path)).n_points == small_mug_model.n_points
    lat = np.ones(back.n_components, np.float32)
    assert np.allclose(back.warp_points(lat), small_mug_model.warp_points(lat))
    mesh = back.mesh(lat)
    assert len(mesh.vertices) == back.n_vertices and len(mesh.faces) == len(back.faces)


def test_truncated_file_is_refused(small_mug_model, tmp_path):
    path = small_mug_model.save(tmp_path / "mug.npz")
    data = path.read_bytes()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(WarpError) as err:
        CategoryModel.load(bad)
    msg = str(err.value)
    assert "cut.npz" in msg and "\n" not in msg


def test_corrupt_and_foreign_files_are_refused(small_mug_model, tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all" * 10)
    with pytest.raises(WarpError, match="garbage.npz"):
        CategoryModel.load(garbage)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(WarpError, match="missing"):
        CategoryModel.load(other)
    with pytest.raises(WarpError, match="not found"):
        CategoryModel.load(tmp_path / "absent.npz")


def _rewrite(path, out, **changes):
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    d.update(changes)
    np.savez(out, **d)
    return out


def test_bad_version_dtype_shape_are_refused(small_mug_model, tmp_path):
    path = small_mug_model.save(tmp_path / "mug.npz")
    meta = dict(
        small_mug_model.metadata,
        format="iw-category-model",
        format_version=99,
        category="mug",
        n_vertices=small_mug_model.n_vertices,
    )
    with pytest.raises(WarpError, match="version 99"):
        CategoryModel.load(_rewrite(path, tmp_path / "v.npz", metadata=np.array(json.dumps(meta))))
    with pytest.raises(WarpError, match="dtype"):
        CategoryModel.load(
            _rewrite(path, tmp_path / "d.npz", pca_mean=small_mug_model.pca_mean.astype(np.float64))
        )
    with pytest.raises(WarpError, match="pca_mean"):
        CategoryModel.load(_rewrite(path, tmp_path / "s.npz", pca_mean=np.zeros(5, np.float32)))
    nan = small_mug_model.canonical_points.copy()
    nan[0, 0] = np.nan
    with pytest.raises(WarpError, match="NaN"):
        CategoryModel.load(_rewrite(path, tmp_path / "n.npz", canonical_points=nan))
    with pytest.raises(WarpError, match="JSON"):
        CategoryModel.load(_rewrite(path, tmp_path / "j.npz", metadata=np.array("{oops")))


def test_unknown_shipped_name_lists_the_shipped_models():
    with pytest.raises(WarpError) as err:
        load_model("no_such_category")
    for name in shipped_categories():
        assert name in str(err.value)


def test_wrong_latent_size(small_mug_model):
    with pytest.raises(WarpError, match="latent"):
        small_mug_model.warp_points(np.zeros(small_mug_model.n_components + 1))
