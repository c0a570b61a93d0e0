"""V-HACD decompositions: cached by normalised-mesh hash, damaged entries rebuilt, bad files refused."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from warp.errors import WarpError
from warp.physics.convex import VhacdConfig, convex_decomposition, read_parts

FAST = VhacdConfig(resolution=20_000)


@pytest.fixture
def ell() -> trimesh.Trimesh:
    """An L-shaped solid: not convex, so it needs at least two hulls."""
    a = trimesh.creation.box([0.1, 0.02, 0.02])
    b = trimesh.creation.box([0.02, 0.02, 0.08])
    b.apply_translation([0.04, 0.0, 0.05])
    return trimesh.util.concatenate([a, b])


def test_decomposition_is_cached_and_shared_by_scaled_copies(ell, tmp_path):
    first = convex_decomposition(ell, cache_dir=tmp_path, config=FAST)
    assert len(first.parts) >= 2
    lo, hi = np.vstack(first.parts).min(0), np.vstack(first.parts).max(0)
    np.testing.assert_allclose(lo, ell.bounds[0], atol=0.004)
    np.testing.assert_allclose(hi, ell.bounds[1], atol=0.004)
    stamp = first.path.stat().st_mtime_ns
    big = ell.copy()
    big.apply_scale(1.5)
    big.apply_translation([0.3, -0.2, 0.1])
    second = convex_decomposition(big, cache_dir=tmp_path, config=FAST)
    assert second.path == first.path and second.path.stat().st_mtime_ns == stamp
    for a, b in zip(first.parts, second.parts, strict=True):
        np.testing.assert_allclose(b, 1.5 * a + [0.3, -0.2, 0.1], atol=1e-9)
    assert len(list(tmp_path.glob("*.obj"))) == 1


def test_other_settings_are_another_entry(ell, tmp_path):
    a = convex_decomposition(ell, cache_dir=tmp_path, config=FAST)
    b = convex_decomposition(ell, cache_dir=tmp_path, config=VhacdConfig(resolution=30_000))
    assert a.path != b.path


def test_damaged_cache_entry_is_rebuilt(ell, tmp_path):
    first = convex_decomposition(ell, cache_dir=tmp_path, config=FAST)
    first.path.write_text("o convex_0\nv 1 2\n")  # truncated
    again = convex_decomposition(ell, cache_dir=tmp_path, config=FAST)
    assert len(again.parts) == len(first.parts)


def test_malformed_decomposition_file_is_refused(tmp_path):
    bad = tmp_path / "bad.obj"
    bad.write_text("o convex_0\nv 0 0 zero\n")
    with pytest.raises(WarpError, match="bad.obj"):
        read_parts(bad)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(WarpError, match="no hulls"):
        read_parts(empty)


def test_degenerate_mesh_is_refused(tmp_path):
    flat = trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], process=False)
    with pytest.raises(WarpError, match="degenerate"):
        convex_decomposition(flat, cache_dir=tmp_path, config=FAST)
