"""The importer's pieces on their own: message decoders, pose tracks, the tf buffer, extents."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from sanet.data.format import DataFormatError
from sanet.data.recordings.bagio import colour_image, depth_image
from sanet.data.recordings.geometry import Extent, parse_extent
from sanet.data.recordings.transforms import (
    PoseTrack,
    TfBuffer,
    matrix_to_quat,
    quat_to_matrix,
    yaw_of,
    yaw_to_quat,
)


def _image(arr: np.ndarray, encoding: str, bigendian: bool = False, pad: int = 0):
    a = arr.astype(arr.dtype.newbyteorder(">" if bigendian else "<"))
    rows = a.reshape(arr.shape[0], -1).view(np.uint8)
    rows = np.pad(rows, ((0, 0), (0, pad)))  # a step longer than the row
    return SimpleNamespace(
        height=arr.shape[0],
        width=arr.shape[1],
        step=rows.shape[1],
        encoding=encoding,
        is_bigendian=int(bigendian),
        data=rows.reshape(-1),
    )


def test_image_decoders_handle_byte_order_padding_and_encodings():
    rng = np.random.default_rng(0)
    d = rng.integers(0, 9000, (5, 7)).astype(np.uint16)
    np.testing.assert_array_equal(depth_image(_image(d, "16UC1", bigendian=True, pad=3), "/d"), d)
    m = (d / 1000.0).astype(np.float32)
    m[0, 0] = np.nan
    want = d.copy()
    want[0, 0] = 0
    np.testing.assert_array_equal(depth_image(_image(m, "32FC1", pad=4), "/d"), want)
    rgb = rng.integers(0, 255, (5, 7, 3)).astype(np.uint8)
    np.testing.assert_array_equal(
        colour_image(_image(rgb[..., ::-1].copy(), "bgr8", pad=2), "/c"), rgb
    )
    rgba = np.concatenate([rgb, np.full((5, 7, 1), 9, np.uint8)], 2)
    np.testing.assert_array_equal(colour_image(_image(rgba, "rgba8"), "/c"), rgb)
    with pytest.raises(
        DataFormatError, match=r"topic /c: colour encoding 'yuv422' is not supported"
    ):
        colour_image(_image(rgb, "yuv422"), "/c")
    short = _image(rgb, "rgb8")
    short.data = short.data[:-10]
    with pytest.raises(DataFormatError, match=r"topic /c: a 7x5 rgb8 image needs 105 bytes"):
        colour_image(short, "/c")


def test_compressed_depth_16_and_32_bit():
    d = np.array([[0, 1000], [2500, 7999]], np.uint16)
    png = cv2.imencode(".png", d)[1].reshape(-1)
    msg = SimpleNamespace(
        format="16UC1; compressedDepth png", data=np.concatenate([np.zeros(12, np.uint8), png])
    )
    np.testing.assert_array_equal(depth_image(msg, "/d"), d)
    a, max_depth = 100.0, 10.0  # image_transport's quantisation: v = a / depth + b
    b = 1 - a / max_depth
    metres = np.array([[0.0, 1.0], [2.5, 8.0]])
    v = np.where(metres > 0, a / np.where(metres > 0, metres, 1) + b, 0).round().astype(np.uint16)
    header = np.frombuffer(struct.pack("<iff", 0, a, b), np.uint8)
    png = cv2.imencode(".png", v)[1].reshape(-1)
    msg = SimpleNamespace(format="32FC1; compressedDepth png", data=np.concatenate([header, png]))
    got = depth_image(msg, "/d")
    quantised = np.where(v > 0, a / (v.astype(float) - b), 0)  # what the encoder kept
    np.testing.assert_array_equal(got, np.rint(quantised * 1000).astype(np.uint16))
    assert got[0, 0] == 0 and abs(int(got[0, 1]) - 1000) <= 1
    with pytest.raises(DataFormatError, match="must use compressedDepth"):
        depth_image(SimpleNamespace(format="jpeg", data=png), "/d")


def test_quaternions_and_pose_track_interpolation():
    R = quat_to_matrix(yaw_to_quat(np.array([0.3, -2.0])))
    np.testing.assert_allclose(yaw_of(R), [0.3, -2.0])
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(R[1])), R[1], atol=1e-12)
    tr = PoseTrack([0.0, 1.0, 3.0], [[0, 0, 0], [1, 0, 0], [1, 2, 0]], yaw_to_quat([0.0, 1.0, 1.0]))
    T, ok = tr.at(np.array([0.5, 1.0, 2.0, 3.005, -1.0]), max_gap=1.5, tolerance=0.01)
    assert ok.tolist() == [True, True, False, True, False]  # 1 -> 3 is a gap of 2 s > 1.5 s
    np.testing.assert_allclose(T[0, :3, 3], [0.5, 0, 0])
    np.testing.assert_allclose(yaw_of(T[0, :3, :3]), 0.5)  # slerp halfway
    np.testing.assert_array_equal(T[1, :3, 3], [1, 0, 0])  # a sample at the stamp, exactly
    with pytest.raises(ValueError, match="strictly increasing"):
        PoseTrack([0.0, 0.0], np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (2, 1)), source="/p")


def test_tf_buffer_composes_chains_through_the_common_ancestor():
    tf = TfBuffer()
    tf.add("world", "odom", 0.0, [1, 0, 0], yaw_to_quat(np.pi / 2), static=True)
    for t in (0.0, 1.0):
        tf.add("odom", "base", t, [t, 0, 0], [0, 0, 0, 1], static=False)
    tf.add("world", "cam", 0.0, [0, 0, 1], [0, 0, 0, 1], static=True)
    T, ok = tf.lookup("world", "base", np.array([0.5]), max_gap=2, tolerance=0.01)
    np.testing.assert_allclose(T[0, :3, 3], [1, 0.5, 0], atol=1e-12)  # odom is turned 90 deg
    T, ok = tf.lookup("cam", "base", np.array([1.0]), max_gap=2, tolerance=0.01)
    np.testing.assert_allclose(T[0, :3, 3], [1, 1, -1], atol=1e-12)
    assert tf.root_of("base") == "world" and ok.all()
    with pytest.raises(ValueError, match="two parents"):
        tf.add("map", "odom", 0.0, [0, 0, 0], [0, 0, 0, 1], static=True)
    tf.add("other", "thing", 0.0, [0, 0, 0], [0, 0, 0, 1], static=True)
    with pytest.raises(ValueError, match="no transform chain between 'world' and 'thing'"):
        tf.lookup("world", "thing", np.array([0.0]), 1, 0.01)


def test_extents_parse_and_reject_nonsense():
    assert parse_extent("cylinder:0.2,0.4,0.1,0.6") == Extent("cylinder", (0.2, 0.4, 0.1, 0.6))
    assert len(Extent("box", (0.1, 0.2, 0.3)).parts(np.eye(4))[0]) == 8
    for bad in ("cylinder:0.2", "cylinder:0.2,0.5,0.1,0.4", "box:1,2", "sphere:1", "box:a,b,c"):
        with pytest.raises(ValueError):
            parse_extent(bad)
