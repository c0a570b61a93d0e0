"""Topic discovery on the names real drivers use."""

from __future__ import annotations

import pytest

from recordings import RecordingError
from recordings.topics import IMAGE, INFO, TF, discover


def test_realsense2_camera_ros2_names():
    kinds = {
        "/camera/camera/color/image_raw": IMAGE,
        "/camera/camera/color/image_raw/compressed": IMAGE,
        "/camera/camera/depth/image_rect_raw": IMAGE,
        "/camera/camera/aligned_depth_to_color/image_raw": IMAGE,
        "/camera/camera/color/camera_info": INFO,
        "/camera/camera/depth/camera_info": INFO,
        "/camera/camera/aligned_depth_to_color/camera_info": INFO,
        "/tf_static": TF,
    }
    cam = discover(kinds, "x")
    assert cam.color == "/camera/camera/color/image_raw"
    assert cam.depth == "/camera/camera/aligned_depth_to_color/image_raw"
    assert cam.info == "/camera/camera/color/camera_info"
    assert cam.depth_info == "/camera/camera/aligned_depth_to_color/camera_info"


def test_realsense_viewer_bag_names():
    kinds = {
        "/device_0/sensor_1/Color_0/image/data": IMAGE,
        "/device_0/sensor_0/Depth_0/image/data": IMAGE,
        "/device_0/sensor_1/Color_0/info/camera_info": INFO,
        "/device_0/sensor_0/Depth_0/info/camera_info": INFO,
    }
    cam = discover(kinds, "x")
    assert cam.color == "/device_0/sensor_1/Color_0/image/data"
    assert cam.depth == "/device_0/sensor_0/Depth_0/image/data"
    assert cam.info == "/device_0/sensor_1/Color_0/info/camera_info"
    assert cam.depth_info == "/device_0/sensor_0/Depth_0/info/camera_info"


def test_ground_truth_topics_are_not_images_to_pick():
    kinds = {"/iw/ground_truth/instance_mask": IMAGE, "/cam/rgb": IMAGE}
    with pytest.raises(RecordingError, match="no depth image topic"):
        discover(kinds, "file.mcap")
