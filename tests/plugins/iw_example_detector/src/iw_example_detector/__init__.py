"""An example `iw` detector plug-in: connected bright image regions become detections.

Only the public protocol is used: `detectors.base.Detection`, `DetectorConfig` and the
`Frame` handed to `detect`. Options come as strings in `config.options`.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from detectors.base import Detection, DetectorConfig, DetectorError, boxes_from_masks


class BrightRegionDetector:
    """Regions whose mean RGB is above `min_brightness`, at least `min_area` pixels."""

    name = "example-bright"

    def __init__(self, config: DetectorConfig) -> None:
        opts = dict(config.options)
        try:
            self.min_brightness = float(opts.get("min_brightness", 170))
            self.min_area = int(opts.get("min_area", 50))
        except ValueError as exc:
            raise DetectorError(f"example-bright: bad option ({exc})") from exc
        self.label = config.categories[0] if config.categories else "unknown"

    def detect(self, frame) -> list[Detection]:
        """One detection per bright connected region with valid depth."""
        bright = np.asarray(frame.color, np.float32).mean(axis=2) > self.min_brightness
        bright &= np.asarray(frame.depth) > 0
        labels, n = ndimage.label(bright)
        out = []
        for k in range(1, n + 1):
            mask = labels == k
            area = int(mask.sum())
            if area < self.min_area:
                continue
            box = boxes_from_masks([mask])[0]
            out.append(Detection(self.label, min(1.0, area / 1000.0), box, mask))
        return out
