"""`iw demo grasp | place | show` and `iw process` writing grasps to all three sinks."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from warp.build_demos import rim_pose
from warp.interaction import GraspDemo, PlaceDemo, load_demo
from warp.interaction.fits import canonical_fit


@pytest.fixture(scope="module")
def mug_model():
    from warp.model import load_model

    return load_model("mug")


@pytest.fixture(scope="module")
def gripper():
    from warp.gripper import panda

    return panda()


def _pose_file(tmp_path: Path, T: np.ndarray, opening: float = 0.04) -> Path:
    p = tmp_path / "pose.json"
    p.write_text(json.dumps({"pose": T.tolist(), "opening": opening}))
    return p


def test_demo_grasp_on_the_canonical_mug_and_show(tmp_path, mug_model, gripper, capsys) -> None:
    T = rim_pose(canonical_fit(mug_model), gripper, 0.04)
    out = tmp_path / "mug_rim.npz"
    rc = main(["demo", "grasp", "--category", "mug", "--pose", str(_pose_file(tmp_path, T)),
               "--out", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    demo = load_demo(out)
    assert isinstance(demo, GraspDemo) and demo.name == "mug_rim" and demo.category == "mug"
    direct = GraspDemo.from_fit(canonical_fit(mug_model), gripper, T, 0.04)
    np.testing.assert_array_equal(demo.indices, direct.indices)

    rrd = tmp_path / "show.rrd"
    assert main(["demo", "show", str(out), "--rrd", str(rrd)]) == 0
    text = capsys.readouterr().out
    assert "grasp demo 'mug_rim'" in text and rrd.stat().st_size > 0
    rerun = Path(sys.executable).parent / "rerun"
    verify = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr


def test_demo_bad_input_is_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    rc = main(["demo", "grasp", "--category", "mug", "--pose", str(bad), "--out",
               str(tmp_path / "x.npz")])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("iw: error:") and "bad.json" in err and "\n" not in err
    skew = tmp_path / "skew.json"
    skew.write_text(json.dumps({"pose": (np.eye(4) * 2).tolist()}))
    rc = main(["demo", "grasp", "--category", "mug", "--pose", str(skew), "--out",
               str(tmp_path / "x.npz")])  # fmt: skip
    assert rc == 2 and "not a rigid" in capsys.readouterr().err
    corrupt = tmp_path / "c.npz"
    corrupt.write_bytes(b"PK\x03\x04 broken")
    assert main(["demo", "show", str(corrupt), "--rrd", str(tmp_path / "c.rrd")]) == 2
    assert "c.npz" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.slow
def test_demo_place_from_object_files(tmp_path, capsys) -> None:
    from warp.procedural import make_mesh

    mug = make_mesh("mug", seed=1)
    tree = make_mesh("tree", seed=1)
    # hang the mug somewhere touching the tree: put it on top of the post
    top = float(tree.vertices[:, 2].max())
    mug.apply_translation((0.0, 0.0, top - 0.002))
    mug_file, tree_file = tmp_path / "mug.ply", tmp_path / "tree.ply"
    mug.export(mug_file)
    tree.export(tree_file)
    out = tmp_path / "on_top.npz"
    rc = main(["demo", "place", "--child", "mug", "--parent", "tree", "--child-object",
               str(mug_file), "--parent-object", str(tree_file), "--out", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    demo = load_demo(out)
    assert isinstance(demo, PlaceDemo) and demo.child_category == "mug"
    assert demo.metadata["release"] == "drop"
    assert main(["demo", "show", str(out), "--rrd", str(tmp_path / "p.rrd")]) == 0
    hung = tmp_path / "hung.npz"
    rc = main(["demo", "place", "--child", "mug", "--parent", "tree", "--child-object",
               str(mug_file), "--parent-object", str(tree_file), "--release", "hang",
               "--out", str(hung)])  # fmt: skip
    assert rc == 0 and load_demo(hung).metadata["release"] == "hang"
    capsys.readouterr()
    rc = main(["demo", "place", "--child", "mug", "--parent", "tree", "--child-object",
               str(mug_file), "--parent-object", str(tree_file), "--release", "throw",
               "--out", str(tmp_path / "x.npz")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc != 0 and "--release" in err and not (tmp_path / "x.npz").exists()


@pytest.mark.slow
def test_process_writes_grasps_to_all_three_sinks(tmp_path, capsys) -> None:
    rec = tmp_path / "scene.mcap"
    rc = main(["record", "synthetic", "--out", str(rec), "--objects", "mug,bowl", "--frames",
               "1", "--seed", "2"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    rrd, mcap, ann = tmp_path / "o.rrd", tmp_path / "o.mcap", tmp_path / "o.jsonl"
    rc = main(["process", str(rec), "--detector", "masks", "--rrd", str(rrd), "--mcap",
               str(mcap), "--annotations", str(ann), "--quiet"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err

    from pipeline.sinks.annotations import read_annotations
    from pipeline.sinks.mcap_readback import read_mcap_messages
    from warp.interaction import grasp_demos

    priority = {d.name: int(d.metadata.get("priority", 0)) for d in grasp_demos()}
    frames = read_annotations(ann)
    objs = [o for f in frames for o in f["objects"] if o["status"] == "ok"]
    with_grasps = [o for o in objs if o["grasps"]]
    assert with_grasps, f"no grasps in {[(o['label'], o['status']) for o in objs]}"
    for o in with_grasps:
        g = o["grasps"][0]
        assert set(g) >= {"pose", "width", "score", "demo", "collision_free"}
        assert np.asarray(g["pose"]).shape == (4, 4)
        # best first: collision-free, then the demo's priority (fallbacks later), score
        keys = [(not x["collision_free"], priority[x["demo"]], -x["score"]) for x in o["grasps"]]
        assert keys == sorted(keys), "grasps not best first"

    topics = {t for t, _, _ in read_mcap_messages(mcap)}
    for o in with_grasps:
        assert f"/world/objects/{o['id']}/grasps" in topics

    rerun = Path(sys.executable).parent / "rerun"
    printed = subprocess.run([str(rerun), "rrd", "print", "-vv", str(rrd)], capture_output=True,
                             text=True, check=True).stdout  # fmt: skip
    entities = set(re.findall(r"entity_path: (\S+)", printed))
    for o in with_grasps:
        assert any(e.startswith(f"/world/objects/{o['id']}/grasps") for e in entities), entities


@pytest.mark.slow
def test_demos_from_a_recording(tmp_path, capsys) -> None:
    """`--from REC --at T`: the mug hung on the tree is seen, fitted, and recorded."""
    from recordings import write_ros2_mcap
    from recordings.synthetic import SceneObject, render_tabletop
    from warp.build_demos import mug_on_tree, rim_pose
    from warp.gripper import panda
    from warp.interaction.fits import canonical_fit
    from warp.model import load_model

    mug_m, tree_m = load_model("mug"), load_model("tree")
    hung, tree_fit = mug_on_tree(mug_m, tree_m)
    T_tree = np.eye(4)
    T_tree[:3, 3] = (0.05, 0.0, 0.0)
    objects = [
        SceneObject("tree_0", "tree", tree_fit.mesh("object"), T_tree),
        SceneObject("mug_1", "mug", hung.mesh("object"), T_tree @ hung.T_world_object),
    ]
    T2 = np.eye(4)
    T2[:3, 3] = (-0.1, -0.15, 0.0)
    objects.append(SceneObject("mug_2", "mug", canonical_fit(mug_m).mesh("object"), T2))
    from recordings.synthetic import CameraConfig

    camera = CameraConfig(distance=1.0, elevation_deg=30.0, azimuth_deg=-90.0, target=(0, 0, 0.15))
    frames = render_tabletop(objects, seed=1, noise=False, camera=camera)
    rec = write_ros2_mcap(tmp_path / "hang.mcap", frames)  # the whole tree in view

    out = tmp_path / "hang.npz"
    rc = main(["demo", "place", "--child", "mug", "--parent", "tree", "--from", str(rec),
               "--at", "0", "--detector", "masks", "--out", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    demo = load_demo(out)
    assert isinstance(demo, PlaceDemo) and demo.parent_category == "tree"

    # a grasp on the standing mug of the same recording (the fitted one nearest the pose)
    T = T2 @ rim_pose(canonical_fit(mug_m), panda(), 0.04)
    rc = main(["demo", "grasp", "--category", "mug", "--from", str(rec), "--at", "0",
               "--detector", "masks", "--pose", str(_pose_file(tmp_path, T)),
               "--out", str(tmp_path / "g.npz")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 0, err
    g = load_demo(tmp_path / "g.npz")
    assert isinstance(g, GraspDemo) and g.n_points == mug_m.n_points


def test_demo_grasp_from_a_tf_frame(tmp_path, mug_model, gripper, capsys) -> None:
    """`--gripper-frame panda_tcp`: the pose read from the log's TF (interpolated between
    two samples around the frame) gives the same demo as the equivalent `--pose` file."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    from recordings import write_ros2_mcap
    from recordings.synthetic import CameraConfig, SceneObject, render_tabletop

    T_mug = np.eye(4)
    T_mug[:3, 3] = (0.02, -0.03, 0.0)
    objects = [SceneObject("mug_0", "mug", canonical_fit(mug_model).mesh("object"), T_mug)]
    camera = CameraConfig(distance=0.8, elevation_deg=35.0, azimuth_deg=-90.0, target=(0, 0, 0.05))
    frames = render_tabletop(objects, seed=2, noise=False, camera=camera, width=320, height=240)
    frames = [replace(f, t_ns=f.t_ns + 1_000_000_000) for f in frames]  # TF samples before it
    T = T_mug @ rim_pose(canonical_fit(mug_model), gripper, 0.04)
    # world -> panda_link0 (static), panda_link0 -> panda_tcp sampled 50 ms either side
    T_base = np.eye(4)
    T_base[:3, 3] = (0.5, 0.1, 0.0)
    T_base_tcp = np.linalg.inv(T_base) @ T
    t, dt = frames[0].t_ns, 50_000_000
    samples = []
    for sign in (-1, 1):
        wobble = np.eye(4)
        wobble[:3, :3] = Rotation.from_euler("z", sign * 20, degrees=True).as_matrix()
        wobble[:3, 3] = (sign * 0.03, 0.0, 0.0)
        # the midpoint of T @ wobble(-) and T @ wobble(+) is T (geodesic for rotations)
        M = T_base_tcp.copy()
        M[:3, :3] = T_base_tcp[:3, :3] @ wobble[:3, :3]
        M[:3, 3] = T_base_tcp[:3, 3] + wobble[:3, 3]
        samples.append((t + sign * dt, "panda_link0", "panda_tcp", M))
    rec = write_ros2_mcap(
        tmp_path / "robot.mcap",
        frames,
        transforms=samples,
        static_transforms=[("world", "panda_link0", T_base)],
    )
    base = ["demo", "grasp", "--category", "mug", "--from", str(rec), "--at", "0",
            "--detector", "masks", "--opening", "0.04"]  # fmt: skip
    rc = main([*base, "--gripper-frame", "panda_tcp", "--out", str(tmp_path / "tf.npz")])
    assert rc == 0, capsys.readouterr().err
    rc = main([*base, "--pose", str(_pose_file(tmp_path, T)), "--out", str(tmp_path / "p.npz")])
    assert rc == 0, capsys.readouterr().err
    a, b = load_demo(tmp_path / "tf.npz"), load_demo(tmp_path / "p.npz")
    assert isinstance(a, GraspDemo) and len(a.indices) > 0
    np.testing.assert_allclose(a.T_object_gripper, b.T_object_gripper, atol=1e-9)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_allclose(a.points_gripper, b.points_gripper, atol=1e-6)
    assert a.width == pytest.approx(b.width, abs=1e-9)

    # user errors: one line, exit 2, before any fitting
    capsys.readouterr()
    out = ["--out", str(tmp_path / "x.npz")]
    for extra, want in [
        (["--gripper-frame", "panda_tcp", "--pose", str(_pose_file(tmp_path, T))], "exactly one"),
        ([], "exactly one"),
        (["--gripper-frame", "panda_hand"], f"{rec}: no TF frame 'panda_hand'"),
    ]:
        assert main([*base, *extra, *out]) == 2
        err = capsys.readouterr().err.strip()
        assert want in err and "\n" not in err, err
    rc = main(["demo", "grasp", "--category", "mug", "--gripper-frame", "panda_tcp", *out])
    assert rc == 2 and "needs --from" in capsys.readouterr().err
