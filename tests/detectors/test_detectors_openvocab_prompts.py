"""Open-vocabulary post-processing on controlled model outputs: prompts → categories,
per-prompt thresholds, NMS across prompts, masks, Grounding DINO token spans, the hybrid
merge, and the offline/optional-dependency guarantees of the loader."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from detectors.base import Detection, DetectorConfig, DetectorError
from detectors.grounding_dino import caption, prompt_scores, span_matrix
from detectors.hybrid import merge_with_clusters
from detectors.prompts import (
    UNKNOWN,
    PostprocessConfig,
    box_iou,
    default_prompts,
    erode_mask,
    finish_mask,
    nms,
    parse_prompts,
    postprocess_config,
    select_candidates,
)

CATS = ("mug", "bowl", "bottle", "box")


def test_prompt_mapping_identity_synonyms_explicit_and_unknown():
    specs = parse_prompts("Mug, cup ,plate,plate=box,lamp,bottle@0.3,coffee  mug", CATS)
    by_text = {s.text: s for s in specs}
    assert by_text["mug"].category == "mug"
    assert by_text["cup"].category == "mug"
    # the first `plate` wins; the duplicate with an explicit category is dropped
    assert by_text["plate"].category == "bowl"
    assert by_text["lamp"].category == UNKNOWN
    assert by_text["bottle"].threshold == pytest.approx(0.3)
    assert by_text["coffee mug"].category == "mug"
    assert [s.text for s in specs] == ["mug", "cup", "plate", "lamp", "bottle", "coffee mug"]
    explicit = parse_prompts(["plate=box", "jar=unknown"], CATS)
    assert [(s.text, s.category) for s in explicit] == [("plate", "box"), ("jar", UNKNOWN)]


def test_prompt_that_is_a_category_maps_to_itself():
    # `cup` is its own category model when the run has one
    (spec,) = parse_prompts("cup", ("mug", "cup"))
    assert spec.category == "cup"
    (spec,) = parse_prompts("cup", ("bowl",))
    assert spec.category == UNKNOWN  # its synonym target is not among the categories


@pytest.mark.parametrize("bad", ["plate=lamp", "mug@x", "mug@1.5", "", " , ", "=mug", "...=mug"])
def test_bad_prompts_are_one_line_errors(bad):
    with pytest.raises(DetectorError) as err:
        parse_prompts(bad, CATS)
    assert "\n" not in str(err.value)


def test_default_prompts_cover_categories_and_synonyms():
    specs = default_prompts(CATS)
    texts = {s.text: s.category for s in specs}
    for c in CATS:
        assert texts[c] == c
    assert texts["cup"] == "mug" and texts["plate"] == "bowl"
    assert all(s.category in CATS for s in specs)


def test_postprocess_options_parsed_and_checked():
    cfg = postprocess_config((("nms_iou", "0.3"), ("min_mask_area", "7"), ("other", "x")), 0.25)
    assert cfg.nms_iou == pytest.approx(0.3) and cfg.min_mask_area == 7
    assert cfg.score_threshold == pytest.approx(0.25)
    with pytest.raises(DetectorError):
        postprocess_config((("nms_iou", "abc"),), 0.2)
    with pytest.raises(DetectorError):
        postprocess_config((("nms_iou", "0"),), 0.2)


def test_thresholds_best_prompt_and_nms_across_prompts():
    prompts = parse_prompts("mug,cup,bottle@0.6", CATS)
    cfg = PostprocessConfig(score_threshold=0.3, nms_iou=0.5)
    boxes = np.array(
        [
            [10, 10, 50, 50],  # q0: mug 0.9
            [12, 11, 52, 50],  # q1: cup 0.8, overlaps q0 (other prompt) -> suppressed
            [100, 10, 140, 60],  # q2: bottle 0.5 < its own 0.6 -> dropped
            [100, 100, 130, 140],  # q3: cup 0.35 >= default 0.3 -> kept
            [200, 5, 260, 90],  # q4: best is bottle 0.7 -> kept, beyond the image -> clipped
            [0, 0, 0.5, 30],  # q5: empty after rounding -> dropped
        ],
        np.float32,
    )
    scores = np.array(
        [
            [0.9, 0.2, 0.1],
            [0.1, 0.8, 0.0],
            [0.2, 0.1, 0.5],
            [0.1, 0.35, 0.0],
            [0.3, 0.0, 0.7],
            [0.9, 0.9, 0.9],
        ]
    )
    cands = select_candidates(scores, boxes, prompts, cfg, (120, 240))
    got = [(c.prompt_index, round(c.score, 3)) for c in cands]
    assert got == [(0, 0.9), (2, 0.7), (1, 0.35)]
    assert np.allclose(cands[1].box_xyxy, [200, 5, 240, 90])
    # with a loose NMS both overlapping boxes survive, each with its own prompt
    loose = select_candidates(
        scores, boxes, prompts, PostprocessConfig(0.3, nms_iou=0.95), (120, 240)
    )
    assert sorted(c.prompt_index for c in loose) == [0, 1, 1, 2]
    top1 = select_candidates(
        scores, boxes, prompts, PostprocessConfig(0.3, max_detections=1), (120, 240)
    )
    assert [c.prompt_index for c in top1] == [0]
    with pytest.raises(ValueError):
        select_candidates(scores[:, :2], boxes, prompts, cfg, (120, 240))


def test_nms_matches_definition_on_random_boxes():
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 100, (60, 2))
    wh = rng.uniform(5, 40, (60, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1)
    scores = rng.uniform(size=60)
    keep = nms(boxes, scores, 0.4)
    iou = box_iou(boxes, boxes)
    # kept boxes never overlap more than the threshold, in descending score order
    sub = iou[np.ix_(keep, keep)] - np.eye(len(keep))
    assert sub.max() <= 0.4
    assert np.all(np.diff(scores[keep]) <= 0)
    # every dropped box overlaps a better kept one
    for i in set(range(60)) - set(keep.tolist()):
        assert any(iou[i, k] > 0.4 and scores[k] >= scores[i] for k in keep)


def test_erosion_box_clip_and_min_area():
    m = np.zeros((40, 40), bool)
    m[10:30, 10:30] = True
    e = erode_mask(m, 2)
    assert e.sum() == 16 * 16 and e[12:28, 12:28].all()
    cfg = PostprocessConfig(erode_px=0, min_mask_area=50, box_margin=0.0)
    clipped = finish_mask(m, cfg, np.array([10, 10, 20, 20], np.float32))
    assert clipped is not None and clipped.sum() == 100 and not clipped[20:, :].any()
    assert finish_mask(m, PostprocessConfig(erode_px=9, min_mask_area=50)) is None
    assert (
        finish_mask(m, PostprocessConfig(erode_px=0, min_mask_area=50, box_margin=-1)).sum() == 400
    )


def test_grounding_dino_spans_and_prompt_scores():
    prompts = parse_prompts("mug,coffee cup,bowl", CATS)
    text, spans = caption(prompts)
    assert text == "mug. coffee cup. bowl."
    assert [text[a:b] for a, b in spans] == ["mug", "coffee cup", "bowl"]
    # offsets of a BERT-style tokenisation: [CLS] mug . coffee cup . bowl . [SEP]
    offsets = [(0, 0), (0, 3), (3, 4), (5, 11), (12, 15), (15, 16), (17, 21), (21, 22), (0, 0)]
    m = span_matrix(offsets, spans)
    assert m.tolist() == [
        [False, True, False, False, False, False, False, False, False],
        [False, False, False, True, True, False, False, False, False],
        [False, False, False, False, False, False, True, False, False],
    ]
    probs = np.zeros((2, 12))
    probs[0, [1, 4, 7]] = [0.9, 0.6, 0.99]  # the "." token never counts
    probs[1, [3, 6, 10]] = [0.2, 0.4, 0.95]  # beyond the caption: ignored
    assert np.allclose(prompt_scores(probs, m), [[0.9, 0.6, 0.0], [0.0, 0.2, 0.4]])


def _det(mask, label="mug", score=0.9):
    ys, xs = np.nonzero(mask)
    box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float32)
    return Detection(label, score, box, mask, prompt=label)


def test_hybrid_confirms_drops_and_splits():
    H, W = 40, 60
    cl_a = np.zeros((H, W), bool)
    cl_a[5:15, 5:15] = True
    cl_b = np.zeros((H, W), bool)
    cl_b[5:15, 30:40] = True
    wide = np.zeros((H, W), bool)
    wide[3:17, 3:42] = True  # covers both clusters -> split in two
    lone = np.zeros((H, W), bool)
    lone[25:35, 45:55] = True  # no cluster -> unconfirmed
    dets = [_det(wide, "box"), _det(lone, "bowl")]
    out = merge_with_clusters(dets, [cl_a, cl_b])
    assert [d.label for d in out] == ["box", "box"]
    assert np.array_equal(out[0].mask, cl_a) and np.array_equal(out[1].mask, cl_b)
    assert np.allclose(out[1].box_xyxy, [30, 5, 40, 15])
    kept = merge_with_clusters(dets, [cl_a, cl_b], keep_unconfirmed=True)
    assert [d.label for d in kept] == ["box", "box", "bowl"]
    # a detection covering under half of a cluster does not claim it
    part = np.zeros((H, W), bool)
    part[5:15, 5:8] = True
    assert merge_with_clusters([_det(part)], [cl_a]) == []
    assert merge_with_clusters([_det(part)], [cl_a], confirm_overlap=0.25)[0].mask.sum() == 30
    assert merge_with_clusters(dets, []) == []


def _run_python(code: str, **env) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **env},
    )


def test_core_imports_do_not_need_transformers():
    # transformers made unimportable: the back-end modules import, building one says
    # what to install in one line
    code = (
        "import sys; sys.modules['transformers'] = None\n"
        "import detectors.owlv2, detectors.grounding_dino, detectors.hybrid, detectors.sam\n"
        "from detectors.base import DetectorConfig, DetectorError\n"
        "try:\n"
        "    detectors.owlv2.Owlv2Detector(DetectorConfig())\n"
        "except DetectorError as e:\n"
        "    print('ERR', e)\n"
    )
    res = _run_python(code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("ERR the owlv2 detector needs transformers: pip install")
    # and merely importing the back-ends does not load transformers
    res = _run_python(
        "import sys, detectors.owlv2, detectors.grounding_dino, detectors.hybrid\n"
        "print('transformers' in sys.modules)"
    )
    assert res.stdout.strip() == "False", res.stderr


def test_missing_models_are_one_line_errors(tmp_path):
    pytest.importorskip("transformers")
    from detectors.hf import resolve_model_dir
    from detectors.owlv2 import OWLV2_SPEC, Owlv2Detector
    from detectors.sam import SAM_SPEC

    with pytest.raises(DetectorError, match="no such directory") as err:
        resolve_model_dir(str(tmp_path / "nope"), OWLV2_SPEC)
    assert "--model DIR" in str(err.value) and "\n" not in str(err.value)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DetectorError, match="no config.json"):
        resolve_model_dir(str(tmp_path / "empty"), SAM_SPEC)
    (tmp_path / "wrong").mkdir()
    (tmp_path / "wrong" / "config.json").write_text('{"model_type": "bert"}')
    with pytest.raises(DetectorError, match="not a owlv2 model"):
        Owlv2Detector(DetectorConfig(model=str(tmp_path / "wrong")))
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "config.json").write_text("{not json")
    with pytest.raises(DetectorError, match="unreadable model config"):
        Owlv2Detector(DetectorConfig(model=str(tmp_path / "broken")))


@pytest.mark.slow
def test_uncached_hub_id_is_refused_at_once(tmp_path):
    # a hub id that is not cached: refused at once (no network), pointing at the download
    t0 = time.monotonic()
    res = _run_python(
        "from detectors.owlv2 import Owlv2Detector\n"
        "from detectors.base import DetectorConfig, DetectorError\n"
        "try:\n"
        "    Owlv2Detector(DetectorConfig())\n"
        "except DetectorError as e:\n"
        "    print(e)\n",
        HF_HUB_CACHE=str(tmp_path / "cache"),
        HF_HUB_OFFLINE="0",
    )
    assert time.monotonic() - t0 < 60
    line = res.stdout.strip()
    assert (
        "google/owlv2-base-patch16-ensemble" in line
        and "not in the local Hugging Face cache" in line
    )
    assert "hf download google/owlv2-base-patch16-ensemble" in line and "\n" not in line


def test_cuda_refused_when_absent():
    torch = pytest.importorskip("torch")
    from detectors.hf import check_device

    assert check_device("CPU") == "cpu"
    with pytest.raises(DetectorError, match="expected cpu or cuda"):
        check_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(DetectorError, match="CUDA is not available"):
            check_device("cuda")
