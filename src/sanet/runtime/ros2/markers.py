"""RViz / Foxglove markers of one frame's results: the cell, a heading arrow, the action as text.

Positions are in the task's world frame (``world_frame``, default ``world``): the centre
of the recognised grid cell (:meth:`TaskSpec.cell_center`), the heading of the
recognised orientation class (``orientation_yaws``, planar tasks), and a text with the
track id, action and its probability above the cell. Every array starts with a
DELETEALL so markers of experts that left the view do not linger.
"""

from __future__ import annotations

import math
from typing import Any

from sanet.tasks.spec import TaskSpec


def _rgba(track_id: int | None) -> tuple[float, float, float]:
    hue = ((track_id or 0) * 0.13) % 1.0
    k = [(n + hue * 6) % 6 for n in (5, 3, 1)]
    return tuple(1 - max(0.0, min(x, 4 - x, 1)) for x in k)  # HSV(h, 1, 1) -> RGB


def _marker(kind: int, ns: str, mid: int, pos, rgb, header: Any, world_frame: str):
    from visualization_msgs.msg import Marker

    m = Marker()
    m.header.frame_id, m.header.stamp = world_frame, header.stamp
    m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in pos)
    m.pose.orientation.w = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = (*rgb, 0.8)
    return m


def marker_array(task: TaskSpec, message: dict[str, Any], header: Any, world_frame: str):
    """A visualization_msgs/MarkerArray for a frame message (see ``schema.frame_message``)."""
    from visualization_msgs.msg import Marker, MarkerArray

    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id = world_frame
    clear.header.stamp = header.stamp
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    for e in message["experts"]:
        heads, tid = e["heads"], e["track_id"]
        centre = task.cell_center(tuple(heads[a.upper()]["index"] for a in task.axes))
        pos = (centre[0], centre[1], centre[2] if len(centre) > 2 else 0.0)
        rgb, base = _rgba(tid), 3 * (tid if tid is not None else 0)
        cube = _marker(Marker.CUBE, "cell", base, pos, rgb, header, world_frame)
        cube.scale.x, cube.scale.y = float(task.cell_size[0]), float(task.cell_size[1])
        cube.scale.z = float(task.cell_size[2]) if task.ndim > 2 else 0.02
        out.markers.append(cube)
        th = heads.get("theta")
        if th is not None and task.orientation_yaws:
            arrow = _marker(Marker.ARROW, "heading", base + 1, pos, rgb, header, world_frame)
            yaw = task.orientation_yaws[th["index"]]
            arrow.pose.orientation.z, arrow.pose.orientation.w = (
                math.sin(yaw / 2),
                math.cos(yaw / 2),
            )
            arrow.scale.x = 0.8 * float(task.cell_size[0])
            arrow.scale.y = arrow.scale.z = 0.08 * float(task.cell_size[0])
            out.markers.append(arrow)
        above = (pos[0], pos[1], pos[2] + 0.4)
        text = _marker(Marker.TEXT_VIEW_FACING, "action", base + 2, above, rgb, header, world_frame)
        act = heads.get("action", {})
        text.text = f"#{tid} {act.get('label', '?')} {act.get('p', 0.0):.2f}"
        text.scale.z = 0.2
        out.markers.append(text)
    return out
