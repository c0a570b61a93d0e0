"""The geometric detector: clusters on the table become masks; labels by size and by fit."""

from __future__ import annotations

import numpy as np
import pytest

from detectors.base import DetectorConfig
from detectors.geometric import GeometricDetector, find_clusters, shortlist
from warp.scene.table import find_table


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.mark.parametrize("with_tf", [True, False])
def test_clusters_match_ground_truth_masks(tabletop_frame, with_tf):
    frame = tabletop_frame(with_tf=with_tf)
    table = find_table(frame)
    assert table is not None
    clusters = find_clusters(frame, table)
    gt = frame.ground_truth
    assert len(clusters) == len(gt.ids)
    for k in range(1, len(gt.ids) + 1):
        truth = gt.instance_mask == k
        best = max(_iou(c.mask, truth) for c in clusters)
        assert best > 0.8, (gt.labels[k - 1], best)


def test_cluster_sizes_are_measured_from_the_table(tabletop_frame):
    frame = tabletop_frame()
    table = find_table(frame)
    heights = sorted(round(c.height, 2) for c in find_clusters(frame, table))
    assert heights == pytest.approx([0.06, 0.10, 0.22], abs=0.015)


def test_nothing_on_an_empty_table(tabletop_frame):
    frame = tabletop_frame(meshes=[])
    det = GeometricDetector(DetectorConfig(options=(("fit", "0"),)))
    assert det.detect(frame) == []


def test_shortlist_by_size():
    cats = ("mug", "bowl", "bottle", "box")
    assert shortlist(cats, 0.25, 0.07, 1) == ["bottle"]
    assert shortlist(cats, 0.06, 0.16, 1) == ["bowl"]
    assert "mug" in shortlist(cats, 0.10, 0.11, 2)
    assert len(shortlist(cats, 0.10, 0.11, 3)) == 3


def test_size_only_labels_and_boxes(tabletop_frame):
    frame = tabletop_frame()
    det = GeometricDetector(DetectorConfig(options=(("fit", "0"), ("labeller", "0"))))
    dets = det.detect(frame)
    assert len(dets) == 3
    for d in dets:
        assert d.mask.shape == frame.depth.shape and d.mask.dtype == bool
        ys, xs = np.nonzero(d.mask)
        assert d.box_xyxy.tolist() == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
    labels = {d.label for d in dets}
    assert {"bottle", "bowl"} <= labels


def test_bad_option_is_a_detector_error():
    from detectors.base import DetectorError

    with pytest.raises(DetectorError):
        GeometricDetector(DetectorConfig(options=(("shortlist", "two"),)))
    with pytest.raises(DetectorError):
        GeometricDetector(DetectorConfig(options=(("accept", "most"),)))


def test_labeller_labels_procedural_shapes_and_calls_a_can_unknown(tabletop_frame):
    """The default labelling (classifier, then one fit): a procedural mug and bowl get
    their category, a closed can (no category) is `unknown` with a reason and no fit."""
    import trimesh

    from warp.procedural import make_mesh

    mug = make_mesh("mug", seed=4)
    mug.apply_translation((-0.12, 0.0, 0.0))
    bowl = make_mesh("bowl", seed=4)
    bowl.apply_translation((0.1, 0.05, 0.0))
    can = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=32)
    can.apply_translation((0.0, -0.12, 0.05))
    meshes = [("mug_0", "mug", mug), ("bowl_0", "bowl", bowl), ("can_0", "can", can)]
    frame = tabletop_frame(meshes=meshes)
    dets = GeometricDetector(DetectorConfig(options=(("fit", "0"),))).detect(frame)
    gt = frame.ground_truth
    got = {}
    for k, name in enumerate(gt.ids, start=1):
        truth = gt.instance_mask == k
        got[name] = max(dets, key=lambda d: _iou(d.mask, truth))
    assert got["mug_0"].label == "mug" and got["bowl_0"].label == "bowl", got
    assert got["can_0"].label == "unknown" and got["can_0"].label_reason, got["can_0"]
    assert got["can_0"].label_fit is None


def _touching_boxes_frame(make_frame, colours: tuple[tuple[int, int, int], ...]):
    """Two boxes standing face to face on the table, each painted one RGB colour."""
    import trimesh

    left = trimesh.creation.box((0.08, 0.08, 0.12))
    left.apply_translation((-0.04, 0.0, 0.06))
    right = trimesh.creation.box((0.08, 0.08, 0.08))
    right.apply_translation((0.04, 0.0, 0.04))
    meshes = [("left_a", "box", left), ("right_a", "box", right)]
    frame = make_frame(meshes=meshes)
    inst = frame.ground_truth.instance_mask
    for k, rgb in enumerate(colours, start=1):
        frame.color[inst == k] = rgb
    return frame


def test_touching_objects_of_different_colours_are_split(tabletop_frame):
    frame = _touching_boxes_frame(tabletop_frame, ((200, 40, 30), (30, 60, 200)))
    table = find_table(frame, seed=0)
    assert table is not None
    clusters = find_clusters(frame, table)
    gt = frame.ground_truth
    assert len(clusters) == 2
    for k in (1, 2):
        truth = gt.instance_mask == k
        best = max(_iou(c.mask, truth) for c in clusters)
        assert best > 0.8, (gt.ids[k - 1], best)


def test_touching_objects_of_one_colour_stay_one_cluster(tabletop_frame):
    frame = _touching_boxes_frame(tabletop_frame, ((200, 40, 30), (200, 40, 30)))
    table = find_table(frame, seed=0)
    assert len(find_clusters(frame, table)) == 1


def test_a_tall_narrow_tree_is_found():
    """A procedural mug tree seen edge on (`iw record synthetic --objects mug,tree --seed
    2`): its trunk holds most of its points, so its 2-98 % horizontal extent is 2.4 cm,
    under the 3 cm minimum for objects; tall clusters (>= 10 cm) may be 1 cm wide."""
    import dataclasses

    from detectors.geometric import ClusterParams
    from recordings.example import procedural_scene
    from warp.procedural import make_mesh

    frame = procedural_scene(["mug", "tree"], make_mesh, seed=2)[0]
    table = find_table(frame, seed=0)
    assert table is not None
    gt = frame.ground_truth
    truth = gt.instance_mask == 1 + gt.labels.index("tree")
    clusters = find_clusters(frame, table)
    assert max(_iou(c.mask, truth) for c in clusters) > 0.8
    tree = max(clusters, key=lambda c: _iou(c.mask, truth))
    assert tree.height > 0.2 and tree.extents[0] < 0.03
    no_tall = dataclasses.replace(ClusterParams(), tall_height=1.0)
    assert all(_iou(c.mask, truth) < 0.5 for c in find_clusters(frame, table, no_tall))


def test_an_object_behind_another_with_its_base_hidden_is_found(tabletop_frame):
    """A bottle behind a box, seen from low: its lowest visible point is 5+ cm above the
    table, yet the table under it is hidden by the box, so it is an object of its own;
    without that test (`max_base_height` only) it is dropped."""
    import dataclasses

    import trimesh

    from detectors.geometric import ClusterParams

    box = trimesh.creation.box((0.2, 0.08, 0.1))
    box.apply_translation((0.0, -0.05, 0.05))
    bottle = trimesh.creation.cylinder(radius=0.03, height=0.24)
    bottle.apply_translation((0.0, 0.06, 0.12))
    meshes = [("box_a", "box", box), ("bottle_a", "bottle", bottle)]
    frame = tabletop_frame(meshes=meshes, eye=(0.0, -0.7, 0.25))
    table = find_table(frame, seed=0)
    assert table is not None
    truth = frame.ground_truth.instance_mask == 2
    clusters = find_clusters(frame, table)
    assert len(clusters) == 2
    assert max(_iou(c.mask, truth) for c in clusters) > 0.8
    no_test = dataclasses.replace(ClusterParams(), min_hidden_depth=1.0)
    assert all(_iou(c.mask, truth) < 0.5 for c in find_clusters(frame, table, no_test))


def _two_cylinders(make_frame, gap: float):
    """Two tub-sized cylinders of one colour side by side, `gap` metres apart."""
    import trimesh

    meshes = []
    for k, x in enumerate((-0.065 - gap / 2, 0.065 + gap / 2)):
        m = trimesh.creation.cylinder(radius=0.065, height=0.07)
        m.apply_translation((x, 0.0, 0.035))
        meshes.append((f"can_{k}", "mug", m))
    return make_frame(meshes=meshes)


def _best_ious(frame, clusters) -> list[float]:
    gt = frame.ground_truth
    return [
        max(_iou(c.mask, gt.instance_mask == k) for c in clusters)
        for k in range(1, len(gt.ids) + 1)
    ]


def test_touching_round_objects_of_one_colour_are_split_at_the_neck(tabletop_frame):
    """Two touching cylinders of one colour are one depth cluster; their footprint on
    the table is two discs joined by a neck, cut there (`split_neck`)."""
    import dataclasses

    from detectors.geometric import ClusterParams

    frame = _two_cylinders(tabletop_frame, gap=0.0)
    table = find_table(frame, seed=0)
    assert table is not None
    clusters = find_clusters(frame, table)
    assert len(clusters) == 2
    assert min(_best_ious(frame, clusters)) > 0.8
    no_neck = dataclasses.replace(ClusterParams(), split_neck=False)
    assert len(find_clusters(frame, table, no_neck)) == 1


def test_objects_side_by_side_across_a_dropout_stay_two(tabletop_frame):
    """Depth lost between two objects 1.5 cm apart joins them in the image, but their
    footprints neither touch nor overlap: they stay two, without the neck split's help.
    The older rule (any pieces within 3 cm across holes are one object) merged them."""
    import dataclasses

    from detectors.geometric import ClusterParams

    frame = _two_cylinders(tabletop_frame, gap=0.015)
    inst = frame.ground_truth.instance_mask
    ys, xs = np.nonzero(inst > 0)
    left_edge = xs[inst[ys, xs] == 1].max()
    right_edge = xs[inst[ys, xs] == 2].min()
    frame.depth[ys.min() : ys.max() + 1, left_edge + 1 : right_edge] = 0.0  # the table between
    table = find_table(frame, seed=0)
    assert table is not None
    no_neck = dataclasses.replace(ClusterParams(), split_neck=False)
    clusters = find_clusters(frame, table, no_neck)
    assert len(clusters) == 2
    assert min(_best_ious(frame, clusters)) > 0.7
    old = dataclasses.replace(no_neck, hole_touch_m=0.03)
    assert len(find_clusters(frame, table, old)) == 1


def test_an_object_cut_by_a_dropout_stays_one(tabletop_frame):
    """A stripe of missing depth across a box cuts it in two clusters that touch across
    the hole: they are one object again."""
    import trimesh

    box = trimesh.creation.box((0.12, 0.08, 0.1))
    box.apply_translation((0.0, 0.0, 0.05))
    frame = tabletop_frame(meshes=[("box_a", "box", box)])
    inst = frame.ground_truth.instance_mask
    xs = np.nonzero(inst == 1)[1]
    mid = int(np.median(xs))
    frame.depth[:, mid - 2 : mid + 2] = 0.0
    table = find_table(frame, seed=0)
    assert table is not None
    clusters = find_clusters(frame, table)
    assert len(clusters) == 1
    assert _best_ious(frame, clusters)[0] > 0.8
