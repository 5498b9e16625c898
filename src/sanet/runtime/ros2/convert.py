"""sensor_msgs <-> numpy for the node and the replayer, without importing ROS.

Functions take any object with the message's fields (``encoding``, ``height``,
``width``, ``step``, ``data``, ``is_bigendian``; camera_info's ``k``, ``width``,
``height``), so they are tested without rclpy. The node accepts colour as ``rgb8`` or
``bgr8`` and depth as ``16UC1`` (millimetres) or ``32FC1`` (metres, NaN = no reading,
REP 118); anything else is an :class:`EncodingError` naming the topic's encoding and
the accepted ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np

COLOR_ENCODINGS = ("rgb8", "bgr8")
DEPTH_ENCODINGS = ("16UC1", "32FC1")


class EncodingError(ValueError):
    """An image message the node cannot read (encoding, size or buffer)."""


def _pixels(msg: Any, channels: int, dtype: np.dtype, what: str) -> np.ndarray:
    h, w = int(msg.height), int(msg.width)
    itemsize = np.dtype(dtype).itemsize
    row = w * channels * itemsize
    step = int(msg.step) or row
    buf = bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray, memoryview)) else msg.data
    if h < 1 or w < 1 or step < row or len(buf) < step * h:
        raise EncodingError(
            f"{what}: {w}x{h} {msg.encoding} needs {step * h} bytes with step {step}, "
            f"got {len(buf)} bytes"
        )
    arr = np.frombuffer(buf, np.uint8, count=step * h).reshape(h, step)[:, :row]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    out = np.ascontiguousarray(arr).view(dt).reshape(h, w, channels)
    return out.astype(np.dtype(dtype).newbyteorder("="), copy=False)


def image_to_rgb(msg: Any, what: str = "colour image") -> np.ndarray:
    """``(H, W, 3) uint8`` RGB of an ``rgb8`` or ``bgr8`` image message."""
    if msg.encoding not in COLOR_ENCODINGS:
        raise EncodingError(
            f"{what}: encoding {msg.encoding!r}, expected one of {', '.join(COLOR_ENCODINGS)}"
        )
    img = _pixels(msg, 3, np.uint8, what)
    return np.ascontiguousarray(img[..., ::-1]) if msg.encoding == "bgr8" else img


def image_to_depth(msg: Any, what: str = "depth image") -> np.ndarray:
    """Depth of a ``16UC1`` (mm, returned uint16) or ``32FC1`` (m, returned float32) message."""
    if msg.encoding == "16UC1":
        return _pixels(msg, 1, np.uint16, what)[..., 0]
    if msg.encoding == "32FC1":
        return _pixels(msg, 1, np.float32, what)[..., 0]
    raise EncodingError(
        f"{what}: encoding {msg.encoding!r}, expected one of {', '.join(DEPTH_ENCODINGS)} "
        "(16UC1 in millimetres, 32FC1 in metres)"
    )


def intrinsics(msg: Any, what: str = "camera_info") -> dict[str, float]:
    """``width, height, fx, fy, cx, cy`` of a sensor_msgs/CameraInfo (its K matrix)."""
    k = [float(v) for v in msg.k]
    if len(k) != 9 or k[0] <= 0 or k[4] <= 0:
        raise EncodingError(f"{what}: K must be a 3x3 matrix with fx, fy > 0, got {k}")
    return {
        "width": int(msg.width),
        "height": int(msg.height),
        "fx": k[0],
        "fy": k[4],
        "cx": k[2],
        "cy": k[5],
    }


def image_fields(img: np.ndarray, encoding: str) -> dict[str, Any]:
    """The fields of a sensor_msgs/Image holding ``img`` (for the replayer and tests)."""
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    return {
        "height": h,
        "width": w,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": int(img.strides[0]),
        "data": img.tobytes(),
    }


def encode_color(rgb: np.ndarray, encoding: str) -> dict[str, Any]:
    """Image fields of an RGB frame in ``encoding`` (rgb8, bgr8; mono8 to test a wrong one)."""
    if encoding == "rgb8":
        return image_fields(rgb, encoding)
    if encoding == "bgr8":
        return image_fields(rgb[..., ::-1], encoding)
    if encoding == "mono8":
        return image_fields(rgb.mean(axis=2).astype(np.uint8), encoding)
    raise ValueError(f"colour encoding {encoding!r}: use rgb8, bgr8 or mono8")


def encode_depth(depth_mm: np.ndarray, encoding: str) -> dict[str, Any]:
    """Image fields of a uint16 mm depth frame as 16UC1 (mm), 32FC1 (m, NaN = none) or 8UC1."""
    if encoding == "16UC1":
        return image_fields(depth_mm.astype(np.uint16), encoding)
    if encoding == "32FC1":
        m = depth_mm.astype(np.float32) / 1000.0
        m[depth_mm == 0] = np.nan
        return image_fields(m, encoding)
    if encoding == "8UC1":
        return image_fields((depth_mm // 256).astype(np.uint8), encoding)
    raise ValueError(f"depth encoding {encoding!r}: use 16UC1, 32FC1 or 8UC1")
