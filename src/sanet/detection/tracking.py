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
  ``max_missed`` consecutive frames ends (death);
* a *confirmed* track (matched in ``min_hits`` frames) that its detector misses is
  reported at its predicted box, flagged ``predicted``, for up to ``coast_frames``
  frames, when the caller gives the image size (recognition asks for this, so one
  missed detection does not cost the expert a state-action label; the detector's own
  metrics and the teacher's pseudo-labels take detections only). A track whose
  predicted box lies mostly (``occluded_cover``) inside another detection of the frame
  is hidden behind that expert, not gone: it is reported for up to ``coast_occluded``
  frames. A predicted box that leaves the image by more than half is not reported;
* a trained detector's boxes scored under its operating point (down to
  ``candidate_fraction`` of it) are *candidates*: after the detections, they may continue
  a confirmed track that no detection matched (a second association, as in ByteTrack: a
  robot standing still in a dim corner often scores just under the threshold), but never
  start one.

During a crossing the two experts' boxes overlap, and a background-subtraction
detector may return one merged box. A detection that overlaps the predictions of
several tracks is *ambiguous*: its track takes the new position but keeps its
velocity, and if the detection is much larger than the track's box (a merge) the track
keeps coasting on its prediction instead, so neither velocity is corrupted and both
tracks come out of the crossing moving the way they went in.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from sanet.detection.base import Detection, as_boxes, box_iou, cover

# bumped when the tracker's output changes for the same config (it is part of the sample
# cache name of detector boxes, so such a change rebuilds those caches)
TRACKER_VERSION = 3


@dataclass(frozen=True)
class TrackerConfig:
    """Association and track life-cycle settings of :class:`IoUTracker`."""

    iou_threshold: float = 0.2
    max_missed: int = 10
    velocity_smoothing: float = 0.5  # weight of the newest velocity estimate
    constant_velocity: bool = True  # False: predict "no motion" (plain IoU tracking, a baseline)
    merge_area_ratio: float = 1.5  # detection/track area ratio making an ambiguous match a merge
    coast_frames: int = 2  # frames a confirmed track is reported at its prediction when missed
    coast_occluded: int = 10  # ... when its prediction lies inside another detection
    # (both bounded by max_missed: the track has ended by then)
    occluded_cover: float = 0.5  # share of the predicted box inside a detection: occluded
    min_hits: int = 2  # matched frames that confirm a track
    # a trained detector's boxes scored from this fraction of its operating point up to it
    # may continue a confirmed track (never start one); 0: off
    candidate_fraction: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.iou_threshold <= 1.0:
            raise ValueError(f"iou_threshold must be in (0, 1], got {self.iou_threshold}")
        if self.max_missed < 0:
            raise ValueError(f"max_missed must be >= 0, got {self.max_missed}")
        if not 0.0 < self.velocity_smoothing <= 1.0:
            raise ValueError(f"velocity_smoothing must be in (0, 1], got {self.velocity_smoothing}")
        if self.merge_area_ratio < 1.0:
            raise ValueError(f"merge_area_ratio must be >= 1, got {self.merge_area_ratio}")
        if self.coast_frames < 0 or self.coast_occluded < 0:
            raise ValueError(
                f"coast_frames and coast_occluded must be >= 0, got {self.coast_frames} and "
                f"{self.coast_occluded}"
            )
        if not 0.0 <= self.candidate_fraction <= 1.0:
            raise ValueError(f"candidate_fraction must be in [0, 1], got {self.candidate_fraction}")
        if not 0.0 < self.occluded_cover <= 1.0:
            raise ValueError(f"occluded_cover must be in (0, 1], got {self.occluded_cover}")
        if self.min_hits < 1:
            raise ValueError(f"min_hits must be >= 1, got {self.min_hits}")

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
    score: float = 1.0  # of the last matched detection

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

    def update(
        self,
        detections: list[Detection],
        image_size: tuple[int, int] | None = None,
        candidates: list[Detection] | None = None,
    ) -> list[Detection]:
        """Assign track ids to one frame's detections (returned in the input order).

        ``candidates`` are detections scored under the detector's operating point: after the
        detections, they may continue a *confirmed* track that none of them matched (a
        second association, as in ByteTrack), and follow the detections in the output;
        they never start a track. With ``image_size`` (``(H, W)``), the confirmed tracks
        still missed follow, at their predicted boxes clipped to the image, flagged
        ``predicted`` (see the module docstring).
        """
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
            tr.score = detections[k].score
            ids[k] = tr.track_id
        rescued: list[Detection] = []
        if candidates:
            open_ = [
                r
                for r, t in enumerate(self.tracks)
                if r not in matched_tracks and t.hits >= c.min_hits
            ]
            cand = as_boxes(candidates)
            ciou = box_iou(preds[open_], cand)
            if ciou.size:
                for i, k in zip(*linear_sum_assignment(1.0 - ciou), strict=True):
                    if ciou[i, k] >= c.iou_threshold:
                        tr = self.tracks[open_[i]]
                        self._correct(tr, preds[open_[i]], cand[k], False)
                        tr.score = candidates[k].score
                        matched_tracks.add(open_[i])
                        rescued.append(candidates[k].with_track(tr.track_id))
        survivors = []
        for r, tr in enumerate(self.tracks):
            if r not in matched_tracks:
                tr.box = preds[r]  # coast on the prediction
                tr.missed += 1
            if tr.missed <= c.max_missed:
                survivors.append(tr)
        self.tracks = survivors
        coasting = [
            tr
            for tr in survivors
            if tr.missed >= 1
            and tr.hits >= c.min_hits
            and (
                tr.missed <= c.coast_frames
                or (
                    tr.missed <= c.coast_occluded
                    and cover(tr.box[None], boxes).max(initial=0.0) >= c.occluded_cover
                )
            )
        ]
        for k in range(len(detections)):
            if ids[k] is None:
                b = boxes[k].copy()
                self.tracks.append(Track(self.next_id, b, b.copy(), score=detections[k].score))
                ids[k] = self.next_id
                self.next_id += 1
        out = [d.with_track(i) for d, i in zip(detections, ids, strict=True)] + rescued
        if image_size is not None:
            # a detection that started a track here and overlaps a coasting track's
            # prediction is most likely that expert found again: no second (predicted) box
            matched = {k for _, k in pairs}
            born = boxes[[k for k in range(len(detections)) if k not in matched]]
            for tr in coasting:
                if len(born) and box_iou(tr.box[None], born).max() > 0:
                    continue
                p = self._predicted(tr, image_size)
                if p is not None:
                    out.append(p)
        return out

    @staticmethod
    def _predicted(tr: Track, image_size: tuple[int, int]) -> Detection | None:
        """The track's box as a ``predicted`` detection, clipped to the image (None if it
        is more than half outside)."""
        h, w = image_size
        x1, y1, x2, y2 = tr.box
        cx1, cy1, cx2, cy2 = max(x1, 0.0), max(y1, 0.0), min(x2, float(w)), min(y2, float(h))
        if cx2 - cx1 < 1 or cy2 - cy1 < 1:
            return None
        if (cx2 - cx1) * (cy2 - cy1) < 0.5 * max(tr.area, 1e-9):
            return None
        d = Detection.from_box((cx1, cy1, cx2, cy2), tr.score, tr.track_id)
        return replace(d, predicted=True, x2=min(d.x2, w), y2=min(d.y2, h))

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
    detections: list[list[Detection]],
    config: TrackerConfig | None = None,
    image_size: tuple[int, int] | None = None,
    candidates: list[list[Detection]] | None = None,
) -> list[list[Detection]]:
    """Track a whole recording's per-frame detections with a fresh tracker (with
    ``image_size``, missed confirmed tracks are reported at their predictions; per-frame
    ``candidates`` may continue confirmed tracks; see :meth:`IoUTracker.update`)."""
    tracker = IoUTracker(config)
    cands = candidates or [None] * len(detections)
    return [tracker.update(d, image_size, k) for d, k in zip(detections, cands, strict=True)]


def split_candidates(
    detections: list[Detection], threshold: float | None
) -> tuple[list[Detection], list[Detection]]:
    """(detections at or above ``threshold``, the candidates under it); all are detections
    when there is no threshold."""
    if threshold is None:
        return list(detections), []
    return [d for d in detections if d.score >= threshold], [
        d for d in detections if d.score < threshold
    ]


def enable_candidates(detector, config: TrackerConfig) -> float | None:
    """Make a trained detector also report the tracker's candidates: lowers its reporting
    cut-off (``min_score``, changed in place) to ``config.candidate_fraction`` of its
    operating point, and returns the operating point, the line :func:`split_candidates`
    splits at (None, and nothing changed, for a detector without one, e.g. MOG2)."""
    threshold = getattr(getattr(detector, "config", None), "score_threshold", None)
    if threshold is None or not hasattr(detector, "min_score") or config.candidate_fraction <= 0:
        return None
    detector.min_score = threshold * config.candidate_fraction
    return threshold
