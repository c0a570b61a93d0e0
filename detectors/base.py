"""The `Detector` protocol and the `Detection` value every back-end returns."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from recordings.frame import Frame


class DetectorError(ValueError):
    """A detector cannot be built or run (missing model, bad option)."""


@dataclass(frozen=True)
class Detection:
    """One detected object in image space.

    `label` is a category name (`mug`, `bowl`, ... or `unknown`), `box_xyxy` pixel
    corners (4,) float32, `mask` HxW bool. `prompt` is the text that found it, if any.
    """

    label: str
    score: float
    box_xyxy: np.ndarray
    mask: np.ndarray
    prompt: str | None = None


@runtime_checkable
class Detector(Protocol):
    """Anything with `name` and `detect(frame) -> list[Detection]`.

    Back-ends are constructed as `cls(config)` where `config` is a `DetectorConfig`;
    `detect_batch` is optional (the pipeline falls back to calling `detect`).
    """

    name: str

    def detect(self, frame: Frame) -> list[Detection]: ...


@dataclass(frozen=True)
class DetectorConfig:
    """Options every back-end receives; back-ends ignore what they do not use."""

    categories: tuple[str, ...] = ("mug", "bowl", "bottle", "box")
    device: str = "cpu"
    seed: int = 0
    model: str | None = None
    sam_model: str | None = None
    prompts: tuple[str, ...] = ()
    score_threshold: float | None = None
    options: tuple[tuple[str, str], ...] = ()


def boxes_from_masks(masks: Sequence[np.ndarray]) -> np.ndarray:
    """Tight (x0, y0, x1, y1) boxes of boolean masks, (M, 4) float32."""
    out = np.zeros((len(masks), 4), dtype=np.float32)
    for i, m in enumerate(masks):
        ys, xs = np.nonzero(m)
        if len(xs):
            out[i] = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    return out
