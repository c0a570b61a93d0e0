"""Choosing colour / depth / camera-info topics: realsense2_camera's names first, then
name heuristics; every choice can be overridden."""

from __future__ import annotations

import posixpath
from dataclasses import dataclass

from recordings.errors import RecordingError

# Topic kinds the readers report.
IMAGE, INFO, TF, TEXT, OTHER = "image", "info", "tf", "text", "other"

GT_MASK_TOPIC = "/iw/ground_truth/instance_mask"
GT_OBJECTS_TOPIC = "/iw/ground_truth/objects"

_RS_PREFIXES = ("/camera/camera", "/camera")
COLOR_CANDIDATES = tuple(
    f"{p}/color/image_raw{s}" for p in _RS_PREFIXES for s in ("", "/compressed")
) + ("/camera/color/image", "/color/image_raw", "/color")
DEPTH_CANDIDATES = tuple(
    f"{p}/aligned_depth_to_color/image_raw{s}"
    for p in _RS_PREFIXES
    for s in ("", "/compressedDepth", "/compressed")
) + ("/camera/depth/image", "/depth/image_raw", "/depth")


@dataclass(frozen=True)
class CameraTopics:
    """One camera's topics; `depth_info` is only needed to align unregistered depth."""

    color: str
    depth: str
    info: str | None
    depth_info: str | None = None


def _image_base(topic: str) -> str:
    for suffix in ("/compressedDepth", "/compressed"):
        if topic.endswith(suffix):
            topic = topic[: -len(suffix)]
    return posixpath.dirname(topic)


def _sibling_info(image_topic: str, infos: list[str]) -> str | None:
    base = _image_base(image_topic)
    for name in (f"{base}/camera_info", f"{base}/calibration", f"{base}/camera_calibration"):
        if name in infos:
            return name
    same_dir = [t for t in infos if posixpath.dirname(t) == base]
    if len(same_dir) == 1:
        return same_dir[0]
    # RealSense Viewer bags: /device_0/sensor_1/Color_0/{image/data, info/camera_info}
    stream = posixpath.dirname(base)
    if stream not in ("", "/"):
        under = [t for t in infos if t.startswith(stream + "/")]
        if len(under) == 1:
            return under[0]
    return None


def _is_depthish(topic: str) -> bool:
    t = topic.lower()
    return "depth" in t or "disparity" in t


def _pick(candidates: tuple[str, ...], images: list[str], want_depth: bool) -> str | None:
    for c in candidates:
        if c in images:
            return c
    if want_depth:
        for key in ("aligned_depth_to_color", "aligned", "depth"):
            hits = [t for t in images if key in t.lower() and _is_depthish(t)]
            if hits:
                return sorted(hits, key=len)[0]
        return None
    others = [t for t in images if not _is_depthish(t)]
    for key in ("color", "rgb", "image"):
        hits = [t for t in others if key in t.lower()]
        if hits:
            return sorted(hits, key=len)[0]
    return others[0] if len(others) == 1 else None


def discover(
    kinds: dict[str, str],
    source: str,
    color_topic: str | None = None,
    depth_topic: str | None = None,
    info_topic: str | None = None,
) -> CameraTopics:
    """The camera topics of a log whose topics are `kinds` (topic -> kind)."""
    images = sorted(t for t, k in kinds.items() if k == IMAGE and not t.startswith("/iw/"))
    infos = sorted(t for t, k in kinds.items() if k == INFO)
    listing = ", ".join(sorted(kinds)) or "none"
    for given, kind, flag in (
        (color_topic, IMAGE, "--color-topic"),
        (depth_topic, IMAGE, "--depth-topic"),
        (info_topic, INFO, "--info-topic"),
    ):
        if given is not None and kinds.get(given) != kind:
            raise RecordingError(
                f"{source}: {flag} {given} is not a{'n image' if kind == IMAGE else ' camera-info'}"
                f" topic in this log (topics: {listing})"
            )
    color = color_topic or _pick(COLOR_CANDIDATES, images, want_depth=False)
    if color is None:
        raise RecordingError(
            f"{source}: no colour image topic found (topics: {listing}); pass --color-topic"
        )
    depth = depth_topic or _pick(DEPTH_CANDIDATES, [t for t in images if t != color], True)
    if depth is None:
        raise RecordingError(
            f"{source}: no depth image topic found (topics: {listing}); pass --depth-topic"
        )
    info = info_topic or _sibling_info(color, infos)
    if info is None and not info_topic:
        colorish = [t for t in infos if "color" in t.lower() or "rgb" in t.lower()]
        info = colorish[0] if colorish else (infos[0] if len(infos) == 1 else None)
    depth_info = _sibling_info(depth, infos)
    if depth_info == info:
        depth_info = None
    return CameraTopics(color, depth, info, depth_info)


def camera_from_triple(
    kinds: dict[str, str], source: str, triple: tuple[str, ...] | list[str]
) -> CameraTopics:
    """A camera given as (colour, depth[, info]) topics, validated against the log."""
    if len(triple) not in (2, 3):
        raise RecordingError(f"{source}: a camera is COLOR,DEPTH[,INFO] topics, got {triple}")
    info = triple[2] if len(triple) == 3 else None
    cam = discover(kinds, source, triple[0], triple[1], info)
    return cam
