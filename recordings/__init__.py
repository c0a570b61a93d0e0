"""Reading and writing RGB-D recordings as streams of `Frame`s."""

from recordings.errors import RecordingError
from recordings.frame import Frame, GroundTruth

__all__ = ["Frame", "GroundTruth", "RecordingError"]
