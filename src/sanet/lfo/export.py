"""Trajectories out, for the tools that learn from them: JSON lines, a LeRobot-style data set,
and NumPy archives in the layout of the ``imitation`` library.

Every format carries the task's vocabularies, so a class index can always be read back as
a cell, an orientation name or an action name. :func:`export_files` returns the files as
bytes keyed by relative path (the caller writes them atomically, see ``sanet export``).

**JSONL** (``trajectories.jsonl``): one JSON object per line and trajectory::

    {"schema": "sanet.trajectory/1", "task": "patrol", "source": "ground_truth",
     "episode": "ep_00000", "expert": 0, "terminal": true,
     "state_heads": ["X", "Y", "theta"], "orientations": ["N", "E", "S", "W"],
     "actions": ["forward", "stop", "turn_left", "turn_right"],
     "steps": [{"frame": 0, "time": 0.0, "state": [10, 1, 0], "action": 0,
                "confidence": {"X": 0.98, ...}}, ...,
               {"frame": 7, "time": 2.333, "state": [10, 2, 0], "action": null}]}

``state`` holds class indices in ``state_heads`` order; ``action`` is the index of the
action taken in that state (the motion to the next step), ``null`` on the last step;
``confidence`` (predictions only) is the probability SA-Net gave each chosen class.
Where the source has the continuous pose and velocity (the ground truth; a frame folder's
predictions), each step also has ``pose`` and ``velocity`` (the components named by the
trajectory's ``pose_names`` and ``velocity_names``: ``x, y, yaw`` and ``v, omega`` for
ground robots, ``x, y, z`` and ``vx, vy, vz`` for end effectors, SI units).

**LeRobot** (a folder, codebase v3.0 layout, written with pyarrow; no lerobot needed):
``data/chunk-000/file-000.parquet`` with one row per step that has an action:
``observation.state`` (float32 list, the state indices), ``action`` (float32, the action
index: a feature of shape [1], which LeRobot reads as a scalar), ``timestamp`` (float32 s
since the trajectory's first step),
``frame_index``, ``episode_index`` (one LeRobot episode per trajectory), ``index``,
``task_index`` (int64) and ``next.done`` (bool, true on the last step of a terminal
trajectory); with the continuous pose, also ``observation.pose`` and
``observation.velocity`` (float32 lists, the step's) and ``action.velocity`` (the velocity
of the motion to the next step, as ``action`` is its class); ``meta/info.json`` (features, fps, counts, and the vocabularies under
``sanet``), ``meta/episodes/chunk-000/file-000.parquet`` (per episode: length, row range,
source episode, expert, frames, final state), ``meta/tasks.parquet`` (indexed by the task
text, as pandas reads it, with its ``task_index``) and ``meta/stats.json``.

**NPZ** (``imitation``'s ``np.savez_compressed`` layout, loadable by
``imitation.data.serialize.load``): ``obs`` (sum of T_i, S) int64 states, ``acts`` (sum
of T_i - 1,) int64, ``infos`` (a record array, one record per action: ``episode``,
``expert``, ``frame``, ``time``), ``terminal`` (N,) bool, ``indices`` (N - 1,) the
cumulative action counts at which ``acts`` splits; plus ``state_heads``, ``orientations``,
``action_names``, ``episodes``, ``experts`` and ``times`` (sum of T_i,) float64, aligned
with ``obs``, for readers that want them (imitation ignores them), and with the continuous
pose ``poses`` and ``velocities`` (float64, aligned with ``obs``) with ``pose_names`` and
``velocity_names``. No array holds Python
objects: ``np.load`` reads every one without ``allow_pickle``.
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np

from sanet.lfo.trajectories import Trajectory, pose_names
from sanet.tasks import TaskSpec

FORMATS = ("jsonl", "lerobot", "npz")
SCHEMA = "sanet.trajectory/1"


def _vocab(task: TaskSpec) -> dict[str, Any]:
    return {
        "state_heads": list(task.state_heads),
        "orientations": list(task.orientations),
        "actions": list(task.actions),
    }


def _continuous_names(task: TaskSpec, trajs: list[Trajectory]) -> dict[str, list[str]]:
    pn, vn = pose_names(task)
    out = {}
    if all(tr.poses is not None for tr in trajs):
        out["pose_names"] = list(pn)
    if all(tr.velocities is not None for tr in trajs):
        out["velocity_names"] = list(vn)
    return out


def jsonl_bytes(trajs: list[Trajectory], task: TaskSpec, source: str) -> bytes:
    lines = []
    for tr in trajs:
        steps = []
        for t in range(len(tr.frames)):
            step: dict[str, Any] = {
                "frame": int(tr.frames[t]),
                "time": round(float(tr.times[t]), 6),
                "state": tr.states[t].tolist(),
                "action": int(tr.actions[t]) if t < len(tr.actions) else None,
            }
            if tr.confidence:
                step["confidence"] = {h: round(float(v[t]), 6) for h, v in tr.confidence.items()}
            if tr.poses is not None:
                step["pose"] = [round(float(v), 6) for v in tr.poses[t]]
            if tr.velocities is not None:
                step["velocity"] = [round(float(v), 6) for v in tr.velocities[t]]
            steps.append(step)
        obj = {"schema": SCHEMA, "task": task.name, "source": source, "episode": tr.episode}
        obj.update(expert=tr.expert, terminal=tr.terminal, **_vocab(task))
        obj.update(_continuous_names(task, [tr]), steps=steps)
        lines.append(json.dumps(obj))
    return ("\n".join(lines) + "\n" if lines else "").encode()


def npz_bytes(trajs: list[Trajectory], task: TaskSpec) -> bytes:
    if not trajs:
        raise ValueError("no trajectory to export (every expert run is shorter than two frames)")
    width = max(len(tr.episode) for tr in trajs)
    infos = np.array(
        [
            (tr.episode, tr.expert, int(tr.frames[t]), float(tr.times[t]))
            for tr in trajs
            for t in range(len(tr.actions))
        ],
        dtype=[("episode", f"U{width}"), ("expert", "i8"), ("frame", "i8"), ("time", "f8")],
    )
    continuous = {}
    if all(tr.poses is not None and tr.velocities is not None for tr in trajs):
        pn, vn = pose_names(task)
        continuous = {
            "poses": np.concatenate([tr.poses for tr in trajs]).astype(np.float64),
            "velocities": np.concatenate([tr.velocities for tr in trajs]).astype(np.float64),
            "pose_names": np.array(pn),
            "velocity_names": np.array(vn),
        }
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        **continuous,
        obs=np.concatenate([tr.states for tr in trajs]),
        acts=np.concatenate([tr.actions for tr in trajs]),
        infos=infos,
        terminal=np.array([tr.terminal for tr in trajs]),
        indices=np.cumsum([len(tr) for tr in trajs[:-1]], dtype=np.int64),
        state_heads=np.array(task.state_heads),
        orientations=np.array(task.orientations),
        action_names=np.array(task.actions),
        episodes=np.array([tr.episode for tr in trajs]),
        experts=np.array([tr.expert for tr in trajs], dtype=np.int64),
        times=np.concatenate([np.asarray(tr.times, np.float64) for tr in trajs]),
    )
    return buf.getvalue()


def _parquet(table) -> bytes:
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def _fps(trajs: list[Trajectory]) -> float:
    dt = np.concatenate([np.diff(tr.times) for tr in trajs])
    fps = 1.0 / float(np.median(dt)) if len(dt) and np.median(dt) > 0 else 0.0
    return int(round(fps)) if abs(fps - round(fps)) < 1e-3 else round(fps, 6)


def _stats(x: np.ndarray) -> dict[str, list[float]]:
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    out = {k: getattr(x, k)(0).tolist() for k in ("min", "max", "mean", "std")}
    return {**out, "count": [len(x)]}


def lerobot_files(trajs: list[Trajectory], task: TaskSpec, source: str) -> dict[str, bytes]:
    import pyarrow as pa

    if not trajs:
        raise ValueError("no trajectory to export (every expert run is shorter than two frames)")
    S = len(task.state_heads)
    state, action, ts, frame_i, ep_i, done = [], [], [], [], [], []
    episodes = []
    for e, tr in enumerate(trajs):
        n = len(tr)
        start = len(action)
        state += tr.states[:n].astype(np.float32).tolist()
        action += [float(a) for a in tr.actions]
        ts += (tr.times[:n] - tr.times[0]).astype(np.float32).tolist()
        frame_i += list(range(n))
        ep_i += [e] * n
        done += [False] * (n - 1) + [tr.terminal]
        episodes.append(
            {
                "episode_index": e,
                "tasks": [_task_text(task)],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": start,
                "dataset_to_index": start + n,
                "source_episode": tr.episode,
                "expert": tr.expert,
                "frames": tr.frames.tolist(),
                "terminal": tr.terminal,
                "final_state": tr.states[-1].tolist(),
            }
        )
    total = len(action)
    pn, vn = pose_names(task)
    cont = {}
    if all(tr.poses is not None and tr.velocities is not None for tr in trajs):
        # the pose and velocity at each step; the action's: the velocity of the motion to
        # the next step (the next frame's, as its discrete action is)
        cont["observation.pose"] = (pn, np.concatenate([tr.poses[: len(tr)] for tr in trajs]))
        cont["observation.velocity"] = (
            vn,
            np.concatenate([tr.velocities[: len(tr)] for tr in trajs]),
        )
        cont["action.velocity"] = (vn, np.concatenate([tr.velocities[1:] for tr in trajs]))
    data = pa.table(
        {
            **{
                k: pa.array(v.astype(np.float32).tolist(), type=pa.list_(pa.float32(), len(n)))
                for k, (n, v) in cont.items()
            },
            "observation.state": pa.array(state, type=pa.list_(pa.float32(), S)),
            "action": pa.array(action, type=pa.float32()),
            "timestamp": pa.array(ts, type=pa.float32()),
            "frame_index": pa.array(frame_i, type=pa.int64()),
            "episode_index": pa.array(ep_i, type=pa.int64()),
            "index": pa.array(np.arange(total), type=pa.int64()),
            "task_index": pa.array(np.zeros(total, np.int64), type=pa.int64()),
            "next.done": pa.array(done, type=pa.bool_()),
        }
    )
    scalar = {"dtype": "int64", "shape": [1], "names": None}
    features = {
        "observation.state": {"dtype": "float32", "shape": [S], "names": list(task.state_heads)},
        **{
            k: {"dtype": "float32", "shape": [len(n)], "names": list(n)}
            for k, (n, _) in cont.items()
        },
        "action": {"dtype": "float32", "shape": [1], "names": ["action"]},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": scalar,
        "episode_index": scalar,
        "index": scalar,
        "task_index": scalar,
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
    }
    info = {
        "codebase_version": "v3.0",
        "robot_type": f"sanet-observed-{task.name}",
        "total_episodes": len(trajs),
        "total_frames": total,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": _fps(trajs),
        "splits": {"train": f"0:{len(trajs)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": features,
        "sanet": {"schema": SCHEMA, "task": task.name, "source": source, **_vocab(task)},
    }
    stats = {"observation.state": _stats(np.array(state)), "action": _stats(np.array(action))}
    stats["timestamp"] = _stats(np.array(ts))
    stats.update({k: _stats(v) for k, (_, v) in cont.items()})
    tasks = _indexed_table("task", [_task_text(task)], {"task_index": pa.array([0], pa.int64())})
    return {
        "data/chunk-000/file-000.parquet": _parquet(data),
        "meta/episodes/chunk-000/file-000.parquet": _parquet(pa.Table.from_pylist(episodes)),
        "meta/tasks.parquet": _parquet(tasks),
        "meta/info.json": (json.dumps(info, indent=2) + "\n").encode(),
        "meta/stats.json": (json.dumps(stats, indent=2) + "\n").encode(),
    }


def _indexed_table(index: str, keys: list[str], columns: dict[str, Any]):
    """A pyarrow table that pandas reads back indexed by ``index`` (LeRobot reads its
    ``meta/tasks.parquet`` so: the task text as the index), written without pandas: the
    index is a column named in the schema's pandas metadata."""
    import pyarrow as pa

    fields = {**columns, index: pa.array(keys, pa.string())}
    meta = {
        "index_columns": [index],
        "column_indexes": [],
        "columns": [
            {
                "name": n,
                "field_name": n,
                "pandas_type": "unicode" if n == index else str(v.type),
                "numpy_type": "object" if n == index else str(v.type),
                "metadata": None,
            }
            for n, v in fields.items()
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    return pa.table(fields).replace_schema_metadata({"pandas": json.dumps(meta)})


def _task_text(task: TaskSpec) -> str:
    return f"observed {task.name} expert"


def export_files(
    trajs: list[Trajectory], task: TaskSpec, fmt: str, source: str
) -> dict[str, bytes]:
    """The files of an export, keyed by path relative to the output (``""``: the output file
    itself, for jsonl and npz; a folder's files for lerobot)."""
    if fmt == "jsonl":
        return {"": jsonl_bytes(trajs, task, source)}
    if fmt == "npz":
        return {"": npz_bytes(trajs, task)}
    if fmt == "lerobot":
        return lerobot_files(trajs, task, source)
    raise ValueError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
