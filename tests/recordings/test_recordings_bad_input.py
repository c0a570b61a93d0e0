"""Bad recordings: truncated and corrupt MCAP, no depth / intrinsics / topics — each a
one-line `RecordingError` naming the file, complete frames before damage still read."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.cli import main
from recordings import RecordingError, open_recording, write_ros2_mcap


def _read_until_error(path):
    got = []
    with pytest.raises(RecordingError) as e:
        for f in open_recording(path):
            got.append(f)
    return got, str(e.value)


@pytest.mark.parametrize("fraction", [0.5, 0.85])
def test_truncated_mcap_yields_complete_frames_then_fails(tmp_path, frame_factory, fraction):
    frames = frame_factory(6)
    path = write_ros2_mcap(tmp_path / "full.mcap", frames, chunk_size=4096)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    with open_recording(cut) as rec:
        assert rec.info().truncated
    got, msg = _read_until_error(cut)
    assert str(cut) in msg and "\n" not in msg
    assert 1 <= len(got) < 6
    for a, b in zip(frames, got, strict=False):
        np.testing.assert_array_equal(b.color, a.color)
        np.testing.assert_allclose(b.depth, a.depth, atol=1e-6)
        assert b.ground_truth is not None


def test_corrupt_mcap_chunk(tmp_path, frame_factory):
    frames = frame_factory(6)
    path = write_ros2_mcap(tmp_path / "c.mcap", frames, chunk_size=4096)
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = b"\xff" * 64
    path.write_bytes(bytes(data))
    got, msg = _read_until_error(path)
    assert str(path) in msg and "\n" not in msg
    assert len(got) < 6


@pytest.mark.parametrize(
    "content, match",
    [
        (b"", "not an MCAP"),
        (b"hello world, not a log", "not an MCAP"),
        (b"\x89MCAP0\r\n", "no topics"),
    ],
)
def test_garbage_files(tmp_path, content, match):
    p = tmp_path / "x.mcap"
    p.write_bytes(content)
    with pytest.raises(RecordingError, match=match) as e:
        list(open_recording(p))
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_no_matching_topics(tmp_path, frame_factory):
    frames = frame_factory(2)
    path = write_ros2_mcap(tmp_path / "a.mcap", frames, prefix="/x/y")
    rec = open_recording(path)  # found by the name heuristics
    assert rec.cameras[0].color == "/x/y/color/image_raw"
    with pytest.raises(RecordingError, match="--color-topic /nope is not an image topic"):
        open_recording(path, color_topic="/nope")


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(FileNotFoundError):
        open_recording(tmp_path / "none.mcap")
    p = tmp_path / "notes.txt"
    p.write_text("hi")
    with pytest.raises(RecordingError, match="unknown recording format"):
        open_recording(p)
    with pytest.raises(RecordingError, match="--every must be >= 1"):
        open_recording(p, every=0)


def test_cli_prints_one_line_and_exit_2(tmp_path, frame_factory, capsys):
    frames = frame_factory(4)
    path = write_ros2_mcap(tmp_path / "full.mcap", frames, chunk_size=4096)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:200])
    assert main(["info", str(tmp_path / "absent.mcap")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("iw: error:") and "absent.mcap" in err and "\n" not in err
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"not a bag")
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "bad.bag" in err and "\n" not in err


def test_corrupt_png_in_mcap(tmp_path, frame_factory, rewrite_mcap):
    frames = frame_factory(4)
    path = write_ros2_mcap(tmp_path / "c.mcap", frames, compressed=True)

    def cut_third_png(topic, k, msg):
        if topic.endswith("/compressed") and k == 2:
            msg.data = msg.data[: len(msg.data) // 3]

    rewrite_mcap(path, tmp_path / "badpng.mcap", cut_third_png)
    got, msg = _read_until_error(tmp_path / "badpng.mcap")
    assert len(got) == 2
    assert "badpng.mcap" in msg and "corrupt or truncated compressed image" in msg
    assert "/camera/camera/color/image_raw/compressed" in msg and "\n" not in msg


def test_rosbag2_folder_without_metadata(tmp_path, frame_factory):
    """A crashed `ros2 bag record` leaves the MCAP files but no metadata.yaml."""
    frames = frame_factory(3)
    bag = write_ros2_mcap(tmp_path / "bag", frames)
    (bag / "metadata.yaml").unlink()
    got = list(open_recording(bag))
    assert len(got) == 3 and got[0].ground_truth is not None
    (tmp_path / "sq").mkdir()
    (tmp_path / "sq" / "x_0.db3").write_bytes(b"")
    with pytest.raises(RecordingError, match="reindex"):
        open_recording(tmp_path / "sq")
