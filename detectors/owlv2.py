"""`owlv2`: OWLv2 (or OWL-ViT) boxes from text prompts, then SAM masks.

Default weights `google/owlv2-base-patch16-ensemble` (from the local HF cache or
`--model DIR`). OWLv2 pads images to a square before resizing, so its normalised boxes
are relative to the longer side; OWL-ViT resizes without padding.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from detectors.hf import ModelSpec
from detectors.openvocab import OpenVocabDetector

OWLV2_SPEC = ModelSpec(
    role="owlv2",
    default_id="google/owlv2-base-patch16-ensemble",
    model_types=("owlv2", "owlvit"),
    option="--model",
)


def cxcywh_to_xyxy(boxes: np.ndarray, scale_xy: tuple[float, float]) -> np.ndarray:
    """Normalised (cx, cy, w, h) → pixel (x0, y0, x1, y1), scaled by (sx, sy)."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    sx, sy = scale_xy
    xyxy = np.stack(
        [
            b[:, 0] - b[:, 2] / 2,
            b[:, 1] - b[:, 3] / 2,
            b[:, 0] + b[:, 2] / 2,
            b[:, 1] + b[:, 3] / 2,
        ],
        axis=1,
    )
    return (xyxy * np.array([sx, sy, sx, sy])).astype(np.float32)


class Owlv2Detector(OpenVocabDetector):
    """Text-prompted OWLv2 / OWL-ViT detector followed by SAM."""

    name = "owlv2"
    spec = OWLV2_SPEC
    default_threshold = 0.2

    def score_boxes(self, images: Sequence[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Sigmoid class logits (Q, P) and pixel boxes (Q, 4) per image."""
        import torch

        texts = [p.text for p in self.prompts]
        processor, model = self.loaded.processor, self.loaded.model
        inputs = processor(text=[texts] * len(images), images=list(images), return_tensors="pt")
        inputs = inputs.to(self.loaded.device)
        with torch.inference_mode():
            out = model(**inputs)
        scores = torch.sigmoid(out.logits.float()).cpu().numpy()
        boxes = out.pred_boxes.float().cpu().numpy()
        result = []
        for k, img in enumerate(images):
            h, w = img.shape[:2]
            scale = (max(h, w), max(h, w)) if self.loaded.model_type == "owlv2" else (w, h)
            result.append((scores[k], cxcywh_to_xyxy(boxes[k], scale)))
        return result
