"""Detector lookup by name through the `iw.detectors` entry-point group."""

from __future__ import annotations

from importlib.metadata import entry_points

from detectors.base import Detector, DetectorConfig, DetectorError

GROUP = "iw.detectors"


def available_detectors() -> list[str]:
    """Names of every installed detector back-end, built-in and third-party."""
    return sorted({ep.name for ep in entry_points(group=GROUP)})


def load_detector(name: str, config: DetectorConfig | None = None) -> Detector:
    """Build the detector registered as `name` (an `iw.detectors` entry point)."""
    eps = {ep.name: ep for ep in entry_points(group=GROUP)}
    if name not in eps:
        raise DetectorError(
            f"unknown detector {name!r}; installed: {', '.join(sorted(eps)) or 'none'}"
        )
    try:
        cls = eps[name].load()
    except ImportError as exc:
        raise DetectorError(f"detector {name!r} cannot be loaded: {exc}") from exc
    return cls(config or DetectorConfig())
