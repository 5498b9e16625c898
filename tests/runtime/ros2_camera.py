"""An independent camera for the ROS 2 tests: publishes an episode's PNG frames as a driver would.

Written against rclpy and the message packages only (no sanet import), so the node is
driven by a publisher that shares none of its code: sensor_msgs/Image ``rgb8`` and
``16UC1`` (millimetres) and a sensor_msgs/CameraInfo with K from the episode's
``camera.json``, one header stamp per frame, with the sensor-data QoS a camera driver
uses. Run as ``python ros2_camera.py EPISODE --rate HZ``; prints ``camera done N`` after the
last frame.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("episode")
    p.add_argument("--rate", type=float, default=3.0)
    p.add_argument("--wait", type=float, default=30.0, help="s to wait for a subscriber")
    a = p.parse_args()
    ep = Path(a.episode)
    cam = json.loads((ep / "camera.json").read_text())
    rclpy.init()
    node = rclpy.create_node("test_camera")
    pubs = {
        "rgb": node.create_publisher(Image, "/camera/color/image_raw", qos_profile_sensor_data),
        "depth": node.create_publisher(Image, "/camera/depth/image_raw", qos_profile_sensor_data),
        "info": node.create_publisher(
            CameraInfo, "/camera/color/camera_info", qos_profile_sensor_data
        ),
    }
    t_end = time.monotonic() + a.wait
    while pubs["rgb"].get_subscription_count() < 1 and time.monotonic() < t_end:
        time.sleep(0.05)
    time.sleep(0.5)  # the other two topics' discovery
    frames = sorted((ep / "rgb").glob("*.png"))
    for path in frames:
        t0 = time.monotonic()
        rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        depth = cv2.imread(str(ep / "depth" / path.name), cv2.IMREAD_UNCHANGED)
        stamp = node.get_clock().now().to_msg()
        h, w = depth.shape
        info = CameraInfo(height=h, width=w, distortion_model="plumb_bob")
        info.header.stamp, info.header.frame_id = stamp, "camera"
        info.k = [cam["fx"], 0.0, cam["cx"], 0.0, cam["fy"], cam["cy"], 0.0, 0.0, 1.0]
        info.p = [
            cam["fx"],
            0.0,
            cam["cx"],
            0.0,
            0.0,
            cam["fy"],
            cam["cy"],
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
        ]
        pubs["info"].publish(info)  # (before its images, as most drivers do)
        for key, arr, enc, step in (("rgb", rgb, "rgb8", 3 * w), ("depth", depth, "16UC1", 2 * w)):
            msg = Image(height=h, width=w, encoding=enc, is_bigendian=0, step=step)
            msg.header.stamp, msg.header.frame_id = stamp, "camera"
            msg.data = arr.tobytes()
            pubs[key].publish(msg)
        time.sleep(max(0.0, 1.0 / a.rate - (time.monotonic() - t0)))
    time.sleep(0.5)
    print(f"camera done {len(frames)}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
