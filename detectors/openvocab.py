"""The shared half of the text-prompted back-ends: prompts → boxes (subclass) → SAM → Detections.

A subclass loads its detector in `__init__` (once per run) and implements `score_boxes`:
per image, per-query scores for every prompt and pixel boxes. Thresholds, NMS across
prompts, SAM, mask erosion and the minimum mask area are the same for every back-end.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from detectors.base import Detection, DetectorConfig, DetectorError
from detectors.hf import LoadedModel, ModelSpec, load_pretrained
from detectors.prompts import (
    PromptSpec,
    default_prompts,
    finish_mask,
    parse_prompts,
    postprocess_config,
    select_candidates,
)
from detectors.sam import SamSegmenter
from recordings.frame import Frame


class OpenVocabDetector:
    """Base of `owlv2` and `grounding-dino`; not registered itself."""

    name = "open-vocabulary"
    spec: ModelSpec
    auto_model = "AutoModelForZeroShotObjectDetection"
    default_threshold = 0.2

    def __init__(self, config: DetectorConfig) -> None:
        self.config = config
        self.prompts: tuple[PromptSpec, ...] = (
            parse_prompts(config.prompts, config.categories)
            if config.prompts
            else default_prompts(config.categories)
        )
        threshold = (
            self.default_threshold if config.score_threshold is None else config.score_threshold
        )
        self.post = postprocess_config(config.options, threshold)
        opts = dict(config.options)
        try:
            self.batch_size = max(1, int(opts.get("batch_size", 4)))
        except ValueError:
            raise DetectorError(f"detector option batch_size={opts['batch_size']!r}") from None
        self.loaded: LoadedModel = load_pretrained(
            config.model, self.spec, auto_model=self.auto_model, device=config.device
        )
        import torch

        torch.manual_seed(config.seed)
        self.sam = SamSegmenter(config.sam_model, config.device)
        self.setup()

    def setup(self) -> None:
        """Per-back-end preparation after loading (tokenising prompts once, ...)."""

    def score_boxes(self, images: Sequence[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per image: (scores (Q, P) in [0, 1], boxes (Q, 4) pixel xyxy)."""
        raise NotImplementedError

    def detect(self, frame: Frame) -> list[Detection]:
        """Detections of one frame (see `detect_batch`)."""
        return self.detect_batch([frame])[0]

    def detect_batch(self, frames: Sequence[Frame]) -> list[list[Detection]]:
        """Detections per frame; the models run on up to `batch_size` frames at once."""
        out: list[list[Detection]] = []
        for start in range(0, len(frames), self.batch_size):
            out.extend(self._detect_chunk(frames[start : start + self.batch_size]))
        return out

    def _detect_chunk(self, frames: Sequence[Frame]) -> list[list[Detection]]:
        images = [np.ascontiguousarray(f.color[..., :3], dtype=np.uint8) for f in frames]
        scored = self.score_boxes(images)
        candidates = [
            select_candidates(s, b, self.prompts, self.post, img.shape[:2])
            for (s, b), img in zip(scored, images, strict=True)
        ]
        boxes = [np.array([c.box_xyxy for c in cs], np.float32).reshape(-1, 4) for cs in candidates]
        segmented = self.sam.segment_batch(images, boxes)
        results: list[list[Detection]] = []
        for cands, (masks, _) in zip(candidates, segmented, strict=True):
            dets = []
            for cand, mask in zip(cands, masks, strict=True):
                final = finish_mask(mask, self.post, cand.box_xyxy)
                if final is None:
                    continue
                prompt = self.prompts[cand.prompt_index]
                dets.append(
                    Detection(prompt.category, cand.score, cand.box_xyxy, final, prompt.text)
                )
            results.append(dets)
        return results
