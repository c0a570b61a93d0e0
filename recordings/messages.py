"""Format-neutral messages: every reader (ROS 2, ROS 1, Foxglove) turns its messages
into these, and one assembler pairs them into `Frame`s."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recordings import images


@dataclass(frozen=True)
class ImageMsg:
    """A raw (`format` = encoding) or compressed (`compressed=True`, `format` = the
    CompressedImage format string) image, decoded only when a frame needs it."""

    stamp_ns: int
    frame_id: str
    format: str
    data: bytes
    compressed: bool = False
    width: int = 0
    height: int = 0
    step: int = 0
    bigendian: bool = False

    def color(self) -> np.ndarray:
        if self.compressed:
            return images.decode_compressed_color(self.format, self.data)
        return images.decode_raw_color(
            self.format, self.width, self.height, self.step, self.data, self.bigendian
        )

    def depth(self) -> np.ndarray:
        if self.compressed:
            return images.decode_compressed_depth(self.format, self.data)
        return images.decode_raw_depth(
            self.format, self.width, self.height, self.step, self.data, self.bigendian
        )

    def raw(self) -> np.ndarray:
        """The undecoded pixel values (e.g. an instance-id image)."""
        if self.compressed:
            return images._imdecode(self.data)
        return images.raw_to_array(
            self.format, self.width, self.height, self.step, self.data, self.bigendian
        )


@dataclass(frozen=True)
class InfoMsg:
    """Pinhole intrinsics (CameraInfo / CameraCalibration)."""

    stamp_ns: int
    frame_id: str
    K: np.ndarray
    width: int
    height: int


@dataclass(frozen=True)
class Transform:
    parent: str
    child: str
    stamp_ns: int
    T_parent_child: np.ndarray


@dataclass(frozen=True)
class TfMsg:
    transforms: tuple[Transform, ...]
    static: bool


@dataclass(frozen=True)
class TextMsg:
    """A JSON/string payload (our ground-truth object list)."""

    stamp_ns: int
    text: str


def stamp_ns(sec: int, nsec: int) -> int:
    return int(sec) * 1_000_000_000 + int(nsec)


def K_from_flat(k) -> np.ndarray:
    K = np.asarray(k, np.float64).reshape(-1)
    if K.size != 9 or not np.any(K):
        return np.zeros((3, 3))
    return K.reshape(3, 3)
