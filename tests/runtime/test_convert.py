"""sensor_msgs images to numpy and back, without ROS: encodings, padding, bad buffers."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sanet.runtime.ros2.convert import (
    EncodingError,
    encode_color,
    encode_depth,
    image_to_depth,
    image_to_rgb,
    intrinsics,
)


def msg(**fields):
    return SimpleNamespace(**fields)


def test_round_trips_of_every_accepted_encoding():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (6, 5, 3), dtype=np.uint8)
    depth = rng.integers(0, 9000, (6, 5), dtype=np.uint16)
    depth[0, 0] = 0
    for enc in ("rgb8", "bgr8"):
        np.testing.assert_array_equal(image_to_rgb(msg(**encode_color(rgb, enc))), rgb)
    np.testing.assert_array_equal(image_to_depth(msg(**encode_depth(depth, "16UC1"))), depth)
    metres = image_to_depth(msg(**encode_depth(depth, "32FC1")))
    assert metres.dtype == np.float32 and np.isnan(metres[0, 0])
    np.testing.assert_allclose(metres[depth > 0], depth[depth > 0] / 1000, rtol=1e-6)


def test_row_padding_and_big_endian_are_read():
    depth = np.arange(12, dtype=np.uint16).reshape(3, 4)
    padded = np.zeros((3, 6), np.uint16)
    padded[:, :4] = depth
    m = msg(encoding="16UC1", height=3, width=4, step=12, is_bigendian=0, data=padded.tobytes())
    np.testing.assert_array_equal(image_to_depth(m), depth)
    big = msg(
        encoding="16UC1",
        height=3,
        width=4,
        step=8,
        is_bigendian=1,
        data=depth.astype(">u2").tobytes(),
    )
    np.testing.assert_array_equal(image_to_depth(big), depth)


def test_wrong_encodings_and_short_buffers_are_named():
    rgb = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(EncodingError, match="encoding 'mono8', expected one of rgb8, bgr8"):
        image_to_rgb(msg(**encode_color(rgb, "mono8")), "/cam/color")
    with pytest.raises(EncodingError, match="'8UC1', expected one of 16UC1, 32FC1"):
        image_to_depth(msg(**encode_depth(np.zeros((4, 4), np.uint16), "8UC1")))
    short = {**encode_color(rgb, "rgb8"), "data": b"\0" * 10}
    with pytest.raises(EncodingError, match="needs 48 bytes"):
        image_to_rgb(msg(**short))
    k = msg(k=[500.0, 0, 320, 0, 510.0, 240, 0, 0, 1], width=640, height=480)
    assert intrinsics(k) == {
        "width": 640,
        "height": 480,
        "fx": 500.0,
        "fy": 510.0,
        "cx": 320.0,
        "cy": 240.0,
    }
    with pytest.raises(EncodingError, match="fx, fy > 0"):
        intrinsics(msg(k=[0.0] * 9, width=1, height=1))
