"""Per-expert state-action trajectories from per-frame labels, recognised or ground truth.

Sources (read from their documented on-disk formats with ``csv`` and ``json`` only):

* a data set's ground truth: ``meta.json`` (the task) and each complete episode's
  ``labels.csv`` (see the README's data set format);
* predictions written by ``sanet predict``: CSV or JSON lines, one row per (frame,
  expert) for a data set (columns ``episode, frame, expert``) or per (frame, track) for a
  folder of frames (``frame, found, track_id``); orientation and action are class names,
  cells are indices; columns this reader does not use (probabilities, boxes, decoded
  values such as ``X_decoded``) are ignored.

Where the source has them, every frame also carries the expert's continuous pose and
velocity (:func:`pose_names`): the ground truth's from ``labels.csv`` (the velocity of
frame ``t`` is the motion between ``t-1`` and ``t``, as for the action,
:func:`~sanet.labeling.velocity_labels`); a prediction's from the ``pose_*`` and
``velocity_*`` columns of ``sanet predict`` rows (a data set's smoothed over each expert's
track, a frame folder's the live track filter's).

A trajectory is one expert's stretch of consecutive frames (at the source's frame step)
where every state head and the action are known; a missing frame or an off-grid label
ends it. States are ``[X, Y, (Z), theta]`` class indices; ``actions[t]`` is the action
taken in ``states[t]``, i.e. the motion between frames ``t`` and ``t + 1``, which SA-Net
labels on frame ``t + 1`` (a frame's action is the motion that led to it). So a
trajectory of ``T`` states has ``T - 1`` actions, the layout of ``imitation``'s
``Trajectory`` (``obs`` one longer than ``acts``).
"""

from __future__ import annotations

import csv
import json
import os
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sanet.labeling import velocity_labels
from sanet.tasks import TASKS, TaskSpec, get_task


@dataclass
class Trajectory:
    """One expert's (state, action) sequence with frame numbers and times (s)."""

    episode: str
    expert: int
    frames: np.ndarray  # (T,) int
    times: np.ndarray  # (T,) seconds since the episode's first frame
    states: np.ndarray  # (T, S) int: state heads' class indices
    actions: np.ndarray  # (T - 1,) int: action taken in states[t]
    terminal: bool  # the trajectory runs to its episode's last frame
    confidence: dict[str, np.ndarray] = field(default_factory=dict)  # head -> (T,) p of the class
    poses: np.ndarray | None = None  # (T, P) float: the pose_names(task)[0] values
    velocities: np.ndarray | None = None  # (T, V) float: the pose_names(task)[1] values

    def __len__(self) -> int:
        return len(self.actions)


@dataclass
class FrameLabel:
    episode: str
    expert: int
    frame: int
    time: float
    labels: dict[str, int]
    confidence: dict[str, float] = field(default_factory=dict)
    pose: tuple[float, ...] | None = None
    velocity: tuple[float, ...] | None = None


def pose_names(task: TaskSpec) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The continuous pose's and velocity's components: ground robots ``(x, y, yaw)`` (m,
    rad) and ``(v, omega)`` (m/s along the heading, rad/s); end effectors ``(x, y, z)`` and
    ``(vx, vy, vz)``."""
    motion = task.motion_model
    return motion.pose_names(task), motion.velocity_names(task)


def _floats(r: dict[str, Any], prefix: str, names: tuple[str, ...]) -> tuple[float, ...] | None:
    nested = r.get(prefix)  # a JSON line's {"pose": {...}}, or flat pose_x columns
    vals = [nested.get(n) if isinstance(nested, dict) else r.get(f"{prefix}_{n}") for n in names]
    if any(v in (None, "") for v in vals):
        return None
    return tuple(float(v) for v in vals)


def _read_table(path: Path) -> list[dict[str, Any]]:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such predictions file") from None
    if path.suffix in (".jsonl", ".json"):
        rows = []
        for i, line in enumerate(text.splitlines(), 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise ValueError(f"{path}:{i}: not a JSON line ({e})") from None
        return rows
    return list(csv.DictReader(text.splitlines()))


def _class(value: Any, head: str, names: tuple[str, ...] | None, where: str) -> int:
    """A class index from a prediction cell: a class name (theta, action) or an integer."""
    if names is not None and value in names:
        return names.index(value)
    try:
        f = float(value)
    except (TypeError, ValueError):
        want = f"one of {list(names)} or an index" if names else "an integer class index"
        raise ValueError(f"{where}: column {head!r} holds {value!r}, expected {want}") from None
    if f != int(f):
        raise ValueError(f"{where}: column {head!r} holds {value!r}, not a class index")
    return int(f)


def _label(value: Any) -> int | None:
    """A cell label of a prediction row (a JSON line's ``{"label": ...}`` or a number)."""
    if isinstance(value, dict):
        value = value.get("label")
    try:
        return int(float(value))
    except (TypeError, ValueError):
        return None


def _heads(task: TaskSpec) -> tuple[str, ...]:
    return (*task.state_heads, "action")


def infer_task(rows: list[dict[str, Any]], path: Path) -> TaskSpec:
    """The built-in task the result lines name (``task``), else the one whose orientation
    names the predictions use and whose grid holds every predicted cell (tasks with the same
    headings differ in their grids)."""
    named = {r.get("task") for r in rows if r.get("task")}
    if len(named) == 1 and next(iter(named)) in TASKS:  # a result line names its task
        return TASKS[next(iter(named))]
    seen = {r.get("theta") for r in rows if r.get("theta") not in (None, "")}
    hits = [t for t in TASKS.values() if seen and seen <= set(t.orientations)]

    def fits(task: TaskSpec) -> bool:
        for axis, size in zip(task.state_heads, task.grid_shape, strict=False):
            cells = [_label(r.get(axis)) for r in rows]
            if any(c is not None and not 0 <= c < size for c in cells):
                return False
        return True

    hits = [t for t in hits if fits(t)] if len(hits) > 1 else hits
    if len(hits) != 1:
        raise ValueError(
            f"{path}: cannot tell the task from the predictions (theta values {sorted(map(str, seen))[:6]}); "
            f"pass --task ({', '.join(TASKS)}) or --data"
        )
    return hits[0]


def frames_from_predictions(
    path: str | os.PathLike,
    task: TaskSpec | None,
    times: dict[str, dict[int, float]] | None = None,
    fps: float | None = None,
    episode: str | None = None,
) -> tuple[TaskSpec, list[FrameLabel]]:
    """Per-frame labels of a ``sanet predict`` output (module docstring).

    Times come from ``times`` (episode -> frame -> s, see :func:`dataset_times`), else
    ``frame / fps``. Rows of a frame folder (no ``episode`` column) go to ``episode``
    (default: the file's stem); rows with ``found`` false or no expert/track are skipped.
    """
    path = Path(path)
    rows = _read_table(path)
    task = task or infer_task(rows, path)
    names = {"theta": task.orientations, "action": task.actions}
    out = []
    for i, r in enumerate(rows, 1):
        where = f"{path}:{i + (path.suffix == '.csv')}"
        if str(r.get("found", True)).lower() in ("false", "0"):
            continue
        expert = r.get("expert", r.get("track_id"))
        if expert in (None, ""):
            continue
        ep = str(r.get("episode") or episode or path.stem)
        missing = [h for h in ("frame", *_heads(task)) if h not in r]
        if missing:
            raise ValueError(
                f"{where}: predictions lack the column(s) {missing} of task {task.name!r}"
            )
        frame = _class(r["frame"], "frame", None, where)
        labels = {h: _class(r[h], h, names.get(h), where) for h in _heads(task)}
        conf = {h: float(r[f"p_{h}"]) for h in _heads(task) if r.get(f"p_{h}") not in (None, "")}
        if times is not None:
            if ep not in times or frame not in times[ep]:
                raise ValueError(
                    f"{where}: episode {ep!r} frame {frame} is not in the --data given"
                )
            t = times[ep][frame]
        elif fps is not None:
            t = frame / fps
        else:
            raise ValueError(
                f"{path}: predictions carry no timestamps; pass --data (the data set or frame folder they were made on) or --fps"
            )
        pn, vn = pose_names(task)
        out.append(
            FrameLabel(
                ep,
                _class(expert, "expert", None, where),
                frame,
                t,
                labels,
                conf,
                _floats(r, "pose", pn),
                _floats(r, "velocity", vn),
            )
        )
    return task, out


def _episodes(root: Path) -> list[Path]:
    if (root / "episode.json").exists():
        return [root]
    return sorted(
        p.parent
        for p in (root / "episodes").glob("ep_*/episode.json")
        if not p.parent.name.endswith(".partial")
    )


def dataset_task(root: str | os.PathLike) -> TaskSpec:
    meta = Path(root) / "meta.json"
    try:
        return TaskSpec.from_dict(json.loads(meta.read_text())["task"])
    except FileNotFoundError:
        raise FileNotFoundError(f"{meta}: not a data set (meta.json is missing)") from None
    except (KeyError, json.JSONDecodeError) as e:
        raise ValueError(f"{meta}: no readable task ({e})") from None


def dataset_times(root: str | os.PathLike) -> dict[str, dict[int, float]]:
    """Episode -> frame -> time (s) of a data set or of one episode/frame folder: the frames'
    own times (``episode.json`` ``frame_times``, else labels.csv), else ``frame / fps``."""
    root = Path(root)
    eps = _episodes(root)
    if not eps:
        raise ValueError(
            f"{root}: neither a data set nor an episode (no episode.json), so it has no frame times"
        )
    out = {}
    for ep in eps:
        info = json.loads((ep / "episode.json").read_text())
        if "frame_times" in info:
            out[ep.name] = {i: float(t) for i, t in enumerate(info["frame_times"])}
            continue
        table = {int(r["frame"]): float(r["time"]) for r in _read_table(ep / "labels.csv")}
        n = int(info.get("frames", 0))
        fps = float(info.get("fps", 0) or 0)
        for f in range(n):
            if f not in table and fps > 0:
                table[f] = f / fps
        out[ep.name] = table
    return out


def frames_from_dataset(
    root: str | os.PathLike, min_visible: float = 0.0
) -> tuple[TaskSpec, list[FrameLabel]]:
    """Per-frame ground-truth labels of every complete episode of a data set."""
    root = Path(root)
    task = dataset_task(root)
    pn, _ = pose_names(task)
    out = []
    for ep in _episodes(root):
        rows = _read_table(ep / "labels.csv")
        vel = _label_velocities(task, rows)
        for i, r in enumerate(rows, 2):
            if float(r["visible"]) < min_visible:
                continue
            where = f"{ep / 'labels.csv'}:{i}"
            labels = {h: _class(r[h], h, None, where) for h in _heads(task)}
            key = (int(r["expert"]), int(r["frame"]))
            out.append(
                FrameLabel(
                    ep.name,
                    key[0],
                    key[1],
                    float(r["time"]),
                    labels,
                    pose=tuple(float(r[n]) for n in pn),
                    velocity=vel[key],
                )
            )
    return task, out


def _label_velocities(task: TaskSpec, rows: list[dict[str, Any]]) -> dict:
    """(expert, frame) -> the labelled velocity of an episode's label rows."""
    by: dict[int, list] = defaultdict(list)
    for r in rows:
        by[int(r["expert"])].append(r)
    out = {}
    for k, rs in by.items():
        rs = sorted(rs, key=lambda r: int(r["frame"]))
        t = np.array([float(r["time"]) for r in rs])
        poses = np.array([[float(r[c]) for c in ("x", "y", "z", "yaw")] for r in rs])
        v = velocity_labels(task, t, poses)
        out.update({(k, int(r["frame"])): tuple(map(float, v[i])) for i, r in enumerate(rs)})
    return out


def build_trajectories(task: TaskSpec, frames: list[FrameLabel]) -> list[Trajectory]:
    """Cut per-frame labels into trajectories (module docstring), ordered by episode, expert, frame."""
    by_expert: dict[tuple[str, int], list[FrameLabel]] = defaultdict(list)
    last_frame: dict[str, int] = {}
    for f in frames:
        by_expert[(f.episode, f.expert)].append(f)
        last_frame[f.episode] = max(last_frame.get(f.episode, f.frame), f.frame)
    step_of = {}
    for ep in last_frame:  # the frame step of the source (1, or N for predict --every N)
        diffs = Counter()
        for (e, _), fs in by_expert.items():
            if e == ep:
                fr = np.unique([f.frame for f in fs])
                diffs.update(np.diff(fr).tolist())
        step_of[ep] = diffs.most_common(1)[0][0] if diffs else 1
    out = []
    for (ep, expert), fs in sorted(by_expert.items()):
        fs = sorted(fs, key=lambda f: f.frame)
        dup = [a.frame for a, b in zip(fs, fs[1:], strict=False) if a.frame == b.frame]
        if dup:
            raise ValueError(f"episode {ep!r} expert {expert}: several rows for frame {dup[0]}")
        runs, cur = [], []
        for f in fs:
            good = all(v >= 0 for v in f.labels.values())
            if cur and (not good or f.frame - cur[-1].frame != step_of[ep]):
                runs.append(cur)
                cur = []
            if good:
                cur.append(f)
        runs.append(cur)
        for seg in runs:
            if len(seg) >= 2:
                out.append(_trajectory(task, ep, expert, seg, seg[-1].frame == last_frame[ep]))
    return out


def _trajectory(
    task: TaskSpec, ep: str, expert: int, seg: list[FrameLabel], terminal: bool
) -> Trajectory:
    conf = {}
    for h in _heads(task):
        if all(h in f.confidence for f in seg):
            conf[h] = np.array([f.confidence[h] for f in seg])
    poses = np.array([f.pose for f in seg]) if all(f.pose for f in seg) else None
    vels = np.array([f.velocity for f in seg]) if all(f.velocity for f in seg) else None
    return Trajectory(
        episode=ep,
        expert=expert,
        frames=np.array([f.frame for f in seg], dtype=np.int64),
        times=np.array([f.time for f in seg], dtype=np.float64),
        states=np.array([[f.labels[h] for h in task.state_heads] for f in seg], dtype=np.int64),
        actions=np.array([f.labels["action"] for f in seg[1:]], dtype=np.int64),
        terminal=terminal,
        confidence=conf,
        poses=poses,
        velocities=vels,
    )


def load_trajectories(
    source: str | os.PathLike,
    task: str | None = None,
    data: str | os.PathLike | None = None,
    fps: float | None = None,
    episode: str | None = None,
    min_visible: float = 0.0,
) -> tuple[TaskSpec, list[Trajectory], str]:
    """Trajectories of a data set's ground truth or of a predictions file; ``(task, trajs,
    "ground_truth" | "predictions")``. For predictions, the task is ``task``, else that of
    the data set ``data``, else inferred from the names; times come from ``data`` or ``fps``;
    a frame folder's rows are named ``episode``, else ``data``'s folder name."""
    if (Path(source) / "meta.json").exists():
        spec, frames = frames_from_dataset(source, min_visible)
        return spec, build_trajectories(spec, frames), "ground_truth"
    is_set = data is not None and (Path(data) / "meta.json").exists()
    spec = get_task(task) if task else (dataset_task(data) if is_set else None)
    times = dataset_times(data) if data is not None else None
    if episode is None and data is not None and not is_set:
        episode = Path(data).name
    spec, frames = frames_from_predictions(source, spec, times, fps, episode)
    return spec, build_trajectories(spec, frames), "predictions"
