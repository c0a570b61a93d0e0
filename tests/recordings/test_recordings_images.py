"""Pixel decoding: raw encodings with padding and byte order, compressedDepth forms."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from recordings import RecordingError
from recordings import images as im


def test_raw_depth_padding_and_big_endian():
    mm = np.arange(12, dtype=np.uint16).reshape(3, 4) * 100
    padded = np.zeros((3, 10), np.uint8)
    padded[:, :8] = mm.view(np.uint8)
    d = im.decode_raw_depth("16UC1", 4, 3, 10, padded.tobytes())
    np.testing.assert_allclose(d, mm / 1000.0, atol=1e-7)
    be = mm.astype(">u2").tobytes()
    np.testing.assert_allclose(
        im.decode_raw_depth("16UC1", 4, 3, 8, be, bigendian=True), mm / 1000.0, atol=1e-7
    )
    f = np.array([[0.5, np.nan], [np.inf, -1.0]], np.float32)
    np.testing.assert_array_equal(
        im.decode_raw_depth("32FC1", 2, 2, 8, f.tobytes()), [[0.5, 0], [0, 0]]
    )


def test_raw_errors():
    with pytest.raises(RecordingError, match="too short"):
        im.decode_raw_color("rgb8", 4, 4, 12, b"\x00" * 10)
    with pytest.raises(RecordingError, match="unsupported raw image encoding"):
        im.decode_raw_color("bayer_rggb8", 4, 4, 4, b"\x00" * 16)
    with pytest.raises(RecordingError, match="expected 16UC1"):
        im.decode_raw_depth("rgb8", 1, 1, 3, b"\x00" * 3)


def test_yuv422_is_decoded():
    """UYVY with neutral chroma decodes to grey with the luma's ordering."""
    y = np.array([[60, 60, 200, 200]] * 2, np.uint8)
    uyvy = np.zeros((2, 8), np.uint8)
    uyvy[:, 0::2] = 128  # U and V
    uyvy[:, 1::2] = y
    out = im.decode_raw_color("yuv422", 4, 2, 8, uyvy.tobytes())
    assert out.shape == (2, 4, 3)
    assert np.abs(out.astype(int) - out[..., :1].astype(int)).max() <= 2  # grey
    assert out[0, 0, 0] + 100 < out[0, 3, 0]


def test_compressed_depth_forms_match_image_transport_layout():
    depth = np.array([[0.0, 0.5], [1.234, 4.0]], np.float32)
    p16 = im.encode_compressed_depth_16(depth)
    assert struct.unpack_from("<iff", p16) == (0, 0.0, 0.0)
    png = cv2.imdecode(np.frombuffer(p16[12:], np.uint8), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(png, [[0, 500], [1234, 4000]])
    np.testing.assert_allclose(
        im.decode_compressed_depth("16UC1; compressedDepth png", p16), depth, atol=1e-6
    )
    p32 = im.encode_compressed_depth_32(depth)
    _, a, b = struct.unpack_from("<iff", p32)
    assert a == pytest.approx(100 * 101) and b == pytest.approx(1 - 100 * 101 / 10.0)
    back = im.decode_compressed_depth("32FC1; compressedDepth", p32)
    assert back[0, 0] == 0
    np.testing.assert_allclose(back[depth > 0], depth[depth > 0], rtol=2e-3)
    with pytest.raises(RecordingError, match="RVL"):
        im.decode_compressed_depth("16UC1; compressedDepth rvl", p16)
    with pytest.raises(RecordingError, match="corrupt or truncated"):
        im.decode_compressed_depth("16UC1; compressedDepth png", p16[:30])
