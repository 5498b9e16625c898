"""Reading ROS recordings with ``rosbags``: ROS 1 bags, ROS 2 bags (sqlite3, MCAP), MCAP files.

:class:`Bag` opens any of them (a ``.bag`` file, a ROS 2 bag directory with its
``metadata.yaml``, or a bare ``.mcap`` / ``.db3`` file), lists its topics and yields
messages, turning every reader failure (a corrupt chunk, a truncated file, a message
that does not deserialise) into a :class:`~sanet.data.format.DataFormatError` that names
the file and the topic. The decoders below turn messages into what the data set format
stores: colour as ``(H, W, 3)`` uint8 RGB, depth as ``(H, W)`` uint16 millimetres (0 =
invalid), poses as a position and an ``(x, y, z, w)`` quaternion, stamps as integer
nanoseconds (float seconds since 1970 would lose a quarter of a microsecond).
"""

from __future__ import annotations

import contextlib
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sanet.data.format import DataFormatError, depth_to_mm

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM = "geometry_msgs/msg/TransformStamped"
TF = "tf2_msgs/msg/TFMessage"
TF_TYPES = (TF, "tf/msg/tfMessage")  # the second: old ROS 1 tf
IMAGE_TYPES = (IMAGE, COMPRESSED)
POSE_TYPES = (ODOMETRY, POSE_STAMPED, POSE_COV, TRANSFORM)


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int


class Bag:
    """An open recording (use as a context manager)."""

    def __init__(self, path: str | os.PathLike):
        from rosbags.highlevel import AnyReader

        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such bag file or directory")
        if self.path.is_dir() and not (self.path / "metadata.yaml").exists():
            raise DataFormatError(
                f"{self.path}: a directory without metadata.yaml is not a ROS 2 bag"
            )
        try:
            self._reader = AnyReader([self.path])
            self._reader.open()
        except Exception as e:  # rosbags raises many types for unreadable files
            raise DataFormatError(
                f"{self.path}: not a readable ROS 1 bag, ROS 2 bag or MCAP file "
                f"(corrupt or truncated?): {type(e).__name__}: {e}"
            ) from None
        self._by_topic: dict[str, list[Any]] = {}
        for c in self._reader.connections:
            self._by_topic.setdefault(c.topic, []).append(c)

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        # closing a reader that failed mid-way must not hide that error
        with contextlib.suppress(Exception):
            self._reader.close()

    @property
    def start_ns(self) -> int:
        """Bag time (ns) of the first message: the origin of the import's relative times."""
        return int(self._reader.start_time)

    def topics(self) -> dict[str, TopicInfo]:
        out = {}
        for name, conns in sorted(self._by_topic.items()):
            types = {c.msgtype for c in conns}
            msgtype = types.pop() if len(types) == 1 else "(mixed)"
            out[name] = TopicInfo(name, msgtype, sum(c.msgcount for c in conns))
        return out

    def require(self, topic: str, types: tuple[str, ...], role: str) -> TopicInfo:
        """The topic's info, or an error naming it and what the bag has instead."""
        info = self.topics().get(topic)
        if info is None:
            have = [f"{t.name} ({t.msgtype})" for t in self.topics().values() if t.msgtype in types]
            raise DataFormatError(
                f"{self.path}: {role} topic {topic!r} is not in the bag; topics of a suitable "
                f"type: {', '.join(have) or 'none'} (see sanet import BAG --list)"
            )
        if info.msgtype not in types:
            raise DataFormatError(
                f"{self.path}: {role} topic {topic!r} has type {info.msgtype}, expected one of "
                f"{', '.join(types)}"
            )
        if info.count == 0:
            raise DataFormatError(f"{self.path}: {role} topic {topic!r} has no messages")
        return info

    def raw(self, topics: list[str]) -> Iterator[tuple[str, int, int, Any]]:
        """``(topic, bag time ns, index within the topic, raw message)`` in bag-time order.

        Raw messages are deserialised with :meth:`decode` only when needed (a frame that
        is not kept costs its bytes, not its conversion).
        """
        conns = [c for t in topics for c in self._by_topic.get(t, [])]
        if not conns:
            return
        counts: dict[str, int] = dict.fromkeys(topics, 0)
        last = "(none yet)"
        it = self._reader.messages(connections=conns)
        while True:
            try:
                conn, t_ns, data = next(it)
            except StopIteration:
                return
            except Exception as e:
                raise DataFormatError(
                    f"{self.path}: reading failed after message {counts.get(last, 0)} of topic "
                    f"{last} (corrupt or truncated bag): {type(e).__name__}: {e}"
                ) from None
            last = conn.topic
            yield conn.topic, int(t_ns), counts[conn.topic], (conn, data)
            counts[conn.topic] += 1

    def decode(self, topic: str, index: int, raw: Any) -> Any:
        conn, data = raw
        try:
            return self._reader.deserialize(data, conn.msgtype)
        except Exception as e:
            raise DataFormatError(
                f"{self.path}: topic {topic}: message {index} does not deserialise as "
                f"{conn.msgtype} (corrupt bag?): {type(e).__name__}: {e}"
            ) from None

    def messages(self, topics: list[str]) -> Iterator[tuple[str, int, int, Any]]:
        """Like :meth:`raw`, deserialised."""
        for topic, t_ns, i, raw in self.raw(topics):
            yield topic, t_ns, i, self.decode(topic, i, raw)


# -- message decoders ------------------------------------------------------------------------
def stamp_ns(msg: Any) -> int:
    """The header stamp of a message in integer nanoseconds."""
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _image_array(msg: Any, topic: str, dtype: np.dtype, channels: int) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = np.dtype(dtype).itemsize
    buf = np.asarray(msg.data, dtype=np.uint8)
    if step < w * channels * itemsize or buf.size < h * step:
        raise DataFormatError(
            f"topic {topic}: a {w}x{h} {msg.encoding} image needs {h * w * channels * itemsize} "
            f"bytes (step {step}), the message has {buf.size}"
        )
    rows = buf[: h * step].reshape(h, step)[:, : w * channels * itemsize]
    order = ">" if msg.is_bigendian else "<"
    arr = rows.copy().view(np.dtype(dtype).newbyteorder(order) if itemsize > 1 else dtype)
    arr = arr.astype(dtype, copy=False).reshape(h, w, channels)
    return arr[..., 0] if channels == 1 else arr


def colour_image(msg: Any, topic: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an Image (rgb8, bgr8, rgba8, bgra8, mono8) or CompressedImage."""
    if hasattr(msg, "format"):  # CompressedImage: PNG or JPEG bytes
        img = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise DataFormatError(
                f"topic {topic}: compressed image ({msg.format!r}) does not decode"
            )
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = msg.encoding
    if enc in ("rgb8", "bgr8"):
        img = _image_array(msg, topic, np.uint8, 3)
        return np.ascontiguousarray(img[..., ::-1] if enc == "bgr8" else img)
    if enc in ("rgba8", "bgra8"):
        img = _image_array(msg, topic, np.uint8, 4)[..., :3]
        return np.ascontiguousarray(img[..., ::-1] if enc == "bgra8" else img)
    if enc == "mono8":
        return np.repeat(_image_array(msg, topic, np.uint8, 1)[..., None], 3, axis=2)
    raise DataFormatError(
        f"topic {topic}: colour encoding {enc!r} is not supported (rgb8, bgr8, rgba8, bgra8, "
        "mono8 or a CompressedImage)"
    )


def depth_image(msg: Any, topic: str) -> np.ndarray:
    """(H, W) uint16 millimetres (0 = invalid) of a 16UC1 (mm) or 32FC1 (m) depth image, or of
    a ``compressedDepth`` CompressedImage (image_transport's PNG depth)."""
    if hasattr(msg, "format"):
        fmt = str(msg.format)
        if "compressedDepth" not in fmt:
            raise DataFormatError(
                f"topic {topic}: a CompressedImage depth topic must use compressedDepth (got "
                f"format {fmt!r}); JPEG-compressed depth cannot be read back"
            )
        data = np.asarray(msg.data, dtype=np.uint8)
        raw = cv2.imdecode(data[12:], cv2.IMREAD_UNCHANGED)  # 12-byte header, then PNG
        if raw is None or raw.dtype != np.uint16:
            raise DataFormatError(f"topic {topic}: compressedDepth payload is not a 16-bit PNG")
        if fmt.split(";")[0].strip() == "32FC1":  # quantised inverse depth: d = a / (v - b)
            _, a, b = struct.unpack("<iff", data[:12].tobytes())
            v = raw.astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                m = np.where(v > 0, a / (v - b), 0.0)  # 0 marks no reading
            return depth_to_mm(m)
        return raw
    enc = msg.encoding
    if enc in ("16UC1", "mono16"):
        return _image_array(msg, topic, np.uint16, 1)
    if enc == "32FC1":
        m = _image_array(msg, topic, np.float32, 1).astype(np.float64)
        m[~np.isfinite(m)] = 0.0
        return depth_to_mm(m)
    raise DataFormatError(
        f"topic {topic}: depth encoding {enc!r} is not supported (16UC1 in millimetres or "
        "32FC1 in metres)"
    )


def image_size(msg: Any, topic: str, colour: bool) -> tuple[int, int]:
    """(width, height) of an image message (decoding a compressed one)."""
    if hasattr(msg, "format"):
        img = colour_image(msg, topic) if colour else depth_image(msg, topic)
        return img.shape[1], img.shape[0]
    return int(msg.width), int(msg.height)


def camera_intrinsics(msg: Any, topic: str) -> dict[str, Any]:
    """``width, height, fx, fy, cx, cy`` of a CameraInfo, and whether it has distortion."""
    K = np.asarray(getattr(msg, "k", getattr(msg, "K", None)), dtype=np.float64).reshape(-1)
    D = np.asarray(getattr(msg, "d", getattr(msg, "D", [])), dtype=np.float64).reshape(-1)
    if K.size != 9 or K[0] <= 0 or K[4] <= 0:
        raise DataFormatError(f"topic {topic}: CameraInfo has no valid K matrix ({K.tolist()})")
    return {
        "width": int(msg.width),
        "height": int(msg.height),
        "fx": float(K[0]),
        "fy": float(K[4]),
        "cx": float(K[2]),
        "cy": float(K[5]),
        "distorted": bool(np.any(np.abs(D) > 1e-12)),
    }


def _xyz(v: Any) -> list[float]:
    return [float(v.x), float(v.y), float(v.z)]


def _xyzw(q: Any) -> list[float]:
    return [float(q.x), float(q.y), float(q.z), float(q.w)]


def pose_of(msg: Any, msgtype: str) -> tuple[str, list[float], list[float]]:
    """``(frame_id, position, quaternion)`` of an Odometry, PoseStamped,
    PoseWithCovarianceStamped or TransformStamped message."""
    frame = str(msg.header.frame_id).lstrip("/")
    if msgtype in (ODOMETRY, POSE_COV):
        p = msg.pose.pose
    elif msgtype == POSE_STAMPED:
        p = msg.pose
    elif msgtype == TRANSFORM:
        return frame, _xyz(msg.transform.translation), _xyzw(msg.transform.rotation)
    else:
        raise DataFormatError(f"message type {msgtype} carries no pose")
    return frame, _xyz(p.position), _xyzw(p.orientation)


def transforms_of(msg: Any) -> list[tuple[str, str, int, list[float], list[float]]]:
    """``(parent, child, stamp ns, translation, rotation)`` of each transform of a TFMessage."""
    out = []
    for t in msg.transforms:
        tr = t.transform
        out.append(
            (
                str(t.header.frame_id),
                str(t.child_frame_id),
                stamp_ns(t),
                _xyz(tr.translation),
                _xyzw(tr.rotation),
            )
        )
    return out
