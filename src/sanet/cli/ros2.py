"""``sanet ros2 run MODEL`` (the recognition node) and ``sanet ros2 replay SOURCE`` (a fake camera).

Needs the optional extra: ``pip install 'sanet[ros2]'``. Every option of ``run`` is
also a ROS parameter of the same name (dashes as underscores), settable with
``--ros-args -p name:=value``; see ``sanet.runtime.ros2.node`` for what the node does.
"""

from __future__ import annotations

import argparse
from dataclasses import fields

HELP = {
    "detector": "mog2 or a trained detector folder",
    "backend": "onnx (ONNX Runtime) or eager (PyTorch)",
    "threads": "inference threads (0: library default)",
    "max_experts": "number of observed robots: keep the best-scored detections (0: any)",
    "frame_stride": "process every N-th colour/depth pair (the model's training rate)",
    "slop": "seconds: colour and depth stamps closer than this are one frame",
    "silence": "seconds without messages before a topic is reported silent",
    "max_gap": "seconds between frames after which tracks restart",
    "warn_period": "seconds between repeats of one warning",
    "calibration": "JSON file with T_world_camera (a camera.json)",
    "background": "folder with rgb.png and depth.png of the empty scene",
    "world_frame": "frame id of the markers",
    "rate": "frames per second (0: the recording's rate)",
    "loops": "passes over the recording (0: until --duration)",
    "duration": "seconds to publish (0: no limit)",
    "every": "publish every N-th frame of the recording",
    "lockstep": "results topic: publish a frame after the node's result for the previous one",
    "color_encoding": "rgb8 or bgr8 (mono8 to test a wrong one)",
    "depth_encoding": "16UC1 or 32FC1 (8UC1 to test a wrong one)",
}


def _option(p: argparse.ArgumentParser, f) -> None:
    text = HELP.get(f.name, "topic" if f.name.endswith("topic") else "")
    p.add_argument(
        "--" + f.name.replace("_", "-"),
        type=type(f.default),
        default=f.default,
        help=f"{text} (default %(default)s)".strip(),
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="ros2_command", required=True, metavar="{run,replay}")
    r = sub.add_parser("run", help="run the recognition node")
    r.add_argument("model", help="SA-Net model folder")
    from sanet.runtime.ros2.node import NodeConfig

    for f in fields(NodeConfig):
        if f.name != "model":
            _option(r, f)
    r.add_argument("--eager", action="store_true", help="eager PyTorch instead of ONNX Runtime")
    r.add_argument("--ros-args", nargs=argparse.REMAINDER, default=[], help="passed to ROS")
    q = sub.add_parser("replay", help="publish a recorded episode on camera topics")
    q.add_argument("source", help="data set episode or frame folder")
    from sanet.runtime.ros2.replay import ReplayConfig

    for f in fields(ReplayConfig):
        if f.name != "no_depth":
            _option(q, f)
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
