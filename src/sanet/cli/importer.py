"""``sanet import BAG --out DATA``: a ROS 1 bag, ROS 2 bag or MCAP file into a data set.

``sanet import BAG --list`` shows the bag's topics (type, count, rate, image encoding) and
which option each would go to. See :mod:`sanet.data.recordings.importer` for the
conventions (camera pose, labels from poses, synchronisation, atomic output).
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="a .bag file, a ROS 2 bag directory, or a .mcap / .db3 file")
    p.add_argument("--list", action="store_true", help="list the topics and exit")
    p.add_argument("--out", help="new data set directory (or an existing one with --append)")
    p.add_argument("--append", action="store_true", help="add the episodes to an existing data set")
    p.add_argument("--rgb", help="colour topic (sensor_msgs/Image rgb8/bgr8, or CompressedImage)")
    p.add_argument("--depth", help="depth topic registered to colour (16UC1 mm or 32FC1 m)")
    p.add_argument("--camera-info", help="CameraInfo topic (default: next to --rgb)")
    p.add_argument(
        "--pose",
        action="append",
        default=[],
        metavar="TOPIC|tf:FRAME",
        help="one per observed robot: Odometry/PoseStamped topic, or tf:FRAME",
    )
    p.add_argument(
        "--task",
        default="patrol",
        help="task whose discretiser labels the poses: patrol, manipulation or a TOML task file",
    )
    p.add_argument(
        "--calibration", help="JSON with T_world_camera (an episode's camera.json works)"
    )
    p.add_argument("--world-frame", help="tf frame of the world (default: the tf tree's root)")
    p.add_argument("--camera-frame", help="tf frame of the camera (default: the images' frame_id)")
    p.add_argument("--fps", type=float, help="keep frames at this rate (the model's; default: all)")
    p.add_argument("--tolerance", type=float, default=0.02, help="stamp tolerance in s (0.02)")
    p.add_argument(
        "--max-pose-gap", type=float, default=0.25, help="longest pose gap to interpolate (s)"
    )
    p.add_argument(
        "--split-gap", type=float, help="a pause longer than this (s) starts a new episode"
    )
    p.add_argument("--extent", help="robot volume: cylinder:R,H[,R2,H2...] or box:SX,SY,SZ (m)")
    p.add_argument(
        "--robot", help="the observed robot: a built-in name (turtlebot) or a robot TOML file"
    )
    p.add_argument("--vantage", help="name recorded as the episodes' vantage point")
    p.add_argument("--no-progress", action="store_true")


def run(a: argparse.Namespace) -> int:
    from sanet.data.recordings.bagio import Bag
    from sanet.data.recordings.importer import ImportConfig, import_recording
    from sanet.data.recordings.scan import format_topics, list_topics

    if a.list:
        with Bag(a.bag) as bag:
            print(format_topics(list_topics(bag)))
        return 0
    missing = [o for o, v in (("--out", a.out), ("--rgb", a.rgb), ("--depth", a.depth)) if not v]
    if missing:
        raise ValueError(
            f"{' '.join(missing)} required (see the topics with: sanet import {a.bag} --list)"
        )
    cfg = ImportConfig(
        rgb=a.rgb,
        depth=a.depth,
        camera_info=a.camera_info,
        poses=tuple(a.pose),
        task=a.task,
        calibration=a.calibration,
        world_frame=a.world_frame,
        camera_frame=a.camera_frame,
        fps=a.fps,
        tolerance=a.tolerance,
        max_pose_gap=a.max_pose_gap,
        split_gap=a.split_gap,
        extent=a.extent,
        robot=a.robot,
        vantage=a.vantage,
    )
    s = import_recording(a.bag, a.out, cfg, append=a.append, progress=not a.no_progress)
    for note in s["notes"]:
        print(f"sanet import: warning: {note}")
    print(
        f"wrote {len(s['episodes'])} episode(s), {s['frames']} frames to {s['out']} "
        f"({s['recording_seconds']:.1f} s of recording imported in {s['seconds']:.1f} s)"
    )
    return 0
