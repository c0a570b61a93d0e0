"""The masks detector: ground-truth instances become detections; no ground truth is an error."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from detectors.base import DetectorConfig, DetectorError
from detectors.masks import MaskDetector
from detectors.registry import load_detector


def test_one_detection_per_instance(tabletop_frame):
    frame = tabletop_frame()
    dets = MaskDetector().detect(frame)
    gt = frame.ground_truth
    assert [d.label for d in dets] == list(gt.labels)
    assert [d.instance_id for d in dets] == list(gt.ids)
    for k, d in enumerate(dets, start=1):
        assert np.array_equal(d.mask, gt.instance_mask == k)
        assert d.score == 1.0


def test_small_instances_are_skipped(tabletop_frame):
    frame = tabletop_frame()
    big = int(max((frame.ground_truth.instance_mask == k).sum() for k in (1, 2, 3)))
    det = MaskDetector(DetectorConfig(options=(("min_area", str(big)),)))
    assert len(det.detect(frame)) == 1


def test_frame_without_ground_truth_is_refused(tabletop_frame):
    frame = replace(tabletop_frame(), ground_truth=None)
    with pytest.raises(DetectorError, match="no ground-truth"):
        MaskDetector().detect(frame)


def test_registered_by_name():
    assert isinstance(load_detector("masks"), MaskDetector)
