"""`grounding-dino`: Grounding DINO boxes from text prompts, then SAM masks.

Default weights `IDEA-Research/grounding-dino-tiny` (from the local HF cache or
`--model DIR`). The prompts are joined into one caption (`"mug. cup. plate."`); a box's
score for a prompt is the highest token probability inside that prompt's span.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from detectors.base import DetectorError
from detectors.hf import ModelSpec
from detectors.openvocab import OpenVocabDetector
from detectors.owlv2 import cxcywh_to_xyxy
from detectors.prompts import PromptSpec

GROUNDING_DINO_SPEC = ModelSpec(
    role="grounding-dino",
    default_id="IDEA-Research/grounding-dino-tiny",
    model_types=("grounding-dino",),
    option="--model",
)


def caption(prompts: Sequence[PromptSpec]) -> tuple[str, list[tuple[int, int]]]:
    """The caption Grounding DINO reads and each prompt's character span in it."""
    spans, pos, parts = [], 0, []
    for p in prompts:
        spans.append((pos, pos + len(p.text)))
        parts.append(p.text + ".")
        pos += len(p.text) + 2
    return " ".join(parts), spans


def span_matrix(offsets: Sequence[tuple[int, int]], spans: Sequence[tuple[int, int]]) -> np.ndarray:
    """(P, T) bool: token t belongs to prompt p (special tokens have empty offsets)."""
    m = np.zeros((len(spans), len(offsets)), dtype=bool)
    for t, (a, b) in enumerate(offsets):
        if b <= a:
            continue
        for p, (s, e) in enumerate(spans):
            if a < e and b > s:
                m[p, t] = True
    return m


def prompt_scores(token_probs: np.ndarray, spans: np.ndarray) -> np.ndarray:
    """(Q, T) token probabilities → (Q, P) prompt scores: max over each prompt's tokens."""
    probs = np.asarray(token_probs, np.float64)[:, : spans.shape[1]]
    masked = np.where(spans[None, :, :], probs[:, None, :], 0.0)
    return masked.max(axis=2) if spans.shape[1] else np.zeros((len(probs), len(spans)))


class GroundingDinoDetector(OpenVocabDetector):
    """Text-prompted Grounding DINO detector followed by SAM."""

    name = "grounding-dino"
    spec = GROUNDING_DINO_SPEC
    default_threshold = 0.35

    def setup(self) -> None:
        """Tokenise the caption once and map tokens to prompts."""
        self.caption, char_spans = caption(self.prompts)
        enc = self.loaded.processor.tokenizer(self.caption, return_offsets_mapping=True)
        self.n_tokens = len(enc["input_ids"])
        max_len = int(getattr(self.loaded.model.config, "max_text_len", self.n_tokens))
        if self.n_tokens > max_len:
            raise DetectorError(
                f"grounding-dino: {len(self.prompts)} prompts make {self.n_tokens} tokens, more "
                f"than the model's {max_len}; use fewer or shorter prompts"
            )
        self.spans = span_matrix(enc["offset_mapping"], char_spans)
        empty = [p.text for p, row in zip(self.prompts, self.spans, strict=True) if not row.any()]
        if empty:
            raise DetectorError(f"grounding-dino: prompts {empty} tokenise to nothing")

    def score_boxes(self, images: Sequence[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Prompt scores (Q, P) and pixel boxes (Q, 4) per image."""
        import torch

        processor, model = self.loaded.processor, self.loaded.model
        inputs = processor(
            images=list(images), text=[self.caption] * len(images), return_tensors="pt"
        )
        if inputs["input_ids"].shape[1] != self.n_tokens:
            raise DetectorError("grounding-dino: the processor tokenised the caption differently")
        inputs = inputs.to(self.loaded.device)
        with torch.inference_mode():
            out = model(**inputs)
        probs = torch.sigmoid(out.logits.float()).cpu().numpy()
        boxes = out.pred_boxes.float().cpu().numpy()
        result = []
        for k, img in enumerate(images):
            h, w = img.shape[:2]
            result.append((prompt_scores(probs[k], self.spans), cxcywh_to_xyxy(boxes[k], (w, h))))
        return result
