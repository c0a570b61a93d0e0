"""Where processed frames go: rerun (.rrd / live viewer), MCAP (Foxglove), JSONL annotations.

All sinks follow the `Sink` protocol (`log_frame`, `close`, context manager) and
check their output path at construction (`check_writable`, PipelineError).
"""

from pipeline.sinks.annotations import AnnotationSink, read_annotations
from pipeline.sinks.base import Sink, check_writable
from pipeline.sinks.mcap_readback import read_mcap_messages
from pipeline.sinks.mcap_sink import McapSink
from pipeline.sinks.rerun_sink import RerunSink

__all__ = [
    "AnnotationSink",
    "McapSink",
    "RerunSink",
    "Sink",
    "check_writable",
    "read_annotations",
    "read_mcap_messages",
]
