"""A subscriber process for the ROS 2 tests: record the node's results and markers as JSON lines.

Run as ``python ros2_listener.py OUT --results TOPIC --markers TOPIC --seconds S``; each
line is ``{"topic", "t" (wall receive time), ...}`` with the parsed result message or a
summary of the MarkerArray. It writes a ``{"ready": true}`` line (and prints ``listener ready``) once the
node's results, odometry and markers publishers are discovered, and
stops after ``--seconds`` or on SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("--results", default="/sanet/results")
    p.add_argument("--markers", default="/sanet/markers")
    p.add_argument("--odometry", default="/sanet/experts/odom")
    p.add_argument("--seconds", type=float, default=60.0)
    a = p.parse_args()
    rclpy.init()
    node = rclpy.create_node("sanet_test_listener")
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    with open(a.out, "w", buffering=1) as out:

        def on_result(m):
            out.write(
                json.dumps({"topic": "results", "t": time.time(), "msg": json.loads(m.data)}) + "\n"
            )

        def on_markers(m):
            rec = {
                "topic": "markers",
                "t": time.time(),
                "types": [int(x.type) for x in m.markers],
                "actions": [int(x.action) for x in m.markers],
                "texts": [x.text for x in m.markers if x.text],
            }
            out.write(json.dumps(rec) + "\n")

        def on_odometry(m):
            q, t = m.pose.pose, m.twist.twist
            rec = {
                "topic": "odom",
                "stamp": m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                "frame": m.header.frame_id,
                "child": m.child_frame_id,
                "xyz": [q.position.x, q.position.y, q.position.z],
                "yaw": 2 * math.atan2(q.orientation.z, q.orientation.w),
                "v": t.linear.x,
                "omega": t.angular.z,
                "var_x": m.pose.covariance[0],
                "var_yaw": m.pose.covariance[35],
            }
            out.write(json.dumps(rec) + "\n")

        node.create_subscription(String, a.results, on_result, qos)
        node.create_subscription(Odometry, a.odometry, on_odometry, qos)
        node.create_subscription(MarkerArray, a.markers, on_markers, qos)
        t_end = time.monotonic() + a.seconds
        topics = (a.results, a.odometry, a.markers)
        while (
            min(node.count_publishers(t) for t in topics) < 1 and time.monotonic() < t_end
        ):  # every publisher of the node discovered: none of its first messages is lost
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep(0.3)
        out.write(json.dumps({"ready": True}) + "\n")
        print("listener ready", flush=True)
        try:
            while time.monotonic() < t_end and rclpy.ok():
                rclpy.spin_once(node, timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


if __name__ == "__main__":
    main()
