"""Errors raised for bad recordings; the CLI prints them as one line and exits 2."""


class RecordingError(ValueError):
    """A recording is missing, malformed, truncated or lacks what is needed."""
