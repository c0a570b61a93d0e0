"""check_writable: bad output paths fail early with one line, and nothing is created."""

from __future__ import annotations

import os

import pytest

from pipeline.errors import PipelineError
from pipeline.sinks import AnnotationSink, McapSink, RerunSink, check_writable


def test_writable_paths(tmp_path) -> None:
    assert check_writable(tmp_path / "a.jsonl") == tmp_path / "a.jsonl"
    nested = tmp_path / "x" / "y" / "out.mcap"
    check_writable(nested)
    assert not (tmp_path / "x").exists()  # the check creates nothing
    existing = tmp_path / "old.rrd"
    existing.write_bytes(b"keep")
    check_writable(existing)
    assert existing.read_bytes() == b"keep"  # and truncates nothing


@pytest.mark.parametrize("sink", [RerunSink, McapSink, AnnotationSink])
def test_parent_is_a_file(tmp_path, sink) -> None:
    blocker = tmp_path / "notes.txt"
    blocker.write_text("x")
    with pytest.raises(PipelineError, match=r"notes.txt is not a folder") as info:
        sink(blocker / "sub" / "out.file")
    assert "\n" not in str(info.value)


def test_path_is_a_folder(tmp_path) -> None:
    with pytest.raises(PipelineError, match="is a folder"):
        check_writable(tmp_path)


def test_empty_path() -> None:
    with pytest.raises(PipelineError, match="empty"):
        check_writable("")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write to read-only folders")
def test_read_only_folder(tmp_path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(PipelineError, match="not writable"):
            check_writable(ro / "out.jsonl")
    finally:
        ro.chmod(0o700)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")
def test_unwritable_system_folder() -> None:
    # /proc refuses new files even for root: a real "cannot write here" case.
    with pytest.raises(PipelineError, match="not writable"):
        check_writable("/proc/self/iw-out.jsonl")
