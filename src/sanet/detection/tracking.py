"""Identity across frames: which detection in this frame is which expert of the last.

SA-Net recognises one expert at a time, and its action stream needs the same expert
in frames ``t-2, t-1, t``; the learner also needs each patroller's own trajectory.
:class:`IoUTracker` gives every detection a track id that persists over time:

* each live track predicts its box with a constant-velocity model (box corners move
  by the track's smoothed per-frame velocity), which carries it through a crossing
  or a short occlusion;
* detections are matched to predictions by the Hungarian method on ``1 - IoU``
  (``scipy.optimize.linear_sum_assignment``), and a pair counts only when its IoU is
  at least ``iou_threshold``;
* an unmatched detection starts a new track (birth); a track unmatched for more than
  ``max_missed`` consecutive frames ends (death).

During a crossing the two experts' boxes overlap, and a background-subtraction
detector may return one merged box. A detection that overlaps the predictions of
several tracks is *ambiguous*: its track takes the new position but keeps its
velocity, and if the detection is much larger than the track's box (a merge) the track
keeps coasting on its prediction instead, so neither velocity is corrupted and both
tracks come out of the crossing moving the way they went in.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from sanet.detection.base import Detection, as_boxes, box_iou


@dataclass(frozen=True)
class TrackerConfig:
    """Association and track life-cycle settings of :class:`IoUTracker`."""

    iou_threshold: float = 0.2
    max_missed: int = 10
    velocity_smoothing: float = 0.5  # weight of the newest velocity estimate
    constant_velocity: bool = True  # False: predict "no motion" (plain IoU tracking, a baseline)
    merge_area_ratio: float = 1.5  # detection/track area ratio making an ambiguous match a merge

    def __post_init__(self) -> None:
        if not 0.0 < self.iou_threshold <= 1.0:
            raise ValueError(f"iou_threshold must be in (0, 1], got {self.iou_threshold}")
        if self.max_missed < 0:
            raise ValueError(f"max_missed must be >= 0, got {self.max_missed}")
        if not 0.0 < self.velocity_smoothing <= 1.0:
            raise ValueError(f"velocity_smoothing must be in (0, 1], got {self.velocity_smoothing}")
        if self.merge_area_ratio < 1.0:
            raise ValueError(f"merge_area_ratio must be >= 1, got {self.merge_area_ratio}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Track:
    """One tracked expert: current box estimate, per-frame corner velocity, misses."""

    track_id: int
    box: np.ndarray  # (4,) float64, the estimate for the current frame
    last_obs: np.ndarray  # (4,) the last detection matched without ambiguity
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(4))
    missed: int = 0
    since_obs: int = 0  # frames since last_obs
    hits: int = 1
    has_velocity: bool = False

    def predict(self, moving: bool = True) -> np.ndarray:
        return self.box + self.velocity if moving else self.box.copy()

    @property
    def area(self) -> float:
        return float((self.box[2] - self.box[0]) * (self.box[3] - self.box[1]))


class IoUTracker:
    """Hungarian IoU tracking with constant-velocity prediction; see the module docstring."""

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config or TrackerConfig()
        self.reset()

    def reset(self) -> None:
        self.tracks: list[Track] = []
        self.next_id = 0

    def update(self, detections: list[Detection]) -> list[Detection]:
        """Assign track ids to one frame's detections (returned in the input order)."""
        c = self.config
        for t in self.tracks:
            t.since_obs += 1
        preds = np.array([t.predict(c.constant_velocity) for t in self.tracks]).reshape(-1, 4)
        boxes = as_boxes(detections)
        iou = box_iou(preds, boxes)  # (tracks, detections)
        pairs: list[tuple[int, int]] = []
        if iou.size:
            rows, cols = linear_sum_assignment(1.0 - iou)
            pairs = [
                (r, k) for r, k in zip(rows, cols, strict=True) if iou[r, k] >= c.iou_threshold
            ]
        matched_tracks = {r for r, _ in pairs}
        ids: list[int | None] = [None] * len(detections)
        for r, k in pairs:
            tr = self.tracks[r]
            ambiguous = int((iou[:, k] >= c.iou_threshold).sum()) > 1
            self._correct(tr, preds[r], boxes[k], ambiguous)
            ids[k] = tr.track_id
        survivors = []
        for r, tr in enumerate(self.tracks):
            if r not in matched_tracks:
                tr.box = preds[r]  # coast on the prediction
                tr.missed += 1
            if tr.missed <= c.max_missed:
                survivors.append(tr)
        self.tracks = survivors
        for k in range(len(detections)):
            if ids[k] is None:
                self.tracks.append(Track(self.next_id, boxes[k].copy(), boxes[k].copy()))
                ids[k] = self.next_id
                self.next_id += 1
        return [d.with_track(i) for d, i in zip(detections, ids, strict=True)]

    def _correct(self, tr: Track, pred: np.ndarray, obs: np.ndarray, ambiguous: bool) -> None:
        """Move a matched track to its detection (or keep its prediction, for a merge)."""
        c = self.config
        obs_area = float((obs[2] - obs[0]) * (obs[3] - obs[1]))
        if ambiguous and obs_area > c.merge_area_ratio * tr.area:
            tr.box = pred
        elif ambiguous:
            tr.box = obs.copy()
        else:
            # the motion since the last clean observation, per frame in between
            v = (obs - tr.last_obs) / tr.since_obs
            a = c.velocity_smoothing if tr.has_velocity else 1.0
            tr.velocity = a * v + (1.0 - a) * tr.velocity
            tr.has_velocity = True
            tr.box = obs.copy()
            tr.last_obs = obs.copy()
            tr.since_obs = 0
        tr.missed = 0
        tr.hits += 1


def track_episode(
    detections: list[list[Detection]], config: TrackerConfig | None = None
) -> list[list[Detection]]:
    """Track a whole recording's per-frame detections with a fresh tracker."""
    tracker = IoUTracker(config)
    return [tracker.update(d) for d in detections]
