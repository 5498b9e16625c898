"""The centroid baseline of Bogert & Doshi (2014): a coloured marker blob, tracked in 3D.

The patrol robots carry a coloured box on top. The method the paper compares against
(Table 4, "Centroid method"; Table 5 under noise and occlusion) finds that marker as a
colour blob, takes its centroid and the depth there, and turns the 3D track into
states and actions. This module is that pipeline, with no learning:

1. **Blob detection** (:func:`detect_blobs`): the frame in OpenCV's 8-bit Lab space
   (``L`` 0..255, ``a, b`` offset by 128) is thresholded with a box of half-widths
   ``tol_l`` (lightness) and ``tol_ab`` (chroma) around the marker's Lab colour; an
   opening and a closing with a ``morph_kernel`` square clean the mask; connected
   components of at least ``min_area`` pixels are blobs. Lightness gets its own,
   wider tolerance because shading and dim light move ``L`` far more than ``a, b``.
2. **Back-projection** (:func:`marker_points`): the blob's centroid pixel and the
   median of its valid depth (z-depth, 0 = invalid) give a camera point through the
   intrinsics, and ``T_world_camera`` (camera -> world, OpenCV axes) a world point.
   The depth camera sees the marker's near face, so the point is pushed
   ``surface_offset`` metres further along the horizontal viewing ray (half the marker
   size puts it on the robot's axis).
3. **Tracking** (:func:`track_blobs`): blobs are linked frame to frame into tracks by a
   Hungarian assignment on world ``(x, y)``, gated at ``max_jump`` metres per frame;
   a track unseen for more than ``max_missing`` frames ends.
4. **States and actions** (:func:`track_labels`), from the track alone, through
   :mod:`sanet.labeling`: the cell of the raw world point (:func:`cell_of`); the
   heading of the motion over the last ``window`` frames of the causally smoothed
   track (:func:`orientation_class`), kept while the robot stands still (displacement
   below ``move_factor`` x the task's ``linear_threshold`` x the window's duration),
   back-filled before the first motion and ``fallback_theta`` when the track never
   moves; the action from :func:`action_labels` on the smoothed track with that
   heading as its yaw. A turn on the spot does not move the centroid, so it reads as
   ``stop`` -- the weakness the paper reports (action 78%).

Scoring associates blobs with the labelled experts by image distance to their ground-
truth boxes (:func:`match_experts`); a sample whose expert got no blob is wrong.
Thresholds are calibrated on training episodes only (:mod:`.centroid_eval`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from sanet.data.format import Episode
from sanet.data.geometry import back_project
from sanet.labeling import action_labels, cell_of, orientation_class
from sanet.settings import from_dict
from sanet.tasks.spec import TaskSpec

# one detected blob per row: centroid u, v (px), area (px), median depth (m, NaN = none)
BLOB_COLUMNS = ("u", "v", "area", "depth")


@dataclass(frozen=True)
class CentroidConfig:
    """Every threshold of the centroid method (see the module docstring for each step).

    ``lab_centers`` are the marker colours in OpenCV 8-bit Lab; several colours (one
    per robot, say) are pooled into one mask. ``fallback_theta`` is the orientation
    class given to tracks that never move (calibration sets it to the most frequent
    training class).
    """

    lab_centers: tuple[tuple[float, float, float], ...] = ((128.0, 128.0, 128.0),)
    tol_l: float = 80.0
    tol_ab: float = 16.0
    morph_kernel: int = 3
    min_area: int = 6
    surface_offset: float = 0.0
    max_jump: float = 0.5
    max_missing: int = 5
    window: int = 5
    move_factor: float = 1.0
    fallback_theta: int = 0
    match_margin: float = 0.1
    info: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        if not self.lab_centers or any(len(c) != 3 for c in self.lab_centers):
            raise ValueError(f"lab_centers must be (L, a, b) triples, got {self.lab_centers}")
        if not (0 < self.tol_l <= 255 and 0 < self.tol_ab <= 255):
            raise ValueError(
                f"tol_l and tol_ab must be in (0, 255], got {self.tol_l}, {self.tol_ab}"
            )
        if self.morph_kernel < 0 or self.min_area < 1:
            raise ValueError("morph_kernel must be >= 0 and min_area >= 1")
        if self.window < 1 or self.max_missing < 0 or self.max_jump <= 0:
            raise ValueError("window must be >= 1, max_missing >= 0 and max_jump > 0")
        if self.move_factor < 0 or self.match_margin < 0 or self.fallback_theta < 0:
            raise ValueError("move_factor, match_margin and fallback_theta must be >= 0")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CentroidConfig:
        return from_dict(cls, d)

    def with_(self, **changes: Any) -> CentroidConfig:
        return replace(self, **changes)


def rgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """OpenCV 8-bit Lab of uint8 RGB pixels (any leading shape, last axis 3)."""
    a = np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8).reshape(-1, 1, 3))
    return cv2.cvtColor(a, cv2.COLOR_RGB2Lab).reshape(np.shape(rgb))


def lab_mask(lab: np.ndarray, cfg: CentroidConfig) -> np.ndarray:
    """Pixels inside the Lab box of any marker colour, cleaned by opening and closing."""
    mask = np.zeros(lab.shape[:2], np.uint8)
    tol = np.array([cfg.tol_l, cfg.tol_ab, cfg.tol_ab])
    for c in cfg.lab_centers:
        lo = np.clip(np.asarray(c) - tol, 0, 255).astype(np.uint8)
        hi = np.clip(np.asarray(c) + tol, 0, 255).astype(np.uint8)
        mask |= cv2.inRange(lab, lo, hi)
    if cfg.morph_kernel > 1:
        k = np.ones((cfg.morph_kernel, cfg.morph_kernel), np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, k)
    return mask


def detect_blobs(lab: np.ndarray, depth_mm: np.ndarray, cfg: CentroidConfig) -> np.ndarray:
    """Marker blobs of one frame, ``(n, 4)`` rows of :data:`BLOB_COLUMNS`, largest first."""
    mask = lab_mask(lab, cfg)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    rows = []
    for k in range(1, n):
        area = int(stats[k, cv2.CC_STAT_AREA])
        if area < cfg.min_area:
            continue
        x, y, w, h = (int(stats[k, i]) for i in range(4))
        sel = labels[y : y + h, x : x + w] == k
        d = depth_mm[y : y + h, x : x + w][sel]
        d = d[d > 0]
        depth = float(np.median(d)) * 1e-3 if len(d) else math.nan
        rows.append((float(cents[k, 0]), float(cents[k, 1]), float(area), depth))
    rows.sort(key=lambda r: -r[2])
    return np.asarray(rows, dtype=np.float64).reshape(-1, len(BLOB_COLUMNS))


def marker_points(
    uv: np.ndarray, depth: np.ndarray, camera: Any, surface_offset: float = 0.0
) -> np.ndarray:
    """World points ``(N, 3)`` of marker pixels ``(N, 2)`` at z-depths ``(N,)`` metres.

    ``camera`` is a :class:`~sanet.data.format.CameraInfo`; the pixels are back-projected
    through it (:func:`sanet.data.geometry.back_project`), then ``surface_offset`` moves
    each point that far along its horizontal viewing direction, away from the camera.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(depth, dtype=np.float64).reshape(-1)
    pw = back_project(camera, uv[:, 0], uv[:, 1], z)
    if surface_offset:
        ray = pw[:, :2] - np.asarray(camera.T_world_camera, dtype=np.float64)[:2, 3]
        norm = np.linalg.norm(ray, axis=1, keepdims=True)
        pw[:, :2] += surface_offset * ray / np.maximum(norm, 1e-9)
    return pw


def track_blobs(points: list[np.ndarray], cfg: CentroidConfig) -> list[np.ndarray]:
    """Track id of every blob of every frame (``-1`` where the blob has no depth).

    ``points[f]`` holds the world points ``(n_f, 3)`` of frame ``f`` (NaN rows for blobs
    without depth). Each frame, live tracks and blobs are matched one-to-one by a
    Hungarian assignment on ``(x, y)`` distance, gated at ``max_jump`` per elapsed frame.
    """
    last_pos: list[np.ndarray] = []
    last_frame: list[int] = []
    out = []
    for f, pts in enumerate(points):
        ids = np.full(len(pts), -1, dtype=np.int64)
        ok = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
        live = [t for t in range(len(last_pos)) if f - last_frame[t] <= cfg.max_missing + 1]
        if live and len(ok):
            prev = np.stack([last_pos[t] for t in live])
            cost = np.linalg.norm(prev[:, None, :2] - pts[ok][None, :, :2], axis=2)
            gate = cfg.max_jump * np.array([f - last_frame[t] for t in live], dtype=np.float64)
            for r, c in zip(*linear_sum_assignment(cost), strict=True):
                if cost[r, c] <= gate[r]:
                    ids[ok[c]] = live[r]
        for j in ok:
            if ids[j] < 0:
                ids[j] = len(last_pos)
                last_pos.append(pts[j])
                last_frame.append(f)
            else:
                last_pos[ids[j]] = pts[j]
                last_frame[ids[j]] = f
        out.append(ids)
    return out


def track_labels(
    task: TaskSpec, times: np.ndarray, points: np.ndarray, cfg: CentroidConfig
) -> dict[str, np.ndarray]:
    """State and action classes along one track (``times (n,)``, world ``points (n, 3)``)."""
    if not task.motion_model.heading:
        raise ValueError(
            f"the centroid method reads a heading from motion: task {task.name!r} is not planar"
        )
    n = len(times)
    cells = cell_of(task, points)
    out = {ax.upper(): cells[:, i] for i, ax in enumerate(task.axes)}
    # causal moving average over the last `window` detections
    csum = np.cumsum(np.vstack([np.zeros((1, 3)), points]), axis=0)
    lo = np.maximum(np.arange(n) - cfg.window + 1, 0)
    smooth = (csum[1:] - csum[lo]) / (np.arange(n) - lo + 1)[:, None]
    yaw = np.full(n, np.nan)
    for i in range(n):
        j = max(i - cfg.window, 0)  # heading over the last `window` intervals
        d = smooth[i, :2] - smooth[j, :2]
        moved = cfg.move_factor * task.linear_threshold * (times[i] - times[j])
        if i > j and np.linalg.norm(d) >= max(moved, 1e-9):
            yaw[i] = math.atan2(d[1], d[0])
        elif i > 0:
            yaw[i] = yaw[i - 1]
    known = np.flatnonzero(np.isfinite(yaw))
    if len(known):
        yaw[: known[0]] = yaw[known[0]]
    else:
        yaw[:] = task.orientation_yaws[min(cfg.fallback_theta, len(task.orientations) - 1)]
    out["theta"] = orientation_class(task, yaw)
    if n >= 2:
        poses = np.column_stack([smooth, yaw])
        out["action"] = action_labels(task, times, poses)
    else:
        still = task.stop_action or task.actions[0]
        out["action"] = np.full(n, task.actions.index(still), dtype=np.int64)
    return out


def frame_times(episode: Episode) -> np.ndarray:
    """Timestamp (s) of every frame of an episode, from its labels."""
    t = np.zeros(episode.num_frames)
    t[episode.labels["frame"]] = episode.labels["time"]
    return t


def episode_boxes(episode: Episode) -> np.ndarray:
    """Ground-truth boxes ``(F, K, 4)`` of the experts, ``-1`` rows where there is none."""
    boxes = np.full((episode.num_frames, episode.num_experts, 4), -1, dtype=np.int64)
    lab = episode.labels
    boxes[lab["frame"], lab["expert"]] = np.stack([lab[c] for c in ("x1", "y1", "x2", "y2")], 1)
    bad = (boxes[..., 0] < 0) | (boxes[..., 2] <= boxes[..., 0]) | (boxes[..., 3] <= boxes[..., 1])
    boxes[bad] = -1
    return boxes


def match_experts(blobs_uv: np.ndarray, boxes: np.ndarray, margin: float) -> np.ndarray:
    """Blob index matched to each expert's box (``-1``: none), for scoring only.

    A blob may match a box it lies in (the box grown by ``margin`` of its size per
    side); among those, a Hungarian assignment on distance to the box centre.
    """
    out = np.full(len(boxes), -1, dtype=np.int64)
    valid = np.flatnonzero(boxes[:, 0] >= 0)
    if not len(valid) or not len(blobs_uv):
        return out
    b = boxes[valid].astype(np.float64)
    size = b[:, 2:] - b[:, :2]
    lo, hi = b[:, :2] - margin * size, b[:, 2:] + margin * size
    uv = blobs_uv[None, :, :]
    inside = np.all((uv >= lo[:, None]) & (uv <= hi[:, None]), axis=2)
    centre = (b[:, :2] + b[:, 2:]) / 2
    cost = np.linalg.norm(uv - centre[:, None], axis=2)
    cost = np.where(inside, cost, 1e9)
    for r, c in zip(*linear_sum_assignment(cost), strict=True):
        if inside[r, c]:
            out[valid[r]] = c
    return out


def predict_from_blobs(
    episode: Episode, task: TaskSpec, cfg: CentroidConfig, blobs: list[np.ndarray]
) -> dict[str, np.ndarray]:
    """:func:`predict_episode` from already detected blobs (one ``(n, 4)`` array per frame)."""
    F, K = episode.num_frames, episode.num_experts
    blobs = [b[b[:, 2] >= cfg.min_area] for b in blobs]
    points = [marker_points(b[:, :2], b[:, 3], episode.camera, cfg.surface_offset) for b in blobs]
    ids = track_blobs(points, cfg)
    times = frame_times(episode)
    # per track: frames, points, labels
    members: dict[int, list[tuple[int, int]]] = {}
    for f, tid in enumerate(ids):
        for j, t in enumerate(tid):
            if t >= 0:
                members.setdefault(int(t), []).append((f, j))
    track_of: dict[tuple[int, int], tuple[int, int]] = {}
    per_track: dict[int, dict[str, np.ndarray]] = {}
    for t, m in members.items():
        fr = np.array([f for f, _ in m])
        pts = np.stack([points[f][j] for f, j in m])
        per_track[t] = track_labels(task, times[fr], pts, cfg)
        for k, (f, j) in enumerate(m):
            track_of[(f, j)] = (t, k)
    heads = (*task.state_heads, "action")
    out = {h: np.full((F, K), -1, dtype=np.int64) for h in heads}
    out["detected"] = np.zeros((F, K), dtype=bool)
    out["position"] = np.full((F, K, 3), np.nan)
    boxes = episode_boxes(episode)
    for f in range(F):
        match = match_experts(blobs[f][:, :2], boxes[f], cfg.match_margin)
        for e in np.flatnonzero(match >= 0):
            hit = track_of.get((f, int(match[e])))
            if hit is None:  # a blob without valid depth cannot be placed
                continue
            t, k = hit
            for h in heads:
                out[h][f, e] = per_track[t][h][k]
            out["detected"][f, e] = True
            out["position"][f, e] = points[f][match[e]]
    return out


def episode_blobs(episode: Episode, cfgs: list[CentroidConfig]) -> list[list[np.ndarray]]:
    """Blobs of every frame under each detection config (frames are decoded once)."""
    out: list[list[np.ndarray]] = [[] for _ in cfgs]
    for f in range(episode.num_frames):
        lab = rgb_to_lab(episode.rgb(f))
        depth = episode.depth_mm(f)
        for i, c in enumerate(cfgs):
            out[i].append(detect_blobs(lab, depth, c))
    return out


def predict_episode(episode: Episode, task: TaskSpec, cfg: CentroidConfig) -> dict[str, np.ndarray]:
    """The centroid method's labels for every (frame, expert) of an episode.

    Returns arrays indexed ``[frame, expert]``: one per state head and ``action``
    (class, ``-1`` where the expert's marker was not found), ``detected`` (bool) and
    ``position`` (``(F, K, 3)`` estimated world point, NaN where not found).
    """
    return predict_from_blobs(episode, task, cfg, episode_blobs(episode, [cfg])[0])
