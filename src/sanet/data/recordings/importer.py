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
from dataclasses import asdict, dataclass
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
from sanet.data.recordings.geometry import observer_cell_of, parse_extent
from sanet.data.recordings.labels import pose_tracks
from sanet.data.recordings.scan import default_camera_info, scan
from sanet.data.recordings.sync import NS, at_rate, pair_frames, split_episodes
from sanet.data.recordings.writing import EpisodeJob, write_episodes
from sanet.tasks import get_task


@dataclass
class ImportConfig:
    """How a recording is read, synchronised and labelled (recorded in meta.json).

    Attributes:
        rgb, depth: colour and depth topics (Image or CompressedImage; depth registered to
            colour, 16UC1 mm or 32FC1 m, at the colour resolution).
        camera_info: CameraInfo topic; None: ``<rgb namespace>/camera_info`` or the bag's only one.
        poses: one pose source per observed robot: a topic, or ``tf:FRAME``.
        task: the task whose discretiser labels the poses.
        calibration: JSON file with ``T_world_camera`` (4x4, row-major; camera axes x right,
            y down, z forward), optionally intrinsics, ``observer_cell``, ``vantage``,
            ``world_frame``. None: the camera pose comes from tf.
        world_frame: the tf frame poses are expressed in; None: the calibration's, else the
            root of the tf tree.
        camera_frame: tf frame of the camera (optical axes); None: the colour images' frame_id.
        fps: rate at which frames are kept (the model's training rate); None: every frame.
        tolerance: seconds within which a depth frame pairs with a colour frame, and within
            which a pose sample is used where it cannot be interpolated.
        max_pose_gap: seconds between two pose samples beyond which no pose is interpolated.
        split_gap: a pause (s) in the images longer than this starts a new episode.
        extent: robot volume, ``cylinder:R,H`` or ``box:SX,SY,SZ``; None: the task's default.
        pointing_axis: for cartesian tasks, the pose frame's axis that is the tool's
            pointing direction (its nearest signed world axis is the orientation class).
        vantage: name recorded as the episodes' vantage point (None: the calibration's).
        min_frames: episodes with fewer frames are skipped.
    """

    rgb: str
    depth: str
    camera_info: str | None = None
    poses: tuple[str, ...] = ()
    task: str = "patrol"
    calibration: str | None = None
    world_frame: str | None = None
    camera_frame: str | None = None
    fps: float | None = None
    tolerance: float = 0.02
    max_pose_gap: float = 0.25
    split_gap: float | None = None
    extent: str | None = None
    pointing_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    vantage: str | None = None
    min_frames: int = 3

    def __post_init__(self) -> None:
        self.poses = tuple(self.poses)
        self.pointing_axis = tuple(float(v) for v in self.pointing_axis)
        for name in ("rgb", "depth"):
            if not getattr(self, name):
                raise ValueError(f"import: the {name} topic must be given")
        if self.rgb == self.depth:
            raise ValueError(f"import: colour and depth must be two topics, both are {self.rgb!r}")
        for p in self.poses:
            if not p or p == "tf:":
                raise ValueError(f"import: pose source {p!r} must be a topic or tf:FRAME")
        if len(set(self.poses)) != len(self.poses):
            raise ValueError(f"import: pose sources {list(self.poses)} name one source twice")
        get_task(self.task)
        if self.fps is not None and not 0 < self.fps <= 1000:
            raise ValueError(f"import: fps must be in (0, 1000], got {self.fps}")
        if not self.tolerance > 0 or not self.max_pose_gap > 0:
            raise ValueError("import: tolerance and max_pose_gap must be positive")
        if self.split_gap is not None and not self.split_gap > 0:
            raise ValueError(f"import: split_gap must be positive, got {self.split_gap}")
        if self.extent is not None:
            parse_extent(self.extent)
        if len(self.pointing_axis) != 3 or not np.any(self.pointing_axis):
            raise ValueError(
                f"import: pointing_axis must be a non-zero 3-vector, got {self.pointing_axis}"
            )
        if self.min_frames < 1:
            raise ValueError(f"import: min_frames must be >= 1, got {self.min_frames}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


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
