"""nav_msgs/Odometry of one frame's experts: each track's filtered pose and velocity.

One message per expert with a ``pose`` (sanet+ models; see :mod:`sanet.runtime.schema`):
``header.frame_id`` is the task's world frame, ``child_frame_id`` ``{prefix}{track_id}``
(the expert's body frame: x forward for ground robots; axes parallel to the world's for
end effectors), ``pose`` the filtered position and heading with their covariance
(row-major over x, y, z, roll, pitch, yaw; what the filter does not estimate gets
:data:`UNKNOWN` variance), ``twist`` the velocity in the child frame (ground robots: ``v``
along x, ``omega`` about z) with its covariance.
"""

from __future__ import annotations

import math
from typing import Any

from sanet.tasks.spec import TaskSpec

UNKNOWN = 1e6  # variance (m^2, rad^2) of a component the filter does not estimate


def _cov(diag: list[float]) -> list[float]:
    out = [0.0] * 36
    for i, v in enumerate(diag):
        out[7 * i] = float(v)
    return out


def odometry_messages(
    task: TaskSpec, message: dict[str, Any], header: Any, world_frame: str, prefix: str
) -> list:
    """The Odometry messages of a frame message (``schema.frame_message``)."""
    from nav_msgs.msg import Odometry

    out = []
    for e in message["experts"]:
        pose, vel = e.get("pose"), e.get("velocity")
        if pose is None or vel is None:
            continue
        m = Odometry()
        m.header.stamp, m.header.frame_id = header.stamp, world_frame
        m.child_frame_id = f"{prefix}{e['track_id']}"
        p = m.pose.pose.position
        p.x, p.y, p.z = float(pose["x"]), float(pose["y"]), float(pose.get("z", 0.0))
        if "yaw" in pose:
            s2 = pose["sigma_xy"] ** 2
            m.pose.pose.orientation.z = math.sin(pose["yaw"] / 2)
            m.pose.pose.orientation.w = math.cos(pose["yaw"] / 2)
            m.pose.covariance = _cov([s2, s2, UNKNOWN, UNKNOWN, UNKNOWN, pose["sigma_yaw"] ** 2])
            m.twist.twist.linear.x, m.twist.twist.angular.z = float(vel["v"]), float(vel["omega"])
            m.twist.covariance = _cov(
                [vel["sigma_v"] ** 2, UNKNOWN, UNKNOWN, UNKNOWN, UNKNOWN, vel["sigma_omega"] ** 2]
            )
        else:
            m.pose.pose.orientation.w = 1.0
            s2 = pose["sigma_xyz"] ** 2
            m.pose.covariance = _cov([s2, s2, s2, UNKNOWN, UNKNOWN, UNKNOWN])
            t = m.twist.twist.linear
            t.x, t.y, t.z = (float(vel.get(k, 0.0)) for k in ("vx", "vy", "vz"))
            v2 = vel["sigma_v"] ** 2
            m.twist.covariance = _cov([v2, v2, v2, UNKNOWN, UNKNOWN, UNKNOWN])
        out.append(m)
    return out
