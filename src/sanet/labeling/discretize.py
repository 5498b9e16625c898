"""From continuous poses to discrete labels: grid cell, orientation, action, relative offset.

This is the one place where labels are defined. It works on poses and timestamps
only (never on simulator internals), so the same code labels the simulated worlds
and real recordings whose poses come from odometry or motion capture.

Label definitions (what frame ``t`` gets):

* **Cell** ``(X, Y[, Z])``: ``floor((p - origin) / cell_size)`` per axis. A pose
  outside the grid gets ``-1`` on every axis (the frame is then not a training
  sample for that expert).
* **Orientation** ``theta`` (planar tasks): the class whose heading is nearest to the
  yaw, with wrap-around (a robot half-way through a turn from N to E at 45 degrees
  belongs to whichever is nearer; exactly 45 degrees goes to the lower class index).
  Cartesian tasks' orientation is not a yaw: their world computes the classes and
  passes them to :func:`label_track` as ``orientation`` (the manipulation world: the
  gripper's pointing direction, :mod:`sanet.tasks.manipulation`). The pose's yaw slot
  (the ``yaw`` column of labels.csv) stays a continuous angle in radians for every task
  and is not used for any cartesian label: for the arm it is the base joint's yaw.
* **Action** of frame ``t`` is the motion executed between frames ``t-1`` and ``t``
  (for ``t = 0``: between frames 0 and 1), i.e. what the three frames ``t-2, t-1, t``
  that SA-Net sees can show.

  - planar: yaw rate ``|w| >= angular_threshold`` gives ``turn_left`` (w > 0, counter-
    clockwise) or ``turn_right``; otherwise speed ``>= linear_threshold`` gives
    ``forward``; otherwise ``stop``. A turn in progress is a turn in every frame whose
    interval rotates faster than the threshold; the slow ends of an accelerating
    motion may read as ``stop``. A robot that turns while translating counts as turning.
  - cartesian: the signed axis of largest displacement (``+x``, ``-x``, ``+y``, ...);
    when the speed is below ``linear_threshold`` the frame keeps the label of the last
    motion (the task has no stop action), and still frames before any motion take the
    first motion's label.
* **Relative offset** ``(dX, dY[, dZ])`` = expert cell minus observer cell, classified as
  ``offset + N - 1`` (``2 N - 1`` classes per axis).
"""

from __future__ import annotations

import numpy as np

from sanet.tasks.motion import wrap_angle
from sanet.tasks.spec import TaskSpec


def cell_of(task: TaskSpec, positions: np.ndarray) -> np.ndarray:
    """Grid cells of positions ``(..., ndim)`` (metres); ``-1`` rows for positions off the grid."""
    p = np.asarray(positions, dtype=np.float64)
    if p.shape[-1] < task.ndim:
        raise ValueError(
            f"positions need {task.ndim} coordinates for task {task.name!r}, got shape {p.shape}"
        )
    p = p[..., : task.ndim]
    idx = np.floor((p - np.asarray(task.origin)) / np.asarray(task.cell_size)).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.asarray(task.grid_shape)), axis=-1)
    return np.where(inside[..., None], idx, -1)


def orientation_class(task: TaskSpec, yaw: np.ndarray) -> np.ndarray:
    """Orientation class of each yaw (radians) for planar tasks: nearest heading with wrap."""
    if not task.motion_model.heading:
        raise ValueError(f"task {task.name!r} is {task.motion}: its orientation is not a yaw")
    yaw = np.asarray(yaw, dtype=np.float64)
    heads = np.asarray(task.orientation_yaws)
    diff = np.abs(wrap_angle(yaw[..., None] - heads))
    # argmin takes the first minimum: ties go to the lower class index (documented above)
    return np.argmin(np.round(diff, 9), axis=-1).astype(np.int64)


def action_labels(task: TaskSpec, times: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Action class of every frame of one expert's pose track.

    Args:
        times: ``(T,)`` strictly increasing timestamps in seconds.
        poses: ``(T, 4)`` rows ``(x, y, z, yaw)`` in metres and radians.
    """
    times = np.asarray(times, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 4 or len(times) != len(poses):
        raise ValueError(
            f"action_labels needs times (T,) and poses (T, 4), got {times.shape} and {poses.shape}"
        )
    n = len(times)
    if n < 2:
        raise ValueError("action_labels needs at least two poses to see a motion")
    dt = np.diff(times)
    if np.any(dt <= 0):
        raise ValueError("timestamps must be strictly increasing")
    # interval i covers frames (i, i+1); frame t uses interval t-1, frame 0 uses interval 0
    interval = np.concatenate([[0], np.arange(n - 1)])
    return task.motion_model.action_labels(task, dt, poses)[interval]


def velocity_labels(task: TaskSpec, times: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """The labelled velocity of every frame of one expert's pose track: the motion between
    frames ``t-1`` and ``t`` (frame 0: 0 and 1), as for the action. Planar tasks ``(T, 2)``
    rows ``(v, omega)``: the speed along the interval's mean heading (m/s, negative when
    driving backwards) and the yaw rate (rad/s); cartesian ``(T, ndim)`` world velocities.
    ``times`` and ``poses`` as for :func:`action_labels`."""
    times = np.asarray(times, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    motion = task.motion_model
    if len(times) < 2:
        return np.zeros((len(times), len(motion.velocity_names(task))))
    interval = np.concatenate([[0], np.arange(len(times) - 1)])
    return motion.velocity_labels(task, np.diff(times), poses)[interval]


def relative_offset_class(
    task: TaskSpec, expert_cell: np.ndarray, observer_cell: np.ndarray
) -> np.ndarray:
    """Class of ``expert_cell - observer_cell`` per axis; ``-1`` where the expert is off the grid."""
    e = np.asarray(expert_cell, dtype=np.int64)
    o = np.asarray(observer_cell, dtype=np.int64)
    n = np.asarray(task.grid_shape)
    cls = e - o + n - 1
    off = np.any(e < 0, axis=-1, keepdims=True)
    return np.where(off, -1, cls)


def label_track(
    task: TaskSpec,
    times: np.ndarray,
    poses: np.ndarray,
    observer_cell: tuple[int, ...],
    orientation: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """All discrete labels of one expert's track, keyed by head name (``X``, ``theta``, ``dX``, ...).

    ``orientation`` gives precomputed orientation classes for cartesian tasks (whose
    orientation is not a yaw); planar tasks derive theta from the poses' yaw.
    """
    poses = np.asarray(poses, dtype=np.float64)
    cells = cell_of(task, poses[:, :3])
    rel = relative_offset_class(task, cells, np.asarray(observer_cell))
    out: dict[str, np.ndarray] = {}
    for i, ax in enumerate(task.axes):
        out[ax.upper()] = cells[:, i]
        out["d" + ax.upper()] = rel[:, i]
    if task.motion_model.heading:
        out["theta"] = orientation_class(task, poses[:, 3])
    else:
        if orientation is None:
            raise ValueError(f"task {task.name!r}: cartesian tasks need orientation classes")
        out["theta"] = np.asarray(orientation, dtype=np.int64)
    out["action"] = action_labels(task, times, poses)
    return out
