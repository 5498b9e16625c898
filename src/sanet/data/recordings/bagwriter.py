"""Writing recordings: frames, camera_info, robot poses and tf as a ROS 1 bag, ROS 2 bag or MCAP.

The inverse of the importer, with ``rosbags``' writers: :class:`RecordingWriter` takes
frames and poses one at a time; :func:`write_episode_bag` writes a whole episode of a
data set (its frames at their times, the robots' poses from its labels, its camera) so
that a simulated episode can be replayed in ROS tools, and so that the importer is
tested on bags whose true content is known. A bag layout (:class:`BagLayout`) chooses
the storage, the encodings (rgb8, bgr8, PNG or JPEG CompressedImage; depth 16UC1 mm or
32FC1 m) and how each robot's pose is published (Odometry, PoseStamped or a tf frame).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sanet.data.format import CameraInfo, Episode
from sanet.data.recordings.transforms import matrix_to_quat, yaw_to_quat

STORAGES = ("rosbag1", "sqlite3", "mcap")
RGB_ENCODINGS = ("rgb8", "bgr8", "png", "jpeg")
DEPTH_ENCODINGS = ("16UC1", "32FC1")
POSE_KINDS = ("odometry", "pose", "tf")


@dataclass(frozen=True)
class BagLayout:
    """Where and how a recording is written (defaults: a Kinect under ``/camera``)."""

    storage: str = "rosbag1"
    rgb_encoding: str = "rgb8"
    depth_encoding: str = "16UC1"
    pose_kinds: tuple[str, ...] = ("odometry",)  # per robot; the last one repeats
    camera_info: bool = True
    camera_tf: bool = False  # world -> camera_link -> optical frame on /tf_static
    rgb_topic: str = "/camera/rgb/image_raw"
    depth_topic: str = "/camera/depth_registered/image_raw"
    info_topic: str = "/camera/rgb/camera_info"
    world_frame: str = "world"
    camera_frame: str = "camera_rgb_optical_frame"
    depth_delay: float = 0.003  # s: depth stamps trail colour like an unsynchronised Kinect

    def __post_init__(self) -> None:
        choices = {"storage": STORAGES, "rgb_encoding": RGB_ENCODINGS}
        choices["depth_encoding"] = DEPTH_ENCODINGS
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not self.pose_kinds or any(k not in POSE_KINDS for k in self.pose_kinds):
            raise ValueError(f"pose_kinds must be from {POSE_KINDS}, got {self.pose_kinds}")

    def pose_kind(self, k: int) -> str:
        return self.pose_kinds[min(k, len(self.pose_kinds) - 1)]

    def pose_source(self, k: int) -> str:
        """What ``sanet import --pose`` takes for robot ``k``."""
        kind = self.pose_kind(k)
        return {
            "odometry": f"/robot{k}/odom",
            "pose": f"/robot{k}/pose",
            "tf": f"tf:robot{k}/base_link",
        }[kind]


class RecordingWriter:
    """Frames and poses into a new bag (use as a context manager)."""

    def __init__(self, path: str | os.PathLike, layout: BagLayout, camera: CameraInfo):
        from rosbags.typesys import Stores, get_typestore

        self.path, self.layout, self.camera = Path(path), layout, camera
        self.ros1 = layout.storage == "rosbag1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        if self.ros1:  # rosbags' Noetic store lacks tf2_msgs
            from rosbags.typesys import get_types_from_msg

            tf_def = get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
            self.ts.register(tf_def)
        self.T = self.ts.types
        self._conns: dict[str, Any] = {}
        self._seq = 0
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self._w = Writer(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if layout.storage == "mcap" else StoragePlugin.SQLITE3
            self._w = Writer(self.path, version=9, storage_plugin=plugin)

    def __enter__(self) -> RecordingWriter:
        self._w.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self._w.close()

    # -- messages ------------------------------------------------------------------------
    def write(self, topic: str, msgtype: str, msg: Any, t_ns: int) -> None:
        """Any message (built from ``self.T``, the typestore's types), logged at bag time ``t_ns``."""
        if topic not in self._conns:
            self._conns[topic] = self._w.add_connection(topic, msgtype, typestore=self.ts)
        data = (
            self.ts.serialize_ros1(msg, msgtype)
            if self.ros1
            else self.ts.serialize_cdr(msg, msgtype)
        )
        self._w.write(self._conns[topic], t_ns, data)

    def header(self, t_ns: int, frame: str) -> Any:
        """A std_msgs/Header stamped ``t_ns`` in ``frame``."""
        stamp = self.T["builtin_interfaces/msg/Time"](
            sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000
        )
        kw = {"seq": self._seq} if self.ros1 else {}
        self._seq += 1
        return self.T["std_msgs/msg/Header"](**kw, stamp=stamp, frame_id=frame)

    def _image(self, t_ns: int, img: np.ndarray, encoding: str) -> Any:
        h, w = img.shape[:2]
        data = np.ascontiguousarray(img).view(np.uint8).reshape(-1)
        header = self.header(t_ns, self.layout.camera_frame)
        return self.T["sensor_msgs/msg/Image"](
            header=header,
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=data.size // h,
            data=data,
        )

    def raw(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """Bytes logged as they are (for tests of readers: a message that does not deserialise)."""
        if topic not in self._conns:
            self._conns[topic] = self._w.add_connection(topic, msgtype, typestore=self.ts)
        self._w.write(self._conns[topic], t_ns, data)

    def frame(
        self, t_ns: int, rgb: np.ndarray, depth_mm: np.ndarray, recv_ns: int | None = None
    ) -> None:
        """One RGB-D frame stamped ``t_ns`` (depth ``depth_delay`` later), with camera_info.

        ``recv_ns``: the bag (receive) time, if not the stamp.
        """
        lay = self.layout
        recv = t_ns if recv_ns is None else recv_ns
        delay = round(lay.depth_delay * 1e9)
        if lay.rgb_encoding in ("png", "jpeg"):
            ok, buf = cv2.imencode("." + lay.rgb_encoding, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            assert ok
            msg = self.T["sensor_msgs/msg/CompressedImage"](
                header=self.header(t_ns, lay.camera_frame),
                format=lay.rgb_encoding,
                data=buf.reshape(-1),
            )
            self.write(
                lay.rgb_topic.rstrip("/") + "/compressed",
                "sensor_msgs/msg/CompressedImage",
                msg,
                recv,
            )
        else:
            img = rgb[..., ::-1] if lay.rgb_encoding == "bgr8" else rgb
            self.write(
                lay.rgb_topic,
                "sensor_msgs/msg/Image",
                self._image(t_ns, img, lay.rgb_encoding),
                recv,
            )
        td = t_ns + delay
        if lay.depth_encoding == "32FC1":
            m = depth_mm.astype(np.float32) / np.float32(1000.0)
            m[depth_mm == 0] = np.nan
            dmsg = self._image(td, m, "32FC1")
        else:
            dmsg = self._image(td, depth_mm.astype(np.uint16), "16UC1")
        self.write(lay.depth_topic, "sensor_msgs/msg/Image", dmsg, recv + delay)
        if lay.camera_info:
            self.write(lay.info_topic, "sensor_msgs/msg/CameraInfo", self._camera_info(t_ns), recv)

    def _camera_info(self, t_ns: int) -> Any:
        c = self.camera
        K = np.array([c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1], np.float64)
        P = np.array([c.fx, 0, c.cx, 0, 0, c.fy, c.cy, 0, 0, 0, 1, 0], np.float64)
        fields = {"k": K, "r": np.eye(3).reshape(-1), "p": P, "d": np.zeros(5)}
        if self.ros1:  # ROS 1 spells the matrices in capitals
            fields = {key.upper(): v for key, v in fields.items()}
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        header = self.header(t_ns, self.layout.camera_frame)
        return self.T["sensor_msgs/msg/CameraInfo"](
            header=header,
            height=c.height,
            width=c.width,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
            **fields,
        )

    def _geometry(self, position, quat) -> tuple[Any, Any]:
        p = self.T["geometry_msgs/msg/Point"](
            x=float(position[0]), y=float(position[1]), z=float(position[2])
        )
        q = self.T["geometry_msgs/msg/Quaternion"](
            x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])
        )
        return p, q

    def _transform(self, t_ns: int, parent: str, child: str, position, quat) -> Any:
        v = self.T["geometry_msgs/msg/Vector3"](
            x=float(position[0]), y=float(position[1]), z=float(position[2])
        )
        _, q = self._geometry(position, quat)
        tr = self.T["geometry_msgs/msg/Transform"](translation=v, rotation=q)
        return self.T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t_ns, parent), child_frame_id=child, transform=tr
        )

    def tf(
        self, t_ns: int, transforms: list[tuple[str, str, Any, Any]], static: bool = False
    ) -> None:
        """``(parent, child, position, quaternion)`` transforms on /tf (or /tf_static)."""
        msg = self.T["tf2_msgs/msg/TFMessage"](
            transforms=[self._transform(t_ns, *tr) for tr in transforms]
        )
        self.write("/tf_static" if static else "/tf", "tf2_msgs/msg/TFMessage", msg, t_ns)

    def camera_tf(self, t_ns: int) -> None:
        """The camera pose as a chain world -> camera_link (x forward) -> optical frame."""
        T = np.asarray(self.camera.T_world_camera, dtype=np.float64)
        R_link_optical = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], np.float64)  # REP 103
        R_world_link = T[:3, :3] @ R_link_optical.T
        world, optical = self.layout.world_frame, self.layout.camera_frame
        chain = [
            (world, "camera_link", T[:3, 3], matrix_to_quat(R_world_link)),
            ("camera_link", optical, np.zeros(3), matrix_to_quat(R_link_optical)),
        ]
        self.tf(t_ns, chain, static=True)

    def pose(self, k: int, t_ns: int, position, quat, recv_ns: int | None = None) -> None:
        """Robot ``k``'s pose in the world frame, published as the layout says."""
        kind, world = self.layout.pose_kind(k), self.layout.world_frame
        recv = t_ns if recv_ns is None else recv_ns
        if kind == "tf":  # world -> robotK/odom (a fixed offset) -> robotK/base_link
            odom = np.array([0.5 * (k + 1), -0.25, 0.0])
            chain = [
                (world, f"robot{k}/odom", odom, [0, 0, 0, 1]),
                (f"robot{k}/odom", f"robot{k}/base_link", np.asarray(position) - odom, quat),
            ]
            self.tf(t_ns, chain)
            return
        p, q = self._geometry(position, quat)
        pose = self.T["geometry_msgs/msg/Pose"](position=p, orientation=q)
        if kind == "pose":
            msg = self.T["geometry_msgs/msg/PoseStamped"](
                header=self.header(t_ns, world), pose=pose
            )
            self.write(f"/robot{k}/pose", "geometry_msgs/msg/PoseStamped", msg, recv)
            return
        zero = self.T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = self.T["geometry_msgs/msg/Twist"](linear=zero, angular=zero)
        msg = self.T["nav_msgs/msg/Odometry"](
            header=self.header(t_ns, world),
            child_frame_id=f"robot{k}/base_link",
            pose=self.T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=self.T["geometry_msgs/msg/TwistWithCovariance"](
                twist=twist, covariance=np.zeros(36)
            ),
        )
        self.write(f"/robot{k}/odom", "nav_msgs/msg/Odometry", msg, recv)


def pointing_quat(theta: int, orientations: tuple[str, ...]) -> np.ndarray:
    """A rotation whose x axis points along orientation class ``theta`` (``point±a``)."""
    name = orientations[theta]
    d = np.zeros(3)
    d["xyz".index(name[-1])] = 1.0 if name[-2] == "+" else -1.0
    helper = np.array([0, 0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0, 0])
    y = np.cross(helper, d)
    y /= np.linalg.norm(y)
    return matrix_to_quat(np.stack([d, y, np.cross(d, y)], axis=1))


def write_episode_bag(
    episode: str | os.PathLike | Episode,
    path: str | os.PathLike,
    layout: BagLayout,
    start: float = 1_700_000_000.0,
    orientations: tuple[str, ...] | None = None,
) -> Path:
    """Write an episode of a data set as a recording: frames at ``start`` + the labels' times,
    each robot's pose (x, y, z and yaw, or for a cartesian task given ``orientations`` a
    rotation pointing along its orientation class) at every frame, its camera."""
    ep = episode if isinstance(episode, Episode) else Episode(episode)
    lab = ep.labels
    times = np.zeros(ep.num_frames)
    times[lab["frame"]] = lab["time"]
    if not len(lab["frame"]):
        times = np.asarray(
            ep.info.get("frame_times", np.arange(ep.num_frames) / ep.info.get("fps", 30.0))
        )
    base = round(start * 1e9)
    with RecordingWriter(path, layout, ep.camera) as w:
        if layout.camera_tf:
            w.camera_tf(base)
        for f in range(len(times)):
            t_ns = base + round(times[f] * 1e9)
            w.frame(t_ns, ep.rgb(f), ep.depth_mm(f))
            for k in range(ep.num_experts):
                r = ep.rows(k)
                i = int(np.flatnonzero(r["frame"] == f)[0])
                pos = [r["x"][i], r["y"][i], r["z"][i]]
                if orientations is not None:
                    quat = pointing_quat(int(r["theta"][i]), orientations)
                else:
                    quat = yaw_to_quat(r["yaw"][i])
                w.pose(k, t_ns, pos, quat)
    return Path(path)
