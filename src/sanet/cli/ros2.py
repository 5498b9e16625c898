"""``sanet ros2 run MODEL`` (the recognition node) and ``sanet ros2 replay SOURCE`` (a fake camera).

Needs the optional extra: ``pip install 'sanet[ros2]'``. Every option of ``run`` is
also a ROS parameter of the same name (dashes as underscores), settable with
``--ros-args -p name:=value``; see ``sanet.runtime.ros2.node`` for what the node does.
"""

from __future__ import annotations

import argparse
from dataclasses import fields


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="ros2_command", required=True, metavar="{run,replay}")
    r = sub.add_parser("run", help="run the recognition node")
    r.add_argument("model", help="SA-Net model folder")
    from sanet.runtime.ros2.node import NodeConfig

    for f in fields(NodeConfig):
        if f.name != "model":
            r.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    r.add_argument("--eager", action="store_true", help="eager PyTorch instead of ONNX Runtime")
    r.add_argument("--ros-args", nargs=argparse.REMAINDER, default=[], help="passed to ROS")
    q = sub.add_parser("replay", help="publish a recorded episode on camera topics")
    q.add_argument("source", help="data set episode or frame folder")
    from sanet.runtime.ros2.replay import ReplayConfig

    for f in fields(ReplayConfig):
        if f.name != "no_depth":
            q.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    q.add_argument("--no-depth", help="frames A:B published without depth (a silent depth topic)")


def run(a: argparse.Namespace) -> int:
    from sanet.runtime.ros2 import require_ros

    require_ros()
    if a.ros2_command == "run":
        from sanet.runtime.ros2.node import NodeConfig, run_node

        values = {f.name: getattr(a, f.name) for f in fields(NodeConfig)}
        if a.eager:
            values["backend"] = "eager"
        return run_node(NodeConfig(**values), ["--ros-args", *a.ros_args] if a.ros_args else [])
    from sanet.runtime.ros2.replay import ReplayConfig, replay

    values = {f.name: getattr(a, f.name) for f in fields(ReplayConfig) if f.name != "no_depth"}
    if a.no_depth:
        lo, _, hi = a.no_depth.partition(":")
        values["no_depth"] = (int(lo), int(hi))
    replay(a.source, ReplayConfig(**values))
    return 0
