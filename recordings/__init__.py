"""Reading and writing RGB-D recordings as streams of `Frame`s."""

from recordings.errors import RecordingError
from recordings.frame import Frame, GroundTruth
from recordings.recording import Recording, RecordingInfo, open_recording
from recordings.writers import write_foxglove_mcap, write_ros2_mcap

__all__ = [
    "Frame",
    "GroundTruth",
    "Recording",
    "RecordingError",
    "RecordingInfo",
    "open_recording",
    "write_foxglove_mcap",
    "write_ros2_mcap",
]
