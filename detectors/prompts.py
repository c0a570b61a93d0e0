"""Text prompts → category models, and the post-processing every open-vocabulary back-end shares.

A prompt list is written `"mug,cup,plate=bowl,bottle@0.3"`: each item is a text prompt,
optionally `=category` (which category model its detections are fitted with) and
`@threshold` (its own score threshold). Without `=`, a prompt that is a category maps to
itself, a known synonym maps through `DEFAULT_SYNONYMS` (`cup→mug`, `plate→bowl`, ...), and
anything else becomes `unknown` (detected and logged, not fitted).

Post-processing, pure numpy so that it is testable on controlled model outputs:
best prompt per query → per-prompt threshold → non-maximum suppression across prompts →
(after SAM) mask erosion and a minimum mask area.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from detectors.base import DetectorError

UNKNOWN = "unknown"

# Everyday words a user may prompt with, and the category model that fits them best.
DEFAULT_SYNONYMS: dict[str, str] = {
    "cup": "mug",
    "coffee mug": "mug",
    "coffee cup": "mug",
    "teacup": "mug",
    "plate": "bowl",
    "dish": "bowl",
    "salad bowl": "bowl",
    "water bottle": "bottle",
    "wine bottle": "bottle",
    "can": "bottle",
    "jar": "bottle",
    "carton": "box",
    "package": "box",
    "cardboard box": "box",
    "book": "box",
    "mug tree": "tree",
    "mug stand": "tree",
    "mug rack": "rack",
    "cup rack": "rack",
}


@dataclass(frozen=True)
class PromptSpec:
    """One text prompt, the category its detections become, and its own threshold (or None)."""

    text: str
    category: str
    threshold: float | None = None


@dataclass(frozen=True)
class PostprocessConfig:
    """Shared open-vocabulary post-processing knobs (pixels, IoU in [0, 1])."""

    score_threshold: float = 0.1
    nms_iou: float = 0.5
    min_mask_area: int = 150
    erode_px: int = 2
    max_detections: int = 50
    box_margin: float = 0.1  # masks are clipped to their box grown by this fraction; < 0: off


@dataclass(frozen=True)
class Candidate:
    """A box that survived thresholds and NMS, before masks: pixel xyxy, score, prompt index."""

    box_xyxy: np.ndarray  # (4,) float32
    score: float
    prompt_index: int


def map_prompt(text: str, categories: Sequence[str], synonyms: dict[str, str] | None = None) -> str:
    """Category model for a prompt without an explicit `=category`."""
    key = " ".join(text.lower().split())
    if key in categories:
        return key
    target = (DEFAULT_SYNONYMS if synonyms is None else synonyms).get(key)
    if target is not None and target in categories:
        return target
    return UNKNOWN


def parse_prompts(
    spec: str | Sequence[str], categories: Sequence[str], synonyms: dict[str, str] | None = None
) -> tuple[PromptSpec, ...]:
    """Parse `"mug,cup,plate=bowl,bottle@0.3"` (or a list of such items) into PromptSpecs.

    An explicit `=category` must name one of `categories` (or `unknown`).
    """
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out: list[PromptSpec] = []
    seen: set[str] = set()
    for raw in items:
        item = raw.strip()
        if not item:
            continue
        threshold = None
        if "@" in item:
            item, thr = item.rsplit("@", 1)
            try:
                threshold = float(thr)
            except ValueError:
                raise DetectorError(
                    f"prompt {raw.strip()!r}: threshold {thr!r} is not a number"
                ) from None
            if not 0.0 <= threshold <= 1.0:
                raise DetectorError(f"prompt {raw.strip()!r}: threshold must be in [0, 1]")
        category = None
        if "=" in item:
            item, category = (s.strip() for s in item.split("=", 1))
            if category != UNKNOWN and category not in categories:
                raise DetectorError(
                    f"prompt {raw.strip()!r}: category {category!r} is not one of "
                    f"{', '.join(categories)} (or {UNKNOWN})"
                )
        # Dots separate phrases in Grounding DINO's text, so a prompt cannot hold one.
        text = " ".join(item.lower().replace(".", " ").split())
        if not text:
            raise DetectorError(f"prompt {raw.strip()!r} has no text")
        if text in seen:
            continue
        seen.add(text)
        out.append(PromptSpec(text, category or map_prompt(text, categories, synonyms), threshold))
    if not out:
        raise DetectorError("no prompts given (e.g. --prompts 'mug,cup,bowl,plate=bowl')")
    return tuple(out)


def default_prompts(categories: Sequence[str]) -> tuple[PromptSpec, ...]:
    """Each category name as a prompt, plus the synonyms that map to one of the categories."""
    names = [c for c in categories if c != UNKNOWN]
    names += [s for s, c in DEFAULT_SYNONYMS.items() if c in categories and " " not in s]
    return parse_prompts(names, categories)


def postprocess_config(
    options: Sequence[tuple[str, str]], default_threshold: float
) -> PostprocessConfig:
    """PostprocessConfig from `DetectorConfig.options` (`nms_iou`, `min_mask_area`, `erode_px`,
    `max_detections`, `score_threshold`); unknown keys are left for the back-end."""
    base = PostprocessConfig(score_threshold=default_threshold)
    kinds = {
        "score_threshold": float,
        "nms_iou": float,
        "min_mask_area": int,
        "erode_px": int,
        "max_detections": int,
        "box_margin": float,
    }
    values: dict[str, float | int] = {}
    for key, value in options:
        if key in kinds:
            try:
                values[key] = kinds[key](value)
            except ValueError:
                raise DetectorError(f"detector option {key}={value!r}: not a number") from None
    cfg = PostprocessConfig(**{**base.__dict__, **values})
    if not 0.0 < cfg.nms_iou <= 1.0:
        raise DetectorError(f"detector option nms_iou={cfg.nms_iou}: must be in (0, 1]")
    if cfg.min_mask_area < 0 or cfg.erode_px < 0 or cfg.max_detections < 1:
        raise DetectorError(
            "detector options min_mask_area/erode_px must be >= 0, max_detections >= 1"
        )
    return cfg


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (N, 4) and (M, 4) xyxy boxes, (N, M)."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(axis=2)
    area_a = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(axis=1)
    area_b = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, best score first.

    Hand-written because torchvision (whose `nms` we would use) does not install beside the
    CPU torch here; a few dozen boxes per frame make the O(N²) numpy version instant.
    """
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    keep: list[int] = []
    suppressed = np.zeros(len(order), dtype=bool)
    ious = box_iou(boxes, boxes)
    for rank, i in enumerate(order):
        if suppressed[rank]:
            continue
        keep.append(int(i))
        suppressed[rank + 1 :] |= ious[i, order[rank + 1 :]] > iou
    return np.asarray(keep, dtype=np.int64)


def select_candidates(
    scores: np.ndarray,
    boxes_xyxy: np.ndarray,
    prompts: Sequence[PromptSpec],
    config: PostprocessConfig,
    image_size: tuple[int, int],
) -> list[Candidate]:
    """Boxes worth segmenting, from per-query, per-prompt scores.

    `scores` (Q, P) in [0, 1] (one column per prompt), `boxes_xyxy` (Q, 4) pixels,
    `image_size` (H, W). Each query keeps its best prompt; it survives when its score
    reaches that prompt's threshold (or the default); boxes are clipped to the image,
    empty ones dropped, then NMS runs across all prompts and the best `max_detections`
    remain.
    """
    scores = np.asarray(scores, np.float64)
    if scores.ndim != 2 or scores.shape[1] != len(prompts):
        raise ValueError(f"scores shape {scores.shape} does not match {len(prompts)} prompts")
    if scores.shape[0] == 0:
        return []
    h, w = image_size
    best = scores.argmax(axis=1)
    best_score = scores[np.arange(len(scores)), best]
    thresholds = np.array(
        [config.score_threshold if p.threshold is None else p.threshold for p in prompts]
    )
    boxes = np.asarray(boxes_xyxy, np.float64).reshape(-1, 4).copy()
    boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
    boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
    nonempty = (boxes[:, 2] - boxes[:, 0] >= 1) & (boxes[:, 3] - boxes[:, 1] >= 1)
    ok = np.nonzero((best_score >= thresholds[best]) & nonempty)[0]
    if len(ok) == 0:
        return []
    kept = ok[nms(boxes[ok], best_score[ok], config.nms_iou)][: config.max_detections]
    return [
        Candidate(boxes[i].astype(np.float32), float(best_score[i]), int(best[i])) for i in kept
    ]


def erode_mask(mask: np.ndarray, px: int) -> np.ndarray:
    """Mask shrunk by `px` pixels (3x3 cross steps), so edge pixels don't pull in background."""
    mask = np.asarray(mask, dtype=bool)
    if px <= 0 or not mask.any():
        return mask
    import cv2

    kernel = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    return cv2.erode(mask.astype(np.uint8), kernel, iterations=int(px)).astype(bool)


def finish_mask(
    mask: np.ndarray, config: PostprocessConfig, box_xyxy: np.ndarray | None = None
) -> np.ndarray | None:
    """Mask clipped to its (grown) box and eroded; None when under `min_mask_area` pixels.

    SAM sometimes leaks past the prompt box onto the table or a neighbour; the box is the
    detector's claim about the object's extent, so pixels well outside it are dropped.
    """
    mask = np.asarray(mask, dtype=bool)
    if box_xyxy is not None and config.box_margin >= 0:
        x0, y0, x1, y1 = np.asarray(box_xyxy, np.float64)
        mx, my = (x1 - x0) * config.box_margin, (y1 - y0) * config.box_margin
        mask = mask & box_mask(np.array([x0 - mx, y0 - my, x1 + mx, y1 + my]), mask.shape)
    eroded = erode_mask(mask, config.erode_px)
    if int(eroded.sum()) < max(1, config.min_mask_area):
        return None
    return eroded


def box_mask(box_xyxy: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Filled HxW bool rectangle of a pixel box (the mask used with `--sam-model none`)."""
    h, w = image_size
    x0, y0, x1, y1 = np.asarray(box_xyxy, np.float64)
    m = np.zeros((h, w), dtype=bool)
    m[
        int(np.floor(max(y0, 0))) : int(np.ceil(min(y1, h))),
        int(np.floor(max(x0, 0))) : int(np.ceil(min(x1, w))),
    ] = True
    return m
