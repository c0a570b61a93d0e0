"""Segment Anything: masks from boxes, the second half of every open-vocabulary back-end.

The image encoder runs once per batch of frames; the prompt encoder and mask decoder run
per frame on all of that frame's boxes at once. `--sam-model none` skips SAM and uses the
filled boxes as masks (coarse: the cloud cleaning must then remove the background).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from detectors.hf import LoadedModel, ModelSpec, load_pretrained
from detectors.prompts import box_mask

SAM_SPEC = ModelSpec(
    role="sam",
    default_id="facebook/sam-vit-base",
    model_types=("sam",),
    option="--sam-model",
)

NO_SAM = ("none", "box", "boxes")


class SamSegmenter:
    """Box-prompted SAM, loaded once (offline) from a directory or the local HF cache."""

    def __init__(self, name: str | None = None, device: str = "cpu") -> None:
        self.loaded: LoadedModel | None = None
        if name is None or name.strip().lower() not in NO_SAM:
            self.loaded = load_pretrained(name, SAM_SPEC, auto_model="AutoModel", device=device)

    @property
    def description(self) -> str:
        """Where the masks come from, for logs and benchmark labels."""
        return "boxes (no SAM)" if self.loaded is None else str(self.loaded.path)

    def segment_batch(
        self, images: Sequence[np.ndarray], boxes: Sequence[np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per image: (masks (n, H, W) bool, scores (n,) float32) for its (n, 4) pixel boxes.

        SAM's own IoU prediction is the score; with no SAM the boxes score 1.
        """
        import torch

        sizes = [img.shape[:2] for img in images]
        if self.loaded is None:
            return [
                (
                    np.stack([box_mask(b, hw) for b in bx])
                    if len(bx)
                    else np.zeros((0, *hw), bool),
                    np.ones(len(bx), np.float32),
                )
                for bx, hw in zip(boxes, sizes, strict=True)
            ]
        out: list[tuple[np.ndarray, np.ndarray]] = [
            (np.zeros((0, *hw), bool), np.zeros(0, np.float32)) for hw in sizes
        ]
        todo = [i for i, bx in enumerate(boxes) if len(bx)]
        if not todo:
            return out
        model, processor = self.loaded.model, self.loaded.processor
        inputs = processor(images=[images[i] for i in todo], return_tensors="pt")
        with torch.inference_mode():
            embeddings = model.get_image_embeddings(inputs["pixel_values"].to(self.loaded.device))
            for row, i in enumerate(todo):
                # Boxes go to SAM in the resized input's pixels, as SamProcessor scales them.
                h, w = sizes[i]
                rh, rw = (float(v) for v in inputs["reshaped_input_sizes"][row])
                bx = np.asarray(boxes[i], np.float32).reshape(-1, 4) * np.array(
                    [rw / w, rh / h, rw / w, rh / h], np.float32
                )
                res = model(
                    image_embeddings=embeddings[row : row + 1],
                    input_boxes=torch.from_numpy(bx[None]).to(self.loaded.device),
                    multimask_output=False,
                )
                masks = processor.image_processor.post_process_masks(
                    res.pred_masks.float().cpu(),
                    inputs["original_sizes"][row : row + 1],
                    inputs["reshaped_input_sizes"][row : row + 1],
                )[0]
                out[i] = (
                    masks[:, 0].numpy().astype(bool),
                    res.iou_scores[0, :, 0].float().cpu().numpy().astype(np.float32),
                )
        return out
