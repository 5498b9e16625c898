"""Labels of recorded robots from their poses, with the simulator's discretiser.

:func:`pose_tracks` gives each robot's world pose at every kept frame: pose topics are
interpolated at the frame stamps (:class:`~sanet.data.recordings.transforms.PoseTrack`)
and carried into the world frame through tf where their ``frame_id`` is another frame;
``tf:FRAME`` sources are looked up in the tf tree. :func:`label_rows` turns those poses
into the rows of ``labels.csv`` with :func:`sanet.labeling.label_track`, the function that
labels the simulated sets, over each stretch of frames where the robot's pose is known
(a frame without a pose gets ``-1`` labels, NaN pose, no box).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sanet.data.format import DataFormatError
from sanet.data.recordings.geometry import pointing_classes
from sanet.data.recordings.scan import Scan
from sanet.data.recordings.sync import NS, ordered
from sanet.data.recordings.transforms import PoseTrack, yaw_of
from sanet.labeling import cell_of, label_track, orientation_class, relative_offset_class
from sanet.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from sanet.data.recordings.config import ImportConfig

Track = tuple[np.ndarray, np.ndarray]  # (F, 4, 4) T_world_robot, (F,) bool: pose known


def pose_tracks(
    cfg: ImportConfig, sc: Scan, world: str | None, origin: int, t: np.ndarray, notes: list[str]
) -> list[Track]:
    """Per pose source of ``cfg.poses``: its poses at the frame times ``t`` (s after ``origin``)."""
    out = []
    for src in cfg.poses:
        try:
            if src.startswith("tf:"):
                frame = src[3:]
                if frame not in sc.tf.frames():
                    raise DataFormatError(
                        f"pose source {src}: tf has no frame {frame!r}; it has {sorted(sc.tf.frames())}"
                    )
                T, ok = sc.tf.lookup(
                    world or sc.tf.root_of(frame), frame, t, cfg.max_pose_gap, cfg.tolerance
                )
                span = None
            else:
                T, ok, span = _topic_track(cfg, sc, src, world, origin, t, notes)
        except ValueError as e:
            if isinstance(e, DataFormatError):
                raise
            raise DataFormatError(f"pose source {src}: {e}") from None
        if not ok.any():
            where = f"its poses span {span[0]:.3f}..{span[1]:.3f} s, " if span else ""
            raise DataFormatError(
                f"pose source {src}: no pose at any of the {len(t)} frames ({where}the frames "
                f"{t.min():.3f}..{t.max():.3f} s after the bag's start); different clocks, or a "
                "pose rate below 1 / --max-pose-gap?"
            )
        if not ok.all():
            notes.append(
                f"pose source {src}: no pose at {int((~ok).sum())} of {len(ok)} frames (not labelled)"
            )
        out.append((T, ok))
    return out


def _topic_track(
    cfg, sc, topic: str, world: str | None, origin: int, t: np.ndarray, notes: list[str]
):
    s = sc.poses[topic]
    idx = ordered(np.asarray(s.stamps, np.int64), topic, notes)
    rel = (np.asarray(s.stamps, np.int64)[idx] - origin) / NS
    track = PoseTrack(rel, np.asarray(s.positions)[idx], np.asarray(s.quats)[idx], source=topic)
    T, ok = track.at(t, cfg.max_pose_gap, cfg.tolerance)
    frames = {s.frames[i] for i in idx}
    if len(frames) > 1:
        raise DataFormatError(f"pose topic {topic}: poses in several frames {sorted(frames)}")
    frame = frames.pop()
    if world is not None and frame and frame != world:
        if not (sc.has_tf and frame in sc.tf.frames()):
            raise DataFormatError(
                f"pose topic {topic}: poses are in frame {frame!r}, which tf does not connect to "
                f"the world frame {world!r} (pass --world-frame {frame} if it is the world)"
            )
        W, known = sc.tf.lookup(world, frame, t, cfg.max_pose_gap, cfg.tolerance)
        T, ok = W @ T, ok & known
    return T, ok, (rel[0], rel[-1])


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each stretch of True values."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _labels(task: TaskSpec, times, poses, observer_cell, orient) -> dict[str, np.ndarray]:
    """label_track, or (a single pose; an arm that never moves) every label but the action."""
    try:
        return label_track(task, times, poses, tuple(observer_cell), orient)
    except ValueError:
        cells = cell_of(task, poses[:, :3])
        rel = relative_offset_class(task, cells, np.asarray(observer_cell))
        out = {ax.upper(): cells[:, i] for i, ax in enumerate(task.axes)}
        out.update({"d" + ax.upper(): rel[:, i] for i, ax in enumerate(task.axes)})
        out["theta"] = orientation_class(task, poses[:, 3]) if orient is None else orient
        out["action"] = np.full(len(times), -1, np.int64)
        return out


def label_rows(
    task: TaskSpec,
    times: np.ndarray,
    tracks: list[Track],
    observer_cell: list[int],
    measures: list[list[dict[str, Any]]],
    pointing_axis: tuple[float, float, float],
    notes: list[str],
) -> list[dict[str, Any]]:
    """Rows of labels.csv (frame-major, then robot) for one episode."""
    n = len(times)
    per_robot = []
    for k, (T, ok) in enumerate(tracks):
        poses = np.full((n, 4), np.nan)
        poses[:, :3] = T[:, :3, 3]
        poses[:, 3] = yaw_of(T[:, :3, :3])
        poses[~ok] = np.nan
        lab = {h: np.full(n, -1, np.int64) for h in task.heads}
        for a, b in _runs(ok):
            orient = None
            if not task.motion_model.heading:  # the effector's pointing
                orient = pointing_classes(task, T[a:b, :3, :3], np.asarray(pointing_axis))
            got = _labels(task, times[a:b], poses[a:b], observer_cell, orient)
            if b - a < 2 or np.all(got["action"] < 0):
                notes.append(
                    f"robot {k}: frames {a}..{b - 1} have no action label (no motion seen)"
                )
            for h, v in got.items():
                lab[h][a:b] = v
        per_robot.append((poses, lab))
    rows = []
    for f in range(n):
        for k, (poses, lab) in enumerate(per_robot):
            x, y, z, yaw = poses[f]
            row = {"frame": f, "time": times[f], "expert": k, "x": x, "y": y, "z": z}
            row.update(yaw=yaw, Z=-1, dZ=-1)
            row.update({h: int(v[f]) for h, v in lab.items()})
            row.update(measures[f][k])
            rows.append(row)
    return rows
