"""Object detectors behind one protocol, found through the `iw.detectors` entry points."""

from detectors.base import Detection, Detector, DetectorError
from detectors.registry import available_detectors, load_detector

__all__ = ["Detection", "Detector", "DetectorError", "available_detectors", "load_detector"]
