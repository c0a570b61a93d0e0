"""Demo files round-trip exactly and corrupt or mislabelled ones are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from warp.demo_io import META_KEY, read_demo
from warp.errors import WarpError
from warp.interaction import GraspDemo, PlaceDemo, load_demo, load_demos


def _grasp_demo() -> GraspDemo:
    rng = np.random.default_rng(0)
    return GraspDemo(
        name="mug_rim",
        category="mug",
        gripper="panda",
        indices=np.array([3, 10, 42, 7], dtype=np.int64),
        points_gripper=rng.normal(size=(4, 3)).astype(np.float32),
        side=np.array([1, 1, -1, -1], dtype=np.int8),
        contacts_gripper=rng.normal(size=(6, 3)).astype(np.float32),
        width=0.0042,
        n_points=100,
        T_object_gripper=np.eye(4),
        metadata={"opening": 0.08, "note": "hand-made"},
    )


def _place_demo(shapes) -> PlaceDemo:
    mug = shapes.make_fit("mug", *shapes.mug_points(shapes.MugShape()), np.eye(4))
    tree = shapes.make_fit(
        "tree", *shapes.tree_points(shapes.TreeShape()), shapes.pose(0, (0.08, 0.0, -0.18))
    )
    return PlaceDemo.from_fits(mug, tree, name="mug_on_tree")


def _same(a, b) -> None:
    for key, va in vars(a).items():
        vb = getattr(b, key)
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype, key
            np.testing.assert_array_equal(va, vb, err_msg=key)
        else:
            assert va == vb, key


def test_round_trip(tmp_path, shapes) -> None:
    g = _grasp_demo()
    p = _place_demo(shapes)
    gp = g.save(tmp_path / "g.npz")
    pp = p.save(tmp_path / "p")  # suffix added
    assert pp.name == "p.npz"
    _same(g, GraspDemo.load(gp))
    _same(p, PlaceDemo.load(pp))
    _same(g, load_demo(gp))
    kinds = [type(d).__name__ for d in load_demos(tmp_path)]
    assert kinds == ["GraspDemo", "PlaceDemo"]
    with pytest.raises(WarpError, match="not a grasp demo"):
        GraspDemo.load(pp)
    # never a pickle: loading works with pickles disallowed and holds no object arrays
    with np.load(gp, allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)


def _rewrite(src, dst, *, meta_update=None, drop=None, replace=None) -> None:
    with np.load(src, allow_pickle=False) as npz:
        arrays = {k: np.array(npz[k]) for k in npz.files}
    meta = json.loads(arrays[META_KEY].tobytes())
    meta.update(meta_update or {})
    arrays[META_KEY] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    for k in drop or ():
        arrays.pop(k)
    arrays.update(replace or {})
    np.savez(dst, **arrays)


def test_corrupt_files_are_refused(tmp_path) -> None:
    good = _grasp_demo().save(tmp_path / "good.npz")
    raw = good.read_bytes()

    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(WarpError, match="trunc.npz.*(truncated|unreadable)"):
        read_demo(trunc)

    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(WarpError, match="junk.npz"):
        read_demo(junk)

    plain = tmp_path / "plain.npz"
    np.savez(plain, x=np.zeros(3))
    with pytest.raises(WarpError, match="not an iw demo"):
        read_demo(plain)

    cases = {
        "version": dict(meta_update={"version": 99}),
        "kind": dict(meta_update={"kind": "dance"}),
        "missing": dict(drop=["side"]),
        "range": dict(replace={"indices": np.array([3, 10, 420, 7])}),
        "shape": dict(replace={"points_gripper": np.zeros((4, 2), np.float32)}),
        "nan": dict(replace={"points_gripper": np.full((4, 3), np.nan, np.float32)}),
        "pose": dict(replace={"T_object_gripper": np.diag([1.0, 1.0, -1.0, 1.0])}),
        "header": dict(meta_update={"width": "wide"}),
    }
    expect = {
        "version": "version 99",
        "kind": "unknown demo kind",
        "missing": "'side' missing",
        "range": "outside",
        "shape": "shape",
        "nan": "NaN",
        "pose": "not a rigid",
        "header": "'width'",
    }
    for name, kw in cases.items():
        bad = tmp_path / f"{name}.npz"
        _rewrite(good, bad, **kw)
        with pytest.raises(WarpError, match=expect[name]) as info:
            read_demo(bad)
        assert str(bad) in str(info.value) and "\n" not in str(info.value)

    # a pickled object array inside is refused, not executed
    evil = tmp_path / "evil.npz"
    _rewrite(good, evil, replace={"side": np.array([object(), 1], dtype=object)})
    with pytest.raises(WarpError, match="evil.npz"):
        read_demo(evil)

    with pytest.raises(FileNotFoundError):
        read_demo(tmp_path / "absent.npz")
    (tmp_path / "dir.npz").mkdir()
    with pytest.raises(WarpError, match="folder"):
        read_demo(tmp_path / "dir.npz")


def test_hang_release_round_trips_and_unknown_releases_are_refused(tmp_path, shapes) -> None:
    mug = shapes.make_fit("mug", *shapes.mug_points(shapes.MugShape()), np.eye(4))
    tree = shapes.make_fit(
        "tree", *shapes.tree_points(shapes.TreeShape()), shapes.pose(0, (0.08, 0.0, -0.18))
    )
    demo = PlaceDemo.from_fits(mug, tree, name="hang", metadata={"release": "hang"})
    good = demo.save(tmp_path / "hang.npz")
    back = PlaceDemo.load(good)
    _same(demo, back)
    assert back.metadata["release"] == "hang"
    with np.load(good, allow_pickle=False) as npz:
        meta = json.loads(npz[META_KEY].tobytes())
    bad = tmp_path / "throw.npz"
    _rewrite(good, bad, meta_update={"metadata": {**meta["metadata"], "release": "throw"}})
    with pytest.raises(WarpError, match="unknown release 'throw'") as info:
        PlaceDemo.load(bad)
    assert str(bad) in str(info.value) and "\n" not in str(info.value)


def test_rod_support_and_rod_config_round_trip_and_bad_ones_are_refused(tmp_path, shapes):
    mug = shapes.make_fit("mug", *shapes.mug_points(shapes.MugShape()), np.eye(4))
    tree = shapes.make_fit(
        "tree", *shapes.tree_points(shapes.TreeShape()), shapes.pose(0, (0.08, 0.0, -0.18))
    )
    support = np.arange(20, 60, dtype=np.int64)
    demo = PlaceDemo.from_fits(
        mug,
        tree,
        name="rack",
        metadata={"release": "hang", "rod": {"half_length": 0.015, "reach": 0.02}},
        support_indices=support,
    )
    with pytest.raises(WarpError, match="support_indices"):
        PlaceDemo.from_fits(mug, tree, name="bad", support_indices=[0, 1, tree.points.shape[0]])
    good = demo.save(tmp_path / "rack.npz")
    back = PlaceDemo.load(good)
    _same(demo, back)
    np.testing.assert_array_equal(back.support_indices, support)
    # a demo without them still loads, as None
    assert PlaceDemo.load(_place_demo(shapes).save(tmp_path / "plain.npz")).support_indices is None
    with np.load(good, allow_pickle=False) as npz:
        meta = json.loads(npz[META_KEY].tobytes())
    n = meta["n_parent_points"]
    cases = {
        "range": (dict(replace={"support_indices": np.array([1, 2, n])}), "support_indices"),
        "few": (dict(replace={"support_indices": np.array([1, 2])}), "at least 3"),
        "extra": (dict(replace={"surprise": np.zeros(3)}), "unknown array"),
        "rod_field": (
            dict(meta_update={"metadata": {**meta["metadata"], "rod": {"length": 1.0}}}),
            "unknown field",
        ),
        "rod_value": (
            dict(meta_update={"metadata": {**meta["metadata"], "rod": {"reach": -1}}}),
            "bad reach",
        ),
        "hang_lift": (
            dict(meta_update={"metadata": {**meta["metadata"], "hang_lift": -0.004}}),
            "hang_lift",
        ),
        "hang_lift_text": (
            dict(meta_update={"metadata": {**meta["metadata"], "hang_lift": "4 mm"}}),
            "hang_lift",
        ),
    }
    for name, (kw, expect) in cases.items():
        bad = tmp_path / f"{name}.npz"
        _rewrite(good, bad, **kw)
        with pytest.raises(WarpError, match=expect) as info:
            PlaceDemo.load(bad)
        assert str(bad) in str(info.value) and "\n" not in str(info.value)
