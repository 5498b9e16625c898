"""The first pass over a recording: everything but the pixels.

:func:`scan` reads the stamps and sizes of the colour and depth topics, the first
CameraInfo, every pose message and every tf transform, and checks them (topics present
and of the right type, one image size per topic, stamps in order), so that an import
fails before it writes anything. :func:`list_topics` is ``sanet import BAG --list``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import PurePosixPath
from typing import Any

import numpy as np

from sanet.data.format import DataFormatError
from sanet.data.recordings.bagio import (
    CAMERA_INFO,
    IMAGE,
    IMAGE_TYPES,
    POSE_TYPES,
    TF_TYPES,
    Bag,
    camera_intrinsics,
    image_size,
    pose_of,
    stamp_ns,
    transforms_of,
)
from sanet.data.recordings.sync import NS
from sanet.data.recordings.transforms import TfBuffer

TF_TOPICS = ("/tf", "/tf_static")


@dataclass
class PoseSamples:
    """The raw samples of one pose topic: stamps (ns), frame ids, positions, quaternions."""

    topic: str
    msgtype: str
    stamps: list[int] = field(default_factory=list)
    frames: list[str] = field(default_factory=list)
    positions: list[list[float]] = field(default_factory=list)
    quats: list[list[float]] = field(default_factory=list)


@dataclass
class Scan:
    """What the first pass found (see module docstring)."""

    rgb_stamps: np.ndarray
    depth_stamps: np.ndarray
    rgb_size: tuple[int, int]  # (width, height)
    depth_size: tuple[int, int]
    rgb_frame: str
    camera_info: dict[str, Any] | None
    poses: dict[str, PoseSamples]
    tf: TfBuffer
    has_tf: bool
    # pose topic -> messages left out for a non-finite position or orientation (NaN, inf)
    bad_poses: dict[str, int] = field(default_factory=dict)


def default_camera_info(bag: Bag, rgb: str) -> str | None:
    """``<rgb topic's namespace>/camera_info`` if the bag has it, else its only CameraInfo topic."""
    topics = bag.topics()
    guess = str(PurePosixPath(rgb).parent / "camera_info")
    if guess in topics and topics[guess].msgtype == CAMERA_INFO:
        return guess
    infos = [t.name for t in topics.values() if t.msgtype == CAMERA_INFO]
    return infos[0] if len(infos) == 1 else None


def scan(
    bag: Bag, rgb: str, depth: str, camera_info: str | None, pose_topics: list[str], origin: int
) -> Scan:
    """The first pass (module docstring); ``pose_topics`` excludes ``tf:FRAME`` sources.

    tf stamps are stored as seconds after ``origin`` (ns), so that they keep full precision.
    """
    bag.require(rgb, IMAGE_TYPES, "colour")
    bag.require(depth, IMAGE_TYPES, "depth")
    if camera_info is not None:
        bag.require(camera_info, (CAMERA_INFO,), "camera_info")
    for t in pose_topics:
        bag.require(t, POSE_TYPES, "pose")
    topics = bag.topics()
    tf_topics = [t for t in TF_TOPICS if t in topics and topics[t].msgtype in TF_TYPES]
    stamps: dict[str, list[int]] = {rgb: [], depth: []}
    sizes: dict[str, tuple[int, int]] = {}
    rgb_frame = ""
    info = None
    poses = {t: PoseSamples(t, topics[t].msgtype) for t in pose_topics}
    bad: dict[str, int] = {}
    tf = TfBuffer()
    wanted = list(dict.fromkeys([rgb, depth, *pose_topics, *tf_topics]))
    if camera_info is not None:
        wanted.append(camera_info)
    for topic, _, i, raw in bag.raw(wanted):
        if topic == camera_info and info is not None:
            continue  # the first CameraInfo is the one used; the rest are not decoded
        msg = bag.decode(topic, i, raw)
        if topic in (rgb, depth):
            stamps[topic].append(stamp_ns(msg))
            compressed = hasattr(msg, "format")
            if topic not in sizes:
                sizes[topic] = image_size(msg, topic, colour=topic == rgb)
                if topic == rgb:
                    rgb_frame = str(msg.header.frame_id).lstrip("/")
            elif not compressed and (int(msg.width), int(msg.height)) != sizes[topic]:
                w, h = sizes[topic]
                raise DataFormatError(
                    f"{bag.path}: topic {topic}: message {i} is {msg.width}x{msg.height}, "
                    f"the first was {w}x{h} (one image size per topic)"
                )
        if topic == camera_info and info is None:
            info = camera_intrinsics(msg, topic)
        if topic in poses:
            p = poses[topic]
            frame, pos, quat = pose_of(msg, p.msgtype)
            if not np.all(np.isfinite([*pos, *quat])):  # a glitch of the estimator: no pose
                bad[topic] = bad.get(topic, 0) + 1
                continue
            p.stamps.append(stamp_ns(msg))
            p.frames.append(frame)
            p.positions.append(pos)
            p.quats.append(quat)
        if topic in tf_topics:
            for parent, child, s, pos, quat in transforms_of(msg):
                try:
                    tf.add(
                        parent, child, (s - origin) / NS, pos, quat, static=topic == "/tf_static"
                    )
                except ValueError as e:
                    raise DataFormatError(f"{bag.path}: topic {topic}: {e}") from None
    if camera_info is not None and info is None:
        raise DataFormatError(f"{bag.path}: camera_info topic {camera_info!r} has no messages")
    return Scan(
        rgb_stamps=np.asarray(stamps[rgb], np.int64),
        depth_stamps=np.asarray(stamps[depth], np.int64),
        rgb_size=sizes[rgb],
        depth_size=sizes[depth],
        rgb_frame=rgb_frame,
        camera_info=info,
        poses=poses,
        tf=tf,
        has_tf=bool(tf_topics),
        bad_poses=bad,
    )


def list_topics(bag: Bag) -> list[dict[str, Any]]:
    """Per topic: name, type, message count, rate (Hz, from bag times) and, for images,
    the encoding and size of the first message; a role that ``sanet import`` would give it."""
    topics = bag.topics()
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    sample: dict[str, Any] = {}
    images = [t for t, info in topics.items() if info.msgtype in IMAGE_TYPES]
    tfs = {t: {} for t, info in topics.items() if info.msgtype in TF_TYPES}
    for topic, t_ns, i, raw in bag.raw(list(topics)):
        first.setdefault(topic, t_ns)
        last[topic] = t_ns
        if topic in images and i == 0:
            sample[topic] = bag.decode(topic, i, raw)
        if topic in tfs:
            for parent, child, *_ in transforms_of(bag.decode(topic, i, raw)):
                tfs[topic][f"{parent.lstrip('/')} -> {child.lstrip('/')}"] = None
    rows = []
    for name, info in topics.items():
        n, span = info.count, (last.get(name, 0) - first.get(name, 0)) / NS
        rate = (n - 1) / span if n > 1 and span > 0 else None
        row: dict[str, Any] = {"topic": name, "type": info.msgtype, "count": n, "rate_hz": rate}
        msg = sample.get(name)
        if msg is not None:
            if info.msgtype == IMAGE:
                row["encoding"] = str(msg.encoding)
                row["size"] = f"{msg.width}x{msg.height}"
            else:
                row["encoding"] = str(msg.format)
            depthy = row["encoding"] in ("16UC1", "32FC1", "mono16") or "Depth" in row["encoding"]
            row["role"] = "--depth" if depthy else "--rgb"
        elif info.msgtype == CAMERA_INFO:
            row["role"] = "--camera-info"
        elif info.msgtype in POSE_TYPES:
            row["role"] = "--pose"
        elif info.msgtype in TF_TYPES:
            row["role"] = "tf (--pose tf:FRAME, camera pose)"
            row["encoding"] = ", ".join(tfs[name])
        rows.append(row)
    return rows


def format_topics(rows: list[dict[str, Any]]) -> str:
    """A table of :func:`list_topics` for a terminal."""
    lines = [f"{'topic':<40} {'type':<42} {'count':>7} {'rate Hz':>8}  details"]
    for r in rows:
        rate = f"{r['rate_hz']:.2f}" if r["rate_hz"] is not None else "-"
        details = " ".join(str(r[k]) for k in ("encoding", "size") if k in r)
        if "role" in r:
            details = f"{details}  [{r['role']}]".strip()
        lines.append(f"{r['topic']:<40} {r['type']:<42} {r['count']:>7} {rate:>8}  {details}")
    return "\n".join(lines)
