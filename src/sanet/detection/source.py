"""Which labelled expert a detected box is, and detectors by name.

Training cuts its crops with a *box source* ``Episode -> {expert: (F, 4)}``
  (:mod:`sanet.data.boxes`, the data side): a detector's boxes, tracked, with each box
  given to the labelled expert it is by :func:`expert_boxes`. Labels are used *only* for
  that decision (whose state labels go with the box); the box itself is the detector's,
  so training sees the boxes inference will see. A frame where an expert was not found
  is a ``-1`` row, and the cache makes no sample from it. Inference has no labels: the
  live front end (:mod:`sanet.runtime.front`) turns tracked detections into inputs.

Which expert a box is: per frame, detections and the experts' label boxes are matched
by the Hungarian method on IoU (a pair needs IoU >= ``match_iou``), with a bonus for
the expert that the detection's whole track matched most often, so a track's identity
settles ambiguous frames (crossings) without forcing a wrong box on an expert.

:func:`make_detector` builds a detector from its name (``gt``, ``mog2`` or a checkpoint).
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter

import numpy as np
from scipy.optimize import linear_sum_assignment

from sanet.detection.base import Detection, Detector, DetectorSpec, as_boxes, box_iou, valid_box

TRACK_BONUS = 0.5  # added to the IoU of a (detection, expert) pair that agrees with the track


def _gt_frame(gt: dict[int, np.ndarray], t: int) -> tuple[list[int], np.ndarray]:
    experts = [e for e in sorted(gt) if valid_box(gt[e][t])]
    return experts, np.array([gt[e][t] for e in experts], float).reshape(-1, 4)


def match_pairs(
    iou: np.ndarray, match_iou: float, bonus: np.ndarray | None = None
) -> list[tuple[int, int]]:
    """(row, column) pairs of the Hungarian matching on ``iou`` (+ ``bonus``), each pair at
    IoU ``match_iou`` or more: which detection is which labelled expert."""
    if bonus is None:
        bonus = np.zeros_like(iou)
    if iou.size == 0:
        return []
    rows, cols = linear_sum_assignment(-(iou + bonus))
    return [(r, c) for r, c in zip(rows, cols, strict=True) if iou[r, c] >= match_iou]


def track_experts(
    tracked: list[list[Detection]], gt: dict[int, np.ndarray], match_iou: float = 0.3
) -> dict[int, int]:
    """Track id -> the expert its detections matched most often (tracks that never matched are absent)."""
    votes: dict[int, Counter] = {}
    for t, dets in enumerate(tracked):
        experts, gboxes = _gt_frame(gt, t)
        iou = box_iou(as_boxes(dets), gboxes)
        for d, g in match_pairs(iou, match_iou):
            if dets[d].track_id is not None:
                votes.setdefault(dets[d].track_id, Counter())[experts[g]] += 1
    return {tid: c.most_common(1)[0][0] for tid, c in votes.items()}


def expert_boxes(
    tracked: list[list[Detection]],
    gt: dict[int, np.ndarray],
    num_frames: int,
    match_iou: float = 0.3,
) -> tuple[dict[int, np.ndarray], dict[str, float]]:
    """Each expert's detected box per frame ``{expert: (F, 4) int64}`` (-1 rows: not found).

    Also returns statistics: ``found`` (fraction of labelled boxes given a detected
    box), ``predicted`` (fraction of those that are a tracker's predicted box, not a
    detection) and ``track_agreement`` (fraction whose track's expert agrees).
    """
    owner = track_experts(tracked, gt, match_iou)
    out = {e: np.full((num_frames, 4), -1, np.int64) for e in gt}
    labelled = found = agree = predicted = 0
    for t in range(num_frames):
        dets = tracked[t] if t < len(tracked) else []
        experts, gboxes = _gt_frame(gt, t)
        labelled += len(experts)
        iou = box_iou(as_boxes(dets), gboxes)
        bonus = np.array(
            [[TRACK_BONUS * (owner.get(d.track_id) == e) for e in experts] for d in dets]
        ).reshape(iou.shape)
        for di, gi in match_pairs(iou, match_iou, bonus):
            out[experts[gi]][t] = dets[di].box
            found += 1
            predicted += int(dets[di].predicted)
            agree += int(owner.get(dets[di].track_id) == experts[gi])
    stats = {
        "found": found / labelled if labelled else float("nan"),
        "predicted": predicted / found if found else float("nan"),
        "track_agreement": agree / found if found else float("nan"),
    }
    return out, stats


def make_detector(
    spec: str, onnx: bool = False, episode=None, threads: int | None = None
) -> tuple[Detector, str]:
    """A detector and a name for its boxes from ``"gt"``, ``"mog2"``, a checkpoint folder, or
    ``"mog2+FOLDER"`` (MOG2's boxes checked by that checkpoint, :class:`~sanet.detection.
    pseudo.VerifiedMOG2`).

    ``"gt"`` needs the ``episode`` whose labels it replays. ``onnx`` runs a checkpoint's
    exported ``model.onnx`` with ONNX Runtime (``threads``: its intra-op threads). The name (part of the sample cache key)
    changes whenever the detector's config or weights change, so a cache is never
    reused for different boxes.
    """
    parsed = DetectorSpec.parse(spec)
    if parsed.kind == "gt":
        if episode is None:
            raise ValueError("the ground-truth detector replays one episode's labels; pass it")
        from sanet.detection.base import GroundTruthDetector

        return GroundTruthDetector.for_episode(episode), "gt"
    if parsed.kind == "mog2":
        from sanet.detection.mog2 import BackgroundSubtractionDetector

        det = BackgroundSubtractionDetector()
        key = json.dumps(det.config.to_dict(), sort_keys=True)
        return det, "mog2-" + _digest(key.encode())
    if parsed.kind == "verified":  # MOG2's boxes, kept where a trained detector agrees
        from sanet.detection.pseudo import TeacherConfig, VerifiedMOG2

        verifier, name = make_detector(str(parsed.path), onnx, episode, threads)
        cfg = TeacherConfig()
        key = json.dumps(cfg.to_dict(), sort_keys=True, default=str)
        return VerifiedMOG2(verifier, cfg), f"mog2-{_digest(key.encode())}+{name}"
    from sanet.detection.models import CONFIG_NAME, WEIGHTS_NAME, load_detector

    path = parsed.path
    digest = _digest((path / CONFIG_NAME).read_bytes() + (path / WEIGHTS_NAME).read_bytes())
    if onnx:
        from sanet.detection.export import OnnxDetector

        det: Detector = OnnxDetector.from_checkpoint(path, threads)
    else:
        det = load_detector(path)
    return det, f"detector-{det.config.arch}-{digest}"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:12]
