"""Scores of the continuous pose and velocity of live results against ``labels.csv``.

Three estimates of each found robot-frame are scored (see :mod:`sanet.decoding.pose`):

* ``measured``: the model's own regression of that frame;
* ``filtered``: the track's causal Kalman filter at that frame (the result's ``pose`` and
  ``velocity``: what the live path hands on);
* ``smoothed``: the same filter run over the whole track and smoothed backwards (what an
  offline user of a recording gets).

and, where the caller gives one, a **reference** method's own estimate of the same
robot-frames (the centroid method's marker point: ``sanet cv`` and ``sanet evaluate
--live`` name it ``centroid``), scored on position only.

Per estimate: the position error (cm; Euclidean over the task's axes), the heading error
(degrees, ground robots; over 90 is a front/back flip), the velocity error (``|v|`` m/s,
``|omega|`` rad/s; end effectors the speed of the velocity difference) and the sigma
calibration: the share of per-axis errors within 1 and 2 standard deviations (a
calibrated Gaussian has 68.3 % and 95.4 %). Each figure is given over all found
robot-frames and split by the labelled motion of the frame: ``moving`` (speed at or over
the task's ``linear_threshold``), ``turning`` (yaw rate at or over
``angular_threshold``; ground robots) and ``stopped``, from
:func:`~sanet.labeling.velocity_labels` (the motion between ``t-1`` and ``t``).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from sanet.decoding.pose import PoseEstimate, smooth_track, wrap
from sanet.labeling import velocity_labels

KINDS = ("measured", "filtered", "smoothed")


def motion_of(task, vel: np.ndarray) -> str:
    """``moving``, ``turning`` or ``stopped`` from a labelled velocity row."""
    return task.motion_model.motion_of(task, vel)


def smoothed_tracks(results, task, cfg=None) -> dict[tuple[Any, int], PoseEstimate]:
    """(track id, frame) -> the whole-track smoothed estimate, from the results' measured
    poses (a coasted box is predicted only)."""
    tracks: dict[Any, list] = defaultdict(list)
    for r in results:
        for e in r.experts:
            if e.measured is not None:
                tracks[e.track_id].append((r.frame, r.stamp, None if e.predicted else e.measured))
    out = {}
    heading = task.motion_model.heading
    for tid, seq in tracks.items():
        est = smooth_track([s for _, s, _ in seq], [z for *_, z in seq], heading, task.ndim, cfg)
        out.update({(tid, f): e for (f, _, _), e in zip(seq, est, strict=True) if e is not None})
    return out


def _estimate_dict(kind: str, e, frame: int, smooth: dict) -> tuple[dict | None, dict | None]:
    if kind == "measured":
        return (e.measured.pose() if e.measured is not None else None), None
    if kind == "filtered":
        return e.pose, e.velocity
    s = smooth.get((e.track_id, frame))
    return (s.pose(), s.velocity()) if s is not None else (None, None)


def pose_record(task, row: dict[str, float], vel: np.ndarray, e, frame: int, smooth: dict) -> dict:
    """The errors of one found robot-frame's estimates (``e``: its expert result at
    ``frame``) against its labelled ``row`` and velocity ``vel``."""
    axes = list(task.axes)[: task.ndim]
    rec: dict[str, Any] = {"motion": motion_of(task, vel)}
    for kind in KINDS:
        pose, velocity = _estimate_dict(kind, e, frame, smooth)
        if pose is None:
            continue
        d = np.array([pose[a] - row[a] for a in axes])
        r: dict[str, float] = {"position_cm": 100 * float(np.linalg.norm(d))}
        sig = pose.get("sigma_xy", pose.get("sigma_xyz"))
        if sig:
            r["position_z"] = np.abs(d) / sig  # (ndim,) errors in standard deviations
        if "yaw" in pose and np.isfinite(row["yaw"]):
            dy = float(wrap(pose["yaw"] - row["yaw"]))
            r["yaw_deg"] = abs(np.degrees(dy))
            if pose.get("sigma_yaw"):
                r["yaw_z"] = abs(dy) / pose["sigma_yaw"]
        if velocity is not None:
            if task.motion_model.heading:
                r["v"] = abs(velocity["v"] - vel[0])
                r["omega"] = abs(velocity["omega"] - vel[1])
            else:
                est = np.array([velocity[k] for k in ("vx", "vy", "vz")][: task.ndim])
                r["v"] = float(np.linalg.norm(est - vel))
        rec[kind] = r
    return rec


def episode_pose_records(ep, task, matched: dict, results, reference=None) -> list[dict]:
    """Records of every found scored robot-frame of an episode (``matched``: (frame, robot)
    -> its expert result; ``reference``: ``(name, positions)``, a method's ``(F, K, 3)``
    world positions of the episode's experts, NaN where it has none)."""
    smooth = smoothed_tracks(results, task)
    rows = {k: ep.rows(k) for k in range(ep.num_experts)}
    vels = {
        k: velocity_labels(task, rw["time"], np.stack([rw["x"], rw["y"], rw["z"], rw["yaw"]], 1))
        for k, rw in rows.items()
    }
    out = []
    for (t, k), e in sorted(matched.items(), key=lambda kv: kv[0]):
        if e.measured is None:
            continue
        i = int(np.searchsorted(rows[k]["frame"], t))
        row = {c: float(rows[k][c][i]) for c in ("x", "y", "z", "yaw")}
        rec = pose_record(task, row, vels[k][i], e, t, smooth)
        if reference is not None:
            name, ref = reference
            q = ref[t, k, : task.ndim]
            if np.all(np.isfinite(q)):
                d = q - np.array([row[a] for a in list(task.axes)[: task.ndim]])
                rec[name] = {"position_cm": 100 * float(np.linalg.norm(d))}
        out.append(rec)
    return out


def _stats(values: list[float]) -> dict[str, float]:
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}


def _summary(recs: list[dict], kind: str) -> dict[str, Any]:
    rs = [r[kind] for r in recs if kind in r]
    out: dict[str, Any] = {"n": len(rs)}
    if not rs:
        return out
    out["position_cm"] = _stats([r["position_cm"] for r in rs])
    yaw = [r["yaw_deg"] for r in rs if "yaw_deg" in r]
    if yaw:
        out["yaw_deg"] = {**_stats(yaw), "flips": float(np.mean(np.asarray(yaw) > 90))}
    for key in ("v", "omega"):
        vals = [r[key] for r in rs if key in r]
        if vals:
            out[key] = _stats(vals)
    cov = {}
    for key, name in (("position_z", "position"), ("yaw_z", "yaw")):
        z = [np.atleast_1d(r[key]) for r in rs if key in r]
        if z:
            z = np.concatenate(z)
            cov[name] = {"1sigma": float(np.mean(z <= 1)), "2sigma": float(np.mean(z <= 2))}
    if cov:
        out["coverage"] = cov
    return out


def pose_summary(records: list[dict]) -> dict[str, Any]:
    """Per estimate kind: the figures over all records and per labelled motion."""
    out: dict[str, Any] = {}
    motions = sorted({r["motion"] for r in records})
    others = sorted({k for r in records for k in r} - {"motion", *KINDS})
    for kind in (*KINDS, *others):
        if not any(kind in r for r in records):
            continue
        s = _summary(records, kind)
        s["by_motion"] = {
            m: _summary([r for r in records if r["motion"] == m], kind) for m in motions
        }
        out[kind] = s
    return out


def pose_lines(summary: dict[str, Any]) -> list[str]:
    """Markdown table rows (one per kind and motion) of a :func:`pose_summary`."""

    def cell(d, key, fmt="{:.1f}"):
        if key not in d:
            return ""
        return f"{fmt.format(d[key]['median'])} / {fmt.format(d[key]['p90'])}"

    def cov(d, key):
        c = d.get("coverage", {}).get(key)
        return f"{100 * c['1sigma']:.0f} / {100 * c['2sigma']:.0f}" if c else ""

    lines = [
        "| estimate | frames | n | position cm (median / p90) | yaw deg | flips % | v m/s "
        "| omega rad/s | position within 1 / 2 sigma % | yaw within 1 / 2 sigma % |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for kind, s in summary.items():
        for name, d in [("all", s), *s["by_motion"].items()]:
            if not d.get("n"):
                continue
            flips = f"{100 * d['yaw_deg']['flips']:.1f}" if "yaw_deg" in d else ""
            lines.append(
                f"| {kind} | {name} | {d['n']:.0f} | {cell(d, 'position_cm')} | "
                f"{cell(d, 'yaw_deg')} | {flips} | {cell(d, 'v', '{:.3f}')} | "
                f"{cell(d, 'omega', '{:.3f}')} | {cov(d, 'position')} | {cov(d, 'yaw')} |"
            )
    return lines


__all__ = [
    "KINDS",
    "episode_pose_records",
    "motion_of",
    "pose_lines",
    "pose_record",
    "pose_summary",
    "smoothed_tracks",
]
