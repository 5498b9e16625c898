"""Replay a recorded episode (or frame folder) on ROS 2 topics, as a camera driver would.

``sanet ros2 replay SOURCE`` publishes each frame's colour, depth and camera_info with
one header stamp (the wall clock at publishing, so a subscriber's stamp-to-now latency
is meaningful), at the recording's rate or ``rate``. It is how the node is tested and
demonstrated without a camera, and can misbehave on purpose: wrong encodings, frames
without depth (``no_depth``), a flood (a high ``rate`` with ``loops``/``duration``).

``lockstep`` names the node's results topic: each frame is published only after the
node's result for the previous one arrived, so every frame is recognised exactly once
(the node's ``frame_stride`` must then be 1). That is what lets a test compare the
node's labels with ``sanet predict`` on the same frames.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass

from sanet.runtime.ros2.convert import encode_color, encode_depth
from sanet.runtime.sources import open_source


@dataclass(frozen=True)
class ReplayConfig:
    """How to replay (see the module docstring); ``no_depth`` is a frame range [a, b)."""

    color_topic: str = "/camera/color/image_raw"
    depth_topic: str = "/camera/depth/image_raw"
    camera_info_topic: str = "/camera/color/camera_info"
    rate: float = 0.0  # Hz; 0: the recording's own
    loops: int = 1  # 0: repeat until duration
    duration: float = 0.0  # s; 0: no limit
    every: int = 1
    color_encoding: str = "rgb8"
    depth_encoding: str = "16UC1"
    no_depth: tuple[int, int] | None = None
    lockstep: str = ""
    lockstep_timeout: float = 30.0
    wait_subscribers: float = 30.0
    frame_id: str = "camera"
    # s the publishers stay up after the last frame: best-effort writers get no
    # acknowledgements, and one destroyed right after its last publish can take that frame
    # (sent in fragments, for an image) with it
    linger: float = 0.5

    def __post_init__(self) -> None:
        if self.rate < 0 or self.loops < 0 or self.duration < 0 or self.every < 1:
            raise ValueError("rate, loops and duration must be >= 0 and every >= 1")
        if self.loops == 0 and self.duration == 0 and not self.lockstep:
            raise ValueError("loops=0 repeats forever: give a duration")
        if self.linger < 0:
            raise ValueError(f"linger must be >= 0 s, got {self.linger}")


def replay(source: str, cfg: ReplayConfig, log=print) -> dict:
    """Publish the first recording of ``source``; returns counts and the achieved rate."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import String

    rec = open_source(source)[0]
    frames = list(rec.frames(cfg.every))
    period = cfg.every * (rec.stamps[-1] - rec.stamps[0]) / max(len(rec) - 1, 1)
    period = 1.0 / cfg.rate if cfg.rate else max(period, 1e-3)
    colors = [encode_color(f.rgb, cfg.color_encoding) for f in frames]
    depths = [encode_depth(f.depth, cfg.depth_encoding) for f in frames]
    rclpy.init(args=None)
    node = rclpy.create_node("sanet_replay")
    try:
        pubs = [
            node.create_publisher(Image, t, qos_profile_sensor_data)
            for t in (cfg.color_topic, cfg.depth_topic)
        ]
        info_pub = node.create_publisher(CameraInfo, cfg.camera_info_topic, qos_profile_sensor_data)
        results: list[float] = []
        if cfg.lockstep:
            node.create_subscription(
                String, cfg.lockstep, lambda m: results.append(json.loads(m.data)["stamp"]), 10
            )
        t_end = time.monotonic() + cfg.wait_subscribers
        while min(p.get_subscription_count() for p in pubs) < 1 or (
            cfg.lockstep and node.count_publishers(cfg.lockstep) < 1
        ):
            if time.monotonic() > t_end:
                raise ValueError(
                    f"no subscriber on {cfg.color_topic} / {cfg.depth_topic} after "
                    f"{cfg.wait_subscribers:.0f} s (is the node running?)"
                )
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep(0.5)  # let the subscriptions' matching settle on both sides
        published = loop = 0
        t0 = time.monotonic()
        while cfg.loops == 0 or loop < cfg.loops:
            for k, f in enumerate(frames):
                if cfg.duration and time.monotonic() - t0 >= cfg.duration:
                    break
                due = t0 + published * period
                if (wait := due - time.monotonic()) > 0:
                    time.sleep(wait)
                stamp = node.get_clock().now().to_msg()
                msgs = [Image(**colors[k]), Image(**depths[k])]
                for m in msgs:
                    m.header.stamp, m.header.frame_id = stamp, cfg.frame_id
                pubs[0].publish(msgs[0])
                skip = cfg.no_depth is not None and cfg.no_depth[0] <= f.index < cfg.no_depth[1]
                if not skip:
                    pubs[1].publish(msgs[1])
                if rec.camera is not None:
                    info_pub.publish(_camera_info(CameraInfo, rec.camera, msgs[0].header))
                published += 1
                if cfg.lockstep and not skip:
                    _wait_for(node, results, stamp.sec + stamp.nanosec * 1e-9, cfg.lockstep_timeout)
            else:
                loop += 1
                continue
            break
        seconds = time.monotonic() - t0
        t_end = time.monotonic() + cfg.linger
        while (left := t_end - time.monotonic()) > 0:  # let the last frame leave
            rclpy.spin_once(node, timeout_sec=min(left, 0.05))
    finally:
        node.destroy_node()
        rclpy.shutdown()
    summary = {
        "published": published,
        "seconds": round(seconds, 3),
        "rate": round(published / max(seconds, 1e-9), 1),
    }
    log(json.dumps(summary))
    return summary


def _wait_for(node, results: list[float], stamp: float, timeout: float) -> None:
    import rclpy

    t_end = time.monotonic() + timeout
    while not any(abs(s - stamp) < 1e-5 for s in results):
        if time.monotonic() > t_end:
            raise ValueError(
                f"lockstep: no result for the frame stamped {stamp:.6f} in {timeout} s"
            )
        rclpy.spin_once(node, timeout_sec=0.05)
    results.clear()


def _camera_info(msg_type, cam, header):
    m = msg_type()
    m.header = header
    m.width, m.height = int(cam.width), int(cam.height)
    m.k = [float(cam.fx), 0.0, float(cam.cx), 0.0, float(cam.fy), float(cam.cy), 0.0, 0.0, 1.0]
    m.distortion_model = "plumb_bob"
    m.d = [0.0] * 5
    return m
