"""``sanet import``: a ROS recording into the data set format, labelled from poses.

:func:`import_recording` makes one episode per recording (or per pause longer than
``split_gap``) that every command reads like a simulated one: ``rgb/``, ``depth/`` (mm),
``mask/`` (instance ids from :mod:`~sanet.data.recordings.geometry`), ``background/`` (the
per-pixel temporal median of up to 25 frames spread over the episode: a recording has no
view of the empty scene, so a robot that stands still for most of it stays in the
background), ``camera.json``, ``labels.csv`` and ``episode.json`` (with the frames' times and
where everything came from).

* **Camera**: intrinsics from the CameraInfo topic (else from the calibration file);
  ``T_world_camera`` from the calibration file (a JSON with that 4x4 key, such as an
  episode's own camera.json) or from the bag's tf chain world -> camera frame, which must
  stay put during an episode (the format holds one camera pose per episode).
* **Labels**: each robot's pose (Odometry, PoseStamped, PoseWithCovarianceStamped,
  TransformStamped, or a tf frame), interpolated at the frames' stamps, goes through
  :func:`sanet.labeling.label_track`, the code that labels the simulated sets. The
  observer cell is the calibration's ``observer_cell`` or the cell nearest the camera.
  Without pose sources the frames are written with no label rows.
* **Atomicity**: everything is checked in a first pass before a byte is written; the
  episodes are built in a scratch folder beside the output and moved into place only when
  all are complete, so a failure leaves no half-written data set.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import (
    CameraInfo,
    DataFormatError,
    RecordingSet,
    atomic_write_json,
)
from sanet.data.recordings.bagio import Bag
from sanet.data.recordings.camera import camera_pose, intrinsics, load_calibration, world_frame
from sanet.data.recordings.config import ImportConfig
from sanet.data.recordings.geometry import observer_cell_of
from sanet.data.recordings.labels import pose_tracks
from sanet.data.recordings.scan import default_camera_info, scan
from sanet.data.recordings.sync import NS, at_rate, pair_frames, split_episodes
from sanet.data.recordings.writing import EpisodeJob, write_episodes
from sanet.robots import get_robot
from sanet.settings import to_dict
from sanet.tasks import get_task


def recording_format(path: Path) -> str:
    if path.is_dir():
        meta = (path / "metadata.yaml").read_text(errors="replace")
        return "rosbag2-mcap" if "storage_identifier: mcap" in meta else "rosbag2-sqlite3"
    return {".bag": "rosbag1", ".mcap": "mcap", ".db3": "rosbag2-sqlite3"}.get(path.suffix, "?")


def _scratch(out: Path) -> Path:
    return out.parent / f".{out.name}.import-{os.getpid()}"


def import_recording(
    bag_path: str | os.PathLike,
    out: str | os.PathLike,
    cfg: ImportConfig,
    append: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Import one recording into the data set ``out`` (see module docstring); a summary back.

    ``out`` must not exist (or be empty), unless ``append`` adds the recording's episodes to
    an existing data set of the same task.
    """
    start = time.perf_counter()
    bag_path, out = Path(bag_path), Path(out)
    task = get_task(cfg.task)
    first_index, old_meta = 0, None
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is a file, not a data set folder")
    if out.exists() and any(out.iterdir()):
        if not append:
            raise FileExistsError(
                f"{out}: exists and is not empty; choose a new folder or pass --append"
            )
        rs = RecordingSet(out)
        if rs.task.to_dict() != task.to_dict():
            raise ValueError(
                f"{out}: holds a {rs.task.name!r} data set, cannot append a {task.name!r} import"
            )
        old_meta = rs.meta
        first_index = 1 + max((int(p.name[3:]) for p in rs.episode_paths), default=-1)
    cal = load_calibration(cfg.calibration) if cfg.calibration else {}
    if "observer_cell" in cal and len(cal["observer_cell"]) != task.ndim:
        raise DataFormatError(
            f"{cfg.calibration}: observer_cell {cal['observer_cell']} has {len(cal['observer_cell'])} "
            f"axes, task {task.name!r} has {task.ndim}"
        )
    notes: list[str] = []
    with Bag(bag_path) as bag:
        info_topic = cfg.camera_info or default_camera_info(bag, cfg.rgb)
        topic_poses = [p for p in cfg.poses if not p.startswith("tf:")]
        origin = bag.start_ns
        sc = scan(bag, cfg.rgb, cfg.depth, info_topic, topic_poses, origin)
        for topic, n in sc.bad_poses.items():
            notes.append(
                f"{topic}: {n} message(s) with a non-finite pose (NaN or inf) left out; "
                "their frames take the pose interpolated between the neighbouring ones (within "
                f"max_pose_gap {cfg.max_pose_gap} s; otherwise they are not labelled)"
            )
        if any(p.startswith("tf:") for p in cfg.poses) and not sc.has_tf:
            raise DataFormatError(
                f"{bag_path}: pose source tf:... needs /tf or /tf_static, the bag has neither"
            )
        intr = intrinsics(cfg, sc, info_topic, cal, notes)
        world = world_frame(cfg, sc, cal)
        plan = pair_frames(
            sc.rgb_stamps, sc.depth_stamps, cfg.tolerance, (cfg.rgb, cfg.depth), notes
        )
        episodes = [
            at_rate(p, cfg.fps, cfg.rgb, notes) for p in split_episodes(plan, cfg.split_gap)
        ]
        short = [p for p in episodes if len(p) < cfg.min_frames]
        episodes = [p for p in episodes if len(p) >= cfg.min_frames]
        if short:
            notes.append(f"{len(short)} stretch(es) shorter than {cfg.min_frames} frames skipped")
        if not episodes:
            raise DataFormatError(
                f"{bag_path}: no stretch of {cfg.min_frames} or more synchronised frames"
            )
        all_rel = np.concatenate([(p.stamps - origin) / NS for p in episodes])
        tracks = pose_tracks(cfg, sc, world, origin, all_rel, notes)
        ctx = {"cfg": cfg, "task": task, "sc": sc, "cal": cal, "world": world, "notes": notes}
        jobs = _jobs(ctx, episodes, tracks, intr, origin, first_index, bag_path, info_topic)
        scratch = _scratch(out)
        if scratch.exists():
            shutil.rmtree(scratch)
        try:
            scratch.mkdir(parents=True)
            names = write_episodes(bag, cfg, task, jobs, scratch, notes, progress)
            meta = _meta(cfg, task, bag_path, old_meta)
            _commit(scratch, out, names, meta, append=old_meta is not None)
        finally:
            if scratch.exists():
                shutil.rmtree(scratch)
    return {
        "out": str(out),
        "episodes": names,
        "frames": sum(len(j.plan) for j in jobs),
        "recording_seconds": float((sc.rgb_stamps.max() - sc.rgb_stamps.min()) / NS),
        "seconds": time.perf_counter() - start,
        "notes": notes,
    }


def _jobs(
    ctx: dict, episodes, tracks, intr, origin, first_index, bag_path, info_topic
) -> list[EpisodeJob]:
    """One job per episode: its frames, camera (pose, observer cell), robot poses and info."""
    cfg, task, cal = ctx["cfg"], ctx["task"], ctx["cal"]
    jobs, at = [], 0
    for i, p in enumerate(episodes):
        rel = (p.stamps - origin) / NS
        T_cam, cam_src = camera_pose(cfg, ctx["sc"], cal, ctx["world"], rel, ctx["notes"])
        cell = cal.get("observer_cell", observer_cell_of(task, T_cam))
        heading = float(np.arctan2(T_cam[1, 2], T_cam[0, 2]))  # of the optical axis
        cam = CameraInfo(
            **intr,
            T_world_camera=T_cam.tolist(),
            observer_cell=[int(c) for c in cell],
            observer_pose=[*T_cam[:3, 3].tolist(), heading],
            vantage=cfg.vantage if cfg.vantage is not None else str(cal.get("vantage", "")),
        )
        sel = slice(at, at + len(p))
        at += len(p)
        span = max((p.stamps[-1] - p.stamps[0]) / NS, 1e-9)
        info = {
            "world": "recording",
            "scenario": "recording",
            "source": str(bag_path),
            "source_format": recording_format(bag_path),
            "camera_source": cam_src,
            "world_frame": ctx["world"],
            "start_stamp_ns": int(p.stamps[0]),
            "fps": cfg.fps or (len(p) - 1) / span,
            "topics": {"rgb": cfg.rgb, "depth": cfg.depth, "camera_info": info_topic},
            "poses": list(cfg.poses),
        }
        robots = [(T[sel], ok[sel]) for T, ok in tracks]
        jobs.append(EpisodeJob(first_index + i, p, cam, robots, info))
    return jobs


def _meta(cfg: ImportConfig, task, bag_path: Path, old: dict | None) -> dict[str, Any]:
    from importlib.metadata import version

    import cv2

    import sanet
    from sanet.data.format import DATASET_FORMAT_VERSION

    entry = {"path": str(bag_path), "importer": cfg.to_dict()}
    if old is not None:
        return {**old, "recordings": [*old.get("recordings", []), entry]}
    return {
        "task": task.to_dict(),
        "generator": {"importer": cfg.to_dict()},
        **({"robot": to_dict(get_robot(cfg.robot))} if cfg.robot is not None else {}),
        "seed": None,
        "world": "recording",
        "recordings": [entry],
        "format_version": DATASET_FORMAT_VERSION,
        "versions": {
            "sanet": sanet.__version__,
            "rosbags": version("rosbags"),
            "numpy": np.__version__,
            "opencv": cv2.__version__,
        },
    }


def _commit(scratch: Path, out: Path, names: list[str], meta: dict, append: bool) -> None:
    """Move the finished episodes into place: the whole folder for a new data set, else one
    episode folder at a time (each rename atomic), then the updated meta.json."""
    if not append:
        atomic_write_json(scratch / "meta.json", meta)
        if out.exists():
            out.rmdir()  # empty (checked before the import began)
        os.replace(scratch, out)
        return
    (out / "episodes").mkdir(exist_ok=True)
    for name in names:
        os.replace(scratch / "episodes" / name, out / "episodes" / name)
    atomic_write_json(out / "meta.json", meta)
