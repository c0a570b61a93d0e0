"""Real RealSense tabletop frames (../shared/data/real_rgbd/tabletop): the table is found,
every object is labelled right (its category, or `unknown` for anything outside the
categories) and every accepted mug, bowl, bottle and box rests on the table.

The hand labels (boxes, categories) are `tests/data/real_tabletop_labels.json`; objects
are matched to them by box IoU (`detectors.scoring`). The pixel inside each object below
was read off the colour images by hand (one point per object that must be found).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detectors.scoring import box_iou, is_right, load_labels, match, unmatched

pytestmark = pytest.mark.slow

# frame index -> {object: (u, v) pixel on it}
MUST_FIND = {
    0: {
        "white mug": (325, 275),
        "dark mug": (222, 230),
        "teal bowl": (140, 340),
        "white bowl": (255, 420),
        "mustard bottle": (280, 180),
        "cracker box": (480, 310),
    },
    1: {"red box": (245, 125), "blue box": (445, 215)},
    2: {"green mug": (220, 140), "pink cup": (355, 90), "brick": (100, 260)},
}
# objects of no category: found (distinct) but labelled `unknown`, so no mesh is required
NO_CATEGORY = {(2, "brick")}
LABELS = load_labels(Path(__file__).resolve().parents[1] / "data" / "real_tabletop_labels.json")
FRAMES = sorted(LABELS)
MIN_IOU = 0.3
# (frame, object index in the labels) the default detector still labels wrong
WRONG_TODAY: dict[tuple[str, int], str] = {
    ("000007", 1): "pink cup seen from 17 degrees up: as likely a can or a bottle",
}


@pytest.fixture(scope="module")
def real_results(shared_data, tmp_path_factory):
    from pipeline.config import GraspSettings, RunConfig
    from pipeline.run import process_recording
    from pipeline.sinks import RerunSink
    from recordings import open_recording

    class Keep:
        def __init__(self):
            self.results = []

        def log_frame(self, r):
            self.results.append(r)

    keep = Keep()
    rrd = tmp_path_factory.mktemp("real") / "real.rrd"
    with open_recording(shared_data / "real_rgbd" / "tabletop") as rec, RerunSink(rrd) as sink:
        summary = process_recording(
            rec, RunConfig(grasps=GraspSettings(enabled=False)), [sink, keep], quiet=True
        )
    return summary, keep.results, rrd


def test_table_found_in_every_frame(real_results):
    summary, results, _ = real_results
    assert summary.frames == 3 and summary.frames_without_table == 0
    for r in results:
        # no TF: world = camera frame; the table normal points back up toward the camera
        assert r.table.offset > 0.2 and r.table.normal[1] < -0.3


CASES = [
    (f, name) for f in sorted(MUST_FIND) for name in MUST_FIND[f] if (f, name) not in NO_CATEGORY
]


def _hit(result, frame_index, name):
    u, v = MUST_FIND[frame_index][name]
    hits = [
        o
        for o in result.objects
        if o.mask is not None and o.mask[v - 3 : v + 4, u - 3 : u + 4].any()
    ]
    return hits[0] if hits else None


@pytest.mark.parametrize("frame_index, name", CASES)
def test_every_object_rests_on_the_table(real_results, frame_index, name):
    _, results, _ = real_results
    r = results[frame_index]
    obj = _hit(r, frame_index, name)
    assert obj is not None, f"{name} not detected"
    if obj.label == "unknown":
        # no category (whether that is right: `test_every_object_is_labelled_right`):
        # its cloud and box but no category mesh, and the reason why
        assert obj.fit is None and obj.status == "rejected" and obj.reason, (name, obj)
        assert obj.cloud is not None and len(obj.cloud) > 0, name
        return
    # a mesh, accepted or (low confidence) rejected; never a failure
    assert obj.fit is not None and obj.status in ("ok", "rejected"), (name, obj.label, obj.reason)
    verts = obj.fit.points[: obj.fit.n_vertices]
    lowest = float(r.table.distance(verts).min())
    assert abs(lowest) <= 0.01, (name, lowest)


@pytest.mark.parametrize(
    "frame_index",
    [0, 1, 2],
)
def test_objects_are_distinct(real_results, frame_index):
    """No cluster covers two of the objects."""
    _, results, _ = real_results
    ids = [
        getattr(_hit(results[frame_index], frame_index, n), "id", None)
        for n in MUST_FIND[frame_index]
    ]
    assert len(set(ids)) == len(ids), dict(zip(MUST_FIND[frame_index], ids, strict=True))


def _matches(result, name):
    objs = list(result.objects)
    truth = LABELS[name]
    boxes = np.array([o.box_xyxy for o in objs], np.float64).reshape(-1, 4)
    iou = box_iou(np.array([t.box_xyxy for t in truth]), boxes)
    return objs, truth, match(iou, MIN_IOU)


LABEL_CASES = [
    pytest.param(
        name,
        k,
        id=f"{name}-{o.what.replace(' ', '_')}",
        marks=[pytest.mark.xfail(strict=True, reason=WRONG_TODAY[(name, k)])]
        if (name, k) in WRONG_TODAY
        else [],
    )
    for name in FRAMES
    for k, o in enumerate(LABELS[name])
]


@pytest.mark.parametrize("name, k", LABEL_CASES)
def test_every_object_is_labelled_right(real_results, name, k):
    """A mug, cup, bowl, bottle or box gets its category; anything else `unknown` or nothing."""
    _, results, _ = real_results
    objs, truth, matches = _matches(results[FRAMES.index(name)], name)
    m = matches[k]
    got = None if m.detection is None else objs[m.detection].label
    assert is_right(truth[k], got), (truth[k].what, got, truth[k].accept)


@pytest.mark.parametrize("name", FRAMES)
def test_no_category_off_the_labelled_objects(real_results, name):
    """Detections matched to no labelled object (table edges, background) are `unknown`."""
    _, results, _ = real_results
    objs, _, matches = _matches(results[FRAMES.index(name)], name)
    extra = [(objs[i].label, objs[i].box_xyxy.tolist()) for i in unmatched(matches, len(objs))]
    assert all(label == "unknown" for label, _ in extra), extra


def test_rerun_file_shows_it(real_results):
    import subprocess
    import sys
    from pathlib import Path

    _, _, rrd = real_results
    rerun = str(Path(sys.executable).with_name("rerun"))
    proc = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
